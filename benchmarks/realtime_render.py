"""The real-time benchmark's results rendered: tables, prose, the lateness plot, the docs.

Everything here reads the results JSON that ``realtime.py`` writes (the committed one is
``benchmarks/results-realtime.json``) and runs nothing: the Markdown tables
(:func:`table`, :func:`pacing_table`, :func:`costs_table`, :func:`floor_table`), the
generated prose that judges the numbers against the targets (:func:`summary_text`,
:func:`targets_text`, :func:`machine_text`), the lateness histograms (:func:`plot`) and
the generated blocks of README and docs/performance.md (:func:`doc_blocks`,
:func:`render_docs`; tests/perf/test_realtime_doc.py keeps the documents equal to them).

Run from the repository root::

    .venv/bin/python benchmarks/realtime_render.py          # the committed results
                                                            # (and the lateness PNG)
    .venv/bin/python benchmarks/realtime_render.py RESULTS.json

(``benchmarks/realtime.py --render-docs [JSON]`` does the same.)
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import textwrap
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path.insert(0, str(REPO))

import psmeid_ros.model.plant  # noqa: E402, F401  (registers the step checks load_plant_params runs)
from psmeid_ros.params.run_config import load_plant_params  # noqa: E402

#: The committed results, what the documents show.
RESULTS = HERE / "results-realtime.json"
#: The committed causal-pacing results (``realtime.py --sections causal,converged,load``),
#: what docs/performance.md's "Causal pacing" block shows.
CAUSAL_RESULTS = HERE / "results-realtime-causal.json"
PARAMS = REPO / "params" / "paper.yaml"
#: The lateness histograms docs/performance.md shows.
LATENESS_PNG = REPO / "docs" / "img" / "realtime-lateness.png"
#: the default configuration of a paced run: one process on the intra-process bus, 25
#: samples per message (``samples_per_message: 0``, auto); it gets 100 slams
DEFAULT = ("one process", 25)


def plot(rows: list[dict[str, Any]], path: Path) -> None:
    """Histograms of the release lateness of every configuration's slams (a PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from psmeid_ros.analysis.png import save_png

    cols = len({r["samples_per_message"] for r in rows})  # one column per batch size
    fig, axes = plt.subplots(2, cols, figsize=(3.5 * cols, 6), sharey=False)
    for ax, r in zip(axes.ravel(), rows, strict=False):
        lat = np.array(r["lateness_samples"])
        hi = max(11, int(lat.max()) + 2 if lat.size else 11)
        step = max(1, hi // 30)
        # edges past the largest value (an arange short of it would drop it from the plot)
        ax.hist(lat, bins=np.arange(-0.5, hi + step + 0.5, step), color="tab:blue")
        ax.axvline(10.5, color="tab:red", lw=0.8)
        if not lat.size:
            ax.text(
                0.5,
                0.5,
                f"no release in its own episode\n(0 of {r['episodes']})",
                transform=ax.transAxes,
                ha="center",
                va="center",
                fontsize=9,
            )
        ax.set_title(f"{r['processes']}, N={r['samples_per_message']}", fontsize=9)
        ax.set_xlabel("release lateness [samples]")
        ax.set_ylabel("episodes")
    fig.suptitle("Release lateness at real-time factor 1, 100 kHz (red: 10 samples)")
    fig.tight_layout()
    save_png(fig, path)


def _rtf_text(r: dict[str, Any]) -> str:
    x = r["achieved_real_time_factor"]
    return "none (the run failed)" if x is None else f"{x:.4f}"


def table(results: dict[str, Any]) -> str:
    """The Markdown table for README / docs/performance.md."""
    lines = [
        "| processes | N | achieved RTF (1 s) | deadline misses | recorded = published "
        "| slams | at commanded sample | lateness p50/p99/max | command slack min "
        "| acc ratio within 0.005 | slams' RTF | lockstep samples/s |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    sus = {(r["processes"], r["samples_per_message"]): r for r in results["sustained"]}
    sl = {(r["processes"], r["samples_per_message"]): r for r in results["slams"]}
    lk = {(r["processes"], r["samples_per_message"]): r for r in results["lockstep"]}
    for key, s in sus.items():
        e, q = sl.get(key), lk.get(key)
        lines.append(
            f"| {key[0]} | {key[1]} | {_rtf_text(s)} "
            f"| {s['deadline_misses']} of {s['messages']} "
            f"| {'yes' if s['published_equals_recorded'] else 'no'} ({s['samples_recorded']:,}) "
            + (
                f"| {e['episodes']} | {e['on_time']} | {e['late_p50']:.0f}/{e['late_p99']:.0f}"
                f"/{e['late_max']} | {e['slack_min']} | {e['within_0_005']} "
                f"| {e['achieved_real_time_factor']:.3f} "
                if e and e["released"]
                else "| - | - | - | - | - | - "
            )
            + (f"| {q['samples_per_s']:,.0f} |" if q else "| - |")
        )
    return "\n".join(lines)


def _pace_text(r: dict[str, Any] | None) -> str:
    pace = (r or {}).get("pacing_us_per_message")
    if not pace:
        return "| - | - | - "
    return f"| {pace['compute_mean']:.0f} | {pace['publish_mean']:.0f} | {pace['busy_share']:.0%} "


def pacing_table(results: dict[str, Any]) -> str:
    """Where the plant's pacing thread spends each message's wall time (Markdown): the
    integration, the publish (in one process: with the trigger's decisions and the
    logger's inbox, run by the bus in the publishing thread), and the share of the run
    the two took, for the 1 s runs and the slams."""
    lines = [
        "| processes | N | wall per message | 1 s: integrate µs | publish µs | busy "
        "| slams: integrate µs | publish µs | busy |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    sl = {(r["processes"], r["samples_per_message"]): r for r in results["slams"]}
    period_us = 1e6 / results["settings"]["sample_rate_hz"]
    for s in results["sustained"]:
        key = (s["processes"], s["samples_per_message"])
        lines.append(
            f"| {key[0]} | {key[1]} | {period_us * key[1]:.0f} µs "
            + _pace_text(s)
            + _pace_text(sl.get(key))
            + "|"
        )
    return "\n".join(lines)


def _causal_row(r: dict[str, Any], layout: str) -> str:
    n_ep = r["episodes"]
    rtf = r.get("achieved_real_time_factor")
    stalls = "–" if r.get("stalls") is None else f"{r['stalls']} ({r['stall_s']:.3f} s)"
    pace = r.get("pacing_us_per_message") or {}
    busy = f"{pace['busy_share']:.0%}" if pace else "–"
    missing = r.get("episodes_with_samples_missing") or 0
    cpu = (r.get("cpu") or {}).get("us_per_message")
    cpu_text = (
        "–" if not cpu else " / ".join(f"{cpu[n]:.0f}" for n in ("plant", "trigger", "logger"))
    )
    return (
        f"| {layout} | {r['pacing']} | {r['samples_per_message'] or 'auto'} "
        f"| {r['on_time']} of {n_ep} | {r['acc_within_0_005']} / {r['band_within_0_005']} "
        f"| {missing} | {0.0 if rtf is None else rtf:.3f} | {stalls} | {busy} | {cpu_text} "
        f"| {r['load_average'][0]:.1f} |"
    )


def _sustained_sentence(su: dict[str, Any]) -> str:
    """One sentence on a sustained run of the converged model (``converged.sustained``)."""
    pace = su.get("pacing_us_per_message") or {}
    busy = (
        f"; per message {pace['compute_mean']:.0f} µs integrating and "
        f"{pace['publish_mean']:.0f} µs publishing, the pacing thread busy "
        f"{pace['busy_share']:.0%}"
        if pace
        else ""
    )
    return (
        f"The converged model's sustained run ({su['t_end_s']:g} s, one process, causal, "
        f"N = {su['samples_per_message']}): achieved real-time factor "
        f"{su['achieved_real_time_factor'] or 0:.4f}, {su['samples_recorded']:,} of "
        f"{su['samples']:,} samples recorded, {su['stalls']} stalls, "
        f"{su['deadline_misses']} of {su['messages']} messages late{busy} "
        f"(load average {su['load_average'][0]:.1f})."
    )


def causal_table(results: dict[str, Any]) -> str:
    """The causal-pacing rows (``causal_three``, ``converged``, ``under_load``) as a
    Markdown table: per run of slams, the releases at the commanded sample, the acc and
    band ratios within 0.005 of the lockstep run, the slams with samples missing from the
    bag, the achieved real-time factor (asked: 1), the stalls, the pacing thread's busy
    share, each node process's CPU per message (three processes: ``cpu``) and the
    1-minute load average at the row's end; then the converged model's
    sustained run and its plant cost per sample."""
    lines = [
        "| layout | pacing | N | at the commanded sample | acc / band within 0.005 "
        "| slams with samples missing | achieved RTF | stalls (total) | pacing thread busy "
        "| CPU µs per message: plant / trigger / logger | load average |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    lines.extend(_causal_row(r, "three processes") for r in results.get("causal_three", []))
    conv = results.get("converged")
    if conv:
        lines.extend(
            _causal_row(conv[k], "one process, converged model")
            for k in ("slams", "slams_large_n")
            if k in conv
        )
    load = results.get("under_load")
    if load:
        k = load["competing_processes"]
        lines.extend(
            _causal_row(r, f"{r['processes']}, {k} CPU-bound competitors") for r in load["rows"]
        )
    if conv:
        pc = conv["plant_cost"]
        runs = [conv[k] for k in ("sustained", "sustained_large_n") if k in conv]
        lines += ["", " ".join(_sustained_sentence(su) for su in runs)]
        lines[-1] += (
            " Plant cost per sample (C kernel, batches of 25, steady / whole 0.2 s run with "
            f"its contact changes): the paper's {pc['paper']['n_modes']} modes "
            f"{pc['paper']['us_per_sample_steady']:.2f} / "
            f"{pc['paper']['us_per_sample_whole_run']:.2f} µs, the converged "
            f"{pc['converged']['n_modes']} modes {pc['converged']['us_per_sample_steady']:.2f}"
            f" / {pc['converged']['us_per_sample_whole_run']:.2f} µs."
        )
    m = results.get("machine", {})
    if m:
        lines += [
            "",
            f"Load average {m['load_average_start'][0]:.1f} at the start, "
            f"{m['load_average_end'][0]:.1f} at the end; speed gauge "
            f"{m['speed_gauge_start_s']:.2f} s and {m['speed_gauge_end_s']:.2f} s (lower "
            "is faster; this VM gave 0.04 s and 0.07 s when quiet, at its two speeds).",
        ]
    return "\n".join(lines)


def costs_table(results: dict[str, Any]) -> str:
    """Where the time goes, as a Markdown table (from ``costs`` and ``dds_calls``)."""
    c = results["costs"]
    rows = [
        (
            "plant, steady state, N = 10, C sample map",
            f"{c['plant_c_us_per_sample_steady']:.2f} µs",
        ),
        ("plant, steady state, N = 10, numpy", f"{c['plant_numpy_us_per_sample_steady']:.2f} µs"),
        (
            "plant, steady state, N = 100, C sample map",
            f"{c['plant_c_n100_us_per_sample_steady']:.2f} µs",
        ),
        (
            "plant, steady state, N = 100, numpy",
            f"{c['plant_numpy_n100_us_per_sample_steady']:.2f} µs",
        ),
        (
            "plant, a whole 1 s run, N = 10, C (contact changes included)",
            f"{c['plant_c_us_per_sample_whole_run']:.2f} µs",
        ),
        (
            "plant, a call that meets a contact change (N = 10, C): p50 / max per call",
            f"{c['plant_c_event_call_us_p50']:.0f} / {c['plant_c_event_call_us_max']:.0f} µs "
            f"({c['plant_c_event_calls']} calls, "
            f"{c['plant_c_event_share_of_time']:.0%} of the time)",
        ),
        (
            "trigger, Python core with quiet-stretch skip",
            f"{c['trigger_python_us_per_sample']:.2f} µs",
        ),
        ("trigger, Python core step by step", f"{c['trigger_python_step_us_per_sample']:.2f} µs"),
        (
            "trigger, C99 core through ctypes, step by step",
            f"{c['trigger_c99_ctypes_us_per_sample']:.2f} µs"
            if isinstance(c["trigger_c99_ctypes_us_per_sample"], float)
            else str(c["trigger_c99_ctypes_us_per_sample"]),
        ),
        (
            "trigger, C99 core through ctypes, a batch per call (run)",
            f"{c['trigger_c99_batch_us_per_sample']:.3f} µs"
            if isinstance(c.get("trigger_c99_batch_us_per_sample"), float)
            else str(c.get("trigger_c99_batch_us_per_sample", "not measured")),
        ),
        (
            "logger, writer with the one-by-one copies",
            f"{c['logger_samples_per_s_with_copies']:,.0f} samples/s",
        ),
        (
            "logger, writer, batches only",
            f"{c['logger_samples_per_s_batches_only']:,.0f} samples/s",
        ),
    ]
    if "logger_process_hand_over_us_per_sample" in c:
        rows += [
            (
                "logger, writer process: the node's hand-over (a pipe write per poll)",
                f"{c['logger_process_hand_over_us_per_sample']:.3f} µs per sample",
            ),
            (
                "logger, writer process: copies and bag, until closed",
                f"{c['logger_process_samples_per_s_until_closed']:,.0f} samples/s",
            ),
        ]
    calls = results.get("dds_calls")
    if calls:
        rows += [
            (
                "rclpy: a wait on two subscriptions, nothing ready",
                f"{calls['wait_on_two_subscriptions_us']:.1f} µs per call",
            ),
            (
                "rclpy: a take from an empty subscription",
                f"{calls['take_from_empty_subscription_us']:.1f} µs per call",
            ),
            (
                "rclpy: publish a 10-sample batch, no reader",
                f"{calls['publish_batch_no_reader_us']:.1f} µs per call",
            ),
            (
                "pack / unpack a 10-sample batch",
                f"{calls['pack_batch_us']:.1f} / {calls['unpack_batch_us']:.1f} µs",
            ),
        ]
    lines = ["| part | cost |", "|---|---|"]
    lines += [f"| {a} | {b} |" for a, b in rows]
    return "\n".join(lines)


def floor_table(results: dict[str, Any]) -> str:
    """The wire's floor (``dds_floor``) as a Markdown table."""
    lines = [
        "| N | messages/s | achieved RTF | round trip p50 / p99 | CPU per message: plant / "
        "trigger / logger | plant's publish per message | CPU of the two cores |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in results.get("dds_floor", []):
        cpu = r["cpu_us_per_message"]
        rt = r["round_trip_us"]
        if rt is None or None in cpu.values() or r["plant_publish_us_per_message"] is None:
            lines.append(f"| {r['samples_per_message']} | the run failed: {r} |")
            continue
        lines.append(
            f"| {r['samples_per_message']} | {r['messages_per_s']:,.0f} "
            f"| {r['achieved_real_time_factor']:.3f} | {rt['p50']:.0f} / {rt['p99']:.0f} µs "
            f"| {cpu['plant']:.0f} / {cpu['trigger']:.0f} / {cpu['logger']:.0f} µs "
            f"| {r['plant_publish_us_per_message']:.0f} µs | {r['cpu_share_of_two_cores']:.0%} |"
        )
    return "\n".join(lines)


#: The targets the generated prose judges by, on a 2-core machine.
TARGET_RTF = 0.99  # sustained 1 s, three processes, and no sample lost
TARGET_ON_TIME = 0.99  # share of the default configuration's slams at the commanded sample
TARGET_LATE_MAX = 10  # samples: no slam released later
TARGET_WITHIN = 0.99  # share of slams with the acc ratio within 0.005 of lockstep
TARGET_LOCKSTEP = 100_000  # samples/s, in one process and across three
TARGET_PLANT_US = 1.0  # µs of wall time per sample, steady state
TARGET_LOGGER = 100_000  # samples/s


def _by_key(rows: list[dict[str, Any]]) -> dict[tuple[str, int], dict[str, Any]]:
    return {(r["processes"], r["samples_per_message"]): r for r in rows}


def _and(items: list[str]) -> str:
    if not items:
        return "none"
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]


def _ns(ns: list[int]) -> str:
    """``N = 10, 20 and 50``."""
    return "N = " + _and([str(n) for n in ns]) if ns else "no N"


def _wrap(text: str) -> str:
    """Markdown source wrapped at 92 columns (a list item's lines indented under it)."""
    out = []
    for para in text.split("\n"):
        bullet = para.startswith("- ")
        out.append(
            textwrap.fill(
                para,
                width=92,
                subsequent_indent="  " if bullet else "",
                break_long_words=False,
                break_on_hyphens=False,
            )
        )
    return "\n".join(out)


def _met(ok: bool) -> str:
    return "met" if ok else "not met"


def _sustained_ok(r: dict[str, Any]) -> bool:
    x = r["achieved_real_time_factor"]
    return x is not None and x >= TARGET_RTF and bool(r["published_equals_recorded"])


def _slams_ok(e: dict[str, Any]) -> bool:
    n = e["episodes"]
    return (
        e["on_time"] >= TARGET_ON_TIME * n
        and e["late_max"] is not None
        and e["late_max"] <= TARGET_LATE_MAX
        and e["within_0_005"] >= TARGET_WITHIN * n
    )


def _busy(r: dict[str, Any]) -> str:
    pace = r.get("pacing_us_per_message") or {}
    return f"{pace['busy_share']:.0%}" if "busy_share" in pace else "not measured"


def _cpu(machine: dict[str, Any]) -> str:
    model = machine.get("cpu_model")
    return f"{machine['cpus']}-core {model}" if model else f"{machine['cpus']}-core"


def summary_text(results: dict[str, Any]) -> str:
    """README's real-time paragraph, from the results (numbers and judgements)."""
    sus, sl, lk = (_by_key(results[k]) for k in ("sustained", "slams", "lockstep"))
    d, d1 = sl[DEFAULT], sus[DEFAULT]
    three_ok = [n for (p, n), r in sus.items() if p == "three processes" and _sustained_ok(r)]
    three = [sus[("three processes", n)] for n in three_ok]
    on_time3 = sum(e["on_time"] for (p, _), e in sl.items() if p == "three processes")
    best1 = max((r for (p, _), r in lk.items() if p == "one process"), key=_rate)
    best3 = max((r for (p, _), r in lk.items() if p == "three processes"), key=_rate)
    m = results["machine"]
    text = (
        "**Real time** (`benchmarks/realtime.py`, "
        "[docs/performance.md]"
        "(docs/performance.md#real-time-100-khz-at-real-time-factor-1); "
        f"a {_cpu(m)} VM, load average {m['load_average_start'][0]:.1f} at the start; every "
        "run: `benchmarks/results-realtime-runs.md`). A paced run is by default one process on "
        f"an intra-process bus with {DEFAULT[1]} samples per message, at real-time factor 1: "
        "the trigger decides on each batch and its command reaches the plant's actuator "
        "before the next batch is integrated, and the logger's bag is written by a child "
        f"process. So **{d['on_time']} of {d['episodes']} slams are released at the commanded "
        f"sample** (acc ratio within 0.005 of the lockstep run in {d['within_0_005']}) at an "
        f"achieved real-time factor of {d['achieved_real_time_factor']:.4f}, and a 1 s run "
        f"keeps {_rtf_text(d1)}, with the pacing thread busy {_busy(d1)} of the 1 s run and "
        f"{_busy(d)} of the slams. Three processes through Fast DDS "
        + (
            f"sustain 100 kHz over 1 s with {_and([str(n) for n in three_ok])} samples per "
            "message"
            f" ({_and([_rtf_text(r) for r in three])}, every sample recorded)"
            if three_ok
            else "do not sustain 100 kHz over 1 s with any batch size"
        )
        + (
            ", but never release on time: the nodes' round trip is longer than the "
            f"{_delay_us():.0f} µs release delay."
            if on_time3 == 0
            else f", and release {on_time3} slams at the commanded sample."
        )
        + f" Lockstep with batches: {_rate(best1):,.0f} samples/s in one process (N = "
        f"{best1['samples_per_message']}), {_rate(best3):,.0f} across three (N = "
        f"{best3['samples_per_message']}). The plant costs "
        f"{results['costs']['plant_c_us_per_sample_steady']:.2f} µs per sample in the steady "
        "state (N = 10, the C sample map)."
    )
    return _wrap(text)


def _rate(r: dict[str, Any]) -> float:
    return float(r["samples_per_s"])


def _delay_samples() -> int:
    return int(load_plant_params(PARAMS).release_delay_samples)


def _delay_us() -> float:
    p = load_plant_params(PARAMS)
    return p.release_delay_samples * p.sample_period * 1e6


def _lateness(e: dict[str, Any]) -> str:
    return f"{e['late_p50']:.0f}/{e['late_p99']:.0f}/{e['late_max']}"


def machine_text(results: dict[str, Any]) -> str:
    """Where the run ran: the machine and its load average before and after."""
    m = results["machine"]
    text = (
        f"a {_cpu(m)} VM at a load average of {m['load_average_start'][0]:.1f} at the start "
        f"and {m['load_average_end'][0]:.1f} at the end"
    )
    if "speed_gauge_start_s" in m:
        text += (
            f", its speed gauge (`speed_gauge`: a fixed pure-Python loop, lower is faster) "
            f"{m['speed_gauge_start_s']:.3f} s at the start and {m['speed_gauge_end_s']:.3f} s "
            "at the end"
        )
    return _wrap(text)


def targets_text(results: dict[str, Any]) -> str:
    """docs/performance.md's "against the targets" list, from the results: every number
    and every met / not met comes from them (the targets: ``TARGET_*``)."""
    sus, sl, lk = (_by_key(results[k]) for k in ("sustained", "slams", "lockstep"))
    c = results["costs"]
    delay = _delay_samples()
    # 1. sustained, three processes
    three = [(n, r) for (p, n), r in sus.items() if p == "three processes"]
    ok3 = [n for n, r in three if _sustained_ok(r)]
    short = [
        f"N = {n}: {_rtf_text(r)}, {r['samples_recorded']:,} of {r['samples']:,} recorded"
        for n, r in three
        if not _sustained_ok(r)
    ]
    lines = [
        f"- **Sustained RTF 1 at 100 kHz over 1 s, three processes: {_met(bool(ok3))}**"
        + (
            f" with {_ns(ok3)} (RTF "
            + _and([_rtf_text(sus[("three processes", n)]) for n in ok3])
            + f", every one of the {sus[('three processes', ok3[0])]['samples']:,} samples "
            "recorded)"
            if ok3
            else ""
        )
        + (f"; short of it: {'; '.join(short)}." if short else ".")
    ]
    # 2. the default configuration's slams
    d, d1 = sl[DEFAULT], sus[DEFAULT]
    lines.append(
        f"- **{d['episodes']} slams at RTF 1, {DEFAULT[0]} with N = {DEFAULT[1]} (the default "
        f"of a paced run): {_met(_slams_ok(d))}**: {d['on_time']} of {d['episodes']} released "
        f"at the commanded sample (the largest lateness {d['late_max']} samples, command "
        f"slack at least {d['slack_min']}), acc ratio within 0.005 of the lockstep run in "
        f"{d['within_0_005']}, at an achieved real-time factor of "
        f"{d['achieved_real_time_factor']:.4f} over the slams; the 1 s run "
        f"{_rtf_text(d1)}. The pacing thread was busy {_busy(d1)} of the 1 s run and "
        f"{_busy(d)} of the slams."
    )
    # 3. one process, the other batch sizes
    others = [(n, e) for (p, n), e in sl.items() if p == "one process" and (p, n) != DEFAULT]
    on = [n for n, e in others if e["released"] and e["on_time"] == e["episodes"]]
    late = [
        f"N = {n} ({_lateness(e)})"
        for n, e in others
        if e["released"] and e["on_time"] < e["episodes"]
    ]
    lines.append(
        f"- One process, {others[0][1]['episodes'] if others else 0} slams each: every release "
        f"at its commanded sample with {_ns(on)}"
        + (
            f"; late with {_and(late)} (lateness p50/p99/max in samples: a batch longer "
            f"than the {delay}-sample release delay is late by construction, the command "
            "can only be applied from the next batch on)"
            if late
            else ""
        )
        + ". The 1 s runs: "
        + _and([f"N = {n} {_rtf_text(r)}" for (p, n), r in sus.items() if p == "one process"])
        + "."
    )
    # 4. three processes, slams
    rel3 = [(n, e) for (p, n), e in sl.items() if p == "three processes" and e["released"]]
    on3 = sum(e["on_time"] for _, e in rel3)
    none3 = [
        f"N = {n} (slams' RTF {e['achieved_real_time_factor']:.2f})"
        for (p, n), e in sl.items()
        if p == "three processes" and not e["released"]
    ]
    lines.append(
        f"- Slams at RTF 1, **three processes: {_met(any(_slams_ok(e) for _, e in rel3))}**, "
        f"{on3} at the commanded sample; lateness p50/p99/max in samples: "
        + _and(
            [
                f"N = {n} {_lateness(e)}"
                + (
                    f" ({e['released']} of {e['episodes']} released)"
                    if e["released"] < e["episodes"]
                    else ""
                )
                for n, e in rel3
            ]
        )
        + (f"; no release recorded with {_and(none3)}" if none3 else "")
        + "."
    )
    # 5. lockstep
    one = [(n, r) for (p, n), r in lk.items() if p == "one process"]
    thr = [(n, r) for (p, n), r in lk.items() if p == "three processes"]
    fast1 = [n for n, r in one if _rate(r) >= TARGET_LOCKSTEP]
    fast3 = [n for n, r in thr if _rate(r) >= TARGET_LOCKSTEP]
    lines.append(
        f"- **Lockstep with batches, ≥ {TARGET_LOCKSTEP:,} samples/s: "
        f"{_met(bool(fast1) and bool(fast3))}**: in one process with {_ns(fast1)}, across "
        f"three processes with {_ns(fast3)}. Samples/s, one process: "
        + _and([f"N = {n} {_rate(r):,.0f}" for n, r in one])
        + "; three processes: "
        + _and([f"N = {n} {_rate(r):,.0f}" for n, r in thr])
        + "."
    )
    # 6. plant, trigger, logger
    steady = c["plant_c_us_per_sample_steady"]
    lines.append(
        f"- **Plant ≤ {TARGET_PLANT_US:g} µs per sample in the steady state: "
        f"{_met(steady <= TARGET_PLANT_US)}**: {steady:.2f} µs with N = 10 and "
        f"{c['plant_c_n100_us_per_sample_steady']:.2f} µs with N = 100 (the C sample map; "
        f"numpy {c['plant_numpy_us_per_sample_steady']:.2f} and "
        f"{c['plant_numpy_n100_us_per_sample_steady']:.2f} µs), "
        f"{c['plant_c_us_per_sample_whole_run']:.2f} µs over a whole 1 s run with the contact "
        f"changes ({c['plant_c_event_call_us_p50']:.0f} µs per call that meets one, at the "
        "median)."
    )
    copies = c["logger_samples_per_s_with_copies"]
    batch = c.get("trigger_c99_batch_us_per_sample")
    lines.append(
        f"- Trigger: {c['trigger_python_us_per_sample']:.2f} µs per sample with the Python "
        "core and its quiet-stretch skip"
        + (
            f", {batch:.3f} µs with the C99 core a batch per call"
            if isinstance(batch, float)
            else ""
        )
        + f". **Logger ≥ {TARGET_LOGGER:,} samples/s: {_met(copies >= TARGET_LOGGER)}**: "
        f"{copies:,.0f} samples/s through the writer with the one-by-one copies"
        + (
            f"; the writer process {c['logger_process_samples_per_s_until_closed']:,.0f} "
            "samples/s until the bag is closed, for "
            f"{c['logger_process_hand_over_us_per_sample']:.2f} µs per sample of the node's "
            "hand-over"
            if "logger_process_hand_over_us_per_sample" in c
            else ""
        )
        + "."
    )
    return _wrap("\n".join(lines))


#: generated blocks: file -> block name -> how it is rendered from the results
def doc_blocks(
    results: dict[str, Any], causal: dict[str, Any] | None = None
) -> dict[str, dict[str, str]]:
    """What ``--render-docs`` writes between ``<!-- realtime:NAME -->`` and
    ``<!-- /realtime:NAME -->`` in each document (a test keeps them equal); ``causal``:
    the causal-pacing results (default: the committed ones)."""
    if causal is None:
        causal = json.loads(CAUSAL_RESULTS.read_text())
    return {
        "README.md": {"summary": summary_text(results), "table": table(results)},
        "docs/performance.md": {
            "table": table(results),
            "pacing": pacing_table(results),
            "costs": costs_table(results),
            "floor": floor_table(results),
            "targets": targets_text(results),
            "machine": machine_text(results),
            "causal": causal_table(causal),
        },
    }


def _block_re(name: str) -> re.Pattern[str]:
    return re.compile(rf"(<!-- realtime:{name} -->\n)(.*?)(\n<!-- /realtime:{name} -->)", re.DOTALL)


def rendered_blocks(text: str) -> dict[str, str]:
    """The generated blocks of a document as they are."""
    return {
        m.group(1): m.group(2)
        for m in re.finditer(
            r"<!-- realtime:(\w+) -->\n(.*?)\n<!-- /realtime:\1 -->", text, re.DOTALL
        )
    }


def render_docs(results: dict[str, Any], causal: dict[str, Any] | None = None) -> list[str]:
    """Rewrite every generated block from ``results`` (and ``causal``); returns the files
    changed."""
    changed = []
    for rel, blocks in doc_blocks(results, causal).items():
        path = REPO / rel
        text = old = path.read_text()
        for name, body in blocks.items():
            pattern = _block_re(name)
            if not pattern.search(text):
                raise SystemExit(f"{rel}: no <!-- realtime:{name} --> block")
            text = pattern.sub(lambda m, b=body: m.group(1) + b + m.group(3), text)
        if text != old:
            path.write_text(text)
            changed.append(rel)
    return changed


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "results",
        nargs="?",
        default=str(RESULTS),
        help="results JSON of realtime.py (default: the committed results)",
    )
    ap.add_argument(
        "--png",
        default=str(LATENESS_PNG),
        help="where the lateness histograms go (default: docs/img/realtime-lateness.png)",
    )
    ap.add_argument(
        "--causal",
        default=str(CAUSAL_RESULTS),
        help="causal-pacing results JSON (default: the committed ones)",
    )
    args = ap.parse_args(argv)
    results = json.loads(Path(args.results).read_text())
    changed = render_docs(results, json.loads(Path(args.causal).read_text()))
    plot(results["slams"], Path(args.png))
    print(f"rendered from {args.results}: {', '.join(changed) or 'nothing changed'}; {args.png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
