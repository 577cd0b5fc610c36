"""Lockstep bags of this tree equal those of a fixed baseline commit, to the byte.

The baseline's own code is taken from this clone's history (``git archive``) and run
beside this tree's, on the same machine and the same private ROS domain setting, with the
same parameters and the same bag name. A lockstep run is deterministic, so the two bags
hold the same messages: per topic, every payload and every log time equal to the byte,
and ``metadata.yaml`` equal in every value (message counts, QoS, type hashes, the
parameter record; a parameter the baseline did not have is recorded at its default, which
keeps the baseline's physics). The order in which the logger first heard of each topic and received
messages of *different* topics is not part of that promise: it follows thread scheduling
(two runs of the same code differ there), so topics are compared by name.

The baseline is the last commit before the configuration path, the nodes' runtime and
the bag layer were restructured; a change to the physics, the wire format or the bag
layout shows here as a failing topic.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tarfile
from collections.abc import Iterator
from io import BytesIO
from pathlib import Path

import pytest

from tests.ros.conftest import REPO

#: The commit whose lockstep bags this tree must reproduce.
BASELINE = "d963d2c30d925c971a07ca4409e1c552c7dbb271"

#: (case name, extra ``psmeid run`` arguments): three processes and one process, the
#: paper's PSMEID run, a no-damper run and a batched run (10 samples per message).
CASES = {
    "processes-psmeid": ["--processes"],
    "in-process-psmeid": ["--in-process"],
    "processes-none": ["--processes", "--damper", "none"],
    "in-process-batch10": ["--in-process", "--set", "samples_per_message=10"],
}


@pytest.fixture(scope="module")
def baseline_tree(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """The baseline's ``psmeid_ros/`` and ``params/``, extracted from git history."""
    found = subprocess.run(
        ["git", "-C", str(REPO), "cat-file", "-e", f"{BASELINE}^{{commit}}"],
        capture_output=True,
        check=False,
    )
    if found.returncode != 0:
        pytest.fail(f"baseline commit {BASELINE[:12]} is not in this clone (a shallow clone?)")
    archive = subprocess.run(
        ["git", "-C", str(REPO), "archive", "--format=tar", BASELINE, "psmeid_ros", "params"],
        capture_output=True,
        check=True,
    ).stdout
    root = tmp_path_factory.mktemp("baseline")
    with tarfile.open(fileobj=BytesIO(archive)) as tar:
        tar.extractall(root, filter="data")
    yield root


def _run(tree: Path, out: Path, args: list[str], env: dict[str, str]) -> dict[str, object]:
    """One ``psmeid run --json`` of the code in ``tree`` (cwd and import path there)."""
    env = {**env, "PYTHONPATH": str(tree), "PSMEID_NATIVE_BUILD": str(REPO / "build" / "native")}
    done = subprocess.run(
        [sys.executable, "-m", "psmeid_ros.cli", "run", "--out", str(out), "--json", *args],
        cwd=tree,
        env=env,
        capture_output=True,
        timeout=180,
        check=False,
    )
    assert done.returncode == 0, done.stderr.decode(errors="replace")
    return dict(json.loads(done.stdout))


def _metadata(bag: Path) -> tuple[dict[str, object], dict[str, object]]:
    """``metadata.yaml`` as data, its topic list in name order, and apart from it the run's
    physics parameters (the ``psmeid.params`` record)."""
    import yaml

    info = yaml.safe_load((bag / "metadata.yaml").read_text(encoding="utf-8"))
    body = info["rosbag2_bagfile_information"]
    body["topics_with_message_count"].sort(key=lambda t: t["topic_metadata"]["name"])
    params = json.loads(body["custom_data"].pop("psmeid.params"))
    return dict(info), params


def _same_metadata(old: Path, new: Path) -> None:
    """Every value equal; the parameter record may only add keys the baseline did not
    have, each at the table's default (a default that keeps the baseline's physics)."""
    from psmeid_ros.params.table import TABLE

    (info_old, params_old), (info_new, params_new) = _metadata(old), _metadata(new)
    assert info_new == info_old
    assert {k: params_new[k] for k in params_old} == params_old
    added = {k: params_new[k] for k in params_new.keys() - params_old.keys()}
    assert added == {k: TABLE[k].default for k in added}, added


def _per_topic(bag: Path) -> dict[str, list[tuple[int, bytes]]]:
    """Per topic, (log time, payload) of every message in log-time order, read with the
    ``mcap`` library (CRCs validated)."""
    from mcap.reader import make_reader

    (mcap,) = bag.glob("*.mcap")
    out: dict[str, list[tuple[int, bytes]]] = {}
    with mcap.open("rb") as f:
        for _, channel, message in make_reader(f, validate_crcs=True).iter_messages(
            log_time_order=False
        ):
            out.setdefault(channel.topic, []).append((message.log_time, bytes(message.data)))
    return {topic: sorted(items) for topic, items in out.items()}


@pytest.mark.parametrize("case", CASES)
def test_lockstep_bag_equals_the_baselines(
    baseline_tree: Path, ros_env: dict[str, str], tmp_path: Path, case: str
) -> None:
    args = CASES[case]
    old = tmp_path / "baseline" / "run"
    new = tmp_path / "tree" / "run"
    report_old = _run(baseline_tree, old, args, ros_env)
    report_new = _run(REPO, new, args, ros_env)

    _same_metadata(old, new)
    a, b = _per_topic(old), _per_topic(new)
    assert sorted(a) == sorted(b)
    for topic in a:
        assert len(a[topic]) == len(b[topic]), topic
        mismatched = [i for i, (x, y) in enumerate(zip(a[topic], b[topic], strict=True)) if x != y]
        assert not mismatched, f"{topic}: {len(mismatched)} messages differ, first {mismatched[0]}"
    assert report_new["samples_recorded"] == report_old["samples_recorded"] == 1001
    assert report_new["messages_recorded"] == report_old["messages_recorded"]
