"""``psmeid run`` as a user starts it: determinism, exposure, counts, signals, no orphans.

- Two lockstep runs of the same parameters, one as three processes and one in-process,
  record byte-identical message payloads and log times per topic (samples, statuses,
  release). ``/clock`` is best effort, but sample 0's clock waits for every reader's
  acknowledgement of sample 0, so both bags hold every clock message (before that, a
  three-process lockstep bag could lack the first ones, or all: its logger's /clock reader matched
  the plant after the short run); they equal the sample stamps. The one transport difference
  allowed: between processes Fast DDS pads a payload with zero bytes to a multiple of 4 (the
  101-byte PlantSample is recorded as 104 bytes); the CDR message itself is identical. Every
  run's report says samples published == samples recorded, and the bag's counts agree.
- Exposure: the launcher gives its node processes ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``
  by default, whatever its own environment says (checked in /proc/<pid>/environ), and
  ``SUBNET`` only with ``--discovery subnet``.
- SIGINT to the launcher mid-run: it stops its nodes, keeps the bag (closed, intact),
  exits with status 130, and leaves no descendant process (/proc scan).
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from psmeid_ros.bag import read_run
from psmeid_ros.bag.cdr import pack_clock
from psmeid_ros.bag.scan import check_mcap
from psmeid_ros.interfaces.topics import CLOCK, RELEASE, SAMPLE, STATUS
from tests.reliability.conftest import (
    alive,
    cmdline_of,
    descendants,
    env_without_discovery,
    environ_of,
    raw_messages,
)
from tests.ros.conftest import PARAMS, bag_has_samples, wait_until

NODES = ("psmeid_ros.ros.logger_node", "psmeid_ros.ros.trigger_node", "psmeid_ros.ros.plant_node")
#: the guaranteed bound for every node and the launcher after SIGINT/SIGTERM, s
EXIT_BOUND_S = 2.0
MEASURED: dict[str, Any] = {}
RUN = [sys.executable, "-m", "psmeid_ros.cli", "run", "--params", str(PARAMS)]


def _launch(args: list[str], env: dict[str, str]) -> subprocess.Popen[bytes]:
    return subprocess.Popen(
        [*RUN, *args],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )


def _node_processes(proc: subprocess.Popen[bytes], timeout: float) -> dict[str, int]:
    """module -> pid of the launcher's three node processes, once they run."""
    found: dict[str, int] = {}
    deadline = time.monotonic() + timeout
    while len(found) < len(NODES):
        if time.monotonic() > deadline or proc.poll() is not None:
            raise AssertionError(f"node processes seen: {found}")
        for pid in descendants(proc.pid):
            cmd = cmdline_of(pid)
            module = next((a for a in cmd if a in NODES), None)
            if module is not None:
                found[module] = pid
        time.sleep(0.01)
    return found


def _same_payload(x: bytes, y: bytes) -> int:
    """Assert two payloads are the same CDR message; 1 if they differ by the trailing zero
    bytes a transport adds to align a payload to 4 bytes (Fast DDS between processes: the
    101-byte PlantSample arrives as 104 bytes), else 0."""
    if x == y:
        return 0
    short, long_ = sorted((x, y), key=len)
    assert len(long_) % 4 == 0 and 0 < len(long_) - len(short) < 4, (x, y)
    assert long_[: len(short)] == short and not any(long_[len(short) :]), (x, y)
    return 1


def _discovery(pids: dict[str, int]) -> set[str | None]:
    return {environ_of(pid).get("ROS_AUTOMATIC_DISCOVERY_RANGE") for pid in pids.values()}


def test_lockstep_runs_are_byte_identical_local_and_counted(
    ros_env: dict[str, str], tmp_path: Path
) -> None:
    # the launcher's own environment says SUBNET: it must narrow discovery itself
    env = env_without_discovery(ros_env, "SUBNET")
    bag_a, bag_b = tmp_path / "processes", tmp_path / "in-process"
    proc = _launch(["--out", str(bag_a), "--json"], env)
    try:
        pids = _node_processes(proc, 60)
        discovery = _discovery(pids)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err.decode()
    assert discovery == {"LOCALHOST"}
    assert alive(set(pids.values())) == set()  # no node outlives the launcher
    report_a = json.loads(out)
    done = subprocess.run(
        [*RUN, "--in-process", "--out", str(bag_b), "--json"],
        env=env,
        capture_output=True,
        timeout=120,
        check=False,
    )
    assert done.returncode == 0, done.stderr.decode()
    report_b = json.loads(done.stdout)

    for report, bag in ((report_a, bag_a), (report_b, bag_b)):
        run = read_run(bag)
        assert report["samples_published"] == report["samples_recorded"] == run.n_samples == 1001
        assert report["messages_recorded"] == run.topic_counts
        assert run.topic_counts[STATUS.name] == 1001 and run.topic_counts[RELEASE.name] == 1
        assert run.complete and report["fault"] is None
    a, b = raw_messages(bag_a), raw_messages(bag_b)
    padded = 0
    for spec in (SAMPLE, STATUS, RELEASE):
        assert [t for t, _ in a[spec.name]] == [t for t, _ in b[spec.name]], spec.name
        for (_, x), (_, y) in zip(a[spec.name], b[spec.name], strict=True):
            padded += _same_payload(x, y)
    # log time is sim time: sample k at k * 10 us
    assert [t for t, _ in a[SAMPLE.name]] == [k * 10_000 for k in range(1001)]
    for recorded in (a, b):
        clock = [t for t, _ in recorded[CLOCK.name]]
        assert clock == [k * 100_000 for k in range(101)]  # every 10th sample's stamp
        for t, data in recorded[CLOCK.name]:
            assert data == pack_clock(t)
    MEASURED["determinism"] = {
        spec.name: len(a[spec.name]) for spec in (SAMPLE, STATUS, RELEASE, CLOCK)
    }
    MEASURED["transport_padded_payloads"] = padded
    print(f"\nbyte-identical per topic, processes vs in-process: {MEASURED['determinism']}")


def test_launcher_sigint_stops_everything_and_keeps_the_bag(
    ros_env: dict[str, str], tmp_path: Path
) -> None:
    env = env_without_discovery(ros_env, "LOCALHOST")
    bag = tmp_path / "cut"
    paced = ["--mode", "paced", "--real-time-factor", "0.002", "--processes"]
    proc = _launch(["--out", str(bag), *paced, "--discovery", "subnet"], env)
    try:
        pids = _node_processes(proc, 60)
        assert _discovery(pids) == {"SUBNET"}  # opened deliberately
        wait_until(bag_has_samples(bag), 60, "plant samples in a chunk on disk")
        tree = descendants(proc.pid)
        proc.send_signal(signal.SIGINT)
        t0 = time.monotonic()
        # within the bound: the launcher, nodes stopped and bag closed, is gone
        _, err = proc.communicate(timeout=EXIT_BOUND_S)
        exit_s = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, err.decode()
    assert b"interrupted; bag closed at" in err
    assert alive(tree) == set()  # every descendant is gone
    check_mcap(bag)  # closed: summary, footer, every CRC
    run = read_run(bag)
    assert run.n_samples > 0 and not run.complete
    assert run.sample_index.tolist() == list(range(run.n_samples))
    MEASURED["launcher_sigint_exit_s"] = round(exit_s, 2)
    print(f"\nlauncher SIGINT -> exit in {exit_s:.2f} s, {run.n_samples} samples kept")
