"""The three nodes in one process on one executor (``psmeid run --in-process``).

Same nodes, same parameters (each takes its part of the run's
:class:`~psmeid_ros.params.run_config.RunConfig`, or parses its own ``--ros-args`` list
when none is given), one rclpy context and one ``EventsExecutor``: no inter-process hops,
the fastest way to run the suite. With
``intra_process`` (the default) the nodes hand their messages to each other on a
:class:`~psmeid_ros.ros.intra.LocalBus`, in the publishing thread, and use the middleware
only for readers outside the process: the trigger decides on a batch, and its release
command reaches the plant's actuator, before the plant integrates the next batch.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from psmeid_ros.params.run_config import RunConfig
from psmeid_ros.params.table import LOGGER_NODE, PLANT_NODE, TRIGGER_NODE
from psmeid_ros.ros.identity import enclave_args
from psmeid_ros.ros.intra import LocalBus
from psmeid_ros.ros.logger_node import LoggerNode
from psmeid_ros.ros.plant_node import PlantNode
from psmeid_ros.ros.spin import SpinResult, SuiteNode, run_nodes
from psmeid_ros.ros.trigger_node import TriggerNode

__all__ = ["SuiteOutcome", "run_suite"]


@dataclass
class SuiteOutcome:
    """How an in-process run ended.

    Attributes:
        spin: exit code and stopping signal.
        plant: the plant's end-of-run report (None: the plant never started).
        logger_topics: messages recorded per topic.
        faults: trigger or logger -> (its exit code, its fault) for a node that failed
            (its fault is not printed: the launcher's one line carries it).
    """

    spin: SpinResult
    plant: dict[str, Any] | None = None
    logger_topics: dict[str, int] = field(default_factory=dict)
    faults: dict[str, tuple[int, str]] = field(default_factory=dict)


def run_suite(
    node_args: Mapping[str, Sequence[str]],
    *,
    config: RunConfig | None = None,
    domain_id: int | None = None,
    executor: str = "events",
    log_level: str | None = None,
    log_args: Sequence[str] = (),
    intra_process: bool = True,
    watch: Callable[[Any], None] | None = None,
    deadline: float | None = None,
    live: Callable[[str, bytes], None] | None = None,
    remaps: Sequence[str] = (),
    enclave: str | None = None,
) -> SuiteOutcome:
    """Run logger, trigger and plant (created in that order) until the run is over.

    Args:
        node_args: node name -> its ROS arguments (``--ros-args ...``).
        config: the run's configuration, given to every node (then ``node_args`` hold only
            remapping rules); None: each node reads its parameters from its arguments.
        domain_id: ROS domain (default: ``ROS_DOMAIN_ID``).
        executor: ``events`` or ``single``.
        log_level: rclpy log level for the process (None: info).
        log_args: further ``--log-level`` arguments (the user's), after ``log_level``.
        watch: called with the plant node once it is created (progress lines).
        intra_process: the nodes' messages to each other on a LocalBus (False: through
            the middleware, as between processes).
        deadline: stop the run at this :func:`time.monotonic` time (``--timeout``).
        live: the live view's ``offer`` (``--foxglove``): on the bus, a local reader of each
            topic after the nodes' own; else a reader through the middleware
            (:mod:`psmeid_ros.ros.live_tap`), with the run's ``remaps``.
        enclave: the run's enclave (:mod:`psmeid_ros.ros.identity`; None: rcl's ``/``),
            for the nodes' context and the live view's tap.

    Raises:
        PsmeidError: a node refused to start (bad parameter, existing bag).
    """
    outcome = SuiteOutcome(SpinResult(0))

    def grab(nodes: Sequence[SuiteNode]) -> None:
        for node in nodes:
            if isinstance(node, PlantNode):
                outcome.plant = node.result()
            elif isinstance(node, LoggerNode):
                outcome.logger_topics = node.writer.topics
            if isinstance(node, LoggerNode | TriggerNode) and node.fault is not None:
                outcome.faults[node.get_name()] = (node.exit_code, node.fault)

    bus = LocalBus() if intra_process else None

    def make(cls: Any, name: str) -> Any:
        args = list(node_args.get(name, ()))

        def create(ctx: Any) -> Any:
            node = cls(context=ctx, cli_args=args, bus=bus, config=config)
            if watch is not None and cls is PlantNode:
                watch(node)
            if live is not None and bus is not None and cls is PlantNode:
                from psmeid_ros.ros.live_tap import tap_bus

                tap_bus(bus, node.resolve_topic_name, live)
            return node

        return create

    factories: list[Any] = [
        make(LoggerNode, LOGGER_NODE),
        make(TriggerNode, TRIGGER_NODE),
        make(PlantNode, PLANT_NODE),
    ]
    process_args = _log_args(log_level, log_args, enclave)
    tap = None
    if live is not None and bus is None:
        from psmeid_ros.ros.live_tap import MiddlewareTap

        tap = MiddlewareTap(live, domain_id=domain_id, remaps=remaps, args=process_args)
    try:
        outcome.spin = run_nodes(
            factories,
            args=process_args,
            domain_id=domain_id,
            executor=executor,
            on_nodes=grab,
            raise_errors=True,
            deadline=deadline,
        )
    finally:
        if bus is not None:
            bus.close()
        if tap is not None:
            tap.close(drain=outcome.spin.signum is None)
    return outcome


def _log_args(log_level: str | None, more: Sequence[str], enclave: str | None = None) -> list[str]:
    """The process's ``--ros-args``: for rcl's logging the launcher's level, then the
    user's ``--log-level`` arguments (rcl applies them in order); the run's enclave."""
    args = ["--log-level", log_level] if log_level else []
    args += list(more)
    if enclave is not None:
        args += enclave_args(enclave)
    return ["--ros-args", *args] if args else []
