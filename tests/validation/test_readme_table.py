"""README's full-FEM table is the one ``benchmarks/results-fem.json`` gives
(:func:`psmeid_ros.validation.check.readme_table`), and the JSON's cases meet their bounds."""

from __future__ import annotations

import json
import re
from pathlib import Path

from psmeid_ros.validation.check import readme_table

ROOT = Path(__file__).resolve().parents[2]
BLOCK = re.compile(r"<!-- fem-table -->\n(.*?)\n<!-- /fem-table -->", re.S)


def test_readme_table_is_generated_from_the_results() -> None:
    results = json.loads((ROOT / "benchmarks" / "results-fem.json").read_text())
    found = BLOCK.search((ROOT / "README.md").read_text(encoding="utf-8"))
    assert found is not None, "README has no <!-- fem-table --> block"
    assert found.group(1) == readme_table(results)
    assert results["ok"] and all(c["ok"] for c in results["cases"])
    # both dampings, every mesh and step of --full
    assert {(c["n_elements"], c["dt_s"], c["damped"]) for c in results["cases"]} == {
        (n, dt, d) for n in (48, 96) for dt in (1e-6, 0.5e-6) for d in (False, True)
    }
