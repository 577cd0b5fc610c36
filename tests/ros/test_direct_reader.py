"""DirectReader (psmeid_ros.ros.direct): subscriptions the calling thread takes itself, on
a private ROS domain with real rclpy publishers. The node's executor never dispatches
them, the graph shows them as the node's, every message reaches its handler once and in
order, a wait ends when a message comes, and ``wake`` ends a wait from another thread."""

from __future__ import annotations

import threading
import time

from psmeid_ros.bag.cdr import pack_trigger_status, status_index_state
from psmeid_ros.interfaces.topics import RELEASE, STATUS
from psmeid_ros.ros.direct import DirectReader
from psmeid_ros.ros.qos import publisher_qos, subscriber_qos
from tests.ros.conftest import probe_node


def _status(k: int) -> bytes:
    return pack_trigger_status(k * 10_000, k, 0, 0.0, 0, 0, 0, k + 27)


def test_the_reader_takes_its_topics_in_order_and_the_executor_does_not(ros_env) -> None:
    from psmeid_msgs.msg import ReleaseCommand, TriggerStatus

    with probe_node(ros_env, "direct_reader_probe") as (node, executor):
        statuses: list[int] = []
        releases: list[int] = []
        reader = DirectReader(
            node,  # type: ignore[arg-type]
            [
                (
                    TriggerStatus,
                    STATUS.name,
                    subscriber_qos(STATUS),
                    True,
                    lambda data: statuses.append(status_index_state(data)[0]),
                ),
                (
                    ReleaseCommand,
                    RELEASE.name,
                    subscriber_qos(RELEASE),
                    False,
                    lambda msg: releases.append(int(msg.answers_sample)),
                ),
            ],
        )
        status_pub = node.create_publisher(TriggerStatus, STATUS.name, publisher_qos(STATUS))
        release_pub = node.create_publisher(ReleaseCommand, RELEASE.name, publisher_qos(RELEASE))
        # the graph shows the node reading both topics
        assert status_pub.get_subscription_count() == 1
        assert release_pub.get_subscription_count() == 1
        names = {i.node_name for i in node.get_subscriptions_info_by_topic(STATUS.name)}
        assert names == {"direct_reader_probe"}
        # nothing waits yet: a short wait comes back empty
        assert reader.wait(0.01) == 0
        for k in range(50):
            status_pub.publish(_status(k))
        cmd = ReleaseCommand()
        cmd.answers_sample = 310
        release_pub.publish(cmd)
        # the executor spins the node meanwhile: it must not take them
        executor.spin_once(timeout_sec=0.05)  # type: ignore[attr-defined]
        give_up = time.monotonic() + 10
        while (len(statuses) < 50 or not releases) and time.monotonic() < give_up:
            reader.wait(0.1)
        assert statuses == list(range(50))
        assert releases == [310]
        assert list(node.subscriptions) == []  # nothing for the executor to take
        # a wait that a message ends: returns with it, long before its timeout
        t0 = time.monotonic()
        timer = threading.Timer(0.05, lambda: status_pub.publish(_status(50)))
        timer.start()
        assert reader.wait(30.0) == 1
        assert time.monotonic() - t0 < 20.0  # the message ended it, not the timeout
        assert statuses[-1] == 50
        # wake() from another thread ends an empty wait
        t0 = time.monotonic()
        threading.Timer(0.05, reader.wake).start()
        assert reader.wait(30.0) == 0
        assert time.monotonic() - t0 < 20.0  # the guard condition ended it
        timer.join()
        reader.destroy()
        reader.destroy()  # idempotent
        reader.wake()  # after destroy: nothing to end, no error
