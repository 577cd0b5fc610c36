"""Causal pacing without rclpy: a fake clock that delivers a fake trigger's answers a
fixed latency after each message. The plant stalls exactly when the lockstep gate
(``release_free_until``, the command) allows no sample, counts its stalls and their wall
time, never integrates a sample the gate does not allow, and applies the release at its
commanded sample even when the trigger answers later than the release delay (free pacing,
in the same set-up, applies it late)."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from psmeid_ros.interfaces.messages import NEVER, TriggerState
from psmeid_ros.params.nodes import PlantSettings
from psmeid_ros.runtime.ending import EXIT_FAULT
from psmeid_ros.runtime.ending import STATUS_CONFIRM_S as CONFIRM_S
from psmeid_ros.runtime.paced import COMPUTE_LEAD_S, START_SETTLE_S
from psmeid_ros.runtime.plant import PlantRuntime

from .conftest import PERIOD_NS, FakeClock, FakeStepper, NoSensor, Sent, Wire, physics

WPS = PERIOD_NS * 1e-9  # wall s per sample at real_time_factor 1
ARMED, RELEASED = int(TriggerState.ARMED), int(TriggerState.RELEASED)


class TriggerClock(FakeClock):
    """A fake clock that runs scheduled calls (the trigger's answers) when its time passes
    them in a sleep or wait; ``tick`` is called at every wait (the node's timer)."""

    def __init__(self) -> None:
        super().__init__()
        self.pending: list[tuple[float, int, Callable[[], None]]] = []
        self.tick: Callable[[float], object] = lambda _: None
        self._seq = 0

    def at(self, t: float, fn: Callable[[], None]) -> None:
        self._seq += 1
        self.pending.append((t, self._seq, fn))
        self.pending.sort(key=lambda e: (e[0], e[1]))

    def _run_until(self, target: float, stop: Any = None) -> None:
        while self.pending and self.pending[0][0] <= target:
            t, _, fn = self.pending.pop(0)
            self.t = max(self.t, t)
            fn()
            if stop is not None and stop.is_set():
                return
        self.t = max(self.t, target)

    def sleep(self, seconds: float) -> None:
        self.sleeps.append(seconds)
        self._run_until(self.t + max(seconds, 0.0))

    def wait(self, seconds: float, stop: Any) -> None:
        if not stop.is_set():
            self._run_until(self.t + max(seconds, 0.0), stop)
        self.tick(self.t)


@dataclasses.dataclass
class Run:
    clock: TriggerClock
    wire: Wire
    rt: PlantRuntime
    #: per integration: (first sample left, count, whether the gate allowed every one)
    steps: list[tuple[int, int, bool]]


def _run(
    *,
    latency: float | None,
    pacing: str = "causal",
    n: int = 100,
    batch: int = 10,
    delay: int = 10,
    detect: int | None = None,
    episodes: int = 1,
) -> Run:
    """A paced run at real-time factor 1 against a trigger answering each message
    ``latency`` s after it went out (None: never): a status for its last sample with
    release_free_until = k + delay, and at the message holding ``detect`` the command
    naming detect + delay, then RELEASED statuses."""
    clock = TriggerClock()
    stepper = FakeStepper(clock)
    wire = Wire(clock, batch == 1)
    settings = dataclasses.replace(
        PlantSettings(), mode="paced", pacing=pacing, real_time_factor=1.0, episodes=episodes
    )
    rt = PlantRuntime(
        settings, physics(n), stepper, NoSensor(), wire.ports(), batch=batch, clock=clock
    )
    steps: list[tuple[int, int, bool]] = []
    inner = stepper.advance_outputs

    def advance(count: int) -> tuple[np.ndarray, np.ndarray]:
        k = rt.k
        gate = rt.protocol
        steps.append((k, count, all(gate.may_leave(j) for j in range(k, k + count))))
        return inner(count)

    stepper.advance_outputs = advance  # type: ignore[method-assign]
    released = [False]

    def answer(sent: Sent) -> None:
        if latency is None:
            return
        k = sent.samples[-1][0]
        t = sent.at + latency
        if detect is not None and not released[0] and k >= detect:
            released[0] = True
            clock.at(t, lambda: rt.on_release(detect + delay, detect, detect * PERIOD_NS))
        state, free = (RELEASED, NEVER) if released[0] else (ARMED, k + delay)
        clock.at(t, lambda: rt.on_status(k, state, free))

    wire.on_samples = answer
    clock.tick = rt.tick
    assert rt.start() is True
    rt.run_paced()
    return Run(clock, wire, rt, steps)


def test_a_trigger_faster_than_the_gate_needs_never_stalls_the_plant() -> None:
    # message i + 1 needs the status of message i: it comes 0.5 message periods later
    run = _run(latency=0.5 * 10 * WPS)
    assert run.rt.stalls == 0 and run.rt.stall_s == 0.0
    assert run.wire.indices() == list(range(101))
    assert run.rt.deadline_misses == 0
    assert run.rt.achieved_real_time_factor == pytest.approx(1.0, rel=1e-6)
    assert all(ok for _, _, ok in run.steps)


def test_the_plant_stalls_exactly_when_the_gate_is_closed_and_times_the_stalls() -> None:
    # delay = batch: message i + 1 needs the status of message i, which comes two message
    # periods after it: every message from the second on waits (9 of them), each for
    # latency - period + COMPUTE_LEAD_S (it was to start COMPUTE_LEAD_S before its deadline)
    period = 10 * WPS
    run = _run(latency=2 * period)
    rt = run.rt
    assert rt.stalls == 9
    assert rt.stall_s == pytest.approx(9 * (period + COMPUTE_LEAD_S), rel=1e-6)
    assert run.wire.indices() == list(range(101))
    assert all(ok for _, _, ok in run.steps)
    # the clock resumes after each stall: no message counts as a miss, and the run took
    # its sim time plus the stalls
    assert rt.deadline_misses == 0
    assert rt.run_wall_time_s == pytest.approx(100 * WPS + rt.stall_s, rel=1e-6)
    assert rt.achieved_real_time_factor == pytest.approx(100 * WPS / rt.run_wall_time_s)
    res = rt.result()
    assert (res["pacing"], res["stalls"], res["stall_s"]) == ("causal", 9, rt.stall_s)
    # with twice the delay the same trigger keeps up: a status two messages back suffices
    assert _run(latency=1.5 * period, delay=20).rt.stalls == 0


def test_a_slow_trigger_releases_at_the_commanded_sample_only_with_causal_pacing() -> None:
    # the answers take 80 samples' time, the release delay is 28 samples
    kw: dict[str, Any] = {"latency": 80 * WPS, "n": 400, "delay": 28, "detect": 100}
    causal = _run(**kw)
    rt = causal.rt
    assert rt.release_applied_sample == 128
    assert rt.protocol.actuation is not None and rt.protocol.actuation.late_samples == 0
    assert rt.stalls > 0
    assert all(ok for _, _, ok in causal.steps)
    # the switch flag: first set on the sample after the applied one
    flags = [r[2] for r in causal.wire.rows()]
    assert flags.index(True) == 129 and all(flags[129:])
    assert causal.wire.indices() == list(range(401))
    free = _run(pacing="free", **kw)
    assert free.rt.stalls == 0 and free.rt.result()["stalls"] is None
    assert free.rt.protocol.actuation is not None
    assert free.rt.protocol.actuation.late_samples > 0


def test_a_silent_trigger_ends_a_stalled_run_with_a_fault_after_status_timeout() -> None:
    run = _run(latency=None)
    rt = run.rt
    assert rt.exit_code == EXIT_FAULT and rt.fault is not None
    assert rt.fault.startswith("causal pacing: no trigger status for sample 0 within")
    # sample 0 promised nothing: nothing past it was integrated but the FAULT sample
    assert run.wire.indices() == [0, 1]
    # one stall, from the clock's start (START_SETTLE_S after sample 0, the last answer
    # heard) to the confirmed timeout
    assert rt.stalls == 1
    timeout = PlantSettings().status_timeout
    assert timeout - START_SETTLE_S <= rt.stall_s <= timeout + CONFIRM_S + 0.1


def test_episodes_are_gated_by_answers_in_global_indices() -> None:
    # the trigger answers with the wire's (global) indices: every episode's gate opens on
    # them, a late answer of the previous episode opens nothing
    run = _run(latency=2 * 10 * WPS, episodes=3)
    rt = run.rt
    assert rt.fault is None and rt.exit_code == 0
    assert run.wire.indices() == list(range(303))
    assert all(ok for _, _, ok in run.steps)
    # each episode: its first message waits for the answer to its sample 0 (published at
    # its own deadline, answered two message periods later), then 9 stalls as in episode 0
    assert rt.stalls == 9 + 2 * 10
