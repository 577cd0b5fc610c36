"""The tables of ``benchmarks/run.py`` shown in README and docs/performance.md are what the
benchmark prints from its committed results (``results.json``, ``results-amd-epyc.json``),
and the numbers the prose quotes from them are those results."""

from __future__ import annotations

import contextlib
import importlib.util
import io
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

REPO = Path(__file__).resolve().parents[2]
README = (REPO / "README.md").read_text(encoding="utf-8")
PERFORMANCE = (REPO / "docs" / "performance.md").read_text(encoding="utf-8")
FIX = "run .venv/bin/python benchmarks/run.py and paste its table, or fix the prose"


def _bench(monkeypatch: pytest.MonkeyPatch) -> Any:
    monkeypatch.syspath_prepend(str(REPO / "benchmarks"))  # print_table imports logger_flood
    spec = importlib.util.spec_from_file_location("run_bench", REPO / "benchmarks" / "run.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, "run_bench", mod)  # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


def _results(name: str) -> dict[str, Any]:
    return json.loads((REPO / "benchmarks" / name).read_text())


def _printed(bench: Any, results: dict[str, Any]) -> list[str]:
    """``print_table`` without the per-mode section (its own table in the docs) and the
    machine line (said in the prose above each table)."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        bench.print_table(results)
    lines, skip = [], False
    for line in out.getvalue().strip().splitlines():
        if line.startswith("== Cost per mode kept"):
            skip = True
        elif skip and not line:
            skip = False
            continue
        if not skip and not line.startswith("machine: "):
            lines.append(line)
    while lines and not lines[-1]:
        lines.pop()
    return lines


def _shown(doc: str, after: str) -> list[str]:
    """The fenced block of ``doc`` that starts with the table's first heading after ``after``."""
    start = doc.index("== Single configuration", doc.index(after))
    return doc[start : doc.index("```", start)].strip().splitlines()


@pytest.mark.parametrize(
    ("results", "doc", "after"),
    [
        ("results.json", PERFORMANCE, "## The full table"),
        ("results-amd-epyc.json", README, "The table of `.venv/bin/python benchmarks/run.py"),
    ],
)
def test_the_shown_table_is_what_the_benchmark_prints(
    monkeypatch: pytest.MonkeyPatch, results: str, doc: str, after: str
) -> None:
    assert _shown(doc, after) == _printed(_bench(monkeypatch), _results(results)), FIX


def test_the_cost_per_mode_table_is_the_amd_results() -> None:
    rows = _results("results-amd-epyc.json")["modes"]["rows"]
    section = PERFORMANCE[PERFORMANCE.index("## Cost per mode kept") :]
    section = section[: section.index("\n## ")]
    base: dict[str, float] = {}
    for n in (5, 12, 20):
        line = next(x for x in section.splitlines() if x.startswith(f"| {n} ("))
        cells = []
        for kind in ("simulate()", "Stepper loop (maps built)", "simulate_batch (64 configs)"):
            r = rows[f"{n} modes: {kind}"]
            us = r.get("us_per_step", r.get("us_per_config_step"))
            base.setdefault(kind, us)
            cells.append(f"{us:.2f} ({us / base[kind]:.2f}×)")
        hz = rows[f"{n} modes: simulate()"]["highest_mode_hz"]
        where = f"{hz:.0f} Hz" if hz < 1e3 else f"{hz / 1e3:.1f} kHz"
        assert line == f"| {n} ({where}) | " + " | ".join(cells) + " |", FIX


def test_readme_quotes_the_committed_results() -> None:
    """README's performance paragraph: each figure it takes from ``results.json``."""
    res = _results("results.json")
    rows, ros, batch = res["single"]["rows"], res["ros"], res["batch"]
    start = README.index("## Performance")
    text = " ".join(README[start : README.index("More modes", start)].split())
    lib = rows["library simulate()"]["us_per_step"]
    rk45 = rows["solve_ivp RK45 rtol=1e-06 atol=1e-06"]["us_per_step"]
    one = ros["in one process (EventsExecutor)"]["samples_per_s"]
    three = ros["three processes"]["samples_per_s"]
    chunk = batch["batched simulate_batch (64 configs, chunk 64)"]["config_steps_per_s"]
    quoted = [
        f"at {lib:.2f} µs per step cold",
        f"and {rows['library Stepper loop (maps built)']['us_per_step']:.2f} µs per step in the "
        "steady state",
        f"stage-by-stage loop: {rows['plain numpy stage-by-stage DP5']['us_per_step']:.0f} µs",
        f"{rk45 / lib:.0f}× faster than `solve_ivp(RK45, rtol=1e-6)`",
        f"{chunk / 1e6:.1f} M configuration-steps per second batched",
        f"at {round(one, -2):,.0f} samples/s in one process",
        f"and {round(three, -2):,.0f} across three processes",
    ]
    missing = [q for q in quoted if q not in text]
    assert not missing, (missing, FIX)


def _flood_rates(res: dict[str, Any]) -> list[float]:
    """Achieved source rates of the logger flood, msg/s, in the order of the runs."""
    return [r["achieved_rate_msg_per_s"] for r in res["ros"]["logger_flood"]["runs"]]


def test_the_lockstep_and_flood_figures_quoted_are_the_committed_results() -> None:
    """README's AMD EPYC paragraph and docs/ros.md's performance list quote both files."""
    intel, amd = _results("results.json"), _results("results-amd-epyc.json")
    ros_doc = (REPO / "docs" / "ros.md").read_text(encoding="utf-8")
    ros_text = " ".join(ros_doc[ros_doc.index("## Performance") :].split())
    start = README.index("Those numbers are from an Intel Xeon")
    amd_text = " ".join(README[start : README.index("```", start)].split())
    one, three = "in one process (EventsExecutor)", "three processes"
    rows, batch = amd["single"]["rows"], amd["batch"]
    lib = rows["library simulate()"]["us_per_step"]
    rk45 = rows["solve_ivp RK45 rtol=1e-06 atol=1e-06"]["us_per_step"]
    chunk = batch["batched simulate_batch (64 configs, chunk 64)"]["config_steps_per_s"]
    fast_amd = _flood_rates(amd)[1:]  # the 50,000 msg/s schedule and the unpaced source
    quoted = {
        "docs/ros.md": (
            ros_text,
            [
                f"{intel['ros'][one]['samples_per_s']:,.0f} samples/s in the committed",
                f"{intel['ros'][three]['samples_per_s']:,.0f} samples/s in the committed results",
                f"{amd['ros'][one]['samples_per_s']:,.0f} samples/s in one process",
                f"{amd['ros'][three]['samples_per_s']:,.0f} across three processes",
                f"reaches only {round(min(fast_amd), -2):,.0f}–{round(max(fast_amd), -2):,.0f}"
                " msg/s",
            ],
        ),
        "README.md": (
            amd_text,
            [
                f"({lib:.2f} µs/step, {rk45 / lib:.0f}× RK45, {chunk / 1e6:.1f} M",
                f"{round(amd['ros'][one]['samples_per_s'], -3):,.0f} samples/s in one process",
                f"{round(amd['ros'][three]['samples_per_s'], -2):,.0f} across three processes",
                f"reaches only {round(min(fast_amd), -3):,.0f}–{round(max(fast_amd), -3):,.0f}"
                " msg/s",
            ],
        ),
    }
    for doc, (text, figures) in quoted.items():
        missing = [q for q in figures if q not in text]
        assert not missing, (doc, missing, FIX)


def test_importing_the_benchmark_keeps_the_importing_process(tmp_path: Path) -> None:
    """With OpenBLAS overrides in the environment the benchmark re-executes itself without
    them, but only as the command: a process importing it (these tests) is not replaced."""
    script = REPO / "benchmarks" / "run.py"
    code = "\n".join(
        [
            "import importlib.util, sys",
            "print('before', flush=True)",
            f"sys.path.insert(0, {str(script.parent)!r})",
            f"spec = importlib.util.spec_from_file_location('run_bench', {str(script)!r})",
            "mod = importlib.util.module_from_spec(spec)",
            "sys.modules['run_bench'] = mod",
            "spec.loader.exec_module(mod)",
            "print('after', mod.REMOVED_ENV, flush=True)",
        ]
    )
    env = {**os.environ, "OPENBLAS_CORETYPE": "Haswell", "OPENBLAS_L2_SIZE": "512"}
    env.pop("PSMEID_BENCH_REEXEC", None)
    proc = subprocess.run(
        [sys.executable, "-c", code],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines() == ["before", "after {}"], proc.stdout
