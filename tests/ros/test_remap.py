"""Remapping round trip: record under ``-r``, read the resolved names everywhere, replay
under another remap, and trigger-test the bag.

Before: with ``-r /psmeid/plant/sample:=/hull/sample`` the data flowed on ``/hull/sample``
while metadata.yaml, the MCAP channels and the logs said ``/psmeid/plant/sample``, and
``psmeid run`` refused ``--ros-args`` altogether.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import yaml

from psmeid_ros.bag import read_run
from tests.ros.conftest import PARAMS, probe_node, psmeid

HULL = "/hull/sample"
SAMPLES = 201  # t_end 2 ms at 100 kHz, k = 0..200


def test_record_under_a_remap_replay_and_trigger_test(
    ros_env: dict[str, str], tmp_path: Path
) -> None:
    bag = tmp_path / "hull"
    args = ["run", "--params", str(PARAMS), "--damper", "psmeid", "--out", str(bag)]
    args += ["--set", "t_end=0.002", "--json", "--verbose"]
    args += ["--ros-args", "-r", f"/psmeid/plant/sample:={HULL}", "-p", "threshold:=2.0"]
    proc = psmeid(args, ros_env)
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    assert report["samples_recorded"] == SAMPLES
    # resolved names: metadata.yaml, the MCAP channels, the logs
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    names = {t["topic_metadata"]["name"] for t in meta["topics_with_message_count"]}
    assert HULL in names and "/psmeid/plant/sample" not in names
    from mcap.reader import make_reader

    with (bag / "hull_0.mcap").open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    channels = {c.topic for c in summary.channels.values()}
    assert HULL in channels and "/psmeid/plant/sample" not in channels
    assert f"subscriber(s) of {HULL}" in proc.stderr  # the plant's log line
    assert f"recording {HULL}," in proc.stderr  # the logger's
    # the reader finds the remapped sample topic by its type
    run = read_run(bag)
    assert run.n_samples == SAMPLES and run.complete and len(run.releases) == 1

    # trigger-test of the bag: the recorded decisions reproduced
    proc = psmeid(["trigger-test", str(bag), "--no-perturb", "--json"], ros_env)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["matches_recording"] is True

    # replay under another remap: the samples arrive on the name asked for
    from psmeid_msgs.msg import PlantSample
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    got: list[int] = []
    qos = QoSProfile(depth=4096, reliability=ReliabilityPolicy.RELIABLE)
    with probe_node(ros_env, "remap_probe") as (node, ex):
        node.create_subscription(  # type: ignore[attr-defined]
            PlantSample, "/boat/sample", lambda m: got.append(m.sample_index), qos
        )
        cmd = [sys.executable, "-m", "psmeid_ros.cli", "replay", str(bag), "--topics", HULL]
        cmd += ["--clock", "off", "--wait-for-subscribers", "1", "--rate", "0.5", "--json"]
        cmd += ["--ros-args", "-r", f"{HULL}:=/boat/sample"]
        play = subprocess.Popen(
            cmd, env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        deadline = time.monotonic() + 90
        while play.poll() is None and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)  # type: ignore[attr-defined]
        out, err = play.communicate(timeout=10)
        # the player left once this reader had acknowledged every message (asserted
        # below): they are all in its queue, taken one callback per spin
        deadline = time.monotonic() + 30
        while len(got) < SAMPLES and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)  # type: ignore[attr-defined]
    assert play.returncode == 0, err
    result = json.loads(out)
    assert result["topics"] == {HULL: "/boat/sample"}
    assert result["unsubscribed_topics"] == []
    assert result["unacknowledged_topics"] == []
    assert sorted(got) == list(range(SAMPLES))
