"""Table 2, Fig. 4 (FRF) and Fig. 5 (mode shapes) against the analytic pinned-free beam."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg

from psmeid_ros.analysis.paper import (
    PAPER,
    PHYSICS_FREQUENCIES_HZ,
    amplitude_spectrum,
    band_energy_fraction,
    frf,
    local_maxima,
    mode_shapes,
    table2,
)
from psmeid_ros.model.beam import hermite_row, modal_reduction


def test_table2_fem_matches_analytic_and_physics_and_paper(paper_params):
    tab = table2(paper_params)
    assert tab.fem_hz[0] == 0.0 and tab.analytic_hz[0] == 0.0
    # Analytic oracle = the numbers docs/physics.md derives from tan(bL) = tanh(bL).
    np.testing.assert_allclose(tab.analytic_hz, PHYSICS_FREQUENCIES_HZ, atol=1e-3)
    # 20 Hermite elements converge from above (consistent mass), within 0.02 %.
    rel = (tab.fem_hz[1:] - tab.analytic_hz[1:]) / tab.analytic_hz[1:]
    assert np.all(rel > 0) and np.all(rel < 2e-4)
    # The paper's Table 2 is the same numbers rounded to 0.1 Hz.
    np.testing.assert_allclose(tab.fem_hz, PAPER["frequencies_hz"], atol=0.05)


def test_frf_peaks_sit_at_the_natural_frequencies(paper_params):
    data = frf(paper_params, zeta=0.01, df_hz=0.05)
    assert data.f_hz[0] > 0 and data.f_hz[-1] == pytest.approx(1000.0)
    assert data.x_force == pytest.approx(paper_params.L / 2)
    assert data.x_response == pytest.approx(paper_params.L)
    assert data.peaks_hz.size == 4
    # Lightly damped peaks sit within 0.1 % of the analytic elastic frequencies.
    np.testing.assert_allclose(data.peaks_hz, PHYSICS_FREQUENCIES_HZ[1:], rtol=1e-3)
    # Accelerance is -w^2 H.
    w = 2 * math.pi * data.f_hz
    np.testing.assert_allclose(data.accelerance, -(w**2) * data.receptance, rtol=1e-12)


def test_frf_modal_sum_equals_a_direct_fem_solve(paper_params):
    """All-mode modal sum vs (K - w^2 M)^-1 of the full FEM (no damping): the same number."""
    p = paper_params
    n_dof = 2 * p.n_elements + 1
    full = modal_reduction(p.EI, p.rho * p.area, p.L, p.n_elements, n_dof)
    f = np.array([25.0, 130.0, 300.0, 550.0, 900.0])
    data = frf(p, zeta=0.0, df_hz=5.0, modes=full)
    nf, nr = hermite_row(p.L / 2, p.L, p.n_elements), hermite_row(p.L, p.L, p.n_elements)
    for fk in f:
        w = 2 * math.pi * fk
        direct = nr @ scipy.linalg.solve(full.K - w**2 * full.M, nf)
        k = int(np.argmin(np.abs(data.f_hz - fk)))
        assert data.receptance[k].real == pytest.approx(direct, rel=1e-7)
    # The paper's 5-mode truncation differs from the full model only slightly at 25 Hz.
    five = frf(p, zeta=0.0, df_hz=5.0)
    k = int(np.argmin(np.abs(five.f_hz - 25.0)))
    full_k = data.receptance[k].real
    assert five.receptance[k].real == pytest.approx(full_k, rel=1e-2)


def test_local_maxima():
    x = np.arange(7.0)
    y = np.array([3.0, 1.0, 2.0, 1.0, 1.0, 5.0, 4.0])
    np.testing.assert_array_equal(local_maxima(x, y), [2.0, 5.0])


def test_mode_shapes_fem_match_analytic(paper_params):
    shapes = mode_shapes(paper_params, n_points=61)
    assert shapes.fem.shape == (61, 5) == shapes.analytic.shape
    np.testing.assert_allclose(shapes.fem[:, 0], shapes.x_m / paper_params.L, atol=1e-9)
    np.testing.assert_allclose(shapes.fem, shapes.analytic, atol=2e-3)
    assert np.all(shapes.fem[0] == pytest.approx(0.0, abs=1e-12))  # pinned at the hinge
    assert np.all(shapes.fem[-1] > 0)  # signed tip up
    # Mode k (elastic) has k nodes inside (0, L]: sign changes along the beam.
    for k in range(1, 5):
        s = np.sign(shapes.fem[2:, k])
        assert int(np.count_nonzero(s[1:] != s[:-1])) == k


def test_amplitude_spectrum_recovers_a_sinusoid_and_parseval():
    fs, n = 100e3, 1000
    t = np.arange(n) / fs
    x = 0.3 + 2.5 * np.sin(2 * math.pi * 700.0 * t) + 0.7 * np.cos(2 * math.pi * 2300.0 * t)
    spec = amplitude_spectrum(t, x)
    assert spec.f_hz[1] == pytest.approx(fs / n)
    amp = dict(zip(np.round(spec.f_hz), spec.amplitude, strict=True))
    assert amp[0.0] == pytest.approx(0.3)
    assert amp[700.0] == pytest.approx(2.5)
    assert amp[2300.0] == pytest.approx(0.7)
    assert band_energy_fraction(spec, 600, 800) == pytest.approx(
        2.5**2 / (0.3**2 + 2.5**2 + 0.7**2)
    )
    # Parseval on the unpadded one-sided spectrum: mean(x^2) = A0^2 + sum(A_k^2)/2.
    a = spec.amplitude
    assert a[0] ** 2 + np.sum(a[1:-1] ** 2) / 2 + a[-1] ** 2 == pytest.approx(np.mean(x**2))
    padded = amplitude_spectrum(t, x, pad_factor=8)
    assert padded.f_hz.size == 8 * n // 2 + 1
    assert padded.amplitude[np.argmin(np.abs(padded.f_hz - 700.0))] == pytest.approx(2.5)
