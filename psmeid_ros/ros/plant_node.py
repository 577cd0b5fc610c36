"""The plant node ``psmeid_plant``: the beam–wave–damper model on fixed DP5 steps.

Publishes ``/psmeid/plant/sample`` (psmeid_msgs/PlantSample) once per sample, or with
``samples_per_message`` = N > 1 ``/psmeid/plant/samples`` (psmeid_msgs/PlantSampleBatch)
with N consecutive samples per message, and ``/clock`` with every ``clock_every``-th sample
(default 10: a 10 kHz sim clock) and the last; sample k is stamped k * sample_period_ns
(integer ns of sim time, t = 0 at first contact). Listens to ``/psmeid/trigger/status`` and
``/psmeid/trigger/release``. The protocol (lockstep gate, lookahead, late statuses, the
actuator that applies a time-stamped release) is the pure
:class:`~psmeid_ros.model.protocol.PlantProtocol`; this node translates messages.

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
sample topic (trigger and logger), at most ``peer_timeout`` s. After the last sample it
stays up ``end_linger`` s and then until every reader has acknowledged every sample (at
most ``ACK_WAIT_S`` more), so that a sample lost in transport is repeated before it exits.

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

import numpy as np
from psmeid_msgs.msg import PlantSample, PlantSampleBatch, ReleaseCommand, TriggerStatus
from rclpy.clock import Clock as RosClock
from rclpy.clock_type import ClockType
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rclpy.subscription import Subscription
from rosgraph_msgs.msg import Clock

from psmeid_ros.bag.cdr import (
    pack_clock,
    pack_plant_batch,
    pack_plant_sample,
    pack_release_command,
    status_index_state,
    unpack_plant_batch,
)
from psmeid_ros.integrity import PublisherWatch, release_fault, status_fault
from psmeid_ros.interfaces.messages import OUTPUT_NAMES
from psmeid_ros.interfaces.topics import CLOCK, RELEASE, SAMPLE, SAMPLES, STATUS
from psmeid_ros.model.beam import modal_reduction
from psmeid_ros.model.plant import Plant
from psmeid_ros.model.protocol import PlantProtocol
from psmeid_ros.model.sensor import SensorModel
from psmeid_ros.model.simulate import resolve_params
from psmeid_ros.model.stepper import Stepper
from psmeid_ros.params.nodes import PlantSettings, auto_batch
from psmeid_ros.params.physics import PlantParams
from psmeid_ros.params.run_config import RunConfig
from psmeid_ros.params.sources import split_physics
from psmeid_ros.params.table import PLANT_NODE
from psmeid_ros.ros.intra import LocalBus, PendingLines
from psmeid_ros.ros.launch import PLANT_RESULT_PREFIX
from psmeid_ros.ros.params import declare_node_parameters, received_parameters
from psmeid_ros.ros.qos import publisher_qos, subscriber_qos
from psmeid_ros.ros.spin import (
    EXIT_FAULT,
    EXIT_OK,
    SuiteNode,
    main_for,
    take_pending,
)
from psmeid_ros.rt import apply_realtime, pacing_summary, set_timer_slack

__all__ = ["ACK_WAIT_S", "LOOKAHEAD_MAX", "PlantNode", "main"]

_RUNNING = PlantSample.STATE_RUNNING
_FINISHED = PlantSample.STATE_FINISHED
_FAULT = PlantSample.STATE_FAULT
_EPISODE = PlantSample.STATE_EPISODE
#: Longest wait, after end_linger, for the readers to acknowledge every sample, s (wall).
ACK_WAIT_S = 2.0
_NO_WAIT = Duration(seconds=0)
#: A timeout must hold this much longer before the node acts on it, s (wall).
_CONFIRM_S = 0.05
#: Lockstep: at most this many samples published beyond the last trigger status received
#: (so that the plant cannot run away from its readers after the release); at least two
#: messages' worth.
LOOKAHEAD_MAX = 64
#: Paced: start integrating a message this long before its deadline (plus the time the
#: last one took), s (wall); a command that arrives before that is still in time for it.
_COMPUTE_LEAD_S = 50e-6
#: Paced: longest wait for every reader to acknowledge sample 0 before the clock starts, s.
_START_ACK_S = 2.0
#: Lockstep between processes: longest wait for the readers' acknowledgement of sample 0
#: before its /clock goes out, s (in the executor's thread: short, it holds the node up).
_CLOCK0_ACK_S = 0.5
#: Paced: waits shorter than this sleep instead of waiting on the stop event, s.
_SHORT_WAIT_S = 2e-3
#: Paced: the interpreter's thread switch interval, s (Python's default 5 ms would hold a
#: release command up to that long while the pacing thread computes).
_SWITCH_INTERVAL_S = 1e-4
#: Paced: then this pause before the clock starts, s (wall).
_START_SETTLE_S = 0.1
#: Lockstep on the bus: the longest the run goes on in one executor turn, s (wall).
_BUS_SLICE_S = 0.02
#: ... and the next slice this long after, s (wall).
_KICK_S = 1e-4


class PlantNode(Node):
    """Integrates one run and publishes it (see the module docstring).

    Args:
        context: rclpy context (default: the global one).
        cli_args: this node's ROS arguments (``--ros-args --params-file ... -p k:=v``).
        config: the run's configuration (then the arguments' parameters are not read).

    Raises:
        ParameterError: a bad physics or node parameter (the node must not start).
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
            PLANT_NODE,
            context=context,
            cli_args=list(cli_args) if cli_args is not None else None,
            automatically_declare_parameters_from_overrides=config is None,
        )
        self._steady = RosClock(clock_type=ClockType.STEADY_TIME)
        source = f"ROS parameters of {PLANT_NODE}"
        trigger_delay: int | None = None
        if config is None:
            given = received_parameters(self, keep=("use_sim_time",))
            physics, own = split_physics(given, PLANT_NODE, source)
            self.settings = PlantSettings.from_mapping(own, source)
            params = PlantParams.from_mapping(physics, source=source)
        else:  # the run's configuration, validated once
            given = dict(config.nodes[PLANT_NODE].values)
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
        self._m = self.params.steps_per_sample
        self._period_ns = self.params.sample_period_ns
        # auto: under the trigger's release delay (its delay_samples may be set apart from
        # the physics: the run's configuration resolves it), else under the physics' delay
        delay = self.params.release_delay_samples if trigger_delay is None else trigger_delay
        self._batch = self.settings.samples_per_message or auto_batch(
            self.settings.mode, bus is not None, delay
        )
        self._lockstep = self.settings.mode == "lockstep"
        self.protocol = PlantProtocol(
            self._n,
            lockstep=self._lockstep,
            lookahead_max=max(LOOKAHEAD_MAX, 2 * self._batch),
            status_timeout=self.settings.status_timeout,
            confirm_s=_CONFIRM_S,
            actuation=self.settings.actuation,
        )
        self.done = False
        self.exit_code = EXIT_OK
        self.fault: str | None = None
        self.samples_published = 0
        self.messages_published = 0
        self.release: ReleaseCommand | None = None
        self.release_applied_sample: int | None = None
        self.status_received = 0
        self.run_wall_time_s = 0.0
        #: paced: messages published later than one message period after their deadline
        self.deadline_misses = 0
        #: paced: how late each message went out after its deadline, s (wall)
        self.publish_lateness_s: list[float] = []
        #: paced: wall time of each message's integration and of its publish (on the bus
        #: the publish includes the trigger's decisions and the logger's inbox), s
        self.compute_s: list[float] = []
        self.publish_s: list[float] = []
        self.achieved_real_time_factor: float | None = None
        self.realtime_lines = apply_realtime(
            self.settings.cpu_affinity, self.settings.thread_priority, self.settings.lock_memory
        )
        for line in self.realtime_lines:
            self.get_logger().info(line)
        self._k = -1  # the sample the plant is at (last published), in the episode
        self._episodes = self.settings.episodes
        self._episode = 0
        self._base = 0  # global index of the episode's sample 0
        #: per finished episode: its release command and what the actuator did
        self.episode_results: list[dict[str, Any]] = []
        self._lock = threading.RLock()  # paced: the pacing thread vs the executor's callbacks
        self._running = False
        self._finishing = False
        self._done_at = 0.0
        self._since = time.monotonic()
        self._t_start = 0.0
        self._t_last = 0.0
        self._paced_thread: threading.Thread | None = None
        self._clock0_deferred = False  # sample 0's /clock waits for the readers (_start)
        self._t0 = 0.0  # paced: wall time of sample 0 (monotonic clock)
        self._wall_per_sample = 0.0
        self._stop = threading.Event()  # ends the pacing thread's waits at once
        # /clock's writer first: a reader learns of a participant's writers in the order
        # they were created, so a reader that acknowledges sample 0 knows this one too
        # (see _start)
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
        self._advancing = False  # lockstep: _try_advance is on the stack (bus delivery)
        self._pending_logs = PendingLines()  # bus: info lines the tick writes (_log)
        status_topic = self.resolve_topic_name(STATUS.name)
        release_topic = self.resolve_topic_name(RELEASE.name)
        self._status_sub: Subscription[TriggerStatus] | None = None
        self._release_sub: Subscription[ReleaseCommand] | None = None
        if bus is None:
            self._status_sub = self.create_subscription(
                TriggerStatus, STATUS.name, self._on_status, subscriber_qos(STATUS), raw=True
            )
            self._release_sub = self.create_subscription(
                ReleaseCommand, RELEASE.name, self._on_release, subscriber_qos(RELEASE)
            )
        else:
            bus.subscribe(status_topic, self._on_status)
            bus.subscribe(release_topic, self._on_release_bytes)
            # the first deserialization loads the type support (milliseconds): not at the slam
            deserialize_message(pack_release_command(0, 0, 0, 0, 0, 0.0), ReleaseCommand)
            # lockstep on the bus: the run goes on in slices, one executor turn each
            # (a timer, not a guard condition: the EventsExecutor takes no guard conditions)
            self._kick = self.create_timer(
                _KICK_S, self._advance_slice, clock=self._steady, autostart=False
            )
        # another run or a rogue publisher on this domain: a fault, never a mixed run
        self._foreign = PublisherWatch({self._pub.topic_name: 1, status_topic: 1, release_topic: 1})
        self._clock_every = self.settings.clock_every
        self._peer_timer = self.create_timer(0.01, self._wait_for_peers, clock=self._steady)
        self._tick = self.create_timer(0.02, self._on_tick, clock=self._steady)
        self.get_logger().info(
            f"{self.settings.mode} run: damper {self.params.damper}, {self._n + 1} samples at "
            f"{self.params.sample_rate:g} Hz, {self._batch} per message on "
            f"{self._pub.topic_name}, dt {self.params.dt:g} s; waiting for "
            f"{self.settings.wait_for_peers} subscriber(s) of {self._pub.topic_name}"
        )

    def _on_parameters(self, changed: dict[str, Any]) -> None:
        """Run-time sets accepted by the declared parameters' check (status_timeout,
        end_linger, real_time_factor: the pace changes from the current sample on)."""
        if "real_time_factor" in changed and self._running:
            with self._lock:  # the pace changes from the current sample on
                wps = self.params.sample_period / changed["real_time_factor"]
                self._wall_per_sample = wps
                self._t0 = time.monotonic() - (self._base + self._k) * wps
        self.settings = dataclasses.replace(self.settings, **changed)
        if "status_timeout" in changed:
            self.protocol.status_timeout = self.settings.status_timeout
        self.get_logger().info(f"parameters set: {changed}")

    # ------------------------------------------------------------------ start
    def _wait_for_peers(self) -> None:
        if self._running or self._finishing:
            return
        if self._readers() >= self.settings.wait_for_peers:
            self._peer_timer.cancel()
            self._start()
        elif time.monotonic() - self._since > self.settings.peer_timeout:
            self._peer_timer.cancel()
            names = sorted(
                {
                    f"{i.node_namespace.rstrip('/')}/{i.node_name}"
                    for i in self.get_subscriptions_info_by_topic(self._pub.topic_name)
                }
            )
            self._fail(
                f"only {self._readers()} of {self.settings.wait_for_peers} "
                f"subscriber(s) of {self._pub.topic_name} found within peer_timeout = "
                f"{self.settings.peer_timeout:g} s (seen: {', '.join(names) or 'none'}); are "
                "psmeid_trigger and psmeid_logger running on this ROS_DOMAIN_ID?",
                publish=False,
            )

    def _readers(self) -> int:
        """Readers of the sample topic: through the middleware, and on the bus."""
        n = self._pub.get_subscription_count()
        if self._bus is not None:
            n += self._bus.count(self._pub.topic_name)
        return n

    def _refresh_remote(self) -> None:
        """Bus: whether readers outside the bus want the samples and the clock."""
        assert self._bus is not None
        self._remote = self._pub.get_subscription_count()
        # (the trigger's own /clock subscription, for use_sim_time, gets it on the bus)
        clock = self._clock_pub.get_subscription_count()
        self._remote_clock = self._bus.remote(self._clock_topic, clock)

    def _send(self, pub: Any, topic: str, remote: int, data: bytes, decoded: object = None) -> None:
        """Publish one message: on the bus (with the publisher's ``decoded`` form, if any),
        and through the middleware while ``remote`` readers there want it; without a bus,
        through the middleware."""
        bus = self._bus
        if bus is None:
            pub.publish(data)
            return
        bus.publish(topic, data, decoded)
        if remote:
            pub.publish(data)

    def _out(self, data: bytes) -> None:
        self._send(self._pub, self._topic, self._remote, data)

    def _out_clock(self, data: bytes) -> None:
        self._send(self._clock_pub, self._clock_topic, self._remote_clock, data)

    def _start(self) -> None:
        if self._bus is not None:
            self._refresh_remote()
        self._running = True
        self._t_start = time.monotonic()
        self._since = self._t_start
        outs, err = self._initial_sample()
        self._k = 0
        self.protocol.start(self._t_start)
        last = self._n == 0 and self._episodes == 1
        # between processes, sample 0's /clock waits for every reader's acknowledgement of
        # sample 0: /clock is best effort, and what goes out before a reader has matched
        # the writer never reaches it (a reader matches the plant's writers up to a second
        # after the plant saw it: a short lockstep run could be over by then, and its bag
        # lacked the first clock messages, or all). A reader that has acknowledged sample
        # 0 knows the /clock writer too (created first: a reader learns of a
        # participant's writers in that order). The acknowledgement takes about 25 ms
        # (the heartbeat period of psmeid_ros/ros/fastdds_profiles.xml)
        self._clock0_deferred = self._bus is None and not last
        self._publish(
            0, outs, err, _FINISHED if last else _RUNNING, clock=not self._clock0_deferred
        )
        if self._clock0_deferred and self._lockstep:
            self._await_first_ack(time.monotonic() + _CLOCK0_ACK_S, time.sleep)
            self._send_clock0()
            # the run's wall time counts from here, as paced runs count from their clock
            self._t_start = time.monotonic()
        self._t_last = self._t_start
        if not self._lockstep and self._n > 0:
            if self._bus is None:
                # the executor's thread (release commands) must get the interpreter within
                # 0.1 ms of asking, not the default 5 ms, while the pacing thread is busy
                # (on the bus the commands come in the pacing thread itself)
                sys.setswitchinterval(_SWITCH_INTERVAL_S)
            self._paced_thread = threading.Thread(
                target=self._paced_loop, name="psmeid_plant_paced", daemon=True
            )
            self._paced_thread.start()

    def _await_first_ack(self, give_up: float, pause: Callable[[float], object]) -> None:
        """Until every reader has acknowledged sample 0, or the monotonic time
        ``give_up`` (polled: a blocking wait_for_all_acked holds the interpreter, and with
        it the executor's thread and the signal handlers, for as long as it waits)."""
        while (
            self._running
            and not self._pub.wait_for_all_acked(_NO_WAIT)
            and time.monotonic() < give_up
        ):
            pause(0.002)

    def _send_clock0(self) -> None:
        """Sample 0's /clock, held back by :meth:`_start`."""
        with self._lock:
            if self._running and self._clock0_deferred:
                self._clock0_deferred = False
                self._out_clock(pack_clock(0))

    # --------------------------------------------------------------- messages
    def _publish(
        self,
        first: int,
        outs: np.ndarray,
        err: np.ndarray,
        last_state: int,
        *,
        clock: bool = True,
    ) -> None:
        """Publish samples first .. first + len - 1 of the episode (the last one flagged
        ``last_state``); on the wire their index runs on across episodes. ``clock``:
        with their /clock message(s)."""
        count = len(err)
        self._sensor.apply_batch(first, outs)
        # published flag: the switch opened before the sample was taken (it opens for the
        # step leaving apply_sample, so sample apply_sample + 1 is the first one flagged),
        # whether the command came early or late
        applied = self.release_applied_sample
        if self.params.damper == "psmeid" and applied is not None:
            rel = np.arange(first, first + count) > applied
        else:
            rel = np.zeros(count, dtype=bool)
        period = self._period_ns
        base = self._base
        states = np.zeros(count, dtype=np.uint8)
        states[-1] = last_state
        if first == 0 and self._episode > 0:
            states[0] = _EPISODE
        if self._batch == 1:
            for i in range(count):
                k = base + first + i
                o = outs[i]
                self._out(
                    pack_plant_sample(
                        k * period,
                        k,
                        float(o[0]),
                        float(o[1]),
                        float(o[2]),
                        float(o[3]),
                        float(o[4]),
                        float(o[5]),
                        float(o[6]),
                        bool(rel[i]),
                        float(err[i]),
                        int(states[i]),
                    )
                )
                if clock and (
                    k % self._clock_every == 0 or (i == count - 1 and last_state != _RUNNING)
                ):
                    self._out_clock(pack_clock(k * period))
            self.messages_published += count
        else:
            g = base + first
            data = pack_plant_batch(g * period, g, period, outs, err, rel, states)
            # the same message decoded (views of its bytes), for every reader on the bus
            decoded = unpack_plant_batch(data) if self._bus is not None else None
            self._send(self._pub, self._topic, self._remote, data, decoded)
            first = g
            last = first + count - 1
            every = self._clock_every
            if clock and (
                last // every != (first - 1) // every or first == 0 or last_state != _RUNNING
            ):
                self._out_clock(pack_clock(last * period))
            self.messages_published += 1
        self.samples_published += count

    def _on_status(self, data: bytes) -> None:
        self.status_received += 1
        k, state, free = status_index_state(data)
        with self._lock:
            if not self._running:
                return
            # an answer to a sample never published, or a repeated one: another trigger
            # (episode-relative indices; the check is exact for a single episode)
            if self._episodes == 1:
                fault = status_fault(k, self._k, self.protocol.status_k)
                if fault is not None:
                    self._fail(fault, publish=True)
                    return
            if self.protocol.on_status(k, state, free, time.monotonic()) and self._lockstep:
                self._try_advance()

    def _on_release(self, msg: ReleaseCommand) -> None:
        with self._lock:
            if int(msg.answers_sample) < self._base:
                return  # a command of an earlier episode, arriving late
            if not self._finishing:
                # the command names its due sample, ahead of the plant: what must have been
                # published is the sample it was detected on
                fault = release_fault(
                    int(msg.detection_sample) - self._base, self._k, self.release is not None
                )
                if fault is not None:
                    self._fail(fault, publish=self._running)
                    return
            act = self.protocol.on_command(int(msg.answers_sample) - self._base)
            if act is None:
                self.get_logger().warning(
                    f"ignoring a second release command (answers sample {msg.answers_sample})"
                )
                return
            self.release = msg
            self.release_applied_sample = act.apply_sample
            if self.params.damper == "psmeid":
                # the switch opens for the step leaving apply_sample (samples integrated
                # ahead of it are redone by the stepper)
                self._stepper.release_step = act.apply_sample * self._m
            self._log(
                f"release command for sample {act.due_sample} (detected at "
                f"{msg.detection_sample}, sent at sample {self._sent_sample(msg)}) "
                f"arrived at sample {act.arrival_sample}: slack {act.slack_samples} sample(s); "
                f"applied leaving sample {act.apply_sample}, {act.late_samples} sample(s) late"
                + (
                    ""
                    if self.params.damper == "psmeid"
                    else f" (damper {self.params.damper}: no switch)"
                )
            )
            if self._lockstep and self._running:
                self._try_advance()

    def _on_release_bytes(self, data: bytes) -> None:
        """A release command on the bus (CDR bytes)."""
        self._on_release(deserialize_message(data, ReleaseCommand))

    def _log(self, text: str) -> None:
        """An info line from the command's path: on the bus the tick writes it
        (:class:`~psmeid_ros.ros.intra.PendingLines`)."""
        if self._bus is None:
            self.get_logger().info(text)
        else:
            self._pending_logs.add(text)

    def _flush_logs(self) -> None:
        self._pending_logs.flush(self.get_logger().info)

    def _sent_sample(self, msg: ReleaseCommand) -> int:
        """The sample at which the trigger sent ``msg`` (its header stamp), in the episode."""
        ns = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
        return ns // self._period_ns - self._base

    # --------------------------------------------------------------- stepping
    def _try_advance(self) -> None:
        """Lockstep: publish what the gate allows, up to samples_per_message at a time.

        On the bus the trigger's status for a message arrives while that message is being
        published (a nested call): the loop here goes on with it, and a slice of
        ``_BUS_SLICE_S`` ends with a trigger of the guard condition, so that the
        executor's timers and the signal checks get their turn.
        """
        if self._advancing:
            return  # called back from inside our own publish: the loop below goes on
        self._advancing = True
        try:
            until = time.monotonic() + _BUS_SLICE_S
            while self._running:
                if self._k >= self._n:
                    if self.protocol.may_leave(self._k):
                        self._finish()
                    return
                count = self.protocol.budget(min(self._batch, self._n - self._k))
                if count <= 0:
                    return
                self._step(count)
                if self._bus is not None and time.monotonic() > until:
                    self._kick.reset()  # the next slice on the next executor turn
                    return
        finally:
            self._advancing = False

    def _advance_slice(self) -> None:
        self._kick.cancel()
        with self._lock:
            if self._running and self._lockstep:
                self._try_advance()

    def _step(self, count: int) -> None:
        """Integrate ``count`` samples and publish them."""
        first = self._k + 1
        outs, err = self._stepper.advance_outputs(count)
        self._k += count
        self.protocol.advanced(self._k)
        self._publish(first, outs, err, _FINISHED if self._k == self._n else _RUNNING)

    def _paced_loop(self) -> None:
        """Paced mode: each message at its due wall time, from absolute deadlines."""
        set_timer_slack(1000)
        # sample 0 is out: start the clock once every reader has it (a reader can match
        # the plant's writer a little after the plant saw its subscription; what went out
        # before that reaches it only through the reliable protocol's repair, 0.1 s and
        # more later), then a short settle for the answers' way back
        self._await_first_ack(time.monotonic() + _START_ACK_S, self._stop.wait)
        self._send_clock0()
        self._stop.wait(_START_SETTLE_S)
        if not self._running:
            return
        with self._lock:
            self._wall_per_sample = self.params.sample_period / self.settings.real_time_factor
            self._t0 = self._t_start = self._t_last = time.monotonic()
        self.get_logger().info(
            f"paced clock started: real-time factor {self.settings.real_time_factor:g}, "
            f"{self._batch} sample(s) per message"
        )
        batch_wall = self._wall_per_sample * self._batch
        compute = 0.0
        try:
            while self._running:
                last_episode = self._episode + 1 >= self._episodes
                if self._k >= self._n:
                    if last_episode:
                        break
                    # the next episode: its sample 0 at its own deadline
                    with self._lock:
                        c0 = time.monotonic()
                        self._next_episode()
                        outs, err = self._initial_sample()
                        self.compute_s.append(time.monotonic() - c0)
                    due = self._t0 + self._base * self._wall_per_sample
                    self._publish_at(due, 0, outs, err, _RUNNING, batch_wall)
                    continue
                count = min(self._batch, self._n - self._k)
                due = self._t0 + (self._base + self._k + count) * self._wall_per_sample
                wait = due - compute - _COMPUTE_LEAD_S - time.monotonic()
                if wait > 0:
                    self._sleep(wait)
                with self._lock:
                    if not self._running:
                        return
                    c0 = time.monotonic()
                    first = self._k + 1
                    outs, err = self._stepper.advance_outputs(count)
                    self._k += count
                    self.protocol.advanced(self._k)
                    spent = time.monotonic() - c0
                    compute = 0.8 * compute + 0.2 * spent
                    self.compute_s.append(spent)
                end = _FINISHED if self._k == self._n and last_episode else _RUNNING
                self._publish_at(due, first, outs, err, end, batch_wall)
        except Exception as exc:  # a failing pacing thread must end the run, not hang it
            with self._lock:
                self._fail(f"paced loop: {type(exc).__name__}: {exc}", publish=False)
            return
        with self._lock:
            if self._running and self._k >= self._n:
                self._finish()

    def _sleep(self, wait: float) -> None:
        """Paced: wait ``wait`` s, or less if the run is stopped. A short wait sleeps
        (about 1 µs of CPU; an Event's wait builds a lock and a condition for each call,
        tens of µs at every batch); a long one waits on the stop event."""
        if wait < _SHORT_WAIT_S:
            time.sleep(wait)
        else:
            self._stop.wait(wait)

    def _publish_at(
        self,
        due: float,
        first: int,
        outs: np.ndarray,
        err: np.ndarray,
        state: int,
        batch_wall: float,
    ) -> None:
        """Paced: publish at the wall time ``due`` (monotonic clock), count a miss."""
        wait = due - time.monotonic()
        if wait > 0:
            self._sleep(wait)
        p0 = time.monotonic()
        with self._lock:
            if not self._running:
                return
            self._publish(first, outs, err, state)
        now = time.monotonic()
        self.publish_s.append(now - p0)
        late = now - due
        self.publish_lateness_s.append(late)
        if late > batch_wall:
            self.deadline_misses += 1
        self._t_last = now

    def _initial_sample(self) -> tuple[np.ndarray, np.ndarray]:
        out = self._stepper.output()
        outs = np.array([[getattr(out, f) for f in OUTPUT_NAMES]])
        return outs, np.array([out.local_error])

    def _record_episode(self) -> None:
        rel, act = self.release, self.protocol.actuation
        self.episode_results.append(
            {
                "episode": self._episode,
                "first_sample": self._base,
                "detection_sample": None if rel is None else int(rel.detection_sample) - self._base,
                "due_sample": None if act is None else act.due_sample,
                "arrival_sample": None if act is None else act.arrival_sample,
                "applied_sample": None if act is None else act.apply_sample,
                "command_slack_samples": None if act is None else act.slack_samples,
                "late_samples": None if act is None else act.late_samples,
            }
        )

    def _next_episode(self) -> None:
        """Reset the plant for the next slam (indices and stamps run on)."""
        self._record_episode()
        self._episode += 1
        self._base += self._n + 1
        self._stepper.reset()
        self.protocol.reset()
        self.protocol.start(time.monotonic())
        self._k = 0
        self.release = None
        self.release_applied_sample = None

    def _on_tick(self) -> None:
        if self._bus is not None:
            self._refresh_remote()
            self._flush_logs()
        if self._running and self._lockstep and self._release_sub and self._status_sub:
            # answers the executor has not handed over yet (see spin.take_pending)
            take_pending(self._release_sub, self._on_release, RELEASE.depth)
            take_pending(self._status_sub, self._on_status, STATUS.depth)
        now = time.monotonic()
        if not self._finishing:
            fault = self._foreign.check(self.count_publishers, now)
            if fault is not None:
                self._fail(fault, publish=self._running)
                return
        if self._finishing:
            # after end_linger, also wait (bounded) until every reader has acknowledged
            # the samples, so that a message lost in transport is repeated before we go
            if now >= self._done_at and (
                now >= self._done_at + ACK_WAIT_S or self._pub.wait_for_all_acked(_NO_WAIT)
            ):
                self._tick.cancel()
                self.done = True
            return
        if not self._running or not self._lockstep:
            return
        with self._lock:
            reason = self.protocol.overdue(now)
            if reason is None:
                return
            if self._k >= self._n:
                self.get_logger().warning(f"lockstep: {reason}; the run is complete anyway")
                self._finish()
                return
            self._fail(f"lockstep: {reason}", publish=True)

    # ----------------------------------------------------------------- ending
    def _fail(self, reason: str, *, publish: bool) -> None:
        self.fault = reason
        self.exit_code = EXIT_FAULT
        self.get_logger().error(f"fault: {reason}")
        print(f"{PLANT_NODE}: fault: {reason}", file=sys.stderr, flush=True)
        if publish and 0 <= self._k < self._n:
            first = self._k + 1
            outs, err = self._stepper.advance_outputs(1)
            self._k += 1
            self._publish(first, outs, err, _FAULT)
        self._finish()

    def _finish(self) -> None:
        if self._finishing:
            return
        if len(self.episode_results) == self._episode:
            self._record_episode()
        self._running = False
        self._finishing = True
        end = self._t_last if not self._lockstep else time.monotonic()
        wall = end - self._t_start if self._t_start else 0.0
        if self._t_start and wall > 0 and self._k > 0:
            sim = (self._base + self._k) * self.params.sample_period  # every episode
            self.achieved_real_time_factor = sim / wall
        if self.fault is None:
            rate = self.samples_published / wall if wall > 0 else 0.0
            self.get_logger().info(
                f"run finished: {self.samples_published} samples in "
                f"{self.messages_published} messages in {wall:.3f} s wall "
                f"({rate:.0f} samples/s)"
                + (
                    ""
                    if self._lockstep
                    else f"; achieved real-time factor {self.achieved_real_time_factor or 0:.4f}, "
                    f"{self.deadline_misses} deadline miss(es)"
                )
            )
        self.run_wall_time_s = wall
        self._done_at = time.monotonic() + self.settings.end_linger

    def result(self) -> dict[str, Any]:
        """End-of-run report (what the launcher reads)."""
        self._flush_logs()
        rel = self.release
        act = self.protocol.actuation
        late = self.publish_lateness_s
        return {
            "samples_published": self.samples_published,
            "messages_published": self.messages_published,
            "samples_per_message": self._batch,
            "release_answers_sample": None if rel is None else int(rel.answers_sample),
            "release_detection_sample": None if rel is None else int(rel.detection_sample),
            "release_sent_sample": None if rel is None else self._sent_sample(rel),
            "release_applied_sample": self.release_applied_sample,
            "release_arrival_sample": None if act is None else act.arrival_sample,
            "command_slack_samples": None if act is None else act.slack_samples,
            "actuation": self.settings.actuation,
            "fault": self.fault,
            "mode": self.settings.mode,
            "run_wall_time_s": self.run_wall_time_s,
            "max_lead": self.protocol.max_lead,
            "real_time_factor": None if self._lockstep else self.settings.real_time_factor,
            "achieved_real_time_factor": self.achieved_real_time_factor,
            "deadline_misses": self.deadline_misses if not self._lockstep else None,
            "publish_lateness_us": None
            if not late
            else {
                "p50": float(np.percentile(late, 50)) * 1e6,
                "p99": float(np.percentile(late, 99)) * 1e6,
                "max": float(np.max(late)) * 1e6,
            },
            "pacing_us_per_message": pacing_summary(
                self.compute_s, self.publish_s, self.run_wall_time_s
            ),
            "realtime": self.realtime_lines,
            "episodes": self.episode_results,
        }

    def shutdown(self) -> None:
        """Stop stepping (idempotent)."""
        self._stop.set()
        with self._lock:
            self._running = False
            if not self._finishing:
                self._finishing = True
        t = self._paced_thread
        if t is not None and t is not threading.current_thread():
            t.join(timeout=1.0)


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
