"""The plant run's state and what every part of it uses: the ports it publishes through,
the messages it builds, the episodes, the fault and the end of the run (no rclpy).

:class:`PlantCore` holds one run's state. The roles build on it:
:mod:`~psmeid_ros.runtime.startup` (sample 0 and the readers' acknowledgement),
:mod:`~psmeid_ros.runtime.lockstep` (lockstep slices), :mod:`~psmeid_ros.runtime.release`
(the trigger's answers and release vetting), :mod:`~psmeid_ros.runtime.causal` (the causal
gate), :mod:`~psmeid_ros.runtime.paced` (the paced scheduler); :mod:`~psmeid_ros.runtime.plant`
puts them together as :class:`~psmeid_ros.runtime.plant.PlantRuntime`.

Sample indices are the episode's (0 .. n); on the wire they run on across episodes, from
``base`` (the global index of the episode's sample 0).
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from psmeid_ros.bag.cdr import (
    pack_clock,
    pack_plant_batch,
    pack_plant_batch_decoded,
    pack_plant_sample,
)
from psmeid_ros.interfaces.messages import OUTPUT_NAMES, PlantState
from psmeid_ros.model.protocol import PlantProtocol
from psmeid_ros.runtime.clock import MONOTONIC, PacingClock
from psmeid_ros.runtime.ending import EXIT_FAULT, EXIT_OK, STATUS_CONFIRM_S, Ending

if TYPE_CHECKING:
    from psmeid_ros.params.nodes import PlantSettings
    from psmeid_ros.params.physics import PlantParams

__all__ = [
    "LOOKAHEAD_MAX",
    "PlantCore",
    "PlantPorts",
    "PlantSensor",
    "PlantStepper",
    "ReceivedRelease",
]

RUNNING = int(PlantState.RUNNING)
FINISHED = int(PlantState.FINISHED)
FAULT = int(PlantState.FAULT)
EPISODE = int(PlantState.EPISODE)
#: Lockstep: at most this many samples published beyond the last trigger status received
#: (so that the plant cannot run away from its readers after the release); at least two
#: messages' worth.
LOOKAHEAD_MAX = 64


@dataclass(frozen=True)
class PlantPorts:
    """What the runtime sends and asks, as the node wires it.

    Attributes:
        samples: publish one sample message (CDR) and, on the bus, its decoded form (a
            ``PlantBatch`` for a batch, else None).
        clock: publish one /clock message (CDR).
        all_acked: whether every reader has acknowledged every sample (without waiting).
        next_slice: lockstep on the bus: have :meth:`PlantRuntime.advance_slice` called on
            the next executor turn.
        info: an info line (from the executor's thread or the pacing thread).
        note: an info line from a release command's path (on the bus the node writes it
            later: the logger's call costs a millisecond).
        warning: a warning line.
        fault: the fault's reason (the node logs it and writes it to stderr).
        backlog: the messages the local readers hold unrecorded (one process: the
            logger's inbox on the bus; else 0).
        readers: a note naming the readers of the samples, appended to a lockstep fault
            (a reader that is not the trigger is named: ``"; readers of ...: ..."``).
    """

    samples: Callable[[bytes, object], None]
    clock: Callable[[bytes], None]
    all_acked: Callable[[], bool]
    next_slice: Callable[[], object] = lambda: None
    info: Callable[[str], object] = lambda _: None
    note: Callable[[str], object] = lambda _: None
    warning: Callable[[str], object] = lambda _: None
    fault: Callable[[str], object] = lambda _: None
    readers: Callable[[], str] = lambda: ""
    backlog: Callable[[], int] = lambda: 0


class PlantStepper(Protocol):
    """What the runtime needs of :class:`~psmeid_ros.model.stepper.Stepper`."""

    release_step: int | None

    def advance_outputs(self, count: int) -> tuple[np.ndarray, np.ndarray]: ...

    def output(self) -> Any: ...

    def reset(self, release_step: int | None = None) -> None: ...


class PlantSensor(Protocol):
    """What the runtime needs of :class:`~psmeid_ros.model.sensor.SensorModel`."""

    def apply_batch(self, first: int, outs: np.ndarray) -> Any: ...


@dataclass(frozen=True)
class ReceivedRelease:
    """The release command the plant acted on (global sample indices).

    Attributes:
        answers_sample: its due sample.
        detection_sample: the sample the slam was detected on.
        sent_ns: its header stamp (the sim time it was sent at), ns.
    """

    answers_sample: int
    detection_sample: int
    sent_ns: int


class PlantCore:
    """One plant run's state (see the module docstring; the run is
    :class:`~psmeid_ros.runtime.plant.PlantRuntime`).

    Args:
        settings: the plant node's settings.
        params: the resolved physics parameters.
        stepper: the integrator (prepared).
        sensor: what the sensors report of each sample (noise, in place).
        ports: where the messages go.
        batch: samples per message.
        bus: the readers are on the intra-process bus (decoded batches, lockstep slices).
        defer_clock0: sample 0's /clock waits for the readers' acknowledgement of sample 0
            (between processes).
        realtime_lines: what the real-time options did (for the report).
        clock: the time source.
    """

    def __init__(
        self,
        settings: PlantSettings,
        params: PlantParams,
        stepper: PlantStepper,
        sensor: PlantSensor,
        ports: PlantPorts,
        *,
        batch: int,
        bus: bool = False,
        defer_clock0: bool = False,
        realtime_lines: list[str] | None = None,
        clock: PacingClock = MONOTONIC,
    ) -> None:
        self.settings = settings
        self.params = params
        self._stepper = stepper
        self._sensor = sensor
        self._ports = ports
        self._samples_out = ports.samples
        self._clock_out = ports.clock
        self._clock = clock
        self._now = clock.now
        self._n = params.n_samples
        self._m = params.steps_per_sample
        self._period_ns = params.sample_period_ns
        self._psmeid = params.damper == "psmeid"
        self.batch = batch
        self.bus = bus
        self.lockstep = settings.mode == "lockstep"
        #: paced and gated by the trigger's answers (``pacing: causal``)
        self.causal = not self.lockstep and settings.pacing == "causal"
        self.protocol = PlantProtocol(
            self._n,
            lockstep=self.lockstep or self.causal,
            lookahead_max=max(LOOKAHEAD_MAX, 2 * batch),
            status_timeout=settings.status_timeout,
            confirm_s=STATUS_CONFIRM_S,
            actuation=settings.actuation,
        )
        self.realtime_lines = list(realtime_lines or [])
        self.done = False
        self.exit_code = EXIT_OK
        self.fault: str | None = None
        self.samples_published = 0
        self.messages_published = 0
        self.release: ReceivedRelease | None = None
        #: a release command waiting for a trigger status that says whether it is this
        #: run's (see PlantRuntime._vet)
        self.pending_release: ReceivedRelease | None = None
        #: release commands this run's trigger never decided (each fails the run)
        self.foreign_releases = 0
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
        #: causal pacing: waits for the gate, and their total wall time, s
        self.stalls = 0
        self.stall_s = 0.0
        #: causal pacing: of the stalls, those that waited for the logger's backlog
        self.backlog_stalls = 0
        self._backlog_max = settings.backlog_max
        #: paced: (global sample, real_time_factor from it on): the start's, then each set
        self.rtf_schedule: list[tuple[int, float]] = [(0, settings.real_time_factor)]
        #: per finished episode: its release command and what the actuator did
        self.episode_results: list[dict[str, Any]] = []
        #: the pacing thread vs the executor's callbacks
        self.lock = threading.RLock()
        self.k = -1  # the sample the plant is at (last published), in the episode
        self._episodes = settings.episodes
        self.episode = 0
        self.base = 0  # global index of the episode's sample 0
        self.running = False
        self.finishing = False
        self._ending = Ending()
        self._since = self._now()
        self._t_start = 0.0
        self._t_last = 0.0
        self._clock0_deferred = False
        self._defer_clock0 = defer_clock0
        self._t0 = 0.0  # paced: wall time of global sample 0 (monotonic clock)
        self._wall_per_sample = 0.0
        self._advancing = False  # lockstep: try_advance is on the stack (bus delivery)
        self._stop = threading.Event()  # ends the pacing thread's waits at once
        self._answer = threading.Event()  # causal: a status, a command or the stop came
        self._flag_arrays: dict[tuple[int, bool], np.ndarray] = {}
        self._running_arrays: dict[int, np.ndarray] = {}

    # -------------------------------------------------------------- messages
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
        if not self._psmeid or applied is None or applied >= first + count - 1:
            rel = self._flags(count, False)
        elif applied < first:
            rel = self._flags(count, True)
        else:
            rel = np.arange(first, first + count) > applied
        period = self._period_ns
        base = self.base
        if last_state == RUNNING and (first != 0 or self.episode == 0):
            states = self._running(count)
        else:
            states = np.zeros(count, dtype=np.uint8)
            states[-1] = last_state
            if first == 0 and self.episode > 0:
                states[0] = EPISODE
        every = self.settings.clock_every
        if self.batch == 1:
            out = self._samples_out
            for i in range(count):
                k = base + first + i
                o = outs[i]
                out(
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
                    ),
                    None,
                )
                if clock and (k % every == 0 or (i == count - 1 and last_state != RUNNING)):
                    self._clock_out(pack_clock(k * period))
            self.messages_published += count
        else:
            g = base + first
            if self.bus:  # with the same message decoded, for every reader on the bus
                self._samples_out(
                    *pack_plant_batch_decoded(g * period, g, period, outs, err, rel, states)
                )
            else:
                self._samples_out(
                    pack_plant_batch(g * period, g, period, outs, err, rel, states), None
                )
            last = g + count - 1
            if clock and (last // every != (g - 1) // every or g == 0 or last_state != RUNNING):
                self._clock_out(pack_clock(last * period))
            self.messages_published += 1
        self.samples_published += count

    def _flags(self, count: int, released: bool) -> np.ndarray:
        """``switch_released`` of ``count`` samples, all ``released`` (one read-only array
        per size: the readers on the bus may keep a message's arrays)."""
        key = (count, released)
        flags = self._flag_arrays.get(key)
        if flags is None:
            flags = np.full(count, released, dtype=bool)
            flags.setflags(write=False)
            self._flag_arrays[key] = flags
        return flags

    def _running(self, count: int) -> np.ndarray:
        """``plant_state`` of ``count`` samples, all RUNNING (read-only, one per size)."""
        states = self._running_arrays.get(count)
        if states is None:
            states = np.full(count, RUNNING, dtype=np.uint8)
            states.setflags(write=False)
            self._running_arrays[count] = states
        return states

    def _initial_sample(self) -> tuple[np.ndarray, np.ndarray]:
        out = self._stepper.output()
        outs = np.array([[getattr(out, f) for f in OUTPUT_NAMES]])
        return outs, np.array([out.local_error])

    # ------------------------------------------------------------- episodes
    def _record_episode(self) -> None:
        rel, act = self.release, self.protocol.actuation
        self.episode_results.append(
            {
                "episode": self.episode,
                "first_sample": self.base,
                "detection_sample": None if rel is None else rel.detection_sample - self.base,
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
        self.episode += 1
        self.base += self._n + 1
        self._stepper.reset()
        self.protocol.reset()
        self.protocol.start(self._now())
        self.k = 0
        self.release = None
        self.pending_release = None
        self.release_applied_sample = None

    # ---------------------------------------------------------------- ending
    @property
    def _gated(self) -> str:
        """What gated the run, for its fault lines."""
        return "causal pacing" if self.causal else "lockstep"

    def fail(self, reason: str, *, publish: bool) -> None:
        """End the run with a fault: with ``publish``, one more sample flagged FAULT."""
        self.fault = reason
        self.exit_code = EXIT_FAULT
        self._ports.fault(reason)
        if publish and 0 <= self.k < self._n:
            first = self.k + 1
            outs, err = self._stepper.advance_outputs(1)
            self.k += 1
            self._publish(first, outs, err, FAULT)
        self.finish()

    def finish(self) -> None:
        """The run is over: the report's times, then the linger (idempotent)."""
        if self.finishing:
            return
        if len(self.episode_results) == self.episode:
            self._record_episode()
        self.running = False
        self.finishing = True
        now = self._now()
        end = self._t_last if not self.lockstep else now
        wall = end - self._t_start if self._t_start else 0.0
        if self._t_start and wall > 0 and self.k > 0:
            sim = (self.base + self.k) * self.params.sample_period  # every episode
            self.achieved_real_time_factor = sim / wall
        if self.fault is None:
            rate = self.samples_published / wall if wall > 0 else 0.0
            self._ports.info(
                f"run finished: {self.samples_published} samples in "
                f"{self.messages_published} messages in {wall:.3f} s wall "
                f"({rate:.0f} samples/s)"
                + (
                    ""
                    if self.lockstep
                    else f"; achieved real-time factor {self.achieved_real_time_factor or 0:.4f}, "
                    f"{self.deadline_misses} deadline miss(es)"
                    + (
                        f", {self.stalls} stall(s) ({self.stall_s:.3f} s)"
                        if self.causal
                        else " (free pacing)"
                    )
                )
            )
        self.run_wall_time_s = wall
        self._ending.begin(now, self.settings.end_linger)

    def stop(self) -> None:
        """Stop stepping now (shutdown; idempotent): ends the pacing thread's waits."""
        self._stop.set()
        self._answer.set()
        with self.lock:
            self.running = False
            if not self.finishing:
                self.finishing = True
                self._ending.at = float("-inf")  # no linger: the node may go at once
