"""The fields of the suite's messages, with their units: one table each (pure).

``PlantSample`` is the sample record every layer passes on: the stepper's outputs, the
offline ``SimResult``, the sweep's ``RunSeries``, the bag reader's ``BagRun`` and the plant
node's message carry these fields under these names, in SI units. From the tables come the
output and float-series name lists the model, the reader and the tests iterate over, the
CDR layouts of :mod:`psmeid_ros.bag.cdr` (:func:`cdr_body_format`), and a struct-of-arrays
definition for batched messages (:func:`struct_of_arrays`). The message constants (the
plant's and the trigger's states, the ``release_free_until`` that means "never") are
defined here once. tests/bag/test_interfaces.py keeps the tables equal to
``msg_defs/msg/*.msg`` and to the record types, tests/runtime/test_constants.py the
constants equal to the ``.msg`` files' constants.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "FLOAT_FIELDS",
    "NEVER",
    "OUTPUT_FIELDS",
    "OUTPUT_NAMES",
    "PLANT_SAMPLE_FIELDS",
    "PLANT_STATE_NAMES",
    "TRIGGER_STATE_NAMES",
    "TRIGGER_STATUS_FIELDS",
    "Field",
    "PlantState",
    "SampleSeries",
    "TriggerState",
    "cdr_body_format",
    "struct_of_arrays",
]


class PlantState(IntEnum):
    """``plant_state`` of psmeid_msgs/PlantSample and PlantSampleBatch (``STATE_*``)."""

    RUNNING = 0
    FINISHED = 1  # the last sample of a run
    FAULT = 2  # the last sample of a run the plant gave up
    EPISODE = 3  # the first sample of a new episode: the plant was reset, the trigger re-arms


class TriggerState(IntEnum):
    """``state`` of psmeid_msgs/TriggerStatus (``STATE_*``; firmware/trigger.h too)."""

    ARMED = 0
    DETECTED = 1
    RELEASED = 2
    FAULT = 3


#: Each plant state's name, by value.
PLANT_STATE_NAMES: tuple[str, ...] = tuple(s.name for s in PlantState)
#: Each trigger state's name, by value.
TRIGGER_STATE_NAMES: tuple[str, ...] = tuple(s.name for s in TriggerState)
#: ``release_free_until`` once no release can come any more (the uint64 max).
NEVER = 2**64 - 1


@dataclass(frozen=True)
class Field:
    """One message field after the ``std_msgs/Header``.

    Attributes:
        name: field name (the record attribute of the same name).
        msg_type: ROS 2 ``.msg`` type (``float64``, ``uint64``, ``uint32``, ``uint8``, ``bool``).
        unit: SI unit ("" for counts, flags and states).
        doc: meaning, frame and sign.
    """

    name: str
    msg_type: str
    unit: str
    doc: str


#: psmeid_msgs/PlantSample after its header, in message order.
PLANT_SAMPLE_FIELDS: tuple[Field, ...] = (
    Field("sample_index", "uint64", "", "k, samples since the start of the run"),
    Field("tip_displacement", "float64", "m", "hull displacement at the free tip x = L, +up"),
    Field("tip_velocity", "float64", "m/s", "hull velocity at the tip, +up"),
    Field("tip_acceleration", "float64", "m/s^2", "hull acceleration at the tip, +up"),
    Field("wave_force", "float64", "N", "wave contact compression on the hull (-f_w, Eq. 5)"),
    Field("damper_force", "float64", "N", "damper contact compression (-f_d, Eq. 6)"),
    Field("spring_force", "float64", "N", "pre-straining spring force f_ps (Eq. 8)"),
    Field("damper_velocity", "float64", "m/s", "velocity of the damper mass m_d, +up"),
    Field("switch_released", "bool", "", "false while the switch holds the cocked spring"),
    Field("local_error", "float64", "m", "DP5 local-error estimate, max over the sample's steps"),
    Field("plant_state", "uint8", "", "RUNNING, FINISHED (last sample), FAULT or EPISODE (reset)"),
)

#: psmeid_msgs/TriggerStatus after its header, in message order.
TRIGGER_STATUS_FIELDS: tuple[Field, ...] = (
    Field("sample_index", "uint64", "", "the plant sample this status answers"),
    Field("state", "uint8", "", "ARMED, DETECTED, RELEASED or FAULT"),
    Field("detector_value", "float64", "", "float32-rounded detector input (N or m/s^2)"),
    Field("debounce_count", "uint32", "", "consecutive samples above the threshold"),
    Field("delay_remaining", "uint32", "", "samples until the release while DETECTED"),
    Field("faults", "uint32", "", "fault bits NAN=1, MISSING=2, CLOCK_BACKWARDS=4, STUCK=8"),
    Field("release_free_until", "uint64", "", "no release will answer a sample at or below it"),
)

#: The physical outputs of a sample (name, unit), in order: what the stepper computes.
OUTPUT_FIELDS: tuple[tuple[str, str], ...] = tuple(
    (f.name, f.unit)
    for f in PLANT_SAMPLE_FIELDS
    if f.msg_type == "float64" and f.name != "local_error"
)
#: The output names alone, in order.
OUTPUT_NAMES: tuple[str, ...] = tuple(name for name, _ in OUTPUT_FIELDS)
#: Every float series of a sample, in order: the outputs, then the local-error estimate (m).
FLOAT_FIELDS: tuple[str, ...] = tuple(
    f.name for f in PLANT_SAMPLE_FIELDS if f.msg_type == "float64"
)

#: struct code, size (= CDR alignment) of each field type.
_CDR = {
    "float64": ("d", 8),
    "uint64": ("Q", 8),
    "uint32": ("I", 4),
    "uint8": ("B", 1),
    "bool": ("?", 1),
}


def cdr_body_format(fields: tuple[Field, ...], offset: int = 16) -> str:
    """The :mod:`struct` format of the fields in plain CDR, padding included.

    Args:
        fields: message fields in order.
        offset: where the first one starts, counted from the end of the 4-byte
            encapsulation header (16: after a Header with an empty ``frame_id``).
    """
    out = []
    for f in fields:
        code, size = _CDR[f.msg_type]
        pad = -offset % size
        if pad:
            out.append(f"{pad}x")
        out.append(code)
        offset += pad + size
    return "".join(out)


def struct_of_arrays(fields: tuple[Field, ...]) -> str:
    """``.msg`` lines of a batch message holding each field as an array (struct of arrays),
    units in the comments."""
    return "\n".join(
        f"{f.msg_type}[] {f.name}" + (f"  # {f.unit}" if f.unit else "") for f in fields
    )


@dataclass
class SampleSeries:
    """A run's samples as arrays over sample k (SI; forces as contact compressions): the
    sample record's fields, the base of ``SimResult`` (offline), ``RunSeries`` (sweeps) and
    ``BagRun`` (recorded), so that the analysis takes any of them.

    Attributes:
        t: sample times, s.
        tip_displacement, tip_velocity, tip_acceleration: hull at x = L, +up (m, m/s, m/s^2).
        wave_force: wave contact compression on the hull, N (-f_w of Eq. 5).
        damper_force: damper contact compression on the hull, N (-f_d of Eq. 6).
        spring_force: f_ps of Eq. 8, N.
        damper_velocity: velocity of m_d, m/s.
        switch_released: the switch state with each sample.
        local_error: DP5 embedded error estimate, m (max over the sample's steps).
    """

    t: NDArray[np.float64]
    tip_displacement: NDArray[np.float64]
    tip_velocity: NDArray[np.float64]
    tip_acceleration: NDArray[np.float64]
    wave_force: NDArray[np.float64]
    damper_force: NDArray[np.float64]
    spring_force: NDArray[np.float64]
    damper_velocity: NDArray[np.float64]
    switch_released: NDArray[np.bool_]
    local_error: NDArray[np.float64]

    #: the series' names, in order
    SERIES: ClassVar[tuple[str, ...]] = ("t", *OUTPUT_NAMES, "switch_released", "local_error")

    def series(self) -> dict[str, NDArray[np.generic]]:
        """The sampled signals by name (for npz/csv export)."""
        return {name: getattr(self, name) for name in self.SERIES}
