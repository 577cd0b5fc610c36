"""``psmeid trigger-test`` on the reference bags: recorded decisions, perturbations, exit codes.

Each perturbation's expectation is stated here, independently of the engine's own verdicts
(which must agree): for a bag with a slam (clean release at sample R, max_gap 2)

============ ==================================== ==================
perturbation release                               faults
============ ==================================== ==================
noise        within 3 samples of R                none
bias         within 3 samples of R                none
quantise     within 1 sample of R                 none
clip         exactly R                            none
duplicate    exactly R                            none
drop         within max_gap + 1 of R, or none     MISSING if none
drop-burst   none                                 MISSING
reorder      none                                 CLOCK_BACKWARDS
nan-burst    none                                 NAN
stuck        none                                 STUCK
============ ==================================== ==================

and for the no-slam bag: no release and no fault under noise, bias, quantise, clip,
duplicate, drop (the targeted faults need a detection to be placed before).
"""

from __future__ import annotations

import json
from typing import Any

import pytest

from psmeid_ros.bag import BagRun
from psmeid_ros.cli import main
from tests.bags.conftest import REFERENCE, SLAMS, bag_path

#: name -> (release: "exact" | int tolerance | "none" | "drop", required fault or None)
SLAM_EXPECT: dict[str, tuple[Any, str | None]] = {
    "noise": (3, None),
    "bias": (3, None),
    "quantise": (1, None),
    "clip": (0, None),
    "duplicate": (0, None),
    "drop": ("drop", None),
    "drop-burst": ("none", "MISSING"),
    "reorder": ("none", "CLOCK_BACKWARDS"),
    "nan-burst": ("none", "NAN"),
    "stuck": ("none", "STUCK"),
}
QUIET_CASES = ("noise", "bias", "quantise", "clip", "duplicate", "drop")


def _run(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, dict[str, Any], str]:
    code = main(["trigger-test", *args, "--json"])
    out = capsys.readouterr()
    assert "Traceback" not in out.err
    return code, json.loads(out.out), out.err


@pytest.mark.parametrize("name", REFERENCE)
def test_clean_stream_reproduces_the_recorded_decisions(
    capsys: pytest.CaptureFixture[str], runs: dict[str, BagRun], name: str
) -> None:
    code, d, _ = _run(capsys, str(bag_path(name)), "--no-perturb")
    assert code == 0
    recorded = runs[name].releases
    if name == "noslam":
        # no release recorded and none computed; no contact onset
        assert recorded == []
        assert d["recorded_release_sample"] is None and d["release_sample"] is None
        assert d["detection_sample"] is None and d["onset_sample"] is None
        assert d["matches_recording"] is True and d["final_state"] == "ARMED"
        return
    (rel,) = recorded
    assert d["matches_recording"] is True
    assert (d["detection_sample"], d["release_sample"]) == (
        rel.detection_sample,
        rel.answers_sample,
    )
    assert d["release_time_s"] == pytest.approx(rel.stamp_ns * 1e-9)
    # lag behind true contact onset (from the recorded wave force): onset at sample 0
    assert d["onset_sample"] == 0
    assert d["detection_lag_samples"] == rel.detection_sample == 3
    assert d["final_state"] == "RELEASED" and d["faults"] == []


@pytest.mark.parametrize("name", REFERENCE)
def test_every_perturbation_meets_its_stated_expectation(
    capsys: pytest.CaptureFixture[str], name: str
) -> None:
    code, d, _ = _run(capsys, str(bag_path(name)), "--seed", "0")
    assert code == 0 and d["passed"] is True
    cases = {c["name"]: c for c in d["perturbations"]}
    if name not in SLAMS:
        assert sorted(cases) == sorted(QUIET_CASES)
        for c in cases.values():
            assert c["release_sample"] is None, c
            assert c["faults"] == [] or c["name"] == "drop", c
        return
    assert sorted(cases) == sorted(SLAM_EXPECT)
    clean = d["release_sample"]
    gap = d["trigger_params"]["max_gap"]
    for cname, (release, fault) in SLAM_EXPECT.items():
        c = cases[cname]
        assert c["passed"], c
        got = c["release_sample"]
        if release == "none":
            assert got is None, c
        elif release == "drop":
            assert (got is not None and abs(got - clean) <= gap + 1) or (
                got is None and "MISSING" in c["faults"]
            ), c
        else:
            assert got is not None and abs(got - clean) <= release, c
        if fault is not None:
            assert fault in c["faults"], c
        elif release != "drop":
            assert c["faults"] == [], c


def test_a_failing_check_exits_1(capsys: pytest.CaptureFixture[str]) -> None:
    # a threshold above the slam's peak: no detection, so the recording is not reproduced
    code, d, _ = _run(capsys, str(bag_path("psmeid")), "--threshold", "1e9", "--no-perturb")
    assert code == 1
    assert d["release_sample"] is None and d["matches_recording"] is False
    assert d["passed"] is False


def test_bad_trigger_parameter_exits_2_with_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["trigger-test", str(bag_path("psmeid")), "--debounce", "0"])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err
    (line,) = err.strip().splitlines()
    assert line.startswith("psmeid: error: parameter 'debounce' = 0") and "allowed" in line


def test_sweep_against_the_no_slam_bag(capsys: pytest.CaptureFixture[str]) -> None:
    code, d, _ = _run(
        capsys, str(bag_path("psmeid")), "--sweep", "--quiet-bag", str(bag_path("noslam"))
    )
    assert code == 0
    sw = d["sweep"]
    # the quiet level is the noise (sigma 0.3 N: a few sigma), far below the slam
    assert 0.3 < sw["largest_no_slam_level"] < 6 * 0.3
    assert sw["margin_ratio"] > 10 and sw["margin"] > 0
    grid = {(r["threshold"], r["debounce"]): r for r in sw["grid"]}
    default = grid[(d["trigger_params"]["threshold"], d["trigger_params"]["debounce"])]
    assert default["release_sample"] == d["release_sample"]
    assert default["false_release_on_quiet"] is False
    # thresholds below the noise with debounce 1 fire on the quiet bag: the margin matters
    low = min(t for t, _ in grid)
    assert low < sw["largest_no_slam_level"]
    assert grid[(low, 1)]["false_release_on_quiet"] is True


def test_table_output(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["trigger-test", str(bag_path("psmeid"))]) == 0
    out = capsys.readouterr().out
    assert "matches recording  yes" in out and out.rstrip().endswith("overall: PASS")
    assert out.count("PASS") == len(SLAM_EXPECT) + 1


def test_readme_shows_what_the_command_prints(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from pathlib import Path

    repo = Path(__file__).resolve().parents[2]
    monkeypatch.chdir(repo)  # the README runs it from the checkout: 'bag: bags/psmeid'
    assert main(["trigger-test", "bags/psmeid"]) == 0
    out = capsys.readouterr().out
    readme = (repo / "README.md").read_text()
    start = readme.index("`psmeid trigger-test bags/psmeid` (real output")
    block = readme[readme.index("```text\n", start) + 8 :]
    assert block[: block.index("```")] == out
