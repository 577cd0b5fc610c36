"""Real time: the suite at 100 kHz and real-time factor 1, measured; results as JSON.

Run from the repository root (part of ``benchmarks/run.py``, or alone)::

    .venv/bin/python benchmarks/realtime.py            # the full run, a few minutes
    .venv/bin/python benchmarks/realtime.py --quick    # shorter runs, fewer slams
    .venv/bin/python benchmarks/realtime.py --render-docs  # only the docs, from the JSON

This module measures and writes the results JSON; ``realtime_render.py`` turns results
into the tables, the prose of README and docs/performance.md and the lateness plot.

Every run is the real launcher (``psmeid_ros.ros.launch``, what ``psmeid run`` uses), paced
at real-time factor 1 with ``thread_priority`` (SCHED_FIFO on every thread: trigger 70,
plant 60, logger 40; the causal three-process rows all three at 60, ``CAUSAL_PRIORITY``;
in one process the three nodes share one priority, the last applied) and
``lock_memory``, in three processes and in one (``--in-process``: the nodes on the
intra-process bus), with 1, 10, 20, 25, 50 and 100 samples per message:

1. Sustained: a 1 s run (100,001 samples): achieved real-time factor (sim time / wall
   time from sample 0 to the last sample), deadline misses (messages out more than one
   message period after their deadline), how late messages went out (p50/p99/max),
   samples published and recorded (read back from the bag's MCAP statistics).
2. Slams: 100 episodes of one long-lived suite for one process with 25 samples per message
   (the default of a paced ``psmeid run``) and for three processes with 10 (``HUNDRED``),
   20 for each other configuration
   (``episodes``: the plant
   resets for the next slam, the trigger re-arms on the STATE_EPISODE sample). Per
   episode: the release lateness (applied - commanded sample; the actuator applies an
   early command exactly at its sample), the command slack (commanded sample - sample at
   arrival), and the acc ratio from the bag against the lockstep run's (the offline run
   released at the commanded sample). Histograms of the lateness in a PNG.
3. Lockstep throughput with batches: samples/s of a 10,001-sample lockstep run.
4. Where the time goes: the plant's integration per sample with each kernel of the
   segment path (the C sample map and numpy; the steady state, and the calls that meet a
   contact change), the trigger's decision per sample (Python core with its quiet-stretch
   skip, the C99 core through ctypes a sample or a batch per call), the logger's cost per
   sample (batch in, per-sample copy, MCAP write; the writer process's hand-over). Beside
   the rows of 1. and 2., each run's pacing thread: wall time per message integrating and
   publishing (in one process the publish runs the trigger and the logger's inbox too) and
   the share of the run it was busy (``pacing_table``).
5. The wire's floor (``dds_floor.py``): three processes that only publish, take and answer
   the suite's messages in the leanest rclpy loop, per batch size: CPU per message per
   process and the round trip. No node with more work can do better.

The machine is shared: the load average before and after is recorded with the results.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import random
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(HERE))  # dds_floor and realtime_render, also when loaded by path

from realtime_render import (  # noqa: E402
    DEFAULT,
    PARAMS,
    RESULTS,
    costs_table,
    floor_table,
    pacing_table,
    plot,
    table,
)
from realtime_render import main as render_main  # noqa: E402

from psmeid_ros.bag.cdr import unpack_plant_batch, unpack_plant_sample  # noqa: E402
from psmeid_ros.model.simulate import simulate  # noqa: E402
from psmeid_ros.params.run_config import load_plant_params  # noqa: E402

BATCHES = (1, 10, 20, 25, 50, 100)
#: the configurations with 100 slams (20 for every other one): the default layout of a
#: paced ``psmeid run`` (``DEFAULT``: one process on the intra-process bus, 25 samples per
#: message), and three processes (the layout of ``--processes`` and of lockstep runs)
#: with 10
HUNDRED = (("three processes", 10), DEFAULT)
#: SCHED_FIFO priorities: the trigger (the latency path) above the plant above the logger
#: (equal FIFO priorities would let a busy node hold a core from the others)
PRIORITY = {"psmeid_plant": 60, "psmeid_trigger": 70, "psmeid_logger": 40}
#: the causal three-process rows: the three nodes at one priority. A trigger above the
#: plant preempts the plant's publish at every message (its wall time 80-100 us against
#: 30 with equal priorities, and more CPU per message in both), and a causal plant waits
#: for the trigger's answers anyway: the trigger's promptness buys no correctness. A
#: logger below the two starves with one sample per message (N = 1: 6-8 of 20 slams with
#: samples missing from the bag, its keep-last queue overrun). Alternating runs
#: (benchmarks/causal_ab.py, results-causal-ab-priority.json): x1.13 at N = 10, x2.8 at N = 1.
CAUSAL_PRIORITY = {"psmeid_plant": 60, "psmeid_trigger": 60, "psmeid_logger": 60}
RT = {"lock_memory": True}
WAVE, ACC = 3, 2  # columns of the outputs


def _launch(
    tmp: Path,
    *,
    in_process: bool,
    plant: dict[str, Any],
    physics: dict[str, Any],
    params_file: Path = PARAMS,
    priority: dict[str, int] | None = None,
) -> tuple[dict[str, Any], Path, float]:
    from psmeid_ros.ros.launch import LaunchPlan, launch

    prio = PRIORITY if priority is None else priority

    bag = tmp / "bag"
    plan = LaunchPlan(
        bag=bag,
        params_file=params_file,
        physics=physics,
        nodes={
            "psmeid_plant": {**plant, **RT, "thread_priority": prio["psmeid_plant"]},
            "psmeid_trigger": {**RT, "thread_priority": prio["psmeid_trigger"]},
            "psmeid_logger": {**RT, "thread_priority": prio["psmeid_logger"]},
        },
        in_process=in_process,
        discovery="localhost",
        domain_id=random.randint(110, 190),
        timeout_s=600.0,
        log_dir=tmp / "logs",
        log_level="warn" if in_process else None,
    )
    w0 = time.perf_counter()
    res = launch(plan)
    wall = time.perf_counter() - w0
    if res.plant is None:
        raise RuntimeError(f"run failed: {res.error_lines()} (exit codes {res.exit_codes})")
    plant = dict(res.plant)
    plant["exit_codes"] = dict(res.exit_codes)  # a node that gave up is reported, not hidden
    plant["error_lines"] = res.error_lines()  # and what it said
    return plant, bag, wall


def _zombie(stat: str) -> bool:
    """Whether a ``/proc/PID/stat`` line is a zombie's (gone, not yet reaped)."""
    return stat.rsplit(")", 1)[1].split(maxsplit=1)[0] == "Z"


def _alive(pid: int) -> bool:
    """Whether process ``pid`` runs (is neither gone nor a zombie waiting to be reaped)."""
    try:
        return not _zombie(Path(f"/proc/{pid}/stat").read_text())
    except OSError:
        return False


class NodeCpu:
    """Where the CPU goes in a three-process run: a thread that samples every thread of
    the node processes under this one (``/proc``, every 20 ms, at SCHED_FIFO 90 when the
    OS allows, so that the nodes' own FIFO threads cannot starve it) while the run goes,
    then the CPU of each process and of its busiest threads per message, over the span in
    which the plant's pacing thread ran (the plant's busiest thread but its main one)."""

    _NODES = ("plant", "trigger", "logger")

    def __init__(self) -> None:
        import threading

        self._series: list[tuple[float, dict[tuple[str, int, str], float]]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._tck = os.sysconf("SC_CLK_TCK")

    def __enter__(self) -> NodeCpu:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()

    def _pids(self) -> dict[str, int]:
        me, out = os.getpid(), {}
        for p in Path("/proc").iterdir():
            if not p.name.isdigit():
                continue
            try:
                stat = (p / "stat").read_text()
                if int(stat.rsplit(")", 1)[1].split()[1]) != me:
                    continue
                cmd = (p / "cmdline").read_text()
            except (OSError, ValueError):
                continue
            if _zombie(stat):
                continue
            for name in self._NODES:
                if f"psmeid_ros.ros.{name}_node" in cmd:
                    out[name] = int(p.name)
        return out

    def _run(self) -> None:
        with contextlib.suppress(OSError):
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(90))  # this thread
        pids: dict[str, int] = {}
        while not self._stop.wait(0.02):
            if len(pids) < 3:
                pids = self._pids()
            snap: dict[tuple[str, int, str], float] = {}
            for name, pid in list(pids.items()):
                if not _alive(pid):  # a node of the run before: this run's is found next
                    del pids[name]
                    continue
                with contextlib.suppress(OSError, ValueError):
                    for t in Path(f"/proc/{pid}/task").iterdir():
                        st = (t / "stat").read_text()
                        f = st.rsplit(")", 1)[1].split()
                        comm = st[st.index("(") + 1 : st.rindex(")")]
                        snap[(name, int(t.name), comm)] = (int(f[11]) + int(f[12])) / self._tck
            if snap:
                self._series.append((time.monotonic(), snap))

    def summary(self, messages_per_s: float) -> dict[str, Any] | None:
        """CPU per message (µs) of each process and of the six busiest threads, and the
        cores the three took, over the pacing thread's span; None without that span."""
        series = self._series
        mains: set[int] = set()
        for _, sn in series:
            lowest: dict[str, int] = {}
            for name, tid, _comm in sn:
                lowest[name] = min(lowest.get(name, tid), tid)
            mains.update(lowest.values())
        best: dict[tuple[str, int, str], float] = {}
        for _, sn in series:
            for k, v in sn.items():
                if k[0] == "plant" and k[1] not in mains:
                    best[k] = max(best.get(k, 0.0), v)
        if not best or messages_per_s <= 0:
            return None
        pacing = max(best, key=lambda k: best[k])
        idx = [i for i, (_, sn) in enumerate(series) if pacing in sn]
        vals = [series[i][1][pacing] for i in idx]
        # from the last sample before the pacing thread's first tick to the first after its
        # last one: the whole span it ran (the counters move in clock ticks, 10 ms, so a
        # span between ticks alone can be too short for the other nodes' counters to move)
        first = next((j for j, v in enumerate(vals) if v > vals[0]), None)
        last = next((j for j, v in enumerate(vals) if v == vals[-1]), None)
        if first is None or last is None or last - first < 2:
            return None
        (t0, a), (t1, b) = series[idx[first - 1]], series[idx[last]]
        span = t1 - t0
        per = {k: (v - a[k]) / span for k, v in b.items() if k in a and v > a[k]}
        procs = {n: sum(v for k, v in per.items() if k[0] == n) for n in self._NODES}
        top = sorted(per.items(), key=lambda kv: -kv[1])[:6]
        return {
            "span_s": span,
            "cores": sum(procs.values()),
            "us_per_message": {n: v / messages_per_s * 1e6 for n, v in procs.items()},
            "busiest_threads_us_per_message": {
                f"{k[0]} {k[2]}{' (pacing)' if k == pacing else ''}"
                f"{' (main)' if k[1] in mains else ''} {k[1]}": v / messages_per_s * 1e6
                for k, v in top
            },
        }


def _counts(bag: Path) -> dict[str, int]:
    """Messages per topic, from the MCAP summary statistics."""
    from mcap.reader import make_reader

    (mcap,) = sorted(bag.glob("*.mcap"))
    with mcap.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics is not None
    by_id = {c.id: c.topic for c in summary.channels.values()}
    return {by_id[k]: v for k, v in summary.statistics.channel_message_counts.items()}


def _samples(bag: Path) -> tuple[np.ndarray, np.ndarray]:
    """(sample index, (n, 7) outputs) of every recorded sample, in index order."""
    from mcap.reader import make_reader

    (mcap,) = sorted(bag.glob("*.mcap"))
    idx: list[np.ndarray] = []
    cols: list[np.ndarray] = []
    with mcap.open("rb") as f:
        for _, channel, message in make_reader(f).iter_messages(
            topics=["/psmeid/plant/samples", "/psmeid/plant/sample"]
        ):
            if channel.topic.endswith("samples"):
                b = unpack_plant_batch(message.data)
                idx.append(b.sample_index)
                cols.append(b.floats[:7].T.copy())
            else:
                f_ = unpack_plant_sample(message.data)
                idx.append(np.array([f_[1]]))
                cols.append(np.array([f_[2:9]]))
    if not idx:  # nothing recorded (a run that failed at its start)
        return np.zeros(0, dtype=np.int64), np.zeros((0, 7))
    k = np.concatenate(idx)
    out = np.concatenate(cols)
    order = np.argsort(k, kind="stable")
    return k[order], out[order]


def _late(plant: dict[str, Any]) -> dict[str, float] | None:
    return plant.get("publish_lateness_us")


def sustained(quick: bool) -> list[dict[str, Any]]:
    t_end = 0.2 if quick else 1.0
    rows = []
    for in_process in (False, True):
        for n in BATCHES:
            with tempfile.TemporaryDirectory(prefix="psmeid-rt-") as d:
                plant, bag, wall = _launch(
                    Path(d),
                    in_process=in_process,
                    plant={
                        "mode": "paced",
                        "pacing": "free",
                        "real_time_factor": 1.0,
                        "samples_per_message": n,
                    },
                    physics={"t_end": t_end},
                )
                counts = _counts(bag)
            recorded = counts.get("/psmeid/logger/sample" if n > 1 else "/psmeid/plant/sample", 0)
            rows.append(
                {
                    "processes": "one process" if in_process else "three processes",
                    "samples_per_message": n,
                    "samples": int(plant["samples_published"]),
                    "achieved_real_time_factor": plant["achieved_real_time_factor"],
                    "deadline_misses": plant["deadline_misses"],
                    "messages": plant["messages_published"],
                    "publish_lateness_us": _late(plant),
                    "pacing_us_per_message": plant.get("pacing_us_per_message"),
                    "samples_recorded": recorded,
                    "published_equals_recorded": recorded == plant["samples_published"],
                    "launch_wall_s": wall,
                    "realtime": plant.get("realtime"),
                    "fault": plant.get("fault"),
                    "exit_codes": plant["exit_codes"],
                    "error_lines": plant["error_lines"],
                }
            )
            print(_row_text(rows[-1]), flush=True)
    return rows


def _row_text(r: dict[str, Any]) -> str:
    late = r.get("publish_lateness_us") or {}
    if r["achieved_real_time_factor"] is None:
        return (
            f"  {r['processes']:15s} N={r['samples_per_message']:3d}: no real-time factor "
            f"(fault {r.get('fault')!r}, exit codes {r.get('exit_codes')}), "
            f"{r['samples_recorded']} of {r['samples']} recorded"
            + "".join(f"\n    {line}" for line in r.get("error_lines", []))
        )
    return (
        f"  {r['processes']:15s} N={r['samples_per_message']:3d}: RTF "
        f"{r['achieved_real_time_factor']:.4f}, {r['deadline_misses']} misses of "
        f"{r['messages']} messages, late p50 {late.get('p50', 0):.0f} us p99 "
        f"{late.get('p99', 0):.0f} us, {r['samples_recorded']} of {r['samples']} recorded"
    )


def slams(quick: bool) -> list[dict[str, Any]]:
    p = load_plant_params(PARAMS, ["damper=psmeid"])
    m = p.steps_per_sample
    none = simulate(load_plant_params(PARAMS, ["damper=none"]))
    window = (none.t >= p.peak_window[0] - 1e-9) & (none.t <= p.peak_window[1] + 1e-9)
    a_none = float(np.max(np.abs(none.tip_acceleration[window])))
    lockstep: dict[int, float] = {}
    rows = []
    for in_process in (False, True):
        for n in BATCHES:
            name = ("one process" if in_process else "three processes", n)
            episodes = (100 if name in HUNDRED else 20) // (5 if quick else 1)
            with tempfile.TemporaryDirectory(prefix="psmeid-rt-") as d:
                plant, bag, wall = _launch(
                    Path(d),
                    in_process=in_process,
                    plant={
                        "mode": "paced",
                        "pacing": "free",
                        "real_time_factor": 1.0,
                        "samples_per_message": n,
                        "episodes": episodes,
                    },
                    physics={},
                )
                k, outs = _samples(bag)
            per = p.n_samples + 1
            eps = plant["episodes"]
            late, slack, ratio, dratio = [], [], [], []
            missing = 0
            for e in eps:
                first = e["first_sample"]
                sel = (k >= first) & (k < first + per)
                acc = outs[sel, ACC]
                due = e["due_sample"]
                if due is None:
                    continue
                late.append(e["late_samples"])  # the plant's own report
                slack.append(e["command_slack_samples"])
                if acc.size != per:  # samples of this episode missing from the bag
                    missing += 1
                    continue
                got = float(np.max(np.abs(acc[window]))) / a_none
                if due not in lockstep:
                    lockstep[due] = _acc_ratio(p, due * m, window, a_none)
                ratio.append(got)
                dratio.append(got - lockstep[due])
            lat = np.array(late)
            rows.append(
                {
                    "processes": name[0],
                    "samples_per_message": n,
                    "episodes": len(eps),
                    "released": len(late),
                    "episodes_with_samples_missing": missing,
                    "on_time": int(np.sum(lat == 0)),
                    "late_p50": float(np.percentile(lat, 50)) if lat.size else None,
                    "late_p99": float(np.percentile(lat, 99)) if lat.size else None,
                    "late_max": int(lat.max()) if lat.size else None,
                    "late_over_10": int(np.sum(lat > 10)),
                    "lateness_samples": late,
                    "command_slack_samples": slack,
                    "slack_min": int(min(slack)) if slack else None,
                    "slack_p50": float(np.median(slack)) if slack else None,
                    "acc_ratio": ratio,
                    "acc_ratio_minus_lockstep": dratio,
                    "within_0_005": int(np.sum(np.abs(np.array(dratio)) <= 0.005)),
                    "achieved_real_time_factor": plant["achieved_real_time_factor"],
                    "deadline_misses": plant["deadline_misses"],
                    "pacing_us_per_message": plant.get("pacing_us_per_message"),
                    "launch_wall_s": wall,
                    "exit_codes": plant["exit_codes"],
                }
            )
            r = rows[-1]
            print(
                f"  {name[0]:15s} N={n:3d}: {r['released']}/{r['episodes']} released, "
                f"{r['on_time']} at the commanded sample, late p50/p99/max "
                f"{r['late_p50']}/{r['late_p99']}/{r['late_max']}, slack min "
                f"{r['slack_min']}, acc ratio within 0.005 of lockstep {r['within_0_005']}",
                flush=True,
            )
    return rows


CONVERGED = REPO / "params" / "converged.yaml"
#: the three-process batch sizes of the causal rows
CAUSAL_BATCHES = (1, 5, 10, 25)


def episode_row(
    *,
    params_file: Path,
    in_process: bool,
    n: int,
    episodes: int,
    pacing: str,
    rtf: float = 1.0,
    label: str = "",
) -> dict[str, Any]:
    """One paced run of ``episodes`` slams: per slam the release lateness, and the acc and
    band-limited ratios from the bag against the offline run released at the commanded
    sample (what lockstep gives); the stalls (causal), misses and achieved RTF."""
    from psmeid_ros.analysis.shock import max_abs_band

    p = load_plant_params(params_file, ["damper=psmeid"])
    none = simulate(load_plant_params(params_file, ["damper=none"]))
    window = (none.t >= p.peak_window[0] - 1e-9) & (none.t <= p.peak_window[1] + 1e-9)
    bw = p.acc_bandwidth_hz
    priority = CAUSAL_PRIORITY if pacing == "causal" and not in_process else PRIORITY
    a_none = float(np.max(np.abs(none.tip_acceleration[window])))
    b_none = max_abs_band(none.t, none.tip_acceleration, bw, window)
    cpu = NodeCpu() if not in_process else None
    with tempfile.TemporaryDirectory(prefix="psmeid-rt-") as d, cpu or contextlib.nullcontext():
        plant, bag, wall = _launch(
            Path(d),
            in_process=in_process,
            plant={
                "mode": "paced",
                "pacing": pacing,
                "real_time_factor": rtf,
                "samples_per_message": n,
                "episodes": episodes,
            },
            physics={},
            params_file=params_file,
            priority=priority,
        )
        k, outs = _samples(bag)
    per = p.n_samples + 1
    ref: dict[int, tuple[float, float]] = {}
    late, dacc, dband = [], [], []
    missing = 0
    for e in plant["episodes"]:
        due = e["due_sample"]
        if due is None:
            continue
        late.append(e["late_samples"])
        sel = (k >= e["first_sample"]) & (k < e["first_sample"] + per)
        acc = outs[sel, ACC]
        if acc.size != per:
            missing += 1
            continue
        if due not in ref:
            r = simulate(p, release_step=due * p.steps_per_sample)
            ref[due] = (
                float(np.max(np.abs(r.tip_acceleration[window]))) / a_none,
                max_abs_band(r.t, r.tip_acceleration, bw, window) / b_none,
            )
        dacc.append(float(np.max(np.abs(acc[window]))) / a_none - ref[due][0])
        dband.append(max_abs_band(none.t, acc, bw, window) / b_none - ref[due][1])
    lat = np.array(late)
    row = {
        "label": label,
        "params": params_file.name,
        "processes": "one process" if in_process else "three processes",
        "pacing": pacing,
        "samples_per_message": n,
        "asked_real_time_factor": rtf,
        "episodes": len(plant["episodes"]),
        "released": len(late),
        "on_time": int(np.sum(lat == 0)),
        "late_max": int(lat.max()) if lat.size else None,
        "episodes_with_samples_missing": missing,
        "samples_published": plant["samples_published"],
        "acc_within_0_005": int(np.sum(np.abs(np.array(dacc)) <= 0.005)),
        "band_within_0_005": int(np.sum(np.abs(np.array(dband)) <= 0.005)),
        "acc_ratio_minus_lockstep_max": float(np.max(np.abs(dacc))) if dacc else None,
        "band_ratio_minus_lockstep_max": float(np.max(np.abs(dband))) if dband else None,
        "achieved_real_time_factor": plant["achieved_real_time_factor"],
        "deadline_misses": plant["deadline_misses"],
        "messages": plant["messages_published"],
        "stalls": plant.get("stalls"),
        "stall_s": plant.get("stall_s"),
        "pacing_us_per_message": plant.get("pacing_us_per_message"),
        "thread_priority": priority,
        "cpu": None
        if cpu is None or not plant.get("run_wall_time_s")
        else cpu.summary(plant["messages_published"] / plant["run_wall_time_s"]),
        "launch_wall_s": wall,
        "exit_codes": plant["exit_codes"],
        "fault": plant.get("fault"),
        "load_average": list(os.getloadavg()),
    }
    print("  " + episode_text(row), flush=True)
    return row


def episode_text(r: dict[str, Any]) -> str:
    stalls = f", {r['stalls']} stalls ({r['stall_s']:.3f} s)" if r.get("stalls") is not None else ""
    return (
        f"{r['label'] or r['params']:10s} {r['processes']:15s} {r['pacing']:6s} "
        f"N={r['samples_per_message']:3d}: {r['on_time']}/{r['episodes']} at the commanded "
        f"sample (late max {r['late_max']}), acc within 0.005 {r['acc_within_0_005']}, band "
        f"within 0.005 {r['band_within_0_005']}, RTF {r['achieved_real_time_factor'] or 0:.4f}"
        f"{stalls}, {r['deadline_misses']} misses of {r['messages']} messages, "
        f"{r['episodes_with_samples_missing']} slams with samples missing"
        + (f"; fault: {r['fault']}" if r.get("fault") else "")
    )


#: The converged rows' second batch size: past the trigger's release delay. A causal plant
#: never integrates past the trigger's release_free_until, so while the trigger is ARMED
#: its messages are cut to what that allows (delay + debounce samples), and once the
#: trigger has released (no release can come again) they are whole: every release still
#: lands at its sample, with half the messages of the auto 25.
CONVERGED_LARGE_N = 50


def converged(quick: bool) -> dict[str, Any]:
    """The converged model (params/converged.yaml) in real time in one process: a 1 s
    sustained run (causal) and 100 slams (causal), each with the auto batch and with
    :data:`CONVERGED_LARGE_N` samples per message, and where the plant's time goes: its
    steady per-sample cost against the paper's 5-mode model."""
    out: dict[str, Any] = {"plant_cost": plant_cost()}
    t_end = 0.2 if quick else 1.0
    for key, n in (("sustained", 0), ("sustained_large_n", CONVERGED_LARGE_N)):
        out[key] = converged_sustained(t_end, n)
    for key, n in (("slams", 0), ("slams_large_n", CONVERGED_LARGE_N)):
        out[key] = episode_row(
            params_file=CONVERGED,
            in_process=True,
            n=n,
            episodes=20 if quick else 100,
            pacing="causal",
            label="converged",
        )
    return out


def converged_sustained(t_end: float, n: int) -> dict[str, Any]:
    """The converged model's sustained run of ``t_end`` s, ``n`` samples per message (0:
    auto), causal, in one process."""
    with tempfile.TemporaryDirectory(prefix="psmeid-rt-") as d:
        plant, bag, _wall = _launch(
            Path(d),
            in_process=True,
            plant={
                "mode": "paced",
                "pacing": "causal",
                "real_time_factor": 1.0,
                "samples_per_message": n,
            },
            physics={"t_end": t_end},
            params_file=CONVERGED,
        )
        counts = _counts(bag)
    recorded = counts.get("/psmeid/logger/sample", 0)
    su = {
        "t_end_s": t_end,
        "samples": plant["samples_published"],
        "samples_recorded": recorded,
        "samples_per_message": plant["samples_per_message"],
        "achieved_real_time_factor": plant["achieved_real_time_factor"],
        "deadline_misses": plant["deadline_misses"],
        "messages": plant["messages_published"],
        "stalls": plant.get("stalls"),
        "stall_s": plant.get("stall_s"),
        "backlog_stalls": plant.get("backlog_stalls"),
        "pacing_us_per_message": plant.get("pacing_us_per_message"),
        "exit_codes": plant["exit_codes"],
        "load_average": list(os.getloadavg()),
    }
    print(
        f"  converged sustained {t_end:g} s, N={su['samples_per_message']}: RTF "
        f"{su['achieved_real_time_factor'] or 0:.4f}, "
        f"{su['samples_recorded']} of {su['samples']} recorded, {su['stalls']} stalls "
        f"({su['backlog_stalls']} for the logger's backlog), "
        f"{su['deadline_misses']} misses of {su['messages']} messages; pacing thread "
        f"{su['pacing_us_per_message']}",
        flush=True,
    )
    return su


def plant_cost() -> dict[str, Any]:
    """The plant's steady integration cost per sample (C kernel, batches of 25), the
    paper's 5-mode model against the converged 20-mode one, us per sample (wall)."""
    from psmeid_ros.model.beam import modal_reduction
    from psmeid_ros.model.plant import Plant
    from psmeid_ros.model.simulate import resolve_params
    from psmeid_ros.model.stepper import Stepper

    out: dict[str, Any] = {}
    for name, path in (("paper", PARAMS), ("converged", CONVERGED)):
        p = load_plant_params(path, ["t_end=0.2"])
        modes = modal_reduction(p.EI, p.rho * p.area, p.L, p.n_elements, p.n_modes)
        p = resolve_params(p, modes)
        st = Stepper(Plant(p, modes), locate_contacts=p.locate_contacts, release_step=310)
        st.prepare()
        steady_t = steady_n = 0.0
        t_all = time.perf_counter()
        for _ in range(p.n_samples // 25):
            fb = st.fallback_steps
            t0 = time.perf_counter()
            st.advance_batch(25)
            dt = time.perf_counter() - t0
            if st.fallback_steps == fb:
                steady_t += dt
                steady_n += 25
        t_all = time.perf_counter() - t_all
        out[name] = {
            "n_modes": p.n_modes,
            "steps_per_sample": p.steps_per_sample,
            "kernel": st.kernel,
            "us_per_sample_steady": steady_t / max(steady_n, 1) * 1e6,
            "us_per_sample_whole_run": t_all / p.n_samples * 1e6,
        }
        print(f"  plant cost {name}: {out[name]}", flush=True)
    return out


def causal_three(quick: bool) -> list[dict[str, Any]]:
    """Three processes, causal, at real-time factor 1 (the plant stalls where the
    trigger's answers are late: the achieved RTF is what the machine allows)."""
    return [
        episode_row(
            params_file=PARAMS,
            in_process=False,
            n=n,
            episodes=5 if quick else 20,
            pacing="causal",
            label="paper",
        )
        for n in CAUSAL_BATCHES
    ]


#: Under load: competing CPU-bound processes, and their bound, s.
LOAD_PROCESSES = 2
LOAD_BOUND_S = 900


def under_load(quick: bool) -> dict[str, Any]:
    """Slams with two competing CPU-bound processes on the machine (started here,
    bounded, killed at the end): one process (N = 25) and three (N = 10), causal and
    free."""
    import subprocess

    spin = (
        f"import time\nend = time.monotonic() + {LOAD_BOUND_S}\nwhile time.monotonic() < end: pass"
    )
    # normal scheduling and a bounded life: this process's threads may hold SCHED_FIFO
    # from an earlier in-process run (it is applied to every thread of the process), and a
    # child inherits it: a busy loop at FIFO priority would starve the machine
    procs = [
        subprocess.Popen(["chrt", "--other", "0", sys.executable, "-c", spin])
        for _ in range(LOAD_PROCESSES)
    ]
    rows: list[dict[str, Any]] = []
    try:
        time.sleep(1.0)
        rows = [
            episode_row(
                params_file=PARAMS,
                in_process=in_process,
                n=n,
                episodes=5 if quick else 20,
                pacing=pacing,
                label="loaded",
            )
            for in_process, n in ((True, 25), (False, 10))
            for pacing in ("causal", "free")
        ]
    finally:
        for proc in procs:
            proc.kill()
            proc.wait()
    return {"competing_processes": LOAD_PROCESSES, "rows": rows}


def _acc_ratio(p: Any, release_step: int, window: np.ndarray, a_none: float) -> float:
    res = simulate(p, release_step=release_step)
    return float(np.max(np.abs(res.tip_acceleration[window]))) / a_none


def lockstep(quick: bool) -> list[dict[str, Any]]:
    rows = []
    for in_process in (False, True):
        for n in BATCHES:
            with tempfile.TemporaryDirectory(prefix="psmeid-rt-") as d:
                plant, _bag, _wall = _launch(
                    Path(d),
                    in_process=in_process,
                    plant={"mode": "lockstep", "samples_per_message": n},
                    physics={"t_end": 0.1},
                )
            s = int(plant["samples_published"])
            rows.append(
                {
                    "processes": "one process" if in_process else "three processes",
                    "samples_per_message": n,
                    "samples": s,
                    "run_wall_time_s": plant["run_wall_time_s"],
                    "samples_per_s": s / plant["run_wall_time_s"],
                    "messages": plant["messages_published"],
                }
            )
            r = rows[-1]
            print(
                f"  {r['processes']:15s} N={n:3d}: {r['samples_per_s']:,.0f} samples/s "
                f"({r['messages']} messages)",
                flush=True,
            )
    return rows


def costs() -> dict[str, Any]:
    """Per-sample costs of the parts, in one process, best of 3 (wall clock)."""
    from psmeid_ros.bag.cdr import pack_plant_batch, unbatch_plant_samples
    from psmeid_ros.bag.writer import BagWriter
    from psmeid_ros.model.beam import modal_reduction
    from psmeid_ros.model.plant import Plant
    from psmeid_ros.model.simulate import resolve_params
    from psmeid_ros.model.stepper import Stepper
    from psmeid_ros.ros.topics import LOGGER_SAMPLE, SAMPLES
    from psmeid_ros.trigger.core import TriggerCore, TriggerParams

    p = load_plant_params(PARAMS, ["t_end=1.0"])
    modes = modal_reduction(p.EI, p.rho * p.area, p.L, p.n_elements, p.n_modes)
    p = resolve_params(p, modes)
    out: dict[str, Any] = {}

    def best(fn: Any, repeat: int = 3) -> float:
        ts = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            fn()
            ts.append(time.perf_counter() - t0)
        return min(ts)

    # plant: a whole 1 s run in batches of 10 (the real-time default) and of 100, with
    # each kernel of the segment path; calls are split into those the segment path did
    # alone (the steady state) and those with a sample on the per-sample path (a contact
    # change: located steps in Python)
    for kern, size in (("c", 10), ("numpy", 10), ("c", 100), ("numpy", 100)):
        st = Stepper(
            Plant(p, modes), locate_contacts=p.locate_contacts, release_step=310, kernel=kern
        )
        st.prepare()
        steady_t = steady_n = 0.0
        event_t: list[float] = []
        perf = time.perf_counter
        t_all = perf()
        for _ in range(p.n_samples // size):
            fb = st.fallback_steps
            t0 = perf()
            st.advance_batch(size)
            dt = perf() - t0
            if st.fallback_steps == fb:
                steady_t += dt
                steady_n += size
            else:
                event_t.append(dt)
        t_all = perf() - t_all
        key = f"plant_{kern}" if size == 10 else f"plant_{kern}_n{size}"
        out[f"{key}_kernel"] = st.kernel
        out[f"{key}_us_per_sample_whole_run"] = t_all / p.n_samples * 1e6
        out[f"{key}_us_per_sample_steady"] = steady_t / max(steady_n, 1) * 1e6
        out[f"{key}_event_calls"] = len(event_t)
        out[f"{key}_event_call_us_p50"] = float(np.median(event_t)) * 1e6 if event_t else 0.0
        out[f"{key}_event_call_us_max"] = float(max(event_t)) * 1e6 if event_t else 0.0
        out[f"{key}_event_share_of_time"] = sum(event_t) / t_all
    out["plant_segment_share"] = st.segment_done / p.n_samples
    out["plant_fallback_samples"] = p.n_samples - st.block_samples
    out["plant_us_per_sample_steady"] = out["plant_c_us_per_sample_steady"]
    out["plant_us_per_sample_whole_run"] = out["plant_c_us_per_sample_whole_run"]
    # trigger: a slam-free stream of batches of 100 (the common case), then the C core
    params = TriggerParams()
    values = np.full(100_000, 0.5)
    core = TriggerCore(params)

    def py_trigger() -> None:
        core.reset()
        for b in range(1000):
            i, k = 0, b * 100
            chunk = values[k : k + 100]
            while i < 100:
                j = core.skip_quiet(k + i, chunk[i:])
                if j:
                    i += j
                    continue
                core.step(k + i, float(chunk[i]))
                i += 1

    out["trigger_python_us_per_sample"] = best(py_trigger) / values.size * 1e6
    vals = values[:20_000].tolist()

    def py_steps() -> None:
        c = TriggerCore(params)
        for k, x in enumerate(vals):
            c.step(k, x)

    out["trigger_python_step_us_per_sample"] = best(py_steps) / len(vals) * 1e6
    try:
        from psmeid_ros.firmware.host import load_host_core

        fw = load_host_core(params)

        def c_steps() -> None:
            fw.reset()
            for k, x in enumerate(vals):
                fw.step(k, x)

        out["trigger_c99_ctypes_us_per_sample"] = best(c_steps) / len(vals) * 1e6

        def c_batches() -> None:  # the trigger node's batch path: one C call per batch
            fw.reset()
            for b in range(1000):
                i, k = 0, b * 100
                chunk = values[k : k + 100]
                while i < 100:
                    i += fw.run(k + i, chunk[i:])[0]

        out["trigger_c99_batch_us_per_sample"] = best(c_batches) / values.size * 1e6
    except Exception as exc:  # no compiler: say so
        out["trigger_c99_ctypes_us_per_sample"] = f"not measured: {exc}"
        out["trigger_c99_batch_us_per_sample"] = f"not measured: {exc}"
    # logger: 100,000 samples in batches of 100 through the writer, with the copies
    rng = np.random.default_rng(0)
    batches = [
        pack_plant_batch(
            k * 10_000,
            k,
            10_000,
            rng.standard_normal((100, 7)),
            rng.random(100),
            np.zeros(100, bool),
            np.zeros(100, np.uint8),
        )
        for k in range(0, 100_000, 100)
    ]

    def logger(unbatch: bool) -> None:
        with tempfile.TemporaryDirectory() as d, BagWriter(Path(d) / "b") as w:
            w.add_topic(SAMPLES.name, SAMPLES.msgtype)
            w.add_topic(LOGGER_SAMPLE.name, LOGGER_SAMPLE.msgtype)
            for i in range(0, len(batches), 10):
                group = batches[i : i + 10]
                w.write_batch(SAMPLES.name, group, [i * 1_000_000] * len(group))
                if unbatch:
                    for data in group:
                        msgs, stamps = unbatch_plant_samples(data)
                        w.write_batch(LOGGER_SAMPLE.name, msgs, stamps)

    out["logger_samples_per_s_batches_only"] = 100_000 / best(lambda: logger(False))
    out["logger_samples_per_s_with_copies"] = 100_000 / best(lambda: logger(True))

    # the writer process (bag_writer: process, the default in one process): what the
    # logger's thread spends handing the batches over, and the whole bag until closed
    from psmeid_ros.bag.writer_process import WriterProcess

    def handed() -> tuple[float, float]:
        with tempfile.TemporaryDirectory() as d:
            w = WriterProcess(Path(d) / "b")
            w.add_topic(SAMPLES.name, SAMPLES.msgtype)
            w.add_topic(LOGGER_SAMPLE.name, LOGGER_SAMPLE.msgtype)
            t0 = time.perf_counter()
            for i in range(0, len(batches), 10):
                group = batches[i : i + 10]
                n = sum(unpack_plant_batch(d).count for d in group)
                w.write_plant_batches(
                    SAMPLES.name, group, [i * 1_000_000] * len(group), LOGGER_SAMPLE.name, n
                )
            t1 = time.perf_counter()
            w.close()
            return t1 - t0, time.perf_counter() - t0

    runs = [handed() for _ in range(3)]
    total = sum(unpack_plant_batch(d).count for d in batches)
    out["logger_process_hand_over_us_per_sample"] = min(r[0] for r in runs) / total * 1e6
    out["logger_process_samples_per_s_until_closed"] = total / min(r[1] for r in runs)
    return out


SECTIONS = ("sustained", "slams", "causal", "converged", "load", "lockstep", "costs", "floor")


def realtime_section(
    quick: bool = False,
    sustained_rows: list[dict[str, Any]] | None = None,
    sections: tuple[str, ...] | None = None,
) -> dict[str, Any]:
    """Everything above; what benchmarks/run.py stores under ``realtime``."""
    results: dict[str, Any] = {
        "machine": {
            "platform": platform.platform(),
            "cpus": os.cpu_count(),
            "cpu_model": _cpu_model(),
            "load_average_start": list(os.getloadavg()),
            "speed_gauge_start_s": speed_gauge(),
        },
        "settings": {
            "real_time_factor": 1.0,
            "sample_rate_hz": 100_000,
            "thread_priority": PRIORITY,
            **RT,
        },
    }
    want = set(sections or SECTIONS)
    if "sustained" in want:
        print("real time: sustained 1 s runs (free pacing)", flush=True)
        results["sustained"] = sustained(quick) if sustained_rows is None else sustained_rows
    if "slams" in want:
        print("real time: slams (episodes, free pacing)", flush=True)
        results["slams"] = slams(quick)
    if "causal" in want:
        print("real time: three processes, causal pacing", flush=True)
        results["causal_three"] = causal_three(quick)
    if "converged" in want:
        print("real time: the converged model in one process, causal pacing", flush=True)
        results["converged"] = converged(quick)
    if "load" in want:
        print(f"real time: under load ({LOAD_PROCESSES} competing CPU-bound processes)", flush=True)
        results["under_load"] = under_load(quick)
    if "lockstep" in want:
        print("real time: lockstep throughput with batches", flush=True)
        results["lockstep"] = lockstep(quick)
    if "costs" in want:
        print("real time: where the time goes", flush=True)
        results["costs"] = costs()
    if "floor" in want:
        print("real time: the wire's floor (rclpy + Fast DDS alone, three processes)", flush=True)
        from dds_floor import floor, parts

        results["dds_calls"] = parts()
        results["dds_floor"] = floor(seconds=0.5 if quick else 1.0)
    results["machine"]["load_average_end"] = list(os.getloadavg())
    results["machine"]["speed_gauge_end_s"] = speed_gauge()
    return results


def speed_gauge() -> float:
    """The machine's speed at this moment: the best of three runs of a fixed pure-Python
    loop, s (a VM's speed moves: such a loop ran 4x slower at the start of run I than at
    its end, benchmarks/results-realtime-runs.md). Taken before and after the benchmark,
    so that a run can be told apart from the machine it ran on."""
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        s = 0
        for i in range(2_000_000):
            s += i
        best = min(best, time.perf_counter() - t0)
    return best


def _cpu_model() -> str | None:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(RESULTS), help="JSON to write")
    ap.add_argument("--png", default=str(REPO / "docs" / "img" / "realtime-lateness.png"))
    ap.add_argument("--quick", action="store_true", help="0.2 s runs, a fifth of the slams")
    ap.add_argument(
        "--sustained-from",
        help="take the sustained rows from this JSON list instead of running them again",
    )
    ap.add_argument(
        "--render-docs",
        nargs="?",
        const=str(RESULTS),
        metavar="JSON",
        help="only rewrite the generated blocks of README and docs/performance.md from "
        "JSON (default: the committed results); no benchmark runs",
    )
    ap.add_argument(
        "--sections",
        help=f"comma-separated sections to run (default all: {','.join(SECTIONS)}); the "
        "tables are printed only for a run of all",
    )
    args = ap.parse_args(argv)
    if args.render_docs:
        return render_main([args.render_docs])
    os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="psmeid-rt-roslog-"))
    t0 = time.perf_counter()
    rows = json.loads(Path(args.sustained_from).read_text()) if args.sustained_from else None
    sections = tuple(args.sections.split(",")) if args.sections else None
    unknown = set(sections or ()) - set(SECTIONS)
    if unknown:
        ap.error(f"--sections: unknown {sorted(unknown)} (known: {', '.join(SECTIONS)})")
    results = realtime_section(args.quick, rows, sections)
    results["total_s"] = time.perf_counter() - t0
    if sections is not None:
        Path(args.out).write_text(json.dumps(results, indent=2, default=float) + "\n")
        print(f"\nwrote {args.out} ({results['total_s']:.0f} s)")
        return 0
    Path(args.out).write_text(json.dumps(results, indent=2, default=float) + "\n")
    plot(results["slams"], Path(args.png))
    print()
    print(table(results))
    print()
    print(pacing_table(results))
    print()
    print(costs_table(results))
    print()
    print(floor_table(results))
    print(f"\nwrote {args.out} and {args.png} ({results['total_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
