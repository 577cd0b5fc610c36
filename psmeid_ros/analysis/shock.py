"""Shock measures of a sampled acceleration: the accelerometer chain's band and the SRS.

Two measures that converge with the model's resolution where the raw peak tip
acceleration does not (docs/physics.md, "Convergence in the number of modes"):

- :func:`band_limited`: the signal an accelerometer chain with a stated bandwidth would
  record: a causal 4th-order Butterworth low-pass (the -3 dB corner at ``bandwidth_hz``),
  run forward only (a real anti-alias filter cannot look ahead), started in its steady
  state at the first sample's value (the sensor was on before the slam).
- :func:`shock_response_spectrum`: the maximax absolute-acceleration shock response
  spectrum (SRS) and the pseudo-velocity spectrum (PVSS = omega times the peak relative
  displacement) of single-degree-of-freedom oscillators on the signal as base
  acceleration, computed with the ramp-invariant discretisation of each oscillator
  (Smallwood 1981: the input is taken as piecewise linear between samples, which is the
  first-order-hold equivalent of ``scipy.signal.cont2discrete(method="foh")``).

Units: time in s, acceleration in m/s^2, frequency in Hz, pseudo-velocity in m/s.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

# scipy.signal is imported where it is used: it costs ~0.5 s, and every tool imports this
# module through the peak table.

__all__ = [
    "BUTTERWORTH_ORDER",
    "SRS_ZETA",
    "ShockSpectrum",
    "band_limited",
    "butterworth_sos",
    "max_abs_band",
    "sdof_coefficients",
    "shock_response_spectrum",
    "srs_frequencies",
]

FloatArray = NDArray[np.float64]

#: Order of the accelerometer chain's low-pass (4th-order Butterworth: -80 dB/decade).
BUTTERWORTH_ORDER = 4
#: Damping ratio of the SRS oscillators (naval shock practice: 5 %).
SRS_ZETA = 0.05


def _rate(t: FloatArray) -> float:
    if t.size < 2:
        raise ValueError("a band-limited signal needs at least two samples")
    dt = float(t[1] - t[0])
    if not dt > 0.0:
        raise ValueError(f"sample times must increase, got a step of {dt:g} s")
    return 1.0 / dt


def butterworth_sos(bandwidth_hz: float, sample_rate_hz: float) -> FloatArray:
    """Second-order sections of the 4th-order Butterworth low-pass (bilinear, pre-warped).

    Raises:
        ValueError: the corner is not below the Nyquist frequency.
    """
    from scipy import signal

    nyquist = sample_rate_hz / 2.0
    if not 0.0 < bandwidth_hz < nyquist:
        raise ValueError(
            f"acc_bandwidth_hz = {bandwidth_hz:g} Hz must be in (0, {nyquist:g}) Hz, "
            f"below the Nyquist frequency of the {sample_rate_hz:g} Hz samples"
        )
    sos: FloatArray = signal.butter(
        BUTTERWORTH_ORDER, bandwidth_hz, btype="low", fs=sample_rate_hz, output="sos"
    )
    return sos


def band_limited(t: FloatArray, acc: FloatArray, bandwidth_hz: float) -> FloatArray:
    """``acc`` through the accelerometer chain's causal low-pass, m/s^2.

    Args:
        t: uniformly spaced sample times, s.
        acc: acceleration at those instants, m/s^2.
        bandwidth_hz: the -3 dB corner, Hz (below half the sample rate).
    """
    from scipy import signal

    sos = butterworth_sos(bandwidth_hz, _rate(t))
    zi = signal.sosfilt_zi(sos) * float(acc[0])
    out, _ = signal.sosfilt(sos, acc, zi=zi)
    return np.asarray(out, dtype=np.float64)


def max_abs_band(
    t: FloatArray, acc: FloatArray, bandwidth_hz: float, mask: NDArray[np.bool_]
) -> float:
    """Peak of |band-limited acc| over the samples in ``mask``, m/s^2 (the filter runs
    over the whole history from its first sample)."""
    return float(np.max(np.abs(band_limited(t, acc, bandwidth_hz)[mask])))


def srs_frequencies(f_lo: float = 10.0, f_hi: float = 10_000.0, per_octave: int = 12) -> FloatArray:
    """Log-spaced natural frequencies from f_lo to f_hi inclusive, Hz, about ``per_octave``
    per octave (the nearest whole number of equal steps)."""
    n = max(2, round(per_octave * math.log2(f_hi / f_lo)) + 1)
    return np.asarray(np.geomspace(f_lo, f_hi, n), dtype=np.float64)


def sdof_coefficients(
    f_n: float, zeta: float, dt: float, response: str = "absolute_acceleration"
) -> tuple[FloatArray, FloatArray]:
    """See :func:`_sdof_coefficients` (cached; copies returned)."""
    b, a = _sdof_coefficients(float(f_n), float(zeta), float(dt), response)
    return np.array(b), np.array(a)


@functools.lru_cache(maxsize=4096)
def _sdof_coefficients(
    f_n: float, zeta: float, dt: float, response: str
) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Ramp-invariant (first-order-hold) digital filter (b, a) of one SDOF oscillator.

    Base acceleration a(t) in; out: the absolute acceleration of the mass
    (``absolute_acceleration``: H(s) = (2 zeta w s + w^2) / (s^2 + 2 zeta w s + w^2)) or
    its displacement relative to the base (``relative_displacement``: H(s) =
    -1 / (s^2 + 2 zeta w s + w^2), m per m/s^2).
    """
    from scipy import signal

    w = 2.0 * math.pi * f_n
    den = [1.0, 2.0 * zeta * w, w * w]
    if response == "absolute_acceleration":
        num = [2.0 * zeta * w, w * w]
    elif response == "relative_displacement":
        num = [-1.0]
    else:
        raise ValueError(f"unknown SDOF response {response!r}")
    bd, ad, _ = signal.cont2discrete((num, den), dt, method="foh")
    b = np.asarray(bd, dtype=np.float64).ravel()
    a = np.asarray(ad, dtype=np.float64).ravel()
    return tuple((b / a[0]).tolist()), tuple((a / a[0]).tolist())


def _sdof_response(b: FloatArray, a: FloatArray, x: FloatArray) -> FloatArray:
    from scipy import signal

    return np.asarray(signal.lfilter(b, a, x), dtype=np.float64)


@dataclass(frozen=True)
class ShockSpectrum:
    """SRS of one acceleration history.

    Attributes:
        f_hz: oscillator natural frequencies, Hz.
        zeta: their damping ratio.
        max_abs_acc_m_s2: maximax absolute acceleration (peak over positive and negative
            and over the whole record), m/s^2.
        pseudo_velocity_m_s: 2 pi f times the maximax relative displacement, m/s.
    """

    f_hz: FloatArray
    zeta: float
    max_abs_acc_m_s2: FloatArray
    pseudo_velocity_m_s: FloatArray


def shock_response_spectrum(
    t: FloatArray,
    acc: FloatArray,
    f_hz: FloatArray | None = None,
    zeta: float = SRS_ZETA,
    mask: NDArray[np.bool_] | None = None,
) -> ShockSpectrum:
    """Maximax SRS and pseudo-velocity of ``acc`` (base acceleration, m/s^2) at ``f_hz``.

    The oscillators start at rest, so ``acc`` should be a transient that starts at 0: the
    suite passes the shock acceleration (the tip's minus the slam-free motion's, as for
    shock velocity and displacement). The peaks are over the samples in ``mask``
    (default: all). An oscillator is sampled at the record's instants, so near
    f = rate/10 a peak between samples may be missed by up to 1 - cos(pi/10) = 5 %.
    """
    rate = _rate(t)
    dt = 1.0 / rate
    freqs = srs_frequencies() if f_hz is None else np.asarray(f_hz, dtype=np.float64)
    if np.any(freqs <= 0.0) or np.any(freqs >= rate / 2.0):
        raise ValueError(f"SRS frequencies must be in (0, {rate / 2:g}) Hz")
    sel = np.ones(acc.size, dtype=bool) if mask is None else mask
    srs = np.empty(freqs.size)
    pv = np.empty(freqs.size)
    for i, f in enumerate(freqs):
        b, a = sdof_coefficients(float(f), zeta, dt, "absolute_acceleration")
        srs[i] = np.max(np.abs(_sdof_response(b, a, acc)[sel]))
        w = 2.0 * math.pi * float(f)
        b, a = sdof_coefficients(float(f), zeta, dt, "relative_displacement")
        rel = _sdof_response(b, a, acc)
        pv[i] = w * float(np.max(np.abs(rel[sel])))
    return ShockSpectrum(freqs, zeta, srs, pv)
