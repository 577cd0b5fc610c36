"""The plant run's start: sample 0, and the readers' acknowledgement of it (no rclpy).

:meth:`StartupHandshake.start` publishes sample 0. Between processes (``defer_clock0``)
sample 0's /clock waits until every reader has acknowledged sample 0: /clock is best
effort, and what goes out before a reader has matched the writer never reaches it (a reader
matches the plant's writers up to a second after the plant saw it: a short lockstep run
could be over by then, and its bag lack the first clock messages, or all). A reader that
has acknowledged sample 0 knows the /clock writer too (the node creates it first: a reader
learns of a participant's writers in that order). The acknowledgement takes about 25 ms
(the heartbeat period of psmeid_ros/ros/fastdds_profiles.xml).
"""

from __future__ import annotations

from collections.abc import Callable

from psmeid_ros.bag.cdr import pack_clock
from psmeid_ros.runtime.plant_core import FINISHED, RUNNING, PlantCore

__all__ = ["CLOCK0_ACK_S", "StartupHandshake"]

#: Lockstep between processes: longest wait for the readers' acknowledgement of sample 0
#: before its /clock goes out, s (in the executor's thread: short, it holds the node up).
CLOCK0_ACK_S = 0.5
#: Polling period of the wait for the acknowledgement of sample 0, s.
_ACK_POLL_S = 0.002


class StartupHandshake(PlantCore):
    """The start of a plant run (see the module docstring)."""

    @property
    def started(self) -> bool:
        """Sample 0 went out (or the run ended before it)."""
        return self.running or self.finishing

    def peers_timed_out(self) -> bool:
        """Before the start: the readers took longer than ``peer_timeout`` to come."""
        return self._now() - self._since > self.settings.peer_timeout

    def start(self) -> bool:
        """Publish sample 0 (between processes in lockstep: its /clock once the readers
        have acknowledged it). Returns whether the paced loop is to run now
        (:meth:`run_paced`, in a thread of the node's)."""
        now = self._now()
        self.running = True
        self._t_start = now
        self._since = now
        outs, err = self._initial_sample()
        self.k = 0
        self.protocol.start(now)
        last = self._n == 0 and self._episodes == 1
        self._clock0_deferred = self._defer_clock0 and not last
        self._publish(0, outs, err, FINISHED if last else RUNNING, clock=not self._clock0_deferred)
        if self._clock0_deferred and self.lockstep:
            self.await_first_ack(self._now() + CLOCK0_ACK_S, self._clock.sleep)
            self.send_clock0()
            # the run's wall time counts from here, as paced runs count from their clock
            self._t_start = self._now()
        self._t_last = self._t_start
        return not self.lockstep and self._n > 0

    def await_first_ack(self, give_up: float, pause: Callable[[float], object]) -> None:
        """Until every reader has acknowledged sample 0, or the monotonic time ``give_up``
        (polled: a blocking wait for the acknowledgements would hold the interpreter, and
        with it the executor's thread and the signal handlers, for as long as it waits)."""
        while self.running and not self._ports.all_acked() and self._now() < give_up:
            pause(_ACK_POLL_S)

    def send_clock0(self) -> None:
        """Sample 0's /clock, held back by :meth:`start`."""
        with self.lock:
            if self.running and self._clock0_deferred:
                self._clock0_deferred = False
                self._clock_out(pack_clock(0))
