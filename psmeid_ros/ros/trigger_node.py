"""The trigger node ``psmeid_trigger``: a thin adapter over the pure
:class:`~psmeid_ros.runtime.trigger.TriggerRuntime` and its decider (``TriggerCore``).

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
sample's own (sim time), so decisions never depend on the node clock. The node runs with
``use_sim_time`` on, and its clock follows the samples' stamps (in steps of
:data:`_CLOCK_STEP_NS` of sim time): it has no ``/clock`` subscription (rclpy's TimeSource
would make one and run a callback per ``/clock`` message, for a clock that only stamps
log lines).

``delay_samples`` defaults to round(release_delay_factor * T_w / sample period) from the
physics parameters (``/**``). Before subscribing to the samples the node waits until its
status and release publishers each have ``wait_for_peers`` subscriptions (plant and
logger) of its run (:mod:`psmeid_ros.ros.identity`), and refuses another run's nodes on its
topics. It ends after answering the plant's last (FINISHED or FAULT) sample, or, once
samples have arrived, when none has come for ``idle_timeout`` s of wall time (the plant is
gone): one ``psmeid_trigger: fault: ...`` line and exit status 3.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from typing import Any

from psmeid_msgs.msg import PlantSample, PlantSampleBatch, ReleaseCommand, TriggerStatus
from rclpy.clock import ROSClock
from rclpy.clock_type import ClockType
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.parameter import Parameter
from rclpy.subscription import Subscription
from rclpy.time import Time
from rclpy.timer import Timer

from psmeid_ros.bag.cdr import PlantBatch, pack_release_command, stamp_ns, unpack_plant_batch
from psmeid_ros.errors import ParameterError
from psmeid_ros.interfaces.topics import RELEASE, SAMPLE, SAMPLES, STATUS
from psmeid_ros.params.nodes import TriggerSettings
from psmeid_ros.params.physics import PlantParams
from psmeid_ros.params.run_config import RunConfig
from psmeid_ros.params.sources import split_physics
from psmeid_ros.params.table import TRIGGER_NODE
from psmeid_ros.ros.graph import shadow_subscription
from psmeid_ros.ros.identity import RunWatch
from psmeid_ros.ros.intra import LocalBus, PendingLines
from psmeid_ros.ros.params import declare_node_parameters
from psmeid_ros.ros.qos import publisher_qos, subscriber_qos
from psmeid_ros.ros.spin import RunNode, main_for, take_pending
from psmeid_ros.runtime.trigger import TriggerPorts, TriggerRuntime, make_core
from psmeid_ros.trigger.core import TriggerParams

__all__ = ["TriggerNode", "main"]

_NO_WAIT = Duration(seconds=0)
#: The node clock follows the samples' stamps in steps of this much sim time, ns.
_CLOCK_STEP_NS = 1_000_000


class TriggerNode(RunNode):
    """Detects the slam in the plant samples and commands the release once.

    Args:
        context: rclpy context (default: the global one).
        cli_args: this node's ROS arguments.
        config: the run's configuration (then the arguments' parameters are not read).

    Raises:
        ParameterError: a bad trigger or physics parameter.
    """

    runtime: TriggerRuntime

    def __init__(
        self,
        *,
        context: Context | None = None,
        cli_args: Sequence[str] | None = None,
        bus: LocalBus | None = None,
        config: RunConfig | None = None,
    ):
        super().__init__(TRIGGER_NODE, context=context, cli_args=cli_args, config=config)
        source = self.param_source
        given = self.given_parameters(config)
        if config is None:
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
            plant = config.nodes[TRIGGER_NODE].physics
            self.params = TriggerParams(**config.trigger_core)
            self.settings = config.trigger
        declare_node_parameters(self, TRIGGER_NODE, given, on_change=self._on_parameters)
        self.apply_realtime_settings(self.settings)
        # the clock is set from the samples' stamps (_follow): rclpy's TimeSource lets go
        # of the node first, so that use_sim_time on makes no /clock subscription (and a
        # run-time set of it, true as the node's check allows, none either)
        self._time_source.detach_node()
        self.set_parameters([Parameter("use_sim_time", Parameter.Type.BOOL, True)])
        core = make_core(self.params, self.settings)
        self._period_ns = plant.sample_period_ns
        self._delay_s = self.params.delay_samples * plant.sample_period
        self._release_pub = self.create_publisher(
            ReleaseCommand, RELEASE.name, publisher_qos(RELEASE)
        )
        self._status_pub = self.create_publisher(TriggerStatus, STATUS.name, publisher_qos(STATUS))
        #: intra-process delivery (one process; see psmeid_ros.ros.intra)
        self._bus = bus
        self._remote_status = self._remote_release = 0  # bus: readers outside it
        self._status_topic = self._status_pub.topic_name
        self._release_topic = self._release_pub.topic_name
        self._batch_topic = self.resolve_topic_name(SAMPLES.name)
        self._clock_ns = -_CLOCK_STEP_NS
        self._pending_logs = PendingLines()  # info lines the idle check writes
        #: the run itself: decisions, answers, idle timeout, end (pure)
        self.runtime = TriggerRuntime(
            core,
            self.params,
            backend=self.settings.backend,
            send_release=self.settings.send_release,
            idle_timeout=self.settings.idle_timeout,
            ports=TriggerPorts(
                status=self._out_status,
                release=self._out_release,
                all_acked=self._all_acked,
                ended=self._on_ended,
                note=self._log,
                fault=self._fault_line,
            ),
        )
        self.core = core
        # another run or a rogue publisher on this domain: a fault, never a mixed run
        self._foreign = RunWatch(
            self,
            {
                self.resolve_topic_name(SAMPLE.name): 1,
                self.resolve_topic_name(SAMPLES.name): 1,
                self._status_pub.topic_name: 1,
                self._release_pub.topic_name: 1,
            },
        )
        self._sub: Subscription[PlantSample] | None = None
        self._batch_sub: Subscription[PlantSampleBatch] | None = None
        self._end_timer: Timer | None = None
        self._shut = False
        self._wait_timer = self.create_timer(0.01, self._wait_for_peers, clock=self._steady)
        self._idle_timer = self.create_timer(0.1, self._check_idle, clock=self._steady)
        self.get_logger().info(
            f"detector {self.params.detector_signal} > {self.params.threshold:g} for "
            f"{self.params.debounce} samples, release {self.params.delay_samples} samples later; "
            f"commands on {self._release_pub.topic_name}, status on {self._status_pub.topic_name}"
        )

    # ------------------------------------------------------- the run's state
    @property
    def samples_received(self) -> int:
        return self.runtime.samples_received

    @property
    def releases_sent(self) -> int:
        return self.runtime.releases_sent

    def _on_parameters(self, changed: dict[str, Any]) -> None:
        """Run-time sets accepted by the declared parameters' check (idle_timeout)."""
        fields = {k: v for k, v in changed.items() if k == "idle_timeout"}
        self.settings = dataclasses.replace(self.settings, **fields)
        self.runtime.idle_timeout = self.settings.idle_timeout
        self.get_logger().info(f"parameters set: {changed}")

    def _readers(self, pub: Any) -> int:
        """Readers of an answer topic: on the bus, or this run's through the middleware
        (:func:`~psmeid_ros.ros.identity.counted_readers`)."""
        n = int(pub.get_subscription_count())
        if self._bus is not None:
            return self._bus.remote(pub.topic_name, n) + self._bus.count(pub.topic_name)
        return self._foreign.graph.readers(pub.topic_name, n)

    def _refresh_remote(self) -> None:
        """Bus: whether readers outside the bus want the answers."""
        assert self._bus is not None
        bus, status, release = self._bus, self._status_pub, self._release_pub
        self._remote_status = bus.remote(status.topic_name, status.get_subscription_count())
        self._remote_release = bus.remote(release.topic_name, release.get_subscription_count())

    def _log(self, text: str) -> None:
        """An info line from a sample's path: the idle check writes it (rclpy's logger
        looks up its caller's source line, about half a millisecond a line, which would
        hold up the answers at every slam; see PendingLines)."""
        self._pending_logs.add(text)

    def _flush_logs(self) -> None:
        self._pending_logs.flush(self.get_logger().info)

    def _follow(self, ns: int) -> None:
        """The node's sim time from a sample's stamp ``ns`` (what rclpy's TimeSource would
        set from /clock), at most every ``_CLOCK_STEP_NS`` of sim time (the node clock
        only stamps log lines: decisions go by the samples' own stamps)."""
        if ns - self._clock_ns >= _CLOCK_STEP_NS or ns < self._clock_ns:
            self._clock_ns = ns
            clock = self.get_clock()
            if isinstance(clock, ROSClock):
                clock.set_ros_time_override(Time(nanoseconds=ns, clock_type=ClockType.ROS_TIME))

    def _wait_for_peers(self) -> None:
        foreign = self._foreign.graph.foreign()  # another run on this domain: refused
        if foreign is not None:
            self._wait_timer.cancel()
            self.runtime.fail(foreign)
            return
        need = self.settings.wait_for_peers
        if self._readers(self._status_pub) >= need and self._readers(self._release_pub) >= need:
            self._wait_timer.cancel()
            if self._bus is not None:
                self._refresh_remote()
                bus = self._bus
                sample, samples = (self.resolve_topic_name(t.name) for t in (SAMPLE, SAMPLES))
                bus.subscribe(sample, self._on_sample)
                bus.subscribe(samples, self._on_batch)
                self._shadows = [  # the graph shows the trigger reading them (ros/graph.py)
                    shadow_subscription(self, PlantSample, sample, subscriber_qos(SAMPLE), bus),
                    shadow_subscription(
                        self, PlantSampleBatch, samples, subscriber_qos(SAMPLES), bus
                    ),
                ]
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

    # --------------------------------------------------------------- messages
    def _on_sample(self, data: bytes) -> None:
        self._follow(stamp_ns(data))
        self.runtime.on_sample(data)

    def _on_batch(self, data: bytes) -> None:
        rt = self.runtime
        if rt.done:
            return
        b = self._bus.decoded(self._batch_topic, data) if self._bus is not None else None
        if not isinstance(b, PlantBatch):
            b = unpack_plant_batch(data)
        self._follow(b.stamp_ns)
        rt.on_batch(b)

    def _out_status(self, data: bytes) -> None:
        if self._bus is None:
            self._status_pub.publish(data)
        else:
            self._bus.publish(self._status_topic, data)
            if self._remote_status:
                self._status_pub.publish(data)

    def _out_release(self, k: int, due: int, k_det: int) -> None:
        """The release command, sent at sample ``k``, due leaving ``due``, detected at
        ``k_det``."""
        period = self._period_ns
        delay = self.params.delay_samples
        if self._bus is not None:
            data = pack_release_command(
                k * period, due, k_det, k_det * period, delay, self._delay_s
            )
            self._bus.publish(self._release_topic, data)
            if not self._remote_release:
                return
        cmd = ReleaseCommand()
        cmd.header.stamp.sec, cmd.header.stamp.nanosec = divmod(k * period, 1_000_000_000)
        cmd.answers_sample = due  # sent at sample k: the header stamp says so
        cmd.detection_sample = k_det
        cmd.detection_stamp.sec, cmd.detection_stamp.nanosec = divmod(k_det * period, 1_000_000_000)
        cmd.delay_samples = delay
        cmd.delay = self._delay_s
        self._release_pub.publish(cmd)

    def _all_acked(self) -> bool:
        return bool(
            self._status_pub.wait_for_all_acked(_NO_WAIT)
            and self._release_pub.wait_for_all_acked(_NO_WAIT)
        )

    # ------------------------------------------------------------------ ending
    def _on_ended(self) -> None:
        self._end_timer = self.create_timer(0.02, self._on_end_timer, clock=self._steady)

    def _check_idle(self) -> None:
        rt = self.runtime
        self._flush_logs()
        if self._bus is not None and self._wait_timer.is_canceled():
            self._refresh_remote()
        if self._sub is not None and not rt.done:
            # samples the executor has not handed over yet (see spin.take_pending)
            take_pending(self._sub, self._on_sample, SAMPLE.depth)
        if self._batch_sub is not None and not rt.done:
            take_pending(self._batch_sub, self._on_batch, SAMPLES.depth)
        if not rt.done:
            # after the last answer, only a surplus publisher still waiting for its node's
            # name is said
            if not rt.ended:
                fault = self._foreign.check(self.count_publishers, time.monotonic())
            else:
                fault = self._foreign.settle()
            if fault is not None:
                rt.fail(fault)
                return
        rt.check_idle(time.monotonic())

    def _on_end_timer(self) -> None:
        if self.runtime.may_go(time.monotonic()) and self._end_timer is not None:
            self._end_timer.cancel()

    def latency_summary(self) -> str:
        """One line: the decider and its answer time per sample (wall, step call only)."""
        return self.runtime.latency_summary()

    def shutdown(self) -> None:
        """Log the latency line, end a firmware board in the loop (idempotent)."""
        if not self._shut:
            self._shut = True
            self._flush_logs()
            self.get_logger().info(self.latency_summary())
            self.runtime.close()
        self.runtime.done = True


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the trigger process."""
    return main_for(lambda ctx: TriggerNode(context=ctx), TRIGGER_NODE, argv)


if __name__ == "__main__":
    from psmeid_ros.ros.spin import exit_process  # skips the interpreter's slow teardown

    exit_process(main())
