"""The live view's readers (rclpy): how the suite's messages reach the Foxglove server.

- On the intra-process bus (a one-process run, :mod:`psmeid_ros.ros.intra`):
  :func:`tap_bus` adds a local reader per topic, after the suite's own, so that it runs in
  the publishing thread after the trigger and the logger have had the message; the plant
  then writes nothing more to the middleware than without the live view.
- Through the middleware (a process per node, or ``--no-intra-process``):
  :class:`MiddlewareTap` is one node, ``psmeid_live``, in the launcher's process with its
  own context and executor thread, subscribing to each topic raw (CDR bytes, no decoding)
  and best effort, so that it never holds up a reliable writer. It is one more reader of
  each topic: the launcher raises the plant's and the trigger's ``wait_for_peers`` by one,
  so that the run waits for its own readers as it does without the live view.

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
#: After the run: the tap keeps taking until nothing came for this long, s (wall).
DRAIN_IDLE_S = 0.2
#: ... and at most this long, s.
DRAIN_MAX_S = 2.0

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
    """The ``psmeid_live`` node: raw best-effort readers of the suite's topics, spun in a
    thread of its own.

    Args:
        offer: called with (suite topic, CDR bytes) in the tap's thread.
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
        self.last_message = time.monotonic()
        self._subs: list[Any] = []
        for spec in TAPPED:
            qos = QoSProfile(
                history=HistoryPolicy.KEEP_LAST,
                depth=spec.record_depth,
                reliability=ReliabilityPolicy.BEST_EFFORT,
                durability=DurabilityPolicy.VOLATILE,
            )

            def callback(data: bytes, name: str = spec.name) -> None:
                self.last_message = time.monotonic()
                offer(name, data)

            cls = message_class(spec.msgtype, spec.name)
            self._subs.append(
                self.node.create_subscription(cls, spec.name, callback, qos, raw=True)
            )
        from rclpy.executors import SingleThreadedExecutor

        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, name="psmeid_live_tap", daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        with contextlib.suppress(Exception):  # the context shut down under it
            while not self._stop.is_set() and self._context.ok():
                self._executor.spin_once(timeout_sec=0.05)

    def close(self, drain: bool = True) -> None:
        """Take what is still queued (``drain``: until nothing came for
        :data:`DRAIN_IDLE_S`, at most :data:`DRAIN_MAX_S`), then leave the graph."""
        if drain:
            deadline = time.monotonic() + DRAIN_MAX_S
            while time.monotonic() < deadline and time.monotonic() - self.last_message < (
                DRAIN_IDLE_S
            ):
                time.sleep(0.02)
        self._stop.set()
        self._thread.join(timeout=2.0)
        with contextlib.suppress(Exception):
            self._executor.shutdown()
            self.node.destroy_node()
        with contextlib.suppress(Exception):
            import rclpy

            rclpy.shutdown(context=self._context)
