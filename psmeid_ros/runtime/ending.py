"""What the nodes' runtimes share: exit codes, the end-of-run acknowledgement wait,
timeouts that must hold a little longer before they count, and the process's quick end."""

from __future__ import annotations

import atexit
import contextlib
import os
import sys
from collections.abc import Callable
from typing import NoReturn

__all__ = [
    "ACK_WAIT_S",
    "EXIT_ERROR",
    "EXIT_FAULT",
    "EXIT_OK",
    "EXIT_USAGE",
    "IDLE_CONFIRM_S",
    "STATUS_CONFIRM_S",
    "Confirmed",
    "Ending",
    "exit_process",
]

#: Process exit codes: success, an error (bad input, I/O), bad usage, a fault of the run.
EXIT_OK, EXIT_ERROR, EXIT_USAGE, EXIT_FAULT = 0, 1, 2, 3
#: Longest wait, after a node's last message and its linger, for the readers to
#: acknowledge every message, s (wall): a message lost in transport is repeated first.
ACK_WAIT_S = 2.0
#: How much longer the trigger's and the logger's ``idle_timeout`` must hold before the
#: node acts on it, s (wall) (:class:`Confirmed`).
IDLE_CONFIRM_S = 0.1
#: How much longer the plant's ``status_timeout`` must hold before it acts on it, s
#: (wall): shorter, since in lockstep every sample waits on the trigger's status.
STATUS_CONFIRM_S = 0.05


class Ending:
    """The end of a node's run: it stays up ``linger`` s after its last message, then until
    every reader has acknowledged every message, at most :data:`ACK_WAIT_S` more."""

    def __init__(self) -> None:
        #: when the linger ends (monotonic s), None before :meth:`begin`
        self.at: float | None = None

    def begin(self, now: float, linger: float) -> None:
        """The last message is out at ``now``; linger ``linger`` s (a second call: no-op)."""
        if self.at is None:
            self.at = now + linger

    def over(self, now: float, acked: Callable[[], bool]) -> bool:
        """Whether the node may go at ``now``; ``acked`` asks the writers (called only once
        the linger is over and the acknowledgement wait is not)."""
        at = self.at
        if at is None or now < at:
            return False
        return now >= at + ACK_WAIT_S or acked()


class Confirmed:
    """A timeout that counts only when it still holds ``confirm_s`` after it first did.

    After a stall of the process (stopped, or starved), what waits in its queues is taken
    first: a timeout seen at the first check after the stall is confirmed a little later.
    """

    def __init__(self, confirm_s: float) -> None:
        self.confirm_s = confirm_s
        self._since: float | None = None

    def check(self, expired: bool, now: float) -> bool:
        """Whether the timeout counts at ``now``; ``expired``: it holds now."""
        if not expired:
            self._since = None
            return False
        if self._since is None:
            self._since = now
            return False
        return now - self._since >= self.confirm_s


def exit_process(code: int) -> NoReturn:
    """End the process now with ``code``: the ``atexit`` handlers run and the output is
    flushed, then the interpreter's finalization is skipped (``os._exit``).

    For a process whose ROS work is over (its nodes destroyed, its bag closed, its ROS
    context shut down): the finalization of rclpy and Fast DDS at interpreter exit takes
    0.4-0.7 s by itself, most of the 2 s an interrupted run may take to end.
    """
    with contextlib.suppress(Exception):
        atexit._run_exitfuncs()  # what a normal exit runs first
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    os._exit(code)
