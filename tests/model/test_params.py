"""Parameter validation: every bad-input class gives a ParameterError naming the key."""

from __future__ import annotations

import dataclasses
import math

import pytest

from psmeid_ros.errors import ParameterError, PsmeidError
from psmeid_ros.model.plant import stability_limit
from psmeid_ros.params.physics import PlantParams
from psmeid_ros.params.run_config import load_param_file, load_plant_params
from psmeid_ros.params.sources import parse_set_overrides
from psmeid_ros.params.table import PHYSICS_SPECS

PAPER = "params/paper.yaml"


def test_paper_yaml_is_table1_with_physics_md_corrections():
    p = load_plant_params(PAPER)
    assert p.m_beam == pytest.approx(2.4192, rel=1e-12)
    assert p.omega_w == pytest.approx(2236.07, abs=0.01)
    assert p.T_w == pytest.approx(2.8099e-3, rel=1e-4)
    assert p.release_time == pytest.approx(0.281e-3, rel=2e-3)
    assert p.F_w_eff == pytest.approx(67.08, abs=0.01)
    assert p.m_d_eff == pytest.approx(0.012096, rel=1e-9)
    assert p.k_ps_eff == pytest.approx(15120.0, rel=1e-9)
    assert p.x_ps_eff == pytest.approx(2.795e-3, rel=2e-4)
    assert p.v0 == pytest.approx(0.3)
    assert p.release_delay_samples == 28
    assert p == PlantParams(x_w=0.3, x_d=0.3)  # the file equals the built-in defaults


def test_explicit_kps_xps_override_the_rules():
    p = load_plant_params(PAPER, ["k_ps=3e5", "x_ps=0.001"])
    assert p.k_ps_eff == 3e5
    assert p.x_ps_eff == 0.001
    q = load_plant_params(PAPER, ["damper_mass_ratio=0.1"])
    # Table 1's k_ps = 3e5 N/m is Eq. 16 for m_d = 0.1 m_beam (docs/physics.md)
    assert q.k_ps_eff == pytest.approx(3.0e5, rel=0.01)


def test_md_and_ratio_replace_each_other():
    p = load_plant_params(PAPER, ["m_d=0.05"])
    assert p.m_d_eff == 0.05
    q = p.with_overrides({"damper_mass_ratio": 0.01})
    assert q.m_d is None and q.m_d_eff == pytest.approx(0.01 * q.m_beam)
    with pytest.raises(ParameterError, match="either m_d or damper_mass_ratio"):
        PlantParams.from_mapping({"m_d": 0.1, "damper_mass_ratio": 0.01})


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("m_w", 0.0),
        ("m_c", -1e-3),
        ("rho", -8400.0),
        ("E", 0.0),
        ("L", -0.6),
        ("k_cd", 0.0),
        ("k_cw", -5e5),
        ("c_cd", -1.0),
        ("zeta", 1.5),
        ("dt", 0.0),
        ("E", math.nan),
        ("k_w", math.inf),
        ("g", -math.inf),
        ("E", "nan"),
        ("E", "stiff"),
        ("n_modes", 2.5),
        ("n_modes", True),
        ("n_elements", 0),
        ("damper", "tmd"),
        ("damper_gravity", "maybe"),
        ("peak_window", [0.01, 0.0]),
        ("peak_window", 0.01),
        ("x_ps", -0.001),
        ("F_w", "guess"),
        ("omega0", 0.0),
        ("rho", 1e30),
    ],
)
def test_bad_values_name_key_value_and_range(key, value):
    with pytest.raises(ParameterError) as info:
        PlantParams.from_mapping({key: value}, source="test")
    msg = str(info.value)
    assert f"'{key}'" in msg and "allowed" in msg and "test" in msg
    assert info.value.key == key


def test_unknown_key_suggests_the_close_one():
    with pytest.raises(ParameterError, match="did you mean 'k_cd'"):
        PlantParams.from_mapping({"kcd": 1.0})


@pytest.mark.parametrize("key", ["x_w", "x_d"])
def test_positions_must_be_on_the_beam(key):
    with pytest.raises(ParameterError, match=r"\[0, L\]"):
        PlantParams.from_mapping({key: 0.61})
    with pytest.raises(ParameterError):
        PlantParams.from_mapping({key: -0.01})
    assert getattr(PlantParams.from_mapping({key: 0.6}), f"{key}_eff") == 0.6
    assert getattr(PlantParams.from_mapping({key: 0.0}), f"{key}_eff") == 0.0


def test_mode_count_above_fem_dofs():
    PlantParams.from_mapping({"n_elements": 2, "n_modes": 5})  # 2*2+1 = 5 DOFs
    with pytest.raises(ParameterError, match=r"\[1, 5\]"):
        PlantParams.from_mapping({"n_elements": 2, "n_modes": 6})


def test_step_above_stability_bound_is_rejected():
    h_max = stability_limit(PlantParams())
    # docs/physics.md: m_c on k_cd with c_cd gives lambda ~ -6e5 1/s; DP5 real-axis bound 3.3
    assert 5.0e-6 < h_max < 5.8e-6
    PlantParams.from_mapping({"dt": 5e-6, "sample_rate": 1e5})
    with pytest.raises(ParameterError, match="stability bound"):
        PlantParams.from_mapping({"dt": 1e-5, "sample_rate": 1e5})
    # without the stiff damper contact the bound is set by the beam's top mode
    assert stability_limit(dataclasses.replace(PlantParams(), damper="none")) > 1e-4


def test_sample_period_must_be_whole_steps():
    with pytest.raises(ParameterError, match="sample_rate"):
        PlantParams.from_mapping({"sample_rate": 3e5})
    with pytest.raises(ParameterError, match="sample_rate"):
        PlantParams.from_mapping({"sample_rate": 2e6})
    # a subnormal rate: its period overflows to inf (found by the fuzz test: OverflowError)
    with pytest.raises(ParameterError, match="sample_rate"):
        PlantParams.from_mapping({"sample_rate": 2.2e-311, "acc_bandwidth_hz": 1e-312})


def test_numeric_strings_from_yaml_11_are_numbers():
    # PyYAML reads `5e6` (no dot) as a string; it is accepted as the number it spells.
    assert PlantParams.from_mapping({"k_cd": "5e6"}).k_cd == 5e6


def test_every_spec_describes_its_range():
    for spec in PHYSICS_SPECS.values():
        assert spec.describe()


def test_set_overrides_parse_yaml_scalars():
    assert parse_set_overrides(["dt=1e-6", "damper=none", "peak_window=[0, 0.005]"]) == {
        "dt": 1e-6,
        "damper": "none",
        "peak_window": [0, 0.005],
    }
    with pytest.raises(ParameterError, match="key=value"):
        parse_set_overrides(["dt"])


def test_file_errors(tmp_path):
    with pytest.raises(PsmeidError, match="does not exist"):
        load_plant_params(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**:\n  ros__parameters:\n    rho: [1, 2\n")
    with pytest.raises(PsmeidError, match="not valid YAML at line"):
        load_param_file(bad)
    flat = tmp_path / "flat.yaml"
    flat.write_text("rho: 8400.0\n")
    with pytest.raises(ParameterError, match="ros__parameters"):
        load_plant_params(flat)
    other = tmp_path / "other.yaml"
    other.write_text("psmeid_trigger:\n  ros__parameters:\n    threshold: 3.0\n")
    with pytest.raises(PsmeidError, match="no parameters for node 'psmeid_plant'"):
        load_plant_params(other)
    stranger = tmp_path / "stranger.yaml"
    stranger.write_text("talker:\n  ros__parameters:\n    rho: 1.0\n")
    with pytest.raises(ParameterError, match="section"):
        load_plant_params(stranger)
    unknown = tmp_path / "unknown.yaml"
    unknown.write_text("/**:\n  ros__parameters:\n    rho: 8400.0\n    wave_height: 1.0\n")
    with pytest.raises(ParameterError, match="'wave_height'") as info:
        load_plant_params(unknown)
    assert str(unknown) in str(info.value)


def test_node_sections_merge_over_wildcard(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text(
        "/**:\n  ros__parameters:\n    zeta: 0.01\n    dt: 1.0e-6\n"
        "psmeid_plant:\n  ros__parameters:\n    zeta: 0.02\n    mode: lockstep\n"
    )
    p = load_plant_params(f)
    assert p.zeta == 0.02
    assert load_plant_params(f, ["zeta=0.03"]).zeta == 0.03


def test_rayleigh_damping_is_the_modal_form_of_alpha_m_plus_beta_k():
    import numpy as np

    from psmeid_ros.model.plant import Plant

    alpha, beta = 30.0, 2e-6
    p = PlantParams.from_mapping(
        {"rayleigh_alpha": alpha, "rayleigh_beta": beta, "zeta": 0.01, "damper": "none"}
    )
    plant = Plant(p)
    phi, K, M = plant.modes.phi, plant.modes.K, plant.modes.M
    c_modal = phi.T @ (alpha * M + beta * K) @ phi  # the FEM damping matrix, projected
    assert np.allclose(c_modal, np.diag(np.diag(c_modal)), atol=1e-9 * np.abs(c_modal).max())
    elastic = plant.omega > 0
    expected = np.diag(c_modal)[elastic] + 2 * 0.01 * plant.omega[elastic]
    assert np.allclose(plant.modal_c[elastic], expected, rtol=1e-9)
    assert plant.modal_c[0] == 0.0  # the hinge rotation stays undamped
    # the state matrix's eigenvalues decay at -zeta_i w_i of the elastic modes
    A, _ = plant.affine(False, False, switch_closed=False)
    lam = np.linalg.eigvals(A)
    for w, c in zip(plant.omega[elastic], expected, strict=True):
        near = lam[np.argmin(np.abs(lam.imag - w * np.sqrt(1 - (c / (2 * w)) ** 2)))]
        assert near.real == pytest.approx(-c / 2, rel=1e-6)


@pytest.mark.parametrize(
    ("key", "value", "allowed"),
    [
        ("rayleigh_alpha", -1.0, "[0, 1e+06] 1/s"),
        ("rayleigh_beta", 1.0, "[0, 0.01] s"),
        ("acc_bandwidth_hz", 0.0, "(0, 1e+07] Hz"),
        ("acc_bandwidth_hz", 60e3, "(0, 50000) Hz: below the Nyquist frequency"),
        ("dt", "often", "or 'auto'"),
    ],
)
def test_new_physics_keys_are_validated_in_one_line(key, value, allowed):
    with pytest.raises(ParameterError) as info:
        PlantParams.from_mapping({key: value}, source="--set")
    msg = str(info.value)
    assert info.value.key == key and allowed in msg and "\n" not in msg


def test_a_sample_rate_below_twice_the_bandwidth_names_the_sample_rate():
    with pytest.raises(ParameterError, match=r"'sample_rate' = 1000.*2 \* acc_bandwidth_hz"):
        PlantParams.from_mapping({"sample_rate": 1000.0}, source="--set")


def test_a_key_given_twice_with_two_values_is_refused():
    from psmeid_ros.params.sources import check_given_once

    assert parse_set_overrides(["threshold=3", "threshold=3"]) == {"threshold": 3}
    with pytest.raises(ParameterError, match=r"'threshold' = 4 \(from --set\).*gives it 3"):
        parse_set_overrides(["threshold=3", "threshold=4"])
    check_given_once({"threshold": 3}, "--set", {"threshold": 3.0, "m_w": 1.0}, "-p")
    with pytest.raises(ParameterError, match=r"'damper' = 'psmeid' \(from -p\).*'none'"):
        check_given_once({"damper": "none"}, "--set", {"damper": "psmeid"}, "-p")


def test_run_config_refuses_what_the_machine_or_the_run_cannot_do():
    import os

    from psmeid_ros.params.run_config import RunConfig

    cpu = max(os.sched_getaffinity(0)) + 1
    with pytest.raises(ParameterError, match=rf"'cpu_affinity' = {cpu} .*a CPU of this machine"):
        RunConfig.load(None, {"cpu_affinity": cpu}, bag_path="bag")
    n = RunConfig.load(None, {}, bag_path="bag").physics.n_samples
    assert RunConfig.load(None, {"delay_samples": n}, bag_path="bag").release_delay_samples == n
    with pytest.raises(ParameterError, match=rf"'delay_samples' = {n + 1} .*0 to {n} "):
        RunConfig.load(None, {"delay_samples": n + 1}, bag_path="bag")
