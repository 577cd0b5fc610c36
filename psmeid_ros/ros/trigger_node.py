"""The trigger node ``psmeid_trigger``: a thin adapter over the pure ``TriggerCore``.

Per received sample (``/psmeid/plant/sample``, or every sample of a
``/psmeid/plant/samples`` batch, in order) it steps the core with the sample index and the
detector input (``wave_force`` in N or ``tip_acceleration`` in m/s^2). It publishes exactly
one ``/psmeid/trigger/release`` per run: with ``send_release: at_detection`` (default) at
the sample the core detects the slam, naming the due sample answers_sample = k_det +
delay_samples (the plant applies it then: time-stamped actuation); with ``when_due`` when
the core returns ACTION_RELEASE (answers_sample = that sample). Then one
``/psmeid/trigger/status`` per message, for its last sample. ``backend: c99`` runs the
firmware's C core (host build, ctypes) instead of the Python one: the same decisions
(``backend: firmware``: the board under QEMU in the loop).
The status carries ``release_free_until``, the last sample no release can answer given
what the core has seen (:meth:`TriggerCore.release_free_until`, >= k):
a lockstep plant integrates on up to it without waiting (lookahead). Stamps are the
sample's own (sim time), so decisions never depend on
the node clock; the node still runs with ``use_sim_time`` on (``/clock``).

``delay_samples`` defaults to round(release_delay_factor * T_w / sample period) from the
physics parameters (``/**``). Before subscribing to the samples the node waits until its
status and release publishers each have ``wait_for_peers`` subscriptions (plant and
logger). It ends after answering the plant's last (FINISHED or FAULT) sample, or, once
samples have arrived, when none has come for ``idle_timeout`` s of wall time (the plant is
gone): one ``psmeid_trigger: fault: ...`` line and exit status 3.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np
from psmeid_msgs.msg import PlantSample, PlantSampleBatch, ReleaseCommand, TriggerStatus
from rclpy.clock import Clock as RosClock
from rclpy.clock import ROSClock
from rclpy.clock_type import ClockType
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.subscription import Subscription
from rclpy.time import Time
from rclpy.timer import Timer

from psmeid_ros.bag.cdr import (
    PlantBatch,
    pack_release_command,
    pack_trigger_status,
    stamp_ns,
    unpack_plant_batch,
    unpack_plant_sample,
)
from psmeid_ros.errors import FirmwareError, ParameterError
from psmeid_ros.integrity import PublisherWatch
from psmeid_ros.interfaces.topics import CLOCK, RELEASE, SAMPLE, SAMPLES, STATUS
from psmeid_ros.params.nodes import TriggerSettings
from psmeid_ros.params.physics import PlantParams
from psmeid_ros.params.run_config import RunConfig
from psmeid_ros.params.sources import split_physics
from psmeid_ros.params.table import TRIGGER_NODE
from psmeid_ros.ros.intra import LocalBus, PendingLines
from psmeid_ros.ros.params import declare_node_parameters, received_parameters
from psmeid_ros.ros.qos import publisher_qos, subscriber_qos
from psmeid_ros.ros.spin import EXIT_FAULT, EXIT_OK, main_for, take_pending
from psmeid_ros.rt import apply_realtime
from psmeid_ros.trigger.core import (
    ACTION_RELEASE,
    STATE_ARMED,
    STATE_DETECTED,
    STATE_RELEASED,
    TriggerCore,
    TriggerParams,
)

__all__ = ["ACK_WAIT_S", "END_LINGER_S", "TriggerNode", "main", "make_core"]

_RUNNING = PlantSample.STATE_RUNNING
_EPISODE = PlantSample.STATE_EPISODE
#: Time the node stays up after answering the last sample, s (wall).
END_LINGER_S = 0.2
#: Then the longest wait for the readers to acknowledge every answer, s (wall).
ACK_WAIT_S = 2.0
_NO_WAIT = Duration(seconds=0)
#: An idle_timeout must hold this much longer before the node acts on it, s (wall).
CONFIRM_S = 0.1
#: On the intra-process bus the node clock follows /clock in steps of this much sim time.
_BUS_CLOCK_NS = 1_000_000


class TriggerNode(Node):
    """Detects the slam in the plant samples and commands the release once.

    Args:
        context: rclpy context (default: the global one).
        cli_args: this node's ROS arguments.
        config: the run's configuration (then the arguments' parameters are not read).

    Raises:
        ParameterError: a bad trigger or physics parameter.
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
            TRIGGER_NODE,
            context=context,
            cli_args=list(cli_args) if cli_args is not None else None,
            automatically_declare_parameters_from_overrides=config is None,
        )
        self._steady = RosClock(clock_type=ClockType.STEADY_TIME)
        source = f"ROS parameters of {TRIGGER_NODE}"
        if config is None:
            given = received_parameters(self)
            physics, own = split_physics(given, TRIGGER_NODE, source)
            plant = PlantParams.from_mapping(physics, source=source, check_stability=False)
            try:
                self.params = TriggerParams.from_mapping(
                    own, default_delay=plant.release_delay_samples
                )
            except ParameterError as exc:
                raise ParameterError(exc.key, exc.value, exc.allowed, source) from None
            self.settings = TriggerSettings.from_mapping(own, source)
        else:  # the run's configuration, validated once
            given = dict(config.nodes[TRIGGER_NODE].values)
            plant = config.nodes[TRIGGER_NODE].physics
            self.params = TriggerParams(**config.trigger_core)
            self.settings = config.trigger
        declare_node_parameters(self, TRIGGER_NODE, given, on_change=self._on_parameters)
        for line in apply_realtime(
            self.settings.cpu_affinity, self.settings.thread_priority, self.settings.lock_memory
        ):
            self.get_logger().info(line)
        self.set_parameters([Parameter("use_sim_time", Parameter.Type.BOOL, True)])
        self.core = make_core(self.params, self.settings)
        self.step_latency_s: list[float] = []
        self._at_detection = self.settings.send_release == "at_detection"
        self._period_ns = plant.sample_period_ns
        self._delay_s = self.params.delay_samples * plant.sample_period
        self._wave = self.params.detector_signal == "wave_force"
        self.done = False
        self.exit_code = EXIT_OK
        self.fault: str | None = None
        self.samples_received = 0
        self.releases_sent = 0
        self._last_rx = 0.0
        self._idle_since: float | None = None
        self._release_pub = self.create_publisher(
            ReleaseCommand, RELEASE.name, publisher_qos(RELEASE)
        )
        self._status_pub = self.create_publisher(TriggerStatus, STATUS.name, publisher_qos(STATUS))
        #: intra-process delivery (one process; see psmeid_ros.ros.intra)
        self._bus = bus
        self._remote_status = self._remote_release = 0  # bus: readers outside it
        self._status_topic = self._status_pub.topic_name
        self._batch_topic = self.resolve_topic_name(SAMPLES.name)
        self._clock_ns = -_BUS_CLOCK_NS
        self._pending_logs = PendingLines()  # bus: info lines the idle check writes
        if bus is not None:
            # the node clock follows /clock from the bus (rclpy's TimeSource subscription
            # stays, and gets nothing: the plant publishes /clock to the middleware only
            # for readers outside the bus)
            clock_topic = self.resolve_topic_name(CLOCK.name)
            bus.note_middleware_reader(clock_topic)
            bus.subscribe(clock_topic, self._on_clock)
        # another run or a rogue publisher on this domain: a fault, never a mixed run
        self._foreign = PublisherWatch(
            {
                self.resolve_topic_name(SAMPLE.name): 1,
                self.resolve_topic_name(SAMPLES.name): 1,
                self._status_pub.topic_name: 1,
                self._release_pub.topic_name: 1,
            }
        )
        self._sub: Subscription[PlantSample] | None = None
        self._batch_sub: Subscription[PlantSampleBatch] | None = None
        self._done_at: float | None = None
        self._end_timer: Timer | None = None
        self._wait_timer = self.create_timer(0.01, self._wait_for_peers, clock=self._steady)
        self._idle_timer = self.create_timer(0.1, self._check_idle, clock=self._steady)
        self.get_logger().info(
            f"detector {self.params.detector_signal} > {self.params.threshold:g} for "
            f"{self.params.debounce} samples, release {self.params.delay_samples} samples later; "
            f"commands on {self._release_pub.topic_name}, status on {self._status_pub.topic_name}"
        )

    def _on_parameters(self, changed: dict[str, Any]) -> None:
        """Run-time sets accepted by the declared parameters' check (idle_timeout)."""
        fields = {k: v for k, v in changed.items() if k == "idle_timeout"}
        self.settings = dataclasses.replace(self.settings, **fields)
        self.get_logger().info(f"parameters set: {changed}")

    def _readers(self, pub: Any) -> int:
        n = int(pub.get_subscription_count())
        if self._bus is not None:
            n += self._bus.count(pub.topic_name)
        return n

    def _refresh_remote(self) -> None:
        """Bus: whether readers outside the bus want the answers."""
        self._remote_status = self._status_pub.get_subscription_count()
        self._remote_release = self._release_pub.get_subscription_count()

    def _flush_logs(self) -> None:
        self._pending_logs.flush(self.get_logger().info)

    def _on_clock(self, data: bytes) -> None:
        """/clock on the bus: the node's sim time (what rclpy's TimeSource would set), at
        most every ``_BUS_CLOCK_NS`` of sim time (the node clock only stamps log lines:
        decisions go by the samples' own stamps)."""
        ns = stamp_ns(data)
        if ns - self._clock_ns >= _BUS_CLOCK_NS or ns < self._clock_ns:
            self._clock_ns = ns
            clock = self.get_clock()
            if isinstance(clock, ROSClock):
                clock.set_ros_time_override(Time(nanoseconds=ns, clock_type=ClockType.ROS_TIME))

    def _wait_for_peers(self) -> None:
        need = self.settings.wait_for_peers
        if self._readers(self._status_pub) >= need and self._readers(self._release_pub) >= need:
            self._wait_timer.cancel()
            if self._bus is not None:
                self._refresh_remote()
                self._bus.subscribe(self.resolve_topic_name(SAMPLE.name), self._on_sample)
                self._bus.subscribe(self.resolve_topic_name(SAMPLES.name), self._on_batch)
                return
            self._sub = self.create_subscription(
                PlantSample, SAMPLE.name, self._on_sample, subscriber_qos(SAMPLE), raw=True
            )
            self._batch_sub = self.create_subscription(
                PlantSampleBatch,
                SAMPLES.name,
                self._on_batch,
                subscriber_qos(SAMPLES),
                raw=True,
            )

    def _on_sample(self, data: bytes) -> None:
        if self.done:
            return
        self.samples_received += 1
        self._last_rx = time.monotonic()
        stamp, k, _, _, acc, wave, _, _, _, _, _, plant_state = unpack_plant_sample(data)
        if plant_state == _EPISODE:
            self._rearm()  # a new episode: the plant was reset
        if self._decide(k, wave if self._wave else acc):
            self._answer(stamp, k, plant_state)

    def _on_batch(self, data: bytes) -> None:
        if self.done:
            return
        b = self._bus.decoded(self._batch_topic, data) if self._bus is not None else None
        if not isinstance(b, PlantBatch):
            b = unpack_plant_batch(data)
        if b.count == 0:
            return
        self.samples_received += b.count
        self._last_rx = time.monotonic()
        column = b.floats[3 if self._wave else 2]
        first = b.first_sample_index
        episode = set(np.nonzero(b.plant_state == _EPISODE)[0].tolist())
        run = getattr(self.core, "run", None)  # the C core: a batch per call
        if run is not None:
            if not self._run_batch(run, first, column, episode):
                return
            last = first + b.count - 1
            self._answer(
                b.stamp_ns + (b.count - 1) * b.sample_period_ns, last, int(b.plant_state[-1])
            )
            return
        values = column.tolist()
        skip = getattr(self.core, "skip_quiet", None)  # the Python core's quiet stretches
        i, n = 0, len(values)
        while i < n:
            if i in episode:
                self._rearm()  # a new episode from this sample on
                episode.discard(i)
                if not self._decide(first + i, values[i]):
                    return
                i += 1
                continue
            if skip is not None:
                stop = min((e for e in episode if e > i), default=n)
                j = skip(first + i, column[i:stop])
                if j:
                    i += j
                    continue
            if not self._decide(first + i, values[i]):
                return
            i += 1
        last = first + b.count - 1
        self._answer(b.stamp_ns + (b.count - 1) * b.sample_period_ns, last, int(b.plant_state[-1]))

    def _run_batch(
        self, run: Callable[[int, Any], tuple[int, int]], first: int, column: Any, episode: set[int]
    ) -> bool:
        """Step a batch's samples through ``run`` (the C core's ``trigger_step_run``): a
        call steps on to the first sample that changes the state or asks for an action,
        which is then acted on as :meth:`_decide` acts on it. Returns False on a fault."""
        core = self.core
        i, n = 0, len(column)
        while i < n:
            if i in episode:
                self._rearm()
                episode.discard(i)
                if not self._decide(first + i, float(column[i])):
                    return False
                i += 1
                continue
            stop = min((e for e in episode if e > i), default=n)
            before = core.state
            t0 = time.perf_counter()
            m, action = run(first + i, column[i:stop])
            dt = (time.perf_counter() - t0) / m
            self.step_latency_s.extend([dt] * m)  # per sample: the call's mean
            i += m
            self._acted(before, action, first + i - 1)
        return True

    def _rearm(self) -> None:
        """A new episode: back to ARMED with no history."""
        reset = getattr(self.core, "reset", None)
        if reset is None:
            raise FirmwareError(f"backend {self.settings.backend} cannot re-arm for episodes")
        reset()

    def _decide(self, k: int, x: float) -> bool:
        """Step the core with sample k; send the release command when it is time to.
        Returns False when the decider failed (the node then ends with a fault)."""
        core = self.core
        before = core.state
        t0 = time.perf_counter()
        try:
            action = core.step(k, x)
        except FirmwareError as exc:  # the board in the loop went fail-safe or died
            self.fault = str(exc)
            self.get_logger().error(f"fault: {self.fault}")
            print(f"{TRIGGER_NODE}: fault: {self.fault}", file=sys.stderr, flush=True)
            self.exit_code = EXIT_FAULT
            self.done = True
            return False
        self.step_latency_s.append(time.perf_counter() - t0)
        self._acted(before, action, k)
        return True

    def _acted(self, before: int, action: int, k: int) -> None:
        """After the core stepped sample ``k`` from state ``before``: the release command,
        at the detection (naming its due sample) or when due (``send_release``)."""
        if self._at_detection:
            if before == STATE_ARMED and self.core.state in (STATE_DETECTED, STATE_RELEASED):
                self._send(self.core.k_det + self.params.delay_samples, k)
        elif action == ACTION_RELEASE:
            self._send(k, k)

    def _send(self, due: int, k: int) -> None:
        core = self.core
        cmd = ReleaseCommand()
        cmd.header.stamp.sec, cmd.header.stamp.nanosec = divmod(k * self._period_ns, 1_000_000_000)
        cmd.answers_sample = due  # sent at sample k: the header stamp says so
        cmd.detection_sample = core.k_det
        sec, nsec = divmod(core.k_det * self._period_ns, 1_000_000_000)
        cmd.detection_stamp.sec = sec
        cmd.detection_stamp.nanosec = nsec
        cmd.delay_samples = self.params.delay_samples
        cmd.delay = self._delay_s
        if self._bus is None:
            self._release_pub.publish(cmd)
        else:
            data = pack_release_command(
                k * self._period_ns,
                due,
                core.k_det,
                core.k_det * self._period_ns,
                self.params.delay_samples,
                self._delay_s,
            )
            self._bus.publish(self._release_pub.topic_name, data)
            if self._remote_release:
                self._release_pub.publish(cmd)
        self.releases_sent += 1
        line = (
            f"slam detected at sample {core.k_det}; release command for sample {due} "
            f"sent at sample {k}"
        )
        if self._bus is None:
            self.get_logger().info(line)
        else:  # written by the idle check (see PlantNode._log)
            self._pending_logs.add(line)

    def _answer(self, stamp: int, k: int, plant_state: int) -> None:
        """The status for sample k (the last of a message) and the end of the run."""
        core = self.core
        data = pack_trigger_status(
            stamp,
            k,
            core.state,
            core.value,
            core.count,
            core.delay_remaining,
            core.faults,
            core.release_free_until(),
        )
        if self._bus is None:
            self._status_pub.publish(data)
        else:
            self._bus.publish(self._status_topic, data)
            if self._remote_status:
                self._status_pub.publish(data)
        if plant_state not in (_RUNNING, _EPISODE) and self._done_at is None:
            # stay up a little so that the reliable writers can repeat what was lost
            self._done_at = time.monotonic() + END_LINGER_S
            self._end_timer = self.create_timer(0.02, self._on_end_timer, clock=self._steady)

    def _check_idle(self) -> None:
        self._flush_logs()
        if self._bus is not None and self._wait_timer.is_canceled():
            self._refresh_remote()
        if self._sub is not None and not self.done:
            # samples the executor has not handed over yet (see spin.take_pending)
            take_pending(self._sub, self._on_sample, SAMPLE.depth)
        if self._batch_sub is not None and not self.done:
            take_pending(self._batch_sub, self._on_batch, SAMPLES.depth)
        if not self.done and self._done_at is None:
            fault = self._foreign.check(self.count_publishers, time.monotonic())
            if fault is not None:
                self.fault = fault
                self.get_logger().error(f"fault: {fault}")
                print(f"{TRIGGER_NODE}: fault: {fault}", file=sys.stderr, flush=True)
                self.exit_code = EXIT_FAULT
                self.done = True
                return
        limit = self.settings.idle_timeout
        if self.done or self._done_at is not None or not self.samples_received or limit <= 0:
            return
        now = time.monotonic()
        if now - self._last_rx <= limit:
            self._idle_since = None
        elif self._idle_since is None or now - self._idle_since < CONFIRM_S:
            # confirm a little later: after a stall of this process, samples waiting in
            # its queue are taken first
            self._idle_since = self._idle_since or now
        else:
            self.fault = (
                f"no plant sample for idle_timeout = {limit:g} s after sample "
                f"{self.core.k_last} (is psmeid_plant running?); stopping"
            )
            self.get_logger().error(f"fault: {self.fault}")
            print(f"{TRIGGER_NODE}: fault: {self.fault}", file=sys.stderr, flush=True)
            self.exit_code = EXIT_FAULT
            self.done = True

    def _on_end_timer(self) -> None:
        now = time.monotonic()
        if self._done_at is None or now < self._done_at:
            return
        # also wait (bounded) until every reader acknowledged the answers
        acked = now >= self._done_at + ACK_WAIT_S or (
            self._status_pub.wait_for_all_acked(_NO_WAIT)
            and self._release_pub.wait_for_all_acked(_NO_WAIT)
        )
        if acked:
            if self._end_timer is not None:
                self._end_timer.cancel()
            self.done = True

    def latency_summary(self) -> str:
        """One line: the decider and its answer time per sample (wall, step call only)."""
        lat = sorted(self.step_latency_s)
        if not lat:
            return f"backend {self.settings.backend}: no samples"
        p99 = lat[min(len(lat) - 1, int(0.99 * len(lat)))]
        line = (
            f"backend {self.settings.backend}: {len(lat)} samples, step latency mean "
            f"{1e6 * sum(lat) / len(lat):.1f} us, p99 {1e6 * p99:.1f} us,"
            f" max {1e6 * lat[-1]:.1f} us"
        )
        slack = sorted(getattr(self.core, "slack_us", []))
        if slack:  # the board's deadline slack per sample (firmware backend)
            line += (
                f"; board deadline slack min {slack[0]:.2f} us,"
                f" p99 {slack[int(0.01 * (len(slack) - 1))]:.2f} us"
            )
        return line

    def shutdown(self) -> None:
        """Log the latency line, end a firmware board in the loop (idempotent)."""
        if not getattr(self, "_shut", False):
            self._shut = True
            self._flush_logs()
            self.get_logger().info(self.latency_summary())
            close = getattr(self.core, "close", None)
            if close is not None:
                close()
        self.done = True


class StepCore(Protocol):
    """What the node needs of a decider: TriggerCore's step and state attributes."""

    state: int
    faults: int
    count: int
    k_det: int
    k_last: int
    value: float

    def step(self, k: int, x: float) -> int: ...
    @property
    def delay_remaining(self) -> int: ...
    def release_free_until(self) -> int: ...


def make_core(params: TriggerParams, settings: TriggerSettings) -> StepCore:
    """The decider behind the node: the Python core or the firmware board in the loop.

    Every sample the node receives (one by one or, later, out of a batch) goes through
    ``step``; the board's answers come back with the same attributes, so the node's
    messages do not depend on the backend.
    """
    if settings.backend == "firmware":
        from psmeid_ros.firmware.pil import PilBoard

        return PilBoard(params, board=settings.firmware_board)
    if settings.backend == "c99":  # the firmware's C core built for the host, ctypes
        from psmeid_ros.firmware.host import load_host_core

        return load_host_core(params)
    return TriggerCore(params)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the trigger process."""
    return main_for(lambda ctx: TriggerNode(context=ctx), TRIGGER_NODE, argv)


if __name__ == "__main__":
    from psmeid_ros.ros.spin import exit_process  # skips the interpreter's slow teardown

    exit_process(main())
