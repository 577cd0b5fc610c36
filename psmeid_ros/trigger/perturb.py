"""Seeded perturbations of a recorded sample stream, the way real sensors and buses spoil one.

Pure numpy (no ROS, no I/O). A stream is two 1-D arrays of one length: ``ticks`` (sample
indices k, unsigned integers; time = k * sample period) and ``values`` (the detector signal in
its unit: N for ``wave_force``, m/s^2 for ``tip_acceleration``). Every function here takes
``(ticks, values, *, seed=0, **parameters)``, never modifies its inputs, and returns a new
``(ticks, values)`` pair as ``(uint64, float64)`` arrays. The same seed gives the same result;
functions that draw nothing accept ``seed`` only for the uniform signature.

Scale-dependent defaults (noise sigma, clip level, full scale, bias) are stated relative to
``peak = max |finite value|`` of the stream given (1.0 when it has none), so the registry's
defaults suit any signal; pass absolute values to override.

Use::

    from psmeid_ros.trigger.perturb import PERTURBATIONS, apply
    ticks2, values2 = PERTURBATIONS["noise"](ticks, values, seed=3)
    ticks3, values3 = apply("quantize", ticks, values, bits=10)

:data:`PERTURBATIONS` maps a name to its function (defaults in the signature);
:data:`DESCRIPTIONS` gives a one-line description per name.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from psmeid_ros.errors import ParameterError

__all__ = [
    "DESCRIPTIONS",
    "PERTURBATIONS",
    "Stream",
    "apply",
    "bias",
    "drop_samples",
    "duplicate_samples",
    "gaussian_noise",
    "nan_burst",
    "peak",
    "quantize",
    "saturate",
    "stuck",
    "swap_out_of_order",
]

Ticks = NDArray[np.uint64]
Values = NDArray[np.float64]
#: (ticks, values) of a stream.
Stream = tuple[Ticks, Values]


def _stream(ticks: ArrayLike, values: ArrayLike) -> Stream:
    """Validated copies of a stream: uint64 ticks, float64 values, same 1-D shape."""
    t = np.asarray(ticks)
    v = np.asarray(values, dtype=np.float64)
    if t.ndim != 1 or t.shape != v.shape:
        raise ParameterError("ticks/values", (t.shape, v.shape), "two 1-D arrays of one length")
    if t.size and not np.issubdtype(t.dtype, np.integer):
        raise ParameterError("ticks", t.dtype, "an integer array")
    if t.size and np.issubdtype(t.dtype, np.signedinteger) and int(t.min()) < 0:
        raise ParameterError("ticks", int(t.min()), "ticks >= 0")
    return t.astype(np.uint64, copy=True), v.copy()


def peak(values: ArrayLike) -> float:
    """max |finite value| of a signal, or 1.0 when it has no nonzero finite value."""
    v = np.asarray(values, dtype=np.float64)
    finite = np.abs(v[np.isfinite(v)])
    top = float(finite.max()) if finite.size else 0.0
    return top if top > 0.0 else 1.0


def _fraction(key: str, value: float) -> float:
    if not (isinstance(value, (int, float)) and 0.0 <= value <= 1.0):
        raise ParameterError(key, value, "a number in [0, 1]")
    return float(value)


def _finite(key: str, value: float, *, lo: float = -math.inf) -> float:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= lo):
        raise ParameterError(key, value, f"a finite number >= {lo:g}")
    return float(value)


def _index(key: str, value: int, n: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise ParameterError(key, value, "an integer sample index >= 0")
    return min(int(value), n)


def _start_index(key: str, start: int | None, within: float, n: int, seed: int) -> int:
    """``start`` checked, or drawn with the seed uniformly from the first ``within`` of n."""
    if start is not None:
        return _index(key, start, n)
    span = max(int(_fraction("within", within) * n), 1)
    return int(np.random.default_rng(seed).integers(0, span))


def gaussian_noise(
    ticks: ArrayLike, values: ArrayLike, *, seed: int = 0, sigma: float | None = None
) -> Stream:
    """Add white Gaussian noise N(0, sigma^2) to every value (NaN/inf stay what they are).

    Args:
        sigma: standard deviation in the signal's unit; default 2 % of :func:`peak`.
    """
    t, v = _stream(ticks, values)
    s = 0.02 * peak(v) if sigma is None else _finite("sigma", sigma, lo=0.0)
    rng = np.random.default_rng(seed)
    return t, v + rng.normal(0.0, s, size=v.size)


def drop_samples(
    ticks: ArrayLike, values: ArrayLike, *, seed: int = 0, fraction: float = 0.05
) -> Stream:
    """Lose samples (bus drops): each is removed independently with probability ``fraction``.

    The ticks of the kept samples are unchanged, so a drop is a gap in the tick sequence.
    """
    t, v = _stream(ticks, values)
    rng = np.random.default_rng(seed)
    keep = rng.random(t.size) >= _fraction("fraction", fraction)
    return t[keep], v[keep]


def duplicate_samples(
    ticks: ArrayLike, values: ArrayLike, *, seed: int = 0, fraction: float = 0.05
) -> Stream:
    """Deliver samples twice (retransmission): each is repeated, same tick and value, right
    after itself with probability ``fraction``."""
    t, v = _stream(ticks, values)
    rng = np.random.default_rng(seed)
    reps = np.where(rng.random(t.size) < _fraction("fraction", fraction), 2, 1)
    return np.repeat(t, reps), np.repeat(v, reps)


def swap_out_of_order(
    ticks: ArrayLike, values: ArrayLike, *, seed: int = 0, fraction: float = 0.01
) -> Stream:
    """Reorder neighbours (out-of-order delivery): swap pairs (i, i + 1), each i chosen with
    probability ``fraction``; chosen pairs never overlap (scanned from the start)."""
    t, v = _stream(ticks, values)
    rng = np.random.default_rng(seed)
    chosen = np.flatnonzero(rng.random(max(t.size - 1, 0)) < _fraction("fraction", fraction))
    last = -2
    for i in chosen.tolist():
        if i > last + 1:
            t[[i, i + 1]] = t[[i + 1, i]]
            v[[i, i + 1]] = v[[i + 1, i]]
            last = i
    return t, v


def saturate(
    ticks: ArrayLike,
    values: ArrayLike,
    *,
    seed: int = 0,
    low: float | None = None,
    high: float | None = None,
) -> Stream:
    """Clip to the sensor's range [low, high] (NaN passes through, +-inf clip to the ends).

    Args:
        low: lower limit; default ``-high``.
        high: upper limit; default 60 % of :func:`peak` (so a slam's peak is clipped).
    """
    del seed
    t, v = _stream(ticks, values)
    hi = 0.6 * peak(v) if high is None else _finite("high", high)
    lo = -hi if low is None else _finite("low", low)
    if not lo < hi:
        raise ParameterError("low", lo, f"a number below high = {hi:g}")
    return t, np.clip(v, lo, hi)


def quantize(
    ticks: ArrayLike,
    values: ArrayLike,
    *,
    seed: int = 0,
    bits: int = 10,
    full_scale: float | None = None,
) -> Stream:
    """Quantise like a ``bits``-bit two's-complement ADC over [-full_scale, +full_scale).

    LSB = 2 full_scale / 2**bits; value -> LSB * clip(round(value / LSB), -2**(bits-1),
    2**(bits-1) - 1), round half to even. Out-of-range values and +-inf take the end codes;
    NaN passes through.

    Args:
        bits: converter resolution, 1..32.
        full_scale: half the input range; default :func:`peak` (the peak maps to full scale).
    """
    del seed
    if isinstance(bits, bool) or not isinstance(bits, int) or not 1 <= bits <= 32:
        raise ParameterError("bits", bits, "an integer in [1, 32]")
    t, v = _stream(ticks, values)
    fs = peak(v) if full_scale is None else _finite("full_scale", full_scale, lo=0.0)
    if fs <= 0.0:
        raise ParameterError("full_scale", full_scale, "a finite number > 0")
    lsb = 2.0 * fs / 2.0**bits
    with np.errstate(invalid="ignore", over="ignore"):
        code = np.clip(np.round(v / lsb), -(2.0 ** (bits - 1)), 2.0 ** (bits - 1) - 1.0)
    return t, code * lsb


def nan_burst(
    ticks: ArrayLike,
    values: ArrayLike,
    *,
    seed: int = 0,
    length: int = 3,
    start: int | None = None,
    within: float = 0.03,
) -> Stream:
    """Replace ``length`` consecutive values by NaN (a sensor/bus error burst).

    Args:
        length: burst length in samples (>= 0).
        start: first sample index of the burst; default drawn with the seed uniformly from
            the first ``within`` of the stream.
        within: fraction of the stream the default start is drawn from. 0.03 is, for a run
            recorded from first contact at the paper's defaults (1001 samples), the time
            between contact and the release (0.1 T_w = 28 samples), where a fault matters.
    """
    t, v = _stream(ticks, values)
    n_burst = _index("length", length, t.size)
    i0 = _start_index("start", start, within, t.size, seed)
    v[i0 : i0 + n_burst] = np.nan
    return t, v


def stuck(
    ticks: ArrayLike,
    values: ArrayLike,
    *,
    seed: int = 0,
    start: int | None = None,
    within: float = 0.03,
) -> Stream:
    """Freeze the sensor: from sample ``start`` on every value equals the value at ``start``.

    Args:
        start: sample index; default drawn with the seed uniformly from the first ``within``
            of the stream (see :func:`nan_burst`).
        within: fraction of the stream the default start is drawn from.
    """
    t, v = _stream(ticks, values)
    i0 = _start_index("start", start, within, t.size, seed)
    if i0 < v.size:
        v[i0:] = v[i0]
    return t, v


def bias(
    ticks: ArrayLike, values: ArrayLike, *, seed: int = 0, offset: float | None = None
) -> Stream:
    """Add a constant offset (calibration/zero error).

    Args:
        offset: in the signal's unit; default +5 % of :func:`peak`.
    """
    del seed
    t, v = _stream(ticks, values)
    off = 0.05 * peak(v) if offset is None else _finite("offset", offset)
    return t, v + off


#: name -> perturbation; call as PERTURBATIONS[name](ticks, values, seed=..., **overrides).
PERTURBATIONS: dict[str, Callable[..., Stream]] = {
    "noise": gaussian_noise,
    "drop": drop_samples,
    "duplicate": duplicate_samples,
    "swap": swap_out_of_order,
    "saturate": saturate,
    "quantize": quantize,
    "nan_burst": nan_burst,
    "stuck": stuck,
    "bias": bias,
}

#: name -> one line for listings (e.g. the offline trigger-test report).
DESCRIPTIONS: dict[str, str] = {
    "noise": "additive white Gaussian noise, sigma 2 % of peak",
    "drop": "5 % of samples lost (gaps in ticks)",
    "duplicate": "5 % of samples delivered twice",
    "swap": "1 % of neighbour pairs swapped (out of order)",
    "saturate": "clipped at +-60 % of peak",
    "quantize": "10-bit ADC over +-peak",
    "nan_burst": "3 consecutive NaN values in the first 3 % (contact to release)",
    "stuck": "value frozen from a sample in the first 3 %",
    "bias": "constant offset of +5 % of peak",
}


def apply(
    name: str, ticks: ArrayLike, values: ArrayLike, *, seed: int = 0, **overrides: Any
) -> Stream:
    """Apply the registered perturbation ``name`` (ParameterError for an unknown name)."""
    if name not in PERTURBATIONS:
        raise ParameterError("perturbation", name, "one of " + ", ".join(PERTURBATIONS))
    return PERTURBATIONS[name](ticks, values, seed=seed, **overrides)
