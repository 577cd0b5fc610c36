"""Plant equations: affine forms vs the plain formula, initial state, contact laws."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.linalg

from psmeid_ros.model.plant import Plant
from psmeid_ros.params.physics import PlantParams


@pytest.fixture(params=["none", "pmeid", "psmeid"])
def plant(request) -> Plant:
    return Plant(
        dataclasses.replace(
            PlantParams(zeta=0.02, c_cw=3.0, c_d=0.5, k_d=10.0, damper_gravity=True),
            damper=request.param,
        )
    )


def _random_state(plant: Plant, rng: np.random.Generator, wave: bool, damper: bool):
    """A state whose gaps put the plant in the wanted contact configuration."""
    i = plant.idx
    s = rng.normal(size=i.size) * 1e-4
    gap_w = plant.phi_w @ s[: i.n] - s[i.x]
    s[i.x] += gap_w + (1e-5 if wave else -1e-5)  # gap = u_w - x
    if plant.has_damper:
        gap_d = s[i.y] - plant.phi_d @ s[: i.n]
        s[i.y] -= gap_d + (1e-5 if damper else -1e-5)
    return s


def test_affine_form_equals_plain_rhs_in_every_configuration(plant):
    rng = np.random.default_rng(1)
    for wave, damper in plant.configurations():
        for closed in (True, False):
            Amat, b = plant.affine(wave, damper, closed)
            for _ in range(5):
                s = _random_state(plant, rng, wave, damper)
                assert plant.config(s) == (wave, damper)
                np.testing.assert_allclose(
                    Amat @ s + b, plant.rhs(s, closed), rtol=1e-12, atol=1e-9
                )


def test_initial_state_is_rigid_rotation(plant):
    s = plant.initial_state()
    i = plant.idx
    p = plant.p
    tip_v = plant.phi_tip @ s[i.n : 2 * i.n]
    assert tip_v == pytest.approx(-p.omega0 * p.L, rel=1e-12)
    assert plant.phi_w @ s[i.n : 2 * i.n] == pytest.approx(-p.v0, rel=1e-12)
    # elastic modes at rest, to the rounding of eigh's vectors: the rigid vector it returns
    # holds up to about eps * lambda_max / lambda_1 of elastic mode 1 (5.4e-10 here), an
    # amount that differs between CPUs (under 5e-11 on an Intel Xeon with AVX-512 BLAS
    # kernels, 2e-10 on an AMD EPYC with AVX2)
    lam = scipy.linalg.eigh(plant.modes.K, plant.modes.M, eigvals_only=True)
    bound = 2 * np.finfo(float).eps * lam.max() / plant.omega[1] ** 2
    assert 1e-10 < bound < 1e-8
    np.testing.assert_allclose(s[i.n + 1 : 2 * i.n], 0.0, atol=bound * abs(s[i.n]))
    assert plant.gaps(s)[0] == 0.0  # wave contact starts at t = 0
    if plant.has_damper:
        assert s[i.z + 1] == pytest.approx(-p.omega0 * p.x_d_eff)
        assert s[i.y + 1] == pytest.approx(-p.omega0 * p.x_d_eff)


def test_contact_laws_are_one_sided_with_paper_signs():
    plant = Plant(PlantParams())
    i = plant.idx
    s = np.zeros(i.size)
    s[i.x] = 1e-4  # wave mass above the hull's rest position: penetration 0.1 mm
    f_w, _, f_ps, f_t = plant.forces(s, switch_closed=True)
    assert f_w == pytest.approx(-5e5 * 1e-4)  # Eq. 5: k_cw (u_w - x) <= 0
    ds = plant.rhs(s, True)
    assert plant.phi_tip @ ds[i.n : 2 * i.n] > 0  # it pushes the hull up (plus gravity)
    assert ds[i.x + 1] < 0  # and the wave mass down
    # the cocked spring is balanced by the switch: no net force on m_c, m_d
    assert f_ps == pytest.approx(-plant.k_ps * plant.x_ps)
    assert f_t == pytest.approx(plant.k_ps * plant.x_ps)
    assert ds[i.z + 1] == pytest.approx(0.0, abs=1e-9)
    # released: m_d thrown up, m_c pushed down onto the hull
    ds_rel = plant.rhs(s, False)
    assert ds_rel[i.z + 1] > 0 and ds_rel[i.y + 1] < 0
    s[i.x] = -1e-4  # gap open: no force
    assert plant.forces(s, True)[0] == 0.0


def test_pmeid_is_the_same_hardware_without_pre_strain():
    plant = Plant(dataclasses.replace(PlantParams(), damper="pmeid"))
    assert plant.x_ps == 0.0 and plant.f_hold == 0.0
    assert plant.k_ps == PlantParams().k_ps_eff


def test_gravity_acts_on_hull_only_by_default():
    plant = Plant(PlantParams())
    i = plant.idx
    s = np.zeros(i.size)
    s[i.y] = s[i.z] = 1e-3  # damper lifted off: free
    s[i.x] = -1e-3  # wave away
    ds = plant.rhs(s, switch_closed=True)
    # rigid part of the tip acceleration under gravity at L/2: -1.5 g
    rigid = plant.phi_tip[0] * ds[i.n]
    assert rigid == pytest.approx(-1.5 * 9.81, rel=1e-9)
    assert ds[i.z + 1] == pytest.approx(0.0, abs=1e-12)
