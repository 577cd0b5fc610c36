"""A node dies or stalls mid-run: the others notice within their bounds and end cleanly.

Lockstep runs of 20001 samples (three node processes and a witness of the sample topic on
a private domain); the fault comes at a seeded random sample.

- trigger killed (SIGKILL) or stalled (SIGSTOP): the plant waits ``status_timeout`` for the
  missing status, publishes one sample flagged FAULT, prints the fault line and exits 3;
  the logger closes the bag on that sample and exits 0. The bag is intact and holds every
  sample the plant published (its own count), gapless, the last one FAULT. A stalled
  trigger, resumed once the plant has reported the fault, answers its backlog and ends by
  itself: on the FAULT sample if it still reached it, else after its ``idle_timeout``.
- plant killed (SIGKILL): trigger and logger hear nothing for ``idle_timeout`` and stop by
  themselves, each with a fault line and status 3; the bag is closed and intact and holds
  at least every sample the witness had seen before the kill.
"""

from __future__ import annotations

import random
import signal
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from psmeid_ros.bag import read_run, verify_crcs
from psmeid_ros.bag.reader import STATE_FAULT
from psmeid_ros.bag.scan import check_mcap
from psmeid_ros.interfaces.topics import SAMPLE
from psmeid_ros.runtime.plant_core import LOOKAHEAD_MAX
from tests.reliability.conftest import plant_result, wait_quiet
from tests.ros.conftest import PARAMS, Node, wait_until
from tests.test_doc_outputs import fenced, shape

SEED = 8
T_END = 0.2  # 20001 samples: long enough that a fault lands mid-run at ~10k samples/s
STATUS_TIMEOUT = 0.5
IDLE_TIMEOUT = 1.0
#: bound on the waits below (against hangs, not a speed check), s
BOUND = 60


def _moment(salt: int) -> int:
    return random.Random(SEED * 1000 + salt).randrange(300, 2000)


def _start_run(
    start_node: Callable[..., Node], env: dict[str, str], bag: Path, idle_timeout: float | None
) -> tuple[Node, Node, Node]:
    base = ["--params-file", str(PARAMS), "-p", f"t_end:={T_END}"]
    idle = [] if idle_timeout is None else ["-p", f"idle_timeout:={idle_timeout}"]
    logger = start_node("logger", [*base, *idle, "-p", f"bag_path:={bag}"], env)
    trigger = start_node("trigger", [*base, *idle], env)
    plant = start_node(
        "plant",
        # trigger, logger and the witness subscribe to the samples
        [*base, "-p", f"status_timeout:={STATUS_TIMEOUT}", "-p", "wait_for_peers:=3"],
        env,
    )
    return logger, trigger, plant


def _reach(w: Any, moment: int, nodes: tuple[Node, ...]) -> None:
    try:
        wait_until(lambda: w.count(SAMPLE) >= moment, BOUND, f"sample {moment}")
    except AssertionError as exc:
        logs = "\n".join(f"--- {n.name}\n{n.stderr}" for n in nodes)
        pytest.fail(f"{exc}\n{logs}")


def _check_fault_bag(bag: Path, published: int) -> Any:
    check_mcap(bag)  # closed, every CRC valid
    run = read_run(bag)
    assert verify_crcs(bag) == sum(run.topic_counts.values())
    assert run.n_samples == published  # published == recorded
    np.testing.assert_array_equal(run.sample_index, np.arange(published))
    assert int(run.plant_state[-1]) == STATE_FAULT and not run.complete
    assert run.status is not None
    status = run.status.sample_index
    # the trigger answered every sample up to the one it stopped on; the plant ran at most
    # LOOKAHEAD_MAX samples ahead of those answers (lockstep lookahead), then published the
    # FAULT sample; the trigger's last answer or two may have been in flight to the logger
    # when it was killed; a stalled trigger resumed in time also answers the rest
    np.testing.assert_array_equal(status, np.arange(status.size))
    assert published - LOOKAHEAD_MAX - 3 <= status.size <= published
    return run


@pytest.mark.parametrize("how", ["SIGKILL", "SIGSTOP"])
def test_trigger_killed_or_stalled_in_lockstep(
    ros_env: dict[str, str],
    start_node: Callable[..., Node],
    witness: Callable[..., Any],
    tmp_path: Path,
    how: str,
) -> None:
    w = witness([SAMPLE])
    bag = tmp_path / "bag"
    # default idle_timeout (5 s): longer than a transport repair of the FAULT sample
    logger, trigger, plant = _start_run(start_node, ros_env, bag, None)
    moment = _moment(1 if how == "SIGKILL" else 2)
    _reach(w, moment, (logger, trigger, plant))
    trigger.proc.send_signal(getattr(signal, how))
    try:
        if how == "SIGSTOP":  # resume the trigger once the plant has given up on it
            wait_until(lambda: "psmeid_plant: fault:" in plant.stderr, BOUND, "the fault")
            trigger.proc.send_signal(signal.SIGCONT)
        assert plant.wait(timeout=BOUND) == 3, plant.stderr
        assert logger.wait(timeout=BOUND) == 0, f"{logger.stderr}\n--- plant\n{plant.stderr}"
    finally:
        if how == "SIGSTOP":
            trigger.proc.send_signal(signal.SIGCONT)
    (line,) = [ln for ln in plant.stderr.splitlines() if ln.startswith("psmeid_plant: fault:")]
    assert "no trigger status for sample" in line
    assert f"within status_timeout = {STATUS_TIMEOUT:g} s (is psmeid_trigger running?)" in line
    assert "Traceback" not in plant.stderr + logger.stderr
    published = plant_result(plant)["samples_published"]
    assert published > moment
    run = _check_fault_bag(bag, published)
    wait_quiet(w, [SAMPLE], 0.3, BOUND)
    assert w.count(SAMPLE) == published  # what the plant says it published, it did
    if how == "SIGSTOP":
        # resumed, the trigger answers its backlog and ends by itself: on the FAULT sample
        # (status 0), or, if that sample did not reach it before the plant left, after
        # idle_timeout with its fault line (status 3)
        code = trigger.wait(timeout=BOUND)
        idle = [ln for ln in trigger.stderr.splitlines() if "psmeid_trigger: fault:" in ln]
        assert (code, len(idle)) in ((0, 0), (3, 1)), trigger.stderr
        assert "Traceback" not in trigger.stderr
        how += f" (resumed trigger ended with status {code})"
    else:
        assert trigger.wait(timeout=BOUND) == -9
    print(f"\ntrigger {how} at sample >= {moment}: {run.n_samples} samples, fault recorded")


def test_plant_killed_trigger_and_logger_stop_by_themselves(
    ros_env: dict[str, str],
    start_node: Callable[..., Node],
    witness: Callable[..., Any],
    tmp_path: Path,
) -> None:
    w = witness([SAMPLE])
    bag = tmp_path / "bag"
    logger, trigger, plant = _start_run(start_node, ros_env, bag, IDLE_TIMEOUT)
    moment = _moment(3)
    _reach(w, moment, (logger, trigger, plant))
    seen = w.count(SAMPLE)
    plant.proc.send_signal(signal.SIGKILL)
    killed_at = time.monotonic()
    assert trigger.wait(timeout=BOUND) == 3, trigger.stderr
    assert logger.wait(timeout=BOUND) == 3, logger.stderr
    stopped_after = time.monotonic() - killed_at  # reported, not asserted (no timing tests)
    (tline,) = [ln for ln in trigger.stderr.splitlines() if "psmeid_trigger: fault:" in ln]
    assert f"no plant sample for idle_timeout = {IDLE_TIMEOUT:g} s after sample" in tline
    (lline,) = [ln for ln in logger.stderr.splitlines() if "psmeid_logger: fault:" in ln]
    assert f"nothing received for idle_timeout = {IDLE_TIMEOUT:g} s" in lline
    assert "closing the bag" in lline
    # docs/reliability.md's real lines, the moment's figures aside
    doc_t, doc_l = fenced(
        "docs/reliability.md",
        "psmeid_trigger: fault: no plant sample for idle_timeout = 1 s after sample 939 (is "
        "psmeid_plant running?); stopping",
    )
    assert shape(doc_t).fullmatch(tline[tline.index("psmeid_trigger: fault:") :]), tline
    assert shape(doc_l).fullmatch(lline[lline.index("psmeid_logger: fault:") :]), lline
    assert "Traceback" not in trigger.stderr + logger.stderr
    check_mcap(bag)  # closed by the logger itself: summary, footer, every CRC
    assert (bag / "metadata.yaml").is_file()
    run = read_run(bag)
    # everything the witness had seen before the kill, but for at most the one sample
    # being written when it came: a write reaches its readers one after another (the
    # witness, then the logger), and the plant can be killed in between; a dead writer
    # repairs nothing (seen once: the witness had 893, the bag 892)
    assert run.n_samples >= seen - 1
    np.testing.assert_array_equal(run.sample_index, np.arange(run.n_samples))
    assert not run.complete and not run.faulted  # cut short, no fault sample
    assert verify_crcs(bag) == sum(run.topic_counts.values())
    print(
        f"\nplant SIGKILL at sample >= {moment}: trigger and logger stopped by themselves "
        f"{stopped_after:.1f} s later (idle_timeout {IDLE_TIMEOUT:g} s); {run.n_samples} "
        "samples in the closed bag"
    )
