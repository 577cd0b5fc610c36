"""The plant's protocol object (gate, lookahead, late statuses, actuator), pure.

Property tests drive it against the real TriggerCore through queues delivered in an
arbitrary (generated) order, as two processes would see them: in lockstep the release is
always applied exactly at its due sample, however late the messages come; a command that
comes after its due sample is applied on arrival and its lateness reported.
"""

from __future__ import annotations

from collections import deque

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from psmeid_ros.interfaces.messages import NEVER
from psmeid_ros.model.protocol import PlantProtocol
from psmeid_ros.trigger.core import (
    ACTION_RELEASE,
    STATE_ARMED,
    STATE_DETECTED,
    STATE_RELEASED,
    TriggerCore,
    TriggerParams,
)


def _run(
    wave: list[float],
    schedule: list[int],
    *,
    lockstep: bool,
    at_detection: bool,
    actuation: str = "at_due",
    delay: int = 5,
):
    """Plant + trigger over n = len(wave) - 1 samples; ``schedule`` picks who moves next.

    Returns (protocol, due sample the trigger commanded or None, samples the plant was at
    when each status/command arrived).
    """
    n = len(wave) - 1
    core = TriggerCore(TriggerParams(debounce=2, delay_samples=delay, threshold=1.0))
    proto = PlantProtocol(n, lockstep=lockstep, lookahead_max=8, actuation=actuation)
    samples: deque[int] = deque([0])  # plant -> trigger
    statuses: deque[tuple[int, int, int]] = deque()  # trigger -> plant
    commands: deque[int] = deque()
    proto.start(0.0)
    due = None
    steps = iter(schedule)
    for _ in range(20 * len(wave) + 200):
        choice = next(steps, None)
        if choice is None:
            choice = len(schedule)  # then everything in a fixed order
        moves = []
        if proto.k < n and proto.budget(1):
            moves.append("plant")
        if samples:
            moves.append("trigger")
        if statuses:
            moves.append("status")
        if commands:
            moves.append("command")
        if not moves:
            break
        move = moves[choice % len(moves)]
        if move == "plant":
            k = proto.k + 1
            proto.advanced(k)
            samples.append(k)
        elif move == "trigger":
            k = samples.popleft()
            before = core.state
            action = core.step(k, wave[k])
            if at_detection and before == STATE_ARMED and core.state != STATE_ARMED:
                if core.state in (STATE_DETECTED, STATE_RELEASED):  # (RELEASED at once: delay 0)
                    due = core.k_det + delay
                    commands.append(due)
            elif not at_detection and action == ACTION_RELEASE:
                due = k
                commands.append(due)
            statuses.append((k, core.state, core.release_free_until()))
        elif move == "status":
            proto.on_status(*statuses.popleft(), now=0.0)
        else:
            proto.on_command(commands.popleft())
    return proto, due


waves = st.lists(st.sampled_from([0.0, 0.5, 2.0, 3.0]), min_size=5, max_size=60)
schedules = st.lists(st.integers(0, 3), max_size=400)


@settings(max_examples=300, deadline=None)
@given(wave=waves, schedule=schedules, at_detection=st.booleans(), delay=st.integers(0, 6))
def test_lockstep_applies_every_release_exactly_at_its_due_sample(
    wave, schedule, at_detection, delay
):
    proto, due = _run(wave, schedule, lockstep=True, at_detection=at_detection, delay=delay)
    assert proto.finished  # the run always completes
    if due is None:
        assert proto.actuation is None
        return
    a = proto.actuation
    assert a is not None and a.due_sample == due
    assert a.apply_sample == due and a.late_samples == 0 and a.slack_samples >= 0
    assert proto.max_lead <= 8


@settings(max_examples=300, deadline=None)
@given(wave=waves, schedule=schedules, delay=st.integers(0, 6))
def test_paced_release_is_at_due_when_early_else_on_arrival(wave, schedule, delay):
    proto, due = _run(wave, schedule, lockstep=False, at_detection=True, delay=delay)
    if due is None or proto.actuation is None:
        return
    a = proto.actuation
    if a.arrival_sample <= due:
        assert a.apply_sample == due and a.late_samples == 0
    else:
        assert a.apply_sample == a.arrival_sample and a.late_samples == a.arrival_sample - due
    assert a.slack_samples == due - a.arrival_sample


def test_on_arrival_mode_ignores_the_due_sample():
    proto = PlantProtocol(100, lockstep=False, actuation="on_arrival")
    proto.start(0.0)
    proto.advanced(12)
    a = proto.on_command(31)
    assert a is not None and a.apply_sample == 12 and a.slack_samples == 19
    assert proto.on_command(40) is None and proto.ignored_commands == 1


def test_late_command_applied_on_arrival_and_reported():
    proto = PlantProtocol(100, lockstep=False)
    proto.start(0.0)
    proto.advanced(40)
    a = proto.on_command(31)
    assert a is not None and a.apply_sample == 40 and a.late_samples == 9 and a.slack_samples == -9


def test_silent_trigger_is_reported_after_timeout_and_confirmation():
    proto = PlantProtocol(100, status_timeout=2.0, confirm_s=0.05)
    proto.start(0.0)
    assert proto.budget(10) == 0  # no status yet: sample 0 may not be left
    assert proto.overdue(1.0) is None
    assert proto.overdue(2.5) is None  # first seen late: confirm
    assert proto.overdue(2.52) is None
    reason = proto.overdue(2.6)
    assert reason is not None and "no trigger status for sample 0" in reason
    # a status arriving resets the wait
    proto.on_status(0, 0, 30, now=2.7)
    assert proto.overdue(2.8) is None
    assert proto.budget(100) == 31  # samples 0..30 may be left (free_until 30)


def test_released_status_without_command_blocks_and_is_named():
    proto = PlantProtocol(100, status_timeout=1.0, confirm_s=0.0)
    proto.start(0.0)
    for k in range(1, 6):
        proto.advanced(k)
        proto.on_status(k, 2 if k == 5 else 0, 2**64 - 1 if k == 5 else 10, now=0.0)
    assert not proto.may_leave(5)  # RELEASED at 5, command not here
    proto.overdue(2.0)
    reason = proto.overdue(2.0)
    assert reason is not None and "RELEASED for sample 5" in reason
    proto.on_command(5)
    assert proto.may_leave(5)


def test_budget_is_the_run_of_samples_may_leave_allows() -> None:
    """budget(limit) counts the samples from the plant's own on that may_leave allows, up
    to the first it refuses (below the last sample), in every state the gate can be in."""
    rng = np.random.default_rng(7)
    for _ in range(3000):
        n = int(rng.integers(1, 120))
        proto = PlantProtocol(n, lookahead_max=int(rng.integers(1, 40)))
        proto.k = int(rng.integers(0, n + 1))
        proto.status_k = int(rng.integers(-1, proto.k + 1))
        proto.free_until = int(
            rng.choice([-1, NEVER, int(rng.integers(proto.status_k, proto.status_k + 60))])
        )
        proto.released_at = None if rng.random() < 0.5 else int(rng.integers(0, n + 1))
        proto.command_due = None if rng.random() < 0.7 else int(rng.integers(0, n + 1))
        limit = int(rng.integers(0, 50))
        want, k = 0, proto.k
        while want < limit and k + want < n and proto.may_leave(k + want):
            want += 1
        assert proto.budget(limit) == want
