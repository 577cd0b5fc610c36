"""The report's convergence section: the study, the bandwidth and SRS pictures, Figs. 6, 9,
10 and the release-delay budget on the converged model, and which conclusions survive."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from psmeid_ros.analysis.convergence import METRICS
from psmeid_ros.analysis.paper.compute import PaperResults
from psmeid_ros.analysis.paper.findings import Variant
from psmeid_ros.analysis.paper.text import fmt, md_table

__all__ = ["CONCLUSIONS", "Conclusion", "convergence_section", "survives"]

Figures = Mapping[str, str]


@dataclass(frozen=True)
class Conclusion:
    """One of the paper's conclusions, checked on a :class:`Variant`.

    Attributes:
        claim: the conclusion as the paper (or the 5-mode reproduction) states it.
        value: the variant's number(s) behind it, as text.
        holds: whether the variant supports the claim.
    """

    claim: str
    value: Callable[[Variant], str]
    holds: Callable[[Variant], bool]


def _fig6_ratio(v: Variant, damper: str = "psmeid") -> float:
    r = v.fig6_ratio(damper)
    return float("nan") if r is None else r


def _intervals(iv: tuple[tuple[float, float], ...]) -> str:
    return ", ".join(f"{a:.2f}–{b:.2f}" for a, b in iv) or "none"


def _budget(v: Variant) -> str:
    d = v.delay
    if not d.beats_pmeid:
        return "never beats PMEID"
    b = d.budget_vs_pmeid
    nominal = f"{fmt(b, '{:.3f}')} T_w" if b is not None else "the nominal delay does not help"
    return f"{nominal} (beats PMEID for {_intervals(d.beats_pmeid)} T_w)"


CONCLUSIONS: tuple[Conclusion, ...] = (
    Conclusion(
        "PSMEID cuts the peak tip acceleration (Fig. 6a, m_d = 0.005 m_beam: ratio < 1)",
        lambda v: f"{_fig6_ratio(v):.3f}",
        lambda v: _fig6_ratio(v) < 1.0,
    ),
    Conclusion(
        "PSMEID below PMEID at every mass ratio (Fig. 9)",
        lambda v: (
            f"{v.fig9.psmeid_range[0]:.3f}–{v.fig9.psmeid_range[1]:.3f} vs "
            f"{v.fig9.pmeid_range[0]:.3f}–{v.fig9.pmeid_range[1]:.3f}"
        ),
        lambda v: v.fig9.psmeid_below_pmeid_all,
    ),
    Conclusion(
        "PSMEID below no damper at every mass ratio (Fig. 9)",
        lambda v: f"max {v.fig9.psmeid_range[1]:.3f}",
        lambda v: v.fig9.psmeid_below_one_all,
    ),
    Conclusion(
        "the lightest damper is best (PSMEID's ratio grows steadily with m_d)",
        lambda v: f"best at {v.fig9.psmeid_best[0]:g}",
        lambda v: v.fig9.psmeid_increasing,
    ),
    Conclusion(
        "PMEID never helps (ratio ≥ 1 at every mass ratio)",
        lambda v: f"min {v.fig9.pmeid_range[0]:.3f}",
        lambda v: v.fig9.pmeid_range[0] >= 1.0 - 1e-3,
    ),
    Conclusion(
        "best damper position at the centre (Fig. 10, m_d = 0.005 m_beam)",
        lambda v: f"{v.fig10[0].psmeid.best_x_over_L:.3f} L ({v.fig10[0].psmeid.best_ratio:.3f})",
        lambda v: v.fig10[0].psmeid_best_near_centre,
    ),
    Conclusion(
        "release-delay budget: the latest release, from the nominal delay on, at which "
        "PSMEID still beats PMEID",
        _budget,
        lambda v: v.delay.budget_vs_pmeid is not None,
    ),
    Conclusion(
        "PSMEID about halves the shock velocity (Fig. 6a, PSMEID / none)",
        lambda v: f"{_shock_ratio(v):.3f}",
        lambda v: _shock_ratio(v) < 0.6,
    ),
)


def _shock_ratio(v: Variant) -> float:
    pair = v.fig6[0].shock_max_tip_vel_m_s
    if pair.psmeid is None or not pair.none:
        return float("nan")
    return pair.psmeid / pair.none


def survives(variants: Mapping[str, Variant]) -> list[tuple[Conclusion, list[str], str]]:
    """Each conclusion's value on every variant and whether it survives convergence:
    the paper's variant (first) against the converged band-limited one (last)."""
    vs = list(variants.values())
    paper, conv_raw, conv_band = vs[0], vs[-2], vs[-1]
    out = []
    for c in CONCLUSIONS:
        cells = [c.value(v) + (" ✓" if c.holds(v) else " ✗") for v in vs]
        before, after = c.holds(paper), c.holds(conv_band)
        if before and after:
            verdict = "survives" + ("" if c.holds(conv_raw) else " (band-limited only)")
        elif before:
            verdict = "**does not survive**"
        elif after:
            verdict = "holds once converged (not in the 5-mode model)"
        else:
            verdict = "fails on both"
        out.append((c, cells, verdict))
    return out


def _span(values: list[float], spec: str) -> str:
    lo, hi = spec.format(min(values)), spec.format(max(values))
    return lo if lo == hi else f"{lo}–{hi}"


def _fig(figures: Figures, key: str, caption: str) -> str:
    return f"![{caption}]({figures[key]})\n" if key in figures else ""


def _study_table(res: PaperResults) -> str:
    study = res.converged.study
    picks = (
        ("none", "max_abs_tip_acc_m_s2"),
        ("psmeid", "max_abs_tip_acc_m_s2"),
        ("psmeid", "acc_ratio"),
        ("none", "max_abs_tip_acc_band_m_s2"),
        ("psmeid", "acc_ratio_band"),
        ("pmeid", "acc_ratio_band"),
        ("none", "shock_max_tip_vel_m_s"),
        ("psmeid", "shock_max_tip_vel_m_s"),
        ("psmeid", "shock_max_tip_disp_m"),
        ("psmeid", "final_damper_velocity_m_s"),
    )
    rows = []
    for name in ("modes", "elements"):
        for damper, metric in picks:
            v = study.verdict(name, damper, metric)
            label, scale, unit = METRICS[metric]
            u = f" {unit}" if unit else ""
            rows.append(
                [
                    name,
                    damper,
                    label,
                    fmt(v.values[0], "{:.4g}", scale) + u,
                    fmt(v.finest, "{:.4g}", scale) + u,
                    v.text,
                ]
            )
    return md_table(["study", "damper", "metric", "coarsest", "finest", "verdict"], rows)


def _at_bandwidth(r: Mapping[str, list[float]], damper: str, f: float) -> float:
    x = np.log(np.asarray(r["bandwidth_hz"]))
    return float(np.interp(np.log(f), x, np.asarray(r[damper])))


def _upward_crossing(r: Mapping[str, list[float]], key: str) -> float | None:
    """The bandwidth above the ratio's minimum where it first reaches 1 (log-interpolated)."""
    f = np.asarray(r["bandwidth_hz"])
    y = np.asarray(r[key])
    k = int(np.argmin(y))
    for i in range(k, f.size - 1):
        if y[i] < 1.0 <= y[i + 1]:
            w = (1.0 - y[i]) / (y[i + 1] - y[i])
            return float(np.exp(np.log(f[i]) + w * (np.log(f[i + 1]) - np.log(f[i]))))
    return None


def _bandwidth_text(res: PaperResults) -> str:
    p = res.params
    ratios = res.converged.bandwidth_ratios
    labels = list(ratios)
    conv = ratios[labels[-1]]
    bands = [f for f in (100.0, 200.0, 500.0, 1000.0, 2000.0, 5000.0) if f < 0.45 * p.sample_rate]
    rows = []
    for label, r in ratios.items():
        for key, what in (("psmeid", "tip acceleration"), ("psmeid_shock", "shock acceleration")):
            rows.append([label, what, *(f"{_at_bandwidth(r, key, f):.3f}" for f in bands)])
    cross = _upward_crossing(conv, "psmeid")
    in_band = [i for i, f in enumerate(conv["bandwidth_hz"]) if f <= p.acc_bandwidth_hz]
    shock = [ratios[lab]["psmeid_shock"][i] for lab in labels for i in in_band]
    shock += [_at_bandwidth(ratios[lab], "psmeid_shock", p.acc_bandwidth_hz) for lab in labels]
    a0 = ", ".join(f"{ratios[lab]['a0_m_s2'][0]:+.1f} m/s² ({lab})" for lab in labels)
    return (
        "PSMEID / none, band-limited peak of the tip acceleration (what the accelerometer "
        "reads) and of the shock acceleration (run minus slam-free, as for shock velocity), "
        "against the accelerometer bandwidth, m_d = 0.005 m_beam:\n\n"
        + md_table(["model", "signal", *(f"{f:g} Hz" for f in bands)], rows)
        + "\n\nOn the converged model the tip-acceleration ratio crosses 1 at "
        + fmt(cross, "{:.0f} Hz")
        + ": PSMEID cuts the low-frequency shock and adds high-frequency acceleration, which "
        "the 5-mode model cannot carry (its ratio stays at its raw value above its top "
        f"mode). The *shock* acceleration ratio stays at {min(shock):.2f}–{max(shock):.2f} "
        f"for every bandwidth up to {p.acc_bandwidth_hz:g} Hz on both models: the slam's own "
        "low-frequency acceleration is more than halved. The narrow-band tip-acceleration "
        "ratios differ between the models because the filter starts from the tip "
        f"acceleration at t = 0, {a0}: gravity switched on an undeflected hull is a point "
        "force step too (at L/2; the continuum's tip starts at 0, which the modal sum "
        "approaches slowly, and a distributed weight, `gravity: distributed`, starts every "
        "point but the pin at −g), and the slam-free vibration it starts is in every run "
        "alike. The "
        f"default bandwidth, {p.acc_bandwidth_hz:g} Hz, passes the paper's five modes (688 "
        "Hz: −0.2 dB through the 4th-order Butterworth) and attenuates what the 5-mode model "
        "cannot represent (≥ 3 kHz: −38 dB): the band in which the paper's model and a "
        "converged one can be compared (docs/physics.md).\n"
    )


def _srs_text(res: PaperResults) -> str:
    rows = []
    for label, by_damper in res.converged.srs.items():
        none = by_damper["none"]
        for d, s in by_damper.items():
            k = int(np.argmax(s.max_abs_acc_m_s2))
            ratio = {
                f: float(np.interp(np.log(f), np.log(s.f_hz), s.max_abs_acc_m_s2))
                / float(np.interp(np.log(f), np.log(none.f_hz), none.max_abs_acc_m_s2))
                for f in (100.0, 400.0, 1000.0, 5000.0)
            }
            rows.append(
                [
                    label,
                    d,
                    f"{s.max_abs_acc_m_s2[k]:.0f} at {s.f_hz[k]:.0f} Hz",
                    f"{np.max(s.pseudo_velocity_m_s) * 1e3:.1f}",
                    *(f"{r:.2f}" for r in ratio.values()),
                ]
            )
    return (
        md_table(
            [
                "model",
                "damper",
                "SRS peak [m/s²]",
                "max pseudo-velocity [mm/s]",
                "SRS / none at 100 Hz",
                "400 Hz",
                "1 kHz",
                "5 kHz",
            ],
            rows,
        )
        + "\n"
    )


def _variants_table(res: PaperResults) -> str:
    assert res.findings is not None
    rows = []
    for label, v in res.findings.variants.items():
        rows.append(
            [
                label,
                fmt(v.fig6_ratio("pmeid")),
                fmt(v.fig6_ratio("psmeid")),
                f"{v.fig9.psmeid_range[0]:.3f}–{v.fig9.psmeid_range[1]:.3f}",
                f"{v.fig9.pmeid_range[0]:.3f}–{v.fig9.pmeid_range[1]:.3f}",
                f"{v.fig10[0].psmeid.best_x_over_L:.3f} L" if v.fig10 else "–",
                _intervals(v.delay.beats_pmeid),
                _intervals(v.delay.beats_none),
            ]
        )
    return md_table(
        [
            "model, metric",
            "Fig. 6a PMEID",
            "Fig. 6a PSMEID",
            "Fig. 9 PSMEID",
            "Fig. 9 PMEID",
            "Fig. 10 best x_d",
            "delays beating PMEID [T_w]",
            "delays beating none [T_w]",
        ],
        rows,
    )


def _in_short(res: PaperResults) -> str:
    assert res.findings is not None
    vs = list(res.findings.variants.values())
    paper, conv_raw, conv_band = vs[0], vs[-2], vs[-1]
    b0, b1 = vs[1].delay.budget_vs_pmeid, conv_band.delay.budget_vs_pmeid
    start = conv_band.delay.beats_pmeid[0][0] if conv_band.delay.beats_pmeid else None
    return (
        f"In short: on the converged model PSMEID's band-limited ratio is "
        f"{fmt(conv_band.fig6_ratio('psmeid'))} ({res.params.acc_bandwidth_hz:g} Hz; the "
        f"paper's 5-mode headline is {fmt(paper.fig6_ratio('psmeid'))}) and the shock velocity "
        f"ratio {_shock_ratio(conv_band):.3f} (5 modes: {_shock_ratio(paper):.3f}). PSMEID's "
        "benefit is real in the band the paper's model resolves and in the shock velocity and "
        "displacement. The raw 'peak acceleration ratio' has no converged value (here "
        f"{fmt(conv_raw.fig6_ratio('psmeid'))}; it grows with the resolution, the full FEM "
        "gives about 2 and more), and every raw-ratio figure built on it is a property of the "
        f"5-mode truncation. The trigger's budget (band-limited) is {fmt(b0, '{:.3f}')} T_w on "
        f"the 5-mode model and {fmt(b1, '{:.3f}')} T_w converged, where a release before "
        f"{fmt(start, '{:.2f}')} T_w no longer beats PMEID. A statement about peak "
        "acceleration must name its bandwidth.\n"
    )


def headline_text(res: PaperResults) -> str:
    """The converged answer in one paragraph: what converges first, then the raw peak."""
    h = res.converged.headline
    b = h["band_ratio"]
    s = h["srs_ratio"]
    return (
        f"**The converged answer** ({res.converged.params.n_modes} modes on "
        f"{res.converged.params.n_elements} elements, PSMEID ÷ none at m_d = "
        f"{res.converged.params.mass_ratio:g} m_beam; the full FEM agrees to 0.001 in the "
        "bands and 0.01 in the shock velocity, docs/physics.md): band-limited peak tip "
        "acceleration "
        + ", ".join(f"{b[k]:.3f} ({float(k):g} Hz)" for k in b)
        + f"; shock velocity {h['shock_velocity_ratio']:.3f}; SRS (ζ 5 %) "
        + ", ".join(f"{s[k]:.2f} at {float(k):g} Hz" for k in s)
        + ": PSMEID halves the low-frequency shock and adds content above about 1 kHz. "
        f"The raw peak ratio ({h['raw_ratio']:.2f} on this model) has no converged value: "
        "it grows with the resolution (the full FEM gives about 2 and more).\n"
    )


def _rayleigh_text(res: PaperResults) -> str:
    r = res.converged.rayleigh
    rows = []
    for form, label in (
        ("elastic", "elastic modes only (the rigid rotation undamped; the default)"),
        ("standard", "standard αM + βK (α also brakes the rigid rotation)"),
    ):
        h = r[form]
        rows.append(
            [
                label,
                *(f"{h['band_ratio'][k]:.3f}" for k in ("500", "1000", "2000")),
                f"{h['shock_velocity_ratio']:.3f}",
                f"{h['raw_ratio']:.3f}",
            ]
        )
    return (
        "Rayleigh damping of 2 % at the first and fourth elastic modes (59.5 and 688 Hz) on "
        "the converged model, PSMEID ÷ none, in the two conventions (`rayleigh_form`; both "
        "agree with the full FEM in the same convention to 0.001, docs/physics.md):\n\n"
        + md_table(
            ["Rayleigh form", "500 Hz", "1 kHz", "2 kHz", "shock velocity", "raw peak"], rows
        )
        + "\n\nThe convention moves the 1 and 2 kHz ratios by more than the full FEM's "
        "bound (0.005): a damped result must say which form it uses.\n"
    )


def convergence_section(res: PaperResults, figures: Figures) -> str:
    """Markdown of the convergence section."""
    assert res.findings is not None
    study, c, p = res.converged.study, res.converged, res.params
    modes = study.study("modes")
    elements = study.study("elements")
    survival = survives(res.findings.variants)
    labels = list(res.findings.variants)
    srows = [[cl.claim, *cells, verdict] for cl, cells, verdict in survival]
    kept = sum(1 for *_, v in survival if v.startswith("survives"))
    band_only = sum(1 for *_, v in survival if v.endswith("(band-limited only)"))
    out = [
        "## Convergence in the number of modes — which conclusions survive\n",
        f"The paper keeps {p.n_modes} modes (highest {modes[0].highest_mode_hz:.0f} Hz). The "
        "spring's release is a force step on the hull, and the raw tip acceleration of a beam "
        "under a point force step has content at every mode: it does not converge as modes "
        f"are added. The study (`psmeid convergence`, tolerance {study.tol:.0%}, the last "
        "three resolutions within it) runs none / PMEID / PSMEID at n_modes "
        + ", ".join(str(x.n_modes) for x in modes)
        + f" on {modes[-1].n_elements} elements (highest mode up to "
        f"{modes[-1].highest_mode_hz / 1e3:.1f} kHz) and at n_elements "
        + ", ".join(str(x.n_elements) for x in elements)
        + f" with {elements[0].n_modes if elements else 0} modes; the DP5 step follows the "
        "highest mode kept (`dt: auto`: "
        + _span([x.dt_s * 1e6 for x in modes], "{:g}")
        + " µs, DP5 stability bound "
        + _span([x.h_stab_s * 1e6 for x in modes], "{:.2f}")
        + " µs). Band-limited: "
        f"{p.acc_bandwidth_hz:g} Hz, 4th-order Butterworth, causal.\n",
        _fig(figures, "convergence", "convergence of every metric in n_modes and n_elements"),
        _study_table(res) + "\n",
        "### Acceleration ratio against the accelerometer's bandwidth\n",
        _fig(figures, "bandwidth", "band-limited acceleration ratio against bandwidth"),
        _bandwidth_text(res),
        "### Shock response spectrum\n",
        _fig(figures, "srs", "shock response spectra"),
        "Maximax absolute-acceleration SRS (ζ = 0.05, 10 Hz–10 kHz, 1/12 octave, "
        "ramp-invariant SDOF filters) and pseudo-velocity of the tip's shock acceleration "
        "(run minus slam-free), over the peak window, m_d = 0.005 m_beam:\n",
        _srs_text(res),
        "### Rayleigh damping: elastic modes only or standard αM + βK\n",
        _rayleigh_text(res),
        "### Figs. 6, 9, 10 and the release-delay budget, recomputed\n",
        f"The same sweeps on the converged model ({c.params.n_modes} modes, "
        f"{c.params.n_elements} elements, `params/converged.yaml`), each with the raw and the "
        "band-limited acceleration ratio, beside the paper's 5-mode model:\n",
        _fig(figures, "fig6_converged", "Fig. 6a on the converged model"),
        _fig(figures, "fig9_converged", "Fig. 9, both models, raw and band-limited"),
        _fig(figures, "fig10_converged", "Fig. 10, both models, raw and band-limited"),
        _fig(figures, "delay_converged", "release delay, both models, raw and band-limited"),
        _variants_table(res) + "\n",
        "### Which conclusions survive\n",
        f"{kept} of {len(survival)} conclusions survive convergence when the acceleration is "
        f"band-limited, {band_only} of them *only* band-limited: on the converged model's raw "
        "peak they fail (✓ holds, ✗ fails on that model and metric; 'after convergence' "
        "compares the paper's 5-mode raw column with the converged band-limited one):\n",
        md_table(["conclusion", *labels, "after convergence"], srows) + "\n",
        _in_short(res),
    ]
    return "\n".join(out)
