"""FEM beam against the analytic pinned–free solution (docs/physics.md)."""

from __future__ import annotations

import platform

import numpy as np
import pytest

from psmeid_ros.model.beam import (
    analytic_frequencies,
    analytic_mode_shape,
    hermite_row,
    modal_reduction,
    pinned_free_roots,
    rigid_rotation,
)
from psmeid_ros.params.physics import PlantParams
from tests.reference import BLAS_KERNELS, with_blas_kernel

P = PlantParams()
RHO_A = P.rho * P.area


def test_roots_of_tan_equals_tanh():
    roots = pinned_free_roots(4)
    np.testing.assert_allclose(
        roots, [3.926602312, 7.068582746, 10.210176123, 13.351768778], atol=1e-8
    )
    np.testing.assert_allclose(np.tan(roots), np.tanh(roots), atol=1e-9)


def test_analytic_frequencies_match_physics_md():
    f = analytic_frequencies(P.EI, RHO_A, P.L, 5)
    np.testing.assert_allclose(f, [0.0, 59.498, 192.811, 402.286, 687.932], atol=1e-3)


def test_fem_default_matches_analytic_to_0p1_percent():
    modes = modal_reduction(P.EI, RHO_A, P.L, P.n_elements, 5)
    f = modes.frequencies_hz
    fa = analytic_frequencies(P.EI, RHO_A, P.L, 5)
    assert f[0] == 0.0
    rel = np.abs(f[1:] - fa[1:]) / fa[1:]
    assert np.all(rel <= 1e-3), rel
    # and Table 2 of the paper, rounded to its digits
    np.testing.assert_allclose(f, [0, 59.5, 192.8, 402.3, 688.0], atol=0.06)


def test_fem_converges_at_fourth_order():
    fa = analytic_frequencies(P.EI, RHO_A, P.L, 5)[1:]
    errors = []
    for n_el in (4, 8, 16, 32):
        f = modal_reduction(P.EI, RHO_A, P.L, n_el, 5).frequencies_hz[1:]
        errors.append(np.abs(f - fa) / fa)
    errors = np.array(errors)
    # Hermite cubics: frequency error ~ h^4, so halving h divides it by ~16.
    ratios = errors[:-1, -1] / errors[1:, -1]
    assert np.all(ratios > 12), ratios
    assert np.all(np.diff(errors, axis=0) < 0)


def test_modes_mass_normalised_and_orthogonal():
    modes = modal_reduction(P.EI, RHO_A, P.L, P.n_elements, 5)
    np.testing.assert_allclose(modes.phi.T @ modes.M @ modes.phi, np.eye(5), atol=1e-10)
    kk = modes.phi.T @ modes.K @ modes.phi
    np.testing.assert_allclose(kk, np.diag(modes.omega**2), atol=1e-6 * modes.omega.max() ** 2)


def test_rigid_mode_is_rotation_about_hinge():
    modes = modal_reduction(P.EI, RHO_A, P.L, P.n_elements, 5)
    xs = np.linspace(0, P.L, 13)
    shape = modes.shapes_on(xs)[:, 0]
    # mass-normalised rotation: phi0(x) = x * sqrt(3 / (rho A L^3))
    np.testing.assert_allclose(shape, xs * np.sqrt(3 / (RHO_A * P.L**3)), rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("k", [1, 2, 3, 4])
def test_elastic_mode_shapes_match_analytic(k):
    modes = modal_reduction(P.EI, RHO_A, P.L, P.n_elements, 5)
    xs = np.linspace(0, P.L, 61)
    fem = modes.shapes_on(xs)[:, k]
    ana = analytic_mode_shape(k, P.L, xs)
    mac = (fem @ ana) ** 2 / ((fem @ fem) * (ana @ ana))
    assert mac > 0.99999
    assert fem[-1] > 0  # sign convention: tip displacement positive


def test_hermite_row_interpolates_cubic_exactly():
    # w(x) = x^3 - 0.2 x^2 + 0.1 x: nodal values and slopes reproduce it anywhere.
    n_el, L = 7, P.L
    xs = np.linspace(0, L, n_el + 1)
    u = np.empty(2 * (n_el + 1))
    u[0::2] = xs**3 - 0.2 * xs**2 + 0.1 * xs
    u[1::2] = 3 * xs**2 - 0.4 * xs + 0.1
    for x in (0.0, 0.013, 0.3, 0.41, L):
        assert hermite_row(x, L, n_el) @ u[1:] == pytest.approx(x**3 - 0.2 * x**2 + 0.1 * x)
    with pytest.raises(ValueError):
        hermite_row(L * 1.01, L, n_el)


_RIGID_PROBE = """
import scipy.linalg
from psmeid_ros.model.beam import modal_reduction
from psmeid_ros.params.physics import PlantParams
p = PlantParams()
m = modal_reduction(p.EI, p.rho * p.area, p.L, p.n_elements, 5)
lam0 = scipy.linalg.eigh(m.K, m.M, subset_by_index=[0, 0], eigvals_only=True)[0]
print(json.dumps({"lam0": float(lam0), "omega0": float(m.omega[0])}))
"""


@pytest.mark.skipif(platform.machine() != "x86_64", reason="OpenBLAS x86-64 kernel names")
@pytest.mark.parametrize("kernel", BLAS_KERNELS)
def test_rigid_mode_is_exactly_0_hz_with_every_blas_kernel(kernel: str) -> None:
    # eigh's rigid eigenvalue is rounding, eps * lambda_max: its size and sign depend on the
    # BLAS kernel (Sandybridge: +3.4e-5 rad^2/s^2, i.e. a spurious 9e-4 Hz rigid mode
    # before the rigid mode was pinned to 0)
    (got,) = with_blas_kernel(kernel, _RIGID_PROBE)
    assert 0.0 < abs(got["lam0"]) < 1e-3  # eigh's own value: rounding, not 0
    assert got["omega0"] == 0.0


@pytest.mark.parametrize(("n_elements", "n_modes"), [(200, 5), (2000, 5), (200, 200), (60, 100)])
def test_fine_meshes_keep_the_rigid_mode_and_the_analytic_frequencies(
    n_elements: int, n_modes: int
) -> None:
    """Past the dense solve's range the rigid mode is exact and the elastic modes match the
    analytic pinned-free frequencies (5e-5 relative: rounding of a K whose lambda_max grows
    as n_elements**4), mass-normalised and M-orthogonal to the rigid one."""
    EI, rho_a, L = P.EI, RHO_A, P.L
    m = modal_reduction(EI, rho_a, L, n_elements, n_modes)
    assert m.omega.shape == (n_modes,)
    assert m.omega[0] == 0.0
    r = rigid_rotation(L, n_elements)
    np.testing.assert_allclose(m.phi[:, 0] / m.phi[-2, 0], r / r[-2], rtol=0, atol=1e-12)
    np.testing.assert_allclose(m.phi.T @ m.M @ m.phi, np.eye(n_modes), atol=1e-8)
    exact = analytic_frequencies(EI, rho_a, L, 5)
    np.testing.assert_allclose(m.frequencies_hz[1:5], exact[1:5], rtol=5e-5)
    assert np.all(np.diff(m.omega) > 0)
