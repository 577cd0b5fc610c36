"""The convergence study: converged metrics agree between two resolutions, the raw peak
does not; verdicts; ``dt: auto``; ``psmeid convergence`` end to end."""

from __future__ import annotations

import csv
import dataclasses
import json
import math

import pytest

from psmeid_ros.analysis.convergence import at_resolution, converged_at, run_point
from psmeid_ros.cli import main
from psmeid_ros.model.plant import fastest_dynamics
from psmeid_ros.params.physics import PlantParams

from .conftest import PAPER_YAML


@pytest.fixture(scope="module")
def two_resolutions():
    base = PlantParams()
    coarse = run_point("modes", at_resolution(base, 12, 32))
    fine = run_point("modes", at_resolution(base, 20, 48))
    return coarse, fine


@pytest.mark.parametrize(
    ("damper", "metric", "tol"),
    [
        ("psmeid", "acc_ratio_band", 0.01),
        ("psmeid", "max_abs_tip_acc_band_m_s2", 0.01),
        ("none", "max_abs_tip_acc_band_m_s2", 0.01),
        ("pmeid", "acc_ratio_band", 0.01),
        ("psmeid", "shock_max_tip_vel_m_s", 0.02),
        ("psmeid", "shock_max_tip_disp_m", 0.01),
        ("none", "shock_max_tip_vel_m_s", 0.01),
        ("psmeid", "final_damper_velocity_m_s", 0.01),
    ],
)
def test_converged_metrics_agree_between_12_and_20_modes(two_resolutions, damper, metric, tol):
    coarse, fine = two_resolutions
    a, b = coarse.value(damper, metric), fine.value(damper, metric)
    assert a is not None and b is not None
    assert a == pytest.approx(b, rel=tol)


def test_the_raw_peak_acceleration_does_not_converge(two_resolutions):
    coarse, fine = two_resolutions
    for damper in ("none", "psmeid"):
        a = coarse.value(damper, "max_abs_tip_acc_m_s2")
        b = fine.value(damper, "max_abs_tip_acc_m_s2")
        assert a is not None and b is not None
        assert b > 1.2 * a  # more modes, more high-frequency acceleration
    # the 5-mode headline (0.62) is not what the converged band-limited metric says
    assert fine.value("psmeid", "acc_ratio_band") == pytest.approx(0.868, abs=0.01)


def test_converged_at_needs_the_last_three_within_the_tolerance():
    res = (5, 8, 12, 20, 30)
    assert converged_at(res, (1.0, 2.0, 2.01, 2.0, 2.0), 0.02) == 8
    assert converged_at(res, (1.0, 1.5, 1.8, 1.99, 2.0), 0.02) is None  # two agreeing
    assert converged_at(res, (2.0, 1.0, 2.0, 2.0, 2.0), 0.02) == 12  # a late excursion
    assert converged_at(res, (1.0, 1.0, 1.0, 1.0, None), 0.02) is None


def test_auto_dt_follows_the_highest_mode_kept():
    paper = PlantParams.from_mapping({"dt": "auto"})
    assert paper.dt == 1e-6  # the paper's step: the 1 us cap binds at 5 modes
    fine = PlantParams.from_mapping({"dt": "auto", "n_modes": 45, "n_elements": 48})
    h_stab, omega = fastest_dynamics(fine)
    assert fine.dt < 1e-6
    assert omega * fine.dt <= 0.25 and fine.dt <= 0.5 * h_stab
    k = fine.sample_period / fine.dt
    assert abs(k - round(k)) < 1e-9
    # the next coarser step dividing the sample period would resolve the top mode worse
    coarser = fine.sample_period / (round(k) - 1)
    assert omega * coarser > 0.25 or coarser > 0.5 * h_stab or coarser > 1e-6
    # auto is kept when the resolution changes again
    back = fine.with_overrides({"n_modes": 5, "n_elements": 20})
    assert back.dt == 1e-6 and back.dt_auto


def test_explicit_dt_beyond_the_stability_bound_is_refused():
    from psmeid_ros.errors import ParameterError

    with pytest.raises(ParameterError, match=r"parameter 'dt' = 1e-05 .*stability bound"):
        PlantParams.from_mapping({"dt": 1e-5, "n_modes": 30, "n_elements": 64})


def test_cli_writes_csv_json_and_verdicts(tmp_path, capsys):
    rc = main(
        [
            "convergence", "--params", str(PAPER_YAML), "--modes", "5", "6", "8",
            "--elements", "6", "8", "10", "--elements-study-modes", "5",
            "--out", str(tmp_path), "--json", "--no-plot",
        ]
    )  # fmt: skip
    assert rc == 0
    data = json.loads(capsys.readouterr().out)
    assert [p["n_modes"] for p in data["points"]] == [5, 6, 8, 5, 5, 5]
    assert {p["dt_s"] for p in data["points"]} == {1e-6}
    v = {(x["study"], x["damper"], x["metric"]): x for x in data["verdicts"]}
    assert v[("modes", "psmeid", "acc_ratio")]["converged"] is False
    assert v[("modes", "psmeid", "shock_max_tip_disp_m")]["converged"] is True
    with (tmp_path / "convergence.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 6 * 3
    psm = [r for r in rows if r["damper"] == "psmeid" and r["study"] == "modes"]
    # 5 modes on 10 elements: the paper's headline within 1 % of its 40-element value 0.621
    assert math.isclose(float(psm[0]["acc_ratio"]), 0.6214, rel_tol=0.01)
    srs = data["srs"]["5 modes"]["psmeid"]
    assert srs["f_hz"][0] == 10.0 and srs["f_hz"][-1] == pytest.approx(10_000.0)
    assert (tmp_path / "bandwidth.csv").is_file() and (tmp_path / "srs.csv").is_file()


def test_cli_bad_tolerance_is_one_line(tmp_path, capsys):
    rc = main(["convergence", "--tol", "2", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "--tol" in err


def test_converged_yaml_is_the_paper_model_at_the_converged_resolution():
    from psmeid_ros.analysis.convergence import CONVERGED_N_ELEMENTS, CONVERGED_N_MODES
    from psmeid_ros.params.run_config import load_plant_params

    from .conftest import ROOT

    conv = load_plant_params(ROOT / "params" / "converged.yaml")
    paper = load_plant_params(PAPER_YAML)
    # ... behind a realistic sensor chain (8-pole Butterworth at 10 kHz; the paper: none)
    assert (conv.sensor_filter_order, conv.sensor_filter_hz) == (8, 10_000.0)
    assert paper.sensor_filter_order == 0
    ideal = dataclasses.replace(conv, sensor_filter_order=0)
    assert ideal == at_resolution(paper, CONVERGED_N_MODES, CONVERGED_N_ELEMENTS)
    assert conv.dt_auto and not paper.dt_auto


def test_demo_table_of_the_converged_model():
    from psmeid_ros.tools.demo import converged_summary

    summary = converged_summary(["t_end=0.01"])
    assert summary is not None and summary["n_modes"] == 20
    psm = summary["runs"]["psmeid"]
    assert psm["acc_ratio_band"] == pytest.approx(0.868, abs=0.005)
    head = summary["headline"]
    assert head["band_ratio"] == pytest.approx(
        {"500": 0.548, "1000": 0.868, "2000": 1.055}, abs=0.005
    )
    assert head["shock_velocity_ratio"] == pytest.approx(0.511, abs=0.005)
    assert head["srs_ratio"]["100"] < 0.5  # PSMEID halves the low-frequency shock
    assert head["srs_ratio"]["1000"] > 1.0  # and adds content from about 1 kHz
    # the unfiltered raw peak: unconverged, grows with the modes (1.67 at 20); the chain's
    # output (10 kHz) peaks lower
    assert head["raw_ratio"] > 1.5 > psm["acc_ratio"]


def test_raw_peak_note_only_for_models_the_study_covers():
    from psmeid_ros.analysis.convergence import raw_peak_note

    note = raw_peak_note(PlantParams())
    assert note is not None and "\n" not in note and "band-limited" in note
    assert raw_peak_note(PlantParams.from_mapping({"zeta": 0.05})) is not None
    # heavier damping than studied: no claim either way
    assert raw_peak_note(PlantParams.from_mapping({"rayleigh_beta": 1e-4})) is None


def test_simulate_prints_the_note_once_on_stderr(tmp_path, capsys):
    rc = main(["simulate", "--params", str(PAPER_YAML), "--out", str(tmp_path), "--no-plot"])
    assert rc == 0
    captured = capsys.readouterr()
    notes = [line for line in captured.err.splitlines() if line.startswith("psmeid: note:")]
    assert len(notes) == 1 and "do not converge" in notes[0]
    assert "max|a_band| m/s2" in captured.out and "band ratio" in captured.out
