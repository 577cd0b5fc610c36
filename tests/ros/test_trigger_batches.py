"""The trigger node between processes: batches in, one status per batch out, no /clock.

A real ``psmeid_trigger`` process on a private domain, fed sample batches (packed CDR, as
the plant sends them) by a probe node that also reads its answers. The graph shows the
trigger reading the batch topic and not ``/clock`` (its clock follows the samples'
stamps); it answers every batch with one status for the batch's last sample, sends one
release command naming detection + ``delay_samples``, and after the FINISHED sample it
ends by itself with exit status 0.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from psmeid_ros.bag.cdr import pack_plant_batch, unpack_release_command, unpack_trigger_status
from psmeid_ros.interfaces.topics import RELEASE, SAMPLES, STATUS
from tests.ros.conftest import PARAMS, probe_node, wait_until

N = 10  # samples per batch
BATCHES = 12
ONSET = 40  # first sample above the threshold (2 N): detected at ONSET + 1 (debounce 2)
DELAY = 5


def _batch(j: int, last: bool) -> bytes:
    k = np.arange(j * N, (j + 1) * N)
    outs = np.zeros((N, 7))
    outs[:, 3] = np.where(k >= ONSET, 40.0, 0.5)  # wave_force, N
    state = np.zeros(N, np.uint8)
    if last:
        state[-1] = 1  # FINISHED
    return pack_plant_batch(j * N * 10_000, j * N, 10_000, outs, np.zeros(N), k < 0, state)


def test_trigger_answers_batches_and_reads_no_clock(
    ros_env: dict[str, str], start_node: Any
) -> None:
    from psmeid_msgs.msg import PlantSampleBatch, ReleaseCommand, TriggerStatus

    from psmeid_ros.ros.qos import publisher_qos, subscriber_qos

    args = ["--params-file", str(PARAMS), "-p", "wait_for_peers:=1"]
    trigger = start_node("trigger", [*args, "-p", f"delay_samples:={DELAY}"], ros_env)
    statuses: list[bytes] = []
    releases: list[bytes] = []
    with probe_node(ros_env, "probe") as (node, ex):
        pub = node.create_publisher(PlantSampleBatch, SAMPLES.name, publisher_qos(SAMPLES))
        node.create_subscription(
            TriggerStatus, STATUS.name, statuses.append, subscriber_qos(STATUS), raw=True
        )
        node.create_subscription(
            ReleaseCommand, RELEASE.name, releases.append, subscriber_qos(RELEASE), raw=True
        )

        def trigger_reads(topic: str) -> bool:
            return any(
                i.node_name == "psmeid_trigger" for i in node.get_subscriptions_info_by_topic(topic)
            )

        deadline = time.monotonic() + 30
        while not (trigger_reads(SAMPLES.name) and pub.get_subscription_count() >= 1):
            assert time.monotonic() < deadline, "the trigger never subscribed to the batches"
            assert trigger.proc.poll() is None, trigger.stderr
            ex.spin_once(timeout_sec=0.05)
        assert not trigger_reads("/clock")
        for j in range(BATCHES):
            pub.publish(_batch(j, last=j == BATCHES - 1))
        deadline = time.monotonic() + 30
        while len(statuses) < BATCHES or not releases:
            assert time.monotonic() < deadline, f"{len(statuses)} statuses, {len(releases)} release"
            ex.spin_once(timeout_sec=0.05)
        wait_until(lambda: trigger.proc.poll() is not None, 30, "the trigger's end")
    assert trigger.wait(1) == 0, trigger.stderr
    last = [j * N + N - 1 for j in range(BATCHES)]
    answered = [unpack_trigger_status(s) for s in statuses]
    assert [(a[0], a[1]) for a in answered] == [(k * 10_000, k) for k in last]  # stamp, index
    (cmd,) = [unpack_release_command(r) for r in releases]
    assert (cmd[2], cmd[1], cmd[4]) == (ONSET + 1, ONSET + 1 + DELAY, DELAY)
