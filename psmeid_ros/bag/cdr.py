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

``PlantSampleBatch`` (N samples, struct of arrays; offsets from the end of the
encapsulation header, the 8 float64 sequences 4-byte length + 8-aligned data)::

    16 uint64 first_sample_index | 24 uint64 sample_period_ns | 32 uint32 count
    36 8 x float64[N] (tip_displacement .. damper_velocity, local_error)
    bool[N] switch_released | uint8[N] plant_state

``TriggerStatus`` (empty frame_id, 68 bytes)::

    ... 20 uint64 sample_index | 28 uint8 state + 7 pad | 36 float64 detector_value
    44 uint32 debounce_count | 48 uint32 delay_remaining | 52 uint32 faults | 56 4 pad
    60 uint64 release_free_until
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from psmeid_ros.errors import BagError
from psmeid_ros.interfaces.messages import (
    PLANT_SAMPLE_FIELDS,
    TRIGGER_STATUS_FIELDS,
    cdr_body_format,
)

__all__ = [
    "BATCH_FLOATS",
    "PlantBatch",
    "header_u64",
    "pack_clock",
    "pack_plant_batch",
    "pack_plant_batch_decoded",
    "pack_plant_sample",
    "pack_trigger_status",
    "plant_batch_end",
    "plant_sample_index_state",
    "plant_sample_state",
    "stamp_ns",
    "status_index_state",
    "unbatch_plant_batch",
    "unbatch_plant_messages",
    "unbatch_plant_samples",
    "unpack_plant_batch",
    "unpack_plant_sample",
    "unpack_release_command",
    "unpack_trigger_status",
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


_RELEASE = struct.Struct("<4siIIB3xQQiII4xd")


def pack_release_command(
    stamp: int,
    answers_sample: int,
    detection_sample: int,
    detection_stamp: int,
    delay_samples: int,
    delay: float,
) -> bytes:
    """A serialized ``psmeid_msgs/ReleaseCommand`` (little-endian, empty frame_id, zero
    padding: the bytes Fast DDS carries for the same message).

    Args:
        stamp: sim time of the sample the command was sent at, ns.
        answers_sample: the due sample.
        detection_sample: the sample of the detection.
        detection_stamp: its sim time, ns.
        delay_samples: samples from detection to the release.
        delay: the same in s.
    """
    sec, nsec = divmod(stamp, _NS)
    dsec, dnsec = divmod(detection_stamp, _NS)
    return _RELEASE.pack(
        _ENCAP_LE, sec, nsec, 1, 0, answers_sample, detection_sample, dsec, dnsec,
        delay_samples, delay,
    )  # fmt: skip


def pack_clock(stamp: int) -> bytes:
    """A serialized ``rosgraph_msgs/Clock`` (ns)."""
    sec, nsec = divmod(stamp, _NS)
    return _CLOCK.pack(_ENCAP_LE, sec, nsec)


#: The float64 sequences of ``PlantSampleBatch``, in message order (= ``FLOAT_FIELDS``).
BATCH_FLOATS: tuple[str, ...] = (
    "tip_displacement",
    "tip_velocity",
    "tip_acceleration",
    "wave_force",
    "damper_force",
    "spring_force",
    "damper_velocity",
    "local_error",
)
_BATCH_HEAD = struct.Struct("<4siIIx3xQQI")
assert _BATCH_HEAD.size == 40


@dataclass(frozen=True)
class PlantBatch:
    """A decoded ``psmeid_msgs/PlantSampleBatch``.

    Attributes:
        stamp_ns: sim time of the first sample, ns.
        first_sample_index: k of the first sample.
        sample_period_ns: ns between two samples.
        floats: (8, N) float64 in :data:`BATCH_FLOATS` order (SI, as PlantSample).
        switch_released: (N,) bool.
        plant_state: (N,) uint8.
    """

    stamp_ns: int
    first_sample_index: int
    sample_period_ns: int
    floats: NDArray[np.float64]
    switch_released: NDArray[np.bool_]
    plant_state: NDArray[np.uint8]

    @property
    def count(self) -> int:
        """Samples in the batch."""
        return int(self.plant_state.size)

    @property
    def sample_index(self) -> NDArray[np.int64]:
        """k of each sample."""
        return np.arange(self.count, dtype=np.int64) + self.first_sample_index


def pack_plant_batch(
    stamp: int,
    first_sample_index: int,
    sample_period_ns: int,
    outputs: NDArray[np.float64],
    local_error: NDArray[np.float64],
    switch_released: NDArray[np.bool_],
    plant_state: NDArray[np.uint8],
) -> bytes:
    """A serialized ``psmeid_msgs/PlantSampleBatch`` (little-endian, empty frame_id).

    Args:
        stamp: sim time of the first sample, ns.
        first_sample_index: k of the first sample.
        sample_period_ns: ns between two samples.
        outputs: (N, 7) in OUTPUT_NAMES order.
        local_error: (N,).
        switch_released: (N,) bool.
        plant_state: (N,) uint8.
    """
    n = len(local_error)
    tmpl = _BATCH_TEMPLATES.get(n)
    if tmpl is None:
        tmpl = _BATCH_TEMPLATES[n] = _batch_template(n)
    buf = bytearray(tmpl)
    sec, nsec = divmod(stamp, _NS)
    _BATCH_HEAD.pack_into(buf, 0, _ENCAP_LE, sec, nsec, 1, first_sample_index, sample_period_ns, n)
    # the 8 float sequences as one (8, n + 1) view: the last column holds each next
    # sequence's length and padding (the template's), the data goes into the first n
    floats = np.frombuffer(buf, dtype="<f8", count=8 * (n + 1), offset=44).reshape(8, n + 1)
    floats[:7, :n] = np.asarray(outputs, dtype=np.float64).T
    floats[7, :n] = local_error
    end = 104 + 64 * n  # the bool data
    np.frombuffer(buf, dtype=np.uint8, count=n, offset=end)[:] = switch_released
    np.frombuffer(buf, dtype=np.uint8, count=n, offset=end + n + (-n % 4) + 4)[:] = plant_state
    return bytes(buf)


def pack_plant_batch_decoded(
    stamp: int,
    first_sample_index: int,
    sample_period_ns: int,
    outputs: NDArray[np.float64],
    local_error: NDArray[np.float64],
    switch_released: NDArray[np.bool_],
    plant_state: NDArray[np.uint8],
) -> tuple[bytes, PlantBatch]:
    """:func:`pack_plant_batch`, and the same message decoded as :func:`unpack_plant_batch`
    decodes it (its floats a view of the bytes; ``switch_released`` and ``plant_state``
    the given arrays, which the caller must not change afterwards), without parsing the
    bytes again."""
    data = pack_plant_batch(
        stamp,
        first_sample_index,
        sample_period_ns,
        outputs,
        local_error,
        switch_released,
        plant_state,
    )
    n = len(local_error)
    floats = np.frombuffer(data, dtype="<f8", count=8 * (n + 1), offset=44)
    batch = PlantBatch(
        stamp,
        first_sample_index,
        sample_period_ns,
        floats.reshape(8, n + 1)[:, :n],
        switch_released,
        plant_state,
    )
    return data, batch


#: batch size -> a serialized batch of that size with every length and padding set
_BATCH_TEMPLATES: dict[int, bytes] = {}


def _batch_template(n: int) -> bytes:
    """A ``PlantSampleBatch`` of ``n`` samples, all zero but its counts (the layout
    :func:`pack_plant_batch` fills in: body offset 36 the first sequence length, data at
    40; each next length sits 8-aligned, so its data follows 4 bytes of padding)."""
    length = struct.pack("<I", n)
    zeros = bytes(8 * n)
    parts = [_BATCH_HEAD.pack(_ENCAP_LE, 0, 0, 1, 0, 0, n)]
    for i in range(8):
        parts.append(length if i == 0 else length + b"\0\0\0\0")
        parts.append(zeros)
    parts.append(length)
    parts.append(bytes(n))
    parts.append(b"\0" * (-n % 4) + length)  # the bool data starts 4-aligned
    parts.append(bytes(n))
    return b"".join(parts)


def unpack_plant_batch(data: bytes | memoryview) -> PlantBatch:
    """All fields of a serialized ``psmeid_msgs/PlantSampleBatch`` (either byte order,
    any frame_id).

    Raises:
        BagError: the data is too short or inconsistent for a PlantSampleBatch.
    """
    if len(data) >= 40 and data[1] == 1 and data[12] == 1:  # the suite's own layout
        _, sec, nsec, _, first, period, count = _BATCH_HEAD.unpack_from(data)
        n = count
        end = 104 + 64 * n  # the bool data, after 8 sequences and its length
        if len(data) >= end + 2 * n + (-n % 4) + 4:
            # the 8 float sequences are 8 (n + 1) bytes apart: one (8, n + 1) view, whose
            # last column is each next sequence's length and padding
            floats = np.frombuffer(data, dtype="<f8", count=8 * (n + 1), offset=44)
            flags = np.frombuffer(data, dtype=np.uint8, count=n, offset=end)
            pad = -n % 4
            return PlantBatch(
                int(sec) * _NS + int(nsec),
                int(first),
                int(period),
                floats.reshape(8, n + 1)[:, :n],
                flags.astype(bool),
                np.frombuffer(data, dtype=np.uint8, count=n, offset=end + n + pad + 4).copy(),
            )
    try:
        e = _endian(data)
        sec, nsec = (_BE if e == ">" else _LE).unpack_from(data, 4)
        off = _after_header(data, e)  # body offset of first_sample_index
        first, period, count = struct.unpack_from(e + "QQI", data, 4 + off)
        off += 20
        f8 = np.dtype(e + "f8")
        floats = np.empty((8, count))
        for i in range(8):
            off = _align(off, 4)
            (n,) = struct.unpack_from(e + "I", data, 4 + off)
            off = _align(off + 4, 8)
            if n != count or 4 + off + 8 * n > len(data):
                raise BagError(f"PlantSampleBatch sequence {BATCH_FLOATS[i]} holds {n} of {count}")
            floats[i] = np.frombuffer(data, dtype=f8, count=n, offset=4 + off)
            off += 8 * n
        small = []
        for name in ("switch_released", "plant_state"):
            off = _align(off, 4)
            (n,) = struct.unpack_from(e + "I", data, 4 + off)
            off += 4
            if n != count or 4 + off + n > len(data):
                raise BagError(f"PlantSampleBatch sequence {name} holds {n} of {count}")
            small.append(np.frombuffer(data, dtype=np.uint8, count=n, offset=4 + off).copy())
            off += n
    except (struct.error, IndexError, ValueError):
        raise BagError(
            f"CDR message of {len(data)} bytes is too short for a PlantSampleBatch"
        ) from None
    return PlantBatch(
        int(sec) * _NS + int(nsec),
        int(first),
        int(period),
        floats,
        small[0].astype(bool),
        small[1],
    )


_PLANT_DTYPE = np.dtype(
    {
        "names": ["encap", "sec", "nsec", "flen", "frame", "k", "f", "rel", "err", "state"],
        "formats": ["V4", "<i4", "<u4", "<u4", "V4", "<u8", ("<f8", 7), "?", "<f8", "u1"],
        "offsets": [0, 4, 8, 12, 16, 20, 28, 84, 92, 100],
        "itemsize": 101,
    }
)


def unbatch_plant_samples(data: bytes | memoryview) -> tuple[list[bytes], list[int]]:
    """The samples of a serialized ``PlantSampleBatch`` as serialized ``PlantSample``
    messages (the bytes :func:`pack_plant_sample` makes), with their stamps in ns.

    Raises:
        BagError: the data is not a PlantSampleBatch.
    """
    return unbatch_plant_batch(unpack_plant_batch(data))


#: samples -> the bytes of that many PlantSample records with their constant fields set
_UNBATCH_TEMPLATES: dict[int, bytes] = {}


def unbatch_plant_batch(b: PlantBatch) -> tuple[list[bytes], list[int]]:
    """:func:`unbatch_plant_samples` of a batch already decoded."""
    n = b.count
    tmpl = _UNBATCH_TEMPLATES.get(n)
    if tmpl is None:
        base = np.zeros(n, dtype=_PLANT_DTYPE)
        base["encap"] = np.frombuffer(_ENCAP_LE, dtype="V4")[0]
        base["flen"] = 1
        tmpl = _UNBATCH_TEMPLATES[n] = base.tobytes()
    rec = np.frombuffer(bytearray(tmpl), dtype=_PLANT_DTYPE)  # a writable copy
    stamps = b.stamp_ns + np.arange(n, dtype=np.int64) * b.sample_period_ns
    rec["sec"], rec["nsec"] = np.divmod(stamps, _NS)
    rec["k"] = np.arange(b.first_sample_index, b.first_sample_index + n, dtype=np.int64)
    rec["f"] = b.floats[:7].T
    rec["rel"] = b.switch_released
    rec["err"] = b.floats[7]
    rec["state"] = b.plant_state
    buf = rec.tobytes()
    size = _PLANT.size
    return [buf[i * size : (i + 1) * size] for i in range(n)], stamps.tolist()


#: samples per batch -> the record dtype of a whole PlantSampleBatch in the suite's layout
_BATCH_DTYPES: dict[int, np.dtype[Any]] = {}


def _batch_dtype(n: int) -> np.dtype[Any]:
    """A serialized ``PlantSampleBatch`` of ``n`` samples in the suite's layout (little
    endian, empty frame_id; see :func:`_batch_template`) as one record."""
    dt = _BATCH_DTYPES.get(n)
    if dt is None:
        end = 104 + 64 * n
        fields = {  # name: (format, offset)
            "le": ("u1", 1),
            "sec": ("<i4", 4),
            "nsec": ("<u4", 8),
            "flen": ("<u4", 12),
            "first": ("<u8", 20),
            "period": ("<u8", 28),
            "count": ("<u4", 36),
            "f": (("<f8", (8, n + 1)), 44),
            "rel": (("u1", (n,)), end),
            "state": (("u1", (n,)), end + n + (-n % 4) + 4),
        }
        dt = _BATCH_DTYPES[n] = np.dtype(
            {
                "names": list(fields),
                "formats": [f for f, _ in fields.values()],
                "offsets": [o for _, o in fields.values()],
                "itemsize": end + 2 * n + (-n % 4) + 4,
            }
        )
    return dt


def unbatch_plant_messages(
    messages: Sequence[bytes],
) -> tuple[list[bytes], list[int], list[tuple[int, int]]] | None:
    """:func:`unbatch_plant_samples` of several serialized batches at once: their
    samples' PlantSample messages in order with their stamps, ns, and per batch (its last
    sample's index, that sample's plant_state). The same bytes as batch by batch, with a
    few array operations for all of them (a bag writer's poll); None unless every batch
    has the suite's layout (what :func:`pack_plant_batch` makes) and one nonzero size."""
    if not messages or len(messages[0]) < 40:
        return None
    (n,) = struct.unpack_from("<I", messages[0], 36)
    dt = _batch_dtype(n)
    if n == 0 or set(map(len, messages)) != {dt.itemsize}:
        return None
    b = np.frombuffer(b"".join(messages), dtype=dt)
    if not ((b["le"] == 1) & (b["flen"] == 1) & (b["count"] == n)).all():
        return None
    count = len(b) * n
    tmpl = _UNBATCH_TEMPLATES.get(count)
    if tmpl is None:
        base = np.zeros(count, dtype=_PLANT_DTYPE)
        base["encap"] = np.frombuffer(_ENCAP_LE, dtype="V4")[0]
        base["flen"] = 1
        tmpl = _UNBATCH_TEMPLATES[count] = base.tobytes()
    rec = np.frombuffer(bytearray(tmpl), dtype=_PLANT_DTYPE)  # a writable copy
    i = np.arange(n, dtype=np.int64)
    start = b["sec"].astype(np.int64) * _NS + b["nsec"]
    stamps = (start[:, None] + i * b["period"].astype(np.int64)[:, None]).ravel()
    rec["sec"], rec["nsec"] = np.divmod(stamps, _NS)
    k = b["first"].astype(np.int64)
    rec["k"] = (k[:, None] + i).ravel()
    f = b["f"]
    rec["f"] = f[:, :7, :n].transpose(0, 2, 1).reshape(count, 7)
    rec["rel"] = (b["rel"] != 0).ravel()
    rec["err"] = f[:, 7, :n].ravel()
    rec["state"] = b["state"].ravel()
    buf = rec.tobytes()
    size = _PLANT.size
    ends = list(zip((k + n - 1).tolist(), b["state"][:, -1].tolist(), strict=True))
    return [buf[j * size : (j + 1) * size] for j in range(count)], stamps.tolist(), ends


def plant_batch_end(data: bytes | memoryview) -> tuple[int, int, int]:
    """``(first_sample_index, last_sample_index, plant_state of the last sample)`` of a
    serialized ``psmeid_msgs/PlantSampleBatch`` (what the logger needs per message).

    Raises:
        BagError: the data is too short for a PlantSampleBatch.
    """
    b = unpack_plant_batch(data)
    if b.count == 0:
        return b.first_sample_index, b.first_sample_index - 1, 0
    return b.first_sample_index, b.first_sample_index + b.count - 1, int(b.plant_state[-1])


#: TriggerStatus after its header: uint64, uint8, (pad), float64, 3 x uint32, (pad), uint64.
_STATUS_BODY = {e: struct.Struct(e + cdr_body_format(TRIGGER_STATUS_FIELDS)) for e in "<>"}
#: ReleaseCommand after its header: 2 x uint64, Time (int32, uint32), uint32, (pad), float64.
_RELEASE_BODY = {e: struct.Struct(e + "QQiII4xd") for e in "<>"}


def unpack_trigger_status(
    data: bytes | memoryview,
) -> tuple[int, int, int, float, int, int, int, int]:
    """All fields of a serialized ``psmeid_msgs/TriggerStatus`` (either byte order, any
    frame_id).

    Returns:
        (stamp_ns, sample_index, state, detector_value, debounce_count, delay_remaining,
        faults, release_free_until).

    Raises:
        BagError: the data is too short for a TriggerStatus.
    """
    try:
        e = _endian(data)
        sec, nsec = (_BE if e == ">" else _LE).unpack_from(data, 4)
        k, state, det, deb, rem, faults, free = _STATUS_BODY[e].unpack_from(
            data, 4 + _after_header(data, e)
        )
    except (struct.error, IndexError):
        raise BagError(f"CDR message of {len(data)} bytes is too short for a status") from None
    return int(sec) * _NS + int(nsec), k, state, det, deb, rem, faults, free


def unpack_release_command(
    data: bytes | memoryview,
) -> tuple[int, int, int, int, int, float]:
    """All fields of a serialized ``psmeid_msgs/ReleaseCommand`` (either byte order, any
    frame_id).

    Returns:
        (stamp_ns, answers_sample, detection_sample, detection_stamp_ns, delay_samples,
        delay in s).

    Raises:
        BagError: the data is too short for a ReleaseCommand.
    """
    try:
        e = _endian(data)
        sec, nsec = (_BE if e == ">" else _LE).unpack_from(data, 4)
        due, det, dsec, dnsec, n, delay = _RELEASE_BODY[e].unpack_from(
            data, 4 + _after_header(data, e)
        )
    except (struct.error, IndexError):
        raise BagError(
            f"CDR message of {len(data)} bytes is too short for a ReleaseCommand"
        ) from None
    return int(sec) * _NS + int(nsec), due, det, int(dsec) * _NS + int(dnsec), n, delay
