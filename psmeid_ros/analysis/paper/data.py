"""The paper's modal anchors and response numbers: Table 2, Fig. 4 (FRF), Fig. 5 (mode
shapes), Fig. 7 (contact forces, damper velocity) and the Fig. 8 spectra.

Conventions (also stated in the report):
- Fig. 4 is the *receptance* (tip displacement per unit force at the wave point, m/N) of the
  5-mode modal model, with a modal damping ratio ``frf_zeta`` on the elastic modes for
  plotting only (the simulations use the parameters' modal damping); the accelerance
  -w^2 H is given too.
- Fig. 8 spectra are one-sided amplitude spectra 2|X(f)|/N of the *shock response* (run
  minus slam-free motion) over the peak window, rectangular window (no taper: the slam is
  at t = 0), zero-padded for a smooth curve; the resolution is 1/(window length).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from psmeid_ros.analysis.peaks import window_mask
from psmeid_ros.analysis.sweep import RunSeries
from psmeid_ros.model.beam import (
    BeamModes,
    analytic_frequencies,
    analytic_mode_shape,
    modal_reduction,
)
from psmeid_ros.model.pulse import first_pulse
from psmeid_ros.params.physics import PlantParams

__all__ = [
    "PAPER",
    "PHYSICS_FREQUENCIES_HZ",
    "FRFData",
    "Fig7Numbers",
    "ModeShapes",
    "Spectrum",
    "Table2",
    "amplitude_spectrum",
    "band_energy_fraction",
    "fig7_numbers",
    "frf",
    "local_maxima",
    "mode_shapes",
    "table2",
]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

#: Numbers the paper publishes (Table 2, Fig. 7 text).
PAPER: dict[str, Any] = {
    "frequencies_hz": (0.0, 59.5, 192.8, 402.3, 688.0),
    "T_w_s": 2.8e-3,
    "release_time_s": 0.28e-3,
    "final_damper_velocity_m_s": 2.4,
}
#: The analytic pinned-free frequencies for Table 1 (docs/physics.md), Hz.
PHYSICS_FREQUENCIES_HZ: tuple[float, ...] = (0.0, 59.498, 192.811, 402.286, 687.932)

#: Table 2 always lists the paper's five modes (rigid + 4 elastic).
_TABLE_MODES = 5


def _modes(params: PlantParams, n_modes: int | None = None) -> BeamModes:
    return modal_reduction(
        params.EI, params.rho * params.area, params.L, params.n_elements, n_modes or params.n_modes
    )


# ------------------------------------------------------------------- Table 2
@dataclass(frozen=True)
class Table2:
    """Natural frequencies, Hz: FEM (n_elements Hermite elements), analytic, paper."""

    fem_hz: FloatArray
    analytic_hz: FloatArray
    paper_hz: tuple[float, ...]
    n_elements: int


def table2(params: PlantParams) -> Table2:
    """FEM and analytic pinned–free frequencies of the beam of ``params`` (5 modes)."""
    modes = _modes(params, _TABLE_MODES)
    analytic = analytic_frequencies(params.EI, params.rho * params.area, params.L, _TABLE_MODES)
    return Table2(
        fem_hz=modes.frequencies_hz,
        analytic_hz=analytic,
        paper_hz=PAPER["frequencies_hz"],
        n_elements=params.n_elements,
    )


# ----------------------------------------------------------------------- FRF
@dataclass(frozen=True)
class FRFData:
    """Frequency response of the modal model, force at ``x_force`` -> response at ``x_response``.

    Attributes:
        f_hz: frequencies, Hz (0 excluded: the rigid mode's receptance is infinite there).
        receptance: H(f), tip displacement per force, m/N (complex).
        accelerance: -(2 pi f)^2 H(f), m/s^2 per N (complex).
        zeta: modal damping ratio of the elastic modes used for the plot.
        x_force, x_response: positions along the beam, m.
        peaks_hz: local maxima of |H| (the elastic resonances).
        modal_frequencies_hz: the modes summed.
    """

    f_hz: FloatArray
    receptance: ComplexArray
    accelerance: ComplexArray
    zeta: float
    x_force: float
    x_response: float
    peaks_hz: FloatArray
    modal_frequencies_hz: FloatArray


def local_maxima(x: FloatArray, y: FloatArray) -> FloatArray:
    """x at the interior strict local maxima of y."""
    inner = (y[1:-1] > y[:-2]) & (y[1:-1] > y[2:])
    return x[1:-1][inner]


def frf(
    params: PlantParams,
    *,
    zeta: float = 0.01,
    f_max_hz: float = 1000.0,
    df_hz: float = 0.25,
    x_force: float | None = None,
    x_response: float | None = None,
    modes: BeamModes | None = None,
) -> FRFData:
    """Receptance H = sum_i phi_i(x_r) phi_i(x_f) / (w_i^2 - w^2 + 2i z_i w_i w) of the modes.

    The rigid mode (w_0 = 0) is undamped; the elastic modes get ``zeta``.

    Args:
        params: beam parameters (``n_modes`` modes are summed).
        zeta: modal damping ratio for the plot.
        f_max_hz, df_hz: frequency grid df, 2 df, ..., f_max.
        x_force: force position, m (default: the wave point x_w, the centre).
        x_response: response position, m (default: the tip, L).
        modes: precomputed modes (default: from params).
    """
    modes = modes or _modes(params)
    xf = params.x_w_eff if x_force is None else x_force
    xr = params.L if x_response is None else x_response
    f = np.arange(1, round(f_max_hz / df_hz) + 1, dtype=np.float64) * df_hz
    w = 2 * math.pi * f
    wi = modes.omega
    zi = np.where(wi > 0.0, zeta, 0.0)
    num = modes.shape_at(xr) * modes.shape_at(xf)
    den = wi[None, :] ** 2 - w[:, None] ** 2 + 2j * zi[None, :] * wi[None, :] * w[:, None]
    H = (num[None, :] / den).sum(axis=1)
    return FRFData(
        f_hz=f,
        receptance=H,
        accelerance=-(w**2) * H,
        zeta=zeta,
        x_force=xf,
        x_response=xr,
        peaks_hz=local_maxima(f, np.abs(H)),
        modal_frequencies_hz=modes.frequencies_hz,
    )


# ---------------------------------------------------------------- mode shapes
@dataclass(frozen=True)
class ModeShapes:
    """Mode shapes on a grid, each scaled to max |w| = 1 with the tip value >= 0.

    Attributes:
        x_m: positions along the beam, m.
        fem: FEM shapes, shape (len(x_m), n_modes); column 0 is the rigid rotation.
        analytic: analytic shapes, same layout (rigid: x/L).
        frequencies_hz: FEM frequencies of the columns.
    """

    x_m: FloatArray
    fem: FloatArray
    analytic: FloatArray
    frequencies_hz: FloatArray


def _unit(col: FloatArray) -> FloatArray:
    scale = col[np.argmax(np.abs(col))]
    sign = 1.0 if col[-1] >= 0 else -1.0
    return sign * col / abs(scale)


def mode_shapes(params: PlantParams, n_points: int = 121) -> ModeShapes:
    """The rigid mode and the four lowest elastic modes, FEM and analytic."""
    modes = _modes(params, _TABLE_MODES)
    xs = np.linspace(0.0, params.L, n_points)
    fem = modes.shapes_on(xs)
    fem = np.column_stack([_unit(fem[:, i]) for i in range(fem.shape[1])])
    ana = [xs / params.L]
    ana += [_unit(analytic_mode_shape(k, params.L, xs)) for k in range(1, _TABLE_MODES)]
    return ModeShapes(
        x_m=xs, fem=fem, analytic=np.column_stack(ana), frequencies_hz=modes.frequencies_hz
    )


# ------------------------------------------------------------------- spectra
@dataclass(frozen=True)
class Spectrum:
    """One-sided amplitude spectrum: a sinusoid A sin(2 pi f t) on a bin shows as A at f."""

    f_hz: FloatArray
    amplitude: FloatArray


def amplitude_spectrum(t: FloatArray, x: FloatArray, *, pad_factor: int = 1) -> Spectrum:
    """One-sided amplitude spectrum 2|X_k|/N (DC and Nyquist not doubled), rectangular window.

    Args:
        t: uniform sample times, s.
        x: signal.
        pad_factor: zero-pad to pad_factor * N points (interpolates; resolution stays 1/(N dt)).
    """
    n = x.size
    if n < 2:
        raise ValueError("need at least two samples")
    dt = float(t[1] - t[0])
    m = n * max(1, pad_factor)
    X = np.fft.rfft(x, m)
    amp = np.abs(X) * 2.0 / n
    amp[0] /= 2.0
    if m % 2 == 0:
        amp[-1] /= 2.0
    return Spectrum(f_hz=np.asarray(np.fft.rfftfreq(m, dt), dtype=np.float64), amplitude=amp)


def band_energy_fraction(spec: Spectrum, f_lo: float, f_hi: float = math.inf) -> float:
    """Share of sum(amplitude^2) in f_lo <= f < f_hi (use an unpadded spectrum)."""
    a2 = spec.amplitude**2
    total = float(a2.sum())
    if total == 0.0:
        return 0.0
    band = (spec.f_hz >= f_lo) & (spec.f_hz < f_hi)
    return float(a2[band].sum()) / total


# --------------------------------------------------------------------- Fig. 7
@dataclass(frozen=True)
class Fig7Numbers:
    """Contact forces and damper velocity of one PSMEID run (SI).

    Attributes:
        T_w_s, release_nominal_s: T_w and release_delay_factor * T_w.
        release_time_s: the integration step at which the switch opened.
        wave_pulse_peak_N, wave_pulse_duration_s: first wave pulse of this run.
        none_pulse_peak_N, none_pulse_duration_s: the same without damper.
        F_w_N: v0 sqrt(k_cw m_w), the heavy-hull half-sine amplitude.
        damper_contact_start_s, damper_contact_end_s: the damper pushes on the hull
            (compression > 0) between these instants after the release.
        damper_force_peak_N: its maximum.
        final_damper_velocity_m_s: v_d at the end of the peak window.
        mean_damper_velocity_m_s: mean v_d from the end of the damper contact to the window end
            (m_d still oscillates on k_ps against m_c after it leaves the hull).
        damper_velocity_range_m_s: (min, max) of v_d over that interval.
        apparent_hull_mass_kg: m_eff with pi / sqrt(k_cw (1/m_w + 1/m_eff)) = none pulse duration.
        rigid_hull_mass_kg: rigid rotation only, I_hinge / x_w^2 = m_beam L^2 / (3 x_w^2).
        reduced_mass_peak_N: v0 sqrt(k_cw mu), mu = m_w m_eff / (m_w + m_eff): the peak that
            the apparent mass predicts (an independent check of the none pulse's peak).
    """

    T_w_s: float
    release_nominal_s: float
    release_time_s: float | None
    wave_pulse_peak_N: float
    wave_pulse_duration_s: float
    none_pulse_peak_N: float
    none_pulse_duration_s: float
    F_w_N: float
    damper_contact_start_s: float | None
    damper_contact_end_s: float | None
    damper_force_peak_N: float
    final_damper_velocity_m_s: float
    mean_damper_velocity_m_s: float
    damper_velocity_range_m_s: tuple[float, float]
    apparent_hull_mass_kg: float
    rigid_hull_mass_kg: float
    reduced_mass_peak_N: float


def fig7_numbers(params: PlantParams, psmeid: RunSeries, none: RunSeries) -> Fig7Numbers:
    """The anchors of Fig. 7 from a PSMEID run and the no-damper run of the same parameters."""
    mask = window_mask(psmeid.t, params.peak_window)
    peak, duration, _ = first_pulse(psmeid.t, psmeid.wave_force)
    npeak, nduration, _ = first_pulse(none.t, none.wave_force)
    rel = psmeid.release_time if psmeid.release_time is not None else 0.0
    after = mask & (psmeid.t >= rel)
    pushing = np.nonzero(after & (psmeid.damper_force > 0.0))[0]
    start = end = None
    if pushing.size:
        i0 = int(pushing[0])
        off = np.nonzero(psmeid.damper_force[i0:] <= 0.0)[0]
        start = float(psmeid.t[i0])
        end = float(psmeid.t[i0 + int(off[0])]) if off.size else None
    last = int(np.nonzero(mask)[0][-1])
    tail = mask & (psmeid.t >= (end if end is not None else psmeid.t[last]))
    v_tail = psmeid.damper_velocity[tail]
    ratio = (0.5 * params.T_w / nduration) ** 2 - 1.0 if nduration > 0 else math.nan
    m_eff = params.m_w / ratio if ratio > 0 else math.inf
    mu = params.m_w if math.isinf(m_eff) else params.m_w * m_eff / (params.m_w + m_eff)
    return Fig7Numbers(
        T_w_s=params.T_w,
        release_nominal_s=params.release_time,
        release_time_s=psmeid.release_time,
        wave_pulse_peak_N=peak,
        wave_pulse_duration_s=duration,
        none_pulse_peak_N=npeak,
        none_pulse_duration_s=nduration,
        F_w_N=params.F_w_formula,
        damper_contact_start_s=start,
        damper_contact_end_s=end,
        damper_force_peak_N=float(np.max(psmeid.damper_force[mask])),
        final_damper_velocity_m_s=float(psmeid.damper_velocity[last]),
        mean_damper_velocity_m_s=float(np.mean(v_tail)),
        damper_velocity_range_m_s=(float(np.min(v_tail)), float(np.max(v_tail))),
        apparent_hull_mass_kg=m_eff,
        rigid_hull_mass_kg=params.m_beam * params.L**2 / (3.0 * params.x_w_eff**2),
        reduced_mass_peak_N=params.v0 * math.sqrt(params.k_cw * mu),
    )
