"""Names users script against: the suite's topics, their types and QoS (pure, no rclpy).

Topics (remappable as usual with ``--ros-args -r``):

========================== ============================ ===================================
topic                      type                         QoS (publisher offer)
========================== ============================ ===================================
``/psmeid/plant/sample``   ``psmeid_msgs/PlantSample``  reliable, volatile, keep last 4096
``/psmeid/plant/samples``  ``psmeid_msgs/PlantSampleBatch`` reliable, volatile, keep last 1024
``/psmeid/trigger/release`` ``psmeid_msgs/ReleaseCommand`` reliable, volatile, keep last 16
``/psmeid/trigger/status`` ``psmeid_msgs/TriggerStatus`` reliable, volatile, keep last 4096
``/clock``                 ``rosgraph_msgs/Clock``      best effort, volatile, keep last 1
========================== ============================ ===================================

The plant publishes one of the two sample topics: ``PlantSample`` per sample
(``samples_per_message`` = 1) or ``PlantSampleBatch`` with N samples per message (N > 1).
The logger also writes each batch's samples one by one as ``PlantSample`` on
``/psmeid/logger/sample`` (``LOGGER_SAMPLE``; nobody subscribes to it), so that a bag of a
batched run plots as a time series in Foxglove.

``/clock`` is offered as ROS does (rclcpp's ``ClockQoS``); the logger asks for it best
effort with a deeper queue so that it records what arrives. The logger's queues for the
samples and the status are 16,384 deep (``record_depth``: 0.33 s at 50,000 msg/s, about
0.9 s of a lockstep run), so that a logger whose Python thread is held up loses nothing;
Fast DDS caps a reader's queue at its ``max_samples`` (5,000 by default), which the suite's
profile raises to match (``fastdds_profiles.xml``).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "BAG_ONLY_TOPICS",
    "CLOCK",
    "LOGGER_SAMPLE",
    "RELEASE",
    "SAMPLE",
    "SAMPLES",
    "STATUS",
    "SUITE_TOPICS",
    "TopicSpec",
    "topic_spec",
]


@dataclass(frozen=True)
class TopicSpec:
    """One suite topic.

    Attributes:
        name: fully qualified topic name.
        msgtype: ROS 2 type name, ``pkg/msg/Name``.
        reliable: reliable (True) or best effort (False) offer.
        depth: keep-last history depth of the publisher.
        record_depth: keep-last depth the logger subscribes with.
    """

    name: str
    msgtype: str
    reliable: bool
    depth: int
    record_depth: int


SAMPLE = TopicSpec("/psmeid/plant/sample", "psmeid_msgs/msg/PlantSample", True, 4096, 16384)
SAMPLES = TopicSpec("/psmeid/plant/samples", "psmeid_msgs/msg/PlantSampleBatch", True, 1024, 4096)
#: The samples of a batched run one by one, written by the logger (not on the wire).
LOGGER_SAMPLE = TopicSpec("/psmeid/logger/sample", "psmeid_msgs/msg/PlantSample", True, 1, 1)
RELEASE = TopicSpec("/psmeid/trigger/release", "psmeid_msgs/msg/ReleaseCommand", True, 16, 16)
STATUS = TopicSpec("/psmeid/trigger/status", "psmeid_msgs/msg/TriggerStatus", True, 4096, 16384)
CLOCK = TopicSpec("/clock", "rosgraph_msgs/msg/Clock", False, 1, 4096)

#: Every topic of the suite, in recording order.
SUITE_TOPICS: tuple[TopicSpec, ...] = (SAMPLE, SAMPLES, RELEASE, STATUS, CLOCK)


#: Topics that exist only in bags (written by the logger, never published by a node): a
#: replay leaves them out, so that it puts on the wire only what a run does.
BAG_ONLY_TOPICS: tuple[str, ...] = (LOGGER_SAMPLE.name,)


def topic_spec(name: str) -> TopicSpec | None:
    """The suite topic called ``name`` (None: not a suite topic)."""
    for spec in (*SUITE_TOPICS, LOGGER_SAMPLE):
        if spec.name == name:
            return spec
    return None
