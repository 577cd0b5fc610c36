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
(:mod:`psmeid_ros.validation.check`). Both runs add standard Rayleigh αM + βK (which also
brakes the rigid rotation) on 48 elements at dt 1 µs, the project's model in the same form
(``rayleigh_form: standard``).

Prints a markdown table per configuration (full FEM | project | difference | bound) and a
summary, and exits 1 if a bound is not met. ``--full`` writes ``benchmarks/results-fem.json``
(the table of docs/physics.md); the quick run writes JSON only where ``--out`` says.
"""

from __future__ import annotations

import argparse
import datetime
import importlib.metadata
import json
import platform
import sys
import time
from pathlib import Path

from psmeid_ros.params.run_config import load_plant_params
from psmeid_ros.validation.check import compare, markdown, summary_markdown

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
    # the standard form αM + βK (it also brakes the rigid rotation), in both models
    standard = compare(params, [(48, 1e-6, True)], rayleigh_form="standard")
    print(markdown(standard))
    ok = all(c.ok for c in [*cases, *standard])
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
        "standard_rayleigh": [c.as_dict() for c in standard],
    }
    verdict = "all within their bounds" if ok else "A BOUND IS NOT MET"
    if out is not None:
        Path(out).write_text(json.dumps(result, indent=2) + "\n")
        verdict += f"; wrote {out}"
    print(verdict)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
