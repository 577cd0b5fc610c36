"""The paced scheduler of the plant run (no rclpy).

:meth:`PacedLoop.run_paced` (the node's pacing thread) publishes each message at its due
wall time, t0 + (last sample's global index) * sample period / real_time_factor, from
absolute deadlines on the monotonic clock (no drift, no bursts). It integrates a message
:data:`COMPUTE_LEAD_S` plus the smoothed integration time before its deadline. A message
published later than one message period after its deadline is a deadline miss; the
achieved real-time factor is sim time over wall time from sample 0 to the last sample.
With ``pacing: causal`` each message first passes the causal gate
(:mod:`~psmeid_ros.runtime.causal`).

In one process the logger records what the bus hands it from the executor's thread, so it
can fall behind a paced plant. The plant asks how much waits (``PlantPorts.backlog``)
before each message: past ``backlog_max`` causal pacing stalls until half is left (counted
with the gate's stalls, and apart in :attr:`PlantCore.backlog_stalls`), free pacing, which
never waits, ends the run with a fault (:meth:`PacedLoop._hold`).
"""

from __future__ import annotations

import numpy as np

from psmeid_ros.runtime.causal import CausalGate
from psmeid_ros.runtime.plant_core import FINISHED, RUNNING
from psmeid_ros.runtime.startup import StartupHandshake

__all__ = ["BACKLOG_POLL_S", "COMPUTE_LEAD_S", "START_ACK_S", "START_SETTLE_S", "PacedLoop"]

#: Paced: start integrating a message this long before its deadline (plus the time the
#: last one took), s (wall); a command that arrives before that is still in time for it.
COMPUTE_LEAD_S = 50e-6
#: Paced: longest wait for every reader to acknowledge sample 0 before the clock starts, s.
START_ACK_S = 2.0
#: Paced: then this pause before the clock starts, s (wall).
START_SETTLE_S = 0.1
#: Causal pacing: while the logger's backlog is too long, look again this often, s (wall).
BACKLOG_POLL_S = 1e-3
#: Paced: waits shorter than this sleep instead of waiting on the stop event, s.
SHORT_WAIT_S = 2e-3


class PacedLoop(StartupHandshake, CausalGate):
    """The paced scheduler (see the module docstring)."""

    def run_paced(self) -> None:
        """Paced mode: each message at its due wall time, from absolute deadlines (the
        node's pacing thread; returns when the run is over or stopped)."""
        now = self._now
        # sample 0 is out: start the clock once every reader has it (a reader can match
        # the plant's writer a little after the plant saw its subscription; what went out
        # before that reaches it only through the reliable protocol's repair, 0.1 s and
        # more later), then a short settle for the answers' way back
        self.await_first_ack(now() + START_ACK_S, self._wait)
        self.send_clock0()
        self._wait(START_SETTLE_S)
        if not self.running:
            return
        with self.lock:
            self._wall_per_sample = self.params.sample_period / self.settings.real_time_factor
            self._t0 = self._t_start = self._t_last = now()
        self._ports.info(
            f"paced clock started: real-time factor {self.settings.real_time_factor:g}, "
            f"{self.batch} sample(s) per message"
        )
        batch_wall = self._wall_per_sample * self.batch
        compute = 0.0
        n = self._n
        try:
            while self.running:
                last_episode = self.episode + 1 >= self._episodes
                if self.k >= n:
                    if last_episode:
                        break
                    # the next episode: its sample 0 at its own deadline
                    with self.lock:
                        c0 = now()
                        self._next_episode()
                        outs, err = self._initial_sample()
                        self.compute_s.append(now() - c0)
                    due = self._t0 + self.base * self._wall_per_sample
                    self._publish_at(due, 0, outs, err, RUNNING, batch_wall)
                    continue
                count = min(self.batch, n - self.k)
                due = self._t0 + (self.base + self.k + count) * self._wall_per_sample
                start = due - compute - COMPUTE_LEAD_S
                wait = start - now()
                if wait > 0:
                    self._sleep(wait)
                if self._ports.backlog() > self._backlog_max and not self._hold(start):
                    return
                if self.causal:
                    count = self._await_gate(count, start)
                    if count <= 0:
                        return
                    due = self._t0 + (self.base + self.k + count) * self._wall_per_sample
                with self.lock:
                    if not self.running:
                        return
                    c0 = now()
                    first = self.k + 1
                    outs, err = self._stepper.advance_outputs(count)
                    self.k += count
                    self.protocol.advanced(self.k)
                    spent = now() - c0
                    compute = 0.8 * compute + 0.2 * spent
                    self.compute_s.append(spent)
                end = FINISHED if self.k == n and last_episode else RUNNING
                self._publish_at(due, first, outs, err, end, batch_wall)
        except Exception as exc:  # a failing pacing thread must end the run, not hang it
            with self.lock:
                self.fail(f"paced loop: {type(exc).__name__}: {exc}", publish=False)
            return
        with self.lock:
            if self.running and self.k >= n:
                self.finish()

    def _hold(self, start: float) -> bool:
        """More than ``backlog_max`` messages wait for the logger (one process). Causal
        pacing waits until half of that is left, a stall like the gate's (counted, the
        clock moved on by what it held past ``start``); free pacing never waits, so the
        run ends with a fault (a FAULT sample; the logger records what it holds, the bag
        is sealed) instead of growing the logger's memory without bound. Returns whether
        the run goes on."""
        bound = self._backlog_max
        if not self.causal:
            with self.lock:
                if self.running:
                    self.fail(
                        f"logger backlog: {self._ports.backlog()} messages wait for the "
                        f"logger, more than backlog_max = {bound}, at sample "
                        f"{self.base + self.k}; free pacing never waits for it",
                        publish=True,
                    )
            return False
        t_stall = self._now()
        while self.running and self._ports.backlog() > bound // 2:
            self._clock.wait(BACKLOG_POLL_S, self._stop)
        t = self._now()
        with self.lock:
            self.stalls += 1
            self.stall_s += t - t_stall
            self.backlog_stalls += 1
            if t > start:  # the clock was held: the pace goes on from here
                self._t0 += t - start
        return self.running

    def _wait(self, seconds: float) -> None:
        self._clock.wait(seconds, self._stop)

    def _sleep(self, wait: float) -> None:
        """Paced: wait ``wait`` s, or less if the run is stopped. A short wait sleeps
        (about 1 µs of CPU; an Event's wait builds a lock and a condition for each call,
        tens of µs at every batch); a long one waits on the stop event."""
        if wait < SHORT_WAIT_S:
            self._clock.sleep(wait)
        else:
            self._clock.wait(wait, self._stop)

    def _publish_at(
        self,
        due: float,
        first: int,
        outs: np.ndarray,
        err: np.ndarray,
        state: int,
        batch_wall: float,
    ) -> None:
        """Paced: publish at the wall time ``due`` (monotonic clock), count a miss."""
        now = self._now
        wait = due - now()
        if wait > 0:
            self._sleep(wait)
        p0 = now()
        with self.lock:
            if not self.running:
                return
            self._publish(first, outs, err, state)
        t = now()
        self.publish_s.append(t - p0)
        late = t - due
        self.publish_lateness_s.append(late)
        if late > batch_wall:
            self.deadline_misses += 1
        self._t_last = t
