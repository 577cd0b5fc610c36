"""Loggers killed mid-run: SIGINT and SIGTERM keep every message, SIGKILL at most one chunk.

One lockstep run of 10001 samples is recorded by three logger processes at once; a witness
in the test process subscribes to the same topics. At three seeded random moments the plant
is paused (SIGSTOP) and the witness left to settle; then one logger gets its signal and the
plant goes on. The witness ends with every message the plant published (checked against
the plant's own count): that complete stream is the reference.

- SIGINT, SIGTERM: the logger exits within 2 s with status 0; its bag opens (every CRC
  checked) and holds, per topic, exactly the counts the logger reported having received
  when it closed it, and these are byte for byte the reference stream from its start. What
  the logger received matches what the witness held at the signal to within the one
  message per topic that may be in flight at a pause (a reliable message lost in transport
  is repaired only at the writer's next heartbeat, so two readers of one writer may
  differ by the last message for a while).
- SIGKILL: no metadata.yaml, read_run refuses the file naming ``psmeid bag repair``, and
  the repaired bag is the reference stream from its start up to what the writer had not
  yet passed to the OS: the records lost fit in the logger's 64 KiB chunk bound (it also
  closes a chunk once a second of wall time; the unfinished chunk's complete records on
  disk are kept).
"""

from __future__ import annotations

import itertools
import random
import re
import signal
import subprocess
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from psmeid_ros.bag import read_run, verify_crcs
from psmeid_ros.bag.cdr import pack_clock
from psmeid_ros.bag.layout import CHUNK_SIZE
from psmeid_ros.cli import main
from psmeid_ros.errors import BagError
from psmeid_ros.interfaces.topics import CLOCK, RELEASE, SAMPLE, STATUS
from psmeid_ros.runtime.logger import FLUSH_INTERVAL_S
from tests.reliability.conftest import (
    plant_result,
    raw_messages,
    wait_lockstep_settled,
    wait_quiet,
)
from tests.ros.conftest import PARAMS, Node, wait_until

SEED = 20240807
#: Run length, s of sim time: N samples at 100 kHz.
T_END = 0.1
N = 10001
#: The bound for a node to exit after SIGINT/SIGTERM (README, "Guarantees"), s.
EXIT_BOUND_S = 2.0
#: The logger's chunk bound (LoggerSettings.chunk_size default), bytes.
CHUNK = CHUNK_SIZE
#: Message record overhead in an MCAP chunk: opcode, length, channel, sequence, 2 times.
RECORD = 1 + 8 + 2 + 4 + 8 + 8
RELIABLE = (SAMPLE, STATUS, RELEASE)
KILLS = (("sigint", signal.SIGINT), ("sigterm", signal.SIGTERM), ("sigkill", signal.SIGKILL))

#: Longest a reliable message lost to one reader waits for its repair: Fast DDS's default
#: writer heartbeat period (3 s) and a margin, s.
REPAIR_S = 3.5
#: filled by the test, printed in the report
MEASURED: dict[str, Any] = {}


def _moments(n: int, lo: int, hi: int, gap: int) -> list[int]:
    rng = random.Random(SEED)
    while True:
        picks = sorted(rng.sample(range(lo, hi), n))
        if all(b - a >= gap for a, b in itertools.pairwise(picks)):
            return picks


def _reached(w: Any, moment: int) -> bool:
    return bool(w.count(SAMPLE) >= moment)


def _logger_counts(stderr: str) -> dict[str, int]:
    """The counts of the logger's own 'closed bag <path>: topic n, ...' line."""
    (line,) = [ln for ln in stderr.splitlines() if "closed bag " in ln]
    counts = line.split("closed bag ", 1)[1].split(": ", 1)[1]
    return {t: int(n) for t, n in re.findall(r"(/[\w/]+) (\d+)", counts)}


def test_logger_signals_mid_run(
    ros_env: dict[str, str],
    start_node: Callable[..., Node],
    witness: Callable[..., Any],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    # the test pauses the plant for seconds: no node may take that for a fault
    base = ["--params-file", str(PARAMS), "-p", f"t_end:={T_END}"]
    patient = ["-p", "idle_timeout:=120.0"]
    peers = len(KILLS) + 2  # loggers + trigger + witness subscribe the samples
    w = witness([SAMPLE, STATUS, RELEASE, CLOCK])
    bags = {name: tmp_path / name for name, _ in KILLS}
    # three logger processes (own output files), reaped with the others at the end
    loggers = {
        name: start_node(
            "logger",
            [*base, "-r", f"__node:=psmeid_logger_{name}", "-p", f"bag_path:={bags[name]}"],
            ros_env,
            out_dir=tmp_path / f"logger-{name}",
        )
        for name, _ in KILLS
    }
    # the trigger's status and release go to the plant, three loggers and the witness
    trigger = start_node("trigger", [*base, *patient, "-p", f"wait_for_peers:={peers}"], ros_env)
    plant = start_node(
        "plant", [*base, "-p", "status_timeout:=60.0", "-p", f"wait_for_peers:={peers}"], ros_env
    )
    seen: dict[str, dict[str, list[bytes]]] = {}
    for (name, signum), moment in zip(
        KILLS, _moments(len(KILLS), 150, N - 3000, 1500), strict=True
    ):
        try:
            wait_until(partial(_reached, w, moment), 90, f"sample {moment}")
        except AssertionError as exc:
            pytest.fail(f"{exc}\n--- plant\n{plant.stderr}\n--- trigger\n{trigger.stderr}")
        plant.proc.send_signal(signal.SIGSTOP)
        try:
            wait_lockstep_settled(w, 0.3, 60)  # a bound against hangs
            # the witness is complete, but a logger may still miss a burst lost in transport
            # (seen once on a clean clone: 23 statuses): the writer repeats it only after its
            # next heartbeat (Fast DDS's default period is 3 s), so give that time before
            # comparing what the logger had with what the witness had
            time.sleep(REPAIR_S)
            seen[name] = w.snapshot()
            logger = loggers[name]
            logger.proc.send_signal(signum)
            try:
                code = logger.wait(timeout=EXIT_BOUND_S)
            except subprocess.TimeoutExpired:
                pytest.fail(f"logger did not exit within {EXIT_BOUND_S} s of {signum!r}")
            assert code == (-9 if signum == signal.SIGKILL else 0), logger.stderr
        finally:
            plant.proc.send_signal(signal.SIGCONT)
    assert plant.wait(timeout=60) == 0, plant.stderr
    assert trigger.wait(timeout=30) == 0, trigger.stderr
    wait_quiet(w, RELIABLE, 0.3, 10)
    published = plant_result(plant)["samples_published"]
    assert published == N
    # nothing lost on the wire to the witness: the reference is complete
    assert w.count(SAMPLE) == published and w.count(STATUS) == published
    assert w.count(RELEASE) == 1

    ref = w.snapshot()  # complete: every message published

    def is_reference_prefix(recorded: dict[str, list[tuple[int, bytes]]], what: str) -> None:
        for spec in RELIABLE:
            got = [d for _, d in recorded.get(spec.name, [])]
            assert got == ref[spec.name][: len(got)], (what, spec.name)
        # /clock is best effort: whatever was recorded is the clock of a recorded sample
        n = len(recorded.get(SAMPLE.name, []))
        for t, data in recorded.get(CLOCK.name, []):
            assert data == pack_clock(t) and t < n * 10_000, what

    for name, _ in KILLS[:2]:
        logger, bag, had = loggers[name], bags[name], seen[name]
        assert "Traceback" not in logger.stderr
        run = read_run(bag)  # every CRC checked first
        recorded = raw_messages(bag)
        counts = {t: len(v) for t, v in recorded.items()}
        assert verify_crcs(bag) == sum(counts.values())
        # the bag holds what the logger says it received, in order, byte for byte
        assert _logger_counts(logger.stderr) == counts
        info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        assert info["message_count"] == sum(counts.values())
        is_reference_prefix(recorded, name)
        # and that is what had reached the witness, give or take the message in flight
        for spec in RELIABLE:
            assert abs(counts.get(spec.name, 0) - len(had[spec.name])) <= 1, (name, spec.name)
        n = counts[SAMPLE.name]
        np.testing.assert_array_equal(run.sample_index, np.arange(n))
        assert not run.complete
        MEASURED[name] = {"samples": n, "witness_samples": len(had[SAMPLE.name])}
    MEASURED["moments"] = [len(seen[name][SAMPLE.name]) for name, _ in KILLS]

    # SIGKILL: the file is cut off, the repair keeps every intact chunk
    name = "sigkill"
    bag, had = bags[name], seen[name]
    assert not (bag / "metadata.yaml").exists()
    with pytest.raises(BagError, match=r"was not closed.*psmeid bag repair"):
        read_run(bag)
    fixed = tmp_path / "sigkill-repaired"
    assert main(["bag", "repair", str(bag), "--out", str(fixed)]) == 0
    report = capsys.readouterr().out
    # only the open chunk is touched: its complete records are kept (it streams to disk
    # as it fills), the start of a record the writer was in the middle of is not; a chunk
    # with no complete record on disk yet is dropped as unfinished, never as damaged
    dropped = [ln for ln in report.splitlines() if ln.startswith("  dropped")]
    assert len(dropped) <= 1, report
    assert all(
        re.search(r"the unfinished chunk|unfinished \(its writer stopped", ln)
        or "dropped nothing that was on disk" in ln
        for ln in dropped
    ), report
    assert "damaged" not in report, report
    run = read_run(fixed)
    recorded = raw_messages(fixed)
    is_reference_prefix(recorded, name)
    kept = {spec.name: len(recorded.get(spec.name, [])) for spec in RELIABLE}
    np.testing.assert_array_equal(run.sample_index, np.arange(kept[SAMPLE.name]))
    # lost: from what was kept to what the logger had received (at most the witness's
    # count + the message in flight)
    lost = [
        data
        for spec in RELIABLE
        for data in ref[spec.name][kept[spec.name] : len(had[spec.name]) + 1]
    ]
    lost_bytes = sum(RECORD + len(d) for d in lost)
    # at most one open chunk: its records stop growing once they pass the 64 KiB bound
    assert lost_bytes <= CHUNK + RECORD + 101, (lost_bytes, kept)
    assert kept[SAMPLE.name] >= 1  # a chunk had closed (the moments are >= 150 samples in)
    info = yaml.safe_load((fixed / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9
    assert info["message_count"] == sum(len(v) for v in recorded.values())
    assert (run.params_mapping() or {}).get("damper") == "psmeid"  # custom_data survived
    MEASURED[name] = {
        "witness_samples": len(had[SAMPLE.name]),
        "samples_recovered": kept[SAMPLE.name],
        "reliable_messages_lost_at_most": len(lost),
        "bytes_lost_at_most": lost_bytes,
        "flush_interval_s": FLUSH_INTERVAL_S,
    }
    print(f"\nlogger kills: {MEASURED}")
