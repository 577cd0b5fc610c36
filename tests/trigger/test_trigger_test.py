"""The offline trigger-test engine on simulated streams (bags feed the same arrays)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from psmeid_ros.analysis.trigger_test import (
    Expectation,
    PerturbationCase,
    contact_onset,
    default_cases,
    evaluate,
    format_report,
    margin_sweep,
    run_cases,
    stream_from_arrays,
)
from psmeid_ros.model.simulate import simulate
from psmeid_ros.params.physics import PlantParams
from psmeid_ros.trigger.core import TriggerParams


def _stream(**kw):
    r = simulate(PlantParams(**kw))
    series = {"t": r.t, "wave_force": r.wave_force, "tip_acceleration": r.tip_acceleration}
    return stream_from_arrays(series, r.params.sample_period)


@pytest.fixture(scope="module")
def slam():
    return _stream(damper="psmeid")


@pytest.fixture(scope="module")
def quiet():
    s = _stream(damper="none", wave_gap=1.0)
    rng = np.random.default_rng(7)
    noisy = s.wave_force + rng.normal(0.0, 0.3, s.wave_force.size)
    return dataclasses.replace(s, wave_force=noisy)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_every_default_perturbation_meets_its_expectation(slam, seed):
    params = TriggerParams()
    report = run_cases(slam, params, default_cases(slam, params, seed=seed))
    assert report.clean.release_sample == report.clean.detection_sample + 28
    failed = [c for c in report.cases if not c["passed"]]
    assert not failed, failed
    names = {c["name"] for c in report.cases}
    assert {
        "noise",
        "drop",
        "duplicate",
        "reorder",
        "clip",
        "quantise",
        "nan-burst",
        "stuck",
        "bias",
        "drop-burst",
    } <= names
    faults = {c["name"]: c["faults"] for c in report.cases}
    assert faults["nan-burst"] == ["NAN"] and faults["reorder"] == ["CLOCK_BACKWARDS"]
    assert faults["stuck"] == ["STUCK"] and faults["drop-burst"] == ["MISSING"]
    text = format_report(report)
    assert "overall: PASS" in text and "nan-burst" in text


def test_recorded_decisions_compared(slam):
    params = TriggerParams()
    clean = evaluate(slam.ticks, slam.wave_force, params)
    same = dataclasses.replace(
        slam, recorded_detection=clean.detection_sample, recorded_release=clean.release_sample
    )
    assert run_cases(same, params, []).matches_recording is True
    other = dataclasses.replace(same, recorded_release=clean.release_sample + 1)
    report = run_cases(other, params, [])
    assert report.matches_recording is False and not report.passed


def test_a_wrong_expectation_fails_the_case(slam):
    params = TriggerParams()
    case = PerturbationCase("noop", lambda t, v: (t, v), Expectation("none", "NAN"), "nothing")
    report = run_cases(slam, params, [case])
    assert not report.cases[0]["passed"]
    assert "expected no release" in report.cases[0]["reason"]
    assert "expected fault NAN" in report.cases[0]["reason"]


def test_quiet_stream_never_releases_under_perturbation(quiet):
    params = TriggerParams()
    report = run_cases(quiet, params, default_cases(quiet, params, seed=3))
    assert report.clean.release_sample is None
    assert all(c["passed"] for c in report.cases), report.cases
    assert contact_onset(quiet) is None or quiet.wave_force.max() > 0


def test_margin_sweep_separates_slam_from_noise(slam, quiet):
    out = margin_sweep(slam, quiet, TriggerParams(), thresholds=[0.5, 2.0, 10.0], debounces=[1, 3])
    assert out["slam_peak_level"] > 60 and out["largest_no_slam_level"] < 2.0
    rows = {(r["threshold"], r["debounce"]): r for r in out["grid"]}
    assert rows[(0.5, 1)]["false_release_on_quiet"] is True  # noise crosses 0.5 N
    assert rows[(2.0, 3)]["false_release_on_quiet"] is False
    assert rows[(10.0, 1)]["lag_samples"] > rows[(2.0, 1)]["lag_samples"]


def test_all_zero_stream_has_a_valid_perturbation_matrix():
    quiet = _stream(damper="none", wave_gap=1.0)
    assert not quiet.wave_force.any()
    params = TriggerParams()
    report = run_cases(quiet, params, default_cases(quiet, params))
    assert report.clean.release_sample is None
    assert all(c["passed"] for c in report.cases), report.cases
