"""Pinned–free Euler–Bernoulli beam: Hermite-cubic FEM, modal reduction, analytic oracle.

Frame: x along the hull from the hinge (x = 0, pinned: w = 0, rotation free) to the
free tip (x = L); w(x) vertical displacement, positive up. Nodal DOFs are
(w_i [m], theta_i = dw/dx [rad]) at nodes x_i = i*L/n_elements; the pinned w_0 is removed.

Modes are mass-normalised (Phi^T M Phi = I, so modal coordinates q have units
m*sqrt(kg)) and signed so that the tip displacement of each mode is >= 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.optimize
from numpy.typing import NDArray

__all__ = [
    "BeamModes",
    "analytic_frequencies",
    "assemble",
    "hermite_row",
    "modal_reduction",
    "pinned_free_roots",
    "uniform_load_vector",
]

FloatArray = NDArray[np.float64]


def element_matrices(EI: float, rho_a: float, le: float) -> tuple[FloatArray, FloatArray]:
    """Element stiffness and consistent mass matrices for DOFs (w1, th1, w2, th2).

    Args:
        EI: bending stiffness, N m^2.
        rho_a: mass per length rho*A, kg/m.
        le: element length, m.
    """
    k = (EI / le**3) * np.array(
        [
            [12.0, 6 * le, -12.0, 6 * le],
            [6 * le, 4 * le**2, -6 * le, 2 * le**2],
            [-12.0, -6 * le, 12.0, -6 * le],
            [6 * le, 2 * le**2, -6 * le, 4 * le**2],
        ]
    )
    m = (rho_a * le / 420.0) * np.array(
        [
            [156.0, 22 * le, 54.0, -13 * le],
            [22 * le, 4 * le**2, 13 * le, -3 * le**2],
            [54.0, 13 * le, 156.0, -22 * le],
            [-13 * le, -3 * le**2, -22 * le, 4 * le**2],
        ]
    )
    return k, m


def assemble(EI: float, rho_a: float, L: float, n_elements: int) -> tuple[FloatArray, FloatArray]:
    """Global K, M of the pinned–free beam with the pinned w_0 removed.

    Returns:
        (K [N/m-ish], M [kg-ish]) of size 2*n_elements + 1; DOF order
        (theta_0, w_1, theta_1, ..., w_n, theta_n).
    """
    le = L / n_elements
    ndof = 2 * (n_elements + 1)
    K = np.zeros((ndof, ndof))
    M = np.zeros((ndof, ndof))
    ke, me = element_matrices(EI, rho_a, le)
    for e in range(n_elements):
        sl = slice(2 * e, 2 * e + 4)
        K[sl, sl] += ke
        M[sl, sl] += me
    keep = np.arange(1, ndof)  # drop w_0 (pinned)
    return K[np.ix_(keep, keep)], M[np.ix_(keep, keep)]


def hermite_row(x: float, L: float, n_elements: int) -> FloatArray:
    """Row vector N(x) with w(x) = N(x) @ u for the reduced DOF vector u.

    The Hermite-cubic interpolation inside the element holding x; a point force F at x
    has the consistent load vector N(x)^T F.
    """
    if not (0.0 <= x <= L):
        raise ValueError(f"x = {x} m is off the beam [0, {L}]")
    le = L / n_elements
    e = min(int(x / le), n_elements - 1)
    xi = (x - e * le) / le
    n = np.array(
        [
            1 - 3 * xi**2 + 2 * xi**3,
            le * (xi - 2 * xi**2 + xi**3),
            3 * xi**2 - 2 * xi**3,
            le * (-(xi**2) + xi**3),
        ]
    )
    row = np.zeros(2 * (n_elements + 1))
    row[2 * e : 2 * e + 4] = n
    return row[1:]


def uniform_load_vector(L: float, n_elements: int) -> FloatArray:
    """Consistent nodal load vector of a uniform load of 1 N/m over the whole beam (the
    integral of N(x)^T along it), reduced DOFs: (le/2, le^2/12, le/2, -le^2/12) per element.

    A load q [N/m] has the vector q times this (N on w, N m on theta).
    """
    le = L / n_elements
    f = np.zeros(2 * (n_elements + 1))
    fe = np.array([le / 2.0, le**2 / 12.0, le / 2.0, -(le**2) / 12.0])
    for e in range(n_elements):
        f[2 * e : 2 * e + 4] += fe
    return f[1:]


@dataclass(frozen=True)
class BeamModes:
    """The n lowest modes of the FEM beam.

    Attributes:
        omega: natural circular frequencies, rad/s (first = rigid rotation, 0).
        phi: mass-normalised mode shapes over the reduced DOFs, shape (ndof, n).
        K, M: the reduced FEM matrices.
        L, n_elements: geometry for evaluating shapes at any x.
    """

    omega: FloatArray
    phi: FloatArray
    K: FloatArray
    M: FloatArray
    L: float
    n_elements: int

    @property
    def frequencies_hz(self) -> FloatArray:
        """Natural frequencies, Hz."""
        return self.omega / (2 * math.pi)

    def shape_at(self, x: float) -> FloatArray:
        """Mode-shape values phi_i(x), units 1/sqrt(kg), shape (n,)."""
        return hermite_row(x, self.L, self.n_elements) @ self.phi

    def shapes_on(self, xs: FloatArray) -> FloatArray:
        """Mode shapes sampled at many positions, shape (len(xs), n)."""
        return np.array([self.shape_at(float(x)) for x in xs])


def modal_reduction(EI: float, rho_a: float, L: float, n_elements: int, n_modes: int) -> BeamModes:
    """Solve K phi = omega^2 M phi with scipy.linalg.eigh and keep the n lowest modes."""
    K, M = assemble(EI, rho_a, L, n_elements)
    lam, vec = scipy.linalg.eigh(K, M, subset_by_index=[0, n_modes - 1])
    # Mode 0 of a pinned-free beam is the rigid rotation about the hinge, lambda = 0. eigh
    # returns it only to rounding, of the order of eps * lambda_max of the whole FEM problem
    # (3.4e11 at 20 elements): -2.6e-6 to +3.4e-5 rad^2/s^2 seen, by the CPU's BLAS kernels,
    # i.e. up to 6e-3 rad/s, which a threshold relative to omega.max() would not catch.
    # Make it exact; anything but a rounding-size eigenvalue there is a bug in assemble().
    if n_modes > 1 and not abs(lam[0]) <= 1e-6 * lam[1]:
        raise ValueError(f"FEM beam: lowest eigenvalue {lam[0]:.3g} is not the rigid rotation")
    lam[0] = 0.0
    omega = np.sqrt(np.clip(lam, 0.0, None))
    tip = hermite_row(L, L, n_elements)
    signs = np.where(tip @ vec < 0, -1.0, 1.0)
    vec = vec * signs
    return BeamModes(omega=omega, phi=vec, K=K, M=M, L=L, n_elements=n_elements)


def pinned_free_roots(n: int) -> FloatArray:
    """First n positive roots beta*L of tan(bL) = tanh(bL) (pinned–free elastic modes)."""
    roots = []
    for k in range(1, n + 1):
        # Root k lies just below (k + 1/4) pi.
        guess = (k + 0.25) * math.pi
        f = lambda b: math.sin(b) * math.cosh(b) - math.cos(b) * math.sinh(b)  # noqa: E731
        roots.append(scipy.optimize.brentq(f, guess - 0.5, guess + 0.1, xtol=1e-14))
    return np.array(roots)


def analytic_frequencies(EI: float, rho_a: float, L: float, n_modes: int) -> FloatArray:
    """Pinned–free natural frequencies in Hz: 0 (rigid), then (bL)^2/(2 pi L^2) sqrt(EI/rhoA)."""
    roots = pinned_free_roots(max(n_modes - 1, 0))
    elastic = roots**2 / (2 * math.pi * L**2) * math.sqrt(EI / rho_a)
    return np.concatenate([[0.0], elastic])[:n_modes]


def analytic_mode_shape(k: int, L: float, xs: FloatArray) -> FloatArray:
    """Unnormalised analytic shape of elastic mode k (1-based), pinned at 0, free at L.

    w(x) = sin(bx) + (sin(bL)/sinh(bL)) sinh(bx), which satisfies w(0) = w''(0) = 0
    and the free-end conditions when tan(bL) = tanh(bL).
    """
    bl = pinned_free_roots(k)[-1]
    b = bl / L
    return np.sin(b * xs) + (math.sin(bl) / math.sinh(bl)) * np.sinh(b * xs)
