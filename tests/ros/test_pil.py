"""Processor in the loop: ``psmeid run --trigger firmware`` puts the board application
(mps2-an386 under QEMU, UART on a socket) in the trigger's place; in lockstep its bag equals
the Python trigger's bag sample for sample, and in paced mode the node reports its latency."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from psmeid_ros.bag import read_run
from psmeid_ros.firmware.toolchain import cross_toolchain_missing
from tests.ros.conftest import PARAMS, isolated_env, psmeid


def _run(tmp: Path, name: str, *extra: str) -> tuple[dict, Path, str]:
    bag = tmp / name
    with isolated_env(tmp / f"log-{name}") as env:
        proc = psmeid(
            [
                "run",
                "--params",
                str(PARAMS),
                "--damper",
                "psmeid",
                "--out",
                str(bag),
                "--json",
                *extra,
            ],
            env,
            timeout=300,
        )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout), bag, proc.stderr


def _equal(a: object, b: object) -> bool:
    if isinstance(a, np.ndarray):
        return bool(np.array_equal(a, b))
    if dataclasses.is_dataclass(a):
        return all(_equal(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a))
    if isinstance(a, list):
        return len(a) == len(b) and all(_equal(x, y) for x, y in zip(a, b, strict=True))
    return a == b


@pytest.mark.parametrize(
    ("board", "layout"),
    [("mps2-an386", ["--in-process"]), ("mps2-an385", [])],
    ids=["cortex-m4f-in-process", "cortex-m3-processes"],
)
def test_pil_lockstep_bag_equals_python_trigger_bag(
    tmp_path: Path, board: str, layout: list[str]
) -> None:
    missing = cross_toolchain_missing()
    if missing:
        pytest.skip(f"Cortex-M toolchain {missing}")
    rep_py, bag_py, _ = _run(tmp_path, "python", *layout)
    rep_fw, bag_fw, _ = _run(
        tmp_path, "firmware", *layout, "--trigger", "firmware", "--set", f"firmware_board={board}"
    )
    py, fw = read_run(bag_py), read_run(bag_fw)
    assert len(fw.releases) == 1 and fw.status is not None
    # /clock is best effort (keep last 1, as ROS has it): between two separate processes
    # the logger may miss a different few in any two runs, so it is not part of "equal"
    for f in dataclasses.fields(py):
        if f.name in ("path", "custom_data", "clock_ns", "topic_counts"):
            continue
        assert _equal(getattr(py, f.name), getattr(fw, f.name)), f.name
    counts = {t: n for t, n in py.topic_counts.items() if t != "/clock"}
    assert counts == {t: n for t, n in fw.topic_counts.items() if t != "/clock"}
    assert counts["/psmeid/trigger/status"] == counts["/psmeid/plant/sample"] == 1001
    for key in (
        "samples_published",
        "samples_recorded",
        "detection_time_s",
        "release_command_time_s",
        "release_applied_time_s",
    ):
        assert rep_py[key] == rep_fw[key], key


def test_pil_paced_reports_latency(tmp_path: Path) -> None:
    missing = cross_toolchain_missing()
    if missing:
        pytest.skip(f"Cortex-M toolchain {missing}")
    rep, bag, err = _run(
        tmp_path,
        "paced",
        "--in-process",
        "--trigger",
        "firmware",
        "--mode",
        "paced",
        "--real-time-factor",
        "0.05",
        "--verbose",
    )
    assert len(read_run(bag).releases) == 1
    line = next(ln for ln in err.splitlines() if "backend firmware:" in ln)
    assert "step latency mean" in line and "p99" in line
    slack_min = float(line.split("board deadline slack min ")[1].split()[0])
    assert 0 < slack_min < 10.0  # us of the 10 us sample period
    assert rep["samples_recorded"] == rep["samples_published"]
