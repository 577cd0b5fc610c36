"""Three processes, causal pacing: this tree against another (a baseline), in alternating
runs on one machine; results as JSON.

Each run is one row of ``realtime.py``'s causal section (``episode_row``: the real
launcher, three processes, causal pacing at real-time factor 1, SCHED_FIFO priorities and
locked memory as there), run with the tree's own code in a fresh interpreter. The runs go
A, B, A, B, ... per batch size, so that a busy spell on the shared machine spoils both
sides alike; the medians of each side and their ratio are reported with the load average
of every run. Run from the repository root::

    git archive OLD | tar -x -C /tmp/base      # the baseline's tree
    .venv/bin/python benchmarks/causal_ab.py --base /tmp/base
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
REPO = HERE.parent

#: what each run reports (from ``episode_row``)
KEYS = (
    "on_time",
    "episodes",
    "acc_within_0_005",
    "band_within_0_005",
    "episodes_with_samples_missing",
    "achieved_real_time_factor",
    "stalls",
    "stall_s",
    "deadline_misses",
    "messages",
    "pacing_us_per_message",
    "exit_codes",
    "load_average",
    "cpu",
    "fault",
)


def _one(tree: Path, n: int, episodes: int, priority: str) -> dict[str, Any]:  # child
    sys.path.insert(0, str(tree / "benchmarks"))
    import realtime

    if priority:
        plant, trigger, logger = (int(x) for x in priority.split(","))
        prio = {"psmeid_plant": plant, "psmeid_trigger": trigger, "psmeid_logger": logger}
        realtime.PRIORITY.update(prio)
        getattr(realtime, "CAUSAL_PRIORITY", {}).update(prio)  # (the rows use this one)

    row = realtime.episode_row(
        params_file=realtime.PARAMS,
        in_process=False,
        n=n,
        episodes=episodes,
        pacing="causal",
        label="ab",
    )
    return {k: row.get(k) for k in KEYS}


def run(tree: Path, n: int, episodes: int, priority: str = "") -> dict[str, Any]:
    """One row with ``tree``'s code (and SCHED_FIFO priorities ``priority``, "plant,
    trigger,logger"; empty: the benchmark's own), in a child interpreter."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, __file__, "--one", str(tree), str(n), str(episodes), priority],
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
        check=False,
    )
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("ROW ")]
    if proc.returncode != 0 or not lines:
        tail = proc.stderr.strip().splitlines()[-3:]
        return {"error": f"exit {proc.returncode}: {' | '.join(tail)}"}
    row: dict[str, Any] = json.loads(lines[-1][4:])
    row["wall_s"] = time.perf_counter() - t0
    return row


def _median(rows: list[dict[str, Any]], key: str) -> float | None:
    vals = [r[key] for r in rows if r.get(key) is not None]
    return float(statistics.median(vals)) if vals else None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", help="the baseline's tree (default: this one)")
    ap.add_argument("--sizes", default="10,5", help="samples per message, comma-separated")
    ap.add_argument("--pairs", type=int, default=4, help="A/B pairs per size")
    ap.add_argument("--episodes", type=int, default=50, help="slams per run")
    ap.add_argument("--out", default=str(HERE / "results-causal-ab.json"))
    ap.add_argument(
        "--base-priority",
        default="",
        help="the baseline runs with these SCHED_FIFO priorities (plant,trigger,logger)",
    )
    ap.add_argument("--priority", default="", help="this tree's runs with these priorities")
    ap.add_argument("--one", nargs=4, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.one:
        tree, n, episodes = Path(args.one[0]), int(args.one[1]), int(args.one[2])
        row = _one(tree, n, episodes, args.one[3])
        print("ROW " + json.dumps(row, default=float), flush=True)
        return 0
    if not args.base:
        args.base = str(REPO)  # the same tree: compare priorities
    os.environ.setdefault("ROS_LOG_DIR", "/tmp/psmeid-ab-roslog")
    trees = {"base": Path(args.base).resolve(), "this": REPO}
    commits = {}
    for name, tree in trees.items():
        git = subprocess.run(
            ["git", "-C", str(tree), "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            check=False,
        )
        commits[name] = git.stdout.strip() or None
    out: dict[str, Any] = {
        "trees": {k: str(v) for k, v in trees.items()},
        "commits": commits,
        "cpus": os.cpu_count(),
        "load_average_start": list(os.getloadavg()),
        "episodes_per_run": args.episodes,
        "priority": {"base": args.base_priority or None, "this": args.priority or None},
        "sizes": {},
    }
    for n in (int(s) for s in args.sizes.split(",")):
        runs: dict[str, list[dict[str, Any]]] = {"base": [], "this": []}
        for i in range(args.pairs):
            order = ("base", "this") if i % 2 == 0 else ("this", "base")
            for name in order:
                prio = args.base_priority if name == "base" else args.priority
                r = run(trees[name], n, args.episodes, prio)
                runs[name].append(r)
                rtf = r.get("achieved_real_time_factor")
                print(
                    f"N={n:3d} {name:4s}: RTF {rtf or 0:.4f}, on time {r.get('on_time')}/"
                    f"{r.get('episodes')}, stalls {r.get('stall_s') or 0:.3f} s, load "
                    f"{(r.get('load_average') or [0])[0]:.2f}"
                    + (f" {r['error']}" if "error" in r else ""),
                    flush=True,
                )
        med = {k: _median(v, "achieved_real_time_factor") for k, v in runs.items()}
        out["sizes"][str(n)] = {
            "runs": runs,
            "median_rtf": med,
            "ratio_this_to_base": (med["this"] / med["base"])
            if med["this"] and med["base"]
            else None,
            "all_on_time": all(
                r.get("on_time") == r.get("episodes")
                and r.get("acc_within_0_005") == r.get("episodes")
                for v in runs.values()
                for r in v
            ),
        }
        print(f"N={n}: median RTF base {med['base']}, this {med['this']}", flush=True)
    out["load_average_end"] = list(os.getloadavg())
    Path(args.out).write_text(json.dumps(out, indent=2, default=float) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
