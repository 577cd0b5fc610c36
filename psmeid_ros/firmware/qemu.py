"""Running the board application under qemu-system-arm.

:func:`run_table` hands the board a job of streams (firmware/board/job.h) through QEMU's
generic loader and returns what it wrote: one out record per sample (the full trigger state
after the step and the deadline slack). Runs are deterministic: ``-icount shift=S,sleep=off``
makes every guest instruction take 2**S ns of virtual time, so the 25 MHz timer and the
watchdog see an exact instruction clock (:func:`core_clock_hz`: 1e9 / 2**S instructions/s).
"""

from __future__ import annotations

import subprocess
import tempfile
from collections.abc import Sequence
from pathlib import Path

from psmeid_ros.errors import FirmwareError, ParameterError
from psmeid_ros.firmware.job import JOB_BASE, OutTable, Segment, read_out, write_job
from psmeid_ros.firmware.toolchain import BOARDS, build

__all__ = [
    "DEFAULT_ICOUNT_SHIFT",
    "PCLK_HZ",
    "SAMPLE_RATE_HZ",
    "core_clock_hz",
    "qemu_command",
    "run_table",
    "timer_reload",
]

#: The FPGA images' peripheral clock (timer, watchdog, UART), Hz.
PCLK_HZ = 25_000_000
#: The sample rate the budget is stated for, Hz.
SAMPLE_RATE_HZ = 100_000
#: 2**5 ns per instruction: a 31.25 MHz core at one instruction per cycle (the real AN385/
#: AN386 FPGA images clock their cores at 25 MHz; 2**S ns steps offer 31.25 or 15.6 MHz).
DEFAULT_ICOUNT_SHIFT = 5
QEMU_TIMEOUT_S = 120.0


def core_clock_hz(shift: int) -> float:
    """Instructions per second of virtual time at ``-icount shift``."""
    return 1e9 / 2**shift


def timer_reload(rate_hz: float) -> int:
    """CMSDK timer RELOAD for a sample rate (period = RELOAD + 1 cycles of 25 MHz)."""
    if not 1.0 <= rate_hz <= PCLK_HZ / 32:
        raise ParameterError("rate", rate_hz, f"a sample rate in [1, {PCLK_HZ / 32:g}] Hz")
    return round(PCLK_HZ / rate_hz) - 1


def qemu_command(
    board: str, elf: Path, job: Path, *, icount_shift: int | None, extra: Sequence[str] = ()
) -> list[str]:
    """The qemu-system-arm command line for a job (semihosting on, no display)."""
    if board not in BOARDS:
        raise ParameterError("board", board, "one of " + ", ".join(BOARDS))
    cmd = [
        "qemu-system-arm",
        "-M",
        board,
        "-display",
        "none",
        "-monitor",
        "none",
        "-semihosting-config",
        "enable=on,target=native",
        "-kernel",
        str(elf),
        "-device",
        f"loader,file={job},addr={JOB_BASE:#x},force-raw=on",
    ]
    if icount_shift is not None:
        cmd += ["-icount", f"shift={icount_shift},sleep=off"]
    return cmd + list(extra)


def run_table(
    segments: Sequence[Segment],
    *,
    board: str = "mps2-an385",
    rate_hz: float = SAMPLE_RATE_HZ,
    icount_shift: int = DEFAULT_ICOUNT_SHIFT,
    inject: str = "none",
    inject_at: int = 0,
    extra: Sequence[str] = (),
    workdir: str | Path | None = None,
) -> tuple[int, OutTable]:
    """Run streams on the board, one sample per timer tick; returns (exit status, out table).

    Exit status: 0 all samples done, 3 fail-safe (deadline), 70 CPU fault, 71 watchdog,
    2 bad job.

    Raises:
        FirmwareError: build failed, QEMU missing or hung, or no out table written.
    """
    elf = build(board)
    reload = timer_reload(rate_hz)
    with tempfile.TemporaryDirectory(prefix="psmeid-board-", dir=workdir) as tmp:
        job = write_job(
            Path(tmp) / "job.bin",
            segments,
            timer_reload=reload,
            wdog_load=4 * (reload + 1),
            inject=inject,
            inject_at=inject_at,
        )
        cmd = qemu_command(board, elf, job, icount_shift=icount_shift, extra=extra)
        cmd[cmd.index("-monitor") : cmd.index("-monitor")] = ["-serial", "none"]
        proc = _run(cmd, Path(tmp))
        if proc.returncode not in (0, 3, 70, 71):
            raise FirmwareError(
                f"board {board}: QEMU exit status {proc.returncode}: {proc.stderr.strip()[-500:]}"
            )
        return proc.returncode, read_out(Path(tmp) / "out.bin")


def _run(cmd: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    try:
        return subprocess.run(
            cmd, cwd=cwd, capture_output=True, text=True, check=False, timeout=QEMU_TIMEOUT_S
        )
    except FileNotFoundError as exc:
        raise FirmwareError(f"cannot run {cmd[0]}: not installed") from exc
    except subprocess.TimeoutExpired as exc:
        raise FirmwareError(f"{cmd[0]} did not finish within {QEMU_TIMEOUT_S:.0f} s") from exc
