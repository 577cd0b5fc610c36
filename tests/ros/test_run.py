"""Whole runs through the real node suite, read back from the bags they recorded.

Each run is ``psmeid run ... --json`` (the real command line), on a private ROS domain:
PSMEID in lockstep as three processes (one sample per message, and batches of 10) and in
one process, and PSMEID paced. The bag must
equal, sample for sample, the offline simulation given the release instant the plant
applied, whatever the transport.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from psmeid_ros.analysis.summary import summarize
from psmeid_ros.bag import read_run, verify_crcs
from psmeid_ros.bag.reader import BagRun
from psmeid_ros.interfaces.messages import OUTPUT_NAMES
from psmeid_ros.model.simulate import SimResult, simulate
from psmeid_ros.params.physics import PlantParams
from psmeid_ros.params.run_config import load_plant_params
from psmeid_ros.trigger.core import ACTION_RELEASE, TriggerCore, TriggerParams
from tests.ros.conftest import PARAMS, REPO, isolated_env, psmeid

FIELDS = OUTPUT_NAMES

RUNS = {
    "processes": [],
    "processes-batch": ["--set", "samples_per_message=10"],
    "in-process": ["--in-process"],
    # one sample per message: every sample answered on its own (batches: test_batches.py)
    "paced": [
        *("--in-process", "--mode", "paced", "--real-time-factor", "0.05"),
        *("--set", "samples_per_message=1"),
    ],
}


@dataclasses.dataclass
class Recorded:
    kind: str
    params: PlantParams
    report: dict[str, Any]
    bag: BagRun
    bag_path: Path
    stderr: str


@pytest.fixture(scope="module", params=list(RUNS))
def recorded(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
) -> Iterator[Recorded]:
    kind = request.param
    tmp = tmp_path_factory.mktemp(f"run-{kind}")
    bag_path = tmp / "psmeid"
    with isolated_env(tmp / "roslog") as env:
        proc = psmeid(
            [
                "run",
                "--params",
                str(PARAMS),
                "--damper",
                "psmeid",
                "--out",
                str(bag_path),
                "--json",
                *RUNS[kind],
            ],
            env,
        )
    assert proc.returncode == 0, proc.stderr
    params = load_plant_params(PARAMS, ["damper=psmeid"])
    yield Recorded(kind, params, json.loads(proc.stdout), read_run(bag_path), bag_path, proc.stderr)


def offline(params: PlantParams, applied: int | None) -> SimResult:
    return simulate(
        params, release_step=None if applied is None else applied * params.steps_per_sample
    )


def test_bag_equals_offline_simulation_sample_for_sample(recorded: Recorded) -> None:
    bag, p = recorded.bag, recorded.params
    assert bag.complete and bag.n_samples == p.n_samples + 1
    np.testing.assert_array_equal(bag.stamp_ns, np.arange(bag.n_samples) * p.sample_period_ns)
    applied = bag.release_applied_sample
    assert applied is not None
    ref = offline(p, applied)
    for name in FIELDS:
        got, want = getattr(bag, name), getattr(ref, name)
        scale = float(np.max(np.abs(want)))
        assert np.max(np.abs(got - want)) <= 1e-9 * scale, name
    # published flag: closed for the sample the release answers, open from the next one on
    np.testing.assert_array_equal(bag.switch_released, np.arange(bag.n_samples) > applied)
    # and the release really changes the run: not the no-release response
    unreleased = offline(p, None)
    assert np.max(np.abs(bag.tip_acceleration - unreleased.tip_acceleration)) > 1.0


def test_release_command_stamped_detection_plus_delay(recorded: Recorded) -> None:
    bag, p = recorded.bag, recorded.params
    (rel,) = bag.releases
    assert p.release_delay_samples == round(0.1 * p.T_w / p.sample_period)
    assert rel.delay_samples == p.release_delay_samples
    assert rel.answers_sample == rel.detection_sample + p.release_delay_samples
    # sent at detection (time-stamped actuation), stamped with that sample
    assert rel.sent_sample == rel.detection_sample
    assert rel.stamp_ns == rel.sent_sample * p.sample_period_ns
    assert rel.detection_stamp_ns == rel.detection_sample * p.sample_period_ns
    # the detection is what the pure trigger core finds on the recorded wave force
    core = TriggerCore(TriggerParams(delay_samples=p.release_delay_samples))
    actions = [core.step(k, f) for k, f in enumerate(bag.wave_force[: rel.answers_sample + 1])]
    assert (
        actions.index(ACTION_RELEASE) == rel.answers_sample and core.k_det == rel.detection_sample
    )
    if recorded.kind == "paced":
        assert bag.release_applied_sample is not None
        assert bag.release_applied_sample >= rel.answers_sample
    else:
        assert bag.release_applied_sample == rel.answers_sample


def test_every_sample_answered_and_recorded(recorded: Recorded) -> None:
    bag = recorded.bag
    assert bag.status is not None
    rel = bag.releases[0]
    if recorded.kind == "processes-batch":
        # one status per message, answering its last sample; every sample in a message
        k = bag.status.sample_index
        assert np.all(np.diff(k) >= 1) and np.all(np.diff(k) <= 10) and k[-1] == bag.n_samples - 1
        assert np.all(bag.status.state[k < rel.detection_sample] == 0)  # ARMED
        assert np.all(bag.status.state[k >= rel.answers_sample] == 2)  # RELEASED
        assert bag.topic_counts["/psmeid/plant/samples"] == k.size
        assert bag.topic_counts["/psmeid/logger/sample"] == bag.n_samples
        return
    if recorded.kind != "paced":
        np.testing.assert_array_equal(bag.status.sample_index, np.arange(bag.n_samples))
    else:
        assert set(bag.status.sample_index.tolist()) == set(range(bag.n_samples))
    states = bag.status.state[np.argsort(bag.status.sample_index)]
    assert np.all(states[: rel.detection_sample] == 0)  # ARMED
    assert np.all(states[rel.answers_sample :] == 2)  # RELEASED
    assert bag.topic_counts["/psmeid/plant/sample"] == bag.n_samples


def test_both_independent_readers_decode_the_bag(recorded: Recorded) -> None:
    n_mcap = verify_crcs(recorded.bag_path)  # mcap reader, chunk CRCs validated
    counts: dict[str, int] = {}
    qos: dict[str, Any] = {}
    with AnyReader([recorded.bag_path]) as reader:
        for conn, t, raw in reader.messages():
            msg: Any = reader.deserialize(raw, conn.msgtype)
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            if conn.topic in ("/psmeid/plant/sample", "/psmeid/plant/samples"):
                assert t == msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        qos = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}  # type: ignore[union-attr]
    assert n_mcap == sum(counts.values())
    batched = recorded.kind == "processes-batch"
    sample_topics = (
        {"/psmeid/plant/samples", "/psmeid/logger/sample"} if batched else {"/psmeid/plant/sample"}
    )
    assert set(counts) == {
        *sample_topics,
        "/psmeid/trigger/release",
        "/psmeid/trigger/status",
        "/clock",
    }
    # the offered QoS recorded are the publishers' real ones, as the ROS graph reports them
    # (DDS discovery does not carry history and depth: rosbag2 records them the same way)
    (sample_qos,) = qos["/psmeid/plant/samples" if batched else "/psmeid/plant/sample"]
    assert sample_qos.reliability.name == "RELIABLE"
    assert sample_qos.durability.name == "VOLATILE"
    (status_qos,) = qos["/psmeid/trigger/status"]
    assert status_qos.reliability.name == "RELIABLE"
    (clock_qos,) = qos["/clock"]
    assert clock_qos.reliability.name == "BEST_EFFORT"


def test_json_report_matches_the_bag(recorded: Recorded) -> None:
    r, bag, p = recorded.report, recorded.bag, recorded.params
    rel = bag.releases[0]
    assert r["bag_path"] == str(recorded.bag_path)
    assert r["samples_published"] == r["samples_recorded"] == p.n_samples + 1
    assert r["detection_time_s"] == pytest.approx(rel.detection_sample * p.sample_period, abs=1e-15)
    assert r["release_command_time_s"] == pytest.approx(
        rel.answers_sample * p.sample_period, abs=1e-15
    )
    applied = bag.release_applied_sample
    assert applied is not None
    assert r["release_applied_time_s"] == pytest.approx(applied * p.sample_period, abs=1e-15)
    assert r["wall_time_s"] > 0
    # the peak table is the offline one for the same release instant
    ref = offline(p, applied)
    # given the same samples (a bag carries no step history)
    sampled = dataclasses.replace(ref, step_t=None, step_tip_acceleration=None)
    want = summarize(p, {"psmeid": sampled}, release_times={"psmeid": applied * p.sample_period})
    assert r["runs"]["psmeid"] == pytest.approx(want["runs"]["psmeid"], rel=1e-9, abs=1e-12)
    # the band-limited ratio from the samples is the step history's within 0.005
    steps = summarize(p, {"psmeid": ref}, release_times={"psmeid": applied * p.sample_period})
    band = r["runs"]["psmeid"]["acc_ratio_band"]
    assert band == pytest.approx(steps["runs"]["psmeid"]["acc_ratio_band"], abs=0.005)
    for key in ("frequencies_hz", "T_w_s", "F_w_N", "k_ps_N_per_m", "x_ps_m", "m_beam_kg"):
        assert r[key] == pytest.approx(want[key])
    assert r["command_slack_samples"] is not None
    if recorded.kind != "paced":
        assert r["release_lateness_samples"] == 0
        assert r["command_slack_samples"] >= 0  # lockstep: always in time
        assert r["achieved_real_time_factor"] > 0 and r["deadline_misses"] is None
        assert 0.5 < r["runs"]["psmeid"]["acc_ratio"] < 0.8  # the paper's effect
    else:
        assert r["release_lateness_samples"] == applied - rel.answers_sample >= 0
        assert r["deadline_misses"] >= 0 and 0 < r["achieved_real_time_factor"] <= 0.05 * 1.01


def test_lockstep_runs_ahead_of_the_trigger_only_within_the_lookahead(recorded: Recorded) -> None:
    """The plant published samples beyond the trigger's last answer (release_free_until),
    never more than LOOKAHEAD_MAX, and never past the release before its command."""
    from psmeid_ros.runtime.plant_core import LOOKAHEAD_MAX

    lead = recorded.report["max_lead_samples"]
    if recorded.kind == "paced":
        assert lead >= 1  # free-running: whatever the machine gives
        return
    bound = max(LOOKAHEAD_MAX, 2 * (recorded.report["samples_per_message"] or 1))
    if recorded.kind == "in-process":
        # on the intra-process bus the trigger answers each message while it is being
        # published: the plant never has to run ahead of it
        assert lead == (recorded.report["samples_per_message"] or 1)
    else:
        assert 1 < lead <= bound
    # each status promises what the core promises for the samples it has seen
    bag = recorded.bag
    assert bag.status is not None
    rel = bag.releases[0]
    free = bag.status.release_free_until
    k = bag.status.sample_index
    before = k < rel.answers_sample
    assert np.all(free[before] < rel.answers_sample)  # nothing promised past the release
    assert np.all(free[before] >= k[before])
    # after sample 0 (below the threshold): detection debounce samples on, release later
    first = recorded.params.release_delay_samples + TriggerParams().debounce - 1
    assert free[before][0] == first
    assert np.all(free[~before] == 2**64 - 1)  # RELEASED: none will come


def test_bag_stores_its_parameters(recorded: Recorded) -> None:
    mapping = recorded.bag.params_mapping()
    assert mapping is not None
    assert PlantParams.from_mapping(mapping, check_stability=False) == recorded.params


def test_a_run_scans_and_decodes_its_bag_once(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """``psmeid run`` (in this process, its nodes in theirs) checks its bag with one scan
    and decodes it once; the counts wrap the real scanner and readers."""
    import mcap.reader
    import rosbags.highlevel

    from psmeid_ros.bag import scan as scanner
    from psmeid_ros.cli import main

    calls: dict[str, int] = {}

    def counting(name: str, real: Any) -> Any:
        def call(*args: Any, **kwargs: Any) -> Any:
            calls[name] = calls.get(name, 0) + 1
            return real(*args, **kwargs)

        return call

    monkeypatch.setattr(scanner, "_scan", counting("scan", scanner._scan))
    monkeypatch.setattr(rosbags.highlevel, "AnyReader", counting("decode", AnyReader))
    monkeypatch.setattr(mcap.reader, "make_reader", counting("mcap", mcap.reader.make_reader))
    # the run reserves a private ROS domain of its own (--domain-id auto)
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("ROS_LOG_DIR", str(tmp_path / "roslog"))
    monkeypatch.setenv("PYTHONPATH", str(REPO))
    bag = tmp_path / "psmeid"
    argv = ["run", "--params", str(PARAMS), "--damper", "psmeid", "--out", str(bag)]
    code = main([*argv, "--json", "--domain-id", "auto"])
    assert code == 0, capsys.readouterr().err
    assert calls == {"scan": 1, "decode": 1}
    assert json.loads(capsys.readouterr().out)["samples_recorded"] == read_run(bag).n_samples
