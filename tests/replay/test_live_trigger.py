"""A replayed plant stream drives a live trigger node exactly as in the recording.

Only the plant samples and ``/clock`` of a reference bag are replayed (so every release
command seen comes from the live trigger); the trigger process runs with the paper's
parameters and ``use_sim_time``, on a private domain. What it published is received by a
listener in the test process and decoded with rosbags.

The replay runs at rate 0.05 (the 10 ms bag over 0.2 s of wall time). At rates 1 and 0.1,
on a loaded machine, the listener can miss a few of the trigger's 1001 status messages:
the trigger answers every sample at once and leaves 0.2 s after the last one, which can be
too soon for Fast DDS to repair a message lost in a burst (a repair waits for the writer's
next heartbeat).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from psmeid_ros.bag import read_run
from psmeid_ros.interfaces.topics import CLOCK, RELEASE, SAMPLE, STATUS
from psmeid_ros.ros.qos import subscriber_qos
from tests.replay.conftest import PARAMS, reference_bag
from tests.ros.conftest import Node, psmeid, wait_until

RC = "psmeid_msgs/msg/ReleaseCommand"
TSTAT = "psmeid_msgs/msg/TriggerStatus"


def _stamp(t: Any) -> int:
    return int(t.sec) * 1_000_000_000 + int(t.nanosec)


@pytest.mark.parametrize("name", ["psmeid", "noslam"])
def test_replay_drives_live_trigger_to_recorded_release(
    ros_env: dict[str, str],
    listen: Callable[..., Any],
    start_node: Callable[..., Node],
    tmp_path: Path,
    name: str,
) -> None:
    from psmeid_msgs.msg import ReleaseCommand, TriggerStatus

    bag = reference_bag(name)
    recorded = read_run(bag)
    listener = listen(
        [
            (RELEASE.name, ReleaseCommand, subscriber_qos(RELEASE)),
            (STATUS.name, TriggerStatus, subscriber_qos(STATUS)),
        ]
    )
    # wait_for_peers 1: the listener is the only subscriber of status and release
    trigger = start_node(
        "trigger",
        [
            "--params-file",
            str(PARAMS),
            "-p",
            "use_sim_time:=true",
            "-p",
            "wait_for_peers:=1",
        ],
        ros_env,
    )
    proc = psmeid(
        [
            "replay",
            str(bag),
            "--topics",
            SAMPLE.name,
            CLOCK.name,
            "--wait-for-subscribers",
            "1",
            "--rate",
            "0.05",
            "--json",
        ],
        ros_env,
        timeout=90,
    )
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    # the trigger ends by itself after answering the FINISHED sample
    assert trigger.wait(timeout=30) == 0, trigger.stderr
    n = recorded.n_samples
    wait_until(lambda: len(listener.received[STATUS.name]) >= n, 10, f"{n} status messages")

    statuses = listener.decoded(STATUS.name, TSTAT)
    releases = listener.decoded(RELEASE.name, RC)
    # the live trigger answered every replayed sample, in order, once
    assert [int(s.sample_index) for s in statuses] == recorded.sample_index.tolist()
    # its decisions equal the recorded trigger's, sample by sample
    assert recorded.status is not None
    live = [
        (int(s.sample_index), int(s.state), float(s.detector_value), int(s.debounce_count))
        for s in statuses
    ]
    rec = list(
        zip(
            recorded.status.sample_index.tolist(),
            recorded.status.state.tolist(),
            recorded.status.detector_value.tolist(),
            recorded.status.debounce_count.tolist(),
            strict=True,
        )
    )
    assert live == rec
    if name == "noslam":
        assert recorded.releases == [] and releases == []
        return
    (want,) = recorded.releases
    (got,) = releases
    assert int(got.answers_sample) == want.answers_sample
    assert int(got.detection_sample) == want.detection_sample
    assert int(got.delay_samples) == want.delay_samples
    # the reference bag's trigger sent its command when due (stamped then); the live one
    # sends it at detection, naming the same due sample, stamped with the detection
    assert want.sent_sample == want.answers_sample and want.stamp_ns == want.answers_sample * 10_000
    assert _stamp(got.header.stamp) == want.detection_stamp_ns  # sent at the detection
    assert _stamp(got.detection_stamp) == want.detection_stamp_ns
    # not vacuous: the recorded release is a real slam decision, 28 samples after detection
    assert want.answers_sample - want.detection_sample == want.delay_samples == 28
