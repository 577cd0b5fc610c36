"""One process on the intra-process bus (``psmeid run --in-process``), real nodes.

- lockstep on the bus and lockstep through the middleware in one process
  (``--no-intra-process``) record the same samples, bit for bit, and both equal the
  offline run;
- paced at real-time factor 1 with several slams: on the bus the trigger's command reaches
  the plant's actuator before the plant integrates the next batch, so every episode's
  release is applied exactly at its commanded sample whatever the machine's speed (a
  slow machine misses deadlines, counted; it cannot release late): not a timing test;
- a reader outside the process (a probe node in this test process) gets every sample of an
  in-process run through the middleware, while the nodes inside read them on the bus.
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np

from psmeid_ros.bag import read_run
from psmeid_ros.interfaces.messages import FLOAT_FIELDS
from psmeid_ros.model.simulate import simulate
from psmeid_ros.params.run_config import load_plant_params
from tests.reliability.conftest import raw_messages
from tests.ros.conftest import PARAMS, probe_node, psmeid


def _run(tmp: Path, env: dict[str, str], name: str, *extra: str) -> tuple[dict, Path, str]:
    out = tmp / name
    args = ["run", "--params", str(PARAMS), "--damper", "psmeid", "--out", str(out)]
    proc = psmeid([*args, "--json", "--in-process", *extra], env)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout), out, proc.stderr


def test_bus_and_middleware_in_one_process_record_the_same_run(tmp_path, ros_env):
    batch = ["--set", "samples_per_message=10", "--set", "t_end=0.004"]
    bus, bus_bag, log = _run(tmp_path, ros_env, "bus", *batch, "--verbose")
    dds, dds_bag, _ = _run(tmp_path, ros_env, "dds", "--no-intra-process", *batch)
    _, node_bag, _ = _run(tmp_path, ros_env, "node", "--set", "bag_writer=node", *batch)
    # on the bus the bag is written by a child process (bag_writer: auto), and it is the
    # bag the logger node writes itself, message for message
    assert "written by a child process" in log
    assert raw_messages(bus_bag) == raw_messages(node_bag)
    a, b = read_run(bus_bag), read_run(dds_bag)
    p = load_plant_params(PARAMS, ["damper=psmeid", "t_end=0.004"])
    rel = a.releases[0].answers_sample
    ref = simulate(p, release_step=rel * p.steps_per_sample)
    for name in FLOAT_FIELDS:
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
        assert np.array_equal(getattr(a, name), getattr(ref, name)), name
    assert a.releases == b.releases and a.release_applied_sample == rel
    assert bus["samples_recorded"] == bus["samples_published"] == p.n_samples + 1
    assert dds["samples_recorded"] == dds["samples_published"]


def test_paced_slams_on_the_bus_release_at_the_commanded_sample(tmp_path, ros_env):
    report, _, log = _run(
        tmp_path,
        ros_env,
        "paced",
        "--mode",
        "paced",
        "--real-time-factor",
        "1",
        "--set",
        "samples_per_message=10",
        "--set",
        "episodes=5",
        "--verbose",
    )
    episodes = report["episodes"]
    assert len(episodes) == 5
    for e in episodes:
        assert e["due_sample"] == e["detection_sample"] + 28, e
        assert e["late_samples"] == 0, e
        assert e["applied_sample"] == e["due_sample"], e
        assert e["command_slack_samples"] > 0, e
    assert report["samples_recorded"] == report["samples_published"] == 5 * 1001
    # the detection and command lines, held off the command's path, are still written
    assert log.count("slam detected at sample") == log.count(") arrived at sample") == 5


def test_a_reader_outside_the_process_gets_every_sample(tmp_path, ros_env):
    from psmeid_msgs.msg import PlantSampleBatch, ReleaseCommand, TriggerStatus

    from psmeid_ros.bag.cdr import unpack_plant_batch
    from psmeid_ros.interfaces.topics import RELEASE, SAMPLES, STATUS
    from psmeid_ros.ros.qos import subscriber_qos

    got: list[int] = []
    statuses: list[bytes] = []
    releases: list[bytes] = []

    def on_batch(data: bytes) -> None:
        b = unpack_plant_batch(data)
        got.extend(range(b.first_sample_index, b.first_sample_index + b.count))

    with probe_node(ros_env, "outside_reader") as (node, executor):
        node.create_subscription(  # type: ignore[attr-defined]
            PlantSampleBatch,
            SAMPLES.name,
            on_batch,
            subscriber_qos(SAMPLES),
            raw=True,
        )
        for msgtype, spec, into in (
            (TriggerStatus, STATUS, statuses),
            (ReleaseCommand, RELEASE, releases),
        ):
            node.create_subscription(  # type: ignore[attr-defined]
                msgtype, spec.name, into.append, subscriber_qos(spec), raw=True
            )
        stop = threading.Event()

        def spin() -> None:
            while not stop.is_set():
                executor.spin_once(timeout_sec=0.05)  # type: ignore[attr-defined]

        t = threading.Thread(target=spin, daemon=True)
        t.start()
        try:
            # the probe must be matched before sample 0: the plant (samples) and the
            # trigger (status, release) wait for one more reader than the bus holds
            out = tmp_path / "outside"
            args = ["--damper", "psmeid", "--out", str(out), "--json", "--in-process"]
            args += ["--domain-id", "env"]  # the probe's domain
            sets = ["samples_per_message=10", "t_end=0.004", "wait_for_peers=3"]
            proc = subprocess.run(
                [sys.executable, "-m", "psmeid_ros.cli", "run", "--params", str(PARAMS), *args]
                + [a for s in sets for a in ("--set", s)],
                env=ros_env,
                capture_output=True,
                text=True,
                timeout=120,
                check=False,
            )
        finally:
            stop.set()
            t.join(timeout=5)
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    assert sorted(got) == list(range(report["samples_published"]))
    assert report["samples_recorded"] == report["samples_published"]
    assert len(statuses) == len(got) // 10 + 1  # one per message (sample 0 alone)
    assert len(releases) == 1


def test_readme_real_time_run_is_what_the_command_prints(tmp_path, ros_env):
    """README's `psmeid run --mode paced --real-time-factor 1` block: the default paced
    layout (one process, 25 per message) and the release at its commanded sample, line for
    line; the lines with wall times and how well the machine kept the pace, by their shape."""
    import re

    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    start = readme.index("$ .venv/bin/psmeid run --params params/paper.yaml --damper psmeid --out")
    block = readme[start : readme.index("```", start)].splitlines()
    argv = block[0].split()[2:]
    assert argv[argv.index("--out") + 1] == "results/realtime"
    argv[argv.index("--out") + 1] = str(tmp_path / "realtime")
    argv[argv.index("--params") + 1] = str(PARAMS)
    proc = psmeid(argv, ros_env)
    assert proc.returncode == 0, proc.stderr
    here, there = str(tmp_path / "realtime"), "results/realtime"
    behind = "psmeid: note: this paced run kept"  # only when the machine fell behind
    got = [x.replace(here, there) for x in (proc.stdout + proc.stderr).splitlines()]
    got = [x for x in got if not x.startswith(behind)]
    shown = [x for x in block[1:] if not x.startswith(behind)]
    varies = re.compile(
        r"\b\d+(\.\d+)? (s|us|samples/s)\b|\b\d+ deadline|\b\d+%|factor \d\.\d+"
        r"|ROS domain \d+ \([^)]*\)"  # its number, and how it was chosen (the environment)
    )
    assert [varies.sub("<n>", x) for x in got] == [varies.sub("<n>", x) for x in shown]
    # the lines that do not vary are equal as they are: the table, the bag, the release
    fixed = [x for x in shown if varies.sub("<n>", x) == x]
    assert any("(0 samples late)" in x for x in fixed) and any("0.637" in x for x in fixed)
    assert all(x in got for x in fixed)


def test_auto_batch_stays_under_the_trigger_delay_set_apart_from_the_physics(tmp_path, ros_env):
    """``delay_samples: 10`` on the trigger (the physics says 28) with the auto batch: the
    plant takes the delay from the trigger on its bus, so its messages are 10 samples, not
    25 (a batch of 25 would outlast the delay and release late by construction), and the
    release is applied at its commanded sample, 10 after the detection."""
    report, bag, _ = _run(
        tmp_path,
        ros_env,
        "delay10",
        *("--mode", "paced", "--real-time-factor", "0.2", "--set", "delay_samples=10"),
    )
    assert report["samples_per_message"] == 10
    (episode,) = report["episodes"]
    assert episode["due_sample"] == episode["detection_sample"] + 10
    assert episode["applied_sample"] == episode["due_sample"]
    assert report["release_lateness_samples"] == 0
    run = read_run(bag)
    assert run.release_applied_sample == episode["due_sample"]


def test_a_logger_behind_a_paced_plant_is_waited_for_or_ends_the_run(tmp_path, ros_env):
    """backlog_max = 1: the logger polls its inbox every few ms, so it is always behind a
    paced plant that sends three messages a batch. Causal pacing waits for it (stalls,
    counted apart): every sample recorded, every release at its sample. Free pacing never
    waits: the run ends with one line naming the backlog and what the bag covers, exit
    status nonzero, and the bag is sealed and reads back as far as it goes."""
    tiny = ["--mode", "paced", "--set", "backlog_max=1"]
    report, _, _ = _run(tmp_path, ros_env, "causal", *tiny)
    assert report["samples_recorded"] == report["samples_published"] == 1001
    assert report["backlog_stalls"] > 0 and report["stalls"] >= report["backlog_stalls"]
    assert report["release_lateness_samples"] == 0
    out = tmp_path / "free"
    args = ["run", "--params", str(PARAMS), "--damper", "psmeid", "--out", str(out)]
    proc = psmeid([*args, "--in-process", *tiny, "--set", "pacing=free"], ros_env)
    assert proc.returncode == 3, proc.stderr
    errors = [ln for ln in proc.stderr.splitlines() if "error:" in ln]
    assert len(errors) == 1, proc.stderr
    assert "logger backlog:" in errors[0] and "more than backlog_max = 1" in errors[0]
    assert f"the bag '{out}' covers" in errors[0] and "last sample FAULT" in errors[0]
    run = read_run(out)
    assert 0 < run.n_samples < 1001
    assert np.array_equal(run.sample_index, np.arange(run.n_samples))
    info = psmeid(["bag", "info", str(out)], ros_env)
    assert info.returncode == 0 and "summary intact; closed" in info.stdout, info.stdout
