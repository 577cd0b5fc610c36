"""Fixtures of the paper-reproduction tests: the paper's parameters and its Fig. 6 runs."""

from __future__ import annotations

from pathlib import Path

import pytest

from psmeid_ros.analysis.sweep import Sweep, SweepResult, run_sweeps
from psmeid_ros.params.physics import PlantParams
from psmeid_ros.params.run_config import load_plant_params

ROOT = Path(__file__).resolve().parents[2]
PAPER_YAML = ROOT / "params" / "paper.yaml"


@pytest.fixture(scope="session")
def paper_params() -> PlantParams:
    """params/paper.yaml: Table 1 with the docs/physics.md corrections (the paper's defaults)."""
    return load_plant_params(PAPER_YAML, [])


@pytest.fixture(scope="session")
def responses(paper_params: PlantParams) -> SweepResult:
    """Fig. 6 (a), (b): none / PMEID / PSMEID at m_d = 0.005 and 0.05 m_beam, series kept."""
    sweep = Sweep(
        paper_params,
        "damper_mass_ratio",
        (0.005, 0.05),
        ("none", "pmeid", "psmeid"),
        label="responses",
        keep_series=True,
    )
    return run_sweeps([sweep], workers=2, progress=False)[0]
