"""The board application under QEMU (mps2-an385 Cortex-M3, mps2-an386 Cortex-M4F).

Every sample's full trigger state written by the board is compared with the Python core;
streams are batched, many per QEMU launch. The cycle budget (exact instruction counts, and
the deadline slack at 100 kHz under -icount) and the fail-safe paths are checked on both.
"""

from __future__ import annotations

import math
import subprocess
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from psmeid_ros.bag.reader import read_run
from psmeid_ros.firmware.job import Segment, expected_records, job_capacity
from psmeid_ros.firmware.measure import count_instructions, slack_stats
from psmeid_ros.firmware.qemu import run_table
from psmeid_ros.firmware.toolchain import symbols
from psmeid_ros.trigger.core import (
    ACTION_RELEASE,
    STATE_ARMED,
    STATE_DETECTED,
    STATE_RELEASED,
    TriggerParams,
)
from psmeid_ros.trigger.perturb import PERTURBATIONS
from tests.firmware.boardcheck import assert_same_records
from tests.firmware.conftest import THRESHOLDS, Recorded

BOARDS = ["mps2-an385", "mps2-an386"]
ROOT = Path(__file__).resolve().parents[2]
PARAM_SETS = [
    {},
    {"max_gap": 0, "stuck_samples": 3},
    {"debounce": 4, "delay_samples": 0, "max_gap": 1, "stuck_samples": 1},
]


@pytest.fixture(scope="module")
def images(an385: Path, an386: Path) -> dict[str, Path]:
    return {"mps2-an385": an385, "mps2-an386": an386}


def test_no_heap_no_libc_linked(images: dict[str, Path]) -> None:
    for elf in images.values():
        names = set(symbols(elf))
        for banned in ("malloc", "_malloc_r", "free", "_sbrk", "sbrk", "printf", "_start", "end"):
            assert banned not in names, banned
        assert {"trigger_step", "TIMER0_Handler", "NMI_Handler", "Fault_Handler"} <= names


def _run_all(board: str, segments: list[Segment]) -> None:
    cap = job_capacity()
    batch: list[Segment] = []
    for seg in [*segments, None]:
        if seg is None or sum(s.ticks.size for s in batch) + seg.ticks.size > cap:
            status, out = run_table(batch, board=board)
            assert status == 0 and out.status == "ok"
            assert_same_records(out.records, batch)
            batch = []
        if seg is not None:
            batch.append(seg)


@pytest.mark.parametrize("board", BOARDS)
def test_reference_bags_and_perturbation_matrix_every_sample(
    board: str, recorded: dict[tuple[str, str], Recorded]
) -> None:
    segments = []
    for bag in sorted(p for p in (ROOT / "bags").iterdir() if p.is_dir()):
        run = read_run(bag)
        for signal in THRESHOLDS:
            params = TriggerParams(detector_signal=signal, threshold=THRESHOLDS[signal])
            segments.append(Segment.of(params, run.sample_index, getattr(run, signal)))
    assert len(segments) == 10
    for signal in THRESHOLDS:
        rec = recorded["psmeid", signal]
        for name in sorted(PERTURBATIONS):
            for seed in range(2):
                ticks, values = PERTURBATIONS[name](rec.ticks, rec.values, seed=seed)
                for kw in PARAM_SETS:
                    params = TriggerParams(
                        detector_signal=signal, threshold=THRESHOLDS[signal], **kw
                    )
                    segments.append(Segment.of(params, ticks, values))
    _run_all(board, segments)


NEG_NAN = -math.nan
SPECIAL = [
    0.0,
    -0.0,
    2.0,
    -2.0,
    2.0000001,
    25.0,
    math.nan,
    math.inf,
    -math.inf,
    3.4028235e38,
    1e39,
    1e-45,
    -1e-40,
    2.0 + 2.0**-23,
]
stream_st = st.tuples(
    st.integers(0, 2**64 - 1),
    st.lists(
        st.tuples(
            st.one_of(st.just(1), st.just(0), st.integers(-3, 6), st.sampled_from([2**31, 2**32])),
            st.one_of(
                st.none(),
                st.sampled_from(SPECIAL),
                st.floats(-40, 40),
                st.floats(allow_nan=True, allow_infinity=True),
            ),
        ),
        min_size=1,
        max_size=60,
    ),
    st.builds(
        dict,
        detector_signal=st.sampled_from(["wave_force", "tip_acceleration"]),
        threshold=st.sampled_from([2.0, 25.0, 2.0**-126, 1e9, 2.0000001]),
        debounce=st.integers(1, 4),
        delay_samples=st.integers(0, 6),
        max_gap=st.integers(0, 3),
        stuck_samples=st.integers(0, 4),
    ),
)


@pytest.mark.parametrize("board", BOARDS)
@settings(
    max_examples=4,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(streams=st.lists(stream_st, min_size=30, max_size=60))
def test_generated_streams_every_sample(board: str, an385: Path, an386: Path, streams) -> None:
    segments = []
    for start, steps, kw in streams:
        k, x, ticks, values = start, 0.0, [], []
        for i, (delta, value) in enumerate(steps):
            k = min(max(k + delta, 0), 2**64 - 1) if i else k
            x = x if value is None else value
            ticks.append(k)
            values.append(x)
        segments.append(Segment.of(TriggerParams(**kw), np.array(ticks, dtype=np.uint64), values))
    _run_all(board, segments)


@pytest.mark.parametrize("board", BOARDS)
def test_instruction_budget(
    board: str, images: dict[str, Path], recorded: dict[tuple[str, str], Recorded]
) -> None:
    """Exact counts: every step that stays ARMED <= 50 instructions (so the ARMED mean
    too), no step above 80 (the ARMED -> DETECTED step is the dearest)."""
    segments = []
    for signal in THRESHOLDS:
        rec = recorded["psmeid", signal]
        params = TriggerParams(
            detector_signal=signal, threshold=THRESHOLDS[signal], stuck_samples=3, debounce=4
        )
        segments.append(Segment.of(params, rec.ticks, rec.values))
        segments.extend(
            Segment.of(params, *PERTURBATIONS[name](rec.ticks, rec.values, seed=1))
            for name in sorted(PERTURBATIONS)
        )
    quiet = read_run(ROOT / "bags" / "noslam")  # noise only: ARMED throughout
    for signal in THRESHOLDS:
        params = TriggerParams(detector_signal=signal, threshold=THRESHOLDS[signal])
        segments.append(Segment.of(params, quiet.sample_index, getattr(quiet, signal)))
    ic = count_instructions(segments, board=board)
    after = [int(s) for s in expected_records(segments)["state"]]
    stays_armed = [
        n
        for n, b, a in zip(ic.per_call, ic.state_before, after, strict=True)
        if b == a == STATE_ARMED
    ]
    armed = ic.in_states([STATE_ARMED])
    assert len(stays_armed) > 2000
    assert max(stays_armed) <= 50
    assert sum(armed) / len(armed) <= 50
    assert ic.worst <= 80
    assert min(ic.per_call) >= 10  # not vacuous: every call runs the tick checks
    assert ic.mean_in([STATE_ARMED, STATE_DETECTED]) > ic.mean_in([STATE_RELEASED])


@pytest.mark.parametrize("board", BOARDS)
def test_deadline_slack_at_100_khz_and_release_output(
    board: str, images: dict[str, Path], recorded: dict[tuple[str, str], Recorded]
) -> None:
    rec = recorded["psmeid", "wave_force"]
    seg = Segment.of(TriggerParams(), rec.ticks, rec.values)
    status, out = run_table([seg], board=board)
    assert status == 0 and out.status == "ok"
    stats = slack_stats(out.records["slack"])
    assert stats.samples == rec.ticks.size
    assert 0 < stats.min_us <= stats.p01_us <= stats.median_us < stats.period_us
    # the release output: off before the release sample, on from it (LED0 bit 0)
    k_rel = int(np.nonzero(out.records["action"] == ACTION_RELEASE)[0][0])
    assert not out.records["flags"][:k_rel].any() and out.records["flags"][k_rel:].all()
    assert out.leds == 1  # release on, fault flag off


def _release_then(kind: str, board: str, rec: Recorded, at: int) -> tuple[int, object]:
    seg = Segment.of(TriggerParams(), rec.ticks, rec.values)
    return run_table([seg], board=board, inject=kind, inject_at=at)


@pytest.mark.parametrize("board", BOARDS)
@pytest.mark.parametrize(
    ("kind", "exit_status", "why"),
    [("overrun", 3, "deadline"), ("hang", 71, "watchdog"), ("busfault", 70, "cpu_fault")],
)
def test_failsafe_without_a_debugger(
    board: str,
    kind: str,
    exit_status: int,
    why: str,
    images: dict[str, Path],
    recorded: dict[tuple[str, str], Recorded],
) -> None:
    """A missed deadline, a hung sample interrupt (watchdog NMI) and a CPU fault each end
    in the fail-safe state: release output off, fault flag on, no further step. Injected
    after the release (k = 31), so the output is seen switched off."""
    status, out = _release_then(kind, board, recorded["psmeid", "wave_force"], 40)
    assert status == exit_status
    assert out.status == why
    assert out.leds == 2  # fault flag on, release off
    assert out.status_at == 40
    stepped = out.records.size
    assert stepped == (41 if kind == "overrun" else 40)
    assert out.records["flags"][31:stepped].all()  # it was on until the fault


def test_bad_job_parameters_fail_safe(images: dict[str, Path]) -> None:
    from psmeid_ros.firmware import job as j

    seg = Segment.of(TriggerParams(), np.arange(3, dtype=np.uint64), [0.0, 3.0, 3.0])
    orig = j.c_params
    try:
        j.c_params = lambda p: (0, 0x40000000, 0, 28, 2, 0)  # debounce 0: trigger_init refuses
        status, out = run_table([seg], board="mps2-an385")
    finally:
        j.c_params = orig
    assert (status, out.status, out.records.size, out.leds) == (3, "bad_job", 0, 2)


def test_release_output_is_the_fpgaio_led_register(images: dict[str, Path]) -> None:
    """The out header's LED0 value is read back from the FPGAIO register QEMU models: a run
    that never releases leaves it 0."""
    seg = Segment.of(TriggerParams(), np.arange(50, dtype=np.uint64), np.zeros(50))
    status, out = run_table([seg], board="mps2-an386")
    assert (status, out.leds, int(out.records["flags"].sum())) == (0, 0, 0)
    proc = subprocess.run(
        ["arm-none-eabi-objdump", "-d", str(images["mps2-an385"])],
        capture_output=True,
        text=True,
        check=True,
    )
    assert "40028000" in proc.stdout or "0x40028000" in proc.stdout


def test_production_build_has_no_semihosting(images: dict[str, Path], tmp_path: Path) -> None:
    """-DBOARD_NO_SEMIHOSTING links no `bkpt` at all (on hardware without a debugger a
    semihosting call would fault); the QEMU test image has them."""
    fw = ROOT / "firmware"
    elf = tmp_path / "prod.elf"
    subprocess.run(
        [
            "arm-none-eabi-gcc", "-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard",
            "-mfpu=fpv4-sp-d16", "-O2", "-ffreestanding", "-fno-tree-loop-distribute-patterns",
            "-DBOARD_NO_SEMIHOSTING", "-T", str(fw / "board" / "mps2.ld"), "-nostdlib",
            "-nostartfiles", "-Wl,--gc-sections", str(fw / "board" / "startup.c"),
            str(fw / "board" / "app.c"), str(fw / "trigger.c"), "-lgcc", "-o", str(elf),
        ],
        check=True,
        timeout=120,
    )  # fmt: skip

    def disasm(path: Path) -> str:
        return subprocess.run(
            ["arm-none-eabi-objdump", "-d", str(path)], capture_output=True, text=True, check=True
        ).stdout

    assert "bkpt" not in disasm(elf)
    assert "bkpt" in disasm(images["mps2-an386"])
