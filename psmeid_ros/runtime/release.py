"""The trigger's answers to the plant run, and release vetting (no rclpy).

A trigger status answers a sample: it opens the lockstep and causal gates
(:class:`~psmeid_ros.model.protocol.PlantProtocol`). A release command is applied only once
the trigger's own statuses decided it (:meth:`PlantProtocol.release_verdict`): a status
for a sample at or after the command's detection sample that says ARMED proves this run's
trigger never decided it, and the run fails; until a status for its detection sample is
there, the command waits unapplied (:attr:`PlantCore.pending_release`).
"""

from __future__ import annotations

from psmeid_ros.integrity import FOREIGN_HINT, release_fault, status_fault
from psmeid_ros.interfaces.messages import NEVER
from psmeid_ros.runtime.lockstep import LockstepSlices
from psmeid_ros.runtime.plant_core import ReceivedRelease

__all__ = ["ReleaseVetting"]


class ReleaseVetting(LockstepSlices):
    """The trigger's statuses and release commands (see the module docstring)."""

    def on_status(self, k: int, state: int, free_until: int) -> None:
        """A trigger status answering sample ``k``, with the trigger's state and its
        ``release_free_until`` (global sample indices, as on the wire: the trigger steps
        its core with them; the gate gets them in the episode's)."""
        self.status_received += 1
        with self.lock:
            if not self.running:
                return
            if self.base:  # episodes: the protocol counts in the episode
                if k < self.base:
                    return  # an answer of an earlier episode, arriving late
                k -= self.base
                if free_until < NEVER:
                    free_until = max(free_until - self.base, -1)
            # an answer to a sample never published, or a repeated one: another trigger
            # (episode-relative indices; the check is exact for a single episode)
            if self._episodes == 1:
                fault = status_fault(k, self.k, self.protocol.status_k)
                if fault is not None:
                    self.fail(fault, publish=True)
                    return
            if not self.protocol.on_status(k, state, free_until, self._now()):
                return
            pending = self.pending_release
            if pending is not None and self._vet(pending):
                self._apply(pending)  # (lockstep: advances as far as the gate allows)
                return
            if self.lockstep and self.running:
                self._try_advance()
            elif self.causal:
                self._answer.set()

    def on_release(self, answers_sample: int, detection_sample: int, sent_ns: int) -> None:
        """A release command (global sample indices; ``sent_ns``: its header stamp)."""
        with self.lock:
            if answers_sample < self.base:
                return  # a command of an earlier episode, arriving late
            if not self.finishing:
                # the command names its due sample, ahead of the plant: what must have been
                # published is the sample it was detected on
                fault = release_fault(
                    detection_sample - self.base,
                    self.k,
                    self.release is not None or self.pending_release is not None,
                )
                if fault is not None:
                    self.fail(fault, publish=self.running)
                    return
            received = ReceivedRelease(answers_sample, detection_sample, sent_ns)
            if self.release is not None or self._vet(received):
                self._apply(received)  # (a second one: ignored, counted)

    def _vet(self, rel: ReceivedRelease) -> bool:
        """Whether ``rel`` is to be applied now: this run's trigger decided it (its
        statuses say so). A command its statuses refute fails the run; one they cannot
        judge yet waits (:attr:`pending_release`) for the next status."""
        verdict = self.protocol.release_verdict(rel.detection_sample - self.base)
        if verdict is None:
            self.pending_release = rel
            return False
        self.pending_release = None
        if not verdict:
            self.foreign_releases += 1
            self.fail(
                f"foreign traffic: a release command (detected at sample "
                f"{rel.detection_sample}, due {rel.answers_sample}) that this run's trigger "
                f"never decided: its status for sample {self.protocol.armed_until + self.base}"
                f" says ARMED; not applied; {FOREIGN_HINT}",
                publish=self.running,
            )
            return False
        return True

    def _apply(self, rel: ReceivedRelease) -> None:
        """Act on the release command of this run's trigger."""
        answers_sample, detection_sample = rel.answers_sample, rel.detection_sample
        act = self.protocol.on_command(answers_sample - self.base)
        if act is None:
            self._ports.warning(
                f"ignoring a second release command (answers sample {answers_sample})"
            )
            return
        self.release = rel
        self.release_applied_sample = act.apply_sample
        if self._psmeid:
            # the switch opens for the step leaving apply_sample (samples integrated
            # ahead of it are redone by the stepper)
            self._stepper.release_step = act.apply_sample * self._m
        self._ports.note(
            f"release command for sample {act.due_sample} (detected at "
            f"{detection_sample}, sent at sample {self._sent_sample(self.release)}) "
            f"arrived at sample {act.arrival_sample}: slack {act.slack_samples} sample(s); "
            f"applied leaving sample {act.apply_sample}, {act.late_samples} sample(s) late"
            + ("" if self._psmeid else f" (damper {self.params.damper}: no switch)")
        )
        if self.lockstep and self.running:
            self._try_advance()
        elif self.causal:
            self._answer.set()

    def _sent_sample(self, rel: ReceivedRelease) -> int:
        """The sample at which the trigger sent ``rel`` (its header stamp), in the episode."""
        return rel.sent_ns // self._period_ns - self.base
