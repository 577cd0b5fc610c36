"""Replay-test helpers: isolated domains, an in-process listener, damaged bags.

The listener is a plain rclpy node in the test process, on the test's private domain
(``ROS_DOMAIN_ID`` from ``RMWTestIsolator``, discovery limited to this host), subscribed
raw; what it received is decoded with rosbags, independently of rclpy's messages.
"""

from __future__ import annotations

import shutil
import threading
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import pytest

from psmeid_ros.bag.types import suite_typestore
from tests.ros.conftest import isolated_env, start_node  # noqa: F401  (start_node: a fixture)

REPO = Path(__file__).resolve().parents[2]
BAGS = REPO / "bags"
PARAMS = REPO / "params" / "paper.yaml"
REFERENCE = ("none", "pmeid", "psmeid", "noslam", "twoslam")
TS = suite_typestore()


def reference_bag(name: str) -> Path:
    """A committed reference bag (the test fails, not skips, if it is missing)."""
    path = BAGS / name
    assert (path / "metadata.yaml").is_file(), (
        f"reference bag {path} missing: regenerate with `psmeid reference-bags --out bags`"
    )
    return path


@pytest.fixture
def ros_env(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[dict[str, str]]:
    """A private domain for the child processes and for this process's listener."""
    with isolated_env(tmp_path / "roslog") as env:
        monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        monkeypatch.setenv("ROS_LOG_DIR", str(tmp_path / "roslog"))
        yield env


class Listener:
    """Raw subscriptions in this process, spun on a thread until :meth:`close`.

    Args:
        topics: (topic, rclpy message class, QoS profile) triples.
    """

    def __init__(self, topics: Sequence[tuple[str, Any, Any]]) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        self.context = Context()
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("replay_test_listener", context=self.context)
        self.received: dict[str, list[bytes]] = {t: [] for t, _, _ in topics}
        self.arrival: dict[str, list[float]] = {t: [] for t, _, _ in topics}
        for topic, cls, qos in topics:
            self.node.create_subscription(
                cls, topic, lambda data, t=topic: self._on(t, data), qos, raw=True
            )
        self._executor = SingleThreadedExecutor(context=self.context)
        self._executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _on(self, topic: str, data: bytes) -> None:
        self.received[topic].append(bytes(data))
        self.arrival[topic].append(time.monotonic())

    def _spin(self) -> None:
        while not self._stop.is_set():
            self._executor.spin_once(timeout_sec=0.02)

    def decoded(self, topic: str, msgtype: str) -> list[Any]:
        """The messages received on ``topic``, decoded by rosbags."""
        return [TS.deserialize_cdr(raw, msgtype) for raw in list(self.received[topic])]

    def close(self) -> None:
        import rclpy

        self._stop.set()
        self._thread.join(timeout=5)
        self._executor.shutdown(timeout_sec=1)
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture
def listen(ros_env: dict[str, str]) -> Iterator[Any]:
    """``listen(topics)`` starts a :class:`Listener`; all are closed after the test."""
    made: list[Listener] = []

    def start(topics: Sequence[tuple[str, Any, Any]]) -> Listener:
        listener = Listener(topics)
        made.append(listener)
        return listener

    yield start
    for listener in made:
        listener.close()


def copy_bag(name: str, dest: Path) -> Path:
    """A writable copy of a reference bag directory."""
    out = dest / name
    shutil.copytree(reference_bag(name), out)
    return out


# ---------------------------------------------------------------- damaged bags
def mcap_of(bag: Path) -> Path:
    """The .mcap inside a reference bag directory."""
    return bag / f"{bag.name}_0.mcap"


def chunk_spans(mcap: Path) -> list[tuple[int, int, int, int]]:
    """(offset, length, first log time, last log time) of every chunk, from the summary."""
    from mcap.reader import make_reader

    with mcap.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    return [
        (c.chunk_start_offset, c.chunk_length, c.message_start_time, c.message_end_time)
        for c in summary.chunk_indexes
    ]


def chunk_messages(mcap: Path) -> list[list[tuple[str, int, bytes]]]:
    """The messages of each chunk, chunk by chunk (mcap library, chunks split by hand)."""
    from mcap.records import Channel, Chunk, Message
    from mcap.stream_reader import StreamReader, breakup_chunk

    topics: dict[int, str] = {}
    chunks = []
    with mcap.open("rb") as f:
        for rec in StreamReader(f, emit_chunks=True).records:
            if isinstance(rec, Chunk):
                msgs = []
                for r in breakup_chunk(rec):
                    if isinstance(r, Channel):
                        topics[r.id] = r.topic
                    elif isinstance(r, Message):
                        msgs.append((topics[r.channel_id], r.log_time, bytes(r.data)))
                chunks.append(msgs)
    return chunks


def truncated(src: Path, dest: Path, size: int) -> Path:
    """The first ``size`` bytes of ``src``."""
    dest.write_bytes(src.read_bytes()[:size])
    return dest


def flipped(src: Path, dest: Path, chunk: int) -> Path:
    """``src`` with one bit flipped in the middle of the records of chunk ``chunk``."""
    data = bytearray(src.read_bytes())
    offset, length, _, _ = chunk_spans(src)[chunk]
    data[offset + length // 2] ^= 0x10
    dest.write_bytes(bytes(data))
    return dest


def rewritten(
    src: Path, dest: Path, *, profile: str = "ros2", rename: dict[str, str] | None = None
) -> Path:
    """``src`` copied record by record with the mcap writer (another profile, or schemas
    renamed to types that exist nowhere, their text replaced by ``float64 x``)."""
    from mcap.reader import make_reader
    from mcap.writer import Writer

    rename = rename or {}
    with src.open("rb") as f, dest.open("wb") as out:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        writer = Writer(out)
        writer.start(profile=profile, library="tests/replay")
        schema_ids = {}
        for sid, sc in summary.schemas.items():
            if sc.name in rename:
                schema_ids[sid] = writer.register_schema(rename[sc.name], sc.encoding, b"float64 x")
            else:
                schema_ids[sid] = writer.register_schema(sc.name, sc.encoding, sc.data)
        channel_ids = {
            cid: writer.register_channel(
                ch.topic, ch.message_encoding, schema_ids[ch.schema_id], ch.metadata
            )
            for cid, ch in summary.channels.items()
        }
        for _, ch, m in reader.iter_messages():
            writer.add_message(channel_ids[ch.id], m.log_time, m.data, m.publish_time, m.sequence)
        writer.finish()
    return dest


def raw_messages(mcap: Path, topic: str) -> list[tuple[int, bytes]]:
    """(log time, bytes) of ``topic`` in an intact file, read by the mcap library."""
    from mcap.reader import make_reader

    with mcap.open("rb") as f:
        return [
            (m.log_time, bytes(m.data))
            for _, _, m in make_reader(f, validate_crcs=True).iter_messages(topics=[topic])
        ]
