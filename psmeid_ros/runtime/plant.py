"""The plant's run as a pure object: start-up handshake, lockstep slicing, the paced
scheduler, episodes and the run report (no rclpy).

:class:`PlantRuntime` integrates the run with a stepper, gates it with
:class:`~psmeid_ros.model.protocol.PlantProtocol` and hands every message out as CDR bytes
through :class:`PlantPorts`; the node (:mod:`psmeid_ros.ros.plant_node`) creates the
publishers, subscriptions, timers and the pacing thread, and calls the runtime from them.
Time comes from a :class:`PacingClock` (the monotonic clock; tests give a fake one).

Sample indices are the episode's (0 .. n); on the wire they run on across episodes, from
``base`` (the global index of the episode's sample 0).

**Start.** :meth:`PlantRuntime.start` publishes sample 0. Between processes
(``defer_clock0``) sample 0's /clock waits until every reader has acknowledged sample 0:
/clock is best effort, and what goes out before a reader has matched the writer never
reaches it (a reader matches the plant's writers up to a second after the plant saw it: a
short lockstep run could be over by then, and its bag lack the first clock messages, or
all). A reader that has acknowledged sample 0 knows the /clock writer too (the node
creates it first: a reader learns of a participant's writers in that order). The
acknowledgement takes about 25 ms (the heartbeat period of
psmeid_ros/ros/fastdds_profiles.xml).

**Lockstep.** Each trigger status or release command lets the runtime publish what the
gate allows, up to ``batch`` samples a message. On the intra-process bus the trigger's
status for a message arrives while that message is being published (a nested call): the
loop goes on with it, and a slice of :data:`BUS_SLICE_S` ends by asking the node for the
next slice (``PlantPorts.next_slice``), so that the executor's timers and signal checks
get their turn.

**Paced.** :meth:`PlantRuntime.run_paced` (the node's pacing thread) publishes each
message at its due wall time, t0 + (last sample's global index) * sample period /
real_time_factor, from absolute deadlines on the monotonic clock (no drift, no bursts).
It integrates a message :data:`COMPUTE_LEAD_S` plus the smoothed integration time before
its deadline. A message published later than one message period after its deadline is a
deadline miss; the achieved real-time factor is sim time over wall time from sample 0 to
the last sample.

**Causal pacing** (``pacing: causal``). Before it integrates a message the paced plant
asks the lockstep gate (:meth:`PlantProtocol.budget`: the trigger's ``release_free_until``,
the lookahead, a RELEASED status's command) how far it may go; when the gate allows no
sample it stalls until a trigger status or the release command opens it, so no sample is
ever integrated past what the trigger's answers allow and every release is applied at the
sample it names, whatever the transport's latency. A stall is counted (with its wall time)
each time the gate was closed when the message was due to be integrated; the clock then
resumes from where the stall left it (the pace is kept, the lost wall time is not made up
in a burst). The stalls lower the achieved real-time factor: it and the stalls are the
run's honest report. ``pacing: free`` never waits: the latency test, whose late release is
applied late (counted by the actuator).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from psmeid_ros.bag.cdr import pack_clock, pack_plant_batch, pack_plant_sample, unpack_plant_batch
from psmeid_ros.integrity import FOREIGN_HINT, release_fault, status_fault
from psmeid_ros.interfaces.messages import NEVER, OUTPUT_NAMES, PlantState
from psmeid_ros.model.protocol import PlantProtocol
from psmeid_ros.rt import pacing_summary
from psmeid_ros.runtime.ending import EXIT_FAULT, EXIT_OK, Ending

if TYPE_CHECKING:
    from psmeid_ros.params.nodes import PlantSettings
    from psmeid_ros.params.physics import PlantParams

__all__ = [
    "BUS_SLICE_S",
    "COMPUTE_LEAD_S",
    "CONFIRM_S",
    "LOOKAHEAD_MAX",
    "MONOTONIC",
    "PacingClock",
    "PlantPorts",
    "PlantRuntime",
    "PlantSensor",
    "PlantStepper",
    "ReceivedRelease",
]

_RUNNING = int(PlantState.RUNNING)
_FINISHED = int(PlantState.FINISHED)
_FAULT = int(PlantState.FAULT)
_EPISODE = int(PlantState.EPISODE)
#: A status timeout must hold this much longer before the plant acts on it, s (wall).
CONFIRM_S = 0.05
#: Lockstep: at most this many samples published beyond the last trigger status received
#: (so that the plant cannot run away from its readers after the release); at least two
#: messages' worth.
LOOKAHEAD_MAX = 64
#: Paced: start integrating a message this long before its deadline (plus the time the
#: last one took), s (wall); a command that arrives before that is still in time for it.
COMPUTE_LEAD_S = 50e-6
#: Paced: longest wait for every reader to acknowledge sample 0 before the clock starts, s.
START_ACK_S = 2.0
#: Paced: then this pause before the clock starts, s (wall).
START_SETTLE_S = 0.1
#: Lockstep between processes: longest wait for the readers' acknowledgement of sample 0
#: before its /clock goes out, s (in the executor's thread: short, it holds the node up).
CLOCK0_ACK_S = 0.5
#: Lockstep on the bus: the longest the run goes on in one executor turn, s (wall).
BUS_SLICE_S = 0.02
#: Paced: waits shorter than this sleep instead of waiting on the stop event, s.
SHORT_WAIT_S = 2e-3
#: Causal pacing: a stall waits on the trigger's answers in waits of at most this long, s
#: (a status or the release command ends a wait at once).
STALL_POLL_S = 0.05
#: Polling period of the wait for the acknowledgement of sample 0, s.
_ACK_POLL_S = 0.002


class PacingClock(Protocol):
    """Where the runtime's time comes from (monotonic seconds)."""

    def now(self) -> float: ...

    def sleep(self, seconds: float) -> None: ...

    def wait(self, seconds: float, stop: threading.Event) -> None:
        """Wait ``seconds`` or until ``stop`` is set."""


class _Monotonic:
    """The process's monotonic clock (``now`` is :func:`time.monotonic` itself: no
    wrapper call on the pacing thread's path)."""

    now = staticmethod(time.monotonic)
    sleep = staticmethod(time.sleep)

    @staticmethod
    def wait(seconds: float, stop: threading.Event) -> None:
        stop.wait(seconds)


#: The real clock.
MONOTONIC: PacingClock = _Monotonic()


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


class PlantRuntime:
    """One plant run (see the module docstring).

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
            confirm_s=CONFIRM_S,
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

    # ------------------------------------------------------------- settings
    def update_settings(self, settings: PlantSettings, *, retime: bool = False) -> None:
        """Run-time sets (status_timeout, end_linger, real_time_factor); ``retime``: a
        real_time_factor was set, the pace changes from the current sample on."""
        with self.lock:
            if retime and self.running:
                wps = self.params.sample_period / settings.real_time_factor
                self._wall_per_sample = wps
                self._t0 = self._now() - (self.base + self.k) * wps
                self.rtf_schedule.append((self.base + max(self.k, 0), settings.real_time_factor))
            elif retime:
                self.rtf_schedule = [(0, settings.real_time_factor)]
            self.settings = settings
            self.protocol.status_timeout = settings.status_timeout

    # ---------------------------------------------------------------- start
    @property
    def started(self) -> bool:
        """Sample 0 went out (or the run ended before it)."""
        return self.running or self.finishing

    def peers_timed_out(self) -> bool:
        """Before the start: the readers took longer than ``peer_timeout`` to come."""
        return self._now() - self._since > self.settings.peer_timeout

    def start(self) -> bool:
        """Publish sample 0 (between processes in lockstep: its /clock once the readers
        have acknowledged it). Returns whether the paced loop is to run now
        (:meth:`run_paced`, in a thread of the node's)."""
        now = self._now()
        self.running = True
        self._t_start = now
        self._since = now
        outs, err = self._initial_sample()
        self.k = 0
        self.protocol.start(now)
        last = self._n == 0 and self._episodes == 1
        self._clock0_deferred = self._defer_clock0 and not last
        self._publish(
            0, outs, err, _FINISHED if last else _RUNNING, clock=not self._clock0_deferred
        )
        if self._clock0_deferred and self.lockstep:
            self.await_first_ack(self._now() + CLOCK0_ACK_S, self._clock.sleep)
            self.send_clock0()
            # the run's wall time counts from here, as paced runs count from their clock
            self._t_start = self._now()
        self._t_last = self._t_start
        return not self.lockstep and self._n > 0

    def await_first_ack(self, give_up: float, pause: Callable[[float], object]) -> None:
        """Until every reader has acknowledged sample 0, or the monotonic time ``give_up``
        (polled: a blocking wait for the acknowledgements would hold the interpreter, and
        with it the executor's thread and the signal handlers, for as long as it waits)."""
        while self.running and not self._ports.all_acked() and self._now() < give_up:
            pause(_ACK_POLL_S)

    def send_clock0(self) -> None:
        """Sample 0's /clock, held back by :meth:`start`."""
        with self.lock:
            if self.running and self._clock0_deferred:
                self._clock0_deferred = False
                self._clock_out(pack_clock(0))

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
        if self._psmeid and applied is not None:
            rel = np.arange(first, first + count) > applied
        else:
            rel = np.zeros(count, dtype=bool)
        period = self._period_ns
        base = self.base
        states = np.zeros(count, dtype=np.uint8)
        states[-1] = last_state
        if first == 0 and self.episode > 0:
            states[0] = _EPISODE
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
                if clock and (k % every == 0 or (i == count - 1 and last_state != _RUNNING)):
                    self._clock_out(pack_clock(k * period))
            self.messages_published += count
        else:
            g = base + first
            data = pack_plant_batch(g * period, g, period, outs, err, rel, states)
            # the same message decoded (views of its bytes), for every reader on the bus
            self._samples_out(data, unpack_plant_batch(data) if self.bus else None)
            last = g + count - 1
            if clock and (last // every != (g - 1) // every or g == 0 or last_state != _RUNNING):
                self._clock_out(pack_clock(last * period))
            self.messages_published += 1
        self.samples_published += count

    def _initial_sample(self) -> tuple[np.ndarray, np.ndarray]:
        out = self._stepper.output()
        outs = np.array([[getattr(out, f) for f in OUTPUT_NAMES]])
        return outs, np.array([out.local_error])

    # ---------------------------------------------------------------- inputs
    def on_status(self, k: int, state: int, free_until: int) -> None:
        """A trigger status answering sample ``k``, with the trigger's state and its
        ``release_free_until`` (global sample indices, as on the wire: the trigger steps
        its core with them; the gate gets them in the episode's)."""
        self.status_received += 1
        with self.lock:
            if not self.running:
                return
            if self.base:  # episodes: the protocol counts in the episode
                if k < self.base:
                    return  # an answer of an earlier episode, arriving late
                k -= self.base
                if free_until < NEVER:
                    free_until = max(free_until - self.base, -1)
            # an answer to a sample never published, or a repeated one: another trigger
            # (episode-relative indices; the check is exact for a single episode)
            if self._episodes == 1:
                fault = status_fault(k, self.k, self.protocol.status_k)
                if fault is not None:
                    self.fail(fault, publish=True)
                    return
            if not self.protocol.on_status(k, state, free_until, self._now()):
                return
            pending = self.pending_release
            if pending is not None and self._vet(pending):
                self._apply(pending)  # (lockstep: advances as far as the gate allows)
                return
            if self.lockstep and self.running:
                self._try_advance()
            elif self.causal:
                self._answer.set()

    def on_release(self, answers_sample: int, detection_sample: int, sent_ns: int) -> None:
        """A release command (global sample indices; ``sent_ns``: its header stamp)."""
        with self.lock:
            if answers_sample < self.base:
                return  # a command of an earlier episode, arriving late
            if not self.finishing:
                # the command names its due sample, ahead of the plant: what must have been
                # published is the sample it was detected on
                fault = release_fault(
                    detection_sample - self.base,
                    self.k,
                    self.release is not None or self.pending_release is not None,
                )
                if fault is not None:
                    self.fail(fault, publish=self.running)
                    return
            received = ReceivedRelease(answers_sample, detection_sample, sent_ns)
            if self.release is not None or self._vet(received):
                self._apply(received)  # (a second one: ignored, counted)

    def _vet(self, rel: ReceivedRelease) -> bool:
        """Whether ``rel`` is to be applied now: this run's trigger decided it (its
        statuses say so). A command its statuses refute fails the run; one they cannot
        judge yet waits (:attr:`pending_release`) for the next status."""
        verdict = self.protocol.release_verdict(rel.detection_sample - self.base)
        if verdict is None:
            self.pending_release = rel
            return False
        self.pending_release = None
        if not verdict:
            self.foreign_releases += 1
            self.fail(
                f"foreign traffic: a release command (detected at sample "
                f"{rel.detection_sample}, due {rel.answers_sample}) that this run's trigger "
                f"never decided: its status for sample {self.protocol.armed_until + self.base}"
                f" says ARMED; not applied; {FOREIGN_HINT}",
                publish=self.running,
            )
            return False
        return True

    def _apply(self, rel: ReceivedRelease) -> None:
        """Act on the release command of this run's trigger."""
        answers_sample, detection_sample = rel.answers_sample, rel.detection_sample
        act = self.protocol.on_command(answers_sample - self.base)
        if act is None:
            self._ports.warning(
                f"ignoring a second release command (answers sample {answers_sample})"
            )
            return
        self.release = rel
        self.release_applied_sample = act.apply_sample
        if self._psmeid:
            # the switch opens for the step leaving apply_sample (samples integrated
            # ahead of it are redone by the stepper)
            self._stepper.release_step = act.apply_sample * self._m
        self._ports.note(
            f"release command for sample {act.due_sample} (detected at "
            f"{detection_sample}, sent at sample {self._sent_sample(self.release)}) "
            f"arrived at sample {act.arrival_sample}: slack {act.slack_samples} sample(s); "
            f"applied leaving sample {act.apply_sample}, {act.late_samples} sample(s) late"
            + ("" if self._psmeid else f" (damper {self.params.damper}: no switch)")
        )
        if self.lockstep and self.running:
            self._try_advance()
        elif self.causal:
            self._answer.set()

    def _sent_sample(self, rel: ReceivedRelease) -> int:
        """The sample at which the trigger sent ``rel`` (its header stamp), in the episode."""
        return rel.sent_ns // self._period_ns - self.base

    # ------------------------------------------------------------- lockstep
    def _try_advance(self) -> None:
        """Lockstep: publish what the gate allows, up to ``batch`` samples at a time (on
        the bus in slices of :data:`BUS_SLICE_S`)."""
        if self._advancing:
            return  # called back from inside our own publish: the loop below goes on
        self._advancing = True
        try:
            until = self._now() + BUS_SLICE_S
            while self.running:
                if self.k >= self._n:
                    if self.protocol.may_leave(self.k):
                        self.finish()
                    return
                count = self.protocol.budget(min(self.batch, self._n - self.k))
                if count <= 0:
                    return
                self._step(count)
                if self.bus and self._now() > until:
                    self._ports.next_slice()  # the next slice on the next executor turn
                    return
        finally:
            self._advancing = False

    def advance_slice(self) -> None:
        """Lockstep on the bus: the next slice of the run."""
        with self.lock:
            if self.running and self.lockstep:
                self._try_advance()

    def _step(self, count: int) -> None:
        """Integrate ``count`` samples and publish them."""
        first = self.k + 1
        outs, err = self._stepper.advance_outputs(count)
        self.k += count
        self.protocol.advanced(self.k)
        self._publish(first, outs, err, _FINISHED if self.k == self._n else _RUNNING)

    # ---------------------------------------------------------------- paced
    def run_paced(self) -> None:
        """Paced mode: each message at its due wall time, from absolute deadlines (the
        node's pacing thread; returns when the run is over or stopped)."""
        now = self._now
        # sample 0 is out: start the clock once every reader has it (a reader can match
        # the plant's writer a little after the plant saw its subscription; what went out
        # before that reaches it only through the reliable protocol's repair, 0.1 s and
        # more later), then a short settle for the answers' way back
        self.await_first_ack(now() + START_ACK_S, self._wait)
        self.send_clock0()
        self._wait(START_SETTLE_S)
        if not self.running:
            return
        with self.lock:
            self._wall_per_sample = self.params.sample_period / self.settings.real_time_factor
            self._t0 = self._t_start = self._t_last = now()
        self._ports.info(
            f"paced clock started: real-time factor {self.settings.real_time_factor:g}, "
            f"{self.batch} sample(s) per message"
        )
        batch_wall = self._wall_per_sample * self.batch
        compute = 0.0
        n = self._n
        try:
            while self.running:
                last_episode = self.episode + 1 >= self._episodes
                if self.k >= n:
                    if last_episode:
                        break
                    # the next episode: its sample 0 at its own deadline
                    with self.lock:
                        c0 = now()
                        self._next_episode()
                        outs, err = self._initial_sample()
                        self.compute_s.append(now() - c0)
                    due = self._t0 + self.base * self._wall_per_sample
                    self._publish_at(due, 0, outs, err, _RUNNING, batch_wall)
                    continue
                count = min(self.batch, n - self.k)
                due = self._t0 + (self.base + self.k + count) * self._wall_per_sample
                start = due - compute - COMPUTE_LEAD_S
                wait = start - now()
                if wait > 0:
                    self._sleep(wait)
                if self.causal:
                    count = self._await_gate(count, start)
                    if count <= 0:
                        return
                    due = self._t0 + (self.base + self.k + count) * self._wall_per_sample
                with self.lock:
                    if not self.running:
                        return
                    c0 = now()
                    first = self.k + 1
                    outs, err = self._stepper.advance_outputs(count)
                    self.k += count
                    self.protocol.advanced(self.k)
                    spent = now() - c0
                    compute = 0.8 * compute + 0.2 * spent
                    self.compute_s.append(spent)
                end = _FINISHED if self.k == n and last_episode else _RUNNING
                self._publish_at(due, first, outs, err, end, batch_wall)
        except Exception as exc:  # a failing pacing thread must end the run, not hang it
            with self.lock:
                self.fail(f"paced loop: {type(exc).__name__}: {exc}", publish=False)
            return
        with self.lock:
            if self.running and self.k >= n:
                self.finish()

    def _await_gate(self, count: int, start: float) -> int:
        """Causal pacing: the samples (at most ``count``) the gate allows from the current
        sample on (:meth:`_allowed`), after a stall if it allows none (0: the run was
        stopped meanwhile). ``start``: when the integration was due to start (monotonic
        clock); a stall that ends after it moves the clock on by the difference."""
        with self.lock:
            allowed = self._allowed(count)
        if allowed > 0:
            return allowed
        t_stall = self._now()
        while True:
            self._answer.clear()
            with self.lock:
                allowed = self._allowed(count) if self.running else 0
            if allowed > 0 or not self.running:
                break
            self._clock.wait(STALL_POLL_S, self._answer)
        t = self._now()
        with self.lock:
            self.stalls += 1
            self.stall_s += t - t_stall
            if t > start and allowed > 0:  # the clock was held: the pace goes on from here
                self._t0 += t - start
        return allowed

    def _allowed(self, count: int) -> int:
        """Causal pacing: the gate's budget for a message of ``count`` samples, or 0 while
        a shorter one would only fragment the message: the trigger has not answered every
        published sample yet, and its next answer may allow the whole message (when it
        has answered all, what the gate allows is all there is: a short message then)."""
        allowed = self.protocol.budget(count)
        if allowed < count and self.protocol.status_k < self.k:
            return 0
        return allowed

    def _wait(self, seconds: float) -> None:
        self._clock.wait(seconds, self._stop)

    def _sleep(self, wait: float) -> None:
        """Paced: wait ``wait`` s, or less if the run is stopped. A short wait sleeps
        (about 1 µs of CPU; an Event's wait builds a lock and a condition for each call,
        tens of µs at every batch); a long one waits on the stop event."""
        if wait < SHORT_WAIT_S:
            self._clock.sleep(wait)
        else:
            self._clock.wait(wait, self._stop)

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
        now = self._now
        wait = due - now()
        if wait > 0:
            self._sleep(wait)
        p0 = now()
        with self.lock:
            if not self.running:
                return
            self._publish(first, outs, err, state)
        t = now()
        self.publish_s.append(t - p0)
        late = t - due
        self.publish_lateness_s.append(late)
        if late > batch_wall:
            self.deadline_misses += 1
        self._t_last = t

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
    def tick(self, now: float) -> bool:
        """The node's periodic check (after its own checks of the ROS graph): the late
        trigger in lockstep, and after the run the linger and the acknowledgements.
        Returns True once the node may go (then :attr:`done`)."""
        if self.finishing:
            # after end_linger, also wait (bounded) until every reader has acknowledged
            # the samples, so that a message lost in transport is repeated before we go
            if self._ending.over(now, self._ports.all_acked):
                self.done = True
            return self.done
        if not self.running or not self.protocol.lockstep:
            return False
        with self.lock:
            reason = self.protocol.overdue(now)
            if reason is None:
                return False
            if self.k >= self._n:
                self._ports.warning(f"{self._gated}: {reason}; the run is complete anyway")
                self.finish()
                return False
            self.fail(f"{self._gated}: {reason}{self._ports.readers()}", publish=True)
        return False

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
            self._publish(first, outs, err, _FAULT)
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

    # ---------------------------------------------------------------- report
    def result(self) -> dict[str, Any]:
        """End-of-run report (what the launcher reads)."""
        rel = self.release
        act = self.protocol.actuation
        late = self.publish_lateness_s
        return {
            "samples_published": self.samples_published,
            "messages_published": self.messages_published,
            "samples_per_message": self.batch,
            "release_answers_sample": None if rel is None else rel.answers_sample,
            "release_detection_sample": None if rel is None else rel.detection_sample,
            "release_sent_sample": None if rel is None else self._sent_sample(rel),
            "release_applied_sample": self.release_applied_sample,
            "release_arrival_sample": None if act is None else act.arrival_sample,
            "command_slack_samples": None if act is None else act.slack_samples,
            "actuation": self.settings.actuation,
            "fault": self.fault,
            "foreign_releases": self.foreign_releases,
            "mode": self.settings.mode,
            "run_wall_time_s": self.run_wall_time_s,
            "max_lead": self.protocol.max_lead,
            "real_time_factor": None if self.lockstep else self.settings.real_time_factor,
            "achieved_real_time_factor": self.achieved_real_time_factor,
            "real_time_factor_schedule": None
            if self.lockstep
            else [{"sample": k, "real_time_factor": f} for k, f in self.rtf_schedule],
            "deadline_misses": self.deadline_misses if not self.lockstep else None,
            "pacing": None if self.lockstep else self.settings.pacing,
            "stalls": self.stalls if self.causal else None,
            "stall_s": self.stall_s if self.causal else None,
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
