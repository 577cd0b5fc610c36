"""Two runs at once, and foreign traffic on the suite's topics.

- Two ``psmeid run`` started together from one environment (a PSMEID run and a
  no-damper run) do not mix: with no ROS_DOMAIN_ID exported each reserves its own ROS
  domain (``--domain-id auto``). Each bag holds exactly its own run (1,001 samples, no index
  twice, its own damper), and each report agrees with the offline model of its damper.
- The same pair forced onto one domain (``--domain-id env``; paced, so that the two runs
  overlap), a process per node or one process: each run is an enclave of its own in the
  ROS graph, so both refuse, each with exit status 3 and one line naming the other run's
  nodes and enclave, no table, and no sample of the other run in its bag; a bag whose
  logger refused is marked so (``psmeid.refused``, the logger's line).
- A rogue publisher of junk ReleaseCommands on a run's domain: the run fails naming
  foreign traffic; the junk is not recorded silently.
"""

from __future__ import annotations

import json
import re
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from psmeid_ros.bag import read_run
from psmeid_ros.bag.check import refusal
from psmeid_ros.bag.layout import mcap_file
from psmeid_ros.bag.scan import check_mcap
from psmeid_ros.model.simulate import simulate
from psmeid_ros.params.physics import PlantParams
from psmeid_ros.ros.identity import FOREIGN_RUN
from psmeid_ros.ros.topics import RELEASE
from tests.reliability.conftest import (
    domain_node,
    env_without_discovery,
    one_line,
    publish_while_running,
)
from tests.reliability.test_launcher import RUN  # with the paper's parameter file

BOUND = 180
PACED = ["--mode", "paced", "--real-time-factor", "0.002", "--processes"]
PACED_ONE_LAYOUT = PACED[:-1]  # the layout given by the test


def _pair(env: dict[str, str], tmp: Path, extra: list[str]) -> dict[str, Any]:
    procs = {
        d: subprocess.Popen(
            [*RUN, "--damper", d, "--out", str(tmp / d), "--json", *extra],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for d in ("psmeid", "none")
    }
    out = {}
    for d, p in procs.items():
        try:
            so, se = p.communicate(timeout=BOUND)
        finally:
            if p.poll() is None:
                p.kill()
                p.wait()
        out[d] = (p.returncode, so, se)
    return out


def _offline_ratio(damper: str) -> float:
    from psmeid_ros.analysis.summary import summarize
    from psmeid_ros.params.run_config import load_plant_params
    from tests.ros.conftest import PARAMS

    params: PlantParams = load_plant_params(PARAMS, {"damper": damper})
    return float(summarize(params, {damper: simulate(params)})["runs"][damper]["acc_ratio"])


def _own_clean_run(damper: str, bag: Path, report: dict[str, Any]) -> None:
    run = read_run(bag)
    assert run.complete and run.duplicates == 0
    assert run.refused is None  # a clean run's bag carries no refusal mark
    assert run.sample_index.tolist() == list(range(1001))
    assert report["samples_published"] == report["samples_recorded"] == 1001
    assert run.params_mapping()["damper"] == damper  # type: ignore[index]
    assert len(run.releases) == 1 and run.topic_counts[RELEASE.name] == 1
    if damper == "none":
        assert not np.any(run.damper_force)  # no damper in this run's samples
    else:
        assert np.any(run.damper_force)


def test_two_runs_at_once_do_not_mix_by_default(ros_env: dict[str, str], tmp_path: Path) -> None:
    env = env_without_discovery(ros_env, "LOCALHOST")
    env.pop("ROS_DOMAIN_ID")  # none exported: each run reserves a free one (auto)
    results = _pair(env, tmp_path, [])
    for damper, (code, out, err) in results.items():
        assert code == 0, err
        report = json.loads(out)
        _own_clean_run(damper, tmp_path / damper, report)
        ratio = report["runs"][damper]["acc_ratio"]
        # the offline model of the same damper (the node run releases on a sample
        # boundary: within 2 %); a run mixed with the no-damper run's samples gives 1.000
        assert abs(ratio - _offline_ratio(damper)) < 0.02, (damper, ratio)
    print(f"\ntwo runs at once, default domains: both clean ({list(results)})")


#: How a run refuses when another run's nodes share its topics (psmeid_ros/ros/identity.py):
#: ``<node>: fault: foreign traffic: another run on this ROS domain: <its nodes> of enclave
#: <its enclave> use(s) this run's topics (this run: enclave <own>); ...``.
ANOTHER_RUN = re.compile(
    r"^psmeid: error: psmeid_(plant|trigger|logger): fault: foreign traffic: another run on "
    r"this ROS domain: (/psmeid_\w+(, )?)+ of enclave (?P<other>/psmeid/run_[0-9a-f]{8}) "
    r"use\(s\) this run's topics \(this run: enclave (?P<own>/psmeid/run_[0-9a-f]{8})\); "
)


@pytest.mark.parametrize("layout", ["--processes", "--in-process"])
def test_two_runs_forced_onto_one_domain_both_refuse_naming_each_other(
    layout: str, ros_env: dict[str, str], tmp_path: Path
) -> None:
    """Each run has an enclave of its own: its nodes count only its own readers and
    refuse another run's nodes on their topics; a node that found another run stays on
    the graph a moment longer, so the other run sees it too. Both runs end 3 with one
    line naming the other's enclave, no table, and no unmarked bag holding a sample of
    the other run."""
    env = env_without_discovery(ros_env, "LOCALHOST")
    # paced, 5 s of run each: the two runs surely overlap (two lockstep runs are over in
    # about 0.1 s each, and one could end before the other's nodes were up)
    results = _pair(env, tmp_path, ["--domain-id", "env", *PACED_ONE_LAYOUT, layout])
    named: dict[str, tuple[str, str]] = {}
    for damper, (code, out, err) in results.items():
        assert code == 3, err
        line = one_line(err)
        found = ANOTHER_RUN.match(line)
        assert found is not None, line
        named[damper] = (found["own"], found["other"])
        assert out == ""  # no table
        bag = tmp_path / damper
        # a bag its logger closed on the other run is marked so (the line is the logger's)
        closed = (bag / "metadata.yaml").is_file()
        mark = refusal(check_mcap(mcap_file(bag)).metadata, bag) if closed else None
        assert mark is None or mark.startswith(FOREIGN_RUN), mark
        if found[1] == "logger":
            assert mark is not None and mark in line, (line, mark)
        if " covers " in line:  # the bag was read back: the line says whether it is marked
            assert ("(marked psmeid.refused: it may hold another run's)" in line) == (
                mark is not None
            ), (line, mark)
        print(f"\n{damper} ({layout}) bag marked: {mark is not None}")
        if closed and mark is None and check_mcap(mcap_file(bag)).message_count:
            # an unmarked bag holds this run's messages only (a marked one may hold the
            # other's: its readers refuse it, tests/reliability/test_refused_bag.py)
            run = read_run(bag)
            assert run.duplicates == 0
            assert run.sample_index.tolist() == list(range(run.n_samples))
            if run.n_samples and damper == "none":
                assert not np.any(run.damper_force)
        print(f"\n{damper} ({layout}): {line}")
    (own_a, other_a), (own_b, other_b) = named.values()
    assert own_a != own_b and other_a == own_b and other_b == own_a  # each names the other


@pytest.mark.parametrize("layout", ["--processes", "--in-process"])
def test_junk_release_commands_fail_the_run(
    layout: str, ros_env: dict[str, str], tmp_path: Path
) -> None:
    """Junk release commands fail the run in one line, in either layout (in one process,
    no node's own [ERROR] / [WARN] line and no fault line besides the launcher's)."""
    from psmeid_msgs.msg import ReleaseCommand

    from psmeid_ros.ros.qos import publisher_qos

    env = env_without_discovery(ros_env, "LOCALHOST")
    bag = tmp_path / "bag"
    proc = subprocess.Popen(
        [*RUN, "--out", str(bag), "--domain-id", "env", *PACED_ONE_LAYOUT, layout],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        with domain_node(env, "rogue") as node:
            pub = node.create_publisher(ReleaseCommand, RELEASE.name, publisher_qos(RELEASE))
            junk = ReleaseCommand()
            junk.answers_sample = 999_999
            out, err = publish_while_running(proc, pub, junk)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 3, err
    line = one_line(err)
    assert line.startswith("psmeid: error:") and "foreign traffic" in line, err
    assert out == ""
    print(f"\nrogue release publisher ({layout}): {line}")
    if " covers " in line:  # the bag was read back: the line says whether it is marked
        mark = refusal(check_mcap(mcap_file(bag)).metadata, bag)
        assert ("(marked psmeid.refused: it may hold another run's)" in line) == (
            mark is not None
        ), (line, mark)
