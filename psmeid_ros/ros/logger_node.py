"""The logger node ``psmeid_logger``: records the suite's topics into a rosbag2 bag.

Every topic is subscribed raw (CDR bytes, never decoded) and written untouched through
:class:`~psmeid_ros.bag.writer.BagWriter`; the log time of each message is its own leading
sim-time stamp (header stamp, or the ``/clock`` value). The recording subscriptions are
polled, not dispatched: a steady timer takes what waits in their queues every
``POLL_PERIOD_S`` (at most one queue depth per topic per poll), in queue order, and
writes each batch at once. A bag writer has no use for a callback per message: the
executor's event and callback per message are saved (about 10 % of the node's CPU per
message in benchmarks/logger_flood.py), and a subscription the EventsExecutor leaves
without callbacks for a while (see ``spin.take_pending``) cannot hold messages back. The
subscriptions' queues (``record_depth``) hold what arrives between two polls. A topic's
channel is created at its first message with the QoS its publishers offer (from the ROS
graph). The physics parameters the node receives (``/**``) are stored in
``metadata.yaml``'s custom_data (``psmeid.params``, JSON), so a bag describes its own run.

The bag is closed — summary, CRCs, ``metadata.yaml`` — when the plant's last sample
(STATE_FINISHED or STATE_FAULT) has been recorded and the trigger's status for it has
arrived (or nothing arrived for ``DRAIN_IDLE_S``), on SIGINT/SIGTERM, on any error, and
when nothing has arrived for ``idle_timeout`` s of wall time once recording has begun (the
plant is gone: one ``psmeid_logger: fault: ...`` line, exit status 3). A bag closed on
foreign traffic (another run, or a publisher the run does not have, on its topics: exit
status 3 too) may hold some of those messages, recorded before the graph named their
senders: it is marked, and so is a bag closed on the run's last sample while another
run's nodes are on its topics (its plant or trigger refused the run first; the logger's
exit status stays 0), custom_data ``psmeid.refused`` = the fault line (in
``metadata.yaml`` and in the ``.mcap``'s custom_data record written at close), and the
analysis tools refuse it (:func:`psmeid_ros.bag.check.refusal`). An open chunk is
flushed every ``FLUSH_INTERVAL_S`` of wall time. An existing bag is only replaced with
``overwrite: true``. The inbox and these decisions are the pure
:mod:`psmeid_ros.runtime.logger`; this node polls, writes and closes.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Iterator, Sequence
from functools import partial
from typing import Any

from psmeid_msgs.msg import PlantSample, PlantSampleBatch, ReleaseCommand, TriggerStatus
from rclpy.context import Context
from rclpy.subscription import Subscription
from rosgraph_msgs.msg import Clock

from psmeid_ros.bag.cdr import (
    PlantBatch,
    stamp_ns,
    unbatch_plant_batch,
    unbatch_plant_messages,
    unpack_plant_batch,
)
from psmeid_ros.bag.check import REFUSED_KEY
from psmeid_ros.bag.writer import BagWriter
from psmeid_ros.bag.writer_process import WriterProcess
from psmeid_ros.errors import BagError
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
from psmeid_ros.ros.graph import shadow_subscription
from psmeid_ros.ros.identity import RunWatch
from psmeid_ros.ros.intra import LocalBus
from psmeid_ros.ros.params import declare_node_parameters
from psmeid_ros.ros.qos import bag_qos, recorder_qos
from psmeid_ros.ros.spin import ConfiguredNode, main_for, report_fault, take_raw
from psmeid_ros.runtime.ending import EXIT_ERROR, EXIT_FAULT, EXIT_OK
from psmeid_ros.runtime.logger import Inbox, RecordingEnd

__all__ = ["POLL_PERIOD_S", "LoggerNode", "main"]

#: The recording subscriptions' queues are taken this often, s (steady clock).
POLL_PERIOD_S = 0.005
#: Housekeeping (end of run, idle timeout, chunk flush) this often, s (steady clock).
HOUSEKEEPING_S = 0.05

_TYPES: dict[str, Any] = {
    "psmeid_msgs/msg/PlantSample": PlantSample,
    "psmeid_msgs/msg/PlantSampleBatch": PlantSampleBatch,
    "psmeid_msgs/msg/ReleaseCommand": ReleaseCommand,
    "psmeid_msgs/msg/TriggerStatus": TriggerStatus,
    "rosgraph_msgs/msg/Clock": Clock,
}


class LoggerNode(ConfiguredNode):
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
        super().__init__(LOGGER_NODE, context=context, cli_args=cli_args, config=config)
        source = self.param_source
        given = self.given_parameters(config)
        if config is None:
            physics, own = split_physics(given, LOGGER_NODE, source)
            self.settings = LoggerSettings.from_mapping(own, source)
        else:  # the run's configuration, validated once
            physics, _ = split_physics(given, LOGGER_NODE, source)
            self.settings = config.logger
        self.apply_realtime_settings(self.settings)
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
        #: why recording stopped (a failed write): the fault once the bag is closed
        self._write_error: str | None = None
        #: the foreign-traffic fault the bag is marked with when it closes (None: none)
        self.refused: str | None = None
        #: when the bag is closed or flushed (pure)
        self.recording = RecordingEnd(self.settings.idle_timeout)
        self._subs: list[tuple[TopicSpec, Subscription[Any]]] = []
        #: suite topic -> its resolved name (remapping, namespace): what the bag records,
        #: as ``ros2 bag record`` does
        self.resolved: dict[str, str] = {}
        #: intra-process delivery (one process; see psmeid_ros.ros.intra): a message
        #: on the bus goes into the inbox in the publisher's thread (an append), and the
        #: poll timer records the inbox as it records the subscriptions' queues, so
        #: the writer is only ever used from this node's own timers
        self._bus = bus
        specs = [topic_spec(name) for name in self.settings.topics]
        self._inbox = Inbox(spec.name for spec in specs if spec is not None)
        if bus is not None:  # a lockstep plant waits while too much waits here
            bus.add_backlog(self._inbox.pending)
        self._bus_specs: list[TopicSpec] = []
        self._shadows: list[object] = []
        self._offers_cache: dict[str, list[Any]] = {}
        for spec in specs:
            assert spec is not None  # LoggerSettings accepts suite topics only
            if bus is not None:
                topic = self.resolve_topic_name(spec.name)
                self.resolved[spec.name] = topic
                self._bus_specs.append(spec)
                bus.subscribe(topic, partial(self._on_bus, spec.name))
                # the graph shows the logger reading it (psmeid_ros.ros.graph)
                self._shadows.append(
                    shadow_subscription(self, _TYPES[spec.msgtype], topic, recorder_qos(spec), bus)
                )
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
        self._foreign = RunWatch(self, {topic: 1 for topic in self.resolved.values()})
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

    @property
    def end_sample(self) -> int | None:
        """The plant's last sample (global index), once recorded."""
        return self.recording.end_sample

    @property
    def end_state(self) -> int | None:
        """Its plant_state (FINISHED or FAULT), once recorded."""
        return self.recording.end_state

    def _on_parameters(self, changed: dict[str, Any]) -> None:
        """Run-time sets accepted by the declared parameters' check (idle_timeout)."""
        fields = {k: v for k, v in changed.items() if k == "idle_timeout"}
        self.settings = dataclasses.replace(self.settings, **fields)
        self.recording.idle_timeout = self.settings.idle_timeout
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
        self._inbox.put(name, data, decoded if isinstance(decoded, PlantBatch) else None)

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
                self.recording.samples(messages)
            elif spec is STATUS:
                self.recording.statuses(messages)
        except BagError as exc:  # said once the bag is closed (shutdown), with its state
            self.get_logger().info(f"cannot record {self.resolved[spec.name]}: {exc}")
            self._write_error = str(exc)
            self.exit_code = EXIT_ERROR
            self.shutdown()
            return
        self.recording.received()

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
        there. Each batch is decoded once here (on the bus: the plant's own arrays); the
        batches taken from the middleware in one poll are copied out all at once
        (:func:`~psmeid_ros.bag.cdr.unbatch_plant_messages`)."""
        if not any(decoded) and self.settings.unbatch and isinstance(self.writer, BagWriter):
            got = unbatch_plant_messages(messages)
            if got is not None:
                copied, copied_times, ends = got
                self.recording.batch_ends(ends)
                self._register_unbatched()
                self.writer.write_batch(name, messages, stamps)
                self.writer.write_batch(LOGGER_SAMPLE.name, copied, copied_times)
                return
        given = list(decoded) or [None] * len(messages)
        batches = [
            b if b is not None else unpack_plant_batch(data)
            for data, b in zip(messages, given, strict=True)
        ]
        self.recording.batches(batches)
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

    def _refuse(self, foreign: str) -> None:
        """Foreign traffic on the recorded topics: the bag closed on it, and marked."""
        self.refused = foreign
        self.fault = f"{foreign}; closing the bag"
        report_fault(self, self.fault, self.in_launcher)
        self.exit_code = EXIT_FAULT
        self.shutdown()

    def _on_timer(self) -> None:
        if self.done:
            return
        self.drain()  # what came since the last poll first: the checks below use it
        now = time.monotonic()
        if self.recording.complete(now):
            held = self._foreign.settle()  # a surplus publisher still waiting for its name
            if held is not None:
                self._refuse(held)
                return
            # a plant or trigger that refused the run stays on the graph a moment, and so
            # does the other run: a bag closed with its nodes on the topics is marked too
            try:
                self.refused = self._foreign.graph.foreign()
            except Exception as exc:  # the context may be going
                self.get_logger().info(f"could not look for another run at close: {exc}")
            if self.refused is not None:
                self.get_logger().info(f"closing the bag on {self.refused}")
            self.shutdown()
            return
        foreign = self._foreign.check(self.count_publishers, now)
        if foreign is not None:
            self._refuse(foreign)
            return
        idle = self.recording.idle_fault(now, self.writer.message_count)
        if idle is not None:
            self.fault = idle
            report_fault(self, self.fault, self.in_launcher)
            self.exit_code = EXIT_FAULT
            self.shutdown()
            return
        if self.recording.flush_due(now):
            try:
                self.writer.flush()
            except BagError as exc:  # said once the bag is closed (shutdown)
                self._write_error = str(exc)
                self.exit_code = EXIT_ERROR
                self.shutdown()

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
            boxes = self._inbox.take()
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
            self._inbox.close()  # what the bus brought until now is recorded, no more
            try:
                drained = self.drain()
            except Exception as exc:  # the context may already be gone
                drained = 0
                self.get_logger().warning(f"could not take the queued messages: {exc}")
            if drained:
                self.get_logger().info(f"recorded {drained} queued message(s) before closing")
            self.done = True
            if self.refused is not None:  # the bag may hold the other run's messages
                try:
                    self.writer.mark(REFUSED_KEY, self.refused)
                except BagError as exc:  # the close below says what is wrong
                    self.get_logger().warning(f"could not mark the bag refused: {exc}")
            try:
                self.writer.close()
            except BagError as exc:  # e.g. a full disk: the cause, on the launcher's line
                self.fault = str(exc)
                report_fault(self, self.fault, self.in_launcher)
                self.exit_code = EXIT_ERROR
                return
            if self._write_error is not None:  # a refused write: the bag closed on it
                self.fault = self._write_error
                report_fault(self, self.fault, self.in_launcher)
            counts = ", ".join(f"{t} {n}" for t, n in self.writer.topics.items()) or "nothing"
            self.get_logger().info(f"closed bag {self.writer.path}: {counts}")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the logger process."""
    return main_for(lambda ctx: LoggerNode(context=ctx), LOGGER_NODE, argv)


if __name__ == "__main__":
    from psmeid_ros.ros.spin import exit_process  # skips the interpreter's slow teardown

    exit_process(main())
