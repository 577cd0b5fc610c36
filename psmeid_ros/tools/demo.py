"""``psmeid demo``: none, PMEID and PSMEID through the ROS 2 node suite, then compared.

Three recorded runs of the same parameters (bags ``<out>/bags/{none,pmeid,psmeid}``), the
peak table from the three bags, each bag checked sample for sample against the offline
simulation with the release the plant applied, ``<out>/summary.json`` and
``<out>/response.png`` (overlay of the three runs). Then the same three dampers offline on
the converged model (``params/converged.yaml``): its peak table beside the paper's 5-mode
one (``summary.json``'s ``converged``). Then (unless ``--no-realtime``) PSMEID once more
in real time (paced, real-time factor 1: by default one process, 25 samples per message): the
achieved real-time factor, deadline misses, the command slack and the release lateness,
and its acc ratio against the lockstep run's.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import json
import sys
from typing import Any

import numpy as np

from psmeid_ros.analysis.summary import format_headline, format_table, headline, summarize
from psmeid_ros.errors import PsmeidError
from psmeid_ros.model.simulate import simulate
from psmeid_ros.params.table import DAMPER_TYPES
from psmeid_ros.runtime.ending import EXIT_FAULT
from psmeid_ros.tools.common import DEFAULT_PARAMS, ensure_out_dir, print_raw_peak_note
from psmeid_ros.tools.run import (
    EXIT_INTERRUPTED,
    RunRecord,
    add_suite_arguments,
    execute,
    plan_from_args,
    report,
    run_problem,
)

__all__ = ["CONVERGED_PARAMS", "add_arguments", "converged_summary", "offline_deviation", "run"]

#: The converged model shipped beside the paper's (params/converged.yaml).
CONVERGED_PARAMS = DEFAULT_PARAMS.with_name("converged.yaml")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_suite_arguments(parser, default_domain="auto")
    parser.add_argument("--out", default="results/demo", help="output directory")
    parser.add_argument("--no-plot", action="store_true", help="skip the PNG")
    parser.add_argument(
        "--no-realtime",
        dest="realtime",
        action="store_false",
        help="skip the real-time run of PSMEID (paced, RTF 1; one process unless --processes)",
    )


def offline_deviation(record: RunRecord) -> float:
    """max |a_bag - a_offline| / max |a_offline| over the recorded samples, where the
    offline run is ``simulate`` with the release step the plant applied."""
    bag = record.bag
    assert bag is not None
    p = record.params
    k = record.release_applied_sample
    ref = simulate(p, release_step=None if k is None else k * p.steps_per_sample)
    n = min(bag.n_samples, ref.t.size)
    a, b = bag.tip_acceleration[:n], ref.tip_acceleration[:n]
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def converged_summary(overrides: list[str]) -> dict[str, Any] | None:
    """The offline peak table of none / PMEID / PSMEID on params/converged.yaml with the
    physics ``--set`` overrides (None when the file is not there, e.g. an installed package
    run outside the checkout)."""
    from psmeid_ros.params.run_config import load_plant_params
    from psmeid_ros.params.sources import route

    if not CONVERGED_PARAMS.is_file():
        return None
    physics, _ = route(overrides)
    params = load_plant_params(CONVERGED_PARAMS)
    if physics:
        params = params.with_overrides(physics)
    runs = {d: simulate(dataclasses.replace(params, damper=d)) for d in DAMPER_TYPES}
    out = summarize(params, runs, release_times={d: r.release_time for d, r in runs.items()})
    out["headline"] = headline(params, runs)
    return out


def run(args: argparse.Namespace) -> int:
    out = ensure_out_dir(args.out)
    bags = out / "bags"
    records: dict[str, RunRecord] = {}
    for damper in DAMPER_TYPES:
        params, plan = plan_from_args(args, bag=bags / damper, damper=damper, overwrite=True)
        if not args.json:
            how = "one process" if plan.in_process else "three processes"
            print(f"running {damper} through the suite ({how}) ...", file=sys.stderr, flush=True)
        record = execute(params, plan, verbose=args.verbose, domain=args.domain_id)
        if record.launch.interrupted:
            print("psmeid: interrupted", file=sys.stderr)
            return EXIT_INTERRUPTED
        problem = None if record.launch.timed_out else run_problem(record)
        if problem is not None:  # a lost node or foreign traffic: never a demo table
            print(f"psmeid: error: {damper} run: {problem}", file=sys.stderr)
            return EXIT_FAULT
        if record.launch.timed_out or record.bag is None:
            raise PsmeidError(f"the {damper} run produced no readable bag at {plan.bag}")
        if record.launch.fault:
            print(f"psmeid: {damper} run fault: {record.launch.fault}", file=sys.stderr)
            return EXIT_FAULT
        records[damper] = record
    base = records["psmeid"].params
    runs = {d: r.bag for d, r in records.items() if r.bag is not None}
    summary: dict[str, Any] = summarize(
        dataclasses.replace(base, damper="psmeid"),
        runs,
        release_times={d: r.release_applied_time_s for d, r in records.items()},
    )
    summary["bags"] = {
        d: {
            "bag_path": str(r.launch.bag),
            "samples_recorded": r.bag.n_samples if r.bag else 0,
            "samples_published": (r.launch.plant or {}).get("samples_published"),
            "release_applied_time_s": r.release_applied_time_s,
            "max_rel_dev_tip_acc_vs_offline": offline_deviation(r),
            "wall_time_s": r.launch.wall_time_s,
        }
        for d, r in records.items()
    }
    converged = converged_summary(list(getattr(args, "overrides", []) or []))
    summary["converged"] = converged
    if args.realtime:
        rt_args = copy.copy(args)
        rt_args.mode, rt_args.real_time_factor = "paced", 1.0
        params, plan = plan_from_args(
            rt_args, bag=bags / "psmeid-realtime", damper="psmeid", overwrite=True
        )
        if not args.json:
            how = "one process" if plan.in_process else "three processes"
            print(
                f"running psmeid in real time (paced, RTF 1, {how}) ...",
                file=sys.stderr,
                flush=True,
            )
        record = execute(params, plan, verbose=args.verbose, domain=args.domain_id)
        if record.bag is None or record.launch.interrupted:
            raise PsmeidError(f"the real-time run produced no readable bag at {plan.bag}")
        r = report(record)
        summary["realtime"] = {
            k: r[k]
            for k in (
                "bag_path",
                "samples_per_message",
                "achieved_real_time_factor",
                "deadline_misses",
                "command_slack_samples",
                "release_lateness_samples",
                "release_applied_time_s",
                "samples_published",
                "samples_recorded",
            )
        }
        summary["realtime"]["acc_ratio"] = r["runs"]["psmeid"]["acc_ratio"]
        summary["realtime"]["layout"] = "one process" if plan.in_process else "three processes"
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    png = None
    if not args.no_plot:
        from psmeid_ros.analysis.plots import plot_runs

        png = plot_runs(
            runs,
            out / "response.png",
            title=f"ROS 2 suite, recorded bags (m_d/m_beam = {base.mass_ratio:g})",
        )
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    print(format_table(summary))
    print()
    for d, info in summary["bags"].items():
        rel = info["release_applied_time_s"]
        print(
            f"{d:>6}: {info['samples_recorded']} samples recorded, bag vs offline max "
            f"|da|/max|a| = {info['max_rel_dev_tip_acc_vs_offline']:.1e}, "
            + (f"switch opened at {rel * 1e3:.3f} ms, " if rel is not None else "")
            + f"wall {info['wall_time_s']:.2f} s  [{info['bag_path']}]"
        )
    if converged is not None:
        print(
            f"\nthe converged model offline ({CONVERGED_PARAMS.parent.name}/"
            f"{CONVERGED_PARAMS.name}: {converged['n_modes']} modes, "
            f"{converged['n_elements']} elements):"
        )
        print(format_table(converged).split("\n", 1)[1])
        print(format_headline(converged["headline"]))
    rt = summary.get("realtime")
    if rt is not None:
        on_time = summary["runs"]["psmeid"]["acc_ratio"]
        print(
            f"\npsmeid in real time (paced, real-time factor 1, {rt['layout']}, "
            f"{rt['samples_per_message']} samples per message): achieved real-time factor "
            f"{rt['achieved_real_time_factor']:.4f}, {rt['deadline_misses']} deadline "
            f"miss(es), {rt['samples_recorded']} of {rt['samples_published']} samples "
            f"recorded; command slack {rt['command_slack_samples']} samples, switch opened "
            f"{rt['release_lateness_samples']} samples late; acc ratio {rt['acc_ratio']:.3f} "
            f"(lockstep {on_time:.3f})  [{rt['bag_path']}]"
        )
    print(f"\nwrote {out}/summary.json" + (f", {png}" if png else ""))
    print_raw_peak_note(base)
    return 0
