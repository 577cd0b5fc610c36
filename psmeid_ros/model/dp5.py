"""Fixed-step Dormand–Prince 5(4): the tableau as data and one pure step function.

The tableau is Hairer–Nørsett–Wanner's (the same as scipy's RK45). The paper prints
the k6 row with -46732/5247; the correct coefficient is +46732/5247 (docs/physics.md).
"""

from __future__ import annotations

from collections.abc import Callable
from fractions import Fraction as Fr

import numpy as np
from numpy.typing import NDArray

__all__ = ["B4", "N_STAGES", "A", "B", "C", "E", "dp5_step", "stability_function"]

FloatArray = NDArray[np.float64]

N_STAGES = 7

#: Stage coefficients a_ij (row i = stage i), exact rationals.
A_EXACT: tuple[tuple[Fr, ...], ...] = (
    (),
    (Fr(1, 5),),
    (Fr(3, 40), Fr(9, 40)),
    (Fr(44, 45), Fr(-56, 15), Fr(32, 9)),
    (Fr(19372, 6561), Fr(-25360, 2187), Fr(64448, 6561), Fr(-212, 729)),
    (Fr(9017, 3168), Fr(-355, 33), Fr(46732, 5247), Fr(49, 176), Fr(-5103, 18656)),
    (Fr(35, 384), Fr(0), Fr(500, 1113), Fr(125, 192), Fr(-2187, 6784), Fr(11, 84)),
)
#: 5th-order weights (= last row of A: first same as last).
B_EXACT = (Fr(35, 384), Fr(0), Fr(500, 1113), Fr(125, 192), Fr(-2187, 6784), Fr(11, 84), Fr(0))
#: Embedded 4th-order weights.
B4_EXACT = (
    Fr(5179, 57600),
    Fr(0),
    Fr(7571, 16695),
    Fr(393, 640),
    Fr(-92097, 339200),
    Fr(187, 2100),
    Fr(1, 40),
)
C_EXACT = (Fr(0), Fr(1, 5), Fr(3, 10), Fr(4, 5), Fr(8, 9), Fr(1), Fr(1))

A = np.zeros((N_STAGES, N_STAGES))
for _i, _row in enumerate(A_EXACT):
    A[_i, : len(_row)] = [float(v) for v in _row]
B = np.array([float(v) for v in B_EXACT])
B4 = np.array([float(v) for v in B4_EXACT])
#: Error weights: local error estimate = h * sum_j E_j k_j (5th minus 4th order).
E = np.array([float(b5 - b4) for b5, b4 in zip(B_EXACT, B4_EXACT, strict=True)])
C = np.array([float(v) for v in C_EXACT])


def dp5_step(
    fun: Callable[[float, FloatArray], FloatArray],
    t: float,
    y: FloatArray,
    h: float,
    K: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """One plain stage-by-stage DP5 step.

    Args:
        fun: right-hand side f(t, y).
        t: time at the start of the step, s.
        y: state at t.
        h: step, s.
        K: optional preallocated stage array of shape (7, len(y)).

    Returns:
        (y_new, error_estimate, K): the 5th-order solution, its embedded local-error
        estimate h*sum(E_j k_j) (same units as y), and the stage derivatives.
        K[6] is f(t + h, y_new) (first same as last).
    """
    if K is None:
        K = np.empty((N_STAGES, y.shape[0]))
    K[0] = fun(t, y)
    for s in range(1, N_STAGES):
        dy = h * (A[s, :s] @ K[:s])
        K[s] = fun(t + C[s] * h, y + dy)
    y_new = y + h * (B[:6] @ K[:6])
    err = h * (E @ K)
    return y_new, err, K


def stability_function(z: complex | NDArray[np.complex128]) -> complex | NDArray[np.complex128]:
    """R(z) = 1 + z b^T (I - zA)^-1 1 evaluated as the polynomial of the explicit tableau."""
    # For an explicit 7-stage FSAL tableau R is the degree-6 polynomial
    # sum_k z^k b^T A^(k-1) 1; compute its coefficients from the data.
    coeffs = [1.0]
    v = np.ones(N_STAGES)
    for _ in range(6):
        coeffs.append(float(B @ v))
        v = A @ v
    return sum(c * z**k for k, c in enumerate(coeffs))
