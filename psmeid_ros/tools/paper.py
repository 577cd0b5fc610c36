"""``psmeid paper``: regenerate Table 2 and Figures 4–10 of the paper, the convergence
study and the paper's figures on the converged model, plus a report."""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from psmeid_ros.errors import ParameterError
from psmeid_ros.tools.common import (
    add_param_arguments,
    check_path,
    ensure_out_dir,
    params_from_args,
    staged_output,
)

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_param_arguments(parser)
    parser.add_argument("--out", default="results/paper", help="output directory")
    parser.add_argument(
        "--points",
        type=int,
        default=None,
        metavar="N",
        help="points per sweep (default: the full grids: 50 mass ratios, 39 positions, 51 "
        "delays, 31 x_ps, 17 k_ps; N >= 2 for a quick look)",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="N",
        help="local processes (default: one per core; 1 = no pool)",
    )
    parser.add_argument(
        "--no-progress",
        action="store_true",
        help="never show the phases and the progress bar (shown only on a terminal)",
    )


def _json_ready(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_ready(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _physics_link(out: Path) -> str | None:
    """The report's link to the checkout's docs/physics.md, relative to ``out``; None when
    the package runs outside a checkout (the report then names the file without a link)."""
    physics = Path(__file__).resolve().parents[2] / "docs" / "physics.md"
    if not physics.is_file():
        return None
    return Path(os.path.relpath(physics, out.resolve())).as_posix()


def run(args: argparse.Namespace) -> int:
    if args.points is not None and args.points < 2:
        raise ParameterError("--points", args.points, "an integer >= 2", "command line")
    if args.workers is not None and args.workers < 1:
        raise ParameterError("--workers", args.workers, "an integer >= 1", "command line")
    params = params_from_args(args)
    created = not check_path(args.out, "output directory").exists()
    out = ensure_out_dir(args.out)
    from psmeid_ros.analysis.figures import write_paper_figures
    from psmeid_ros.analysis.paper import PaperPlan, compute, render_report
    from psmeid_ros.analysis.progress import Phases

    plan = PaperPlan() if args.points is None else PaperPlan.coarse(args.points)
    progress = False if args.no_progress else None
    phases = Phases("psmeid paper", 7, progress=progress)
    start = time.perf_counter()
    res = compute(params, plan, workers=args.workers, progress=progress, phases=phases)
    with staged_output(out, created=created) as stage:  # a full disk leaves nothing
        with phases("the figures (PNG)"):
            figures = write_paper_figures(res, stage)
        c = res.converged
        with phases("the CSV files, paper.json and report.md"):
            for sweep in (
                res.mass_sweep,
                *res.position_sweeps,
                res.delay_sweep,
                res.x_ps_sweep,
                res.k_ps_sweep,
                c.mass_sweep,
                *c.position_sweeps,
                c.delay_sweep,
            ):
                sweep.write_csv(stage / f"{sweep.name}.csv")
            from psmeid_ros.tools.convergence import write_csv

            write_csv(stage / "convergence.csv", c.study.csv_rows())
            elapsed = time.perf_counter() - start
            command = f"psmeid paper --out {args.out}" + (
                f" --points {args.points}" if args.points is not None else ""
            )
            report = render_report(
                res, figures, command=command, elapsed_s=elapsed, physics_link=_physics_link(out)
            )
            (stage / "report.md").write_text(report, encoding="utf-8")
            numbers = {
                "table2": {
                    "fem_hz": res.table2.fem_hz,
                    "analytic_hz": res.table2.analytic_hz,
                    "paper_hz": res.table2.paper_hz,
                },
                "frf_peaks_hz": res.frf.peaks_hz,
                "fig7": res.fig7.__dict__,
                "findings": res.findings.as_dict() if res.findings else None,
                "convergence": res.converged.study.as_dict(),
                "bandwidth_ratios": res.converged.bandwidth_ratios,
                "n_runs": res.n_runs,
            }
            (stage / "paper.json").write_text(
                json.dumps(_json_ready(numbers), indent=2, default=float) + "\n", encoding="utf-8"
            )
    assert res.findings is not None
    dl = res.findings.delay
    print(f"Table 2 FEM [Hz]: {', '.join(f'{f:.3f}' for f in res.table2.fem_hz)}")
    rel = res.fig7.release_time_s
    print(
        f"T_w = {res.fig7.T_w_s * 1e3:.4f} ms, "
        f"release {'-' if rel is None else format(rel * 1e3, '.3f')} ms, "
        f"final damper velocity {res.fig7.final_damper_velocity_m_s:.3f} m/s (paper 2.4)"
    )
    variants = list(res.findings.variants.values())
    # the converged measure first: band-limited, finest model first; the raw peak last
    band_first = sorted(variants, key=lambda v: ("band" not in v.label, -v.n_modes))
    print(
        "PSMEID beats PMEID from the nominal release delay up to "
        + ", ".join(
            f"{v.label}: "
            + ("never" if v.delay.budget_vs_pmeid is None else f"{v.delay.budget_vs_pmeid:.3f}")
            for v in band_first
        )
        + " T_w (the band-limited ratio converges in n_modes, the raw peak does not; "
        + f"{res.params.n_modes} modes, raw, from no delay on: "
        + f"{'-' if dl.latest_vs_pmeid is None else format(dl.latest_vs_pmeid, '.3f')} T_w)"
    )
    total = time.perf_counter() - start
    print(f"wrote {Path(out) / 'report.md'} ({res.n_runs} runs, {total:.1f} s)")
    return 0
