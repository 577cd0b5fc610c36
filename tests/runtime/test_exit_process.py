"""The quick end of a process whose ROS work is over (``exit_process``): the exit status is
the one given, the ``atexit`` handlers run (a firmware board's QEMU is closed by one) and
buffered output is not lost; only the interpreter's finalization is skipped."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

CHILD = textwrap.dedent(
    """
    import atexit, sys
    from pathlib import Path
    import rclpy
    from psmeid_ros.runtime.ending import exit_process

    out = Path(sys.argv[1])
    atexit.register(lambda: out.write_text("atexit ran"))
    rclpy.init()
    rclpy.shutdown()
    print("buffered line", end="")  # no newline: stays in the buffer until flushed
    exit_process(5)
    print("never")
    """
)


def test_exit_process_keeps_status_atexit_and_output(tmp_path: Path) -> None:
    marker = tmp_path / "marker"
    proc = subprocess.run(
        [sys.executable, "-c", CHILD, str(marker)],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert proc.returncode == 5, proc.stderr
    assert marker.read_text() == "atexit ran"
    assert proc.stdout == "buffered line"
