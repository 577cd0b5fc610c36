"""The stepper's fast path (block maps) against the plain stage-by-stage DP5 step.

Correctness only: no timing here (speed is measured by benchmarks/run.py).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from psmeid_ros.interfaces.messages import OUTPUT_NAMES
from psmeid_ros.model.plant import Plant
from psmeid_ros.model.stepper import SampleOutput, Stepper, _make_output
from psmeid_ros.params.physics import PlantParams

FIELDS = OUTPUT_NAMES


def _run(plant: Plant, n: int, fast: bool, release_step: int | None, release_at=None):
    """n samples; optionally release() after sample ``release_at`` (as the trigger node)."""
    st = Stepper(plant, fast=fast, release_step=release_step)
    outs = [st.output()]
    states = [st.state.copy()]
    for k in range(1, n + 1):
        outs.append(st.advance_sample())
        states.append(st.state.copy())
        if release_at is not None and k == release_at:
            st.release()
    return st, outs, np.array(states)


def _assert_same(fast_outs, plain_outs, fast_states, plain_states):
    for name in FIELDS:
        a = np.array([getattr(o, name) for o in fast_outs])
        b = np.array([getattr(o, name) for o in plain_outs])
        scale = max(float(np.max(np.abs(b))), 1e-30)
        assert np.max(np.abs(a - b)) <= 1e-10 * scale, name
    assert [o.switch_released for o in fast_outs] == [o.switch_released for o in plain_outs]
    ea = np.array([o.local_error for o in fast_outs])
    eb = np.array([o.local_error for o in plain_outs])
    np.testing.assert_allclose(ea, eb, rtol=1e-6, atol=1e-6 * float(eb.max()))
    scale = np.max(np.abs(plain_states), axis=0) + 1e-30
    assert np.max(np.abs(fast_states - plain_states) / scale) < 1e-10


@pytest.mark.parametrize("damper", ["none", "pmeid", "psmeid"])
def test_full_run_fast_equals_plain(damper):
    # the whole 10 ms run: contact onset at t = 0, release at step 281 (inside sample 28),
    # wave separation, damper contact changes
    p = dataclasses.replace(PlantParams(), damper=damper)
    plant = Plant(p)
    rs = p.release_step if damper == "psmeid" else None
    fast, fo, fs = _run(plant, p.n_samples, True, rs)
    plain, po, ps = _run(plant, p.n_samples, False, rs)
    _assert_same(fo, po, fs, ps)
    # the fast path really was taken (else the comparison proves nothing)
    assert fast.block_samples >= p.n_samples - 10
    assert plain.block_samples == 0 and plain.plain_steps == p.n_samples * p.steps_per_sample
    # contact changes happen inside steps: the stage-wise fallback was exercised too
    assert fast.plain_steps >= 2


def test_release_inside_a_sample_and_by_command():
    base = dataclasses.replace(PlantParams(), t_end=1.5e-3)
    plant = Plant(base)
    m = base.steps_per_sample
    for rs in (283, 20 * m, 20 * m + 1, 20 * m - 1):  # inside, on and next to a boundary
        _, fo, fs = _run(plant, base.n_samples, True, rs)
        _, po, ps = _run(plant, base.n_samples, False, rs)
        _assert_same(fo, po, fs, ps)
        first = next(k for k, o in enumerate(fo) if o.switch_released)
        assert first == -(-rs // m)  # the first sample at or after the release step
    # the ROS trigger's way: release() between samples, at sample 25
    fast, fo, fs = _run(plant, base.n_samples, True, None, release_at=25)
    plain, po, ps = _run(plant, base.n_samples, False, None, release_at=25)
    _assert_same(fo, po, fs, ps)
    assert fast.release_step == plain.release_step == 25 * m


@pytest.mark.parametrize("damper", ["none", "pmeid", "psmeid"])
def test_block_outputs_equal_the_plain_formulas(damper):
    # outputs come out of the block matrix; output_reference() evaluates Plant.forces/rhs
    p = dataclasses.replace(PlantParams(), damper=damper, t_end=3e-3)
    st = Stepper(Plant(p), release_step=p.release_step)
    for _ in range(p.n_samples):
        out = st.advance_sample()
        ref = st.output_reference()
        for name in FIELDS:
            a, b = getattr(out, name), getattr(ref, name)
            assert a == pytest.approx(b, rel=1e-9, abs=1e-9 * (abs(b) + 1e-3)), name
        assert out.switch_released == ref.switch_released
    assert st.block_samples > 0.9 * p.n_samples


def test_fast_output_record_equals_the_dataclass():
    values = [1.0, -2.0, 3.5, 0.0, 4.0, -5.0, 6.0]
    fast = _make_output(values, True, 1e-9)
    plain = SampleOutput(*values, True, 1e-9)  # type: ignore[arg-type]
    assert fast == plain and hash(fast) == hash(plain) and repr(fast) == repr(plain)
    with pytest.raises(dataclasses.FrozenInstanceError):
        fast.tip_velocity = 0.0  # type: ignore[misc]


def test_assigning_the_state_restarts_from_it():
    p = dataclasses.replace(PlantParams(), t_end=1e-3)
    plant = Plant(p)
    a = Stepper(plant, release_step=p.release_step)
    for _ in range(40):
        a.advance_sample()
    b = Stepper(plant, fast=False, release_step=p.release_step)
    b.state = a.state.copy()
    b.step_index, b.sample_index = a.step_index, a.sample_index
    a.state = a.state.copy()  # drops the configuration hint; must not change results
    for _ in range(20):
        oa, ob = a.advance_sample(), b.advance_sample()
        assert oa.tip_acceleration == pytest.approx(ob.tip_acceleration, rel=1e-9)


def test_a_reset_stepper_runs_the_episode_again_bit_for_bit():
    """reset() starts the next episode from the state at t = 0 (kept from construction):
    the second episode's samples equal the first's exactly, and a run that changed its
    state in place does not change what the next reset starts from."""
    p = dataclasses.replace(PlantParams(), damper="psmeid")
    plant = Plant(p)
    st = Stepper(plant, fast=True, release_step=p.release_step)
    first = st.advance_outputs(200)[0].copy()
    st.state[:] += 1.0  # in place: the kept initial state must not follow
    st.reset(release_step=p.release_step)
    assert np.array_equal(st.state, plant.initial_state())
    again = st.advance_outputs(200)[0]
    assert np.array_equal(again, first)
