"""The bag's writer failing under ``psmeid run``.

Real runs through the entry point, on the test's private domain:

- the bag-writer child of a one-process run killed with SIGKILL mid-run: exit 3, one
  ``psmeid:`` line naming the kill and what the bag covers, the bag closed and readable
  (mcap's reader with CRCs, ``psmeid bag info``) as far as the child had written it;
- the logger process of a three-process run killed with SIGKILL mid-run: exit 3, one
  line saying what the bag covers, the bag sealed in place by the launcher;
- a full disk while the logger writes (a real one: a small tmpfs mounted in a user and
  mount namespace of the run's own), in one process and in three: one line ``disk full
  while writing bag ...; ... covers ...``, exit 3, no McapError line, the bag closed and
  readable up to there.

A one-process run failing on foreign traffic prints one line too, none of the nodes' own
``[ERROR]``/``[WARN]`` lines: ``test_concurrency.py::test_junk_release_commands_fail_the_run``.

Each failed run's stderr holds its domain line (every run prints it) and exactly one more.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from psmeid_ros.interfaces.topics import SAMPLE
from tests.bag.conftest import on_small_disk, small_disk_available
from tests.reliability.conftest import (
    CASE_S,
    RUN,
    descendants,
    one_line,
    raw_messages,
)
from tests.ros.conftest import bag_has_samples, wait_until
from tests.test_doc_outputs import fenced, shape

PACED = ["--mode", "paced", "--real-time-factor", "0.002"]
#: docs/reliability.md's line of a three-process run whose logger was killed.
KILLED_LOGGER_DOC = (
    "psmeid: error: psmeid_logger ended before the run was complete (killed by SIGKILL); the "
    "bag '.../bag' covers 0.000-2.660 ms of 0-10.000 ms (267 of 1001 samples), last sample "
    "RUNNING"
)
#: The first line of docs/reliability.md's full-disk block (a three-process run).
FULL_DISK_DOC = (
    "psmeid: error: psmeid_logger ended before the run was complete (exit status 1); "
    "psmeid_logger: fault: disk full while writing bag '.../bag': No space left on device; "
    "the bag is closed with the 15664 message(s) written; the bag '.../bag' covers "
    "0.000-72.010 ms of 0-1000.000 ms (7202 of 100001 samples), last sample RUNNING"
)


def _bag_info(bag: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "psmeid_ros.cli", "bag", "info", str(bag)],
        capture_output=True,
        text=True,
        timeout=CASE_S,
        check=False,
    )


def _covered(line: str) -> int:
    """The samples a ``covers ... (n of N samples)`` line says the bag holds."""
    return int(line.rsplit("(", 1)[1].split(" of ", maxsplit=1)[0])


def _samples(raw: dict[str, list[tuple[int, bytes]]]) -> int:
    return len(raw.get(SAMPLE.name, [])) or len(raw.get("/psmeid/logger/sample", []))


def _kill_mid_run(
    env: dict[str, str], bag: Path, layout: list[str], process: str
) -> tuple[int, str, str, int]:
    """A run into ``bag`` whose one descendant with ``process`` in its command line is
    killed with SIGKILL once the bag holds samples: (pid killed, status, stdout, stderr)."""
    proc = subprocess.Popen(
        [*RUN, "--out", str(bag), "--domain-id", "env", *layout],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        wait_until(bag_has_samples(bag), 90, "the run's first samples")
        found = [
            p for p in descendants(proc.pid) if process in Path(f"/proc/{p}/cmdline").read_text()
        ]
        assert len(found) == 1, found
        subprocess.run(["kill", "-KILL", str(found[0])], check=True)
        out, err = proc.communicate(timeout=CASE_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return found[0], proc.returncode, out, err


def _sealed_as_said(bag: Path, line: str) -> None:
    """The bag is closed (the mcap reader checks every CRC), holds the samples the line
    says it covers, and ``psmeid bag info`` calls it intact."""
    assert _samples(raw_messages(bag)) == _covered(line) > 0
    info = _bag_info(bag)
    assert info.returncode == 0 and "state:     intact" in info.stdout, info.stdout


def test_a_killed_bag_writer_is_one_line_and_exit_3(
    ros_env: dict[str, str], tmp_path: Path
) -> None:
    bag = tmp_path / "bag"
    layout = ["--in-process", "--set", "t_end=2"]
    pid, code, out, err = _kill_mid_run(ros_env, bag, layout, "psmeid_ros.bag.writer_process")
    assert code == 3, err
    line = one_line(err)
    assert line.startswith("psmeid: error: psmeid_logger stopped the run"), line
    assert f"bag writer process (pid {pid})" in line and "killed by SIGKILL" in line
    assert "covers" in line, line
    assert out == ""
    _sealed_as_said(bag, line)
    print(f"\nwriter killed: {line[:240]}")


def test_a_killed_logger_process_leaves_its_bag_sealed(
    ros_env: dict[str, str], tmp_path: Path
) -> None:
    """The logger of a three-process run killed with SIGKILL mid-run cannot close its bag:
    the launcher seals it in place, and the run's one line says what it covers."""
    bag = tmp_path / "bag"
    _, code, out, err = _kill_mid_run(ros_env, bag, ["--processes", *PACED], "logger_node")
    assert code == 3, err
    line = one_line(err)
    assert line.startswith(
        "psmeid: error: psmeid_logger ended before the run was complete (killed by SIGKILL)"
    ), line
    assert "covers" in line and "bag repair" not in line, line
    assert shape(fenced("docs/reliability.md", KILLED_LOGGER_DOC)[0]).fullmatch(line), line
    assert out == ""
    _sealed_as_said(bag, line)
    print(f"\nlogger killed: {line[:240]}")


@pytest.mark.parametrize("layout", ["--in-process", "--processes"])
def test_a_full_disk_under_run_is_one_line(
    layout: str, ros_env: dict[str, str], tmp_path: Path
) -> None:
    if not small_disk_available():
        pytest.skip("no user/mount namespace here to mount a small tmpfs in")
    mount, copy = tmp_path / "mnt", tmp_path / "copy"
    run = " ".join(
        f"'{a}'"
        for a in [*RUN, "--out", f"{mount}/bag", "--domain-id", "env", layout, "--set", "t_end=1"]
    )
    # the run, then its bag copied out of the tmpfs (gone with the namespace)
    script = f"{run}; code=$?; cp -r '{mount}/bag' '{copy}'; exit $code"
    proc = subprocess.run(
        on_small_disk(mount, "2m", script),
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=CASE_S,
        check=False,
    )
    assert proc.returncode == 3, proc.stderr[-3000:]
    assert "McapError" not in proc.stderr
    line = one_line(proc.stderr)
    assert "disk full while writing bag" in line and "No space left on device" in line, line
    assert f"the bag '{mount}/bag' covers" in line, line
    _sealed_as_said(copy, line)
    if layout == "--processes":  # the line docs/reliability.md shows
        doc_line = fenced("docs/reliability.md", FULL_DISK_DOC)[0]
        assert shape(doc_line).fullmatch(line), (doc_line, line)
    print(f"\nfull disk {layout}: {line[:260]}")
