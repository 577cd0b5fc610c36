"""CDR layouts of the suite's messages, packed and read with :mod:`struct` (pure).

The nodes' per-sample hot path uses these instead of rclpy message objects: the plant
publishes ``PlantSample`` and ``/clock`` as serialized bytes, the trigger reads samples
and publishes ``TriggerStatus`` as bytes, the logger reads stamps and indices without
decoding. The bytes are plain little-endian CDR (encapsulation ``00 01 00 00``), what
rclpy and rosbags produce for the same values (tests compare all three). The layouts are
derived from the field tables of :mod:`psmeid_ros.interfaces.messages`.

Every suite message starts with a ``builtin_interfaces/Time`` (``std_msgs/Header.stamp``,
or ``rosgraph_msgs/Clock.clock``): after the 4-byte encapsulation header come ``int32 sec``
and ``uint32 nanosec``. After a ``std_msgs/Header`` (stamp + ``string frame_id``) the next
8-byte field is aligned to 8 bytes from the end of the encapsulation header. Readers here
accept any ``frame_id`` and either byte order; writers use an empty ``frame_id``.

``PlantSample`` (empty frame_id, 101 bytes)::

    0 encapsulation | 4 sec | 8 nanosec | 12 len=1 | 16 '\\0' + 3 pad | 20 uint64 sample_index
    28..84 7 x float64 (tip_displacement .. damper_velocity) | 84 bool switch_released
    85 7 pad | 92 float64 local_error | 100 uint8 plant_state

``TriggerStatus`` (empty frame_id, 68 bytes)::

    ... 20 uint64 sample_index | 28 uint8 state + 7 pad | 36 float64 detector_value
    44 uint32 debounce_count | 48 uint32 delay_remaining | 52 uint32 faults | 56 4 pad
    60 uint64 release_free_until
"""

from __future__ import annotations

import struct

from psmeid_ros.errors import BagError
from psmeid_ros.interfaces.messages import (
    PLANT_SAMPLE_FIELDS,
    TRIGGER_STATUS_FIELDS,
    cdr_body_format,
)

__all__ = [
    "header_u64",
    "pack_clock",
    "pack_plant_sample",
    "pack_trigger_status",
    "plant_sample_index_state",
    "plant_sample_state",
    "stamp_ns",
    "status_index_state",
    "unpack_plant_sample",
]

_ENCAP_LE = b"\x00\x01\x00\x00"
_LE = struct.Struct("<iI")
_BE = struct.Struct(">iI")
#: after the encapsulation: stamp (sec, nanosec), frame_id length 1, '\0' + 3 pad
_HEAD = "<4siIIx3x"
_PLANT = struct.Struct(_HEAD + cdr_body_format(PLANT_SAMPLE_FIELDS))
_STATUS = struct.Struct(_HEAD + cdr_body_format(TRIGGER_STATUS_FIELDS))
_CLOCK = struct.Struct("<4siI")
_NS = 1_000_000_000
#: PlantSample after its header: uint64, 7 float64, bool, (pad), float64, uint8.
_PLANT_BODY = {e: struct.Struct(e + cdr_body_format(PLANT_SAMPLE_FIELDS)) for e in "<>"}

assert _PLANT.size == 101 and _STATUS.size == 68 and _CLOCK.size == 12


def stamp_ns(data: bytes | memoryview) -> int:
    """Leading ``builtin_interfaces/Time`` of a CDR message, in ns.

    Raises:
        BagError: the data is too short or not plain/XCDR CDR.
    """
    if len(data) < 12:
        raise BagError(f"CDR message of {len(data)} bytes has no time stamp")
    sec, nsec = (_BE if _endian(data) == ">" else _LE).unpack_from(data, 4)
    return int(sec) * _NS + int(nsec)


def _endian(data: bytes | memoryview) -> str:
    kind = data[1]
    if kind in (0, 2, 6, 8):  # CDR_BE, PL_CDR_BE, CDR2_BE, D_CDR2_BE
        return ">"
    if kind in (1, 3, 7, 9):
        return "<"
    raise BagError(f"unknown CDR encapsulation 0x{data[0]:02x}{data[1]:02x}")


def _align(offset: int, size: int) -> int:
    return (offset + size - 1) // size * size


def _after_header(data: bytes | memoryview, endian: str) -> int:
    """Body offset (from the end of the encapsulation) of the first 8-aligned field after
    a leading ``std_msgs/Header``."""
    (length,) = struct.unpack_from(endian + "I", data, 12)
    return _align(8 + 4 + length, 8)


def header_u64(data: bytes | memoryview) -> int:
    """The ``uint64`` right after a leading ``std_msgs/Header`` (``sample_index`` of
    PlantSample and TriggerStatus).

    Raises:
        BagError: the data is too short.
    """
    try:
        e = _endian(data)
        return int(struct.unpack_from(e + "Q", data, 4 + _after_header(data, e))[0])
    except (struct.error, IndexError):
        raise BagError(f"CDR message of {len(data)} bytes is too short for a header") from None


def status_index_state(data: bytes | memoryview) -> tuple[int, int, int]:
    """``(sample_index, state, release_free_until)`` of a serialized
    ``psmeid_msgs/TriggerStatus`` (``release_free_until`` 0 when the message predates
    the field).

    Raises:
        BagError: the data is too short for a TriggerStatus.
    """
    try:
        e = _endian(data)
        off = 4 + _after_header(data, e)
        k = int(struct.unpack_from(e + "Q", data, off)[0])
        state = int(data[off + 8])
        free = int(struct.unpack_from(e + "Q", data, off + 40)[0]) if len(data) >= off + 48 else 0
        return k, state, free
    except (struct.error, IndexError):
        raise BagError(f"CDR message of {len(data)} bytes is too short for a status") from None


def unpack_plant_sample(
    data: bytes | memoryview,
) -> tuple[int, int, float, float, float, float, float, float, float, bool, float, int]:
    """All fields of a serialized ``psmeid_msgs/PlantSample``.

    Returns:
        (stamp_ns, sample_index, tip_displacement, tip_velocity, tip_acceleration,
        wave_force, damper_force, spring_force, damper_velocity, switch_released,
        local_error, plant_state).

    Raises:
        BagError: the data is too short for a PlantSample.
    """
    try:
        if len(data) == _PLANT.size and data[1] == 1 and data[12] == 1:  # LE, frame_id ""
            _, sec, nsec, _, *rest = _PLANT.unpack(data)
        else:
            e = _endian(data)
            sec, nsec = (_BE if e == ">" else _LE).unpack_from(data, 4)
            rest = list(_PLANT_BODY[e].unpack_from(data, 4 + _after_header(data, e)))
    except (struct.error, IndexError):
        raise BagError(f"CDR message of {len(data)} bytes is too short for a PlantSample") from None
    k, d, v, a, fw, fd, fs, vd, rel, err, state = rest
    return (int(sec) * _NS + int(nsec), k, d, v, a, fw, fd, fs, vd, bool(rel), err, state)


def plant_sample_state(data: bytes | memoryview) -> int:
    """``plant_state`` of a serialized ``psmeid_msgs/PlantSample`` (one byte read for the
    suite's own little-endian, empty-frame_id layout).

    Raises:
        BagError: the data is too short for a PlantSample.
    """
    if len(data) == _PLANT.size and data[1] == 1 and data[12] == 1:
        return int(data[-1])
    return int(unpack_plant_sample(data)[11])


def plant_sample_index_state(data: bytes | memoryview) -> tuple[int, int]:
    """``(sample_index, plant_state)`` of a serialized ``psmeid_msgs/PlantSample``.

    Raises:
        BagError: the data is too short for a PlantSample.
    """
    fields = unpack_plant_sample(data)
    return int(fields[1]), int(fields[11])


def pack_plant_sample(
    stamp: int,
    sample_index: int,
    tip_displacement: float,
    tip_velocity: float,
    tip_acceleration: float,
    wave_force: float,
    damper_force: float,
    spring_force: float,
    damper_velocity: float,
    switch_released: bool,
    local_error: float,
    plant_state: int,
) -> bytes:
    """A serialized ``psmeid_msgs/PlantSample`` (stamp in ns, empty frame_id)."""
    sec, nsec = divmod(stamp, _NS)
    return _PLANT.pack(
        _ENCAP_LE,
        sec,
        nsec,
        1,
        sample_index,
        tip_displacement,
        tip_velocity,
        tip_acceleration,
        wave_force,
        damper_force,
        spring_force,
        damper_velocity,
        switch_released,
        local_error,
        plant_state,
    )


def pack_trigger_status(
    stamp: int,
    sample_index: int,
    state: int,
    detector_value: float,
    debounce_count: int,
    delay_remaining: int,
    faults: int,
    release_free_until: int,
) -> bytes:
    """A serialized ``psmeid_msgs/TriggerStatus`` (stamp in ns, empty frame_id)."""
    sec, nsec = divmod(stamp, _NS)
    return _STATUS.pack(
        _ENCAP_LE,
        sec,
        nsec,
        1,
        sample_index,
        state,
        detector_value,
        debounce_count,
        delay_remaining,
        faults,
        release_free_until,
    )


def pack_clock(stamp: int) -> bytes:
    """A serialized ``rosgraph_msgs/Clock`` (ns)."""
    sec, nsec = divmod(stamp, _NS)
    return _CLOCK.pack(_ENCAP_LE, sec, nsec)
