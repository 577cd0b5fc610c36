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
    "DENSE_MAX_ELEMENTS",
    "BeamModes",
    "analytic_frequencies",
    "assemble",
    "hermite_row",
    "modal_reduction",
    "pinned_free_roots",
    "rigid_rotation",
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


#: Meshes up to this many elements are solved as one dense problem (scipy.linalg.eigh):
#: there the rounding of the rigid mode's zero eigenvalue, about eps * lambda_max, stays far
#: below the first elastic eigenvalue (lambda_max grows as n_elements**4: 3.4e11 rad^2/s^2
#: at 20 elements, 3.4e15 at 200, when the rounding, 0.7 rad^2/s^2, is no longer told
#: from rigid with a relative bound of 1e-6 * lambda_1 = 0.14).
DENSE_MAX_ELEMENTS = 50


def rigid_rotation(L: float, n_elements: int) -> FloatArray:
    """The rigid rotation about the hinge over the reduced DOFs: w(x) = x, theta = 1 (one
    rad of rotation; exact in the Hermite-cubic basis, so K @ r = 0 to rounding)."""
    xs = np.linspace(0.0, L, n_elements + 1)
    u = np.empty(2 * (n_elements + 1))
    u[0::2] = xs
    u[1::2] = 1.0
    return u[1:]


def modal_reduction(EI: float, rho_a: float, L: float, n_elements: int, n_modes: int) -> BeamModes:
    """The n lowest modes of K phi = omega^2 M phi, mode 0 the rigid rotation (exact zero).

    Up to :data:`DENSE_MAX_ELEMENTS` elements: scipy.linalg.eigh of the whole problem,
    whose lowest eigenvalue must be the rigid mode to rounding. Finer meshes: the rigid
    mode is taken exactly (:func:`rigid_rotation`, mass-normalised) and the elastic ones
    from a shift-invert Lanczos solve (scipy.sparse.linalg.eigsh, sigma = -lambda_1 of the
    analytic beam, so K - sigma M is positive definite and the lowest modes converge
    first, to a relative accuracy that does not depend on lambda_max: frequencies within
    2e-5 of the analytic ones at 2,000 elements); when more than half of the DOFs are asked
    for, from a dense solve on the subspace M-orthogonal to the rigid mode.
    """
    K, M = assemble(EI, rho_a, L, n_elements)
    ndof = K.shape[0]
    n_modes = min(n_modes, ndof)
    if n_elements <= DENSE_MAX_ELEMENTS:
        lam, vec = scipy.linalg.eigh(K, M, subset_by_index=[0, n_modes - 1])
        # eigh returns the rigid mode's zero only to rounding, of the order of
        # eps * lambda_max (3.4e11 at 20 elements): -2.6e-6 to +3.4e-5 rad^2/s^2 seen, by
        # the CPU's BLAS kernels. Make it exact; anything but a rounding-size eigenvalue
        # there is a bug in assemble().
        if n_modes > 1 and not abs(lam[0]) <= 1e-6 * lam[1]:
            raise ValueError(f"FEM beam: lowest eigenvalue {lam[0]:.3g} is not the rigid rotation")
        lam[0] = 0.0
    else:
        lam, vec = _elastic_modes(K, M, EI, rho_a, L, n_elements, n_modes)
    omega = np.sqrt(np.clip(lam, 0.0, None))
    tip = hermite_row(L, L, n_elements)
    signs = np.where(tip @ vec < 0, -1.0, 1.0)
    vec = vec * signs
    return BeamModes(omega=omega, phi=vec, K=K, M=M, L=L, n_elements=n_elements)


def _elastic_modes(
    K: FloatArray, M: FloatArray, EI: float, rho_a: float, L: float, n_elements: int, n: int
) -> tuple[FloatArray, FloatArray]:
    """(eigenvalues, M-normalised vectors) of the n lowest modes of a fine mesh: the exact
    rigid rotation, then n - 1 elastic modes M-orthogonal to it."""
    import scipy.sparse
    import scipy.sparse.linalg

    ndof = K.shape[0]
    r = rigid_rotation(L, n_elements)
    r = r / math.sqrt(float(r @ M @ r))
    if n == 1:
        return np.zeros(1), r[:, None]
    lam1 = float(pinned_free_roots(1)[0]) ** 4 * EI / (rho_a * L**4)
    if n <= ndof // 2:
        lam, vec = scipy.sparse.linalg.eigsh(
            scipy.sparse.csc_matrix(K),
            k=n,
            M=scipy.sparse.csc_matrix(M),
            sigma=-lam1,
            which="LM",
        )
        order = np.argsort(lam)
        lam, vec = lam[order], vec[:, order]
        if not abs(lam[0]) <= 1e-3 * lam[1]:
            raise ValueError(f"FEM beam: lowest eigenvalue {lam[0]:.3g} is not the rigid rotation")
        vec = vec[:, 1:] - np.outer(r, r @ M @ vec[:, 1:])  # M-orthogonal to the exact r
        vec = vec / np.sqrt(np.einsum("ij,ij->j", vec, M @ vec))
        return np.concatenate([[0.0], lam[1:]]), np.column_stack([r, vec])
    # most of the spectrum: dense, on the complement of r (no rounding-size zero in it)
    E = np.eye(ndof)[:, 1:]  # every DOF but theta_0, where r is 1 / its norm
    T = E - np.outer(r, r @ M @ E)
    Kr, Mr = T.T @ K @ T, T.T @ M @ T
    lam_e, z = scipy.linalg.eigh(0.5 * (Kr + Kr.T), 0.5 * (Mr + Mr.T), subset_by_index=[0, n - 2])
    return np.concatenate([[0.0], lam_e]), np.column_stack([r, T @ z])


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
