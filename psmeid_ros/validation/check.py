"""The project's modal model against the full FEM (:mod:`.fem`): converged measures side by side.

What is compared, PSMEID ÷ none over the peak window, on both models' full-rate histories
(every integration step: 1 µs for the project's DP5 at ``dt: auto``, every Newmark step for
the FEM), each through the project's own measures:

- the hull's natural frequencies (the four lowest elastic modes), relative difference
  within 1e-5;
- the band-limited tip-acceleration ratio at 500 Hz, 1 kHz and 2 kHz
  (:func:`~psmeid_ros.analysis.shock.max_abs_band`, the accelerometer chain's causal
  4th-order Butterworth), within 0.005;
- the shock-velocity ratio (peak |v_tip − v_tip of the slam-free motion|, as
  :func:`~psmeid_ros.analysis.peaks.measure_run` defines it), within 0.01;
- the raw peak ratio, shown without a bound: it has no converged value (it grows with every
  mode a model resolves);
- the 1 kHz band ratio computed from the history sampled at ``sample_rate`` (100 kHz)
  instead of every step, shown without a bound: what a band metric on published samples
  gives when the model has content above the Nyquist frequency.

The bounded measures are taken at full rate because sampled first, the FEM's content above
the Nyquist frequency folds into the band.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from psmeid_ros.analysis.peaks import window_mask
from psmeid_ros.analysis.shock import max_abs_band
from psmeid_ros.model.beam import modal_reduction
from psmeid_ros.model.simulate import resolve_params, simulate, slam_free
from psmeid_ros.params.physics import PlantParams
from psmeid_ros.validation.fem import eigenfrequencies, simulate_fem

__all__ = [
    "BANDS_HZ",
    "BOUND_BAND",
    "BOUND_FREQUENCY",
    "BOUND_SHOCK_VELOCITY",
    "Case",
    "Measures",
    "Row",
    "compare",
    "fem_measures",
    "markdown",
    "project_measures",
    "rayleigh_damped",
]

FloatArray = NDArray[np.float64]

#: Accelerometer-chain corners of the comparison, Hz.
BANDS_HZ: tuple[float, ...] = (500.0, 1000.0, 2000.0)
#: Largest relative difference of a natural frequency.
BOUND_FREQUENCY = 1e-5
#: Largest difference of a band-limited ratio.
BOUND_BAND = 0.005
#: Largest difference of the shock-velocity ratio.
BOUND_SHOCK_VELOCITY = 0.01
#: Elastic modes whose frequencies are compared (1-based; 0 is the rigid rotation).
COMPARED_MODES = 4


class _History(Protocol):
    @property
    def t(self) -> FloatArray: ...
    @property
    def tip_velocity(self) -> FloatArray: ...
    @property
    def tip_acceleration(self) -> FloatArray: ...


@dataclass(frozen=True)
class Measures:
    """The compared measures of one model (PSMEID ÷ none unless named otherwise).

    Attributes:
        frequencies_hz: the elastic natural frequencies 1..COMPARED_MODES, Hz.
        band_ratio: corner (Hz) -> band-limited peak ratio.
        shock_velocity_ratio: shock-velocity peak ratio.
        raw_ratio: raw peak |a_tip| ratio (no converged value).
        sampled_band_ratio: the 1 kHz band ratio computed from the history sampled at the
            parameters' ``sample_rate`` (every k-th step) instead of every step.
        release_time_s: the switch's release, s.
        seconds: wall time of the runs, s.
    """

    frequencies_hz: tuple[float, ...]
    band_ratio: dict[float, float]
    shock_velocity_ratio: float
    raw_ratio: float
    sampled_band_ratio: float
    release_time_s: float | None
    seconds: float


def rayleigh_damped(params: PlantParams, zeta: float = 0.02) -> PlantParams:
    """``params`` with Rayleigh α, β giving ``zeta`` at the first and fourth elastic modes
    (59.5 and 688 Hz at Table 1), from the project's own modal frequencies."""
    modes = modal_reduction(
        params.EI, params.rho * params.area, params.L, params.n_elements, max(params.n_modes, 5)
    )
    w1, w4 = float(modes.omega[1]), float(modes.omega[4])
    alpha = 2.0 * zeta * w1 * w4 / (w1 + w4)
    beta = 2.0 * zeta / (w1 + w4)
    return dataclasses.replace(params, rayleigh_alpha=alpha, rayleigh_beta=beta)


def _ratios(
    none: _History,
    psmeid: _History,
    free: _History,
    window: tuple[float, float],
    sample_rate: float,
) -> tuple[dict[float, float], float, float, float]:
    if not (np.array_equal(none.t, psmeid.t) and np.array_equal(none.t, free.t)):
        raise ValueError("the runs are not sampled at the same instants")
    mask = window_mask(none.t, window)
    band = {
        bw: max_abs_band(psmeid.t, psmeid.tip_acceleration, bw, mask)
        / max_abs_band(none.t, none.tip_acceleration, bw, mask)
        for bw in BANDS_HZ
    }
    shock = float(np.max(np.abs(psmeid.tip_velocity - free.tip_velocity)[mask])) / float(
        np.max(np.abs(none.tip_velocity - free.tip_velocity)[mask])
    )
    raw = float(np.max(np.abs(psmeid.tip_acceleration[mask]))) / float(
        np.max(np.abs(none.tip_acceleration[mask]))
    )
    k = round(1.0 / (sample_rate * float(none.t[1] - none.t[0])))
    t_s = none.t[::k]
    m_s = window_mask(t_s, window)
    sampled = max_abs_band(t_s, psmeid.tip_acceleration[::k], 1000.0, m_s) / max_abs_band(
        t_s, none.tip_acceleration[::k], 1000.0, m_s
    )
    return band, shock, raw, sampled


def project_measures(params: PlantParams) -> Measures:
    """The project's model (``params`` as given: modes, elements, DP5 step), sampled at every
    DP5 step, without the sensor chain (``sensor_filter_order`` 0)."""
    import time

    start = time.perf_counter()
    # the structure against the structure: the sensor chain is not part of the full FEM
    full = dataclasses.replace(
        resolve_params(params), sample_rate=1.0 / params.dt, sensor_filter_order=0
    )
    full = dataclasses.replace(full, damper="psmeid")
    modes = modal_reduction(full.EI, full.rho * full.area, full.L, full.n_elements, full.n_modes)
    run = simulate(full, modes=modes)
    none = simulate(dataclasses.replace(full, damper="none"), modes=modes)
    free = slam_free(full, modes=modes)
    band, shock, raw, sampled = _ratios(none, run, free, full.peak_window, params.sample_rate)
    freqs = tuple(float(f) for f in modes.frequencies_hz[1 : COMPARED_MODES + 1])
    return Measures(freqs, band, shock, raw, sampled, run.release_time, time.perf_counter() - start)


def fem_measures(
    params: PlantParams,
    *,
    n_elements: int,
    dt: float,
    release_time: float | None,
    rayleigh: str = "elastic",
) -> Measures:
    """The full FEM on ``n_elements`` at Newmark step ``dt``, the switch opening at
    ``release_time`` (the project's run reports it), sampled at every step."""
    import time

    start = time.perf_counter()
    p = dataclasses.replace(resolve_params(params), damper="psmeid")
    run = simulate_fem(
        p, n_elements=n_elements, dt=dt, release_time=release_time, rayleigh=rayleigh
    )
    base = dataclasses.replace(p, damper="none")
    none = simulate_fem(base, n_elements=n_elements, dt=dt, rayleigh=rayleigh)
    free = simulate_fem(base, n_elements=n_elements, dt=dt, wave_contact=False, rayleigh=rayleigh)
    band, shock, raw, sampled = _ratios(none, run, free, p.peak_window, p.sample_rate)
    freqs = eigenfrequencies(p, n_elements, COMPARED_MODES + 1)[1:]
    return Measures(
        tuple(float(f) for f in freqs),
        band,
        shock,
        raw,
        sampled,
        run.release_time,
        time.perf_counter() - start,
    )


@dataclass(frozen=True)
class Row:
    """One line of the comparison: the quantity, both values, |difference| and its bound
    (None: shown without one). ``relative``: the difference is relative to the project's."""

    quantity: str
    fem: float
    project: float
    bound: float | None
    relative: bool = False

    @property
    def difference(self) -> float:
        d = abs(self.fem - self.project)
        return d / abs(self.project) if self.relative else d

    @property
    def ok(self) -> bool:
        return self.bound is None or self.difference <= self.bound

    def as_dict(self) -> dict[str, Any]:
        return {
            "quantity": self.quantity,
            "fem": self.fem,
            "project": self.project,
            "difference": self.difference,
            "relative": self.relative,
            "bound": self.bound,
            "ok": self.ok,
        }


@dataclass(frozen=True)
class Case:
    """One FEM configuration against the project's model."""

    label: str
    n_elements: int
    dt: float
    damped: bool
    fem: Measures
    project: Measures

    @property
    def rows(self) -> list[Row]:
        out = [
            Row(f"f{i + 1} [Hz]", f, p, BOUND_FREQUENCY, relative=True)
            for i, (f, p) in enumerate(
                zip(self.fem.frequencies_hz, self.project.frequencies_hz, strict=True)
            )
        ]
        out.extend(
            Row(
                f"band ratio {bw:g} Hz",
                self.fem.band_ratio[bw],
                self.project.band_ratio[bw],
                BOUND_BAND,
            )
            for bw in BANDS_HZ
        )
        out.append(
            Row(
                "shock-velocity ratio",
                self.fem.shock_velocity_ratio,
                self.project.shock_velocity_ratio,
                BOUND_SHOCK_VELOCITY,
            )
        )
        out.append(
            Row(
                "raw peak ratio (no converged value)",
                self.fem.raw_ratio,
                self.project.raw_ratio,
                None,
            )
        )
        out.append(
            Row(
                "band ratio 1000 Hz from 100 kHz samples",
                self.fem.sampled_band_ratio,
                self.project.sampled_band_ratio,
                None,
            )
        )
        return out

    @property
    def ok(self) -> bool:
        return all(r.ok for r in self.rows)

    def as_dict(self) -> dict[str, Any]:
        return {
            "label": self.label,
            "n_elements": self.n_elements,
            "dt_s": self.dt,
            "damped": self.damped,
            "fem_seconds": self.fem.seconds,
            "project_seconds": self.project.seconds,
            "release_time_s": self.project.release_time_s,
            "ok": self.ok,
            "rows": [r.as_dict() for r in self.rows],
        }


def compare(
    params: PlantParams,
    configurations: Sequence[tuple[int, float, bool]],
    *,
    zeta: float = 0.02,
    rayleigh_form: str = "elastic",
) -> list[Case]:
    """Each (n_elements, dt, damped) FEM configuration against the project's model on
    ``params`` (damped: :func:`rayleigh_damped` with ``zeta``, in the convention
    ``rayleigh_form``: ``elastic`` on the elastic modes only, ``standard`` αM + βK on every
    mode, in both models). The project's model runs once per damping; the FEM releases at
    the instant the project's run reports."""
    if params.damper != "psmeid":
        params = dataclasses.replace(params, damper="psmeid")
    params = dataclasses.replace(params, rayleigh_form=rayleigh_form)
    cache: dict[bool, tuple[PlantParams, Measures]] = {}
    out = []
    for n_elements, dt, damped in configurations:
        if damped not in cache:
            p = rayleigh_damped(params, zeta) if damped else params
            cache[damped] = (p, project_measures(p))
        p, proj = cache[damped]
        fem = fem_measures(
            p,
            n_elements=n_elements,
            dt=dt,
            release_time=proj.release_time_s,
            rayleigh=rayleigh_form,
        )
        form = "elastic modes" if rayleigh_form == "elastic" else "standard αM + βK"
        label = f"{n_elements} elements, dt {dt * 1e6:g} µs, " + (
            f"Rayleigh {zeta:.0%} ({form})" if damped else "undamped"
        )
        out.append(Case(label, n_elements, dt, damped, fem, proj))
    return out


def markdown(cases: Sequence[Case]) -> str:
    """The side-by-side table of every case (full FEM | project | difference | bound)."""
    lines = []
    for case in cases:
        lines += [
            f"**{case.label}** (full FEM {case.fem.seconds:.0f} s, "
            f"project {case.project.seconds:.0f} s)",
            "",
            "| quantity | full FEM | project converged model | difference | bound |",
            "|---|---|---|---|---|",
        ]
        for r in case.rows:
            diff = f"{r.difference:.1e}" if r.relative else f"{r.difference:.4f}"
            bound = "—" if r.bound is None else (f"{r.bound:.0e}" if r.relative else f"{r.bound:g}")
            lines.append(f"| {r.quantity} | {r.fem:.4f} | {r.project:.4f} | {diff} | {bound} |")
        lines.append("")
    return "\n".join(lines)


def summary_markdown(cases: Sequence[Case]) -> str:
    """One table per damping: the project's value, the full FEM's on every mesh and step,
    the largest difference and the bound."""
    lines = []
    for damped in (False, True):
        group = [c for c in cases if c.damped == damped]
        if not group:
            continue
        title = "Rayleigh 2 % at 59.5 and 688 Hz (elastic modes)" if damped else "undamped"
        heads = [f"FEM {c.n_elements} el, {c.dt * 1e6:g} µs" for c in group]
        lines += [
            f"**{title}**",
            "",
            "| quantity | project converged model | "
            + " | ".join(heads)
            + " | largest difference | bound |",
            "|---" * (len(group) + 4) + "|",
        ]
        for i, row in enumerate(group[0].rows):
            rows = [c.rows[i] for c in group]
            worst = max(r.difference for r in rows)
            diff = f"{worst:.1e}" if row.relative else f"{worst:.4f}"
            if row.bound is None:
                bound = "—"
            else:
                bound = f"{row.bound:.0e}" if row.relative else f"{row.bound:g}"
            vals = " | ".join(f"{r.fem:.4f}" for r in rows)
            lines.append(f"| {row.quantity} | {row.project:.4f} | {vals} | {diff} | {bound} |")
        lines.append("")
    return "\n".join(lines)


#: The rows of README's table: the quantity in the results' rows and its README label.
README_ROWS = (
    ("band ratio 500 Hz", "band-limited ratio, 500 Hz"),
    ("band ratio 1000 Hz", "band-limited ratio, 1 kHz"),
    ("band ratio 2000 Hz", "band-limited ratio, 2 kHz"),
    ("shock-velocity ratio", "shock-velocity ratio"),
    ("raw peak ratio (no converged value)", "raw peak ratio (no converged value)"),
)


def readme_table(results: Mapping[str, Any]) -> str:
    """README's side-by-side table from ``benchmarks/fem_validation.py``'s JSON: for each
    damping, the project's value, the full FEM's range over its meshes and steps, the
    bound (PSMEID ÷ none)."""
    lines = [
        "| PSMEID ÷ none | damping | project converged model | full FEM, all meshes and "
        "steps | bound |",
        "|---|---|---|---|---|",
    ]
    for damped, what in ((False, "undamped"), (True, "Rayleigh 2 %, elastic modes")):
        cases = [c for c in results["cases"] if c["damped"] == damped]
        if not cases:
            continue
        for quantity, label in README_ROWS:
            rows = [r for c in cases for r in c["rows"] if r["quantity"] == quantity]
            fem = [r["fem"] for r in rows]
            lo, hi = f"{min(fem):.3f}", f"{max(fem):.3f}"
            span = lo if lo == hi else f"{lo}–{hi}"
            bound = "—" if rows[0]["bound"] is None else f"{rows[0]['bound']:g}"
            lines.append(f"| {label} | {what} | {rows[0]['project']:.3f} | {span} | {bound} |")
    return "\n".join(lines)
