"""Check and rebuild a rosbag2 MCAP bag from what is on disk (pure: no rclpy).

A logger killed with SIGKILL leaves a ``.mcap`` without its summary, footer and
``metadata.yaml``; a disk error or a flipped bit leaves a chunk that fails its CRC. This
module reads such a file record by record and

- :func:`scan_mcap` says what is in it and what is damaged (:class:`McapScan`): every
  chunk is checked against its CRC, the data section against the DataEnd CRC, the summary
  against the footer's CRC; a file that ends early is reported with the byte it ends at;
- :func:`check_mcap` raises :class:`~psmeid_ros.errors.BagError` for anything but an
  intact, closed file (``read_run`` and ``verify_crcs`` call it first, so a damaged bag
  is never decoded into plausible wrong numbers);
- :func:`repair_bag` writes a clean bag — the messages of every complete chunk whose CRC
  is valid, in file order and byte for byte, with a fresh summary, indexes and a
  ``metadata.yaml`` (version 9) counted from what was written, like ``ros2 bag reindex`` —
  and returns a :class:`RepairReport` of what was recovered per topic and what was
  dropped. The damaged input is never modified.

The chunk a writer was filling when it was killed is the file's last record, its length
still the writer's placeholder (``2**64 - 1``). An uncompressed one streams to disk as
it fills (the suite's writer, foxglove-sdk's mcap-rust), so its complete schema, channel
and message records are kept too (there is no CRC to check them against: the writer
computes it when it closes the chunk); the start of a record it did not finish is not.
Such a file "was not closed"; it is not called damaged.

Records are framed here (opcode, length) and decoded with the ``mcap`` library's record
classes and chunk reader (``mcap.stream_reader.get_chunk_data_stream``/``breakup_chunk``,
CRC validated). After broken framing the scan looks for the next chunk whose CRC checks
out, so one damaged length field does not lose the rest of the file.
"""

from __future__ import annotations

import contextlib
import mmap
import struct
import zlib
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from typing import IO, Any

import yaml

import psmeid_ros
from psmeid_ros.bag.layout import CUSTOM_DATA_RECORD, custom_data, find_mcap, read_metadata
from psmeid_ros.bag.writer import prepare_bag_dir
from psmeid_ros.errors import BagError, shown

__all__ = [
    "PROFILE",
    "DroppedChunk",
    "McapScan",
    "RepairReport",
    "check_mcap",
    "find_mcap",
    "repair_bag",
    "scan_mcap",
]

#: MCAP header profile of ROS 2 bags.
PROFILE = "ros2"
#: Chunk bound of the repaired file, bytes (the logger's default).
REPAIR_CHUNK_SIZE = 64 * 1024

_MAGIC = b"\x89MCAP0\r\n"
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 1, 2, 3, 4, 5, 6
_OP_MESSAGE_INDEX, _OP_ATTACHMENT, _OP_METADATA, _OP_DATA_END = 7, 9, 12, 15
#: The record length an MCAP writer leaves in a chunk it has not closed yet (mcap-rust).
_UNFINISHED = 2**64 - 1
_KNOWN_OPS = frozenset(range(1, 16))
_OP_NAMES = {
    1: "Header",
    2: "Footer",
    3: "Schema",
    4: "Channel",
    5: "Message",
    6: "Chunk",
    7: "MessageIndex",
    8: "ChunkIndex",
    9: "Attachment",
    10: "AttachmentIndex",
    11: "Statistics",
    12: "Metadata",
    13: "MetadataIndex",
    14: "SummaryOffset",
    15: "DataEnd",
}
_REC_HEAD = struct.Struct("<BQ")
_CHUNK_HEAD = struct.Struct("<QQQII")  # start, end, uncompressed size, crc, compression len


def _s(ns: int) -> str:
    return f"{ns * 1e-9:.6f}"


@dataclass(frozen=True)
class DroppedChunk:
    """A chunk that could not be kept.

    Attributes:
        offset: byte offset of the chunk record in the ``.mcap``.
        length: bytes of the record on disk (to the end of the file if it is cut short).
        start_ns, end_ns: log-time range its header claims, ns.
        reason: why it was dropped.
        messages: messages it held per channel id: from the message-index records that
            follow it when they are there, else counted leniently in its damaged records
            (a lower bound; empty if even that failed).
        unfinished: the chunk its writer was still filling when it stopped (the file's
            last record, its length still the placeholder): a file that was not closed,
            not damage.
    """

    offset: int
    length: int
    start_ns: int
    end_ns: int
    reason: str
    messages: dict[int, int] = field(default_factory=dict)
    unfinished: bool = False


@dataclass
class McapScan:
    """What one ``.mcap`` holds, record by record (see :func:`scan_mcap`).

    Attributes:
        path: the file.
        size: its size, bytes.
        profile, library: from its header record.
        schemas, channels: every definition found (chunks, top level, intact summary),
            by id (``mcap.records.Schema`` / ``Channel``).
        counts: readable messages per channel id (kept chunks and top-level messages).
        start_ns, end_ns: log-time range of the readable messages (0, 0: none).
        chunks_ok: chunks whose CRC checked out (or that carry none).
        dropped: chunks that cannot be kept.
        problems: every defect found, one line each, in file order.
        closed: the file ends with a footer and the closing magic.
        summary: ``intact``, ``damaged``, ``absent`` (closed without one) or ``missing``.
        data_crc: ``ok``, ``none`` (not recorded), ``mismatch`` or ``missing`` (no DataEnd).
        metadata: the MCAP metadata records, by name.
        orphans: messages whose channel record was lost, per channel id.
        salvaged: messages read from the complete records of an unfinished last chunk
            (a writer stopped while filling it; counted in ``counts``, no CRC to check).
        salvage_tail: bytes after those records in that chunk (part of one record).
        unfinished_at: byte offset of that chunk (None: there is none, or it was dropped).
        salvage_cut: that chunk was cut short by the end of the file (its writer had
            closed it; the rest of the file is lost), not left unfinished by its writer.
    """

    path: Path
    size: int
    profile: str = ""
    library: str = ""
    schemas: dict[int, Any] = field(default_factory=dict)
    channels: dict[int, Any] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)
    start_ns: int = 0
    end_ns: int = 0
    chunks_ok: int = 0
    dropped: list[DroppedChunk] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    closed: bool = False
    summary: str = "missing"
    data_crc: str = "missing"
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    orphans: dict[int, int] = field(default_factory=dict)
    salvaged: int = 0
    salvage_tail: int = 0
    unfinished_at: int | None = None
    salvage_cut: bool = False

    @property
    def intact(self) -> bool:
        """Closed, and nothing damaged or dropped."""
        return self.closed and not self.problems

    @property
    def message_count(self) -> int:
        """Readable messages (on known channels)."""
        return sum(n for cid, n in self.counts.items() if cid in self.channels)

    def topic_counts(self) -> dict[str, int]:
        """Readable messages per topic (channels without messages included, as 0)."""
        out: dict[str, int] = {}
        for cid, ch in self.channels.items():
            out[ch.topic] = out.get(ch.topic, 0) + self.counts.get(cid, 0)
        return out

    def topic_of(self, channel_id: int) -> str:
        """Topic name of a channel id (``channel <id>`` when its record was lost)."""
        ch = self.channels.get(channel_id)
        return ch.topic if ch is not None else f"channel {channel_id}"

    def describe_dropped(self, chunk: DroppedChunk) -> str:
        """One line: where the chunk was, its time range, what it held and why it went."""
        held = ", ".join(f"{self.topic_of(c)} {n}" for c, n in sorted(chunk.messages.items()))
        total = sum(chunk.messages.values())
        what = f"{total} message(s): {held}" if held else "contents unknown"
        return (
            f"chunk at byte {chunk.offset} ({chunk.length} bytes, log time "
            f"{_s(chunk.start_ns)}-{_s(chunk.end_ns)} s, {what}): {chunk.reason}"
        )


@dataclass(frozen=True)
class _Item:
    offset: int
    length: int
    op: int
    record: Any
    inner: list[Any] | None = None  # records of a kept chunk
    unfinished: bool = False  # inner: the complete records of the unfinished last chunk


#: Fields of ``rosbag2_bagfile_information`` the readers need, with their types.
_METADATA_FIELDS: dict[str, type | tuple[type, ...]] = {
    "version": int,
    "storage_identifier": str,
    "relative_file_paths": list,
    "message_count": int,
    "topics_with_message_count": list,
}


def metadata_problem(directory: Path) -> str | None:
    """What is wrong with a bag directory's ``metadata.yaml`` (None: fine, or absent).

    A zeroed, garbage or list-valued file, or one without the fields the readers need,
    is a problem: the bag needs repair (``psmeid bag repair`` writes a new one).
    """
    meta = directory / "metadata.yaml"
    if not meta.exists():
        return None
    try:
        text = meta.read_text(encoding="utf-8")
        data = yaml.safe_load(text)
    except (OSError, UnicodeDecodeError) as exc:
        return f"cannot be read ({getattr(exc, 'strerror', None) or type(exc).__name__})"
    except (yaml.YAMLError, ValueError, RecursionError):
        return "is not valid YAML"
    if not isinstance(data, dict) or not isinstance(data.get("rosbag2_bagfile_information"), dict):
        found = type(data).__name__ if data is not None else "empty"
        return f"is not rosbag2 metadata (no 'rosbag2_bagfile_information' mapping; {found})"
    info = data["rosbag2_bagfile_information"]
    for key, want in _METADATA_FIELDS.items():
        value = info.get(key)
        if not isinstance(value, want) or isinstance(value, bool):
            return f"has no valid '{key}' (found {shown(value, 40)})"
    return None


# --------------------------------------------------------------------------- scanning
def _open(path: Path) -> IO[bytes]:
    try:
        return path.open("rb")
    except OSError as exc:
        raise BagError(f"cannot open bag file '{path}': {exc.strerror}") from None


def _parse(op: int, body: bytes) -> Any:
    """Decode one record body with the ``mcap`` record classes (exact length checked)."""
    from mcap import records as r
    from mcap.data_stream import ReadDataStream

    classes: dict[int, Any] = {
        _OP_HEADER: r.Header,
        _OP_FOOTER: r.Footer,
        _OP_SCHEMA: r.Schema,
        _OP_CHANNEL: r.Channel,
        _OP_CHUNK: r.Chunk,
        7: r.MessageIndex,
        8: r.ChunkIndex,
        _OP_ATTACHMENT: r.Attachment,
        10: r.AttachmentIndex,
        11: r.Statistics,
        _OP_METADATA: r.Metadata,
        13: r.MetadataIndex,
        14: r.SummaryOffset,
        _OP_DATA_END: r.DataEnd,
    }
    stream = ReadDataStream(BytesIO(body))
    if op == _OP_MESSAGE:
        if len(body) < 22:
            raise ValueError("message record shorter than its fixed fields")
        rec = r.Message.read(stream, len(body))
    else:
        rec = classes[op].read(stream)
    if stream.count > len(body):
        raise ValueError("record body shorter than its fields")
    if op in (_OP_CHUNK, _OP_SCHEMA, _OP_CHANNEL, _OP_METADATA) and stream.count != len(body):
        raise ValueError(f"{stream.count} of {len(body)} record bytes used")
    if op == _OP_CHUNK:
        clen = len(rec.compression.encode())
        (dlen,) = struct.unpack_from("<Q", body, _CHUNK_HEAD.size + clen)
        if _CHUNK_HEAD.size + clen + 8 + dlen != len(body):
            raise ValueError("chunk data length disagrees with the record length")
    return rec


def _check_chunk(chunk: Any, inner: list[Any]) -> str | None:
    """A chunk's header fields that its CRC does not cover, checked against its records."""
    times = [int(r.log_time) for r in inner if type(r).__name__ == "Message"]
    if times and (min(times), max(times)) != (chunk.message_start_time, chunk.message_end_time):
        return "its header's log-time range disagrees with its messages"
    if not chunk.compression and chunk.uncompressed_size != len(chunk.data):
        return "its header's size disagrees with its data"
    return None


def _chunk_records(chunk: Any) -> list[Any]:
    """The records of a chunk, CRC validated (raises on damage)."""
    from mcap.stream_reader import breakup_chunk

    if len(chunk.data) == 0 and chunk.uncompressed_size:
        raise ValueError("chunk without data")
    return list(breakup_chunk(chunk, validate_crc=True))


def _lenient_counts(data: bytes) -> dict[int, int]:
    """Message records per channel id in uncompressed chunk bytes, read as far as they go."""
    out: dict[int, int] = {}
    pos = 0
    while pos + 9 <= len(data):
        op, length = _REC_HEAD.unpack_from(data, pos)
        end = pos + 9 + length
        if op not in _KNOWN_OPS or end > len(data):
            break
        if op == _OP_MESSAGE and length >= 22:
            (cid,) = struct.unpack_from("<H", data, pos + 9)
            out[cid] = out.get(cid, 0) + 1
        pos = end
    return out


def _salvage(data: bytes) -> tuple[list[Any], int]:
    """The complete schema, channel and message records at the start of an unfinished
    chunk's (uncompressed) bytes, and how many bytes they take: its writer wrote them in
    full before it stopped; what follows is the start of one record at most."""
    out: list[Any] = []
    pos = 0
    while pos + 9 <= len(data):
        op, length = _REC_HEAD.unpack_from(data, pos)
        end = pos + 9 + length
        if op not in (_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE) or end > len(data):
            break
        try:
            out.append(_parse(op, bytes(data[pos + 9 : end])))
        except Exception:  # not a record after all: stop here
            break
        pos = end
    return out, pos


def _chunk_head(buf: Any, offset: int, avail: int) -> tuple[int, int, int, bytes]:
    """(start_ns, end_ns, uncompressed size, raw record data as far as present) of a chunk
    record at ``offset`` whose header fields are readable (zeros when they are not)."""
    body = offset + 9
    if avail < 9 + _CHUNK_HEAD.size:
        return 0, 0, 0, b""
    start, end, usize, _, clen = _CHUNK_HEAD.unpack_from(buf, body)
    data_at = body + _CHUNK_HEAD.size + clen + 8
    comp = bytes(buf[body + _CHUNK_HEAD.size : body + _CHUNK_HEAD.size + min(clen, 64)])
    raw = bytes(buf[data_at : offset + avail]) if comp == b"" and clen == 0 else b""
    return start, end, usize, raw


def _valid_chunk_at(buf: Any, pos: int, size: int) -> bool:
    """Whether a chunk record whose CRC checks out starts at ``pos`` (resynchronising)."""
    if pos + 9 + _CHUNK_HEAD.size + 8 > size:
        return False
    op, length = _REC_HEAD.unpack_from(buf, pos)
    if op != _OP_CHUNK or pos + 9 + length > size:
        return False
    _, _, _, crc, clen = _CHUNK_HEAD.unpack_from(buf, pos + 9)
    if crc == 0 or clen > 16:
        return False
    (dlen,) = struct.unpack_from("<Q", buf, pos + 9 + _CHUNK_HEAD.size + clen)
    if _CHUNK_HEAD.size + clen + 8 + dlen != length:
        return False
    try:
        chunk = _parse(_OP_CHUNK, bytes(buf[pos + 9 : pos + 9 + length]))
        _chunk_records(chunk)
    except Exception:  # any decoding failure: not a chunk start
        return False
    return True


def _walk(f: IO[bytes], size: int, scan: McapScan) -> Iterator[_Item]:
    """Every readable record after the magic, in file order; defects go to ``scan``."""
    from mcap.stream_reader import CRCValidationError

    with mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as buf:
        pos = len(_MAGIC)
        after_data_end = False
        data_end_at: int | None = None
        while True:
            avail = size - pos
            if avail == 0:
                scan.problems.append(
                    f"the file ends at byte {pos} without "
                    + ("its footer" if after_data_end else "DataEnd, summary and footer")
                    + " (cut off while recording?)"
                )
                return
            if avail < 9:
                scan.problems.append(f"the file ends inside a record header at byte {pos}")
                return
            op, length = _REC_HEAD.unpack_from(buf, pos)
            name = _OP_NAMES.get(op, f"opcode 0x{op:02x}")
            if op not in _KNOWN_OPS:
                pos = _resync(buf, pos, size, scan, f"unknown record type ({name})")
                if pos < 0:
                    return
                continue
            if 9 + length > avail:
                nxt = _next_chunk(buf, pos, size)
                if nxt >= 0:  # broken framing, not the end of the recording
                    if op == _OP_CHUNK:
                        start, end, _, raw = _chunk_head(buf, pos, nxt - pos)
                        scan.dropped.append(
                            DroppedChunk(pos, nxt - pos, start, end, "its length field is damaged")
                        )
                    scan.problems.append(
                        f"a {name} record at byte {pos} claims {length} bytes, beyond the end "
                        f"of the file: bytes {pos}-{nxt - 1} skipped, reading on at the chunk "
                        f"at byte {nxt}"
                    )
                    pos = nxt
                    continue
                unfinished = length == _UNFINISHED
                if op == _OP_CHUNK:
                    # an uncompressed chunk streams to disk as it fills: the complete
                    # records of one the writer never closed, or of one the file is cut
                    # short in (a copy or a disk that stopped), are there as written
                    start, end, _, raw = _chunk_head(buf, pos, avail)
                    inner, used = _salvage(raw)
                    if inner:
                        scan.salvaged = sum(type(r).__name__ == "Message" for r in inner)
                        scan.salvage_tail = len(raw) - used
                        scan.unfinished_at = pos
                        scan.salvage_cut = not unfinished
                        scan.problems.append(
                            (
                                f"the file ends in an unfinished Chunk record at byte {pos} "
                                "(its length is still the writer's placeholder: the writer "
                                "stopped before closing it)"
                                if unfinished
                                else f"the file is cut short in a Chunk record at byte {pos} "
                                f"({avail} of {9 + length} bytes present)"
                            )
                            + f"; its {scan.salvaged} complete message record(s) are read "
                            "without a CRC ("
                            + ("the writer never computed one)" if unfinished else "it is cut off)")
                        )
                        yield _Item(pos, avail, op, None, inner, unfinished=True)
                        return
                if op == _OP_CHUNK:
                    start, end, _, raw = _chunk_head(buf, pos, avail)
                    scan.dropped.append(
                        DroppedChunk(
                            pos,
                            avail,
                            start,
                            end,
                            "unfinished (its writer stopped before closing it)"
                            if unfinished
                            else "incomplete (the file is cut short in it)",
                            _lenient_counts(raw),
                            unfinished,
                        )
                    )
                scan.problems.append(
                    f"the file ends in an unfinished {name} record at byte {pos} (its "
                    "length is still the writer's placeholder: the writer stopped before "
                    "closing it)"
                    if unfinished
                    else f"the file is cut short in a {name} record at byte {pos} "
                    f"({avail} of {9 + length} bytes present)"
                )
                return
            body = bytes(buf[pos + 9 : pos + 9 + length])
            try:
                rec = _parse(op, body)
            except Exception as exc:  # a record that does not decode: framing is suspect
                if op == _OP_CHUNK:
                    start, end, _, raw = _chunk_head(buf, pos, 9 + length)
                    scan.dropped.append(
                        DroppedChunk(
                            pos,
                            9 + length,
                            start,
                            end,
                            f"undecodable ({type(exc).__name__})",
                            _lenient_counts(raw),
                        )
                    )
                pos = _resync(buf, pos, size, scan, f"undecodable {name} record")
                if pos < 0:
                    return
                continue
            item_len = 9 + length
            if op == _OP_CHUNK:
                try:
                    inner = _chunk_records(rec)
                except CRCValidationError:
                    scan.dropped.append(
                        DroppedChunk(
                            pos,
                            item_len,
                            rec.message_start_time,
                            rec.message_end_time,
                            "fails its CRC check",
                            _lenient_counts(rec.data if not rec.compression else b""),
                        )
                    )
                    scan.problems.append(f"the chunk at byte {pos} fails its CRC check")
                    pos += item_len
                    continue
                except Exception as exc:  # bad compression or inner records
                    scan.dropped.append(
                        DroppedChunk(
                            pos,
                            item_len,
                            rec.message_start_time,
                            rec.message_end_time,
                            f"cannot be decoded ({type(exc).__name__}: {exc})",
                        )
                    )
                    scan.problems.append(f"the chunk at byte {pos} cannot be decoded")
                    pos += item_len
                    continue
                bad = _check_chunk(rec, inner)
                if bad is not None:
                    scan.dropped.append(
                        DroppedChunk(
                            pos,
                            item_len,
                            rec.message_start_time,
                            rec.message_end_time,
                            bad,
                            _lenient_counts(rec.data if not rec.compression else b""),
                        )
                    )
                    scan.problems.append(f"the chunk at byte {pos}: {bad}")
                    pos += item_len
                    continue
                yield _Item(pos, item_len, op, rec, inner)
            elif op == _OP_DATA_END:
                after_data_end = True
                data_end_at = pos
                if rec.data_section_crc == 0:
                    scan.data_crc = "none"
                else:
                    crc = _crc(buf, 0, pos)
                    scan.data_crc = "ok" if crc == rec.data_section_crc else "mismatch"
                    if scan.data_crc == "mismatch":
                        scan.problems.append(
                            "the data section fails its CRC check (damage outside the chunks: "
                            "header, indexes or metadata records)"
                        )
                yield _Item(pos, item_len, op, rec)
            elif op == _OP_FOOTER:
                end = pos + item_len
                if bytes(buf[end : end + 8]) != _MAGIC or end + 8 != size:
                    scan.problems.append(f"the footer at byte {pos} is not followed by the magic")
                else:
                    scan.closed = True
                scan.summary = _summary_state(buf, pos, rec, data_end_at, scan)
                yield _Item(pos, item_len, op, rec)
                return
            else:
                yield _Item(pos, item_len, op, rec)
            pos += item_len


def _crc(buf: Any, start: int, end: int, crc: int = 0) -> int:
    """zlib CRC-32 of ``buf[start:end]``, 1 MiB at a time."""
    step = 1 << 20
    for a in range(start, end, step):
        crc = zlib.crc32(buf[a : min(a + step, end)], crc)
    return crc


def _summary_state(
    buf: Any, footer_at: int, footer: Any, data_end_at: int | None, scan: McapScan
) -> str:
    start = int(footer.summary_start)
    if start == 0:
        return "absent"
    if data_end_at is None or not data_end_at < start <= footer_at:
        scan.problems.append(f"the footer points to a summary at byte {start}, which is not one")
        return "damaged"
    if footer.summary_crc:
        crc = _crc(buf, start, footer_at)
        crc = zlib.crc32(buf[footer_at : footer_at + 9 + 16], crc)
        if crc != footer.summary_crc:
            scan.problems.append("the summary section fails its CRC check")
            return "damaged"
    return "intact"


def _next_chunk(buf: Any, pos: int, size: int) -> int:
    """Offset of the next CRC-valid chunk record after ``pos`` (-1: none)."""
    probe = pos + 1
    while True:
        probe = buf.find(b"\x06", probe)
        if probe < 0 or probe >= size:
            return -1
        if _valid_chunk_at(buf, probe, size):
            return probe
        probe += 1


def _resync(buf: Any, pos: int, size: int, scan: McapScan, what: str) -> int:
    """Next offset after ``pos`` where a CRC-valid chunk starts (-1: none); noted in scan."""
    nxt = _next_chunk(buf, pos, size)
    if nxt < 0:
        scan.problems.append(
            f"{what} at byte {pos}: no intact chunk after it, the last {size - pos} bytes are lost"
        )
    else:
        scan.problems.append(
            f"{what} at byte {pos}: bytes {pos}-{nxt - 1} skipped, reading on at the chunk "
            f"at byte {nxt}"
        )
    return nxt


def _scan(path: Path, on_message: Any = None) -> McapScan:
    """Scan ``path``; ``on_message(record)`` is called for every readable message."""
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise BagError(f"cannot open bag file '{path}': {exc.strerror}") from None
    scan = McapScan(path=path, size=size)
    if size == 0:
        raise BagError(f"bag file '{path}' cannot be read: it is empty (0 bytes)")
    summary_defs: list[Any] = []
    with _open(path) as f:
        if f.read(len(_MAGIC)) != _MAGIC:
            raise BagError(
                f"bag file '{path}' cannot be read: it is not an MCAP file (no MCAP magic)"
            )
        first = True
        after_data_end = False
        index_at: dict[int, int] = {}  # dropped chunk offset -> where its next index is
        for item in _walk(f, size, scan):
            rec = item.record
            if first:
                first = False
                if item.op != _OP_HEADER:
                    raise BagError(
                        f"bag file '{path}' cannot be read: it does not start with an MCAP header"
                    )
                scan.profile, scan.library = str(rec.profile), str(rec.library)
                if scan.profile != PROFILE:
                    raise BagError(
                        f"bag file '{path}' cannot be read: its MCAP profile is "
                        f"'{scan.profile}', not '{PROFILE}' (not a ROS 2 bag)"
                    )
                continue
            if item.op == _OP_MESSAGE_INDEX and scan.dropped:
                # the message indexes right after a dropped chunk say what it held
                last = scan.dropped[-1]
                if item.offset == index_at.get(last.offset, last.offset + last.length):
                    if last.offset not in index_at:
                        last.messages.clear()
                    last.messages[int(rec.channel_id)] = len(rec.records)
                    index_at[last.offset] = item.offset + item.length
                continue
            if item.op == _OP_DATA_END:
                after_data_end = True
            elif after_data_end:
                if item.op in (_OP_SCHEMA, _OP_CHANNEL):
                    summary_defs.append(rec)
            elif item.op == _OP_CHUNK:
                scan.chunks_ok += not item.unfinished
                for r in item.inner or ():
                    _take(scan, r, on_message)
            elif item.op in (_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE):
                _take(scan, rec, on_message)
            elif item.op == _OP_METADATA:
                scan.metadata[str(rec.name)] = dict(rec.metadata)
        if first:
            raise BagError(f"bag file '{path}' cannot be read: it has no readable MCAP header")
    if scan.summary == "intact":
        for rec in summary_defs:
            kind = scan.schemas if type(rec).__name__ == "Schema" else scan.channels
            kind.setdefault(int(rec.id), rec)
    for cid in [c for c in scan.counts if c not in scan.channels]:
        scan.orphans[cid] = scan.counts.pop(cid)
    if scan.orphans:
        n = sum(scan.orphans.values())
        scan.problems.append(f"{n} message(s) on channels whose definition was lost")
    return scan


def _take(scan: McapScan, rec: Any, on_message: Any) -> None:
    kind = type(rec).__name__
    if kind == "Schema":
        scan.schemas.setdefault(int(rec.id), rec)
    elif kind == "Channel":
        scan.channels.setdefault(int(rec.id), rec)
    elif kind == "Message":
        cid = int(rec.channel_id)
        if not scan.counts:
            scan.start_ns = scan.end_ns = int(rec.log_time)
        scan.counts[cid] = scan.counts.get(cid, 0) + 1
        scan.start_ns = min(scan.start_ns, int(rec.log_time))
        scan.end_ns = max(scan.end_ns, int(rec.log_time))
        if on_message is not None:
            on_message(rec)


def scan_mcap(path: str | Path) -> McapScan:
    """Read an ``.mcap`` (or a bag directory's) record by record and say what it holds.

    Raises:
        BagError: no such file, empty, not MCAP, no header, or a profile other than
            ``ros2`` (anything else — truncation, CRC failures — is in the result).
    """
    return _scan(find_mcap(path, strict=False))


def check_mcap(path: str | Path) -> McapScan:
    """:func:`scan_mcap`, raising for anything but an intact, closed file.

    Raises:
        BagError: one line naming the first defect and ``psmeid bag repair``.
    """
    scan = scan_mcap(path)
    if not scan.intact:
        first = scan.problems[0] if scan.problems else "it is not closed"
        more = f" (+{len(scan.problems) - 1} more)" if len(scan.problems) > 1 else ""
        damaged = [d for d in scan.dropped if not d.unfinished]
        cut = scan.salvage_cut  # cut short by the end of the file: damage, not an open file
        verb = "was not closed" if not scan.closed and not damaged and not cut else "is damaged"
        raise BagError(
            f"bag file '{scan.path}' {verb}: {first}{more}; `psmeid bag repair {path}` "
            "rebuilds a bag from its intact chunks"
        )
    return scan


# --------------------------------------------------------------------------- repairing
@dataclass
class RepairReport:
    """What :func:`repair_bag` did.

    Attributes:
        source: the ``.mcap`` read.
        output: the bag directory written.
        scan: the scan of the source.
        recovered: messages written per topic.
        start_ns, end_ns: log-time range written.
        custom_data_from: where ``custom_data`` came from (None: nowhere).
    """

    source: Path
    output: Path
    scan: McapScan
    recovered: dict[str, int]
    start_ns: int
    end_ns: int
    custom_data_from: str | None

    @property
    def messages_recovered(self) -> int:
        """Messages written."""
        return sum(self.recovered.values())

    def lines(self) -> list[str]:
        """The report as printed by ``psmeid bag repair``."""
        sc = self.scan
        state = "intact and closed" if sc.intact else "; ".join(sc.problems[:4])
        if len(sc.problems) > 4:
            state += f"; +{len(sc.problems) - 4} more"
        per = ", ".join(f"{t} {n}" for t, n in self.recovered.items()) or "none"
        out = [
            f"repaired {sc.path} -> {self.output}",
            f"  source: {state}",
            f"  recovered {self.messages_recovered} message(s) from {sc.chunks_ok} intact "
            f"chunk(s)"
            + (
                f" and the {'cut-short' if sc.salvage_cut else 'unfinished'} last chunk "
                f"({sc.salvaged} of them, its complete records)"
                if sc.unfinished_at is not None
                else ""
            )
            + f", log time {_s(self.start_ns)}-{_s(self.end_ns)} s: {per}",
        ]
        if sc.dropped:
            out += [f"  dropped {sc.describe_dropped(c)}" for c in sc.dropped]
        if sc.orphans:
            out.append(
                f"  dropped {sum(sc.orphans.values())} message(s) whose channel definition "
                f"was lost (channel ids {', '.join(map(str, sorted(sc.orphans)))})"
            )
        if sc.salvage_tail:
            out.append(
                f"  dropped the last {sc.salvage_tail} byte(s) of the "
                + (
                    "cut-short chunk (the start of a record cut by the end of the file)"
                    if sc.salvage_cut
                    else "unfinished chunk (the start of a record its writer did not finish)"
                )
            )
        if not sc.dropped and not sc.orphans and not sc.salvage_tail:
            out.append("  dropped nothing that was on disk")
        out.append(
            "  custom_data: "
            + (f"restored from {self.custom_data_from}" if self.custom_data_from else "none found")
        )
        return out

    def as_dict(self) -> dict[str, Any]:
        """JSON form of the report."""
        sc = self.scan
        return {
            "source": str(sc.path),
            "output": str(self.output),
            "source_intact": sc.intact,
            "problems": list(sc.problems),
            "recovered": dict(self.recovered),
            "messages_recovered": self.messages_recovered,
            "chunks_kept": sc.chunks_ok,
            "dropped_chunks": [
                {
                    "offset": c.offset,
                    "length": c.length,
                    "start_ns": c.start_ns,
                    "end_ns": c.end_ns,
                    "reason": c.reason,
                    "messages": {sc.topic_of(k): v for k, v in c.messages.items()},
                }
                for c in sc.dropped
            ],
            "orphan_messages": sum(sc.orphans.values()),
            "salvaged_from_unfinished_chunk": sc.salvaged,
            "unfinished_chunk_tail_bytes": sc.salvage_tail,
            "start_ns": self.start_ns,
            "end_ns": self.end_ns,
            "custom_data_from": self.custom_data_from,
        }


def default_output(path: str | Path) -> Path:
    """``<bag>-repaired`` next to the bag directory (or next to a plain ``.mcap``)."""
    p = Path(path)
    stem = p.stem if p.is_file() else p.name
    return p.with_name(f"{stem}-repaired")


def _qos_list(text: str) -> list[Any]:
    if not text:
        return []
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        return []
    return value if isinstance(value, list) else []


def repair_bag(
    path: str | Path, out: str | Path | None = None, *, overwrite: bool = False
) -> RepairReport:
    """Write a clean bag from the intact chunks of ``path`` (see the module docstring).

    Args:
        path: a bag directory or an ``.mcap`` (never modified).
        out: bag directory to create (default ``<bag>-repaired`` next to it).
        overwrite: replace an existing bag at ``out`` (only ever a directory holding
            nothing but a bag's files).

    Raises:
        BagError: unreadable input (not MCAP, not ``ros2``, empty), or ``out`` exists,
            is the input, or cannot be written.
    """
    from mcap.writer import CompressionType, Writer

    src = find_mcap(path, strict=False)
    bag_dir = Path(path) if Path(path).is_dir() else None
    target = Path(out) if out is not None else default_output(path)
    if target.resolve() in (src.resolve(), src.parent.resolve()) or (
        bag_dir is not None and target.resolve() == bag_dir.resolve()
    ):
        raise BagError(f"--out '{target}' is the bag being repaired: choose another directory")
    scan = _scan(src)  # first pass: definitions, counts, damage (raises on unusable input)
    if scan.message_count == 0:
        raise BagError(
            f"bag file '{src}' holds no message that can be recovered ("
            + ("; ".join(scan.problems[:2]) or "it holds none")
            + "): nothing written"
        )
    custom, custom_from = custom_data(scan.metadata, bag_dir)
    prepare_bag_dir(target, overwrite=overwrite)
    mcap_out = target / f"{target.name}_0.mcap"
    recovered: dict[int, int] = {}
    span: list[int] = []  # [first, last] log time written
    try:
        with mcap_out.open("xb") as f:
            w = Writer(
                f,
                chunk_size=REPAIR_CHUNK_SIZE,
                compression=CompressionType.NONE,
                enable_crcs=True,
                enable_data_crcs=True,
            )
            w.start(
                profile=PROFILE,
                library=f"psmeid_ros {psmeid_ros.__version__} (mcap; repaired from: "
                f"{scan.library})",
            )
            if custom:
                w.add_metadata(CUSTOM_DATA_RECORD, custom)
            schema_ids = {
                sid: w.register_schema(s.name, s.encoding, s.data)
                for sid, s in scan.schemas.items()
            }
            channel_ids = {
                cid: w.register_channel(
                    ch.topic,
                    ch.message_encoding,
                    schema_ids.get(ch.schema_id, 0),
                    dict(ch.metadata),
                )
                for cid, ch in scan.channels.items()
            }

            def write(msg: Any) -> None:
                cid = int(msg.channel_id)
                new = channel_ids.get(cid)
                if new is None:
                    return
                w.add_message(new, msg.log_time, msg.data, msg.publish_time, msg.sequence)
                recovered[cid] = recovered.get(cid, 0) + 1
                t = int(msg.log_time)
                if span:
                    span[0], span[1] = min(span[0], t), max(span[1], t)
                else:
                    span[:] = [t, t]

            second = _scan(src, on_message=write)
            if second.counts != scan.counts:  # the file changed under us
                raise BagError(f"bag file '{src}' changed while it was being repaired")
            start, end = span if span else (0, 0)
            per_topic: dict[str, int] = {}
            for cid, ch in scan.channels.items():
                per_topic[ch.topic] = per_topic.get(ch.topic, 0) + recovered.get(cid, 0)
            info = _metadata(mcap_out.name, scan, recovered, start, end, custom)
            w.add_metadata(
                "rosbag2",
                {
                    "serialized_metadata": yaml.safe_dump(
                        info, default_flow_style=False, sort_keys=False
                    )
                },
            )
            w.finish()
        meta = target / "metadata.yaml"
        tmp = meta.with_suffix(".yaml.tmp")
        tmp.write_text(
            yaml.safe_dump(
                {"rosbag2_bagfile_information": info}, default_flow_style=False, sort_keys=False
            ),
            encoding="utf-8",
        )
        tmp.replace(meta)
    except OSError as exc:
        raise BagError(f"cannot write the repaired bag '{target}': {exc.strerror}") from None
    return RepairReport(src, target, scan, per_topic, start, end, custom_from)


def _metadata(
    name: str,
    scan: McapScan,
    recovered: Mapping[int, int],
    start: int,
    end: int,
    custom: Mapping[str, str],
) -> dict[str, Any]:
    """rosbag2 ``metadata.yaml`` (version 9) of the repaired file, counted from it."""
    count = sum(recovered.values())
    duration = end - start if count else 0
    topics = []
    for cid, ch in scan.channels.items():
        schema = scan.schemas.get(ch.schema_id)
        topics.append(
            {
                "topic_metadata": {
                    "name": ch.topic,
                    "type": "" if schema is None else schema.name,
                    "serialization_format": ch.message_encoding,
                    "offered_qos_profiles": _qos_list(ch.metadata.get("offered_qos_profiles", "")),
                    "type_description_hash": ch.metadata.get("topic_type_hash", ""),
                },
                "message_count": int(recovered.get(cid, 0)),
            }
        )
    ros_distro = "kilted"
    serialized = (scan.metadata.get("rosbag2") or {}).get("serialized_metadata")
    if serialized:
        with contextlib.suppress(yaml.YAMLError, AttributeError):
            ros_distro = str(yaml.safe_load(serialized).get("ros_distro") or ros_distro)
    return {
        "version": 9,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": duration},
        "starting_time": {"nanoseconds_since_epoch": start if count else 0},
        "message_count": count,
        "topics_with_message_count": topics,
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [name],
        "files": [
            {
                "path": name,
                "starting_time": {"nanoseconds_since_epoch": start if count else 0},
                "duration": {"nanoseconds": duration},
                "message_count": count,
            }
        ],
        "custom_data": dict(custom) or None,
        "ros_distro": ros_distro,
    }


def info_lines(path: str | Path) -> tuple[list[str], bool]:
    """``psmeid bag info``: what the bag holds and whether it is intact.

    Returns:
        (lines to print, intact).
    """
    mcap = find_mcap(path, strict=False)
    scan = _scan(mcap)
    lines = [
        f"bag file:  {scan.path} ({scan.size} bytes)",
        f"profile:   {scan.profile}; written by {scan.library}",
    ]
    if scan.message_count:
        lines.append(
            f"messages:  {scan.message_count}, log time {_s(scan.start_ns)}-{_s(scan.end_ns)} s"
            f" ({(scan.end_ns - scan.start_ns) * 1e-9:.6f} s)"
        )
    else:
        lines.append("messages:  0")
    counts = scan.counts
    for cid, ch in sorted(scan.channels.items()):
        schema = scan.schemas.get(ch.schema_id)
        kind = "(no schema)" if schema is None else f"{schema.name} [{schema.encoding}]"
        lines.append(f"  {ch.topic:<28} {counts.get(cid, 0):>8}  {kind}")
    dropped_open = sum(d.unfinished for d in scan.dropped)
    open_chunks = dropped_open + (scan.unfinished_at is not None and not scan.salvage_cut)
    lines.append(
        f"chunks:    {scan.chunks_ok} intact, {len(scan.dropped) - dropped_open} damaged"
        + (f", {open_chunks} unfinished" if open_chunks else "")
        + f"; data-section CRC {scan.data_crc}; summary {scan.summary}; "
        + ("closed" if scan.closed else "NOT closed")
    )
    bag_dir = Path(path) if Path(path).is_dir() else None
    meta_problem = None if bag_dir is None else metadata_problem(bag_dir)
    if bag_dir is not None:
        info = read_metadata(bag_dir, strict=False)
        if meta_problem is not None:
            lines.append(f"metadata.yaml: {meta_problem}")
        elif info is None:
            state = "missing" if not (bag_dir / "metadata.yaml").exists() else "present, unreadable"
        else:
            said = info.get("message_count")
            state = f"version {info.get('version')}, {said} messages" + (
                "" if said == scan.message_count else f" (the file holds {scan.message_count})"
            )
            custom = info.get("custom_data") or {}
            if isinstance(custom, dict) and custom:
                state += f"; custom_data: {', '.join(sorted(map(str, custom)))}"
        if meta_problem is None:
            lines.append(f"metadata.yaml: {state}")
    for c in scan.dropped:
        label = "unfinished:" if c.unfinished else "damaged:  "
        lines.append(f"{label} {scan.describe_dropped(c)}")
    for p in scan.problems:
        lines.append(f"problem:   {p}")
    intact = scan.intact and meta_problem is None
    if intact:
        lines.append("state:     intact")
    elif scan.message_count == 0 and not scan.intact:
        lines.append("state:     unrecoverable: no complete message record (nothing to repair)")
    else:
        lines.append(f"state:     needs repair: psmeid bag repair {path}")
    return lines, intact
