"""The parameter tables of the docs, generated from the parameter table (pure).

``docs/ros.md`` holds one generated table per node between the markers
``<!-- generated: psmeid_plant parameters -->`` and ``<!-- end generated -->``;
``python -m psmeid_ros.interfaces.docs docs/ros.md`` rewrites them, and
tests/bag/test_docs_tables.py fails when a table and the code disagree.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

from psmeid_ros.params.table import NODE_PARAMS, Param

__all__ = ["node_table", "render_default", "update_file"]

_BLOCK = re.compile(
    r"(<!-- generated: (\w+) parameters -->\n)(.*?)(<!-- end generated -->)", re.DOTALL
)


def render_default(param: Param) -> str:
    """A default as the docs write it."""
    value = param.default
    unit = f" {param.spec.unit}" if param.spec.unit and param.spec.unit != "B" else ""
    if value is None:
        return "(required)"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, tuple):
        return ", ".join(f"`{v}`" for v in value)
    if isinstance(value, str):
        return f"`{value}`"
    return f"{value:g}{unit}"


def node_table(node: str) -> str:
    """The Markdown table of one node's parameters."""
    rows = [
        "| key | default | allowed | set at run time | meaning |",
        "|---|---|---|---|---|",
    ]
    for key, param in NODE_PARAMS[node].items():
        allowed = param.spec.describe().replace("|", "\\|")
        settable = "no" if param.read_only else "yes"
        rows.append(
            f"| `{key}` | {render_default(param)} | {allowed} | {settable} | {param.spec.doc} |"
        )
    return "\n".join(rows) + "\n"


def update_file(path: str | Path) -> bool:
    """Rewrite the generated tables of a Markdown file; True if it changed."""
    p = Path(path)
    text = p.read_text(encoding="utf-8")
    new = _BLOCK.sub(lambda m: m.group(1) + node_table(m.group(2)) + m.group(4), text)
    if new != text:
        p.write_text(new, encoding="utf-8")
    return new != text


def generated_blocks(text: str) -> dict[str, str]:
    """node -> the table text found between its markers."""
    return {m.group(2): m.group(3) for m in _BLOCK.finditer(text)}


if __name__ == "__main__":  # pragma: no cover - a maintenance command
    for arg in sys.argv[1:]:
        print(f"{arg}: {'updated' if update_file(arg) else 'up to date'}")
