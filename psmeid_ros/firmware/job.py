"""The job image the board application reads, and the out table it writes (firmware/board/job.h).

A job is what QEMU's generic loader places in RAM at :data:`JOB_BASE` (the stand-in for a
parameter block in flash and a DMA'd sample buffer): a header, then segments, each a
trigger configuration and its records ``{u32 tick, u32 float32 bits}``. The board steps one
record per timer tick and appends a 48-byte :data:`OUT_RECORD` per sample (the trigger's full
state after the step, the deadline slack, the release output) to the out table, which it
writes to a host file through semihosting at the end. All little-endian.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from psmeid_ros.errors import FirmwareError, ParameterError
from psmeid_ros.firmware.host import c_params
from psmeid_ros.trigger.core import TriggerCore, TriggerParams

__all__ = [
    "BOARD_STATUS",
    "JOB_BASE",
    "OUT_RECORD",
    "STATE_FIELDS",
    "OutTable",
    "Segment",
    "expected_records",
    "first_difference",
    "job_capacity",
    "read_out",
    "write_job",
]

JOB_BASE = 0x20010000
JOB_END = 0x20400000
JOB_MAGIC = 0x424A5350
OUT_MAGIC = 0x544F5350
JOB_VERSION = 1
SOURCE_TABLE = 0
SOURCE_UART = 1
FLAG_SEMIHOST_EXIT = 1
INJECT = {"none": 0, "hang": 1, "busfault": 2, "overrun": 3}
#: out_header_t.status
BOARD_STATUS = ("ok", "deadline", "watchdog", "cpu_fault", "bad_job")

_HEADER = struct.Struct("<9I28s")
_SEGMENT = struct.Struct("<8I")
_OUT_HEADER = struct.Struct("<8I")
RECORD = np.dtype([("tick", "<u4"), ("value_bits", "<u4")])
OUT_RECORD = np.dtype(
    [
        ("action", "u1"),
        ("state", "u1"),
        ("faults", "u1"),
        ("seen", "u1"),
        ("count", "<u4"),
        ("k_det", "<u4"),
        ("k_last", "<u4"),
        ("k_release", "<u4"),
        ("same", "<u4"),
        ("duplicates", "<u4"),
        ("last_bits", "<u4"),
        ("value_bits", "<u4"),
        ("delay_remaining", "<u4"),
        ("slack", "<u4"),
        ("flags", "<u4"),
    ]
)
assert _HEADER.size == 64 and OUT_RECORD.itemsize == 48 and _OUT_HEADER.size == 32


@dataclass(frozen=True)
class Segment:
    """One stream for the board: parameters, ticks (full width; the low 32 bits are sent),
    values (rounded to float32 here, round to nearest even, as the Python core does)."""

    params: TriggerParams
    ticks: NDArray[np.uint64]
    values: NDArray[np.float64]

    @classmethod
    def of(cls, params: TriggerParams, ticks: ArrayLike, values: ArrayLike) -> Segment:
        t = np.asarray(ticks)
        v = np.asarray(values, dtype=np.float64)
        if t.ndim != 1 or t.shape != v.shape:
            raise ParameterError("ticks/values", (t.shape, v.shape), "1-D arrays of one length")
        return cls(params, t.astype(np.uint64), v)


def job_capacity() -> int:
    """Most records one job holds (input and out table share the job area)."""
    return (JOB_END - JOB_BASE - _HEADER.size - 64 - _OUT_HEADER.size) // (
        RECORD.itemsize + OUT_RECORD.itemsize
    ) - 64


def write_job(
    path: str | Path,
    segments: Sequence[Segment],
    *,
    timer_reload: int,
    wdog_load: int,
    source: int = SOURCE_TABLE,
    out_name: str = "out.bin",
    inject: str = "none",
    inject_at: int = 0,
) -> Path:
    """Write a job image; returns its path.

    Raises:
        ParameterError: too many records, a bad out_name or injection.
    """
    if inject not in INJECT:
        raise ParameterError("inject", inject, "one of " + ", ".join(INJECT))
    if not out_name or len(out_name.encode()) >= 28 or any(c.isspace() for c in out_name):
        raise ParameterError("out_name", out_name, "1-27 bytes without spaces")
    total = sum(s.ticks.size for s in segments)
    if total > job_capacity():
        raise ParameterError("records", total, f"at most {job_capacity()} per job")
    parts = [
        _HEADER.pack(
            JOB_MAGIC,
            JOB_VERSION,
            source,
            FLAG_SEMIHOST_EXIT,
            timer_reload,
            wdog_load,
            len(segments),
            INJECT[inject],
            inject_at,
            out_name.encode(),
        )
    ]
    for seg in segments:
        parts.append(_SEGMENT.pack(*c_params(seg.params), seg.ticks.size, 0))
        rec = np.empty(seg.ticks.size, dtype=RECORD)
        rec["tick"] = (seg.ticks & np.uint64(0xFFFFFFFF)).astype(np.uint32)
        with np.errstate(over="ignore", invalid="ignore"):
            rec["value_bits"] = seg.values.astype(np.float32).view(np.uint32)
        parts.append(rec.tobytes())
    p = Path(path)
    p.write_bytes(b"".join(parts))
    return p


@dataclass(frozen=True)
class OutTable:
    """What the board wrote: its status and one record per sample stepped."""

    status: str
    status_at: int
    leds: int
    ticks: int
    records: NDArray[np.void]


def read_out(path: str | Path) -> OutTable:
    """Read the board's out file.

    Raises:
        FirmwareError: missing, not an out table, or truncated.
    """
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise FirmwareError(f"the board wrote no out table ({exc.strerror}: {path})") from None
    if len(data) < _OUT_HEADER.size:
        raise FirmwareError(f"{path}: too short for an out table")
    magic, n, status, status_at, leds, ticks, _, _ = _OUT_HEADER.unpack_from(data)
    if magic != OUT_MAGIC or len(data) != _OUT_HEADER.size + n * OUT_RECORD.itemsize:
        raise FirmwareError(f"{path}: not a complete out table ({len(data)} bytes, {n} records)")
    records = np.frombuffer(data, dtype=OUT_RECORD, offset=_OUT_HEADER.size, count=n)
    name = BOARD_STATUS[status] if status < len(BOARD_STATUS) else f"status {status}"
    return OutTable(name, status_at, leds, ticks, records)


#: The out record's fields that are trigger state (all but slack and flags).
STATE_FIELDS = tuple(n for n in OUT_RECORD.names or () if n not in ("slack", "flags"))
_M32 = 0xFFFFFFFF


def expected_records(segments: Sequence[Segment]) -> NDArray[np.void]:
    """The out records the board must write, from the Python core (ticks: low 32 bits;
    slack and flags 0)."""
    rows = []
    pack = struct.Struct("<f").pack
    for seg in segments:
        core = TriggerCore(seg.params)
        step = core.step
        for k, x in zip(seg.ticks.tolist(), seg.values.tolist(), strict=True):
            action = step(k, x)
            rows.append(
                (
                    action,
                    core.state,
                    core.faults,
                    core.seen,
                    core.count,
                    core.k_det & _M32,
                    core.k_last & _M32,
                    core.k_release & _M32,
                    core.same,
                    core.duplicates,
                    core.last_bits,
                    int.from_bytes(pack(core.value), "little"),
                    core.delay_remaining,
                    0,
                    0,
                )
            )
    return np.array(rows, dtype=OUT_RECORD)


def first_difference(board: NDArray[np.void], segments: Sequence[Segment]) -> str | None:
    """None when every state field of every sample equals the Python core's, else where
    the first difference is. A NaN value must be NaN on both sides (payloads may differ)."""
    want = expected_records(segments)
    if board.size != want.size:
        return f"{board.size} records for {want.size} samples"
    for name in STATE_FIELDS:
        got, exp = board[name], want[name]
        if name == "value_bits":
            nan_b = (got & 0x7FFFFFFF) > 0x7F800000
            nan_p = (exp & 0x7FFFFFFF) > 0x7F800000
            bad = np.nonzero((nan_b != nan_p) | (~nan_p & (got != exp)))[0]
        else:
            bad = np.nonzero(got != exp)[0]
        if bad.size:
            i = int(bad[0])
            return f"sample {i}: {name} = {got[i]} on the board, {exp[i]} in Python"
    return None
