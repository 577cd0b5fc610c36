"""The ``psmeid`` command: one entry point, one subcommand per tool.

User mistakes (bad parameters, missing files, unwritable outputs) end with one line
``psmeid: error: ...`` on stderr and exit status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence

from psmeid_ros.errors import PsmeidError

__all__ = ["main"]

#: subcommand -> module in psmeid_ros.tools providing add_arguments(parser) and run(args).
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "simulate": ("simulate", "offline simulation of none / PMEID / PSMEID and the peak table"),
    "run": ("run", "one run through the ROS 2 node suite into a bag, and its peak table"),
    "demo": ("demo", "none / PMEID / PSMEID through the ROS 2 suite: bags, table and PNG"),
    "paper": ("paper", "regenerate Table 2 and Figs. 4-10 of the paper with a report"),
    "sweep": ("sweep", "sweep one parameter for PMEID / PSMEID: acceleration ratio CSV + PNG"),
    "trigger-test": ("trigger_test", "run the pure trigger core against a recorded bag"),
    "compare": ("compare", "peak table and overlay PNG of recorded bags"),
    "replay": ("replay", "publish a recorded bag on the ROS graph with its timing and /clock"),
    "reference-bags": ("reference_bags", "record the reference bags in bags/ with the suite"),
    "bag": ("bag", "check a bag (info) or rebuild one cut off or damaged (repair)"),
}


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand."""
    parser = argparse.ArgumentParser(
        prog="psmeid", description="Boat-slam PSMEID simulation suite (ROS 2 + offline tools)."
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, (module, help_text) in SUBCOMMANDS.items():
        mod = importlib.import_module(f"psmeid_ros.tools.{module}")
        p = sub.add_parser(name, help=help_text, description=help_text)
        mod.add_arguments(p)
        p.set_defaults(_module=mod)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args._module.run(args) or 0)
    except PsmeidError as exc:
        print(f"psmeid: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("psmeid: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into `head` and the like
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
