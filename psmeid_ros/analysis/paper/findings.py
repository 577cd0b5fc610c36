"""The comparisons with the paper's claims, as typed numbers (the report and tests read them).

Every finding on an acceleration ratio is computed for a stated metric: ``acc_ratio`` (the
paper's raw peak) or ``acc_ratio_band`` (the band-limited peak of
:mod:`psmeid_ros.analysis.shock`), so the same claim can be checked on the paper's 5-mode
model and on the converged one (:class:`Variant`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from psmeid_ros.analysis.paper.data import Spectrum, band_energy_fraction
from psmeid_ros.analysis.sweep import SweepResult, beneficial_intervals, latest_beneficial
from psmeid_ros.params.physics import PlantParams

__all__ = [
    "BandShares",
    "DamperPair",
    "DelayFinding",
    "DesignFinding",
    "Fig6Finding",
    "Fig9Finding",
    "Fig10Finding",
    "Findings",
    "PositionBest",
    "Variant",
    "delay_finding",
    "design_finding",
    "fig6_findings",
    "fig9_finding",
    "fig10_findings",
    "spectrum_shares",
]

FloatArray = NDArray[np.float64]


def _at(x: FloatArray, y: FloatArray, x0: float) -> float | None:
    """y at the grid point nearest x0 when it is within 1e-6 relative, else None."""
    k = int(np.argmin(np.abs(x - x0)))
    return float(y[k]) if abs(x[k] - x0) <= 1e-6 * max(1.0, abs(x0)) else None


@dataclass(frozen=True)
class DamperPair:
    """One measure for PMEID and PSMEID (and no damper), SI."""

    none: float | None
    pmeid: float | None
    psmeid: float | None

    @property
    def psmeid_below_pmeid(self) -> bool:
        """PSMEID's value is the smaller (the paper's Fig. 6 claim)."""
        return self.psmeid is not None and self.pmeid is not None and self.psmeid < self.pmeid


@dataclass(frozen=True)
class Fig6Finding:
    """Fig. 6 at one damper mass ratio: the peak table's measures by damper (SI)."""

    mass_ratio: float
    max_abs_tip_acc_m_s2: DamperPair
    max_abs_tip_acc_band_m_s2: DamperPair
    acc_ratio: DamperPair
    acc_ratio_band: DamperPair
    max_abs_tip_vel_m_s: DamperPair
    shock_max_tip_vel_m_s: DamperPair
    shock_max_tip_disp_m: DamperPair


def fig6_findings(responses: SweepResult) -> tuple[Fig6Finding, ...]:
    """One :class:`Fig6Finding` per mass ratio of the Fig. 6 sweep (none, PMEID, PSMEID)."""
    out = []
    n = len(responses.dampers)
    for i, ratio in enumerate(responses.values):
        rows = {r["damper"]: r for r in responses.rows[i * n : (i + 1) * n]}

        def pair(key: str, rows: Mapping[str, Mapping[str, Any]] = rows) -> DamperPair:
            return DamperPair(*(rows[d].get(key) if d in rows else None for d in _DAMPERS))

        out.append(
            Fig6Finding(
                mass_ratio=float(ratio),
                **{f.name: pair(f.name) for f in dataclasses.fields(Fig6Finding)[1:]},
            )
        )
    return tuple(out)


_DAMPERS = ("none", "pmeid", "psmeid")


@dataclass(frozen=True)
class Fig9Finding:
    """Fig. 9: the acceleration ratio ``key`` against the damper mass ratio."""

    key: str
    n: int
    psmeid_below_pmeid_all: bool
    psmeid_below_pmeid_claim_range: bool | None
    ratios_where_psmeid_not_better: tuple[float, ...]
    pmeid_range: tuple[float, float]
    psmeid_range: tuple[float, float]
    psmeid_best: tuple[float, float]
    pmeid_above_one_all: bool
    psmeid_below_one_all: bool
    pmeid_increasing: bool
    psmeid_increasing: bool
    psmeid_at_005: float | None
    pmeid_at_005: float | None


def fig9_finding(sweep: SweepResult, key: str = "acc_ratio") -> Fig9Finding:
    """Fig. 9 claims on a mass-ratio sweep (paper: PSMEID below PMEID for 0.05-0.25)."""
    x = sweep.x()
    pm = sweep.column(key, "pmeid")
    ps = sweep.column(key, "psmeid")
    claim = (x >= 0.05 - 1e-12) & (x <= 0.25 + 1e-12)
    return Fig9Finding(
        key=key,
        n=int(x.size),
        psmeid_below_pmeid_all=bool(np.all(ps < pm)),
        psmeid_below_pmeid_claim_range=bool(np.all(ps[claim] < pm[claim])) if claim.any() else None,
        ratios_where_psmeid_not_better=tuple(float(v) for v in x[~(ps < pm)]),
        pmeid_range=(float(pm.min()), float(pm.max())),
        psmeid_range=(float(ps.min()), float(ps.max())),
        psmeid_best=(float(x[np.argmin(ps)]), float(ps.min())),
        pmeid_above_one_all=bool(np.all(pm > 1.0)),
        psmeid_below_one_all=bool(np.all(ps < 1.0)),
        pmeid_increasing=bool(np.all(np.diff(pm) > 0)),
        psmeid_increasing=bool(np.all(np.diff(ps) > 0)),
        psmeid_at_005=_at(x, ps, 0.05),
        pmeid_at_005=_at(x, pm, 0.05),
    )


@dataclass(frozen=True)
class PositionBest:
    """Best and worst damper position of one curve, positions in L."""

    best_x_over_L: float
    best_ratio: float
    at_centre: float | None
    worst_x_over_L: float
    worst_ratio: float


@dataclass(frozen=True)
class Fig10Finding:
    """Fig. 10 at one damper mass ratio (paper: best at the centre)."""

    key: str
    mass_ratio: float
    x_w_over_L: float
    pmeid: PositionBest
    psmeid: PositionBest

    @property
    def psmeid_best_near_centre(self) -> bool:
        """PSMEID's best position within 0.05 L of the centre."""
        return abs(self.psmeid.best_x_over_L - 0.5) <= 0.05 + 1e-9


def fig10_findings(
    sweeps: Sequence[SweepResult], params: PlantParams, key: str = "acc_ratio"
) -> tuple[Fig10Finding, ...]:
    """One :class:`Fig10Finding` per position sweep."""
    out = []
    for sw in sweeps:
        xd = sw.x() / params.L
        best = {}
        for d in ("pmeid", "psmeid"):
            y = sw.column(key, d)
            k = int(np.argmin(y))
            best[d] = PositionBest(
                best_x_over_L=float(xd[k]),
                best_ratio=float(y[k]),
                at_centre=_at(xd, y, 0.5),
                worst_x_over_L=float(xd[int(np.argmax(y))]),
                worst_ratio=float(np.max(y)),
            )
        out.append(
            Fig10Finding(
                key=key,
                mass_ratio=sw.points[0].mass_ratio,
                x_w_over_L=params.x_w_eff / params.L,
                pmeid=best["pmeid"],
                psmeid=best["psmeid"],
            )
        )
    return tuple(out)


@dataclass(frozen=True)
class DelayFinding:
    """The release-delay budget: how late the release may be, in T_w.

    Attributes:
        latest_vs_pmeid, latest_vs_none: the largest delay up to which PSMEID stays below
            PMEID / below 1 (None: not even at the first delay of the grid).
        *_crossed: False when PSMEID stays below over the whole grid.
        beats_pmeid, beats_none: every interval of delays where PSMEID is below PMEID /
            below 1.
        budget_vs_pmeid, budget_vs_none: the end of the interval that holds the nominal
            delay (the latest release that still helps); None when the nominal delay does
            not help.
    """

    key: str
    best_factor: float
    best_ratio: float
    at_nominal: float | None
    pmeid_ratio: float
    latest_vs_pmeid: float | None
    latest_vs_pmeid_crossed: bool
    latest_vs_none: float | None
    latest_vs_none_crossed: bool
    T_w_s: float
    sample_period_s: float
    beats_pmeid: tuple[tuple[float, float], ...] = ()
    beats_none: tuple[tuple[float, float], ...] = ()
    budget_vs_pmeid: float | None = None
    budget_vs_none: float | None = None


def _interval_end(intervals: Sequence[tuple[float, float]], x0: float) -> float | None:
    for a, b in intervals:
        if a - 1e-12 <= x0 <= b + 1e-12:
            return b
    return None


def delay_finding(sweep: SweepResult, params: PlantParams, key: str = "acc_ratio") -> DelayFinding:
    """The release-delay budget of a release-delay sweep."""
    dx = sweep.x()
    dps = sweep.column(key, "psmeid")
    dpm = sweep.column(key, "pmeid")
    vs_pmeid = latest_beneficial(dx, dps, dpm)
    vs_none = latest_beneficial(dx, dps, 1.0)
    beats_pmeid = tuple(beneficial_intervals(dx, dps, dpm))
    beats_none = tuple(beneficial_intervals(dx, dps, 1.0))
    nominal = params.release_delay_factor
    return DelayFinding(
        key=key,
        best_factor=float(dx[int(np.argmin(dps))]),
        best_ratio=float(np.min(dps)),
        at_nominal=_at(dx, dps, params.release_delay_factor),
        pmeid_ratio=float(dpm[0]),
        latest_vs_pmeid=vs_pmeid.x,
        latest_vs_pmeid_crossed=vs_pmeid.crossed,
        latest_vs_none=vs_none.x,
        latest_vs_none_crossed=vs_none.crossed,
        T_w_s=params.T_w,
        sample_period_s=params.sample_period,
        beats_pmeid=beats_pmeid,
        beats_none=beats_none,
        budget_vs_pmeid=_interval_end(beats_pmeid, nominal),
        budget_vs_none=_interval_end(beats_none, nominal),
    )


@dataclass(frozen=True)
class DesignFinding:
    """A design sweep (x_ps or k_ps) as multiples of its Eq. 19 / Eq. 16 value."""

    design: float
    best_factor: float
    best_ratio: float
    at_design: float | None
    beats_pmeid: tuple[tuple[float, float], ...]
    beats_none: tuple[tuple[float, float], ...]
    pmeid_range: tuple[float, float]


def design_finding(sweep: SweepResult, design: float, key: str = "acc_ratio") -> DesignFinding:
    """Best multiple of the design value and where PSMEID beats PMEID / no damper."""
    f = sweep.x() / design
    ys = sweep.column(key, "psmeid")
    ym = sweep.column(key, "pmeid")
    k = int(np.argmin(ys))
    return DesignFinding(
        design=design,
        best_factor=float(f[k]),
        best_ratio=float(ys[k]),
        at_design=_at(f, ys, 1.0),
        beats_pmeid=tuple(beneficial_intervals(f, ys, ym)),
        beats_none=tuple(beneficial_intervals(f, ys, 1.0)),
        pmeid_range=(float(ym.min()), float(ym.max())),
    )


@dataclass(frozen=True)
class BandShares:
    """Fig. 8: shares of the shock spectra's energy (sum of amplitude^2) in bands."""

    disp_below_200Hz: float
    vel_below_200Hz: float
    acc_below_200Hz: float
    acc_above_1kHz: float


def spectrum_shares(raw: Mapping[str, Mapping[str, Spectrum]]) -> dict[str, BandShares]:
    """Band shares by damper from the unpadded spectra (quantity -> damper -> spectrum)."""
    dampers = raw["tip_acceleration"].keys()
    return {
        d: BandShares(
            disp_below_200Hz=band_energy_fraction(raw["tip_displacement"][d], 0, 200),
            vel_below_200Hz=band_energy_fraction(raw["tip_velocity"][d], 0, 200),
            acc_below_200Hz=band_energy_fraction(raw["tip_acceleration"][d], 0, 200),
            acc_above_1kHz=band_energy_fraction(raw["tip_acceleration"][d], 1000),
        )
        for d in dampers
    }


@dataclass(frozen=True)
class Variant:
    """The acceleration-ratio claims on one model with one metric.

    Attributes:
        label: e.g. ``5 modes, raw`` or ``20 modes, 1000 Hz band``.
        n_modes: modes of the model.
        key: ``acc_ratio`` or ``acc_ratio_band``.
    """

    label: str
    n_modes: int
    key: str
    fig6: tuple[Fig6Finding, ...]
    fig9: Fig9Finding
    fig10: tuple[Fig10Finding, ...]
    delay: DelayFinding

    def fig6_ratio(self, damper: str, index: int = 0) -> float | None:
        """The Fig. 6 acceleration ratio of ``damper`` at the ``index``-th mass ratio."""
        pair: DamperPair = getattr(self.fig6[index], self.key)
        value: float | None = getattr(pair, damper)
        return value


@dataclass(frozen=True)
class Findings:
    """Everything the report says about the paper's claims.

    Attributes:
        fig6, fig9, fig10, delay, x_ps, k_ps, fig8: on the paper's model, raw metric.
        variants: the acceleration-ratio claims on both models and both metrics, by label
            (the first is the paper's: 5 modes, raw).
    """

    fig6: tuple[Fig6Finding, ...]
    fig9: Fig9Finding
    fig10: tuple[Fig10Finding, ...]
    delay: DelayFinding
    x_ps: DesignFinding
    k_ps: DesignFinding
    fig8: dict[str, BandShares]
    variants: dict[str, Variant]

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready (nested dataclasses as mappings)."""
        return dataclasses.asdict(self)
