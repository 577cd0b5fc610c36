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
