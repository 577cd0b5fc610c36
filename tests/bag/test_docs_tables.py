"""README's and docs/ros.md's parameter tables are the code's tables."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import pytest

from psmeid_ros.interfaces.docs import generated_blocks, node_table
from psmeid_ros.params.run_config import load_plant_params
from psmeid_ros.params.table import AUTO_PACED_BATCH, NODE_PARAMS, PHYSICS_SPECS

REPO = Path(__file__).resolve().parents[2]
README = (REPO / "README.md").read_text()


def test_docs_ros_node_tables_are_generated_from_the_node_tables() -> None:
    blocks = generated_blocks((REPO / "docs" / "ros.md").read_text())
    assert set(blocks) == set(NODE_PARAMS)
    for node, text in blocks.items():
        assert text == node_table(node), (
            f"run: python -m psmeid_ros.interfaces.docs docs/ros.md ({node})"
        )


def _row(first_cell: str) -> str:
    (line,) = [ln for ln in README.splitlines() if ln.startswith(f"| {first_cell} |")]
    return line


def test_readme_node_rows_list_every_node_key() -> None:
    every = {k for table in NODE_PARAMS.values() for k in table}
    for node, table in NODE_PARAMS.items():
        named = set(re.findall(r"`(\w+)`", _row(f"`{node}`"))) & every
        assert named == set(table), node
    # the one default README states in words
    assert f"the default: {AUTO_PACED_BATCH} when paced in one process" in _row("`psmeid_plant`")


def _physics_rows() -> list[tuple[list[str], str]]:
    start = README.index("| key | default | unit | meaning |")
    rows = []
    for line in README[start:].splitlines()[2:]:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in line.strip("|").split("|")]
        rows.append((re.findall(r"`(\w+)`", cells[0]), cells[1]))
    return rows


def _tokens(text: str) -> list[str]:
    out, depth, cur = [], 0, ""
    for ch in text:
        depth += ch == "["
        depth -= ch == "]"
        if depth == 0 and ch in ",/":
            out.append(cur.strip())
            cur = ""
        else:
            cur += ch
    return [*out, cur.strip()]


def _same(doc: str, value: Any) -> bool:
    if value is None:
        return doc == "auto"
    if isinstance(value, bool):
        return doc == str(value).lower()
    if isinstance(value, str):
        return doc == value
    if isinstance(value, tuple):
        parts = [float(x) for x in doc.strip("[]").split(",")]
        return parts == [float(v) for v in value]
    return float(doc) == pytest.approx(float(value))


def test_readme_physics_table_lists_every_key_once_with_its_default() -> None:
    # the table is "Parameters (params/paper.yaml)": the shipped file's values
    defaults = load_plant_params(REPO / "params" / "paper.yaml")
    seen: list[str] = []
    for keys, cell in _physics_rows():
        seen += keys
        tokens = _tokens(cell)
        if len(tokens) == 1:
            tokens = tokens * len(keys)
        assert len(tokens) == len(keys), (keys, cell)
        for key, token in zip(keys, tokens, strict=True):
            assert _same(token, getattr(defaults, key)), (key, token, getattr(defaults, key))
    assert sorted(seen) == sorted(PHYSICS_SPECS)
