"""The plant node ``psmeid_plant``: the beam–wave–damper model on fixed DP5 steps.

Publishes ``/psmeid/plant/sample`` (psmeid_msgs/PlantSample) once per sample and
``/clock`` with every ``clock_every``-th sample (default 10: a 10 kHz sim clock) and the
last; sample k is stamped k * sample_period_ns (integer ns of sim time, t = 0 at first
contact). Listens to ``/psmeid/trigger/status`` and ``/psmeid/trigger/release``.

Modes (parameter ``mode``):

- ``lockstep`` (default): the plant integrates on from sample k only once the trigger has
  ruled out a release answering k: its status for k, or an earlier status whose
  ``release_free_until`` >= k (lookahead: before a detection the trigger knows that no
  release can come for debounce + delay_samples samples). Once a status says RELEASED,
  the release command must have arrived too. So the run equals the offline simulation
  whatever the CPU speed, while up to ``LOOKAHEAD_MAX`` samples are in flight. A silent
  trigger for ``status_timeout`` s ends the run: one more sample flagged STATE_FAULT, a
  clear log line, exit code 3.
- ``paced``: free-running at ``real_time_factor`` sim seconds per wall second; a release
  is applied when it arrives and its lateness (applied vs commanded sample) is reported.

A release command answering sample k is applied before integrating from the sample the
plant is at (k in lockstep): the switch is open for the step leaving it, as in
``simulate(params, release_step=k * steps_per_sample)``. The last sample carries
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
import time
from collections.abc import Sequence
from typing import Any

from psmeid_msgs.msg import PlantSample, ReleaseCommand, TriggerStatus
from rclpy.clock import Clock as RosClock
from rclpy.clock_type import ClockType
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from psmeid_ros.bag.cdr import pack_clock, pack_plant_sample, status_index_state
from psmeid_ros.config import PLANT_NODE, split_physics
from psmeid_ros.integrity import PublisherWatch, release_fault, status_fault
from psmeid_ros.interfaces.topics import CLOCK, RELEASE, SAMPLE, STATUS
from psmeid_ros.model.beam import modal_reduction
from psmeid_ros.model.params import PlantParams
from psmeid_ros.model.plant import Plant
from psmeid_ros.model.sensor import SensorModel
from psmeid_ros.model.simulate import resolve_params
from psmeid_ros.model.stepper import SampleOutput, Stepper
from psmeid_ros.ros.params import declare_node_parameters, parameter_overrides
from psmeid_ros.ros.qos import publisher_qos, subscriber_qos
from psmeid_ros.ros.settings import PLANT_RESULT_PREFIX, PlantSettings
from psmeid_ros.ros.spin import (
    EXIT_FAULT,
    EXIT_OK,
    SuiteNode,
    main_for,
    take_pending,
)

__all__ = ["ACK_WAIT_S", "LOOKAHEAD_MAX", "PlantNode", "main"]

_RUNNING = PlantSample.STATE_RUNNING
_FINISHED = PlantSample.STATE_FINISHED
_FAULT = PlantSample.STATE_FAULT
_TRIGGER_RELEASED = TriggerStatus.STATE_RELEASED
#: Timer period of paced mode, s (wall).
_PACED_TICK_S = 0.001
#: Longest wait, after end_linger, for the readers to acknowledge every sample, s (wall).
ACK_WAIT_S = 2.0
_NO_WAIT = Duration(seconds=0)
#: A timeout must hold this much longer before the node acts on it, s (wall).
_CONFIRM_S = 0.05
#: Lockstep: at most this many samples published beyond the last trigger status received
#: (so that the plant cannot run away from its readers after the release).
LOOKAHEAD_MAX = 64


class PlantNode(Node):
    """Integrates one run and publishes it sample by sample (see the module docstring).

    Args:
        context: rclpy context (default: the global one).
        cli_args: this node's ROS arguments (``--ros-args --params-file ... -p k:=v``).

    Raises:
        ParameterError: a bad physics or node parameter (the node must not start).
    """

    def __init__(self, *, context: Context | None = None, cli_args: Sequence[str] | None = None):
        super().__init__(
            PLANT_NODE,
            context=context,
            cli_args=list(cli_args) if cli_args is not None else None,
        )
        self._steady = RosClock(clock_type=ClockType.STEADY_TIME)
        source = f"ROS parameters of {PLANT_NODE}"
        given = parameter_overrides(self, keep=("use_sim_time",))
        physics, own = split_physics(given, PLANT_NODE, source)
        self.settings = PlantSettings.from_mapping(own, source)
        params = PlantParams.from_mapping(physics, source=source)
        declare_node_parameters(self, PLANT_NODE, given, on_change=self._on_parameters)
        modes = modal_reduction(
            params.EI, params.rho * params.area, params.L, params.n_elements, params.n_modes
        )
        self.params = resolve_params(params, modes)
        self._stepper = Stepper(
            Plant(self.params, modes), fast=True, locate_contacts=self.params.locate_contacts
        )
        self._sensor = SensorModel(self.params)  # seeded noise on what the sensors report
        self._n = self.params.n_samples
        self._period_ns = self.params.sample_period_ns
        self.done = False
        self.exit_code = EXIT_OK
        self.fault: str | None = None
        self.samples_published = 0
        self.release: ReleaseCommand | None = None
        self.release_applied_sample: int | None = None
        self.status_received = 0
        #: most samples published beyond the trigger's last answer (lockstep lookahead)
        self.max_lead = 0
        self.run_wall_time_s = 0.0
        self._k = -1
        self._status_k = -1  # last sample the trigger answered
        self._free_until = -1  # no release answers a sample <= this
        self._released_at: int | None = None  # first status saying RELEASED
        self._running = False
        self._finishing = False
        self._late_since: float | None = None
        self._done_at = 0.0
        self._since = time.monotonic()
        self._t_start = 0.0
        self._t_paced0 = 0.0
        self._pub = self.create_publisher(PlantSample, SAMPLE.name, publisher_qos(SAMPLE))
        self._clock_pub = self.create_publisher(Clock, CLOCK.name, publisher_qos(CLOCK))
        self._status_sub = self.create_subscription(
            TriggerStatus, STATUS.name, self._on_status, subscriber_qos(STATUS), raw=True
        )
        self._release_sub = self.create_subscription(
            ReleaseCommand, RELEASE.name, self._on_release, subscriber_qos(RELEASE)
        )
        # another run or a rogue publisher on this domain: a fault, never a mixed run
        self._foreign = PublisherWatch(
            {
                self._pub.topic_name: 1,
                self._status_sub.topic_name: 1,
                self._release_sub.topic_name: 1,
            }
        )
        self._lockstep = self.settings.mode == "lockstep"
        self._clock_every = self.settings.clock_every
        self._peer_timer = self.create_timer(0.01, self._wait_for_peers, clock=self._steady)
        self._tick = self.create_timer(
            _PACED_TICK_S if not self._lockstep else 0.02, self._on_tick, clock=self._steady
        )
        self.get_logger().info(
            f"{self.settings.mode} run: damper {self.params.damper}, {self._n + 1} samples at "
            f"{self.params.sample_rate:g} Hz, dt {self.params.dt:g} s; waiting for "
            f"{self.settings.wait_for_peers} subscriber(s) of {self._pub.topic_name}"
        )

    def _on_parameters(self, changed: dict[str, Any]) -> None:
        """Run-time sets accepted by the declared parameters' check (status_timeout,
        end_linger, real_time_factor: the pace changes from the current sample on)."""
        if "real_time_factor" in changed and self._running:
            rate = changed["real_time_factor"] * self.params.sample_rate
            self._t_paced0 = time.monotonic() - self._k / rate
        self.settings = dataclasses.replace(self.settings, **changed)
        self.get_logger().info(f"parameters set: {changed}")

    # ------------------------------------------------------------------ start
    def _wait_for_peers(self) -> None:
        if self._running or self._finishing:
            return
        if self._pub.get_subscription_count() >= self.settings.wait_for_peers:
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
                f"only {self._pub.get_subscription_count()} of {self.settings.wait_for_peers} "
                f"subscriber(s) of {self._pub.topic_name} found within peer_timeout = "
                f"{self.settings.peer_timeout:g} s (seen: {', '.join(names) or 'none'}); are "
                "psmeid_trigger and psmeid_logger running on this ROS_DOMAIN_ID?",
                publish=False,
            )

    def _start(self) -> None:
        self._running = True
        self._t_start = time.monotonic()
        self._since = self._t_start  # waiting for the trigger from here on
        self._t_paced0 = self._t_start
        self._k = 0
        self._publish(self._stepper.output(), _RUNNING if self._n > 0 else _FINISHED)

    # --------------------------------------------------------------- messages
    def _publish(self, out: SampleOutput, state: int) -> None:
        out = self._sensor.apply(self._k, out)
        ns = self._k * self._period_ns
        self._pub.publish(
            pack_plant_sample(
                ns,
                self._k,
                out.tip_displacement,
                out.tip_velocity,
                out.tip_acceleration,
                out.wave_force,
                out.damper_force,
                out.spring_force,
                out.damper_velocity,
                out.switch_released,
                out.local_error,
                state,
            )
        )
        if self._k % self._clock_every == 0 or state != _RUNNING:
            self._clock_pub.publish(pack_clock(ns))
        self.samples_published += 1

    def _on_status(self, data: bytes) -> None:
        self.status_received += 1
        k, state, free = status_index_state(data)
        if not self._running:
            return
        if k > self._k or k <= self._status_k:
            # an answer to a sample never published, or a repeated one: another trigger
            fault = status_fault(k, self._k, self._status_k)
            if fault is not None:
                self._fail(fault, publish=True)
            return
        self._status_k = k
        self._since = time.monotonic()
        self._free_until = max(self._free_until, k, free)
        if state == _TRIGGER_RELEASED and self._released_at is None:
            self._released_at = k
        if self._lockstep:
            self._try_advance()

    def _on_release(self, msg: ReleaseCommand) -> None:
        if not self._finishing:
            fault = release_fault(int(msg.answers_sample), self._k, self.release is not None)
            if fault is not None:
                self._fail(fault, publish=self._running)
                return
        if self.release is not None:
            self.get_logger().warning(
                f"ignoring a second release command (answers sample {msg.answers_sample})"
            )
            return
        self.release = msg
        if self._lockstep and self._running:
            self._try_advance()

    # --------------------------------------------------------------- stepping
    def _may_leave(self, k: int) -> bool:
        """Lockstep: may the plant integrate on from sample k (or, k = n: finish)?"""
        if k > self._free_until or k - self._status_k >= LOOKAHEAD_MAX:
            return False
        if k >= self._n:
            return self._status_k >= k  # the trigger answered the last sample
        # a status said RELEASED: the command answering it must be here first
        return self._released_at is None or k < self._released_at or self.release is not None

    def _try_advance(self) -> None:
        while self._running and self._may_leave(self._k):
            self._step()

    def _apply_release(self) -> None:
        rel = self.release
        if rel is None or self.release_applied_sample is not None:
            return
        k = self._k
        self.release_applied_sample = k
        if self.params.damper == "psmeid":
            self._stepper.release()
        late = k - int(rel.answers_sample)
        self.get_logger().info(
            f"release command for sample {rel.answers_sample} (detected at "
            f"{rel.detection_sample}) applied leaving sample {k}: {late} sample(s) late"
            + (
                ""
                if self.params.damper == "psmeid"
                else f" (damper {self.params.damper}: no switch)"
            )
        )

    def _step(self) -> None:
        """Apply a pending release, integrate one sample period, publish the sample."""
        if self._k >= self._n:
            self._finish()
            return
        self._apply_release()
        out = self._stepper.advance_sample()
        self._k += 1
        self.max_lead = max(self.max_lead, self._k - self._status_k)
        self._publish(out, _FINISHED if self._k == self._n else _RUNNING)

    def _on_tick(self) -> None:
        if self._running and self._lockstep:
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
        if not self._running:
            return
        if not self._lockstep:
            self._paced(now)
            return
        if self._may_leave(self._k) or now - self._since <= self.settings.status_timeout:
            self._late_since = None
            return
        if self._late_since is None or now - self._late_since < _CONFIRM_S:
            # confirm a little later: after a stall of this process, a status waiting in
            # its queue is taken first
            self._late_since = self._late_since or now
            return
        k = self._k
        if self._status_k >= k:
            what = (
                f"the trigger reported RELEASED for sample {self._released_at} but no "
                "release command arrived within status_timeout = "
                f"{self.settings.status_timeout:g} s"
            )
        else:
            what = (
                f"no trigger status for sample {k} within status_timeout = "
                f"{self.settings.status_timeout:g} s (is psmeid_trigger running?)"
            )
        if k >= self._n:
            self.get_logger().warning(f"lockstep: {what}; the run is complete anyway")
            self._finish()
            return
        self._fail(f"lockstep: {what}", publish=True)

    def _paced(self, now: float) -> None:
        rate = self.settings.real_time_factor * self.params.sample_rate  # samples per wall s
        due = int((now - self._t_paced0) * rate)
        # at most twice the nominal samples of one tick, so that the other callbacks
        # (status, release; in one process: the trigger and logger too) run in between
        budget = max(4, int(2 * rate * _PACED_TICK_S))
        while self._k < min(due, self._n) and budget > 0:
            self._step()
            budget -= 1
        if self._k >= self._n and not self._finishing:
            self._finish()

    # ----------------------------------------------------------------- ending
    def _fail(self, reason: str, *, publish: bool) -> None:
        self.fault = reason
        self.exit_code = EXIT_FAULT
        self.get_logger().error(f"fault: {reason}")
        print(f"{PLANT_NODE}: fault: {reason}", file=sys.stderr, flush=True)
        if publish and self._k < self._n:
            out = self._stepper.advance_sample()
            self._k += 1
            self._publish(out, _FAULT)
        self._finish()

    def _finish(self) -> None:
        if self._finishing:
            return
        self._running = False
        self._finishing = True
        wall = time.monotonic() - self._t_start if self._t_start else 0.0
        if self.fault is None:
            rate = self.samples_published / wall if wall > 0 else 0.0
            self.get_logger().info(
                f"run finished: {self.samples_published} samples in {wall:.3f} s wall "
                f"({rate:.0f} samples/s)"
            )
        self.run_wall_time_s = wall
        self._done_at = time.monotonic() + self.settings.end_linger

    def result(self) -> dict[str, Any]:
        """End-of-run report (what the launcher reads)."""
        rel = self.release
        return {
            "samples_published": self.samples_published,
            "release_answers_sample": None if rel is None else int(rel.answers_sample),
            "release_detection_sample": None if rel is None else int(rel.detection_sample),
            "release_applied_sample": self.release_applied_sample,
            "fault": self.fault,
            "mode": self.settings.mode,
            "run_wall_time_s": self.run_wall_time_s,
            "max_lead": self.max_lead,
        }

    def shutdown(self) -> None:
        """Stop stepping (idempotent)."""
        self._running = False
        if not self._finishing:
            self._finishing = True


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
