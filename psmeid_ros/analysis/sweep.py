"""Design sweeps: the acceleration ratio and peak measures over one parameter.

A sweep varies one :class:`~psmeid_ros.params.physics.PlantParams` key over a list of values
for one or more damper types. Every point is compared with a no-damper run of the *same*
parameters (the paper's acceleration ratio, max |a_tip| with damper / without) and with the
slam-free motion (shock velocity and displacement), all over the point's ``peak_window``.

The work is split into independent runs (:class:`RunSpec`), each one call of
:func:`evaluate_run`. Runs that are provably the same simulation are made once: a no-damper
run does not depend on the damper's parameters (mass, position, spring, switch), a PMEID run
not on the switch (``x_ps``, ``F_w``, ``release_delay_factor``); :func:`canonical_params`
maps a parameter set to that shared representative (tests check the claim bit for bit).

Runs go through a *runner*, ``Callable[[Sequence[RunSpec]], list[RunSeries]]``. The default,
:func:`run_specs`, maps :func:`evaluate_run` over local processes
(:class:`concurrent.futures.ProcessPoolExecutor`, one worker per core) with a tqdm progress
bar on a terminal once the work takes longer than a second; any
:class:`concurrent.futures.Executor` can be passed instead. A batched integrator plugs in as
another runner with the same signature.

No matplotlib here; :mod:`psmeid_ros.analysis.figures` draws the results.
"""

from __future__ import annotations

import concurrent.futures
import csv
import dataclasses
import functools
import io
import math
import os
import sys
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from psmeid_ros.analysis.peaks import band_history, measure_run, window_mask
from psmeid_ros.analysis.shock import max_abs_band
from psmeid_ros.errors import ParameterError, PsmeidError
from psmeid_ros.interfaces.messages import SampleSeries
from psmeid_ros.model.beam import BeamModes, modal_reduction
from psmeid_ros.model.simulate import SimResult, simulate, slam_free
from psmeid_ros.params.physics import PlantParams
from psmeid_ros.params.table import (
    DAMPER_ONLY,
    DAMPER_TYPES,
    NOT_SWEPT,
    PHYSICS_SPECS,
    STABILITY_NEUTRAL,
    SWITCH_ONLY,
    tagged,
)

__all__ = [
    "SWEEP_COLUMNS",
    "Crossing",
    "RunSeries",
    "RunSpec",
    "Runner",
    "RunsLostError",
    "Sweep",
    "SweepIncompleteError",
    "SweepResult",
    "beneficial_intervals",
    "canonical_params",
    "evaluate_run",
    "latest_beneficial",
    "run_specs",
    "run_sweep",
    "run_sweeps",
    "sweepable_parameters",
]

FloatArray = NDArray[np.float64]

#: Parameters the no-damper run ignores (the damper hardware, its place and its switch).
DAMPER_ONLY_KEYS: tuple[str, ...] = tagged(DAMPER_ONLY)
#: Parameters a PMEID run ignores (it has the spring but no pre-strain and no switch).
SWITCH_ONLY_KEYS: tuple[str, ...] = tagged(SWITCH_ONLY)
#: Parameters that do not enter the linearised system matrices, so cannot change the DP5
#: stability bound (a sweep over them skips the per-point stability check).
STABILITY_NEUTRAL_KEYS: frozenset[str] = frozenset(tagged(STABILITY_NEUTRAL))
#: Keys a sweep cannot vary (the damper type is the sweep's other axis).
_NOT_SWEEPABLE = frozenset(tagged(NOT_SWEPT))

#: Columns of a sweep CSV, in order (SI units in the names).
SWEEP_COLUMNS: tuple[str, ...] = (
    "param",
    "value",
    "damper",
    "acc_ratio",
    "max_abs_tip_acc_m_s2",
    "baseline_max_abs_tip_acc_m_s2",
    "acc_ratio_band",
    "max_abs_tip_acc_band_m_s2",
    "baseline_max_abs_tip_acc_band_m_s2",
    "acc_bandwidth_hz",
    "max_abs_tip_vel_m_s",
    "max_abs_tip_disp_m",
    "shock_max_tip_vel_m_s",
    "shock_max_tip_disp_m",
    "first_pulse_peak_N",
    "first_pulse_duration_s",
    "release_time_s",
    "final_damper_velocity_m_s",
    "max_local_error",
    "m_d_kg",
    "mass_ratio",
    "k_ps_N_per_m",
    "x_ps_m",
    "x_d_m",
    "x_w_m",
    "release_delay_factor",
    "T_w_s",
    "peak_window_t0_s",
    "peak_window_t1_s",
)


def sweepable_parameters() -> tuple[str, ...]:
    """Names :func:`run_sweep` accepts (every PlantParams key except ``damper``)."""
    return tuple(k for k in PHYSICS_SPECS if k not in _NOT_SWEEPABLE)


# --------------------------------------------------------------------------- runs
@dataclass(frozen=True)
class RunSpec:
    """One simulation to make.

    Attributes:
        params: validated parameters (the damper type is ``params.damper``).
        wave_contact: False gives the slam-free reference motion (no wave, no damper).
        check_stability: also check ``params.dt`` against the DP5 stability bound first
            (costly, so a sweep asks for it once per point).
    """

    params: PlantParams
    wave_contact: bool = True
    check_stability: bool = False


@dataclass
class RunSeries(SampleSeries):
    """The sampled signals of one run (SI: the sample series of :class:`SimResult` without
    the state history) and its release instant ``release_time``, s (None: never).

    Satisfies :class:`psmeid_ros.analysis.peaks.Series`.
    """

    release_time: float | None
    step_t: NDArray[np.float64] | None = None
    step_tip_acceleration: NDArray[np.float64] | None = None

    @classmethod
    def from_result(cls, result: SimResult) -> RunSeries:
        """Drop the state history of a :class:`SimResult` (its step history of the tip
        acceleration stays: the band-limited measures are computed on it)."""
        return cls(
            **{name: getattr(result, name) for name in result.SERIES},
            release_time=result.release_time,
            step_t=result.step_t,
            step_tip_acceleration=result.step_tip_acceleration,
        )


#: Evaluates many runs; returns their series in the order of the specs.
Runner = Callable[[Sequence[RunSpec]], list[RunSeries]]


@functools.lru_cache(maxsize=16)
def _beam_modes(EI: float, rho_a: float, L: float, n_elements: int, n_modes: int) -> BeamModes:
    return modal_reduction(EI, rho_a, L, n_elements, n_modes)


def evaluate_run(spec: RunSpec) -> RunSeries:
    """Make one run with the core's :func:`simulate` (the per-run unit of every sweep).

    Raises:
        PsmeidError: the step is beyond the stability bound (when asked to check). A plain
            PsmeidError carrying the ParameterError's message, so it crosses processes.
    """
    p = spec.params
    if spec.check_stability:
        try:
            p.validate(check_stability=True)
        except PsmeidError as exc:
            raise PsmeidError(str(exc)) from None
    modes = _beam_modes(p.EI, p.rho * p.area, p.L, p.n_elements, p.n_modes)
    result = simulate(p, modes=modes) if spec.wave_contact else slam_free(p, modes)
    return RunSeries.from_result(result)


def _progress_wanted(progress: bool | None) -> bool:
    if progress is not None:
        return progress
    return sys.stderr.isatty()


def run_specs(
    specs: Sequence[RunSpec],
    *,
    workers: int | None = None,
    executor: concurrent.futures.Executor | None = None,
    progress: bool | None = None,
    evaluate: Callable[[RunSpec], RunSeries] = evaluate_run,
    desc: str = "runs",
) -> list[RunSeries]:
    """Evaluate runs in parallel on local processes (the default runner).

    Args:
        specs: the runs.
        workers: processes; None = one per core (``os.cpu_count()``), 1 = in this process.
        executor: use this executor instead of a new process pool (not shut down here).
        progress: tqdm bar on stderr; None = only when stderr is a terminal. The bar shows
            once the work has taken more than 1 s.
        evaluate: the per-run function (must be picklable for processes).
        desc: label of the progress bar.

    Returns:
        The series in the order of ``specs``.
    """
    from tqdm import tqdm

    n = len(specs)
    bar = functools.partial(
        tqdm, total=n, desc=desc, unit="run", delay=1.0, disable=not _progress_wanted(progress)
    )
    if n == 0:
        return []
    if workers is None:
        workers = os.cpu_count() or 1
    workers = max(1, min(workers, n))
    if executor is None and workers == 1:
        out = []
        with bar() as pbar:
            for spec in specs:
                out.append(evaluate(spec))
                pbar.update(1)
        return out
    own = executor is None
    pool = executor or concurrent.futures.ProcessPoolExecutor(max_workers=workers)
    try:
        futures = {pool.submit(evaluate, spec): i for i, spec in enumerate(specs)}
        results: list[RunSeries | None] = [None] * n
        with bar() as pbar:
            for fut in concurrent.futures.as_completed(futures):
                results[futures[fut]] = fut.result()
                pbar.update(1)
    except BaseException:
        if own:
            pool.shutdown(wait=True, cancel_futures=True)
        raise
    if own:
        pool.shutdown(wait=True)
    return [r for r in results if r is not None]


# ------------------------------------------------------------------ canonical runs
_DEFAULTS = PlantParams()


def canonical_params(params: PlantParams) -> PlantParams:
    """The representative of every parameter set that gives the same run as ``params``.

    ``none``: the damper's keys (:data:`DAMPER_ONLY_KEYS`) reset to the defaults; ``pmeid``:
    the switch keys (:data:`SWITCH_ONLY_KEYS`); ``psmeid`` unchanged.
    """
    if params.damper == "none":
        keys: Iterable[str] = DAMPER_ONLY_KEYS
    elif params.damper == "pmeid":
        keys = SWITCH_ONLY_KEYS
    else:
        return dataclasses.replace(params, source=None)
    return dataclasses.replace(params, source=None, **{k: getattr(_DEFAULTS, k) for k in keys})


def _point(base: PlantParams, param: str, value: Any) -> PlantParams:
    """Base with one key set, validated (stability is checked later, per run)."""
    if param not in PHYSICS_SPECS or param in _NOT_SWEEPABLE:
        raise ParameterError(
            param, param, "a sweepable parameter: " + ", ".join(sweepable_parameters()), "--param"
        )
    return PlantParams.from_mapping(
        {param: value}, source=f"sweep {param}={value}", base=base, check_stability=False
    )


# --------------------------------------------------------------------------- sweeps
@dataclass(frozen=True)
class Sweep:
    """One sweep: a base parameter set, one key, its values, the damper types.

    Attributes:
        base: parameters of every point before ``param`` is set.
        param: a PlantParams key (see :func:`sweepable_parameters`).
        values: the values of ``param`` (SI, as the parameter file would hold them).
        dampers: damper types evaluated at every point.
        label: name for files and plots (default: ``param``).
        keep_series: also return every run's sampled series (memory: ~100 kB per run).
    """

    base: PlantParams
    param: str
    values: tuple[Any, ...]
    dampers: tuple[str, ...] = ("pmeid", "psmeid")
    label: str = ""
    keep_series: bool = False

    def __post_init__(self) -> None:
        if not self.values:
            raise ParameterError("--values", [], "at least one value", "sweep")
        for d in self.dampers:
            if d not in DAMPER_TYPES:
                raise ParameterError("--damper", d, "one of " + ", ".join(DAMPER_TYPES), "sweep")
        if not self.dampers:
            raise ParameterError("--damper", [], "at least one damper type", "sweep")

    @property
    def name(self) -> str:
        """Label, or the parameter name."""
        return self.label or self.param

    def points(self) -> list[PlantParams]:
        """The validated parameter set of each value (damper type left as in ``base``)."""
        return [_point(self.base, self.param, v) for v in self.values]


@dataclass(frozen=True)
class SweepResult:
    """Rows of one sweep: one per (value, damper) in value-major order.

    Attributes:
        param, values, dampers, label: as in :class:`Sweep`.
        rows: mappings with the keys of :data:`SWEEP_COLUMNS`.
        series: with ``keep_series``, the run of each row (same order), else empty.
        slam_free: with ``keep_series``, the slam-free motion of each value, else empty.
        points: the parameter set of each value (damper type as in the sweep's base).
    """

    param: str
    values: tuple[Any, ...]
    dampers: tuple[str, ...]
    rows: tuple[dict[str, Any], ...]
    label: str = ""
    series: tuple[RunSeries, ...] = ()
    slam_free: tuple[RunSeries, ...] = ()
    points: tuple[PlantParams, ...] = ()

    @property
    def name(self) -> str:
        """Label, or the parameter name."""
        return self.label or self.param

    def x(self) -> FloatArray:
        """The swept values as floats."""
        return np.array([float(v) for v in self.values])

    def column(self, key: str, damper: str) -> FloatArray:
        """One column for one damper type over the values (None -> NaN)."""
        if damper not in self.dampers:
            raise KeyError(f"damper {damper!r} not in this sweep ({', '.join(self.dampers)})")
        out = [r[key] for r in self.rows if r["damper"] == damper]
        return np.array([math.nan if v is None else float(v) for v in out])

    def run(self, value_index: int, damper: str) -> RunSeries:
        """The kept series of one point and damper type (needs ``keep_series``)."""
        if not self.series:
            raise ValueError("this sweep was run without keep_series")
        return self.series[value_index * len(self.dampers) + self.dampers.index(damper)]

    def to_csv(self) -> str:
        """The rows as CSV text with the header :data:`SWEEP_COLUMNS`."""
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=SWEEP_COLUMNS, lineterminator="\n")
        writer.writeheader()
        for row in self.rows:
            writer.writerow({k: _csv_cell(row[k]) for k in SWEEP_COLUMNS})
        return buf.getvalue()

    def write_csv(self, path: str | Path) -> Path:
        """Write :meth:`to_csv` to ``path``."""
        out = Path(path)
        out.write_text(self.to_csv(), encoding="utf-8")
        return out


def _csv_cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return f"{value:.10g}"
    return str(value)


@dataclass
class _Plan:
    """Unique runs of several sweeps and where each sweep row finds its runs."""

    specs: list[RunSpec]
    index: dict[PlantParams | tuple[PlantParams, str], int]

    def add(self, key: PlantParams | tuple[PlantParams, str], spec: RunSpec) -> int:
        i = self.index.get(key)
        if i is None:
            i = self.index[key] = len(self.specs)
            self.specs.append(spec)
        elif spec.check_stability and not self.specs[i].check_stability:
            self.specs[i] = spec
        return i


def _run_key(params: PlantParams) -> PlantParams:
    return canonical_params(params)


def _plan(points_by_sweep: Sequence[tuple[Sweep, list[PlantParams]]]) -> _Plan:
    plan = _Plan(specs=[], index={})
    for sweep, points in points_by_sweep:
        check = sweep.param not in STABILITY_NEUTRAL_KEYS
        # One stability check per point, on the run with the most contact configurations.
        probe = next((d for d in sweep.dampers if d != "none"), "none")
        for p in points:
            none = _run_key(dataclasses.replace(p, damper="none"))
            plan.add(none, RunSpec(none, check_stability=check and probe == "none"))
            plan.add((none, "slam_free"), RunSpec(none, wave_contact=False))
            for d in sweep.dampers:
                key = _run_key(dataclasses.replace(p, damper=d))
                plan.add(key, RunSpec(key, check_stability=check and d == probe))
    return plan


class RunsLostError(PsmeidError):
    """A runner lost its cluster before every run came back (raised by a runner).

    Attributes:
        done: the series that came back, by index of the specs.
        total: runs asked for.
    """

    def __init__(self, message: str, done: dict[int, RunSeries], total: int) -> None:
        super().__init__(message)
        self.done = dict(done)
        self.total = total


class SweepIncompleteError(PsmeidError):
    """Runs were lost (:class:`RunsLostError`): the sweeps' rows whose runs all came back.

    Attributes:
        results: one :class:`SweepResult` per sweep, holding only its complete values.
        kept, total: values kept and asked for, over all the sweeps.
    """

    def __init__(self, message: str, results: list[SweepResult], kept: int, total: int) -> None:
        super().__init__(message)
        self.results = results
        self.kept = kept
        self.total = total


def run_sweeps(
    sweeps: Sequence[Sweep],
    *,
    runner: Runner | None = None,
    workers: int | None = None,
    progress: bool | None = None,
) -> list[SweepResult]:
    """Evaluate several sweeps in one batch of runs (shared runs made once).

    Args:
        sweeps: the sweeps.
        runner: evaluates the runs; default :func:`run_specs` with ``workers``/``progress``.
        workers: processes for the default runner (None: one per core).
        progress: progress bar for the default runner (None: on a terminal).

    Raises:
        ParameterError: a value is invalid for its key (before anything runs).
        PsmeidError: a point's step is beyond the DP5 stability bound.
    """
    points_by_sweep = [(s, s.points()) for s in sweeps]
    plan = _plan(points_by_sweep)
    run = runner or functools.partial(run_specs, workers=workers, progress=progress)
    lost: RunsLostError | None = None
    try:
        series: list[Any] = list(run(plan.specs))
    except RunsLostError as exc:  # keep what came back: the values whose runs are all in
        lost = exc
        series = [exc.done.get(i) for i in range(len(plan.specs))]
    if len(series) != len(plan.specs):
        raise RuntimeError(f"runner returned {len(series)} results for {len(plan.specs)} runs")
    out = []
    for sweep, points in points_by_sweep:
        rows: list[dict[str, Any]] = []
        kept: list[RunSeries] = []
        frees: list[RunSeries] = []
        values_kept: list[Any] = []
        points_kept: list[PlantParams] = []
        for value, p in zip(sweep.values, points, strict=True):
            none_key = _run_key(dataclasses.replace(p, damper="none"))
            needed = [
                plan.index[none_key],
                plan.index[(none_key, "slam_free")],
                *(plan.index[_run_key(dataclasses.replace(p, damper=d))] for d in sweep.dampers),
            ]
            if any(series[i] is None for i in needed):
                continue  # a lost run (only after RunsLostError)
            values_kept.append(value)
            points_kept.append(p)
            base_run = series[plan.index[none_key]]
            free = series[plan.index[(none_key, "slam_free")]]
            frees.append(free)
            mask = window_mask(base_run.t, p.peak_window)
            base_acc = float(np.max(np.abs(base_run.tip_acceleration[mask])))
            st, sa = band_history(base_run) or (base_run.t, base_run.tip_acceleration)
            base_band = max_abs_band(st, sa, p.acc_bandwidth_hz, window_mask(st, p.peak_window))
            resolved = p
            if p.F_w == "measured":  # the row's derived values need the measured F_w
                from psmeid_ros.model.simulate import resolve_params

                resolved = resolve_params(p)
            for d in sweep.dampers:
                pd = dataclasses.replace(p, damper=d)
                s = series[plan.index[_run_key(pd)]]
                kept.append(s)
                row_p = dataclasses.replace(resolved, damper=d)
                rows.append(_row(sweep.param, value, row_p, s, (base_acc, base_band), free))
        out.append(
            SweepResult(
                param=sweep.param,
                values=tuple(values_kept),
                dampers=tuple(sweep.dampers),
                rows=tuple(rows),
                label=sweep.label,
                series=tuple(kept) if sweep.keep_series else (),
                slam_free=tuple(frees) if sweep.keep_series else (),
                points=tuple(points_kept),
            )
        )
    if lost is not None:
        kept_n = sum(len(r.values) for r in out)
        total = sum(len(s.values) for s in sweeps)
        raise SweepIncompleteError(
            f"{lost}; {kept_n} of {total} sweep values computed", out, kept_n, total
        )
    return out


def run_sweep(
    base: PlantParams,
    param: str,
    values: Sequence[Any],
    dampers: Sequence[str] = ("pmeid", "psmeid"),
    *,
    runner: Runner | None = None,
    workers: int | None = None,
    progress: bool | None = None,
    label: str = "",
) -> SweepResult:
    """Sweep one parameter for the given damper types (see :func:`run_sweeps`).

    Example:
        >>> res = run_sweep(PlantParams(), "damper_mass_ratio", [0.005, 0.05])  # doctest: +SKIP
        >>> res.column("acc_ratio", "psmeid")  # doctest: +SKIP
    """
    sweep = Sweep(base, param, tuple(values), tuple(dict.fromkeys(dampers)), label)
    return run_sweeps([sweep], runner=runner, workers=workers, progress=progress)[0]


def _row(
    param: str,
    value: Any,
    p: PlantParams,
    run: RunSeries,
    baselines: tuple[float, float],
    free: RunSeries,
) -> dict[str, Any]:
    baseline_acc, baseline_band = baselines
    m = measure_run(
        run,
        damper=p.damper,
        window=p.peak_window,
        baseline_max_acc=baseline_acc,
        slam_free=free,
        release_time=run.release_time,
        acc_bandwidth_hz=p.acc_bandwidth_hz,
        baseline_max_acc_band=baseline_band,
    ).as_dict()
    row: dict[str, Any] = {
        "param": param,
        "value": value,
        "damper": p.damper,
        "baseline_max_abs_tip_acc_m_s2": baseline_acc,
        "baseline_max_abs_tip_acc_band_m_s2": baseline_band,
        "acc_bandwidth_hz": p.acc_bandwidth_hz,
        "m_d_kg": p.m_d_eff if p.damper != "none" else None,
        "mass_ratio": p.mass_ratio if p.damper != "none" else None,
        "k_ps_N_per_m": p.k_ps_eff if p.damper != "none" else None,
        "x_ps_m": p.x_ps_eff if p.damper != "none" else None,
        "x_d_m": p.x_d_eff if p.damper != "none" else None,
        "x_w_m": p.x_w_eff,
        "release_delay_factor": p.release_delay_factor if p.damper == "psmeid" else None,
        "T_w_s": p.T_w,
        "peak_window_t0_s": p.peak_window[0],
        "peak_window_t1_s": p.peak_window[1],
    }
    for key in SWEEP_COLUMNS:
        if key not in row:
            row[key] = m[key]
    return {k: row[k] for k in SWEEP_COLUMNS}


# ------------------------------------------------------------------------ analysis
class Crossing(NamedTuple):
    """Where a measure stops beating a reference on a grid.

    Attributes:
        x: the interpolated crossing, or the grid's last point when ``crossed`` is False
            (the measure beats the reference on the whole grid); None when it does not beat
            the reference at the first grid point.
        crossed: True when a crossing was found inside the grid.
    """

    x: float | None
    crossed: bool


def latest_beneficial(
    x: Sequence[float] | FloatArray,
    y: Sequence[float] | FloatArray,
    reference: float | Sequence[float] | FloatArray,
) -> Crossing:
    """The largest x up to which y stays below the reference, starting at the first x.

    Scans the grid from its first point and linearly interpolates the first upward
    crossing of y through the reference.

    Args:
        x: increasing grid (e.g. release delay in T_w).
        y: measure on the grid (e.g. acceleration ratio of PSMEID).
        reference: a constant, or one value per grid point (e.g. PMEID's ratio).
    """
    xs = np.asarray(x, dtype=float)
    ys = np.asarray(y, dtype=float)
    ref = np.broadcast_to(np.asarray(reference, dtype=float), xs.shape)
    d = ys - ref
    if xs.size == 0 or not d[0] < 0.0:
        return Crossing(None, False)
    above = np.nonzero(~(d < 0.0))[0]
    if above.size == 0:
        return Crossing(float(xs[-1]), False)
    j = int(above[0])
    x0, x1, d0, d1 = xs[j - 1], xs[j], d[j - 1], d[j]
    if not math.isfinite(d1):
        return Crossing(float(x0), True)
    return Crossing(float(x0 + (x1 - x0) * (-d0) / (d1 - d0)), True)


def beneficial_intervals(
    x: Sequence[float] | FloatArray,
    y: Sequence[float] | FloatArray,
    reference: float | Sequence[float] | FloatArray,
    *,
    tol: float = 1e-9,
) -> list[tuple[float, float]]:
    """The x intervals on which y is below the reference (crossings linearly interpolated).

    An interval that touches an end of the grid ends there (it may extend beyond it).

    Args:
        x, y, reference: as in :func:`latest_beneficial`.
        tol: y counts as below only when y < reference - tol (so PSMEID with x_ps = 0, which
            is PMEID to rounding, does not "beat" PMEID).
    """
    xs = np.asarray(x, dtype=float)
    ys = np.asarray(y, dtype=float)
    ref = np.broadcast_to(np.asarray(reference, dtype=float), xs.shape)
    d = ys - ref + tol
    below = d < 0.0
    out: list[tuple[float, float]] = []

    def cross(j: int) -> float:  # zero of d on the segment [j, j + 1]
        return float(xs[j] + (xs[j + 1] - xs[j]) * (-d[j]) / (d[j + 1] - d[j]))

    start: float | None = float(xs[0]) if xs.size and below[0] else None
    for j in range(xs.size - 1):
        if below[j] == below[j + 1]:
            continue
        if below[j + 1]:
            start = cross(j) if math.isfinite(d[j]) else float(xs[j + 1])
        elif start is not None:
            out.append((start, cross(j) if math.isfinite(d[j + 1]) else float(xs[j])))
            start = None
    if start is not None:
        out.append((start, float(xs[-1])))
    return out
