"""The logger node ``psmeid_logger``: records the suite's topics into a rosbag2 bag.

Every topic is subscribed raw (CDR bytes, never decoded) and written untouched through
:class:`~psmeid_ros.bag.writer.BagWriter`; the log time of each message is its own leading
sim-time stamp (header stamp, or the ``/clock`` value). The recording subscriptions are
polled, not dispatched: a steady timer takes what waits in their queues every
``POLL_PERIOD_S`` (at most one queue depth per topic per poll), in queue order, and
writes each batch at once. A bag writer has no use for a callback per message: the
executor's event and callback per message are saved (about 10 % of the node's CPU per
message in the flood benchmark, issue 6), and a subscription the EventsExecutor leaves
without callbacks for a while (seen in session 2) cannot hold messages back. The
subscriptions' queues (``record_depth``) hold what arrives between two polls. A topic's
channel is created at its first message with the QoS its publishers offer (from the ROS
graph). The physics parameters the node receives (``/**``) are stored in
``metadata.yaml``'s custom_data (``psmeid.params``, JSON), so a bag describes its own run.

The bag is closed — summary, CRCs, ``metadata.yaml`` — when the plant's last sample
(STATE_FINISHED or STATE_FAULT) has been recorded and the trigger's status for it has
arrived (or nothing arrived for ``DRAIN_IDLE_S``), on SIGINT/SIGTERM, on any error, and
when nothing has arrived for ``idle_timeout`` s of wall time once recording has begun (the
plant is gone: one ``psmeid_logger: fault: ...`` line, exit status 3). An open chunk is
flushed every ``FLUSH_INTERVAL_S`` of wall time. An existing bag is only replaced with
``overwrite: true``.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from functools import partial
from typing import Any

from psmeid_msgs.msg import PlantSample, PlantSampleBatch, ReleaseCommand, TriggerStatus
from rclpy.clock import Clock as RosClock
from rclpy.clock_type import ClockType
from rclpy.context import Context
from rclpy.node import Node
from rclpy.subscription import Subscription
from rosgraph_msgs.msg import Clock

from psmeid_ros.bag.cdr import (
    PlantBatch,
    header_u64,
    plant_sample_index_state,
    plant_sample_state,
    stamp_ns,
    unbatch_plant_batch,
    unpack_plant_batch,
)
from psmeid_ros.bag.writer import BagWriter
from psmeid_ros.bag.writer_process import WriterProcess
from psmeid_ros.errors import BagError
from psmeid_ros.integrity import PublisherWatch
from psmeid_ros.interfaces.topics import (
    LOGGER_SAMPLE,
    SAMPLE,
    SAMPLES,
    STATUS,
    TopicSpec,
    topic_spec,
)
from psmeid_ros.params.nodes import LoggerSettings
from psmeid_ros.params.physics import PlantParams
from psmeid_ros.params.run_config import RunConfig
from psmeid_ros.params.sources import split_physics
from psmeid_ros.params.table import LOGGER_NODE
from psmeid_ros.ros.intra import LocalBus
from psmeid_ros.ros.params import declare_node_parameters, received_parameters
from psmeid_ros.ros.qos import bag_qos, recorder_qos
from psmeid_ros.ros.spin import (
    EXIT_ERROR,
    EXIT_FAULT,
    EXIT_OK,
    main_for,
    take_raw,
)
from psmeid_ros.rt import apply_realtime

__all__ = ["DRAIN_IDLE_S", "DRAIN_MAX_S", "FLUSH_INTERVAL_S", "POLL_PERIOD_S", "LoggerNode", "main"]

#: The recording subscriptions' queues are taken this often, s (steady clock).
POLL_PERIOD_S = 0.005
#: Housekeeping (end of run, idle timeout, chunk flush) this often, s (steady clock).
HOUSEKEEPING_S = 0.05

#: After the end sample: close once nothing arrived for this long, s (wall).
DRAIN_IDLE_S = 0.3
#: After the end sample: close at the latest after this long, s (wall).
DRAIN_MAX_S = 10.0
_RUNNING = PlantSample.STATE_RUNNING
#: plant_state values that end a run (an episode start, STATE_EPISODE, does not)
_END_STATES = (PlantSample.STATE_FINISHED, PlantSample.STATE_FAULT)
#: Close the open chunk at least this often, s (wall).
FLUSH_INTERVAL_S = 1.0
#: An idle_timeout must hold this much longer before the node acts on it, s (wall).
CONFIRM_S = 0.1

_TYPES: dict[str, Any] = {
    "psmeid_msgs/msg/PlantSample": PlantSample,
    "psmeid_msgs/msg/PlantSampleBatch": PlantSampleBatch,
    "psmeid_msgs/msg/ReleaseCommand": ReleaseCommand,
    "psmeid_msgs/msg/TriggerStatus": TriggerStatus,
    "rosgraph_msgs/msg/Clock": Clock,
}


class LoggerNode(Node):
    """Records raw messages into one bag and closes it at the end of the run.

    Args:
        context: rclpy context (default: the global one).
        cli_args: this node's ROS arguments (``-p bag_path:=...`` at least).
        config: the run's configuration (then the arguments' parameters are not read).

    Raises:
        ParameterError: bad logger/physics parameters.
        BagError: the bag exists (without ``overwrite``) or cannot be created.
    """

    def __init__(
        self,
        *,
        context: Context | None = None,
        cli_args: Sequence[str] | None = None,
        bus: LocalBus | None = None,
        config: RunConfig | None = None,
    ):
        super().__init__(
            LOGGER_NODE,
            context=context,
            cli_args=list(cli_args) if cli_args is not None else None,
            automatically_declare_parameters_from_overrides=config is None,
        )
        self._steady = RosClock(clock_type=ClockType.STEADY_TIME)
        source = f"ROS parameters of {LOGGER_NODE}"
        if config is None:
            given = received_parameters(self)
            physics, own = split_physics(given, LOGGER_NODE, source)
            self.settings = LoggerSettings.from_mapping(own, source)
        else:  # the run's configuration, validated once
            given = dict(config.nodes[LOGGER_NODE].values)
            physics, _ = split_physics(given, LOGGER_NODE, source)
            self.settings = config.logger
        for line in apply_realtime(
            self.settings.cpu_affinity, self.settings.thread_priority, self.settings.lock_memory
        ):
            self.get_logger().info(line)
        custom: dict[str, str] = {}
        if physics:
            params = PlantParams.from_mapping(physics, source=source, check_stability=False)
            custom["psmeid.params"] = json.dumps(params.as_mapping(), sort_keys=True)
        declare_node_parameters(
            self, LOGGER_NODE, given, physics=bool(physics), on_change=self._on_parameters
        )
        writer = self.settings.bag_writer
        if writer == "auto":
            writer = "process" if bus is not None else "node"
        #: the bag's writer: this node's (BagWriter) or a child process's (WriterProcess,
        #: where the node shares an interpreter with the plant's pacing thread)
        self.writer: BagWriter | WriterProcess = (
            WriterProcess if writer == "process" else BagWriter
        )(
            self.settings.bag_path,
            chunk_size=self.settings.chunk_size,
            overwrite=self.settings.overwrite,
            custom_data=custom,
        )
        self.done = False
        self._closing = False
        self.exit_code = EXIT_OK
        self.fault: str | None = None
        self.end_sample: int | None = None
        self.end_state: int | None = None
        self._end_since = 0.0
        self._last_rx = time.monotonic()
        self._last_flush = time.monotonic()
        self._dirty = False
        self._idle_since: float | None = None
        self._status_max = -1
        self._subs: list[tuple[TopicSpec, Subscription[Any]]] = []
        #: suite topic -> its resolved name (remapping, namespace): what the bag records,
        #: as ``ros2 bag record`` does
        self.resolved: dict[str, str] = {}
        #: intra-process delivery (one process; see psmeid_ros.ros.intra): a message
        #: on the bus goes into an inbox in the publisher's thread (an append), and the
        #: poll timer records the inboxes as it records the subscriptions' queues, so
        #: the writer is only ever used from this node's own timers
        self._bus = bus
        self._inlock = threading.Lock()
        #: bus: per topic, the messages and (a sample batch) the publisher's decoded form
        self._inbox: dict[str, list[tuple[bytes, PlantBatch | None]]] = {}
        self._inbox_closed = False
        self._bus_specs: list[TopicSpec] = []
        self._offers_cache: dict[str, list[Any]] = {}
        for name in self.settings.topics:
            spec = topic_spec(name)
            assert spec is not None  # LoggerSettings accepts suite topics only
            if bus is not None:
                topic = self.resolve_topic_name(spec.name)
                self.resolved[spec.name] = topic
                self._inbox[spec.name] = []
                self._bus_specs.append(spec)
                bus.subscribe(topic, partial(self._on_bus, spec.name))
                continue
            sub = self.create_subscription(
                _TYPES[spec.msgtype],
                spec.name,
                partial(self._on_raw, spec),
                recorder_qos(spec),
                raw=True,
            )
            self.resolved[spec.name] = sub.topic_name
            self._subs.append((spec, sub))
        # another run or a rogue publisher on this domain: a fault, the bag closed on it
        self._foreign = PublisherWatch({topic: 1 for topic in self.resolved.values()})
        self._poll = self.create_timer(POLL_PERIOD_S, self._on_poll, clock=self._steady)
        self._timer = self.create_timer(HOUSEKEEPING_S, self._on_timer, clock=self._steady)
        away = (
            f" (written by a child process, pid {self.writer.pid})"
            if isinstance(self.writer, WriterProcess)
            else ""
        )
        self.get_logger().info(
            f"recording {', '.join(self.resolved.values())} into {self.writer.path}{away}"
        )

    @property
    def subscriptions(self) -> Iterator[Subscription[Any]]:
        """The subscriptions an executor dispatches: none (the recording ones are polled).

        rclpy's executors find a node's work through this property; the recording
        subscriptions stay in the node (in the ROS graph, destroyed with it) and their
        queues are taken by :meth:`drain` from the poll timer.
        """
        return iter(())

    def _on_parameters(self, changed: dict[str, Any]) -> None:
        """Run-time sets accepted by the declared parameters' check (idle_timeout)."""
        fields = {k: v for k, v in changed.items() if k == "idle_timeout"}
        self.settings = dataclasses.replace(self.settings, **fields)
        self.get_logger().info(f"parameters set: {changed}")

    def _offers(self, name: str) -> list[Any]:
        """The QoS the publishers of ``name`` offer (from the ROS graph; on the bus read
        once for every topic at the first message, so that a first release command does
        not wait for a graph query)."""
        cached = self._offers_cache.get(name)
        if cached is not None:
            return cached
        if self._bus is not None:
            for topic in (*self.resolved.values(), self.resolve_topic_name(SAMPLES.name)):
                self._offers_cache[topic] = [
                    bag_qos(i.qos_profile) for i in self.get_publishers_info_by_topic(topic)
                ]
            return self._offers_cache[name]
        return [bag_qos(i.qos_profile) for i in self.get_publishers_info_by_topic(name)]

    def _register(self, spec: TopicSpec) -> None:
        name = self.resolved[spec.name]
        self.writer.add_topic(name, spec.msgtype, offered_qos_profiles=self._offers(name))

    def _on_raw(self, spec: TopicSpec, data: bytes) -> None:
        """One message handed over by an executor (not the node's path: it polls)."""
        if not self.done:
            self._write(spec, [data])

    def _on_bus(self, name: str, data: bytes) -> None:
        """One message on the intra-process bus (in the publisher's thread): to the inbox,
        with the publisher's decoded batch where it gave one."""
        assert self._bus is not None
        decoded = self._bus.decoded(self.resolved[name], data) if name == SAMPLES.name else None
        with self._inlock:
            if not self._inbox_closed:
                batch = decoded if isinstance(decoded, PlantBatch) else None
                self._inbox[name].append((data, batch))

    def _write(
        self,
        spec: TopicSpec,
        messages: list[bytes],
        decoded: Sequence[PlantBatch | None] = (),
    ) -> None:
        """Record ``messages`` of ``spec`` (in arrival order) and note the end of the run;
        ``decoded``: sample batches as their publisher decoded them (None: decode here)."""
        try:
            name = self.resolved[spec.name]
            if not self.writer.has_topic(name):
                self._register(spec)
            stamps = [stamp_ns(d) for d in messages]
            if spec is SAMPLES:
                self._write_batches(name, messages, stamps, decoded)
            else:
                self.writer.write_batch(name, messages, stamps)
            if spec is SAMPLE:
                if self.end_sample is None:
                    for data in messages:
                        if plant_sample_state(data) in _END_STATES:
                            self.end_sample, self.end_state = plant_sample_index_state(data)
                            self._end_since = time.monotonic()
                            break
            elif spec is STATUS:
                self._status_max = max(self._status_max, *map(header_u64, messages))
        except BagError as exc:
            self.get_logger().error(f"cannot record {self.resolved[spec.name]}: {exc}")
            self.exit_code = EXIT_ERROR
            self.shutdown()
            return
        self._last_rx = time.monotonic()
        self._dirty = True

    def _register_unbatched(self) -> None:
        if not self.writer.has_topic(LOGGER_SAMPLE.name):
            self.writer.add_topic(
                LOGGER_SAMPLE.name,
                LOGGER_SAMPLE.msgtype,
                offered_qos_profiles=self._offers(self.resolve_topic_name(SAMPLES.name)),
            )

    def _write_batches(
        self,
        name: str,
        messages: list[bytes],
        stamps: list[int],
        decoded: Sequence[PlantBatch | None] = (),
    ) -> None:
        """Record ``PlantSampleBatch`` messages, note the end sample, and (``unbatch``)
        write each batch's samples one by one; with a writer process the copies are made
        there. Each batch is decoded once here (on the bus: the plant's own arrays)."""
        given = list(decoded) or [None] * len(messages)
        batches = [
            b if b is not None else unpack_plant_batch(data)
            for data, b in zip(messages, given, strict=True)
        ]
        if self.end_sample is None:
            for b in batches:
                if b.count and int(b.plant_state[-1]) in _END_STATES:
                    self.end_sample = b.first_sample_index + b.count - 1
                    self.end_state = int(b.plant_state[-1])
                    self._end_since = time.monotonic()
                    break
        samples = sum(b.count for b in batches)
        unbatch = self.settings.unbatch and samples > 0
        if unbatch:
            self._register_unbatched()
        if isinstance(self.writer, WriterProcess):
            self.writer.write_plant_batches(
                name, messages, stamps, LOGGER_SAMPLE.name if unbatch else None, samples
            )
            return
        self.writer.write_batch(name, messages, stamps)
        if unbatch:
            copies: list[bytes] = []
            times: list[int] = []
            for b in batches:
                m, t = unbatch_plant_batch(b)
                copies += m
                times += t
            self.writer.write_batch(LOGGER_SAMPLE.name, copies, times)

    def _on_poll(self) -> None:
        if not self.done:
            self.drain()

    def _on_timer(self) -> None:
        if self.done:
            return
        self.drain()  # what came since the last poll first: the checks below use it
        now = time.monotonic()
        if self.end_sample is not None and (
            self._status_max >= self.end_sample
            or now - self._last_rx > DRAIN_IDLE_S
            or now - self._end_since > DRAIN_MAX_S
        ):
            self.shutdown()
            return
        foreign = self._foreign.check(self.count_publishers, now)
        if foreign is not None:
            self.fault = f"{foreign}; closing the bag"
            self.get_logger().error(f"fault: {self.fault}")
            print(f"{LOGGER_NODE}: fault: {self.fault}", file=sys.stderr, flush=True)
            self.exit_code = EXIT_FAULT
            self.shutdown()
            return
        limit = self.settings.idle_timeout
        quiet = (
            self.end_sample is None
            and limit > 0
            and self.writer.message_count > 0
            and now - self._last_rx > limit
        )
        if not quiet:
            self._idle_since = None
        elif self._idle_since is None or now - self._idle_since < CONFIRM_S:
            # confirm a little later: after a stall of this process (it was stopped, or
            # starved), what waits in its queue is taken first
            self._idle_since = self._idle_since or now
        else:
            self.fault = (
                f"nothing received for idle_timeout = {limit:g} s after "
                f"{self.writer.message_count} message(s) (is psmeid_plant running?); "
                "closing the bag"
            )
            self.get_logger().error(f"fault: {self.fault}")
            print(f"{LOGGER_NODE}: fault: {self.fault}", file=sys.stderr, flush=True)
            self.exit_code = EXIT_FAULT
            self.shutdown()
            return
        if self._dirty and now - self._last_flush > FLUSH_INTERVAL_S:
            self.writer.flush()
            self._dirty = False
            self._last_flush = now

    def drain(self) -> int:
        """Record what already waits in the subscriptions' queues (taken without waiting).

        Called every ``POLL_PERIOD_S`` and before the bag is closed, so a message that
        reached this process before the run ended (or the signal came) goes into the bag
        too. At most one queue depth (``record_depth``) per topic is taken per call, so
        that a publisher still running cannot keep the node from closing.

        Returns:
            how many messages were recorded here.
        """
        taken = 0
        if self._bus is not None:
            with self._inlock:
                boxes = self._inbox
                self._inbox = {name: [] for name in boxes}
            for spec in self._bus_specs:
                if self.exit_code == EXIT_ERROR or self.done:
                    break
                pairs = boxes[spec.name]
                if pairs:
                    self._write(spec, [m for m, _ in pairs], [b for _, b in pairs])
                    taken += len(pairs)
            return taken
        for spec, sub in self._subs:
            if self.exit_code == EXIT_ERROR or self.done:
                break
            messages = take_raw(sub, spec.record_depth)
            if messages:
                self._write(spec, messages)
                taken += len(messages)
        return taken

    def shutdown(self) -> None:
        """Record what waits in the queues, then close the bag (idempotent)."""
        if not self.done and not self._closing:
            self._closing = True
            with self._inlock:  # what the bus brought until now is recorded, no more
                self._inbox_closed = True
            try:
                drained = self.drain()
            except Exception as exc:  # the context may already be gone
                drained = 0
                self.get_logger().warning(f"could not take the queued messages: {exc}")
            if drained:
                self.get_logger().info(f"recorded {drained} queued message(s) before closing")
            self.done = True
            try:
                self.writer.close()
            except BagError as exc:  # e.g. a full disk: the cause, on the launcher's line
                self.fault = str(exc)
                print(f"{LOGGER_NODE}: fault: {exc}", file=sys.stderr, flush=True)
                self.exit_code = EXIT_ERROR
                return
            counts = ", ".join(f"{t} {n}" for t, n in self.writer.topics.items()) or "nothing"
            self.get_logger().info(f"closed bag {self.writer.path}: {counts}")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the logger process."""
    return main_for(lambda ctx: LoggerNode(context=ctx), LOGGER_NODE, argv)


if __name__ == "__main__":
    from psmeid_ros.ros.spin import exit_process  # skips the interpreter's slow teardown

    exit_process(main())
