"""``psmeid demo``: the three dampers through the suite, compared from their bags."""

from __future__ import annotations

import json
from pathlib import Path

from psmeid_ros.bag import read_run
from tests.ros.conftest import PARAMS, psmeid


def _normal(text: str) -> list[str]:
    """Demo output without what varies run to run: wall times, output paths, progress."""
    import re

    out = []
    for raw in text.splitlines():
        if raw.startswith(("running ", "$ ")):
            continue
        line = re.sub(r"wall \d+\.\d+ s", "wall <s>", raw)
        line = re.sub(r"\[[^\]]*/bags/([\w-]+)\]", r"[<out>/bags/\1]", line)
        # the real-time run: how well the machine kept the pace varies, the release does not
        line = re.sub(
            r"real-time factor \d\.\d{4}, \d+ deadline", "real-time factor <x>, <n> deadline", line
        )
        line = re.sub(r"wrote \S*/summary\.json, \S*/response\.png", "wrote <out>/...", line)
        out.append(line.rstrip())
    while out and not out[0]:
        out.pop(0)
    while out and not out[-1]:
        out.pop()
    return out


def _block(doc: str, after: str) -> str:
    start = doc.index(after)
    fence = doc.index("```", start)
    body = doc[doc.index("\n", fence) + 1 :]
    return body[: body.index("```")]


def test_demo_compares_three_recorded_runs(ros_env: dict[str, str], tmp_path: Path) -> None:
    out = tmp_path / "demo"
    proc = psmeid(["demo", "--params", str(PARAMS), "--out", str(out), "--in-process"], ros_env)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["runs"]) == {"none", "pmeid", "psmeid"}
    for damper, info in summary["bags"].items():
        run = read_run(info["bag_path"])
        assert run.complete and info["samples_recorded"] == run.n_samples == 1001
        assert info["max_rel_dev_tip_acc_vs_offline"] <= 1e-9, damper
    runs = summary["runs"]
    assert runs["none"]["acc_ratio"] == 1.0
    assert runs["psmeid"]["acc_ratio"] < 0.8 < runs["pmeid"]["acc_ratio"]
    assert summary["bags"]["psmeid"]["release_applied_time_s"] is not None
    assert summary["bags"]["none"]["release_applied_time_s"] is None
    # the real-time run (paced at real-time factor 1, one process): released on time
    rt = summary["realtime"]
    assert rt["release_lateness_samples"] == 0 and rt["command_slack_samples"] > 0
    assert abs(rt["acc_ratio"] - runs["psmeid"]["acc_ratio"]) <= 0.005
    assert rt["samples_recorded"] == rt["samples_published"] == 1001
    png = (out / "response.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000
    table = proc.stdout.splitlines()
    assert any(line.split()[:1] == ["psmeid"] for line in table)
    # README and docs/ros.md show this output (wall times and paths aside)
    printed = _normal(proc.stdout)
    repo = Path(__file__).resolve().parents[2]
    readme = _normal(_block((repo / "README.md").read_text(), "`make demo` (real output"))
    assert readme == printed
    ros = _normal(_block((repo / "docs" / "ros.md").read_text(), "`psmeid demo` runs each damper"))
    i = printed.index(ros[0])
    assert printed[i : i + len(ros)] == ros
