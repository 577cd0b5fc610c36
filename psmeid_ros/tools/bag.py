"""``psmeid bag repair <bag>`` and ``psmeid bag info <bag>``: check and rebuild bags.

``repair`` reads a bag directory or ``.mcap`` record by record — also one left without
summary, footer or ``metadata.yaml`` by a killed logger, or with a chunk that fails its
CRC — and writes a clean bag (default ``<bag>-repaired`` next to it) from every intact
chunk, with a fresh index and ``metadata.yaml``, like ``ros2 bag reindex``. It prints
what it recovered per topic and what it dropped; the input is never modified.

``info`` prints what a bag holds and whether it is intact (exit status 0), or what is
damaged (exit status 1). Bad input (no such bag, not MCAP, not a ROS 2 bag, an existing
``--out``) is one ``psmeid: error:`` line and exit status 2.

The text of both is rendered here, from the scanner's :class:`~psmeid_ros.bag.scan.McapScan`
and the rewriter's :class:`~psmeid_ros.bag.repair.RepairReport`.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from psmeid_ros.bag.check import bag_problems, refusal, refused_line
from psmeid_ros.bag.layout import metadata_problem, read_metadata
from psmeid_ros.bag.repair import RepairReport, repair_bag
from psmeid_ros.bag.scan import DroppedChunk, McapScan

__all__ = [
    "add_arguments",
    "describe_dropped",
    "info_json",
    "info_lines",
    "repair_json",
    "repair_lines",
    "run",
]


def _s(ns: int) -> str:
    return f"{ns * 1e-9:.6f}"


def describe_dropped(scan: McapScan, chunk: DroppedChunk) -> str:
    """One line: where the chunk was, its time range, what it held and why it went."""
    held = ", ".join(f"{scan.topic_of(c)} {n}" for c, n in sorted(chunk.messages.items()))
    total = sum(chunk.messages.values())
    what = f"{total} message(s): {held}" if held else "contents unknown"
    return (
        f"chunk at byte {chunk.offset} ({chunk.length} bytes, log time "
        f"{_s(chunk.start_ns)}-{_s(chunk.end_ns)} s, {what}): {chunk.reason}"
    )


def repair_lines(report: RepairReport) -> list[str]:
    """What :func:`~psmeid_ros.bag.repair.repair_bag` did, as ``psmeid bag repair`` prints it."""
    sc = report.scan
    state = "intact and closed" if sc.intact else "; ".join(sc.problems[:4])
    if len(sc.problems) > 4:
        state += f"; +{len(sc.problems) - 4} more"
    per = ", ".join(f"{t} {n}" for t, n in report.recovered.items()) or "none"
    out = [
        f"repaired {sc.path} -> {report.output}",
        f"  source: {state}",
        f"  recovered {report.messages_recovered} message(s) from {sc.chunks_ok} intact "
        f"chunk(s)"
        + (
            f" and the {'cut-short' if sc.salvage_cut else 'unfinished'} last chunk "
            f"({sc.salvaged} of them, its complete records)"
            if sc.unfinished_at is not None
            else ""
        )
        + f", log time {_s(report.start_ns)}-{_s(report.end_ns)} s: {per}",
    ]
    if sc.dropped:
        out += [f"  dropped {describe_dropped(sc, c)}" for c in sc.dropped]
    if sc.orphans:
        out.append(
            f"  dropped {sum(sc.orphans.values())} message(s) whose channel definition "
            f"was lost (channel ids {', '.join(map(str, sorted(sc.orphans)))})"
        )
    if sc.salvage_tail:
        out.append(
            f"  dropped the last {sc.salvage_tail} byte(s) of the "
            + (
                "cut-short chunk (the start of a record cut by the end of the file)"
                if sc.salvage_cut
                else "unfinished chunk (the start of a record its writer did not finish)"
            )
        )
    if not sc.dropped and not sc.orphans and not sc.salvage_tail:
        out.append("  dropped nothing that was on disk")
    out.append(
        "  custom_data: "
        + (f"restored from {report.custom_data_from}" if report.custom_data_from else "none found")
    )
    return out


def repair_json(report: RepairReport) -> dict[str, Any]:
    """The report as ``psmeid bag repair --json`` prints it."""
    sc = report.scan
    return {
        "source": str(sc.path),
        "output": str(report.output),
        "source_intact": sc.intact,
        "problems": list(sc.problems),
        "recovered": dict(report.recovered),
        "messages_recovered": report.messages_recovered,
        "chunks_kept": sc.chunks_ok,
        "dropped_chunks": [
            {
                "offset": c.offset,
                "length": c.length,
                "start_ns": c.start_ns,
                "end_ns": c.end_ns,
                "reason": c.reason,
                "messages": {sc.topic_of(k): v for k, v in c.messages.items()},
            }
            for c in sc.dropped
        ],
        "orphan_messages": sum(sc.orphans.values()),
        "salvaged_from_unfinished_chunk": sc.salvaged,
        "unfinished_chunk_tail_bytes": sc.salvage_tail,
        "start_ns": report.start_ns,
        "end_ns": report.end_ns,
        "custom_data_from": report.custom_data_from,
    }


def info_lines(path: str | Path) -> tuple[list[str], bool]:
    """``psmeid bag info``: what the bag holds and whether it is intact.

    Returns:
        (lines to print, intact).
    """
    scan, problems = bag_problems(path)
    lines = [
        f"bag file:  {scan.path} ({scan.size} bytes)",
        f"profile:   {scan.profile}; written by {scan.library}",
    ]
    if scan.message_count:
        lines.append(
            f"messages:  {scan.message_count}, log time {_s(scan.start_ns)}-{_s(scan.end_ns)} s"
            f" ({(scan.end_ns - scan.start_ns) * 1e-9:.6f} s)"
        )
    else:
        lines.append("messages:  0")
    counts = scan.counts
    for cid, ch in sorted(scan.channels.items()):
        schema = scan.schemas.get(ch.schema_id)
        kind = "(no schema)" if schema is None else f"{schema.name} [{schema.encoding}]"
        lines.append(f"  {ch.topic:<28} {counts.get(cid, 0):>8}  {kind}")
    dropped_open = sum(d.unfinished for d in scan.dropped)
    open_chunks = dropped_open + (scan.unfinished_at is not None and not scan.salvage_cut)
    lines.append(
        f"chunks:    {scan.chunks_ok} intact, {len(scan.dropped) - dropped_open} damaged"
        + (f", {open_chunks} unfinished" if open_chunks else "")
        + f"; data-section CRC {scan.data_crc}; summary {scan.summary}; "
        + ("closed" if scan.closed else "NOT closed")
    )
    bag_dir = Path(path) if Path(path).is_dir() else None
    meta_problem = None if bag_dir is None else metadata_problem(bag_dir)
    if bag_dir is not None:
        info = read_metadata(bag_dir, strict=False)
        if meta_problem is not None:
            lines.append(f"metadata.yaml: {meta_problem}")
        elif info is None:
            state = "missing" if not (bag_dir / "metadata.yaml").exists() else "present, unreadable"
        else:
            said = info.get("message_count")
            state = f"version {info.get('version')}, {said} messages" + (
                "" if said == scan.message_count else f" (the file holds {scan.message_count})"
            )
            custom = info.get("custom_data") or {}
            if isinstance(custom, dict) and custom:
                state += f"; custom_data: {', '.join(sorted(map(str, custom)))}"
        if meta_problem is None:
            lines.append(f"metadata.yaml: {state}")
    mark = refusal(scan.metadata, bag_dir if meta_problem is None else None)
    if mark is not None:  # intact, but compare and trigger-test refuse it
        lines.append(f"refused:   {refused_line(path, mark)}")
    for c in scan.dropped:
        label = "unfinished:" if c.unfinished else "damaged:  "
        lines.append(f"{label} {describe_dropped(scan, c)}")
    lines.extend(f"problem:   {p}" for p in problems if p != f"its metadata.yaml {meta_problem}")
    intact = not problems  # the readers' judgement (psmeid_ros.bag.check)
    if intact:
        lines.append("state:     intact")
    elif scan.intact and all(p.startswith("topic ") for p in problems):
        # a closed, CRC-clean file whose topics the readers cannot take: repair keeps them
        lines.append(f"state:     not readable by the suite's readers: {problems[0]}")
    elif scan.message_count == 0 and not scan.intact:
        lines.append("state:     unrecoverable: no complete message record (nothing to repair)")
    else:
        lines.append(f"state:     needs repair: psmeid bag repair {path}")
    return lines, intact


def info_json(scan: McapScan, problems: list[str] | None = None) -> dict[str, Any]:
    """The facts ``psmeid bag info --json`` prints; ``problems``: :func:`bag_problems`'s
    (None: the scan's own)."""
    if problems is None:
        problems = list(scan.problems)
    return {
        "path": str(scan.path),
        "size": scan.size,
        "profile": scan.profile,
        "library": scan.library,
        "intact": not problems,
        "closed": scan.closed,
        "summary": scan.summary,
        "data_crc": scan.data_crc,
        "chunks_intact": scan.chunks_ok,
        "chunks_damaged": len(scan.dropped),
        "messages": scan.message_count,
        "topics": scan.topic_counts(),
        "start_ns": scan.start_ns,
        "end_ns": scan.end_ns,
        "problems": problems,
    }


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="bag_command", required=True, metavar="ACTION")
    rep = sub.add_parser(
        "repair",
        help="rebuild a bag (index, metadata.yaml) from the intact chunks on disk",
        description="rebuild a bag (index, metadata.yaml) from the intact chunks on disk",
    )
    rep.add_argument("bag", help="bag directory or .mcap file")
    rep.add_argument(
        "--out",
        default=None,
        metavar="DIR",
        help="bag directory to write (default: <bag>-repaired)",
    )
    rep.add_argument("--overwrite", action="store_true", help="replace an existing --out bag")
    rep.add_argument("--json", action="store_true", help="print the report as JSON")
    info = sub.add_parser(
        "info",
        help="what a bag holds and whether it is intact",
        description="what a bag holds and whether it is intact (exit status 1: damaged)",
    )
    info.add_argument("bag", help="bag directory or .mcap file")
    info.add_argument("--json", action="store_true", help="print the facts as JSON")


def run(args: argparse.Namespace) -> int:
    if args.bag_command == "repair":
        if args.out is not None:
            from psmeid_ros.tools.common import check_path

            check_path(args.out, "--out")
        report = repair_bag(args.bag, args.out, overwrite=args.overwrite)
        if args.json:
            print(json.dumps(repair_json(report), indent=2))
        else:
            print("\n".join(repair_lines(report)))
        return 0
    if args.json:
        scan, problems = bag_problems(args.bag)
        facts = info_json(scan, problems)
        where = Path(args.bag)
        facts["refused"] = refusal(scan.metadata, where if where.is_dir() else None)
        print(json.dumps(facts, indent=2))
        return 0 if not problems else 1
    lines, intact = info_lines(args.bag)
    print("\n".join(lines))
    return 0 if intact else 1
