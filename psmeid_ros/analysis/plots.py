"""Matplotlib figures of runs (Agg backend; PNG files)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from psmeid_ros.analysis.peaks import Series
from psmeid_ros.analysis.png import SMALL_FONT, save_png

__all__ = ["COLORS", "LINESTYLES", "plot_runs"]

COLORS = {"none": "tab:gray", "pmeid": "tab:blue", "psmeid": "tab:red"}
#: PMEID (dashed) lies on the wide solid "none": both stay visible.
LINESTYLES = {"none": "-", "pmeid": "--", "psmeid": "-"}
WIDTHS = {"none": 2.6, "pmeid": 1.2, "psmeid": 1.0}


def plot_runs(runs: Mapping[str, Series], path: str | Path, title: str = "") -> Path:
    """Tip displacement, velocity, acceleration and contact forces of several runs.

    Args:
        runs: label -> sampled run (label's damper type picks the colour).
        path: PNG file to write.
        title: figure title.
    """
    fig, axes = plt.subplots(4, 1, figsize=(8, 10), sharex=True)
    for label, run in runs.items():
        kind = label.split()[0]
        kw = {"color": COLORS.get(kind), "ls": LINESTYLES.get(kind, "-")}
        lw = WIDTHS.get(kind, 1.0)
        t_ms = run.t * 1e3
        axes[0].plot(t_ms, run.tip_displacement * 1e3, label=label, lw=lw, **kw)
        axes[1].plot(t_ms, run.tip_velocity, label=label, lw=lw, **kw)
        axes[2].plot(t_ms, run.tip_acceleration, label=label, lw=lw, **kw)
        axes[3].plot(t_ms, run.wave_force, label=f"{label}: wave", lw=lw, **kw)
        damper_force = getattr(run, "damper_force", None)
        if damper_force is not None and kind != "none":
            axes[3].plot(
                t_ms, damper_force, ls=":", color=kw["color"], lw=1.4, label=f"{label}: damper"
            )
    axes[0].set_ylabel("tip displacement [mm]")
    axes[1].set_ylabel("tip velocity [m/s]")
    axes[2].set_ylabel("tip acceleration [m/s²]")
    axes[3].set_ylabel("contact compression [N]")
    axes[3].set_xlabel("time since first contact [ms]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=SMALL_FONT, loc="best")
    fig.suptitle(title or "tip response and contact forces")
    fig.tight_layout()
    return save_png(fig, path)
