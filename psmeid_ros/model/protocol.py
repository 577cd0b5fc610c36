"""The plant's side of the suite's protocol, as a pure object (no rclpy): the lockstep
gate, its lookahead, the late-status confirmation, and the actuator that applies a
time-stamped release.

The plant's runtime (:class:`~psmeid_ros.runtime.plant.PlantRuntime`) turns messages into
calls of :class:`PlantProtocol` and acts on what it answers, as the trigger's runtime does
with :class:`~psmeid_ros.trigger.core.TriggerCore`.
Sample indices are integers; "the plant is at sample k" means sample k is the last one
integrated and handed out (published), so the next step leaves k.

**Gate (lockstep).** The plant may integrate on from sample k when

- k <= ``free_until`` (no release command can answer a sample <= it, as the trigger's
  statuses said) or the release command is already here (one per run: nothing else can
  come), and
- k - (last sample the trigger answered) < ``lookahead_max`` (the plant does not run away
  from its readers), and
- once a status said RELEASED for a sample <= k, the command must be here, and
- the last sample (k = n) may only be left (the run finished) once the trigger answered it.

**Actuator.** A command names its due sample (``answers_sample``): the switch must open
for the step leaving it. Arriving while the plant is at sample a <= due, it is applied
exactly at the due sample (early: slack = due - a >= 0). Arriving later, it is applied on
arrival, leaving sample a (late by a - due, counted and reported). ``on_arrival`` mode
ignores the due sample and always applies on arrival (the behaviour before time-stamped
actuation, kept for comparison).

**Whose command.** Only a command the trigger's own statuses decided is applied: its
detection sample d must lie after the last sample a status said ARMED for. A status for a
sample >= d that says ARMED proves the trigger never decided it (a foreign command: the
run fails); until a status for a sample >= d is here the command waits, unapplied (the
gate treats it as absent). :meth:`PlantProtocol.release_verdict` says which.

**Late statuses.** A lockstep plant that may not go on and has heard nothing from the
trigger for ``status_timeout`` s waits ``confirm_s`` more (a status may be waiting in its
own queue after a stall of its process), then gives up with one reason line.
"""

from __future__ import annotations

from dataclasses import dataclass

from psmeid_ros.interfaces.messages import NEVER, TriggerState
from psmeid_ros.params.table import ACTUATION_MODES

__all__ = ["NEVER", "Actuation", "PlantProtocol"]

_TRIGGER_RELEASED = int(TriggerState.RELEASED)
_TRIGGER_ARMED = int(TriggerState.ARMED)


@dataclass(frozen=True)
class Actuation:
    """What the actuator decided for the one release command of a run.

    Attributes:
        due_sample: the sample the command named (switch open for the step leaving it).
        arrival_sample: the sample the plant was at when the command arrived.
        apply_sample: the sample leaving which the switch opens.
        slack_samples: due_sample - arrival_sample (negative: it came too late).
        late_samples: apply_sample - due_sample (0: on time).
    """

    due_sample: int
    arrival_sample: int
    apply_sample: int

    @property
    def slack_samples(self) -> int:
        return self.due_sample - self.arrival_sample

    @property
    def late_samples(self) -> int:
        return self.apply_sample - self.due_sample


class PlantProtocol:
    """Lockstep gate, lookahead, late-status check and actuator of one run (pure).

    Args:
        n_samples: index of the last sample of the run (samples 0..n_samples).
        lockstep: gate the integration on the trigger (False: paced, never gated).
        lookahead_max: most samples beyond the trigger's last answer.
        status_timeout: s without a trigger status before a gated lockstep plant gives up.
        confirm_s: s the timeout must hold on before it counts.
        actuation: one of :data:`ACTUATION_MODES`.
    """

    def __init__(
        self,
        n_samples: int,
        *,
        lockstep: bool = True,
        lookahead_max: int = 64,
        status_timeout: float = 2.0,
        confirm_s: float = 0.05,
        actuation: str = "at_due",
    ) -> None:
        if actuation not in ACTUATION_MODES:
            raise ValueError(f"actuation must be one of {ACTUATION_MODES}, not {actuation!r}")
        self.n = n_samples
        self.lockstep = lockstep
        self.lookahead_max = lookahead_max
        self.status_timeout = status_timeout
        self.confirm_s = confirm_s
        self.actuation_mode = actuation
        self.reset()

    def reset(self) -> None:
        """A new run (episode): nothing seen, the plant before sample 0."""
        self.k = -1  # the sample the plant is at (last handed out)
        self.status_k = -1  # last sample the trigger answered
        self.free_until = -1
        self.released_at: int | None = None  # first sample a status said RELEASED for
        self.armed_until = -1  # last sample a status said ARMED for
        self.command_due: int | None = None
        self.actuation: Actuation | None = None
        self.ignored_commands = 0
        self.max_lead = 0
        self._heard = 0.0
        self._late_since: float | None = None

    # ---------------------------------------------------------------- inputs
    def start(self, now: float) -> None:
        """Sample 0 is out (the plant is at sample 0); ``now`` in s of a monotonic clock."""
        self.k = 0
        self._heard = now

    def advanced(self, k: int) -> None:
        """The plant is now at sample k (handed out every sample up to it)."""
        self.k = k
        self.max_lead = max(self.max_lead, k - self.status_k)

    def on_status(self, k: int, state: int, free_until: int, now: float) -> bool:
        """A trigger status answering sample k; returns whether it counts (not a repeat,
        not ahead of the plant)."""
        if self.k < 0 or k > self.k or k <= self.status_k:
            return False
        self.status_k = k
        self._heard = now
        self.free_until = max(self.free_until, k, free_until)
        if state == _TRIGGER_RELEASED and self.released_at is None:
            self.released_at = k
        if state == _TRIGGER_ARMED:
            self.armed_until = k
        return True

    def release_verdict(self, detection_sample: int) -> bool | None:
        """Whether this run's trigger decided a release detected at ``detection_sample``
        (episode sample index), from its own statuses: True (a status for a sample >= it
        is past ARMED), False (a status for a sample >= it says ARMED: the trigger never
        decided it, the command is foreign), None (no status for such a sample yet)."""
        if detection_sample <= self.armed_until:
            return False
        if self.status_k >= detection_sample:
            return True
        return None

    def on_command(self, due_sample: int) -> Actuation | None:
        """The release command, due leaving ``due_sample``, arrives now.

        Returns the actuation decided (the node sets the integrator's release to
        ``apply_sample``), or None for a second command (ignored, counted).
        """
        if self.command_due is not None:
            self.ignored_commands += 1
            return None
        self.command_due = due_sample
        a = max(self.k, 0)
        apply = due_sample if self.actuation_mode == "at_due" and due_sample >= a else a
        self.actuation = Actuation(due_sample, a, apply)
        return self.actuation

    # ---------------------------------------------------------------- answers
    def may_leave(self, k: int) -> bool:
        """May the plant integrate on from sample k (k = n: finish the run)?"""
        if not self.lockstep:
            return True
        if k - self.status_k >= self.lookahead_max:
            return False
        if k >= self.n:
            return self.status_k >= k  # the trigger answered the last sample
        if self.command_due is not None:
            return True
        if k > self.free_until:
            return False
        # a status said RELEASED: the command answering it must be here first
        return self.released_at is None or k < self.released_at

    def budget(self, limit: int) -> int:
        """How many samples (at most ``limit``) the plant may integrate now, from its
        current sample on (lockstep: as the gate allows; paced: ``limit``)."""
        if not self.lockstep:
            return limit
        # :meth:`may_leave` of k, k + 1, ... below the last sample holds up to a bound
        # for each of its conditions: the first sample it refuses is the least of them
        k = self.k
        bound = min(k + limit, self.n, self.status_k + self.lookahead_max)
        if self.command_due is None:
            bound = min(bound, self.free_until + 1)
            if self.released_at is not None:
                bound = min(bound, self.released_at)
        return max(bound - k, 0)

    def overdue(self, now: float) -> str | None:
        """Lockstep: the reason to give up when the trigger has been silent for longer than
        ``status_timeout`` (confirmed ``confirm_s`` later), else None."""
        if not self.lockstep or self.k < 0 or self.may_leave(self.k):
            self._late_since = None
            return None
        if now - self._heard <= self.status_timeout:
            self._late_since = None
            return None
        if self._late_since is None or now - self._late_since < self.confirm_s:
            if self._late_since is None:
                self._late_since = now
            return None
        if self.status_k >= self.k:
            return (
                f"the trigger reported RELEASED for sample {self.released_at} but no "
                f"release command arrived within status_timeout = {self.status_timeout:g} s"
            )
        return (
            f"no trigger status for sample {self.k} within status_timeout = "
            f"{self.status_timeout:g} s (is psmeid_trigger running?)"
        )

    @property
    def finished(self) -> bool:
        """The plant handed out the last sample."""
        return self.k >= self.n
