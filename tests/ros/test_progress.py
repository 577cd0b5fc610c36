"""Progress on a terminal only (real nodes): a one-process paced run under a pty prints
sim time, samples and the achieved real-time factor at most twice a second, and a line
before the bag read; the same run into a pipe prints none of them, and ``--json`` is the
same object either way."""

from __future__ import annotations

import os
import pty
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.ros.conftest import PARAMS

ARGS = ["--damper", "psmeid", "--mode", "paced", "--real-time-factor", "0.02"]
ARGS += ["--set", "t_end=0.05", "--params", str(PARAMS)]
LINE = re.compile(
    r"psmeid: sim (\d+\.\d{4}) s of 0\.0500 s, (\d+) of 5001 samples"
    r"(, achieved real-time factor \d+\.\d{4})?$"
)
#: The same line of the process-per-node run (t_end 0.06 s).
LONG_LINE = re.compile(r"psmeid: sim (\d+\.\d{4}) s of 0\.0600 s, (\d+) of 6001 samples")


def _run_on_pty(argv: list[str], env: dict[str, str]) -> tuple[int, str, list[float]]:
    """(exit status, what reached the terminal (stderr), when each progress line came)."""
    master, slave = pty.openpty()
    proc = subprocess.Popen(
        argv, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=slave
    )
    os.close(slave)
    data, stamps = b"", []
    deadline = time.monotonic() + 400
    while time.monotonic() < deadline:
        try:
            chunk = os.read(master, 4096)
        except OSError:  # the child closed the terminal
            break
        if not chunk:
            break
        stamps += [time.monotonic()] * chunk.count(b"psmeid: sim ")
        data += chunk
    os.close(master)
    return proc.wait(timeout=60), data.decode(errors="replace").replace("\r\n", "\n"), stamps


def test_progress_on_a_terminal_and_none_into_a_pipe(tmp_path: Path, ros_env):
    cli = [sys.executable, "-m", "psmeid_ros.cli", "run"]
    code, text, stamps = _run_on_pty([*cli, *ARGS, "--out", str(tmp_path / "tty")], ros_env)
    assert code == 0, text
    lines = [ln for ln in text.splitlines() if ln.startswith("psmeid: sim ")]
    assert len(lines) >= 2, text
    samples = []
    for ln in lines:
        m = LINE.match(ln)
        assert m, ln
        samples.append(int(m.group(2)))
        assert float(m.group(1)) == round((int(m.group(2)) - 1) * 1e-5, 4) or int(m.group(2)) == 0
    assert samples == sorted(samples) and len(set(samples)) == len(samples)
    assert any(LINE.match(ln).group(3) for ln in lines)  # type: ignore[union-attr]
    assert "psmeid: reading and checking the bag (" in text
    # at most 2 lines a second: the lines' own count over the time they spanned (+1 line)
    if len(stamps) > 2:
        assert len(stamps) - 1 <= 2 * (stamps[-1] - stamps[0]) + 1
    piped = subprocess.run(
        [*cli, *ARGS, "--out", str(tmp_path / "pipe"), "--json"],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=400,
        check=False,
    )
    assert piped.returncode == 0, piped.stderr
    assert "psmeid: sim " not in piped.stderr and "reading and checking" not in piped.stderr
    assert "psmeid: sim " not in piped.stdout and piped.stdout.lstrip().startswith("{")


@pytest.mark.parametrize(
    "remap", [[], ["--ros-args", "-r", "/clock:=/psmeid/sim_clock"]], ids=["clock", "remapped"]
)
def test_progress_of_a_run_with_a_process_per_node_follows_its_clock(
    remap: list[str], tmp_path: Path, ros_env
):
    """A process per node: the progress comes from the run's /clock (best effort: its
    reader in the launcher matched the plant's writer up to 3 s into the run here, in half
    of the runs, so the run is paced to last 6 s of wall time, whatever the machine's
    speed), remapped as the nodes' is."""
    cli = [sys.executable, "-m", "psmeid_ros.cli", "run", "--processes", "--mode", "paced"]
    cli += ["--real-time-factor", "0.01"]
    argv = [*cli, "--damper", "psmeid", "--set", "t_end=0.06", "--params", str(PARAMS)]
    code, text, _ = _run_on_pty([*argv, "--out", str(tmp_path / "tty"), *remap], ros_env)
    assert code == 0, text
    lines = [ln for ln in text.splitlines() if ln.startswith("psmeid: sim ")]
    assert lines, text
    samples = [int(LONG_LINE.match(ln).group(2)) for ln in lines]  # type: ignore[union-attr]
    assert samples == sorted(samples) and 0 < samples[-1] <= 6001
