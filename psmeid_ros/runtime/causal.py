"""The causal gate of a paced plant run (``pacing: causal``; no rclpy).

Before it integrates a message the paced plant asks the lockstep gate
(:meth:`PlantProtocol.budget`: the trigger's ``release_free_until``, the lookahead, a
RELEASED status's command) how far it may go; when the gate allows no sample it stalls
until a trigger status or the release command opens it, so no sample is ever integrated
past what the trigger's answers allow and every release is applied at the sample it names,
whatever the transport's latency. A stall is counted (with its wall time) each time the
gate was closed when the message was due to be integrated; the clock then resumes from
where the stall left it (the pace is kept, the lost wall time is not made up in a burst).
The stalls lower the achieved real-time factor: it and the stalls are the run's honest
report. ``pacing: free`` never waits: the latency test, whose late release is applied late
(counted by the actuator).
"""

from __future__ import annotations

from psmeid_ros.runtime.plant_core import PlantCore

__all__ = ["STALL_POLL_S", "CausalGate"]

#: Causal pacing: a stall waits on the trigger's answers in waits of at most this long, s
#: (a status or the release command ends a wait at once).
STALL_POLL_S = 0.05


class CausalGate(PlantCore):
    """Causal pacing's gate (see the module docstring)."""

    def _await_gate(self, count: int, start: float) -> int:
        """Causal pacing: the samples (at most ``count``) the gate allows from the current
        sample on (:meth:`_allowed`), after a stall if it allows none (0: the run was
        stopped meanwhile). ``start``: when the integration was due to start (monotonic
        clock); a stall that ends after it moves the clock on by the difference."""
        with self.lock:
            allowed = self._allowed(count)
        if allowed > 0:
            return allowed
        t_stall = self._now()
        while True:
            self._answer.clear()
            with self.lock:
                allowed = self._allowed(count) if self.running else 0
            if allowed > 0 or not self.running:
                break
            self._clock.wait(STALL_POLL_S, self._answer)
        t = self._now()
        with self.lock:
            self.stalls += 1
            self.stall_s += t - t_stall
            if t > start and allowed > 0:  # the clock was held: the pace goes on from here
                self._t0 += t - start
        return allowed

    def _allowed(self, count: int) -> int:
        """Causal pacing: the gate's budget for a message of ``count`` samples, or 0 while
        a shorter one would only fragment the message: the trigger has not answered every
        published sample yet, and its next answer may allow the whole message (when it
        has answered all, what the gate allows is all there is: a short message then)."""
        allowed = self.protocol.budget(count)
        if allowed < count and self.protocol.status_k < self.k:
            return 0
        return allowed
