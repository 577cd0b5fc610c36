"""What ``psmeid run --dry-run`` says each node receives (the run's parameter file)."""

from __future__ import annotations

from typing import Any

import yaml

__all__ = ["dry_run_params"]


def dry_run_params(out: str) -> dict[str, dict[str, Any]]:
    """``--dry-run`` output -> node name -> the parameters of its section."""
    text = "\n".join(ln[4:] for ln in out.splitlines() if ln.startswith("#   "))
    data = yaml.safe_load(text)
    return {name.rsplit("/", 1)[-1]: body["ros__parameters"] for name, body in data.items()}
