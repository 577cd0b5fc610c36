"""The C99 trigger firmware (``firmware/``) from Python: host build, cross build, QEMU runs.

Three things live here, none of them importing rclpy:

* **Host build + ctypes binding.** :func:`build` runs ``make -C firmware host`` (gcc, into the
  build dir) and :class:`FirmwareTrigger` wraps ``libtrigger.so`` with the same API as
  :class:`~psmeid_ros.trigger.core.TriggerCore` (``step``, ``reset``, ``delay_remaining`` and
  the same state attributes), so the two can run side by side sample for sample.
* **Stream files.** :func:`write_stream` turns plain arrays (sample ticks, detector values) into
  the little-endian binary file the firmware's ``main`` reads through semihosting; a bag reader
  feeds it the ``sample_index`` and ``wave_force``/``tip_acceleration`` columns. Format
  (version 1, no padding)::

      offset 0   4 bytes  magic b"PSST"
      offset 4   uint16   format version = 1
      offset 6   uint16   value size: 4 (float32) or 8 (float64)
      offset 8   uint64   number of records N
      offset 16  N x { uint64 tick; float32|float64 value }   (12 or 16 bytes each)

* **Cross build + QEMU.** :func:`build` with ``mps2-an385`` (Cortex-M3, soft float) or
  ``mps2-an386`` (Cortex-M4F, hard float) makes ``trigger.elf``; :func:`run_qemu` runs it under
  ``qemu-system-arm`` with semihosting and returns its decision lines, which
  :func:`decision_log` reproduces from any core in Python. :func:`count_instructions` counts
  the instructions QEMU executes inside ``trigger_step`` (exact, from QEMU's per-instruction
  exec log) and :func:`code_size` reads ``arm-none-eabi-size``.

The build dir is ``build/firmware`` of the checkout (gitignored), or ``$PSMEID_FIRMWARE_BUILD``.
Command line: ``python -m psmeid_ros.trigger.firmware --help``.
"""

from __future__ import annotations

import argparse
import ctypes
import fcntl
import math
import os
import re
import shutil
import struct
import subprocess
import sys
import tempfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from psmeid_ros.errors import ParameterError, PsmeidError
from psmeid_ros.trigger.core import (
    ACTION_RELEASE,
    STATE_NAMES,
    TriggerCore,
    TriggerParams,
    f32,
)

__all__ = [
    "BOARDS",
    "CPU_HZ_REFERENCE",
    "FIRMWARE_DIR",
    "SAMPLE_RATE_REFERENCE",
    "STREAM_MAGIC",
    "STREAM_VERSION",
    "CodeSize",
    "FirmwareError",
    "FirmwareTrigger",
    "InstructionCount",
    "QemuRun",
    "build",
    "build_dir",
    "code_size",
    "count_instructions",
    "cross_toolchain_missing",
    "decision_log",
    "firmware_args",
    "install_toolchain",
    "main",
    "read_stream",
    "run_qemu",
    "write_stream",
]

REPO_ROOT = Path(__file__).resolve().parents[2]
FIRMWARE_DIR = REPO_ROOT / "firmware"
INSTALL_SCRIPT = REPO_ROOT / "tools" / "install_firmware_toolchain.sh"

#: QEMU machine -> CPU it emulates (both: flash at 0x0, RAM at 0x20000000; firmware/board/mps2.ld).
BOARDS: dict[str, str] = {
    "mps2-an385": "Cortex-M3, no FPU (soft-float compares)",
    "mps2-an386": "Cortex-M4F, single-precision FPU (hard float)",
}
#: The budget the brief measures against: 100 kHz samples on a 100 MHz core = 1000 cycles.
SAMPLE_RATE_REFERENCE = 100_000.0
CPU_HZ_REFERENCE = 100_000_000.0

STREAM_MAGIC = b"PSST"
STREAM_VERSION = 1
_HEADER = struct.Struct("<4sHHQ")
_U64_MAX = 2**64 - 1
_QEMU_TIMEOUT_S = 60.0


class FirmwareError(PsmeidError):
    """The firmware could not be built, loaded or run, or it answered unexpectedly."""


# ---------------------------------------------------------------------------------------------
# Building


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
    """None when arm-none-eabi-gcc (with newlib rdimon), -size and qemu-system-arm exist.

    Otherwise a one-line reason, e.g. for a pytest skip.
    """
    missing = [
        tool
        for tool in ("arm-none-eabi-gcc", "arm-none-eabi-size", "qemu-system-arm", "make")
        if shutil.which(tool) is None
    ]
    if missing:
        return "not installed: " + ", ".join(missing)
    specs = subprocess.run(
        ["arm-none-eabi-gcc", "-print-file-name=rdimon.specs"],
        capture_output=True,
        text=True,
        check=False,
    ).stdout.strip()
    if not specs or not Path(specs).is_file():
        return "not installed: libnewlib-arm-none-eabi (rdimon.specs)"
    return None


_TARGET_FILES = {
    "host": ("host", Path("host") / "libtrigger.so"),
    "mps2-an385": ("an385", Path("mps2-an385") / "trigger.elf"),
    "mps2-an386": ("an386", Path("mps2-an386") / "trigger.elf"),
}


def build(target: str = "host", out_dir: str | Path | None = None) -> Path:
    """Build one firmware target with ``make -C firmware`` and return the file made.

    Make rebuilds only when firmware/ sources changed. Concurrent callers (parallel test
    sessions) are serialised by a lock file in the build dir.

    Args:
        target: ``host`` (gcc shared library), ``mps2-an385`` or ``mps2-an386`` (ELF images).
        out_dir: build directory (default :func:`build_dir`).

    Raises:
        FirmwareError: unknown target, no compiler, or the build failed (with its output).
    """
    if target not in _TARGET_FILES:
        raise ParameterError("target", target, "one of " + ", ".join(_TARGET_FILES))
    if shutil.which("make") is None:
        raise FirmwareError("cannot build the firmware: 'make' is not installed")
    bdir = build_dir(out_dir)
    bdir.mkdir(parents=True, exist_ok=True)
    make_target, rel = _TARGET_FILES[target]
    with open(bdir / ".build.lock", "w") as lock:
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


# ---------------------------------------------------------------------------------------------
# Host library (ctypes)


class _Params(ctypes.Structure):
    _fields_ = (
        ("detector", ctypes.c_uint32),
        ("threshold", ctypes.c_float),
        ("debounce", ctypes.c_uint32),
        ("delay_samples", ctypes.c_uint32),
        ("max_gap", ctypes.c_uint32),
        ("stuck_samples", ctypes.c_uint32),
    )


class _State(ctypes.Structure):
    _fields_ = (
        ("p", _Params),
        ("k_det", ctypes.c_uint64),
        ("k_last", ctypes.c_uint64),
        ("k_release", ctypes.c_uint64),
        ("same", ctypes.c_uint64),
        ("duplicates", ctypes.c_uint64),
        ("state", ctypes.c_uint32),
        ("faults", ctypes.c_uint32),
        ("count", ctypes.c_uint32),
        ("seen", ctypes.c_uint32),
        ("last_bits", ctypes.c_uint32),
        ("value", ctypes.c_float),
    )


_LIBS: dict[Path, ctypes.CDLL] = {}


def _load(path: Path) -> ctypes.CDLL:
    if path not in _LIBS:
        lib = ctypes.CDLL(str(path))
        lib.trigger_init.argtypes = (ctypes.POINTER(_State), ctypes.POINTER(_Params))
        lib.trigger_init.restype = ctypes.c_int
        lib.trigger_reset.argtypes = (ctypes.POINTER(_State),)
        lib.trigger_reset.restype = None
        lib.trigger_step.argtypes = (ctypes.POINTER(_State), ctypes.c_uint64, ctypes.c_float)
        lib.trigger_step.restype = ctypes.c_int
        lib.trigger_delay_remaining.argtypes = (ctypes.POINTER(_State),)
        lib.trigger_delay_remaining.restype = ctypes.c_uint64
        _LIBS[path] = lib
    return _LIBS[path]


def _c_params(params: TriggerParams) -> _Params:
    return _Params(
        detector=1 if params.detector_signal == "tip_acceleration" else 0,
        threshold=f32(params.threshold),
        debounce=params.debounce,
        delay_samples=params.delay_samples,
        max_gap=params.max_gap,
        stuck_samples=params.stuck_samples,
    )


class FirmwareTrigger:
    """The C trigger (host build) behind :class:`TriggerCore`'s API.

    Args:
        params: the same validated parameters the Python core takes.
        library: path of libtrigger.so (default: :func:`build` ``("host")``).

    Raises:
        FirmwareError: the library cannot be built/loaded, or the C code rejects parameters
            that the Python core accepted (a divergence).
    """

    def __init__(self, params: TriggerParams, library: str | Path | None = None) -> None:
        self.params = params
        self._lib = _load(Path(library) if library is not None else build("host"))
        self._s = _State()
        self._ref = ctypes.byref(self._s)
        cp = _c_params(params)
        if self._lib.trigger_init(self._ref, ctypes.byref(cp)) != 0:
            raise FirmwareError(f"firmware trigger_init rejected parameters {params!r}")
        # The struct layout is ours to mirror by hand: check it read back what we wrote.
        if (self._s.p.debounce, self._s.p.delay_samples, self._s.p.stuck_samples) != (
            params.debounce,
            params.delay_samples,
            params.stuck_samples,
        ) or self._s.p.threshold != cp.threshold:
            raise FirmwareError("trigger_state_t layout differs from the ctypes mirror")

    def reset(self) -> None:
        """Back to ARMED with no history."""
        self._lib.trigger_reset(self._ref)

    def step(self, k: int, x: float) -> int:
        """Process sample tick ``k`` (0 <= k < 2**64) with input ``x``; return ACTION_*."""
        if not 0 <= k <= _U64_MAX:
            raise ParameterError("k", k, "a tick in [0, 2**64)")
        return int(self._lib.trigger_step(self._ref, k, x))

    @property
    def delay_remaining(self) -> int:
        """Samples left before the release while DETECTED (0 otherwise)."""
        return int(self._lib.trigger_delay_remaining(self._ref))

    state = property(lambda self: int(self._s.state), doc="STATE_*")
    faults = property(lambda self: int(self._s.faults), doc="FAULT_* bitmask")
    count = property(lambda self: int(self._s.count), doc="debounce counter")
    k_det = property(lambda self: int(self._s.k_det), doc="detection tick")
    k_last = property(lambda self: int(self._s.k_last), doc="last tick accepted")
    k_release = property(lambda self: int(self._s.k_release), doc="release tick")
    seen = property(lambda self: int(self._s.seen), doc="0 before the first sample")
    last_bits = property(lambda self: int(self._s.last_bits), doc="last input, float32 bits")
    same = property(lambda self: int(self._s.same), doc="repeat counter")
    duplicates = property(lambda self: int(self._s.duplicates), doc="duplicates ignored")
    value = property(lambda self: float(self._s.value), doc="last input as float32")


# ---------------------------------------------------------------------------------------------
# Decisions, as firmware/board/main.c prints them


class StepCore(Protocol):
    """What :func:`decision_log` needs: TriggerCore or FirmwareTrigger."""

    @property
    def state(self) -> int: ...
    @property
    def faults(self) -> int: ...
    @property
    def count(self) -> int: ...
    @property
    def k_det(self) -> int: ...
    @property
    def k_release(self) -> int: ...
    @property
    def duplicates(self) -> int: ...
    def step(self, k: int, x: float) -> int: ...


def decision_log(core: StepCore, ticks: ArrayLike, values: ArrayLike) -> list[str]:
    """Step ``core`` over a stream and return the lines the firmware's main would print.

    One ``event`` line after each sample whose step released or changed the state or the
    fault bits, then one ``summary`` line (format in firmware/board/main.c).

    Args:
        core: a fresh (or reset) core.
        ticks: sample ticks (integers in [0, 2**64)).
        values: detector values, in the order received (float64 or float32).
    """
    t = np.asarray(ticks)
    v = np.asarray(values)
    if t.shape != v.shape or t.ndim != 1:
        raise ParameterError("ticks/values", (t.shape, v.shape), "two 1-D arrays of one length")
    lines = []
    for i, (k, x) in enumerate(zip(t.tolist(), v.tolist(), strict=True)):
        state0, faults0 = core.state, core.faults
        action = core.step(int(k), float(x))
        if action != 0 or core.state != state0 or core.faults != faults0:
            lines.append(
                f"event i={i} k={int(k)} action={'RELEASE' if action == ACTION_RELEASE else 'NONE'}"
                f" state={STATE_NAMES[core.state]} faults={core.faults} count={core.count}"
                f" k_det={core.k_det}"
            )
    lines.append(
        f"summary samples={len(t)} duplicates={core.duplicates} state={STATE_NAMES[core.state]}"
        f" faults={core.faults} k_det={core.k_det} k_release={core.k_release}"
    )
    return lines


# ---------------------------------------------------------------------------------------------
# Stream files


def write_stream(
    path: str | Path, ticks: ArrayLike, values: ArrayLike, *, value_type: str = "float64"
) -> Path:
    """Write sample arrays as a version-1 PSST stream file (format in the module docstring).

    Args:
        path: output file (overwritten).
        ticks: sample ticks, integers in [0, 2**64) (e.g. PlantSample.sample_index).
        values: detector values in the signal's unit (N or m/s^2); NaN/inf are kept.
        value_type: ``float64`` (values as given; the firmware rounds them to float32 as the
            Python core does) or ``float32`` (rounded here, round to nearest even).

    Returns:
        The path written.

    Raises:
        ParameterError: mismatched shapes, ticks out of range or not integers, bad value_type.
    """
    if value_type not in ("float32", "float64"):
        raise ParameterError("value_type", value_type, "float32 or float64")
    t_in = np.asarray(ticks)
    v_in = np.asarray(values)
    if t_in.ndim != 1 or t_in.shape != v_in.shape:
        raise ParameterError("ticks/values", (t_in.shape, v_in.shape), "1-D arrays of one length")
    if t_in.size and not np.issubdtype(t_in.dtype, np.integer):
        raise ParameterError("ticks", t_in.dtype, "an integer array")
    if t_in.size and (int(t_in.min()) < 0 or int(t_in.max()) > _U64_MAX):
        raise ParameterError("ticks", (int(t_in.min()), int(t_in.max())), "ticks in [0, 2**64)")
    vdtype = np.dtype("<f4") if value_type == "float32" else np.dtype("<f8")
    rec = np.dtype([("tick", "<u8"), ("value", vdtype)])  # packed: no padding
    out = np.empty(t_in.size, dtype=rec)
    out["tick"] = t_in.astype(np.uint64)
    with np.errstate(over="ignore", invalid="ignore"):
        out["value"] = v_in.astype(np.float64).astype(vdtype)
    p = Path(path)
    with open(p, "wb") as fh:
        fh.write(_HEADER.pack(STREAM_MAGIC, STREAM_VERSION, vdtype.itemsize, t_in.size))
        fh.write(out.tobytes())
    return p


def read_stream(path: str | Path) -> tuple[NDArray[np.uint64], NDArray[np.float64]]:
    """Read a PSST stream file back: (ticks as uint64, values as float64).

    Raises:
        FirmwareError: not a version-1 PSST file, or truncated.
    """
    data = Path(path).read_bytes()
    if len(data) < _HEADER.size:
        raise FirmwareError(f"{path}: too short for a stream header")
    magic, version, size, n = _HEADER.unpack_from(data)
    if magic != STREAM_MAGIC or version != STREAM_VERSION or size not in (4, 8):
        raise FirmwareError(f"{path}: not a version-1 PSST stream file")
    rec = np.dtype([("tick", "<u8"), ("value", "<f4" if size == 4 else "<f8")])
    if len(data) != _HEADER.size + n * rec.itemsize:
        raise FirmwareError(f"{path}: {n} records announced, file size disagrees")
    arr = np.frombuffer(data, dtype=rec, offset=_HEADER.size, count=n)
    return arr["tick"].astype(np.uint64), arr["value"].astype(np.float64)


# ---------------------------------------------------------------------------------------------
# QEMU


@dataclass(frozen=True)
class QemuRun:
    """One firmware run under QEMU: exit status, decision lines, raw output."""

    returncode: int
    lines: list[str]
    stdout: str
    stderr: str


def firmware_args(params: TriggerParams) -> list[str]:
    """main.c's arguments after STREAM: detector, float32 threshold bits, then the integers."""
    (bits,) = struct.unpack("<I", struct.pack("<f", f32(params.threshold)))
    return [
        "1" if params.detector_signal == "tip_acceleration" else "0",
        f"0x{bits:08x}",
        str(params.debounce),
        str(params.delay_samples),
        str(params.max_gap),
        str(params.stuck_samples),
    ]


def _qemu_command(board: str, elf: Path, stream_name: str, args: Sequence[str]) -> list[str]:
    if board not in BOARDS:
        raise ParameterError("board", board, "one of " + ", ".join(BOARDS))
    sh_args = ",".join(f"arg={a.replace(',', ',,')}" for a in ("trigger.elf", stream_name, *args))
    return [
        "qemu-system-arm",
        "-M",
        board,
        "-display",
        "none",
        "-serial",
        "none",
        "-monitor",
        "none",
        "-semihosting-config",
        f"enable=on,target=native,{sh_args}",
        "-kernel",
        str(elf),
    ]


def _run(cmd: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    try:
        return subprocess.run(
            cmd, cwd=cwd, capture_output=True, text=True, check=False, timeout=_QEMU_TIMEOUT_S
        )
    except FileNotFoundError as exc:
        raise FirmwareError(f"cannot run {cmd[0]}: not installed") from exc
    except subprocess.TimeoutExpired as exc:
        raise FirmwareError(f"{cmd[0]} did not finish within {_QEMU_TIMEOUT_S:.0f} s") from exc


def _stream_name(stream: Path) -> str:
    if re.search(r"\s", stream.name):
        raise ParameterError("stream", str(stream), "a file name without spaces (semihosting)")
    return stream.name


def run_qemu(
    stream: str | Path,
    params: TriggerParams,
    *,
    board: str = "mps2-an385",
    out_dir: str | Path | None = None,
) -> QemuRun:
    """Run the cross-built firmware on ``board`` under qemu-system-arm over a stream file.

    Args:
        stream: a PSST stream file (its name must not contain spaces).
        params: trigger parameters, passed on main's command line.
        board: a key of :data:`BOARDS`.
        out_dir: build directory (default :func:`build_dir`).

    Returns:
        The run; ``lines`` are the decision lines (compare with :func:`decision_log`).

    Raises:
        FirmwareError: build failed, QEMU missing or hung (60 s).
    """
    elf = build(board, out_dir)
    s = Path(stream).resolve()
    proc = _run(_qemu_command(board, elf, _stream_name(s), firmware_args(params)), s.parent)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith(("event ", "summary "))]
    return QemuRun(proc.returncode, lines, proc.stdout, proc.stderr)


# ---------------------------------------------------------------------------------------------
# Measurements


@dataclass(frozen=True)
class CodeSize:
    """arm-none-eabi-size (Berkeley) of the trigger object and of the whole image, bytes."""

    board: str
    trigger_text: int
    trigger_step_bytes: int
    image_text: int
    image_data: int
    image_bss: int


def _nm(elf: Path) -> dict[str, tuple[int, int]]:
    """Defined function symbols of an ELF: name -> (address without Thumb bit, size)."""
    out = subprocess.run(
        ["arm-none-eabi-nm", "-S", "--defined-only", str(elf)],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    syms = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 4 and parts[2] in "tTwW":
            syms[parts[3]] = (int(parts[0], 16) & ~1, int(parts[1], 16))
    return syms


def _berkeley(path: Path) -> tuple[int, int, int]:
    out = subprocess.run(
        ["arm-none-eabi-size", str(path)], capture_output=True, text=True, check=True
    ).stdout.splitlines()
    text, data, bss = (int(x) for x in out[1].split()[:3])
    return text, data, bss


def code_size(board: str = "mps2-an385", out_dir: str | Path | None = None) -> CodeSize:
    """Sizes of the cross build for ``board`` (builds it if needed)."""
    elf = build(board, out_dir)
    obj = elf.with_name("trigger.o")
    image = _berkeley(elf)
    return CodeSize(
        board=board,
        trigger_text=_berkeley(obj)[0],
        trigger_step_bytes=_nm(elf)["trigger_step"][1],
        image_text=image[0],
        image_data=image[1],
        image_bss=image[2],
    )


@dataclass(frozen=True)
class InstructionCount:
    """Instructions QEMU executed per trigger_step call (callees such as soft-float included).

    Attributes:
        board: QEMU machine.
        per_call: instructions of each call, in stream order.
        state_before: trigger state before each call (STATE_*), from the Python core.
        loop_per_sample: instructions per sample of main's whole loop (read, decode, step,
            event check; stdio at the events included), first to last step entry.
    """

    board: str
    per_call: list[int] = field(repr=False)
    state_before: list[int] = field(repr=False)
    loop_per_sample: float

    @property
    def mean(self) -> float:
        """Mean instructions per call over the stream."""
        return sum(self.per_call) / len(self.per_call)

    @property
    def worst(self) -> int:
        """Largest instructions of one call."""
        return max(self.per_call)

    def mean_in(self, states: Iterable[int]) -> float:
        """Mean over the calls made in the given states (nan when none)."""
        wanted = set(states)
        sel = [n for n, s in zip(self.per_call, self.state_before, strict=True) if s in wanted]
        return sum(sel) / len(sel) if sel else math.nan

    @property
    def budget(self) -> float:
        """Cycles available per sample at SAMPLE_RATE_REFERENCE on a CPU_HZ_REFERENCE core."""
        return CPU_HZ_REFERENCE / SAMPLE_RATE_REFERENCE


def _one_insn_per_tb() -> list[str]:
    """QEMU's option for one instruction per translation block (-singlestep before 8.1)."""
    out = subprocess.run(
        ["qemu-system-arm", "--version"], capture_output=True, text=True, check=False
    ).stdout
    m = re.search(r"version (\d+)\.(\d+)", out)
    if m and (int(m.group(1)), int(m.group(2))) >= (8, 1):
        return ["-accel", "tcg,one-insn-per-tb=on"]
    return ["-singlestep"]


_TRACE = re.compile(r"^Trace \d+: 0x[0-9a-f]+ \[[0-9a-f]+/([0-9a-f]+)/")


def count_instructions(
    stream: str | Path,
    params: TriggerParams,
    *,
    board: str = "mps2-an385",
    out_dir: str | Path | None = None,
) -> InstructionCount:
    """Count the instructions of every trigger_step call of a firmware run, exactly.

    QEMU runs one instruction per translation block (``-singlestep``) and logs each executed
    block (``-d exec,nochain``): one log line per instruction, in order. A call spans from the
    first instruction at trigger_step's address to the return address (the instruction after
    the caller's ``bl``); everything executed in between (soft-float compare routines on the
    M3) is counted. QEMU counts instructions, not cycles (no DWT CYCCNT model).

    Raises:
        FirmwareError: QEMU failed, or the trace did not show one call per record.
    """
    elf = build(board, out_dir)
    s = Path(stream).resolve()
    entry = _nm(elf)["trigger_step"][0]
    ticks, values = read_stream(s)
    core = TriggerCore(params)
    before = []
    for k, x in zip(ticks.tolist(), values.tolist(), strict=True):
        before.append(core.state)
        core.step(int(k), float(x))
    with tempfile.TemporaryDirectory(prefix="psmeid-qemu-") as tmp:
        log = Path(tmp) / "exec.log"
        cmd = _qemu_command(board, elf, _stream_name(s), firmware_args(params))
        cmd += [*_one_insn_per_tb(), "-d", "exec,nochain", "-D", str(log)]
        proc = _run(cmd, s.parent)
        if proc.returncode != 0:
            raise FirmwareError(f"QEMU exit status {proc.returncode}: {proc.stderr.strip()}")
        per_call: list[int] = []
        entries: list[int] = []
        prev_pc = -1
        ret = -1
        n = 0
        idx = 0
        with open(log) as fh:
            for line in fh:
                m = _TRACE.match(line)
                if m is None:
                    continue
                pc = int(m.group(1), 16)
                if ret < 0 and pc == entry:
                    ret = prev_pc + 4  # Thumb-2 bl is 4 bytes
                    n = 0
                    entries.append(idx)
                if ret >= 0:
                    if pc == ret:
                        per_call.append(n)
                        ret = -1
                    else:
                        n += 1
                prev_pc = pc
                idx += 1
    if len(per_call) != len(before):
        raise FirmwareError(f"traced {len(per_call)} trigger_step calls for {len(before)} records")
    loop = (entries[-1] - entries[0]) / (len(entries) - 1) if len(entries) > 1 else math.nan
    return InstructionCount(board, per_call, before, loop)


# ---------------------------------------------------------------------------------------------
# Command line


def _params_from(args: argparse.Namespace) -> TriggerParams:
    return TriggerParams(
        detector_signal=args.signal,
        threshold=args.threshold,
        debounce=args.debounce,
        delay_samples=args.delay,
        max_gap=args.max_gap,
        stuck_samples=args.stuck,
    )


def bag_stream(
    bag: str | Path, signal: str = "wave_force"
) -> tuple[NDArray[np.uint64], NDArray[np.float64]]:
    """(ticks, values) of a recorded bag's plant samples, in sample-index order."""
    from psmeid_ros.bag.reader import read_run

    run = read_run(bag)
    return run.sample_index.astype(np.uint64), np.asarray(getattr(run, signal), dtype=np.float64)


def _simulated_stream(args: argparse.Namespace, path: Path) -> Path:
    from psmeid_ros.model import PlantParams, simulate
    from psmeid_ros.trigger.perturb import PERTURBATIONS

    if args.bag:
        ticks, values = bag_stream(args.bag, args.signal)
    else:
        res = simulate(PlantParams(damper=args.damper))
        ticks = np.arange(res.t.size, dtype=np.uint64)
        values = np.asarray(getattr(res, args.signal), dtype=np.float64)
    if args.perturb:
        if args.perturb not in PERTURBATIONS:
            raise ParameterError("--perturb", args.perturb, "one of " + ", ".join(PERTURBATIONS))
        ticks, values = PERTURBATIONS[args.perturb](ticks, values, seed=args.seed)
    return write_stream(path, ticks, values, value_type=args.value_type)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m psmeid_ros.trigger.firmware``: build, size, stream, run, measure."""
    ap = argparse.ArgumentParser(
        prog="python -m psmeid_ros.trigger.firmware",
        description="Build the C trigger firmware, run it under QEMU, compare with Python.",
    )
    ap.add_argument("command", choices=("build", "size", "stream", "run", "measure"))
    ap.add_argument("stream", nargs="?", help="stream file (stream: written; run/measure: read)")
    ap.add_argument("--board", default="mps2-an385", choices=sorted(BOARDS))
    ap.add_argument("--damper", default="psmeid", help="stream: simulated damper")
    ap.add_argument("--bag", default=None, help="stream: take the samples of this recorded bag")
    ap.add_argument("--perturb", default=None, help="stream: perturbation name (perturb.py)")
    ap.add_argument("--seed", type=int, default=0, help="stream: perturbation seed")
    ap.add_argument("--value-type", default="float64", choices=("float32", "float64"))
    ap.add_argument("--signal", default="wave_force", choices=("wave_force", "tip_acceleration"))
    ap.add_argument("--threshold", type=float, default=2.0)
    ap.add_argument("--debounce", type=int, default=2)
    ap.add_argument("--delay", type=int, default=28)
    ap.add_argument("--max-gap", type=int, default=2)
    ap.add_argument("--stuck", type=int, default=0)
    args = ap.parse_args(argv)
    try:
        if args.command == "build":
            for target in ("host", *BOARDS):
                print(build(target))
            return 0
        if args.command == "size":
            for board in BOARDS:
                print(code_size(board))
            return 0
        if args.stream is None:
            raise ParameterError("stream", None, "a stream file path")
        stream = Path(args.stream)
        if args.command == "stream":
            print(_simulated_stream(args, stream))
            return 0
        params = _params_from(args)
        if args.command == "run":
            run = run_qemu(stream, params, board=args.board)
            print(run.stdout, end="")
            expected = decision_log(TriggerCore(params), *read_stream(stream))
            same = run.returncode == 0 and run.lines == expected
            print(f"python core: {'identical decisions' if same else 'DIFFERENT decisions'}")
            return 0 if same else 1
        ic = count_instructions(stream, params, board=args.board)
        print(
            f"{args.board}: trigger_step instructions per sample: mean {ic.mean:.1f},"
            f" worst {ic.worst}, ARMED/DETECTED mean {ic.mean_in((0, 1)):.1f};"
            f" whole main loop {ic.loop_per_sample:.1f}; budget {ic.budget:.0f} cycles"
        )
        return 0
    except PsmeidError as exc:
        print(f"firmware: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
