"""``psmeid run`` supervises its nodes: a lost node is a failed run, the nodes follow the
launcher, and a signal ends everything within a stated bound.

- A node that ends before the run is complete (trigger SIGKILL in lockstep, plant SIGKILL
  or SIGTERM, logger SIGINT or SIGTERM) makes ``psmeid run`` exit 3 with one line naming
  the node, how it ended and how much of the run the bag holds; no table is printed.
  A killed trigger in lockstep makes the plant FAULT after its ``status_timeout``: the
  bag ends on a FAULT sample.
- SIGKILL to the launcher alone: its nodes get SIGTERM from the kernel
  (``PR_SET_PDEATHSIG``) and end, the logger closing its bag.
- SIGINT or SIGTERM to the launcher: the launcher and all its descendants are gone within
  :data:`EXIT_BOUND_S` (a bound on a fault path, not a speed benchmark).
"""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path
from typing import Any

import pytest

from psmeid_ros.bag import read_run
from psmeid_ros.bag.reader import STATE_FAULT
from psmeid_ros.bag.scan import check_mcap
from tests.reliability.conftest import alive, descendants, env_without_discovery
from tests.reliability.test_launcher import NODES, _launch, _node_processes
from tests.ros.conftest import bag_has_samples, wait_until
from tests.test_doc_outputs import fenced, shape

#: the guaranteed bound: launcher and every descendant gone after SIGINT/SIGTERM, s
EXIT_BOUND_S = 2.0
#: SIGKILL to the launcher: its nodes gone within (SIGTERM + the logger closing its bag), s
ORPHAN_BOUND_S = 5.0
#: against hangs only
BOUND = 90
MEASURED: dict[str, Any] = {}

PACED = ["--mode", "paced", "--real-time-factor", "0.002", "--processes"]  # 200 samples/s
#: lockstep, long enough that a kill lands mid-run; the plant waits 0.5 s for a status
LOCKSTEP = ["--set", "t_end=1.0", "--set", "status_timeout=0.5"]

#: the first line of docs/reliability.md's block of node-death lines
NODE_DEATH_DOC = (
    "psmeid: error: psmeid_trigger ended before the run was complete (killed by SIGKILL); "
    "psmeid_plant: fault: lockstep: no trigger status for sample 1537 within status_timeout "
    "= 0.5 s (is psmeid_trigger running?); readers of /psmeid/plant/sample: ...; the bag "
    "'.../bag' covers 0.000-15.380 ms of 0-1000.000 ms (1539 of 100001 samples), last "
    "sample FAULT"
)

CASES = {
    "trigger SIGKILL (lockstep)": ("trigger_node", signal.SIGKILL, LOCKSTEP),
    "plant SIGKILL": ("plant_node", signal.SIGKILL, PACED),
    "plant SIGTERM": ("plant_node", signal.SIGTERM, PACED),
    "logger SIGINT": ("logger_node", signal.SIGINT, PACED),
    "logger SIGTERM": ("logger_node", signal.SIGTERM, PACED),
}


def _module(short: str) -> str:
    return next(m for m in NODES if m.endswith(short))


@pytest.mark.parametrize("case", list(CASES))
def test_a_node_ending_mid_run_fails_the_run(
    ros_env: dict[str, str], tmp_path: Path, case: str
) -> None:
    short, sig, mode = CASES[case]
    env = env_without_discovery(ros_env, "LOCALHOST")
    bag = tmp_path / "bag"
    proc = _launch(["--out", str(bag), *mode], env)
    try:
        pids = _node_processes(proc, 60)
        wait_until(bag_has_samples(bag), BOUND, "plant samples in a chunk on disk")
        os.kill(pids[_module(short)], sig)
        out, err = proc.communicate(timeout=BOUND)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    text = err.decode()
    assert proc.returncode == 3, text
    assert "Traceback" not in text
    lines = [ln for ln in text.splitlines() if ln.startswith("psmeid: error:")]
    assert len(lines) == 1, text
    line = lines[0]
    node = {"trigger_node": "psmeid_trigger", "plant_node": "psmeid_plant"}.get(
        short, "psmeid_logger"
    )
    assert f"{node} ended before the run was complete (" in line, line
    how = f"killed by {sig.name}" if sig == signal.SIGKILL else "exit status 0"
    assert how in line, line
    total = 100001 if mode is LOCKSTEP else 1001
    assert f"the bag '{bag}' covers 0.000-" in line and f" of {total} samples" in line, line
    assert out == b""  # no peak table for a run that lost a node
    assert alive(set(pids.values())) == set()
    check_mcap(bag)  # the logger closed it
    run = read_run(bag)
    assert run.n_samples > 0 and not run.complete
    assert f"({run.n_samples} of {total} samples" in line
    if short == "trigger_node":
        # the docs' promise: the lockstep plant FAULTs after status_timeout
        assert int(run.plant_state[-1]) == STATE_FAULT
        assert "last sample FAULT" in line and "no trigger status for sample" in line
    # docs/reliability.md's real lines of this case, the moment's figures aside
    shown = [
        ln
        for ln in fenced("docs/reliability.md", NODE_DEATH_DOC)
        if ln.startswith(f"psmeid: error: {node} ended before the run was complete ({how}")
    ]
    assert shown or short == "logger_node", case
    for doc_line in shown:
        assert shape(doc_line).fullmatch(line), (doc_line, line)
    MEASURED[case] = line
    print(f"\n{case}: {line}")


def test_nodes_follow_a_killed_launcher(ros_env: dict[str, str], tmp_path: Path) -> None:
    env = env_without_discovery(ros_env, "LOCALHOST")
    bag = tmp_path / "orphan"
    proc = _launch(["--out", str(bag), *PACED], env)
    try:
        pids = set(_node_processes(proc, 60).values())
        wait_until(bag_has_samples(bag), BOUND, "plant samples in a chunk on disk")
        proc.kill()
        proc.wait()
        t0 = time.monotonic()
        wait_until(lambda: not alive(pids), ORPHAN_BOUND_S, "the nodes to follow their parent")
        gone_s = time.monotonic() - t0
    finally:
        for pid in alive(pids):
            os.kill(pid, signal.SIGKILL)
    check_mcap(bag)  # the logger got SIGTERM and closed its bag
    assert read_run(bag).n_samples > 0
    MEASURED["orphans_gone_s"] = round(gone_s, 2)
    print(f"\nlauncher SIGKILL: its 3 nodes gone {gone_s:.2f} s later, bag closed")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_to_the_launcher_ends_everything_within_the_bound(
    ros_env: dict[str, str], tmp_path: Path, sig: signal.Signals
) -> None:
    env = env_without_discovery(ros_env, "LOCALHOST")
    bag = tmp_path / "cut"
    proc = _launch(["--out", str(bag), *PACED, "--json"], env)
    try:
        _node_processes(proc, 60)
        wait_until(bag_has_samples(bag), BOUND, "plant samples in a chunk on disk")
        tree = descendants(proc.pid)
        proc.send_signal(sig)
        t0 = time.monotonic()
        _, err = proc.communicate(timeout=EXIT_BOUND_S + 3)
        while alive(tree) and time.monotonic() - t0 < EXIT_BOUND_S + 3:
            time.sleep(0.01)
        gone_s = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, err.decode()
    assert alive(tree) == set()
    assert gone_s <= EXIT_BOUND_S, f"everything gone only {gone_s:.2f} s after {sig.name}"
    lines = [ln for ln in err.decode().splitlines() if not ln.startswith("psmeid: ROS domain ")]
    assert "\n".join(lines).strip() == f"psmeid: interrupted; bag closed at {bag}"
    check_mcap(bag)
    MEASURED[f"launcher_{sig.name}_all_gone_s"] = round(gone_s, 2)
    print(f"\nlauncher {sig.name}: launcher and {len(tree)} descendants gone in {gone_s:.2f} s")


def test_stale_fast_dds_segments_are_cleaned(ros_env: dict[str, str], tmp_path: Path) -> None:
    """A node killed by SIGKILL leaves its shared-memory segment in /dev/shm; the cleaner
    ``psmeid run`` calls at start removes it, and never a live participant's."""
    from psmeid_ros.ros.fastdds import clean_stale_segments
    from tests.ros.conftest import PARAMS, Node

    shm = Path("/dev/shm")

    def held(pid: int) -> set[str]:
        """The participant segments' lock files (not the shared ports) a process has open:
        its own segments, whatever other processes create meanwhile."""
        names = set()
        for fd in Path(f"/proc/{pid}/fd").iterdir():
            try:
                target = fd.readlink()
            except OSError:
                continue
            name = target.name
            ours = name.startswith("fastdds_") and name.endswith("_el")
            if target.parent == shm and ours and len(name) == len("fastdds_") + 19:
                names.add(name)
        return names

    args = ["--params-file", str(PARAMS)]
    killed = Node("trigger", args, ros_env, tmp_path / "a")
    wait_until(lambda: len(held(killed.proc.pid)) >= 2, BOUND, "the node's segments")
    theirs = held(killed.proc.pid)
    live = Node("trigger", args, ros_env, tmp_path / "b")
    try:
        wait_until(lambda: len(held(live.proc.pid)) >= 2, BOUND, "the live node's segments")
        mine = held(live.proc.pid)
        assert not mine & theirs
        killed.proc.kill()
        killed.proc.wait()
        assert all((shm / n).exists() for n in theirs)  # SIGKILL left them
        removed = set(clean_stale_segments(min_age_s=0.0))
        assert {n[: -len("_el")] for n in theirs} <= removed
        assert not any((shm / n).exists() for n in theirs)
        assert all((shm / n).exists() for n in mine)  # a live participant's stay
        assert live.proc.poll() is None
    finally:
        killed.reap()
        live.reap()


def test_an_early_sigint_names_only_a_bag_that_exists(
    ros_env: dict[str, str], tmp_path: Path
) -> None:
    """SIGINT before the logger has opened its bag: the launcher must not say "bag closed
    at" a directory that does not exist (SIGINT 1.3 s in)."""
    env = env_without_discovery(ros_env, "LOCALHOST")
    bag = tmp_path / "early"
    proc = _launch(["--out", str(bag), *PACED], env)
    try:
        _node_processes(proc, 60)  # the nodes are starting; the bag does not exist yet
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=BOUND)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    line = err.decode().strip().splitlines()[-1]
    assert proc.returncode == 130, err.decode()
    if (bag / "metadata.yaml").is_file():
        assert line == f"psmeid: interrupted; bag closed at {bag}"
    else:
        assert "bag closed" not in line and line.startswith("psmeid: interrupted"), line
    print(f"\nearly SIGINT: {line}")


def test_a_plant_that_faulted_on_a_lost_trigger_leaves_the_logger_time_to_record_it() -> None:
    """The supervision rule behind the FAULT promise above (pure): once the plant has
    faulted on a lost trigger, the logger (its FAULT sample may still be behind a backlog)
    ends by itself, within END_GRACE_S; any other failure stops the rest at once."""
    from psmeid_ros.ros.launch import END_GRACE_S, _Watch

    lost = {"psmeid_trigger": -signal.SIGKILL, "psmeid_logger": None}
    w = _Watch(lockstep=True, status_timeout=0.5, linger=0.2)
    assert not w.should_stop({**lost, "psmeid_plant": None}, 0.0)  # the plant waits, faults
    assert not w.should_stop({**lost, "psmeid_plant": 3}, 1.0)
    assert not w.should_stop({**lost, "psmeid_plant": 3}, 1.0 + END_GRACE_S - 0.1)
    assert w.should_stop({**lost, "psmeid_plant": 3}, 1.0 + END_GRACE_S + 0.1)
    # the logger itself failed: nothing is left to record, stop the trigger now
    w = _Watch(lockstep=True, status_timeout=0.5, linger=0.2)
    gone = {"psmeid_trigger": None, "psmeid_logger": 1, "psmeid_plant": 3}
    assert w.should_stop(gone, 1.0)
    # a plant that finished while the trigger failed: stop the rest at once
    w = _Watch(lockstep=True, status_timeout=0.5, linger=0.2)
    assert w.should_stop({**lost, "psmeid_plant": 0}, 1.0)
