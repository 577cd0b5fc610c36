"""Text of ``psmeid run``'s output: the peak table marked for a late release, the facts
under it, the closing note of a paced run that fell behind, and the interrupted line.

:mod:`psmeid_ros.tools.run` parses, launches and decides (exit status, the one problem line);
what it prints about a finished run is rendered here.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from psmeid_ros.params.table import AUTO_PACED_BATCH

if TYPE_CHECKING:
    from psmeid_ros.tools.run import RunRecord

__all__ = [
    "BEHIND_SHARE",
    "REALTIME_HINT",
    "asked_real_time_factor",
    "behind_note",
    "facts_text",
    "flag_late_peaks",
    "interrupted_line",
]


def flag_late_peaks(table: str, summary: dict[str, Any]) -> str:
    """The peak table, each damper's row marked when the release came late (the peaks are
    then those of a later release, not the commanded one's)."""
    late = summary.get("release_lateness_samples")
    never = any(u.startswith("never released") for u in summary.get("unmet", []))
    if not (late or never) or summary.get("mode") != "paced":
        return table
    mark = "never released" if never else f"released {late} sample(s) late"
    lines = table.split("\n")
    names = set(summary["runs"])
    return "\n".join(
        f"{ln}  <- NOT A RESULT: {mark}" if ln.split() and ln.split()[0] in names else ln
        for ln in lines
    )


def facts_text(summary: dict[str, Any], record: RunRecord) -> str:
    """The lines under the peak table: what the bag holds, the slam and its release, the
    run's wall times (s) and, for a paced run, its pace."""
    period = record.params.sample_period
    lines = [
        f"bag {summary['bag_path']}: {summary['samples_recorded']} samples recorded of "
        f"{summary['samples_published']} published; "
        + ", ".join(f"{t} {n}" for t, n in summary["messages_recorded"].items())
        + f"; {record.messages_verified} messages CRC-checked"
    ]
    if summary["detection_time_s"] is not None:
        det, cmd = summary["detection_time_s"], summary["release_command_time_s"]
        sent = summary["release_sent_time_s"]
        text = (
            f"slam detected at {det * 1e3:.3f} ms (sample {round(det / period)}), release "
            f"command sent at sample {round(sent / period)} for {cmd * 1e3:.3f} ms "
            f"(sample {round(cmd / period)})"
        )
        slack = summary.get("command_slack_samples")
        if slack is not None:
            text += (
                f", arrived {slack} samples ahead"
                if slack >= 0
                else f", arrived {-slack} samples after its due sample"
            )
        if summary["release_applied_time_s"] is not None:
            text += (
                f", switch opened at {summary['release_applied_time_s'] * 1e3:.3f} ms "
                f"({summary['release_lateness_samples']} samples late)"
            )
        lines.append(text)
    run_wall = summary.get("run_wall_time_s") or 0.0
    rate = f" ({summary['samples_published'] / run_wall:.0f} samples/s)" if run_wall > 0 else ""
    n = summary.get("samples_per_message") or 1
    lines.append(
        f"{summary['mode']} run, {n} sample(s) per message: sample 0 to the end in "
        f"{run_wall:.3f} s{rate}; wall time with start-up and shut-down "
        f"{summary['wall_time_s']:.2f} s, then the bag read and checked in "
        f"{record.read_time_s:.2f} s"
    )
    if summary.get("achieved_real_time_factor") is not None and summary["mode"] == "paced":
        late = summary.get("publish_lateness_us") or {}
        lines.append(
            f"paced ({summary.get('pacing') or 'free'}): achieved real-time factor "
            f"{summary['achieved_real_time_factor']:.4f}, "
            + (
                f"{summary['stalls']} stall(s) ({summary['stall_s'] or 0:.3f} s) waiting "
                "for the trigger's answers"
                + (
                    f" or the logger ({summary['backlog_stalls']} for its backlog)"
                    if summary.get("backlog_stalls")
                    else ""
                )
                + ", "
                if summary.get("stalls") is not None
                else ""
            )
            + f"{summary['deadline_misses']} deadline miss(es); messages out after their "
            f"deadline by p50 {late.get('p50', 0):.0f} us, p99 {late.get('p99', 0):.0f} us, "
            f"max {late.get('max', 0):.0f} us"
        )
        pace = summary.get("pacing_us_per_message")
        if pace:
            lines.append(
                f"paced: per message {pace['compute_mean']:.0f} us integrating and "
                f"{pace['publish_mean']:.0f} us publishing (mean; p99 of both "
                f"{pace['busy_p99']:.0f} us): the pacing thread busy "
                f"{pace['busy_share']:.0%} of the run"
            )
    return "\n".join(lines)


#: A paced run that kept less than this share of its real-time factor fell behind.
BEHIND_SHARE = 0.99
#: The layout that keeps 100 kHz at real-time factor 1 here (docs/performance.md).
REALTIME_HINT = f"--in-process --set samples_per_message={AUTO_PACED_BATCH}"


def asked_real_time_factor(summary: dict[str, Any]) -> float | None:
    """The real-time factor the run asked for over its whole length: its one factor, or,
    when ``real_time_factor`` was set during the run, sim time over the wall time that
    schedule asks (each stretch of samples at its own factor)."""
    rtf = summary.get("real_time_factor")
    schedule = summary.get("real_time_factor_schedule") or []
    total = summary.get("samples_published")
    if len(schedule) < 2 or not total:
        return None if rtf is None else float(rtf)
    wall = 0.0
    for i, step in enumerate(schedule):
        end = schedule[i + 1]["sample"] if i + 1 < len(schedule) else total - 1
        wall += max(0, end - step["sample"]) / step["real_time_factor"]
    return (total - 1) / wall if wall > 0 else None


def behind_note(
    summary: dict[str, Any], *, in_process: bool, backend: str = "python"
) -> str | None:
    """One line for a paced run that fell behind its real-time factor or released late:
    what happened and why, told apart: a real-time factor changed during the run (the
    asked pace is its schedule), the firmware backend (each decision a round trip to the
    board under QEMU), or the machine; unless the run already had it, the layout that
    keeps real time (None for a run that kept its pace)."""
    if summary.get("mode") != "paced":
        return None
    got = summary.get("achieved_real_time_factor")
    late = summary.get("release_lateness_samples")
    rtf = asked_real_time_factor(summary)
    schedule = summary.get("real_time_factor_schedule") or []
    changed = len(schedule) > 1
    slow = got is not None and rtf is not None and got < BEHIND_SHARE * rtf
    steps = ", ".join(f"{s['real_time_factor']:g} from sample {s['sample']}" for s in schedule)
    if changed and not slow and not late:
        return (
            f"real_time_factor was set during this paced run ({steps}): it kept that "
            f"schedule's pace (achieved {got:.3f}, the schedule asks {rtf:.3f})"
        )
    if not slow and not late:
        return None
    what = []
    if slow:
        asked = f"the schedule's {rtf:.3f} ({steps})" if changed else f"{rtf:g}"
        what.append(f"kept {got:.3f} of the asked real-time factor {asked}")
    if late:
        what.append(f"released {late} sample(s) after the commanded one")
    head = f"this paced run {' and '.join(what)}"
    if backend == "firmware":
        return (
            f"{head}: the firmware backend answers each message through the board under "
            "QEMU (a serial round trip per decision), which sets this pace; the python "
            "backend makes the same decisions without it"
        )
    n = summary.get("samples_per_message") or 1
    if in_process and 1 < n <= AUTO_PACED_BATCH:
        return (
            f"{head}: the machine fell behind the deadlines (the 'paced: per message' "
            "line says where the pacing thread's time went)"
        )
    return (
        f"{head}; at real-time factor 1, `{REALTIME_HINT}` (the default layout of paced "
        "runs) keeps the pace and releases on time on a 2-core machine "
        "(docs/performance.md, 'Real time')"
    )


def interrupted_line(bag: Path) -> str:
    if (bag / "metadata.yaml").is_file():
        return f"interrupted; bag closed at {bag}"
    if bag.is_dir() and any(bag.glob("*.mcap")):
        return f"interrupted; the bag at {bag} was not closed (`psmeid bag repair {bag}`)"
    return "interrupted before the logger wrote a bag"
