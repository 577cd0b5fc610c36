"""Where the plant runtime's time comes from: the monotonic clock, or a fake one in tests."""

from __future__ import annotations

import threading
import time
from typing import Protocol

__all__ = ["MONOTONIC", "PacingClock"]


class PacingClock(Protocol):
    """Where the runtime's time comes from (monotonic seconds)."""

    def now(self) -> float: ...

    def sleep(self, seconds: float) -> None: ...

    def wait(self, seconds: float, stop: threading.Event) -> None:
        """Wait ``seconds`` or until ``stop`` is set."""


class _Monotonic:
    """The process's monotonic clock (``now`` is :func:`time.monotonic` itself: no
    wrapper call on the pacing thread's path)."""

    now = staticmethod(time.monotonic)
    sleep = staticmethod(time.sleep)

    @staticmethod
    def wait(seconds: float, stop: threading.Event) -> None:
        stop.wait(seconds)


#: The real clock.
MONOTONIC: PacingClock = _Monotonic()
