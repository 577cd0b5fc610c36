"""``psmeid compare`` on the reference bags: the peak table (Fig. 6/7 from bags) and overlay."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from psmeid_ros.bag import BagRun
from psmeid_ros.cli import main
from tests.bags.conftest import bag_params, bag_path

THREE = ("none", "pmeid", "psmeid")


def _compare(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, dict[str, Any]]:
    code = main(["compare", *args, "--json"])
    out = capsys.readouterr()
    assert "Traceback" not in out.err
    return code, json.loads(out.out) if code == 0 else {}


def _max_abs_acc(run: BagRun) -> float:
    """max |a_tip| over the peak window, straight from the recorded arrays."""
    lo, hi = bag_params(run).peak_window
    window = (run.t >= lo) & (run.t <= hi)
    return float(np.max(np.abs(run.tip_acceleration[window])))


def test_peak_table_of_none_pmeid_psmeid(
    capsys: pytest.CaptureFixture[str], runs: dict[str, BagRun], tmp_path: Path
) -> None:
    out = tmp_path / "cmp"
    code, table = _compare(capsys, *(str(bag_path(n)) for n in THREE), "--out", str(out))
    assert code == 0
    assert table["baseline"] == "none" and list(table["runs"]) == list(THREE)
    rows = table["runs"]
    base = _max_abs_acc(runs["none"])
    for name in THREE:
        assert rows[name]["damper"] == name
        assert rows[name]["max_abs_tip_acc_m_s2"] == pytest.approx(_max_abs_acc(runs[name]))
        assert rows[name]["acc_ratio"] == pytest.approx(_max_abs_acc(runs[name]) / base)
    # the paper's ordering: PMEID barely changes the peak, PSMEID cuts it clearly
    assert rows["none"]["acc_ratio"] == 1.0
    assert abs(rows["pmeid"]["acc_ratio"] - 1.0) < 0.05
    assert rows["psmeid"]["acc_ratio"] < 0.8
    # release time: the switch of the psmeid run opened at its recorded release sample
    p = bag_params(runs["psmeid"])
    (rel,) = runs["psmeid"].releases
    assert rows["psmeid"]["release_time_s"] == pytest.approx(rel.answers_sample * p.sample_period)
    assert rows["none"]["release_time_s"] is None
    # outputs: the overlay PNG and the same table as JSON
    png = (out / "overlay.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    assert json.loads((out / "compare.json").read_text()) == table


def test_named_baseline(capsys: pytest.CaptureFixture[str], runs: dict[str, BagRun]) -> None:
    code, table = _compare(capsys, *(str(bag_path(n)) for n in THREE), "--baseline", "psmeid")
    assert code == 0 and table["baseline"] == "psmeid"
    assert table["runs"]["psmeid"]["acc_ratio"] == 1.0
    assert table["runs"]["none"]["acc_ratio"] == pytest.approx(
        _max_abs_acc(runs["none"]) / _max_abs_acc(runs["psmeid"])
    )


def test_unknown_baseline_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["compare", str(bag_path("none")), "--baseline", "nope"])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err
    (line,) = err.strip().splitlines()
    assert line == "psmeid: error: --baseline 'nope' is none of the runs: none"


def test_text_table_lists_every_run(capsys: pytest.CaptureFixture[str]) -> None:
    names = ("none", "psmeid", "noslam", "twoslam")
    assert main(["compare", *(str(bag_path(n)) for n in names)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split()[0] == "run"
    assert [ln.split()[0] for ln in lines[2 : 2 + len(names)]] == list(names)
    end = lines.index("(* = baseline of the ratios)")
    assert end == 2 + len(names)
    # then what each bag covers: all four reference bags hold their whole run
    for name, line in zip(names, lines[end + 1 :], strict=True):
        assert line.startswith(f"{name}: covers 0.000-") and "partial" not in line, line
        n = line.split("(")[1].split()[0]
        assert f"({n} of {n} samples)" in line, line


def test_a_bare_mcap_is_read_with_its_recorded_parameters(
    capsys: pytest.CaptureFixture[str], runs: dict[str, BagRun]
) -> None:
    # twoslam was recorded with t_end = 0.02 s and a 0.02 s peak window, not the defaults:
    # its .mcap given alone once gave default parameters (a 0.01 s window) to compare and
    # trigger-test, although the writer stores them inside the .mcap too.
    from psmeid_ros.bag import read_run
    from psmeid_ros.params.physics import PlantParams

    bare = bag_path("twoslam") / "twoslam_0.mcap"
    run = read_run(bare)
    assert run.params_mapping() == runs["twoslam"].params_mapping()
    recorded = bag_params(run)
    assert recorded.t_end == pytest.approx(0.02) and recorded.t_end != PlantParams().t_end
    code, from_dirs = _compare(capsys, str(bag_path("none")), str(bag_path("twoslam")))
    assert code == 0
    code, from_files = _compare(capsys, str(bag_path("none") / "none_0.mcap"), str(bare))
    assert code == 0
    assert list(from_files["runs"].values()) == list(from_dirs["runs"].values())
