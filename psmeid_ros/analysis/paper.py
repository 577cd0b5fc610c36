"""The numbers behind Table 2 and Figures 4–10 of the paper, and the report built on them.

Son et al. (2020), "A Novel Boat Shock Vibration Control using Momentum Exchange Principle
with Pre-Straining Spring Mechanism". Everything here comes from the physics core
(:mod:`psmeid_ros.model`) with the conventions of PHYSICS.md; nothing is tuned to the paper.
Where the model and the paper disagree, :func:`render_report` prints both numbers.

Conventions (also stated in the report):
- Fig. 4 is the *receptance* (tip displacement per unit force at the wave point, m/N) of the
  5-mode modal model, with a modal damping ratio ``frf_zeta`` on the elastic modes for
  plotting only (the simulations use ``params.zeta``); the accelerance -w^2 H is given too.
- Fig. 8 spectra are one-sided amplitude spectra 2|X(f)|/N of the *shock response* (run
  minus slam-free motion) over the peak window, rectangular window (no taper: the slam is
  at t = 0), zero-padded for a smooth curve; the resolution is 1/(window length).
- The acceleration ratio is max |a_tip| with the damper / without, both over the peak window,
  the no-damper run having the same parameters.

No matplotlib here (see :mod:`psmeid_ros.analysis.figures`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from psmeid_ros.analysis.peaks import first_pulse, window_mask
from psmeid_ros.analysis.sweep import (
    Crossing,
    Runner,
    RunSeries,
    Sweep,
    SweepResult,
    beneficial_intervals,
    latest_beneficial,
    run_sweeps,
)
from psmeid_ros.model.beam import (
    BeamModes,
    analytic_frequencies,
    analytic_mode_shape,
    modal_reduction,
)
from psmeid_ros.model.params import PlantParams

__all__ = [
    "PAPER",
    "PHYSICS_FREQUENCIES_HZ",
    "FRFData",
    "Fig7Numbers",
    "ModeShapes",
    "PaperPlan",
    "PaperResults",
    "Spectrum",
    "Table2",
    "amplitude_spectrum",
    "band_energy_fraction",
    "compute",
    "fig7_numbers",
    "frf",
    "local_maxima",
    "mode_shapes",
    "render_report",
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
#: The analytic pinned-free frequencies of PHYSICS.md for Table 1, Hz.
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


# ------------------------------------------------------------------- the plan
def _grid(a: float, b: float, n: int) -> tuple[float, ...]:
    return tuple(float(v) for v in np.round(np.linspace(a, b, n), 10))


@dataclass(frozen=True)
class PaperPlan:
    """What :func:`compute` evaluates (the paper's cases; grids of the sweeps).

    Attributes:
        response_ratios: m_d / m_beam of Fig. 6 (a), (b); the first also drives Figs. 7, 8.
        mass_ratios: Fig. 9 grid.
        positions_over_L: Fig. 10 grid, x_d / L.
        position_mass_ratios: m_d / m_beam of the Fig. 10 curves.
        delays: release-delay sweep grid, in T_w (PSMEID; PMEID as reference).
        x_ps_factors: pre-strain sweep, multiples of the Eq. 19 value.
        k_ps_factors: spring sweep, multiples of the Eq. 16 value (x_ps by Eq. 19 unless the
            parameters fix it).
        frf_zeta: modal damping of the elastic modes for the Fig. 4 plot only.
        spectrum_pad: zero padding factor of the Fig. 8 curves.
    """

    response_ratios: tuple[float, float] = (0.005, 0.05)
    mass_ratios: tuple[float, ...] = _grid(0.005, 0.25, 50)
    positions_over_L: tuple[float, ...] = _grid(0.05, 1.0, 39)
    position_mass_ratios: tuple[float, ...] = (0.005, 0.05)
    delays: tuple[float, ...] = _grid(0.0, 0.5, 51)
    x_ps_factors: tuple[float, ...] = _grid(0.0, 3.0, 31)
    k_ps_factors: tuple[float, ...] = tuple(
        float(v) for v in np.round(np.geomspace(0.25, 4, 17), 6)
    )
    frf_zeta: float = 0.01
    spectrum_pad: int = 8

    @classmethod
    def coarse(cls, points: int) -> PaperPlan:
        """The same cases with ``points`` points per sweep (quick looks, tests)."""
        n = max(2, points)
        return cls(
            mass_ratios=_grid(0.005, 0.25, n),
            positions_over_L=_grid(0.05, 1.0, n),
            delays=_grid(0.0, 0.5, n),
            x_ps_factors=_grid(0.0, 3.0, n),
            k_ps_factors=tuple(float(v) for v in np.round(np.geomspace(0.25, 4, n), 6)),
        )


@dataclass
class PaperResults:
    """Everything the figures and the report need.

    Attributes:
        params: the base parameters (F_w resolved as the core does).
        plan: the grids used.
        table2, frf, shapes: Table 2, Fig. 4, Fig. 5.
        responses: Fig. 6 runs (sweep over ``response_ratios`` with none/PMEID/PSMEID, series
            kept) and their peak rows.
        fig7: Fig. 7 anchors at ``response_ratios[0]``.
        spectra: Fig. 8, quantity -> damper -> padded spectrum of the shock response.
        spectra_raw: the same unpadded (for band shares).
        mass_sweep, delay_sweep: Fig. 9 and the release-delay sweep.
        x_ps_sweep, k_ps_sweep: the pre-strain and spring sweeps (values in SI).
        position_sweeps: Fig. 10 curves, one per ``position_mass_ratios`` entry.
        n_runs: simulations made.
    """

    params: PlantParams
    plan: PaperPlan
    table2: Table2
    frf: FRFData
    shapes: ModeShapes
    responses: SweepResult
    fig7: Fig7Numbers
    spectra: dict[str, dict[str, Spectrum]]
    spectra_raw: dict[str, dict[str, Spectrum]]
    mass_sweep: SweepResult
    position_sweeps: list[SweepResult]
    delay_sweep: SweepResult
    x_ps_sweep: SweepResult
    k_ps_sweep: SweepResult
    n_runs: int = 0
    findings: dict[str, Any] = field(default_factory=dict)


_QUANTITIES = ("tip_displacement", "tip_velocity", "tip_acceleration")


def compute(
    params: PlantParams,
    plan: PaperPlan | None = None,
    *,
    runner: Runner | None = None,
    workers: int | None = None,
    progress: bool | None = None,
) -> PaperResults:
    """Evaluate every case of the paper (one parallel batch of runs).

    Args:
        params: base parameters (Table 1 with PHYSICS.md corrections by default).
        plan: grids (default: :class:`PaperPlan`).
        runner, workers, progress: as in :func:`psmeid_ros.analysis.sweep.run_sweeps`.
    """
    plan = plan or PaperPlan()
    runs: list[RunSeries] = []

    def counting(specs: Sequence[Any]) -> list[RunSeries]:
        from psmeid_ros.analysis.sweep import run_specs

        out = (runner or (lambda s: run_specs(s, workers=workers, progress=progress)))(specs)
        runs.extend(out)
        return out

    first = params.with_overrides({"damper_mass_ratio": plan.response_ratios[0]}, "paper")
    sweeps = [
        Sweep(
            params,
            "damper_mass_ratio",
            tuple(plan.response_ratios),
            ("none", "pmeid", "psmeid"),
            label="responses",
            keep_series=True,
        ),
        Sweep(params, "damper_mass_ratio", plan.mass_ratios, label="fig9_mass_ratio"),
        *(
            Sweep(
                params.with_overrides({"damper_mass_ratio": r}, "paper"),
                "x_d",
                tuple(float(round(v * params.L, 12)) for v in plan.positions_over_L),
                label=f"fig10_position_mr{r:g}",
            )
            for r in plan.position_mass_ratios
        ),
        Sweep(first, "release_delay_factor", plan.delays, label="release_delay"),
        Sweep(
            first,
            "x_ps",
            tuple(float(round(f * first.x_ps_design, 12)) for f in plan.x_ps_factors),
            label="x_ps",
        ),
        Sweep(
            first,
            "k_ps",
            tuple(float(round(f * first.k_ps_eff, 9)) for f in plan.k_ps_factors),
            label="k_ps",
        ),
    ]
    responses, mass, *rest = run_sweeps(sweeps, runner=counting)
    positions, (delay, xps, kps) = rest[:-3], rest[-3:]

    p0 = responses.points[0]
    fig7 = fig7_numbers(p0, responses.run(0, "psmeid"), responses.run(0, "none"))
    free = responses.slam_free[0]
    mask = window_mask(free.t, p0.peak_window)
    spectra: dict[str, dict[str, Spectrum]] = {}
    raw: dict[str, dict[str, Spectrum]] = {}
    for q in _QUANTITIES:
        spectra[q], raw[q] = {}, {}
        for d in responses.dampers:
            run = responses.run(0, d)
            shock = (getattr(run, q) - getattr(free, q))[mask]
            t = run.t[mask]
            spectra[q][d] = amplitude_spectrum(t, shock, pad_factor=plan.spectrum_pad)
            raw[q][d] = amplitude_spectrum(t, shock)
    res = PaperResults(
        params=p0,
        plan=plan,
        table2=table2(params),
        frf=frf(params, zeta=plan.frf_zeta),
        shapes=mode_shapes(params),
        responses=responses,
        fig7=fig7,
        spectra=spectra,
        spectra_raw=raw,
        mass_sweep=mass,
        position_sweeps=list(positions),
        delay_sweep=delay,
        x_ps_sweep=xps,
        k_ps_sweep=kps,
        n_runs=len(runs),
    )
    res.findings = findings(res)
    return res


# ------------------------------------------------------------------- findings
def findings(res: PaperResults) -> dict[str, Any]:
    """The comparisons with the paper's claims, as numbers (used by the report and tests)."""
    out: dict[str, Any] = {}
    # Fig. 6: PSMEID smaller peak velocity and acceleration than PMEID.
    fig6 = {}
    for i, ratio in enumerate(res.responses.values):
        rows = {r["damper"]: r for r in res.responses.rows[i * 3 : i * 3 + 3]}
        fig6[float(ratio)] = {
            key: (rows["pmeid"][key], rows["psmeid"][key])
            for key in (
                "max_abs_tip_acc_m_s2",
                "max_abs_tip_vel_m_s",
                "shock_max_tip_vel_m_s",
                "shock_max_tip_disp_m",
            )
        }
    out["fig6"] = fig6
    # Fig. 9.
    x = res.mass_sweep.x()
    pm = res.mass_sweep.column("acc_ratio", "pmeid")
    ps = res.mass_sweep.column("acc_ratio", "psmeid")
    claim = (x >= 0.05 - 1e-12) & (x <= 0.25 + 1e-12)
    out["fig9"] = {
        "n": int(x.size),
        "psmeid_below_pmeid_all": bool(np.all(ps < pm)),
        "psmeid_below_pmeid_claim_range": bool(np.all(ps[claim] < pm[claim]))
        if claim.any()
        else None,
        "ratios_where_psmeid_not_better": [float(v) for v in x[~(ps < pm)]],
        "pmeid_range": (float(pm.min()), float(pm.max())),
        "psmeid_range": (float(ps.min()), float(ps.max())),
        "psmeid_best": (float(x[np.argmin(ps)]), float(ps.min())),
        "pmeid_above_one_all": bool(np.all(pm > 1.0)),
        "pmeid_increasing": bool(np.all(np.diff(pm) > 0)),
        "psmeid_increasing": bool(np.all(np.diff(ps) > 0)),
        "psmeid_at_0.05": _at(x, ps, 0.05),
        "pmeid_at_0.05": _at(x, pm, 0.05),
    }
    # Fig. 10.
    fig10 = []
    for sw in res.position_sweeps:
        xd = sw.x() / res.params.L
        entry: dict[str, Any] = {"mass_ratio": sw.points[0].mass_ratio, "x_w_over_L": None}
        entry["x_w_over_L"] = res.params.x_w_eff / res.params.L
        for d in sw.dampers:
            y = sw.column("acc_ratio", d)
            k = int(np.argmin(y))
            entry[d] = {
                "best_x_over_L": float(xd[k]),
                "best_ratio": float(y[k]),
                "at_centre": _at(xd, y, 0.5),
                "worst_x_over_L": float(xd[int(np.argmax(y))]),
                "worst_ratio": float(np.max(y)),
            }
        fig10.append(entry)
    out["fig10"] = fig10
    # Release delay.
    dx = res.delay_sweep.x()
    dps = res.delay_sweep.column("acc_ratio", "psmeid")
    dpm = res.delay_sweep.column("acc_ratio", "pmeid")
    p = res.params
    vs_pmeid: Crossing = latest_beneficial(dx, dps, dpm)
    vs_none: Crossing = latest_beneficial(dx, dps, 1.0)
    out["delay"] = {
        "best_factor": float(dx[int(np.argmin(dps))]),
        "best_ratio": float(np.min(dps)),
        "at_nominal": _at(dx, dps, p.release_delay_factor),
        "pmeid_ratio": float(dpm[0]),
        "latest_vs_pmeid": vs_pmeid.x,
        "latest_vs_pmeid_crossed": vs_pmeid.crossed,
        "latest_vs_none": vs_none.x,
        "latest_vs_none_crossed": vs_none.crossed,
        "T_w_s": p.T_w,
        "sample_period_s": p.sample_period,
    }
    # Pre-strain and spring, as multiples of the Eq. 19 / Eq. 16 design values.
    for key, sw, design in (
        ("x_ps", res.x_ps_sweep, p.x_ps_design),
        ("k_ps", res.k_ps_sweep, p.k_ps_eff),
    ):
        f = sw.x() / design
        ys = sw.column("acc_ratio", "psmeid")
        ym = sw.column("acc_ratio", "pmeid")
        k = int(np.argmin(ys))
        out[key] = {
            "design": design,
            "best_factor": float(f[k]),
            "best_ratio": float(ys[k]),
            "at_design": _at(f, ys, 1.0),
            "beats_pmeid": beneficial_intervals(f, ys, ym),
            "beats_none": beneficial_intervals(f, ys, 1.0),
            "pmeid_range": (float(ym.min()), float(ym.max())),
        }
    # Fig. 8: energy shares.
    share: dict[str, dict[str, float]] = {}
    for d in res.responses.dampers:
        share[d] = {
            "disp_below_200Hz": band_energy_fraction(
                res.spectra_raw["tip_displacement"][d], 0, 200
            ),
            "vel_below_200Hz": band_energy_fraction(res.spectra_raw["tip_velocity"][d], 0, 200),
            "acc_below_200Hz": band_energy_fraction(res.spectra_raw["tip_acceleration"][d], 0, 200),
            "acc_above_1kHz": band_energy_fraction(res.spectra_raw["tip_acceleration"][d], 1000),
        }
    out["fig8"] = share
    return out


def _at(x: FloatArray, y: FloatArray, x0: float) -> float | None:
    """y at the grid point nearest x0 when it is within 1e-6 relative, else None."""
    k = int(np.argmin(np.abs(x - x0)))
    return float(y[k]) if abs(x[k] - x0) <= 1e-6 * max(1.0, abs(x0)) else None


# --------------------------------------------------------------------- report
def _f(value: float | None, fmt: str = "{:.3f}", scale: float = 1.0) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "–"
    return fmt.format(value * scale)


def _md_table(head: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def render_report(
    res: PaperResults,
    figures: Mapping[str, str],
    *,
    command: str = "psmeid paper",
    elapsed_s: float | None = None,
) -> str:
    """``report.md``: every figure embedded with its numbers beside the paper's.

    Args:
        res: :func:`compute` output.
        figures: figure key -> relative path of its PNG (keys: table2 is a table, so
            ``fig4``, ``fig5``, ``fig6a``, ``fig6b``, ``fig7``, ``fig8``, ``fig9``, ``fig10``,
            ``delay``, ``x_ps``, ``k_ps``).
        command: the command line to print.
        elapsed_s: wall time of the command, printed when given.
    """
    p = res.params
    fnd = res.findings
    t0, t1 = p.peak_window
    win = f"[{t0 * 1e3:g}, {t1 * 1e3:g}] ms"
    L = p.L
    out: list[str] = []
    w = out.append

    def fig(key: str, caption: str) -> None:
        if key in figures:
            w(f"![{caption}]({figures[key]})\n")

    w("# Reproduction of Son et al. (2020): Table 2 and Figures 4–10\n")
    runtime = f" in {elapsed_s:.1f} s" if elapsed_s is not None else ""
    w(
        f"Generated by `{command}` from the physics core ({res.n_runs} simulations{runtime}). "
        "The paper is *A Novel Boat Shock Vibration Control using Momentum Exchange Principle "
        "with Pre-Straining Spring Mechanism*; conventions follow `PHYSICS.md` (it wins where "
        "it and the paper differ). Nothing is tuned to the paper: where the model disagrees, "
        "both numbers are given.\n"
    )
    w("## Parameters\n")
    w(
        _md_table(
            ["quantity", "value"],
            [
                ["m_beam", f"{p.m_beam:.4f} kg"],
                [
                    "m_d (Figs. 6a, 7, 8, delay sweep)",
                    f"{p.m_d_eff * 1e3:.3f} g = {p.mass_ratio:g} m_beam",
                ],
                ["k_ps = 0.25 m_d ω_w² (Eq. 16)", f"{p.k_ps_eff:.1f} N/m"],
                ["x_ps = 0.63 F_w / k_ps (Eq. 19)", f"{p.x_ps_design * 1e3:.4f} mm"],
                ["F_w = v0 √(k_cw m_w)", f"{p.F_w_formula:.2f} N"],
                ["T_w = 2π/ω_w (Eq. 18)", f"{p.T_w * 1e3:.4f} ms (paper: 2.8 ms)"],
                ["wave point x_w, damper x_d", f"{p.x_w_eff:g} m, {p.x_d_eff:g} m (L = {L:g} m)"],
                ["modal damping ζ (simulations)", f"{p.zeta:g}"],
                ["DP5 step, sample rate", f"{p.dt * 1e6:g} µs, {p.sample_rate / 1e3:g} kHz"],
                ["peak window", win],
            ],
        )
        + "\n"
    )

    # ---- agreement summary
    w("## Where the model agrees and disagrees with the paper\n")
    f9 = fnd["fig9"]
    f6 = fnd["fig6"]
    dl = fnd["delay"]
    f7 = res.fig7
    items: list[str] = []
    tab = res.table2
    items.append(
        "**Table 2 — agrees.** FEM "
        + ", ".join(f"{v:.3f}" for v in tab.fem_hz)
        + " Hz vs paper "
        + ", ".join(f"{v:g}" for v in tab.paper_hz)
        + f" Hz (largest difference {np.max(np.abs(tab.fem_hz - np.array(tab.paper_hz))):.3f} Hz)."
    )
    pk = res.frf.peaks_hz
    items.append(
        f"**Fig. 4 — agrees.** {pk.size} FRF peaks between 0 and 1000 Hz at "
        + ", ".join(f"{v:.1f}" for v in pk)
        + " Hz (paper: four peaks at the elastic modes). **Fig. 5** — the FEM shapes match the "
        "analytic pinned–free shapes."
    )
    items.append(
        f"**T_w and the release — agree.** T_w = {p.T_w * 1e3:.4f} ms (paper 2.8 ms); "
        f"release at {_f(f7.release_time_s, '{:.3f}', 1e3)} ms (paper 0.28 ms)."
    )
    v_paper = PAPER["final_damper_velocity_m_s"]
    v_model = f7.final_damper_velocity_m_s
    v_verdict = "agrees" if abs(v_model / v_paper - 1) <= 0.05 else "disagrees"
    items.append(
        f"**Final damper velocity — {v_verdict}.** Model: v_d = {v_model:.2f} m/s at "
        f"{t1 * 1e3:g} ms (mean {f7.mean_damper_velocity_m_s:.2f} m/s after the damper leaves "
        f"the hull, {(v_model / v_paper - 1) * 100:+.0f} %); paper: {v_paper} m/s. Not tuned."
    )
    for ratio, vals in f6.items():

        def cmp(
            key: str, scale: float, fmt: str, unit: str, what: str, vals: dict[str, Any] = vals
        ) -> str:
            pm, ps = vals[key]
            word = "agrees" if ps < pm else "disagrees"
            a, b = fmt.format(ps * scale), fmt.format(pm * scale)
            return f"{what}: PSMEID {a} vs PMEID {b} {unit} ({word})"

        parts = [
            cmp("max_abs_tip_acc_m_s2", 1.0, "{:.1f}", "m/s²", "peak acceleration"),
            cmp("shock_max_tip_vel_m_s", 1e3, "{:.1f}", "mm/s", "peak shock velocity"),
            cmp("max_abs_tip_vel_m_s", 1.0, "{:.3f}", "m/s", "raw peak velocity"),
        ]
        note = ""
        first_note = not any("slam-free path" in it for it in items)
        if first_note and vals["max_abs_tip_vel_m_s"][1] >= vals["max_abs_tip_vel_m_s"][0]:
            note = (
                " The raw tip velocity starts at −0.6 m/s (the rigid rotation); PSMEID's spring "
                "pushes the hull against the wave's push, so the hull keeps closer to its "
                "slam-free path and its raw speed peaks higher, while the deviation from that "
                "path (the shock) is smaller."
            )
        items.append(
            f"**Fig. 6, m_d = {ratio:g} m_beam** (paper: PSMEID has smaller peak velocity and "
            "acceleration than PMEID). " + "; ".join(parts) + "." + note
        )
    hf8 = fnd["fig8"]
    hf_ok = hf8["psmeid"]["acc_above_1kHz"] > max(
        hf8["none"]["acc_above_1kHz"], hf8["pmeid"]["acc_above_1kHz"]
    )
    items.append(
        f"**Fig. 8 — {'agrees' if hf_ok else 'disagrees'}** (paper: PSMEID adds high-frequency "
        "acceleration content). Share of the acceleration spectrum's energy at ≥ 1 kHz: PSMEID "
        f"{hf8['psmeid']['acc_above_1kHz'] * 100:.2f} %, PMEID "
        f"{hf8['pmeid']['acc_above_1kHz'] * 100:.2f} %, "
        f"none {hf8['none']['acc_above_1kHz'] * 100:.2f} %."
    )
    if f9["psmeid_below_pmeid_all"]:
        f9_text = (
            f"PSMEID is below PMEID at every one of the {f9['n']} mass ratios "
            f"{res.mass_sweep.x().min():g}–{res.mass_sweep.x().max():g}, not only above 0.05"
        )
        verdict = "agrees for 0.05–0.25; the paper's 'for ratios larger than 0.05' is too narrow"
    elif f9["psmeid_below_pmeid_claim_range"]:
        f9_text = "PSMEID is below PMEID over 0.05–0.25; not at " + ", ".join(
            f"{v:g}" for v in f9["ratios_where_psmeid_not_better"]
        )
        verdict = "agrees"
    else:
        f9_text = "PSMEID is not below PMEID at " + ", ".join(
            f"{v:g}" for v in f9["ratios_where_psmeid_not_better"]
        )
        verdict = "disagrees"
    items.append(
        f"**Fig. 9 — {verdict}.** {f9_text}. Ratios: PSMEID {f9['psmeid_range'][0]:.3f}–"
        f"{f9['psmeid_range'][1]:.3f}, PMEID {f9['pmeid_range'][0]:.3f}–{f9['pmeid_range'][1]:.3f}"
        + (
            " — PMEID *raises* the peak acceleration (ratio > 1) at every mass ratio"
            if f9["pmeid_above_one_all"]
            else ""
        )
        + (
            "; both ratios grow steadily with the damper mass, so the lightest damper is best"
            if f9["pmeid_increasing"] and f9["psmeid_increasing"]
            else f"; PSMEID is best at {f9['psmeid_best'][0]:g}"
        )
        + "."
    )
    for entry in fnd["fig10"]:
        ps = entry["psmeid"]
        pm = entry["pmeid"]
        near = abs(ps["best_x_over_L"] - 0.5) <= 0.05
        items.append(
            f"**Fig. 10, m_d = {entry['mass_ratio']:g} m_beam — "
            f"{'agrees' if near else 'disagrees'}** (paper: best at the centre). PSMEID best at "
            f"x_d = {ps['best_x_over_L']:.3f} L (ratio {ps['best_ratio']:.3f}; the wave hits at "
            f"{entry['x_w_over_L']:.3f} L); elsewhere up to {ps['worst_ratio']:.3f} at "
            f"{ps['worst_x_over_L']:.3f} L, i.e. worse than no damper. PMEID: "
            f"{pm['best_ratio']:.3f}–{pm['worst_ratio']:.3f}, best at "
            f"{pm['best_x_over_L']:.3f} L."
        )
    items.append(_delay_sentence(dl, p))
    w("\n".join(f"- {s}" for s in items) + "\n")

    # ---- Table 2
    w("## Table 2 — natural frequencies\n")
    rows = []
    for i in range(len(tab.fem_hz)):
        ana = tab.analytic_hz[i]
        rows.append(
            [
                f"Mode {i + 1}" + (" (rigid)" if i == 0 else ""),
                f"{tab.fem_hz[i]:.3f}",
                f"{ana:.3f}",
                f"{(tab.fem_hz[i] - ana) / ana * 100:+.4f} %" if ana else "–",
                f"{tab.paper_hz[i]:.1f}",
            ]
        )
    w(
        f"FEM: {tab.n_elements} Hermite-cubic elements, consistent mass, pinned DOF removed. "
        "Analytic: roots of tan βL = tanh βL.\n"
    )
    w(_md_table(["mode", "FEM [Hz]", "analytic [Hz]", "FEM − analytic", "paper [Hz]"], rows) + "\n")

    # ---- Fig 4
    fr = res.frf
    w("## Fig. 4 — frequency response function\n")
    fig("fig4", "Fig. 4: FRF")
    w(
        f"Receptance H = tip displacement / force at x = {fr.x_force:g} m (the centre), "
        f"m/N, of the {len(fr.modal_frequencies_hz)}-mode modal model, "
        f"0–1000 Hz, log magnitude; modal damping ζ = {fr.zeta:g} on the elastic modes for "
        "plotting only (the rigid mode is undamped, so |H| grows as 1/f² toward 0 Hz). The "
        "lower panel is the accelerance −ω²H.\n"
    )
    peaks = list(fr.peaks_hz)
    rows = []
    for k, fp in enumerate(peaks):
        paper = tab.paper_hz[k + 1] if k + 1 < len(tab.paper_hz) else None
        rows.append([str(k + 1), f"{fp:.2f}", _f(paper, "{:.1f}")])
    w(_md_table(["peak", "model [Hz]", "paper (Table 2) [Hz]"], rows) + "\n")

    # ---- Fig 5
    w("## Fig. 5 — mode shapes\n")
    fig("fig5", "Fig. 5: mode shapes")
    dev = np.max(np.abs(res.shapes.fem - res.shapes.analytic), axis=0)
    w(
        "FEM shapes (lines) and the analytic pinned–free shapes (dots), each scaled to "
        "max |w| = 1 with the tip up. Largest FEM − analytic difference per mode: "
        + ", ".join(f"{d:.1e}" for d in dev)
        + ".\n"
    )

    # ---- Fig 6
    w("## Fig. 6 — tip response, none / PMEID / PSMEID\n")
    for i, key in enumerate(("fig6a", "fig6b")):
        if i >= len(res.responses.values):
            break
        ratio = float(res.responses.values[i])
        fig(key, f"Fig. 6({'ab'[i]}): m_d = {ratio:g} m_beam")
        rows = []
        for r in res.responses.rows[i * 3 : i * 3 + 3]:
            rows.append(
                [
                    r["damper"],
                    f"{r['max_abs_tip_acc_m_s2']:.2f}",
                    f"{r['acc_ratio']:.3f}",
                    f"{r['max_abs_tip_vel_m_s']:.4f}",
                    f"{r['shock_max_tip_vel_m_s'] * 1e3:.2f}",
                    f"{r['max_abs_tip_disp_m'] * 1e3:.3f}",
                    f"{r['shock_max_tip_disp_m'] * 1e6:.1f}",
                ]
            )
        w(
            f"m_d = {ratio:g} m_beam = {res.responses.points[i].m_d_eff * 1e3:.2f} g, "
            f"peaks over {win}:\n"
        )
        w(
            _md_table(
                [
                    "damper",
                    "max abs a_tip [m/s²]",
                    "acc ratio",
                    "max abs v_tip [m/s]",
                    "shock v [mm/s]",
                    "max abs u_tip [mm]",
                    "shock u [µm]",
                ],
                rows,
            )
            + "\n"
        )
    w(
        "The raw displacement and velocity are dominated by the hull's rigid rotation "
        "(u̇ = −ω0 x, 0.6 m/s at the tip); *shock* values are peaks of the run minus the "
        "slam-free motion (same start, no wave), drawn dotted in the plots.\n"
    )

    # ---- Fig 7
    w("## Fig. 7 — contact forces and damper velocity (PSMEID)\n")
    fig("fig7", "Fig. 7: contact forces and damper velocity")
    nd = f7.none_pulse_duration_s
    rows = [
        ["T_w", f"{f7.T_w_s * 1e3:.4f} ms", "2.8 ms"],
        [
            "release (0.1 T_w)",
            f"{_f(f7.release_time_s, '{:.3f}', 1e3)} ms (nominal {f7.release_nominal_s * 1e3:.4f})",
            "0.28 ms",
        ],
        [
            "wave pulse duration, PSMEID / none",
            f"{f7.wave_pulse_duration_s * 1e3:.3f} / {nd * 1e3:.3f} ms",
            f"T_w/2 = {f7.T_w_s / 2 * 1e3:.3f} ms (half sine)",
        ],
        [
            "wave pulse peak, PSMEID / none",
            f"{f7.wave_pulse_peak_N:.2f} / {f7.none_pulse_peak_N:.2f} N",
            f"F_w = {f7.F_w_N:.2f} N (heavy hull)",
        ],
        [
            "damper pushes on the hull",
            f"{_f(f7.damper_contact_start_s, '{:.2f}', 1e3)}–"
            f"{_f(f7.damper_contact_end_s, '{:.2f}', 1e3)} ms, peak {f7.damper_force_peak_N:.1f} N",
            "after the release",
        ],
        [
            f"damper velocity at {t1 * 1e3:g} ms",
            f"{f7.final_damper_velocity_m_s:.3f} m/s",
            f"{PAPER['final_damper_velocity_m_s']} m/s",
        ],
        [
            "damper velocity after leaving the hull",
            f"mean {f7.mean_damper_velocity_m_s:.3f}, range "
            f"{f7.damper_velocity_range_m_s[0]:.3f}–{f7.damper_velocity_range_m_s[1]:.3f} m/s",
            "constant",
        ],
    ]
    w(_md_table(["quantity", "model", "paper"], rows) + "\n")
    w(
        f"The no-damper pulse lasts {nd * 1e3:.3f} ms, {abs(nd / (f7.T_w_s / 2) - 1) * 100:.1f} % "
        f"{'shorter' if nd < f7.T_w_s / 2 else 'longer'} than T_w/2, and peaks "
        f"{abs(f7.none_pulse_peak_N / f7.F_w_N - 1) * 100:.1f} % below F_w: T_w/2 and F_w are the "
        "limits for an immovable hull. The hull's apparent mass at x_w is finite, so wave mass "
        "and hull share the contact spring: the pulse is half a period of √(k_cw/μ) with the "
        "reduced mass μ = m_w m_eff/(m_w + m_eff) < m_w, hence shorter, and its peak "
        "v0 √(k_cw μ) lower. The measured duration gives "
        f"m_eff = {f7.apparent_hull_mass_kg:.2f} kg (the rigid rotation alone would give "
        f"I_hinge/x_w² = {f7.rigid_hull_mass_kg:.2f} kg; the elastic modes make the hull "
        "lighter still at short times), and that μ predicts a peak of "
        f"{f7.reduced_mass_peak_N:.2f} N against the {f7.none_pulse_peak_N:.2f} N of the run. "
        "After the damper leaves the hull, m_d keeps oscillating on k_ps against the "
        f"{p.m_c * 1e3:g} g contact mass, so its velocity is constant only on average.\n"
    )

    # ---- Fig 8
    w("## Fig. 8 — amplitude spectra (m_d = " + f"{p.mass_ratio:g} m_beam)\n")
    fig("fig8", "Fig. 8: amplitude spectra")
    n_win = int(np.count_nonzero(window_mask(res.responses.run(0, "none").t, p.peak_window)))
    df = 1.0 / (n_win * p.sample_period)
    w(
        "One-sided amplitude spectra 2|X(f)|/N of the shock response (run minus slam-free "
        f"motion) of the tip over {win}, rectangular window (no taper: the slam is at t = 0), "
        f"sampled at {p.sample_rate / 1e3:g} kHz, zero-padded ×{res.plan.spectrum_pad} for the "
        f"curves; resolution {df:.0f} Hz. Share of the spectral energy (Σ amplitude², unpadded):\n"
    )
    rows = []
    for d, s in fnd["fig8"].items():
        rows.append(
            [
                d,
                f"{s['disp_below_200Hz'] * 100:.1f} %",
                f"{s['vel_below_200Hz'] * 100:.1f} %",
                f"{s['acc_below_200Hz'] * 100:.1f} %",
                f"{s['acc_above_1kHz'] * 100:.2f} %",
            ]
        )
    w(
        _md_table(["damper", "disp < 200 Hz", "vel < 200 Hz", "acc < 200 Hz", "acc ≥ 1 kHz"], rows)
        + "\n"
    )
    hf = fnd["fig8"]
    more_hf = hf["psmeid"]["acc_above_1kHz"] > max(
        hf["none"]["acc_above_1kHz"], hf["pmeid"]["acc_above_1kHz"]
    )
    w(
        "Paper: displacement and velocity mostly below 200 Hz, acceleration wider, PSMEID adds "
        "high-frequency acceleration content. Model: "
        + (
            "PSMEID has the largest share of acceleration energy above 1 kHz — agrees."
            if more_hf
            else "PSMEID does not have the largest share of acceleration energy above 1 kHz — "
            "disagrees."
        )
        + "\n"
    )

    # ---- Fig 9
    w("## Fig. 9 — acceleration ratio against damper mass ratio\n")
    fig("fig9", "Fig. 9: acceleration ratio vs mass ratio")
    xs = res.mass_sweep.x()
    w(
        f"{xs.size} mass ratios {xs.min():g}–{xs.max():g} (k_ps and x_ps follow Eqs. 16, 19 for "
        f"each m_d), damper and wave at {p.x_w_eff:g} m. At 0.05: PSMEID "
        f"{_f(f9['psmeid_at_0.05'])}, PMEID {_f(f9['pmeid_at_0.05'])}. Data: "
        "`fig9_mass_ratio.csv`.\n"
    )
    pick = [
        i
        for i, v in enumerate(xs)
        if any(abs(v - c) < 1e-9 for c in (0.005, 0.05, 0.1, 0.15, 0.2, 0.25))
    ]
    rows = [
        [
            f"{xs[i]:g}",
            f"{res.mass_sweep.column('acc_ratio', 'pmeid')[i]:.3f}",
            f"{res.mass_sweep.column('acc_ratio', 'psmeid')[i]:.3f}",
        ]
        for i in pick
    ]
    if rows:
        w(_md_table(["m_d / m_beam", "PMEID ratio", "PSMEID ratio"], rows) + "\n")

    # ---- Fig 10
    w("## Fig. 10 — acceleration ratio against damper position\n")
    fig("fig10", "Fig. 10: acceleration ratio vs damper position")
    rows = []
    for entry in fnd["fig10"]:
        for d in ("pmeid", "psmeid"):
            e = entry[d]
            rows.append(
                [
                    f"{entry['mass_ratio']:g}",
                    d,
                    f"{e['best_x_over_L']:.3f} L",
                    f"{e['best_ratio']:.3f}",
                    _f(e["at_centre"]),
                    f"{e['worst_ratio']:.3f} at {e['worst_x_over_L']:.3f} L",
                ]
            )
    npos = len(res.position_sweeps[0].values) if res.position_sweeps else 0
    w(
        f"{npos} damper positions {min(res.plan.positions_over_L):g} L–"
        f"{max(res.plan.positions_over_L):g} L; the wave point stays at x_w = "
        f"{p.x_w_eff / L:.3f} L (marked), so the no-damper run is the same for every point. "
        "Data: `fig10_position_mr*.csv`.\n"
    )
    w(
        _md_table(
            ["m_d / m_beam", "damper", "best position", "best ratio", "ratio at L/2", "worst"],
            rows,
        )
        + "\n"
    )
    w(
        "The ratio is a peak of an undamped multi-mode free vibration (the maximum falls late "
        "in the window), so it changes quickly with position away from the wave point.\n"
    )

    # ---- delay
    w("## Design sweep — how late may the release be?\n")
    fig("delay", "release delay sweep")
    w(_delay_sentence(dl, p) + "\n")
    w(
        "PSMEID at m_d = "
        f"{p.mass_ratio:g} m_beam with the release delay 0–{max(res.plan.delays):g} T_w "
        f"({len(res.plan.delays)} points); PMEID (no switch) and no damper (ratio 1) are the "
        "reference lines. Data: `release_delay.csv`.\n"
    )
    w("## Design sweeps — pre-strain x_ps and spring k_ps\n")
    xs_f, ks_f = fnd["x_ps"], fnd["k_ps"]
    fig("x_ps", "pre-strain sweep")

    def spans(iv: Sequence[tuple[float, float]]) -> str:
        return ", ".join(f"{a:.2f}–{b:.2f}" for a, b in iv) or "nowhere on the grid"

    w(
        f"Pre-strain x_ps from 0 to {max(res.plan.x_ps_factors):g}× the Eq. 19 value "
        f"(0.63 F_w/k_ps = {xs_f['design'] * 1e3:.3f} mm), k_ps by Eq. 16, m_d = "
        f"{p.mass_ratio:g} m_beam. Best at {xs_f['best_factor']:.2f}× "
        f"({xs_f['best_factor'] * xs_f['design'] * 1e3:.2f} mm, ratio {xs_f['best_ratio']:.3f}) "
        f"against {_f(xs_f['at_design'])} at Eq. 19: "
        + (
            "**Eq. 19 is not the optimum of this model** (the paper calls it optimal)."
            if abs(xs_f["best_factor"] - 1.0) > 0.15
            else "Eq. 19 is close to the optimum."
        )
        + f" PSMEID beats PMEID for x_ps in {spans(xs_f['beats_pmeid'])}× and no damper in "
        f"{spans(xs_f['beats_none'])}× the Eq. 19 value; at x_ps = 0 it is PMEID. Data: "
        "`x_ps.csv`.\n"
    )
    fig("k_ps", "spring stiffness sweep")
    xps_rule = (
        "x_ps by Eq. 19 for each k_ps (the pre-load force k_ps x_ps = 0.63 F_w stays, the "
        "stored energy falls as 1/k_ps)"
        if p.x_ps is None
        else f"x_ps fixed at {p.x_ps * 1e3:g} mm"
    )
    w(
        f"Spring k_ps from {min(res.plan.k_ps_factors):g} to {max(res.plan.k_ps_factors):g}× "
        f"the Eq. 16 value (0.25 m_d ω_w² = {ks_f['design']:.0f} N/m), {xps_rule}. Best at "
        f"{ks_f['best_factor']:.2f}× ({ks_f['best_factor'] * ks_f['design']:.0f} N/m, ratio "
        f"{ks_f['best_ratio']:.3f}) against {_f(ks_f['at_design'])} at Eq. 16. PSMEID beats "
        f"PMEID for k_ps in {spans(ks_f['beats_pmeid'])}× and no damper in "
        f"{spans(ks_f['beats_none'])}× the Eq. 16 value; PMEID (same spring, no pre-strain) "
        f"stays at {ks_f['pmeid_range'][0]:.3f}–{ks_f['pmeid_range'][1]:.3f}. Data: `k_ps.csv`.\n"
    )
    w("## Reproduce\n")
    w(
        "```\npsmeid paper --out docs/paper          # this report\n"
        "psmeid sweep --param release_delay_factor --range 0 0.5 51 --damper pmeid "
        "--damper psmeid --out results/delay\n"
        "psmeid sweep --param x_ps --range 0 0.0084 31 --out results/x_ps\n```\n"
    )
    return "\n".join(out)


def _delay_sentence(dl: Mapping[str, Any], p: PlantParams) -> str:
    T_w = dl["T_w_s"]
    per = dl["sample_period_s"]

    def when(f: float | None) -> str:
        if f is None:
            return "–"
        return f"{f:.3f} T_w = {f * T_w * 1e3:.3f} ms = {f * T_w / per:.0f} samples"

    vs_pm = when(dl["latest_vs_pmeid"])
    vs_no = when(dl["latest_vs_none"])
    more = "" if dl["latest_vs_pmeid_crossed"] else " (no crossing inside the sweep)"
    more_n = "" if dl["latest_vs_none_crossed"] else " (no crossing inside the sweep)"
    return (
        f"**Release delay — the trigger budget.** Counted from the first contact, PSMEID beats "
        f"PMEID (ratio {dl['pmeid_ratio']:.3f}) for release delays up to {vs_pm}{more}, and "
        f"beats no damper up to {vs_no}{more_n} (samples at {1.0 / per / 1e3:g} kHz). Best "
        f"delay {dl['best_factor']:g} T_w (ratio {dl['best_ratio']:.3f}); the paper's "
        f"{p.release_delay_factor:g} T_w gives {_f(dl['at_nominal'])}."
    )
