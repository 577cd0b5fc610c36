"""perturb.py: each perturbation does what it says, is seeded, pure, and validates input."""

from __future__ import annotations

import inspect
import math

import numpy as np
import pytest

from psmeid_ros.errors import ParameterError
from psmeid_ros.trigger import perturb
from psmeid_ros.trigger.perturb import DESCRIPTIONS, PERTURBATIONS, apply, peak

N = 2000
TICKS = np.arange(100, 100 + N, dtype=np.uint64)
VALUES = 50.0 * np.sin(np.linspace(0.0, 6.0, N))  # peak |value| = 50 (reached near x = pi/2)


def test_registry_is_uniform_and_documented() -> None:
    assert set(PERTURBATIONS) == set(DESCRIPTIONS)
    assert set(PERTURBATIONS) == {
        "noise",
        "drop",
        "duplicate",
        "swap",
        "saturate",
        "quantize",
        "nan_burst",
        "stuck",
        "bias",
    }
    for name, func in PERTURBATIONS.items():
        sig = inspect.signature(func)
        assert list(sig.parameters)[:2] == ["ticks", "values"], name
        extra = list(sig.parameters.values())[2:]
        assert extra and all(p.kind is p.KEYWORD_ONLY for p in extra), name
        assert all(p.default is not p.empty for p in extra), name  # defaults for everything
        assert "seed" in sig.parameters, name
        assert func.__doc__, name


@pytest.mark.parametrize("name", sorted(PERTURBATIONS))
def test_pure_seeded_and_typed(name: str) -> None:
    t0, v0 = TICKS.copy(), VALUES.copy()
    a = PERTURBATIONS[name](TICKS, VALUES, seed=5)
    b = PERTURBATIONS[name](TICKS, VALUES, seed=5)
    np.testing.assert_array_equal(TICKS, t0)  # inputs untouched
    np.testing.assert_array_equal(VALUES, v0)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert a[0].dtype == np.uint64 and a[1].dtype == np.float64
    assert a[0].shape == a[1].shape
    assert a[1] is not VALUES and a[0] is not TICKS
    # Lists work as well as arrays.
    c = PERTURBATIONS[name](TICKS.tolist(), VALUES.tolist(), seed=5)
    np.testing.assert_array_equal(a[1], c[1])


@pytest.mark.parametrize("name", ["noise", "drop", "duplicate", "swap", "nan_burst", "stuck"])
def test_seed_matters(name: str) -> None:
    a = PERTURBATIONS[name](TICKS, VALUES, seed=1)
    b = PERTURBATIONS[name](TICKS, VALUES, seed=2)
    assert a[0].shape != b[0].shape or not (
        np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1], equal_nan=True)
    )


def test_gaussian_noise_statistics() -> None:
    t, v = perturb.gaussian_noise(TICKS, VALUES, seed=0, sigma=0.5)
    np.testing.assert_array_equal(t, TICKS)
    e = v - VALUES
    assert abs(e.mean()) < 4 * 0.5 / math.sqrt(N)
    assert 0.45 < e.std() < 0.55
    # Default sigma: 2 % of the peak (1.0 here).
    e = perturb.gaussian_noise(TICKS, VALUES, seed=0)[1] - VALUES
    assert 0.9 < e.std() < 1.1


def test_drop_keeps_ticks_of_survivors() -> None:
    t, v = perturb.drop_samples(TICKS, VALUES, seed=3, fraction=0.2)
    assert 0.15 * N < N - t.size < 0.25 * N
    idx = (t - TICKS[0]).astype(np.int64)
    np.testing.assert_array_equal(v, VALUES[idx])
    assert np.all(np.diff(t.astype(np.int64)) >= 1)
    assert perturb.drop_samples(TICKS, VALUES, fraction=0.0)[0].size == N
    assert perturb.drop_samples(TICKS, VALUES, fraction=1.0)[0].size == 0


def test_duplicates_are_exact_repeats() -> None:
    t, v = perturb.duplicate_samples(TICKS, VALUES, seed=3, fraction=0.1)
    reps = np.flatnonzero(np.diff(t.astype(np.int64)) == 0)
    assert 0.05 * N < reps.size < 0.15 * N
    assert reps.size == t.size - N  # every extra sample is a repeat
    np.testing.assert_array_equal(v[reps], v[reps + 1])
    np.testing.assert_array_equal(np.unique(t), TICKS)


def test_swaps_exchange_neighbours_only() -> None:
    t, v = perturb.swap_out_of_order(TICKS, VALUES, seed=3, fraction=0.05)
    backwards = np.flatnonzero(np.diff(t.astype(np.int64)) < 0)
    assert backwards.size > 0.02 * N
    np.testing.assert_array_equal(np.sort(t), TICKS)  # a permutation
    idx = (t - TICKS[0]).astype(np.int64)
    np.testing.assert_array_equal(v, VALUES[idx])  # each value travels with its tick
    assert np.all(np.abs(idx - np.arange(N)) <= 1)


def test_saturation_clips_to_the_range() -> None:
    _, v = perturb.saturate(TICKS, VALUES, low=-10.0, high=20.0)
    assert v.max() == 20.0 and v.min() == -10.0
    inside = (VALUES > -10.0) & (VALUES < 20.0)
    np.testing.assert_array_equal(v[inside], VALUES[inside])
    _, v = perturb.saturate(TICKS, VALUES)  # default +-60 % of the peak
    assert v.max() == pytest.approx(30.0) and v.min() == pytest.approx(-30.0)
    with pytest.raises(ParameterError, match="'low'"):
        perturb.saturate(TICKS, VALUES, low=5.0, high=1.0)


def test_quantisation_levels_and_end_codes() -> None:
    _, v = perturb.quantize(TICKS, VALUES, bits=4, full_scale=40.0)
    lsb = 80.0 / 16
    codes = v / lsb
    np.testing.assert_array_equal(codes, np.round(codes))
    assert set(np.unique(codes)) <= set(range(-8, 8))
    assert codes.max() == 7 and codes.min() == -8  # +-50 beyond +-40 take the end codes
    small = np.abs(VALUES) < 30.0
    assert np.max(np.abs(v[small] - VALUES[small])) <= lsb / 2
    special = np.array([math.nan, math.inf, -math.inf, 0.0])
    _, q = perturb.quantize(np.arange(4), special, bits=8, full_scale=1.0)
    assert math.isnan(q[0]) and q[1] == 127 / 128 and q[2] == -1.0 and q[3] == 0.0


def test_nan_burst_position_and_length() -> None:
    _, v = perturb.nan_burst(TICKS, VALUES, start=10, length=4)
    np.testing.assert_array_equal(np.flatnonzero(np.isnan(v)), [10, 11, 12, 13])
    _, v = perturb.nan_burst(TICKS, VALUES, seed=9)
    where = np.flatnonzero(np.isnan(v))
    assert where.size == 3 and np.all(np.diff(where) == 1) and where[0] < 0.03 * N


def test_stuck_freezes_from_start() -> None:
    _, v = perturb.stuck(TICKS, VALUES, start=700)
    np.testing.assert_array_equal(v[:700], VALUES[:700])
    assert np.all(v[700:] == VALUES[700])
    _, v = perturb.stuck(TICKS, VALUES, seed=4)
    first = int(np.flatnonzero(v != VALUES)[0]) - 1
    assert first < 0.03 * N and np.all(v[first:] == v[first])


def test_bias_offsets_every_value() -> None:
    _, v = perturb.bias(TICKS, VALUES, offset=-1.5)
    np.testing.assert_allclose(v - VALUES, -1.5)
    _, v = perturb.bias(TICKS, VALUES)
    np.testing.assert_allclose(v - VALUES, 2.5)  # 5 % of the peak 50


def test_peak_ignores_non_finite() -> None:
    assert peak([1.0, -3.0, math.nan, math.inf]) == 3.0
    assert peak([]) == 1.0
    assert peak([0.0, math.nan]) == 1.0


def test_bad_input_names_the_parameter() -> None:
    with pytest.raises(ParameterError, match="'ticks/values'"):
        perturb.bias([1, 2], [1.0])
    with pytest.raises(ParameterError, match="'ticks'"):
        perturb.bias([-1, 2], [1.0, 2.0])
    with pytest.raises(ParameterError, match="'ticks'"):
        perturb.bias([0.5, 2.0], [1.0, 2.0])
    with pytest.raises(ParameterError, match="'fraction'"):
        perturb.drop_samples(TICKS, VALUES, fraction=1.5)
    with pytest.raises(ParameterError, match="'sigma'"):
        perturb.gaussian_noise(TICKS, VALUES, sigma=-1.0)
    with pytest.raises(ParameterError, match="'bits'"):
        perturb.quantize(TICKS, VALUES, bits=0)
    with pytest.raises(ParameterError, match="'full_scale'"):
        perturb.quantize(TICKS, VALUES, full_scale=0.0)
    with pytest.raises(ParameterError, match="'start'"):
        perturb.stuck(TICKS, VALUES, start=-3)
    with pytest.raises(ParameterError, match="'perturbation'"):
        apply("gremlins", TICKS, VALUES)
    _, v = apply("bias", TICKS, VALUES, offset=1.0)
    np.testing.assert_allclose(v - VALUES, 1.0)
