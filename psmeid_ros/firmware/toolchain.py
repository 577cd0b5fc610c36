"""Building the trigger firmware (``firmware/``) and inspecting what was built.

:func:`build` runs ``make -C firmware`` for the host shared library (gcc) or a board image
(arm-none-eabi-gcc); :func:`code_size` and :func:`symbols` read the ELF with binutils.
The build dir is ``build/firmware`` of the checkout (gitignored), or ``$PSMEID_FIRMWARE_BUILD``.
"""

from __future__ import annotations

import fcntl
import os
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

from psmeid_ros.errors import FirmwareError, ParameterError

__all__ = [
    "BOARDS",
    "FIRMWARE_DIR",
    "CodeSize",
    "build",
    "build_dir",
    "code_size",
    "cross_toolchain_missing",
    "install_toolchain",
    "symbols",
]

REPO_ROOT = Path(__file__).resolve().parents[2]
FIRMWARE_DIR = REPO_ROOT / "firmware"
INSTALL_SCRIPT = REPO_ROOT / "tools" / "install_firmware_toolchain.sh"

#: QEMU machine -> CPU it emulates (both: flash at 0x0, RAM at 0x20000000; board/mps2.ld).
BOARDS: dict[str, str] = {
    "mps2-an385": "Cortex-M3, no FPU (soft-float ABI)",
    "mps2-an386": "Cortex-M4F, single-precision FPU (hard-float ABI)",
}
#: The keys ``psmeid firmware measure --json`` uses per board.
CORE_NAMES = {"mps2-an385": "cortex-m3", "mps2-an386": "cortex-m4f"}

_TARGET_FILES = {
    "host": ("host", Path("host") / "libtrigger.so"),
    "mps2-an385": ("an385", Path("mps2-an385") / "trigger.elf"),
    "mps2-an386": ("an386", Path("mps2-an386") / "trigger.elf"),
}


def build_dir(path: str | Path | None = None) -> Path:
    """The build directory: ``path``, else ``$PSMEID_FIRMWARE_BUILD``, else build/firmware."""
    if path is not None:
        return Path(path).resolve()
    env = os.environ.get("PSMEID_FIRMWARE_BUILD")
    return Path(env).resolve() if env else REPO_ROOT / "build" / "firmware"


def install_toolchain() -> str:
    """Run tools/install_firmware_toolchain.sh (no-op when present); returns what it printed.

    Raises:
        FirmwareError: the script failed (apt-get error).
    """
    proc = subprocess.run(
        ["bash", str(INSTALL_SCRIPT)], capture_output=True, text=True, check=False, timeout=900
    )
    if proc.returncode != 0:
        raise FirmwareError(f"{INSTALL_SCRIPT.name} failed: {proc.stderr.strip()[-2000:]}")
    return (proc.stdout + proc.stderr).strip()


def cross_toolchain_missing() -> str | None:
    """None when arm-none-eabi-gcc, binutils, qemu-system-arm and make exist; else a reason."""
    missing = [
        tool
        for tool in (
            "arm-none-eabi-gcc",
            "arm-none-eabi-size",
            "arm-none-eabi-nm",
            "qemu-system-arm",
            "make",
        )
        if shutil.which(tool) is None
    ]
    return "not installed: " + ", ".join(missing) if missing else None


def build(target: str = "host", out_dir: str | Path | None = None) -> Path:
    """Build one firmware target with ``make -C firmware`` and return the file made.

    Make rebuilds only when firmware/ sources changed. Concurrent callers (parallel test
    sessions) are serialised by a lock file in the build dir.

    Args:
        target: ``host`` (gcc shared library), ``mps2-an385`` or ``mps2-an386`` (ELF images).
        out_dir: build directory (default :func:`build_dir`).

    Raises:
        ParameterError: unknown target.
        FirmwareError: no make/compiler, or the build failed (with its output).
    """
    if target not in _TARGET_FILES:
        raise ParameterError("target", target, "one of " + ", ".join(_TARGET_FILES))
    if shutil.which("make") is None:
        raise FirmwareError("cannot build the firmware: 'make' is not installed")
    bdir = build_dir(out_dir)
    bdir.mkdir(parents=True, exist_ok=True)
    make_target, rel = _TARGET_FILES[target]
    with (bdir / ".build.lock").open("w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        proc = subprocess.run(
            ["make", "-s", "-C", str(FIRMWARE_DIR), f"BUILD={bdir}", make_target],
            capture_output=True,
            text=True,
            check=False,
            timeout=300,
        )
    if proc.returncode != 0:
        raise FirmwareError(
            f"firmware build '{target}' failed:\n{(proc.stdout + proc.stderr).strip()[-4000:]}"
        )
    return bdir / rel


def symbols(elf: Path) -> dict[str, tuple[int, int, str]]:
    """Defined symbols of an ELF: name -> (address without the Thumb bit, size, nm type)."""
    out = subprocess.run(
        ["arm-none-eabi-nm", "-S", "--defined-only", str(elf)],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    syms: dict[str, tuple[int, int, str]] = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 4:
            syms[parts[3]] = (int(parts[0], 16) & ~1, int(parts[1], 16), parts[2])
    return syms


@dataclass(frozen=True)
class CodeSize:
    """arm-none-eabi-size (Berkeley) of the trigger object and of the whole image, bytes."""

    board: str
    trigger_text: int
    trigger_step_bytes: int
    image_text: int
    image_data: int
    image_bss: int


def _berkeley(path: Path) -> tuple[int, int, int]:
    out = subprocess.run(
        ["arm-none-eabi-size", str(path)], capture_output=True, text=True, check=True
    ).stdout.splitlines()
    text, data, bss = (int(x) for x in out[1].split()[:3])
    return text, data, bss


def code_size(board: str = "mps2-an385", out_dir: str | Path | None = None) -> CodeSize:
    """Sizes of the cross build for ``board`` (builds it if needed)."""
    elf = build(board, out_dir)
    image = _berkeley(elf)
    return CodeSize(
        board=board,
        trigger_text=_berkeley(elf.with_name("trigger.o"))[0],
        trigger_step_bytes=symbols(elf)["trigger_step"][1],
        image_text=image[0],
        image_data=image[1],
        image_bss=image[2],
    )
