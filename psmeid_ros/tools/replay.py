"""``psmeid replay <bag>``: publish a recorded bag on the ROS graph with its timing.

The stored CDR bytes go out untouched on their recorded topics (types from the bag's
schemas, QoS as recorded), message i at ``(log_time_i - log_time_0) / rate`` after the
first, and ``/clock`` from the bag (``--clock``) so that nodes started with
``use_sim_time:=true`` run on the bag's time. ``--topics`` plays a subset; ``/clock`` is
not filtered by it (use ``--clock off``). ``--loop`` plays the bag again and again until
SIGINT/SIGTERM. Before the first message the replay waits for discovery (every topic
subscribed, at most ``--delay``, saying so) or, with ``--wait-for-subscribers N``, for N
subscriptions per topic. With N given, the first message of each reliable topic also waits
(within what is left of ``--wait-timeout``) until those subscribers acknowledged it: they
may match the replay later than it matched them. At the end it waits (``--ack-timeout``)
until reliable subscribers acknowledged everything, so that the last messages are not lost
when the process leaves. A topic nobody subscribed to is named in a warning (and in
``--json``'s ``unsubscribed_topics``). ``--ros-args -r from:=to`` publishes a recorded topic
under another name (``topics`` in ``--json``: recorded -> published).

Exit status: 0 played (or stopped by a signal); 2 unusable input — missing file, not a
ROS 2 (profile ``ros2``) MCAP, a topic or message type that cannot be replayed, or a
damaged file (whatever could be read is played first, then the damage is reported); 3 no
subscriber appeared within ``--wait-timeout``.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import time
from types import FrameType
from typing import Any

from psmeid_ros.bag.playback import BagPlayback
from psmeid_ros.bag.scan import McapScan
from psmeid_ros.errors import BagError, ParameterError
from psmeid_ros.interfaces.topics import CLOCK, SAMPLE
from psmeid_ros.params.physics import PlantParams
from psmeid_ros.tools.common import add_domain_argument

__all__ = ["DEFAULT_ACK_TIMEOUT_S", "DEFAULT_DELAY_S", "add_arguments", "run"]

#: Longest wait for discovery before the first message when no subscriber count is asked
#: for, s (wall): matching a new publisher to a running subscriber on this host took from
#: 0.05 to 3 s (Fast DDS, localhost discovery).
DEFAULT_DELAY_S = 3.0
#: Default bound of the wait for acknowledgements at the end, s (wall).
DEFAULT_ACK_TIMEOUT_S = 5.0
#: That bound after a signal, s.
STOPPED_ACK_TIMEOUT_S = 0.5
EXIT_NO_SUBSCRIBERS = 3


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag", help="rosbag2 directory (metadata.yaml + .mcap) or .mcap file")
    parser.add_argument(
        "--rate", type=float, default=1.0, help="bag seconds per wall second (default 1)"
    )
    parser.add_argument(
        "--topics", nargs="+", default=None, metavar="TOPIC", help="play only these topics"
    )
    parser.add_argument("--loop", action="store_true", help="play again until SIGINT/SIGTERM")
    add_domain_argument(parser)
    parser.add_argument(
        "--clock",
        choices=("auto", "recorded", "log", "off"),
        default="auto",
        help="/clock: the bag's own messages (recorded), one per log time (log), none (off); "
        "auto = recorded if the bag has /clock, else log",
    )
    parser.add_argument(
        "--wait-for-subscribers",
        type=int,
        default=0,
        metavar="N",
        help="before the first message, wait until every replayed topic but /clock has N "
        "subscriptions",
    )
    parser.add_argument(
        "--wait-timeout", type=float, default=30.0, help="bound of that wait, s (default 30)"
    )
    parser.add_argument(
        "--delay",
        type=float,
        default=None,
        help="without --wait-for-subscribers: wait until every replayed topic but /clock has "
        f"a subscriber, at most this long, s (default {DEFAULT_DELAY_S:g}: discovery); with "
        "it: an extra pause after the wait (default 0)",
    )
    parser.add_argument(
        "--ack-timeout",
        type=float,
        default=DEFAULT_ACK_TIMEOUT_S,
        help="at the end, wait up to this long until reliable subscribers acknowledged "
        f"everything, s (default {DEFAULT_ACK_TIMEOUT_S:g}: Fast DDS acknowledges a burst on "
        "its next heartbeat, every 20 ms with the suite's Fast DDS profile, 3 s without; "
        "0: do not wait)",
    )
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    from psmeid_ros.tools.live import add_live_arguments

    add_live_arguments(parser, pace="--rate")


def _check(args: argparse.Namespace) -> None:
    if not 0 < args.rate <= 1e6:
        raise ParameterError("--rate", args.rate, "a number in (0, 1e6]")
    if not 0 <= args.wait_for_subscribers <= 1000:
        raise ParameterError(
            "--wait-for-subscribers", args.wait_for_subscribers, "an integer in [0, 1000]"
        )
    if not 0 < args.wait_timeout <= 3600:
        raise ParameterError("--wait-timeout", args.wait_timeout, "a number in (0, 3600]")
    if args.delay is not None and not 0 <= args.delay <= 3600:
        raise ParameterError("--delay", args.delay, "a number in [0, 3600]")
    if not 0 <= args.ack_timeout <= 3600:
        raise ParameterError("--ack-timeout", args.ack_timeout, "a number in [0, 3600]")


class _Stop:
    def __init__(self) -> None:
        self.signum: int | None = None

    def __call__(self, signum: int, frame: FrameType | None) -> None:
        self.signum = signum

    def __bool__(self) -> bool:
        return self.signum is not None


def check_bag(path: str) -> tuple[McapScan, list[str]]:
    """The bag judged as every reader judges it (:func:`~psmeid_ros.bag.check.bag_problems`):
    a structure the readers refuse (metadata.yaml, storage, version, topic types) raises
    before anything is played; the scanner's defects of the ``.mcap`` are returned (what
    can be read is played, then the damage is reported)."""
    from psmeid_ros.bag.check import bag_problems, structure_problems

    scan, problems = bag_problems(path)
    # topics the playback itself judges (an unknown type can be left out with --topics)
    structure = [p for p in structure_problems(path, scan) if not p.startswith("topic ")]
    if structure:
        first = structure[0]
        raise BagError(first if first.startswith("bag '") else f"bag '{path}': {first}")
    if scan.summary == "damaged" or (scan.data_crc == "mismatch" and not scan.dropped):
        # the definitions and indexes the playback reads are not the ones written: refuse
        # before anything is published (chunk damage, by contrast, plays what is intact)
        bad = next(p for p in problems if "summary" in p or "data section" in p)
        raise BagError(
            f"bag file '{scan.path}' is damaged: {bad}; `psmeid bag repair {path}` rebuilds "
            "it from its intact chunks"
        )
    return scan, [p for p in problems if not p.startswith("topic ")]


def open_playback(args: argparse.Namespace) -> tuple[BagPlayback, str]:
    """The bag with the topic selection and the resolved clock mode."""
    from psmeid_ros.ros.replay import clock_mode_for

    pb = BagPlayback(args.bag)
    clock = clock_mode_for(args.clock, pb)
    topics = args.topics
    if topics is not None:
        topics = list(dict.fromkeys(t for t in topics if t != CLOCK.name))
    if clock != "recorded" and topics is None:
        topics = [t for t in pb.playable if t != CLOCK.name]
    if clock == "recorded" and topics is not None:
        topics.append(CLOCK.name)
    pb.select(topics)
    return pb, clock


def run(args: argparse.Namespace) -> int:
    _check(args)
    BagPlayback(args.bag)  # BagError before ROS starts: missing, profile, topics
    checked = check_bag(args.bag)  # and the readers' judgement: structure, summary
    if args.domain_id == "auto":
        from psmeid_ros.ros.launch import private_domain

        with private_domain() as domain:
            print(f"psmeid: replaying on ROS_DOMAIN_ID {domain} (reserved)", file=sys.stderr)
            return _run(args, domain, checked)
    return _run(args, None if args.domain_id == "env" else int(args.domain_id), checked)


def _run(
    args: argparse.Namespace, domain_id: int | None, checked: tuple[McapScan, list[str]]
) -> int:
    scan, problems = checked
    pb, clock = open_playback(args)  # BagError before ROS starts: missing, profile, topics
    if pb.note:
        print(f"psmeid: warning: {pb.note}", file=sys.stderr)
    params, disagreement = _run_params(args.bag, scan)
    if disagreement:
        print(f"psmeid: warning: {disagreement}", file=sys.stderr)
    refused = _refused(args.bag, scan)
    if refused:
        print(f"psmeid: warning: {refused}", file=sys.stderr)

    from psmeid_ros.tools.live import close_live, start_live

    period = None if params is None else params.sample_period
    live = start_live(args, sample_period_s=period, pace=args.rate)
    try:
        code = _replay(args, domain_id, pb, clock, params, problems, live)
    except BaseException:
        close_live(live, linger=False)
        raise
    close_live(live)
    return code


def _replay(
    args: argparse.Namespace,
    domain_id: int | None,
    pb: BagPlayback,
    clock: str,
    params: PlantParams | None,
    problems: list[str],
    live: Any,
) -> int:
    import rclpy
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions

    from psmeid_ros.ros.fastdds import use_suite_profiles
    from psmeid_ros.ros.replay import Replayer

    use_suite_profiles()
    stop = _Stop()
    previous = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    context = Context()
    replayer: Replayer | None = None
    try:
        rclpy.init(
            args=[],
            context=context,
            domain_id=domain_id,
            signal_handler_options=SignalHandlerOptions.NO,
        )
        ros = getattr(args, "ros_args", None)
        remaps = ros.node_args() if ros is not None else []
        if ros is not None and ros.params:
            raise ParameterError(
                "--ros-args -p", next(iter(ros.params)), "-r rules only (replay has no parameters)"
            )
        replayer = Replayer(
            pb,
            context=context,
            rate=args.rate,
            clock=clock,
            remaps=remaps,
            also=None if live is None else live.offer,
        )
        for topic, (bag_hash, here) in replayer.stats.type_hash_mismatch.items():
            print(
                f"psmeid: warning: topic '{topic}': the bag's type hash {bag_hash} differs "
                f"from the installed type's {here}; subscribers may misread it",
                file=sys.stderr,
            )
        if args.wait_for_subscribers > 0:
            waited_from = time.monotonic()
            short = replayer.wait_for_subscribers(
                args.wait_for_subscribers, args.wait_timeout, lambda: bool(stop)
            )
            if short and not stop:
                print(
                    f"psmeid: error: no {args.wait_for_subscribers} subscription(s) on "
                    f"{', '.join(short)} within --wait-timeout {args.wait_timeout:g} s",
                    file=sys.stderr,
                )
                return EXIT_NO_SUBSCRIBERS
            # and until they have matched us too: the first message of each reliable topic
            # waits for its acknowledgement, within what is left of --wait-timeout
            left = args.wait_timeout - (time.monotonic() - waited_from)
            replayer.confirm_first(max(left, 0.0))
        if args.wait_for_subscribers > 0:
            if args.delay and not stop:
                replayer.pause(args.delay, lambda: bool(stop))
        else:
            # give discovery a chance: until every topic has a subscriber, at most --delay
            delay = DEFAULT_DELAY_S if args.delay is None else args.delay
            if delay > 0 and not stop and replayer.missing_subscribers(1):
                names = ", ".join(replayer.resolved[t] for t in replayer.missing_subscribers(1))
                print(
                    f"psmeid: waiting up to {delay:g} s (--delay) for subscribers of {names}",
                    file=sys.stderr,
                    flush=True,
                )
                replayer.wait_for_subscribers(1, delay, lambda: bool(stop))
        before_play = set(replayer.missing_subscribers(1))
        damage: str | None = None
        while not stop:
            before = replayer.stats.total
            replayer.play_once(lambda: bool(stop))
            damage = pb.damage()
            if damage is None and problems:  # e.g. a summary failing its CRC: the scanner's
                more = f" (+{len(problems) - 1} more)" if len(problems) > 1 else ""
                damage = f"bag file '{pb.mcap_path}' is damaged: {problems[0]}{more}"
            if damage is not None or not args.loop or replayer.stats.total == before:
                break  # (a pass that found nothing to play would loop forever)
        ack = min(args.ack_timeout, STOPPED_ACK_TIMEOUT_S) if stop else args.ack_timeout
        if ack > 0:
            replayer.finish(ack)
        stats = replayer.stats
        # nobody there when the replay began and nobody at its end: said, not hidden
        nobody = [replayer.resolved[t] for t in replayer.missing_subscribers(1) if t in before_play]
        result = _result(args, pb, clock, stats, damage, stop.signum, params)
        result["topics"] = dict(replayer.resolved)
        result["unsubscribed_topics"] = nobody
        if live is not None:
            from psmeid_ros.tools.live import close_live, live_summary

            close_live(live, linger=not stop)  # (everything played is sent first)
            result["foxglove"] = live_summary(live)
        if nobody:
            print(
                f"psmeid: warning: nobody subscribed to {', '.join(nobody)}: "
                "what was published there reached no one",
                file=sys.stderr,
            )
        if args.json:
            print(json.dumps(result, indent=2))
        else:
            print(_text(result))
        if damage is not None:
            raise BagError(damage)
        return 0
    finally:
        if replayer is not None:
            replayer.destroy()
        if context.ok():
            rclpy.shutdown(context=context)
        for s, handler in previous.items():
            signal.signal(s, handler)


def _result(
    args: argparse.Namespace,
    pb: BagPlayback,
    clock: str,
    stats: Any,
    damage: str | None,
    signum: int | None,
    params: PlantParams | None,
) -> dict[str, Any]:
    return {
        "bag": str(args.bag),
        "mcap": str(pb.mcap_path),
        "rate": args.rate,
        "clock": clock,
        "loops": stats.loops,
        "published": dict(stats.published),
        "messages_published": stats.total,
        "bag_span_s": stats.bag_span_ns * 1e-9,
        "wall_time_s": stats.wall_time_s,
        "stopped_by_signal": None if signum is None else signal.Signals(signum).name,
        "unacknowledged_topics": list(stats.unacked),
        "first_ack_wait_s": stats.first_ack_wait_s,
        "first_unacknowledged_topics": list(stats.first_unacked),
        "damage": damage,
        "coverage": _coverage(pb, stats, params),
        "run_parameters": "the bag's record" if params is not None else None,
    }


def _run_params(path: str, scan: McapScan) -> tuple[PlantParams | None, str | None]:
    """The run's parameters from the record inside the ``.mcap`` (None: it has none, said in
    one line on stderr) and a line when ``metadata.yaml`` disagrees with that record."""
    from pathlib import Path

    from psmeid_ros.bag.check import run_parameters_record

    p = Path(path)
    mapping, disagreement = run_parameters_record(scan, p if p.is_dir() else None)
    if not mapping:  # said in the result line (_text) when samples are replayed
        return None, disagreement
    try:
        return PlantParams.from_mapping(mapping, check_stability=False), disagreement
    except (ValueError, TypeError) as exc:
        raise BagError(f"bag '{path}': its run parameters are invalid: {exc}") from None


def _refused(path: str, scan: McapScan) -> str | None:
    """One line when the bag is a refused run's (it may hold another run's messages)."""
    from pathlib import Path

    from psmeid_ros.bag.check import refusal, refused_line

    mark = refusal(scan.metadata, Path(path) if Path(path).is_dir() else None)
    return None if mark is None else refused_line(path, mark)


def _coverage(pb: BagPlayback, stats: Any, params: PlantParams | None) -> str | None:
    """What of its run the replayed bag held: ``covers N of M samples ...`` from the run's
    parameters stored in the ``.mcap`` (None: no parameters, or no sample topic replayed)."""
    from psmeid_ros.integrity import Coverage

    n = stats.published.get(SAMPLE.name)
    if params is None or not n or stats.loops != 1:
        return None
    # the span replayed (log time = sim time in the suite's bags), s
    first = (pb.start_time_ns or 0) * 1e-9
    expected = params.n_samples + 1
    end = params.n_samples * params.sample_period
    cov = Coverage(first, first + stats.bag_span_ns * 1e-9, int(n), expected, end)
    return ("" if cov.complete else "partial: ") + f"the bag {cov.describe()}"


def _text(r: dict[str, Any]) -> str:
    names = r.get("topics", {})
    per = ", ".join(f"{names.get(t, t)} {n}" for t, n in r["published"].items()) or "nothing"
    loops = f", {r['loops']} loops" if r["loops"] != 1 else ""
    line = (
        f"replayed {r['bag']} at rate {r['rate']:g} (clock: {r['clock']}): "
        f"{r['messages_published']} messages ({per}) over {r['bag_span_s'] * 1e3:.3f} ms of "
        f"bag time in {r['wall_time_s']:.3f} s{loops}"
    )
    if r.get("coverage"):
        line += f"; {r['coverage']}"
    elif r.get("run_parameters") is None and SAMPLE.name in r["published"]:
        line += "; its coverage of the run not judged (the bag holds no run parameters)"
    if r["stopped_by_signal"]:
        line += f"; stopped by {r['stopped_by_signal']}"
    if r["unacknowledged_topics"]:
        line += (
            f"; not acknowledged within --ack-timeout by every subscriber: "
            f"{', '.join(r['unacknowledged_topics'])}"
        )
    return line
