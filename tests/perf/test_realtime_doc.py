"""docs/performance.md's real-time tables (and README's) are the committed benchmark results,
rendered by the benchmark's own functions (so the documents cannot drift from the JSON)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def _benchmark():
    spec = importlib.util.spec_from_file_location(
        "realtime_bench", REPO / "benchmarks" / "realtime.py"
    )
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_performance_doc_shows_the_committed_realtime_results():
    bench = _benchmark()
    results = json.loads((REPO / "benchmarks" / "results-realtime.json").read_text())
    doc = (REPO / "docs" / "performance.md").read_text()
    for render in (bench.table, bench.pacing_table, bench.costs_table, bench.floor_table):
        assert render(results) in doc, render.__name__
    # README shows the main table of the same run
    assert bench.table(results) in (REPO / "README.md").read_text()
    # and the results are a full run: every configuration, the floor, the call costs
    assert len(results["sustained"]) == len(results["slams"]) == len(results["lockstep"]) == 12
    assert [r["samples_per_message"] for r in results["dds_floor"]] == [10, 20, 50]
    assert results["costs"]["plant_c_kernel"] == "c"
