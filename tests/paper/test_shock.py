"""Band-limited acceleration and the shock response spectrum against independent computations.

- the causal Butterworth against the analog 4th-order Butterworth simulated on the same
  history (scipy.signal.lsim, continuous time), and against its closed-form gain on sines;
- the ramp-invariant SDOF filters against the closed-form response of a damped oscillator
  to a ramp-and-hold base acceleration, and against Smallwood's explicit coefficients.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from psmeid_ros.analysis.peaks import window_mask
from psmeid_ros.analysis.shock import (
    band_limited,
    max_abs_band,
    sdof_coefficients,
    shock_response_spectrum,
    srs_frequencies,
)
from psmeid_ros.model.simulate import simulate
from psmeid_ros.params.physics import PlantParams


@pytest.fixture(scope="module")
def psmeid_run():
    return simulate(PlantParams.from_mapping({"n_modes": 12, "n_elements": 32}))


def _analog_butterworth(t, x, fc):
    """4th-order analog Butterworth (corner fc Hz) on x, linear between samples, started in
    its steady state at x[0] (DC gain 1)."""
    b, a = signal.butter(4, 2 * math.pi * fc, btype="low", analog=True)
    _, y, _ = signal.lsim((b, a), x - x[0], t)
    return y + x[0]


@pytest.mark.parametrize("fc", [500.0, 1000.0, 2000.0])
def test_band_limited_matches_the_analog_filter_on_a_simulated_history(psmeid_run, fc):
    r = psmeid_run
    digital = band_limited(r.t, r.tip_acceleration, fc)
    analog = _analog_butterworth(r.t, r.tip_acceleration, fc)
    scale = np.max(np.abs(analog))
    assert np.max(np.abs(digital - analog)) < 2e-3 * scale
    mask = window_mask(r.t, (0.0, 0.01))
    peak = max_abs_band(r.t, r.tip_acceleration, fc, mask)
    assert peak == pytest.approx(np.max(np.abs(analog[mask])), rel=2e-3)


@pytest.mark.parametrize("ratio", [0.25, 1.0, 2.0])
def test_band_limited_gain_on_sines_is_butterworth(ratio):
    fs, fc = 100e3, 1000.0
    t = np.arange(40_000) / fs
    x = np.sin(2 * math.pi * ratio * fc * t)
    y = band_limited(t, x, fc)
    steady = y[t > 0.2]
    expected = 1.0 / math.sqrt(1.0 + ratio**8)  # |H(j w)| of a 4th-order Butterworth
    # the bilinear transform, pre-warped at the corner, warps 2 fc by 0.1 %: 0.5 % in gain
    assert np.max(np.abs(steady)) == pytest.approx(expected, rel=6e-3)


def test_band_limited_starts_in_steady_state():
    t = np.arange(100) / 1e5
    y = band_limited(t, np.full(100, -14.7), 1000.0)
    assert np.allclose(y, -14.7, rtol=0, atol=1e-9)


def test_bandwidth_at_or_above_nyquist_is_refused():
    t = np.arange(10) / 1e5
    with pytest.raises(ValueError, match="Nyquist"):
        band_limited(t, np.zeros(10), 50e3)


def _ramp_response(t, f_n, zeta, amp, t_ramp):
    """Closed form: base acceleration rising linearly to amp over t_ramp, then held.

    Relative displacement of a unit ramp r(t) = t: z'' + 2 zeta w z' + w^2 z = -t, z(0) =
    z'(0) = 0; superposed as amp/t_ramp (z_r(t) - z_r(t - t_ramp)). Returns (absolute
    acceleration = -2 zeta w z' - w^2 z, relative displacement)."""
    w = 2 * math.pi * f_n
    wd = w * math.sqrt(1 - zeta**2)
    c1 = -2 * zeta / w**3
    c2 = (1 - 2 * zeta**2) / (w**2 * wd)

    def z(s):
        s = np.maximum(s, 0.0)
        e = np.exp(-zeta * w * s)
        zz = -(s / w**2 - 2 * zeta / w**3) + e * (c1 * np.cos(wd * s) + c2 * np.sin(wd * s))
        dz = -1 / w**2 + e * (
            (-zeta * w * c1 + wd * c2) * np.cos(wd * s)
            + (-zeta * w * c2 - wd * c1) * np.sin(wd * s)
        )
        return zz, dz

    z1, d1 = z(t)
    z2, d2 = z(t - t_ramp)
    zt = amp / t_ramp * (z1 - z2)
    dzt = amp / t_ramp * (d1 - d2)
    return -2 * zeta * w * dzt - w**2 * zt, zt


@pytest.mark.parametrize("f_n", [50.0, 700.0, 4000.0])
def test_srs_matches_the_closed_form_sdof_response(f_n):
    fs, zeta, amp, t_ramp = 100e3, 0.05, 100.0, 1e-3  # the kink lies on a sample
    t = np.arange(2001) / fs
    acc = amp * np.clip(t / t_ramp, 0.0, 1.0)
    exact_acc, exact_rel = _ramp_response(t, f_n, zeta, amp, t_ramp)
    b, a = sdof_coefficients(f_n, zeta, 1 / fs, "absolute_acceleration")
    y = signal.lfilter(b, a, acc)
    assert np.max(np.abs(y - exact_acc)) < 1e-9 * np.max(np.abs(exact_acc))
    srs = shock_response_spectrum(t, acc, np.array([f_n]), zeta)
    assert srs.max_abs_acc_m_s2[0] == pytest.approx(np.max(np.abs(exact_acc)), rel=1e-9)
    w = 2 * math.pi * f_n
    # relative displacement: b ~ dt^2 against poles within 3e-3 of 1, rounding ~1e-6
    assert srs.pseudo_velocity_m_s[0] == pytest.approx(w * np.max(np.abs(exact_rel)), rel=2e-6)


def test_ramp_invariant_filter_is_smallwoods():
    dt, zeta = 1e-5, 0.05
    for f_n in srs_frequencies(10.0, 10_000.0, 3):
        w = 2 * math.pi * f_n
        e = math.exp(-zeta * w * dt)
        k = w * math.sqrt(1 - zeta**2) * dt
        c, s = e * math.cos(k), e * math.sin(k)
        sp = s / k
        b, a = sdof_coefficients(float(f_n), zeta, dt)
        assert np.allclose(b, [1 - sp, 2 * (sp - c), e * e - sp], rtol=1e-9, atol=1e-15)
        assert np.allclose(a, [1.0, -2 * c, e * e], rtol=1e-12)


def test_srs_frequencies_are_log_spaced_over_10_hz_to_10_khz():
    f = srs_frequencies()
    assert f[0] == 10.0 and f[-1] == pytest.approx(10_000.0, rel=1e-3)
    steps = np.diff(np.log2(f))
    assert np.allclose(steps, steps[0]) and steps[0] == pytest.approx(1 / 12, rel=0.01)


def test_srs_of_a_simulated_history_matches_solve_ivp(psmeid_run):
    """An independent oscillator: solve_ivp on the same history, linear between samples."""
    from scipy.integrate import solve_ivp

    r = psmeid_run
    n = 301  # the first 3 ms: release, snap and the first wave pulse's peak
    t, acc = r.t[:n], (r.tip_acceleration - r.tip_acceleration[0])[:n]
    for f_n in (300.0, 2000.0):
        w, zeta = 2 * math.pi * f_n, 0.05

        def rhs(tt, s, w=w, zeta=zeta):
            base = np.interp(tt, t, acc)
            return [s[1], -base - 2 * zeta * w * s[1] - w * w * s[0]]

        sol = solve_ivp(
            rhs, (0, t[-1]), [0.0, 0.0], t_eval=t, rtol=1e-10, atol=1e-14, max_step=1e-5
        )
        absolute = -2 * zeta * w * sol.y[1] - w * w * sol.y[0]
        srs = shock_response_spectrum(t, acc, np.array([f_n]))
        assert srs.max_abs_acc_m_s2[0] == pytest.approx(np.max(np.abs(absolute)), rel=1e-5)
        assert srs.pseudo_velocity_m_s[0] == pytest.approx(w * np.max(np.abs(sol.y[0])), rel=1e-5)
