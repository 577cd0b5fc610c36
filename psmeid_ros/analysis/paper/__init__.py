"""The paper reproduced: Table 2 and Figures 4–10 of Son et al. (2020), the convergence
of their conclusions, and the report.

- :mod:`.data`: modal anchors and response numbers (Table 2, FRF, mode shapes, Fig. 7,
  spectra);
- :mod:`.compute`: every case on the paper's 5-mode model and the converged model, in one
  batch of runs (:func:`compute`);
- :mod:`.findings`: the paper's claims as typed numbers;
- :mod:`.report`, :mod:`.report_convergence`: ``report.md``.

No matplotlib here (see :mod:`psmeid_ros.analysis.figures`).
"""

from psmeid_ros.analysis.paper.compute import (
    ConvergedCases,
    PaperPlan,
    PaperResults,
    compute,
    findings,
)
from psmeid_ros.analysis.paper.data import (
    PAPER,
    PHYSICS_FREQUENCIES_HZ,
    Fig7Numbers,
    FRFData,
    ModeShapes,
    Spectrum,
    Table2,
    amplitude_spectrum,
    band_energy_fraction,
    fig7_numbers,
    frf,
    local_maxima,
    mode_shapes,
    table2,
)
from psmeid_ros.analysis.paper.findings import Findings, Variant
from psmeid_ros.analysis.paper.report import render_report

__all__ = [
    "PAPER",
    "PHYSICS_FREQUENCIES_HZ",
    "ConvergedCases",
    "FRFData",
    "Fig7Numbers",
    "Findings",
    "ModeShapes",
    "PaperPlan",
    "PaperResults",
    "Spectrum",
    "Table2",
    "Variant",
    "amplitude_spectrum",
    "band_energy_fraction",
    "compute",
    "fig7_numbers",
    "findings",
    "frf",
    "local_maxima",
    "mode_shapes",
    "render_report",
    "table2",
]
