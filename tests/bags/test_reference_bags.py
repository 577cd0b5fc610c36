"""The reference bags in bags/: small, intact, complete, and what the model produces today.

A bag that no longer equals the offline simulation of its own stored parameters is stale
(the model changed): regenerate with ``psmeid reference-bags --out bags``.
"""

from __future__ import annotations

import numpy as np
import pytest

from psmeid_ros.bag import BagRun, verify_crcs
from psmeid_ros.interfaces.messages import OUTPUT_NAMES
from psmeid_ros.model.simulate import SimResult, simulate
from psmeid_ros.tools.reference_bags import CASES
from tests.bags.conftest import REFERENCE, SLAMS, bag_params, bag_path

#: The size bound for one reference bag, bytes.
MAX_BYTES = 2_000_000
FIELDS = OUTPUT_NAMES
#: How closely today's offline run must reproduce a bag, relative to each signal's peak.
#: On the machine that recorded the bags the two are equal to the bit. On another CPU the
#: BLAS kernels round differently (AVX-512 against AVX2: eigh's mode shapes differ by up to
#: eps * lambda_max / lambda_1 = 5e-10), and contact onsets amplify that: up to 1.2e-8
#: after twoslam's second slam, bags from an Intel Xeon simulated on an AMD EPYC. A
#: model or parameter change shows far above this bound: k_cw * (1 + 1e-5) moves a_tip by
#: 1.6e-5, zeta 0 -> 1e-6 by 1.4e-5, 21 elements instead of 20 by 3e-4.
REPRODUCE_RTOL = 1e-7
#: A signal below this fraction of the largest peak of the same field in any reference
#: run is "no signal" (noslam's damper force is rounding noise, ~1e-15 N).
NO_SIGNAL = 1e-3


def test_every_reference_case_is_committed() -> None:
    assert set(REFERENCE) == set(CASES)


@pytest.mark.parametrize("name", REFERENCE)
def test_bag_is_small_intact_and_complete(runs: dict[str, BagRun], name: str) -> None:
    path = bag_path(name)
    size = sum(f.stat().st_size for f in path.iterdir())
    assert size < MAX_BYTES, f"{name}: {size} bytes"
    assert sorted(f.name for f in path.iterdir()) == ["metadata.yaml", f"{name}_0.mcap"]
    run = runs[name]
    p = bag_params(run)
    assert verify_crcs(path) == sum(run.topic_counts.values())  # every chunk CRC checked
    assert run.complete and not run.faulted and run.duplicates == 0
    assert run.n_samples == p.n_samples + 1
    np.testing.assert_array_equal(run.stamp_ns, run.sample_index * p.sample_period_ns)
    # one trigger status per sample; /clock (best effort, with every 10th sample and the
    # last: clock_every) carries those sample stamps, in order; its subscription may match
    # a little after the first samples
    assert run.topic_counts["/psmeid/trigger/status"] == run.n_samples
    grid = run.stamp_ns[(run.sample_index % 10 == 0) | (run.sample_index == run.n_samples - 1)]
    assert 0.5 * grid.size < run.clock_ns.size <= grid.size
    assert np.all(np.isin(run.clock_ns, grid)) and np.all(np.diff(run.clock_ns) > 0)
    assert run.clock_ns[-1] == run.stamp_ns[-1]


@pytest.mark.parametrize("name", REFERENCE)
def test_stored_parameters_are_the_case_overrides(runs: dict[str, BagRun], name: str) -> None:
    p = bag_params(runs[name])
    for item in CASES[name][1]:
        key, value = item.split("=", 1)
        got = getattr(p, key)
        if isinstance(got, str):
            assert got == value
        elif isinstance(got, tuple):
            assert list(got) == [float(v) for v in value.strip("[]").split(",")]
        else:
            assert got == pytest.approx(float(value))


@pytest.fixture(scope="module")
def offline(runs: dict[str, BagRun]) -> dict[str, SimResult]:
    """Today's offline run of every bag's stored parameters and applied release."""
    out = {}
    for name, run in runs.items():
        p = bag_params(run)
        applied = run.release_applied_sample
        step = None if applied is None else applied * p.steps_per_sample
        out[name] = simulate(p, release_step=step)
    return out


@pytest.mark.parametrize("name", REFERENCE)
def test_bag_equals_offline_simulation_with_sensor_noise(
    runs: dict[str, BagRun], offline: dict[str, SimResult], name: str
) -> None:
    # simulate() reports what the sensors report (SensorModel), as the plant node does
    run, ref = runs[name], offline[name]
    off = {}
    for field in FIELDS:
        got, want = getattr(run, field), getattr(ref, field)
        assert got.shape == want.shape, f"{name}: {field}"
        peak = max(float(np.max(np.abs(getattr(r, field)))) for r in offline.values())
        scale = max(float(np.max(np.abs(want))), NO_SIGNAL * peak)
        rel = float(np.max(np.abs(got - want))) / scale
        if rel > REPRODUCE_RTOL:
            off[field] = rel
    assert not off, f"{name}: stale bag (regenerate with psmeid reference-bags): {off}"


def test_noslam_has_noise_and_no_contact(runs: dict[str, BagRun]) -> None:
    run = runs["noslam"]
    p = bag_params(run)
    assert p.wave_gap == 1.0 and p.sensor_noise_force == 0.3 and p.sensor_noise_acc == 0.5
    # no contact: the wave force is sensor noise only (zero mean, sigma 0.3 N)
    f = run.wave_force
    assert abs(float(np.mean(f))) < 4 * 0.3 / np.sqrt(f.size)
    assert float(np.std(f)) == pytest.approx(0.3, rel=0.1)
    assert float(np.max(np.abs(f))) < 6 * 0.3
    assert run.releases == [] and run.release_applied_sample is None
    assert run.status is not None and set(run.status.state.tolist()) == {0}  # ARMED throughout


def test_slam_bags_are_noise_free_and_release_once(runs: dict[str, BagRun]) -> None:
    for name in SLAMS:
        run = runs[name]
        p = bag_params(run)
        assert p.sensor_noise_force == p.sensor_noise_acc == 0.0
        (rel,) = run.releases
        assert rel.answers_sample - rel.detection_sample == p.release_delay_samples == 28
        expect_switch = p.damper == "psmeid"
        assert (run.release_applied_sample == rel.answers_sample) == expect_switch
        assert bool(np.any(run.switch_released)) == expect_switch


def test_twoslam_has_separate_contacts_and_one_release(runs: dict[str, BagRun]) -> None:
    run = runs["twoslam"]
    contact = (run.wave_force > 0).astype(np.int8)
    starts = np.flatnonzero(np.diff(np.r_[0, contact]) == 1)
    ends = np.flatnonzero(np.diff(np.r_[contact, 0]) == -1)
    assert starts.size >= 2
    # the first slam starts at t = 0+; the wave leaves, then comes back > 5 ms later
    assert starts[0] <= 1 and run.t[starts[1]] - run.t[ends[0]] > 5e-3
    # the trigger released once, during the first slam, and never again
    (rel,) = run.releases
    assert starts[0] <= rel.answers_sample <= ends[0] < starts[1]


def test_replay_doc_states_the_clock_messages_each_bag_kept(runs: dict[str, BagRun]) -> None:
    # /clock goes with every 10th sample and the last (clock_every = 10), best effort
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[2] / "docs" / "replay.md").read_text()
    stated = doc[doc.index("<!-- clock-kept -->") + 19 : doc.index("<!-- /clock-kept -->")]
    parts = []
    for name in REFERENCE:
        run = runs[name]
        published = (run.n_samples - 1) // 10 + 1
        assert run.topic_counts["/clock"] <= published
        parts.append(f"{name} {run.topic_counts['/clock']} of {published}")
    assert " ".join(stated.split()) == ", ".join(parts)


def test_docs_ros_reading_example_prints_what_it_says(monkeypatch: pytest.MonkeyPatch) -> None:
    # docs/ros.md's snippet: every line ending in '# <value>' evaluates to that value
    import ast
    from pathlib import Path

    repo = Path(__file__).resolve().parents[2]
    doc = (repo / "docs" / "ros.md").read_text()
    start = doc.index("```python\nfrom psmeid_ros.bag import read_run, verify_crcs")
    code = doc[start + 10 : doc.index("```", start + 10)]
    monkeypatch.chdir(repo)
    scope: dict[str, object] = {}
    checked = 0
    for line in code.splitlines():
        expr, _, comment = line.partition("#")
        value = eval(expr, scope) if not expr.startswith(("from", "run =")) else None
        if expr.startswith(("from", "run =")):
            exec(expr, scope)
        words = comment.split()
        if words and not words[0].startswith("or"):
            want = ast.literal_eval(comment.split("  ")[0].strip())
            assert value == want, line
            checked += 1
    assert checked == 3
