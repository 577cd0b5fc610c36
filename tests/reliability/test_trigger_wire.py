"""Samples lost, duplicated or reordered on the wire into live trigger nodes.

Twenty-three trigger nodes (the real ``TriggerNode``: 13 hand-written streams and 10
seeded random ones) run in the test process on one rclpy context, each on its own
remapped topics; a test publisher sends each one a crafted ``PlantSample`` stream (packed
CDR, as the plant sends it) with samples dropped, repeated, swapped, re-sent with another
value, or NaN, and a subscriber keeps every status and release the trigger publishes.
The slam starts at sample ONSET (wave force 40 N, noise of 0.3 N before it); the trigger
detects after ``debounce`` = 2 samples above 2 N and releases ``delay_samples`` = 5 later.

For every stream: the trigger releases at most once, never before ONSET + debounce - 1 +
delay (on time, or at the first sample received after it when the due one is lost),
answers every message it receives with one status, and its statuses and release
are exactly those of the pure ``TriggerCore`` fed the same messages — in particular the
FAULT bits documented in ``psmeid_ros/trigger/core.py`` (MISSING for a gap over
``max_gap``, CLOCK_BACKWARDS for an index going back or repeated with another value, NAN;
an exact duplicate is ignored; no release after a fault). Hand-written cases also state
their expected outcome explicitly. Statuses and releases are decoded with rosbags.
"""

from __future__ import annotations

import math
import random
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import pytest

from psmeid_ros.bag.cdr import pack_plant_sample
from psmeid_ros.bag.types import suite_typestore
from psmeid_ros.interfaces.topics import RELEASE, SAMPLE, STATUS
from psmeid_ros.trigger.core import (
    ACTION_RELEASE,
    FAULT_CLOCK_BACKWARDS,
    FAULT_MISSING,
    FAULT_NAN,
    STATE_FAULT,
    STATE_RELEASED,
    TriggerCore,
    TriggerParams,
)
from tests.ros.conftest import PARAMS

N = 40
ONSET = 12
DEBOUNCE, DELAY, MAX_GAP, THRESHOLD = 2, 5, 2, 2.0
EARLIEST = ONSET + DEBOUNCE - 1 + DELAY  # 18: the first sample a release may answer
PERIOD_NS = 10_000
RANDOM_STREAMS = 10
SEED = 11

Msg = tuple[int, float]  # (sample index, wave force)


def _force(k: int) -> float:
    return 40.0 if k >= ONSET else 0.3 * math.sin(1.7 * k)


def _clean() -> list[Msg]:
    return [(k, _force(k)) for k in range(N)]


def _without(*ks: int) -> list[Msg]:
    return [m for m in _clean() if m[0] not in ks]


def _swap(a: int) -> list[Msg]:
    s = _clean()
    s[a], s[a + 1] = s[a + 1], s[a]
    return s


def _insert_after(k: int, msg: Msg) -> list[Msg]:
    s = _clean()
    s.insert(k + 1, msg)
    return s


def _replace(k: int, x: float) -> list[Msg]:
    return [(i, x if i == k else f) for i, f in _clean()]


def _random_stream(rng: random.Random) -> list[Msg]:
    out: list[Msg] = []
    for m in _clean()[:-1]:
        r = rng.random()
        if r < 0.06:
            continue  # lost
        out.append(m)
        if r > 0.9:
            out.append(m)  # duplicated
    for i in range(len(out) - 1):
        if rng.random() < 0.03:
            out[i], out[i + 1] = out[i + 1], out[i]  # reordered
    return [*out, _clean()[-1]]


#: name -> (stream, expected release sample or None, fault bits expected at the end)
CASES: dict[str, tuple[list[Msg], int | None, int]] = {
    "clean": (_clean(), EARLIEST, 0),
    "every-sample-twice": ([m for m in _clean() for _ in (0, 1)], EARLIEST, 0),
    "lost-within-max_gap": (_without(5, 6, 15, 16), EARLIEST, 0),
    "lost-release-sample": (_without(EARLIEST, EARLIEST + 1), EARLIEST + 2, 0),
    "lost-first-slam-sample": (_without(ONSET), EARLIEST + 1, 0),
    "gap-over-max_gap-before-slam": (_without(3, 4, 5), None, FAULT_MISSING),
    "gap-over-max_gap-after-release": (_without(25, 26, 27), EARLIEST, FAULT_MISSING),
    "swapped-before-slam": (_swap(8), None, FAULT_CLOCK_BACKWARDS),
    "swapped-during-delay": (_swap(ONSET + 2), None, FAULT_CLOCK_BACKWARDS),
    "swapped-after-release": (_swap(30), EARLIEST, FAULT_CLOCK_BACKWARDS),
    "resent-with-other-value": (_insert_after(7, (7, 5.0)), None, FAULT_CLOCK_BACKWARDS),
    "nan-before-slam": (_replace(9, math.nan), None, FAULT_NAN),
    "spikes-shorter-than-debounce": (
        [(k, 40.0 if k in (3, 7, 20) else 0.3 * math.sin(1.7 * k)) for k in range(N)],
        None,
        0,
    ),
}
_rng = random.Random(SEED)
for _i in range(RANDOM_STREAMS):
    CASES[f"random-{_i}"] = (_random_stream(_rng), -1, -1)  # -1: judged by the oracle only


@dataclass
class Channel:
    """One trigger under test and what came back from it."""

    name: str
    stream: list[Msg]
    node: Any = None
    pub: Any = None
    status: list[bytes] = field(default_factory=list)
    release: list[bytes] = field(default_factory=list)


def _params() -> TriggerParams:
    return TriggerParams(
        threshold=THRESHOLD, debounce=DEBOUNCE, delay_samples=DELAY, max_gap=MAX_GAP
    )


def _v(x: float) -> float | str:
    """A detector value comparable with ==, NaN included."""
    return "nan" if math.isnan(x) else x


def _oracle(stream: list[Msg]) -> tuple[list[tuple[Any, ...]], list[int]]:
    """(status fields per message, release samples) of the pure core on ``stream``."""
    core = TriggerCore(_params())
    status, releases = [], []
    for k, x in stream:
        if core.step(k, x) == ACTION_RELEASE:
            releases.append(k)
        status.append(
            (k, core.state, _v(core.value), core.count, core.delay_remaining, core.faults)
        )
    return status, releases


@pytest.fixture
def wired(
    ros_env: dict[str, str], monkeypatch: pytest.MonkeyPatch
) -> Iterator[tuple[Any, list[Channel]]]:
    """(the injector node, one channel per case), on one context."""
    import rclpy
    from psmeid_msgs.msg import PlantSample, ReleaseCommand, TriggerStatus
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions

    from psmeid_ros.ros.qos import publisher_qos, recorder_qos
    from psmeid_ros.ros.trigger_node import TriggerNode

    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "OFF")  # one process, one domain
    ctx = Context()
    rclpy.init(context=ctx, signal_handler_options=SignalHandlerOptions.NO)
    out = {name: Channel(name, stream) for name, (stream, _, _) in CASES.items()}
    injector = rclpy.create_node("wire_injector", context=ctx)
    nodes: list[Any] = [injector]
    try:
        for i, ch in enumerate(out.values()):
            ns = f"/wire{i}"
            injector.create_subscription(
                TriggerStatus, f"{ns}/status", ch.status.append, recorder_qos(STATUS), raw=True
            )
            injector.create_subscription(
                ReleaseCommand, f"{ns}/release", ch.release.append, recorder_qos(RELEASE), raw=True
            )
            ch.pub = injector.create_publisher(PlantSample, f"{ns}/sample", publisher_qos(SAMPLE))
            ch.node = TriggerNode(
                context=ctx,
                cli_args=[
                    "--ros-args",
                    "--params-file",
                    str(PARAMS),
                    *("-p", f"threshold:={THRESHOLD}", "-p", f"debounce:={DEBOUNCE}"),
                    *("-p", f"delay_samples:={DELAY}", "-p", f"max_gap:={MAX_GAP}"),
                    *("-p", "wait_for_peers:=1"),  # the injector is the only subscriber
                    # the command when due (as the oracle): sent at the detection it could
                    # not be taken back by a later fault (test_batches covers at_detection)
                    *("-p", "send_release:=when_due"),
                    *("-r", f"{SAMPLE.name}:={ns}/sample"),
                    *("-r", f"{STATUS.name}:={ns}/status"),
                    *("-r", f"{RELEASE.name}:={ns}/release"),
                    *("-r", f"__node:=wire_trigger_{i}"),
                ],
            )
            nodes.append(ch.node)
        yield injector, list(out.values())
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.shutdown(context=ctx)


def _spin_until(ex: Any, pred: Any, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        ex.spin_once(timeout_sec=0.01)


def test_trigger_under_lost_duplicated_reordered_samples(
    wired: tuple[Any, list[Channel]],
) -> None:
    from rclpy.executors import SingleThreadedExecutor

    injector, chans = wired
    ts = suite_typestore()
    ex = SingleThreadedExecutor(context=injector.context)
    for node in (injector, *(c.node for c in chans)):
        ex.add_node(node)
    try:
        # every trigger subscribes to its samples once its answers have a reader
        _spin_until(
            ex,
            lambda: all(c.pub.get_subscription_count() >= 1 for c in chans),
            30,
            "the triggers' sample subscriptions",
        )
        for c in chans:
            last = len(c.stream) - 1
            for i, (k, x) in enumerate(c.stream):
                state = 1 if i == last else 0  # FINISHED on the last message: the run ends
                zero = 0.0
                c.pub.publish(
                    pack_plant_sample(
                        k * PERIOD_NS, k, zero, zero, zero, x, zero, zero, zero, False, zero, state
                    )
                )
                ex.spin_once(timeout_sec=0)
        _spin_until(
            ex,
            lambda: all(c.node.done and len(c.status) >= len(c.stream) for c in chans),
            60,
            "every status and every trigger's end",
        )
    finally:
        ex.shutdown(timeout_sec=1.0)
    tried = 0
    outcomes: dict[str, int] = {}
    for c in chans:
        _, want_release, want_faults = CASES[c.name]
        status: list[Any] = [
            ts.deserialize_cdr(d, "psmeid_msgs/msg/TriggerStatus") for d in c.status
        ]
        releases: list[Any] = [
            ts.deserialize_cdr(d, "psmeid_msgs/msg/ReleaseCommand") for d in c.release
        ]
        oracle_status, oracle_releases = _oracle(c.stream)
        got_status = [
            (
                int(s.sample_index),
                int(s.state),
                _v(float(s.detector_value)),
                int(s.debounce_count),
                int(s.delay_remaining),
                int(s.faults),
            )
            for s in status
        ]
        # one status per message received, each the pure core's answer to it
        assert got_status == oracle_status, c.name
        got = [int(r.answers_sample) for r in releases]
        assert got == oracle_releases, c.name
        assert len(got) <= 1, f"{c.name}: released {len(got)} times"
        for r in releases:
            assert r.answers_sample >= EARLIEST, f"{c.name}: released before the slam"
            # on time, or (its due sample lost) at the first sample received after it
            due = r.detection_sample + DELAY
            received = {k for k, _ in c.stream}
            assert r.answers_sample == min(k for k in received if k >= due), c.name
            assert r.header.stamp.nanosec == r.answers_sample * PERIOD_NS
        final = got_status[-1]
        if want_release != -1:  # hand-written cases: the documented outcome
            assert got == ([] if want_release is None else [want_release]), c.name
            assert final[5] == want_faults, c.name
            if want_faults:
                assert final[1] == STATE_FAULT
            elif want_release is not None:
                assert final[1] == STATE_RELEASED
        # a fault before the release means no release at all
        states = [st[1] for st in got_status]
        if got and STATE_FAULT in states:
            assert states.index(STATE_FAULT) > states.index(STATE_RELEASED), c.name
        tried += 1
        kind = ("released" if got else "no release") + (", FAULT" if final[5] else "")
        outcomes[kind] = outcomes.get(kind, 0) + 1
    print(f"\nwire perturbations: {tried} streams into live trigger nodes: {outcomes}")
