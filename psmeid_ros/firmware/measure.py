"""Exact instruction counts of trigger_step on the boards, and the deadline slack per sample.

:func:`count_instructions` runs a job with QEMU translating one instruction per block
(``-singlestep``) and logging every executed block inside trigger_step's address range
(``-d exec,nochain -dfilter``): one log line per instruction executed in trigger_step,
which calls nothing (no soft-float, no libc: the compare is an integer one), so a call is
the lines from one entry-address line to the next. QEMU counts instructions, not cycles.

:func:`slack_stats` turns the out table's per-sample slack (timer counts of 40 ns left
before the next tick when the decision was out, under ``-icount``) into microseconds and
instructions at the stated core clock.
"""

from __future__ import annotations

import math
import re
import tempfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from psmeid_ros.errors import FirmwareError
from psmeid_ros.firmware.job import Segment, read_out, write_job
from psmeid_ros.firmware.qemu import (
    DEFAULT_ICOUNT_SHIFT,
    PCLK_HZ,
    SAMPLE_RATE_HZ,
    _run,
    core_clock_hz,
    qemu_command,
    timer_reload,
)
from psmeid_ros.firmware.toolchain import build, symbols
from psmeid_ros.trigger.core import TriggerCore

__all__ = ["InstructionCount", "SlackStats", "count_instructions", "slack_stats"]

_TRACE = re.compile(r"^Trace \d+: 0x[0-9a-f]+ \[[0-9a-f]+/([0-9a-f]+)/")


@dataclass(frozen=True)
class InstructionCount:
    """Instructions of every trigger_step call, with the Python core's state before it."""

    board: str
    per_call: list[int] = field(repr=False)
    state_before: list[int] = field(repr=False)

    @property
    def mean(self) -> float:
        """Mean instructions per call."""
        return sum(self.per_call) / len(self.per_call)

    @property
    def worst(self) -> int:
        """Most instructions of one call."""
        return max(self.per_call)

    def in_states(self, states: Iterable[int]) -> list[int]:
        """Counts of the calls made in the given states (STATE_* before the call)."""
        wanted = set(states)
        return [n for n, s in zip(self.per_call, self.state_before, strict=True) if s in wanted]

    def mean_in(self, states: Iterable[int]) -> float:
        """Mean over the calls made in the given states (nan when none)."""
        sel = self.in_states(states)
        return sum(sel) / len(sel) if sel else math.nan


def count_instructions(segments: Sequence[Segment], *, board: str) -> InstructionCount:
    """Count the instructions of every trigger_step call of a job run on ``board``, exactly.

    Raises:
        FirmwareError: QEMU failed, or the trace did not show one call per record.
    """
    elf = build(board)
    entry, size, _ = symbols(elf)["trigger_step"]
    before: list[int] = []
    for seg in segments:
        core = TriggerCore(seg.params)
        for k, x in zip(seg.ticks.tolist(), seg.values.tolist(), strict=True):
            before.append(core.state)
            core.step(int(k), float(x))
    reload = timer_reload(SAMPLE_RATE_HZ)
    with tempfile.TemporaryDirectory(prefix="psmeid-count-") as tmp:
        job = write_job(
            Path(tmp) / "job.bin", segments, timer_reload=reload, wdog_load=4 * (reload + 1)
        )
        log = Path(tmp) / "exec.log"
        cmd = qemu_command(
            board,
            elf,
            job,
            icount_shift=DEFAULT_ICOUNT_SHIFT,
            extra=[
                "-singlestep",
                "-d",
                "exec,nochain",
                "-dfilter",
                f"{entry:#x}+{size:#x}",
                "-D",
                str(log),
                "-serial",
                "none",
            ],
        )
        proc = _run(cmd, Path(tmp))
        if proc.returncode != 0:
            raise FirmwareError(f"QEMU exit status {proc.returncode}: {proc.stderr.strip()}")
        out = read_out(Path(tmp) / "out.bin")
        per_call: list[int] = []
        with Path(log).open() as fh:
            for line in fh:
                m = _TRACE.match(line)
                if m is None:
                    continue
                if int(m.group(1), 16) == entry:
                    per_call.append(0)
                per_call[-1] += 1
    if len(per_call) != len(before) or out.records.size != len(before):
        raise FirmwareError(f"traced {len(per_call)} trigger_step calls for {len(before)} records")
    return InstructionCount(board, per_call, before)


@dataclass(frozen=True)
class SlackStats:
    """Deadline slack over a run: time left before the next tick when the decision was out."""

    samples: int
    min_us: float
    p01_us: float
    median_us: float
    core_clock_hz: float
    period_us: float

    @property
    def min_instructions(self) -> float:
        """The smallest slack in instructions of the stated core clock."""
        return self.min_us * 1e-6 * self.core_clock_hz

    def as_dict(self) -> dict[str, float]:
        """JSON-friendly: microseconds and instructions."""
        return {
            "samples": self.samples,
            "period_us": self.period_us,
            "core_clock_mhz": self.core_clock_hz / 1e6,
            "slack_min_us": round(self.min_us, 3),
            "slack_p99_us": round(self.p01_us, 3),
            "slack_median_us": round(self.median_us, 3),
            "slack_min_instructions": round(self.min_instructions, 1),
        }


def slack_stats(
    slack_counts: np.ndarray, *, icount_shift: int = DEFAULT_ICOUNT_SHIFT
) -> SlackStats:
    """Slack per sample (timer counts) -> min, the 1st percentile (the slack 99 % of samples
    beat: "p99"), median, in microseconds."""
    us = np.asarray(slack_counts, dtype=np.float64) * 1e6 / PCLK_HZ
    return SlackStats(
        samples=int(us.size),
        min_us=float(us.min()),
        p01_us=float(np.percentile(us, 1)),
        median_us=float(np.median(us)),
        core_clock_hz=core_clock_hz(icount_shift),
        period_us=1e6 / SAMPLE_RATE_HZ,
    )
