"""``psmeid simulate``: offline runs of none / PMEID / PSMEID and their peak table."""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np

from psmeid_ros.analysis.summary import format_table, summarize
from psmeid_ros.model.beam import modal_reduction
from psmeid_ros.model.simulate import SimResult, check_budget, resolve_params, simulate
from psmeid_ros.params.table import DAMPER_TYPES
from psmeid_ros.tools.common import (
    add_param_arguments,
    check_path,
    ensure_out_dir,
    params_from_args,
    print_raw_peak_note,
    staged_output,
)

__all__ = ["add_arguments", "run", "write_result"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_param_arguments(parser)
    parser.add_argument(
        "--damper",
        choices=DAMPER_TYPES,
        action="append",
        help="damper type (repeatable; default: none, pmeid and psmeid side by side)",
    )
    parser.add_argument("--t-end", type=float, default=None, help="simulated time, s")
    parser.add_argument("--out", default="results/simulate", help="output directory")
    parser.add_argument("--json", action="store_true", help="print the peak table as JSON")
    parser.add_argument("--no-plot", action="store_true", help="skip the PNG")


def write_result(result: SimResult, path: Path) -> None:
    """Write one run as ``.npz`` and ``.csv`` (columns = SimResult.SERIES, SI units)."""
    series = result.series()
    np.savez_compressed(path.with_suffix(".npz"), allow_pickle=False, **series)
    cols = np.column_stack([np.asarray(v, dtype=float) for v in series.values()])
    np.savetxt(
        path.with_suffix(".csv"),
        cols,
        delimiter=",",
        header=",".join(series),
        comments="",
        fmt="%.10g",
    )


def run(args: argparse.Namespace) -> int:
    params = params_from_args(args, t_end=args.t_end)
    dampers = list(dict.fromkeys(args.damper or DAMPER_TYPES))
    # before anything runs or is written (F_w: measured is one more run)
    check_budget(params, runs=len(dampers) + (params.F_w == "measured"))
    created = not check_path(args.out, "output directory").exists()
    out = ensure_out_dir(args.out)
    modes = modal_reduction(
        params.EI, params.rho * params.area, params.L, params.n_elements, params.n_modes
    )
    params = resolve_params(params, modes)
    results = {d: simulate(dataclasses.replace(params, damper=d), modes=modes) for d in dampers}
    summary = summarize(
        params, results, release_times={d: r.release_time for d, r in results.items()}
    )
    with staged_output(out, created=created) as stage:  # a full disk leaves nothing
        for damper, result in results.items():
            write_result(result, stage / damper)
        (stage / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        if not args.no_plot:
            from psmeid_ros.analysis.plots import plot_runs

            title = f"m_d/m_beam = {params.mass_ratio:g}"
            plot_runs(results, stage / "response.png", title=title)
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(format_table(summary))
        print(
            f"\nwrote {out}/ ({', '.join(dampers)}: .npz, .csv; summary.json"
            f"{'' if args.no_plot else ', response.png'})"
        )
    print_raw_peak_note(params)
    return 0
