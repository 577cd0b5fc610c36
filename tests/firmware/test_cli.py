"""``psmeid firmware``: the verbs, the trigger-test flag names, the measure JSON keys."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _psmeid(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "psmeid_ros.cli", "firmware", *args],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )


def test_measure_json_per_core(cross_toolchain: None) -> None:
    proc = _psmeid("measure", "--json")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert set(out) == {"cortex-m3", "cortex-m4f"}
    for d in out.values():
        assert d["armed_mean_instructions"] <= 50 and d["worst_instructions"] <= 80
        assert 0 < d["code_bytes"] < 1024
        assert 0 < d["slack_min_us"] <= d["slack_p99_us"] < d["period_us"] == 10.0
    # docs/firmware.md shows these figures: under -icount they are exact and repeatable
    doc = (ROOT / "docs" / "firmware.md").read_text()
    for core, d in out.items():
        board = "mps2-an385" if core == "cortex-m3" else "mps2-an386"
        row = f"| {core} ({board}) | {d['armed_mean_instructions']:g} | "
        row += f"{d['armed_max_instructions']} | {d['worst_instructions']} | "
        row += f"{d['mean_instructions']:.1f} |"
        assert row in doc, row
        slack = f"| {core} | {d['slack_min_us']:.2f} us | {d['slack_p99_us']:.2f} us | "
        slack += f"{d['slack_median_us']:.2f} us | {d['slack_min_instructions']:.0f} |"
        assert slack in doc, slack
    assert f"{out['cortex-m3']['code_bytes']} bytes of code on the M3" in doc
    assert f"{out['cortex-m4f']['code_bytes']} on the M4F" in doc
    # README's firmware paragraph quotes the M3's figures
    m3 = out["cortex-m3"]
    readme = " ".join((ROOT / "README.md").read_text().split())
    for text in (
        f"{m3['code_bytes']} bytes of code on a Cortex-M3 ({out['cortex-m4f']['code_bytes']} on "
        "the M4F)",
        f"at most {m3['worst_instructions']} instructions for the slowest step",
        f"at least {m3['slack_min_us']:.2f} µs before the next {m3['period_us']:g} µs sample",
        f"emulated {m3['core_clock_mhz']:g} MHz core",
    ):
        assert text in readme, text


def test_stream_and_pil_equal_python_on_a_perturbed_bag(cross_toolchain: None) -> None:
    bag = str(ROOT / "bags" / "psmeid")
    for verb in ("stream", "pil"):
        proc = _psmeid(
            verb,
            "--bag",
            bag,
            "--perturb",
            "drop",
            "--seed",
            "1",
            "--max-gap",
            "1",
            "--stuck-samples",
            "3",
            "--json",
        )
        assert proc.returncode == 0, proc.stderr
        out = json.loads(proc.stdout)
        assert all(d["identical"] and d["samples"] > 900 for d in out.values()), out


def test_bad_flag_value_one_line_exit_2() -> None:
    proc = _psmeid("stream", "--debounce", "0", "--board", "mps2-an385")
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "debounce" in proc.stderr


def test_trigger_backend_is_validated() -> None:
    import pytest

    from psmeid_ros.errors import ParameterError
    from psmeid_ros.params.nodes import TriggerSettings

    assert TriggerSettings.from_mapping({"backend": "firmware"}).backend == "firmware"
    assert TriggerSettings.from_mapping({}).backend == "python"
    with pytest.raises(ParameterError, match="'backend' = 'fpga'"):
        TriggerSettings.from_mapping({"backend": "fpga"}, "--set")
    with pytest.raises(ParameterError, match="firmware_board"):
        TriggerSettings.from_mapping({"firmware_board": "lm3s6965evb"})
    proc = subprocess.run(
        [sys.executable, "-m", "psmeid_ros.cli", "run", "--out", "/tmp/x", "--trigger", "fpga"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert proc.returncode == 2 and "--trigger" in proc.stderr


def test_pil_board_fail_safe_is_an_error(cross_toolchain: None) -> None:
    """In the loop, a missed deadline and a hung sample interrupt (watchdog) each come back
    as the board's 'F' frame: FirmwareError naming the reason, QEMU's exit status 3 / 71."""
    import pytest

    from psmeid_ros.errors import FirmwareError
    from psmeid_ros.firmware.pil import PilBoard
    from psmeid_ros.trigger.core import TriggerParams

    for kind, why, status in (("overrun", "deadline", 3), ("hang", "watchdog", 71)):
        board = PilBoard(TriggerParams(), board="mps2-an385", inject=kind, inject_at=5)
        for k in range(5):
            board.step(k, 0.5)
        with pytest.raises(FirmwareError, match=f"fail-safe \\({why}\\) at sample 5"):
            board.step(5, 0.5)
        assert board.close() == status
