"""Check a rosbag2 MCAP bag record by record (pure: no rclpy): the scanner every read uses.

A logger killed with SIGKILL leaves a ``.mcap`` without its summary, footer and
``metadata.yaml``; a disk error or a flipped bit leaves a chunk that fails its CRC. This
module reads such a file record by record:

- :func:`scan_mcap` says what is in it and what is damaged (:class:`McapScan`): every
  chunk is checked against its CRC, the data section against the DataEnd CRC, the summary
  against the footer's CRC; a file that ends early is reported with the byte it ends at.
  It hands every readable message to a callback on the way if asked (the rewriter,
  :func:`psmeid_ros.bag.repair.repair_bag`, writes them out from there);
- :func:`check_mcap` raises :class:`~psmeid_ros.errors.BagError` for anything but an
  intact, closed file (``read_run`` and ``verify_crcs`` call it first, so a damaged bag
  is never decoded into plausible wrong numbers).

The chunk a writer was filling when it was killed is the file's last record, its length
still the writer's placeholder (:data:`~psmeid_ros.bag.layout.UNFINISHED_LENGTH`). An
uncompressed one streams to disk as it fills (the suite's writer, foxglove-sdk's
mcap-rust), so its complete schema, channel and message records are kept too (there is no
CRC to check them against: the writer computes it when it closes the chunk); the start of
a record it did not finish is not. Such a file "was not closed"; it is not called damaged.

Records are framed here (opcode, length) and decoded with the ``mcap`` library's opcodes,
record classes and chunk reader (``mcap.stream_reader.get_chunk_data_stream``/
``breakup_chunk``, CRC validated). After broken framing the scan looks for the next chunk
whose CRC checks out, so one damaged length field does not lose the rest of the file.
"""

from __future__ import annotations

import mmap
import struct
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from typing import IO, Any

from mcap import records
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.stream_reader import CRCValidationError, breakup_chunk
from mcap.writer import MCAP0_MAGIC

from psmeid_ros.bag.layout import PROFILE, UNFINISHED_LENGTH, find_mcap
from psmeid_ros.errors import BagError

__all__ = [
    "PROFILE",
    "DroppedChunk",
    "McapScan",
    "OnMessage",
    "check_mcap",
    "scan_mcap",
]

#: The record classes of the MCAP opcodes (``mcap.records``), by opcode.
_RECORDS: dict[int, type[records.McapRecord]] = {
    Opcode.HEADER: records.Header,
    Opcode.FOOTER: records.Footer,
    Opcode.SCHEMA: records.Schema,
    Opcode.CHANNEL: records.Channel,
    Opcode.MESSAGE: records.Message,
    Opcode.CHUNK: records.Chunk,
    Opcode.MESSAGE_INDEX: records.MessageIndex,
    Opcode.CHUNK_INDEX: records.ChunkIndex,
    Opcode.ATTACHMENT: records.Attachment,
    Opcode.ATTACHMENT_INDEX: records.AttachmentIndex,
    Opcode.STATISTICS: records.Statistics,
    Opcode.METADATA: records.Metadata,
    Opcode.METADATA_INDEX: records.MetadataIndex,
    Opcode.SUMMARY_OFFSET: records.SummaryOffset,
    Opcode.DATA_END: records.DataEnd,
}
_REC_HEAD = struct.Struct("<BQ")  # opcode, record length
_CHUNK_HEAD = struct.Struct("<QQQII")  # start, end, uncompressed size, crc, compression len
_CHUNK_OPCODE = bytes([Opcode.CHUNK])
#: What :func:`scan_mcap` calls with each readable message record.
OnMessage = Callable[[records.Message], None]
#: Fixed fields of a Message record: channel id, sequence, log time, publish time.
_MESSAGE_FIXED = 2 + 4 + 8 + 8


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


@dataclass(frozen=True)
class _Item:
    offset: int
    length: int
    op: int
    record: Any
    inner: list[Any] | None = None  # records of a kept chunk
    unfinished: bool = False  # inner: the complete records of the unfinished last chunk


def _open(path: Path) -> IO[bytes]:
    try:
        return path.open("rb")
    except OSError as exc:
        raise BagError(f"cannot open bag file '{path}': {exc.strerror}") from None


def _parse(op: int, body: bytes) -> Any:
    """Decode one record body with the ``mcap`` record classes (exact length checked)."""
    stream = ReadDataStream(BytesIO(body))
    if op == Opcode.MESSAGE:
        if len(body) < _MESSAGE_FIXED:
            raise ValueError("message record shorter than its fixed fields")
        rec: Any = records.Message.read(stream, len(body))
    else:
        rec = _RECORDS[op].read(stream)  # type: ignore[attr-defined]
    if stream.count > len(body):
        raise ValueError("record body shorter than its fields")
    if op in (Opcode.CHUNK, Opcode.SCHEMA, Opcode.CHANNEL, Opcode.METADATA) and stream.count != len(
        body
    ):
        raise ValueError(f"{stream.count} of {len(body)} record bytes used")
    if op == Opcode.CHUNK:
        clen = len(rec.compression.encode())
        (dlen,) = struct.unpack_from("<Q", body, _CHUNK_HEAD.size + clen)
        if _CHUNK_HEAD.size + clen + 8 + dlen != len(body):
            raise ValueError("chunk data length disagrees with the record length")
    return rec


def _check_chunk(chunk: Any, inner: list[Any]) -> str | None:
    """A chunk's header fields that its CRC does not cover, checked against its records."""
    times = [int(m.log_time) for m in inner if isinstance(m, records.Message)]
    if times and (min(times), max(times)) != (chunk.message_start_time, chunk.message_end_time):
        return "its header's log-time range disagrees with its messages"
    if not chunk.compression and chunk.uncompressed_size != len(chunk.data):
        return "its header's size disagrees with its data"
    return None


def _chunk_records(chunk: Any) -> list[Any]:
    """The records of a chunk, CRC validated (raises on damage)."""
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
        if op not in _RECORDS or end > len(data):
            break
        if op == Opcode.MESSAGE and length >= _MESSAGE_FIXED:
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
        if op not in (Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE) or end > len(data):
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
    if op != Opcode.CHUNK or pos + 9 + length > size:
        return False
    _, _, _, crc, clen = _CHUNK_HEAD.unpack_from(buf, pos + 9)
    if crc == 0 or clen > 16 or _CHUNK_HEAD.size + clen + 8 > length:
        return False  # (the data length must lie inside the record, inside the file)
    (dlen,) = struct.unpack_from("<Q", buf, pos + 9 + _CHUNK_HEAD.size + clen)
    if _CHUNK_HEAD.size + clen + 8 + dlen != length:
        return False
    try:
        chunk = _parse(Opcode.CHUNK, bytes(buf[pos + 9 : pos + 9 + length]))
        _chunk_records(chunk)
    except Exception:  # any decoding failure: not a chunk start
        return False
    return True


def _walk(f: IO[bytes], size: int, scan: McapScan) -> Iterator[_Item]:
    """Every readable record after the magic, in file order; defects go to ``scan``."""
    with mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as buf:
        pos = len(MCAP0_MAGIC)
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
            known = _RECORDS.get(op)
            name = f"opcode 0x{op:02x}" if known is None else known.__name__
            if known is None:
                pos = _resync(buf, pos, size, scan, f"unknown record type ({name})")
                if pos < 0:
                    return
                continue
            if 9 + length > avail:
                nxt = _next_chunk(buf, pos, size)
                if nxt >= 0:  # broken framing, not the end of the recording
                    if op == Opcode.CHUNK:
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
                unfinished = length == UNFINISHED_LENGTH
                if op == Opcode.CHUNK:
                    # an uncompressed chunk streams to disk as it fills: the complete
                    # records of one the writer never closed, or of one the file is cut
                    # short in (a copy or a disk that stopped), are there as written
                    start, end, _, raw = _chunk_head(buf, pos, avail)
                    inner, used = _salvage(raw)
                    if inner:
                        scan.salvaged = sum(isinstance(m, records.Message) for m in inner)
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
                if op == Opcode.CHUNK:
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
                if op == Opcode.CHUNK:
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
            if op == Opcode.CHUNK:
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
            elif op == Opcode.DATA_END:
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
            elif op == Opcode.FOOTER:
                end = pos + item_len
                closing = end + len(MCAP0_MAGIC)
                if bytes(buf[end:closing]) != MCAP0_MAGIC or closing != size:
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
        probe = buf.find(_CHUNK_OPCODE, probe)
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


def _scan(path: Path, on_message: OnMessage | None = None) -> McapScan:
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
        if f.read(len(MCAP0_MAGIC)) != MCAP0_MAGIC:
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
                if item.op != Opcode.HEADER:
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
            if item.op == Opcode.MESSAGE_INDEX and scan.dropped:
                # the message indexes right after a dropped chunk say what it held
                last = scan.dropped[-1]
                if item.offset == index_at.get(last.offset, last.offset + last.length):
                    if last.offset not in index_at:
                        last.messages.clear()
                    last.messages[int(rec.channel_id)] = len(rec.records)
                    index_at[last.offset] = item.offset + item.length
                continue
            if item.op == Opcode.DATA_END:
                after_data_end = True
            elif after_data_end:
                if item.op in (Opcode.SCHEMA, Opcode.CHANNEL):
                    summary_defs.append(rec)
            elif item.op == Opcode.CHUNK:
                scan.chunks_ok += not item.unfinished
                for r in item.inner or ():
                    _take(scan, r, on_message)
            elif item.op in (Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE):
                _take(scan, rec, on_message)
            elif item.op == Opcode.METADATA:
                scan.metadata[str(rec.name)] = dict(rec.metadata)
        if first:
            raise BagError(f"bag file '{path}' cannot be read: it has no readable MCAP header")
    if scan.summary == "intact":
        for rec in summary_defs:
            kind = scan.schemas if isinstance(rec, records.Schema) else scan.channels
            kind.setdefault(int(rec.id), rec)
    for cid in [c for c in scan.counts if c not in scan.channels]:
        scan.orphans[cid] = scan.counts.pop(cid)
    if scan.orphans:
        n = sum(scan.orphans.values())
        scan.problems.append(f"{n} message(s) on channels whose definition was lost")
    return scan


def _take(scan: McapScan, rec: Any, on_message: OnMessage | None) -> None:
    if isinstance(rec, records.Schema):
        scan.schemas.setdefault(int(rec.id), rec)
    elif isinstance(rec, records.Channel):
        scan.channels.setdefault(int(rec.id), rec)
    elif isinstance(rec, records.Message):
        cid = int(rec.channel_id)
        if not scan.counts:
            scan.start_ns = scan.end_ns = int(rec.log_time)
        scan.counts[cid] = scan.counts.get(cid, 0) + 1
        scan.start_ns = min(scan.start_ns, int(rec.log_time))
        scan.end_ns = max(scan.end_ns, int(rec.log_time))
        if on_message is not None:
            on_message(rec)


def scan_mcap(path: str | Path, *, on_message: OnMessage | None = None) -> McapScan:
    """Read an ``.mcap`` (or a bag directory's) record by record and say what it holds.

    Args:
        path: a bag directory or an ``.mcap``.
        on_message: called with every readable message record (``mcap.records.Message``)
            in file order, also one whose channel definition is lost (an orphan).

    Raises:
        BagError: no such file, empty, not MCAP, no header, or a profile other than
            ``ros2`` (anything else — truncation, CRC failures — is in the result).
    """
    return _scan(find_mcap(path, strict=False), on_message)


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
