"""What the ROS graph shows of a node that reads a topic on the intra-process bus.

On the bus (:mod:`psmeid_ros.ros.intra`) a node reads its topics through a local handler,
not through a middleware subscription, so ``ros2 topic info -v`` would show no subscriber
of ``/psmeid/plant/samples``, ``status`` or ``release`` in a one-process run. Each node
therefore keeps, per topic it reads on the bus, a real rcl subscription with the QoS of
its middleware path (history cut to the last message): the graph shows the node as a
subscriber, and nothing takes its data. The handle is created without an rclpy
``Subscription`` object (rclpy's ``Node.create_subscription`` would hand it to the
executor, which would wake and take every message); it is registered with the bus as a
middleware reader inside the process (:meth:`~psmeid_ros.ros.intra.LocalBus.
note_middleware_reader`), so a publisher counts it out of the readers it publishes to the
middleware for: with no reader outside the process, nothing is written to the middleware
and the pacing path does what it does without these handles.
"""

from __future__ import annotations

from typing import Any

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile
from rclpy.type_support import check_is_valid_msg_type

from psmeid_ros.ros.intra import LocalBus

__all__ = ["shadow_subscription"]


def shadow_subscription(
    node: Node, msg_type: Any, topic: str, qos: QoSProfile, bus: LocalBus
) -> object:
    """A graph-only subscription of ``topic`` (a resolved name) by ``node``; returns the
    handle, which the caller keeps for the node's life (dropping it removes it)."""
    profile = QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=1,
        reliability=qos.reliability,
        durability=qos.durability,
    )
    check_is_valid_msg_type(msg_type)  # loads the type support
    with node.handle:
        handle = _rclpy.Subscription(
            node.handle, msg_type, topic, profile.get_c_qos_profile(), None
        )
    bus.note_middleware_reader(topic)
    return handle
