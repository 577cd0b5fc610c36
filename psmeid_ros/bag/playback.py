"""Raw messages of a recorded bag, in log-time order, read chunk by chunk (pure: no rclpy).

:class:`BagPlayback` opens a rosbag2 bag directory or a plain ``.mcap`` and hands out the
messages as they are stored — CDR bytes untouched, with log time, topic, type and the QoS
their publishers offered — for ``psmeid replay``. It never decodes a message.

Reading is sequential with the ``mcap`` library's non-seeking
:class:`~mcap.stream_reader.StreamReader`; every chunk is decoded on its own and its CRC
checked, so a damaged file gives up only what is damaged:

- a chunk whose CRC (or decompression) fails is skipped, the next one is read;
- a file that ends early (truncated, writer killed) or whose record framing is broken is
  read up to the damage, and everything after it is lost;
- each loss is kept as a :class:`ReadProblem` (byte offset and what happened) and
  :meth:`BagPlayback.damage` turns them into one line for the user.

Channels are known before the first message: from the file's summary section when it is
intact, else from a first pass over the records. What a file must be to be played at all
(exists, non-empty, MCAP magic, header profile ``ros2``) is checked when it is opened and
raises :class:`~psmeid_ros.errors.BagError`.
"""

from __future__ import annotations

import heapq
import struct
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from psmeid_ros.bag.layout import PROFILE, ROS2_SCHEMA_ENCODINGS, UNFINISHED_LENGTH, locate_bag
from psmeid_ros.errors import BagError
from psmeid_ros.interfaces.topics import BAG_ONLY_TOPICS, CLOCK, topic_spec

__all__ = [
    "DEFAULT_DEPTH",
    "PROFILE",
    "BagPlayback",
    "ChannelInfo",
    "RawMessage",
    "ReadProblem",
    "ReplayQos",
    "clock_cdr",
    "replay_qos",
]

#: Keep-last depth when the bag does not say (rclcpp's default QoS is 10; a replay bursts).
DEFAULT_DEPTH = 1000


@dataclass(frozen=True)
class ReplayQos:
    """The QoS a replay publisher offers (a pure stand-in for an rclpy profile).

    Attributes:
        reliable: reliable (True) or best effort.
        transient_local: transient-local (True) or volatile durability.
        depth: keep-last history depth (``keep_all``: ignored).
        keep_all: keep-all history.
    """

    reliable: bool
    transient_local: bool
    depth: int
    keep_all: bool = False


@dataclass(frozen=True)
class ChannelInfo:
    """One MCAP channel: a topic with its type, encodings and recorded QoS.

    Attributes:
        channel_id: MCAP channel id.
        topic: topic name.
        msgtype: ROS 2 type from the channel's schema, ``pkg/msg/Name`` ("": no schema).
        schema_encoding: the schema's encoding (``ros2msg`` for rosbag2).
        message_encoding: the messages' encoding (``cdr`` for ROS 2).
        offered_qos: the QoS offers recorded with the channel (rosbags ``Qos`` records).
        type_hash: ``RIHS01_...`` type hash recorded with the channel (None: not recorded).
    """

    channel_id: int
    topic: str
    msgtype: str
    schema_encoding: str
    message_encoding: str
    offered_qos: tuple[Any, ...] = ()
    type_hash: str | None = None

    @property
    def unusable(self) -> str | None:
        """Why a ROS 2 publisher cannot replay this channel (None: it can)."""
        if not self.msgtype:
            return f"topic '{self.topic}' has no schema, so its message type is unknown"
        if self.schema_encoding not in ROS2_SCHEMA_ENCODINGS:
            return (
                f"topic '{self.topic}' has a '{self.schema_encoding}' schema "
                f"('{self.msgtype}'), not a ROS 2 message type"
            )
        if self.message_encoding != "cdr":
            return f"topic '{self.topic}' is encoded '{self.message_encoding}', not cdr"
        return None


@dataclass(frozen=True)
class RawMessage:
    """One stored message.

    Attributes:
        channel: its channel.
        log_time_ns: record time, ns (the suite records sim time).
        publish_time_ns: publish time, ns.
        sequence: the channel's sequence number.
        data: the serialized bytes, untouched.
    """

    channel: ChannelInfo
    log_time_ns: int
    publish_time_ns: int
    sequence: int
    data: bytes

    @property
    def topic(self) -> str:
        """Topic name."""
        return self.channel.topic

    @property
    def msgtype(self) -> str:
        """ROS 2 type name."""
        return self.channel.msgtype


@dataclass(frozen=True)
class ReadProblem:
    """Something in the file that could not be read.

    Attributes:
        offset: byte offset in the ``.mcap`` where it was found.
        what: description, e.g. ``chunk fails its CRC check (log time 1.2-3.4 ms)``.
        fatal: reading stopped there (the rest of the file is lost).
    """

    offset: int
    what: str
    fatal: bool = False


def clock_cdr(ns: int) -> bytes:
    """A ``rosgraph_msgs/Clock`` as little-endian CDR, for a clock made from log times."""
    sec, nsec = divmod(int(ns), 1_000_000_000)
    return b"\x00\x01\x00\x00" + struct.pack("<iI", sec, nsec)


def replay_qos(channel: ChannelInfo) -> ReplayQos:
    """What a replay publisher of ``channel`` offers, as rosbag2's player adapts it.

    Reliable only if every recorded offer was reliable, transient-local only if every one
    was; keep-last with the deepest recorded depth (an unknown or zero depth — what rclpy
    reports for a remote offer — becomes the suite topic's own depth, else
    :data:`DEFAULT_DEPTH`). Without recorded offers: reliable, volatile (``/clock``: best
    effort, as ROS's clock QoS).
    """
    from rosbags.interfaces import QosDurability, QosHistory, QosReliability

    spec = topic_spec(channel.topic)
    offers = channel.offered_qos
    if not offers:
        reliable = channel.topic != CLOCK.name if spec is None else spec.reliable
        return ReplayQos(reliable, False, spec.depth if spec else DEFAULT_DEPTH)
    reliable = all(q.reliability == QosReliability.RELIABLE for q in offers)
    transient = all(q.durability == QosDurability.TRANSIENT_LOCAL for q in offers)
    keep_all = any(q.history == QosHistory.KEEP_ALL for q in offers)
    depth = max(int(q.depth) for q in offers)
    if depth <= 0:
        depth = spec.depth if spec is not None else DEFAULT_DEPTH
    return ReplayQos(reliable, transient, depth, keep_all)


def _parse_qos(text: Any) -> tuple[Any, ...]:
    """rosbag2 ``offered_qos_profiles`` (YAML string or list) as Qos records; () if unusable."""
    from rosbags.rosbag2.metadata import parse_qos

    if not text:
        return ()
    try:
        return tuple(parse_qos(text))
    except Exception:  # any malformed entry: the offer is unknown, defaults apply
        return ()


@dataclass(frozen=True)
class _ChunkStart:
    """Marker: the records of a chunk starting at log time ``start_ns`` follow."""

    start_ns: int


def _ms(ns: int) -> str:
    return f"{ns * 1e-6:.3f}"


class BagPlayback:
    """A bag opened for replay: its header checked, its channels known.

    Args:
        path: a rosbag2 bag directory (``metadata.yaml`` + one ``.mcap``) or an ``.mcap``.
        topics: play only these topics (None: all).

    Raises:
        BagError: missing path, empty file, not MCAP, header profile not ``ros2``, a topic
            asked for that the bag does not have, or an unreadable ``metadata.yaml``.
    """

    def __init__(self, path: str | Path, *, topics: Sequence[str] | None = None) -> None:
        self.path = Path(path)
        where = locate_bag(self.path)
        self.mcap_path, self.metadata, self.note = where.mcap, where.metadata or {}, where.note
        self.size = self.mcap_path.stat().st_size
        if self.size == 0:
            raise BagError(f"bag file '{self.mcap_path}' is empty (0 bytes)")
        self.profile, self.library = self._read_header()
        if self.profile != PROFILE:
            raise BagError(
                f"bag file '{self.mcap_path}' has MCAP profile '{self.profile}', "
                f"not '{PROFILE}': not a ROS 2 bag"
            )
        self._meta_qos = self._metadata_topics()
        #: problems of the last pass over the records (channels pass, then each messages())
        self.problems: list[ReadProblem] = []
        self._summary_cache: Any = None
        self.channels: dict[int, ChannelInfo] = self._find_channels()
        self.selected: frozenset[str] = frozenset()
        self.select(topics)
        self.messages_read = 0
        self.counts: dict[str, int] = {}

    @property
    def topics(self) -> list[str]:
        """Topic names of the bag's channels, sorted."""
        return sorted({c.topic for c in self.channels.values()})

    @property
    def playable(self) -> list[str]:
        """The topics a replay publishes: every channel's but the bag-only ones
        (``BAG_ONLY_TOPICS``: the logger's one-by-one copy of batched samples), sorted."""
        return [t for t in self.topics if t not in BAG_ONLY_TOPICS]

    def select(self, topics: Sequence[str] | None) -> None:
        """Play only ``topics`` (None: every playable topic, see :attr:`playable`).

        Raises:
            BagError: a topic the bag does not have, or one that exists only in bags.
        """
        known = self.topics
        if topics is not None:
            missing = [t for t in topics if t not in known]
            if missing:
                raise BagError(
                    f"topic '{missing[0]}' is not in bag '{self.path}' "
                    f"(it has: {', '.join(known) or 'no topics'})"
                )
            bag_only = [t for t in topics if t in BAG_ONLY_TOPICS]
            if bag_only:
                raise BagError(
                    f"topic '{bag_only[0]}' exists only in bags (the logger's copy of the "
                    "batched samples, never published by a run): replay "
                    "/psmeid/plant/samples instead"
                )
        self.selected = frozenset(self.playable if topics is None else topics)

    # ------------------------------------------------------------------ opening
    def _open(self) -> IO[bytes]:
        try:
            return self.mcap_path.open("rb")
        except OSError as exc:
            raise BagError(f"cannot open bag file '{self.mcap_path}': {exc.strerror}") from None

    def _read_header(self) -> tuple[str, str]:
        from mcap.records import Header
        from mcap.stream_reader import StreamReader
        from mcap.writer import MCAP0_MAGIC

        with self._open() as f:
            if f.read(len(MCAP0_MAGIC)) != MCAP0_MAGIC:
                raise BagError(f"'{self.mcap_path}' is not an MCAP file (no MCAP magic)")
            f.seek(0)
            try:
                first = next(iter(StreamReader(f, record_size_limit=self.size).records))
            except Exception as exc:  # any damage of the first record
                raise BagError(
                    f"bag file '{self.mcap_path}' has no readable MCAP header: "
                    f"{type(exc).__name__}: {exc}"
                ) from None
        if not isinstance(first, Header):
            raise BagError(
                f"bag file '{self.mcap_path}' starts with a {type(first).__name__} record, "
                "not an MCAP header"
            )
        return first.profile, first.library

    def _metadata_topics(self) -> dict[str, tuple[Any, ...]]:
        out: dict[str, tuple[Any, ...]] = {}
        for entry in self.metadata.get("topics_with_message_count") or []:
            try:
                tm = entry["topic_metadata"]
                out[str(tm["name"])] = _parse_qos(tm.get("offered_qos_profiles"))
            except (KeyError, TypeError):
                continue
        return out

    @property
    def expected_counts(self) -> dict[str, int] | None:
        """Messages per topic according to ``metadata.yaml`` (None: no metadata)."""
        entries = self.metadata.get("topics_with_message_count")
        if not entries:
            return None
        out: dict[str, int] = {}
        for entry in entries:
            try:
                out[str(entry["topic_metadata"]["name"])] = int(entry["message_count"])
            except (KeyError, TypeError, ValueError):
                return None
        return out

    def _channel(self, ch: Any, schemas: dict[int, Any]) -> ChannelInfo:
        schema = schemas.get(ch.schema_id)
        qos = _parse_qos(ch.metadata.get("offered_qos_profiles")) or self._meta_qos.get(
            ch.topic, ()
        )
        return ChannelInfo(
            channel_id=int(ch.id),
            topic=str(ch.topic),
            msgtype="" if schema is None else str(schema.name),
            schema_encoding="" if schema is None else str(schema.encoding),
            message_encoding=str(ch.message_encoding),
            offered_qos=qos,
            type_hash=ch.metadata.get("topic_type_hash") or None,
        )

    def _find_channels(self) -> dict[int, ChannelInfo]:
        summary = self._summary_cache = self._summary()
        if summary is not None and summary.channels:
            return {
                int(i): self._channel(ch, summary.schemas) for i, ch in summary.channels.items()
            }
        # no (usable) summary: a first pass over the records
        from mcap.records import Channel, Schema

        schemas: dict[int, Any] = {}
        channels: dict[int, ChannelInfo] = {}
        for _, rec in self._records(inner=(Schema, Channel)):
            if isinstance(rec, Schema):
                schemas[rec.id] = rec
            elif isinstance(rec, Channel):
                channels[rec.id] = self._channel(rec, schemas)
        return channels

    def _summary(self) -> Any:
        """The file's summary section, or None (absent, truncated or damaged)."""
        from mcap.reader import SeekingReader

        try:
            with self._open() as f:
                return SeekingReader(f, record_size_limit=self.size).get_summary()
        except Exception:  # any damage at the end of the file: scan the records instead
            return None

    # ------------------------------------------------------------------ reading
    def _records(self, inner: tuple[type, ...] | None = None) -> Iterator[tuple[int, Any]]:
        """(byte offset, record) of every readable record, chunks opened; problems kept.

        Args:
            inner: decode only records of these types out of chunks (None: all records).
        """
        from mcap.records import Chunk, DataEnd, Footer
        from mcap.stream_reader import CRCValidationError, StreamReader, breakup_chunk

        self.problems = []
        with self._open() as f:
            it = iter(
                StreamReader(
                    f, emit_chunks=True, validate_crcs=True, record_size_limit=self.size
                ).records
            )
            while True:
                start = f.tell()
                try:
                    rec = next(it)
                except StopIteration:
                    return
                except CRCValidationError as exc:
                    if not self.problems:  # a damaged chunk already explains it
                        self.problems.append(
                            ReadProblem(start, f"the data section fails its CRC check ({exc})")
                        )
                    return
                except Exception as exc:  # any framing damage: nothing after it is reliable
                    self.problems.append(self._stop_problem(start, exc))
                    return
                if isinstance(rec, Chunk):
                    try:
                        records: Iterable[Any] = breakup_chunk(rec, validate_crc=True)
                    except CRCValidationError:
                        self.problems.append(
                            ReadProblem(
                                start,
                                f"the chunk at byte {start} fails its CRC check (log time "
                                f"{_ms(rec.message_start_time)}-{_ms(rec.message_end_time)} ms):"
                                " skipped",
                            )
                        )
                        continue
                    except Exception as exc:  # bad compression or records inside the chunk
                        self.problems.append(
                            ReadProblem(
                                start,
                                f"the chunk at byte {start} cannot be decoded "
                                f"({type(exc).__name__}: {exc}): skipped",
                            )
                        )
                        continue
                    if inner is None:
                        yield start, _ChunkStart(rec.message_start_time)
                    for r in records:
                        if inner is None or isinstance(r, inner):
                            yield start, r
                elif isinstance(rec, (DataEnd, Footer)):
                    continue
                else:
                    yield start, rec

    def _stop_problem(self, offset: int, exc: BaseException) -> ReadProblem:
        from mcap.exceptions import EndOfFile

        rest = self.size - offset
        if rest <= 0:
            what = f"the file ends at byte {offset} without its footer (truncated)"
        elif isinstance(exc, (EndOfFile, struct.error)):
            what = f"the file is truncated at byte {offset} (the last {rest} bytes are cut short)"
        elif type(exc).__name__ == "RecordLengthLimitExceeded" and self._unfinished_at(offset):
            what = (
                f"the file ends in an unfinished chunk at byte {offset} (its writer stopped "
                f"before closing it; the last {rest} bytes are not played: `psmeid bag "
                "repair` keeps its complete records)"
            )
        else:
            what = (
                f"unreadable record at byte {offset} ({type(exc).__name__}: {exc}); "
                f"the last {rest} bytes are lost"
            )
        return ReadProblem(offset, what, fatal=True)

    def _unfinished_at(self, offset: int) -> bool:
        """Whether a chunk record with the writer's placeholder length starts at ``offset``."""
        from mcap.opcode import Opcode

        with self.mcap_path.open("rb") as f:
            f.seek(offset)
            head = f.read(9)
        return head == struct.pack("<BQ", Opcode.CHUNK, UNFINISHED_LENGTH)

    def messages(self) -> Iterator[RawMessage]:
        """The selected topics' messages in log-time order (a new pass over the file each call).

        Chunks are read one after the other and merged: a message is handed out once
        every chunk still to come starts (its ``message_start_time``, from the summary's
        chunk index; without a summary, the next chunk's own) after it, so memory stays
        within the chunks whose time ranges overlap, and a file with a summary comes out
        exactly sorted by log time (ties in file order) however its chunks overlap (a
        recorder writes a late message into a later chunk). Messages outside chunks
        count as chunks of one. Without a summary (a cut-off file), a message of a chunk
        that starts before messages already handed out comes out late, at once.

        Damage is not raised: :attr:`problems` lists it once the iterator is exhausted.
        """
        from mcap.records import Channel, Message, Schema

        schemas: dict[int, Any] = {}
        channels = dict(self.channels)
        self.messages_read = 0
        self.counts = {}
        orphans = 0
        selected = self.selected
        pending: list[tuple[int, int, RawMessage]] = []
        order = 0
        # per chunk offset: the earliest start of this chunk and every later one
        summary = self._summary_cache if self._summary_cache is not None else self._summary()
        later_start: dict[int, int] = {}
        index = sorted(
            getattr(summary, "chunk_indexes", None) or (), key=lambda c: c.chunk_start_offset
        )
        low: int | None = None
        for ci in reversed(index):
            t = int(ci.message_start_time)
            low = t if low is None else min(low, t)
            later_start[int(ci.chunk_start_offset)] = low
        for start, rec in self._records():
            if isinstance(rec, _ChunkStart):
                bound = min(rec.start_ns, later_start.get(start, rec.start_ns))
                while pending and pending[0][0] < bound:
                    yield self._out(heapq.heappop(pending)[2])
            elif isinstance(rec, Message):
                ch = channels.get(rec.channel_id)
                if ch is None:
                    orphans += 1
                    continue
                self.messages_read += 1
                if ch.topic not in selected:
                    continue
                msg = RawMessage(ch, rec.log_time, rec.publish_time, rec.sequence, rec.data)
                heapq.heappush(pending, (rec.log_time, order, msg))
                order += 1
            elif isinstance(rec, Schema):
                schemas[rec.id] = rec
            elif isinstance(rec, Channel) and rec.id not in channels:
                channels[rec.id] = self._channel(rec, schemas)
                self.channels[rec.id] = channels[rec.id]
        while pending:
            yield self._out(heapq.heappop(pending)[2])
        if orphans:
            self.problems.append(
                ReadProblem(0, f"{orphans} messages on channels whose record was lost were skipped")
            )

    def _out(self, msg: RawMessage) -> RawMessage:
        self.counts[msg.topic] = self.counts.get(msg.topic, 0) + 1
        return msg

    @property
    def start_time_ns(self) -> int | None:
        """Log time the bag starts at (summary statistics, else metadata.yaml), ns.

        None when neither is there (a truncated plain file): the first message's then.
        """
        stats = getattr(self._summary_cache, "statistics", None)
        if stats is not None and stats.message_count > 0:
            return int(stats.message_start_time)
        try:
            return int(self.metadata["starting_time"]["nanoseconds_since_epoch"])
        except (KeyError, TypeError, ValueError):
            return None

    # ------------------------------------------------------------------ reporting
    def damage(self) -> str | None:
        """One line on what the last :meth:`messages` pass could not read (None: nothing)."""
        if not self.problems:
            return None
        parts = [p.what for p in self.problems[:3]]
        if len(self.problems) > 3:
            parts.append(f"{len(self.problems) - 3} more problems")
        expected = self.expected_counts
        got = f"{self.messages_read} messages read"
        if expected is not None:
            got += f" of the {sum(expected.values())} in metadata.yaml"
        return f"bag file '{self.mcap_path}' is damaged: {'; '.join(parts)}; {got}"

    def summary_line(self) -> str:
        """``N messages: topic n, ...`` of the last pass."""
        per = ", ".join(f"{t} {n}" for t, n in self.counts.items()) or "nothing"
        return f"{sum(self.counts.values())} messages ({per})"
