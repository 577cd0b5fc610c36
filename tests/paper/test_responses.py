"""Fig. 6, 7 and 8 numbers at the paper's defaults (params/paper.yaml, 10 ms, h = 1 us)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from psmeid_ros.analysis.paper import amplitude_spectrum, band_energy_fraction, fig7_numbers
from psmeid_ros.analysis.peaks import window_mask
from psmeid_ros.model.simulate import simulate


def rows(responses, index):
    n = len(responses.dampers)
    return {r["damper"]: r for r in responses.rows[index * n : (index + 1) * n]}


def test_wave_period_and_release_instant(paper_params, responses):
    p = responses.points[0]
    assert p.T_w == pytest.approx(2 * math.pi / math.sqrt(5e5 / 0.1))
    assert p.T_w == pytest.approx(2.8099e-3, rel=1e-4)  # paper: 2.8 ms
    n7 = fig7_numbers(p, responses.run(0, "psmeid"), responses.run(0, "none"))
    # The switch opens on the integration step nearest 0.1 T_w (paper: 0.28 ms).
    assert n7.release_time_s == pytest.approx(round(0.1 * p.T_w / p.dt) * p.dt, abs=1e-12)
    assert n7.release_time_s == pytest.approx(0.281e-3, abs=0.5e-6)
    # The damper only pushes on the hull once released, and stops before T_w.
    assert n7.damper_contact_start_s is not None and n7.damper_contact_end_s is not None
    assert n7.release_time_s <= n7.damper_contact_start_s <= n7.release_time_s + p.sample_period
    assert n7.damper_contact_end_s < p.T_w
    run = responses.run(0, "psmeid")
    before = run.t < n7.release_time_s
    assert np.all(run.damper_force[before] <= 1e-9)
    assert not responses.run(0, "pmeid").switch_released.any()


def test_wave_pulse_is_a_half_sine_of_about_T_w_over_2_and_F_w(responses):
    """Heavy-hull limits: duration T_w/2 = 1.405 ms, peak F_w = v0 sqrt(k_cw m_w) = 67.08 N.

    The hull is not immovable: its apparent mass at x_w is finite, so the contact frequency
    sqrt(k_cw (1/m_w + 1/m_eff)) is above w_w and the pulse a few per cent shorter and lower
    (1.365 ms, 65.4 N). 5 % covers that; the sign of the deviation is part of the check.
    """
    p = responses.points[0]
    n7 = fig7_numbers(p, responses.run(0, "psmeid"), responses.run(0, "none"))
    assert p.F_w_formula == pytest.approx(0.3 * math.sqrt(5e5 * 0.1))
    assert n7.none_pulse_duration_s == pytest.approx(p.T_w / 2, rel=0.05)
    assert n7.none_pulse_duration_s < p.T_w / 2
    assert n7.none_pulse_peak_N == pytest.approx(p.F_w_formula, rel=0.05)
    assert n7.none_pulse_peak_N < p.F_w_formula
    # The apparent mass lies between 0 and the rigid rotation's I_hinge / x_w^2.
    assert 0 < n7.apparent_hull_mass_kg < n7.rigid_hull_mass_kg
    assert n7.rigid_hull_mass_kg == pytest.approx(4 / 3 * p.m_beam)
    # The apparent mass from the duration predicts the peak (an independent measurement).
    assert n7.reduced_mass_peak_N == pytest.approx(n7.none_pulse_peak_N, rel=0.01)
    # Half-sine shape: the none pulse against F sin(pi (t - t0) / d) with its own d and peak.
    run = responses.run(0, "none")
    on = (run.t > 0) & (run.t < n7.none_pulse_duration_s)
    shape = n7.none_pulse_peak_N * np.sin(math.pi * run.t[on] / n7.none_pulse_duration_s)
    assert np.max(np.abs(run.wave_force[on] - shape)) < 0.03 * n7.none_pulse_peak_N


def test_final_damper_velocity_is_reported_not_tuned(responses):
    """Paper: 2.4 m/s. The model gives about 2.8 m/s; check the number is what the run holds."""
    p = responses.points[0]
    run = responses.run(0, "psmeid")
    n7 = fig7_numbers(p, run, responses.run(0, "none"))
    last = int(np.nonzero(window_mask(run.t, p.peak_window))[0][-1])
    assert n7.final_damper_velocity_m_s == run.damper_velocity[last]
    assert n7.final_damper_velocity_m_s == pytest.approx(2.81, abs=0.05)
    lo, hi = n7.damper_velocity_range_m_s
    assert lo <= n7.mean_damper_velocity_m_s <= hi
    assert hi - lo < 0.1  # near constant after the damper leaves the hull
    # Starts with the hull (docs/physics.md): -omega0 * x_d.
    assert run.damper_velocity[0] == pytest.approx(-p.omega0 * p.x_d_eff, rel=1e-9)


def test_fig6_psmeid_below_pmeid_at_both_mass_ratios(responses):
    for i in range(2):
        r = rows(responses, i)
        assert r["none"]["acc_ratio"] == 1.0
        assert r["psmeid"]["max_abs_tip_acc_m_s2"] < r["pmeid"]["max_abs_tip_acc_m_s2"]
        assert r["psmeid"]["shock_max_tip_vel_m_s"] < r["pmeid"]["shock_max_tip_vel_m_s"]
        assert r["psmeid"]["shock_max_tip_disp_m"] < r["pmeid"]["shock_max_tip_disp_m"]
        # acc_ratio is against the no-damper run of the same parameters.
        assert r["psmeid"]["acc_ratio"] == pytest.approx(
            r["psmeid"]["max_abs_tip_acc_m_s2"] / r["none"]["max_abs_tip_acc_m_s2"]
        )


def test_sweep_rows_match_a_direct_simulation(paper_params, responses):
    """The sweep's shared/canonical runs are the same as simulating the point directly."""
    p = responses.points[1].with_overrides({"damper": "psmeid"})
    direct = simulate(p)
    kept = responses.run(1, "psmeid")
    np.testing.assert_array_equal(direct.tip_acceleration, kept.tip_acceleration)
    r = rows(responses, 1)["psmeid"]
    assert r["max_abs_tip_acc_m_s2"] == float(np.max(np.abs(direct.tip_acceleration)))
    assert r["m_d_kg"] == pytest.approx(0.05 * paper_params.m_beam)


def test_fig8_spectra_of_the_shock_response(responses):
    p = responses.points[0]
    free = responses.slam_free[0]
    mask = window_mask(free.t, p.peak_window)
    share = {}
    for d in ("none", "pmeid", "psmeid"):
        run = responses.run(0, d)
        disp = amplitude_spectrum(run.t[mask], (run.tip_displacement - free.tip_displacement)[mask])
        acc = amplitude_spectrum(run.t[mask], (run.tip_acceleration - free.tip_acceleration)[mask])
        assert disp.f_hz[1] == pytest.approx(1 / (mask.sum() * p.sample_period))
        # Paper: displacement mostly below 200 Hz, acceleration much wider.
        assert band_energy_fraction(disp, 0, 200) > 0.7
        assert band_energy_fraction(acc, 0, 200) < 0.3
        share[d] = band_energy_fraction(acc, 1000)
    # Paper: PSMEID adds high-frequency acceleration content.
    assert share["psmeid"] > share["pmeid"] and share["psmeid"] > share["none"]
