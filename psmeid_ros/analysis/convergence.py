"""Convergence of every reported metric in the model's resolution (modes kept, FEM elements).

Two studies on one parameter set:

- **modes**: n_modes from 5 (the paper) up, at the finest mesh of the elements study;
- **elements**: n_elements from coarse to fine, at a fixed n_modes.

Each point runs none / PMEID / PSMEID and the slam-free motion with ``dt: auto`` (the step
follows the highest mode kept and the DP5 stability bound, both reported per point), and
measures the peak table (:mod:`psmeid_ros.analysis.peaks`). A metric *converges* at the
first resolution from which every finer point is within ``tol`` (relative) of the finest,
with at least the last three points agreeing; otherwise it *does not converge* in the range
studied.

Units: SI, as in the peak table; frequencies in Hz.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from psmeid_ros.analysis.peaks import band_history, measure_run, window_mask
from psmeid_ros.analysis.shock import ShockSpectrum, band_limited, shock_response_spectrum
from psmeid_ros.model.batch import simulate_batch
from psmeid_ros.model.beam import modal_reduction
from psmeid_ros.model.plant import fastest_dynamics
from psmeid_ros.model.simulate import SimResult
from psmeid_ros.params.physics import PlantParams

__all__ = [
    "CONVERGED_N_ELEMENTS",
    "CONVERGED_N_MODES",
    "DEFAULT_ELEMENTS",
    "DEFAULT_MODES",
    "DEFAULT_TOL",
    "ELEMENTS_STUDY_MODES",
    "METRICS",
    "STUDIED_ZETA_MAX",
    "ConvergencePoint",
    "ConvergenceStudy",
    "Verdict",
    "at_resolution",
    "bandwidth_ratios",
    "converged_at",
    "log_bandwidths",
    "model_runs",
    "raw_peak_note",
    "raw_peak_unconverged",
    "run_convergence",
    "run_point",
    "spectra",
]

#: n_modes of the modes study (5 = the paper's model).
DEFAULT_MODES: tuple[int, ...] = (5, 6, 8, 10, 12, 16, 20, 25, 30)
#: n_elements of the elements study (the modes study runs at the last).
DEFAULT_ELEMENTS: tuple[int, ...] = (16, 24, 32, 48, 64)
#: n_modes of the elements study.
ELEMENTS_STUDY_MODES = 20
#: The converged model (params/converged.yaml): every band-limited and shock measure of the
#: modes study within DEFAULT_TOL of its finest value, on a mesh within 0.12 % in frequency.
CONVERGED_N_MODES = 20
CONVERGED_N_ELEMENTS = 48
#: Relative tolerance of "converged".
DEFAULT_TOL = 0.02
DAMPERS: tuple[str, ...] = ("none", "pmeid", "psmeid")

#: Metrics studied: key of the peak table -> (label, unit scale, unit).
METRICS: dict[str, tuple[str, float, str]] = {
    "max_abs_tip_acc_m_s2": ("max abs a_tip raw", 1.0, "m/s^2"),
    "acc_ratio": ("acc ratio raw", 1.0, ""),
    "max_abs_tip_acc_band_m_s2": ("max abs a_tip band-limited", 1.0, "m/s^2"),
    "acc_ratio_band": ("acc ratio band-limited", 1.0, ""),
    "shock_max_tip_vel_m_s": ("shock velocity", 1e3, "mm/s"),
    "shock_max_tip_disp_m": ("shock displacement", 1e6, "um"),
    "first_pulse_peak_N": ("first pulse peak", 1.0, "N"),
    "final_damper_velocity_m_s": ("damper velocity at the window's end", 1.0, "m/s"),
}


@dataclass(frozen=True)
class ConvergencePoint:
    """One resolution of one study.

    Attributes:
        study: ``modes`` or ``elements``.
        n_modes, n_elements: the resolution.
        highest_mode_hz: frequency of the highest mode kept, Hz.
        dt_s: the DP5 step used (``dt: auto``), s.
        h_stab_s: the DP5 stability bound of this model, s.
        omega_max_rad_s: fastest oscillation of any contact configuration, rad/s.
        runs: damper -> peak table row (:class:`~psmeid_ros.analysis.peaks.RunMeasures`).
        wall_s: wall time of the point's four runs, s.
    """

    study: str
    n_modes: int
    n_elements: int
    highest_mode_hz: float
    dt_s: float
    h_stab_s: float
    omega_max_rad_s: float
    runs: Mapping[str, Mapping[str, Any]]
    wall_s: float

    def value(self, damper: str, metric: str) -> float | None:
        """One metric of one damper (None where it does not apply)."""
        v = self.runs[damper].get(metric)
        return None if v is None else float(v)


@dataclass(frozen=True)
class Verdict:
    """Where one metric of one damper converges in one study.

    Attributes:
        study, damper, metric: what was studied.
        resolutions: the study's axis (n_modes or n_elements).
        values: the metric at each resolution (None where it does not apply).
        converged_at: the first resolution from which all finer ones are within ``tol`` of
            the finest; None: does not converge in the range studied.
        tol: relative tolerance.
        finest: the value at the finest resolution.
    """

    study: str
    damper: str
    metric: str
    resolutions: tuple[int, ...]
    values: tuple[float | None, ...]
    converged_at: int | None
    tol: float
    finest: float | None

    @property
    def text(self) -> str:
        """``converges from N`` or ``does not converge``."""
        if self.finest is None:
            return "n/a"
        if self.converged_at is None:
            return f"does not converge (to {self.tol:.0%}) up to {self.resolutions[-1]}"
        return f"converges from {self.converged_at} (to {self.tol:.0%})"

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {
            "study": self.study,
            "damper": self.damper,
            "metric": self.metric,
            "resolutions": list(self.resolutions),
            "values": list(self.values),
            "converged_at": self.converged_at,
            "converged": self.converged_at is not None,
            "tol": self.tol,
            "finest": self.finest,
            "verdict": self.text,
        }


def converged_at(
    resolutions: Sequence[int], values: Sequence[float | None], tol: float
) -> int | None:
    """First resolution from which every value is within ``tol`` of the finest, with at
    least the last three agreeing (two neighbours may agree by chance while the sequence
    still drifts); None when there is no such resolution."""
    if len(values) < 3 or values[-1] is None:
        return None
    ref = float(values[-1])
    scale = abs(ref) if ref != 0.0 else 1.0
    first: int | None = None
    for r, v in zip(resolutions[:-1], values[:-1], strict=True):
        if v is not None and abs(float(v) - ref) <= tol * scale:
            if first is None:
                first = r
        else:
            first = None
    if first is not None and first > resolutions[-3]:
        return None
    return first


@dataclass(frozen=True)
class ConvergenceStudy:
    """Both studies, their verdicts and the base parameters."""

    base: PlantParams
    tol: float
    points: tuple[ConvergencePoint, ...]

    def study(self, name: str) -> tuple[ConvergencePoint, ...]:
        """The points of one study, coarse to fine."""
        return tuple(p for p in self.points if p.study == name)

    def verdicts(self) -> list[Verdict]:
        """One verdict per study, damper and metric."""
        out = []
        for name, axis in (("modes", "n_modes"), ("elements", "n_elements")):
            pts = self.study(name)
            if not pts:
                continue
            res = tuple(int(getattr(p, axis)) for p in pts)
            for damper in DAMPERS:
                for metric in METRICS:
                    vals = tuple(p.value(damper, metric) for p in pts)
                    out.append(
                        Verdict(
                            name,
                            damper,
                            metric,
                            res,
                            vals,
                            converged_at(res, vals, self.tol),
                            self.tol,
                            vals[-1],
                        )
                    )
        return out

    def verdict(self, study: str, damper: str, metric: str) -> Verdict:
        """One verdict."""
        for v in self.verdicts():
            if (v.study, v.damper, v.metric) == (study, damper, metric):
                return v
        raise KeyError((study, damper, metric))

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready: points, verdicts, tolerance, the base's band and window."""
        return {
            "tol": self.tol,
            "acc_bandwidth_hz": self.base.acc_bandwidth_hz,
            "peak_window_s": list(self.base.peak_window),
            "points": [dataclasses.asdict(p) for p in self.points],
            "verdicts": [v.as_dict() for v in self.verdicts()],
        }

    def csv_rows(self) -> list[dict[str, Any]]:
        """One row per point and damper (SI columns)."""
        rows = []
        for p in self.points:
            for damper in DAMPERS:
                row: dict[str, Any] = {
                    "study": p.study,
                    "n_modes": p.n_modes,
                    "n_elements": p.n_elements,
                    "highest_mode_hz": p.highest_mode_hz,
                    "dt_s": p.dt_s,
                    "h_stab_s": p.h_stab_s,
                    "damper": damper,
                }
                for metric in METRICS:
                    row[metric] = p.value(damper, metric)
                rows.append(row)
        return rows


def at_resolution(base: PlantParams, n_modes: int, n_elements: int) -> PlantParams:
    """``base`` at another resolution, with ``dt: auto`` (validated as any --set)."""
    return PlantParams.from_mapping(
        {"n_modes": n_modes, "n_elements": n_elements, "dt": "auto"},
        source="convergence study",
        base=base,
    )


def model_runs(params: PlantParams) -> tuple[dict[str, SimResult], SimResult]:
    """none / PMEID / PSMEID runs and the slam-free motion of one parameter set (batched)."""
    specs = [dataclasses.replace(params, damper=d) for d in DAMPERS]
    free_spec = dataclasses.replace(params, damper="none", F_w=None)
    results = simulate_batch([*specs, free_spec], wave_contact=[True] * 3 + [False])
    return dict(zip(DAMPERS, results[:3], strict=True)), results[3]


def run_point(study: str, params: PlantParams) -> ConvergencePoint:
    """The peak table of none / PMEID / PSMEID at one resolution."""
    t0 = time.perf_counter()
    runs, free = model_runs(params)
    modes = modal_reduction(
        params.EI, params.rho * params.area, params.L, params.n_elements, params.n_modes
    )
    h_stab, omega_max = fastest_dynamics(params)
    base = measure_run(
        runs["none"],
        damper="none",
        window=params.peak_window,
        baseline_max_acc=None,
        slam_free=None,
        acc_bandwidth_hz=params.acc_bandwidth_hz,
    )
    table = {}
    for d, r in runs.items():
        m = measure_run(
            r,
            damper=d,
            window=params.peak_window,
            baseline_max_acc=base.max_abs_tip_acc_m_s2,
            slam_free=free,
            release_time=r.release_time,
            acc_bandwidth_hz=params.acc_bandwidth_hz,
            baseline_max_acc_band=base.max_abs_tip_acc_band_m_s2,
        )
        table[d] = m.as_dict()
    return ConvergencePoint(
        study=study,
        n_modes=params.n_modes,
        n_elements=params.n_elements,
        highest_mode_hz=float(modes.frequencies_hz[-1]),
        dt_s=params.dt,
        h_stab_s=h_stab,
        omega_max_rad_s=omega_max,
        runs=table,
        wall_s=time.perf_counter() - t0,
    )


def run_convergence(
    base: PlantParams,
    modes: Iterable[int] = DEFAULT_MODES,
    elements: Iterable[int] = DEFAULT_ELEMENTS,
    *,
    elements_study_modes: int = ELEMENTS_STUDY_MODES,
    tol: float = DEFAULT_TOL,
    progress: Callable[[Iterable[Any]], Iterable[Any]] | None = None,
) -> ConvergenceStudy:
    """Both studies on ``base`` (its n_modes and n_elements are replaced).

    Args:
        base: the parameter set (damper type ignored: all three run).
        modes: n_modes of the modes study, at ``max(elements)`` elements.
        elements: n_elements of the elements study, at ``elements_study_modes`` modes.
        tol: relative tolerance of "converged".
        progress: wraps the iterable of points (e.g. ``tqdm``).

    Raises:
        ParameterError: a resolution the model cannot take (n_modes > 2 n_elements + 1).
    """
    els = sorted(set(elements))
    mds = sorted(set(modes))
    plan: list[tuple[str, PlantParams]] = [
        *(("modes", at_resolution(base, n, els[-1])) for n in mds),
        *(("elements", at_resolution(base, elements_study_modes, e)) for e in els),
    ]
    it: Iterable[tuple[str, PlantParams]] = plan if progress is None else progress(plan)
    points = tuple(run_point(study, p) for study, p in it)
    return ConvergenceStudy(base=base, tol=tol, points=points)


def bandwidth_ratios(
    params: PlantParams,
    bandwidths_hz: Sequence[float],
    runs: Mapping[str, SimResult],
    free: SimResult,
) -> dict[str, list[float]]:
    """Band-limited acceleration ratios (damper / none) against the accelerometer bandwidth.

    Args:
        params: the parameter set of ``runs`` (its peak window is used).
        bandwidths_hz: the -3 dB corners, Hz.
        runs: its none / PMEID / PSMEID runs and ``free`` its slam-free motion
            (:func:`model_runs`).

    Returns:
        ``bandwidth_hz``; ``pmeid``, ``psmeid``: ratios of the band-limited tip acceleration
        (what the accelerometer reads); ``pmeid_shock``, ``psmeid_shock``: ratios of the
        band-limited *shock* acceleration (run minus slam-free, as shock velocity);
        ``a0_m_s2``: the tip acceleration at t = 0 (one value), where the filter starts.
    """
    t, free_acc = _steps(free)
    mask = window_mask(t, params.peak_window)

    def peak(acc: NDArray[np.float64], f: float) -> float:
        return float(np.max(np.abs(band_limited(t, acc, f)[mask])))

    out: dict[str, list[float]] = {"bandwidth_hz": [float(f) for f in bandwidths_hz]}
    acc = {d: _steps(r)[1] for d, r in runs.items()}
    shock = {d: a - free_acc for d, a in acc.items()}
    base = [peak(acc["none"], f) for f in bandwidths_hz]
    base_shock = [peak(shock["none"], f) for f in bandwidths_hz]
    for d in ("pmeid", "psmeid"):
        out[d] = [peak(acc[d], f) / b for f, b in zip(bandwidths_hz, base, strict=True)]
        out[f"{d}_shock"] = [
            peak(shock[d], f) / b for f, b in zip(bandwidths_hz, base_shock, strict=True)
        ]
    out["a0_m_s2"] = [float(runs["none"].tip_acceleration[0])]
    return out


def spectra(
    params: PlantParams,
    runs: Mapping[str, SimResult],
    free: SimResult,
    f_hz: NDArray[np.float64] | None = None,
) -> dict[str, ShockSpectrum]:
    """SRS (maximax absolute acceleration, zeta 0.05) and pseudo-velocity of the tip's
    shock acceleration (run minus slam-free ``free``) for each of ``runs``, over the peak
    window, on their step histories, at ``f_hz`` (default: 10 Hz-10 kHz, 1/12 octave)."""
    t, free_acc = _steps(free)
    mask = window_mask(t, params.peak_window)
    out = {}
    for d, r in runs.items():
        shock = _steps(r)[1] - free_acc
        out[d] = shock_response_spectrum(t, shock, f_hz, mask=mask)
    return out


def _steps(run: SimResult) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The run's tip acceleration on its step history (t [s], m/s^2): band-limited
    measures and the SRS are computed there, independent of the publish rate."""
    return band_history(run) or (run.t, run.tip_acceleration)


def log_bandwidths(f_lo: float = 100.0, f_hi: float = 20_000.0, n: int = 40) -> list[float]:
    """Log-spaced accelerometer bandwidths, Hz."""
    return [float(f) for f in np.geomspace(f_lo, f_hi, n)]


#: The studies behind the raw-peak note covered uniform modal damping ratios up to this
#: (0, 0.02, 0.05; docs/physics.md): none of them converges the raw peak up to 30 modes.
STUDIED_ZETA_MAX = 0.05


def raw_peak_unconverged(params: PlantParams) -> bool:
    """True when this model is one the convergence study shows with an unconverged raw peak
    tip acceleration: every elastic mode kept damped at most ``STUDIED_ZETA_MAX`` (a
    heavier-damped model was not studied and gets no note)."""
    modes = modal_reduction(
        params.EI, params.rho * params.area, params.L, params.n_elements, params.n_modes
    )
    zetas = params.modal_damping_ratios([float(w) for w in modes.omega if w > 0.0])
    return not zetas or max(zetas) <= STUDIED_ZETA_MAX


def raw_peak_note(params: PlantParams) -> str | None:
    """The one line ``simulate``, ``run`` and ``compare`` print beside a raw peak from a
    model the study shows unconverged; None otherwise."""
    if not raw_peak_unconverged(params):
        return None
    return (
        f"psmeid: note: max|a_tip| and acc ratio (raw) do not converge in the number of "
        f"modes (this model: {params.n_modes}): no converged value, they grow with the "
        "resolution (the full FEM: a ratio of about 2 and more); the band-limited columns "
        f"({params.acc_bandwidth_hz:g} Hz) do: docs/physics.md, 'Convergence'"
    )
