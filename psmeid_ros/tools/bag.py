"""``psmeid bag repair <bag>`` and ``psmeid bag info <bag>``: check and rebuild bags.

``repair`` reads a bag directory or ``.mcap`` record by record — also one left without
summary, footer or ``metadata.yaml`` by a killed logger, or with a chunk that fails its
CRC — and writes a clean bag (default ``<bag>-repaired`` next to it) from every intact
chunk, with a fresh index and ``metadata.yaml``, like ``ros2 bag reindex``. It prints
what it recovered per topic and what it dropped; the input is never modified.

``info`` prints what a bag holds and whether it is intact (exit status 0), or what is
damaged (exit status 1). Bad input (no such bag, not MCAP, not a ROS 2 bag, an existing
``--out``) is one ``psmeid: error:`` line and exit status 2.
"""

from __future__ import annotations

import argparse
import json

from psmeid_ros.bag.repair import info_lines, repair_bag, scan_mcap

__all__ = ["add_arguments", "run"]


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
            print(json.dumps(report.as_dict(), indent=2))
        else:
            print("\n".join(report.lines()))
        return 0
    if args.json:
        scan = scan_mcap(args.bag)
        print(
            json.dumps(
                {
                    "path": str(scan.path),
                    "size": scan.size,
                    "profile": scan.profile,
                    "library": scan.library,
                    "intact": scan.intact,
                    "closed": scan.closed,
                    "summary": scan.summary,
                    "data_crc": scan.data_crc,
                    "chunks_intact": scan.chunks_ok,
                    "chunks_damaged": len(scan.dropped),
                    "messages": scan.message_count,
                    "topics": scan.topic_counts(),
                    "start_ns": scan.start_ns,
                    "end_ns": scan.end_ns,
                    "problems": scan.problems,
                },
                indent=2,
            )
        )
        return 0 if scan.intact else 1
    lines, intact = info_lines(args.bag)
    print("\n".join(lines))
    return 0 if intact else 1
