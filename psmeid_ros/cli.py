"""The ``psmeid`` command: one entry point, one subcommand per tool.

User mistakes (bad parameters, missing files, unwritable outputs) end with one line
``psmeid: error: ...`` on stderr and exit status 2, never a traceback. SIGINT or SIGTERM
at any moment of a command (from its first line of code on: the imports of the tools are
inside :func:`main`) ends it with one line ``psmeid: interrupted`` and exit status 130
(``psmeid run`` stops its nodes first).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import signal
import sys
from collections.abc import Sequence
from types import FrameType

__all__ = ["main"]

#: subcommand -> module in psmeid_ros.tools providing add_arguments(parser) and run(args).
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "simulate": ("simulate", "offline simulation of none / PMEID / PSMEID and the peak table"),
    "run": ("run", "one run through the ROS 2 node suite into a bag, and its peak table"),
    "demo": ("demo", "none / PMEID / PSMEID through the ROS 2 suite: bags, table and PNG"),
    "paper": ("paper", "regenerate Table 2 and Figs. 4-10 of the paper with a report"),
    "convergence": (
        "convergence",
        "every reported metric against n_modes and n_elements: CSV, JSON, PNG, verdicts",
    ),
    "sweep": ("sweep", "sweep one parameter for PMEID / PSMEID: acceleration ratio CSV + PNG"),
    "trigger-test": ("trigger_test", "run the pure trigger core against a recorded bag"),
    "compare": ("compare", "peak table and overlay PNG of recorded bags"),
    "replay": ("replay", "publish a recorded bag on the ROS graph with its timing and /clock"),
    "reference-bags": ("reference_bags", "record the reference bags in bags/ with the suite"),
    "bag": ("bag", "check a bag (info) or rebuild one cut off or damaged (repair)"),
    "firmware": ("firmware", "the trigger firmware on the emulated Cortex-M3/M4F boards"),
}


#: Verbs that start ROS nodes or publish, and so take ``--ros-args -p k:=v -r a:=b``.
ROS_ARGS_VERBS = ("run", "demo", "replay")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand (``parser.verbs``: name -> subparser)."""
    parser = argparse.ArgumentParser(
        prog="psmeid",
        description="Boat-slam PSMEID simulation suite (ROS 2 + offline tools).",
        epilog=f"{', '.join(ROS_ARGS_VERBS)} also take --ros-args -p name:=value -r from:=to",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    verbs: dict[str, argparse.ArgumentParser] = {}
    for name, (module, help_text) in SUBCOMMANDS.items():
        mod = importlib.import_module(f"psmeid_ros.tools.{module}")
        epilog = (
            "--ros-args -p name:=value -r from:=to (to the end, or up to --): ROS arguments"
            + (" for the nodes, -p beside --set" if name != "replay" else ", -r rules only")
            if name in ROS_ARGS_VERBS
            else None
        )
        p = sub.add_parser(name, help=help_text, description=help_text, epilog=epilog)
        mod.add_arguments(p)
        p.set_defaults(_module=mod)
        verbs[name] = p
    parser.set_defaults(_verbs=verbs)
    return parser


def _unknown(parser: argparse.ArgumentParser, extras: list[str]) -> None:
    """A mistyped flag inside a verb: that verb's usage, with the closest flag."""
    from psmeid_ros.params.spec import closest

    options = [o for a in parser._actions for o in a.option_strings]
    flags = [e.split("=", 1)[0] for e in extras if e.startswith("-")]
    hints = []
    for flag in flags:
        near = closest(flag, options)
        if near:
            hints.append(f"{flag}: did you mean {near}?")
    hint = f" ({'; '.join(hints)})" if hints else ""
    parser.error(f"unrecognized arguments: {' '.join(extras)}{hint}")


#: Exit status of a command stopped by SIGINT or SIGTERM (docs/ros.md).
EXIT_INTERRUPTED = 130


def _terminated(signum: int, frame: FrameType | None) -> None:
    """SIGTERM outside ``psmeid run``'s launcher: the same path as SIGINT."""
    raise KeyboardInterrupt


def _handled_keyboard_interrupt() -> None:
    """Tell CPython the KeyboardInterrupt was handled. One that went through ``exec`` of a
    string (scipy's and numpy's imports do that) sets the interpreter's
    ``_Py_UnhandledKeyboardInterrupt``, and the process would then end by SIGINT (status
    -2) in place of the status :func:`main` returns."""
    import ctypes

    # (ValueError, AttributeError: another interpreter, or the name is gone)
    with contextlib.suppress(ValueError, AttributeError):
        ctypes.c_int.in_dll(ctypes.pythonapi, "_Py_UnhandledKeyboardInterrupt").value = 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    previous = signal.getsignal(signal.SIGTERM)
    if previous is signal.SIG_DFL:
        signal.signal(signal.SIGTERM, _terminated)
    try:
        code = _main(argv)
    except KeyboardInterrupt:
        print("psmeid: interrupted", file=sys.stderr)
        _handled_keyboard_interrupt()
        code = EXIT_INTERRUPTED
    finally:
        if previous is signal.SIG_DFL:
            signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if argv is None and "rclpy" in sys.modules:
        # the process's own command after a one-process run (its contexts are shut down,
        # its bag closed): end now, without the interpreter's slow teardown of rclpy
        from psmeid_ros.runtime.ending import exit_process

        exit_process(code)
    return code


def _main(argv: Sequence[str] | None) -> int:
    from psmeid_ros.errors import PsmeidError
    from psmeid_ros.interfaces.rosargs import parse_ros_args, split_ros_args

    parser = build_parser()
    own, ros = split_ros_args(sys.argv[1:] if argv is None else argv)
    if "--foxglove" in own:
        from psmeid_ros.tools.live import default_address_before_path

        own = default_address_before_path(own)
    args, extras = parser.parse_known_args(own)
    verb = args._verbs[args.command]
    if extras:
        _unknown(verb, extras)
    if ros is not None and args.command not in ROS_ARGS_VERBS:
        verb.error(f"--ros-args: only {', '.join(ROS_ARGS_VERBS)} take ROS arguments")
    try:
        args.ros_args = parse_ros_args(ros or [])
        return int(args._module.run(args) or 0)
    except PsmeidError as exc:
        print(f"psmeid: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into `head` and the like
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
