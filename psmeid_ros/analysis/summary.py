"""The peak table of several runs of one parameter set, as JSON and as text.

The JSON layout is a stable interface:
``frequencies_hz, T_w_s, release_time_s, F_w_N, k_ps_N_per_m, x_ps_m, m_beam_kg`` and
``runs`` keyed by damper type with the :class:`~psmeid_ros.analysis.peaks.RunMeasures`
fields. Extra keys may be added; these stay.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import numpy as np

from psmeid_ros.analysis.peaks import (
    RunMeasures,
    Series,
    band_history,
    band_rate_refusal,
    measure_run,
)
from psmeid_ros.model.beam import modal_reduction
from psmeid_ros.model.simulate import resolve_params, simulate, slam_free
from psmeid_ros.params.physics import PlantParams

__all__ = ["format_headline", "format_table", "headline", "summarize"]


def summarize(
    params: PlantParams,
    runs: Mapping[str, Series],
    *,
    release_times: Mapping[str, float | None] | None = None,
) -> dict[str, Any]:
    """Peak table of ``runs`` (damper type -> sampled run) for one parameter set.

    ``acc_ratio`` is always against a no-damper run of the same parameters: the one in
    ``runs`` if present, else an offline simulation. Shock measures are against the
    offline slam-free motion sampled at the same instants. Band-limited peaks come from a
    run's step history when it carries one (offline runs), else from its samples, refused
    (None, the reason in ``band_refused``) where the samples cannot represent the model
    (:func:`~psmeid_ros.analysis.peaks.band_rate_refusal`).
    """
    modes = modal_reduction(
        params.EI, params.rho * params.area, params.L, params.n_elements, params.n_modes
    )
    params = resolve_params(params, modes)
    highest = float(modes.frequencies_hz[-1])
    none_run = runs.get("none")
    if none_run is None:
        none_run = simulate(dataclasses.replace(params, damper="none"), modes=modes)
        if any(band_history(r) is None for r in runs.values()):
            # recorded runs: the baseline's band-limited peak from its samples too
            none_run = dataclasses.replace(none_run, step_t=None, step_tip_acceleration=None)
    base_measure = measure_run(
        none_run,
        damper="none",
        window=params.peak_window,
        baseline_max_acc=None,
        slam_free=None,
        acc_bandwidth_hz=params.acc_bandwidth_hz,
        highest_mode_hz=highest,
        chain=(params.sensor_filter_order, params.sensor_filter_hz),
    )
    free = slam_free(params, modes)
    table: dict[str, Any] = {}
    for damper, run in runs.items():
        rel = (release_times or {}).get(damper)
        m: RunMeasures = measure_run(
            run,
            damper=damper,
            window=params.peak_window,
            baseline_max_acc=base_measure.max_abs_tip_acc_m_s2,
            slam_free=free,
            release_time=rel,
            acc_bandwidth_hz=params.acc_bandwidth_hz,
            baseline_max_acc_band=base_measure.max_abs_tip_acc_band_m_s2,
            highest_mode_hz=highest,
            chain=(params.sensor_filter_order, params.sensor_filter_hz),
        )
        table[damper] = m.as_dict()
    sampled = [r for r in (none_run, *runs.values()) if band_history(r) is None]
    refusal = (
        band_rate_refusal(
            params.sample_rate, highest, params.sensor_filter_order, params.sensor_filter_hz
        )
        if sampled
        else None
    )
    return {
        "frequencies_hz": [float(f) for f in modes.frequencies_hz],
        "T_w_s": params.T_w,
        "release_time_s": params.release_step * params.dt,
        "release_delay_factor": params.release_delay_factor,
        "F_w_N": params.F_w_eff,
        "k_ps_N_per_m": params.k_ps_eff,
        "x_ps_m": params.x_ps_design,
        "m_beam_kg": params.m_beam,
        "m_d_kg": params.m_d_eff,
        "damper_mass_ratio": params.mass_ratio,
        "peak_window_s": list(params.peak_window),
        "acc_bandwidth_hz": params.acc_bandwidth_hz,
        "n_modes": params.n_modes,
        "n_elements": params.n_elements,
        "band_refused": refusal,
        "runs": table,
    }


_COLUMNS: tuple[tuple[str, str, float, str], ...] = (
    # key, header, scale, format
    ("max_abs_tip_acc_m_s2", "max|a_tip| m/s2", 1.0, "{:.2f}"),
    ("acc_ratio", "acc ratio", 1.0, "{:.3f}"),
    ("max_abs_tip_acc_band_m_s2", "max|a_band| m/s2", 1.0, "{:.2f}"),
    ("acc_ratio_band", "band ratio", 1.0, "{:.3f}"),
    ("shock_max_tip_vel_m_s", "shock v mm/s", 1e3, "{:.2f}"),
    ("shock_max_tip_disp_m", "shock d um", 1e6, "{:.2f}"),
    ("first_pulse_peak_N", "pulse peak N", 1.0, "{:.2f}"),
    ("first_pulse_duration_s", "pulse ms", 1e3, "{:.3f}"),
    ("release_time_s", "release ms", 1e3, "{:.3f}"),
    ("final_damper_velocity_m_s", "v_d end m/s", 1.0, "{:.3f}"),
    ("max_local_error", "max err m", 1.0, "{:.1e}"),
)


def format_table(summary: Mapping[str, Any]) -> str:
    """Plain-text peak table of a :func:`summarize` result."""
    head = ["damper", *(c[1] for c in _COLUMNS)]
    rows = [head]
    for damper, row in summary["runs"].items():
        cells = [damper]
        for key, _, scale, fmt in _COLUMNS:
            value = row.get(key)
            cells.append("-" if value is None else fmt.format(value * scale))
        rows.append(cells)
    widths = [max(len(r[i]) for r in rows) for i in range(len(head))]
    lines = ["  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    freqs = ", ".join(f"{f:.3f}" for f in summary["frequencies_hz"])
    t0, t1 = summary["peak_window_s"]
    intro = (
        f"modes [Hz]: {freqs}\n"
        f"m_beam = {summary['m_beam_kg']:.4f} kg, m_d = {summary['m_d_kg'] * 1e3:.3f} g, "
        f"T_w = {summary['T_w_s'] * 1e3:.4f} ms, "
        f"nominal release {summary.get('release_delay_factor', 0.1):g} T_w "
        f"at {summary['release_time_s'] * 1e3:.3f} ms, "
        f"F_w = {summary['F_w_N']:.2f} N, k_ps = {summary['k_ps_N_per_m']:.1f} N/m, "
        f"x_ps = {summary['x_ps_m'] * 1e3:.4f} mm\n"
        f"peaks over [{t0 * 1e3:g}, {t1 * 1e3:g}] ms; band: "
        f"{summary.get('acc_bandwidth_hz', 0.0):g} Hz 4th-order Butterworth low-pass\n"
    )
    refused = summary.get("band_refused")
    return intro + "\n".join(lines) + (f"\n{refused}" if refused else "")


#: The bandwidths of the headline, Hz (the full FEM checks the converged model at these).
HEADLINE_BANDS_HZ = (500.0, 1000.0, 2000.0)
#: The SRS natural frequencies of the headline, Hz.
HEADLINE_SRS_HZ = (100.0, 500.0, 1000.0, 2000.0)


def headline(params: PlantParams, runs: Mapping[str, Any]) -> dict[str, Any]:
    """What converges, PSMEID ÷ none, on offline runs (``runs``: ``none`` and ``psmeid``
    :class:`~psmeid_ros.model.simulate.SimResult` with their step histories): the
    band-limited peak ratios at :data:`HEADLINE_BANDS_HZ`, the shock-velocity ratio and the
    SRS ratio (maximax absolute acceleration, zeta 5 %, of the tip's shock acceleration) at
    :data:`HEADLINE_SRS_HZ`, all of what the sensor chain reports; and the raw peak ratio
    of the unfiltered tip acceleration, which has no converged value."""
    from psmeid_ros.analysis.peaks import window_mask
    from psmeid_ros.analysis.shock import max_abs_band

    none, psm = runs["none"], runs["psmeid"]
    free = slam_free(params)
    bands = {}
    for bw in HEADLINE_BANDS_HZ:
        peaks = []
        for r in (psm, none):
            t, a = band_history(r) or (r.t, r.tip_acceleration)
            peaks.append(max_abs_band(t, a, bw, window_mask(t, params.peak_window)))
        bands[bw] = peaks[0] / peaks[1]
    mask = window_mask(none.t, params.peak_window)
    shock = [float(np.max(np.abs(r.tip_velocity - free.tip_velocity)[mask])) for r in (psm, none)]
    srs = _srs_ratios(params, {"none": none, "psmeid": psm}, free)
    raw_runs: tuple[Any, ...] = (psm, none)
    if params.sensor_filter_order:  # the raw peak is the unfiltered tip's
        ideal = dataclasses.replace(params, sensor_filter_order=0)
        raw_runs = tuple(
            simulate(dataclasses.replace(ideal, damper=d), release_step=r.release_step)
            for d, r in (("psmeid", psm), ("none", none))
        )
    raw = [float(np.max(np.abs(r.tip_acceleration[mask]))) for r in raw_runs]
    return {
        "band_ratio": {f"{bw:g}": v for bw, v in bands.items()},
        "shock_velocity_ratio": shock[0] / shock[1],
        "srs_ratio": srs,
        "raw_ratio": raw[0] / raw[1],
        "n_modes": params.n_modes,
    }


def _srs_ratios(params: PlantParams, runs: Mapping[str, Any], free: Any) -> dict[str, float]:
    from psmeid_ros.analysis.convergence import spectra

    freqs = np.asarray(HEADLINE_SRS_HZ, dtype=np.float64)
    spec = spectra(params, runs, free, f_hz=freqs)
    ratio = spec["psmeid"].max_abs_acc_m_s2 / spec["none"].max_abs_acc_m_s2
    return {f"{f:g}": float(v) for f, v in zip(HEADLINE_SRS_HZ, ratio, strict=True)}


def format_headline(h: Mapping[str, Any]) -> str:
    """The headline in three lines: what converges first, then the raw peak's caveat."""
    b = h["band_ratio"]
    s = h["srs_ratio"]
    return (
        "PSMEID / none where the model has converged: band-limited peak "
        + ", ".join(f"{b[k]:.3f} ({float(k):g} Hz)" for k in b)
        + f"; shock velocity {h['shock_velocity_ratio']:.3f}\n"
        + "SRS (zeta 5 %, shock acceleration) "
        + ", ".join(f"{s[k]:.2f} at {float(k):g} Hz" for k in s)
        + "\n"
        + f"raw peak ratio (unfiltered tip) {h['raw_ratio']:.2f} with {h['n_modes']} modes: "
        "no converged value, it grows with the model's resolution (the full FEM: about 2 "
        "and more)"
    )
