"""The project's converged model against a full finite-element model (OpenSees): the table.

Run from the repository root::

    .venv/bin/python benchmarks/fem_validation.py          # 48 elements, dt 1 µs, ~30 s
    .venv/bin/python benchmarks/fem_validation.py --full   # meshes 48 and 96, dt 1 and 0.5 µs

Each configuration runs the full FEM (:mod:`psmeid_ros.validation.fem`: elastic beam-column
elements with consistent mass, one-sided contacts, Newmark average acceleration) on
PSMEID, no damper and the slam-free motion, undamped and with Rayleigh damping of 2 % at
the first and fourth elastic modes on the elastic modes only, and compares it with the
project's model on the same parameters (``params/converged.yaml``: 20 modes on 48 elements,
DP5 at 1 µs), both on every step of their histories
(:mod:`psmeid_ros.validation.check`). ``--full`` adds the full FEM with standard Rayleigh
αM + βK (which also brakes the rigid rotation) beside it, FEM only.

Prints a markdown table per configuration (full FEM | project | difference | bound) and a
summary, and exits 1 if a bound is not met. ``--full`` writes ``benchmarks/results-fem.json``
(the table of docs/physics.md); the quick run writes JSON only where ``--out`` says.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import importlib.metadata
import json
import platform
import sys
import time
from pathlib import Path
from typing import Any

from psmeid_ros.params.run_config import load_plant_params
from psmeid_ros.validation.check import (
    compare,
    fem_measures,
    markdown,
    project_measures,
    rayleigh_damped,
    summary_markdown,
)

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

QUICK = [(48, 1e-6, False), (48, 1e-6, True)]
FULL = [(n, dt, damped) for damped in (False, True) for n in (48, 96) for dt in (1e-6, 0.5e-6)]


def _version(name: str) -> str | None:
    try:
        return importlib.metadata.version(name)
    except importlib.metadata.PackageNotFoundError:
        return None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--full", action="store_true", help="meshes 48, 96 × dt 1, 0.5 µs")
    ap.add_argument("--params", default=str(ROOT / "params" / "converged.yaml"))
    ap.add_argument("--out", help="JSON results (default: benchmarks/results-fem.json with --full)")
    args = ap.parse_args(argv)
    out = args.out or (str(HERE / "results-fem.json") if args.full else None)

    params = load_plant_params(args.params)
    start = time.perf_counter()
    cases = compare(params, FULL if args.full else QUICK)
    print(markdown(cases))
    print(summary_markdown(cases))
    standard: dict[str, Any] | None = None
    if args.full:
        damped = dataclasses.replace(rayleigh_damped(params), damper="psmeid")
        release = project_measures(damped).release_time_s
        fem = fem_measures(
            damped, n_elements=48, dt=1e-6, release_time=release, rayleigh="standard"
        )
        standard = {
            "n_elements": 48,
            "dt_s": 1e-6,
            "raw_ratio": fem.raw_ratio,
            "band_ratio": {f"{bw:g}": v for bw, v in fem.band_ratio.items()},
            "shock_velocity_ratio": fem.shock_velocity_ratio,
            "seconds": fem.seconds,
        }
        bands = " / ".join(f"{v:.4f}" for v in fem.band_ratio.values())
        print(
            "**standard Rayleigh αM + βK, full FEM only (48 elements, dt 1 µs)**: raw "
            f"{fem.raw_ratio:.4f}, bands 500 Hz / 1 kHz / 2 kHz {bands}, shock velocity "
            f"{fem.shock_velocity_ratio:.4f}\n"
        )
    ok = all(c.ok for c in cases)
    result = {
        "machine": {
            "platform": platform.platform(),
            "python": platform.python_version(),
            "numpy": _version("numpy"),
            "scipy": _version("scipy"),
            "openseespy": _version("openseespy"),
            "openseespylinux": _version("openseespylinux"),
        },
        "date_utc": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "params": str(Path(args.params).resolve().relative_to(ROOT))
        if Path(args.params).resolve().is_relative_to(ROOT)
        else args.params,
        "configuration": "full" if args.full else "quick",
        "seconds": time.perf_counter() - start,
        "ok": ok,
        "cases": [c.as_dict() for c in cases],
        "standard_rayleigh_fem_only": standard,
    }
    verdict = "all within their bounds" if ok else "A BOUND IS NOT MET"
    if out is not None:
        Path(out).write_text(json.dumps(result, indent=2) + "\n")
        verdict += f"; wrote {out}"
    print(verdict)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
