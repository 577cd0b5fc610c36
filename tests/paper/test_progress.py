"""Long offline jobs name their phases on a terminal, and print nothing extra off one."""

from __future__ import annotations

import io
import os
import pty
import re
import subprocess
import sys

from psmeid_ros.analysis.progress import Phases

from .conftest import ROOT


def _on_a_terminal(*args: str) -> tuple[int, str, str]:
    """Run ``psmeid ARGS`` with stderr on a pseudo-terminal; (status, stdout, stderr)."""
    master, slave = pty.openpty()
    proc = subprocess.Popen(
        [sys.executable, "-m", "psmeid_ros.cli", *args],
        stdout=subprocess.PIPE,
        stderr=slave,
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    os.close(slave)
    err = b""
    while True:
        try:
            chunk = os.read(master, 65536)
        except OSError:  # the child closed the terminal
            break
        if not chunk:
            break
        err += chunk
    out = proc.stdout.read().decode() if proc.stdout else ""
    rc = proc.wait(timeout=180)
    os.close(master)
    return rc, out, err.decode(errors="replace").replace("\r", "\n")


def test_phases_print_a_start_and_an_end_line_each():
    buf = io.StringIO()
    phases = Phases("psmeid x", 2, progress=True, stream=buf)
    with phases("first"):
        pass
    with phases("second"):
        pass
    lines = buf.getvalue().splitlines()
    assert lines[0] == "psmeid x: [1/2] first ..."
    assert re.fullmatch(r"psmeid x: \[1/2\] first: done in \d+\.\d s", lines[1])
    assert lines[2] == "psmeid x: [2/2] second ..."
    assert len(lines) == 4


def test_disabled_phases_print_nothing():
    buf = io.StringIO()
    with Phases("psmeid x", 1, progress=False, stream=buf)("only"):
        pass
    assert buf.getvalue() == ""


def test_sweep_names_its_phases_on_a_terminal_and_not_in_a_pipe(tmp_path):
    args = ["sweep", "--param", "x_d", "--values", "0.2", "--damper", "psmeid"]
    rc, out, err = _on_a_terminal(*args, "--out", str(tmp_path / "tty"))
    assert rc == 0, err
    for phase in (
        "[1/3] 1 runs of x_d (and their no-damper runs)",
        "[2/3] x_d.csv",
        "[3/3] x_d.png",
    ):
        assert f"psmeid sweep: {phase} ...\n" in err, err
        assert re.search(rf"psmeid sweep: {re.escape(phase)}: done in \d+\.\d s\n", err), err
    assert "psmeid sweep:" not in out  # the phases never reach stdout
    piped = subprocess.run(
        [sys.executable, "-m", "psmeid_ros.cli", *args, "--out", str(tmp_path / "pipe")],
        capture_output=True,
        text=True,
        cwd=ROOT,
        check=False,
        timeout=180,
    )
    assert piped.returncode == 0, piped.stderr
    assert piped.stderr == ""
    # the same report either way, apart from the wall time and the directory
    norm = re.compile(r"\d+\.\d s for|/(tty|pipe)/")
    assert norm.sub("", piped.stdout) == norm.sub("", out)
