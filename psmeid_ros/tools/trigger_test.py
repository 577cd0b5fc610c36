"""``psmeid trigger-test <bag>``: the pure trigger core against a recorded plant stream.

The recorded samples are fed tick by tick (sample index = tick) through a fresh
:class:`~psmeid_ros.trigger.core.TriggerCore`, the decisions compared with the release
command in the bag, then every perturbation of the standard matrix is judged against its
expectation. Exit status 0 when everything passes, 1 when a check fails, 2 on bad input.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from psmeid_ros.analysis.trigger_test import (
    default_cases,
    format_report,
    margin_sweep,
    run_cases,
    stream_from_arrays,
)
from psmeid_ros.errors import ParameterError
from psmeid_ros.params.nodes import validate_node_values
from psmeid_ros.params.physics import PlantParams
from psmeid_ros.params.sources import node_fqn, read_param_file, split_physics
from psmeid_ros.params.table import NODE_KEYS, TRIGGER_CORE_KEYS, TRIGGER_NODE
from psmeid_ros.tools.common import DEFAULT_PARAMS, add_trigger_core_arguments
from psmeid_ros.trigger.core import TriggerParams

__all__ = ["add_arguments", "load_stream", "run", "trigger_params_for"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag", help="bag directory or .mcap file recorded by psmeid run")
    parser.add_argument(
        "--params",
        default=None,
        metavar="FILE",
        help="parameter file whose psmeid_trigger section is the trigger "
        "configuration (default: params/paper.yaml); for a bag without its own run "
        "parameters, also the run's physics (such a bag is refused without it)",
    )
    add_trigger_core_arguments(parser)
    parser.add_argument("--seed", type=int, default=0, help="seed of the random perturbations")
    parser.add_argument("--no-perturb", action="store_true", help="only the clean stream")
    parser.add_argument(
        "--sweep",
        action="store_true",
        help="threshold/debounce grid: margin between no-slam level and slam",
    )
    parser.add_argument(
        "--quiet-bag",
        default=None,
        help="a no-slam recording for --sweep (default: the bag before onset)",
    )
    parser.add_argument(
        "--thresholds",
        type=float,
        nargs="+",
        default=None,
        help="thresholds of the --sweep grid (default: 0.25, 0.5, 1, 2, 5, 10 x the "
        "configured one)",
    )
    parser.add_argument(
        "--debounces",
        type=int,
        nargs="+",
        default=[1, 2, 3, 5],
        help="debounce counts of the --sweep grid (default: 1 2 3 5)",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument(
        "--partial",
        action="store_true",
        help="test a bag that does not cover the run's peak window, marked 'partial' "
        "(default: refuse it)",
    )


def load_stream(
    path: str | Path,
    *,
    partial: bool = True,
    coverage: list[tuple[str, str | None]] | None = None,
    params_file: str | Path | None = None,
) -> tuple[Any, PlantParams]:
    """A recorded run as a trigger Stream, with the physics parameters stored in the bag.

    Args:
        partial: accept a bag that does not cover its peak window (else IncompleteBagError).
        coverage: gets (``covers ...`` text, partial mark or None) appended.
        params_file: the run's parameter file, for a bag without its own parameter
            record (such a bag is refused without it; one line on stderr says it is used).
    """
    from psmeid_ros.analysis.compare import resolve_params
    from psmeid_ros.bag.reader import read_run
    from psmeid_ros.tools.compare import covered

    run = read_run(path, refused_ok=False)  # a refused run's bag may mix two runs
    params, note = resolve_params(run, params_file)
    if note:
        print(f"psmeid: note: {note}", file=sys.stderr)
    cov = covered(run, partial=partial)
    if coverage is not None:
        coverage.append(cov)
    period = params.sample_period
    rel = run.releases[0] if run.releases else None
    stream = stream_from_arrays(
        {
            "sample_index": run.sample_index,
            "wave_force": run.wave_force,
            "tip_acceleration": run.tip_acceleration,
        },
        period,
        recorded_detection=None if rel is None else rel.detection_sample,
        recorded_release=None if rel is None else rel.answers_sample,
        onset_level=5.0 * params.sensor_noise_force,
        has_recording=True,
    )
    return stream, params


def trigger_params_for(args: argparse.Namespace, plant: PlantParams) -> TriggerParams:
    """Trigger configuration: file section, then command-line flags; delay from the physics."""
    values: dict[str, Any] = {}
    path = args.params or (DEFAULT_PARAMS if DEFAULT_PARAMS.is_file() else None)
    if path is not None:
        # what the trigger node would receive from this file (rcl's reading), all of it
        # checked: a typo in the trigger's section is refused, not ignored
        pf = read_param_file(path)
        pf.check_reaches(NODE_KEYS)
        physics, own = split_physics(pf.values_for(node_fqn(TRIGGER_NODE)), TRIGGER_NODE, str(path))
        PlantParams.from_mapping(physics, source=str(path), check_stability=False)
        own = validate_node_values(TRIGGER_NODE, own, str(path), partial=True)
        values.update({k: v for k, v in own.items() if k in TRIGGER_CORE_KEYS})
    for key in TRIGGER_CORE_KEYS:
        if getattr(args, key, None) is not None:
            values[key] = getattr(args, key)
    return TriggerParams.from_mapping(values, default_delay=plant.release_delay_samples)


def run(args: argparse.Namespace) -> int:
    coverage: list[tuple[str, str | None]] = []
    stream, plant = load_stream(
        args.bag, partial=args.partial, coverage=coverage, params_file=args.params
    )
    params = trigger_params_for(args, plant)
    cases = [] if args.no_perturb else default_cases(stream, params, seed=args.seed)
    report = run_cases(stream, params, cases)
    out: dict[str, Any] = {
        "bag": str(args.bag),
        "coverage": coverage[0][0],
        "partial": coverage[0][1],
        **report.as_dict(),
    }
    if args.sweep:
        quiet = load_stream(args.quiet_bag, params_file=args.params)[0] if args.quiet_bag else None
        thresholds = args.thresholds or [params.threshold * f for f in (0.25, 0.5, 1, 2, 5, 10)]
        if any(t <= 0 for t in thresholds):
            raise ParameterError("thresholds", thresholds, "positive numbers")
        out["sweep"] = margin_sweep(stream, quiet, params, thresholds, args.debounces)
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(f"bag: {args.bag} {coverage[0][1] or coverage[0][0]}")
        print(format_report(report))
        if args.sweep:
            sw = out["sweep"]
            print(
                f"\nmargin ({sw['signal']}): "
                f"largest no-slam level {sw['largest_no_slam_level']:.4g},"
                f" slam peak {sw['slam_peak_level']:.4g} (ratio {sw['margin_ratio']:.3g})"
            )
            print(
                f"{'threshold':>10} {'debounce':>8} {'detect':>7} {'release':>7} {'lag':>4}"
                f" {'false on quiet':>14}"
            )
            for r in sw["grid"]:

                def f(x: Any) -> str:
                    return "-" if x is None else str(x)

                print(
                    f"{r['threshold']:>10.4g} {r['debounce']:>8} {f(r['detection_sample']):>7}"
                    f" {f(r['release_sample']):>7} {f(r['lag_samples']):>4}"
                    f" {f(r['false_release_on_quiet']):>14}"
                )
    return 0 if report.passed else 1
