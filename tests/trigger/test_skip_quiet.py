"""TriggerCore.skip_quiet (a batch's quiet stretches at once) against step() sample by sample.

Generated streams (values around the threshold, NaN, inf, repeats, gaps between batches)
cut into generated batches: the core that skips quiet prefixes and steps the rest must end
every batch in exactly the state, and take exactly the actions, of a core stepped sample by
sample.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from psmeid_ros.trigger.core import TriggerCore, TriggerParams

FIELDS = ("state", "faults", "count", "k_det", "k_last", "k_release", "seen", "same", "value")
VALUES = st.sampled_from([0.0, -0.0, 0.5, 1.0, 1.5, 2.0, 2.5, -3.0, 1e40, math.nan, math.inf])


def _state(c: TriggerCore) -> tuple:
    v = c.value
    return (*(getattr(c, f) for f in FIELDS[:-1]), "nan" if math.isnan(v) else v, c.last_bits)


@settings(max_examples=400, deadline=None)
@given(
    values=st.lists(VALUES, min_size=1, max_size=80),
    cuts=st.lists(st.integers(1, 12), min_size=1, max_size=40),
    gaps=st.lists(st.integers(0, 3), max_size=40),
    detector=st.sampled_from(["wave_force", "tip_acceleration"]),
    delay=st.integers(0, 5),
    debounce=st.integers(1, 3),
)
def test_skip_quiet_equals_step_by_step(values, cuts, gaps, detector, delay, debounce):
    params = TriggerParams(
        detector_signal=detector, threshold=1.0, debounce=debounce, delay_samples=delay
    )
    a, b = TriggerCore(params), TriggerCore(params)
    k = 0
    i = 0
    skipped = 0
    for n, cut in enumerate(cuts):
        batch = values[i : i + cut]
        if not batch:
            break
        i += cut
        k += gaps[n] if n < len(gaps) else 0  # a gap between batches (maybe > max_gap)
        ks = list(range(k, k + len(batch)))
        k += len(batch)
        acts_a = [a.step(kk, x) for kk, x in zip(ks, batch, strict=True)]
        acts_b = []
        arr = np.array(batch, dtype=np.float64)
        j = 0
        while j < len(batch):
            m = b.skip_quiet(ks[j], arr[j:])
            if m:
                acts_b += [0] * m
                skipped += m
                j += m
                continue
            acts_b.append(b.step(ks[j], batch[j]))
            j += 1
        assert acts_a == acts_b
        assert _state(a) == _state(b)
        assert a.release_free_until() == b.release_free_until()
        assert a.delay_remaining == b.delay_remaining


def test_quiet_batches_are_skipped_whole_and_events_are_not():
    c = TriggerCore(TriggerParams(threshold=2.0, debounce=2, delay_samples=28))
    assert c.skip_quiet(0, np.zeros(100)) == 100 and c.k_last == 99 and c.seen
    # the first sample above the threshold stops the skip; it is stepped by step()
    arr = np.array([0.5, 0.7, 3.0, 3.0, 0.1])
    assert c.skip_quiet(100, arr) == 2
    assert c.step(102, 3.0) == 0 and c.step(103, 3.0) == 0 and c.state == 1  # DETECTED
    # DETECTED: quiet up to the tick before the release (103 + 28)
    assert c.skip_quiet(104, np.full(100, 5.0)) == 131 - 104
    assert c.step(131, 5.0) == 1  # ACTION_RELEASE
