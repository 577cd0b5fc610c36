"""Lockstep slices of the plant run (no rclpy).

Each trigger status or release command lets the runtime publish what the gate allows, up
to ``batch`` samples a message. On the intra-process bus the trigger's status for a
message arrives while that message is being published (a nested call): the loop goes on
with it, and a slice of :data:`BUS_SLICE_S` ends by asking the node for the next slice
(``PlantPorts.next_slice``), so that the executor's timers and signal checks get their
turn.
"""

from __future__ import annotations

from psmeid_ros.runtime.plant_core import FINISHED, RUNNING, PlantCore

__all__ = ["BUS_SLICE_S", "LockstepSlices"]

#: Lockstep on the bus: the longest the run goes on in one executor turn, s (wall).
BUS_SLICE_S = 0.02


class LockstepSlices(PlantCore):
    """Lockstep: the run advances on the trigger's answers (see the module docstring)."""

    def _try_advance(self) -> None:
        """Lockstep: publish what the gate allows, up to ``batch`` samples at a time (on
        the bus in slices of :data:`BUS_SLICE_S`)."""
        if self._advancing:
            return  # called back from inside our own publish: the loop below goes on
        self._advancing = True
        try:
            until = self._now() + BUS_SLICE_S
            while self.running:
                if self.k >= self._n:
                    if self.protocol.may_leave(self.k):
                        self.finish()
                    return
                count = self.protocol.budget(min(self.batch, self._n - self.k))
                if count <= 0:
                    return
                self._step(count)
                if self.bus and self._now() > until:
                    self._ports.next_slice()  # the next slice on the next executor turn
                    return
        finally:
            self._advancing = False

    def advance_slice(self) -> None:
        """Lockstep on the bus: the next slice of the run."""
        with self.lock:
            if self.running and self.lockstep:
                self._try_advance()

    def _step(self, count: int) -> None:
        """Integrate ``count`` samples and publish them."""
        first = self.k + 1
        outs, err = self._stepper.advance_outputs(count)
        self.k += count
        self.protocol.advanced(self.k)
        self._publish(first, outs, err, FINISHED if self.k == self._n else RUNNING)
