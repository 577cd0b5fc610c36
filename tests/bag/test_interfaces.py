"""The interface layer is the one source: message tables equal the .msg files, the record
types carry the table's fields, the CDR layouts follow from it, and the layers import only
downwards (bag/ nothing from ros/, model/ nothing from analysis/, interfaces/ nothing above)."""

from __future__ import annotations

import ast
import dataclasses
import re
from pathlib import Path

import pytest

from psmeid_ros.interfaces.messages import (
    FLOAT_FIELDS,
    OUTPUT_NAMES,
    PLANT_SAMPLE_FIELDS,
    TRIGGER_STATUS_FIELDS,
    Field,
    cdr_body_format,
    struct_of_arrays,
)

REPO = Path(__file__).resolve().parents[2]
PKG = REPO / "psmeid_ros"


def _msg_fields(name: str) -> list[tuple[str, str, str]]:
    """(type, name, comment) of each field after the header in msg_defs/msg/<name>.msg."""
    out = []
    for line in (REPO / "msg_defs" / "msg" / f"{name}.msg").read_text().splitlines():
        code, _, comment = line.partition("#")
        m = re.match(r"^(\w+(?:/\w+)?)\s+(\w+)\s*$", code)
        if m and m.group(2) != "header":  # (a constant has '=' in its code: no match)
            out.append((m.group(1), m.group(2), comment.strip()))
    return out


@pytest.mark.parametrize(
    ("msg", "table"),
    [("PlantSample", PLANT_SAMPLE_FIELDS), ("TriggerStatus", TRIGGER_STATUS_FIELDS)],
)
def test_tables_equal_the_message_definitions(msg: str, table: tuple[Field, ...]) -> None:
    fields = _msg_fields(msg)
    assert [(t, n) for t, n, _ in fields] == [(f.msg_type, f.name) for f in table]
    for (_, name, comment), f in zip(fields, table, strict=True):
        if f.unit:  # the .msg comment starts with the same unit
            assert comment.split(",")[0].strip() == f.unit, name


def test_record_types_carry_the_tables_fields() -> None:
    from psmeid_ros.analysis.sweep import RunSeries
    from psmeid_ros.bag.reader import BagRun
    from psmeid_ros.model.simulate import SimResult
    from psmeid_ros.model.stepper import SampleOutput

    names = {f.name for f in dataclasses.fields(SampleOutput)}
    assert names == {*OUTPUT_NAMES, "switch_released", "local_error"}
    sample = {f.name for f in PLANT_SAMPLE_FIELDS}
    for record in (SimResult, RunSeries):
        have = {f.name for f in dataclasses.fields(record)}
        assert sample - {"sample_index", "plant_state"} <= have, record
    assert sample <= {f.name for f in dataclasses.fields(BagRun)}
    assert ("t", *FLOAT_FIELDS[:-1], "switch_released", "local_error") == SimResult.SERIES


def test_cdr_layouts_follow_from_the_tables() -> None:
    from psmeid_ros.bag import cdr

    # the documented byte offsets (module docstring of bag/cdr.py)
    assert cdr._PLANT.size == 101 and cdr._STATUS.size == 68
    assert cdr_body_format(PLANT_SAMPLE_FIELDS) == "Qddddddd?7xdB"
    assert cdr_body_format(TRIGGER_STATUS_FIELDS) == "QB7xdIII4xQ"
    lines = struct_of_arrays(PLANT_SAMPLE_FIELDS).splitlines()
    assert lines[0] == "uint64[] sample_index" and "float64[] wave_force  # N" in lines


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
    return out


@pytest.mark.parametrize(
    ("layer", "forbidden"),
    [
        ("bag", ("psmeid_ros.ros", "rclpy")),
        ("model", ("psmeid_ros.analysis", "psmeid_ros.ros", "psmeid_ros.bag", "rclpy")),
        (
            "interfaces",
            (
                "psmeid_ros.model",
                "psmeid_ros.bag",
                "psmeid_ros.ros",
                "psmeid_ros.analysis",
                "rclpy",
            ),
        ),
    ],
)
def test_layers_import_only_downwards(layer: str, forbidden: tuple[str, ...]) -> None:
    for path in sorted((PKG / layer).glob("*.py")):
        bad = sorted(m for m in _imports(path) if m.startswith(forbidden))
        assert not bad, (str(path.relative_to(REPO)), bad)
