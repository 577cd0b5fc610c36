"""Intra-process delivery between the suite's nodes in one process (``--in-process``).

rclcpp hands a message from a publisher to the subscriptions of the same process without
the middleware (intra-process communication); rclpy has no such path, and through Fast
DDS every message costs a write, a wake-up of the executor, a take and a callback in each
reader (about 45 µs for a publish and its answer in one process). In a composed
suite the nodes share a :class:`LocalBus` instead: a publish calls the local readers'
handlers at once, in the publishing thread, with the same CDR bytes the middleware would
carry. So the plant's pacing thread runs, for each message, what ros2_control's
controller manager runs in each cycle: the plant (the hardware's read), the trigger's
decision on every sample of the batch (the controller's update), and the release command
into the plant's actuator (the write) before the next batch is integrated; the logger
records the same bytes. Nothing on that path waits for the middleware, so a command can
only be late when the process itself falls behind its deadlines (counted as misses).

A reader that queues what it gets instead of handling it at once (the logger's inbox)
tells the bus how much waits (:meth:`LocalBus.add_backlog`), and the plant bounds it by
its ``backlog_max`` (16,384 messages by default, the depth of the logger's queues between
processes): the lockstep plant, whose slices would otherwise keep the executor from the
logger's poll, holds its next slice while more than that wait, a causal paced plant stalls
(flow control, as a reliable reader's bounded queue holds a writer back between
processes), and a free paced plant, which never waits, ends the run with a fault.

The nodes still create their middleware publishers (the ROS graph shows them, the foreign
traffic checks see them) and publish on them only while a reader outside the bus is
subscribed (a recorder or Foxglove in another process): the node's local readers do not
subscribe through the middleware, so such a reader's message is never delivered twice.

Pure Python, no rclpy.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

__all__ = ["Handler", "LocalBus", "PendingLines"]

#: A local reader: called with the message's CDR bytes, in the publishing thread.
Handler = Callable[[bytes], None]


class LocalBus:
    """Topic name (resolved) -> the local readers' handlers, called in subscription order.

    A handler runs in the publisher's thread and may publish in turn (the trigger answers a
    batch with its status and a release command): delivery is depth first, like a chain of
    function calls. Handlers guard their own node's state; the bus only keeps the lists.
    """

    def __init__(self) -> None:
        self._handlers: dict[str, tuple[Handler, ...]] = {}
        self._lock = threading.Lock()
        self._middleware: dict[str, int] = {}
        self._decoded: dict[str, tuple[bytes, object]] = {}
        self._backlogs: tuple[Callable[[], int], ...] = ()

    def add_backlog(self, pending: Callable[[], int]) -> None:
        """A local reader that queues its messages: ``pending()`` says how many wait."""
        with self._lock:
            self._backlogs = (*self._backlogs, pending)

    def backlog(self) -> int:
        """Messages the local readers hold, not yet handled."""
        return sum(pending() for pending in self._backlogs)

    def subscribe(self, topic: str, handler: Handler) -> None:
        """Add a local reader of ``topic`` (a resolved name, e.g. ``/psmeid/plant/samples``)."""
        with self._lock:
            self._handlers[topic] = (*self._handlers.get(topic, ()), handler)

    def count(self, topic: str) -> int:
        """Local readers of ``topic``."""
        return len(self._handlers.get(topic, ()))

    def note_middleware_reader(self, topic: str) -> None:
        """A node of this process reads ``topic`` through the middleware although it gets
        it on the bus (a graph-only subscription, :mod:`psmeid_ros.ros.graph`)."""
        with self._lock:
            self._middleware[topic] = self._middleware.get(topic, 0) + 1

    def remote(self, topic: str, subscriptions: int) -> int:
        """Of the middleware's ``subscriptions`` of ``topic``, those outside the bus."""
        return max(0, subscriptions - self._middleware.get(topic, 0))

    def publish(self, topic: str, data: bytes, decoded: object = None) -> int:
        """Hand ``data`` to every local reader of ``topic``; returns how many there were.

        ``decoded``: the message as the publisher has it already decoded (the plant's
        batch arrays), which a reader may take with :meth:`decoded` instead of decoding
        ``data`` again; it must describe exactly the same message.
        """
        self._decoded[topic] = (data, decoded)
        handlers = self._handlers.get(topic, ())
        for handler in handlers:
            handler(data)
        return len(handlers)

    def decoded(self, topic: str, data: bytes) -> object:
        """What the publisher gave as ``decoded`` with ``data`` (the very object), else None."""
        got = self._decoded.get(topic)
        if got is None or got[0] is not data:
            return None
        return got[1]

    def close(self) -> None:
        """Drop every reader (the process is shutting down: nothing is delivered after)."""
        with self._lock:
            self._handlers = {}
            self._decoded = {}
            self._backlogs = ()


class PendingLines:
    """Info lines held back from the publishing thread and written later by a timer.

    rclpy's logger looks up its caller's source line on every call (about a millisecond),
    which on the bus would hold up the plant's pacing thread at the slam. Appends and the
    flush may come from different threads (a list's append and pop are atomic).
    """

    def __init__(self) -> None:
        self._lines: list[str] = []

    def add(self, text: str) -> None:
        self._lines.append(text)

    def flush(self, write: Callable[[str], object]) -> None:
        """Write every held line, in order, with ``write`` (a logger's ``info``)."""
        while self._lines:
            write(self._lines.pop(0))
