"""The launcher's stop of the nodes left at the end of a run (``_stop_all``), on real
child processes: SIGINT, then SIGKILL after the grace. A process killed after it said its
work was over (``DONE_PREFIX``, as every node process does before the middleware's
teardown) is no hung node: it is listed apart, with the exit code it gave."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

from psmeid_ros.ros.launch import DONE_PREFIX, _stop_all, declared_code

# ignores SIGINT (a teardown blocked in the middleware), optionally after its done line
CHILD = """
import signal, sys, time
signal.signal(signal.SIGINT, signal.SIG_IGN)
if sys.argv[1] != "-":
    print(sys.argv[1], flush=True)
print("ready", file=sys.stderr, flush=True)
time.sleep(60)
"""


def _start(out: Path, name: str, line: str) -> subprocess.Popen[bytes]:
    with (out / f"{name}.out").open("wb") as f:
        proc = subprocess.Popen(
            [sys.executable, "-c", CHILD, line], stdout=f, stderr=subprocess.PIPE
        )
    assert proc.stderr is not None
    assert proc.stderr.readline() == b"ready\n"
    return proc


def test_a_node_killed_after_its_done_line_is_cut_not_hung(tmp_path: Path) -> None:
    procs = {
        "done_node": _start(tmp_path, "done_node", f"{DONE_PREFIX}3"),
        "hung_node": _start(tmp_path, "hung_node", "-"),
        "other_line": _start(tmp_path, "other_line", "PSMEID_STOPPED_BY_SIGNAL 2"),
    }
    t0 = time.monotonic()
    killed, cut = _stop_all(procs, 0.5, tmp_path)
    assert time.monotonic() - t0 < 30  # a bound against hangs, not a speed assertion
    assert cut == {"done_node": 3}
    assert sorted(killed) == ["hung_node", "other_line"]
    assert all(p.returncode == -9 for p in procs.values())


def test_declared_code_reads_the_last_done_line(tmp_path: Path) -> None:
    (tmp_path / "a.out").write_text(f"x\n{DONE_PREFIX}0\n{DONE_PREFIX}2\n")
    (tmp_path / "b.out").write_text(f"{DONE_PREFIX}not-a-number\n")
    assert declared_code(tmp_path, "a") == 2
    assert declared_code(tmp_path, "b") is None
    assert declared_code(tmp_path, "missing") is None
