"""The trigger's run without rclpy: samples and batches in as CDR, the answers recorded.
The command at detection or when due, one status per message, episodes re-arm, the end
of the run, the idle timeout and a failing decider."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from psmeid_ros.bag.cdr import (
    pack_plant_batch,
    pack_plant_sample,
    status_index_state,
    unpack_plant_batch,
)
from psmeid_ros.errors import FirmwareError
from psmeid_ros.interfaces.messages import NEVER, PlantState, TriggerState
from psmeid_ros.runtime.ending import ACK_WAIT_S, EXIT_FAULT, EXIT_OK
from psmeid_ros.runtime.ending import IDLE_CONFIRM_S as CONFIRM_S
from psmeid_ros.runtime.trigger import END_LINGER_S, TriggerPorts, TriggerRuntime
from psmeid_ros.trigger.core import TriggerCore, TriggerParams

PERIOD_NS = 10_000
DELAY = 5
RUNNING, FINISHED, FAULT, EPISODE = (int(s) for s in PlantState)


class Answers:
    def __init__(self) -> None:
        self.t = 50.0
        self.statuses: list[tuple[int, int, int]] = []
        self.releases: list[tuple[int, int, int]] = []
        self.notes: list[str] = []
        self.faults: list[str] = []
        self.ended = 0
        self.acked = True

    def ports(self) -> TriggerPorts:
        return TriggerPorts(
            status=lambda data: self.statuses.append(status_index_state(data)),
            release=lambda k, due, k_det: self.releases.append((k, due, k_det)),
            all_acked=lambda: self.acked,
            ended=self._ended,
            note=self.notes.append,
            fault=self.faults.append,
        )

    def _ended(self) -> None:
        self.ended += 1


def _runtime(
    send_release: str = "at_detection", core: Any = None, idle_timeout: float = 1.0
) -> tuple[TriggerRuntime, Answers]:
    params = TriggerParams(debounce=2, delay_samples=DELAY, threshold=1.0)
    ans = Answers()
    rt = TriggerRuntime(
        core if core is not None else TriggerCore(params),
        params,
        backend="python",
        send_release=send_release,
        idle_timeout=idle_timeout,
        ports=ans.ports(),
        now=lambda: ans.t,
    )
    return rt, ans


def _sample(k: int, wave: float, state: int = RUNNING) -> bytes:
    z = 0.0
    return pack_plant_sample(k * PERIOD_NS, k, z, z, z, wave, z, z, z, False, z, state)


def _batch(first: int, wave: list[float], states: list[int]) -> Any:
    n = len(wave)
    outs = np.zeros((n, 7))
    outs[:, 3] = wave
    data = pack_plant_batch(
        first * PERIOD_NS,
        first,
        PERIOD_NS,
        outs,
        np.zeros(n),
        np.zeros(n, dtype=bool),
        np.array(states, dtype=np.uint8),
    )
    return unpack_plant_batch(data)


WAVE = [0.0] * 10 + [2.0] * 10 + [0.0] * 11  # above the threshold from sample 10 on


def test_the_command_goes_out_at_the_detection_naming_its_due_sample() -> None:
    rt, ans = _runtime()
    for k, x in enumerate(WAVE):
        rt.on_sample(_sample(k, x, FINISHED if k == len(WAVE) - 1 else RUNNING))
    # debounce 2: detected at sample 11, due DELAY samples later
    assert ans.releases == [(11, 11 + DELAY, 11)]
    assert rt.releases_sent == 1
    assert ans.notes == [
        f"slam detected at sample 11; release command for sample {11 + DELAY} sent at sample 11"
    ]
    assert [s[0] for s in ans.statuses] == list(range(len(WAVE)))  # one per message
    states = [s[1] for s in ans.statuses]
    assert states[10] == TriggerState.ARMED and states[11] == TriggerState.DETECTED
    assert states[11 + DELAY] == TriggerState.RELEASED
    assert ans.statuses[-1][2] == NEVER  # released: no release can come any more
    assert rt.samples_received == len(WAVE) and rt.exit_code == EXIT_OK


def test_when_due_the_command_goes_out_at_its_sample() -> None:
    rt, ans = _runtime("when_due")
    for k, x in enumerate(WAVE):
        rt.on_sample(_sample(k, x))
    assert ans.releases == [(11 + DELAY, 11 + DELAY, 11)]


def test_a_batch_gets_one_status_and_an_episode_rearms_the_decider() -> None:
    rt, ans = _runtime()
    n = len(WAVE)
    rt.on_batch(_batch(0, WAVE, [RUNNING] * n))
    rt.on_batch(_batch(n, WAVE, [EPISODE] + [RUNNING] * (n - 2) + [FINISHED]))
    assert [s[0] for s in ans.statuses] == [n - 1, 2 * n - 1]
    # the second episode detects again, at its own sample 11
    assert ans.releases == [(11, 11 + DELAY, 11), (n + 11, n + 11 + DELAY, n + 11)]
    assert rt.samples_received == 2 * n and ans.ended == 1


def test_the_end_of_the_run_lingers_then_waits_for_the_acknowledgements() -> None:
    rt, ans = _runtime()
    rt.on_sample(_sample(0, 0.0))
    assert not rt.ended and ans.ended == 0
    rt.on_sample(_sample(1, 0.0, FINISHED))
    assert rt.ended and ans.ended == 1
    rt.on_sample(_sample(2, 0.0, FAULT))  # a second end sample: no second end
    assert ans.ended == 1
    t = ans.t
    assert not rt.may_go(t + END_LINGER_S - 0.01)
    ans.acked = False
    assert not rt.may_go(t + END_LINGER_S + 0.01) and not rt.done
    assert rt.may_go(t + END_LINGER_S + ACK_WAIT_S) and rt.done
    rt.on_sample(_sample(3, 5.0))  # done: nothing more is answered
    assert len(ans.statuses) == 3


def test_no_sample_for_idle_timeout_is_a_confirmed_fault() -> None:
    rt, ans = _runtime(idle_timeout=1.0)
    rt.check_idle(ans.t + 100)  # nothing came yet: no timeout
    assert rt.fault is None
    rt.on_sample(_sample(0, 0.0))
    t = ans.t
    rt.check_idle(t + 0.9)
    rt.check_idle(t + 1.05)  # seen: to be confirmed
    assert rt.fault is None
    rt.check_idle(t + 1.05 + CONFIRM_S + 1e-6)
    assert rt.fault == (
        "no plant sample for idle_timeout = 1 s after sample 0 (is psmeid_plant running?); stopping"
    )
    assert ans.faults == [rt.fault] and rt.exit_code == EXIT_FAULT and rt.done


def test_a_sample_in_between_cancels_the_idle_timeout() -> None:
    rt, ans = _runtime(idle_timeout=1.0)
    rt.on_sample(_sample(0, 0.0))
    rt.check_idle(ans.t + 1.05)
    ans.t += 1.06
    rt.on_sample(_sample(1, 0.0))
    rt.check_idle(ans.t + 0.5 + CONFIRM_S)
    assert rt.fault is None


class _FailingBoard:
    state = faults = count = k_det = k_last = 0
    value = 0.0
    delay_remaining = 0

    def step(self, k: int, x: float) -> int:
        if k == 3:
            raise FirmwareError("board went fail-safe")
        return 0

    def release_free_until(self) -> int:
        return 0


def test_a_failing_decider_ends_the_run_and_cannot_rearm() -> None:
    rt, ans = _runtime(core=_FailingBoard())
    for k in range(6):
        rt.on_sample(_sample(k, 0.0))
    assert rt.fault == "board went fail-safe" and rt.done and rt.exit_code == EXIT_FAULT
    assert [s[0] for s in ans.statuses] == [0, 1, 2]
    rt, _ = _runtime(core=_FailingBoard())
    with pytest.raises(FirmwareError, match="cannot re-arm"):
        rt.on_sample(_sample(0, 0.0, EPISODE))


def test_the_latency_line_names_the_backend() -> None:
    rt, _ = _runtime()
    assert rt.latency_summary() == "backend python: no samples"
    rt.on_sample(_sample(0, 0.0))
    assert rt.latency_summary().startswith("backend python: 1 samples, step latency mean ")
