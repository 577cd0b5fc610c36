"""Batched integration against single runs: the same results to rounding."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from psmeid_ros.interfaces.messages import OUTPUT_NAMES
from psmeid_ros.model import batch
from psmeid_ros.model.plant import Plant
from psmeid_ros.model.simulate import SimResult, simulate, slam_free
from psmeid_ros.params.physics import PlantParams

SIGNALS = OUTPUT_NAMES

BASE = PlantParams()


def _sweep() -> list[PlantParams]:
    """Points of the sweeps the paper and the sweep command make, all damper types."""
    r = dataclasses.replace
    out = [
        r(BASE, damper=d, damper_mass_ratio=m)
        for d in ("none", "pmeid", "psmeid")
        for m in (0.005, 0.05, 0.25)
    ]
    out += [r(BASE, x_d=x, damper=d) for x in (0.06, 0.3, 0.54) for d in ("pmeid", "psmeid")]
    out += [r(BASE, k_ps=k) for k in (5e3, 4e4)]
    out += [r(BASE, x_ps=x) for x in (0.0, 1e-3, 5e-3)]
    out += [r(BASE, release_delay_factor=f) for f in (0.0, 0.0355, 0.25, 0.5)]
    return out


def assert_same_run(a: SimResult, b: SimResult) -> None:
    """Batched run a equals single run b to rounding (and exactly where it must)."""
    assert a.params == b.params
    np.testing.assert_array_equal(a.t, b.t)
    for name in SIGNALS:
        x, y = getattr(a, name), getattr(b, name)
        # every real signal here peaks above 1e-2 (SI); below that it is rounding noise,
        # e.g. the spring force of a PMEID run whose slam comes late: k_ps * eps * |y|
        # ~ 15120 N/m * 2.2e-16 * 0.05 m = 1.7e-13 N, which two integration paths (segment
        # maps, batched block maps) round differently
        scale = max(float(np.max(np.abs(y))), 1e-2)
        assert np.max(np.abs(x - y)) <= 1e-10 * scale, name
    np.testing.assert_array_equal(a.switch_released, b.switch_released)
    assert a.release_step == b.release_step
    np.testing.assert_allclose(
        a.local_error, b.local_error, rtol=1e-6, atol=1e-6 * float(np.max(b.local_error))
    )
    if a.states.shape[0]:
        scale = np.max(np.abs(b.states), axis=0) + 1e-30
        assert np.max(np.abs(a.states - b.states) / scale) < 1e-10


def test_sweep_points_batched_equal_single_runs():
    points = _sweep()
    single = [simulate(p) for p in points]
    # chunk_size 7: several chunks, the last one partial
    batched = batch.simulate_batch(points, chunk_size=7)
    assert len(batched) == len(points)
    for a, b in zip(batched, single, strict=True):
        assert_same_run(a, b)
    # the runs differ from each other (the batch does not return one run many times)
    peaks = {round(float(np.max(np.abs(r.tip_acceleration))), 6) for r in batched}
    assert len(peaks) > len(points) // 2


def test_mixed_shapes_slam_free_and_measured_force():
    r = dataclasses.replace
    points = [
        r(BASE, sample_rate=50e3),  # another steps-per-sample group
        r(BASE, n_modes=4, damper="pmeid"),  # another state size
        r(BASE, t_end=2e-3, damper="none"),  # another sample count
        r(BASE, F_w="measured"),  # resolved by a batched no-damper run first
        r(BASE, E=150e9, rho=7800.0),  # another beam
        r(BASE, zeta=0.05, c_cw=5.0, c_d=1.0, k_d=50.0, damper_gravity=True),  # all terms
        r(BASE, sample_rate=1e4),  # 100 steps per sample
        r(BASE, wave_gap=1e-4),  # release delay counted from the (later) slam onset
        r(BASE, wave_gap=2.5e-4, damper="pmeid"),
    ]
    batched = batch.simulate_batch(points, keep_states=False)
    for a, p in zip(batched, points, strict=True):
        b = simulate(p)
        assert a.states.shape == (0, Plant(b.params).idx.size)
        assert_same_run(a, b)
    free = batch.slam_free_batch([BASE, r(BASE, omega0=2.0)])
    for a, p in zip(free, [BASE, r(BASE, omega0=2.0)], strict=True):
        assert_same_run(a, slam_free(p))
        assert np.all(a.wave_force == 0.0)


def test_block_path_carries_the_batch():
    # the comparison above proves something only if the batched block path is used
    points = [dataclasses.replace(BASE, damper_mass_ratio=m) for m in (0.005, 0.1, 0.2)]
    modes = Plant(BASE).modes
    chunk = batch._Chunk([Plant(p, modes) for p in points])
    chunk.run(keep_states=False)
    samples = BASE.n_samples * len(points)
    assert chunk.block_samples >= samples - 10 * len(points)
    assert chunk.plain_steps >= 2 * len(points)  # contact changes inside steps


def test_bad_arguments():
    with pytest.raises(ValueError, match="wave_contact"):
        batch.simulate_batch([BASE, BASE], wave_contact=[True])
    with pytest.raises(ValueError, match="chunk_size"):
        batch.simulate_batch([BASE], chunk_size=0)
    assert batch.simulate_batch([]) == []


def test_batch_honours_sensor_noise_and_locate_contacts_parameters():
    import dataclasses as dc

    from psmeid_ros.model.batch import simulate_batch as batch
    from psmeid_ros.model.simulate import simulate as single
    from psmeid_ros.params.physics import PlantParams as Params

    base = Params(t_end=1e-3)
    runs = [
        dc.replace(base, sensor_noise_force=0.4, sensor_noise_acc=1.0, sensor_seed=3),
        base,
        dc.replace(base, locate_contacts=False),
    ]
    for got, p in zip(batch(runs), runs, strict=True):
        ref = single(p)
        np.testing.assert_allclose(got.wave_force, ref.wave_force, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(got.tip_acceleration, ref.tip_acceleration, rtol=1e-9, atol=1e-9)
    located, plain = single(runs[1]), single(runs[2])
    assert np.max(np.abs(located.tip_acceleration - plain.tip_acceleration)) > 1e-6


def test_measured_force_and_slam_free_reference_are_one_rule_with_sensor_noise():
    # F_w = 'measured' is the noise-free no-damper first-pulse peak on every path: the
    # single run (simulate) and the batched run behind sweeps once disagreed (65.41 N
    # against 65.99 N at sensor_noise_force = 0.5 and 10.20 N at 5).
    from psmeid_ros.model.pulse import first_pulse

    base = dataclasses.replace(BASE, t_end=4e-3, F_w="measured")
    clean = simulate(dataclasses.replace(base, F_w=None, damper="none"))
    expected, _, _ = first_pulse(clean.t, clean.wave_force)
    noisy = [
        dataclasses.replace(base, sensor_noise_force=s, sensor_noise_acc=a, sensor_seed=7)
        for s, a in ((0.5, 0.0), (5.0, 2.0))
    ]
    for p in noisy:
        single = simulate(p).params.F_w
        (batched_run,) = batch.simulate_batch([p], keep_states=False)
        assert single == pytest.approx(expected, rel=1e-12)
        assert batched_run.params.F_w == pytest.approx(expected, rel=1e-10)
        assert batched_run.params.x_ps_eff == pytest.approx(simulate(p).params.x_ps_eff, rel=1e-10)
    # the slam-free reference is the true motion on both paths (no sensor noise in it)
    (free,) = batch.slam_free_batch([noisy[1]], keep_states=False)
    ref = slam_free(noisy[1])
    np.testing.assert_allclose(free.tip_acceleration, ref.tip_acceleration, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(ref.wave_force, 0.0)
