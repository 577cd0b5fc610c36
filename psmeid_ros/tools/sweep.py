"""``psmeid sweep``: one parameter over a grid for one or more damper types; CSV + PNG."""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from psmeid_ros.errors import ParameterError
from psmeid_ros.params.table import DAMPER_TYPES
from psmeid_ros.tools.common import (
    add_param_arguments,
    check_path,
    ensure_out_dir,
    params_from_args,
    staged_output,
)

__all__ = ["MAX_VALUES", "add_arguments", "parse_values", "run"]

#: Most grid values of one sweep: each is a simulation per damper type (about 0.1-1 s
#: each), so 10,000 values is hours of work; more is refused before anything is computed.
MAX_VALUES = 10_000


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_param_arguments(parser)
    parser.add_argument(
        "--param",
        required=True,
        metavar="NAME",
        help="parameter to vary: any parameter-file key except 'damper' (e.g. damper_mass_ratio, "
        "x_d, k_ps, x_ps, release_delay_factor)",
    )
    grid = parser.add_mutually_exclusive_group(required=True)
    grid.add_argument("--values", nargs="+", metavar="V", help="the values (SI units)")
    grid.add_argument(
        "--range",
        nargs=3,
        metavar=("A", "B", "N"),
        help="N evenly spaced values from A to B inclusive",
    )
    parser.add_argument(
        "--damper",
        choices=DAMPER_TYPES,
        action="append",
        help="damper type (repeatable; default: pmeid and psmeid)",
    )
    parser.add_argument("--out", default="results/sweep", help="output directory")
    parser.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="N",
        help="local processes (default: one per core; 1 = no pool)",
    )
    parser.add_argument(
        "--scheduler",
        default=None,
        metavar="tcp://HOST:PORT",
        help="run on this Dask distributed scheduler instead of local processes "
        "(its workers need psmeid_ros installed)",
    )
    parser.add_argument(
        "--no-progress",
        action="store_true",
        help="never show the phases and the progress bar (shown only on a terminal)",
    )
    parser.add_argument("--no-plot", action="store_true", help="skip the PNG")


def parse_values(values: list[str] | None, rng: list[str] | None) -> list[Any]:
    """The grid from ``--values`` (YAML scalars) or ``--range A B N``.

    Raises:
        ParameterError: a malformed range.
    """
    import yaml

    if rng is not None:
        try:
            a, b = float(rng[0]), float(rng[1])
        except ValueError:
            raise ParameterError("--range", rng, "three numbers A B N", "command line") from None
        try:
            n = int(rng[2]) if len(rng[2]) <= 12 else 0
        except ValueError:
            n = 0
        if not 1 <= n <= MAX_VALUES or not (math.isfinite(a) and math.isfinite(b)):
            raise ParameterError(
                "--range",
                " ".join(v if len(v) <= 40 else v[:40] + "..." for v in rng),
                f"finite A, B and an integer N in [1, {MAX_VALUES}] (each value is one "
                "simulation per damper)",
                "command line",
            )
        return [float(v) for v in np.round(np.linspace(a, b, n), 12)]
    if values is not None and len(values) > MAX_VALUES:
        raise ParameterError(
            "--values", f"{len(values)} values", f"at most {MAX_VALUES}", "command line"
        )
    out: list[Any] = []
    for text in values or []:
        try:
            out.append(yaml.safe_load(text))
        except yaml.YAMLError:
            out.append(text)
    return out


def _cell(value: Any) -> str:
    if value is None:
        return "-"
    return f"{value:.4g}" if isinstance(value, float) else str(value)


#: Exit status of a sweep that lost runs (its computed rows written as ``.partial.csv``).
EXIT_INCOMPLETE = 3


def _keep_partial(exc: Any, out: Path, param: str, *, created: bool) -> int:
    """Write the rows of an incomplete sweep to ``<param>.partial.csv`` and say so in one
    line (exit status :data:`EXIT_INCOMPLETE`)."""
    res = exc.results[0]
    where = "no row was computed"
    if res.rows:
        with staged_output(out, created=created) as stage:
            res.write_csv(stage / f"{param}.partial.csv")
        where = f"the {exc.kept} computed value(s) are in {out / f'{param}.partial.csv'}"
    elif created:
        with contextlib.suppress(OSError):
            out.rmdir()
    print(f"psmeid: error: {exc}; {where}", file=sys.stderr)
    return EXIT_INCOMPLETE


def run(args: argparse.Namespace) -> int:
    from psmeid_ros.analysis.sweep import (
        Sweep,
        SweepIncompleteError,
        beneficial_intervals,
        run_sweep,
        sweepable_parameters,
    )

    if args.param not in sweepable_parameters():
        raise ParameterError(
            "--param", args.param, "one of " + ", ".join(sweepable_parameters()), "command line"
        )
    if args.workers is not None and args.workers < 1:
        raise ParameterError("--workers", args.workers, "an integer >= 1", "command line")
    values = parse_values(args.values, args.range)
    params = params_from_args(args)
    dampers = list(dict.fromkeys(args.damper or ("pmeid", "psmeid")))
    Sweep(params, args.param, tuple(values), tuple(dampers)).points()  # bad values: fail first
    from psmeid_ros.analysis.executors import make_runner

    progress = False if args.no_progress else None
    runner = make_runner(args.scheduler, workers=args.workers, progress=progress)
    created = not check_path(args.out, "output directory").exists()
    out = ensure_out_dir(args.out)  # after everything that can refuse the command
    from psmeid_ros.analysis.progress import Phases

    phases = Phases("psmeid sweep", 2 if args.no_plot else 3, progress=progress)
    start = time.perf_counter()
    try:
        with phases(
            f"{len(values) * len(dampers)} runs of {args.param} (and their no-damper runs)"
        ):
            res = run_sweep(params, args.param, values, dampers, runner=runner)
    except SweepIncompleteError as exc:  # the cluster went away: keep the rows computed
        return _keep_partial(exc, out, args.param, created=created)
    band = f"{params.acc_bandwidth_hz:g} Hz band"
    with staged_output(out, created=created) as stage:  # a full disk leaves nothing
        with phases(f"{args.param}.csv"):
            csv_path = res.write_csv(stage / f"{args.param}.csv")
        written = [csv_path.name]
        if not args.no_plot:
            from psmeid_ros.analysis.figures import plot_sweep_variants

            with phases(f"{args.param}.png"):
                png = plot_sweep_variants(
                    [
                        (res, "acc_ratio_band", "-", f"{band} (converges)"),
                        (res, "acc_ratio", "--", "raw peak (no converged value)"),
                    ],
                    stage / f"{args.param}.png",
                    title=f"Sweep of {args.param}: band-limited and raw acceleration ratio "
                    f"({params.n_modes} modes)",
                    dampers=dampers,
                )
            written.append(png.name)
    elapsed = time.perf_counter() - start
    head = [args.param, *(f"{d} band" for d in dampers), *(f"{d} raw" for d in dampers)]
    cols = [[_cell(v) for v in res.values]]
    cols += [[_cell(float(v)) for v in res.column("acc_ratio_band", d)] for d in dampers]
    cols += [[_cell(float(v)) for v in res.column("acc_ratio", d)] for d in dampers]
    widths = [max(len(h), *(len(c) for c in col)) for h, col in zip(head, cols, strict=True)]
    print(
        f"acceleration ratio max|a_tip| damper / none: band = through the "
        f"{params.acc_bandwidth_hz:g} Hz accelerometer low-pass (converges in n_modes), "
        "raw = the raw peak (does not)"
    )
    print("  ".join(h.rjust(w) for h, w in zip(head, widths, strict=True)))
    print("  ".join("-" * w for w in widths))
    for i in range(len(res.values)):
        print("  ".join(col[i].rjust(w) for col, w in zip(cols, widths, strict=True)))
    if all(isinstance(v, (int, float)) for v in res.values):
        x = res.x()
        for d in dampers:
            parts = []
            for key, name in (("acc_ratio_band", "band"), ("acc_ratio", "raw")):
                y = res.column(key, d)
                k = int(np.argmin(y))
                parts.append(f"{name} {y[k]:.4g} at {args.param} = {_cell(res.values[k])}")
            print(f"{d}: lowest ratio {', '.join(parts)}")
        if "psmeid" in dampers:
            for key, name in (("acc_ratio_band", band), ("acc_ratio", "raw peak")):
                ps = res.column(key, "psmeid")
                refs: dict[str, float | np.ndarray] = {"no damper": 1.0}
                if "pmeid" in dampers:
                    refs = {"PMEID": res.column(key, "pmeid"), **refs}
                for ref_name, ref in refs.items():
                    spans = beneficial_intervals(x, ps, ref)
                    text = ", ".join(f"{a:.4g}..{b:.4g}" for a, b in spans) or "nowhere on the grid"
                    print(f"PSMEID beats {ref_name} ({name}) for {args.param} in {text}")
    print(
        f"\nwrote {out}/ ({', '.join(written)}; {len(res.rows)} rows, {elapsed:.1f} s "
        "for the runs and the files)"
    )
    return 0
