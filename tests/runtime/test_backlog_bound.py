"""The logger's backlog in a paced one-process run, without rclpy: a fake logger whose
inbox grows by one with every message the plant sends and is emptied only at its polls
(a slow logger: one poll every 20 message periods), against ``backlog_max`` = 4.

Causal pacing stalls while more than ``backlog_max`` messages wait, until half of that is
left: every sample still goes out, the inbox never holds more than one message past the
bound, and the waits are counted as stalls (``backlog_stalls`` of them) that lower the
achieved real-time factor. Free pacing never waits: the run ends with a fault naming the
backlog and a FAULT sample, instead of letting the inbox grow."""

from __future__ import annotations

import dataclasses

import pytest

from psmeid_ros.interfaces.messages import PlantState, TriggerState
from psmeid_ros.params.nodes import PlantSettings
from psmeid_ros.runtime.ending import EXIT_FAULT, EXIT_OK
from psmeid_ros.runtime.plant import PlantRuntime

from .conftest import PERIOD_NS, FakeStepper, NoSensor, Sent, Wire, physics
from .test_causal_pacing import TriggerClock

WPS = PERIOD_NS * 1e-9  # wall s per sample at real_time_factor 1
BATCH = 10
BOUND = 4
POLL = 20 * BATCH * WPS  # the slow logger's poll period, s (wall)


@dataclasses.dataclass
class SlowLogger:
    """An inbox that only its polls empty; ``most`` is the longest it ever was."""

    pending: int = 0
    most: int = 0
    polls: int = 0

    def put(self) -> None:
        self.pending += 1
        self.most = max(self.most, self.pending)

    def poll(self) -> None:
        self.pending = 0
        self.polls += 1


def _run(pacing: str, n: int = 400) -> tuple[PlantRuntime, Wire, SlowLogger]:
    clock = TriggerClock()
    wire = Wire(clock, False)
    logger = SlowLogger()
    settings = dataclasses.replace(
        PlantSettings(), mode="paced", pacing=pacing, real_time_factor=1.0, backlog_max=BOUND
    )
    ports = dataclasses.replace(wire.ports(), backlog=lambda: logger.pending)
    rt = PlantRuntime(
        settings, physics(n), FakeStepper(clock), NoSensor(), ports, batch=BATCH, clock=clock
    )

    def answer(sent: Sent) -> None:  # the trigger: at once, never closing the gate
        logger.put()
        k = sent.samples[-1][0]
        clock.at(sent.at, lambda: rt.on_status(k, int(TriggerState.ARMED), k + 10 * BATCH))

    wire.on_samples = answer

    def poll() -> None:  # every POLL s while the run goes (a bounded number of them)
        logger.poll()
        if not rt.finishing and logger.polls < 10_000:
            clock.at(clock.t + POLL, poll)

    clock.tick = rt.tick
    assert rt.start() is True
    logger.put()  # sample 0's message
    clock.at(POLL, poll)
    rt.run_paced()
    return rt, wire, logger


def test_causal_pacing_waits_for_a_slow_logger_and_counts_the_waits() -> None:
    rt, wire, logger = _run("causal")
    assert rt.exit_code == EXIT_OK and rt.fault is None
    assert wire.indices() == list(range(401))  # every sample went out
    assert logger.most <= BOUND + 1  # checked before each message: at most one past it
    assert logger.polls >= 2
    # 40 messages, 5 to a poll at most (pending 0 -> 5): the plant waited at every poll
    assert rt.backlog_stalls >= 40 // (BOUND + 1) - 1
    assert rt.stalls == rt.backlog_stalls and rt.stall_s > 0
    assert rt.result()["backlog_stalls"] == rt.backlog_stalls
    # 400 samples in 4 ms of sim time took at least a poll period per 5 messages
    assert rt.achieved_real_time_factor is not None
    assert rt.achieved_real_time_factor < 0.5


def test_free_pacing_ends_the_run_with_a_fault_rather_than_grow_the_backlog() -> None:
    rt, wire, logger = _run("free")
    assert rt.exit_code == EXIT_FAULT
    assert rt.fault is not None and rt.fault.startswith("logger backlog: 5 messages wait")
    assert f"more than backlog_max = {BOUND}" in rt.fault
    assert "free pacing never waits for it" in rt.fault
    assert wire.lines["fault"] == [rt.fault]
    rows = wire.rows()
    assert rows[-1][3] == int(PlantState.FAULT)  # the run's last sample says so
    assert [r[0] for r in rows] == list(range(len(rows)))  # in order, none lost
    assert len(rows) < 401
    assert logger.most <= BOUND + 2  # the FAULT sample's message on top, no more
    assert rt.result()["backlog_stalls"] is None


@pytest.mark.parametrize("pacing", ["causal", "free"])
def test_a_logger_that_keeps_up_is_never_waited_for(pacing: str) -> None:
    clock = TriggerClock()
    wire = Wire(clock, False)
    settings = dataclasses.replace(
        PlantSettings(), mode="paced", pacing=pacing, real_time_factor=1.0, backlog_max=1
    )
    ports = dataclasses.replace(wire.ports(), backlog=lambda: 1)  # one waits, always
    rt = PlantRuntime(
        settings, physics(100), FakeStepper(clock), NoSensor(), ports, batch=BATCH, clock=clock
    )
    wire.on_samples = lambda s: clock.at(
        s.at, lambda: rt.on_status(s.samples[-1][0], int(TriggerState.ARMED), 10**6)
    )
    assert rt.start() is True
    rt.run_paced()
    assert rt.fault is None and wire.indices() == list(range(101))
    assert rt.stalls == 0
    assert rt.backlog_stalls == 0
