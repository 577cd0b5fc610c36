"""The sweep library: shapes of Figs. 9, 10 and the release-delay sweep, sharing, parallelism."""

from __future__ import annotations

import csv
import dataclasses
import io

import numpy as np
import pytest

from psmeid_ros.analysis.sweep import (
    SWEEP_COLUMNS,
    RunSpec,
    beneficial_intervals,
    canonical_params,
    evaluate_run,
    latest_beneficial,
    run_specs,
    run_sweep,
    sweepable_parameters,
)
from psmeid_ros.errors import ParameterError, PsmeidError
from psmeid_ros.model.simulate import simulate

SERIES = ("tip_displacement", "tip_velocity", "tip_acceleration", "wave_force")


def test_fig9_psmeid_below_pmeid_at_0p05_and_across_the_range(paper_params):
    res = run_sweep(
        paper_params, "damper_mass_ratio", [0.05, 0.15, 0.25], workers=2, progress=False
    )
    pm, ps = res.column("acc_ratio", "pmeid"), res.column("acc_ratio", "psmeid")
    assert np.all(ps < pm)  # the paper's Fig. 9 claim over 0.05-0.25
    assert np.all(ps < 1.0)
    # The damper follows its mass ratio, spring and pre-strain by Eqs. 16 and 19.
    md = res.column("m_d_kg", "psmeid")
    np.testing.assert_allclose(md, np.array([0.05, 0.15, 0.25]) * paper_params.m_beam)
    kps = res.column("k_ps_N_per_m", "psmeid")
    np.testing.assert_allclose(kps, 0.25 * md * paper_params.omega_w**2)
    xps = res.column("x_ps_m", "psmeid")
    np.testing.assert_allclose(xps, 0.63 * paper_params.F_w_formula / kps)
    assert np.all(res.column("x_ps_m", "pmeid") == 0.0)
    # One no-damper baseline for the whole sweep (the damper does not change it).
    base = res.column("baseline_max_abs_tip_acc_m_s2", "pmeid")
    assert np.all(base == base[0])
    direct = simulate(dataclasses.replace(paper_params, damper="none"))
    assert base[0] == float(np.max(np.abs(direct.tip_acceleration)))


@pytest.mark.parametrize("x_w", [0.3, 0.42])
def test_fig10_position_minimum_at_the_wave_impact_point(paper_params, x_w):
    """The best damper position follows the wave's impact point (grid step 0.05 L)."""
    base = paper_params.with_overrides({"x_w": x_w})
    L = base.L
    xs = [round(f * L, 9) for f in np.linspace(0.05, 1.0, 20)]
    res = run_sweep(base, "x_d", xs, ["psmeid"], workers=2, progress=False)
    y = res.column("acc_ratio", "psmeid")
    best = xs[int(np.argmin(y))]
    assert abs(best - x_w) <= 0.05 * L + 1e-9
    assert y.min() < 0.7
    # Far from the wave point the PSMEID is worse than no damper at all.
    assert y.max() > 1.2
    # Moving the wave point changes the no-damper baseline; moving the damper does not.
    assert np.all(res.column("x_w_m", "psmeid") == x_w)
    assert len(set(res.column("baseline_max_abs_tip_acc_m_s2", "psmeid"))) == 1


def test_release_delay_sweep_and_its_crossing(paper_params):
    delays = [0.0, 0.1, 0.2, 0.3, 0.4]
    res = run_sweep(paper_params, "release_delay_factor", delays, workers=2, progress=False)
    ps, pm = res.column("acc_ratio", "psmeid"), res.column("acc_ratio", "pmeid")
    assert np.all(pm == pm[0])  # PMEID has no switch
    assert ps[1] < ps[0] and ps[1] < pm[0]  # the paper's 0.1 T_w pays off
    assert ps[3] > pm[0] and ps[4] > 1.0  # a late release makes things worse
    release = res.column("release_time_s", "psmeid")
    np.testing.assert_allclose(
        release, [round(d * paper_params.T_w / paper_params.dt) * paper_params.dt for d in delays]
    )
    c = latest_beneficial(res.x(), ps, pm)
    assert c.crossed and 0.1 < c.x < 0.3
    # The interpolated crossing lies on the segment that brackets it.
    k = int(np.searchsorted(res.x(), c.x))
    assert ps[k - 1] < pm[0] <= ps[k]


def test_latest_beneficial_on_synthetic_curves():
    x = [0.0, 1.0, 2.0, 3.0]
    c = latest_beneficial(x, [0.5, 0.4, 0.8, 1.2], 1.0)
    assert c.crossed and c.x == pytest.approx(2.5)
    assert latest_beneficial(x, [0.5, 0.4, 0.8, 0.9], 1.0) == (3.0, False)
    assert latest_beneficial(x, [1.5, 0.4, 0.8, 0.9], 1.0) == (None, False)
    c = latest_beneficial(x, [0.5, 0.6, 0.9, 0.9], [1.0, 0.8, 0.8, 0.8])
    assert c.crossed and c.x == pytest.approx(1.0 + 0.2 / 0.3)


def test_beneficial_intervals_on_synthetic_curves():
    x = [0.0, 1.0, 2.0, 3.0, 4.0]
    got = beneficial_intervals(x, [2.0, 0.0, 2.0, 0.0, 0.0], 1.0)
    assert np.allclose(got, [(0.5, 1.5), (2.5, 4.0)])
    assert np.allclose(beneficial_intervals(x, [0.0, 2.0, 2.0, 2.0, 2.0], 1.0), [(0.0, 0.5)])
    assert beneficial_intervals(x, [2.0] * 5, 1.0) == []
    assert beneficial_intervals(x, [0.0] * 5, [1.0] * 5) == [(0.0, 4.0)]
    # Equal to rounding is not "below": PSMEID with x_ps = 0 is PMEID.
    assert beneficial_intervals(x, [1.0 - 1e-15, 2.0, 0.5, 2.0, 2.0], 1.0)[0][0] > 1.0


def test_parallel_sweep_equals_serial(paper_params):
    values = [0.01, 0.1]
    par = run_sweep(paper_params, "damper_mass_ratio", values, workers=2, progress=False)
    ser = run_sweep(paper_params, "damper_mass_ratio", values, workers=1, progress=False)
    assert par.rows == ser.rows
    assert par.to_csv() == ser.to_csv()


def test_run_specs_keeps_order_and_equals_evaluate_run(paper_params):
    specs = [
        RunSpec(dataclasses.replace(paper_params, damper=d, t_end=2e-3, peak_window=(0, 2e-3)))
        for d in ("psmeid", "none", "pmeid")
    ]
    specs.append(RunSpec(specs[1].params, wave_contact=False))
    par = run_specs(specs, workers=2, progress=False)
    for spec, got in zip(specs, par, strict=True):
        want = evaluate_run(spec)
        for name in SERIES:
            np.testing.assert_array_equal(getattr(got, name), getattr(want, name))
    assert np.all(par[3].wave_force == 0.0)  # the slam-free reference has no wave


def test_canonical_runs_are_bitwise_the_same_simulation(paper_params):
    """The sharing claim: a no-damper run ignores the damper's keys, PMEID ignores the switch."""
    p = dataclasses.replace(paper_params, t_end=3e-3, peak_window=(0.0, 3e-3))
    none_a = p.with_overrides({"damper": "none"})
    none_b = none_a.with_overrides(
        {"x_d": 0.1, "damper_mass_ratio": 0.2, "k_ps": 9e4, "m_c": 1e-3, "c_cd": 10.0}
    )
    none_b = none_b.with_overrides({"release_delay_factor": 0.4, "x_ps": 1e-3})
    assert canonical_params(none_a) == canonical_params(none_b)
    ra, rb = simulate(none_a), simulate(none_b)
    for name in SERIES:
        np.testing.assert_array_equal(getattr(ra, name), getattr(rb, name))
    pm_a = p.with_overrides({"damper": "pmeid"})
    pm_b = pm_a.with_overrides({"release_delay_factor": 0.35, "x_ps": 4e-3, "F_w": 50.0})
    assert canonical_params(pm_a) == canonical_params(pm_b)
    ra, rb = simulate(pm_a), simulate(pm_b)
    for name in (*SERIES, "damper_velocity"):
        np.testing.assert_array_equal(getattr(ra, name), getattr(rb, name))
    # ...but a different wave point, or anything for PSMEID, is a different run.
    assert canonical_params(none_a) != canonical_params(none_a.with_overrides({"x_w": 0.25}))
    ps = p.with_overrides({"damper": "psmeid"})
    assert canonical_params(ps) != canonical_params(ps.with_overrides({"x_ps": 1e-3}))


def test_psmeid_without_pre_strain_is_pmeid(paper_params):
    """x_ps = 0: the switch holds nothing, so PSMEID must reproduce PMEID (to rounding)."""
    res = run_sweep(paper_params, "x_ps", [0.0, 1e-3], workers=1, progress=False)
    pm, ps = res.column("acc_ratio", "pmeid"), res.column("acc_ratio", "psmeid")
    assert ps[0] == pytest.approx(pm[0], rel=1e-9)
    assert ps[1] < pm[1] - 0.05


def test_csv_has_the_documented_columns(paper_params):
    res = run_sweep(
        paper_params, "x_ps", [1e-3, 2e-3], ["none", "psmeid"], workers=1, progress=False
    )
    table = list(csv.DictReader(io.StringIO(res.to_csv())))
    assert tuple(table[0].keys()) == SWEEP_COLUMNS
    assert [(r["value"], r["damper"]) for r in table] == [
        ("0.001", "none"),
        ("0.001", "psmeid"),
        ("0.002", "none"),
        ("0.002", "psmeid"),
    ]
    assert {r["param"] for r in table} == {"x_ps"}
    assert float(table[0]["acc_ratio"]) == 1.0 and table[0]["m_d_kg"] == ""
    assert float(table[3]["x_ps_m"]) == pytest.approx(2e-3)
    # The larger pre-strain releases more energy: the damper flies faster.
    assert float(table[3]["final_damper_velocity_m_s"]) > float(
        table[1]["final_damper_velocity_m_s"]
    )


def test_bad_sweeps_fail_with_one_clear_error(paper_params):
    with pytest.raises(ParameterError, match=r"'bogus'.*sweepable parameter"):
        run_sweep(paper_params, "bogus", [1.0], progress=False)
    with pytest.raises(ParameterError, match=r"damper_mass_ratio.*-0\.1"):
        run_sweep(paper_params, "damper_mass_ratio", [0.1, -0.1], progress=False)
    assert "damper" not in sweepable_parameters()
    assert "release_delay_factor" in sweepable_parameters()


def test_step_beyond_the_stability_bound_is_caught_per_point(paper_params):
    """dt = 10 us is beyond the DP5 bound (~5 us): the point's check fails across processes."""
    p = dataclasses.replace(paper_params, t_end=2e-4, peak_window=(0.0, 2e-4))
    with pytest.raises(PsmeidError, match=r"parameter 'dt'.*stability bound"):
        run_sweep(p, "dt", [1e-6, 1e-5], ["psmeid"], workers=2, progress=False)
