"""Why a paced run's peaks are not the commanded system's (``psmeid run``'s ``unmet``, its
exit status 4) and the peak rows it marks: a late release, a release that never came; a
slow pace alone (the peaks hold), lockstep and runs released on time are left alone."""

from __future__ import annotations

from typing import Any

from psmeid_ros.tools.run import EXIT_UNMET, unmet
from psmeid_ros.tools.run_text import flag_late_peaks

TABLE = "modes [Hz]: 0.000\ndamper  acc ratio\n------  ---------\npsmeid      0.637"


def _summary(**kw: Any) -> dict[str, Any]:
    s = {
        "mode": "paced",
        "runs": {"psmeid": {}},
        "real_time_factor": 1.0,
        "achieved_real_time_factor": 0.999,
        "release_lateness_samples": 0,
        "release_command_time_s": 3.1e-4,
        "release_applied_time_s": 3.1e-4,
        **kw,
    }
    s["unmet"] = unmet(s)
    return s


def test_a_paced_run_that_met_the_request_is_left_alone() -> None:
    s = _summary()
    assert s["unmet"] == [] and flag_late_peaks(TABLE, s) == TABLE
    assert unmet({**s, "mode": "lockstep", "release_lateness_samples": 5}) == []
    assert EXIT_UNMET == 4


def test_a_late_release_marks_every_peak_row_on_the_row_itself() -> None:
    s = _summary(release_lateness_samples=119, release_applied_time_s=1.5e-3)
    assert s["unmet"] == ["released 119 sample(s) after the commanded one"]
    lines = flag_late_peaks(TABLE, s).splitlines()
    assert lines[-1] == "psmeid      0.637  <- NOT A RESULT: released 119 sample(s) late"
    assert lines[:-1] == TABLE.splitlines()[:-1]  # the header and intro are not rows


def test_a_release_that_never_came_is_unmet_a_slow_pace_alone_is_not() -> None:
    s = _summary(release_applied_time_s=None, release_lateness_samples=None)
    assert s["unmet"] == ["never released: the release command came after the last sample"]
    assert flag_late_peaks(TABLE, s).endswith("<- NOT A RESULT: never released")
    slow = _summary(achieved_real_time_factor=0.37)
    assert slow["unmet"] == [] and flag_late_peaks(TABLE, slow) == TABLE
