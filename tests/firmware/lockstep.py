"""Run the Python core and the C core (host build) side by side, sample for sample."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from psmeid_ros.firmware.host import HostTrigger
from psmeid_ros.trigger.core import ACTION_RELEASE, TriggerCore, TriggerParams

FIELDS = (
    "state",
    "faults",
    "count",
    "k_det",
    "k_last",
    "k_release",
    "seen",
    "last_bits",
    "same",
    "duplicates",
    "delay_remaining",
)


def snapshot(core: TriggerCore | HostTrigger) -> tuple[int, ...]:
    """Every state attribute, the last value as float32 bits at the end."""
    (value_bits,) = struct.unpack("<I", struct.pack("<f", core.value))
    return (*(int(getattr(core, name)) for name in FIELDS), value_bits)


def lockstep(
    params: TriggerParams, ticks: ArrayLike, values: ArrayLike, lib: Path
) -> list[tuple[int, int, int, int]]:
    """Step both cores; assert equal actions and states after every sample.

    Returns:
        The Python core's decisions: (record index, tick, action, state) for every sample
        whose step released or changed state or fault bits.
    """
    py = TriggerCore(params)
    c = HostTrigger(params, library=lib)
    assert snapshot(py) == snapshot(c)
    decisions = []
    t = np.asarray(ticks).tolist()
    v = np.asarray(values, dtype=np.float64).tolist()
    for i, (k, x) in enumerate(zip(t, v, strict=True)):
        before = (py.state, py.faults)
        a_py = py.step(int(k), x)
        a_c = c.step(int(k), x)
        s_py, s_c = snapshot(py), snapshot(c)
        assert (a_py, s_py) == (a_c, s_c), (
            f"sample {i} (k={k}, x={x!r}): python action {a_py} state "
            f"{dict(zip((*FIELDS, 'value_bits'), s_py, strict=True))} vs C action {a_c} state "
            f"{dict(zip((*FIELDS, 'value_bits'), s_c, strict=True))}"
        )
        if a_py == ACTION_RELEASE or (py.state, py.faults) != before:
            decisions.append((i, int(k), a_py, py.state))
    return decisions
