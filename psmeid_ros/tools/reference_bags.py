"""``psmeid reference-bags --out bags``: record the project's reference bags with its own suite.

Each case is one ``psmeid run`` (three node processes, lockstep) with the paper's
parameters and the overrides below; the bags are small (~0.3–0.7 MB) and used by the
replay, trigger-test and compare tests.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

from psmeid_ros.errors import PsmeidError
from psmeid_ros.tools.common import add_domain_argument, ensure_out_dir

__all__ = ["CASES", "add_arguments", "run"]

#: name -> (description, --set overrides)
CASES: dict[str, tuple[str, list[str]]] = {
    "none": ("no damper, paper defaults", ["damper=none"]),
    "pmeid": ("PMEID, paper defaults (m_d = 0.005 m_beam)", ["damper=pmeid"]),
    "psmeid": ("PSMEID, paper defaults, released 0.1 T_w after detection", ["damper=psmeid"]),
    "noslam": (
        "PSMEID armed, wave 1 m away (no slam), sensor noise only",
        ["damper=psmeid", "wave_gap=1.0", "sensor_noise_force=0.3", "sensor_noise_acc=0.5"],
    ),
    "twoslam": (
        "PSMEID over 20 ms: the wave mass comes back for a second impact at ~11.6 ms",
        ["damper=psmeid", "t_end=0.02", "peak_window=[0.0, 0.02]"],
    ),
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="bags", help="directory of the reference bags")
    parser.add_argument("--only", nargs="+", choices=tuple(CASES), help="record only these")
    parser.add_argument("--params", default=None, help="parameter file (default: paper.yaml)")
    add_domain_argument(parser)


def run(args: argparse.Namespace) -> int:
    out = ensure_out_dir(args.out)
    for name in args.only or CASES:
        desc, overrides = CASES[name]
        bag = out / name
        # --overwrite: the logger replaces an old bag, never a directory holding other files
        cmd = [sys.executable, "-m", "psmeid_ros.cli", "run", "--out", str(bag), "--overwrite"]
        if args.params:
            cmd += ["--params", args.params]
        cmd += ["--domain-id", str(args.domain_id)]
        for item in overrides:
            cmd += ["--set", item]
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            raise PsmeidError(
                f"recording reference bag '{name}' failed: {proc.stderr.strip() or proc.stdout}"
            )
        size = sum(f.stat().st_size for f in Path(bag).iterdir()) / 1e6
        print(f"{name:<8} {size:5.2f} MB  {desc}")
    return 0
