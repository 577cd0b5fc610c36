"""``psmeid replay`` on a live graph: bytes, plain .mcap, --rate, --topics, --clock, --loop,
--domain-id, waiting for subscribers. A listener in the test process checks what arrived."""

from __future__ import annotations

import itertools
import json
import signal
import struct
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from psmeid_ros.interfaces.topics import CLOCK, RELEASE, SAMPLE, STATUS, TopicSpec
from psmeid_ros.ros.qos import subscriber_qos
from tests.replay.conftest import mcap_of, raw_messages, reference_bag
from tests.ros.conftest import psmeid, wait_until

WAIT = ["--wait-for-subscribers", "1"]


def _sub(spec: TopicSpec) -> tuple[str, Any, Any]:
    from psmeid_msgs.msg import PlantSample, ReleaseCommand, TriggerStatus
    from rosgraph_msgs.msg import Clock

    cls = {SAMPLE: PlantSample, RELEASE: ReleaseCommand, STATUS: TriggerStatus, CLOCK: Clock}
    return spec.name, cls[spec], subscriber_qos(spec)


def _replay(args: list[str], env: dict[str, str]) -> dict[str, Any]:
    proc = psmeid(["replay", *args, "--json"], env, timeout=90)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    return dict(json.loads(proc.stdout))


def test_plain_mcap_replays_the_recorded_bytes_untouched(
    ros_env: dict[str, str], listen: Callable[..., Any]
) -> None:
    mcap = mcap_of(reference_bag("psmeid"))
    listener = listen([_sub(SAMPLE), _sub(RELEASE), _sub(STATUS), _sub(CLOCK)])
    out = _replay([str(mcap), *WAIT], ros_env)
    want = {t.name: [d for _, d in raw_messages(mcap, t.name)] for t in (SAMPLE, RELEASE, STATUS)}
    for topic, data in want.items():
        n = len(data)
        wait_until(lambda t=topic, n=n: len(listener.received[t]) >= n, 10, topic)
        # reliable topics: every message, in order, byte for byte as stored
        assert listener.received[topic] == data
    # everything stored was published, /clock included
    assert out["published"] == {
        t.name: len(raw_messages(mcap, t.name)) for t in (SAMPLE, CLOCK, STATUS, RELEASE)
    }
    assert out["published"][SAMPLE.name] == 1001
    assert out["clock"] == "recorded" and out["damage"] is None and out["loops"] == 1
    # --wait-for-subscribers: the first message of each reliable topic was acknowledged
    assert out["first_unacknowledged_topics"] == [] and out["unacknowledged_topics"] == []
    # /clock is the bag's own (best effort: what arrived is a subsequence, in order)
    recorded = [d for _, d in raw_messages(mcap, CLOCK.name)]
    got = list(listener.received[CLOCK.name])
    assert got, "no /clock arrived"
    it = iter(recorded)
    assert all(any(g == r for r in it) for g in got)


def test_rate_scales_the_wall_time(ros_env: dict[str, str]) -> None:
    # twoslam holds 20 ms of bag time: 1 s of wall time at rate 0.02, 0.4 ms at rate 50
    bag = str(reference_bag("twoslam"))
    base = ["--topics", SAMPLE.name, "--delay", "0"]
    slow = _replay([bag, *base, "--rate", "0.02"], ros_env)
    fast = _replay([bag, *base, "--rate", "50"], ros_env)
    assert slow["bag_span_s"] == fast["bag_span_s"] > 0.019
    # the recorded /clock goes along: --topics does not filter it away
    n_clock = len(raw_messages(mcap_of(reference_bag("twoslam")), CLOCK.name))
    assert slow["published"] == fast["published"] == {SAMPLE.name: 2001, CLOCK.name: n_clock}
    # coarse ordering only (no absolute timing): slower rate, longer replay
    assert slow["wall_time_s"] > fast["wall_time_s"]
    assert slow["first_ack_wait_s"] == fast["first_ack_wait_s"] == 0.0  # not asked for
    assert slow["wall_time_s"] >= slow["bag_span_s"] / 0.02


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_loop_replays_until_a_signal(
    ros_env: dict[str, str], listen: Callable[..., Any], signum: int
) -> None:
    listener = listen([_sub(SAMPLE)])
    proc = subprocess.Popen(
        [sys.executable, "-m", "psmeid_ros.cli", "replay", str(reference_bag("psmeid")), "--loop",
         "--rate", "0.05", "--topics", SAMPLE.name, "--clock", "off", *WAIT, "--json"],
        env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip

    def passes_started() -> int:
        ks = [struct.unpack_from("<Q", d, 20)[0] for d in list(listener.received[SAMPLE.name])]
        return sum(1 for a, b in itertools.pairwise(ks) if b < a) + (1 if ks else 0)

    try:
        wait_until(lambda: passes_started() >= 3, 60, "a third pass over the bag")
        proc.send_signal(signum)
        out, err = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    assert "Traceback" not in err
    result = json.loads(out)
    assert result["loops"] >= 2 and result["stopped_by_signal"] == signal.Signals(signum).name
    # passes start again at sample 0 (sample_index sits at byte 20 of the CDR); a slow
    # listener's keep-last queue may drop samples, so only the restarts are checked
    ks = [struct.unpack_from("<Q", d, 20)[0] for d in listener.received[SAMPLE.name]]
    restarts = [b for a, b in itertools.pairwise(ks) if b < a]
    assert ks[0] == 0 and len(restarts) >= 2 and min(restarts) == 0


def test_domain_id_topics_filter_and_clock_from_log_times(
    ros_env: dict[str, str], listen: Callable[..., Any]
) -> None:
    listener = listen([_sub(SAMPLE), _sub(RELEASE), _sub(STATUS), _sub(CLOCK)])
    mine = int(ros_env["ROS_DOMAIN_ID"])
    other = {**ros_env, "ROS_DOMAIN_ID": str((mine + 101) % 230)}
    bag = reference_bag("psmeid")
    only = ["--topics", RELEASE.name, "--clock", "log"]
    # on another domain nobody listens: the wait times out, exit 3, one line
    proc = psmeid(["replay", str(bag), *only, *WAIT, "--wait-timeout", "1"], other)
    assert proc.returncode == 3
    assert proc.stderr.strip().splitlines() == [
        f"psmeid: error: no 1 subscription(s) on {RELEASE.name} within --wait-timeout 1 s"
    ]
    # --domain-id overrides the environment's domain; --topics leaves one topic
    out = _replay([str(bag), *only, *WAIT, "--domain-id", str(mine)], other)
    assert out["published"] == {RELEASE.name: 1, CLOCK.name: 1}
    wait_until(lambda: len(listener.received[RELEASE.name]) == 1, 10, "the release command")
    recorded = raw_messages(mcap_of(bag), RELEASE.name)
    assert listener.received[RELEASE.name] == [d for _, d in recorded]
    assert listener.received[SAMPLE.name] == [] and listener.received[STATUS.name] == []
    # the made-up clock carries the release's log time (best effort: it may be lost)
    for c in listener.decoded(CLOCK.name, "rosgraph_msgs/msg/Clock"):
        assert int(c.clock.sec) * 10**9 + int(c.clock.nanosec) == recorded[0][0]


def test_loop_over_a_bag_without_messages_ends(ros_env: dict[str, str], tmp_path: Path) -> None:
    from psmeid_ros.bag.writer import BagWriter

    with BagWriter(tmp_path / "hollow") as w:
        w.add_topic(SAMPLE.name, SAMPLE.msgtype)
    out = _replay([str(tmp_path / "hollow"), "--loop", "--delay", "0"], ros_env)
    assert out["messages_published"] == 0 and out["loops"] == 1


_SUBSCRIBER = """
import rclpy
from psmeid_msgs.msg import PlantSample
from psmeid_ros.ros.qos import subscriber_qos
from psmeid_ros.interfaces.topics import SAMPLE
rclpy.init()
node = rclpy.create_node("acknowledging_subscriber")
node.create_subscription(PlantSample, SAMPLE.name, lambda m: None, subscriber_qos(SAMPLE))
print("ready", flush=True)
rclpy.spin(node)
"""


def test_first_message_waits_for_the_subscribers_acknowledgement(
    ros_env: dict[str, str],
) -> None:
    # confirm_first (``--wait-for-subscribers``): a subscriber that has matched the replay
    # acknowledges the first sample and the pass goes on; one that cannot answer (stopped)
    # holds it for the bound, is named, and the pass still plays everything
    import rclpy
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions

    from psmeid_ros.bag.playback import BagPlayback
    from psmeid_ros.ros.replay import Replayer

    sub = subprocess.Popen(
        [sys.executable, "-c", _SUBSCRIBER], env=ros_env, stdout=subprocess.PIPE, text=True
    )
    ctx = Context()
    rclpy.init(context=ctx, signal_handler_options=SignalHandlerOptions.NO)
    try:
        assert sub.stdout is not None and sub.stdout.readline().strip() == "ready"
        pb = BagPlayback(reference_bag("psmeid"), topics=[SAMPLE.name])
        rep = Replayer(pb, context=ctx, rate=50.0, clock="off")
        assert rep.wait_for_subscribers(1, 30.0) == []
        rep.confirm_first(30.0)
        assert rep.play_once()
        assert rep.stats.first_unacked == []  # acknowledged, however late it matched us
        rep.finish(10.0)
        assert rep.stats.unacked == []
        waited_live = rep.stats.first_ack_wait_s
        sub.send_signal(signal.SIGSTOP)
        rep.confirm_first(1.0)
        assert rep.play_once()
        assert rep.stats.first_unacked == [SAMPLE.name]
        assert rep.stats.first_ack_wait_s - waited_live >= 1.0  # held for the bound
        assert rep.stats.published[SAMPLE.name] == 2 * 1001  # and then played on
        rep.destroy()
    finally:
        sub.send_signal(signal.SIGCONT)
        sub.kill()
        sub.wait()
        rclpy.shutdown(context=ctx)


def test_replay_to_nobody_says_so(ros_env: dict[str, str]) -> None:
    # once: "success" with no word, after waiting 3 s in silence
    proc = psmeid(
        ["replay", str(reference_bag("psmeid")), "--delay", "0.5", "--clock", "off", "--json"],
        ros_env,
    )
    assert proc.returncode == 0, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert lines[0].startswith("psmeid: waiting up to 0.5 s (--delay) for subscribers of ")
    assert lines[-1].startswith("psmeid: warning: nobody subscribed to ")
    result = json.loads(proc.stdout)
    assert sorted(result["unsubscribed_topics"]) == sorted([SAMPLE.name, STATUS.name, RELEASE.name])
    assert result["topics"] == {t: t for t in (SAMPLE.name, STATUS.name, RELEASE.name)}
