"""The live view's readers (rclpy): how the suite's messages reach the Foxglove server.

- On the intra-process bus (a one-process run, :mod:`psmeid_ros.ros.intra`):
  :func:`tap_bus` adds a local reader per topic, after the suite's own, so that it runs in
  the publishing thread after the trigger and the logger have had the message; the plant
  then writes nothing more to the middleware than without the live view.
- Through the middleware (a process per node, or ``--no-intra-process``):
  :class:`MiddlewareTap` is one node, ``psmeid_live``, in the launcher's process with its
  own context and a thread that takes each queue every :data:`POLL_S` (no executor, no
  event per message, as the logger does), subscribing to each topic raw (CDR bytes, no
  decoding) and best effort, so that it never holds up a reliable writer. It is one more reader of
  each topic, in the run's enclave (:mod:`psmeid_ros.ros.identity`): the launcher tells the
  nodes that the run has it (``PSMEID_LIVE_TAPS``), and the plant and the trigger wait for
  it besides their ``wait_for_peers`` readers, which stay what was asked.

Each reader hands the message's bytes, with the suite topic it is (the name before any
remapping), to ``offer`` (:meth:`~psmeid_ros.live.server.LiveServer.offer`).
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

from psmeid_ros.interfaces.topics import CLOCK, RELEASE, SAMPLE, SAMPLES, STATUS, TopicSpec
from psmeid_ros.ros.intra import LocalBus

__all__ = ["LIVE_NODE", "MiddlewareTap", "tap_bus"]

#: The live view's node name on the graph.
LIVE_NODE = "psmeid_live"
#: The topics the live view reads.
TAPPED: tuple[TopicSpec, ...] = (SAMPLE, SAMPLES, STATUS, RELEASE, CLOCK)
#: The readers' queues are taken every this long, s (wall).
POLL_S = 0.005
#: After the run: the tap keeps taking until nothing came for this long, s (wall).
DRAIN_IDLE_S = 0.1
#: ... and at most this long, s.
DRAIN_MAX_S = 5.0

Offer = Callable[[str, bytes], None]


def tap_bus(bus: LocalBus, resolve: Callable[[str], str], offer: Offer) -> None:
    """Local readers of the suite's topics on ``bus``; ``resolve`` maps a suite topic to
    its name in this run (the nodes' remapping, e.g. a plant node's
    ``resolve_topic_name``)."""
    for spec in TAPPED:
        name = spec.name

        def handler(data: bytes, name: str = name) -> None:
            offer(name, data)

        bus.subscribe(resolve(name), handler)


class MiddlewareTap:
    """The ``psmeid_live`` node: raw best-effort readers of the suite's topics, polled by a
    thread of its own.

    Args:
        offer: called with (suite topic, CDR bytes) in the tap's thread, each topic's
            messages in order.
        domain_id: the run's ROS domain (None: ``ROS_DOMAIN_ID``).
        remaps: the run's ``-r`` rules (``--ros-args`` form, without ``--ros-args``).
        args: the process's ROS arguments (its ``--log-level``): in one process with the
            nodes, the first ``rclpy.init`` sets the process's logging.
    """

    def __init__(
        self,
        offer: Offer,
        *,
        domain_id: int | None = None,
        remaps: Sequence[str] = (),
        args: Sequence[str] = (),
    ) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.node import Node
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        from rclpy.signals import SignalHandlerOptions

        from psmeid_ros.ros.fastdds import use_suite_profiles
        from psmeid_ros.ros.replay import message_class

        use_suite_profiles()
        self._context = Context()
        rclpy.init(
            args=list(args),
            context=self._context,
            domain_id=domain_id,
            signal_handler_options=SignalHandlerOptions.NO,
        )
        cli = ["--ros-args", *remaps] if remaps else None
        self.node = Node(LIVE_NODE, context=self._context, cli_args=cli, enable_rosout=False)
        self._offer = offer
        self._subs: list[tuple[str, Any, int]] = []
        for spec in TAPPED:
            qos = QoSProfile(
                history=HistoryPolicy.KEEP_LAST,
                depth=spec.record_depth,
                reliability=ReliabilityPolicy.BEST_EFFORT,
                durability=DurabilityPolicy.VOLATILE,
            )
            cls = message_class(spec.msgtype, spec.name)
            # polled (never handed to an executor), as the logger's: no event per message
            sub = self.node.create_subscription(cls, spec.name, _never, qos, raw=True)
            self._subs.append((spec.name, sub, spec.record_depth))
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._poll, name="psmeid_live_tap", daemon=True)
        self._thread.start()

    def _take(self) -> int:
        """Hand what waits in every queue to ``offer``; returns how many messages."""
        from psmeid_ros.ros.spin import take_raw

        n = 0
        for name, sub, depth in self._subs:
            for data in take_raw(sub, depth):
                self._offer(name, data)
                n += 1
        return n

    def _poll(self) -> None:
        with contextlib.suppress(Exception):  # the context shut down under it
            while not self._stop.wait(POLL_S):
                self._take()

    def close(self, drain: bool = True) -> None:
        """Take what is still queued (``drain``: until a poll finds nothing for
        :data:`DRAIN_IDLE_S`, at most :data:`DRAIN_MAX_S`), then leave the graph."""
        self._stop.set()
        self._thread.join(timeout=2.0)
        if drain:
            deadline = time.monotonic() + DRAIN_MAX_S
            idle_from = time.monotonic()
            with contextlib.suppress(Exception):
                while time.monotonic() < deadline:
                    if self._take():
                        idle_from = time.monotonic()
                    elif time.monotonic() - idle_from >= DRAIN_IDLE_S:
                        break
                    time.sleep(POLL_S)
        with contextlib.suppress(Exception):
            self.node.destroy_node()
        with contextlib.suppress(Exception):
            import rclpy

            rclpy.shutdown(context=self._context)


def _never(msg: Any) -> None:
    """The callback of a polled subscription (never called: no executor takes it)."""
