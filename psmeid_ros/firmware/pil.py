"""Processor in the loop: the board application under QEMU deciding live samples.

:class:`PilBoard` starts qemu-system-arm with the board's UART0 on a Unix socket (QEMU
waits for the connection before the guest runs), the trigger parameters in a job image
(the board's parameter block), and ``-icount shift=5,sleep=off``: the guest's clock is its
instruction count (32 ns each, a 31.25 MHz core), and while it idles QEMU skips to the next
timer event, so the sample timer, the watchdog (4 sample periods) and the deadline check
behave exactly as in the table runs whatever the host's load. (``sleep=on``, where idle
virtual time follows the wall clock, makes QEMU's timers catch up in bursts after a host
scheduling gap: the deadline check then sees the next tick pending and goes fail-safe.)
The cost: the idle guest runs its ticks as fast as the host lets it, one host core busy. It then has
TriggerCore's API: :meth:`PilBoard.step` sends one sample frame (``'S'`` u32 tick,
u32 float32 bits), the board's timer interrupt takes it at its next tick, steps the C core
and answers (``'D'`` action, state, faults, count, k_det, k_last, value bits, slack).
The reply's fields are the board's; delay_remaining and release_free_until are derived
from them here (pure functions of the state, :func:`release_free_until_of`). Any fail-safe
frame ('F'), a closed socket or a silent board is a :class:`FirmwareError`.
"""

from __future__ import annotations

import atexit
import contextlib
import ctypes
import signal
import socket
import struct
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from psmeid_ros.errors import FirmwareError
from psmeid_ros.firmware.host import extend_tick
from psmeid_ros.firmware.job import BOARD_STATUS, SOURCE_UART, Segment, write_job
from psmeid_ros.firmware.qemu import (
    DEFAULT_ICOUNT_SHIFT,
    PCLK_HZ,
    SAMPLE_RATE_HZ,
    qemu_command,
    timer_reload,
)
from psmeid_ros.firmware.toolchain import build
from psmeid_ros.trigger.core import (
    ACTION_RELEASE,
    STATE_ARMED,
    STATE_DETECTED,
    STATE_RELEASED,
    TriggerParams,
    f32,
    release_free_until_of,
)

__all__ = ["PilBoard"]


def _die_with_parent() -> None:
    """In the QEMU child before exec: SIGKILL it when the process that started it dies
    (Linux prctl PR_SET_PDEATHSIG), so a node killed or failing on start leaves no
    emulator spinning (with sleep=off an idle guest keeps a host core busy)."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


_REPLY = struct.Struct("<cBBBIIIII")
_M32 = 0xFFFFFFFF
_CONNECT_S = 10.0
_REPLY_TIMEOUT_S = 5.0


class PilBoard:
    """The emulated board as a trigger core (``step``, ``state``, ``k_det``, ...).

    Args:
        params: trigger parameters (sent in the job's parameter block).
        board: ``mps2-an385`` or ``mps2-an386``.
        rate_hz: the board's sample timer rate (default 100 kHz).
        inject: a fault to inject at sample ``inject_at`` (tests of the fail-safe paths:
            ``overrun``, ``hang``, ``busfault``; job.INJECT).

    Raises:
        FirmwareError: build failed, QEMU did not start or the board did not say ready.
    """

    def __init__(
        self,
        params: TriggerParams,
        *,
        board: str = "mps2-an385",
        rate_hz: float = SAMPLE_RATE_HZ,
        inject: str = "none",
        inject_at: int = 0,
    ) -> None:
        self.params = params
        self.board = board
        elf = build(board)
        self._tmp = tempfile.TemporaryDirectory(prefix="psmeid-pil-")
        tmp = Path(self._tmp.name)
        reload = timer_reload(rate_hz)
        job = write_job(
            tmp / "job.bin",
            [Segment.of(params, np.zeros(0, dtype=np.uint64), np.zeros(0))],
            timer_reload=reload,
            wdog_load=4 * (reload + 1),
            source=SOURCE_UART,
            inject=inject,
            inject_at=inject_at,
        )
        path = tmp / "uart.sock"
        cmd = qemu_command(board, elf, job, icount_shift=None)
        cmd += [
            "-serial",
            f"unix:{path},server=on,wait=on",
            "-icount",
            f"shift={DEFAULT_ICOUNT_SHIFT},sleep=off",
        ]
        self._proc = subprocess.Popen(
            cmd,
            cwd=tmp,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            preexec_fn=_die_with_parent,  # noqa: PLW1509  (forked before any thread of ours)
        )
        atexit.register(self.close)
        self._sock = self._connect(path)
        self._buf = b""
        hello = self._read(4)
        if hello[:2] != b"R\x01":
            self.close()
            raise FirmwareError(f"board {board} did not report ready (got {hello!r})")
        self.state = STATE_ARMED
        self.faults = 0
        self.count = 0
        self.seen = 0
        self.value = 0.0
        self.k_last = self.k_det = self.k_release = 0
        self.last_slack_us = 0.0
        self.slack_us: list[float] = []
        self.round_trip_s: list[float] = []

    def _connect(self, path: Path) -> socket.socket:
        deadline = time.monotonic() + _CONNECT_S
        while True:
            if self._proc.poll() is not None:
                err = self._proc.stderr.read().decode(errors="replace") if self._proc.stderr else ""
                raise FirmwareError(f"QEMU exited with {self._proc.returncode}: {err.strip()}")
            try:
                s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
                s.connect(str(path))
                s.settimeout(_REPLY_TIMEOUT_S)
                return s
            except OSError:
                s.close()
                if time.monotonic() > deadline:
                    self.close()
                    raise FirmwareError(
                        f"QEMU's UART socket did not open within {_CONNECT_S} s"
                    ) from None
                time.sleep(0.02)

    def _read(self, n: int) -> bytes:
        while len(self._buf) < n:
            try:
                chunk = self._sock.recv(4096)
            except TimeoutError:
                raise FirmwareError(
                    f"board {self.board} silent for {_REPLY_TIMEOUT_S:g} s (hung?)"
                ) from None
            if not chunk:
                raise FirmwareError(f"board {self.board}: UART closed (QEMU ended)")
            self._buf += chunk
        out, self._buf = self._buf[:n], self._buf[n:]
        return out

    def step(self, k: int, x: float) -> int:
        """Send sample ``k`` (its low 32 bits) with input ``x``; the board's answer."""
        v = f32(x)
        (bits,) = struct.unpack("<I", struct.pack("<f", v))
        t0 = time.perf_counter()
        self._sock.sendall(struct.pack("<cII", b"S", k & _M32, bits))
        head = self._read(1)
        if head == b"F":
            why = self._read(3)[0]
            name = BOARD_STATUS[why] if why < len(BOARD_STATUS) else str(why)
            raise FirmwareError(f"board {self.board} went fail-safe ({name}) at sample {k}")
        if head != b"D":
            raise FirmwareError(f"board {self.board}: unexpected frame {head!r}")
        _kind, action, state, faults, count, k_det, k_last, vbits, slack = _REPLY.unpack(
            head + self._read(_REPLY.size - 1)
        )
        self.round_trip_s.append(time.perf_counter() - t0)
        before = self.state
        self.state, self.faults, self.count = state, faults, count
        if k_last != (self.k_last & _M32) or not self.seen:
            self.k_last = k
        self.seen = 1
        if before == STATE_ARMED and state in (STATE_DETECTED, STATE_RELEASED):
            self.k_det = extend_tick(k, k_det)
        if action == ACTION_RELEASE:
            self.k_release = k
        self.value = struct.unpack("<f", struct.pack("<I", vbits))[0]
        self.last_slack_us = slack * 1e6 / PCLK_HZ
        self.slack_us.append(self.last_slack_us)
        return int(action)

    @property
    def delay_remaining(self) -> int:
        """Samples left before the release while DETECTED (0 otherwise)."""
        if self.state != STATE_DETECTED:
            return 0
        return max(0, self.params.delay_samples - ((self.k_last - self.k_det) & _M32))

    def release_free_until(self) -> int:
        """As :meth:`TriggerCore.release_free_until`, from the board's state."""
        return release_free_until_of(
            self.state, self.seen, self.k_last, self.k_det, self.count, self.params
        )

    def close(self) -> int | None:
        """End the run ('E' frame), wait for QEMU; returns its exit status (idempotent)."""
        atexit.unregister(self.close)
        if getattr(self, "_sock", None) is not None:
            with contextlib.suppress(OSError):
                self._sock.sendall(b"E")
            self._sock.close()
            self._sock = None  # type: ignore[assignment]
        status = None
        if self._proc.poll() is None:
            try:
                status = self._proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                status = self._proc.wait()
        else:
            status = self._proc.returncode
        self._tmp.cleanup()
        self._status = status if status is not None else getattr(self, "_status", None)
        return self._status

    def __enter__(self) -> PilBoard:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
