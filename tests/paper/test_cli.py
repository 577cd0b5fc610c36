"""``psmeid sweep`` and ``psmeid paper`` end to end (real command lines, files read back)."""

from __future__ import annotations

import csv
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from psmeid_ros.analysis.sweep import SWEEP_COLUMNS
from psmeid_ros.cli import main

from .conftest import PAPER_YAML, ROOT
from .test_figures import assert_readable

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def psmeid(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "psmeid_ros.cli", *args],
        check=False,
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=180,
    )


def read_csv(path):
    with Path(path).open(newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def test_sweep_values_writes_csv_and_png(tmp_path):
    proc = psmeid(
        "sweep", "--params", str(PAPER_YAML), "--param", "damper_mass_ratio",
        "--values", "0.01", "0.1", "--out", str(tmp_path), "--workers", "2", "--no-progress",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    rows = read_csv(tmp_path / "damper_mass_ratio.csv")
    assert tuple(rows[0]) == SWEEP_COLUMNS
    assert [(r["value"], r["damper"]) for r in rows] == [
        ("0.01", "pmeid"), ("0.01", "psmeid"), ("0.1", "pmeid"), ("0.1", "psmeid"),
    ]  # fmt: skip
    assert (tmp_path / "damper_mass_ratio.png").read_bytes()[:8] == PNG_MAGIC
    # The printed table carries the CSV's ratios, raw and band-limited.
    for r in rows:
        assert f"{float(r['acc_ratio']):.4g}" in proc.stdout
        assert f"{float(r['acc_ratio_band']):.4g}" in proc.stdout
        assert float(r["acc_bandwidth_hz"]) == 1000.0
    # the summary rests on the band-limited ratio first, the raw peak beside it
    assert "PSMEID beats PMEID (1000 Hz band) for damper_mass_ratio in 0.01..0.1\n" in proc.stdout
    assert "PSMEID beats PMEID (raw peak) for damper_mass_ratio in 0.01..0.1\n" in proc.stdout
    assert proc.stdout.index("(1000 Hz band) for") < proc.stdout.index("(raw peak) for")
    assert proc.stderr == ""  # no progress bar when stderr is not a terminal


def test_sweep_range_reports_the_release_delay_budget(tmp_path):
    proc = psmeid(
        "sweep", "--param", "release_delay_factor", "--range", "0", "0.4", "5",
        "--damper", "pmeid", "--damper", "psmeid", "--out", str(tmp_path), "--no-plot",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    rows = read_csv(tmp_path / "release_delay_factor.csv")
    assert [r["value"] for r in rows[::2]] == ["0", "0.1", "0.2", "0.3", "0.4"]
    assert not (tmp_path / "release_delay_factor.png").exists()
    for which in ("1000 Hz band", "raw peak"):
        m = re.search(
            rf"PSMEID beats PMEID \({which}\) for release_delay_factor in 0\.\.([0-9.]+)\n",
            proc.stdout,
        )
        assert m, proc.stdout
        assert 0.1 < float(m.group(1)) < 0.3
    # the band-limited budget is the crossing of the CSV's band columns
    band = {(r["value"], r["damper"]): float(r["acc_ratio_band"]) for r in rows}
    below = [v for v in ("0", "0.1", "0.2", "0.3", "0.4") if band[v, "psmeid"] < band[v, "pmeid"]]
    assert below == ["0", "0.1", "0.2"], band
    lowest = min(("0", "0.1", "0.2", "0.3", "0.4"), key=lambda v: band[v, "psmeid"])
    assert f"psmeid: lowest ratio band {band[lowest, 'psmeid']:.4g} at release_delay_factor" in (
        proc.stdout
    )


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--param", "bogus", "--values", "1"], "parameter '--param' = 'bogus'"),
        (["--param", "damper", "--values", "none"], "parameter '--param' = 'damper'"),
        (["--param", "x_d", "--range", "0", "1", "x"], "parameter '--range'"),
        (["--param", "x_d", "--values", "0.1", "0.9"], "parameter 'x_d' = 0.9"),
        (["--param", "k_ps", "--values", "-5"], "parameter 'k_ps' = -5"),
    ],
)
def test_sweep_bad_input_is_one_line_exit_2(tmp_path, capsys, args, needle):
    """In-process through the same ``main`` as the console script (saves the start-up)."""
    rc = main(["sweep", *args, "--out", str(tmp_path / "o"), "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("psmeid: error: "), err
    assert needle in lines[0]
    assert not (tmp_path / "o").exists()  # nothing written


def test_paper_command_writes_the_report_with_every_figure(tmp_path):
    """Coarse grids (3 points per sweep) so the test stays short; same code path as the default."""
    out = tmp_path / "paper"
    proc = psmeid("paper", "--out", str(out), "--points", "3", "--no-progress")
    assert proc.returncode == 0, proc.stderr
    report = (out / "report.md").read_text(encoding="utf-8")
    images = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", report)
    names = (
        "fig4_frf", "fig5_mode_shapes", "fig6a_response_mr0.005", "fig6b_response_mr0.05",
        "fig7_forces_damper_velocity", "fig8_spectra", "fig9_mass_ratio", "fig10_position",
        "release_delay", "x_ps", "k_ps", "convergence", "bandwidth", "srs",
        "fig6_converged_mr0.005", "fig9_converged", "fig10_converged", "release_delay_converged",
    )  # fmt: skip
    assert sorted(images) == sorted(f"{n}.png" for n in names)
    for name in images:
        assert (out / name).read_bytes()[:8] == PNG_MAGIC
        assert_readable(out / name)
    # the report's link to the physics notes resolves from wherever it was written
    link = re.search(r"\[physics notes\]\(([^)]+)\)", report)
    assert link and (out / link.group(1)).resolve() == ROOT / "docs" / "physics.md"
    sweeps = ("fig9_mass_ratio", "fig10_position_mr0.005", "fig10_position_mr0.05", "release_delay")
    for name in (*sweeps, *(f"{n}_20modes" for n in sweeps), "x_ps", "k_ps"):
        assert tuple(read_csv(out / f"{name}.csv")[0]) == SWEEP_COLUMNS
    numbers = json.loads((out / "paper.json").read_text(encoding="utf-8"))
    # The report states the model's damper velocity beside the paper's 2.4 m/s.
    v = numbers["fig7"]["final_damper_velocity_m_s"]
    assert f"v_d = {v:.2f} m/s" in report and "paper: 2.4 m/s" in report
    assert numbers["table2"]["paper_hz"] == [0.0, 59.5, 192.8, 402.3, 688.0]
    assert len(numbers["frf_peaks_hz"]) == 4
    delay = numbers["findings"]["delay"]
    assert f"{delay['latest_vs_pmeid']:.3f} T_w" in report
    assert re.search(r"\| Mode 5 \| 688\.0\d\d \| 687\.93\d \| [^|]+ \| 688\.0 \|", report)
    assert f"({numbers['n_runs']} simulations" in report
    # the convergence section: the study's verdicts and the conclusions, from these runs
    variants = numbers["findings"]["variants"]
    assert list(variants) == [
        "5 modes, raw", "5 modes, 1000 Hz band", "20 modes, raw", "20 modes, 1000 Hz band",
    ]  # fmt: skip
    raw20 = variants["20 modes, raw"]["fig6"][0]["acc_ratio"]["psmeid"]
    assert raw20 > 1.2  # the raw headline does not survive more modes
    assert (
        f"| 20 modes, raw | {variants['20 modes, raw']['fig6'][0]['acc_ratio']['pmeid']:.3f}"
        in (report)
    )
    assert "## Convergence in the number of modes — which conclusions survive" in report
    # the summary leads with what converges; the raw peak comes with its caveat
    intro = report.split("## Parameters", 1)[0]
    answer = intro.index("**The converged answer**")
    assert answer < intro.index("has no converged value")
    assert re.search(r"band-limited peak tip acceleration 0\.5\d\d \(500 Hz\)", intro)
    # the two Rayleigh forms side by side on the converged model
    assert "### Rayleigh damping: elastic modes only or standard αM + βK" in report
    assert re.search(r"\| standard αM \+ βK .*\| 0\.5\d\d \| 0\.7\d\d \| 0\.9\d\d \|", report)
    assert re.search(r"\| PSMEID about halves the shock velocity .*\| survives \|", report)
    conv = numbers["convergence"]["verdicts"]
    assert any(v["metric"] == "acc_ratio" and not v["converged"] for v in conv)


def test_paper_rejects_bad_points(tmp_path, capsys):
    assert main(["paper", "--out", str(tmp_path / "o"), "--points", "1"]) == 2
    assert capsys.readouterr().err.startswith("psmeid: error: parameter '--points' = 1")
    assert not (tmp_path / "o").exists()
