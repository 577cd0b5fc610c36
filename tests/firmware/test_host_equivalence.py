"""The C trigger (host gcc build, ctypes) and the Python core decide identically.

Every sample is compared: action, state, fault bits, counters, ticks, last value bits.
"""

from __future__ import annotations

import math
import struct
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from psmeid_ros.errors import FirmwareError, ParameterError
from psmeid_ros.firmware.host import HostTrigger
from psmeid_ros.trigger.core import (
    ACTION_RELEASE,
    FAULT_CLOCK_BACKWARDS,
    FAULT_MISSING,
    FAULT_NAN,
    FAULT_STUCK,
    STATE_DETECTED,
    STATE_FAULT,
    STATE_RELEASED,
    TriggerCore,
    TriggerParams,
)
from psmeid_ros.trigger.perturb import PERTURBATIONS
from tests.firmware.conftest import THRESHOLDS, Recorded
from tests.firmware.lockstep import lockstep, snapshot

U64_MAX = 2**64 - 1
NEG_NAN = struct.unpack("<d", struct.pack("<Q", 0xFFF8000000000000))[0]
PAYLOAD_NAN = struct.unpack("<d", struct.pack("<Q", 0x7FF4000000000001))[0]  # signalling


@pytest.mark.parametrize("signal", sorted(THRESHOLDS))
@pytest.mark.parametrize("damper", ["none", "pmeid", "psmeid"])
def test_simulated_runs_identical(
    recorded: dict[tuple[str, str], Recorded], host_lib: Path, damper: str, signal: str
) -> None:
    rec = recorded[damper, signal]
    params = TriggerParams(
        detector_signal=signal, threshold=THRESHOLDS[signal], delay_samples=rec.delay_samples
    )
    decisions = lockstep(params, rec.ticks, rec.values, host_lib)
    # Not a vacuous comparison: the slam is detected and released delay_samples later.
    assert [d[3] for d in decisions] == [STATE_DETECTED, STATE_RELEASED]
    (_, k_det, _, _), (_, k_rel, action, _) = decisions
    assert action == ACTION_RELEASE
    assert k_rel - k_det == rec.delay_samples == 28


PARAM_SETS: dict[str, dict[str, Any]] = {
    "default": {},
    "strict": {"max_gap": 0, "stuck_samples": 3},
    "debounce4_delay0": {"debounce": 4, "delay_samples": 0, "max_gap": 1, "stuck_samples": 1},
}


@pytest.mark.parametrize("signal", sorted(THRESHOLDS))
@pytest.mark.parametrize("name", sorted(PERTURBATIONS))
def test_every_perturbation_identical(
    recorded: dict[tuple[str, str], Recorded], host_lib: Path, name: str, signal: str
) -> None:
    rec = recorded["psmeid", signal]
    for seed in range(5):
        ticks, values = PERTURBATIONS[name](rec.ticks, rec.values, seed=seed)
        for kw in PARAM_SETS.values():
            params = TriggerParams(detector_signal=signal, threshold=THRESHOLDS[signal], **kw)
            lockstep(params, ticks, values, host_lib)


def test_perturbations_reach_every_fault_and_shift_the_release(
    recorded: dict[tuple[str, str], Recorded],
) -> None:
    """The perturbation matrix above is not vacuous: it drives the cores into every fault
    and moves detection/release (checked on the Python core; equality is tested above)."""
    rec = recorded["psmeid", "wave_force"]
    faults = 0
    releases = set()
    for name in PERTURBATIONS:
        for seed in range(5):
            ticks, values = PERTURBATIONS[name](rec.ticks, rec.values, seed=seed)
            for kw in PARAM_SETS.values():
                core = TriggerCore(TriggerParams(**kw))
                for k, x in zip(ticks.tolist(), values.tolist(), strict=True):
                    core.step(int(k), x)
                faults |= core.faults
                if core.state == STATE_RELEASED:
                    releases.add(core.k_release)
    assert faults == FAULT_NAN | FAULT_MISSING | FAULT_CLOCK_BACKWARDS | FAULT_STUCK
    assert len(releases) >= 3


# --- edge cases, one at a time ----------------------------------------------------------------

EDGE_STREAMS = {
    # NaN of either sign or any payload repeated on the same tick: a duplicate after RELEASED.
    "nan_sign_duplicate": ([0, 1, 2, 2, 3, 3], [5.0, 5.0, math.nan, NEG_NAN, PAYLOAD_NAN, NEG_NAN]),
    "zero_signs": ([0, 1, 1, 2], [0.0, 0.0, -0.0, -0.0]),
    "top_of_u64": ([U64_MAX - 3, U64_MAX - 2, U64_MAX - 1, U64_MAX], [9.0, 9.0, 9.0, 9.0]),
    "float32_overflow": ([0, 1, 2], [3.4028235e38, 3.4028235677973366e38, 3.5e38]),
    "halfway_to_next_float": (
        [0, 1, 2, 3],
        [2.0 + 2.0**-23, 2.0 + 2.0**-23, 2.0 + 3 * 2.0**-24, 3.0],
    ),
    "subnormal": ([0, 1, 2], [1e-45, 1e-45, 1.4e-45]),
    "gap_then_backwards": ([0, 1, 4, 3, 10], [3.0, 3.0, 3.0, 3.0, 3.0]),
    "huge_tick_jump": ([0, U64_MAX], [3.0, 3.0]),
    "stuck_then_release": ([0, 1, 2, 3, 4, 5], [3.0, 3.0, 3.0, 3.0, 3.0, 3.0]),
    # a free-running 32-bit hardware tick wrapping (11.9 h at 100 kHz), and 64-bit ticks
    # crossing 2**32: both run on
    "raw_u32_wrap": ([2**32 - 2, 2**32 - 1, 0, 1, 2, 3], [0.0, 3.0, 3.0, 3.0, 3.0, 3.0]),
    "u64_across_2_32": ([2**32 - 2, 2**32 - 1, 2**32, 2**32 + 1], [3.0, 3.0, 3.0, 3.0]),
    "jump_2_31": ([5, 5 + 2**31, 6 + 2**31], [3.0, 3.0, 3.0]),
    "jump_2_32_is_a_repeat": ([5, 5 + 2**32], [3.0, 4.0]),
    "nan_after_release": ([0, 1, 2, 3], [3.0, 3.0, 3.0, math.nan]),
}


def _run_both(params: TriggerParams, ticks: list[int], values: list[float], lib: Path) -> list:
    cores = [TriggerCore(params), HostTrigger(params, library=lib)]
    for core in cores:
        for k, x in zip(ticks, values, strict=True):
            core.step(k, x)
    return cores


def test_decision_nan_after_release_is_a_fault_like_a_gap(host_lib: Path) -> None:
    """After RELEASED a non-finite input is reported (FAULT, NAN bit) as a gap or a
    backwards tick is: every link fault counts in every state. No second release."""
    params = TriggerParams(debounce=1, delay_samples=1)
    for core in _run_both(params, [0, 1, 2, 3], [3.0, 3.0, 3.0, math.nan], host_lib):
        assert (core.state, core.faults, core.k_release) == (STATE_FAULT, FAULT_NAN, 1)
    for core in _run_both(params, [0, 1, 9], [3.0, 3.0, 3.0], host_lib):
        assert (core.state, core.faults, core.k_release) == (STATE_FAULT, FAULT_MISSING, 1)


def test_decision_plateau_on_the_due_tick_does_not_cancel_the_release(host_lib: Path) -> None:
    """A saturated plateau reaching stuck_samples on the very tick the release is due: the
    release (due by time) goes out; the same plateau reached one tick earlier cancels it."""
    params = TriggerParams(debounce=1, delay_samples=3, stuck_samples=3)
    # detect at 0 (3.0), then 5.0 held: same = 1, 2, 3 at ticks 2, 3, 4; due at 3
    on_due = [3.0, 5.0, 5.0, 5.0, 5.0]
    for core in _run_both(params, [0, 1, 2, 3, 4], on_due, host_lib):
        assert (core.state, core.k_release, core.faults) == (STATE_RELEASED, 3, 0)
    early = TriggerParams(debounce=1, delay_samples=4, stuck_samples=2)
    for core in _run_both(early, [0, 1, 2, 3, 4], on_due, host_lib):
        assert (core.state, core.faults) == (STATE_FAULT, FAULT_STUCK)


def test_decision_ticks_compare_modulo_2_32(host_lib: Path) -> None:
    """A raw 32-bit tick wrapping to 0 is the next sample; a jump of 2**31 is backwards."""
    params = TriggerParams(debounce=2, delay_samples=2)
    ticks = [2**32 - 3, 2**32 - 2, 2**32 - 1, 0, 1]
    for core in _run_both(params, ticks, [3.0] * 5, host_lib):
        assert (core.state, core.faults, core.k_release % 2**32) == (STATE_RELEASED, 0, 0)
    for core in _run_both(params, [7, 7 + 2**31], [1.0, 1.0], host_lib):
        assert core.faults == FAULT_CLOCK_BACKWARDS


@pytest.mark.parametrize("detector", ["wave_force", "tip_acceleration"])
@pytest.mark.parametrize("name", sorted(EDGE_STREAMS))
def test_edge_streams_identical(host_lib: Path, name: str, detector: str) -> None:
    ticks, values = EDGE_STREAMS[name]
    for kw in ({}, {"debounce": 1, "delay_samples": 0, "stuck_samples": 2, "max_gap": 0}):
        params = TriggerParams(detector_signal=detector, **kw)
        lockstep(params, np.array(ticks, dtype=np.uint64), values, host_lib)


def test_nan_payloads_are_one_value_for_duplicates(host_lib: Path) -> None:
    """-NaN after NaN on the same tick is a duplicate (canonical NaN bits), in both cores."""
    ticks, values = EDGE_STREAMS["nan_sign_duplicate"]
    for core in (TriggerCore(TriggerParams()), HostTrigger(TriggerParams(), library=host_lib)):
        for k, x in zip(ticks, values, strict=True):
            core.step(k, x)
        assert core.state == STATE_FAULT  # the first NaN, while DETECTED
        assert core.faults == FAULT_NAN
        assert core.duplicates == 2
        assert core.last_bits == 0x7FC00000


def test_rounding_halfway_ties_to_even(host_lib: Path) -> None:
    """2 + 2^-23 lies halfway between 2.0 and the next float32: it rounds to 2.0 (even),
    which is not above a 2.0 threshold; 2 + 3 * 2^-24 rounds up and is."""
    for core in (TriggerCore(TriggerParams()), HostTrigger(TriggerParams(), library=host_lib)):
        for k, x in enumerate([2.0 + 2.0**-23] * 3):
            core.step(k, x)
        assert core.count == 0
        core.step(3, 2.0 + 3 * 2.0**-24)
        assert core.count == 1


def test_firmware_rejects_out_of_range_ticks(host_lib: Path) -> None:
    core = HostTrigger(TriggerParams(), library=host_lib)
    with pytest.raises(ParameterError, match="'k'"):
        core.step(-1, 0.0)
    with pytest.raises(ParameterError, match="'k'"):
        core.step(2**64, 0.0)


def test_subnormal_thresholds_are_rejected_by_both_cores(host_lib: Path) -> None:
    """The threshold must be a normal float32 (>= 2**-126): the integer compare of the bits
    is exact for it, and neither core accepts a subnormal (1e-45, 1e-40) or one rounding to
    0 (1e-46). The smallest normal float32 is accepted by both."""
    for bad in (1e-46, 1e-45, 1e-40, 1.1754942e-38):
        with pytest.raises(ParameterError, match="normal float32"):
            TriggerParams(threshold=bad)
    ok = TriggerParams(threshold=2.0**-126)
    HostTrigger(ok, library=host_lib)  # trigger_init accepts it
    from psmeid_ros.firmware import host as h

    lib = h._load(host_lib)
    state = h._State()
    for bits in (0x00000001, 0x007FFFFF, 0x00000000, 0x80800000, 0x7F800000, 0x7FC00000):
        cp = h._Params(0, struct.unpack("<f", struct.pack("<I", bits))[0], 2, 28, 2, 0)
        assert lib.trigger_init(state, cp) == -1, hex(bits)
    cp = h._Params(0, struct.unpack("<f", struct.pack("<I", 0x00800000))[0], 2, 28, 2, 0)
    assert lib.trigger_init(state, cp) == 0


def test_lockstep_catches_a_difference(host_lib: Path) -> None:
    """The comparison itself can fail: a C core with another threshold is caught."""
    values = [1.0, 2.5, 2.5, 2.5] * 5
    py = TriggerCore(TriggerParams(threshold=2.0))
    c = HostTrigger(TriggerParams(threshold=3.0), library=host_lib)
    diffs = 0
    for k, x in enumerate(values):
        py.step(k, x)
        c.step(k, x)
        diffs += snapshot(py) != snapshot(c)
    assert diffs > 0


def test_firmware_error_for_a_missing_library(tmp_path: Path) -> None:
    with pytest.raises(OSError):
        HostTrigger(TriggerParams(), library=tmp_path / "nope.so")
    assert issubclass(FirmwareError, Exception)


# --- random streams and parameters ------------------------------------------------------------

SPECIAL_VALUES = [
    0.0,
    -0.0,
    2.0,
    -2.0,
    2.0000001,
    25.0,
    math.nan,
    NEG_NAN,
    PAYLOAD_NAN,
    math.inf,
    -math.inf,
    3.4028235e38,
    3.4028236e38,
    1e39,
    -1e300,
    1e-45,
    -1e-40,
]

values_st = st.one_of(
    st.none(),  # repeat the previous value (stuck sensor, duplicates)
    st.sampled_from(SPECIAL_VALUES),
    st.floats(-40.0, 40.0),
    st.floats(allow_nan=True, allow_infinity=True),
)
delta_st = st.one_of(
    st.just(1),
    st.just(1),
    st.just(0),
    st.integers(-3, 6),
    st.sampled_from([-(2**40), 2**40, 2**31 - 1, 2**31, 2**32, 2**32 + 1, -(2**31)]),
)
params_st: st.SearchStrategy[dict[str, Any]] = st.builds(
    dict,
    detector_signal=st.sampled_from(["wave_force", "tip_acceleration"]),
    threshold=st.one_of(
        st.sampled_from([2.0, 25.0, 2.0**-126, 1e-38, 1e9, 2.0000001]),
        st.floats(1e-39, 1e9, allow_nan=False),
    ),
    debounce=st.integers(1, 4),
    delay_samples=st.integers(0, 6),
    max_gap=st.integers(0, 3),
    stuck_samples=st.integers(0, 4),
)


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    start=st.one_of(st.just(0), st.integers(0, U64_MAX), st.just(U64_MAX - 4)),
    steps=st.lists(st.tuples(delta_st, values_st), max_size=80),
    kw=params_st,
)
def test_random_streams_identical(
    host_lib: Path, start: int, steps: list[tuple[int, float | None]], kw: dict[str, Any]
) -> None:
    try:
        params = TriggerParams(**kw)
    except ParameterError:
        assume(False)
        return
    ticks, values = [], []
    k, x = start, 0.0
    for i, (delta, value) in enumerate(steps):
        k = min(max(k + delta, 0), U64_MAX) if i else k
        x = x if value is None else value
        ticks.append(k)
        values.append(x)
    lockstep(params, np.array(ticks, dtype=np.uint64), values, host_lib)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    start=st.one_of(st.just(0), st.integers(0, U64_MAX - 200), st.just(2**32 - 7)),
    values=st.lists(values_st, min_size=1, max_size=120),
    cuts=st.lists(st.integers(1, 40), min_size=1, max_size=20),
    kw=params_st,
)
def test_batch_runs_decide_as_steps(
    host_lib: Path,
    start: int,
    values: list[float | None],
    cuts: list[int],
    kw: dict[str, Any],
) -> None:
    """HostTrigger.run (one C call over consecutive ticks, the trigger node's batch path)
    leaves the state step() leaves, and stops exactly at each state change or action."""
    try:
        params = TriggerParams(**kw)
    except ParameterError:
        assume(False)
        return
    xs, x = [], 0.0
    for value in values:
        x = x if value is None else value
        xs.append(x)
    one, batch = HostTrigger(params, host_lib), HostTrigger(params, host_lib)
    events = []
    for i, v in enumerate(xs):
        before = one.state
        action = one.step(start + i, v)
        if action or one.state != before:
            events.append((start + i, action, one.state))
    got, i, c = [], 0, 0
    arr = np.array(xs, dtype=np.float64)
    while i < len(xs):
        before = batch.state
        m, action = batch.run(start + i, arr[i : i + cuts[c % len(cuts)]])
        c += 1
        assert 1 <= m <= cuts[(c - 1) % len(cuts)]
        i += m
        if action or batch.state != before:
            got.append((start + i - 1, action, batch.state))
    assert got == events
    assert snapshot(batch) == snapshot(one)


def test_batch_run_reaches_the_release(host_lib: Path) -> None:
    """A slam in one batch: the run stops at the detection and at the release tick."""
    params = TriggerParams(threshold=2.0, debounce=2, delay_samples=5)
    core = HostTrigger(params, host_lib)
    x = np.array([0.0, 0.0, 3.0, 3.0, 3.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    assert core.run(100, x) == (4, 0) and core.state == STATE_DETECTED and core.k_det == 103
    assert core.run(104, x[4:]) == (5, ACTION_RELEASE) and core.k_release == 108
    assert core.run(109, x[9:]) == (3, 0) and core.state == STATE_RELEASED
    assert core.run(112, x[:0]) == (0, 0)


@pytest.mark.parametrize("signal", sorted(THRESHOLDS))
def test_runs_behind_the_sensor_chain_identical(host_lib: Path, signal: str) -> None:
    """The converged model's samples through its 8-pole 10 kHz anti-alias chain: the C and
    the Python core see the same filtered samples and decide alike; the chain delays the
    detection against the ideal sampler's samples (never advances it)."""
    import dataclasses

    from psmeid_ros.model.simulate import simulate
    from psmeid_ros.params.run_config import load_plant_params

    root = Path(__file__).resolve().parents[2]
    chained = dataclasses.replace(
        load_plant_params(root / "params" / "converged.yaml"), damper="psmeid", t_end=0.002
    )
    assert chained.sensor_filter_order == 8
    detections = []
    for p in (chained, dataclasses.replace(chained, sensor_filter_order=0)):
        res = simulate(p)
        values = np.asarray(getattr(res, signal), dtype=np.float64)
        ticks = np.arange(values.size, dtype=np.uint64)
        params = TriggerParams(
            detector_signal=signal,
            threshold=THRESHOLDS[signal],
            delay_samples=p.release_delay_samples,
        )
        decisions = lockstep(params, ticks, values, host_lib)
        assert [d[3] for d in decisions] == [STATE_DETECTED, STATE_RELEASED]
        detections.append(decisions[0][1])
    assert detections[0] >= detections[1]
