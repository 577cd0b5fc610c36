"""Batches on the wire and time-stamped actuation, through the real node suite.

Runs are ``psmeid run ... --json --in-process`` on a private ROS domain:

- lockstep with one sample per message, with 7 per message (batches that do not divide
  the run, partial batches at the lookahead bound), and with 7 per message and the
  trigger's C99 core (ctypes): the same samples, bit for bit, the same decisions, and all
  equal to the offline simulation;
- paced, with the command sent at detection and due 200 samples later (0.2 s of wall time
  at real-time factor 0.01): an early command is applied exactly at its due sample; with
  the command sent only when due (``send_release: when_due``) it
  necessarily arrives after the plant integrated past it (batches of 10: sample 31 is the
  first of the batch 31..40), so it is applied on arrival, late, and reported so;
- three episodes of one suite (``episodes``): the plant resets, the trigger re-arms, each
  episode is the offline run released where the plant released it;
- the tools (trigger-test, compare, bag info, bag repair, replay into a live trigger) read
  the new bags.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from psmeid_ros.bag import read_run, verify_crcs
from psmeid_ros.bag.reader import BagRun
from psmeid_ros.interfaces.messages import FLOAT_FIELDS, PlantState
from psmeid_ros.model.simulate import simulate
from psmeid_ros.params.physics import PlantParams
from psmeid_ros.params.run_config import load_plant_params
from tests.ros.conftest import PARAMS, isolated_env, psmeid

RUNS = {
    "single": ["--in-process"],
    "batch7": ["--in-process", "--set", "samples_per_message=7"],
    "batch7-c99": [
        "--in-process",
        "--set",
        "samples_per_message=7",
        "--set",
        "backend=c99",
    ],
    "paced-early": [  # three processes; due 200 samples after detection: 0.2 s of margin
        "--processes",
        "--set",
        "delay_samples=200",
        "--mode",
        "paced",
        "--real-time-factor",
        "0.01",
        "--set",
        "samples_per_message=10",
    ],
    "episodes": [
        "--in-process",
        "--mode",
        "paced",
        "--real-time-factor",
        "0.05",
        "--set",
        "samples_per_message=10",
        "--set",
        "episodes=3",
    ],
    "paced-late": [
        "--in-process",
        "--mode",
        "paced",
        "--real-time-factor",
        "0.01",
        "--set",
        "samples_per_message=10",
        "--set",
        "send_release=when_due",
    ],
}


@dataclasses.dataclass
class Recorded:
    report: dict[str, Any]
    bag: BagRun
    path: Path


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Recorded]]:
    tmp = tmp_path_factory.mktemp("batches")
    out: dict[str, Recorded] = {}
    with isolated_env(tmp / "roslog") as env:
        for kind, extra in RUNS.items():
            path = tmp / kind
            proc = psmeid(
                [
                    "run",
                    "--params",
                    str(PARAMS),
                    "--damper",
                    "psmeid",
                    "--out",
                    str(path),
                    "--json",
                    *extra,
                ],
                env,
            )
            assert proc.returncode == 0, proc.stderr
            out[kind] = Recorded(json.loads(proc.stdout), read_run(path), path)
    yield out


def _params() -> PlantParams:
    return load_plant_params(PARAMS, ["damper=psmeid"])


def test_batch_and_single_sample_runs_give_the_same_samples_and_decisions(runs):
    one, seven, c99 = runs["single"].bag, runs["batch7"].bag, runs["batch7-c99"].bag
    p = _params()
    for bag in (one, seven, c99):
        assert bag.complete and bag.n_samples == p.n_samples + 1
        np.testing.assert_array_equal(bag.stamp_ns, np.arange(bag.n_samples) * p.sample_period_ns)
    for name in (*FLOAT_FIELDS, "switch_released", "plant_state"):
        assert np.array_equal(getattr(one, name), getattr(seven, name)), name
        assert np.array_equal(getattr(one, name), getattr(c99, name)), name
    # one release command each, the same decision
    for bag in (seven, c99):
        (a,), (b,) = one.releases, bag.releases
        assert (a.answers_sample, a.detection_sample, a.sent_sample, a.delay_samples) == (
            b.answers_sample,
            b.detection_sample,
            b.sent_sample,
            b.delay_samples,
        )
    # batched: one status per message, for its last sample, equal to the single run's
    # status of that sample (the trigger decided on every sample in between)
    assert one.status is not None and seven.status is not None and c99.status is not None
    np.testing.assert_array_equal(one.status.sample_index, np.arange(one.n_samples))
    k = seven.status.sample_index
    assert k.size < one.n_samples and np.all(np.diff(k) <= 7) and k[-1] == one.n_samples - 1
    for field in ("state", "detector_value", "debounce_count", "delay_remaining", "faults"):
        np.testing.assert_array_equal(getattr(seven.status, field), getattr(one.status, field)[k])
        np.testing.assert_array_equal(getattr(c99.status, field), getattr(seven.status, field))
    np.testing.assert_array_equal(c99.status.sample_index, k)
    assert runs["batch7"].report["samples_per_message"] == 7


def test_lockstep_with_batches_equals_the_offline_run_bit_for_bit(runs):
    bag = runs["batch7"].bag
    p = _params()
    applied = bag.release_applied_sample
    (rel,) = bag.releases
    assert applied == rel.answers_sample == rel.detection_sample + p.release_delay_samples
    ref = simulate(p, release_step=applied * p.steps_per_sample)
    for name in FLOAT_FIELDS:
        assert np.array_equal(getattr(bag, name), getattr(ref, name)), name
    r = runs["batch7"].report
    assert r["release_lateness_samples"] == 0 and r["command_slack_samples"] >= 0


def test_early_command_is_applied_exactly_at_its_due_sample(runs):
    r, bag = runs["paced-early"].report, runs["paced-early"].bag
    (rel,) = bag.releases
    assert rel.sent_sample == rel.detection_sample < rel.answers_sample
    assert r["command_slack_samples"] > 0  # it came before its due sample
    assert bag.release_applied_sample == rel.answers_sample
    assert r["release_lateness_samples"] == 0
    p = _params()
    ref = simulate(p, release_step=rel.answers_sample * p.steps_per_sample)
    for name in FLOAT_FIELDS:
        assert np.array_equal(getattr(bag, name), getattr(ref, name)), name
    assert 0 < r["achieved_real_time_factor"] <= 0.01 * 1.0001
    assert r["deadline_misses"] >= 0 and r["samples_recorded"] == r["samples_published"]


def test_late_command_is_applied_on_arrival_and_reported(runs):
    r, bag = runs["paced-late"].report, runs["paced-late"].bag
    (rel,) = bag.releases
    assert rel.sent_sample == rel.answers_sample == rel.detection_sample + 28
    applied = bag.release_applied_sample
    assert applied is not None
    # sent when the trigger saw the due sample 31, which the plant had published in the
    # batch 31..40: it can only arrive at sample 40 or later
    assert applied >= 40
    assert r["release_lateness_samples"] == applied - rel.answers_sample >= 9
    assert r["command_slack_samples"] == rel.answers_sample - applied < 0
    # and the run is the offline run released where the plant really released
    p = _params()
    ref = simulate(p, release_step=applied * p.steps_per_sample)
    for name in FLOAT_FIELDS:
        assert np.array_equal(getattr(bag, name), getattr(ref, name)), name
    on_time = runs["batch7"].report["runs"]["psmeid"]["acc_ratio"]
    assert r["runs"]["psmeid"]["acc_ratio"] > on_time  # a late release damps less


def test_tools_read_batched_bags(runs, tmp_path: Path):
    path = runs["batch7"].path
    with isolated_env(tmp_path / "roslog") as env:
        tt = psmeid(["trigger-test", str(path), "--no-perturb", "--json"], env)
        assert tt.returncode == 0, tt.stderr
        report = json.loads(tt.stdout)
        assert report["passed"] is True and report["matches_recording"] is True
        cmp_ = psmeid(
            ["compare", str(runs["single"].path), str(path), "--json", "--out", str(tmp_path)],
            env,
        )
        assert cmp_.returncode == 0, cmp_.stderr
        info = psmeid(["bag", "info", str(path)], env)
        assert info.returncode == 0 and "/psmeid/plant/samples" in info.stdout, info.stderr
        fixed = tmp_path / "repaired"
        rep = psmeid(["bag", "repair", str(path), "--out", str(fixed)], env)
        assert rep.returncode == 0, rep.stderr
    again = read_run(fixed)
    for name in FLOAT_FIELDS:
        assert np.array_equal(getattr(again, name), getattr(runs["batch7"].bag, name))
    assert verify_crcs(fixed) == verify_crcs(path)


def test_episodes_reset_the_plant_and_rearm_the_trigger(runs):
    r, bag = runs["episodes"].report, runs["episodes"].bag
    p = _params()
    per = p.n_samples + 1
    assert bag.n_samples == 3 * per and bag.complete
    np.testing.assert_array_equal(bag.stamp_ns, np.arange(3 * per) * p.sample_period_ns)
    # the first sample of episodes 1 and 2 says so; one release command per episode
    assert [int(k) for k in np.nonzero(bag.plant_state == PlantState.EPISODE)[0]] == [per, 2 * per]
    assert [rel.detection_sample for rel in bag.releases] == [3, per + 3, 2 * per + 3]
    eps = r["episodes"]
    assert [e["first_sample"] for e in eps] == [0, per, 2 * per]
    for e, rel in zip(eps, bag.releases, strict=True):
        assert e["due_sample"] == rel.answers_sample - e["first_sample"] == 31
        applied = e["applied_sample"]
        ref = simulate(p, release_step=applied * p.steps_per_sample)
        sel = slice(e["first_sample"], e["first_sample"] + per)
        for name in FLOAT_FIELDS:
            assert np.array_equal(getattr(bag, name)[sel], getattr(ref, name)), name
        # the published flag follows the release applied in this episode
        np.testing.assert_array_equal(bag.switch_released[sel], np.arange(per) > applied)
