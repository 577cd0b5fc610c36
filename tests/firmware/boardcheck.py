"""Compare the board's out records with the Python core, sample for sample."""

from __future__ import annotations

import struct
from collections.abc import Sequence

import numpy as np

from psmeid_ros.firmware.job import OUT_RECORD, Segment
from psmeid_ros.trigger.core import TriggerCore

M32 = 0xFFFFFFFF
FIELDS = [n for n in OUT_RECORD.names if n not in ("slack", "flags")]


def python_records(segments: Sequence[Segment]) -> np.ndarray:
    """What the board must write, from the Python core (tick fields: the low 32 bits)."""
    n = sum(s.ticks.size for s in segments)
    out = np.zeros(n, dtype=OUT_RECORD)
    i = 0
    for seg in segments:
        core = TriggerCore(seg.params)
        for k, x in zip(seg.ticks.tolist(), seg.values.tolist(), strict=True):
            action = core.step(int(k), float(x))
            (vb,) = struct.unpack("<I", struct.pack("<f", core.value))
            out[i] = (
                action,
                core.state,
                core.faults,
                core.seen,
                core.count,
                core.k_det & M32,
                core.k_last & M32,
                core.k_release & M32,
                core.same,
                core.duplicates,
                core.last_bits,
                vb,
                core.delay_remaining,
                0,
                0,
            )
            i += 1
    return out


def assert_same_records(board: np.ndarray, segments: Sequence[Segment]) -> None:
    """Every field of every sample equal (NaN values: both NaN, payloads may differ)."""
    want = python_records(segments)
    assert board.size == want.size
    for name in FIELDS:
        got, exp = board[name], want[name]
        if name == "value_bits":
            nan = (exp & 0x7FFFFFFF) > 0x7F800000
            assert np.array_equal((got & 0x7FFFFFFF) > 0x7F800000, nan)
            got, exp = got[~nan], exp[~nan]
        bad = np.nonzero(got != exp)[0]
        assert bad.size == 0, (
            f"{name} differs first at sample {bad[0]}: {got[bad[0]]} vs {exp[bad[0]]}"
        )
