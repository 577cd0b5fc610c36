"""The logger records what already waits in its subscription queues when it closes.

A message that reached the logger's process but that its executor had not handed over
yet (a busy run cut by SIGTERM) is still "received": it goes into the bag. Checked with
a logger that never spins at all, so that everything it records comes from the drain.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.ros.conftest import wait_until

#: Above Fast DDS's default max_samples (5,000) and the publisher's history (4,096), below
#: the logger's record_depth (16,384, held by the suite's profile): all of it fits the queue
N = 12_000


def test_logger_records_queued_messages_when_it_closes(
    ros_env: dict[str, str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import rclpy
    from psmeid_msgs.msg import PlantSample
    from rclpy.context import Context
    from rclpy.duration import Duration
    from rclpy.signals import SignalHandlerOptions
    from rosbags.highlevel import AnyReader
    from rosgraph_msgs.msg import Clock

    from psmeid_ros.bag.cdr import pack_clock, pack_plant_sample
    from psmeid_ros.interfaces.topics import CLOCK, SAMPLE
    from psmeid_ros.ros.logger_node import LoggerNode
    from psmeid_ros.ros.qos import publisher_qos

    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    bag = tmp_path / "drained"
    ctx = Context()
    rclpy.init(context=ctx, signal_handler_options=SignalHandlerOptions.NO)
    try:
        logger = LoggerNode(context=ctx, cli_args=["--ros-args", "-p", f"bag_path:={bag}"])
        source = rclpy.create_node("drain_source", context=ctx)
        pub = source.create_publisher(PlantSample, SAMPLE.name, publisher_qos(SAMPLE))
        clock = source.create_publisher(Clock, CLOCK.name, publisher_qos(CLOCK))
        wait_until(lambda: pub.get_subscription_count() == 1, 20, "the logger's subscription")
        running = PlantSample.STATE_RUNNING
        for k in range(N):
            ns = k * 10_000
            pub.publish(
                pack_plant_sample(ns, k, 0.0, 0.0, k * 0.5, 1.0, 0.0, 0.0, 0.0, 0, 0.0, running)
            )
        clock.publish(pack_clock(12_345))
        # reliable: acknowledged = in the logger's reader queue, not yet taken by anybody
        assert pub.wait_for_all_acked(Duration(seconds=20))
        assert logger.writer.message_count == 0  # nothing spun: nothing recorded so far
        logger.shutdown()
        assert logger.writer.topics.get(SAMPLE.name, 0) == N
        logger.destroy_node()
        source.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)

    with AnyReader([bag]) as reader:  # an independent reader
        conns = [c for c in reader.connections if c.topic == SAMPLE.name]
        got = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(conns)]
    assert [int(m.sample_index) for m in got] == list(range(N))
    assert [m.tip_acceleration for m in got] == [k * 0.5 for k in range(N)]


@pytest.mark.parametrize("kind", ["events", "single"])
def test_logger_polls_its_queues_and_closes_at_the_end_sample(
    ros_env: dict[str, str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch, kind: str
) -> None:
    """Spun by either executor, the logger offers it no subscription to dispatch: its poll
    timer records every message, in order, and the STATE_FINISHED sample closes the bag."""
    import rclpy
    from psmeid_msgs.msg import PlantSample
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions
    from rosbags.highlevel import AnyReader

    from psmeid_ros.bag.cdr import pack_plant_sample
    from psmeid_ros.interfaces.topics import SAMPLE, SUITE_TOPICS
    from psmeid_ros.ros.logger_node import LoggerNode
    from psmeid_ros.ros.qos import publisher_qos
    from psmeid_ros.ros.spin import make_executor, take_raw

    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    n = 3000
    bag = tmp_path / kind
    ctx = Context()
    rclpy.init(context=ctx, signal_handler_options=SignalHandlerOptions.NO)
    try:
        logger = LoggerNode(context=ctx, cli_args=["--ros-args", "-p", f"bag_path:={bag}"])
        assert list(logger.subscriptions) == []  # what executors look for
        graph = logger.get_subscriber_names_and_types_by_node(logger.get_name(), "/")
        assert {name for name, _ in graph} == {s.name for s in SUITE_TOPICS}
        source = rclpy.create_node("poll_source", context=ctx)
        pub = source.create_publisher(PlantSample, SAMPLE.name, publisher_qos(SAMPLE))
        wait_until(lambda: pub.get_subscription_count() == 1, 20, "the logger's subscription")
        decoded = source.create_subscription(PlantSample, "/other", lambda m: None, 10)
        with pytest.raises(ValueError, match="not raw"):
            take_raw(decoded, 1)  # the logger's path takes CDR bytes only
        ex = make_executor(ctx, kind)
        ex.add_node(logger)
        for k in range(n):
            state = PlantSample.STATE_FINISHED if k == n - 1 else PlantSample.STATE_RUNNING
            pub.publish(pack_plant_sample(k * 10_000, k, 0.0, 0.0, 0.0, 0, 0, 0, 0, 0, 0.0, state))
            if k % 500 == 0:
                ex.spin_once(timeout_sec=0.01)
        wait_until(lambda: ex.spin_once(timeout_sec=0.05) or logger.done, 30, "the logger to close")
        assert logger.end_sample == n - 1
        assert logger.writer.topics == {SAMPLE.name: n}
        ex.shutdown()
        logger.destroy_node()
        source.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
    with AnyReader([bag]) as reader:
        got = [reader.deserialize(raw, c.msgtype).sample_index for c, _, raw in reader.messages()]
    assert got == list(range(n))
