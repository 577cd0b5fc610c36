"""``psmeid run`` on the converged model at two publish rates, through the real node suite.

At 100 kHz the band-limited ratio computed from the recorded samples is the offline step
history's for the same release within 0.005; at 10 kHz (Nyquist 5 kHz, below the model's
14.1 kHz highest mode) the run refuses the band-limited columns with one line naming both
and still exits 0 with the rest of the table.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from psmeid_ros.analysis.summary import summarize
from psmeid_ros.bag import read_run
from psmeid_ros.model.simulate import simulate
from psmeid_ros.params.run_config import load_plant_params
from tests.ros.conftest import REPO, isolated_env, psmeid

CONVERGED = REPO / "params" / "converged.yaml"


def _run(tmp_path: Path, rate: int) -> tuple[dict[str, object], Path, str]:
    bag = tmp_path / f"psmeid-{rate}"
    with isolated_env(tmp_path / f"roslog-{rate}") as env:
        proc = psmeid(
            [
                "run",
                "--params",
                str(CONVERGED),
                "--damper",
                "psmeid",
                "--set",
                f"sample_rate={rate}",
                "--out",
                str(bag),
                "--json",
            ],
            env,
        )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout), bag, proc.stderr


def test_run_at_100_khz_agrees_with_the_step_history(tmp_path: Path) -> None:
    report, bag, _ = _run(tmp_path, 100_000)
    assert report["band_refused"] is None
    p = load_plant_params(CONVERGED, ["damper=psmeid", "sample_rate=100000"])
    applied = read_run(bag).release_applied_sample
    assert applied is not None
    ref = simulate(p, release_step=applied * p.steps_per_sample)
    want = summarize(p, {"psmeid": ref})["runs"]["psmeid"]["acc_ratio_band"]
    got = report["runs"]["psmeid"]["acc_ratio_band"]  # type: ignore[index]
    assert got == pytest.approx(want, abs=0.005)


def test_run_at_10_khz_refuses_the_band_metrics_in_one_line(tmp_path: Path) -> None:
    report, _, _ = _run(tmp_path, 10_000)
    note = report["band_refused"]
    assert isinstance(note, str) and "\n" not in note
    assert "Nyquist frequency 5000 Hz" in note and "highest mode 14136.8 Hz" in note
    row = report["runs"]["psmeid"]  # type: ignore[index]
    assert row["acc_ratio_band"] is None and row["max_abs_tip_acc_band_m_s2"] is None
    assert row["shock_max_tip_vel_m_s"] > 0  # the rest of the table is there
