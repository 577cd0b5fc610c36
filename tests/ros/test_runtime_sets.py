"""A real_time_factor set on the plant in the middle of a paced run (real nodes): the run
reports the schedule it was asked, and its closing note says the factor was changed
instead of blaming the machine."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

from tests.ros.conftest import PARAMS, probe_node


def test_a_mid_run_factor_change_is_reported_as_such(tmp_path: Path, ros_env):
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    cmd = [sys.executable, "-m", "psmeid_ros.cli", "run", "--params", str(PARAMS)]
    cmd += ["--damper", "psmeid", "--out", str(tmp_path / "bag"), "--json"]
    cmd += ["--mode", "paced", "--real-time-factor", "0.02", "--set", "t_end=0.2"]
    proc = subprocess.Popen(cmd, env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        with probe_node(ros_env, "rtf_probe") as (node, executor):
            pc = AsyncParameterClient(node, "/psmeid_plant")
            deadline = time.monotonic() + 60
            while not pc.wait_for_services(timeout_sec=0.5):
                assert time.monotonic() < deadline and proc.poll() is None, "no plant"
            time.sleep(1.0)  # some samples at 0.02 first
            future = pc.set_parameters([Parameter("real_time_factor", value=1.0)])
            executor.spin_until_future_complete(future, timeout_sec=20.0)
            assert future.result().results[0].successful
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, stderr.decode()
    result = json.loads(stdout)
    schedule = result["real_time_factor_schedule"]
    assert [s["real_time_factor"] for s in schedule] == [0.02, 1.0], schedule
    assert schedule[0]["sample"] == 0 and 0 < schedule[1]["sample"] < result["samples_published"]
    notes = [ln for ln in stderr.decode().splitlines() if ln.startswith("psmeid: note: ")]
    assert not any("fell behind" in ln for ln in notes if "of the asked" not in ln), notes
    changed = [ln for ln in notes if "real_time_factor was set during" in ln or "schedule" in ln]
    assert changed, stderr.decode()
    assert "0.02 from sample 0, 1 from sample" in changed[0]
