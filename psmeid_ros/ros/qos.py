"""QoS profiles of the suite's topics (rclpy), and their conversion to bag records.

Samples, status and release commands are reliable (lockstep depends on every answer
arriving); ``/clock`` is offered as rclcpp's ``ClockQoS`` (best effort, keep last 1). The
logger subscribes with a deep queue; for ``/clock`` best effort, which matches either offer.
"""

from __future__ import annotations

from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)

from psmeid_ros.interfaces.topics import TopicSpec

__all__ = ["bag_qos", "publisher_qos", "recorder_qos", "subscriber_qos"]


def publisher_qos(spec: TopicSpec) -> QoSProfile:
    """What a publisher of ``spec`` offers."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=spec.depth,
        reliability=ReliabilityPolicy.RELIABLE if spec.reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.VOLATILE,
    )


def subscriber_qos(spec: TopicSpec) -> QoSProfile:
    """What a node of the suite asks for when it consumes ``spec`` (same as the offer)."""
    return publisher_qos(spec)


def recorder_qos(spec: TopicSpec) -> QoSProfile:
    """What the logger asks for: the offer's reliability, a deep keep-last queue."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=spec.record_depth,
        reliability=ReliabilityPolicy.RELIABLE if spec.reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.VOLATILE,
    )


def _time(d: Duration) -> QosTime:
    sec, nsec = divmod(int(d.nanoseconds), 1_000_000_000)
    return QosTime(sec, nsec)


def bag_qos(profile: QoSProfile) -> Qos:
    """An rclpy QoS profile (e.g. a publisher's offer from the graph) as a bag record."""
    return Qos(
        QosHistory(int(profile.history)),
        int(profile.depth),
        QosReliability(int(profile.reliability)),
        QosDurability(int(profile.durability)),
        _time(profile.deadline),
        _time(profile.lifespan),
        QosLiveliness(int(profile.liveliness)),
        _time(profile.liveliness_lease_duration),
        bool(profile.avoid_ros_namespace_conventions),
    )
