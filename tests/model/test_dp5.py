"""Dormand–Prince 5(4) tableau and fixed-step order."""

from __future__ import annotations

from fractions import Fraction

import numpy as np

from psmeid_ros.model import dp5


def test_tableau_consistency():
    assert sum(dp5.B_EXACT) == 1
    assert sum(dp5.B4_EXACT) == 1
    for row, c in zip(dp5.A_EXACT, dp5.C_EXACT, strict=True):
        assert sum(row, Fraction(0)) == c
    # first same as last: the 7th stage row is the 5th-order weights
    assert tuple(dp5.A_EXACT[6]) == tuple(dp5.B_EXACT[:6])
    assert abs(dp5.E.sum()) < 1e-15


def test_paper_k6_sign_typo_corrected():
    # docs/physics.md: the paper prints -46732/5247; HNW and scipy's RK45 use +46732/5247.
    assert dp5.A_EXACT[5][2] == Fraction(46732, 5247)
    from scipy.integrate._ivp.rk import RK45

    np.testing.assert_allclose(dp5.A[:6, :5], RK45.A, rtol=0, atol=1e-15)
    np.testing.assert_allclose(dp5.B[:6], RK45.B, rtol=0, atol=1e-15)
    # scipy stores E = b4 - b5; ours is b5 - b4 (same magnitude of the estimate)
    np.testing.assert_allclose(dp5.E, -RK45.E, rtol=0, atol=1e-15)


def test_order_conditions_up_to_five():
    b, A, c = dp5.B, dp5.A, dp5.C
    assert np.isclose(b @ c, 1 / 2)
    assert np.isclose(b @ c**2, 1 / 3)
    assert np.isclose(b @ (A @ c), 1 / 6)
    assert np.isclose(b @ c**3, 1 / 4)
    assert np.isclose(b @ (c * (A @ c)), 1 / 8)
    assert np.isclose(b @ (A @ c**2), 1 / 12)
    assert np.isclose(b @ (A @ (A @ c)), 1 / 24)
    assert np.isclose(b @ c**4, 1 / 5)
    assert np.isclose(b @ (A @ (A @ (A @ c))), 1 / 120)


def _harmonic(h: float, t_end: float = 2.0) -> tuple[float, list[float]]:
    fun = lambda _t, y: np.array([y[1], -y[0]])  # noqa: E731
    y = np.array([1.0, 0.0])
    n = round(t_end / h)
    errs = []
    for k in range(n):
        y, err, _ = dp5.dp5_step(fun, k * h, y, h)
        errs.append(float(np.max(np.abs(err))))
    exact = np.array([np.cos(t_end), -np.sin(t_end)])
    return float(np.max(np.abs(y - exact))), errs


def test_fifth_order_global_convergence_on_harmonic_oscillator():
    e1, _ = _harmonic(0.1)
    e2, _ = _harmonic(0.05)
    e3, _ = _harmonic(0.025)
    # global error ~ h^5: about 32x per halving
    assert 26 < e1 / e2 < 38
    assert 26 < e2 / e3 < 38


def test_embedded_error_estimate_scales_like_h5():
    _, errs1 = _harmonic(0.1, 0.1)
    _, errs2 = _harmonic(0.05, 0.05)
    ratio = errs1[0] / errs2[0]
    assert 25 < ratio < 40
    assert errs1[0] > 0


def test_stability_function_matches_polynomial():
    z = np.array([-3.0, -1.0 + 1j, 0.5j])
    expected = 1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24 + z**5 / 120 + z**6 / 600
    np.testing.assert_allclose(dp5.stability_function(z), expected, rtol=1e-13)
