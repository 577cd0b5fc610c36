"""``--foxglove [HOST:PORT]`` of ``psmeid run`` and ``psmeid replay``: the live view.

The options, the start of the server (before any node starts, so that a bad address is
refused before anything is written), the wait for a first client (``--foxglove-wait``),
and its end with the run. What is sent: :mod:`psmeid_ros.live.core`; the server:
:mod:`psmeid_ros.live.server`; how the messages reach it: :mod:`psmeid_ros.ros.live_tap`.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

from psmeid_ros.errors import ParameterError
from psmeid_ros.live.core import DEFAULT_ADDRESS, DEFAULT_RATE_HZ, check_rate, parse_address

__all__ = [
    "add_live_arguments",
    "close_live",
    "default_address_before_path",
    "live_summary",
    "start_live",
]

#: Longest ``--foxglove-wait``, s.
MAX_WAIT_S = 3600.0


def add_live_arguments(parser: argparse.ArgumentParser, *, pace: str) -> None:
    """``--foxglove``, ``--foxglove-rate``, ``--foxglove-wait``; ``pace`` says what sets the
    pace of the decimation in this command."""
    parser.add_argument(
        "--foxglove",
        nargs="?",
        const=DEFAULT_ADDRESS,
        default=None,
        metavar="HOST:PORT",
        help="serve the live topics over the Foxglove WebSocket protocol on HOST:PORT "
        f"(default {DEFAULT_ADDRESS}; in Foxglove: Open connection, Foxglove WebSocket, "
        "ws://HOST:PORT): /psmeid/plant/sample (tip signals, contact forces, switch), "
        "/psmeid/trigger/status, /psmeid/trigger/release, /clock as JSON; decimated to one "
        "sample in k (sample_index %% k == 0), k = ceil(sample_rate x pace / "
        f"--foxglove-rate), pace {pace}; statuses and /clock: the first of each window of k "
        "samples; state changes and release commands always sent (an existing path after "
        "--foxglove is the positional argument, not an address)",
    )
    parser.add_argument(
        "--foxglove-rate",
        type=float,
        default=None,
        metavar="HZ",
        help=f"with --foxglove: at most this many samples per wall second (default "
        f"{DEFAULT_RATE_HZ:g})",
    )
    parser.add_argument(
        "--foxglove-wait",
        type=float,
        default=None,
        metavar="S",
        help="with --foxglove: before the first message, wait up to S s for a Foxglove client "
        "to subscribe (default 0: start at once)",
    )


def default_address_before_path(argv: list[str]) -> list[str]:
    """``argv`` with the default address after each ``--foxglove`` that is followed by an
    existing file or directory (``psmeid replay --foxglove BAG``): an address has a colon, so
    a path there is the positional argument, not HOST:PORT."""
    out: list[str] = []
    for i, arg in enumerate(argv):
        out.append(arg)
        nxt = argv[i + 1] if i + 1 < len(argv) else None
        if arg == "--foxglove" and nxt is not None and ":" not in nxt and Path(nxt).exists():
            out.append(DEFAULT_ADDRESS)
    return out


def start_live(args: argparse.Namespace, *, sample_period_s: float | None, pace: float) -> Any:
    """The live server of this command (None without ``--foxglove``), listening, and a
    first client waited for as asked.

    Raises:
        ParameterError: a bad ``--foxglove``, ``--foxglove-rate`` or ``--foxglove-wait``, or
            an address that cannot be listened on.
    """
    given = getattr(args, "foxglove", None)
    if given is None:
        for option, value in (
            ("--foxglove-rate", args.foxglove_rate),
            ("--foxglove-wait", args.foxglove_wait),
        ):
            if value is not None:
                raise ParameterError(option, value, "only with --foxglove")
        return None
    address = parse_address(given)
    rate = check_rate(DEFAULT_RATE_HZ if args.foxglove_rate is None else args.foxglove_rate)
    wait = 0.0 if args.foxglove_wait is None else args.foxglove_wait
    if not (math.isfinite(wait) and 0 <= wait <= MAX_WAIT_S):
        raise ParameterError("--foxglove-wait", wait, f"a number of seconds in [0, {MAX_WAIT_S:g}]")
    from psmeid_ros.live.core import LiveFeed
    from psmeid_ros.live.server import LiveServer

    period_ns = None if sample_period_s is None else round(sample_period_s * 1e9)
    server = LiveServer(address, LiveFeed(rate, pace, period_ns))
    print(f"psmeid: Foxglove live view on {server.url}: {server.decimation}", file=sys.stderr)
    if wait > 0:
        print(
            f"psmeid: waiting up to {wait:g} s (--foxglove-wait) for a Foxglove client to "
            "subscribe",
            file=sys.stderr,
            flush=True,
        )
        if not server.wait_for_client(wait):
            print(
                f"psmeid: no Foxglove client subscribed within {wait:g} s; going on without one",
                file=sys.stderr,
            )
    return server


def close_live(server: Any, *, linger: bool = True) -> None:
    """Send what is left and stop the server (None: nothing to do); ``linger`` False after
    a signal (the command ends at once)."""
    if server is None:
        return
    from psmeid_ros.live.server import LINGER_S

    server.close(LINGER_S if linger else 0.0)


def live_summary(server: Any) -> dict[str, Any] | None:
    """``foxglove`` of ``--json``: the address, the stride and the messages sent."""
    if server is None:
        return None
    return {"url": server.url, "stride": server.feed.stride, "sent": dict(server.sent)}
