"""tools/install_firmware_toolchain.sh and the firmware command line."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from psmeid_ros.trigger import firmware as fw

SCRIPT = fw.INSTALL_SCRIPT


def test_script_without_apt_says_so_and_succeeds(tmp_path: Path) -> None:
    """Where neither the toolchain nor apt-get can be found, a clear line and exit 0."""
    proc = subprocess.run(
        ["/bin/bash", str(SCRIPT)],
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


def test_command_line_stream_run_measure(
    an385: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    stream = tmp_path / "swap.bin"
    assert fw.main(["stream", str(stream), "--damper", "none", "--perturb", "swap"]) == 0
    capsys.readouterr()
    assert fw.main(["run", str(stream)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[-1] == "python core: identical decisions"
    assert out[-2].startswith("summary samples=1001 ") and "state=FAULT faults=4" in out[-2]
    assert fw.main(["measure", str(stream), "--board", "mps2-an386"]) == 0
    assert "budget 1000 cycles" in capsys.readouterr().out


def test_command_line_bad_parameter_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert fw.main(["run", str(tmp_path / "x.bin"), "--debounce", "0"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "parameter 'debounce' = 0" in err
    assert fw.main(["stream", str(tmp_path / "y.bin"), "--perturb", "gremlins"]) == 2
    assert "--perturb" in capsys.readouterr().err
