"""Contact pulses of a sampled compression signal (pure; used by the model and analysis).

The model needs the first wave pulse's peak to resolve ``F_w = 'measured'``; the analysis
reports the same measure. One function for both, here, below :mod:`psmeid_ros.analysis`.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

__all__ = ["first_pulse"]

FloatArray = NDArray[np.float64]


def first_pulse(t: FloatArray, force: FloatArray) -> tuple[float, float, float]:
    """Peak, duration and onset of the first contact pulse of a compression signal.

    The pulse is the first run of samples with force > 0. Its ends are refined by linear
    extrapolation of the neighbouring samples to the zero crossing (a contact force
    is clipped at 0 when the gap opens, so the inside slope is used at both ends).

    Returns:
        (peak [N], duration [s], onset [s]); (0, 0, nan) when there is no pulse.
    """
    pos = np.nonzero(force > 0.0)[0]
    if pos.size == 0:
        return 0.0, 0.0, math.nan
    i0 = int(pos[0])
    gaps = np.nonzero(force[i0:] <= 0.0)[0]
    i1 = i0 + (int(gaps[0]) - 1 if gaps.size else force.size - 1 - i0)
    peak = float(force[i0 : i1 + 1].max())
    dt = float(t[1] - t[0]) if t.size > 1 else 0.0

    def crossing(i: int, j: int) -> float:
        # zero crossing of the line through (t_i, f_i), (t_j, f_j), clipped to one step.
        fi, fj = float(force[i]), float(force[j])
        if fj == fi:
            return float(t[i])
        tz = float(t[i]) - fi * (float(t[j]) - float(t[i])) / (fj - fi)
        return min(max(tz, float(t[i]) - dt), float(t[i]) + dt)

    start = crossing(i0, i0 + 1) if i0 + 1 <= i1 else float(t[i0])
    end = crossing(i1, i1 - 1) if i1 - 1 >= i0 else float(t[i1])
    if i0 > 0:
        start = max(start, float(t[i0 - 1]))
    return peak, end - start, start
