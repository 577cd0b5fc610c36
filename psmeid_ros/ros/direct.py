"""Subscriptions that one thread of the node takes itself, outside the executor.

A paced plant between processes integrates and publishes in its pacing thread, and the
trigger's answers (statuses, the release command) are what that thread waits for. Handed
over by the executor, every answer costs a wake-up of the executor's thread, the
interpreter's lock passed to it and back (at the switch interval), the node's lock and
an ``Event`` to wake the pacing thread. :class:`DirectReader` cuts that path: its
subscriptions are rcl handles created without an rclpy ``Subscription`` object (as
:mod:`psmeid_ros.ros.graph` does: ``Node.create_subscription`` would hand them to the
executor, and two takers would reorder the answers), taken with ``take_message`` by the
one thread that acts on them, which waits for them on its own rcl wait set, the leanest
loop rclpy allows (``benchmarks/dds_floor.py``). The graph shows them as the node's
subscriptions, with the QoS given.

The reader is used from one thread; :meth:`DirectReader.wake` (a guard condition) may be
called from any thread to end a wait at once, and :meth:`DirectReader.destroy` from the
reading thread when it is done.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.type_support import check_is_valid_msg_type

__all__ = ["DirectReader"]


class DirectReader:
    """Subscriptions of ``node`` taken by the caller, in the order given, each message to
    its handler.

    Args:
        node: the node they belong to (in the ROS graph).
        topics: per subscription ``(msg_type, topic, qos, raw, handler)``: ``raw`` hands
            the handler the serialized bytes, else the deserialized message.
    """

    def __init__(
        self,
        node: Node,
        topics: Sequence[tuple[Any, str, QoSProfile, bool, Callable[[Any], object]]],
    ) -> None:
        self._subs: list[tuple[Any, Any, bool, Callable[[Any], object]]] = []
        for msg_type, topic, qos, raw, handler in topics:
            check_is_valid_msg_type(msg_type)  # loads the type support
            with node.handle:
                handle = _rclpy.Subscription(
                    node.handle, msg_type, topic, qos.get_c_qos_profile(), None
                )
            self._subs.append((handle, msg_type, raw, handler))
        context = node.context.handle
        if context is None:
            raise RuntimeError("the node's context is not initialised")
        self._guard = _rclpy.GuardCondition(context)
        self._ws = _rclpy.WaitSet(len(self._subs), 1, 0, 0, 0, 0, context)
        self._destroyed = False

    def take(self, limit: int = 1000) -> int:
        """Hand every message already waiting to its handler (no waiting; at most
        ``limit`` per subscription, so that a flood cannot hold the caller); returns how
        many were handed over."""
        taken = 0
        for handle, msg_type, raw, handler in self._subs:
            take = handle.take_message
            for _ in range(limit):
                with handle:
                    got = take(msg_type, raw)
                if got is None:
                    break
                handler(got[0])
                taken += 1
        return taken

    def wait(self, timeout: float) -> int:
        """Take what waits; if nothing does, wait at most ``timeout`` s for a message (or
        :meth:`wake`) and take what came. Returns how many were handed over."""
        taken = self.take()
        if taken or timeout <= 0:
            return taken
        self.wait_only(timeout)
        return self.take()

    def wait_only(self, timeout: float) -> None:
        """Wait at most ``timeout`` s until a message waits (at once if one does) or
        :meth:`wake` is called; take nothing."""
        if self._destroyed:
            return
        ws = self._ws
        ws.clear_entities()
        for handle, _t, _r, _h in self._subs:
            ws.add_subscription(handle)
        ws.add_guard_condition(self._guard)
        ws.wait(max(int(timeout * 1e9), 0))  # (rclpy releases the interpreter's lock)

    def wake(self) -> None:
        """End the current :meth:`wait` at once (from any thread)."""
        if self._destroyed:
            return
        try:
            with self._guard:
                self._guard.trigger_guard_condition()
        except _rclpy.InvalidHandle:  # destroyed meanwhile: no wait left to end
            pass

    def destroy(self) -> None:
        """Drop the subscriptions (from the reading thread, once it is done; idempotent)."""
        if self._destroyed:
            return
        self._destroyed = True
        self._ws.destroy_when_not_in_use()
        for handle, _t, _r, _h in self._subs:
            handle.destroy_when_not_in_use()
        self._guard.destroy_when_not_in_use()
