"""Every PNG the project writes is readable at a glance: at least 120 dpi and 900 px wide,
titled (read back from the file's header with PIL), the dampers in distinct line styles."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import pytest

from psmeid_ros.analysis import figures, plots
from psmeid_ros.analysis.png import MIN_DPI, MIN_WIDTH_PX, save_png

from .conftest import ROOT


def assert_readable(png: Path) -> None:
    """``png``'s header: width, resolution and the Title text chunk."""
    from PIL import Image

    with Image.open(png) as im:
        assert im.format == "PNG", png
        assert im.size[0] >= MIN_WIDTH_PX, (png, im.size)
        dpi = im.info.get("dpi")
        assert dpi is not None and round(dpi[0]) >= MIN_DPI, (png, dpi)  # pHYs: px per metre
        assert im.info.get("Title", "").strip(), f"{png} has no title"


def _psmeid(*args: str) -> None:
    """One command of the CLI in this process (the figures need no process of their own)."""
    from psmeid_ros.cli import main

    assert main(list(args)) == 0, args


def test_simulate_sweep_convergence_and_compare_pngs(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(ROOT)
    _psmeid("simulate", "--out", str(tmp_path / "sim"))
    _psmeid("sweep", "--param", "x_d", "--values", "0.2", "0.3", "--out", str(tmp_path / "sw"))
    _psmeid(
        "convergence", "--modes", "3", "5", "--elements", "12", "16", "--out", str(tmp_path / "cv")
    )
    _psmeid("compare", "bags/none", "bags/psmeid", "--out", str(tmp_path / "cmp"))
    written = sorted(tmp_path.rglob("*.png"))
    names = [p.relative_to(tmp_path).as_posix() for p in written]
    assert names == [
        "cmp/overlay.png",
        "cv/bandwidth.png",
        "cv/convergence.png",
        "cv/srs.png",
        "sim/response.png",
        "sw/x_d.png",
    ]
    for png in written:
        assert_readable(png)


def test_realtime_benchmark_plot(tmp_path: Path) -> None:
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import realtime_render
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))
    results = json.loads((ROOT / "benchmarks" / "results-realtime.json").read_text())
    realtime_render.plot(results["slams"], tmp_path / "lateness.png")
    assert_readable(tmp_path / "lateness.png")


def test_a_figure_without_a_title_is_refused(tmp_path: Path) -> None:
    fig, ax = plt.subplots(figsize=(4, 3))
    ax.plot([0, 1], [0, 1])
    with pytest.raises(ValueError, match="no title"):
        save_png(fig, tmp_path / "x.png")
    assert not (tmp_path / "x.png").exists()
    fig, ax = plt.subplots(figsize=(4, 3))  # narrow: the resolution rises to 900 px
    ax.set_title("narrow")
    assert_readable(save_png(fig, tmp_path / "y.png"))


def test_none_and_pmeid_differ_in_line_style() -> None:
    """PMEID's curve lies on "none"'s: a distinct style keeps both visible."""
    for table in (figures.LINESTYLES, plots.LINESTYLES):
        assert table["none"] != table["pmeid"]
    assert len(set(figures.MARKERS.values())) == 3
