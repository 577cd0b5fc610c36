"""Response measures of one run: the peak table of the paper's comparisons.

Works on sampled arrays (offline results and recorded bags alike). Every peak is taken
over a stated window (default [0, 10 ms]): the hull keeps falling after the slam and
the wave mass comes back about 10 ms later. The band-limited peak is taken on a run's step
history when it carries one (offline runs), so it does not depend on the publish rate; on
samples only where their Nyquist frequency is above everything that reaches the sampler
(:func:`band_rate_refusal`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from psmeid_ros.analysis.shock import max_abs_band
from psmeid_ros.model.pulse import first_pulse

__all__ = [
    "RunMeasures",
    "Series",
    "band_history",
    "band_rate_refusal",
    "first_pulse",
    "measure_run",
    "reaching_sampler_hz",
    "window_mask",
]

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


def _rate(t: FloatArray) -> float:
    """The sample rate of uniformly spaced instants ``t``, Hz (the first spacing)."""
    return 1.0 / float(t[1] - t[0]) if t.size > 1 else math.inf


def window_mask(t: FloatArray, window: tuple[float, float]) -> NDArray[np.bool_]:
    """Samples with t0 <= t <= t1 (with a 1 ns allowance for float stamps)."""
    t0, t1 = window
    return (t >= t0 - 1e-9) & (t <= t1 + 1e-9)


def band_history(run: Any) -> tuple[FloatArray, FloatArray] | None:
    """(t [s], tip acceleration [m/s^2]) at every integration step when the run carries
    its step history (offline runs: :class:`~psmeid_ros.model.simulate.SimResult`), else
    None (recorded runs carry only their samples)."""
    t = getattr(run, "step_t", None)
    acc = getattr(run, "step_tip_acceleration", None)
    if t is None or acc is None:
        return None
    return np.asarray(t, dtype=np.float64), np.asarray(acc, dtype=np.float64)


#: Attenuation of the sensor chain above which what lies beyond the Nyquist frequency
#: counts as not reaching the sampler, dB (1 % of the amplitude).
CHAIN_STOP_DB = 40.0


def reaching_sampler_hz(highest_mode_hz: float, chain_order: int, chain_hz: float) -> float:
    """The highest frequency that reaches the sampler, Hz: the model's highest mode, or
    with an anti-alias chain (Butterworth of ``chain_order`` at ``chain_hz``) the lower of
    that and where the chain attenuates by :data:`CHAIN_STOP_DB`."""
    if chain_order <= 0:
        return highest_mode_hz
    stop = chain_hz * (10.0 ** (CHAIN_STOP_DB / 10.0) - 1.0) ** (1.0 / (2 * chain_order))
    return min(highest_mode_hz, stop)


def band_rate_refusal(
    sample_rate_hz: float,
    highest_mode_hz: float,
    chain_order: int = 0,
    chain_hz: float = 0.0,
) -> str | None:
    """The one line refusing band-limited metrics (band peaks, SRS) from samples at
    ``sample_rate_hz`` of a model whose highest mode is ``highest_mode_hz`` behind a sensor
    chain (``chain_order`` 0: none); None when the samples represent everything that
    reaches the sampler (:func:`reaching_sampler_hz` below the Nyquist frequency).

    An ideal sampler folds each frequency above the Nyquist frequency into the band below
    it, so a low-pass applied after sampling keeps the aliases: the number would be wrong
    without a sign.
    """
    nyquist = 0.5 * sample_rate_hz
    reach = reaching_sampler_hz(highest_mode_hz, chain_order, chain_hz)
    if nyquist > reach:
        return None
    chain = (
        f", and the {chain_order}-pole {chain_hz:g} Hz anti-alias chain passes "
        f"{reach:.6g} Hz within {CHAIN_STOP_DB:g} dB"
        if chain_order > 0
        else " and no anti-alias chain is modelled (sensor_filter_order 0)"
    )
    return (
        f"band-limited metrics not computed: the samples' Nyquist frequency {nyquist:g} Hz "
        f"(sample_rate {sample_rate_hz:g} Hz) is below the model's highest mode "
        f"{highest_mode_hz:.6g} Hz{chain}, so they alias; record at a sample_rate above "
        f"{2.0 * reach:.6g} Hz (psmeid simulate computes them on the integrator's step history)"
    )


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
    highest_mode_hz: float | None = None,
    chain: tuple[int, float] = (0, 0.0),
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
        highest_mode_hz: the model's highest mode, Hz. The band-limited peak is computed
            on the run's step history when it carries one (:func:`band_history`), else on
            its samples, and then only when their Nyquist frequency is above this mode
            (:func:`band_rate_refusal`; refused: None). None: the samples are trusted.
        chain: the sensor chain in front of the sampler (order, corner Hz; order 0: none).
    """
    mask = window_mask(run.t, window)
    if not mask.any():
        raise ValueError(f"no samples in the peak window {window}")
    acc = float(np.max(np.abs(run.tip_acceleration[mask])))
    ratio = acc / baseline_max_acc if baseline_max_acc else None
    acc_band = ratio_band = None
    steps = band_history(run)
    if acc_bandwidth_hz is not None and steps is not None:
        st, sa = steps
        acc_band = max_abs_band(st, sa, acc_bandwidth_hz, window_mask(st, window))
    elif acc_bandwidth_hz is not None and (
        highest_mode_hz is None or band_rate_refusal(_rate(run.t), highest_mode_hz, *chain) is None
    ):
        acc_band = max_abs_band(run.t, run.tip_acceleration, acc_bandwidth_hz, mask)
    if acc_band is not None:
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
