"""The run's ROS domain and what the ROS graph shows of a one-process run (real nodes).

- an exported ROS_DOMAIN_ID is the run's domain: a probe node on it sees the suite, the
  run says so in one line and ``--json`` has ``ros_domain_id``;
- in a one-process paced run (the intra-process bus), the graph shows who consumes each
  topic: the trigger and the logger read the samples, the plant and the logger the
  trigger's status and release command;
- a bad exported ROS_DOMAIN_ID is refused in one line, before anything starts.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

from tests.ros.conftest import PARAMS, probe_node, psmeid

SAMPLES, STATUS, RELEASE = (
    "/psmeid/plant/samples",
    "/psmeid/trigger/status",
    "/psmeid/trigger/release",
)


def test_exported_domain_is_used_and_the_graph_shows_every_reader(tmp_path: Path, ros_env):
    domain = int(ros_env["ROS_DOMAIN_ID"])
    out = tmp_path / "bag"
    cmd = [sys.executable, "-m", "psmeid_ros.cli", "run", "--params", str(PARAMS)]
    cmd += ["--damper", "psmeid", "--out", str(out), "--json", "--mode", "paced"]
    cmd += ["--real-time-factor", "0.05", "--set", "t_end=0.1"]
    proc = subprocess.Popen(cmd, env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    seen: dict[str, set[str]] = {}
    try:
        with probe_node(ros_env, "probe_graph") as (node, _):
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline and proc.poll() is None:
                seen = {
                    t: {i.node_name for i in node.get_subscriptions_info_by_topic(t)}
                    for t in (SAMPLES, STATUS, RELEASE)
                }
                if all(seen.values()) and {"psmeid_trigger", "psmeid_logger"} <= seen[SAMPLES]:
                    break
                time.sleep(0.1)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, stderr.decode()
    assert seen[SAMPLES] >= {"psmeid_trigger", "psmeid_logger"}, seen
    assert seen[STATUS] >= {"psmeid_plant", "psmeid_logger"}, seen
    assert seen[RELEASE] >= {"psmeid_plant", "psmeid_logger"}, seen
    result = json.loads(stdout)
    assert result["ros_domain_id"] == domain
    assert result["mode"] == "paced"
    lines = [ln for ln in stderr.decode().splitlines() if "ROS domain" in ln]
    assert lines == [f"psmeid: ROS domain {domain} (ROS_DOMAIN_ID)"], stderr.decode()
    # the graph-only subscriptions take nothing: every sample reached the bag once
    assert result["samples_recorded"] == result["samples_published"]


def test_bad_exported_domain_is_refused_in_one_line(tmp_path: Path, ros_env):
    env = {**ros_env, "ROS_DOMAIN_ID": "twelve"}
    proc = psmeid(["run", "--out", str(tmp_path / "b"), "--set", "t_end=0.002"], env, timeout=60)
    assert proc.returncode != 0
    assert proc.stderr.strip().splitlines() == [
        "psmeid: error: ROS_DOMAIN_ID='twelve' in the environment: 'twelve' is not a number, "
        "'auto' or 'env'"
    ], proc.stderr
    assert not (tmp_path / "b").exists()


def test_graph_only_subscriptions_add_no_middleware_write_on_the_bus(tmp_path: Path, ros_env):
    """With no reader outside the process, the plant counts no reader to write its samples
    to the middleware for, while the middleware sees the trigger's and the logger's
    graph-only subscriptions of them (so the pacing path writes nothing to Fast DDS)."""
    import threading

    from psmeid_ros.params.run_config import RunConfig
    from psmeid_ros.ros.composed import run_suite

    config = RunConfig.load(
        PARAMS,
        {"t_end": 0.05},
        nodes={"psmeid_plant": {"mode": "paced", "real_time_factor": 0.02}},
        bag_path=tmp_path / "bag",
    )
    most = {"subscriptions": 0, "remote": 0, "polls": 0}
    done = threading.Event()

    def poll(plant) -> None:
        while not done.wait(0.05):
            try:
                most["subscriptions"] = max(
                    most["subscriptions"], plant._pub.get_subscription_count()
                )
                most["remote"] = max(most["remote"], plant._remote, plant._remote_clock)
                most["polls"] += 1
            except Exception:  # the node is being destroyed: the run is over
                return

    def watch(plant) -> None:
        threading.Thread(target=poll, args=(plant,), daemon=True).start()

    try:
        outcome = run_suite(
            {},
            config=config,
            domain_id=int(ros_env["ROS_DOMAIN_ID"]),
            log_level="warn",
            watch=watch,
        )
    finally:
        done.set()
    assert outcome.plant is not None and outcome.plant["samples_published"] == 5001
    assert most["polls"] > 0
    assert most["subscriptions"] >= 2, most  # the trigger's and the logger's, in the graph
    assert most["remote"] == 0, most  # none of them counted as a reader to write to
