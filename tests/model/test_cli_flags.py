"""Flags that mean the same in every verb, and a mistyped one inside a verb.

(Before: ``--domain-id`` took ID|auto|env in ``run`` and only an integer in ``replay``;
``run --dampr`` printed the top-level usage with no suggestion; ``run`` refused
``--ros-args``.)
"""

from __future__ import annotations

from pathlib import Path

import pytest

from psmeid_ros.cli import ROS_ARGS_VERBS, build_parser, main
from tests.runparams import dry_run_params


def test_a_mistyped_flag_prints_the_verbs_usage_with_the_closest_flag(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    with pytest.raises(SystemExit) as info:
        main(["run", "--dampr", "psmeid", "--out", str(tmp_path / "b")])
    err = capsys.readouterr().err
    assert info.value.code == 2
    assert err.startswith("usage: psmeid run ")
    assert "--dampr: did you mean --damper?" in err
    with pytest.raises(SystemExit):
        main(["trigger-test", "bags/psmeid", "--delay-smaples", "3", "--stuk-samples", "1"])
    err = capsys.readouterr().err
    assert err.startswith("usage: psmeid trigger-test ")
    assert "did you mean --delay-samples?" in err and "did you mean --stuck-samples?" in err


def test_domain_id_is_one_option_in_every_verb_that_takes_it() -> None:
    parser = build_parser()
    verbs = parser.get_default("_verbs")
    taking = {
        n for n, p in verbs.items() if any("--domain-id" in a.option_strings for a in p._actions)
    }
    assert {"run", "demo", "replay", "reference-bags"} <= taking
    for verb in sorted(taking):
        action = next(a for a in verbs[verb]._actions if "--domain-id" in a.option_strings)
        assert action.metavar == "ID|auto|env", verb
        for text, want in (("auto", "auto"), ("env", "env"), ("7", 7)):
            assert action.type(text) == want, verb  # type: ignore[misc]


def test_ros_args_reach_the_nodes_beside_set(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    out = str(tmp_path / "bag")
    argv = ["run", "--out", out, "--dry-run", "--processes", "--set", "zeta=0.01", "--ros-args"]
    argv += ["-p", "threshold:=3.5", "-p", "mode:=paced"]
    argv += ["-r", "/psmeid/plant/sample:=/hull/sample"]
    code = main(argv)
    printed = capsys.readouterr().out
    assert code == 0
    lines = [ln for ln in printed.splitlines() if not ln.startswith("#")]
    params = dry_run_params(printed)
    plant, trigger = params["psmeid_plant"], params["psmeid_trigger"]
    assert trigger["threshold"] == 3.5 and "threshold" not in plant  # a node key: its node
    assert plant["mode"] == "paced"
    for node in params.values():  # physics: every node
        assert node["zeta"] == 0.01
    for line in lines:  # remaps and the run's one parameter file: every node
        assert "-r /psmeid/plant/sample:=/hull/sample" in line and "--params-file" in line
        assert " -p " not in line
    # checked like --set, before anything starts
    code = main(["run", "--out", out, "--dry-run", "--ros-args", "-p", "threshold:=-1"])
    err = capsys.readouterr().err
    assert code == 2 and "'threshold' = -1" in err
    assert "(from --ros-args -p)" in err and "--set" not in err  # the value's own source
    code = main(["run", "--out", out, "--dry-run", "--ros-args", "--ros-log-file", "x"])
    assert code == 2 and "--params-file FILE, --log-level" in capsys.readouterr().err
    # a verb that starts no node says so
    with pytest.raises(SystemExit):
        main(["simulate", "--ros-args", "-p", "zeta:=0.1"])
    assert f"only {', '.join(ROS_ARGS_VERBS)} take ROS arguments" in capsys.readouterr().err


def _dry(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = main(argv)
    got = capsys.readouterr()
    return code, got.out, got.err


def test_ros_args_log_levels_reach_every_node_and_bad_ones_are_refused(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    base = ["run", "--out", str(tmp_path / "bag"), "--dry-run", "--processes", "--ros-args"]
    code, out, err = _dry(
        [*base, "--log-level", "debug", "--log-level", "psmeid_plant:=WARN"], capsys
    )
    assert code == 0, err
    lines = [ln for ln in out.splitlines() if not ln.startswith("#")]
    assert len(lines) == 3
    for line in lines:
        assert "--log-level debug --log-level psmeid_plant:=WARN" in line
    code, _, err = _dry([*base, "--log-level", "loud"], capsys)
    assert code == 2
    assert "parameter '--ros-args --log-level' = 'loud'" in err
    assert "allowed debug, info, warn, error, fatal" in err
    code, _, err = _dry([*base, "--log-level", "psmeid_plant:=chatty"], capsys)
    assert code == 2 and "'--ros-args --log-level psmeid_plant' = 'chatty'" in err
    code, _, err = _dry([*base, "--enclave", "/psmeid"], capsys)
    assert code == 2 and "'--ros-args --enclave' = '/psmeid'" in err
    assert "an enclave of its own" in err


def test_ros_args_params_file_is_the_runs_one_file(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    from tests.ros.conftest import PARAMS

    mine = tmp_path / "mine.yaml"
    mine.write_text(PARAMS.read_text().replace("zeta:", "zeta: 0.031 #"), encoding="utf-8")
    assert "zeta: 0.031" in mine.read_text()
    base = ["run", "--out", str(tmp_path / "bag"), "--dry-run", "--processes"]
    code, out, err = _dry([*base, "--ros-args", "--params-file", str(mine)], capsys)
    assert code == 0, err
    for node in dry_run_params(out).values():  # read once, into every node's values
        assert node["zeta"] == 0.031
    # the same file both ways is one file; two different ones are refused, naming both
    code, out, err = _dry(
        [*base, "--params", str(mine), "--ros-args", "--params-file", str(mine)], capsys
    )
    assert code == 0, err
    code, _, err = _dry(
        [*base, "--params", str(PARAMS), "--ros-args", "--params-file", str(mine)], capsys
    )
    assert code == 2 and f"'--ros-args --params-file' = '{mine}'" in err and str(PARAMS) in err
    code, _, err = _dry(
        [*base, "--ros-args", "--params-file", str(mine), "--params-file", str(PARAMS)], capsys
    )
    assert code == 2 and "one parameter file per run" in err
    # a -p conflict with the file names -p, not --set
    code, _, err = _dry([*base, "--ros-args", "--params-file", str(mine), "-p", "zeta:=-2"], capsys)
    assert code == 2 and "'zeta' = -2" in err and "(from --ros-args -p)" in err, err
