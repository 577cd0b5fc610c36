"""Small Markdown helpers of the report."""

from __future__ import annotations

import math
from collections.abc import Sequence

__all__ = ["fmt", "md_table"]


def fmt(value: float | None, spec: str = "{:.3f}", scale: float = 1.0) -> str:
    """``value * scale`` formatted, or an en dash for None / non-finite."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "–"
    return spec.format(value * scale)


def md_table(head: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A Markdown table."""
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)
