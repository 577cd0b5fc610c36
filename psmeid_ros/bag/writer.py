"""A rosbag2-compatible MCAP bag writer (pure: no rclpy).

The layout is rosbag2's (storage ``mcap``, metadata version 9)::

    <bag>/metadata.yaml      written on close (atomically: temp file + rename)
    <bag>/<bag>_0.mcap       profile ros2, ros2msg schemas, cdr channels

Foxglove's MCAP writer (``foxglove-sdk``, the Rust ``mcap`` crate under Python) writes the
file: it computes chunk, data and summary CRCs (rosbags' own MCAP writer leaves every CRC
at 0) and costs about 1.5 us per message, against about 8 us for the pure-Python ``mcap``
writer; this is the logger's hot path. rosbags supplies the schemas, type hashes and
the QoS records. Every channel carries ``offered_qos_profiles`` (rosbag2's YAML, the QoS
the publishers really offered) and ``topic_type_hash``. Chunks are bounded
(``chunk_size`` bytes of records); the open chunk streams to disk as it fills (through
the writer's 8 KiB buffer; uncompressed chunks) and reaches the OS in full when it is
closed (the writer seeks back to fill in its header). A writer killed before
:meth:`BagWriter.close` loses at most its open chunk: the file then ends in a chunk whose
length is still the writer's placeholder
(:data:`~psmeid_ros.bag.layout.UNFINISHED_LENGTH`), and
:func:`~psmeid_ros.bag.repair.repair_bag` keeps every closed chunk and the complete
records of that one.

foxglove's writer does not raise when a write fails (a full disk, a file-size limit): it
logs ``McapError(...)`` for that message and every one after it. :class:`BagWriter`
keeps the first such record of its thread (none reaches the log), raises one
:class:`~psmeid_ros.errors.BagError` naming the cause, writes nothing more, and on
:meth:`BagWriter.close` seals the file in place (:func:`~psmeid_ros.bag.seal.seal_bag`) with
what reached the disk, into the space it holds in the bag directory while it records
(:data:`~psmeid_ros.bag.layout.RESERVE_FILE`).
"""

from __future__ import annotations

import contextlib
import errno
import logging
import os
import re
import shutil
import threading
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any, Literal

import foxglove
import yaml
from foxglove import Context, Schema
from foxglove.mcap import MCAPCompression, MCAPWriteOptions
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2.metadata import dump_qos_v9
from rosbags.typesys.store import Typestore

from psmeid_ros.bag.layout import (
    CHUNK_SIZE,
    CUSTOM_DATA_RECORD,
    PROFILE,
    RESERVE_FILE,
    mcap_file,
)
from psmeid_ros.bag.types import message_definition, suite_typestore
from psmeid_ros.errors import BagError

if TYPE_CHECKING:
    from foxglove._foxglove_py import BaseChannel

__all__ = ["CUSTOM_DATA_RECORD", "INFINITE", "BagWriter", "make_qos", "prepare_bag_dir", "qos_yaml"]


#: rmw's RMW_DURATION_INFINITE as rosbag2 writes it.
INFINITE = QosTime(9223372036, 854775807)

#: Free bytes below which a failed write is put down to a full disk.
_FULL_BELOW = 64 * 1024

#: The logger foxglove's MCAP sink reports a failed write to (a record per message).
_FOXGLOVE_LOG = "foxglove.log_sink_set"


class _WriteFailures(logging.Filter):
    """foxglove's MCAP writer does not raise when a write fails (a full disk, a file size
    limit): its sink logs ``McapError(...)`` to Python's logging, once per message from
    then on, in the thread that wrote. The first of those is kept for that thread's
    writer (:meth:`take`) and none reaches the log."""

    def __init__(self) -> None:
        super().__init__()
        self._local = threading.local()

    def filter(self, record: logging.LogRecord) -> bool:
        text = record.getMessage()
        if "McapError" not in text:
            return True
        if getattr(self._local, "first", None) is None:
            self._local.first = text
        return False

    def take(self) -> str | None:
        """The first failure logged in this thread since the last call (None: none)."""
        first: str | None = getattr(self._local, "first", None)
        self._local.first = None
        return first


_FAILURES = _WriteFailures()
logging.getLogger(_FOXGLOVE_LOG).addFilter(_FAILURES)
logging.getLogger(_FOXGLOVE_LOG).setLevel(logging.WARNING)  # enabled, so it is seen


#: The reserve (RESERVE_FILE) a writer holds for closing the bag on a full disk: this much,
#: bytes, plus RESERVE_PER_CHUNK for every chunk written (its index in the summary).
RESERVE_BASE = 64 * 1024
RESERVE_PER_CHUNK = 160


class _Reserve:
    """Disk space held in a file of the bag directory (allocated, not sparse), grown with
    the bag, freed to seal the bag on a full disk or removed when it closes. Best effort:
    a file system without ``posix_fallocate`` or already full holds less."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.size = 0

    def ensure(self, size: int) -> None:
        if size <= self.size:
            return
        try:
            fd = os.open(self.path, os.O_WRONLY | os.O_CREAT, 0o644)
        except OSError:
            return
        try:
            os.posix_fallocate(fd, 0, size)
            self.size = size
        except (OSError, AttributeError):
            pass
        finally:
            os.close(fd)

    def free(self) -> None:
        self.size = 0
        with contextlib.suppress(OSError):
            self.path.unlink()


def _os_error(text: str) -> int | None:
    """The errno in a foxglove/Rust I/O error text (``code: 28`` / ``os error 28``)."""
    found = re.search(r"(?:code: |os error )(\d+)", text)
    return int(found.group(1)) if found else None


_COMPRESSION: dict[str, MCAPCompression | None] = {
    "none": None,
    "zstd": MCAPCompression.Zstd,
    "lz4": MCAPCompression.Lz4,
}


def make_qos(
    *,
    reliable: bool,
    depth: int,
    keep_all: bool = False,
    transient_local: bool = False,
    deadline: QosTime = INFINITE,
    lifespan: QosTime = INFINITE,
    liveliness_lease_duration: QosTime = INFINITE,
) -> Qos:
    """A QoS record (rosbags' ``Qos``) with ROS defaults for what is not given."""
    return Qos(
        QosHistory.KEEP_ALL if keep_all else QosHistory.KEEP_LAST,
        depth,
        QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
        QosDurability.TRANSIENT_LOCAL if transient_local else QosDurability.VOLATILE,
        deadline,
        lifespan,
        QosLiveliness.AUTOMATIC,
        liveliness_lease_duration,
        False,
    )


def qos_yaml(profiles: Sequence[Qos]) -> str:
    """rosbag2's ``offered_qos_profiles`` string (metadata version 9: policy names)."""
    if not profiles:
        return ""
    return yaml.safe_dump(
        [dict(d) for d in dump_qos_v9(list(profiles))], default_flow_style=False, sort_keys=False
    )


def prepare_bag_dir(path: str | Path, *, overwrite: bool = False) -> None:
    """Create an empty bag directory at ``path``.

    An existing path is refused unless ``overwrite`` is true, and even then only a
    directory that holds nothing but ``metadata.yaml``, ``.mcap`` and ``.tmp`` files is
    removed.

    Raises:
        BagError: the path exists (and may not be replaced) or cannot be created.
    """
    p = Path(path)
    if p.exists():
        if not p.is_dir():
            raise BagError(f"bag path '{p}' exists and is not a directory")
        entries = list(p.iterdir())
        if entries:
            looks_like_bag = all(
                e.is_file() and (e.name == "metadata.yaml" or e.suffix in (".mcap", ".tmp"))
                for e in entries
            )
            if not overwrite:
                raise BagError(
                    f"bag '{p}' already exists (choose another name, or allow overwrite)"
                )
            if not looks_like_bag:
                raise BagError(f"refusing to overwrite '{p}': it holds files other than a bag's")
            shutil.rmtree(p)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise BagError(f"cannot create bag directory '{p}': {exc.strerror}") from None


class _Topic:
    __slots__ = (
        "channel",
        "count",
        "log",
        "msgtype",
        "name",
        "qos",
        "rihs01",
        "serialization_format",
    )

    def __init__(
        self,
        name: str,
        msgtype: str,
        channel: BaseChannel,
        rihs01: str,
        qos: Sequence[Qos],
        fmt: str,
    ) -> None:
        self.name = name
        self.msgtype = msgtype
        self.channel = channel
        self.log = channel.log  # (bytes, log_time, sink_id): the binary path, no checks
        self.rihs01 = rihs01
        self.qos = list(qos)
        self.serialization_format = fmt
        self.count = 0


class BagWriter:
    """Write one rosbag2 bag directory; a context manager, :meth:`close` is idempotent.

    Args:
        path: the bag directory to create (its name also names the ``.mcap``).
        chunk_size: close a chunk once its records exceed this many bytes (>= 1024).
        compression: chunk compression, ``none`` (rosbag2's default), ``zstd`` or ``lz4``.
        overwrite: replace an existing bag at ``path`` (only a directory holding nothing
            but a ``metadata.yaml`` and ``.mcap`` files is ever removed).
        typestore: types for schemas and hashes (default: Kilted + psmeid_msgs).
        custom_data: string key/values stored in ``metadata.yaml``'s ``custom_data``.
        ros_distro: written to ``metadata.yaml``.

    Raises:
        BagError: the path exists (and ``overwrite`` is false or it is not a bag), or the
            directory/file cannot be created.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        chunk_size: int = CHUNK_SIZE,
        compression: Literal["none", "zstd", "lz4"] = "none",
        overwrite: bool = False,
        typestore: Typestore | None = None,
        custom_data: Mapping[str, str] | None = None,
        ros_distro: str = "kilted",
    ) -> None:
        if isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size < 1024:
            raise BagError(f"chunk_size = {chunk_size!r} is invalid: allowed an integer >= 1024")
        if compression not in _COMPRESSION:
            raise BagError(f"compression = {compression!r} is invalid: allowed none, zstd, lz4")
        self.path = Path(path)
        self.mcap_path = mcap_file(self.path)
        self.compression = compression
        self.chunk_size = chunk_size
        self.typestore = typestore or suite_typestore()
        self.custom_data = dict(custom_data or {})
        #: custom_data gained an entry while recording (:meth:`mark`): its record again
        self._marked = False
        self.ros_distro = ros_distro
        self._topics: dict[str, _Topic] = {}
        self._start = 2**63 - 1
        self._end = 0
        self._count = 0
        self._closed = False
        #: why writing stopped (a failed write): then nothing more is written
        self._failed: str | None = None
        self._prepare_dir(overwrite)
        # a context of its own: channels of other writers (or of foxglove's global
        # context) never reach this file
        self._context = Context()
        options = MCAPWriteOptions(
            compression=_COMPRESSION[compression],
            profile=PROFILE,
            chunk_size=chunk_size,
            calculate_chunk_crcs=True,
            calculate_data_section_crc=True,
            calculate_summary_section_crc=True,
            compression_threads=0,
        )
        try:
            self._writer = foxglove.open_mcap(
                self.mcap_path, context=self._context, writer_options=options
            )
        except OSError as exc:
            raise BagError(f"cannot create bag file '{self.mcap_path}': {exc.strerror}") from None
        if self.custom_data:
            # at the start too, so that a bag cut off before close still says what it holds
            self._writer.write_metadata(CUSTOM_DATA_RECORD, dict(self.custom_data))
        self._reserve = _Reserve(self.path / RESERVE_FILE)
        self._reserve.ensure(RESERVE_BASE)

    # ----------------------------------------------------------------- set-up
    def _prepare_dir(self, overwrite: bool) -> None:
        prepare_bag_dir(self.path, overwrite=overwrite)

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    # ----------------------------------------------------------------- writing
    @property
    def topics(self) -> dict[str, int]:
        """Topic name -> messages written so far."""
        return {name: t.count for name, t in self._topics.items()}

    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return self._count

    def has_topic(self, topic: str) -> bool:
        """Whether ``topic`` has a channel already."""
        return topic in self._topics

    def add_topic(
        self,
        topic: str,
        msgtype: str,
        *,
        offered_qos_profiles: Sequence[Qos] = (),
        serialization_format: str = "cdr",
    ) -> int:
        """Register a channel (and its type's schema once); returns the channel id.

        Args:
            topic: topic name.
            msgtype: ROS 2 type, ``pkg/msg/Name``.
            offered_qos_profiles: QoS offered by the topic's publishers (one per publisher).
            serialization_format: message encoding (``cdr``).

        Raises:
            BagError: closed writer, topic already registered, or unknown type.
        """
        if self._closed:
            raise BagError(f"bag '{self.path}' is closed")
        if topic in self._topics:
            raise BagError(f"topic '{topic}' is already registered in bag '{self.path}'")
        text, rihs01 = message_definition(msgtype, self.typestore)
        # the writer stores one schema record per distinct (name, encoding, data). The
        # channel is made on the context directly, as foxglove.Channel(context=...) does
        # inside: the Channel wrapper also files itself in a module-level registry for
        # foxglove.log(topic) that is never emptied (~9 KB per bag kept for good).
        channel = self._context._create_channel(
            topic,
            message_encoding=serialization_format,
            schema=Schema(name=msgtype, encoding="ros2msg", data=text.encode("utf-8")),
            metadata={
                "offered_qos_profiles": qos_yaml(offered_qos_profiles),
                "topic_type_hash": rihs01,
            },
        )
        self._topics[topic] = _Topic(
            topic, msgtype, channel, rihs01, offered_qos_profiles, serialization_format
        )
        return channel.id()

    def write(self, topic: str, data: bytes | bytearray | memoryview, log_time_ns: int) -> None:
        """Append one serialized message (publish time = log time, sequence = its count).

        Args:
            topic: a registered topic.
            data: the CDR bytes, stored untouched.
            log_time_ns: record time, ns (the suite uses the sim-time stamp).

        Raises:
            BagError: closed writer, unregistered topic, or a log time outside
                0 .. 2**64 - 1.
        """
        self.write_batch(topic, [data if type(data) is bytes else bytes(data)], [log_time_ns])

    def write_batch(
        self, topic: str, messages: Sequence[bytes], log_times_ns: Sequence[int]
    ) -> None:
        """Append serialized messages of one topic, in order (the logger's path).

        Args:
            topic: a registered topic.
            messages: the CDR bytes of each message (``bytes``), stored untouched.
            log_times_ns: record time of each message, ns (as many as ``messages``).

        Raises:
            BagError: closed writer, unregistered topic, lengths that differ, a message
                that is not ``bytes``, or a log time outside 0 .. 2**64 - 1 (the messages
                before it are written).
        """
        entry = self._topics.get(topic)
        if entry is None or self._closed:
            raise BagError(
                f"bag '{self.path}' is closed"
                if self._closed
                else f"topic '{topic}' is not registered in bag '{self.path}'"
            )
        if len(messages) != len(log_times_ns):
            raise BagError(
                f"{len(messages)} message(s) but {len(log_times_ns)} log time(s) for '{topic}'"
            )
        if self._failed is not None:
            raise BagError(self._failed)
        if not messages:
            return
        log = entry.log
        done = 0
        try:
            for data, t in zip(messages, log_times_ns, strict=True):
                log(data, t, None)
                done += 1
            self._raise_failed()
        except (OverflowError, TypeError) as exc:
            bad = log_times_ns[done]
            raise BagError(
                f"log time {bad!r} ns of a message on '{topic}' is invalid: allowed an "
                "integer 0 .. 2**64 - 1"
                if isinstance(exc, OverflowError) or not isinstance(bad, int)
                else f"message {done} on '{topic}' is {type(messages[done]).__name__}, not bytes"
            ) from None
        finally:
            self._account(entry, log_times_ns[:done] if done < len(messages) else log_times_ns)

    def _account(self, entry: _Topic, log_times_ns: Sequence[int]) -> None:
        if log_times_ns:
            entry.count += len(log_times_ns)
            self._count += len(log_times_ns)
            self._start = min(self._start, *log_times_ns)
            self._end = max(self._end, *log_times_ns)

    def _raise_failed(self) -> None:
        """Raise (and keep) a write failure foxglove's writer logged in this thread."""
        first = _FAILURES.take()
        if first is None:
            return
        code = _os_error(first)
        if code == errno.ENOSPC or self._disk_full():
            self._failed = f"disk full while writing bag '{self.path}': {os.strerror(errno.ENOSPC)}"
        else:
            why = os.strerror(code) if code is not None else first.splitlines()[0][:160]
            self._failed = f"cannot write bag '{self.path}': {why}"
        raise BagError(self._failed)

    def _disk_full(self) -> str:
        """``: the disk is full ...`` when the bag's file system has no space left."""
        try:
            st = os.statvfs(self.path)
        except OSError:
            return ""
        if st.f_bavail * st.f_frsize < _FULL_BELOW:
            free = st.f_bavail * st.f_frsize
            return f": the disk is full (No space left on device; {free} bytes free)"
        return ""

    def _finish(self) -> None:
        try:
            self._writer.close()
        except OSError as exc:
            raise BagError(f"cannot finish bag file '{self.mcap_path}': {exc.strerror}") from None
        except RuntimeError as exc:  # foxglove's writer: a failed write, e.g. ENOSPC
            cause = self._disk_full() or f": {str(exc).splitlines()[0][:160]}"
            raise BagError(f"cannot finish bag file '{self.mcap_path}'{cause}") from None
        finally:
            _FAILURES.take()
            for t in self._topics.values():
                t.channel.close()

    def flush(self) -> None:
        """Close the open chunk now (bounds what a crash can lose).

        Raises:
            BagError: a write failed (then or before).
        """
        if self._failed is not None:
            raise BagError(self._failed)
        if not self._closed:
            try:
                self._writer.flush()
            except (OSError, RuntimeError):
                _FAILURES.take()
                self._failed = f"cannot write bag '{self.path}'{self._disk_full()}"
                raise BagError(self._failed) from None
            self._raise_failed()
            try:
                chunks = self.mcap_path.stat().st_size // self.chunk_size + 1
            except OSError:
                return
            self._reserve.ensure(RESERVE_BASE + RESERVE_PER_CHUNK * chunks)

    def mark(self, key: str, value: str) -> None:
        """Add a custom_data entry while recording (``psmeid.refused``: the run was
        refused). It goes into ``metadata.yaml`` and, at close, into a second
        :data:`~psmeid_ros.bag.layout.CUSTOM_DATA_RECORD` record holding the whole
        custom_data (the one after the header is written already; the last one counts).

        Raises:
            BagError: the writer is closed.
        """
        if self._closed:
            raise BagError(f"bag '{self.path}' is closed")
        self.custom_data[str(key)] = str(value)
        self._marked = True

    # ----------------------------------------------------------------- closing
    def metadata(self) -> dict[str, Any]:
        """The ``rosbag2_bagfile_information`` mapping (metadata version 9)."""
        start = self._start if self._count else 0
        duration = self._end - start if self._count else 0
        name = self.mcap_path.name
        return {
            "version": 9,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": self._count,
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": t.name,
                        "type": t.msgtype,
                        "serialization_format": t.serialization_format,
                        "offered_qos_profiles": [dict(d) for d in dump_qos_v9(t.qos)],
                        "type_description_hash": t.rihs01,
                    },
                    "message_count": t.count,
                }
                for t in self._topics.values()
            ],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [name],
            "files": [
                {
                    "path": name,
                    "starting_time": {"nanoseconds_since_epoch": start},
                    "duration": {"nanoseconds": duration},
                    "message_count": self._count,
                }
            ],
            "custom_data": dict(self.custom_data) or None,
            "ros_distro": self.ros_distro,
        }

    def close(self) -> None:
        """Finish the ``.mcap`` (summary, indexes, CRCs) and write ``metadata.yaml``.

        After a failed write, or when finishing fails, the file is sealed in place with
        what reached the disk (:func:`~psmeid_ros.bag.seal.seal_bag`: a closed, readable
        bag) and :class:`BagError` says why writing stopped.
        """
        if self._closed:
            return
        self._closed = True
        if self._failed is not None:
            self._abandon()
            raise BagError(self._sealed(self._failed))
        info = self.metadata()
        self._reserve.free()
        try:
            self._finish_mcap(info)
        except BagError as exc:
            self._failed = str(exc)
            raise BagError(self._sealed(self._failed)) from None
        text = yaml.safe_dump(
            {"rosbag2_bagfile_information": info}, default_flow_style=False, sort_keys=False
        )
        meta = self.path / "metadata.yaml"
        tmp = meta.with_suffix(".yaml.tmp")
        try:
            tmp.write_text(text, encoding="utf-8")
            tmp.replace(meta)
        except OSError as exc:
            raise BagError(f"cannot write '{meta}': {exc.strerror}") from None

    def _abandon(self) -> None:
        """Let go of foxglove's writer after a failed write (it writes nothing more)."""
        try:
            self._writer.close()
        except (OSError, RuntimeError):
            pass
        finally:
            _FAILURES.take()
            for t in self._topics.values():
                t.channel.close()

    def _sealed(self, why: str) -> str:
        """``why``, and what :func:`~psmeid_ros.bag.seal.seal_bag` made of the file."""
        from psmeid_ros.bag.seal import seal_bag

        try:
            report = seal_bag(self.path)
        except BagError as exc:
            return f"{why}; {exc}"
        return f"{why}; the bag is closed with the {report.scan.message_count} message(s) written"

    def _finish_mcap(self, info: dict[str, Any]) -> None:
        try:
            if self._marked:
                self._writer.write_metadata(CUSTOM_DATA_RECORD, dict(self.custom_data))
            self._writer.write_metadata(
                "rosbag2",
                {
                    "serialized_metadata": yaml.safe_dump(
                        info, default_flow_style=False, sort_keys=False
                    )
                },
            )
        except (OSError, RuntimeError):
            pass  # the same failure ends _finish
        finally:
            self._finish()
