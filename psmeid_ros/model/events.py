"""Contact-event location: one DP5 step cut at the contact changes inside it.

Within a contact configuration the plant is affine, so a DP5 step of any length is a
polynomial in the augmented generator applied to the augmented state
(:func:`~psmeid_ros.model.maps.step_polynomials`), and so is every contact gap along it.
:func:`located_step` finds the first instant a gap takes the wrong sign on that
polynomial, cuts the step there, flips the contact and integrates the rest in the new
configuration. Used by the single-run :class:`~psmeid_ros.model.stepper.Stepper` and by
:mod:`psmeid_ros.model.batch` when ``locate_contacts`` is on; ``contact.c``
(:class:`~psmeid_ros.model.native.FallbackKernel`) takes the same decisions in C.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from psmeid_ros.model.dp5 import N_STAGES
from psmeid_ros.model.maps import E_POLY, G_POLY, GAP_MARGIN

__all__ = ["EVENT_GRID", "MAX_EVENTS", "ROUNDING", "located_step"]

FloatArray = NDArray[np.float64]

#: Sub-intervals scanned for the first gap crossing inside a step (then Newton's method
#: inside the bracket found).
EVENT_GRID = 16
#: Contact switches one step may locate before it gives up (a sliding contact).
MAX_EVENTS = 4
#: A gap-derivative coefficient within this many ulps of the size of its terms is 0.
ROUNDING = 64 * float(np.finfo(float).eps)

_GRID = np.linspace(0.0, 1.0, EVENT_GRID + 1)[1:]


def _first_root(cs: list[float], lo: float, hi: float) -> float:
    """The root of the polynomial ``cs`` (highest power first) in [lo, hi], where it is
    >= 0 at lo and < 0 at hi: Newton's method kept inside the shrinking bracket."""
    x = 0.5 * (lo + hi)
    for _ in range(60):
        v = dv = 0.0
        for ck in cs:  # Horner on Python floats (value and derivative)
            dv = dv * x + v
            v = v * x + ck
        if v < 0.0:
            hi = x
        else:
            lo = x
        nx = x - v / dv if dv != 0.0 else 0.5 * (lo + hi)
        if not lo < nx < hi:
            nx = 0.5 * (lo + hi)
        if abs(nx - x) <= 1e-15 or hi - lo <= 1e-15:
            return nx
        x = nx
    return x


def located_step(
    y: FloatArray,
    h: float,
    generator: Callable[[bool, bool], FloatArray],
    Ga: FloatArray,
    has_damper: bool,
    D: FloatArray,
) -> tuple[FloatArray, float] | None:
    """One step of length h with the contact changes inside it located (event location).

    Within a contact configuration the plant is affine, so a DP5 step of any length tau is
    the polynomial ``sum_k g_k (tau Aa)^k`` applied to the augmented state, and so is every
    gap along it: the first tau at which a gap takes the wrong sign is found on that
    polynomial (a scan on ``EVENT_GRID`` points, then Newton's method inside the bracket,
    to ~1e-15 h), the step is cut there, the contact
    flipped, and the rest of the step integrated in the new configuration. Each piece is an
    exact DP5 step of its affine system (no discontinuity inside), so the O(h) error of
    stepping across a contact change goes away. At a zero gap the configuration follows
    the sign of the gap's first non-vanishing derivative.

    Args:
        y: augmented state [s; 1; f] at the start.
        h: step, s.
        generator: (wave, damper) -> augmented generator Aa of that configuration.
        Ga: augmented gap rows (2, size + 2).
        has_damper: whether the damper gap exists.
        D: (tip displacement, x, y, z) rows (4, size), for the error estimate.

    Returns:
        (augmented state after h, max-abs error estimate summed over the pieces), or None
        when more than ``MAX_EVENTS`` switches would be needed (a sliding contact; the
        caller falls back to the stage-by-stage step).
    """
    ncheck = 2 if has_damper else 1
    gw, gd = Ga.dot(y).tolist()
    cfg = [gw <= 0.0, has_damper and gd <= 0.0]
    left = h
    err = np.zeros(D.shape[0])
    grid = _GRID
    for _ in range(MAX_EVENTS + 1):
        Aa = generator(cfg[0], cfg[1])
        powers = [y]
        for _k in range(N_STAGES - 1):
            powers.append(Aa.dot(powers[-1]))
        Pw = np.array(powers)  # (7, size + 2): Aa^k y
        taus = G_POLY * left ** np.arange(N_STAGES)
        coef = (Ga[:ncheck] @ Pw.T) * taus  # gap(u * left)
        # each coefficient's rounding: a sum of terms as large as |Ga| @ |Aa^k y|
        noise = ROUNDING * (np.abs(Ga[:ncheck]) @ np.abs(Pw).T) * np.abs(taus)
        sign = np.where(cfg[:ncheck], -1.0, 1.0)[:, None]
        coef = sign * coef  # positive while the configuration holds
        cut, which = 1.0, -1
        for i in range(ncheck):
            c = coef[i]
            if abs(c[0]) <= GAP_MARGIN:
                # at a zero gap: the first derivative that is not rounding decides (at
                # t = 0 the damper gap and its rate are both 0 in exact arithmetic)
                nz = np.nonzero(np.abs(c[1:]) > noise[i, 1:])[0]
                if nz.size and c[1 + nz[0]] < 0.0:
                    cut, which = 0.0, i
                    break
                c = c.copy()
                c[0] = 0.0
            vals = np.polyval(c[::-1], grid)
            bad = np.nonzero(vals < -GAP_MARGIN)[0]
            if bad.size:
                hi = float(grid[bad[0]])
                lo = float(grid[bad[0] - 1]) if bad[0] > 0 else 0.0
                hi = _first_root(c[::-1].tolist(), lo, hi)
                if hi < cut:
                    cut, which = hi, i
        tau = cut * left
        tp = tau ** np.arange(N_STAGES)
        y = (G_POLY * tp) @ Pw
        y[-2] = 1.0
        err += np.abs(D @ ((E_POLY * tp) @ Pw)[: D.shape[1]])
        left -= tau
        if which < 0 or left <= 0.0:
            return y, float(err.max())
        cfg[which] = not cfg[which]
    return None
