"""The trigger's run as a pure object: the decider per sample, the release command, the
status per message, the idle timeout and the end of the run (no rclpy).

:class:`TriggerRuntime` steps a decider (:class:`StepCore`: the Python
:class:`~psmeid_ros.trigger.core.TriggerCore`, the firmware's C core or the board in the
loop) with every sample it is given, in order, and hands its answers out through
:class:`TriggerPorts`; the node (:mod:`psmeid_ros.ros.trigger_node`) creates the
publishers, subscriptions and timers and calls the runtime from them.

A sample flagged EPISODE re-arms the decider (the plant was reset). With ``send_release:
at_detection`` the command goes out at the sample the decider detects the slam, naming
the due sample k_det + delay_samples; with ``when_due`` when the decider returns
ACTION_RELEASE. One status answers each message, for its last sample; the plant's last
sample (FINISHED or FAULT) ends the run: the node stays up :data:`END_LINGER_S`, then
until its readers have acknowledged every answer. Once samples have come, none for
``idle_timeout`` s (confirmed :data:`~psmeid_ros.runtime.ending.IDLE_CONFIRM_S` later) is a fault.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

from psmeid_ros.bag.cdr import PlantBatch, pack_trigger_status, unpack_plant_sample
from psmeid_ros.errors import FirmwareError
from psmeid_ros.interfaces.messages import PlantState
from psmeid_ros.runtime.ending import EXIT_FAULT, EXIT_OK, IDLE_CONFIRM_S, Confirmed, Ending
from psmeid_ros.trigger.core import (
    ACTION_RELEASE,
    STATE_ARMED,
    STATE_DETECTED,
    STATE_RELEASED,
    TriggerCore,
    TriggerParams,
)

if TYPE_CHECKING:
    from psmeid_ros.params.nodes import TriggerSettings

__all__ = [
    "END_LINGER_S",
    "StepCore",
    "TriggerPorts",
    "TriggerRuntime",
    "make_core",
]

_RUNNING = int(PlantState.RUNNING)
_EPISODE = int(PlantState.EPISODE)
_EPISODE_BYTE = bytes([_EPISODE])
#: Time the node stays up after answering the last sample, s (wall).
END_LINGER_S = 0.2


class StepCore(Protocol):
    """What the runtime needs of a decider: TriggerCore's step and state attributes."""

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

    Every sample the node receives (one by one or out of a batch) goes through ``step``;
    the board's answers come back with the same attributes, so the node's messages do not
    depend on the backend.
    """
    if settings.backend == "firmware":
        from psmeid_ros.firmware.pil import PilBoard

        return PilBoard(params, board=settings.firmware_board)
    if settings.backend == "c99":  # the firmware's C core built for the host, ctypes
        from psmeid_ros.firmware.host import load_host_core

        return load_host_core(params)
    return TriggerCore(params)


@dataclass(frozen=True)
class TriggerPorts:
    """What the runtime sends and asks, as the node wires it.

    Attributes:
        status: publish one TriggerStatus (CDR).
        release: publish the release command: (sent at sample k, due sample, detection
            sample).
        all_acked: whether every reader has acknowledged every answer (without waiting).
        ended: the run's last sample is answered: the node checks :meth:`TriggerRuntime.
            may_go` from now on.
        note: an info line from a sample's path (on the bus the node writes it later).
        fault: the fault's reason (the node logs it and writes it to stderr).
    """

    status: Callable[[bytes], None]
    release: Callable[[int, int, int], None]
    all_acked: Callable[[], bool]
    ended: Callable[[], object] = lambda: None
    note: Callable[[str], object] = lambda _: None
    fault: Callable[[str], object] = lambda _: None


class TriggerRuntime:
    """One trigger run (see the module docstring).

    Args:
        core: the decider.
        params: the core's parameters (delay_samples, detector_signal).
        backend: the decider's name (for the latency line and errors).
        send_release: ``at_detection`` or ``when_due``.
        idle_timeout: s without a sample, once samples came, before a fault (0: never).
        ports: where the answers go.
        now: the monotonic clock, s.
    """

    def __init__(
        self,
        core: StepCore,
        params: TriggerParams,
        *,
        backend: str,
        send_release: str,
        idle_timeout: float,
        ports: TriggerPorts,
        now: Callable[[], float] = time.monotonic,
    ) -> None:
        self.core = core
        self.params = params
        self.backend = backend
        self.idle_timeout = idle_timeout
        self._ports = ports
        self._status_out = ports.status
        self._now = now
        self._at_detection = send_release == "at_detection"
        self._wave = params.detector_signal == "wave_force"
        self.step_latency_s: list[float] = []
        self.done = False
        self.exit_code = EXIT_OK
        self.fault: str | None = None
        self.samples_received = 0
        self.releases_sent = 0
        self._last_rx = 0.0
        self._idle = Confirmed(IDLE_CONFIRM_S)
        self.ending = Ending()

    @property
    def ended(self) -> bool:
        """The run's last sample is answered (the node lingers, then goes)."""
        return self.ending.at is not None

    # --------------------------------------------------------------- samples
    def on_sample(self, data: bytes) -> None:
        """One PlantSample (CDR)."""
        if self.done:
            return
        self.samples_received += 1
        self._last_rx = self._now()
        stamp, k, _, _, acc, wave, _, _, _, _, _, plant_state = unpack_plant_sample(data)
        if plant_state == _EPISODE:
            self._rearm()  # a new episode: the plant was reset
        if self._decide(k, wave if self._wave else acc):
            self._answer(stamp, k, plant_state)

    def on_batch(self, b: PlantBatch) -> None:
        """One PlantSampleBatch, decoded: its samples in order, then one status."""
        states = b.plant_state.tobytes()
        n = len(states)
        if self.done or n == 0:
            return
        self.samples_received += n
        self._last_rx = self._now()
        column = b.floats[3 if self._wave else 2]
        first = b.first_sample_index
        stamp_last = b.stamp_ns + (n - 1) * b.sample_period_ns
        episode = (
            {i for i, state in enumerate(states) if state == _EPISODE}
            if _EPISODE_BYTE in states
            else set()
        )
        run = getattr(self.core, "run", None)  # the C core: a batch per call
        if run is not None:
            if not self._run_batch(run, first, column, episode):
                return
            self._answer(stamp_last, first + n - 1, states[-1])
            return
        skip = getattr(self.core, "skip_quiet", None)  # the Python core's quiet stretches
        i = 0
        if skip is not None and not episode:
            i = skip(first, column)
            if i == n:  # a quiet batch
                self._answer(stamp_last, first + n - 1, states[-1])
                return
        values = column.tolist()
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
        self._answer(stamp_last, first + n - 1, states[-1])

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
            raise FirmwareError(f"backend {self.backend} cannot re-arm for episodes")
        reset()

    def _decide(self, k: int, x: float) -> bool:
        """Step the core with sample k; send the release command when it is time to.
        Returns False when the decider failed (the run then ends with a fault)."""
        core = self.core
        before = core.state
        t0 = time.perf_counter()
        try:
            action = core.step(k, x)
        except FirmwareError as exc:  # the board in the loop went fail-safe or died
            self.fail(str(exc))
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
        k_det = self.core.k_det
        self._ports.release(k, due, k_det)
        self.releases_sent += 1
        self._ports.note(
            f"slam detected at sample {k_det}; release command for sample {due} sent at sample {k}"
        )

    def _answer(self, stamp: int, k: int, plant_state: int) -> None:
        """The status for sample k (the last of a message) and the end of the run."""
        core = self.core
        self._status_out(
            pack_trigger_status(
                stamp,
                k,
                core.state,
                core.value,
                core.count,
                core.delay_remaining,
                core.faults,
                core.release_free_until(),
            )
        )
        if plant_state not in (_RUNNING, _EPISODE) and self.ending.at is None:
            # stay up a little so that the reliable writers can repeat what was lost
            self.ending.begin(self._now(), END_LINGER_S)
            self._ports.ended()

    # ---------------------------------------------------------------- ending
    def fail(self, reason: str) -> None:
        """End the run with a fault."""
        self.fault = reason
        self._ports.fault(reason)
        self.exit_code = EXIT_FAULT
        self.done = True

    def check_idle(self, now: float) -> None:
        """Once samples have come, none for ``idle_timeout`` s (confirmed) is a fault."""
        limit = self.idle_timeout
        if self.done or self.ended or not self.samples_received or limit <= 0:
            return
        if self._idle.check(now - self._last_rx > limit, now):
            self.fail(
                f"no plant sample for idle_timeout = {limit:g} s after sample "
                f"{self.core.k_last} (is psmeid_plant running?); stopping"
            )

    def may_go(self, now: float) -> bool:
        """After the last answer: the linger is over and every reader acknowledged (or
        the wait for that is over); then :attr:`done`."""
        if self.ending.over(now, self._ports.all_acked):
            self.done = True
            return True
        return False

    def latency_summary(self) -> str:
        """One line: the decider and its answer time per sample (wall, step call only)."""
        lat = sorted(self.step_latency_s)
        if not lat:
            return f"backend {self.backend}: no samples"
        p99 = lat[min(len(lat) - 1, int(0.99 * len(lat)))]
        line = (
            f"backend {self.backend}: {len(lat)} samples, step latency mean "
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

    def close(self) -> None:
        """End a firmware board in the loop (if any)."""
        close = getattr(self.core, "close", None)
        if close is not None:
            close()
