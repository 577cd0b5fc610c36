"""Matplotlib figures of runs (Agg backend; PNG files)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from psmeid_ros.analysis.peaks import Series

__all__ = ["plot_runs"]

COLORS = {"none": "tab:gray", "pmeid": "tab:blue", "psmeid": "tab:red"}


def plot_runs(runs: Mapping[str, Series], path: str | Path, title: str = "") -> Path:
    """Tip displacement, velocity, acceleration and contact forces of several runs.

    Args:
        runs: label -> sampled run (label's damper type picks the colour).
        path: PNG file to write.
        title: figure title.
    """
    fig, axes = plt.subplots(4, 1, figsize=(8, 10), sharex=True)
    for label, run in runs.items():
        color = COLORS.get(label.split()[0])
        t_ms = run.t * 1e3
        axes[0].plot(t_ms, run.tip_displacement * 1e3, label=label, color=color, lw=1)
        axes[1].plot(t_ms, run.tip_velocity, label=label, color=color, lw=1)
        axes[2].plot(t_ms, run.tip_acceleration, label=label, color=color, lw=0.8)
        axes[3].plot(t_ms, run.wave_force, label=f"{label}: wave", color=color, lw=1)
        damper_force = getattr(run, "damper_force", None)
        if damper_force is not None and label.split()[0] != "none":
            axes[3].plot(t_ms, damper_force, ls="--", color=color, lw=1, label=f"{label}: damper")
    axes[0].set_ylabel("tip displacement [mm]")
    axes[1].set_ylabel("tip velocity [m/s]")
    axes[2].set_ylabel("tip acceleration [m/s²]")
    axes[3].set_ylabel("contact compression [N]")
    axes[3].set_xlabel("time since first contact [ms]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out
