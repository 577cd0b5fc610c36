"""``psmeid compare <bag> <bag> ...``: peak table and overlay of recorded runs (Fig. 6/7)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from psmeid_ros.analysis.compare import (
    compare_runs,
    format_comparison,
    params_of,
    resolve_params,
)
from psmeid_ros.errors import PsmeidError
from psmeid_ros.integrity import check_window, coverage_of, stream_faults
from psmeid_ros.tools.common import check_path, ensure_out_dir, staged_output

__all__ = ["add_arguments", "covered", "run"]


def covered(run: Any, *, partial: bool, what: str = "bag") -> tuple[str, str | None]:
    """What sim-time interval a recorded run covers, checked against its peak window.

    Returns:
        (``covers ...`` text, the ``partial: ...`` mark or None when the window is covered).

    Raises:
        ForeignTrafficError: sample indices recorded twice, statuses or releases answering
            samples never recorded (a mixed bag).
        IncompleteBagError: the bag lacks part of the peak window (unless ``partial``).
    """
    from psmeid_ros.analysis.compare import params_of
    from psmeid_ros.integrity import ForeignTrafficError

    params = params_of(run)
    faults = stream_faults(
        run.sample_index,
        run.duplicates,
        None if run.status is None else run.status.sample_index,
        [r.answers_sample for r in run.releases],
        complete=run.complete,
    )
    foreign = [f for f in faults if f.startswith("foreign traffic")]
    if foreign:
        raise ForeignTrafficError(f"{what} '{run.path}': {foreign[0]}")
    cov = coverage_of(run.t, params.sample_period, params.n_samples + 1)
    mark = check_window(
        cov,
        params.peak_window,
        params.sample_period,
        what=f"{what} '{run.path}'",
        partial=partial,
    )
    return cov.describe(), mark


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bags", nargs="+", help="bag directories or .mcap files")
    parser.add_argument(
        "--baseline",
        default=None,
        help="label or path of the run ratios are taken against (default: first)",
    )
    parser.add_argument("--out", default=None, help="directory for overlay.png and compare.json")
    parser.add_argument("--json", action="store_true", help="print the table as JSON")
    parser.add_argument(
        "--params",
        default=None,
        metavar="FILE",
        help="the runs' parameter file, for bags without their own parameter record "
        "(such a bag is refused without it)",
    )
    parser.add_argument(
        "--partial",
        action="store_true",
        help="give the peaks of a bag that does not cover the peak window, marked "
        "'partial' (default: refuse it)",
    )


def run(args: argparse.Namespace) -> int:
    from psmeid_ros.bag.reader import read_run

    runs: dict[str, Any] = {}
    for path in args.bags:
        label = Path(path).name.removesuffix(".mcap") or str(path)
        while label in runs:
            label += "'"
        runs[label] = read_run(path, refused_ok=False)  # may mix two runs
        note = resolve_params(runs[label], args.params)[1]  # a bag without its record
        if note:
            print(f"psmeid: note: {note}", file=sys.stderr)
    marks = {label: covered(run, partial=args.partial) for label, run in runs.items()}
    baseline = args.baseline
    if baseline is not None and baseline not in runs:
        matches = [lab for lab, r in runs.items() if str(r.path).startswith(str(Path(baseline)))]
        if not matches:
            raise PsmeidError(f"--baseline '{baseline}' is none of the runs: {', '.join(runs)}")
        baseline = matches[0]
    table = compare_runs(runs, baseline=baseline)
    for label, (coverage, mark) in marks.items():
        table["runs"][label]["coverage"] = coverage
        table["runs"][label]["partial"] = mark
    if args.out:
        from psmeid_ros.analysis.plots import plot_runs

        created = not check_path(args.out, "--out").exists()
        out = ensure_out_dir(args.out)
        with staged_output(out, created=created) as stage:  # a full disk leaves nothing
            plot_runs(runs, stage / "overlay.png", title="recorded runs")
            (stage / "compare.json").write_text(json.dumps(table, indent=2) + "\n")
    if args.json:
        print(json.dumps(table, indent=2))
    else:
        print(format_comparison(table))
        for label, (coverage, mark) in marks.items():
            print(f"{label}: {mark or coverage}")
        if args.out:
            print(f"\nwrote {args.out}/overlay.png, compare.json")
    from psmeid_ros.analysis.convergence import raw_peak_note

    # one line per distinct note (runs of one model share it)
    for note in sorted({n for r in runs.values() if (n := raw_peak_note(params_of(r)))}):
        print(note, file=sys.stderr)
    return 0
