"""Response measures of one run: the peak table of the paper's comparisons.

Works on sampled arrays (offline results and recorded bags alike). Every peak is taken
over a stated window (default [0, 10 ms]): the hull keeps falling after the slam and
the wave mass comes back about 10 ms later.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from psmeid_ros.analysis.shock import max_abs_band
from psmeid_ros.model.pulse import first_pulse

__all__ = ["RunMeasures", "Series", "first_pulse", "measure_run", "window_mask"]

FloatArray = NDArray[np.float64]


class Series(Protocol):
    """What the measures need from a run (SimResult and bag series both provide it).

    Arrays over samples: t [s], tip_* [m, m/s, m/s^2], wave_force [N, compression],
    damper_velocity [m/s], switch_released [bool], local_error [m].
    """

    @property
    def t(self) -> FloatArray: ...
    @property
    def tip_displacement(self) -> FloatArray: ...
    @property
    def tip_velocity(self) -> FloatArray: ...
    @property
    def tip_acceleration(self) -> FloatArray: ...
    @property
    def wave_force(self) -> FloatArray: ...
    @property
    def damper_velocity(self) -> FloatArray: ...
    @property
    def switch_released(self) -> NDArray[np.bool_]: ...
    @property
    def local_error(self) -> FloatArray: ...


def window_mask(t: FloatArray, window: tuple[float, float]) -> NDArray[np.bool_]:
    """Samples with t0 <= t <= t1 (with a 1 ns allowance for float stamps)."""
    t0, t1 = window
    return (t >= t0 - 1e-9) & (t <= t1 + 1e-9)


@dataclass(frozen=True)
class RunMeasures:
    """The peak table row of one run (SI)."""

    max_abs_tip_acc_m_s2: float
    acc_ratio: float | None
    max_abs_tip_acc_band_m_s2: float | None
    acc_ratio_band: float | None
    shock_max_tip_vel_m_s: float | None
    shock_max_tip_disp_m: float | None
    max_abs_tip_vel_m_s: float
    max_abs_tip_disp_m: float
    first_pulse_peak_N: float
    first_pulse_duration_s: float
    first_pulse_onset_s: float
    release_time_s: float | None
    final_damper_velocity_m_s: float | None
    max_local_error: float

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready mapping (NaN becomes None)."""
        out: dict[str, Any] = {}
        for key, value in self.__dict__.items():
            out[key] = None if isinstance(value, float) and not math.isfinite(value) else value
        return out


def measure_run(
    run: Series,
    *,
    damper: str,
    window: tuple[float, float],
    baseline_max_acc: float | None,
    slam_free: Series | None,
    release_time: float | None = None,
    acc_bandwidth_hz: float | None = None,
    baseline_max_acc_band: float | None = None,
) -> RunMeasures:
    """Peak measures of one run.

    Args:
        run: the sampled run.
        damper: its damper type (``none`` has no damper velocity).
        window: [t0, t1] in s for every peak.
        baseline_max_acc: max |a_tip| of the no-damper run with the same parameters
            (m/s^2); acc_ratio = this run's peak / baseline (paper's definition).
        slam_free: the slam-free reference motion sampled at the same instants; shock
            velocity/displacement are peaks of (run - slam_free).
        release_time: the exact release instant, s, when known (offline runs release on
            an integration step inside a sample); otherwise the first sample flagged
            ``switch_released`` (the plant node releases on sample boundaries).
        acc_bandwidth_hz: the accelerometer chain's -3 dB corner, Hz: the band-limited
            peak (:func:`~psmeid_ros.analysis.shock.band_limited`); None: not measured.
        baseline_max_acc_band: the no-damper run's band-limited peak, m/s^2, for
            ``acc_ratio_band``.
    """
    mask = window_mask(run.t, window)
    if not mask.any():
        raise ValueError(f"no samples in the peak window {window}")
    acc = float(np.max(np.abs(run.tip_acceleration[mask])))
    ratio = acc / baseline_max_acc if baseline_max_acc else None
    acc_band = ratio_band = None
    if acc_bandwidth_hz is not None:
        acc_band = max_abs_band(run.t, run.tip_acceleration, acc_bandwidth_hz, mask)
        ratio_band = acc_band / baseline_max_acc_band if baseline_max_acc_band else None
    shock_v = shock_d = None
    if slam_free is not None:
        # the reference at each of the run's instants (a run with a gap, e.g. a repaired
        # bag missing a chunk, is matched sample by sample, not by position)
        pos = np.minimum(np.searchsorted(slam_free.t, run.t - 1e-9), slam_free.t.size - 1)
        match = np.abs(slam_free.t[pos] - run.t) <= 1e-9
        if not np.all(match[mask]):
            raise ValueError("slam-free reference is not sampled at the run's instants")
        m = mask & match
        shock_v = float(np.max(np.abs(run.tip_velocity - slam_free.tip_velocity[pos])[m]))
        shock_d = float(np.max(np.abs(run.tip_displacement - slam_free.tip_displacement[pos])[m]))
    peak, duration, onset = first_pulse(run.t, run.wave_force)
    released = np.nonzero(run.switch_released)[0]
    release = release_time
    if release is None and released.size:
        release = float(run.t[released[0]])
    last = int(np.nonzero(mask)[0][-1])
    final_v = None if damper == "none" else float(run.damper_velocity[last])
    return RunMeasures(
        max_abs_tip_acc_m_s2=acc,
        acc_ratio=ratio,
        max_abs_tip_acc_band_m_s2=acc_band,
        acc_ratio_band=ratio_band,
        shock_max_tip_vel_m_s=shock_v,
        shock_max_tip_disp_m=shock_d,
        max_abs_tip_vel_m_s=float(np.max(np.abs(run.tip_velocity[mask]))),
        max_abs_tip_disp_m=float(np.max(np.abs(run.tip_displacement[mask]))),
        first_pulse_peak_N=peak,
        first_pulse_duration_s=duration,
        first_pulse_onset_s=onset,
        release_time_s=release,
        final_damper_velocity_m_s=final_v,
        max_local_error=float(np.max(run.local_error[mask])),
    )
