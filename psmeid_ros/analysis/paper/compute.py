"""Every case of the paper in one batch of runs, on the paper's 5-mode model and on the
converged model, plus the convergence study: :func:`compute` -> :class:`PaperResults`.

Son et al. (2020), "A Novel Boat Shock Vibration Control using Momentum Exchange Principle
with Pre-Straining Spring Mechanism". Everything comes from the physics core
(:mod:`psmeid_ros.model`) with the conventions of docs/physics.md; nothing is tuned to the
paper. The acceleration ratio is max |a_tip| with the damper / without, both over the peak
window, the no-damper run having the same parameters; its band-limited twin uses the
accelerometer chain's low-pass (``acc_bandwidth_hz``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from psmeid_ros.analysis.convergence import (
    CONVERGED_N_ELEMENTS,
    CONVERGED_N_MODES,
    DEFAULT_ELEMENTS,
    DEFAULT_MODES,
    ConvergenceStudy,
    at_resolution,
    bandwidth_ratios,
    log_bandwidths,
    model_runs,
    run_convergence,
    spectra,
)
from psmeid_ros.analysis.paper.data import (
    Fig7Numbers,
    FRFData,
    ModeShapes,
    Spectrum,
    Table2,
    amplitude_spectrum,
    fig7_numbers,
    frf,
    mode_shapes,
    table2,
)
from psmeid_ros.analysis.paper.findings import (
    Findings,
    Variant,
    delay_finding,
    design_finding,
    fig6_findings,
    fig9_finding,
    fig10_findings,
    spectrum_shares,
)
from psmeid_ros.analysis.peaks import window_mask
from psmeid_ros.analysis.progress import Phases
from psmeid_ros.analysis.shock import ShockSpectrum
from psmeid_ros.analysis.summary import headline
from psmeid_ros.analysis.sweep import Runner, RunSeries, Sweep, SweepResult, run_sweeps
from psmeid_ros.params.physics import PlantParams
from psmeid_ros.params.table import RAYLEIGH_FORMS
from psmeid_ros.validation.check import rayleigh_damped

__all__ = ["ConvergedCases", "PaperPlan", "PaperResults", "compute", "findings"]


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
        converged_modes, converged_elements: the converged model's resolution.
        study_modes, study_elements: grids of the convergence study.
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
    converged_modes: int = CONVERGED_N_MODES
    converged_elements: int = CONVERGED_N_ELEMENTS
    study_modes: tuple[int, ...] = DEFAULT_MODES
    study_elements: tuple[int, ...] = DEFAULT_ELEMENTS

    @classmethod
    def coarse(cls, points: int) -> PaperPlan:
        """The same cases with ``points`` points per sweep (quick looks, tests); the
        convergence study on three resolutions each way."""
        n = max(2, points)
        return cls(
            mass_ratios=_grid(0.005, 0.25, n),
            positions_over_L=_grid(0.05, 1.0, n),
            delays=_grid(0.0, 0.5, n),
            x_ps_factors=_grid(0.0, 3.0, n),
            k_ps_factors=tuple(float(v) for v in np.round(np.geomspace(0.25, 4, n), 6)),
            study_modes=(5, 8, 12),
            study_elements=(16, 24, 32),
        )


@dataclass(frozen=True)
class ConvergedCases:
    """Figs. 6, 9, 10 and the release-delay sweep on the converged model, and the study.

    Attributes:
        params: the converged model (the paper's parameters at its resolution).
        responses, mass_sweep, position_sweeps, delay_sweep: as in :class:`PaperResults`.
        study: the convergence study on the paper's parameters.
        bandwidth_ratios: model label -> the band-limited ratio against the bandwidth.
        srs: model label -> damper -> shock response spectrum of the tip.
        headline: what converges on the converged model, PSMEID ÷ none
            (:func:`~psmeid_ros.analysis.summary.headline`).
        rayleigh: Rayleigh form (``elastic``, ``standard``) -> the same measures on the
            converged model with Rayleigh 2 % at the first and fourth elastic modes.
    """

    params: PlantParams
    responses: SweepResult
    mass_sweep: SweepResult
    position_sweeps: list[SweepResult]
    delay_sweep: SweepResult
    study: ConvergenceStudy
    bandwidth_ratios: dict[str, dict[str, list[float]]]
    srs: dict[str, dict[str, ShockSpectrum]]
    headline: dict[str, Any]
    rayleigh: dict[str, dict[str, Any]]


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
        converged: the converged model's cases and the convergence study.
        n_runs: simulations made.
        findings: the claims checked (:func:`findings`).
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
    converged: ConvergedCases
    n_runs: int = 0
    findings: Findings | None = None


_QUANTITIES = ("tip_displacement", "tip_velocity", "tip_acceleration")


def _figure_sweeps(params: PlantParams, plan: PaperPlan, tag: str) -> list[Sweep]:
    """Figs. 6, 9, 10 and the release-delay sweep of one model (labels end in ``tag``)."""
    first = params.with_overrides({"damper_mass_ratio": plan.response_ratios[0]}, "paper")
    return [
        Sweep(
            params,
            "damper_mass_ratio",
            tuple(plan.response_ratios),
            ("none", "pmeid", "psmeid"),
            label=f"responses{tag}",
            keep_series=True,
        ),
        Sweep(params, "damper_mass_ratio", plan.mass_ratios, label=f"fig9_mass_ratio{tag}"),
        *(
            Sweep(
                params.with_overrides({"damper_mass_ratio": r}, "paper"),
                "x_d",
                tuple(float(round(v * params.L, 12)) for v in plan.positions_over_L),
                label=f"fig10_position_mr{r:g}{tag}",
            )
            for r in plan.position_mass_ratios
        ),
        Sweep(first, "release_delay_factor", plan.delays, label=f"release_delay{tag}"),
    ]


def compute(
    params: PlantParams,
    plan: PaperPlan | None = None,
    *,
    runner: Runner | None = None,
    workers: int | None = None,
    progress: bool | None = None,
    phases: Phases | None = None,
) -> PaperResults:
    """Evaluate every case of the paper on both models (one parallel batch of runs).

    Args:
        params: base parameters (Table 1 with the docs/physics.md corrections by default).
        plan: grids (default: :class:`PaperPlan`).
        runner, workers, progress: as in :func:`psmeid_ros.analysis.sweep.run_sweeps`.
        phases: names the phases as they run (:class:`~psmeid_ros.analysis.progress.Phases`,
            five of them); None = silent.
    """
    plan = plan or PaperPlan()
    phase = phases or Phases("", progress=False)
    runs: list[RunSeries] = []

    def counting(specs: Sequence[Any]) -> list[RunSeries]:
        from psmeid_ros.analysis.sweep import run_specs

        out = (runner or (lambda s: run_specs(s, workers=workers, progress=progress)))(specs)
        runs.extend(out)
        return out

    with phase(f"the sweep grids of the {params.n_modes}- and {plan.converged_modes}-mode models"):
        converged = at_resolution(params, plan.converged_modes, plan.converged_elements)
        first = params.with_overrides({"damper_mass_ratio": plan.response_ratios[0]}, "paper")
        paper_sweeps = _figure_sweeps(params, plan, "")
        converged_sweeps = _figure_sweeps(converged, plan, f"_{plan.converged_modes}modes")
        for sweep in (*paper_sweeps, *converged_sweeps):
            sweep.points()  # the grids' parameter checks (modal reductions, stability)
    design = [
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
    with phase("the runs of every figure's sweep (both models)"):
        done = run_sweeps([*paper_sweeps, *converged_sweeps, *design], runner=counting)
    n = len(paper_sweeps)
    responses, mass, *positions, delay = done[:n]
    c_responses, c_mass, *c_positions, c_delay = done[n : 2 * n]
    xps, kps = done[2 * n :]

    with phase("Table 2, the FRF, the mode shapes, Fig. 7's numbers and the spectra"):
        p0 = responses.points[0]
        fig7 = fig7_numbers(p0, responses.run(0, "psmeid"), responses.run(0, "none"))
        free = responses.slam_free[0]
        mask = window_mask(free.t, p0.peak_window)
        spec: dict[str, dict[str, Spectrum]] = {}
        raw: dict[str, dict[str, Spectrum]] = {}
        for q in _QUANTITIES:
            spec[q], raw[q] = {}, {}
            for d in responses.dampers:
                run = responses.run(0, d)
                shock = (getattr(run, q) - getattr(free, q))[mask]
                t = run.t[mask]
                spec[q][d] = amplitude_spectrum(t, shock, pad_factor=plan.spectrum_pad)
                raw[q][d] = amplitude_spectrum(t, shock)
        modal = (table2(params), frf(params, zeta=plan.frf_zeta), mode_shapes(params))
    converged_cases = _converged_cases(
        params, converged, plan, (c_responses, c_mass, list(c_positions), c_delay), phase
    )
    res = PaperResults(
        params=p0,
        plan=plan,
        table2=modal[0],
        frf=modal[1],
        shapes=modal[2],
        responses=responses,
        fig7=fig7,
        spectra=spec,
        spectra_raw=raw,
        mass_sweep=mass,
        position_sweeps=list(positions),
        delay_sweep=delay,
        x_ps_sweep=xps,
        k_ps_sweep=kps,
        converged=converged_cases,
        n_runs=len(runs),
    )
    res.findings = findings(res)
    return res


def _converged_cases(
    params: PlantParams,
    converged: PlantParams,
    plan: PaperPlan,
    sweeps: tuple[SweepResult, SweepResult, list[SweepResult], SweepResult],
    phase: Phases,
) -> ConvergedCases:
    n_res = len(set(plan.study_modes)) + len(set(plan.study_elements))
    with phase(f"the convergence study ({n_res} resolutions x 3 dampers)"):
        study = run_convergence(
            params, plan.study_modes, plan.study_elements, progress=phase.wrap("resolution")
        )
    first = {
        f"{m.n_modes} modes": m.with_overrides({"damper_mass_ratio": plan.response_ratios[0]})
        for m in (params, converged)
    }
    bands = log_bandwidths(f_hi=min(20_000.0, 0.45 * params.sample_rate))
    ratios = {}
    srs = {}
    with phase(f"bandwidth ratios ({len(bands)} bands) and shock spectra of both models"):
        for label, p in first.items():
            runs, free = model_runs(p)
            ratios[label] = bandwidth_ratios(p, bands, runs, free)
            srs[label] = spectra(p, runs, free)
    with phase("the converged model's headline, undamped and with both Rayleigh forms"):
        conv = first[f"{converged.n_modes} modes"]
        head = headline(conv, model_runs(conv)[0])
        rayleigh = {}
        for form in RAYLEIGH_FORMS:
            damped = rayleigh_damped(dataclasses.replace(conv, rayleigh_form=form))
            rayleigh[form] = headline(damped, model_runs(damped)[0])
    responses, mass, positions, delay = sweeps
    return ConvergedCases(
        params=converged.with_overrides({"damper_mass_ratio": plan.response_ratios[0]}),
        responses=responses,
        mass_sweep=mass,
        position_sweeps=positions,
        delay_sweep=delay,
        study=study,
        bandwidth_ratios=ratios,
        srs=srs,
        headline=head,
        rayleigh=rayleigh,
    )


def _variant(
    label: str,
    params: PlantParams,
    key: str,
    sweeps: tuple[SweepResult, SweepResult, Sequence[SweepResult], SweepResult],
) -> Variant:
    responses, mass, positions, delay = sweeps
    return Variant(
        label=label,
        n_modes=params.n_modes,
        key=key,
        fig6=fig6_findings(responses),
        fig9=fig9_finding(mass, key),
        fig10=fig10_findings(positions, params, key),
        delay=delay_finding(delay, responses.points[0], key),
    )


def findings(res: PaperResults) -> Findings:
    """The comparisons with the paper's claims, as typed numbers."""
    p = res.params
    c = res.converged
    band = f"{p.acc_bandwidth_hz:g} Hz band"
    paper_sweeps = (res.responses, res.mass_sweep, res.position_sweeps, res.delay_sweep)
    conv_sweeps = (c.responses, c.mass_sweep, c.position_sweeps, c.delay_sweep)
    n5, nc = p.n_modes, c.params.n_modes
    variants = [
        _variant(f"{n5} modes, raw", p, "acc_ratio", paper_sweeps),
        _variant(f"{n5} modes, {band}", p, "acc_ratio_band", paper_sweeps),
        _variant(f"{nc} modes, raw", c.params, "acc_ratio", conv_sweeps),
        _variant(f"{nc} modes, {band}", c.params, "acc_ratio_band", conv_sweeps),
    ]
    paper = variants[0]
    return Findings(
        fig6=paper.fig6,
        fig9=paper.fig9,
        fig10=paper.fig10,
        delay=paper.delay,
        x_ps=design_finding(res.x_ps_sweep, p.x_ps_design),
        k_ps=design_finding(res.k_ps_sweep, p.k_ps_eff),
        fig8=spectrum_shares(res.spectra_raw),
        variants={v.label: v for v in variants},
    )
