"""The real-time node options: validation (one clear line) and what the OS answers (pure)."""

from __future__ import annotations

import os

import pytest

from psmeid_ros.errors import ParameterError
from psmeid_ros.params.nodes import LoggerSettings, PlantSettings, TriggerSettings
from psmeid_ros.rt import apply_realtime


@pytest.mark.parametrize(
    ("values", "key"),
    [
        ({"samples_per_message": -1}, "samples_per_message"),
        ({"samples_per_message": 2.5}, "samples_per_message"),
        ({"actuation": "now"}, "actuation"),
        ({"episodes": 3}, "episodes"),  # lockstep: one episode only
        ({"thread_priority": 100}, "thread_priority"),
        ({"cpu_affinity": -2}, "cpu_affinity"),
        ({"lock_memory": "maybe"}, "lock_memory"),
    ],
)
def test_bad_plant_options_name_key_value_and_range(values, key):
    with pytest.raises(ParameterError) as exc:
        PlantSettings.from_mapping(values, "test")
    text = str(exc.value)
    assert f"'{key}'" in text and "allowed" in text and "\n" not in text


def test_good_options_parse():
    s = PlantSettings.from_mapping(
        {"samples_per_message": 10, "mode": "paced", "episodes": 5, "cpu_affinity": 1}
    )
    assert (s.samples_per_message, s.episodes, s.cpu_affinity) == (10, 5, 1)
    t = TriggerSettings.from_mapping({"send_release": "when_due", "backend": "c99"})
    assert (t.send_release, t.backend) == ("when_due", "c99")
    with pytest.raises(ParameterError, match="send_release"):
        TriggerSettings.from_mapping({"send_release": "later"})
    assert LoggerSettings.from_mapping({"bag_path": "x", "unbatch": False}).unbatch is False


def test_each_option_answers_one_line_and_a_refusal_says_so():
    before = os.sched_getaffinity(0)
    try:
        lines = apply_realtime(cpu_affinity=[1023])  # no such CPU: the OS refuses
        assert len(lines) == 1 and "the OS refused" in lines[0] and "cpu_affinity" in lines[0]
        assert os.sched_getaffinity(0) == before  # unchanged
        lines = apply_realtime(cpu_affinity=sorted(before))
        assert len(lines) == 1 and lines[0].startswith("cpu_affinity: pinned to CPU(s)")
        assert apply_realtime() == []  # nothing asked, nothing said
    finally:
        os.sched_setaffinity(0, before)


def test_bad_bag_writer_names_key_value_and_choices():
    with pytest.raises(ParameterError) as exc:
        LoggerSettings.from_mapping({"bag_path": "b", "bag_writer": "disk"}, "test")
    text = str(exc.value)
    assert "'bag_writer'" in text and "'disk'" in text and "process" in text
    assert LoggerSettings.from_mapping({"bag_path": "b"}, "test").bag_writer == "auto"


@pytest.mark.parametrize(
    ("summary", "says"),
    [
        ({"mode": "lockstep", "achieved_real_time_factor": None}, None),
        (  # kept the pace, on time
            {"mode": "paced", "real_time_factor": 1.0, "achieved_real_time_factor": 0.995},
            None,
        ),
        (
            {"mode": "paced", "real_time_factor": 1.0, "achieved_real_time_factor": 0.085},
            "kept 0.085 of the asked real-time factor 1",
        ),
        (
            {
                "mode": "paced",
                "real_time_factor": 0.01,
                "achieved_real_time_factor": 0.01,
                "release_lateness_samples": 39,
            },
            "released 39 sample(s) after the commanded one",
        ),
    ],
)
def test_a_paced_run_that_fell_behind_gets_one_line_saying_so(summary, says):
    from psmeid_ros.tools.run_text import REALTIME_HINT, behind_note

    line = behind_note(summary, in_process=False)
    if says is None:
        assert line is None
    else:
        assert line is not None and says in line and REALTIME_HINT in line and "\n" not in line
        # a run already in the real-time layout is not told to use it
        again = behind_note({**summary, "samples_per_message": 25}, in_process=True)
        assert again is not None and says in again and REALTIME_HINT not in again


def test_auto_batch_is_25_paced_on_the_bus_never_past_the_release_delay():
    from psmeid_ros.params.nodes import auto_batch

    assert auto_batch("paced", True, 28) == 25
    assert auto_batch("paced", True, 7) == 7  # a batch must not outlast the delay
    assert auto_batch("paced", True, 0) == 1
    assert auto_batch("paced", False, 28) == 1  # three processes: PlantSample as before
    assert auto_batch("lockstep", True, 28) == 1


@pytest.mark.parametrize(
    ("flags", "one_process"),
    [
        (["--mode", "paced"], True),  # the real-time layout by default
        (["--mode", "paced", "--processes"], False),
        ([], False),  # lockstep: a process per node
        (["--in-process"], True),
    ],
)
def test_the_layout_follows_the_mode_unless_chosen(tmp_path, capsys, flags, one_process):
    from psmeid_ros.cli import main

    assert main(["run", "--out", str(tmp_path / "b"), "--dry-run", *flags]) == 0
    lines = [ln for ln in capsys.readouterr().out.splitlines() if not ln.startswith("#")]
    assert len(lines) == 3
    assert all(line.startswith("(in-process)") for line in lines) == one_process
    with pytest.raises(SystemExit) as exc:  # one layout or the other, said in one line
        main(["run", "--out", str(tmp_path / "b"), "--in-process", "--processes"])
    assert exc.value.code == 2
    assert "--processes: not allowed with argument --in-process" in capsys.readouterr().err


def test_pacing_summary_says_where_the_loop_time_went():
    from psmeid_ros.rt import pacing_summary

    compute = [10e-6, 30e-6, 20e-6, 40e-6]
    publish = [90e-6, 70e-6, 80e-6]  # the last message was stopped before its publish
    s = pacing_summary(compute, publish, wall=600e-6)
    assert s is not None
    assert s["compute_mean"] == pytest.approx(20.0)  # µs, of the three published messages
    assert s["publish_mean"] == pytest.approx(80.0)
    assert s["busy_mean"] == pytest.approx(100.0)  # every message took 100 µs in all
    assert s["busy_p99"] == pytest.approx(100.0)
    assert s["busy_share"] == pytest.approx(0.5)  # 300 µs of a 600 µs run
    assert s["compute_p99"] == pytest.approx(29.8)  # between 20 and 30, numpy's default
    assert pacing_summary([], [], 1.0) is None
    assert pacing_summary([1e-6], [1e-6], None)["busy_share"] == 0.0  # type: ignore[index]
