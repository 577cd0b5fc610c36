"""``psmeid simulate`` end to end: the JSON interface and bad-input behaviour."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

RUN_KEYS = {
    "max_abs_tip_acc_m_s2",
    "acc_ratio",
    "shock_max_tip_vel_m_s",
    "shock_max_tip_disp_m",
    "first_pulse_peak_N",
    "first_pulse_duration_s",
    "final_damper_velocity_m_s",
    "max_local_error",
}
TOP_KEYS = {
    "frequencies_hz",
    "T_w_s",
    "release_time_s",
    "F_w_N",
    "k_ps_N_per_m",
    "x_ps_m",
    "m_beam_kg",
    "runs",
}


def psmeid(*args: str, cwd=None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "psmeid_ros.cli", *args],
        check=False,
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=120,
    )


@pytest.fixture(scope="module")
def compare_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim")
    proc = psmeid("simulate", "--params", "params/paper.yaml", "--json", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout), out


def test_json_peak_table_has_the_stable_keys(compare_run):
    summary, _ = compare_run
    assert summary.keys() >= TOP_KEYS
    assert set(summary["runs"]) == {"none", "pmeid", "psmeid"}
    for row in summary["runs"].values():
        assert row.keys() >= RUN_KEYS
    assert summary["runs"]["none"]["acc_ratio"] == 1.0
    assert summary["runs"]["none"]["final_damper_velocity_m_s"] is None
    assert summary["T_w_s"] == pytest.approx(2.8099e-3, rel=1e-4)
    assert summary["release_time_s"] == pytest.approx(0.281e-3)
    np.testing.assert_allclose(
        summary["frequencies_hz"], [0, 59.498, 192.811, 402.286, 687.932], rtol=1e-3, atol=1e-9
    )


def test_psmeid_reduces_the_peak_and_ratio_is_consistent(compare_run):
    runs = compare_run[0]["runs"]
    ratio = runs["psmeid"]["max_abs_tip_acc_m_s2"] / runs["none"]["max_abs_tip_acc_m_s2"]
    assert runs["psmeid"]["acc_ratio"] == pytest.approx(ratio, rel=1e-12)
    assert runs["psmeid"]["acc_ratio"] < runs["pmeid"]["acc_ratio"]
    assert runs["psmeid"]["shock_max_tip_vel_m_s"] < runs["none"]["shock_max_tip_vel_m_s"]
    assert 0 < runs["psmeid"]["max_local_error"] < 1e-6


def test_time_histories_and_png_written(compare_run):
    summary, out = compare_run
    data = np.load(out / "psmeid.npz")
    assert data["t"].size == 1001 and data["t"][-1] == pytest.approx(0.01)
    assert np.max(np.abs(data["tip_acceleration"])) == pytest.approx(
        summary["runs"]["psmeid"]["max_abs_tip_acc_m_s2"]
    )
    header = (out / "none.csv").read_text().splitlines()[0]
    assert header.startswith("t,tip_displacement,tip_velocity,tip_acceleration")
    assert (out / "response.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert json.loads((out / "summary.json").read_text()) == summary


def test_single_damper_and_text_table(tmp_path):
    proc = psmeid(
        "simulate", "--damper", "pmeid", "--t-end", "0.002", "--no-plot", "--out", str(tmp_path)
    )
    assert proc.returncode == 0, proc.stderr
    assert "pmeid" in proc.stdout and "max|a_tip|" in proc.stdout
    assert (tmp_path / "pmeid.npz").exists() and not (tmp_path / "psmeid.npz").exists()


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--set", "m_w=-1"], "parameter 'm_w' = -1"),
        (["--set", "x_d=0.9"], "parameter 'x_d' = 0.9"),
        (["--set", "dt=1e-5"], "stability bound"),
        (["--set", "n_modes=99"], "parameter 'n_modes' = 99"),
        (["--set", "kcd=5"], "did you mean 'k_cd'"),
        (["--params", "/nonexistent.yaml"], "does not exist"),
        (["--t-end", "nan"], "parameter 't_end'"),
    ],
)
def test_bad_input_one_line_no_traceback_nothing_written(tmp_path, args, needle):
    out = tmp_path / "never"
    proc = psmeid("simulate", *args, "--out", str(out))
    assert proc.returncode == 2
    assert needle in proc.stderr
    assert "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert not out.exists()


def test_unwritable_output_dir(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    proc = psmeid("simulate", "--out", str(blocker / "sub"), "--no-plot")
    assert proc.returncode == 2 and "cannot create output directory" in proc.stderr
