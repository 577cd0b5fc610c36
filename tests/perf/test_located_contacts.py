"""Optional event location at contact changes: against an independent tight DOP853 run."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from psmeid_ros.model import batch
from psmeid_ros.model.plant import Plant
from psmeid_ros.model.simulate import simulate
from psmeid_ros.model.stepper import Stepper
from psmeid_ros.params.physics import PlantParams
from tests.reference import dop853_reference


def _reference_acc(p: PlantParams) -> np.ndarray:
    """Tip acceleration at the sample instants by the tight DOP853 reference."""
    t_eval = np.arange(p.n_samples + 1) * p.sample_period
    return dop853_reference(p, t_eval)["tip_acceleration"]


def _acc(p: PlantParams, **kw) -> tuple[np.ndarray, Stepper]:
    st = Stepper(Plant(p), release_step=p.release_step if p.damper == "psmeid" else None, **kw)
    out = [st.output().tip_acceleration]
    out += [st.advance_sample().tip_acceleration for _ in range(p.n_samples)]
    return np.array(out), st


@pytest.mark.parametrize(
    ("damper", "changes"),
    [
        ("pmeid", {}),
        ("psmeid", {}),
        # damper at the tip: the default step across the impacts is 7e-2 off in a_tip
        ("pmeid", {"x_d": 0.6}),
        ("psmeid", {"release_delay_factor": 0.12}),
    ],
)
def test_located_contacts_are_accurate(damper, changes):
    p = dataclasses.replace(PlantParams(), damper=damper, **changes)
    ref = _reference_acc(p)
    scale = float(np.max(np.abs(ref)))
    located, st = _acc(p, locate_contacts=True)
    plain, _ = _acc(p)
    err_located = np.max(np.abs(located - ref)) / scale
    err_plain = np.max(np.abs(plain - ref)) / scale
    assert st.located_steps >= 2 and st.block_samples > 0.98 * p.n_samples
    assert err_located < 5e-6
    # stepping across a contact change costs O(h): the located steps are much better
    assert err_located < 0.1 * err_plain


def test_located_blocks_equal_located_single_steps_and_batch():
    p = dataclasses.replace(PlantParams(), t_end=3e-3, peak_window=(0.0, 3e-3))
    blocks, st = _acc(p, locate_contacts=True)
    singles, st1 = _acc(p, locate_contacts=True, fast=False)
    assert st1.block_samples == 0 and st1.located_steps == st.located_steps >= 2
    np.testing.assert_allclose(blocks, singles, rtol=0, atol=1e-10 * np.max(np.abs(singles)))
    points = [p, dataclasses.replace(p, damper_mass_ratio=0.1), dataclasses.replace(p, x_d=0.2)]
    runs = batch.simulate_batch(points, locate_contacts=True, keep_states=False)
    assert np.max(np.abs(runs[0].tip_acceleration - blocks)) <= 1e-10 * np.max(np.abs(blocks))
    for q, run in zip(points[1:], runs[1:], strict=True):
        single, _ = _acc(q, locate_contacts=True)
        assert np.max(np.abs(run.tip_acceleration - single)) <= 1e-10 * np.max(np.abs(single))


def test_simulate_passes_locate_contacts_through():
    p = dataclasses.replace(PlantParams(), t_end=2e-3, peak_window=(0.0, 2e-3), wave_gap=5e-5)
    assert p.locate_contacts  # the default
    one = simulate(p)
    plain = simulate(p, locate_contacts=False)
    (batched,) = batch.simulate_batch([p])
    (batched_plain,) = batch.simulate_batch([p], locate_contacts=False)
    assert one.release_step == batched.release_step == plain.release_step is not None
    scale = np.max(np.abs(one.tip_acceleration))
    assert np.max(np.abs(batched.tip_acceleration - one.tip_acceleration)) <= 1e-10 * scale
    assert np.max(np.abs(batched_plain.tip_acceleration - plain.tip_acceleration)) <= 1e-10 * scale
    assert np.max(np.abs(plain.tip_acceleration - one.tip_acceleration)) > 1e-8 * scale
    off = dataclasses.replace(p, locate_contacts=False)  # the parameter, not the argument
    np.testing.assert_array_equal(simulate(off).tip_acceleration, plain.tip_acceleration)
