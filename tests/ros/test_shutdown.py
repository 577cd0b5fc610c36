"""SIGINT/SIGTERM: every node (and the launcher) ends within 2 s, the bag stays readable.

Runs are made long (paced, low real-time factor; or CPU-bound) so that the signal
arrives mid-run, once the logger has flushed a chunk to disk.
"""

from __future__ import annotations

import signal
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from psmeid_ros.bag import read_run, verify_crcs
from psmeid_ros.errors import BagError
from tests.ros.conftest import PARAMS, Node, bag_has_samples, domain_processes, wait_until

BASE = ["--params-file", str(PARAMS)]
#: The bound for a node to exit after SIGINT/SIGTERM (README, "Guarantees"), s.
EXIT_BOUND_S = 2.0


@pytest.mark.parametrize(
    ("signum", "plant_args"),
    [
        (signal.SIGINT, ["-p", "mode:=paced", "-p", "real_time_factor:=0.002"]),
        (signal.SIGTERM, ["-p", "mode:=paced", "-p", "real_time_factor:=0.002"]),
        # CPU-bound: paced far faster than possible, a long run
        (signal.SIGTERM, ["-p", "mode:=paced", "-p", "real_time_factor:=5.0", "-p", "t_end:=2.0"]),
    ],
    ids=["SIGINT", "SIGTERM", "SIGTERM-busy"],
)
def test_nodes_exit_within_bound_and_bag_stays_readable(
    ros_env: dict[str, str],
    start_node: Callable[..., Node],
    tmp_path: Path,
    signum: int,
    plant_args: list[str],
) -> None:
    bag = tmp_path / "cut"
    extra = [a for a in plant_args if "t_end" in a]
    t_end = ["-p", extra[0]] if extra else []
    nodes = [
        start_node("logger", [*BASE, *t_end, "-p", f"bag_path:={bag}"], ros_env),
        start_node("trigger", [*BASE, *t_end], ros_env),
        start_node("plant", [*BASE, *plant_args], ros_env),
    ]
    wait_until(bag_has_samples(bag), 60, "plant samples in a chunk on disk")
    assert all(n.proc.poll() is None for n in nodes), "the run ended before the signal"
    for n in nodes:
        n.proc.send_signal(signum)
    for n in nodes:
        try:
            code = n.proc.wait(timeout=EXIT_BOUND_S)
        except subprocess.TimeoutExpired:
            pytest.fail(f"{n.name} did not exit within {EXIT_BOUND_S} s of {signum!r}")
        assert code == 0, (n.name, n.stderr)
        assert "Traceback" not in n.stderr
    logs = "\n".join(f"--- {n.name}\n{n.stderr}" for n in nodes)
    try:
        run = read_run(bag)
    except BagError as exc:  # keep the evidence
        meta = (bag / "metadata.yaml").read_text() if (bag / "metadata.yaml").is_file() else "-"
        pytest.fail(f"{exc}\n{logs}\n--- metadata.yaml\n{meta}")
    assert verify_crcs(bag) == sum(run.topic_counts.values()), logs
    assert run.n_samples > 0
    np.testing.assert_array_equal(run.sample_index, np.arange(run.n_samples))
    assert not run.complete  # cut short, and says so


@pytest.mark.parametrize("in_process", [False, True], ids=["processes", "in-process"])
def test_launcher_stops_its_nodes_on_sigterm(
    ros_env: dict[str, str], tmp_path: Path, in_process: bool
) -> None:
    bag = tmp_path / "launched"
    cmd = [sys.executable, "-m", "psmeid_ros.cli", "run", "--params", str(PARAMS)]
    cmd += ["--out", str(bag), "--mode", "paced", "--real-time-factor", "0.002"]
    cmd += ["--domain-id", "env"]  # the test's domain, where it counts the processes
    cmd += ["--in-process"] if in_process else ["--processes"]
    proc = subprocess.Popen(cmd, env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        wait_until(bag_has_samples(bag), 60, "plant samples in a chunk on disk")
        # the launcher, plus three node processes; in one process, the launcher and the
        # logger's bag writer process (bag_writer: auto)
        assert len(domain_processes(ros_env["ROS_DOMAIN_ID"])) == (2 if in_process else 4)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=EXIT_BOUND_S + 1.0)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130
    assert b"interrupted; bag closed at" in err
    assert domain_processes(ros_env["ROS_DOMAIN_ID"]) == []  # no orphans
    run = read_run(bag)
    assert run.n_samples > 0 and not run.complete
    assert verify_crcs(bag) == sum(run.topic_counts.values())
