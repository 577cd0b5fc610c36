"""The plant node ``psmeid_plant``: the beam–wave–damper model on fixed DP5 steps.

Publishes ``/psmeid/plant/sample`` (psmeid_msgs/PlantSample) once per sample, or with
``samples_per_message`` = N > 1 ``/psmeid/plant/samples`` (psmeid_msgs/PlantSampleBatch)
with N consecutive samples per message, and ``/clock`` with every ``clock_every``-th sample
(default 10: a 10 kHz sim clock) and the last; sample k is stamped k * sample_period_ns
(integer ns of sim time, t = 0 at first contact). Listens to ``/psmeid/trigger/status`` and
``/psmeid/trigger/release``. The run itself (start-up handshake, lockstep slicing, the
paced scheduler, episodes, the run report) is the pure
:class:`~psmeid_ros.runtime.plant.PlantRuntime`, gated by the pure
:class:`~psmeid_ros.model.protocol.PlantProtocol` (lockstep gate, lookahead, late statuses,
the actuator that applies a time-stamped release); this node creates the publishers,
subscriptions, timers and the pacing thread, and translates messages.

Modes (parameter ``mode``):

- ``lockstep`` (default): the plant integrates on from sample k only once the trigger has
  ruled out a release answering k: its status for k, or an earlier status whose
  ``release_free_until`` >= k (lookahead: before a detection the trigger knows that no
  release can come for debounce + delay_samples samples). Once a status says RELEASED,
  the release command must have arrived too. So the run equals the offline simulation
  whatever the CPU speed, while up to ``LOOKAHEAD_MAX`` samples are in flight. A silent
  trigger for ``status_timeout`` s ends the run: one more sample flagged STATE_FAULT, a
  clear log line, exit code 3.
- ``paced``: free-running at ``real_time_factor`` sim seconds per wall second, in a thread
  of its own: each message goes out at its due wall time, t0 + (last sample's sim time) /
  real_time_factor, from absolute deadlines on the monotonic clock (no drift, no bursts).
  A message published later than one message period after its deadline is a deadline miss
  (counted); the achieved real-time factor is sim time over wall time from sample 0 to the
  last sample.

A release command names its due sample (``answers_sample``): the switch opens for the step
leaving it, as in ``simulate(params, release_step=due * steps_per_sample)``, when the
command arrived while the plant was at or before that sample (``actuation: at_due``);
otherwise it is applied on arrival, leaving the sample the plant is at, and the lateness is
counted and reported (``actuation: on_arrival`` always applies on arrival). Command slack =
due sample - sample at arrival. The last sample carries
STATE_FINISHED. Before sample 0 the node waits for ``wait_for_peers`` subscriptions of the
sample topic (trigger and logger) of its run (:mod:`psmeid_ros.ros.identity`), at most
``peer_timeout`` s, and refuses another run's nodes on its topics. After the last sample it
stays up ``end_linger`` s and then until every reader has acknowledged every sample (at
most :data:`~psmeid_ros.runtime.ending.ACK_WAIT_S` more), so that a sample lost in
transport is repeated before it exits.

Run as ``python -m psmeid_ros.ros.plant_node --ros-args --params-file params/paper.yaml``.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

from psmeid_msgs.msg import PlantSample, PlantSampleBatch, ReleaseCommand, TriggerStatus
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.serialization import deserialize_message
from rclpy.subscription import Subscription
from rosgraph_msgs.msg import Clock

from psmeid_ros.bag.cdr import pack_release_command, status_index_state
from psmeid_ros.interfaces.topics import CLOCK, RELEASE, SAMPLE, SAMPLES, STATUS
from psmeid_ros.model.beam import modal_reduction
from psmeid_ros.model.plant import Plant
from psmeid_ros.model.sensor import SensorModel
from psmeid_ros.model.simulate import resolve_params
from psmeid_ros.model.stepper import Stepper
from psmeid_ros.params.nodes import PlantSettings, auto_batch
from psmeid_ros.params.physics import PlantParams
from psmeid_ros.params.run_config import RunConfig
from psmeid_ros.params.sources import split_physics
from psmeid_ros.params.table import PLANT_NODE
from psmeid_ros.ros.graph import shadow_subscription
from psmeid_ros.ros.identity import RunWatch
from psmeid_ros.ros.intra import LocalBus, PendingLines
from psmeid_ros.ros.launch import PLANT_RESULT_PREFIX
from psmeid_ros.ros.params import declare_node_parameters
from psmeid_ros.ros.qos import publisher_qos, subscriber_qos
from psmeid_ros.ros.spin import RunNode, SuiteNode, main_for, take_pending
from psmeid_ros.rt import set_timer_slack
from psmeid_ros.runtime.plant import PlantRuntime
from psmeid_ros.runtime.plant_core import PlantPorts

__all__ = ["PlantNode", "main"]

_NO_WAIT = Duration(seconds=0)
#: Paced: the interpreter's thread switch interval, s (Python's default 5 ms would hold a
#: release command up to that long while the pacing thread computes).
_SWITCH_INTERVAL_S = 1e-4
#: Lockstep on the bus: the next slice of the run this long after the last, s (wall).
_KICK_S = 1e-4


class PlantNode(RunNode):
    """Integrates one run and publishes it (see the module docstring).

    Args:
        context: rclpy context (default: the global one).
        cli_args: this node's ROS arguments (``--ros-args --params-file ... -p k:=v``).
        config: the run's configuration (then the arguments' parameters are not read).

    Raises:
        ParameterError: a bad physics or node parameter (the node must not start).
    """

    runtime: PlantRuntime

    def __init__(
        self,
        *,
        context: Context | None = None,
        cli_args: Sequence[str] | None = None,
        bus: LocalBus | None = None,
        config: RunConfig | None = None,
    ):
        super().__init__(PLANT_NODE, context=context, cli_args=cli_args, config=config)
        source = self.param_source
        trigger_delay: int | None = None
        given = self.given_parameters(config, keep=("use_sim_time",))
        if config is None:
            physics, own = split_physics(given, PLANT_NODE, source)
            self.settings = PlantSettings.from_mapping(own, source)
            params = PlantParams.from_mapping(physics, source=source)
        else:  # the run's configuration, validated once
            self.settings, params = config.plant, config.physics
            trigger_delay = config.release_delay_samples
        declare_node_parameters(self, PLANT_NODE, given, on_change=self._on_parameters)
        modes = modal_reduction(
            params.EI, params.rho * params.area, params.L, params.n_elements, params.n_modes
        )
        self.params = resolve_params(params, modes)
        self._stepper = Stepper(
            Plant(self.params, modes), fast=True, locate_contacts=self.params.locate_contacts
        )
        self._stepper.prepare()  # every configuration's maps before sample 0
        self._sensor = SensorModel(self.params)  # seeded noise on what the sensors report
        self._n = self.params.n_samples
        # auto: under the trigger's release delay (its delay_samples may be set apart from
        # the physics: the run's configuration resolves it), else under the physics' delay
        delay = self.params.release_delay_samples if trigger_delay is None else trigger_delay
        self._batch = self.settings.samples_per_message or auto_batch(
            self.settings.mode, bus is not None, delay
        )
        self.realtime_lines = self.apply_realtime_settings(self.settings)
        self._paced_thread: threading.Thread | None = None
        # /clock's writer first: a reader learns of a participant's writers in the order
        # they were created, so a reader that acknowledges sample 0 knows this one too
        # (see PlantRuntime.start)
        self._clock_pub = self.create_publisher(Clock, CLOCK.name, publisher_qos(CLOCK))
        if self._batch == 1:
            self._pub = self.create_publisher(PlantSample, SAMPLE.name, publisher_qos(SAMPLE))
        else:
            self._pub = self.create_publisher(
                PlantSampleBatch, SAMPLES.name, publisher_qos(SAMPLES)
            )
        #: intra-process delivery (one process: the trigger and the logger read the
        #: samples on the bus, the answers come back on it; see psmeid_ros.ros.intra)
        self._bus = bus
        self._topic = self._pub.topic_name  # (the property asks rcl each time)
        self._clock_topic = self._clock_pub.topic_name
        self._remote = 0  # bus: readers of the samples outside it (refreshed by the tick)
        self._remote_clock = 0
        self._pending_logs = PendingLines()  # info lines the tick writes (_log)
        status_topic = self.resolve_topic_name(STATUS.name)
        release_topic = self.resolve_topic_name(RELEASE.name)
        self._status_sub: Subscription[TriggerStatus] | None = None
        self._release_sub: Subscription[ReleaseCommand] | None = None
        next_slice = self._subscribe(bus, status_topic, release_topic)
        #: the run itself: scheduler, handshake, episodes, report (pure)
        self.runtime = self._make_runtime(next_slice)
        self.protocol = self.runtime.protocol
        # another run or a rogue publisher on this domain: a fault, never a mixed run
        self._foreign = RunWatch(self, {self._pub.topic_name: 1, status_topic: 1, release_topic: 1})
        self._peer_timer = self.create_timer(0.01, self._wait_for_peers, clock=self._steady)
        self._tick = self.create_timer(0.02, self._on_tick, clock=self._steady)
        self.get_logger().info(
            f"{self.settings.mode} run: damper {self.params.damper}, {self._n + 1} samples at "
            f"{self.params.sample_rate:g} Hz, {self._batch} per message on "
            f"{self._pub.topic_name}, dt {self.params.dt:g} s; waiting for "
            f"{self.settings.wait_for_peers} subscriber(s) of {self._pub.topic_name}"
        )

    def _subscribe(
        self, bus: LocalBus | None, status_topic: str, release_topic: str
    ) -> Callable[[], object]:
        """The trigger's answers: through the middleware, or on the bus. Returns what asks
        for the next lockstep slice on the bus (without a bus: nothing)."""
        if bus is None:
            self._status_sub = self.create_subscription(
                TriggerStatus, STATUS.name, self._on_status, subscriber_qos(STATUS), raw=True
            )
            self._release_sub = self.create_subscription(
                ReleaseCommand, RELEASE.name, self._on_release, subscriber_qos(RELEASE)
            )
            return _nothing
        bus.subscribe(status_topic, self._on_status)
        bus.subscribe(release_topic, self._on_release_bytes)
        self._shadows = [  # the graph shows the plant reading them (psmeid_ros.ros.graph)
            shadow_subscription(self, TriggerStatus, status_topic, subscriber_qos(STATUS), bus),
            shadow_subscription(self, ReleaseCommand, release_topic, subscriber_qos(RELEASE), bus),
        ]
        # the first deserialization loads the type support (milliseconds): not at the slam
        deserialize_message(pack_release_command(0, 0, 0, 0, 0, 0.0), ReleaseCommand)
        # lockstep on the bus: the run goes on in slices, one executor turn each
        # (a timer, not a guard condition: the EventsExecutor takes no guard conditions)
        self._kick = self.create_timer(
            _KICK_S, self._advance_slice, clock=self._steady, autostart=False
        )
        self._held = False  # a slice held back while the logger's backlog is too long
        return self._kick.reset

    def _make_runtime(self, next_slice: Callable[[], object]) -> PlantRuntime:
        logger = self.get_logger()
        return PlantRuntime(
            self.settings,
            self.params,
            self._stepper,
            self._sensor,
            PlantPorts(
                samples=self._out,
                clock=self._out_clock,
                all_acked=self._all_acked,
                next_slice=next_slice,
                info=logger.info,
                note=self._log,
                warning=logger.warning,
                fault=self._fault_line,
                readers=self._readers_note,
                backlog=_nothing_waits if self._bus is None else self._bus.backlog,
            ),
            batch=self._batch,
            bus=self._bus is not None,
            defer_clock0=self._bus is None,
            realtime_lines=self.realtime_lines,
        )

    # ------------------------------------------------------- the run's state
    @property
    def samples_published(self) -> int:
        return self.runtime.samples_published

    @property
    def messages_published(self) -> int:
        return self.runtime.messages_published

    def _on_parameters(self, changed: dict[str, Any]) -> None:
        """Run-time sets accepted by the declared parameters' check (status_timeout,
        end_linger, real_time_factor: the pace changes from the current sample on)."""
        self.settings = dataclasses.replace(self.settings, **changed)
        self.runtime.update_settings(self.settings, retime="real_time_factor" in changed)
        self.get_logger().info(f"parameters set: {changed}")

    # ------------------------------------------------------------------ start
    def _wait_for_peers(self) -> None:
        rt = self.runtime
        if rt.started:
            return
        foreign = self._foreign.graph.foreign()  # another run on this domain: refused
        if foreign is not None:
            self._peer_timer.cancel()
            rt.fail(foreign, publish=False)
            return
        if self._readers() >= self.settings.wait_for_peers:
            self._peer_timer.cancel()
            self._start()
        elif rt.peers_timed_out():
            self._peer_timer.cancel()
            rt.fail(
                f"only {self._readers()} of {self.settings.wait_for_peers} "
                f"subscriber(s) of {self._pub.topic_name} found within peer_timeout = "
                f"{self.settings.peer_timeout:g} s (seen: "
                f"{self._foreign.graph.seen(self._pub.topic_name)}); are "
                "psmeid_trigger and psmeid_logger running on this ROS_DOMAIN_ID?",
                publish=False,
            )

    def _readers(self) -> int:
        """Readers of the sample topic: on the bus, or this run's through the middleware
        (:func:`~psmeid_ros.ros.identity.counted_readers`)."""
        n = self._pub.get_subscription_count()
        if self._bus is not None:
            topic = self._pub.topic_name
            return self._bus.remote(topic, n) + self._bus.count(topic)
        return self._foreign.graph.readers(self._pub.topic_name, n)

    def _refresh_remote(self) -> None:
        """Bus: whether readers outside the bus want the samples and the clock."""
        assert self._bus is not None
        self._remote = self._bus.remote(self._pub.topic_name, self._pub.get_subscription_count())
        # (the nodes' graph-only subscriptions on the bus are counted out: ros/graph.py)
        clock = self._clock_pub.get_subscription_count()
        self._remote_clock = self._bus.remote(self._clock_topic, clock)

    def _start(self) -> None:
        if self._bus is not None:
            self._refresh_remote()
        if self.runtime.start():
            if self._bus is None:
                # the executor's thread (release commands) must get the interpreter within
                # 0.1 ms of asking, not the default 5 ms, while the pacing thread is busy
                # (on the bus the commands come in the pacing thread itself)
                sys.setswitchinterval(_SWITCH_INTERVAL_S)
            self._paced_thread = threading.Thread(
                target=self._paced, name="psmeid_plant_paced", daemon=True
            )
            self._paced_thread.start()

    def _paced(self) -> None:
        set_timer_slack(1000)
        self.runtime.run_paced()

    # --------------------------------------------------------------- messages
    def _out(self, data: bytes, decoded: object) -> None:
        """One sample message: on the bus (with its ``decoded`` form, if any), and through
        the middleware while readers there want it; without a bus, through the
        middleware."""
        bus = self._bus
        if bus is None:
            self._pub.publish(data)
            return
        bus.publish(self._topic, data, decoded)
        if self._remote:
            self._pub.publish(data)

    def _out_clock(self, data: bytes) -> None:
        bus = self._bus
        if bus is None:
            self._clock_pub.publish(data)
            return
        bus.publish(self._clock_topic, data, None)
        if self._remote_clock:
            self._clock_pub.publish(data)

    def _all_acked(self) -> bool:
        return bool(self._pub.wait_for_all_acked(_NO_WAIT))

    def _readers_note(self) -> str:
        """Who subscribes to the samples through the middleware (for a lockstep fault:
        a foreign reader counted as a peer is named)."""
        if self._bus is not None:
            return ""
        names = sorted(
            {
                f"{i.node_namespace.rstrip('/')}/{i.node_name}"
                for i in self.get_subscriptions_info_by_topic(self._pub.topic_name)
            }
        )
        return f"; readers of {self._pub.topic_name}: {', '.join(names) or 'none'}"

    def _on_status(self, data: bytes) -> None:
        k, state, free = status_index_state(data)
        self.runtime.on_status(k, state, free)

    def _on_release(self, msg: ReleaseCommand) -> None:
        stamp = msg.header.stamp
        self.runtime.on_release(
            int(msg.answers_sample),
            int(msg.detection_sample),
            int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec),
        )

    def _on_release_bytes(self, data: bytes) -> None:
        """A release command on the bus (CDR bytes)."""
        self._on_release(deserialize_message(data, ReleaseCommand))

    def _log(self, text: str) -> None:
        """An info line from the command's path: the tick writes it
        (:class:`~psmeid_ros.ros.intra.PendingLines`)."""
        self._pending_logs.add(text)

    def _flush_logs(self) -> None:
        self._pending_logs.flush(self.get_logger().info)

    def _advance_slice(self) -> None:
        self._kick.cancel()
        assert self._bus is not None
        if self._bus.backlog() > self.settings.backlog_max:
            self._held = True  # the logger catches up first; the tick goes on
            return
        self.runtime.advance_slice()

    def _on_tick(self) -> None:
        rt = self.runtime
        self._flush_logs()
        if self._bus is not None:
            self._refresh_remote()
            if self._held and self._bus.backlog() <= self.settings.backlog_max // 2:
                self._held = False
                self._kick.reset()
        if rt.running and rt.lockstep and self._release_sub and self._status_sub:
            # answers the executor has not handed over yet (see spin.take_pending)
            take_pending(self._release_sub, self._on_release, RELEASE.depth)
            take_pending(self._status_sub, self._on_status, STATUS.depth)
        now = time.monotonic()
        # a surplus publisher still waiting for its node's name is said as the run ends
        fault = None
        if not rt.finishing:
            fault = self._foreign.check(self.count_publishers, now)
        elif rt.fault is None:
            fault = self._foreign.settle()
        if fault is not None:
            with rt.lock:
                rt.fail(fault, publish=rt.running)
            return
        if rt.tick(now):
            self._tick.cancel()

    # ----------------------------------------------------------------- ending
    def result(self) -> dict[str, Any]:
        """End-of-run report (what the launcher reads)."""
        self._flush_logs()
        return self.runtime.result()

    def shutdown(self) -> None:
        """Stop stepping (idempotent)."""
        self.runtime.stop()
        t = self._paced_thread
        if t is not None and t is not threading.current_thread():
            t.join(timeout=1.0)


def _nothing() -> None:
    pass


def _nothing_waits() -> int:
    return 0


def _print_result(nodes: Sequence[SuiteNode]) -> None:
    for node in nodes:
        if isinstance(node, PlantNode):
            print(PLANT_RESULT_PREFIX + json.dumps(node.result()), flush=True)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the plant process."""
    return main_for(lambda ctx: PlantNode(context=ctx), PLANT_NODE, argv, on_nodes=_print_result)


if __name__ == "__main__":
    from psmeid_ros.ros.spin import exit_process  # skips the interpreter's slow teardown

    exit_process(main())
