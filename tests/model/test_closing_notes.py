"""The closing note of a paced run tells a changed real-time factor, the firmware backend
and a slow machine apart (pure: the summary a run reports)."""

from __future__ import annotations

import pytest

from psmeid_ros.tools.run_text import REALTIME_HINT, asked_real_time_factor, behind_note

#: 0.1 for samples 0..1000, then 0.05 up to sample 2000: the schedule asks 2000 samples in
#: 1000/0.1 + 1000/0.05 = 30,000 sample periods of wall, i.e. a factor 2000/30000.
CHANGED = {
    "mode": "paced",
    "real_time_factor": 0.05,
    "samples_published": 2001,
    "samples_per_message": 25,
    "real_time_factor_schedule": [
        {"sample": 0, "real_time_factor": 0.1},
        {"sample": 1000, "real_time_factor": 0.05},
    ],
}


def test_the_asked_factor_of_a_changed_run_is_its_schedules():
    assert asked_real_time_factor(CHANGED) == pytest.approx(2000 / 30000)
    one = {**CHANGED, "real_time_factor_schedule": [{"sample": 0, "real_time_factor": 0.05}]}
    assert asked_real_time_factor(one) == 0.05


def test_a_changed_factor_that_was_kept_is_not_blamed_on_the_machine():
    # 0.0667 kept: below the last factor's 0.1 share, but the pace the schedule asked
    line = behind_note({**CHANGED, "achieved_real_time_factor": 0.0665}, in_process=True)
    assert line is not None and "\n" not in line
    assert line.startswith("real_time_factor was set during this paced run")
    assert "0.1 from sample 0, 0.05 from sample 1000" in line
    assert "machine" not in line and "kept that schedule's pace" in line


def test_a_changed_factor_not_kept_says_so_against_the_schedule():
    line = behind_note({**CHANGED, "achieved_real_time_factor": 0.03}, in_process=True)
    assert line is not None
    assert "kept 0.030 of the asked real-time factor the schedule's 0.067" in line
    assert "machine fell behind" in line


def test_the_firmware_backend_is_named_not_the_machine():
    summary = {"mode": "paced", "real_time_factor": 0.1, "achieved_real_time_factor": 0.075}
    line = behind_note(summary, in_process=True, backend="firmware")
    assert line is not None and "kept 0.075 of the asked real-time factor 0.1" in line
    assert "QEMU" in line and "machine" not in line and REALTIME_HINT not in line
    python = behind_note({**summary, "samples_per_message": 25}, in_process=True, backend="python")
    assert python is not None and "the machine fell behind" in python
