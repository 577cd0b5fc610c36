"""The pure trigger state machine: detection, delay, one release, faults."""

from __future__ import annotations

import math

import pytest

from psmeid_ros.errors import ParameterError
from psmeid_ros.model.simulate import simulate
from psmeid_ros.params.physics import PlantParams
from psmeid_ros.trigger.core import (
    ACTION_RELEASE,
    FAULT_CLOCK_BACKWARDS,
    FAULT_MISSING,
    FAULT_NAN,
    FAULT_STUCK,
    STATE_ARMED,
    STATE_DETECTED,
    STATE_FAULT,
    STATE_RELEASED,
    TriggerCore,
    TriggerParams,
    f32,
)


def run(core: TriggerCore, values, ticks=None) -> list[int]:
    ticks = range(len(values)) if ticks is None else ticks
    return [k for k, v in zip(ticks, values, strict=True) if core.step(k, v) == ACTION_RELEASE]


def test_threshold_debounce_and_delay_in_whole_samples():
    core = TriggerCore(TriggerParams(threshold=1.0, debounce=3, delay_samples=5))
    values = [0, 2, 0, 2, 2, 2, 2, 2, 0, 0, 0, 0, 0, 0]
    released = run(core, values)
    # above threshold at 3, 4, 5 -> detected at 5 (debounce 3, the blip at 1 reset), release 5 later
    assert core.k_det == 5
    assert released == [10]
    assert core.state == STATE_RELEASED


def test_release_on_a_simulated_slam_matches_round_of_0p1_T_w():
    p = PlantParams(damper="none")
    res = simulate(p)
    core = TriggerCore(
        TriggerParams(threshold=2.0, debounce=2, delay_samples=p.release_delay_samples)
    )
    released = run(core, res.wave_force)
    first_above = next(k for k, f in enumerate(res.wave_force) if f > 2.0)
    assert core.k_det == first_above + 1
    assert released == [core.k_det + 28]
    assert p.release_delay_samples == round(0.1 * p.T_w / p.sample_period)


def test_never_releases_twice_and_never_without_slam():
    core = TriggerCore(TriggerParams(threshold=1.0, debounce=1, delay_samples=0))
    assert run(core, [5.0] * 50) == [0]
    quiet = TriggerCore(TriggerParams(threshold=1.0))
    assert run(quiet, [0.99] * 1000) == []
    assert quiet.state == STATE_ARMED


def test_acceleration_detector_uses_magnitude():
    core = TriggerCore(
        TriggerParams(
            detector_signal="tip_acceleration", threshold=50.0, debounce=1, delay_samples=2
        )
    )
    assert run(core, [-10.0, -60.0, 0.0, 0.0, 0.0]) == [3]


def test_nan_faults_and_blocks_release():
    core = TriggerCore(TriggerParams(threshold=1.0, debounce=1, delay_samples=3))
    assert run(core, [0.0, 2.0, math.nan, 2.0, 2.0, 2.0, 2.0]) == []
    assert core.state == STATE_FAULT and core.faults & FAULT_NAN


def test_gaps_up_to_max_gap_keep_tick_time():
    core = TriggerCore(TriggerParams(threshold=1.0, debounce=1, delay_samples=5, max_gap=2))
    ticks = [0, 1, 2, 4, 6, 8]  # gaps of one sample
    assert run(core, [0, 2, 0, 0, 0, 0], ticks) == [6]  # k_det 1 + 5 -> due at 6
    core2 = TriggerCore(TriggerParams(threshold=1.0, debounce=1, delay_samples=5, max_gap=2))
    ticks2 = [0, 1, 2, 3, 5, 8]  # due at 6, samples 6, 7 lost: sent at the next one received
    assert run(core2, [0, 2, 0, 0, 0, 0], ticks2) == [8]
    core3 = TriggerCore(TriggerParams(threshold=1.0, max_gap=2))
    run(core3, [0, 0, 0], [0, 1, 5])
    assert core3.state == STATE_FAULT and core3.faults == FAULT_MISSING


def test_duplicates_ignored_backwards_faults():
    core = TriggerCore(TriggerParams(threshold=1.0))
    run(core, [0.0, 0.5, 0.5, 0.7], [0, 1, 1, 2])
    assert core.duplicates == 1 and core.state == STATE_ARMED
    core.step(1, 0.5)  # index went backwards
    assert core.state == STATE_FAULT and core.faults == FAULT_CLOCK_BACKWARDS
    other = TriggerCore(TriggerParams(threshold=1.0))
    run(other, [0.0, 0.5, 0.9], [0, 1, 1])  # same index, another value
    assert other.faults == FAULT_CLOCK_BACKWARDS


def test_stuck_sensor():
    core = TriggerCore(TriggerParams(threshold=10.0, stuck_samples=5))
    run(core, [0.0] * 20)  # a true zero is idle, not stuck
    assert core.state == STATE_ARMED
    run(core, [3.25] * 6, range(20, 26))
    assert core.state == STATE_FAULT and core.faults == FAULT_STUCK


def test_float32_comparison_at_the_threshold():
    thr = 0.1
    core = TriggerCore(TriggerParams(threshold=thr, debounce=1, delay_samples=0))
    # a double slightly above 0.1 rounds to the same float32: not above the threshold
    assert f32(0.1 + 1e-12) == f32(thr)
    assert run(core, [0.1 + 1e-12]) == []
    assert run(core, [0.1000001], [1]) == [1]
    assert core.state == STATE_RELEASED
    assert core.delay_remaining == 0


def test_reset_and_delay_remaining():
    core = TriggerCore(TriggerParams(threshold=1.0, debounce=1, delay_samples=4))
    run(core, [2.0, 0.0])
    assert core.state == STATE_DETECTED and core.delay_remaining == 3
    core.reset()
    assert core.state == STATE_ARMED and core.faults == 0 and core.seen == 0


@pytest.mark.parametrize(
    ("kw", "key"),
    [
        ({"threshold": 0.0}, "threshold"),
        ({"threshold": math.nan}, "threshold"),
        ({"threshold": 1e40}, "threshold"),
        ({"debounce": 0}, "debounce"),
        ({"delay_samples": -2}, "delay_samples"),
        ({"max_gap": 1.5}, "max_gap"),
        ({"detector_signal": "pressure"}, "detector_signal"),
    ],
)
def test_bad_trigger_params(kw, key):
    with pytest.raises(ParameterError) as info:
        TriggerParams(**kw)
    assert info.value.key == key


def test_from_mapping_defaults_delay_from_physics():
    tp = TriggerParams.from_mapping({"threshold": 3, "debounce": 2.0}, default_delay=28)
    assert tp.delay_samples == 28 and tp.threshold == 3.0 and tp.debounce == 2
    assert TriggerParams.from_mapping({"delay_samples": 7}, default_delay=28).delay_samples == 7
