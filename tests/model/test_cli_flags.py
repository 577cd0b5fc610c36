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
    code = main(["run", "--out", out, "--dry-run", "--ros-args", "--log-level", "debug"])
    assert code == 2 and "--ros-args" in capsys.readouterr().err
    # a verb that starts no node says so
    with pytest.raises(SystemExit):
        main(["simulate", "--ros-args", "-p", "zeta:=0.1"])
    assert f"only {', '.join(ROS_ARGS_VERBS)} take ROS arguments" in capsys.readouterr().err
