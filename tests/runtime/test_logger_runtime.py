"""The logger's inbox and its end of recording without rclpy: when the bag is closed
(end sample and its status, the drain waits), the confirmed idle timeout, the chunk
flush."""

from __future__ import annotations

import threading

import numpy as np

from psmeid_ros.bag.cdr import pack_plant_batch, pack_plant_sample, pack_trigger_status
from psmeid_ros.bag.cdr import unpack_plant_batch as unpack
from psmeid_ros.interfaces.messages import PlantState
from psmeid_ros.runtime.ending import IDLE_CONFIRM_S as CONFIRM_S
from psmeid_ros.runtime.logger import (
    DRAIN_IDLE_S,
    DRAIN_MAX_S,
    FLUSH_INTERVAL_S,
    Inbox,
    RecordingEnd,
)

RUNNING, FINISHED, FAULT, EPISODE = (int(s) for s in PlantState)


class Clock:
    def __init__(self) -> None:
        self.t = 10.0

    def __call__(self) -> float:
        return self.t


def _sample(k: int, state: int = RUNNING) -> bytes:
    z = 0.0
    return pack_plant_sample(k * 10_000, k, z, z, z, z, z, z, z, False, z, state)


def _status(k: int) -> bytes:
    return pack_trigger_status(k * 10_000, k, 0, 0.0, 0, 0, 0, k)


def _batch(first: int, states: list[int]) -> bytes:
    n = len(states)
    return pack_plant_batch(
        first * 10_000,
        first,
        10_000,
        np.zeros((n, 7)),
        np.zeros(n),
        np.zeros(n, dtype=bool),
        np.array(states, dtype=np.uint8),
    )


def test_the_inbox_hands_over_everything_in_order_and_nothing_after_close() -> None:
    box = Inbox(["a", "b"])
    threads = [
        threading.Thread(target=lambda i=i: [box.put("a", bytes([i, j])) for j in range(100)])
        for i in range(4)
    ]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    box.put("b", b"x", None)
    got = box.take()
    assert len(got["a"]) == 400 and got["b"] == [(b"x", None)]
    for i in range(4):  # each publisher's messages in its order
        assert [d[1] for d, _ in got["a"] if d[0] == i] == list(range(100))
    assert box.take() == {"a": [], "b": []}
    box.put("a", b"y")
    box.close()
    box.put("a", b"z")
    assert box.take()["a"] == [(b"y", None)]


def test_the_bag_closes_once_the_end_sample_has_its_status() -> None:
    now = Clock()
    end = RecordingEnd(5.0, now)
    end.samples([_sample(0), _sample(1, EPISODE)])  # an episode start does not end
    end.received()
    assert end.end_sample is None and not end.complete(now.t)
    end.samples([_sample(2), _sample(3, FINISHED), _sample(4, FAULT)])
    end.received()
    assert (end.end_sample, end.end_state) == (3, FINISHED)  # the first end counts
    end.statuses([_status(2)])
    end.received()
    assert not end.complete(now.t)
    end.statuses([_status(3), _status(1)])
    assert end.complete(now.t)


def test_a_batch_ending_the_run_is_seen_at_its_last_sample() -> None:
    end = RecordingEnd(5.0, Clock())
    end.batches([unpack(_batch(0, [EPISODE, RUNNING])), unpack(_batch(2, [RUNNING, FAULT]))])
    assert (end.end_sample, end.end_state) == (3, FAULT)


def test_without_the_last_status_the_drain_waits_end_the_recording() -> None:
    now = Clock()
    end = RecordingEnd(5.0, now)
    end.samples([_sample(0, FINISHED)])
    end.received()
    assert not end.complete(now.t + DRAIN_IDLE_S - 0.01)
    assert end.complete(now.t + DRAIN_IDLE_S + 0.01)  # nothing since
    # messages still coming: at the latest DRAIN_MAX_S after the end sample
    t0 = now.t
    while now.t < t0 + DRAIN_MAX_S - 0.1:
        now.t += 0.1
        end.received()
        assert not end.complete(now.t)
    now.t = t0 + DRAIN_MAX_S + 0.01
    end.received()
    assert end.complete(now.t)


def test_nothing_for_idle_timeout_is_a_confirmed_fault() -> None:
    now = Clock()
    end = RecordingEnd(2.0, now)
    assert end.idle_fault(now.t + 100, 0) is None  # nothing recorded yet: no timeout
    end.received()
    t = now.t
    assert end.idle_fault(t + 2.1, 7) is None  # seen: to be confirmed
    assert end.idle_fault(t + 2.1 + CONFIRM_S + 1e-6, 7) == (
        "nothing received for idle_timeout = 2 s after 7 message(s) "
        "(is psmeid_plant running?); closing the bag"
    )
    end.idle_timeout = 0.0  # off
    assert end.idle_fault(t + 50, 7) is None
    end = RecordingEnd(2.0, now)
    end.samples([_sample(0, FINISHED)])
    end.received()
    end.idle_fault(now.t + 3, 1)
    assert end.idle_fault(now.t + 4, 1) is None  # after the end sample: the drain decides


def test_an_open_chunk_is_flushed_every_interval_while_messages_come() -> None:
    now = Clock()
    end = RecordingEnd(5.0, now)
    assert not end.flush_due(now.t + 2 * FLUSH_INTERVAL_S)  # nothing written
    end.received()
    t = now.t
    assert not end.flush_due(t + FLUSH_INTERVAL_S - 0.01)
    assert end.flush_due(t + FLUSH_INTERVAL_S + 0.01)
    assert not end.flush_due(t + 3 * FLUSH_INTERVAL_S)  # flushed: clean until the next
    now.t = t + 3 * FLUSH_INTERVAL_S
    end.received()
    assert end.flush_due(now.t)  # written again, an interval after the last flush
