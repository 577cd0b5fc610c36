"""Figures of the convergence study, the bandwidth ratios and the SRS (Agg; PNG files)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.figure import Figure

from psmeid_ros.analysis.convergence import ConvergenceStudy
from psmeid_ros.analysis.plots import COLORS
from psmeid_ros.analysis.png import SMALL_FONT, save_png
from psmeid_ros.analysis.shock import ShockSpectrum

__all__ = ["plot_bandwidth_ratios", "plot_convergence", "plot_srs"]

_PANELS: tuple[tuple[str, str, float], ...] = (
    ("max_abs_tip_acc_m_s2", "max |a_tip| raw [m/s²]", 1.0),
    ("max_abs_tip_acc_band_m_s2", "max |a_tip| band-limited [m/s²]", 1.0),
    ("acc_ratio", "acc ratio raw (damper / none)", 1.0),
    ("acc_ratio_band", "acc ratio band-limited", 1.0),
    ("shock_max_tip_vel_m_s", "shock velocity [mm/s]", 1e3),
    ("shock_max_tip_disp_m", "shock displacement [µm]", 1e6),
)


def _save(fig: Figure, path: str | Path) -> Path:
    fig.tight_layout()
    return save_png(fig, path)


def plot_convergence(study: ConvergenceStudy, path: str | Path) -> Path:
    """Each metric against n_modes (solid) and n_elements (dashed, top axis labels)."""
    fig, axes = plt.subplots(3, 2, figsize=(10, 9))
    modes = study.study("modes")
    elements = study.study("elements")
    for ax, (metric, label, scale) in zip(axes.ravel(), _PANELS, strict=True):
        for damper in ("none", "pmeid", "psmeid"):
            if metric.startswith("acc_ratio") and damper == "none":
                continue
            xs = [p.n_modes for p in modes]
            ys = [p.value(damper, metric) for p in modes]
            ax.plot(
                xs,
                [float("nan") if y is None else y * scale for y in ys],
                "o-",
                color=COLORS[damper],
                ms=3,
                label=f"{damper} vs n_modes",
            )
        ax.set_xlabel(f"n_modes (n_elements = {modes[-1].n_elements})" if modes else "n_modes")
        ax.set_ylabel(label, fontsize=8)
        ax.grid(True, alpha=0.3)
        if elements:
            twin = ax.twiny()
            for damper in ("none", "pmeid", "psmeid"):
                if metric.startswith("acc_ratio") and damper == "none":
                    continue
                ys = [p.value(damper, metric) for p in elements]
                twin.plot(
                    [p.n_elements for p in elements],
                    [float("nan") if y is None else y * scale for y in ys],
                    "s--",
                    color=COLORS[damper],
                    ms=3,
                    alpha=0.5,
                )
            twin.set_xlabel(
                f"n_elements (dashed; n_modes = {elements[0].n_modes})", fontsize=SMALL_FONT
            )
            twin.tick_params(labelsize=7)
    axes[0, 0].legend(fontsize=SMALL_FONT)
    fig.suptitle(
        f"convergence: band {study.base.acc_bandwidth_hz:g} Hz, tolerance {study.tol:.0%}",
        fontsize=10,
    )
    return _save(fig, path)


def plot_bandwidth_ratios(
    ratios: Mapping[str, Mapping[str, Sequence[float]]], bandwidth_hz: float, path: str | Path
) -> Path:
    """Band-limited acceleration ratio (damper / none) against the accelerometer bandwidth:
    of the tip acceleration (thick) and of the shock acceleration (run - slam-free, thin)."""
    fig, ax = plt.subplots(figsize=(8, 4.5))
    styles = ("--", "-")
    for (label, r), ls in zip(ratios.items(), styles, strict=False):
        for d in ("pmeid", "psmeid"):
            ax.semilogx(
                r["bandwidth_hz"], r[d], ls, color=COLORS[d], lw=1.6, label=f"{d.upper()}, {label}"
            )
            ax.semilogx(
                r["bandwidth_hz"],
                r[f"{d}_shock"],
                ls,
                color=COLORS[d],
                lw=0.7,
                alpha=0.7,
                label=f"{d.upper()} shock acc., {label}",
            )
    ax.axhline(1.0, color="k", lw=0.8)
    ax.axvline(
        bandwidth_hz, color="tab:green", lw=0.8, ls=":", label=f"default {bandwidth_hz:g} Hz"
    )
    ax.set_xlabel("accelerometer bandwidth (4th-order Butterworth corner) [Hz]")
    ax.set_ylabel("max |a_tip band| damper / none")
    ax.set_title(
        "Band-limited acceleration ratio against the accelerometer bandwidth "
        "(thick: tip, thin: shock)",
        fontsize=10,
    )
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=SMALL_FONT)
    return _save(fig, path)


def plot_srs(spectra: Mapping[str, Mapping[str, ShockSpectrum]], path: str | Path) -> Path:
    """Maximax SRS and pseudo-velocity of none / PMEID / PSMEID for each model."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    styles = ("--", "-")
    for (label, by_damper), ls in zip(spectra.items(), styles, strict=False):
        for d, s in by_damper.items():
            lw = 3.0 if d == "none" else 1.2  # PMEID lies on top of none
            # the model in the line style, PMEID's markers keep it apart from none
            kw = {"color": COLORS[d], "lw": lw, "ls": ls}
            if d == "pmeid":
                kw.update(marker="^", ms=3, markevery=max(1, len(s.f_hz) // 25))
            axes[0].loglog(s.f_hz, s.max_abs_acc_m_s2, label=f"{d}, {label}", **kw)
            axes[1].loglog(s.f_hz, s.pseudo_velocity_m_s * 1e3, **kw)
    zeta = next(iter(next(iter(spectra.values())).values())).zeta
    axes[0].set_ylabel(f"SRS max |absolute acceleration| [m/s²], ζ = {zeta:g}")
    axes[1].set_ylabel("pseudo-velocity [mm/s]")
    for ax in axes:
        ax.set_xlabel("oscillator natural frequency [Hz]")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=SMALL_FONT)
    fig.suptitle("shock response spectra of the tip's shock acceleration (run − slam-free)")
    return _save(fig, path)
