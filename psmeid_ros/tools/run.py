"""``psmeid run``: one run through the ROS 2 node suite, recorded into a bag, and its peaks.

Starts the logger, trigger and plant nodes (three processes, or one with
``--in-process``) on this host only, waits for the run to end, stops everything, then
reads the recorded bag back and prints the peak table (``acc_ratio`` against an offline
no-damper run of the same parameters). ``--json`` prints ``psmeid simulate --json``'s
table plus ``bag_path``, ``detection_time_s``, ``release_command_time_s``,
``release_applied_time_s``, ``samples_published``, ``samples_recorded``, ``wall_time_s``.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from psmeid_ros.analysis.summary import format_table, summarize
from psmeid_ros.bag.layout import mcap_file
from psmeid_ros.bag.reader import BagRun, read_run
from psmeid_ros.errors import ParameterError, PsmeidError
from psmeid_ros.integrity import coverage_of, stream_faults
from psmeid_ros.interfaces.messages import PLANT_STATE_NAMES
from psmeid_ros.interfaces.rosargs import RosArgs
from psmeid_ros.params.physics import PlantParams
from psmeid_ros.params.run_config import RunConfig
from psmeid_ros.params.sources import check_given_once, parse_set_overrides, route
from psmeid_ros.params.table import (
    DAMPER_TYPES,
    LOGGER_NODE,
    MODES,
    PACING_MODES,
    PLANT_NODE,
    TRIGGER_BACKENDS,
    TRIGGER_NODE,
)
from psmeid_ros.ros.launch import (
    DISCOVERY_RANGES,
    RUN_PARAMS_FILE,
    LaunchPlan,
    LaunchResult,
    command_lines,
    launch,
    private_domain,
)
from psmeid_ros.runtime.ending import EXIT_FAULT
from psmeid_ros.tools.common import (
    DEFAULT_PARAMS,
    add_domain_argument,
    add_param_arguments,
    check_path,
    env_domain_id,
    print_raw_peak_note,
)
from psmeid_ros.tools.run_text import behind_note, facts_text, flag_late_peaks, interrupted_line

__all__ = [
    "RunRecord",
    "add_arguments",
    "add_suite_arguments",
    "execute",
    "read_recorded",
    "report",
    "run",
    "run_problem",
]

EXIT_INTERRUPTED = 130
#: The run ended with its bag complete but its peaks are not the commanded system's: a
#: paced run released after the commanded sample, or never (the command came after the
#: last sample). A pace below the asked one alone is a note (the peaks hold).
EXIT_UNMET = 4


def add_suite_arguments(parser: argparse.ArgumentParser, *, default_domain: str = "auto") -> None:
    """Options shared by ``psmeid run`` and ``psmeid demo``."""
    add_param_arguments(parser)
    parser.add_argument(
        "--mode", choices=MODES, default=None, help="plant mode (default: lockstep, or the file's)"
    )
    parser.add_argument(
        "--real-time-factor", type=float, default=None, help="paced mode: sim s per wall s"
    )
    parser.add_argument(
        "--pacing",
        choices=PACING_MODES,
        default=None,
        help="paced mode: 'causal' (the default) stalls rather than integrate past what the "
        "trigger's answers allow, so every release lands at its commanded sample (stalls "
        "reported); 'free' never waits: the latency test, a late release is applied late "
        f"(exit status {EXIT_UNMET})",
    )
    layout = parser.add_mutually_exclusive_group()
    layout.add_argument(
        "--in-process",
        action="store_true",
        default=None,
        help="one process, one executor for the three nodes (the default in paced mode)",
    )
    layout.add_argument(
        "--processes",
        dest="in_process",
        action="store_false",
        default=None,
        help="a process per node (the default in lockstep mode)",
    )
    parser.add_argument(
        "--no-intra-process",
        dest="intra_process",
        action="store_false",
        help="with --in-process: the nodes talk through the middleware, not the "
        "intra-process bus (for comparison)",
    )
    parser.add_argument(
        "--discovery",
        choices=tuple(DISCOVERY_RANGES),
        default="localhost",
        help="ROS_AUTOMATIC_DISCOVERY_RANGE for the nodes (default localhost; 'subnet' opens "
        "the run to other hosts, 'system' keeps the environment's)",
    )
    add_domain_argument(parser, default=default_domain)
    parser.add_argument("--timeout", type=float, default=600.0, help="wall-time bound of a run, s")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    parser.add_argument("--verbose", action="store_true", help="print the nodes' logs")
    parser.add_argument(
        "--trigger",
        choices=TRIGGER_BACKENDS,
        default=None,
        help="who decides: the Python core (default) or the firmware board under QEMU "
        "(processor in the loop; --set firmware_board=mps2-an385 for the Cortex-M3)",
    )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_suite_arguments(parser)
    parser.add_argument("--damper", choices=DAMPER_TYPES, default=None, help="damper type")
    parser.add_argument("--out", required=True, metavar="BAG", help="bag directory to create")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing bag")
    parser.add_argument(
        "--dry-run", action="store_true", help="print the node command lines, start nothing"
    )
    from psmeid_ros.tools.live import add_live_arguments

    add_live_arguments(parser, pace="real_time_factor in paced mode, 1 in lockstep")


@dataclass
class RunRecord:
    """One finished run: parameters, launcher result and the bag read back."""

    params: PlantParams
    launch: LaunchResult
    bag: BagRun | None
    messages_verified: int
    ros_domain_id: int | None = None
    #: wall time of reading and checking the bag after the run, s (not in the launch's)
    read_time_s: float = 0.0

    @property
    def release_applied_sample(self) -> int | None:
        """Sample whose outgoing step had the switch open first (psmeid only)."""
        if self.params.damper != "psmeid":
            return None
        if self.bag is not None and self.bag.release_applied_sample is not None:
            return self.bag.release_applied_sample
        plant = self.launch.plant or {}
        value = plant.get("release_applied_sample")
        return None if value is None else int(value)

    @property
    def release_applied_time_s(self) -> float | None:
        """Release instant applied by the plant, s (None: never)."""
        k = self.release_applied_sample
        return None if k is None else k * self.params.sample_period


def plan_from_args(
    args: argparse.Namespace, *, bag: Path, damper: str | None, overwrite: bool
) -> tuple[PlantParams, LaunchPlan]:
    """Validate everything the user gave and plan the run: the parameter file is read and
    checked once, into the plan's :class:`~psmeid_ros.params.run_config.RunConfig`."""
    physics, nodes = route(args.overrides)
    ros = getattr(args, "ros_args", None) or RosArgs()
    check_given_once(parse_set_overrides(args.overrides), "--set", ros.params, "-p")
    # --ros-args -p k:=v beside --set k=v: the same routing and checks, named as given
    ros_physics, ros_nodes = route(ros.params, "--ros-args -p")
    given = set(physics) | {k for values in nodes.values() for k in values}
    origins = {k: "--ros-args -p" for k in ros.params if k not in given}
    physics.update(ros_physics)
    for node, values in ros_nodes.items():
        nodes[node].update(values)
    if damper is not None:
        physics["damper"] = damper
    if args.mode is not None:
        nodes[PLANT_NODE]["mode"] = args.mode
    if args.real_time_factor is not None:
        nodes[PLANT_NODE]["real_time_factor"] = args.real_time_factor
    if getattr(args, "pacing", None) is not None:
        nodes[PLANT_NODE]["pacing"] = args.pacing
    if getattr(args, "trigger", None) is not None:
        nodes[TRIGGER_NODE]["backend"] = args.trigger
    if overwrite:
        nodes[LOGGER_NODE]["overwrite"] = True
    path = _params_file(args.params, ros.params_files)
    config = RunConfig.load(
        path, physics, nodes=nodes, namespace=ros.namespace, bag_path=bag, origins=origins
    )
    plan = LaunchPlan(
        bag=bag,
        params_file=path,
        physics=physics,
        nodes=nodes,
        in_process=bool(args.in_process),
        intra_process=args.intra_process,
        discovery=args.discovery,
        domain_id=args.domain_id if isinstance(args.domain_id, int) else None,
        timeout_s=args.timeout,
        remaps=ros.node_args(),
        log_levels=ros.log_args(),
        namespace=ros.namespace,
        expected_samples=config.physics.n_samples + 1,
        config=config,
    )
    if args.in_process is None:
        # the layout the mode needs: paced runs in one process, on the intra-process bus
        # (the only layout that keeps 100 kHz at real-time factor 1 and releases on time
        # on a 2-core machine); lockstep a process per node
        plan.in_process = config.plant.mode == "paced"
    plan.log_level = "warn" if plan.in_process and not args.verbose else None
    plan.validate()
    return config.physics, plan


def _params_file(given: str | None, ros_files: list[str]) -> Path | None:
    """The run's one parameter file: ``--params`` or ``--ros-args --params-file`` (the
    same file given both ways is one), else params/paper.yaml of the checkout.

    Raises:
        ParameterError: two different files (which one the run reads would be a guess).
    """
    if len(ros_files) > 1:
        raise ParameterError(
            "--ros-args --params-file",
            ros_files[1],
            "one parameter file per run (merge them into one: the run reads it once)",
        )
    if ros_files:
        ros_path = Path(ros_files[0])
        if given is not None and Path(given).resolve() != ros_path.resolve():
            raise ParameterError(
                "--ros-args --params-file",
                ros_files[0],
                f"the file --params names ('{given}'), or either one alone",
            )
        return ros_path
    if given is not None:
        return Path(given)
    return DEFAULT_PARAMS if DEFAULT_PARAMS.is_file() else None


def dry_run_lines(plan: LaunchPlan) -> list[str]:
    """``--dry-run``: the node command lines, then the run's parameters as comments (the
    file a process per node reads; in one process, what the nodes are handed)."""
    text = plan.validate().param_file_text()
    return [
        *command_lines(plan, Path(RUN_PARAMS_FILE)),
        f"# {RUN_PARAMS_FILE}:",
        *(f"#   {line}" for line in text.splitlines()),
    ]


def read_recorded(path: Path) -> tuple[BagRun, int]:
    """A recorded bag checked and decoded once: one scan (framing, every CRC, closed) whose
    result the decoding takes, and the number of messages that scan checked."""
    from psmeid_ros.bag.scan import check_mcap

    scan = check_mcap(path)
    return read_run(path, scan=scan), scan.message_count


def execute(
    params: PlantParams, plan: LaunchPlan, *, verbose: bool = False, domain: object = "env"
) -> RunRecord:
    """Launch one run and read its bag back (CRCs checked); ``domain='auto'`` reserves a
    free ROS_DOMAIN_ID for the run, ``'env'`` takes the exported one (0 unset). The domain
    is printed in one line on stderr (on a terminal before the run, into a pipe once the
    nodes have started); on a terminal, so is the progress of a one-process
    run and of the bag read (:mod:`psmeid_ros.tools.progress`)."""
    from psmeid_ros.tools.progress import launch_with_progress, on_terminal

    if domain == "auto":
        with private_domain() as domain_id:
            plan.domain_id = domain_id
            domain_line = f"psmeid: ROS domain {domain_id} (a free one, reserved)"
            result = launch_with_progress(plan, params, launch, domain_line)
    else:
        how = "--domain-id"
        if plan.domain_id is None:
            plan.domain_id = env_domain_id()
            how = "ROS_DOMAIN_ID" if os.environ.get("ROS_DOMAIN_ID", "").strip() else "default"
        domain_line = f"psmeid: ROS domain {plan.domain_id} ({how})"
        result = launch_with_progress(plan, params, launch, domain_line)
    if not on_terminal():
        # after the start: a node that refuses to start leaves its one error line alone
        print(domain_line, file=sys.stderr)
    if verbose:
        for name, text in result.logs.items():
            for line in text.splitlines():
                print(f"[{name}] {line}", file=sys.stderr)
    for name in result.killed:
        print(f"psmeid: warning: {name} did not exit within 2 s of SIGINT; killed", file=sys.stderr)
    if verbose:
        for name in result.teardown_cut:  # its work was over: nothing lost, no warning
            print(
                f"psmeid: note: {name} was killed in its middleware teardown, 2 s after "
                "SIGINT (its work was over)",
                file=sys.stderr,
            )
    bag: BagRun | None = None
    verified = 0
    t_read = time.monotonic()
    if result.interrupted:
        pass  # exit now (<= 2 s of the signal): the bag is closed, read it later
    elif (plan.bag / "metadata.yaml").is_file() or plan.bag.is_dir():
        try:
            if on_terminal():
                size = sum(f.stat().st_size for f in plan.bag.glob("*.mcap")) / 1e6
                print(
                    f"psmeid: reading and checking the bag ({size:.1f} MB) ...",
                    file=sys.stderr,
                    flush=True,
                )
            bag, verified = read_recorded(plan.bag)
        except PsmeidError:
            published = (result.plant or {}).get("samples_published")
            abnormal = (
                result.fault is not None
                or result.plant is None
                or published != params.n_samples + 1
                or any(code != 0 for code in result.ended.values())
            )
            if not abnormal:
                raise  # a finished run with a bag that cannot be read: its own line
            # else the line names what went wrong first (run_problem)
    return RunRecord(
        params=params,
        launch=result,
        bag=bag,
        messages_verified=verified,
        ros_domain_id=plan.domain_id,
        read_time_s=time.monotonic() - t_read,
    )


def report(record: RunRecord) -> dict[str, Any]:
    """The JSON peak table of the recorded run, plus the run's facts."""
    params, bag = record.params, record.bag
    if bag is None:
        raise PsmeidError(f"no readable bag at '{record.launch.bag}'")
    summary = summarize(
        params, {params.damper: bag}, release_times={params.damper: record.release_applied_time_s}
    )
    rel = bag.releases[0] if bag.releases else None
    plant = record.launch.plant or {}
    summary.update(
        {
            "bag_path": str(record.launch.bag),
            "ros_domain_id": record.ros_domain_id,
            "mode": plant.get("mode"),
            "detection_time_s": None if rel is None else rel.detection_stamp_ns * 1e-9,
            "release_command_time_s": None
            if rel is None
            else rel.answers_sample * params.sample_period,
            "release_sent_time_s": None if rel is None else rel.stamp_ns * 1e-9,
            "release_applied_time_s": record.release_applied_time_s,
            "release_lateness_samples": None
            if rel is None or record.release_applied_sample is None
            else record.release_applied_sample - rel.answers_sample,
            "command_slack_samples": plant.get("command_slack_samples"),
            "real_time_factor": plant.get("real_time_factor"),
            "achieved_real_time_factor": plant.get("achieved_real_time_factor"),
            "real_time_factor_schedule": plant.get("real_time_factor_schedule"),
            "deadline_misses": plant.get("deadline_misses"),
            "pacing": plant.get("pacing"),
            "stalls": plant.get("stalls"),
            "stall_s": plant.get("stall_s"),
            "backlog_stalls": plant.get("backlog_stalls"),
            "publish_lateness_us": plant.get("publish_lateness_us"),
            "pacing_us_per_message": plant.get("pacing_us_per_message"),
            "samples_per_message": plant.get("samples_per_message"),
            "episodes": plant.get("episodes"),
            "samples_published": plant.get("samples_published"),
            "samples_recorded": bag.n_samples,
            "messages_recorded": dict(bag.topic_counts),
            "wall_time_s": record.launch.wall_time_s,
            "run_wall_time_s": plant.get("run_wall_time_s"),
            "max_lead_samples": plant.get("max_lead"),
            "fault": record.launch.fault,
        }
    )
    summary["unmet"] = unmet(summary)
    return summary


def unmet(summary: dict[str, Any]) -> list[str]:
    """Why a paced run's peaks are not the commanded system's (empty: they are). The
    pace is not among them: a run that kept less of the asked real-time factor says so in
    :func:`~psmeid_ros.tools.run_text.behind_note`, its peaks hold."""
    if summary.get("mode") != "paced":
        return []
    out = []
    late = summary.get("release_lateness_samples")
    if late:
        out.append(f"released {late} sample(s) after the commanded one")
    elif summary.get("release_command_time_s") is not None and (
        summary.get("release_applied_time_s") is None and "psmeid" in summary.get("runs", {})
    ):
        out.append("never released: the release command came after the last sample")
    return out


def _how(code: int) -> str:
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit status {code}"


def _holds(record: RunRecord) -> str:
    """How much of the run the bag holds, in words."""
    bag, path = record.bag, record.launch.bag
    expected = record.params.n_samples + 1
    if bag is None:
        if path.is_dir() and any(path.glob("*.mcap")):
            from psmeid_ros.bag.check import holds_no_sample

            held = holds_no_sample(path)
            if held is not None:
                return f"the bag '{path}' is intact but {held}"
            return f"the bag '{path}' is not readable (`psmeid bag repair {path}` rebuilds it)"
        return f"no bag was written at '{path}'"
    cov = coverage_of(bag.t, record.params.sample_period, expected)
    state = int(bag.plant_state[-1]) if bag.n_samples else -1
    last = PLANT_STATE_NAMES[state] if 0 <= state < len(PLANT_STATE_NAMES) else "none"
    marked = " (marked psmeid.refused: it may hold another run's)" if bag.refused else ""
    return f"the bag '{path}' {cov.describe()}, last sample {last}{marked}"


def _another_run(launch_: LaunchResult) -> str | None:
    """The first ``<node>: fault: ...`` line naming another run on the run's topics
    (:mod:`psmeid_ros.ros.identity`), the nodes taken in the order they ended."""
    from psmeid_ros.ros.identity import found_another_run

    plant_fault = (launch_.plant or {}).get("fault")
    for name in [*launch_.ended, PLANT_NODE]:
        if name == PLANT_NODE:
            if found_another_run(plant_fault):
                return f"{PLANT_NODE}: fault: {plant_fault}"
            continue
        for ln in launch_.logs.get(name, "").splitlines():
            if ln.startswith(f"{name}: fault:") and found_another_run(ln):
                return ln.strip()
    return None


def run_problem(record: RunRecord) -> str | None:
    """One line when the run lost a node, mixed with foreign traffic or covers less than
    the run; None for a complete run (a plain plant fault is reported by the caller)."""
    launch_ = record.launch
    plant = launch_.plant
    # episodes: one long-lived suite runs the slam again and again (one release each)
    episodes = len(plant.get("episodes") or []) if plant is not None else 0
    expected = (record.params.n_samples + 1) * max(1, episodes)
    published = None if plant is None else plant.get("samples_published")
    bag = record.bag
    complete = (
        plant is not None
        and plant.get("fault") is None
        and published == expected
        and bag is not None
        and bag.complete
        and bag.n_samples == published
    )
    another = _another_run(launch_)
    if another is not None:  # another run on the domain: that is what happened
        return f"{another}; {_holds(record)}"
    culprit: tuple[str, int] | None = None
    plant_short = plant is None or (plant.get("fault") is None and published != expected)
    for name, code in launch_.ended.items():  # in the order they ended
        if name == PLANT_NODE:
            if code not in (0, 3) or (code == 0 and plant_short):
                culprit = (name, code)  # killed, failed, or stopped short without a fault
                break
            if code == 3:
                break  # the plant's own fault: the caller reports it
        elif code != 0 or (not complete and plant_short):
            culprit = (name, code)  # a trigger or logger failed, or ended mid-run
            break
    if culprit is not None:
        name, code = culprit
        if launch_.in_process:  # one process: the node's fault stopped the run
            text = f"{name} stopped the run"
        else:
            text = f"{name} ended before the run was complete ({_how(code)}"
            if name == PLANT_NODE and plant is not None and code >= 0:
                text += f", after {published} of {expected} samples"
            text += ")"
        own = [
            ln.strip()
            for ln in launch_.logs.get(name, "").splitlines()
            if ln.startswith((f"{name}: fault:", f"{name}: error:"))
        ]
        if own:
            text += "; " + own[0]
        if name != PLANT_NODE and plant is not None and plant.get("fault"):
            text += f"; {PLANT_NODE}: fault: {plant['fault']}"
        return f"{text}; {_holds(record)}"
    fault = None if plant is None else plant.get("fault")
    if fault is not None and str(fault).startswith(("foreign traffic", "logger backlog")):
        return f"{PLANT_NODE}: fault: {fault}; {_holds(record)}"
    if bag is not None and episodes <= 1:
        faults = stream_faults(
            bag.sample_index,
            bag.duplicates,
            None if bag.status is None else bag.status.sample_index,
            [r.answers_sample for r in bag.releases],
            complete=bag.complete,
        )
        if faults:
            what = "run mixed with" if faults[0].startswith("foreign") else "bad recording:"
            return f"{what} {faults[0]}; {_holds(record)}"
    if complete or launch_.timed_out:
        return None
    if plant is None:
        return f"{PLANT_NODE} gave no report of its run; {_holds(record)}"
    if plant.get("fault"):
        if bag is None:  # no table to carry it: the fault is the line
            return f"{PLANT_NODE}: fault: {plant['fault']}; {_holds(record)}"
        return None  # the plant's own fault: reported with the table of what was recorded
    recorded = None if bag is None else bag.n_samples
    return (
        f"the run is incomplete: {published} of {expected} samples published, {recorded} "
        f"recorded; {_holds(record)}"
    )


def check_bag_target(bag: Path) -> None:
    """Refuse, before any node starts, a bag path whose directory cannot be created.

    Raises:
        PsmeidError: an ancestor of ``bag`` is not a directory, or the nearest existing
            one is not writable.
    """
    parent = bag.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise PsmeidError(f"cannot create bag directory '{bag}': '{parent}' is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise PsmeidError(f"cannot create bag directory '{bag}': '{parent}' is not writable")


def run(args: argparse.Namespace) -> int:
    if any(c in str(args.out) for c in "\n\r"):  # one line per message, and rcl's YAML
        raise PsmeidError(f"--out {str(args.out)!r}: a bag path with a line break is refused")
    bag = check_path(args.out, "bag directory")
    check_path(mcap_file(bag), "bag file")  # the logger's file name in it
    if bag.exists() and not args.overwrite and (not bag.is_dir() or any(bag.iterdir())):
        raise PsmeidError(f"bag '{bag}' already exists (use --overwrite to replace it)")
    if not bag.exists():
        check_bag_target(bag)
    params, plan = plan_from_args(args, bag=bag, damper=args.damper, overwrite=args.overwrite)
    if args.dry_run:
        print("\n".join(dry_run_lines(plan)))
        return 0
    from psmeid_ros.tools.live import close_live, live_summary, start_live

    paced = plan.validate().plant
    pace = paced.real_time_factor if paced.mode == "paced" else 1.0
    live = start_live(args, sample_period_s=params.sample_period, pace=pace)
    try:
        if live is not None:
            plan.live = live.offer  # the tap: counted by the run's identity (ros/identity.py)
        record = execute(params, plan, verbose=args.verbose, domain=args.domain_id)
    except BaseException:
        close_live(live, linger=False)
        raise
    close_live(live, linger=not record.launch.interrupted)
    if record.launch.interrupted:
        print(f"psmeid: {interrupted_line(plan.bag)}", file=sys.stderr)
        return EXIT_INTERRUPTED
    if record.launch.timed_out:
        raise PsmeidError(f"the run did not end within --timeout {args.timeout:g} s")
    problem = run_problem(record)
    if problem is not None:
        print(f"psmeid: error: {problem}", file=sys.stderr)
        return EXIT_FAULT
    summary = report(record)
    if live is not None:
        summary["foxglove"] = live_summary(live)
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(flag_late_peaks(format_table(summary), summary))
        print()
        print(facts_text(summary, record))
    print_raw_peak_note(params)
    backend = plan.config.trigger.backend if plan.config is not None else "python"
    behind = behind_note(summary, in_process=plan.in_process, backend=backend)
    if behind is not None:
        print(f"psmeid: note: {behind}", file=sys.stderr)
    if record.launch.fault:
        print(f"psmeid: run fault: {record.launch.fault}", file=sys.stderr)
        return EXIT_FAULT
    return EXIT_UNMET if summary["unmet"] else 0
