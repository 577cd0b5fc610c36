"""The cross-built firmware under qemu-system-arm prints the Python core's decisions.

mps2-an385 is a Cortex-M3 (no FPU: soft-float compare, soft double->float conversion);
mps2-an386 a Cortex-M4F (hard float). Each run reads a stream file through semihosting.
"""

from __future__ import annotations

import math
import struct
import subprocess
from pathlib import Path

import numpy as np
import pytest
from numpy.typing import ArrayLike

from psmeid_ros.errors import ParameterError
from psmeid_ros.trigger import firmware as fw
from psmeid_ros.trigger.core import STATE_ARMED, STATE_DETECTED, TriggerCore, TriggerParams
from psmeid_ros.trigger.perturb import PERTURBATIONS
from tests.firmware.conftest import THRESHOLDS, Recorded

NEG_NAN = struct.unpack("<d", struct.pack("<Q", 0xFFF8000000000000))[0]


def qemu_matches_python(
    tmp_path: Path,
    name: str,
    ticks: ArrayLike,
    values: ArrayLike,
    params: TriggerParams,
    *,
    board: str = "mps2-an385",
    value_type: str = "float64",
) -> list[str]:
    stream = fw.write_stream(tmp_path / f"{name}.bin", ticks, values, value_type=value_type)
    run = fw.run_qemu(stream, params, board=board)
    assert run.returncode == 0, run.stderr
    if value_type == "float32":
        values = np.asarray(values, dtype=np.float64).astype(np.float32)
    expected = fw.decision_log(TriggerCore(params), ticks, values)
    assert run.lines == expected
    assert run.stdout.splitlines() == expected  # nothing else printed
    return run.lines


@pytest.mark.parametrize("value_type", ["float64", "float32"])
@pytest.mark.parametrize("signal", sorted(THRESHOLDS))
def test_simulated_stream_on_m3(
    an385: Path,
    recorded: dict[tuple[str, str], Recorded],
    tmp_path: Path,
    signal: str,
    value_type: str,
) -> None:
    rec = recorded["psmeid", signal]
    params = TriggerParams(detector_signal=signal, threshold=THRESHOLDS[signal])
    lines = qemu_matches_python(
        tmp_path, "psmeid", rec.ticks, rec.values, params, value_type=value_type
    )
    assert [ln.split()[3] for ln in lines[:-1]] == ["action=NONE", "action=RELEASE"]
    assert lines[-1].startswith("summary samples=1001 duplicates=0 state=RELEASED faults=0")


@pytest.mark.parametrize("name", sorted(PERTURBATIONS))
def test_perturbed_streams_on_m3(
    an385: Path, recorded: dict[tuple[str, str], Recorded], tmp_path: Path, name: str
) -> None:
    rec = recorded["none", "wave_force"]
    params = TriggerParams(max_gap=1, stuck_samples=3)
    for seed in (1, 2):
        ticks, values = PERTURBATIONS[name](rec.ticks, rec.values, seed=seed)
        qemu_matches_python(tmp_path, f"{name}{seed}", ticks, values, params)


def test_m4f_hard_float(
    an386: Path, recorded: dict[tuple[str, str], Recorded], tmp_path: Path
) -> None:
    rec = recorded["pmeid", "tip_acceleration"]
    params = TriggerParams(detector_signal="tip_acceleration", threshold=25.0)
    qemu_matches_python(tmp_path, "clean", rec.ticks, rec.values, params, board="mps2-an386")
    ticks, values = PERTURBATIONS["swap"](rec.ticks, rec.values, seed=4)
    qemu_matches_python(tmp_path, "swap", ticks, values, params, board="mps2-an386")


# Values whose float32 rounding or classification is delicate: the target's own
# double->float conversion (soft-float on both boards) must agree with the host's.
DELICATE = {
    "tie_to_even_below": [2.0 + 2.0**-23] * 3 + [0.0],
    "just_above_tie": [2.0 + 3 * 2.0**-24] * 3,
    "flt_max_rounds_down": [3.4028235677973366e38] * 3,
    "overflow_to_inf": [3.4028235677973367e38, 1.0, 1.0],
    "subnormals": [1e-45, 7e-46, 1.4e-45, -1e-45],
    "nan_both_signs_duplicated": [5.0, 5.0, math.nan, NEG_NAN, NEG_NAN, math.nan],
    "neg_inf": [3.0, -math.inf, 3.0],
}


@pytest.mark.parametrize("board", ["mps2-an385", "mps2-an386"])
@pytest.mark.parametrize("name", sorted(DELICATE))
def test_delicate_values(cross_toolchain: None, tmp_path: Path, name: str, board: str) -> None:
    values = DELICATE[name]
    ticks = np.arange(len(values), dtype=np.uint64)
    if name == "nan_both_signs_duplicated":
        ticks = np.array([0, 1, 2, 2, 3, 3], dtype=np.uint64)  # repeats: duplicates
    for threshold in (2.0, 1e-45):
        params = TriggerParams(threshold=threshold, debounce=1, delay_samples=1, stuck_samples=2)
        qemu_matches_python(tmp_path, name, ticks, values, params, board=board)


def test_random_streams_on_m3(an385: Path, tmp_path: Path) -> None:
    """Seeded random streams with gaps, repeats, backwards ticks and odd values."""
    rng = np.random.default_rng(7)
    pool = np.array([0.0, -0.0, 2.0, 3.0, math.nan, NEG_NAN, math.inf, 1e39, 1e-45, -25.0])
    for i in range(12):
        n = int(rng.integers(5, 200))
        deltas = rng.choice([0, 1, 1, 1, 1, 2, 3, 4, -1], size=n)
        ticks = (np.maximum(np.cumsum(deltas), 0) + 2**62).astype(np.uint64)
        values = np.where(rng.random(n) < 0.2, rng.choice(pool, size=n), rng.normal(2.0, 2.0, n))
        params = TriggerParams(
            detector_signal=("wave_force", "tip_acceleration")[i % 2],
            threshold=float(rng.choice([1.0, 2.0, 2.5])),
            debounce=int(rng.integers(1, 4)),
            delay_samples=int(rng.integers(0, 10)),
            max_gap=int(rng.integers(0, 4)),
            stuck_samples=int(rng.integers(0, 4)),
        )
        qemu_matches_python(tmp_path, f"random{i}", ticks, values, params)


def test_instructions_per_sample_within_budget(
    an385: Path, an386: Path, recorded: dict[tuple[str, str], Recorded], tmp_path: Path
) -> None:
    """Exact instruction counts of trigger_step from QEMU's exec log, against the 1000
    cycles per sample of 100 kHz on a 100 MHz core (instructions, not cycles: QEMU has no
    cycle model; Cortex-M3/M4 need about 1-3 cycles per instruction)."""
    rec = recorded["psmeid", "wave_force"]
    stream = fw.write_stream(tmp_path / "psmeid.bin", rec.ticks, rec.values)
    params = TriggerParams()
    for board in ("mps2-an385", "mps2-an386"):
        ic = fw.count_instructions(stream, params, board=board)
        assert len(ic.per_call) == rec.ticks.size
        assert ic.budget == 1000.0
        # Every call runs the tick checks and the bookkeeping: a floor well above zero.
        assert min(ic.per_call) >= 20
        assert ic.worst < ic.budget / 3  # room for 3 cycles per instruction
        assert ic.loop_per_sample < ic.budget / 3
        # The detection path (ARMED/DETECTED) costs more than the terminal early exit.
        assert ic.mean_in((STATE_ARMED, STATE_DETECTED)) > ic.mean_in((2,))


def test_code_size(an385: Path, an386: Path) -> None:
    for board in ("mps2-an385", "mps2-an386"):
        size = fw.code_size(board)
        assert 0 < size.trigger_step_bytes < size.trigger_text < 2048
        assert size.image_text < 32 * 1024  # nano newlib + semihosting stdio included
        assert size.image_bss < 8 * 1024


def test_bad_arguments_and_stream_exit_codes(an385: Path, tmp_path: Path) -> None:
    good = fw.write_stream(tmp_path / "ok.bin", np.arange(3, dtype=np.uint64), [0.0, 3.0, 3.0])
    cmd = fw._qemu_command("mps2-an385", an385, good.name, ["0", "0x40000000", "0"])
    proc = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2  # too few arguments
    zero_debounce = ["0", "0x40000000", "0", "28", "2", "0"]
    cmd = fw._qemu_command("mps2-an385", an385, good.name, zero_debounce)
    proc = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    bad = tmp_path / "bad.bin"
    bad.write_bytes(good.read_bytes()[:-3])  # truncated last record
    run = fw.run_qemu(bad, TriggerParams())
    assert run.returncode == 1
    assert run.lines == []
    (tmp_path / "junk.bin").write_bytes(b"not a stream at all")
    assert fw.run_qemu(tmp_path / "junk.bin", TriggerParams()).returncode == 1
    assert fw.run_qemu(tmp_path / "missing.bin", TriggerParams()).returncode == 1
    with pytest.raises(ParameterError, match="spaces"):
        fw.run_qemu(tmp_path / "a b.bin", TriggerParams())


def test_fault_handler_exits_qemu(cross_toolchain: None, tmp_path: Path) -> None:
    """A bus fault in main ends QEMU through the semihosting fault handler (status 70),
    instead of a hang or a lockup."""
    src = tmp_path / "fault.c"
    src.write_text(
        "#include <stdint.h>\nint main(void) { return (int)*(volatile uint32_t *)0xfffffff0u; }\n"
    )
    elf = tmp_path / "fault.elf"
    board = fw.FIRMWARE_DIR / "board"
    subprocess.run(
        [
            "arm-none-eabi-gcc",
            "-mcpu=cortex-m3",
            "-mthumb",
            "-O2",
            "-T",
            str(board / "mps2.ld"),
            "--specs=nano.specs",
            "--specs=rdimon.specs",
            str(board / "startup.c"),
            str(src),
            "-o",
            str(elf),
        ],
        check=True,
        timeout=60,
    )
    cmd = fw._qemu_command("mps2-an385", elf, "x", [])
    proc = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 70
    assert "firmware: fault: HardFault" in proc.stdout + proc.stderr


@pytest.mark.parametrize("bag", ["psmeid", "noslam", "twoslam"])
def test_reference_bag_streams_on_m3(an385: Path, tmp_path: Path, bag: str) -> None:
    # a recorded stream, converted by the project's own command, decided on the target
    stream = tmp_path / f"{bag}.bin"
    root = Path(__file__).resolve().parents[2]
    assert fw.main(["stream", str(stream), "--bag", str(root / "bags" / bag)]) == 0
    ticks, values = fw.read_stream(stream)
    ref_ticks, ref_values = fw.bag_stream(root / "bags" / bag)
    np.testing.assert_array_equal(ticks, ref_ticks)
    np.testing.assert_array_equal(values, ref_values)
    params = TriggerParams()
    lines = qemu_matches_python(tmp_path, bag, ticks, values, params)
    released = [ln for ln in lines if "action=RELEASE" in ln]
    assert len(released) == (0 if bag == "noslam" else 1)
