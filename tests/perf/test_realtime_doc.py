"""docs/performance.md's real-time tables (and README's) are the committed benchmark results,
rendered by the benchmark's own functions (benchmarks/realtime_render.py), so the documents
cannot drift from the JSON."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, REPO / "benchmarks" / f"{name}.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _benchmark():
    """The render module (tables, prose, docs): it runs nothing."""
    return _load("realtime_render")


def _results() -> dict:
    return json.loads((REPO / "benchmarks" / "results-realtime.json").read_text())


def test_performance_doc_shows_the_committed_realtime_results():
    bench = _benchmark()
    results = _results()
    for rel, blocks in bench.doc_blocks(results).items():
        shown = bench.rendered_blocks((REPO / rel).read_text())
        assert set(shown) == set(blocks), rel
        for name, text in blocks.items():
            assert shown[name] == text, (
                f"{rel} '{name}': run .venv/bin/python benchmarks/realtime_render.py"
            )
    # and the results are a full run: every configuration, the floor, the call costs
    assert len(results["sustained"]) == len(results["slams"]) == len(results["lockstep"]) == 12
    assert [r["samples_per_message"] for r in results["dds_floor"]] == [10, 20, 50]
    assert results["costs"]["plant_c_kernel"] == "c"


def test_the_causal_block_is_a_full_run_of_the_causal_sections():
    """The causal block (docs/performance.md) comes from a full run of ``--sections
    causal,converged,load``: 20 slams a row, the converged model's 1 s run and 100 slams,
    and each three-process row with its nodes' CPU per message."""
    causal = json.loads((REPO / "benchmarks" / "results-realtime-causal.json").read_text())
    rows = causal["causal_three"]
    assert [r["samples_per_message"] for r in rows] == [1, 5, 10, 25]
    assert all(r["episodes"] == 20 and r["pacing"] == "causal" for r in rows)
    assert all(set(r["cpu"]["us_per_message"]) == {"plant", "trigger", "logger"} for r in rows)
    conv = causal["converged"]
    assert conv["sustained"]["t_end_s"] == 1.0 and conv["slams"]["episodes"] == 100
    assert conv["sustained"]["samples"] == conv["sustained"]["samples_recorded"] == 100_001
    assert len(causal["under_load"]["rows"]) == 4


def test_the_prose_judges_by_the_numbers():
    """The generated "against the targets" text says met / not met from the data: the
    committed run's judgements, and each turned by changing the one number it rests on."""
    import copy

    bench = _benchmark()
    results = _results()
    text = bench.targets_text(results)
    d = next(
        e for e in results["slams"] if (e["processes"], e["samples_per_message"]) == bench.DEFAULT
    )
    default_ok = bench._slams_ok(d)
    assert (f"(the default of a paced run): {'met' if default_ok else 'not met'}**") in " ".join(
        text.split()
    )
    # one slam late by more than 10 samples: the default configuration's target is not met
    worse = copy.deepcopy(results)
    w = next(
        e for e in worse["slams"] if (e["processes"], e["samples_per_message"]) == bench.DEFAULT
    )
    w["late_max"] = bench.TARGET_LATE_MAX + 1
    assert "(the default of a paced run): not met**" in " ".join(bench.targets_text(worse).split())
    # no three-process run keeps 0.99 with every sample: the sustained target is not met
    worse = copy.deepcopy(results)
    for r in worse["sustained"]:
        if r["processes"] == "three processes":
            r["achieved_real_time_factor"] = 0.98
    flat = " ".join(bench.targets_text(worse).split())
    assert "over 1 s, three processes: not met**;" in flat
    # the plant over 1 µs per sample
    worse = copy.deepcopy(results)
    worse["costs"]["plant_c_us_per_sample_steady"] = 1.5
    assert "steady state: not met**: 1.50 µs" in " ".join(bench.targets_text(worse).split())
    # every number of the README paragraph comes from the results
    summary = " ".join(bench.summary_text(results).split())
    assert f"{d['on_time']} of {d['episodes']} slams are released" in summary
    assert f"{results['costs']['plant_c_us_per_sample_steady']:.2f} µs per sample" in summary


def test_the_measurement_cli_renders_through_the_render_module():
    """benchmarks/realtime.py (the measurement) loads, and its ``--render-docs`` and its
    printed tables are the render module's."""
    bench = _load("realtime")
    render = REPO / "benchmarks" / "realtime_render.py"
    for fn in (bench.render_main, bench.table, bench.plot):
        assert Path(fn.__code__.co_filename) == render, fn
    assert bench.DEFAULT in bench.HUNDRED


def test_the_causal_prose_quotes_the_two_committed_runs():
    """The prose under the causal table quotes figures of the committed run (the VM at its
    faster speed) and of the run of the same code at its slower speed
    (``results-realtime-causal-slower.json``): each quoted figure is formatted here from
    its JSON and must stand in the prose, so neither can drift from the files."""
    doc = (REPO / "docs" / "performance.md").read_text()
    prose = doc[doc.index("## Causal pacing") : doc.index("## Known limits")]
    prose = " ".join(prose.split())  # line breaks of the prose apart

    def load(name: str) -> dict:
        return json.loads((REPO / "benchmarks" / name).read_text())

    fast, slow = load("results-realtime-causal.json"), load("results-realtime-causal-slower.json")

    def rtf(run: dict, n: int) -> float:
        row = next(r for r in run["causal_three"] if r["samples_per_message"] == n)
        return row["achieved_real_time_factor"]

    def cpu(run: dict, n: int = 10) -> list[int]:
        row = next(r for r in run["causal_three"] if r["samples_per_message"] == n)
        return [round(row["cpu"]["us_per_message"][k]) for k in ("plant", "trigger", "logger")]

    def conv(run: dict, key: str) -> dict:
        return run["converged"][key]

    def busy(run: dict, key: str) -> int:
        return round(conv(run, key)["pacing_us_per_message"]["busy_share"] * 100)

    def us(run: dict, key: str, part: str) -> int:
        return round(conv(run, key)["pacing_us_per_message"][f"{part}_mean"])

    def r4(run: dict, key: str) -> str:
        return f"{conv(run, key)['achieved_real_time_factor']:.4f}"

    def r3(run: dict, key: str) -> str:
        return f"{conv(run, key)['achieved_real_time_factor']:.3f}"

    def cost(run: dict, model: str, what: str) -> str:
        return f"{conv(run, 'plant_cost')[model][f'us_per_sample_{what}']:.2f}"

    fc, sc = cpu(fast), cpu(slow)
    quoted = [
        f"speed gauge {fast['machine']['speed_gauge_start_s']:.2f} s; the plant's cost "
        f"{cost(fast, 'paper', 'steady')} µs a sample",
        f"{cost(slow, 'paper', 'steady')} µs a sample) the same code gave RTF "
        + " / ".join(f"{rtf(slow, n):.3f}" for n in (1, 5, 10, 25)),
        f"the converged model {r4(slow, 'sustained')} over 1 s and {r3(slow, 'slams')} over "
        f"the slams with N = 25, {r4(slow, 'sustained_large_n')} and "
        f"{r3(slow, 'slams_large_n')} with N = 50",
        f"spend {fc[0]}, {fc[1]} and {fc[2]} µs here (the CPU column), {sc[0]}, {sc[1]} and "
        f"{sc[2]} µs at the VM's slower speed",
        f"({rtf(fast, 5):.2f} and {rtf(fast, 10):.2f}) and not at its slower one "
        f"({rtf(slow, 5):.2f} and {rtf(slow, 10):.2f})",
        f"reach {rtf(fast, 1):.2f} here",
        f"RTF of {r4(fast, 'sustained')} here and the 100 slams {r3(fast, 'slams')}, with 50 "
        f"samples a message {r4(fast, 'sustained_large_n')} and {r3(fast, 'slams_large_n')}",
        f"At the VM's slower speed: {r4(slow, 'sustained')}",
        f"and {conv(slow, 'slams')['achieved_real_time_factor']:.2f} with 25, "
        f"{r4(slow, 'sustained_large_n')} and {r3(slow, 'slams_large_n')} with 50",
        f"busy {busy(fast, 'sustained')} % of the 1 s run here ({busy(slow, 'sustained')} % "
        "at the slower speed)",
        f"about {us(fast, 'sustained', 'compute')} µs integrating and "
        f"{us(fast, 'sustained', 'publish')} µs publishing ({us(slow, 'sustained', 'compute')} "
        f"and {us(slow, 'sustained', 'publish')} µs at the slower speed); with 50 (500 µs) "
        f"{busy(fast, 'sustained_large_n')} %, {us(fast, 'sustained_large_n', 'compute')} and "
        f"{us(fast, 'sustained_large_n', 'publish')} µs",
        f"{cost(fast, 'converged', 'steady')} µs in the table's",
        f"{cost(fast, 'converged', 'whole_run')} µs in the table's",
    ]
    missing = [q for q in quoted if q not in prose]
    assert not missing, missing
