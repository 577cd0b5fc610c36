"""The documents say what the suite is and why, not how it came to be: no tracker numbers,
no work sessions, no "used to", and no test count typed into README (``pytest`` counts).

The blocks a benchmark generates (``<!-- realtime:NAME -->`` ... ``<!-- /realtime:NAME -->``)
are left to the test that compares them with their generator."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
DOCS = sorted(
    [REPO / "README.md", *(REPO / "docs").glob("*.md"), *(REPO / "benchmarks").glob("*.md")]
)
GENERATED = re.compile(r"<!-- (realtime:[\w-]+) -->.*?<!-- /\1 -->", re.S)
HISTORY = re.compile(r"\bissue\b|\bsessions?\b|\bused to\b", re.I)
TEST_COUNT = re.compile(r"\b\d[\d,]* tests\b")


@pytest.mark.parametrize("path", DOCS, ids=lambda p: str(p.relative_to(REPO)))
def test_no_history_in_the_docs(path: Path) -> None:
    # a generated block becomes as many empty lines, so that the line numbers stay right
    text = GENERATED.sub(lambda m: "\n" * m[0].count("\n"), path.read_text(encoding="utf-8"))
    hits = [
        f"{path.name}:{n}: {line.strip()}"
        for n, line in enumerate(text.splitlines(), 1)
        if HISTORY.search(line)
    ]
    assert not hits, "say what is and why:\n" + "\n".join(hits)


def test_readme_types_no_test_count() -> None:
    readme = (REPO / "README.md").read_text(encoding="utf-8")
    assert not TEST_COUNT.findall(readme), "pytest reports the count; README does not type it"
