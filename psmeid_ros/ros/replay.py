"""Replaying a bag onto a live ROS graph: raw CDR bytes, recorded timing, ``/clock`` (rclpy).

:class:`Replayer` takes a :class:`~psmeid_ros.bag.playback.BagPlayback` and publishes its
messages untouched (``Publisher.publish(bytes)``) on their recorded topics, one publisher
per topic, typed from the bag's schemas and offering the QoS their recorded publishers
offered (:func:`~psmeid_ros.bag.playback.replay_qos`). Message i leaves at wall time
``start + (log_time_i - t_0) / rate`` (t_0: the bag's start time), in log-time order;
one that is already late leaves at once.

``/clock`` follows the bag so that nodes with ``use_sim_time`` run on the bag's time:

- ``recorded``: the bag's own ``/clock`` messages, played like any topic;
- ``log``: one ``rosgraph_msgs/Clock`` made from each new log time, published just before
  the first message carrying it (log times never go backwards on ``/clock``);
- ``auto``: ``recorded`` if the bag has a ``/clock`` topic, else ``log``;
- ``off``: nothing on ``/clock``.

The replayer does not spin: it only publishes. Stopping is cooperative (a callable
polled at least every :data:`POLL_S`), so a signal ends a replay promptly.
"""

from __future__ import annotations

import contextlib
import importlib
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from psmeid_ros.bag.playback import BagPlayback, ChannelInfo, ReplayQos, clock_cdr, replay_qos
from psmeid_ros.errors import BagError
from psmeid_ros.interfaces.topics import CLOCK

__all__ = [
    "CLOCK_MODES",
    "POLL_S",
    "ReplayStats",
    "Replayer",
    "clock_mode_for",
    "message_class",
    "rclpy_qos",
]

CLOCK_MODES = ("auto", "recorded", "log", "off")
#: Longest sleep between two looks at the stop flag, s (wall).
POLL_S = 0.05
#: Name of the replay node on the graph.
NODE_NAME = "psmeid_replay"


def message_class(msgtype: str, topic: str) -> Any:
    """The installed Python class of ROS 2 type ``pkg/msg/Name`` (``pkg/Name`` accepted).

    Raises:
        BagError: the type is not installed here (no ``pkg.msg`` module with ``Name``).
    """
    parts = msgtype.split("/")
    if len(parts) == 3 and parts[1] == "msg":
        pkg, name = parts[0], parts[2]
    elif len(parts) == 2:
        pkg, name = parts
    else:
        raise BagError(f"topic '{topic}' has message type '{msgtype}': not a ROS 2 message type")
    unknown = BagError(
        f"message type '{msgtype}' of topic '{topic}' is unknown here (no installed "
        f"{pkg}.msg.{name}): install its package, or leave the topic out with --topics"
    )
    if not (pkg.isidentifier() and name.isidentifier()):
        raise unknown
    try:
        module = importlib.import_module(f"{pkg}.msg")
    except ImportError:
        raise unknown from None
    cls = getattr(module, name, None)
    if cls is None or not hasattr(type(cls), "__import_type_support__"):
        raise unknown
    return cls


def rclpy_qos(q: ReplayQos) -> QoSProfile:
    """An rclpy profile for a pure :class:`ReplayQos`."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL if q.keep_all else HistoryPolicy.KEEP_LAST,
        depth=max(1, q.depth),
        reliability=ReliabilityPolicy.RELIABLE if q.reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL
        if q.transient_local
        else DurabilityPolicy.VOLATILE,
    )


def clock_mode_for(mode: str, playback: BagPlayback) -> str:
    """``recorded``, ``log`` or ``off`` for ``mode`` and this bag.

    Raises:
        BagError: ``recorded`` asked for a bag without ``/clock``.
    """
    has_clock = any(c.topic == CLOCK.name for c in playback.channels.values())
    if mode == "auto":
        return "recorded" if has_clock else "log"
    if mode == "recorded" and not has_clock:
        raise BagError(f"bag '{playback.path}' has no {CLOCK.name} topic to replay")
    return mode


@dataclass
class ReplayStats:
    """What a replay published.

    Attributes:
        published: messages published per topic (``/clock`` included).
        loops: passes over the bag completed.
        bag_span_ns: log time from the first to the last message of one pass, ns.
        wall_time_s: wall time from the first message to the last, summed over passes, s.
        stopped: stopped by the caller (a signal) before the end.
        unacked: reliable topics whose subscribers had not acknowledged everything at the end.
        type_hash_mismatch: topics whose installed type hash differs from the bag's.
        first_ack_wait_s: wall time the first messages waited for their acknowledgement
            (see :meth:`Replayer.confirm_first`), s; not counted as bag time.
        first_unacked: reliable topics whose first message was not acknowledged in time.
    """

    published: dict[str, int] = field(default_factory=dict)
    loops: int = 0
    bag_span_ns: int = 0
    wall_time_s: float = 0.0
    stopped: bool = False
    unacked: list[str] = field(default_factory=list)
    type_hash_mismatch: dict[str, tuple[str, str]] = field(default_factory=dict)
    first_ack_wait_s: float = 0.0
    first_unacked: list[str] = field(default_factory=list)

    @property
    def total(self) -> int:
        """Messages published."""
        return sum(self.published.values())


def _rihs(type_hash: Any) -> str:
    return f"RIHS{int(type_hash.version):02d}_{bytes(type_hash.value).hex()}"


class Replayer:
    """Publishers for a bag's topics on one node; plays the bag with its timing.

    Args:
        playback: the opened bag, with its topic selection.
        context: an initialised rclpy context.
        rate: playback speed, bag seconds per wall second (> 0).
        clock: ``recorded``, ``log`` or ``off`` (see :func:`clock_mode_for`).
        node_name: name of the replay node.
        also: called with (recorded topic, CDR bytes) of each message once published
            (``--foxglove``: the live view's ``offer``).

    Raises:
        BagError: a selected topic whose type is unknown here or that is not ROS 2/CDR,
            or two types on one topic.
    """

    def __init__(
        self,
        playback: BagPlayback,
        *,
        context: Context,
        rate: float = 1.0,
        clock: str = "recorded",
        node_name: str = NODE_NAME,
        remaps: Sequence[str] = (),
        also: Callable[[str, bytes], None] | None = None,
    ) -> None:
        if not rate > 0:
            raise ValueError(f"rate must be > 0, got {rate!r}")
        self.playback = playback
        self.rate = float(rate)
        self.clock = clock
        #: called with (recorded topic, CDR bytes) of each message published (the live view)
        self.also = also
        # validate every selected channel before creating anything on the graph
        types: dict[str, tuple[ChannelInfo, Any]] = {}
        for ch in playback.channels.values():
            if ch.topic not in playback.selected:
                continue
            if ch.unusable is not None:
                raise BagError(f"cannot replay bag '{playback.path}': {ch.unusable}")
            seen = types.get(ch.topic)
            if seen is not None and seen[0].msgtype != ch.msgtype:
                raise BagError(
                    f"topic '{ch.topic}' carries two types in bag '{playback.path}': "
                    f"'{seen[0].msgtype}' and '{ch.msgtype}'"
                )
            types[ch.topic] = (ch, message_class(ch.msgtype, ch.topic))
        # -r rules (``--ros-args -r /hull/sample:=/psmeid/plant/sample``): a recorded topic is
        # published under its remapped name, as ``ros2 bag play --remap`` does
        cli = ["--ros-args", *remaps] if remaps else None
        self.node = Node(node_name, context=context, cli_args=cli)
        self.publishers: dict[str, Publisher[Any]] = {}
        #: recorded topic -> the name it is published under (remapped)
        self.resolved: dict[str, str] = {}
        self.reliable: set[str] = set()
        self.stats = ReplayStats()
        for topic, (ch, cls) in types.items():
            q = replay_qos(ch)
            self.publishers[topic] = self.node.create_publisher(cls, topic, rclpy_qos(q))
            self.resolved[topic] = self.publishers[topic].topic_name
            if q.reliable:
                self.reliable.add(topic)
            self._check_hash(topic, ch)
        self._confirm: set[str] = set()
        self._confirm_s = 0.0
        self._clock_pub: Publisher[Any] | None = None
        if clock == "log":
            from rosgraph_msgs.msg import Clock

            self._clock_pub = self.node.create_publisher(
                Clock, CLOCK.name, rclpy_qos(ReplayQos(False, False, CLOCK.depth))
            )

    def _check_hash(self, topic: str, ch: ChannelInfo) -> None:
        if not ch.type_hash:
            return
        for info in self.node.get_publishers_info_by_topic(topic):
            if info.node_name == self.node.get_name():
                here = _rihs(info.topic_type_hash)
                if here != ch.type_hash and not here.startswith("RIHS-1"):
                    self.stats.type_hash_mismatch[topic] = (ch.type_hash, here)
                return

    @property
    def data_topics(self) -> list[str]:
        """Replayed topics other than ``/clock``."""
        return [t for t in self.publishers if t != CLOCK.name]

    def missing_subscribers(self, need: int) -> list[str]:
        """Replayed topics (``/clock`` aside) with fewer than ``need`` subscriptions."""
        return [t for t in self.data_topics if self.publishers[t].get_subscription_count() < need]

    def wait_for_subscribers(
        self, need: int, timeout_s: float, stop: Callable[[], bool] = lambda: False
    ) -> list[str]:
        """Wait until every replayed topic has ``need`` subscriptions; returns those short."""
        deadline = time.monotonic() + timeout_s
        while True:
            short = self.missing_subscribers(need)
            if not short or stop() or time.monotonic() >= deadline:
                return short
            time.sleep(0.01)

    def confirm_first(self, timeout_s: float) -> None:
        """Hold the next pass after the first message of each reliable topic until every
        matched subscriber acknowledged it (at most ``timeout_s`` per topic).

        A publisher counts a subscription as soon as *it* has matched it; the subscriber
        matches the publisher on its own, usually within milliseconds but sometimes much
        later (seen: more than 5 s, a discovery message repaired only at a heartbeat).
        Until then what is published reaches it only through the reliable protocol's
        repair, and not at all once this process has left. An acknowledgement proves the
        subscriber has matched. The wait is not bag time: the pass's schedule moves by it.
        """
        self._confirm = {t for t in self.data_topics if t in self.reliable}
        self._confirm_s = float(timeout_s)

    def _await_first_ack(self, topic: str, stop: Callable[[], bool]) -> float:
        """Wait (bounded, in slices so that a signal is seen) for the acks of ``topic``."""
        self._confirm.discard(topic)
        t0 = time.perf_counter()
        deadline = t0 + self._confirm_s
        pub = self.publishers[topic]
        while not pub.wait_for_all_acked(Duration(seconds=POLL_S)):
            if stop() or time.perf_counter() >= deadline:
                self.stats.first_unacked.append(topic)
                break
        waited = time.perf_counter() - t0
        self.stats.first_ack_wait_s += waited
        return waited

    def _count(self, topic: str) -> None:
        self.stats.published[topic] = self.stats.published.get(topic, 0) + 1

    def _sleep_until(self, target: float, stop: Callable[[], bool]) -> bool:
        """Sleep until perf_counter() >= target; False if stopped first."""
        while True:
            if stop():
                return False
            left = target - time.perf_counter()
            if left <= 0:
                return True
            time.sleep(min(left, POLL_S))

    def pause(self, seconds: float, stop: Callable[[], bool] = lambda: False) -> bool:
        """Sleep ``seconds`` of wall time; False if stopped first."""
        return self._sleep_until(time.perf_counter() + seconds, stop)

    def play_once(self, stop: Callable[[], bool] = lambda: False) -> bool:
        """One pass over the bag; False if stopped before its end.

        Wall time 0 of the pass is the bag's start time (its first log time over every
        topic, so that a topic subset keeps its place in the recording).
        """
        pubs = self.publishers
        clock_pub = self._clock_pub
        also = self.also
        rate = self.rate
        start = self.playback.start_time_ns
        t0_bag = 0
        t0_wall: float | None = None
        last_clock = -1
        first: int | None = None
        last = 0
        for msg in self.playback.messages():
            log = msg.log_time_ns
            if t0_wall is None:
                t0_wall = time.perf_counter()
                t0_bag = log if start is None or start > log else start
            if not self._sleep_until(t0_wall + (log - t0_bag) * 1e-9 / rate, stop):
                self.stats.stopped = True
                break
            if clock_pub is not None and log > last_clock:
                clock = clock_cdr(log)
                clock_pub.publish(clock)
                self._count(CLOCK.name)
                last_clock = log
                if also is not None:
                    also(CLOCK.name, clock)
            pub = pubs.get(msg.topic)
            if pub is None:  # a channel found only while reading, not selected or new
                continue
            pub.publish(msg.data)
            self._count(msg.topic)
            if also is not None:
                also(msg.topic, msg.data)
            if msg.topic in self._confirm:
                t0_wall += self._await_first_ack(msg.topic, stop)
            first = log if first is None else min(first, log)
            last = max(last, log)
        if t0_wall is not None:
            self.stats.wall_time_s += time.perf_counter() - t0_wall
        if first is not None:
            self.stats.bag_span_ns = max(self.stats.bag_span_ns, last - first)
        if self.stats.stopped:
            return False
        self.stats.loops += 1
        return True

    def finish(self, timeout_s: float = 2.0) -> None:
        """Wait (bounded) until reliable subscribers acknowledged everything published."""
        deadline = time.monotonic() + timeout_s
        for topic in sorted(self.reliable):
            left = max(0.0, deadline - time.monotonic())
            if self.stats.published.get(topic) and not self.publishers[topic].wait_for_all_acked(
                Duration(seconds=left)
            ):
                self.stats.unacked.append(topic)

    def destroy(self) -> None:
        """Remove the node from the graph (idempotent)."""
        with contextlib.suppress(Exception):  # already gone with its context
            self.node.destroy_node()
