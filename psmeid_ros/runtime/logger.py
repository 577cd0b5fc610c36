"""The logger's run as pure objects: the inbox of messages from the intra-process bus,
and when the bag is closed or flushed (no rclpy).

:class:`Inbox` takes a message on the bus in the publisher's thread (an append) and hands
every topic's messages to the node's poll timer at once, so the bag writer is only ever
used from the node's own timers. :class:`RecordingEnd` decides from what was recorded:
the bag is closed once the plant's last sample (FINISHED or FAULT) is in it and the
trigger's status for it too, or nothing came for :data:`DRAIN_IDLE_S` after it, or
:data:`DRAIN_MAX_S` after it at the latest; nothing at all for ``idle_timeout`` s once
recording began (confirmed :data:`~psmeid_ros.runtime.ending.IDLE_CONFIRM_S` later) is a
fault; an open chunk is flushed every :data:`FLUSH_INTERVAL_S`.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterable, Sequence

from psmeid_ros.bag.cdr import PlantBatch, header_u64, plant_sample_index_state, plant_sample_state
from psmeid_ros.interfaces.messages import PlantState
from psmeid_ros.runtime.ending import IDLE_CONFIRM_S, Confirmed

__all__ = [
    "DRAIN_IDLE_S",
    "DRAIN_MAX_S",
    "END_STATES",
    "FLUSH_INTERVAL_S",
    "Inbox",
    "RecordingEnd",
]

#: After the end sample: close once nothing arrived for this long, s (wall).
DRAIN_IDLE_S = 0.3
#: After the end sample: close at the latest after this long, s (wall).
DRAIN_MAX_S = 10.0
#: Close the open chunk at least this often, s (wall).
FLUSH_INTERVAL_S = 1.0
#: plant_state values that end a run (an episode start, EPISODE, does not)
END_STATES = (int(PlantState.FINISHED), int(PlantState.FAULT))

#: One message on the bus: its CDR bytes and, for a sample batch, the publisher's decoded
#: form (None: decode it here).
Entry = tuple[bytes, PlantBatch | None]


class Inbox:
    """Messages from the bus, per topic, until the node's poll timer takes them.

    Args:
        names: the recorded topics (suite names).
    """

    def __init__(self, names: Iterable[str]) -> None:
        self._lock = threading.Lock()
        self._boxes: dict[str, list[Entry]] = {name: [] for name in names}
        self._closed = False
        self._pending = 0

    def put(self, name: str, data: bytes, batch: PlantBatch | None = None) -> None:
        """One message of ``name`` (in the publisher's thread); after :meth:`close`, dropped."""
        with self._lock:
            if not self._closed:
                self._boxes[name].append((data, batch))
                self._pending += 1

    def pending(self) -> int:
        """Messages waiting (put, not taken yet)."""
        return self._pending

    def take(self) -> dict[str, list[Entry]]:
        """Every topic's messages so far, in arrival order; the inbox starts empty."""
        with self._lock:
            boxes = self._boxes
            self._boxes = {name: [] for name in boxes}
            self._pending = 0
        return boxes

    def close(self) -> None:
        """What came until now is recorded, no more."""
        with self._lock:
            self._closed = True


class RecordingEnd:
    """When the logger closes its bag, flushes a chunk, or gives up (see the module
    docstring).

    Args:
        idle_timeout: s without a message, once recording began, before a fault (0: never).
        now: the monotonic clock, s.
    """

    def __init__(self, idle_timeout: float, now: Callable[[], float] = time.monotonic) -> None:
        self.idle_timeout = idle_timeout
        self._now = now
        #: the plant's last sample (global index) and its state, once recorded
        self.end_sample: int | None = None
        self.end_state: int | None = None
        self._end_since = 0.0
        self._status_max = -1
        t = now()
        self._last_rx = t
        self._last_flush = t
        self._dirty = False
        self._idle = Confirmed(IDLE_CONFIRM_S)

    # --------------------------------------------------------------- recorded
    def _end(self, index: int, state: int) -> None:
        self.end_sample, self.end_state = index, state
        self._end_since = self._now()

    def samples(self, messages: Sequence[bytes]) -> None:
        """PlantSample messages were recorded: the first end sample among them counts."""
        if self.end_sample is None:
            for data in messages:
                if plant_sample_state(data) in END_STATES:
                    self._end(*plant_sample_index_state(data))
                    return

    def batches(self, batches: Sequence[PlantBatch]) -> None:
        """PlantSampleBatch messages were recorded (decoded)."""
        if self.end_sample is None:
            for b in batches:
                if b.count and int(b.plant_state[-1]) in END_STATES:
                    self._end(b.first_sample_index + b.count - 1, int(b.plant_state[-1]))
                    return

    def batch_ends(self, ends: Iterable[tuple[int, int]]) -> None:
        """PlantSampleBatch messages were recorded, given by (last sample's index, its
        plant_state) each."""
        if self.end_sample is None:
            for index, state in ends:
                if state in END_STATES:
                    self._end(index, state)
                    return

    def statuses(self, messages: Sequence[bytes]) -> None:
        """TriggerStatus messages were recorded."""
        self._status_max = max(self._status_max, *map(header_u64, messages))

    def received(self) -> None:
        """Something was written (after the calls above)."""
        self._last_rx = self._now()
        self._dirty = True

    # -------------------------------------------------------------- decisions
    def complete(self, now: float) -> bool:
        """The end sample is in the bag, and its status (or the drain waits are over)."""
        return self.end_sample is not None and (
            self._status_max >= self.end_sample
            or now - self._last_rx > DRAIN_IDLE_S
            or now - self._end_since > DRAIN_MAX_S
        )

    def idle_fault(self, now: float, recorded: int) -> str | None:
        """The fault line once nothing came for ``idle_timeout`` s (confirmed) after
        ``recorded`` messages and before the end sample, else None."""
        limit = self.idle_timeout
        quiet = (
            self.end_sample is None and limit > 0 and recorded > 0 and now - self._last_rx > limit
        )
        if not self._idle.check(quiet, now):
            return None
        return (
            f"nothing received for idle_timeout = {limit:g} s after {recorded} message(s) "
            "(is psmeid_plant running?); closing the bag"
        )

    def flush_due(self, now: float) -> bool:
        """Whether to flush the open chunk now (then counted as flushed)."""
        if self._dirty and now - self._last_flush > FLUSH_INTERVAL_S:
            self._dirty = False
            self._last_flush = now
            return True
        return False
