"""Soak: hundreds of back-to-back slams through the node suite, memory and timing watched.

Run from the repository root (not part of the test run; a few minutes)::

    .venv/bin/python benchmarks/soak.py                 # 300 runs, ~5 min
    .venv/bin/python benchmarks/soak.py --runs 50       # shorter
    .venv/bin/python benchmarks/soak.py --long 0.5      # one 0.5 s run (50,001 samples):
                                                         # the wave mass comes back, again
                                                         # and again

``--runs N`` (default): N lockstep runs of the paper's PSMEID case (1,001 samples, one slam,
one release each) one after the other in *this* process, each on a fresh rclpy context
with the three nodes on one executor (as ``psmeid run --in-process``), each recorded into
its own bag, checked (every CRC; samples published == recorded == answered, one release,
applied on the sample it answers, no fault; the counts come from the MCAP scan, and the
last bag is decoded in full with ``read_run``), then deleted. Per run it records the
resident set size (RSS, /proc/self/status VmRSS) after the run and the per-sample wall
time of the lockstep loop (the plant's ``run_wall_time_s`` / samples). ``--long T``: one
run of T s of sim time; a sampler thread records RSS and the samples published every
0.5 s.

Growth and drift are fitted as straight lines over the runs after the first 10 % (warm-up:
allocator pools, import caches), and reported with the median of the first and last tenth,
so one busy spell of the shared machine moves a median little. Results go to stdout and to
``benchmarks/soak.json`` (``--out``). Discovery is off (one process), on a ROS domain no
other process uses.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import platform
import shutil
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def rss_mb() -> float:
    """Resident set size of this process, MB (VmRSS)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def slope(ys: list[float]) -> float:
    """Least-squares slope of ys against their index (per step)."""
    n = len(ys)
    if n < 2:
        return 0.0
    mx = (n - 1) / 2.0
    my = sum(ys) / n
    num = sum((i - mx) * (y - my) for i, y in enumerate(ys))
    den = sum((i - mx) ** 2 for i in range(n))
    return num / den


def _plan(bag: Path, extra: dict[str, str]) -> Any:
    from psmeid_ros.ros.launch import LaunchPlan

    plan = LaunchPlan(
        bag=bag, params_file=REPO / "params" / "paper.yaml", physics=dict(extra), in_process=True
    )
    plan.validate()
    return plan


def soak_runs(n_runs: int, work: Path) -> dict[str, Any]:
    from psmeid_ros.bag import read_run
    from psmeid_ros.bag.scan import check_mcap
    from psmeid_ros.interfaces.topics import RELEASE, SAMPLE, STATUS
    from psmeid_ros.ros.composed import run_suite
    from psmeid_ros.ros.launch import NODE_MODULES

    rows = []
    t0 = time.monotonic()
    for i in range(n_runs):
        bag = work / f"run{i}"
        plan = _plan(bag, {})
        outcome = run_suite(
            {n: plan.node_args(n) for n in NODE_MODULES}, config=plan.config, log_level="warn"
        )
        plant = outcome.plant or {}
        # counted with the pure MCAP scan (every CRC checked): read_run's rosbags reader
        # regenerates its message classes at each call, which would be measured too
        counts = check_mcap(bag).topic_counts()
        if i == n_runs - 1:  # the last bag decoded in full
            run = read_run(bag)
            last_ok = run.complete and run.release_applied_sample == run.releases[0].answers_sample
        else:
            last_ok = True
        published = int(plant.get("samples_published") or 0)
        ok = (
            outcome.spin.code == 0
            and plant.get("fault") is None
            and published == counts.get(SAMPLE.name) == counts.get(STATUS.name) == 1001
            and counts.get(RELEASE.name) == 1
            and plant.get("release_applied_sample") == plant.get("release_answers_sample")
            and last_ok
        )
        wall = float(plant.get("run_wall_time_s") or 0.0)
        rows.append(
            {
                "run": i,
                "rss_mb": round(rss_mb(), 2),
                "per_sample_us": round(1e6 * wall / max(published, 1), 3),
                "ok": ok,
            }
        )
        shutil.rmtree(bag)
        if (i + 1) % max(1, n_runs // 10) == 0 or i + 1 == n_runs:
            print(
                f"  run {i + 1:4d}/{n_runs}: RSS {rows[-1]['rss_mb']:.1f} MB, "
                f"{rows[-1]['per_sample_us']:.0f} us/sample, "
                f"{sum(not r['ok'] for r in rows)} bad so far",
                flush=True,
            )
    elapsed = time.monotonic() - t0
    warm = max(1, n_runs // 10)
    steady = rows[warm:]
    rss = [r["rss_mb"] for r in steady]
    per = [r["per_sample_us"] for r in steady]
    tenth = max(1, len(steady) // 10)
    return {
        "mode": "runs",
        "runs": n_runs,
        "slams": n_runs,
        "bad_runs": sum(not r["ok"] for r in rows),
        "elapsed_s": round(elapsed, 1),
        "warmup_runs_excluded": warm,
        "rss_mb_first_run": rows[0]["rss_mb"],
        "rss_mb_after_warmup": steady[0]["rss_mb"],
        "rss_mb_last": rows[-1]["rss_mb"],
        "rss_growth_mb_per_100_runs": round(100 * slope(rss), 3),
        "rss_median_first_tenth_mb": statistics.median(rss[:tenth]),
        "rss_median_last_tenth_mb": statistics.median(rss[-tenth:]),
        "per_sample_us_median_first_tenth": statistics.median(per[:tenth]),
        "per_sample_us_median_last_tenth": statistics.median(per[-tenth:]),
        "per_sample_drift_pct_per_100_runs": round(
            100 * 100 * slope(per) / statistics.median(per), 3
        ),
        "rows": rows,
    }


def soak_long(t_end: float, work: Path) -> dict[str, Any]:
    from psmeid_ros.bag import read_run
    from psmeid_ros.ros.logger_node import LoggerNode
    from psmeid_ros.ros.plant_node import PlantNode
    from psmeid_ros.ros.spin import run_nodes
    from psmeid_ros.ros.trigger_node import TriggerNode

    bag = work / "long"
    extra = {"t_end": repr(t_end), "peak_window": f"[0.0, {t_end!r}]"}
    plan = _plan(bag, extra)
    nodes: dict[str, Any] = {}

    def make(cls: Any, name: str) -> Any:
        def factory(ctx: Any) -> Any:
            nodes[name] = cls(context=ctx, cli_args=plan.node_args(name), config=plan.config)
            return nodes[name]

        return factory

    samples: list[tuple[float, int, float]] = []
    stop = threading.Event()

    def sampler() -> None:
        while not stop.wait(0.5):
            plant = nodes.get("psmeid_plant")
            if plant is not None:
                samples.append((time.monotonic(), int(plant.samples_published), rss_mb()))

    thread = threading.Thread(target=sampler, daemon=True)
    thread.start()
    t0 = time.monotonic()
    try:
        result = run_nodes(
            [
                make(LoggerNode, "psmeid_logger"),
                make(TriggerNode, "psmeid_trigger"),
                make(PlantNode, "psmeid_plant"),
            ],
            args=["--ros-args", "--log-level", "warn"],
        )
    finally:
        stop.set()
        thread.join()
    elapsed = time.monotonic() - t0
    run = read_run(bag)
    plant = nodes["psmeid_plant"].result()
    # repeated impacts: rising edges of the wave force through 2 N
    above = run.wave_force > 2.0
    impacts = int(above[0]) + int(((~above[:-1]) & above[1:]).sum())
    rates = []
    for (ta, ka, _), (tb, kb, _) in itertools.pairwise(samples):
        if kb > ka and tb > ta:
            rates.append(1e6 * (tb - ta) / (kb - ka))  # us per sample in that interval
    rss = [r for _, _, r in samples]
    warm = max(1, len(rates) // 10)
    steady_rates, steady_rss = rates[warm:], rss[warm:]
    tenth = max(1, len(steady_rates) // 10)
    shutil.rmtree(bag)
    return {
        "mode": "long",
        "t_end_s": t_end,
        "samples_published": plant["samples_published"],
        "samples_recorded": run.n_samples,
        "impacts": impacts,
        "releases": len(run.releases),
        "fault": plant["fault"],
        "exit_code": result.code,
        "elapsed_s": round(elapsed, 1),
        "rss_mb_first": rss[0] if rss else None,
        "rss_mb_last": rss[-1] if rss else None,
        "rss_growth_mb_per_min": round(60 * slope(steady_rss) / 0.5, 3) if steady_rss else None,
        "per_sample_us_median_first_tenth": statistics.median(steady_rates[:tenth])
        if steady_rates
        else None,
        "per_sample_us_median_last_tenth": statistics.median(steady_rates[-tenth:])
        if steady_rates
        else None,
        "intervals": [
            {"t_s": round(t - t0, 2), "samples": k, "rss_mb": round(r, 2)} for t, k, r in samples
        ],
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=300, help="back-to-back runs (default 300)")
    ap.add_argument("--long", type=float, default=None, metavar="T", help="one run of T s")
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "soak.json"), help="JSON file")
    args = ap.parse_args()
    work = Path(tempfile.mkdtemp(prefix="psmeid-soak-"))
    os.environ.setdefault("ROS_LOG_DIR", str(work / "roslog"))
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "OFF"
    from psmeid_ros.ros.launch import private_domain

    load0 = os.getloadavg()
    try:
        with private_domain() as domain:
            print(f"soak on ROS_DOMAIN_ID {domain}, discovery off, work dir {work}")
            if args.long is not None:
                res = soak_long(args.long, work)
            else:
                res = soak_runs(args.runs, work)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    res["load_average_before"] = [round(x, 2) for x in load0]
    res["load_average_after"] = [round(x, 2) for x in os.getloadavg()]
    res["machine"] = (
        f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"
    )
    res["date"] = time.strftime("%Y-%m-%d %H:%M:%S")
    summary = {k: v for k, v in res.items() if k not in ("rows", "intervals")}
    print(json.dumps(summary, indent=2))
    Path(args.out).write_text(json.dumps(res, indent=1) + "\n")
    print(f"wrote {args.out}")
    bad = res.get("bad_runs", 0) or (res.get("fault") is not None)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
