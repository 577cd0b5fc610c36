"""One reading of a parameter file everywhere, rcl's (the rules: psmeid_ros/params/sources.py;
checked against rcl itself in tests/ros/test_paramfile_rcl.py).

Before, the nodes (rcl) and the tools (PyYAML) read one file two ways: two ``/**`` sections
merged for the nodes and the last one alone for the launcher and ``simulate`` (the report
said m_d = 12.096 g for a run that simulated 48.384 g), a ``/**/psmeid_trigger`` section
was refused by ``psmeid run`` and ignored by ``trigger-test --params``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from psmeid_ros.cli import main
from psmeid_ros.errors import ParameterError
from psmeid_ros.params.run_config import load_plant_params
from psmeid_ros.ros.launch import LaunchPlan
from psmeid_ros.tools.trigger_test import trigger_params_for
from tests.runparams import dry_run_params

TWO_WILDCARDS = (
    "/**:\n  ros__parameters:\n    m_d: 0.048384\n    t_end: 0.002\n"
    "/**:\n  ros__parameters:\n    zeta: 0.02\n"
)


def test_two_wildcard_sections_merge_for_every_reader(tmp_path: Path) -> None:
    f = tmp_path / "two.yaml"
    f.write_text(TWO_WILDCARDS)
    p = load_plant_params(f)  # simulate, paper, sweep, psmeid run's report
    assert p.m_d == pytest.approx(0.048384) and p.zeta == 0.02 and p.t_end == 0.002
    LaunchPlan(bag=tmp_path / "never", params_file=f).validate()  # what the nodes get
    assert not (tmp_path / "never").exists()


def test_a_bad_value_in_the_first_wildcard_section_is_refused_before_any_node(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = tmp_path / "bad.yaml"
    f.write_text(TWO_WILDCARDS.replace("m_d: 0.048384", "m_d: -1.0"))
    with pytest.raises(ParameterError) as info:
        load_plant_params(f)
    assert info.value.key == "m_d"
    code = main(["run", "--params", str(f), "--out", str(tmp_path / "bag"), "--dry-run"])
    err = capsys.readouterr().err
    assert code == 2 and "'m_d' = -1.0" in err and "Traceback" not in err
    assert not (tmp_path / "bag").exists()


def _trigger_args(path: Path) -> argparse.Namespace:
    return argparse.Namespace(
        params=str(path),
        detector_signal=None,
        threshold=None,
        debounce=None,
        delay_samples=None,
        max_gap=None,
        stuck_samples=None,
    )


def test_node_sections_mean_the_same_to_run_trigger_test_and_simulate(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = tmp_path / "nodes.yaml"
    f.write_text(
        "/**/psmeid_trigger:\n  ros__parameters:\n    threshold: 7.5\n    debounce: 3\n"
        "/**:\n  ros__parameters:\n    t_end: 0.002\n"
    )
    plant = load_plant_params(f)
    assert plant.t_end == 0.002
    trig = trigger_params_for(_trigger_args(f), plant)
    assert (trig.threshold, trig.debounce) == (7.5, 3)
    code = main(["run", "--params", str(f), "--out", str(tmp_path / "bag"), "--dry-run"])
    out = capsys.readouterr()
    assert code == 0, out.err
    # a typo in the trigger's section is refused by trigger-test, not ignored
    f.write_text("/**/psmeid_trigger:\n  ros__parameters:\n    treshold: 7.5\n")
    with pytest.raises(ParameterError, match="did you mean 'threshold'"):
        trigger_params_for(_trigger_args(f), plant)


def test_a_set_that_a_later_node_section_would_beat_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # rcl puts -p into '/**': a node section after '/**' wins over it, the --set would
    # silently not reach the node
    f = tmp_path / "late.yaml"
    f.write_text(
        "/**:\n  ros__parameters:\n    t_end: 0.002\n"
        "psmeid_plant:\n  ros__parameters:\n    mode: lockstep\n"
    )
    bag = tmp_path / "bag"
    code = main(["run", "--params", str(f), "--out", str(bag), "--set", "mode=paced", "--dry-run"])
    err = capsys.readouterr().err
    assert code == 2 and "'mode' = 'paced'" in err and "after '/**'" in err
    # the shipped file puts its node sections first: a --set of a node key reaches
    code = main(["run", "--out", str(bag), "--set", "mode=paced", "--dry-run"])
    out = capsys.readouterr()
    assert code == 0, out.err
    assert dry_run_params(out.out)["psmeid_plant"]["mode"] == "paced"


def test_the_shipped_file_has_the_node_sections(tmp_path: Path) -> None:
    from psmeid_ros.params.sources import read_param_file
    from psmeid_ros.params.table import NODE_PARAMS
    from psmeid_ros.tools.common import DEFAULT_PARAMS

    pf = read_param_file(DEFAULT_PARAMS)
    for node, table in NODE_PARAMS.items():
        got = pf.values_for(f"/{node}")
        own = {k for k in got if k in table}
        assert own == {k for k, p in table.items() if p.default is not None} - {"topics"}, node
        for key in own:
            assert got[key] == table[key].default, (node, key)


@pytest.mark.parametrize("layout", ["--processes", "--in-process"])
def test_psmeid_run_reads_the_file_once(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], layout: str
) -> None:
    from psmeid_ros.params import sources

    reads: list[str] = []
    parse = sources.parse_param_text

    def counting(text: str, source: str) -> sources.ParamFile:
        reads.append(source)
        return parse(text, source)

    monkeypatch.setattr(sources, "parse_param_text", counting)
    code = main(["run", "--out", str(tmp_path / "bag"), "--dry-run", layout, "--set", "zeta=0.01"])
    assert code == 0, capsys.readouterr().err
    assert len(reads) == 1, reads


def test_the_plants_auto_batch_takes_the_triggers_delay_from_the_configuration(
    tmp_path: Path,
) -> None:
    from psmeid_ros.params.physics import PlantParams
    from psmeid_ros.params.run_config import RunConfig

    bag = tmp_path / "bag"
    default = RunConfig.load(None, bag_path=bag)
    assert default.release_delay_samples == PlantParams().release_delay_samples == 28
    apart = RunConfig.load(None, ["delay_samples=7", "mode=paced"], bag_path=bag)
    assert apart.release_delay_samples == 7
    assert apart.physics.release_delay_samples == 28  # the physics keep theirs
    assert apart.trigger_core["delay_samples"] == 7
