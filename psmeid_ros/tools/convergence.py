"""``psmeid convergence``: every reported metric against n_modes and n_elements.

Writes ``convergence.csv`` (one row per resolution and damper), ``convergence.json``
(points and verdicts), ``convergence.png`` (metrics against n_modes and n_elements),
``bandwidth.csv``/``.png`` (band-limited acceleration ratio against the accelerometer
bandwidth, 5-mode and finest model) and ``srs.csv``/``.png`` (SRS and pseudo-velocity of
none / PMEID / PSMEID), and prints the verdict of each metric (``--json``: the JSON).
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path
from typing import Any

from psmeid_ros.analysis.convergence import (
    DEFAULT_ELEMENTS,
    DEFAULT_MODES,
    DEFAULT_TOL,
    ELEMENTS_STUDY_MODES,
    METRICS,
    ConvergenceStudy,
    at_resolution,
    bandwidth_ratios,
    log_bandwidths,
    model_runs,
    run_convergence,
    spectra,
)
from psmeid_ros.analysis.progress import Phases
from psmeid_ros.errors import PsmeidError
from psmeid_ros.tools.common import (
    add_param_arguments,
    check_path,
    ensure_out_dir,
    params_from_args,
    staged_output,
)

__all__ = ["add_arguments", "format_verdicts", "run", "write_csv", "write_outputs"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_param_arguments(parser)
    parser.add_argument(
        "--modes",
        type=int,
        nargs="+",
        default=list(DEFAULT_MODES),
        metavar="N",
        help=f"n_modes of the modes study (default: {' '.join(map(str, DEFAULT_MODES))})",
    )
    parser.add_argument(
        "--elements",
        type=int,
        nargs="+",
        default=list(DEFAULT_ELEMENTS),
        metavar="N",
        help="n_elements of the elements study; the modes study runs at the largest "
        f"(default: {' '.join(map(str, DEFAULT_ELEMENTS))})",
    )
    parser.add_argument(
        "--elements-study-modes",
        type=int,
        default=ELEMENTS_STUDY_MODES,
        metavar="N",
        help=f"n_modes of the elements study (default: {ELEMENTS_STUDY_MODES})",
    )
    parser.add_argument(
        "--tol",
        type=float,
        default=DEFAULT_TOL,
        help=f"relative tolerance of 'converged' (default: {DEFAULT_TOL:g})",
    )
    parser.add_argument("--out", default="results/convergence", help="output directory")
    parser.add_argument("--json", action="store_true", help="print the study as JSON")
    parser.add_argument("--no-plot", action="store_true", help="skip the PNGs")
    parser.add_argument(
        "--no-progress",
        action="store_true",
        help="never show the phases and the progress bar (shown only on a terminal)",
    )


def format_verdicts(study: ConvergenceStudy) -> str:
    """Plain-text table: each metric of each damper at the coarsest and finest resolution of
    each study and where it converges."""
    lines = []
    for name, axis in (("modes", "n_modes"), ("elements", "n_elements")):
        pts = study.study(name)
        if not pts:
            continue
        p0, p1 = pts[0], pts[-1]
        fixed = f"n_elements = {p0.n_elements}" if name == "modes" else f"n_modes = {p0.n_modes}"
        lines.append(
            f"{axis} {getattr(p0, axis)} -> {getattr(p1, axis)} ({fixed}; highest mode "
            f"{p0.highest_mode_hz:.0f} -> {p1.highest_mode_hz:.0f} Hz; dt {p0.dt_s:.3g} -> "
            f"{p1.dt_s:.3g} s, stability bound {p0.h_stab_s:.3g} -> {p1.h_stab_s:.3g} s)"
        )
        rows = [["damper", "metric", "coarsest", "finest", "verdict"]]
        for v in study.verdicts():
            if v.study != name or v.finest is None:
                continue
            _, scale, unit = METRICS[v.metric]
            u = f" {unit}" if unit else ""
            first = v.values[0]
            rows.append(
                [
                    v.damper,
                    METRICS[v.metric][0],
                    "-" if first is None else f"{first * scale:.4g}{u}",
                    f"{v.finest * scale:.4g}{u}",
                    v.text,
                ]
            )
        widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
        for k, r in enumerate(rows):
            lines.append("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip())
            if k == 0:
                lines.append("  ".join("-" * w for w in widths))
        lines.append("")
    return "\n".join(lines).rstrip()


def write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    """Rows of one header as CSV (None as an empty cell)."""
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        for r in rows:
            w.writerow({k: "" if v is None else v for k, v in r.items()})


def write_outputs(
    study: ConvergenceStudy, out: Path, *, plot: bool = True, phases: Phases | None = None
) -> dict[str, Any]:
    """CSV, JSON and figures of a study; the bandwidth and SRS companions at the
    5-mode and the finest model. Returns the JSON written.

    Args:
        phases: names the two phases (bandwidth/SRS runs, files); None = silent.
    """

    phase = phases or Phases("", progress=False)

    data = study.as_dict()
    finest = study.study("modes")[-1]
    coarse = study.study("modes")[0]
    models = {
        f"{coarse.n_modes} modes": at_resolution(study.base, coarse.n_modes, coarse.n_elements),
        f"{finest.n_modes} modes": at_resolution(study.base, finest.n_modes, finest.n_elements),
    }
    bands = log_bandwidths(f_hi=min(20_000.0, 0.45 * study.base.sample_rate))
    ratios = {}
    srs = {}
    with phase(f"bandwidth ratios ({len(bands)} bands) and shock spectra of {', '.join(models)}"):
        for label, p in models.items():
            runs, free = model_runs(p)
            ratios[label] = bandwidth_ratios(p, bands, runs, free)
            srs[label] = spectra(p, runs, free)
    with phase("the CSV and JSON files" + ("" if not plot else " and the PNGs")):
        _write_files(study, out, data, ratios, srs, plot=plot)
    return data


def _write_files(
    study: ConvergenceStudy,
    out: Path,
    data: dict[str, Any],
    ratios: dict[str, Any],
    srs: dict[str, Any],
    *,
    plot: bool,
) -> None:
    from psmeid_ros.analysis import convergence_figures as figs

    data["bandwidth_ratios"] = ratios
    data["srs"] = {
        label: {
            d: {
                "f_hz": s.f_hz.tolist(),
                "zeta": s.zeta,
                "max_abs_acc_m_s2": s.max_abs_acc_m_s2.tolist(),
                "pseudo_velocity_m_s": s.pseudo_velocity_m_s.tolist(),
            }
            for d, s in by_damper.items()
        }
        for label, by_damper in srs.items()
    }
    write_csv(out / "convergence.csv", study.csv_rows())
    band_rows = [
        {
            "model": label,
            "bandwidth_hz": f,
            "pmeid_ratio": r["pmeid"][i],
            "psmeid_ratio": r["psmeid"][i],
            "pmeid_shock_ratio": r["pmeid_shock"][i],
            "psmeid_shock_ratio": r["psmeid_shock"][i],
        }
        for label, r in ratios.items()
        for i, f in enumerate(r["bandwidth_hz"])
    ]
    write_csv(out / "bandwidth.csv", band_rows)
    srs_rows = [
        {
            "model": label,
            "damper": d,
            "f_hz": f,
            "max_abs_acc_m_s2": a,
            "pseudo_velocity_m_s": v,
        }
        for label, by_damper in srs.items()
        for d, s in by_damper.items()
        for f, a, v in zip(s.f_hz, s.max_abs_acc_m_s2, s.pseudo_velocity_m_s, strict=True)
    ]
    write_csv(out / "srs.csv", srs_rows)
    (out / "convergence.json").write_text(json.dumps(data, indent=2) + "\n")
    if plot:
        figs.plot_convergence(study, out / "convergence.png")
        figs.plot_bandwidth_ratios(ratios, study.base.acc_bandwidth_hz, out / "bandwidth.png")
        figs.plot_srs(srs, out / "srs.png")


def run(args: argparse.Namespace) -> int:
    params = params_from_args(args)
    if not 0.0 < args.tol < 1.0:
        raise PsmeidError(f"--tol = {args.tol:g} is invalid: allowed (0, 1)")
    for flag, values in (("--modes", args.modes), ("--elements", args.elements)):
        if len(set(values)) < 2:
            raise PsmeidError(f"{flag} {' '.join(map(str, values))}: give at least two values")
    created = not check_path(args.out, "output directory").exists()
    out = ensure_out_dir(args.out)
    phases = Phases("psmeid convergence", 3, progress=False if args.no_progress else None)
    n_res = len(set(args.modes)) + len(set(args.elements))
    with phases(f"the study ({n_res} resolutions x 3 dampers)"):
        study = run_convergence(
            params,
            args.modes,
            args.elements,
            elements_study_modes=args.elements_study_modes,
            tol=args.tol,
            progress=phases.wrap("resolution"),
        )
    with staged_output(out, created=created) as stage:  # a full disk leaves nothing
        data = write_outputs(study, stage, plot=not args.no_plot, phases=phases)
    if args.json:
        print(json.dumps(data, indent=2))
    else:
        print(format_verdicts(study))
        print(
            f"\nwrote {out}/ (convergence.csv, convergence.json, bandwidth.csv, srs.csv"
            f"{'' if args.no_plot else ', convergence.png, bandwidth.png, srs.png'}; "
            f"{phases.elapsed():.1f} s)"
        )
    return 0
