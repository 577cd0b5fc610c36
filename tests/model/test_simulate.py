"""Offline simulation: fast path vs plain DP5, an independent solver, analytic limits."""

from __future__ import annotations

import dataclasses
import platform

import numpy as np
import pytest

from psmeid_ros.analysis.peaks import first_pulse
from psmeid_ros.interfaces.messages import OUTPUT_NAMES
from psmeid_ros.model.plant import Plant
from psmeid_ros.model.simulate import simulate, slam_free
from psmeid_ros.params.physics import PlantParams
from tests.reference import BLAS_KERNELS, dop853_reference, with_blas_kernel

SIGNALS = OUTPUT_NAMES


@pytest.mark.parametrize("damper", ["none", "pmeid", "psmeid"])
def test_fast_path_equals_plain_stage_by_stage(damper):
    # 0.6 ms covers contact onset at t = 0 and the release at step 281 (inside sample 28)
    p = dataclasses.replace(PlantParams(), damper=damper, t_end=0.6e-3)
    fast = simulate(p)
    plain = simulate(p, fast=False)
    for name in SIGNALS:
        a, b = getattr(fast, name), getattr(plain, name)
        scale = max(np.max(np.abs(b)), 1e-30)
        assert np.max(np.abs(a - b)) <= 1e-9 * scale, name
    np.testing.assert_array_equal(fast.switch_released, plain.switch_released)
    np.testing.assert_allclose(fast.local_error, plain.local_error, rtol=1e-6, atol=1e-20)


@pytest.mark.parametrize("damper", ["none", "pmeid", "psmeid"])
def test_peaks_agree_with_solve_ivp_dop853(damper):
    p = dataclasses.replace(PlantParams(), damper=damper)
    ours = simulate(p)
    ref = dop853_reference(p, ours.t)
    for name in ("tip_acceleration", "tip_velocity", "tip_displacement", "wave_force"):
        mine = np.max(np.abs(getattr(ours, name)))
        theirs = np.max(np.abs(ref[name]))
        assert mine == pytest.approx(theirs, rel=1e-3), name
    # and the whole acceleration history, not only its peak
    err = np.max(np.abs(ours.tip_acceleration - ref["tip_acceleration"]))
    assert err < 2e-3 * np.max(np.abs(ref["tip_acceleration"]))


def test_slam_free_rigid_motion_is_analytic():
    p = PlantParams()
    free = slam_free(p)
    plant = Plant(p)
    q0 = free.states[:, 0]
    # rigid mode: q0'' = -phi0(L/2) m_beam g exactly (no coupling without contacts)
    qd0 = plant.initial_state()[p.n_modes]
    expected = qd0 * free.t - 0.5 * plant.phi_g[0] * p.m_beam * p.g * free.t**2
    np.testing.assert_allclose(q0, expected, rtol=1e-10, atol=1e-15)
    assert np.all(free.wave_force == 0.0)
    # elastic modes: undamped oscillators under gravity's step load from rest,
    # q_k = -(phi_k(L/2) m g / w_k^2) (1 - cos w_k t)
    for k in range(1, p.n_modes):
        w = plant.omega[k]
        qk = -(plant.phi_g[k] * p.m_beam * p.g / w**2) * (1 - np.cos(w * free.t))
        amp = np.max(np.abs(qk))
        np.testing.assert_allclose(free.states[:, k], qk, rtol=0, atol=1e-7 * amp)


def test_heavy_hull_wave_pulse_is_half_sine_of_T_w():
    # A hull 1000x heavier (and stiffer, same frequencies) barely slows down: the wave
    # pulse tends to F_w sin(omega_w t) over T_w / 2 (docs/physics.md's F_w formula).
    p = dataclasses.replace(
        PlantParams(), rho=8.4e6, E=1.2e14, damper="none", g=0.0, k_w=0.0, sample_rate=1e6
    )
    res = simulate(p)
    peak, duration, onset = first_pulse(res.t, res.wave_force)
    assert peak == pytest.approx(p.F_w_formula, rel=2e-3)
    assert duration == pytest.approx(p.T_w / 2, rel=2e-3)
    assert onset == pytest.approx(0.0, abs=2e-6)
    t = res.t[res.t < p.T_w / 2 * 0.98]
    half_sine = p.F_w_formula * np.sin(p.omega_w * t)
    np.testing.assert_allclose(res.wave_force[: t.size], half_sine, atol=5e-3 * p.F_w_formula)


def test_psmeid_release_throws_the_damper_mass_up():
    p = PlantParams()
    res = simulate(p)
    assert res.release_step == 281
    assert res.release_time == pytest.approx(0.281e-3)
    first = int(np.argmax(res.switch_released))
    assert res.t[first] == pytest.approx(0.29e-3)  # first sample after the release step
    assert not res.switch_released[:first].any()
    # before release the spring holds: no damper contact change of the spring force
    np.testing.assert_allclose(res.spring_force[:first], -p.k_ps_eff * p.x_ps_eff, rtol=1e-9)
    # after it, m_d leaves at a roughly constant upward speed (paper: 2.4 m/s)
    tail = res.damper_velocity[res.t > 5e-3]
    assert 2.0 < tail.mean() < 3.5
    assert np.ptp(tail) < 0.1 * tail.mean()
    none = simulate(dataclasses.replace(p, damper="none"))
    assert np.max(np.abs(res.tip_acceleration)) < 0.8 * np.max(np.abs(none.tip_acceleration))


def test_release_never_and_custom():
    p = dataclasses.replace(PlantParams(), t_end=1e-3)
    held = simulate(p, release_step=None)
    assert held.release_step is None and not held.switch_released.any()
    late = simulate(p, release_step=500)
    assert late.release_time == pytest.approx(0.5e-3)
    # the sample at the release step already reports the open switch (step leaving it)
    assert late.switch_released[50] and not late.switch_released[49]


def test_wave_gap_delays_contact_to_when_the_slam_free_hull_reaches_it():
    p = dataclasses.replace(PlantParams(), wave_gap=2e-3, t_end=8e-3)
    res = simulate(p)
    free = slam_free(p)
    plant = Plant(p)
    u_w = free.states[:, : p.n_modes] @ plant.phi_w
    reach = int(np.argmax(u_w <= -p.wave_gap))  # first sample the hull is at the wave
    first = int(np.argmax(res.wave_force > 0))
    assert first == reach
    np.testing.assert_allclose(
        res.tip_acceleration[:first], free.tip_acceleration[:first], rtol=1e-9, atol=1e-9
    )
    # offline release: 0.1 T_w (281 steps) after the sample at which contact was seen
    assert res.release_step == reach * p.steps_per_sample + 281
    never = simulate(dataclasses.replace(p, wave_gap=1.0))
    assert never.release_step is None and not np.any(never.wave_force)


def test_sensor_noise_is_seeded_per_sample_and_leaves_the_physics_alone():
    p = dataclasses.replace(PlantParams(), t_end=2e-3)
    clean = simulate(p)
    noisy = simulate(dataclasses.replace(p, sensor_noise_force=0.5, sensor_noise_acc=2.0))
    again = simulate(dataclasses.replace(p, sensor_noise_force=0.5, sensor_noise_acc=2.0))
    other = simulate(
        dataclasses.replace(p, sensor_noise_force=0.5, sensor_noise_acc=2.0, sensor_seed=1)
    )
    np.testing.assert_array_equal(noisy.wave_force, again.wave_force)
    assert not np.array_equal(noisy.wave_force, other.wave_force)
    np.testing.assert_array_equal(noisy.states, clean.states)  # physics untouched
    np.testing.assert_array_equal(noisy.tip_velocity, clean.tip_velocity)
    df = noisy.wave_force - clean.wave_force
    da = noisy.tip_acceleration - clean.tip_acceleration
    assert np.std(df) == pytest.approx(0.5, rel=0.2)
    assert np.std(da) == pytest.approx(2.0, rel=0.2)
    # white and independent: statistics over many samples of the model itself
    from psmeid_ros.model.sensor import SensorModel

    n = np.array([SensorModel(noisy.params).noise(k) for k in range(20000)])
    assert n.std(axis=0) == pytest.approx([0.5, 2.0], rel=0.03)
    assert abs(np.corrcoef(n.T)[0, 1]) < 0.03
    assert abs(np.corrcoef(n[:-1, 0], n[1:, 0])[0, 1]) < 0.03


_START_PROBE = """
from psmeid_ros.params.physics import PlantParams
from psmeid_ros.model.simulate import simulate
for damper in ("pmeid", "psmeid"):
    r = simulate(PlantParams(t_end=2.5e-4, damper=damper))
    print(json.dumps({"damper": damper, "v_d": r.damper_velocity.tolist(),
                      "f_d": r.damper_force.tolist(), "f_ps": r.spring_force.tolist()}))
"""


@pytest.mark.skipif(platform.machine() != "x86_64", reason="OpenBLAS x86-64 kernel names")
@pytest.mark.parametrize("kernel", BLAS_KERNELS)
def test_damper_leaves_the_hull_at_the_start_with_every_blas_kernel(kernel: str) -> None:
    # At t = 0 the damper gap and its rate are exactly 0; in floating point the first
    # step's stage gaps are +-1e-23 m, and which sign came out depended on the CPU's BLAS
    # kernels (with Nehalem's the contact damping acted and the held spring's force drifted
    # by 1.5e-8). Located contacts decide by the first derivative above its rounding: the
    # gap opens, no damper force in the first samples, on every kernel.
    p = PlantParams()
    runs = with_blas_kernel(kernel, _START_PROBE)
    assert [got["damper"] for got in runs] == ["pmeid", "psmeid"]
    for got in runs:
        v_d, f_d = np.array(got["v_d"]), np.array(got["f_d"])
        # the hull's velocity at x_d, kept: no contact force in the first 10 samples
        np.testing.assert_allclose(v_d[:10], v_d[0], rtol=1e-12)  # (a contact: 4e-5)
        assert v_d[0] == pytest.approx(-p.omega0 * p.x_d_eff, rel=1e-12)
        assert np.all(np.abs(f_d[1:10]) == 0.0)
        if got["damper"] == "psmeid":  # held spring (the release is at 0.281 ms)
            np.testing.assert_allclose(got["f_ps"], -p.k_ps_eff * p.x_ps_eff, rtol=1e-12)
