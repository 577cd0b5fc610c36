"""Matplotlib figures of the paper reproduction and of sweeps (Agg backend, small PNGs).

Every function takes the pure numbers of :mod:`psmeid_ros.analysis.paper` or
:mod:`psmeid_ros.analysis.sweep` and writes one PNG (:func:`psmeid_ros.analysis.png.save_png`:
at least 120 dpi and 900 px wide, titled); axes carry SI units. The three dampers differ in
colour and line style (PMEID dashed over the wide grey "none": the two nearly coincide)
and, on sweeps, in marker.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from psmeid_ros.analysis.paper import (
    PAPER,
    FRFData,
    ModeShapes,
    PaperResults,
    Spectrum,
)
from psmeid_ros.analysis.png import SMALL_FONT, save_png
from psmeid_ros.analysis.sweep import RunSeries, SweepResult
from psmeid_ros.params.table import PHYSICS_SPECS

__all__ = [
    "COLORS",
    "LINESTYLES",
    "MARKERS",
    "plot_band_responses",
    "plot_fig7",
    "plot_frf",
    "plot_mode_shapes",
    "plot_responses",
    "plot_spectra",
    "plot_sweep",
    "plot_sweep_variants",
    "write_converged_figures",
    "write_paper_figures",
]

COLORS = {"none": "tab:gray", "pmeid": "tab:blue", "psmeid": "tab:red"}
LABELS = {"none": "no damper", "pmeid": "PMEID", "psmeid": "PSMEID"}
#: Line style per damper: PMEID (dashed) lies on the wide solid "none" and both stay visible.
LINESTYLES = {"none": "-", "pmeid": "--", "psmeid": "-"}
#: Marker per damper on sweeps.
MARKERS = {"none": "s", "pmeid": "^", "psmeid": "o"}
#: Line width per damper on time histories and spectra.
WIDTHS = {"none": 2.6, "pmeid": 1.2, "psmeid": 1.0}
#: PNGs are stored with an adaptive palette of this many colours (line plots need few;
#: about 4x smaller files than 24-bit RGB at no visible loss).
PALETTE_COLOURS = 128


def _save(fig: Figure, path: str | Path) -> Path:
    return save_png(fig, path, palette=PALETTE_COLOURS)


def plot_frf(data: FRFData, path: str | Path) -> Path:
    """Fig. 4: |receptance| and |accelerance| against frequency, log magnitude."""
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7, 5.6), sharex=True)
    ax1.semilogy(data.f_hz, np.abs(data.receptance), color="k", lw=1)
    ax2.semilogy(data.f_hz, np.abs(data.accelerance), color="k", lw=1)
    for f in data.peaks_hz:
        for ax in (ax1, ax2):
            ax.axvline(f, color="tab:red", lw=0.6, ls=":")
        ax1.annotate(
            f"{f:.1f} Hz", (f, ax1.get_ylim()[1]), fontsize=SMALL_FONT, ha="center", va="top"
        )
    ax1.set_ylabel("|H| tip disp./force [m/N]")
    ax2.set_ylabel("|−ω²H| [(m/s²)/N]")
    ax2.set_xlabel("frequency [Hz]")
    ax1.set_title(
        f"FRF: force at x = {data.x_force:g} m → tip (x = {data.x_response:g} m); "
        f"modal damping ζ = {data.zeta:g} (plot only)",
        fontsize=9,
    )
    ax2.set_xlim(0, data.f_hz.max())
    for ax in (ax1, ax2):
        ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    return _save(fig, path)


def plot_mode_shapes(shapes: ModeShapes, path: str | Path) -> Path:
    """Fig. 5: the rigid mode and the four lowest elastic modes, FEM vs analytic."""
    fig, ax = plt.subplots(figsize=(7, 4.2))
    x = shapes.x_m
    every = max(1, x.size // 24)
    for i in range(shapes.fem.shape[1]):
        (line,) = ax.plot(
            x, shapes.fem[:, i], lw=1.3, label=f"mode {i + 1}: {shapes.frequencies_hz[i]:.1f} Hz"
        )
        ax.plot(x[::every], shapes.analytic[::every, i], "o", ms=3, color=line.get_color())
    ax.axhline(0, color="k", lw=0.5)
    ax.plot([], [], "o", ms=3, color="k", label="analytic (dots)")
    ax.set_xlabel("position from the hinge x [m]")
    ax.set_ylabel("normalised displacement [–]")
    ax.set_title("Mode shapes, pinned at x = 0, free at x = L (FEM lines)", fontsize=9)
    ax.legend(fontsize=SMALL_FONT, ncol=2)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return _save(fig, path)


def plot_responses(
    runs: Mapping[str, RunSeries], free: RunSeries, path: str | Path, title: str
) -> Path:
    """Fig. 6: tip displacement, velocity, acceleration of none / PMEID / PSMEID."""
    fig, axes = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    t_free = free.t * 1e3
    for d, run in runs.items():
        t = run.t * 1e3
        kw = {"color": COLORS.get(d), "label": LABELS.get(d, d), "ls": LINESTYLES.get(d, "-")}
        wide = WIDTHS.get(d, 1.0)  # PMEID (dashed) is close to none: none stays visible
        axes[0].plot(t, run.tip_displacement * 1e3, lw=wide, **kw)
        axes[1].plot(t, run.tip_velocity, lw=wide, **kw)
        axes[2].plot(t, run.tip_acceleration, lw=wide if d == "none" else 0.8, **kw)
    axes[0].plot(t_free, free.tip_displacement * 1e3, "k:", lw=1, label="slam-free")
    axes[1].plot(t_free, free.tip_velocity, "k:", lw=1, label="slam-free")
    axes[0].set_ylabel("tip displacement [mm]")
    axes[1].set_ylabel("tip velocity [m/s]")
    axes[2].set_ylabel("tip acceleration [m/s²]")
    axes[2].set_xlabel("time since first contact [ms]")
    axes[0].set_title(title, fontsize=9)
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=SMALL_FONT, loc="best")
    fig.tight_layout()
    return _save(fig, path)


def plot_fig7(res: PaperResults, path: str | Path, t_max_s: float = 4e-3) -> Path:
    """Fig. 7: wave and damper contact forces and the damper velocity, PSMEID."""
    run = res.responses.run(0, "psmeid")
    n7 = res.fig7
    m = run.t <= t_max_s
    t = run.t[m] * 1e3
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7, 5.6), sharex=True)
    ax1.plot(t, run.wave_force[m], color="tab:green", lw=1.2, label="wave contact force")
    ax1.plot(t, run.damper_force[m], color="tab:red", lw=1.2, label="damper contact force")
    ax2.plot(t, run.damper_velocity[m], color="tab:red", lw=1.2, label="damper mass velocity v_d")
    ax2.axhline(
        PAPER["final_damper_velocity_m_s"],
        color="k",
        ls="--",
        lw=0.8,
        label=f"paper: {PAPER['final_damper_velocity_m_s']} m/s",
    )
    ax2.axhline(
        n7.final_damper_velocity_m_s,
        color="tab:red",
        ls=":",
        lw=0.8,
        label=f"model at {res.params.peak_window[1] * 1e3:g} ms: "
        f"{n7.final_damper_velocity_m_s:.2f} m/s",
    )
    for ax in (ax1, ax2):
        if n7.release_time_s is not None:
            ax.axvline(n7.release_time_s * 1e3, color="tab:purple", lw=0.8, ls="-.")
        ax.axvline(n7.T_w_s * 1e3, color="tab:gray", lw=0.8, ls="--")
        ax.axvline(n7.T_w_s / 2 * 1e3, color="tab:gray", lw=0.6, ls=":")
        ax.grid(True, alpha=0.3)
    # the vertical lines' labels sit above the plot box, clear of every curve
    above = ax1.get_xaxis_transform()
    marks = [(n7.T_w_s / 2 * 1e3, "T_w/2", "tab:gray"), (n7.T_w_s * 1e3, "T_w", "k")]
    if n7.release_time_s is not None:
        marks.insert(0, (n7.release_time_s * 1e3, "release", "tab:purple"))
    for x, name, colour in marks:
        ax1.text(
            x,
            1.01,
            f"{name} {x:.3f} ms",
            transform=above,
            fontsize=SMALL_FONT,
            color=colour,
            ha="center",
            va="bottom",
        )
    ax1.set_ylabel("contact compression [N]")
    ax2.set_ylabel("damper velocity [m/s]")
    ax2.set_xlabel("time since first contact [ms]")
    fig.suptitle(
        f"Fig. 7: PSMEID contact forces and damper velocity, m_d = {res.params.mass_ratio:g} "
        "m_beam",
        fontsize=10,
    )
    ax1.legend(fontsize=SMALL_FONT, loc="center right")
    ax2.legend(fontsize=SMALL_FONT, loc="lower right")
    fig.tight_layout()
    return _save(fig, path)


def plot_spectra(
    spectra: Mapping[str, Mapping[str, Spectrum]], path: str | Path, title: str, f_max: float = 3000
) -> Path:
    """Fig. 8: amplitude spectra of tip displacement, velocity, acceleration."""
    rows = (
        ("tip_displacement", "displacement [m]"),
        ("tip_velocity", "velocity [m/s]"),
        ("tip_acceleration", "acceleration [m/s²]"),
    )
    fig, axes = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    for ax, (q, ylabel) in zip(axes, rows, strict=True):
        for d, s in spectra[q].items():
            keep = (s.f_hz <= f_max) & (s.amplitude > 0)
            ax.semilogy(
                s.f_hz[keep],
                s.amplitude[keep],
                color=COLORS.get(d),
                ls=LINESTYLES.get(d, "-"),
                lw=WIDTHS.get(d, 1.0),
                label=LABELS.get(d, d),
            )
        ax.set_ylabel(f"amplitude, {ylabel}", fontsize=8)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=SMALL_FONT)
    axes[-1].set_xlabel("frequency [Hz]")
    axes[-1].set_xlim(0, f_max)
    axes[0].set_title(title, fontsize=9)
    fig.tight_layout()
    return _save(fig, path)


def _axis_label(param: str) -> str:
    spec = PHYSICS_SPECS.get(param)
    unit = f" [{spec.unit}]" if spec and spec.unit else ""
    return f"{param}{unit}"


def plot_sweep(
    results: Sequence[SweepResult],
    path: str | Path,
    *,
    key: str = "acc_ratio",
    x_scale: float = 1.0,
    x_label: str | None = None,
    title: str = "",
    markers: Mapping[str, float] | None = None,
    references: Mapping[str, float] | None = None,
    styles: Sequence[str] = ("-", "--", ":", "-."),
    legends: Sequence[str] | None = None,
    log_x: bool = False,
) -> Path:
    """One measure against the swept value, one curve per damper type (and per result).

    Args:
        results: sweeps of the same parameter (e.g. at two mass ratios).
        path: PNG file.
        key: the column to plot (default: the acceleration ratio).
        x_scale: the x axis shows value / x_scale (e.g. L for positions).
        x_label: axis label (default: the parameter and its unit).
        title: figure title.
        markers: label -> x (already scaled) drawn as vertical lines.
        references: label -> y drawn as horizontal lines.
        styles: line style per result.
        legends: legend suffix per result (default: the results' labels when several).
        log_x: logarithmic x axis.
    """
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for k, res in enumerate(results):
        x = res.x() / x_scale
        if legends is not None:
            suffix = f" ({legends[k]})"
        else:
            suffix = f" ({res.label})" if len(results) > 1 and res.label else ""
        for d in res.dampers:
            ax.plot(
                x,
                res.column(key, d),
                ls=styles[k % len(styles)],
                marker=MARKERS.get(d, "o"),
                markevery=max(1, len(x) // 15),  # a few markers: dense ones hide the line
                ms=3.5,
                lw=1.2,
                color=COLORS.get(d),
                label=LABELS.get(d, d) + suffix,
            )
    for label, y in (references or {}).items():
        ax.axhline(y, color="k", lw=0.8, ls="--", label=label)
    for label, xv in (markers or {}).items():
        ax.axvline(xv, color="tab:green", lw=1, ls="-.", label=label)
    if log_x:
        from matplotlib.ticker import FixedLocator, FormatStrFormatter, NullFormatter

        ax.set_xscale("log")
        lo, hi = ax.get_xlim()
        ticks = [2.0**k for k in range(-10, 11) if lo <= 2.0**k <= hi]
        ax.xaxis.set_major_locator(FixedLocator(ticks))
        ax.xaxis.set_major_formatter(FormatStrFormatter("%g"))
        ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel(x_label or _axis_label(results[0].param))
    ax.set_ylabel(
        "acceleration ratio max|a_tip| damper / none" if key == "acc_ratio" else key, fontsize=8
    )
    if title:
        ax.set_title(title, fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=SMALL_FONT)
    fig.tight_layout()
    return _save(fig, path)


def plot_band_responses(
    models: Mapping[str, Mapping[str, RunSeries]], bandwidth_hz: float, path: str | Path
) -> Path:
    """Fig. 6a's tip acceleration on each model: raw (thin) and band-limited (thick)."""
    from psmeid_ros.analysis.shock import band_limited

    fig, axes = plt.subplots(len(models), 1, figsize=(7, 3.2 * len(models)), sharex=True)
    axes = np.atleast_1d(axes)
    for ax, (label, runs) in zip(axes, models.items(), strict=True):
        for d, run in runs.items():
            t = run.t * 1e3
            ls = LINESTYLES.get(d, "-")
            ax.plot(t, run.tip_acceleration, color=COLORS.get(d), ls=ls, lw=0.5, alpha=0.6)
            ax.plot(
                t,
                band_limited(run.t, run.tip_acceleration, bandwidth_hz),
                color=COLORS.get(d),
                ls=ls,
                lw=3.2 if d == "none" else 1.6,  # PMEID (dashed) lies on top of none
                label=f"{LABELS.get(d, d)}, {bandwidth_hz:g} Hz band",
            )
        ax.set_ylabel("tip acceleration [m/s²]")
        ax.set_title(f"{label}: raw (thin) and band-limited (thick)", fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=SMALL_FONT, loc="best")
    axes[-1].set_xlabel("time since first contact [ms]")
    fig.tight_layout()
    return _save(fig, path)


def plot_sweep_variants(
    curves: Sequence[tuple[SweepResult, str, str, str]],
    path: str | Path,
    *,
    x_scale: float = 1.0,
    x_label: str | None = None,
    title: str = "",
    markers: Mapping[str, float] | None = None,
    dampers: Sequence[str] = ("pmeid", "psmeid"),
) -> Path:
    """The dampers' curves of several (sweep, metric key, line style, legend) variants."""
    fig, ax = plt.subplots(figsize=(10, 4.8))
    for sweep, key, ls, legend in curves:
        x = sweep.x() / x_scale
        for d in dampers:
            if d in sweep.dampers:
                ax.plot(
                    x,
                    sweep.column(key, d),
                    ls=ls,
                    lw=1.8 if "band" in key else 0.9,
                    marker=MARKERS[d] if "band" in key else None,
                    markevery=max(1, len(x) // 15),
                    ms=3.5,
                    color=COLORS[d],
                    label=f"{LABELS[d]}, {legend}",
                )
    ax.axhline(1.0, color="k", lw=0.8, ls="--", label="no damper")
    for label, xv in (markers or {}).items():
        ax.axvline(xv, color="tab:green", lw=1, ls="-.", label=label)
    ax.set_xlabel(x_label or _axis_label(curves[0][0].param))
    ax.set_ylabel("acceleration ratio damper / none", fontsize=8)
    if title:
        ax.set_title(title, fontsize=9)
    ax.grid(True, alpha=0.3)
    # beside the axes: inside, eight curves leave no free corner
    ax.legend(fontsize=SMALL_FONT, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0)
    fig.tight_layout()
    return _save(fig, path)


def _variant_curves(
    res: PaperResults, pick: str, index: int = 0
) -> list[tuple[SweepResult, str, str, str]]:
    """The four variants of one sweep: 5-mode / converged x raw / band."""
    c = res.converged
    paper = {"fig9": res.mass_sweep, "delay": res.delay_sweep}
    conv = {"fig9": c.mass_sweep, "delay": c.delay_sweep}
    if pick == "fig10":
        paper["fig10"], conv["fig10"] = res.position_sweeps[index], c.position_sweeps[index]
    n5, nc = res.params.n_modes, c.params.n_modes
    band = f"{res.params.acc_bandwidth_hz:g} Hz band"
    return [
        (paper[pick], "acc_ratio", "--", f"{n5} modes raw"),
        (paper[pick], "acc_ratio_band", "--", f"{n5} modes {band}"),
        (conv[pick], "acc_ratio", "-", f"{nc} modes raw"),
        (conv[pick], "acc_ratio_band", "-", f"{nc} modes {band}"),
    ]


def write_converged_figures(res: PaperResults, out: str | Path) -> dict[str, str]:
    """The convergence section's figures; returns key -> file name."""
    from psmeid_ros.analysis import convergence_figures as cf

    d = Path(out)
    p, c = res.params, res.converged
    names = {
        "convergence": cf.plot_convergence(c.study, d / "convergence.png").name,
        "bandwidth": cf.plot_bandwidth_ratios(
            c.bandwidth_ratios, p.acc_bandwidth_hz, d / "bandwidth.png"
        ).name,
        "srs": cf.plot_srs(c.srs, d / "srs.png").name,
    }
    models = {
        f"{p.n_modes} modes": {dm: res.responses.run(0, dm) for dm in res.responses.dampers},
        f"{c.params.n_modes} modes": {dm: c.responses.run(0, dm) for dm in c.responses.dampers},
    }
    names["fig6_converged"] = plot_band_responses(
        models, p.acc_bandwidth_hz, d / f"fig6_converged_mr{p.mass_ratio:g}.png"
    ).name
    names["fig9_converged"] = plot_sweep_variants(
        _variant_curves(res, "fig9"),
        d / "fig9_converged.png",
        x_label="damper mass ratio m_d / m_beam [–]",
        title="Fig. 9 on both models, raw and band-limited acceleration ratio",
    ).name
    names["fig10_converged"] = plot_sweep_variants(
        _variant_curves(res, "fig10"),
        d / "fig10_converged.png",
        x_scale=p.L,
        x_label="damper position x_d / L [–]",
        title=f"Fig. 10 (m_d = {res.plan.position_mass_ratios[0]:g} m_beam) on both models",
        markers={f"x_w = {p.x_w_eff / p.L:g} L": p.x_w_eff / p.L},
    ).name
    names["delay_converged"] = plot_sweep_variants(
        _variant_curves(res, "delay"),
        d / "release_delay_converged.png",
        x_label="release delay after first contact [T_w]",
        title="Release-delay budget on both models",
        markers={f"paper: {p.release_delay_factor:g} T_w": p.release_delay_factor},
    ).name
    return names


def write_paper_figures(res: PaperResults, out: str | Path) -> dict[str, str]:
    """Write every figure of the report into ``out``; returns key -> file name."""
    d = Path(out)
    p = res.params
    names: dict[str, str] = {}

    def keep(key: str, written: Path) -> None:
        names[key] = written.name

    keep("fig4", plot_frf(res.frf, d / "fig4_frf.png"))
    keep("fig5", plot_mode_shapes(res.shapes, d / "fig5_mode_shapes.png"))
    for i, key in enumerate(("fig6a", "fig6b")):
        if i >= len(res.responses.values):
            break
        runs = {dm: res.responses.run(i, dm) for dm in res.responses.dampers}
        ratio = float(res.responses.values[i])
        keep(
            key,
            plot_responses(
                runs,
                res.responses.slam_free[i],
                d / f"{key}_response_mr{ratio:g}.png",
                f"Fig. 6({'ab'[i]}): tip response, m_d = {ratio:g} m_beam "
                f"(dotted: slam-free motion)",
            ),
        )
    keep("fig7", plot_fig7(res, d / "fig7_forces_damper_velocity.png"))
    keep(
        "fig8",
        plot_spectra(
            res.spectra,
            d / "fig8_spectra.png",
            f"Amplitude spectra of the tip shock response, m_d = {p.mass_ratio:g} m_beam, "
            f"rectangular window over {p.peak_window[1] * 1e3:g} ms",
        ),
    )
    keep(
        "fig9",
        plot_sweep(
            [res.mass_sweep],
            d / "fig9_mass_ratio.png",
            x_label="damper mass ratio m_d / m_beam [–]",
            title="Acceleration ratio against damper mass (k_ps, x_ps by Eqs. 16, 19)",
            references={"no damper": 1.0},
        ),
    )
    keep(
        "fig10",
        plot_sweep(
            res.position_sweeps,
            d / "fig10_position.png",
            x_scale=p.L,
            x_label="damper position x_d / L [–] (hinge at 0, tip at 1)",
            title="Acceleration ratio against damper position",
            markers={f"wave impact x_w = {p.x_w_eff / p.L:g} L": p.x_w_eff / p.L},
            references={"no damper": 1.0},
            legends=[f"m_d = {s.points[0].mass_ratio:g} m_beam" for s in res.position_sweeps],
        ),
    )
    keep(
        "delay",
        plot_sweep(
            [res.delay_sweep],
            d / "release_delay.png",
            x_label="release delay after first contact [T_w]",
            title=f"Release-delay sweep, m_d = {p.mass_ratio:g} m_beam "
            f"(T_w = {p.T_w * 1e3:.3f} ms)",
            markers={f"paper: {p.release_delay_factor:g} T_w": p.release_delay_factor},
            references={"no damper": 1.0},
        ),
    )
    keep(
        "x_ps",
        plot_sweep(
            [res.x_ps_sweep],
            d / "x_ps.png",
            x_scale=p.x_ps_design,
            x_label=f"pre-strain x_ps / Eq. 19 value ({p.x_ps_design * 1e3:.3f} mm) [–]",
            title=f"Pre-strain sweep, m_d = {p.mass_ratio:g} m_beam, k_ps by Eq. 16",
            markers={"Eq. 19": 1.0},
            references={"no damper": 1.0},
        ),
    )
    keep(
        "k_ps",
        plot_sweep(
            [res.k_ps_sweep],
            d / "k_ps.png",
            x_scale=p.k_ps_eff,
            x_label=f"spring k_ps / Eq. 16 value ({p.k_ps_eff:.0f} N/m) [–]",
            title=f"Spring sweep, m_d = {p.mass_ratio:g} m_beam"
            + (", x_ps by Eq. 19" if p.x_ps is None else ""),
            markers={"Eq. 16": 1.0},
            references={"no damper": 1.0},
            log_x=True,
        ),
    )
    names.update(write_converged_figures(res, d))
    return names
