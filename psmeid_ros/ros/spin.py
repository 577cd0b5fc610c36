"""Running suite nodes: parameters as plain values, signals, one executor, clean exit.

Every node of the suite exposes ``done`` (its part of the run is over), ``exit_code`` and
``shutdown()`` (idempotent; the logger closes its bag there). :func:`run_nodes` spins
one executor over one or several of them (with the suite's Fast DDS profile,
:mod:`psmeid_ros.ros.fastdds`) until all are done or SIGINT/SIGTERM arrives,
then shuts each down and destroys it, so that a process ends within a spin timeout of a
signal (rclpy's own signal handlers are not installed: they shut the context down under
running callbacks; Python handlers set a flag that the spin loop checks every
``SPIN_TIMEOUT_S``).

:class:`RunNode` is the base of the nodes whose run is a pure runtime object (plant,
trigger): their ``done``, ``exit_code`` and ``fault`` are the runtime's, and
:func:`report_fault` puts a node's fault where the run reports it.

Exit codes: 0 done or stopped by a signal, 1 unexpected error, 2 bad parameter or
unusable input, 3 run fault (peers missing, trigger silent).
"""

from __future__ import annotations

import contextlib
import signal
import sys
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from types import FrameType
from typing import Any, Protocol

import rclpy
from rclpy.clock import Clock as RosClock
from rclpy.clock_type import ClockType
from rclpy.context import Context
from rclpy.executors import Executor, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.subscription import Subscription
from rclpy.task import Future

from psmeid_ros.errors import PsmeidError
from psmeid_ros.params.run_config import RunConfig
from psmeid_ros.ros.fastdds import use_suite_profiles
from psmeid_ros.ros.identity import REFUSAL_LINGER_S, bind, found_another_run, mark_ended
from psmeid_ros.ros.launch import DONE_PREFIX, STOPPED_PREFIX
from psmeid_ros.ros.params import received_parameters
from psmeid_ros.rt import apply_realtime
from psmeid_ros.runtime.ending import EXIT_ERROR, EXIT_FAULT, EXIT_OK, EXIT_USAGE, exit_process

__all__ = [
    "EXIT_ERROR",
    "EXIT_FAULT",
    "EXIT_OK",
    "EXIT_USAGE",
    "SPIN_TIMEOUT_S",
    "ConfiguredNode",
    "RunNode",
    "RunState",
    "SpinResult",
    "SuiteNode",
    "exit_process",
    "main_for",
    "report_fault",
    "run_nodes",
    "take_pending",
    "take_raw",
]

#: Longest the spin loop blocks before it looks at the stop flag, s.
SPIN_TIMEOUT_S = 0.05


#: Parameters rclpy declares by itself; not the suite's.
class SuiteNode(Protocol):
    """What :func:`run_nodes` needs from a node."""

    done: bool
    exit_code: int

    def shutdown(self) -> None: ...

    def destroy_node(self) -> None: ...


class RunState(Protocol):
    """The part of a node's pure runtime that says how its run stands."""

    done: bool
    exit_code: int

    @property
    def fault(self) -> str | None: ...


def report_fault(node: Node, reason: str, in_launcher: bool) -> None:
    """A node's fault, said once where the run reports it.

    In the launcher's process (``psmeid run --in-process``) the launcher's one line
    carries it (the run's outcome holds each node's fault): the node logs it at info
    (``--verbose``). A node process logs it as an error and prints
    ``<node>: fault: <reason>`` on stderr, the line the launcher reads from its log.
    """
    if in_launcher:
        node.get_logger().info(f"fault: {reason}")
        return
    node.get_logger().error(f"fault: {reason}")
    print(f"{node.get_name()}: fault: {reason}", file=sys.stderr, flush=True)


class RealtimeSettings(Protocol):
    """A node's real-time settings (every node's Settings has them)."""

    @property
    def cpu_affinity(self) -> int: ...

    @property
    def thread_priority(self) -> int: ...

    @property
    def lock_memory(self) -> bool: ...


class ConfiguredNode(Node):
    """A suite node configured once: by its ROS parameters in a node process of its own
    (rcl's ``--params-file`` / ``-p``, declared from the overrides), or by the run's
    :class:`~psmeid_ros.params.run_config.RunConfig` in the launcher's process (``psmeid
    run --in-process``; its parameters are then not read again).

    Attributes:
        in_launcher: handed the run's configuration (the launcher's one line says a fault).
        param_source: what the node's parameter errors name as their source.
    """

    def __init__(
        self,
        name: str,
        *,
        context: Context | None,
        cli_args: Sequence[str] | None,
        config: RunConfig | None,
    ) -> None:
        super().__init__(
            name,
            context=context,
            cli_args=list(cli_args) if cli_args is not None else None,
            automatically_declare_parameters_from_overrides=config is None,
        )
        #: wall-clock timers (the node clock is sim time)
        self._steady = RosClock(clock_type=ClockType.STEADY_TIME)
        self._suite_name = name  # (the table's name; a remapped node keeps its section)
        self.in_launcher = config is not None
        self.param_source = f"ROS parameters of {name}"

    def given_parameters(
        self, config: RunConfig | None, keep: tuple[str, ...] = ()
    ) -> dict[str, Any]:
        """The node's parameters as given: what rcl gave it (rclpy's own left out unless
        named in ``keep``), or its part of the run's configuration."""
        if config is None:
            return received_parameters(self, keep=keep)
        return dict(config.nodes[self._suite_name].values)

    def apply_realtime_settings(self, settings: RealtimeSettings) -> list[str]:
        """Apply the node's real-time settings to its process
        (:func:`psmeid_ros.rt.apply_realtime`) and log what was done; returns those lines."""
        lines = apply_realtime(
            settings.cpu_affinity, settings.thread_priority, settings.lock_memory
        )
        for line in lines:
            self.get_logger().info(line)
        return lines


class RunNode(ConfiguredNode):
    """A suite node whose run is a pure runtime object (``self.runtime``): ``done``,
    ``exit_code`` and ``fault`` are the runtime's, and its fault line goes through
    :func:`report_fault` (the runtime's ``fault`` port is :meth:`_fault_line`).

    A subclass sets ``runtime`` in its ``__init__``.
    """

    runtime: RunState

    @property
    def done(self) -> bool:
        """The node may go (its part of the run is over and acknowledged, or a fault)."""
        return self.runtime.done

    @done.setter
    def done(self, value: bool) -> None:
        self.runtime.done = value

    @property
    def exit_code(self) -> int:
        """The process's exit code (EXIT_FAULT after a fault)."""
        return self.runtime.exit_code

    @exit_code.setter
    def exit_code(self, value: int) -> None:
        self.runtime.exit_code = value

    @property
    def fault(self) -> str | None:
        """Why the run failed (None: it did not)."""
        return self.runtime.fault

    def _fault_line(self, reason: str) -> None:
        report_fault(self, reason, self.in_launcher)


@dataclass(frozen=True)
class SpinResult:
    """How :func:`run_nodes` ended.

    Attributes:
        code: exit code (the largest of the nodes' and the runner's).
        signum: the signal that stopped the run (None: the nodes finished).
        timed_out: stopped at the ``deadline`` of :func:`run_nodes`.
    """

    code: int
    signum: int | None = None
    timed_out: bool = False


class _StopFlag:
    """SIGINT/SIGTERM handler: remembers the signal and ends the current spin."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self.future: Future[None] = Future()

    def __call__(self, signum: int, frame: FrameType | None) -> None:
        self.signum = signum
        if not self.future.done():
            self.future.set_result(None)


def take_pending(sub: Subscription[Any], handle: Callable[[Any], None], limit: int) -> int:
    """Hand what already waits in ``sub``'s queue to ``handle`` (taken without waiting).

    A safety net under the executor: with rclpy's EventsExecutor a subscription can get
    no callback for a while (the logger's status topic for the first ~1,000 samples of a
    run, the samples at the start of a busy one) while its messages queue up. The nodes
    call this from their timers; a message taken here is not taken again (the executor's
    take then finds nothing), and the order is the queue's.

    Args:
        sub: the subscription (raw or not: as created).
        handle: its message callback.
        limit: most messages to take in this call (the queue depth: a publisher still
            running cannot keep the caller here).

    Returns:
        how many messages were handed over.
    """
    taken = 0
    while taken < limit:
        with sub.handle:
            got = sub.handle.take_message(sub.msg_type, sub.raw)
        if got is None:
            break
        handle(got[0])
        taken += 1
    return taken


def take_raw(sub: Subscription[Any], limit: int) -> list[bytes]:
    """The serialized messages already waiting in raw subscription ``sub``'s queue, in
    order (taken without waiting; at most ``limit``): a bag writer's batch.

    Raises:
        ValueError: ``sub`` was not created with ``raw=True``.
    """
    if not sub.raw:
        raise ValueError(f"subscription of {sub.topic_name} is not raw")
    out: list[bytes] = []
    handle = sub.handle
    take = handle.take_message
    msg_type = sub.msg_type
    with handle:
        while len(out) < limit:
            got = take(msg_type, True)
            if got is None:
                break
            out.append(got[0])
    return out


def make_executor(context: Context, kind: str = "events") -> Executor:
    """``events`` (rclpy.experimental.EventsExecutor) or ``single`` (SingleThreadedExecutor)."""
    if kind == "events":
        from rclpy.experimental.events_executor import EventsExecutor

        return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def run_nodes(
    factories: Sequence[Callable[[Context], SuiteNode]],
    *,
    args: Sequence[str] | None = None,
    domain_id: int | None = None,
    executor: str = "events",
    on_nodes: Callable[[Sequence[SuiteNode]], None] | None = None,
    prog: str = "psmeid",
    raise_errors: bool = False,
    deadline: float | None = None,
    on_result: Callable[[SpinResult], None] | None = None,
) -> SpinResult:
    """Create the nodes on one context and executor, spin until done, shut down.

    Args:
        factories: each builds one node on the given context (may raise PsmeidError).
        args: process-wide ROS arguments for ``rclpy.init`` (e.g. ``sys.argv``).
        domain_id: ROS domain (default: ``ROS_DOMAIN_ID``).
        executor: ``events`` or ``single``.
        on_nodes: called with the nodes after the run, before they are destroyed.
        prog: name for error lines.
        raise_errors: re-raise a PsmeidError from a factory instead of printing it.
        deadline: stop the nodes at this :func:`time.monotonic` time (``psmeid run
            --timeout``; then ``timed_out``).
        on_result: called with the result once the run's work is done (the nodes shut
            down, ``on_nodes`` called, the executor shut down), before the nodes and the
            context are destroyed.

    Returns:
        the exit code (the largest of the nodes') and the stopping signal, if any.
    """
    use_suite_profiles()  # before this process's first participant (rclpy.init + nodes)
    stop = _StopFlag()
    previous = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    context = Context()
    nodes: list[SuiteNode] = []
    code = EXIT_OK
    timed_out = False
    try:
        try:
            rclpy.init(
                args=list(args) if args is not None else None,
                context=context,
                domain_id=domain_id,
                signal_handler_options=SignalHandlerOptions.NO,
            )
        except Exception as exc:  # rcl's argument / parameter-file errors
            print(f"{prog}: error: cannot start ROS: {_first_line(exc)}", file=sys.stderr)
            return SpinResult(EXIT_USAGE)
        bind(context, args)  # the run's identity: its enclave (psmeid_ros.ros.identity)
        try:
            nodes.extend(factory(context) for factory in factories)
        except PsmeidError as exc:
            if raise_errors:
                raise
            print(f"{prog}: error: {exc}", file=sys.stderr)
            return SpinResult(EXIT_USAGE)
        ex = make_executor(context, executor)
        for node in nodes:
            ex.add_node(node)  # type: ignore[arg-type]

        # spin in slices of SPIN_TIMEOUT_S (the executor runs many callbacks per call);
        # a signal completes the future, the nodes' ``done`` flags are checked in between
        # and by a steady timer (a busy executor is never idle long enough to time out)
        def over() -> bool:
            return deadline is not None and time.monotonic() >= deadline

        def finished() -> bool:
            # all done, or one ended with a fault: in one process the others cannot see
            # it go (no publisher count drops, no process ends), the run is over
            return all(n.done for n in nodes) or any(n.done and n.exit_code for n in nodes)

        def check_done() -> None:
            if (finished() or over()) and not stop.future.done():
                stop.future.set_result(None)

        steady = RosClock(clock_type=ClockType.STEADY_TIME)
        host = next((n for n in nodes if isinstance(n, Node)), None)
        watch = host.create_timer(SPIN_TIMEOUT_S / 2, check_done, clock=steady) if host else None
        try:
            spin = ex.spin_until_future_complete
            while stop.signum is None and not finished():
                if over():
                    timed_out = True
                    break
                spin(stop.future, timeout_sec=SPIN_TIMEOUT_S)
        except PsmeidError as exc:
            print(f"{prog}: error: {exc}", file=sys.stderr)
            code = EXIT_USAGE
        except Exception:
            traceback.print_exc()
            code = EXIT_ERROR
        finally:
            if watch is not None:
                watch.cancel()
            if any(found_another_run(getattr(n, "fault", None)) for n in nodes):
                _linger(stop)  # so that the other run sees this one (identity.py)
            for node in nodes:
                try:
                    node.shutdown()
                except Exception:
                    traceback.print_exc()
                    code = max(code, EXIT_ERROR)
            if on_nodes is not None:
                on_nodes(nodes)
            ex.shutdown(timeout_sec=1.0)
        result = SpinResult(max([code, *(n.exit_code for n in nodes)]), stop.signum, timed_out)
        if on_result is not None:
            on_result(result)
        return result
    finally:
        for node in nodes:
            with contextlib.suppress(Exception):  # already gone with the context
                node.destroy_node()
        if context.ok():
            rclpy.shutdown(context=context)
        mark_ended(context)  # a later run in this process: its nodes are no other run
        for s, handler in previous.items():
            signal.signal(s, handler)


def _linger(stop: _StopFlag) -> None:
    """Keep the nodes on the graph :data:`~psmeid_ros.ros.identity.REFUSAL_LINGER_S`
    more (a signal ends it)."""
    end = time.monotonic() + REFUSAL_LINGER_S
    while stop.signum is None and time.monotonic() < end:
        time.sleep(0.01)


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


def main_for(
    factory: Callable[[Context], SuiteNode],
    prog: str,
    argv: Sequence[str] | None = None,
    on_nodes: Callable[[Sequence[SuiteNode]], None] | None = None,
) -> int:
    """``main()`` of a one-node process: ``python -m psmeid_ros.ros.<node> --ros-args ...``.

    Once the node's work is done (its ``shutdown()`` run: the bag closed, the last lines
    logged), and before the middleware's teardown, stdout says so for the launcher:
    :data:`~psmeid_ros.ros.launch.STOPPED_PREFIX` after a signal, then
    :data:`~psmeid_ros.ros.launch.DONE_PREFIX` with the exit code. Destroying the
    endpoints can block inside Fast DDS (holding the interpreter) for a peer that was
    killed: up to 2 s here under load; the launcher then knows that nothing was lost.
    """
    args = list(sys.argv if argv is None else argv)
    told: list[SpinResult] = []

    def tell(result: SpinResult) -> None:
        if result.signum is not None:  # for the launcher: stopped, not ended by the run
            print(f"{STOPPED_PREFIX}{result.signum}", flush=True)
        print(f"{DONE_PREFIX}{result.code}", flush=True)
        told.append(result)

    try:
        result = run_nodes([factory], args=args, on_nodes=on_nodes, prog=prog, on_result=tell)
    except KeyboardInterrupt:
        result = SpinResult(EXIT_OK, int(signal.SIGINT))
    if result.signum is not None and not told:
        print(f"{STOPPED_PREFIX}{result.signum}", flush=True)
    return result.code
