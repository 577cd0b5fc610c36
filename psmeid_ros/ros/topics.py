"""The suite's topics: see :mod:`psmeid_ros.interfaces.topics` (re-exported here)."""

from psmeid_ros.interfaces.topics import (
    CLOCK,
    LOGGER_SAMPLE,
    RELEASE,
    SAMPLE,
    SAMPLES,
    STATUS,
    SUITE_TOPICS,
    TopicSpec,
    topic_spec,
)

__all__ = [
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
