"""Finish in place a bag whose writer stopped before closing it (pure: no rclpy).

A writer that cannot go on — its process killed, the disk full — leaves a ``.mcap`` that
ends in the chunk it was filling (or in a record cut short) and no ``metadata.yaml``.
:func:`seal_bag` makes that file a closed, indexed bag where it lies: it keeps every
record up to the last complete one, puts the complete records of the unfinished chunk
into a chunk of their own (with its CRC and message indexes), and appends the rosbag2
metadata record, DataEnd (data-section CRC), a summary (schemas, channels, statistics,
chunk and metadata indexes, summary offsets, CRC) and the footer; then it writes
``metadata.yaml``, counted from the file. Unlike :func:`~psmeid_ros.bag.repair.repair_bag`
it writes no copy, so it works on a full disk: cutting off the unfinished chunk frees more
than the chunk written in its place takes, and the summary goes into the space the
writer held for it while recording (:data:`~psmeid_ros.bag.layout.RESERVE_FILE`, freed
first). If even that does not fit, the file is sealed without the unfinished chunk's
records.

A file with damage elsewhere (a chunk failing its CRC, broken framing) is not sealed:
that is :func:`~psmeid_ros.bag.repair.repair_bag`'s job.
"""

from __future__ import annotations

import mmap
import os
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from mcap import records
from mcap._chunk_builder import ChunkBuilder
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.writer import MCAP0_MAGIC

from psmeid_ros.bag.layout import RESERVE_FILE, custom_data, find_mcap
from psmeid_ros.bag.repair import bag_metadata
from psmeid_ros.bag.scan import McapScan, _walk, scan_mcap
from psmeid_ros.errors import BagError

__all__ = ["SealReport", "seal_bag"]


def _end(builder: RecordBuilder | ChunkBuilder) -> bytes:
    """The bytes a record builder holds (it starts empty again)."""
    return bytes(builder.end())  # type: ignore[no-untyped-call]


@dataclass
class SealReport:
    """What :func:`seal_bag` did.

    Attributes:
        mcap: the file sealed.
        scan: its scan after sealing (closed and intact).
        salvaged: messages of the unfinished chunk kept (0: none, or they did not fit).
    """

    mcap: Path
    scan: McapScan
    salvaged: int = 0


@dataclass
class _Layout:
    """What the walk of an unclosed file found."""

    cut: int = 0  # end of the last complete record before the file's unfinished end
    chunks: list[records.ChunkIndex] = field(default_factory=list)
    metadata: list[records.MetadataIndex] = field(default_factory=list)
    salvage: list[Any] = field(default_factory=list)


def _layout(path: Path, scan: McapScan) -> _Layout:
    out = _Layout(cut=len(MCAP0_MAGIC))
    last: records.ChunkIndex | None = None
    last_inner: list[Any] = []
    with path.open("rb") as f:
        for item in _walk(f, scan.size, scan):
            if item.unfinished:
                out.salvage = list(item.inner or ())
                break
            if item.op == Opcode.DATA_END:
                break  # the summary is rewritten after the data section
            out.cut = item.offset + item.length
            rec = item.record
            if item.op == Opcode.CHUNK:
                last_inner = list(item.inner or ())
                last = records.ChunkIndex(
                    message_start_time=rec.message_start_time,
                    message_end_time=rec.message_end_time,
                    chunk_start_offset=item.offset,
                    chunk_length=item.length,
                    message_index_offsets={},
                    message_index_length=0,
                    compression=rec.compression,
                    compressed_size=len(rec.data),
                    uncompressed_size=rec.uncompressed_size,
                )
                out.chunks.append(last)
                continue
            if item.op == Opcode.MESSAGE_INDEX and last is not None:
                last.message_index_offsets[int(rec.channel_id)] = item.offset
                last.message_index_length += item.length
                continue
            last = None
            if item.op == Opcode.METADATA:
                out.metadata.append(records.MetadataIndex(item.offset, item.length, rec.name))
    if last is not None and not out.salvage:
        # the file ends in the last chunk's message indexes: if some are missing, that
        # chunk is written again with all of them (readers find a channel's messages in
        # a chunk through its index)
        channels = {int(m.channel_id) for m in last_inner if isinstance(m, records.Message)}
        if not channels <= set(last.message_index_offsets):
            out.chunks.pop()
            out.cut = last.chunk_start_offset
            out.salvage = last_inner
    return out


def _chunk(salvage: list[Any], offset: int) -> tuple[bytes, records.ChunkIndex | None]:
    """The salvaged records as one chunk with its message indexes, written at ``offset``."""
    builder = ChunkBuilder()
    for rec in salvage:
        if isinstance(rec, records.Schema):
            builder.add_schema(rec)
        elif isinstance(rec, records.Channel):
            builder.add_channel(rec)
        else:
            builder.add_message(rec)
    if builder.num_messages == 0:
        return b"", None
    data = _end(builder)
    chunk = records.Chunk(
        compression="",
        data=data,
        message_start_time=builder.message_start_time,
        message_end_time=builder.message_end_time,
        uncompressed_crc=zlib.crc32(data),
        uncompressed_size=len(data),
    )
    out = RecordBuilder()
    chunk.write(out)
    length = out.count
    index = records.ChunkIndex(
        message_start_time=chunk.message_start_time,
        message_end_time=chunk.message_end_time,
        chunk_start_offset=offset,
        chunk_length=length,
        message_index_offsets={},
        message_index_length=0,
        compression="",
        compressed_size=len(data),
        uncompressed_size=len(data),
    )
    for cid, mi in builder.message_indices.items():
        index.message_index_offsets[cid] = offset + out.count
        mi.write(out)
    index.message_index_length = out.count - length
    return _end(out), index


def _tail(
    path: Path, scan: McapScan, layout: _Layout, salvage: bool, info: dict[str, Any]
) -> bytes:
    """Everything after ``layout.cut``: the salvaged chunk, the rosbag2 metadata record,
    DataEnd, the summary and the footer (offsets as the file will have them)."""
    pos = layout.cut
    chunks = list(layout.chunks)
    metas = list(layout.metadata)
    data = bytearray()
    counts = dict(scan.counts)
    start, end = scan.start_ns, scan.end_ns
    if salvage and layout.salvage:
        block, index = _chunk(layout.salvage, pos)
        if index is not None:
            chunks.append(index)
            data += block
    else:  # the unfinished chunk's messages are not kept: not counted
        for rec in layout.salvage:
            if isinstance(rec, records.Message):
                cid = int(rec.channel_id)
                counts[cid] -= 1
        if layout.salvage:
            times = [(c.message_start_time, c.message_end_time) for c in chunks]
            start = min((t[0] for t in times), default=0)
            end = max((t[1] for t in times), default=0)
    rb = RecordBuilder()
    meta = records.Metadata(
        name="rosbag2",
        metadata={
            "serialized_metadata": yaml.safe_dump(info, default_flow_style=False, sort_keys=False)
        },
    )
    meta.write(rb)
    metas.append(records.MetadataIndex(pos + len(data), rb.count, "rosbag2"))
    data += _end(rb)
    with path.open("rb") as f, mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as buf:
        crc = 0
        step = 1 << 20
        for a in range(0, layout.cut, step):
            crc = zlib.crc32(buf[a : min(a + step, layout.cut)], crc)
    crc = zlib.crc32(bytes(data), crc)
    records.DataEnd(crc).write(rb)
    data += _end(rb)
    summary_start = pos + len(data)
    sb = RecordBuilder()
    offsets: list[records.SummaryOffset] = []

    def group(opcode: int, items: list[Any]) -> None:
        first = sb.count
        for item in items:
            item.write(sb)
        offsets.append(records.SummaryOffset(opcode, summary_start + first, sb.count - first))

    group(Opcode.SCHEMA, [scan.schemas[k] for k in sorted(scan.schemas)])
    group(Opcode.CHANNEL, [scan.channels[k] for k in sorted(scan.channels)])
    kept = {cid: n for cid, n in counts.items() if n and cid in scan.channels}
    stats = records.Statistics(
        message_count=sum(kept.values()),
        schema_count=len(scan.schemas),
        channel_count=len(scan.channels),
        attachment_count=0,
        metadata_count=len(metas),
        chunk_count=len(chunks),
        message_start_time=start if kept else 0,
        message_end_time=end if kept else 0,
        channel_message_counts=kept,
    )
    group(Opcode.STATISTICS, [stats])
    group(Opcode.CHUNK_INDEX, chunks)
    group(Opcode.METADATA_INDEX, metas)
    offset_start = summary_start + sb.count
    for o in offsets:
        o.write(sb)
    summary = _end(sb)
    crc = zlib.crc32(summary)
    crc = zlib.crc32(
        struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start, offset_start), crc
    )
    records.Footer(summary_start, offset_start, crc).write(rb)
    return bytes(data) + summary + _end(rb) + MCAP0_MAGIC


def _metadata_for(
    name: str, scan: McapScan, layout: _Layout, salvage: bool, custom: dict[str, str]
) -> dict[str, Any]:
    counts = dict(scan.counts)
    start, end = scan.start_ns, scan.end_ns
    if not salvage and layout.salvage:
        for rec in layout.salvage:
            if isinstance(rec, records.Message):
                counts[int(rec.channel_id)] -= 1
        start = min((c.message_start_time for c in layout.chunks), default=0)
        end = max((c.message_end_time for c in layout.chunks), default=0)
    return bag_metadata(name, scan, counts, start, end, custom)


def seal_bag(path: str | Path) -> SealReport:
    """Close, in place, the ``.mcap`` of a bag (or a plain ``.mcap``) whose writer stopped
    before closing it, and write the bag directory's ``metadata.yaml`` (see the module
    docstring).

    Raises:
        BagError: the file is already closed, damaged elsewhere than at its end, holds no
            header, or cannot be written even without the unfinished chunk.
    """
    mcap = find_mcap(path, strict=False)
    bag_dir = Path(path) if Path(path).is_dir() else None
    scan = scan_mcap(mcap)
    if scan.closed:
        raise BagError(f"bag file '{mcap}' is closed already: nothing to seal")
    # one defect, at the end: the file stops in a record (a chunk it cut short included)
    if len(scan.problems) != 1 or any(d.offset + d.length != scan.size for d in scan.dropped):
        raise BagError(
            f"bag file '{mcap}' is damaged ({'; '.join(scan.problems[:2])}): "
            f"`psmeid bag repair {path}` rebuilds it"
        )
    # the space the writer held for this (RESERVE_FILE): freed before anything is written
    (mcap.parent / RESERVE_FILE).unlink(missing_ok=True)
    layout = _layout(mcap, McapScan(path=mcap, size=scan.size))
    custom, _ = custom_data(scan.metadata, bag_dir)
    salvaged = sum(isinstance(r, records.Message) for r in layout.salvage)
    error: OSError | None = None
    for salvage in (True, False) if salvaged else (False,):
        info = _metadata_for(mcap.name, scan, layout, salvage, custom)
        try:
            tail = _tail(mcap, scan, layout, salvage, info)
            with mcap.open("r+b") as f:
                f.truncate(layout.cut)  # frees the unfinished chunk's blocks first
                f.seek(layout.cut)
                f.write(tail)
                f.flush()
                os.fsync(f.fileno())
        except OSError as exc:
            error = exc
            continue
        error = None
        break
    if error is not None:
        with mcap.open("r+b") as f:  # leave it as a scan reads it: ending unfinished
            f.truncate(layout.cut)
        raise BagError(f"cannot seal bag file '{mcap}': {error.strerror}") from None
    if bag_dir is not None:
        meta = bag_dir / "metadata.yaml"
        tmp = meta.with_suffix(".yaml.tmp")
        text = yaml.safe_dump(
            {"rosbag2_bagfile_information": info}, default_flow_style=False, sort_keys=False
        )
        try:
            tmp.write_text(text, encoding="utf-8")
            tmp.replace(meta)
        except OSError as exc:
            tmp.unlink(missing_ok=True)
            raise BagError(f"cannot write '{meta}': {exc.strerror}") from None
    after = scan_mcap(mcap)
    return SealReport(mcap, after, salvaged if salvage else 0)
