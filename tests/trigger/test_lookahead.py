"""``TriggerCore.release_free_until``: the lockstep lookahead bound is safe and exact.

Safe: no release ever answers a tick at or below a bound reported earlier. Exact: from
any state, feeding samples above the threshold at every following tick releases at
exactly bound + 1, so the plant is never held back further than it must be.
"""

from __future__ import annotations

import copy
import math

from hypothesis import given, settings
from hypothesis import strategies as st

from psmeid_ros.trigger.core import (
    ACTION_RELEASE,
    NEVER,
    STATE_FAULT,
    STATE_RELEASED,
    TriggerCore,
    TriggerParams,
)

THR = 1.0
values = st.one_of(
    st.sampled_from([0.0, 0.5, 2.0, 3.0, -2.0, math.nan]),
    st.floats(-5.0, 5.0, allow_nan=False),
)
streams = st.lists(st.tuples(st.integers(0, 3), values), min_size=1, max_size=80)
params = st.builds(
    TriggerParams,
    threshold=st.just(THR),
    debounce=st.integers(1, 4),
    delay_samples=st.integers(0, 30),
    max_gap=st.integers(0, 3),
    stuck_samples=st.sampled_from([0, 3]),
)


def test_examples() -> None:
    core = TriggerCore(TriggerParams(threshold=THR, debounce=2, delay_samples=28))
    assert core.release_free_until() == -1  # nothing seen: nothing promised
    core.step(0, 0.0)
    assert core.release_free_until() == 0 + 2 + 28 - 1
    core.step(1, 2.0)  # one above: detection at 2 at the earliest
    assert core.release_free_until() == 1 + 1 + 28 - 1
    core.step(2, 2.0)  # detected at 2: release at 30
    assert core.release_free_until() == 29
    for k in range(3, 30):
        assert core.step(k, 0.0) != ACTION_RELEASE
        assert core.release_free_until() == 29
    assert core.step(30, 0.0) == ACTION_RELEASE
    assert core.release_free_until() == NEVER


@settings(max_examples=300, deadline=None)
@given(p=params, stream=streams)
def test_no_release_at_or_below_an_earlier_bound(p: TriggerParams, stream) -> None:
    core = TriggerCore(p)
    k = -1
    bound = -1
    for gap, x in stream:
        k += 1 + gap
        action = core.step(k, x)
        if action == ACTION_RELEASE:
            assert k > bound
        now = core.release_free_until()
        assert now >= bound or core.state == STATE_FAULT  # never shrinks while armed
        assert now >= k  # this tick is answered: no release can still answer it
        if core.state in (STATE_RELEASED, STATE_FAULT):
            assert now == NEVER
        bound = max(bound, now)


@settings(max_examples=300, deadline=None)
@given(p=params, stream=streams)
def test_bound_is_exact(p: TriggerParams, stream) -> None:
    core = TriggerCore(p)
    k = -1
    for gap, x in stream:
        k += 1 + gap
        core.step(k, x)
        bound = core.release_free_until()
        if bound == NEVER:
            return
        probe = copy.copy(core)
        j = k
        while True:  # above the threshold at every following tick, all different values
            j += 1
            if probe.step(j, 2.0 + 1e-3 * (j - k)) == ACTION_RELEASE:
                break
            assert j <= bound
        assert j == bound + 1
