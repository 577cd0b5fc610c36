"""The plant's run without rclpy: a fake clock, a stepper with known outputs, and ports
that record every message. Deadlines, misses, the achieved real-time factor, compute and
publish times of the paced scheduler; the lockstep gate, slices and the release; the
start-up handshake; episodes; faults, the end of the run and the report."""

from __future__ import annotations

import dataclasses
from typing import Any

import pytest

from psmeid_ros.bag.cdr import PlantBatch
from psmeid_ros.interfaces.messages import NEVER, PlantState, TriggerState
from psmeid_ros.runtime.ending import ACK_WAIT_S, EXIT_FAULT, EXIT_OK
from psmeid_ros.runtime.ending import STATUS_CONFIRM_S as CONFIRM_S
from psmeid_ros.runtime.paced import START_SETTLE_S
from psmeid_ros.runtime.startup import CLOCK0_ACK_S

from .conftest import PERIOD_NS, STEPS

WPS = PERIOD_NS * 1e-9  # wall s per sample at real_time_factor 1
RUNNING, FINISHED, FAULT, EPISODE = (int(s) for s in PlantState)


def _paced(make_rig: Any, n: int = 100, batch: int = 10, **kw: Any) -> Any:
    kw.setdefault("real_time_factor", 1.0)
    kw.setdefault("pacing", "free")  # no trigger here: causal pacing is tested apart
    return make_rig(n, batch=batch, mode="paced", **kw)


def _run_paced(rig: Any) -> float:
    """Start and run the paced loop to its end; returns t0 (wall time of sample 0's clock
    start, as the scheduler set it)."""
    assert rig.runtime.start() is True
    t_before = rig.clock.now()
    rig.runtime.run_paced()
    return t_before + START_SETTLE_S


# ------------------------------------------------------------------- paced
def test_paced_messages_go_out_at_absolute_deadlines(make_rig: Any) -> None:
    rig = _paced(make_rig)
    t0 = _run_paced(rig)
    rt, msgs = rig.runtime, rig.wire.messages()
    assert [len(m.samples) for m in msgs] == [1] + [10] * 10
    assert rig.wire.indices() == list(range(101))
    for m in msgs[1:]:  # each at t0 + (its last sample's index) * wall per sample
        assert m.at == pytest.approx(t0 + m.samples[-1][0] * WPS, abs=1e-9)
    assert [r[3] for r in rig.wire.rows()] == [RUNNING] * 100 + [FINISHED]
    assert rt.deadline_misses == 0
    assert max(abs(x) for x in rt.publish_lateness_s) < 1e-9
    assert rt.achieved_real_time_factor == pytest.approx(1.0, rel=1e-6)
    assert rt.run_wall_time_s == pytest.approx(100 * WPS, rel=1e-6)
    assert rt.finishing and not rt.running and rt.exit_code == EXIT_OK
    # stamps are sim time; /clock at every 10th sample and with the first and last message
    assert all(stamp == k * PERIOD_NS for k, stamp, _, _ in rig.wire.rows())
    assert rig.wire.clocks() == [k * PERIOD_NS for k in range(0, 101, 10)]


def test_a_late_message_is_a_miss_and_the_next_deadlines_do_not_move(make_rig: Any) -> None:
    rig = _paced(make_rig)
    batch_wall = 10 * WPS

    def slow(sent: Any) -> None:
        if sent.samples[-1][0] == 30:
            rig.clock.advance(1.5 * batch_wall)  # this publish takes 1.5 message periods

    rig.wire.on_samples = slow
    t0 = _run_paced(rig)
    rt = rig.runtime
    at = {m.samples[-1][0]: m.at for m in rig.wire.messages()}
    assert rt.deadline_misses == 1
    # the next one is late by half a period (no miss), then back on the old deadlines
    assert rt.publish_lateness_s[2] == pytest.approx(1.5 * batch_wall, abs=1e-9)
    assert rt.publish_lateness_s[3] == pytest.approx(0.5 * batch_wall, abs=1e-9)
    assert at[40] == pytest.approx(t0 + 45 * WPS, abs=1e-9)
    for k in range(50, 101, 10):
        assert at[k] == pytest.approx(t0 + k * WPS, abs=1e-9)
    assert rt.achieved_real_time_factor == pytest.approx(1.0, rel=1e-6)


def test_a_loop_that_falls_behind_reports_a_lower_real_time_factor(make_rig: Any) -> None:
    # each message takes two message periods to integrate: every one is a miss
    rig = _paced(make_rig, cost=20 * WPS)
    _run_paced(rig)
    rt = rig.runtime
    assert rt.deadline_misses == 10  # the first too: started 5 samples ahead, 15 late
    # 100 samples in 5 + 10 * 20 samples' wall time
    assert rt.achieved_real_time_factor == pytest.approx(100 / 205, rel=1e-6)
    assert rt.compute_s == pytest.approx([20 * WPS] * 10, abs=1e-12)


def test_compute_and_publish_times_are_measured(make_rig: Any) -> None:
    rig = _paced(make_rig, cost=3 * WPS)
    rig.wire.on_samples = lambda sent: rig.clock.advance(2 * WPS)
    t0 = _run_paced(rig)
    rt = rig.runtime
    assert rt.compute_s == pytest.approx([3 * WPS] * 10, abs=1e-12)
    assert rt.publish_s == pytest.approx([2 * WPS] * 10, abs=1e-12)
    # integrated ahead of the deadline, published at it (the publish ends 2 samples later)
    assert rt.deadline_misses == 0
    assert rt.publish_lateness_s == pytest.approx([2 * WPS] * 10, abs=1e-12)
    rep = rt.result()
    assert rep["publish_lateness_us"]["p50"] == pytest.approx(20.0, abs=1e-3)
    assert rep["pacing_us_per_message"]["compute_mean"] == pytest.approx(30.0, abs=1e-3)
    assert rep["pacing_us_per_message"]["publish_mean"] == pytest.approx(20.0, abs=1e-3)
    assert rep["achieved_real_time_factor"] == pytest.approx(100 / 102, rel=1e-6)
    assert rep["run_wall_time_s"] == pytest.approx(102 * WPS, rel=1e-6)
    assert rig.wire.messages()[-1].at == pytest.approx(t0 + 100 * WPS, abs=1e-9)


def test_a_new_real_time_factor_paces_from_the_current_sample_on(make_rig: Any) -> None:
    rig = _paced(make_rig)
    rt = rig.runtime
    seen: dict[int, float] = {}

    def retime(sent: Any) -> None:
        seen[sent.samples[-1][0]] = sent.at
        if sent.samples[-1][0] == 50:
            rt.update_settings(dataclasses.replace(rt.settings, real_time_factor=0.5), retime=True)

    rig.wire.on_samples = retime
    _run_paced(rig)
    for k in range(60, 101, 10):  # twice the wall time per sample after sample 50
        assert seen[k] == pytest.approx(seen[50] + (k - 50) * 2 * WPS, abs=1e-9)
    assert seen[50] - seen[40] == pytest.approx(10 * WPS, abs=1e-9)
    assert rt.result()["real_time_factor"] == 0.5


def test_on_the_bus_a_batch_goes_out_with_its_decoded_form(make_rig: Any) -> None:
    rig = _paced(make_rig, n=20, batch=5, bus=True)
    _run_paced(rig)
    decoded = [m.decoded for m in rig.wire.messages()]
    assert all(isinstance(d, PlantBatch) for d in decoded)
    rig = _paced(make_rig, n=20, batch=5)
    _run_paced(rig)
    assert all(m.decoded is None for m in rig.wire.messages())


def test_a_failing_pacing_loop_ends_the_run_with_a_fault(make_rig: Any) -> None:
    rig = _paced(make_rig)
    rig.stepper.fail_at = 30
    _run_paced(rig)
    rt = rig.runtime
    assert rt.fault == "paced loop: RuntimeError: integrator blew up"
    assert rig.wire.lines["fault"] == [rt.fault]
    assert rt.exit_code == EXIT_FAULT and rt.finishing
    assert rig.wire.indices() == list(range(31))  # no FAULT sample: the stepper failed


def test_stop_ends_the_loop_and_the_node_may_go_at_once(make_rig: Any) -> None:
    rig = _paced(make_rig, n=10_000)
    rt = rig.runtime
    rig.wire.on_samples = lambda sent: rt.stop() if sent.samples[-1][0] == 20 else None
    _run_paced(rig)
    assert rig.wire.indices() == list(range(21))
    assert not rt.done and rt.tick(rig.clock.now()) and rt.done


# -------------------------------------------------------------- start-up
def test_lockstep_clock0_waits_for_the_readers_acknowledgement(make_rig: Any) -> None:
    rig = make_rig(10, defer_clock0=True)
    rig.wire.acked = lambda: rig.wire.ack_polls >= 3
    t = rig.clock.now()
    assert rig.runtime.start() is False  # lockstep: no pacing thread
    kinds = [(s.kind, s.at) for s in rig.wire.sent]
    assert kinds == [("samples", t), ("clock", pytest.approx(t + 2 * 0.002))]
    assert rig.wire.clocks() == [0]


def test_lockstep_clock0_goes_out_unacknowledged_after_the_wait(make_rig: Any) -> None:
    rig = make_rig(10, defer_clock0=True)
    rig.wire.acked = lambda: False
    t = rig.clock.now()
    rig.runtime.start()
    clock = [s for s in rig.wire.sent if s.kind == "clock"]
    assert len(clock) == 1 and t + CLOCK0_ACK_S <= clock[0].at <= t + CLOCK0_ACK_S + 0.003
    # the run's wall time counts from sample 0's clock
    rig.clock.advance(1.0)
    rig.runtime.finish()
    assert rig.runtime.run_wall_time_s == pytest.approx(1.0)


def test_without_the_handshake_clock0_goes_with_sample_0(make_rig: Any) -> None:
    rig = make_rig(10)
    rig.runtime.start()
    assert [s.kind for s in rig.wire.sent] == ["samples", "clock"]
    assert rig.wire.ack_polls == 0


def test_paced_clock0_waits_for_the_acknowledgement_before_the_clock_starts(
    make_rig: Any,
) -> None:
    rig = _paced(make_rig, n=20, defer_clock0=True)
    rig.wire.acked = lambda: rig.wire.ack_polls >= 5
    t = rig.clock.now()
    assert rig.runtime.start() is True
    assert [s.kind for s in rig.wire.sent] == ["samples"]  # sample 0 without its clock
    rig.runtime.run_paced()
    sent = rig.wire.sent
    assert [s.kind for s in sent[:3]] == ["samples", "clock", "samples"]
    assert sent[1].stamp == 0 and sent[1].at == pytest.approx(t + 4 * 0.002)
    # then the settle, then the first deadline
    assert sent[2].at == pytest.approx(sent[1].at + START_SETTLE_S + 10 * WPS, abs=1e-9)


def test_a_run_of_one_sample_is_finished_at_once(make_rig: Any) -> None:
    rig = make_rig(0, defer_clock0=True)
    assert rig.runtime.start() is False
    assert rig.wire.rows()[0][3] == FINISHED and rig.wire.clocks() == [0]


def test_peers_time_out_after_peer_timeout(make_rig: Any) -> None:
    rig = make_rig(10, peer_timeout=3.0)
    assert not rig.runtime.peers_timed_out() and not rig.runtime.started
    rig.clock.advance(3.01)
    assert rig.runtime.peers_timed_out()


# --------------------------------------------------------------- lockstep
def test_lockstep_goes_as_far_as_the_statuses_allow_and_applies_the_release(
    make_rig: Any,
) -> None:
    rig = make_rig(10)
    rt, wire = rig.runtime, rig.wire
    rt.start()
    assert wire.indices() == [0]
    rt.on_status(0, TriggerState.ARMED, 3)  # no release can answer samples <= 3
    assert wire.indices() == list(range(5)) and rt.k == 4
    rt.on_status(4, TriggerState.DETECTED, 7)
    assert rt.k == 8
    rt.on_status(8, TriggerState.RELEASED, NEVER)  # released: the command first
    assert rt.k == 8
    rig.clock.advance(0.5)
    rt.on_release(9, 5, 8 * PERIOD_NS)
    assert rig.stepper.release_step == 9 * STEPS
    assert rt.k == 10 and not rt.finishing  # the last sample waits for its answer
    assert [r[2] for r in wire.rows()] == [False] * 10 + [True]  # opened leaving 9
    assert wire.rows()[-1][3] == FINISHED
    assert wire.lines["note"] == [
        "release command for sample 9 (detected at 5, sent at sample 8) arrived at sample "
        "8: slack 1 sample(s); applied leaving sample 9, 0 sample(s) late"
    ]
    rt.on_status(10, TriggerState.RELEASED, NEVER)
    assert rt.finishing
    rep = rt.result()
    expect = {
        "samples_published": 11,
        "messages_published": 11,
        "samples_per_message": 1,
        "release_answers_sample": 9,
        "release_detection_sample": 5,
        "release_sent_sample": 8,
        "release_applied_sample": 9,
        "release_arrival_sample": 8,
        "command_slack_samples": 1,
        "actuation": "at_due",
        "fault": None,
        "mode": "lockstep",
        "max_lead": 4,
        "real_time_factor": None,
        "deadline_misses": None,
        "publish_lateness_us": None,
        "pacing_us_per_message": None,
        "realtime": ["cpu affinity: not set"],
    }
    assert {k: rep[k] for k in expect} == expect
    assert rep["run_wall_time_s"] == pytest.approx(0.5)
    assert rep["achieved_real_time_factor"] == pytest.approx(10 * WPS / 0.5)
    assert rep["episodes"] == [
        {
            "episode": 0,
            "first_sample": 0,
            "detection_sample": 5,
            "due_sample": 9,
            "arrival_sample": 8,
            "applied_sample": 9,
            "command_slack_samples": 1,
            "late_samples": 0,
        }
    ]
    assert rt.status_received == 4


def test_a_late_command_is_applied_on_arrival_and_without_a_switch_not_at_all(
    make_rig: Any,
) -> None:
    rig = make_rig(10, damper="passive")
    rt = rig.runtime
    rt.start()
    rt.on_status(0, TriggerState.ARMED, 6)
    rt.on_release(3, 1, 1 * PERIOD_NS)  # due at 3, the plant is at 7 already
    assert rt.release_applied_sample is None  # waits for the trigger's word on sample 1
    rt.on_status(1, TriggerState.DETECTED, 2)
    assert rt.release_applied_sample == 7 and rig.stepper.release_step is None
    assert rig.wire.lines["note"][0].endswith(
        "applied leaving sample 7, 4 sample(s) late (damper passive: no switch)"
    )
    assert not any(r[2] for r in rig.wire.rows())
    rt.on_release(3, 1, 1 * PERIOD_NS)  # a second command: foreign, a fault
    assert rt.fault is not None and "second release command" in rt.fault


def test_a_release_the_trigger_never_decided_fails_the_run_unapplied(make_rig: Any) -> None:
    rig = make_rig(20)
    rt, wire = rig.runtime, rig.wire
    rt.start()
    rt.on_status(0, TriggerState.ARMED, 3)
    rt.on_status(4, TriggerState.ARMED, 8)  # the trigger is ARMED at sample 4
    assert rt.k == 9
    rt.on_release(9, 2, 4 * PERIOD_NS)  # "detected at 2": the status for 4 says ARMED
    assert rig.stepper.release_step is None and rt.release is None
    assert rt.fault == (
        "foreign traffic: a release command (detected at sample 2, due 9) that this run's "
        "trigger never decided: its status for sample 4 says ARMED; not applied; another "
        "run or publisher on this ROS_DOMAIN_ID? (psmeid run --domain-id auto)"
    )
    assert rt.exit_code == EXIT_FAULT and wire.lines["fault"] == [rt.fault]
    assert not any(r[2] for r in wire.rows())  # the switch never opened
    assert wire.rows()[-1][3] == FAULT and rt.result()["foreign_releases"] == 1


def test_a_release_ahead_of_the_statuses_waits_for_the_trigger_s_word(make_rig: Any) -> None:
    # refuted: the next status, for a sample at or after the detection, says ARMED
    rig = make_rig(20)
    rt = rig.runtime
    rt.start()
    rt.on_status(0, TriggerState.ARMED, 6)
    assert rt.k == 7
    rt.on_release(9, 5, 5 * PERIOD_NS)
    assert rt.pending_release is not None and rt.fault is None and rt.k == 7
    rt.on_status(3, TriggerState.ARMED, 8)  # before the detection: no verdict yet
    assert rt.pending_release is not None and rt.fault is None and rt.k == 9
    rt.on_status(6, TriggerState.ARMED, 10)
    assert rt.fault is not None and "never decided" in rt.fault
    assert rig.stepper.release_step is None and rt.release is None
    # confirmed: the status for the detection sample is past ARMED; applied on time
    rig = make_rig(20)
    rt = rig.runtime
    rt.start()
    rt.on_status(0, TriggerState.ARMED, 6)
    rt.on_release(9, 5, 5 * PERIOD_NS)
    assert rt.release is None and rt.k == 7  # gated as if absent: not past free_until
    rt.on_status(5, TriggerState.DETECTED, 8)
    assert rt.fault is None and rt.release_applied_sample == 9
    assert rig.stepper.release_step == 9 * STEPS and rt.k == 20  # the command is here
    assert [r[2] for r in rig.wire.rows()] == [False] * 10 + [True] * 11  # opened leaving 9


def test_a_foreign_command_then_the_trigger_s_own_is_a_fault(make_rig: Any) -> None:
    rig = make_rig(20)
    rt = rig.runtime
    rt.start()
    rt.on_status(0, TriggerState.ARMED, 6)
    rt.on_release(9, 5, 5 * PERIOD_NS)  # not judged yet
    rt.on_release(10, 6, 6 * PERIOD_NS)  # a second one while the first waits
    assert rt.fault is not None and "second release command" in rt.fault
    assert rig.stepper.release_step is None


def test_protocol_release_verdict() -> None:
    from psmeid_ros.model.protocol import PlantProtocol

    p = PlantProtocol(100)
    p.start(0.0)
    assert p.release_verdict(0) is None  # no status yet
    assert p.release_verdict(-1) is False  # before sample 0: never a detection
    p.advanced(20)
    p.on_status(10, int(TriggerState.ARMED), 12, 0.0)
    assert [p.release_verdict(d) for d in (9, 10, 11)] == [False, False, None]
    p.on_status(14, int(TriggerState.DETECTED), 17, 0.0)
    assert [p.release_verdict(d) for d in (10, 11, 14, 15)] == [False, True, True, None]
    p.reset()  # a new episode: nothing known
    assert p.release_verdict(11) is None and p.armed_until == -1


def test_lockstep_on_the_bus_runs_in_slices(make_rig: Any) -> None:
    rig = make_rig(10, bus=True, cost=0.011)
    rt = rig.runtime
    rt.start()
    rt.on_status(0, TriggerState.ARMED, NEVER - 1)
    assert rt.k == 2 and rig.wire.slices == 1  # 0.022 s > one slice of 0.02 s
    rt.advance_slice()
    assert rt.k == 4 and rig.wire.slices == 2
    rig = make_rig(10, cost=0.011)  # between processes: no slices
    rig.runtime.start()
    rig.runtime.on_status(0, TriggerState.ARMED, NEVER - 1)
    assert rig.runtime.k == 10 and rig.wire.slices == 0


def test_a_silent_trigger_ends_the_run_with_a_fault_sample(make_rig: Any) -> None:
    rig = make_rig(10, status_timeout=2.0)
    rt = rig.runtime
    t = rig.clock.now()
    rt.start()
    assert rt.tick(t + 2.01) is False and rt.fault is None  # seen once: to be confirmed
    rig.clock.t = t + 2.01 + CONFIRM_S + 1e-6
    assert rt.tick(rig.clock.now()) is False
    assert rt.fault == (
        "lockstep: no trigger status for sample 0 within status_timeout = 2 s "
        "(is psmeid_trigger running?)"
    )
    assert rt.exit_code == EXIT_FAULT and rig.wire.lines["fault"] == [rt.fault]
    assert rig.wire.indices() == [0, 1] and rig.wire.rows()[-1][3] == FAULT
    assert rt.finishing and rt.result()["fault"] == rt.fault


def test_a_silent_trigger_s_fault_names_the_readers(make_rig: Any) -> None:
    rig = make_rig(10, status_timeout=2.0)
    rt = rig.runtime
    rt._ports = dataclasses.replace(rt._ports, readers=lambda: "; readers of /s: /logger, /x")
    t = rig.clock.now()
    rt.start()
    rt.tick(t + 2.01)
    rt.tick(t + 2.01 + CONFIRM_S + 1e-6)
    assert rt.fault is not None
    assert rt.fault.endswith("(is psmeid_trigger running?); readers of /s: /logger, /x")


def test_a_status_for_a_sample_never_published_is_foreign(make_rig: Any) -> None:
    rig = make_rig(10)
    rig.runtime.start()
    rig.runtime.on_status(5, TriggerState.ARMED, 5)
    assert rig.runtime.fault is not None and "never published" in rig.runtime.fault
    assert rig.wire.rows()[-1] == (1, PERIOD_NS, False, FAULT)


def test_the_node_goes_after_the_linger_and_the_acknowledgements(make_rig: Any) -> None:
    rig = make_rig(0, end_linger=0.5)
    rt, wire = rig.runtime, rig.wire
    t = rig.clock.now()
    rt.start()
    rt.on_status(0, TriggerState.ARMED, 0)
    assert rt.finishing and not rt.done
    wire.acked = lambda: False
    assert rt.tick(t + 0.4) is False and wire.ack_polls == 0  # still lingering
    assert rt.tick(t + 0.6) is False and wire.ack_polls == 1  # a reader has not acked
    wire.acked = lambda: True
    assert rt.tick(t + 0.7) is True and rt.done
    rig = make_rig(0, end_linger=0.5)
    rig.runtime.start()
    rig.runtime.on_status(0, TriggerState.ARMED, 0)
    rig.wire.acked = lambda: False
    assert rig.runtime.tick(t + 0.5 + ACK_WAIT_S) is True  # at most ACK_WAIT_S more


# --------------------------------------------------------------- episodes
def test_episodes_reset_the_plant_and_run_the_indices_on(make_rig: Any) -> None:
    rig = _paced(make_rig, n=20, batch=5, episodes=3)
    rt = rig.runtime
    base_ep1 = 21

    def command(sent: Any) -> None:
        # in episode 1 with the plant at its sample 10; then again in episode 2 (a
        # command of episode 1, late: ignored)
        if sent.samples[-1][0] == base_ep1 + 10:  # the trigger's word on its detection
            rt.on_status(base_ep1 + 7, TriggerState.DETECTED, base_ep1 + 11)
        if sent.samples[-1][0] in (base_ep1 + 10, 2 * base_ep1 + 5):
            rt.on_release(base_ep1 + 12, base_ep1 + 7, (base_ep1 + 9) * PERIOD_NS)

    rig.wire.on_samples = command
    t0 = _run_paced(rig)
    rows = rig.wire.rows()
    assert [r[0] for r in rows] == list(range(63))
    states = {r[0]: r[3] for r in rows if r[3] != RUNNING}
    assert states == {21: EPISODE, 42: EPISODE, 62: FINISHED}
    released = [r[0] for r in rows if r[2]]
    assert released == list(range(base_ep1 + 13, 42))  # episode 1 only, after its sample 12
    assert rig.stepper.resets == 2
    # each episode's sample 0 at its own deadline, on the one clock of the run
    at = {m.samples[0][0]: m.at for m in rig.wire.messages()}
    assert at[21] == pytest.approx(t0 + 21 * WPS, abs=1e-9)
    assert at[42] == pytest.approx(t0 + 42 * WPS, abs=1e-9)
    empty = dict.fromkeys(
        (
            "detection_sample",
            "due_sample",
            "arrival_sample",
            "applied_sample",
            "command_slack_samples",
            "late_samples",
        )
    )
    assert rt.episode_results == [
        {"episode": 0, "first_sample": 0, **empty},
        {
            "episode": 1,
            "first_sample": 21,
            "detection_sample": 7,
            "due_sample": 12,
            "arrival_sample": 10,
            "applied_sample": 12,
            "command_slack_samples": 2,
            "late_samples": 0,
        },
        {"episode": 2, "first_sample": 42, **empty},
    ]
    assert rt.achieved_real_time_factor == pytest.approx(1.0, rel=1e-6)
    assert rt.samples_published == 63
