"""A causal paced run in three processes (``psmeid run --processes --mode paced``, the
default ``pacing: causal``) at a low real-time factor, on a private ROS domain: its
release lands at the commanded sample and its bag equals, sample for sample, the bag of
the lockstep run of the same model (the plant never integrated past what the trigger's
answers allowed, so both integrated the same steps)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from psmeid_ros.bag import read_run
from psmeid_ros.interfaces.messages import OUTPUT_NAMES
from tests.ros.conftest import PARAMS, isolated_env, psmeid


def _run(tmp: Path, name: str, *extra: str) -> tuple[dict[str, Any], Path, str]:
    bag = tmp / name
    with isolated_env(tmp / f"roslog-{name}") as env:
        proc = psmeid(
            [
                *("run", "--params", str(PARAMS), "--damper", "psmeid", "--processes"),
                *("--out", str(bag), "--json", "--set", "samples_per_message=5", *extra),
            ],
            env,
            timeout=240,
        )
    assert proc.returncode == 0, (proc.returncode, proc.stderr)
    assert "NOT A RESULT" not in proc.stdout
    return json.loads(proc.stdout), bag, proc.stderr


def test_a_causal_paced_run_in_three_processes_equals_the_lockstep_run(tmp_path: Path) -> None:
    lock, lock_bag, _ = _run(tmp_path, "lockstep")
    paced, paced_bag, _ = _run(tmp_path, "causal", "--mode", "paced", "--real-time-factor", "0.05")
    assert paced["mode"] == "paced" and paced["pacing"] == "causal"
    assert paced["stalls"] is not None and paced["stall_s"] is not None
    assert 0 < paced["achieved_real_time_factor"] <= 0.05 * 1.01
    # at the commanded sample, as in lockstep
    assert paced["release_lateness_samples"] == 0 == lock["release_lateness_samples"]
    assert paced["release_command_time_s"] == lock["release_command_time_s"]
    assert paced["release_applied_time_s"] == lock["release_applied_time_s"]
    assert paced["unmet"] == [] == lock["unmet"]
    a, b = read_run(lock_bag), read_run(paced_bag)
    assert a.complete and b.complete and a.n_samples == b.n_samples
    np.testing.assert_array_equal(a.stamp_ns, b.stamp_ns)
    np.testing.assert_array_equal(a.switch_released, b.switch_released)
    for name in OUTPUT_NAMES:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.release_applied_sample == b.release_applied_sample is not None
    assert paced["runs"]["psmeid"] == lock["runs"]["psmeid"]
