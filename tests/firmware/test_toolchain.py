"""tools/install_firmware_toolchain.sh and the firmware command line."""

from __future__ import annotations

import subprocess
from pathlib import Path

from psmeid_ros.firmware import toolchain as fw

SCRIPT = fw.INSTALL_SCRIPT


def test_script_without_apt_says_so_and_succeeds(tmp_path: Path) -> None:
    """Where neither the toolchain nor apt-get can be found, a clear line and exit 0."""
    proc = subprocess.run(
        ["/bin/bash", str(SCRIPT)],
        check=False,
        env={"PATH": str(tmp_path)},  # an empty directory: nothing to find
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 0
    assert "apt-get not available" in proc.stdout
    assert "gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm" in proc.stdout


def test_script_is_a_quiet_no_op_when_installed(cross_toolchain: None) -> None:
    proc = subprocess.run(
        ["bash", str(SCRIPT)], capture_output=True, text=True, timeout=120, check=False
    )
    assert (proc.returncode, proc.stdout, proc.stderr) == (0, "", "")
    assert fw.cross_toolchain_missing() is None
