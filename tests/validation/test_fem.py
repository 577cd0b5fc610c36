"""The converged model (params/converged.yaml) against an independent full FEM (OpenSees).

One configuration of ``benchmarks/fem_validation.py --full``: the full FEM on 48 elastic
beam-column elements at Newmark dt = 1 µs, undamped and with Rayleigh damping of 2 % at
59.5 and 688 Hz on the elastic modes, against the project's 20 modes on 48 elements (DP5 at
1 µs), both on every step of their 10 ms histories. The full FEM keeps all 97 bending DOFs
(modes up to 532 kHz), the project 20 modes (up to 14 kHz): they are different models of
the same beam, solved by different integrators with different contact handling, and agree
only where the modal model has converged. Runtime on this 2-core machine: about 28 s of CPU
(35–45 s wall when the machine is busy): 7 s of FEM undamped, 18 s damped (the elastic-only
Rayleigh correction is a load updated every step), 2 s of the project's model. dt = 1 µs is
the step of the project's own model and fits well under a minute, so no coarser step is
needed. The 96-element mesh and
dt = 0.5 µs are in the benchmark's ``--full`` table.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from psmeid_ros.params.run_config import load_plant_params
from psmeid_ros.validation.check import (
    BANDS_HZ,
    BOUND_BAND,
    BOUND_FREQUENCY,
    BOUND_SHOCK_VELOCITY,
    Case,
    compare,
)

CONVERGED = Path(__file__).resolve().parents[2] / "params" / "converged.yaml"

pytestmark = pytest.mark.timeout(240)


@pytest.fixture(scope="module")
def cases() -> dict[bool, Case]:
    """damped -> the 48-element, 1 µs comparison."""
    params = load_plant_params(CONVERGED)
    return {c.damped: c for c in compare(params, [(48, 1e-6, False), (48, 1e-6, True)])}


@pytest.mark.parametrize("damped", [False, True], ids=["undamped", "rayleigh"])
def test_eigenfrequencies_agree(cases: dict[bool, Case], damped: bool) -> None:
    case = cases[damped]
    for fem, proj in zip(case.fem.frequencies_hz, case.project.frequencies_hz, strict=True):
        assert abs(fem / proj - 1.0) <= BOUND_FREQUENCY, (fem, proj)
    # and both are the pinned-free beam (Table 1: 59.498, 192.811, 402.286, 687.932 Hz)
    assert case.fem.frequencies_hz == pytest.approx((59.498, 192.811, 402.286, 687.932), rel=1e-5)


@pytest.mark.parametrize("damped", [False, True], ids=["undamped", "rayleigh"])
def test_band_limited_ratios_agree(cases: dict[bool, Case], damped: bool) -> None:
    case = cases[damped]
    for bw in BANDS_HZ:
        fem, proj = case.fem.band_ratio[bw], case.project.band_ratio[bw]
        assert abs(fem - proj) <= BOUND_BAND, (bw, fem, proj)


@pytest.mark.parametrize("damped", [False, True], ids=["undamped", "rayleigh"])
def test_shock_velocity_ratios_agree(cases: dict[bool, Case], damped: bool) -> None:
    case = cases[damped]
    fem, proj = case.fem.shock_velocity_ratio, case.project.shock_velocity_ratio
    assert abs(fem - proj) <= BOUND_SHOCK_VELOCITY, (fem, proj)


def test_the_bounds_separate_what_damping_changes(cases: dict[bool, Case]) -> None:
    """The compared measures move with the physics by far more than the bounds: 2 %
    Rayleigh damping changes the 1 and 2 kHz band ratios by ~0.18 and the shock velocity by
    ~0.07, in both models alike."""
    undamped, damped = cases[False], cases[True]
    for model in ("fem", "project"):
        a, b = getattr(undamped, model), getattr(damped, model)
        for bw in (1000.0, 2000.0):
            assert abs(a.band_ratio[bw] - b.band_ratio[bw]) > 20 * BOUND_BAND
        assert abs(a.shock_velocity_ratio - b.shock_velocity_ratio) > 5 * BOUND_SHOCK_VELOCITY


@pytest.fixture(scope="module")
def standard() -> Case:
    """Standard Rayleigh αM + βK (2 % at 59.5 and 688 Hz on every mode, so α also brakes
    the rigid rotation) in both models: the project's ``rayleigh_form: standard`` against
    OpenSees' ``-rayleigh`` region, 48 elements, dt 1 µs."""
    params = load_plant_params(CONVERGED)
    return compare(params, [(48, 1e-6, True)], rayleigh_form="standard")[0]


def test_standard_rayleigh_agrees_with_the_full_fem(standard: Case) -> None:
    for bw in BANDS_HZ:
        fem, proj = standard.fem.band_ratio[bw], standard.project.band_ratio[bw]
        assert abs(fem - proj) <= BOUND_BAND, (bw, fem, proj)
    fem, proj = standard.fem.shock_velocity_ratio, standard.project.shock_velocity_ratio
    assert abs(fem - proj) <= BOUND_SHOCK_VELOCITY, (fem, proj)


def test_the_two_rayleigh_forms_differ_where_the_rigid_rotation_is_braked(
    cases: dict[bool, Case], standard: Case
) -> None:
    """The forms differ by far more than the bounds at 1 and 2 kHz (the full FEM: 0.691
    against 0.712, 0.878 against 0.926), in both models alike: the difference is the
    convention, not the solver."""
    elastic = cases[True]
    for bw in (1000.0, 2000.0):
        d_fem = standard.fem.band_ratio[bw] - elastic.fem.band_ratio[bw]
        d_proj = standard.project.band_ratio[bw] - elastic.project.band_ratio[bw]
        assert d_fem > 3 * BOUND_BAND, (bw, d_fem)
        assert abs(d_fem - d_proj) <= BOUND_BAND, (bw, d_fem, d_proj)
