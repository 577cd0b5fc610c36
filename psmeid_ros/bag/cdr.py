"""The few bytes of a CDR message the logger reads without decoding it.

Every suite message starts with a ``builtin_interfaces/Time`` (``std_msgs/Header.stamp``,
or ``rosgraph_msgs/Clock.clock``): after the 4-byte encapsulation header come ``int32 sec``
and ``uint32 nanosec``, in the byte order the encapsulation names.
"""

from __future__ import annotations

import struct

from psmeid_ros.errors import BagError

__all__ = ["header_u64", "plant_sample_index_state", "stamp_ns"]

_LE = struct.Struct("<iI")
_BE = struct.Struct(">iI")


def stamp_ns(data: bytes | memoryview) -> int:
    """Leading ``builtin_interfaces/Time`` of a CDR message, in ns.

    Raises:
        BagError: the data is too short or not plain/XCDR CDR.
    """
    if len(data) < 12:
        raise BagError(f"CDR message of {len(data)} bytes has no time stamp")
    kind = data[1]
    if kind in (0, 2, 6, 8):  # CDR_BE, PL_CDR_BE, CDR2_BE, D_CDR2_BE
        sec, nsec = _BE.unpack_from(data, 4)
    elif kind in (1, 3, 7, 9):
        sec, nsec = _LE.unpack_from(data, 4)
    else:
        raise BagError(f"unknown CDR encapsulation 0x{data[0]:02x}{data[1]:02x}")
    return sec * 1_000_000_000 + nsec


def _align(offset: int, size: int) -> int:
    return (offset + size - 1) // size * size


def _header_end(data: bytes | memoryview, endian: str) -> int:
    """Body offset (from the end of the encapsulation) just after ``std_msgs/Header``."""
    (length,) = struct.unpack_from(endian + "I", data, 12)
    return 8 + 4 + length


def _endian(data: bytes | memoryview) -> str:
    return ">" if data[1] in (0, 2, 6, 8) else "<"


def header_u64(data: bytes | memoryview) -> int:
    """The ``uint64`` right after a leading ``std_msgs/Header`` (``sample_index`` of
    PlantSample and TriggerStatus).

    Raises:
        BagError: the data is too short.
    """
    try:
        e = _endian(data)
        off = _align(_header_end(data, e), 8)
        return int(struct.unpack_from(e + "Q", data, 4 + off)[0])
    except (struct.error, IndexError):
        raise BagError(f"CDR message of {len(data)} bytes is too short for a header") from None


def plant_sample_index_state(data: bytes | memoryview) -> tuple[int, int]:
    """``(sample_index, plant_state)`` of a serialized ``psmeid_msgs/PlantSample``.

    Layout after the header: uint64 sample_index, 7 float64, bool switch_released,
    float64 local_error (aligned to 8), uint8 plant_state.

    Raises:
        BagError: the data is too short for a PlantSample.
    """
    try:
        e = _endian(data)
        off = _align(_header_end(data, e), 8)
        (k,) = struct.unpack_from(e + "Q", data, 4 + off)
        off = _align(off + 8 + 7 * 8 + 1, 8) + 8
        return int(k), int(data[4 + off])
    except (struct.error, IndexError):
        raise BagError(f"CDR message of {len(data)} bytes is too short for a PlantSample") from None
