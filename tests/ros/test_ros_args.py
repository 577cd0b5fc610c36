"""``--ros-args --log-level`` reaches the nodes as rcl takes it (real nodes, both layouts):
a per-node level silences that node's info lines and leaves the others'; and
``--params-file`` is the file the run reads."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from tests.ros.conftest import PARAMS, psmeid


def _info(text: str, node: str) -> int:
    return len(re.findall(rf"\[INFO\] \[[0-9.]+\] \[{node}\]", text))


@pytest.mark.parametrize("layout", ["--processes", "--in-process"])
def test_a_per_node_log_level_reaches_that_node_only(tmp_path: Path, ros_env, layout: str):
    base = ["run", "--out", str(tmp_path / "bag"), "--set", "t_end=0.002", layout, "--verbose"]
    rosargs = ["--ros-args", "--params-file", str(PARAMS), "--log-level", "info"]
    proc = psmeid([*base, *rosargs, "--log-level", "psmeid_trigger:=error"], ros_env, timeout=400)
    assert proc.returncode == 0, proc.stderr
    assert _info(proc.stderr, "psmeid_trigger") == 0, proc.stderr
    assert _info(proc.stderr, "psmeid_plant") >= 2 and _info(proc.stderr, "psmeid_logger") >= 2
    again = psmeid(
        [*base, "--overwrite", *rosargs], ros_env, timeout=400
    )  # the same run without it
    assert again.returncode == 0, again.stderr
    assert _info(again.stderr, "psmeid_trigger") >= 1, again.stderr
