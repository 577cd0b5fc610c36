"""The plant's run as a pure object (no rclpy): :class:`PlantRuntime`.

:class:`PlantRuntime` integrates the run with a stepper, gates it with
:class:`~psmeid_ros.model.protocol.PlantProtocol` and hands every message out as CDR bytes
through :class:`~psmeid_ros.runtime.plant_core.PlantPorts`; the node
(:mod:`psmeid_ros.ros.plant_node`) creates the publishers, subscriptions, timers and the
pacing thread, and calls the runtime from them. Time comes from a
:class:`~psmeid_ros.runtime.clock.PacingClock` (the monotonic clock; tests give a fake
one). It is put together from one module per role:

- :mod:`~psmeid_ros.runtime.plant_core`: the run's state, its messages, episodes, the
  fault and the end of the run;
- :mod:`~psmeid_ros.runtime.startup`: sample 0 and the readers' acknowledgement of it;
- :mod:`~psmeid_ros.runtime.lockstep`: lockstep slices;
- :mod:`~psmeid_ros.runtime.release`: the trigger's statuses and release vetting;
- :mod:`~psmeid_ros.runtime.causal`: the causal gate of a paced run;
- :mod:`~psmeid_ros.runtime.paced`: the paced scheduler;

and this module adds the run-time sets, the node's periodic check and the run report.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from psmeid_ros.rt import pacing_summary
from psmeid_ros.runtime.paced import PacedLoop
from psmeid_ros.runtime.release import ReleaseVetting

if TYPE_CHECKING:
    from psmeid_ros.params.nodes import PlantSettings

__all__ = ["PlantRuntime"]


class PlantRuntime(PacedLoop, ReleaseVetting):
    """One plant run (see the module docstring; the arguments are
    :class:`~psmeid_ros.runtime.plant_core.PlantCore`'s)."""

    # ------------------------------------------------------------- settings
    def update_settings(self, settings: PlantSettings, *, retime: bool = False) -> None:
        """Run-time sets (status_timeout, end_linger, real_time_factor); ``retime``: a
        real_time_factor was set, the pace changes from the current sample on."""
        with self.lock:
            if retime and self.running:
                wps = self.params.sample_period / settings.real_time_factor
                self._wall_per_sample = wps
                self._t0 = self._now() - (self.base + self.k) * wps
                self.rtf_schedule.append((self.base + max(self.k, 0), settings.real_time_factor))
            elif retime:
                self.rtf_schedule = [(0, settings.real_time_factor)]
            self.settings = settings
            self.protocol.status_timeout = settings.status_timeout

    # ---------------------------------------------------------------- ending
    def tick(self, now: float) -> bool:
        """The node's periodic check (after its own checks of the ROS graph): the late
        trigger in lockstep, and after the run the linger and the acknowledgements.
        Returns True once the node may go (then :attr:`done`)."""
        if self.finishing:
            # after end_linger, also wait (bounded) until every reader has acknowledged
            # the samples, so that a message lost in transport is repeated before we go
            if self._ending.over(now, self._ports.all_acked):
                self.done = True
            return self.done
        if not self.running or not self.protocol.lockstep:
            return False
        with self.lock:
            reason = self.protocol.overdue(now)
            if reason is None:
                return False
            if self.k >= self._n:
                self._ports.warning(f"{self._gated}: {reason}; the run is complete anyway")
                self.finish()
                return False
            self.fail(f"{self._gated}: {reason}{self._ports.readers()}", publish=True)
        return False

    # ---------------------------------------------------------------- report
    def result(self) -> dict[str, Any]:
        """End-of-run report (what the launcher reads)."""
        rel = self.release
        act = self.protocol.actuation
        late = self.publish_lateness_s
        return {
            "samples_published": self.samples_published,
            "messages_published": self.messages_published,
            "samples_per_message": self.batch,
            "release_answers_sample": None if rel is None else rel.answers_sample,
            "release_detection_sample": None if rel is None else rel.detection_sample,
            "release_sent_sample": None if rel is None else self._sent_sample(rel),
            "release_applied_sample": self.release_applied_sample,
            "release_arrival_sample": None if act is None else act.arrival_sample,
            "command_slack_samples": None if act is None else act.slack_samples,
            "actuation": self.settings.actuation,
            "fault": self.fault,
            "foreign_releases": self.foreign_releases,
            "mode": self.settings.mode,
            "run_wall_time_s": self.run_wall_time_s,
            "max_lead": self.protocol.max_lead,
            "real_time_factor": None if self.lockstep else self.settings.real_time_factor,
            "achieved_real_time_factor": self.achieved_real_time_factor,
            "real_time_factor_schedule": None
            if self.lockstep
            else [{"sample": k, "real_time_factor": f} for k, f in self.rtf_schedule],
            "deadline_misses": self.deadline_misses if not self.lockstep else None,
            "pacing": None if self.lockstep else self.settings.pacing,
            "stalls": self.stalls if self.causal else None,
            "stall_s": self.stall_s if self.causal else None,
            "backlog_stalls": self.backlog_stalls if self.causal else None,
            "publish_lateness_us": None
            if not late
            else {
                "p50": float(np.percentile(late, 50)) * 1e6,
                "p99": float(np.percentile(late, 99)) * 1e6,
                "max": float(np.max(late)) * 1e6,
            },
            "pacing_us_per_message": pacing_summary(
                self.compute_s, self.publish_s, self.run_wall_time_s
            ),
            "realtime": self.realtime_lines,
            "episodes": self.episode_results,
        }
