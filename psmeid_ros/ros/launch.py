"""Launcher internals of ``psmeid run``: configure the run once, start, supervise, stop.

The run is read and validated once into a :class:`~psmeid_ros.params.run_config.RunConfig`
(:meth:`LaunchPlan.validate`). The suite has no ``ros2 launch`` here (no launch package in
the PyPI wheels), so this module does its job with :mod:`subprocess`: logger, trigger and
plant each run as ``<this python> -m psmeid_ros.ros.<node> --ros-args --params-file RUN``,
``RUN`` the one parameter file the configuration writes for them (what each node receives,
in a section of its own); or, in-process, as three nodes on one executor that take the
configuration object itself. Every run has an enclave of its own, its identity in the ROS
graph (``--enclave``, :mod:`psmeid_ros.ros.identity`). Discovery is limited to this host
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) unless asked otherwise. The launcher waits
for the run to end (the plant's last sample; the logger closes the bag on it), then stops
whatever is left with SIGINT, and SIGKILL after :data:`STOP_GRACE_S`, so no process
outlives it. Importing this module does not import rclpy.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType
from typing import Any

from psmeid_ros.errors import ParameterError, PsmeidError
from psmeid_ros.params.run_config import RunConfig
from psmeid_ros.params.table import LOGGER_NODE, PLANT_NODE, TRIGGER_NODE
from psmeid_ros.ros.identity import (
    LIVE_TAP_ENV,
    enclave_args,
    enforced_security,
    new_run_enclave,
)

__all__ = [
    "DISCOVERY_RANGES",
    "DONE_PREFIX",
    "NODE_MODULES",
    "PLANT_RESULT_PREFIX",
    "RUN_PARAMS_FILE",
    "STOP_GRACE_S",
    "LaunchPlan",
    "LaunchResult",
    "command_lines",
    "environ",
    "launch",
    "private_domain",
]

#: Node name -> module run with ``python -m``; also the start order (plant last).
NODE_MODULES: dict[str, str] = {
    LOGGER_NODE: "psmeid_ros.ros.logger_node",
    TRIGGER_NODE: "psmeid_ros.ros.trigger_node",
    PLANT_NODE: "psmeid_ros.ros.plant_node",
}

#: Line prefix of the plant process's end-of-run report on stdout (then one JSON object).
PLANT_RESULT_PREFIX = "PSMEID_PLANT_RESULT "
#: A node process stopped by SIGINT/SIGTERM says so on stdout, ``<prefix><signal number>``
#: (its exit status is 0 either way): the launcher then stops the rest at once.
STOPPED_PREFIX = "PSMEID_STOPPED_BY_SIGNAL "
#: A node process whose work is over (its bag closed, its last lines logged) says so on
#: stdout before the middleware's teardown, ``<prefix><exit code>``: killed after that
#: line, it lost nothing, and its exit code is the one it gave.
DONE_PREFIX = "PSMEID_NODE_DONE "
#: Name of the run's parameter file in the log directory (a process per node).
RUN_PARAMS_FILE = "run_params.yaml"

#: ``--discovery`` choices -> ROS_AUTOMATIC_DISCOVERY_RANGE.
DISCOVERY_RANGES = {"localhost": "LOCALHOST", "subnet": "SUBNET", "off": "OFF", "system": None}

#: Time each process gets to exit after SIGINT before SIGKILL, s.
STOP_GRACE_S = 2.0
#: After the plant has exited, time left to the others to end on their own, s.
END_GRACE_S = 12.0
#: After a node was killed: the /dev/shm segments (unlocked) at least this old are removed,
#: s (a participant takes its segment's lock milliseconds after creating it).
KILLED_SEGMENT_AGE_S = 1.0
#: SIGINT/SIGTERM to the launcher: time its nodes get to exit before SIGKILL, s (the
#: launcher's own bound is 2 s; the nodes need ~0.5-0.8 s, the logger to close its bag).
INTERRUPT_GRACE_S = 1.5
#: A trigger that ended in lockstep: time the plant gets, beyond its status_timeout, to
#: publish its FAULT sample and exit by itself, s.
TRIGGER_LOSS_GRACE_S = 3.0
#: Linux prctl option: the signal a child gets when its parent dies.
PR_SET_PDEATHSIG = 1


@dataclass
class LaunchPlan:
    """Everything needed to start one run.

    Attributes:
        bag: bag directory the logger creates.
        params_file: ROS 2 parameter file given to every node (None: built-in defaults).
        physics: validated physics overrides (key -> canonical value), to every node.
        nodes: node name -> node-key overrides (validated).
        in_process: one process, one executor, instead of three processes.
        intra_process: in one process, the nodes' messages to each other on the
            intra-process bus (:mod:`psmeid_ros.ros.intra`; False: through the middleware).
        discovery: key of :data:`DISCOVERY_RANGES`.
        domain_id: ROS_DOMAIN_ID for the run (None: inherit).
        timeout_s: wall-time bound of the whole run.
        log_dir: where node stdout/stderr files go (None: a temporary directory).
        log_level: rclpy log level of the nodes (None: info).
        log_levels: the user's ``--log-level`` arguments (``--ros-args``), after it.
        remaps: ``-r`` arguments given to every node (``--ros-args -r a:=b``, ``__ns``).
        namespace: the nodes' namespace (from ``-r __ns:=``), for the file's sections.
        expected_samples: samples of the whole run (None: unknown); a plant that exits
            with status 0 before it published them all ends the run at once.
        enclave: the run's identity in the ROS graph (:mod:`psmeid_ros.ros.identity`),
            given to every node process, the one-process run and the live view's tap.
        config: the run's configuration, once :meth:`validate` has read it.
    """

    bag: Path
    params_file: Path | None = None
    physics: dict[str, Any] = field(default_factory=dict)
    nodes: dict[str, dict[str, Any]] = field(default_factory=dict)
    in_process: bool = False
    intra_process: bool = True
    discovery: str = "localhost"
    domain_id: int | None = None
    timeout_s: float = 600.0
    log_dir: Path | None = None
    log_level: str | None = None
    log_levels: list[str] = field(default_factory=list)
    remaps: list[str] = field(default_factory=list)
    namespace: str = "/"
    expected_samples: int | None = None
    enclave: str = field(default_factory=new_run_enclave)
    config: RunConfig | None = None
    #: in one process: called with the plant node once it exists (progress lines)
    watch: Callable[[Any], None] | None = field(default=None, repr=False, compare=False)
    #: the live view (``--foxglove``): called with (suite topic, CDR bytes) of each message
    #: (:mod:`psmeid_ros.ros.live_tap`)
    live: Callable[[str, bytes], None] | None = field(default=None, repr=False, compare=False)

    def validate(self) -> RunConfig:
        """Read the parameter file and check everything every node will receive, before
        anything starts; the configuration is kept (read once, validated once).

        Raises:
            ParameterError / PsmeidError: the first bad key (or unreadable file).
        """
        if self.discovery not in DISCOVERY_RANGES:
            raise ParameterError("--discovery", self.discovery, ", ".join(DISCOVERY_RANGES))
        if not (math.isfinite(self.timeout_s) and self.timeout_s > 0):
            raise ParameterError("--timeout", self.timeout_s, "a finite number of seconds > 0")
        refusal = enforced_security()
        if refusal is not None:
            raise PsmeidError(refusal)
        if self.discovery == "off" and not self.in_process:
            raise ParameterError(
                "--discovery", "off", "localhost, subnet or system (off needs --in-process)"
            )
        if self.config is None:
            self.config = RunConfig.load(
                self.params_file,
                self.physics,
                nodes=self.nodes,
                namespace=self.namespace,
                bag_path=self.bag,
            )
        return self.config

    def node_args(self, node: str, run_params: Path | None = None) -> list[str]:
        """The ``--ros-args ...`` list of one node: in one process the remapping rules
        (the node takes the configuration object), else also ``--params-file`` of the
        run's parameter file ``run_params`` (:meth:`RunConfig.write_param_file`)."""
        args = ["--ros-args"]
        if self.log_level is not None and not self.in_process:
            args += ["--log-level", self.log_level]
        if not self.in_process:
            args += self.log_levels
        if not self.in_process:
            path = run_params if run_params is not None else Path(RUN_PARAMS_FILE)
            args += ["--params-file", str(path)]
            args += enclave_args(self.enclave)
        args += self.remaps
        return args

    def environment(self) -> dict[str, str]:
        """Environment variables the run sets."""
        env: dict[str, str] = {}
        rng = DISCOVERY_RANGES[self.discovery]
        if rng is not None:
            env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = rng
        if self.domain_id is not None:
            env["ROS_DOMAIN_ID"] = str(self.domain_id)
        if self.live is not None and not (self.in_process and self.intra_process):
            env[LIVE_TAP_ENV] = "1"  # the live view's tap reads through the middleware
        return env


@dataclass
class LaunchResult:
    """How a run went.

    Attributes:
        bag: the bag directory.
        exit_codes: node name -> exit code (in-process: the process's code for each).
        plant: the plant's end-of-run report (None if it never reported).
        wall_time_s: from the first start to the last exit, s.
        logs: node name -> its stderr text.
        killed: nodes that needed SIGKILL (did not exit within STOP_GRACE_S of SIGINT).
        teardown_cut: nodes killed like that after their work was over (their bag
            closed, their last lines logged: :data:`DONE_PREFIX`), in the middleware's
            teardown; their exit code is the one they gave.
        interrupted: stopped by SIGINT/SIGTERM to the launcher.
        timed_out: stopped by ``timeout_s``.
        ended: the nodes that ended by themselves (not stopped by the launcher), in the
            order they ended: node name -> exit code (negative: killed by that signal);
            in one process, the trigger or logger whose fault ended the run.
        in_process: the run was one process (the nodes on the launcher's executor).
    """

    bag: Path
    exit_codes: dict[str, int]
    plant: dict[str, Any] | None
    wall_time_s: float
    logs: dict[str, str] = field(default_factory=dict)
    killed: list[str] = field(default_factory=list)
    teardown_cut: list[str] = field(default_factory=list)
    interrupted: bool = False
    timed_out: bool = False
    ended: dict[str, int] = field(default_factory=dict)
    in_process: bool = False

    @property
    def fault(self) -> str | None:
        """The plant's fault line, if the run faulted."""
        return None if self.plant is None else self.plant.get("fault")

    def error_lines(self) -> list[str]:
        """``<node>: error: ...`` lines the nodes printed."""
        lines = []
        for text in self.logs.values():
            lines += [
                ln.strip().replace(": error: ", ": ", 1)
                for ln in text.splitlines()
                if ": error: " in ln
            ]
        return lines


def _parse_result(text: str) -> dict[str, Any] | None:
    for line in reversed(text.splitlines()):
        if line.startswith(PLANT_RESULT_PREFIX):
            try:
                return dict(json.loads(line[len(PLANT_RESULT_PREFIX) :]))
            except json.JSONDecodeError:
                return None
    return None


class _Stop:
    def __init__(self) -> None:
        self.signum: int | None = None

    def __call__(self, signum: int, frame: FrameType | None) -> None:
        self.signum = signum


def _node_out(out: Path, node: str) -> str:
    """What the node process ``node`` wrote on stdout (its ``.out`` in the directory
    ``out``; empty if there is none)."""
    try:
        return (out / f"{node}.out").read_text(errors="replace")
    except OSError:
        return ""


def _stopped_by_signal(plant_out: Path | None, node: str) -> bool:
    """Whether the node process ``node`` (gone) said it was stopped by a signal (its
    ``.out`` beside the plant's: :data:`STOPPED_PREFIX`)."""
    return plant_out is not None and STOPPED_PREFIX in _node_out(plant_out.parent, node)


def declared_code(out: Path, node: str) -> int | None:
    """The exit code the node process ``node`` gave once its work was over
    (:data:`DONE_PREFIX` in its ``.out`` in the directory ``out``; None: it gave none)."""
    for line in reversed(_node_out(out, node).splitlines()):
        if line.startswith(DONE_PREFIX):
            with contextlib.suppress(ValueError):
                return int(line[len(DONE_PREFIX) :])
    return None


def _stop_all(
    procs: Mapping[str, subprocess.Popen[bytes]], grace: float, out: Path
) -> tuple[list[str], dict[str, int]]:
    """SIGINT to the running ``procs``, SIGKILL to those still there after ``grace`` s.

    Returns:
        the nodes killed, and apart those killed after their work was over (node -> the
        code they gave, :func:`declared_code` in ``out``: their middleware's teardown
        was cut short).
    """
    killed: list[str] = []
    cut: dict[str, int] = {}
    for proc in procs.values():
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    deadline = time.monotonic() + grace
    for name, proc in procs.items():
        try:
            proc.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            code = declared_code(out, name)
            if code is not None:
                cut[name] = code
            else:
                killed.append(name)
    return killed, cut


_LIBC: Any = None


def _follow_parent() -> Callable[[], None]:
    """A ``preexec_fn`` giving the child SIGTERM when the launcher dies (even by SIGKILL):
    Linux ``prctl(PR_SET_PDEATHSIG)``; a child whose launcher is already gone exits."""
    global _LIBC  # noqa: PLW0603  (loaded once, before the first fork)
    if _LIBC is None:  # loaded before fork: nothing but the call itself runs in the child
        _LIBC = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
    prctl = _LIBC.prctl
    parent = os.getpid()

    def setup() -> None:
        prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
        if os.getppid() != parent:
            os._exit(1)

    return setup


@dataclass
class _Watch:
    """The supervision state of one three-process run.

    ``ended``: the nodes that ended by themselves (not stopped by the launcher), in the
    order they ended, with their exit codes (negative: killed by that signal).
    """

    lockstep: bool
    status_timeout: float
    linger: float
    expected: int | None = None
    plant_out: Path | None = None
    ended: dict[str, int] = field(default_factory=dict)
    plant_end: float | None = None
    peer_end: float | None = None

    def should_stop(self, codes: Mapping[str, int | None], now: float) -> bool:
        """Look at the nodes' exit codes: True when the rest is to be stopped now."""
        for name, code in codes.items():
            if code is not None and name not in self.ended:
                self.ended[name] = code
        plant = codes[PLANT_NODE]
        if plant is None:
            peers = [n for n in (LOGGER_NODE, TRIGGER_NODE) if n in self.ended]
            if not peers:
                return False
            if any(self.ended[n] == 2 for n in peers):
                return True  # refused to start: its error line says why
            if any(_stopped_by_signal(self.plant_out, n) for n in peers):
                return True  # SIGINT/SIGTERM to a node mid-run: the run is over now
            # a trigger or logger normally ends after the plant's last sample, while the
            # plant still lingers (end_linger, acknowledgements); if the plant does not
            # end soon, the node ended mid-run; a lost trigger in lockstep makes the plant
            # fault after its status_timeout (its FAULT sample reaches the bag)
            self.peer_end = self.peer_end or now
            bound = self.linger + 3.0
            if self.lockstep and TRIGGER_NODE in peers:
                bound = max(bound, self.status_timeout + TRIGGER_LOSS_GRACE_S)
            return now - self.peer_end > bound
        if self.plant_end is None:
            self.plant_end = now
            if plant == 0 and self.expected is not None and self.plant_out is not None:
                result = _parse_result(self.plant_out.read_text(errors="replace")) or {}
                if result.get("fault") is None and result.get("samples_published") != (
                    self.expected
                ):
                    return True  # stopped short (SIGTERM): nothing more will come
        if plant not in (0, 3):
            return True  # killed, or an error: stop the others now
        if any(c not in (None, 0) for n, c in codes.items() if n != PLANT_NODE):
            if plant == 3 and codes.get(LOGGER_NODE) is None:
                # the plant faulted on the node it lost (a trigger in lockstep): its FAULT
                # sample may still be behind a backlog on the way to the logger, which
                # closes the bag by itself once it has recorded it
                return now - self.plant_end > END_GRACE_S
            return True  # a node failed: stop the rest
        return plant == 2 or now - self.plant_end > END_GRACE_S


def _launch_processes(plan: LaunchPlan) -> LaunchResult:
    env = dict(os.environ)
    env.update(plan.environment())
    env["PYTHONUNBUFFERED"] = "1"
    config = plan.validate()
    settings = config.plant
    from psmeid_ros.ros.fastdds import clean_stale_segments

    clean_stale_segments()  # what killed participants (of any earlier run) left in /dev/shm
    own_dir = plan.log_dir is None
    log_dir = Path(tempfile.mkdtemp(prefix="psmeid-run-")) if own_dir else Path(str(plan.log_dir))
    log_dir.mkdir(parents=True, exist_ok=True)
    run_params = config.write_param_file(log_dir / RUN_PARAMS_FILE)
    watch = _Watch(
        settings.mode == "lockstep",
        settings.status_timeout,
        settings.end_linger,
        plan.expected_samples,
        log_dir / f"{PLANT_NODE}.out",
    )
    procs: dict[str, subprocess.Popen[bytes]] = {}
    files = []
    stop = _Stop()
    previous = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    t0 = time.monotonic()
    timed_out = False
    follow = _follow_parent()
    tap = None
    try:
        tap = _middleware_tap(plan)
        for name, module in NODE_MODULES.items():
            out = (log_dir / f"{name}.out").open("wb")
            err = (log_dir / f"{name}.err").open("wb")
            files += [out, err]
            procs[name] = subprocess.Popen(
                [sys.executable, "-m", module, *plan.node_args(name, run_params)],
                stdin=subprocess.DEVNULL,
                stdout=out,
                stderr=err,
                env=env,
                preexec_fn=follow,  # noqa: PLW1509  (the launcher starts no threads)
            )
            if stop.signum is not None:
                break
        while stop.signum is None:
            codes = {n: p.poll() for n, p in procs.items()}
            now = time.monotonic()
            if all(c is not None for c in codes.values()) or watch.should_stop(codes, now):
                break
            if now - t0 > plan.timeout_s:
                timed_out = True
                break
            time.sleep(0.02)
    finally:
        grace = INTERRUPT_GRACE_S if stop.signum is not None else STOP_GRACE_S
        killed, cut = _stop_all(procs, grace, log_dir)
        if tap is not None:
            tap.close(drain=stop.signum is None)
        for s, handler in previous.items():
            signal.signal(s, handler)
        for f in files:
            f.close()
    wall = time.monotonic() - t0
    if any(p.returncode is not None and p.returncode < 0 for p in procs.values()):
        # a node killed by a signal (SIGKILL) left its /dev/shm segments: the launcher
        # outlives it and removes them (unlocked ones only; younger than
        # KILLED_SEGMENT_AGE_S: a participant starting now, left to the next start)
        clean_stale_segments(min_age_s=KILLED_SEGMENT_AGE_S)
    logger = procs.get(LOGGER_NODE)
    if logger is not None and logger.returncode is not None and logger.returncode < 0:
        seal_killed_bag(plan.bag)
    logs = {n: (log_dir / f"{n}.err").read_text(errors="replace") for n in procs}
    plant = _parse_result((log_dir / f"{PLANT_NODE}.out").read_text(errors="replace"))
    if own_dir:
        for p in log_dir.iterdir():
            p.unlink()
        log_dir.rmdir()
    return LaunchResult(
        bag=plan.bag,
        exit_codes={n: cut.get(n, int(p.returncode)) for n, p in procs.items()},
        plant=plant,
        wall_time_s=wall,
        logs=logs,
        killed=killed,
        teardown_cut=sorted(cut),
        interrupted=stop.signum is not None,
        timed_out=timed_out,
        ended=dict(watch.ended),
    )


def _middleware_tap(plan: LaunchPlan) -> Any:
    """The live view's reader through the middleware (None without ``--foxglove``)."""
    if plan.live is None:
        return None
    from psmeid_ros.ros.live_tap import MiddlewareTap

    return MiddlewareTap(
        plan.live,
        domain_id=plan.domain_id,
        remaps=plan.remaps,
        args=["--ros-args", *enclave_args(plan.enclave)],
    )


@contextlib.contextmanager
def environ(values: Mapping[str, str]) -> Iterator[None]:
    """Set these environment variables (e.g. ``ROS_DOMAIN_ID``) for the block, then put
    back what was there."""
    saved = {k: os.environ.get(k) for k in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _launch_in_process(plan: LaunchPlan) -> LaunchResult:
    t0 = time.monotonic()
    with environ(plan.environment()):
        from psmeid_ros.ros.composed import run_suite

        outcome = run_suite(
            {n: plan.node_args(n) for n in NODE_MODULES},
            config=plan.validate(),
            domain_id=plan.domain_id,
            log_level=plan.log_level,
            log_args=plan.log_levels,
            watch=plan.watch,
            intra_process=plan.intra_process,
            deadline=t0 + plan.timeout_s,
            live=plan.live,
            remaps=plan.remaps,
            enclave=plan.enclave,
        )
    code = outcome.spin.code
    # a trigger's or logger's fault, as a node process would have printed it (its one
    # line), unless the plant's own fault is the run's line
    failed = {} if (outcome.plant or {}).get("fault") else outcome.faults
    return LaunchResult(
        bag=plan.bag,
        exit_codes=dict.fromkeys(NODE_MODULES, code),
        plant=outcome.plant,
        wall_time_s=time.monotonic() - t0,
        logs={name: f"{name}: fault: {fault}" for name, (_, fault) in failed.items()},
        interrupted=outcome.spin.signum is not None,
        timed_out=outcome.spin.timed_out,
        ended={name: c for name, (c, _) in failed.items()},
        in_process=True,
    )


def seal_killed_bag(bag: Path) -> bool:
    """Close in place the bag of a logger process killed by a signal (it could not close
    the bag itself): its complete chunks and records kept, summary and metadata.yaml
    written (:func:`psmeid_ros.bag.seal.seal_bag`). A bag that is closed already, was
    never begun, or is damaged elsewhere than at its end is left as it is (the run's line
    then says what it holds, or that it needs ``psmeid bag repair``).

    Returns:
        whether the bag was sealed.
    """
    from psmeid_ros.bag.seal import seal_bag

    try:
        seal_bag(bag)
    except (PsmeidError, OSError):
        return False
    return True


def launch(plan: LaunchPlan) -> LaunchResult:
    """Run the suite once as planned (blocking).

    Raises:
        ParameterError: a bad node key (checked before anything starts).
        PsmeidError: a node refused to start (its error line).
    """
    plan.validate()
    existed = plan.bag.exists()
    try:
        result = _launch_in_process(plan) if plan.in_process else _launch_processes(plan)
    except PsmeidError:
        if not existed:
            _remove_empty_bag(plan.bag)
        raise
    errors = result.error_lines()
    refused = any(code == 2 for code in result.exit_codes.values())
    if (errors or refused) and not result.interrupted:
        if not existed:
            _remove_empty_bag(plan.bag)
        raise PsmeidError(errors[0] if errors else "a node refused to start (exit status 2)")
    return result


def _remove_empty_bag(path: Path) -> None:
    """Remove a bag this run created but never wrote a message to."""
    meta = path / "metadata.yaml"
    if not meta.is_file():
        return
    import yaml

    try:
        info = yaml.safe_load(meta.read_text(encoding="utf-8"))["rosbag2_bagfile_information"]
    except (OSError, yaml.YAMLError, KeyError, TypeError):
        return
    files = list(path.iterdir())
    if info.get("message_count") == 0 and all(
        f.name == "metadata.yaml" or f.suffix == ".mcap" for f in files
    ):
        for f in files:
            f.unlink()
        path.rmdir()


@contextlib.contextmanager
def private_domain() -> Iterator[int]:
    """Reserve a ROS_DOMAIN_ID no other process on this host uses, for the block.

    Uses ``rmw_test_fixture_implementation.RMWTestIsolator`` (part of the ROS wheels the
    suite installs), which picks a free domain and holds it until the block ends.
    """
    from rmw_test_fixture_implementation import RMWTestIsolator

    saved = os.environ.get("ROS_DOMAIN_ID")
    try:
        with RMWTestIsolator():
            yield int(os.environ["ROS_DOMAIN_ID"])
    finally:
        if saved is None:
            os.environ.pop("ROS_DOMAIN_ID", None)
        else:
            os.environ["ROS_DOMAIN_ID"] = saved


def command_lines(plan: LaunchPlan, run_params: Path | None = None) -> Sequence[str]:
    """The shell command of each node process (for documentation and ``--dry-run``);
    ``run_params``: where the run's parameter file is (or would be) written."""
    import shlex

    env = " ".join(f"{k}={v}" for k, v in plan.environment().items())
    if plan.in_process:
        return [
            f"(in-process) {n}: " + " ".join(shlex.quote(a) for a in plan.node_args(n))
            for n in NODE_MODULES
        ]
    return [
        f"{env} {shlex.quote(sys.executable)} -m {m} "
        + " ".join(shlex.quote(a) for a in plan.node_args(n, run_params))
        for n, m in NODE_MODULES.items()
    ]
