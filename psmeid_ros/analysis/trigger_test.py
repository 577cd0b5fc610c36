"""Offline trigger testing: the pure trigger core fed a recorded sample stream, tick by tick.

The same tick arithmetic as the trigger node: one :meth:`TriggerCore.step` per received
sample with its sample index as the tick. Perturbations (noise, drops, duplicates, ...)
come from :mod:`psmeid_ros.trigger.perturb`; each one is judged against a stated
expectation and reported as a pass/fail line.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from psmeid_ros.trigger.core import (
    ACTION_RELEASE,
    FAULT_CLOCK_BACKWARDS,
    FAULT_MISSING,
    FAULT_NAN,
    FAULT_STUCK,
    STATE_DETECTED,
    STATE_NAMES,
    STATE_RELEASED,
    TriggerCore,
    TriggerParams,
)

__all__ = [
    "Decisions",
    "Expectation",
    "PerturbationCase",
    "Stream",
    "TriggerReport",
    "contact_onset",
    "default_cases",
    "evaluate",
    "format_report",
    "margin_sweep",
    "run_cases",
    "stream_from_arrays",
]

IntArray = NDArray[np.int64]
FloatArray = NDArray[np.float64]

FAULT_NAMES = {
    FAULT_NAN: "NAN",
    FAULT_MISSING: "MISSING",
    FAULT_CLOCK_BACKWARDS: "CLOCK_BACKWARDS",
    FAULT_STUCK: "STUCK",
}


def fault_names(bits: int) -> list[str]:
    """Names of the fault bits set in ``bits``."""
    return [name for bit, name in FAULT_NAMES.items() if bits & bit]


@dataclass(frozen=True)
class Stream:
    """A recorded plant stream as the trigger sees it.

    Attributes:
        ticks: sample indices k (int64), in arrival order.
        wave_force: wave contact compression per sample, N.
        tip_acceleration: tip acceleration per sample, m/s^2.
        sample_period: s.
        recorded_detection: detection sample of the recorded release command (None: none).
        recorded_release: sample the recorded release command answers (None: no release).
    """

    ticks: IntArray
    wave_force: FloatArray
    tip_acceleration: FloatArray
    sample_period: float
    recorded_detection: int | None = None
    recorded_release: int | None = None
    #: wave force above which contact counts as begun (N): 0, or 5 sigma of sensor noise
    onset_level: float = 0.0
    #: the stream comes from a recording whose trigger decisions are known (a bag): then
    #: recorded_release None means "the recorded trigger never released"
    has_recording: bool = False

    def signal(self, name: str) -> FloatArray:
        """The detector input named by TriggerParams.detector_signal."""
        return self.wave_force if name == "wave_force" else self.tip_acceleration


def contact_onset(stream: Stream) -> int | None:
    """True contact onset: the sample before the first wave force above ``onset_level``
    (the gap closes between the two), as a sample index; None without contact."""
    pos = np.nonzero(stream.wave_force > stream.onset_level)[0]
    if pos.size == 0:
        return None
    i = int(pos[0])
    return int(stream.ticks[max(i - 1, 0)])


@dataclass(frozen=True)
class Decisions:
    """What the trigger core decided over one stream."""

    detection_sample: int | None
    release_sample: int | None
    releases: int
    final_state: str
    faults: list[str]
    fault_sample: int | None
    duplicates: int

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def evaluate(
    ticks: Sequence[int] | IntArray, values: Sequence[float] | FloatArray, params: TriggerParams
) -> Decisions:
    """Feed (tick, value) pairs through a fresh TriggerCore exactly as the node does."""
    core = TriggerCore(params)
    release = None
    detection = None
    releases = 0
    fault_at = None
    for k, x in zip(
        np.asarray(ticks).tolist(), np.asarray(values, dtype=float).tolist(), strict=True
    ):
        if core.step(int(k), float(x)) == ACTION_RELEASE:
            releases += 1
            release = int(k)
        if detection is None and core.state in (STATE_DETECTED, STATE_RELEASED):
            detection = int(core.k_det)
        if fault_at is None and core.faults:
            fault_at = int(k)
    return Decisions(
        detection_sample=detection,
        release_sample=release,
        releases=releases,
        final_state=STATE_NAMES[core.state],
        faults=fault_names(core.faults),
        fault_sample=fault_at,
        duplicates=int(core.duplicates),
    )


@dataclass(frozen=True)
class Expectation:
    """What a perturbed run must show.

    Attributes:
        release: "same" (within ``tolerance`` samples of the clean run), "none" (no release),
            or "any" (release or not).
        fault: a fault name that must be raised (None: no fault allowed, "any": don't care).
        tolerance: samples.
    """

    release: str = "same"
    fault: str | None = None
    tolerance: int = 2


@dataclass(frozen=True)
class PerturbationCase:
    """One perturbation with its arguments and the expectation it is judged by."""

    name: str
    apply: Callable[[IntArray, FloatArray], tuple[Any, Any]]
    expect: Expectation
    description: str = ""
    params: TriggerParams | None = None
    #: expectation computed from the perturbed (ticks, values), overriding ``expect``
    expect_fn: Callable[[IntArray, FloatArray], Expectation] | None = None


@dataclass
class TriggerReport:
    """Everything ``psmeid trigger-test`` prints."""

    params: TriggerParams
    sample_period: float
    onset_sample: int | None
    clean: Decisions
    matches_recording: bool | None
    recorded_release: int | None
    recorded_detection: int | None
    cases: list[dict[str, Any]] = field(default_factory=list)

    @property
    def detection_lag_samples(self) -> int | None:
        if self.clean.detection_sample is None or self.onset_sample is None:
            return None
        return self.clean.detection_sample - self.onset_sample

    @property
    def passed(self) -> bool:
        ok = all(c["passed"] for c in self.cases)
        return ok and self.matches_recording is not False

    def as_dict(self) -> dict[str, Any]:
        t = self.sample_period
        clean = self.clean
        return {
            "trigger_params": dataclasses.asdict(self.params),
            "sample_period_s": t,
            "onset_sample": self.onset_sample,
            "detection_sample": clean.detection_sample,
            "detection_time_s": None
            if clean.detection_sample is None
            else clean.detection_sample * t,
            "release_sample": clean.release_sample,
            "release_time_s": None if clean.release_sample is None else clean.release_sample * t,
            "detection_lag_samples": self.detection_lag_samples,
            "detection_lag_s": None
            if self.detection_lag_samples is None
            else self.detection_lag_samples * t,
            "recorded_detection_sample": self.recorded_detection,
            "recorded_release_sample": self.recorded_release,
            "matches_recording": self.matches_recording,
            "final_state": clean.final_state,
            "faults": clean.faults,
            "perturbations": self.cases,
            "passed": self.passed,
        }


def _judge(e: Expectation, clean: Decisions, got: Decisions, onset: int | None) -> tuple[bool, str]:
    reasons = []
    if got.releases > 1:
        reasons.append(f"released {got.releases} times")
    if got.release_sample is not None and onset is not None and got.release_sample < onset:
        reasons.append(f"false release at {got.release_sample} before contact onset {onset}")
    if e.release == "none" and got.release_sample is not None:
        reasons.append(f"released at {got.release_sample}, expected no release")
    if e.release == "same":
        if got.release_sample is None or clean.release_sample is None:
            if got.release_sample != clean.release_sample:
                reasons.append(f"release {got.release_sample} vs clean {clean.release_sample}")
        elif abs(got.release_sample - clean.release_sample) > e.tolerance:
            reasons.append(
                f"release at {got.release_sample}, clean {clean.release_sample} "
                f"(tolerance {e.tolerance} samples)"
            )
    if e.fault is None and got.faults:
        reasons.append(f"unexpected fault {','.join(got.faults)}")
    elif e.fault not in (None, "any") and e.fault not in got.faults:
        reasons.append(f"expected fault {e.fault}, got {','.join(got.faults) or 'none'}")
    return not reasons, "; ".join(reasons) or "ok"


def run_cases(
    stream: Stream, params: TriggerParams, cases: Sequence[PerturbationCase]
) -> TriggerReport:
    """Clean run, comparison with the recorded release, and every perturbation case."""
    values = stream.signal(params.detector_signal)
    clean = evaluate(stream.ticks, values, params)
    onset = contact_onset(stream)
    matches = None
    if stream.has_recording or stream.recorded_release is not None:
        matches = (
            clean.release_sample == stream.recorded_release
            and clean.detection_sample == stream.recorded_detection
        )
    report = TriggerReport(
        params,
        stream.sample_period,
        onset,
        clean,
        matches,
        stream.recorded_release,
        stream.recorded_detection,
    )
    for case in cases:
        p = case.params or params
        base = (
            clean
            if case.params is None
            else evaluate(stream.ticks, stream.signal(p.detector_signal), p)
        )
        ticks, vals = case.apply(stream.ticks.copy(), stream.signal(p.detector_signal).copy())
        ticks = np.asarray(ticks, dtype=np.int64)
        expect = case.expect_fn(ticks, vals) if case.expect_fn else case.expect
        got = evaluate(ticks, vals, p)
        ok, why = _judge(expect, base, got, onset)
        report.cases.append(
            {
                "name": case.name,
                "description": case.description,
                "expect": dataclasses.asdict(expect),
                "release_sample": got.release_sample,
                "detection_sample": got.detection_sample,
                "faults": got.faults,
                "final_state": got.final_state,
                "passed": ok,
                "reason": why,
            }
        )
    return report


def _max_gap_before(ticks: IntArray, until: int | None) -> int:
    """Largest run of missing ticks between received samples up to tick ``until``."""
    t = np.asarray(ticks, dtype=np.int64)
    if until is not None:
        t = t[t <= until]
    return int(np.max(np.diff(t)) - 1) if t.size > 1 else 0


def _drop_run(
    ticks: IntArray, values: FloatArray, start: int, length: int
) -> tuple[IntArray, FloatArray]:
    keep = np.ones(ticks.size, dtype=bool)
    keep[start : start + length] = False
    return ticks[keep], values[keep]


def _swap_at(ticks: IntArray, values: FloatArray, at: int) -> tuple[IntArray, FloatArray]:
    t, v = ticks.copy(), values.copy()
    t[[at, at + 1]] = t[[at + 1, at]]
    v[[at, at + 1]] = v[[at + 1, at]]
    return t, v


def default_cases(stream: Stream, params: TriggerParams, seed: int = 0) -> list[PerturbationCase]:
    """The standard perturbation matrix with its expectations.

    Random perturbations use :mod:`psmeid_ros.trigger.perturb` with ``seed``; targeted
    faults are placed one sample before the clean detection, where they must block the
    release. Levels scale with the detector threshold and the signal's peak.
    """
    from psmeid_ros.trigger import perturb as P  # noqa: N812

    values = stream.signal(params.detector_signal)
    finite = values[np.isfinite(values)]
    peak = float(np.max(np.abs(finite))) if finite.size else 1.0
    thr = params.threshold
    clean = evaluate(stream.ticks, values, params)
    slam = clean.release_sample is not None
    same = "same" if slam else "none"
    # index (in arrival order) one sample before the detection
    det = clean.detection_sample
    where = int(np.searchsorted(stream.ticks, det)) - 1 if det is not None else 1
    where = max(where, 1)
    gap = params.max_gap

    def dropped_expect(t: IntArray, _v: FloatArray) -> Expectation:
        # lossy link: on time within max_gap + 1 samples unless a hole wider than max_gap
        # opens before the release, which must then fault (MISSING) and never fire.
        if slam and _max_gap_before(t, clean.release_sample) > gap:
            return Expectation("none", "MISSING")
        return Expectation(same, "any", gap + 1)

    cases = [
        PerturbationCase(
            "noise",
            lambda t, v: P.gaussian_noise(t, v, seed=seed, sigma=0.1 * thr),
            Expectation(same, None, 3),
            f"gaussian noise, sigma 0.1 x threshold, seed {seed}",
        ),
        PerturbationCase(
            "bias",
            lambda t, v: P.bias(t, v, offset=0.3 * thr),
            Expectation(same, None, 3),
            "constant bias +0.3 x threshold",
        ),
        PerturbationCase(
            "quantise",
            lambda t, v: P.quantize(t, v, bits=12, full_scale=2.0 * max(peak, thr)),
            Expectation(same, None, 1),
            "12-bit ADC over +-2 x max(peak, threshold)",
        ),
        PerturbationCase(
            "clip",
            lambda t, v: P.saturate(t, v, high=max(0.5 * peak, 2.0 * thr)),
            Expectation(same, None, 0),
            "sensor saturates at 0.5 x peak",
        ),
        PerturbationCase(
            "duplicate",
            lambda t, v: P.duplicate_samples(t, v, seed=seed, fraction=0.05),
            Expectation(same, None, 0),
            f"5 % of samples delivered twice, seed {seed}",
        ),
        PerturbationCase(
            "drop",
            lambda t, v: P.drop_samples(t, v, seed=seed, fraction=0.05),
            Expectation(same, "any", gap + 1),
            f"5 % of samples lost at random, seed {seed}",
            expect_fn=dropped_expect,
        ),
        PerturbationCase(
            "drop-burst",
            lambda t, v: _drop_run(t, v, where, gap + 3),
            Expectation("none", "MISSING"),
            f"{gap + 3} consecutive samples lost just before detection",
        ),
        PerturbationCase(
            "reorder",
            lambda t, v: _swap_at(t, v, where),
            Expectation("none", "CLOCK_BACKWARDS"),
            "two samples swapped just before detection",
        ),
        PerturbationCase(
            "nan-burst",
            lambda t, v: P.nan_burst(t, v, start=where, length=3),
            Expectation("none", "NAN"),
            "3 NaN samples just before detection",
        ),
        PerturbationCase(
            "stuck",
            lambda t, v: P.stuck(t, v, start=where),
            Expectation("none", "STUCK"),
            "sensor frozen from just before detection (stuck_samples = 5)",
            params=dataclasses.replace(params, stuck_samples=5),
        ),
    ]
    if not slam:
        # without a slam the targeted faults are placed early and only must not fire
        cases = [c for c in cases if c.name not in ("drop-burst", "reorder", "nan-burst", "stuck")]
    return cases


def margin_sweep(
    slam: Stream,
    quiet: Stream | None,
    params: TriggerParams,
    thresholds: Sequence[float],
    debounces: Sequence[int],
) -> dict[str, Any]:
    """Threshold/debounce grid: which settings detect the slam and never fire without one.

    The margin is the gap between the largest no-slam detector level (the quiet stream, or
    the slam stream before contact onset) and the slam's peak level.
    """
    sig = params.detector_signal
    level = (np.abs) if sig == "tip_acceleration" else (lambda v: v)
    onset = contact_onset(slam)
    if quiet is not None:
        noise_max = float(np.nanmax(level(quiet.signal(sig))))
    else:
        mask = slam.ticks < (onset if onset is not None else slam.ticks.max() + 1)
        noise_max = float(np.nanmax(level(slam.signal(sig))[mask])) if mask.any() else 0.0
    slam_max = float(np.nanmax(level(slam.signal(sig))))
    rows = []
    for thr in thresholds:
        for deb in debounces:
            p = dataclasses.replace(params, threshold=float(thr), debounce=int(deb))
            d = evaluate(slam.ticks, slam.signal(sig), p)
            false = None
            if quiet is not None:
                false = evaluate(quiet.ticks, quiet.signal(sig), p).release_sample is not None
            rows.append(
                {
                    "threshold": float(thr),
                    "debounce": int(deb),
                    "detection_sample": d.detection_sample,
                    "release_sample": d.release_sample,
                    "lag_samples": None
                    if d.detection_sample is None or onset is None
                    else d.detection_sample - onset,
                    "false_release_on_quiet": false,
                }
            )
    return {
        "signal": sig,
        "largest_no_slam_level": noise_max,
        "slam_peak_level": slam_max,
        "margin": slam_max - noise_max,
        "margin_ratio": slam_max / noise_max if noise_max > 0 else math.inf,
        "grid": rows,
    }


def format_report(report: TriggerReport) -> str:
    """Terminal table of a trigger-test report."""
    d = report.as_dict()
    t = report.sample_period

    def at(k: int | None) -> str:
        return "-" if k is None else f"{k} ({k * t * 1e3:.3f} ms)"

    match = {None: "-", True: "yes", False: "NO"}[report.matches_recording]
    lag = d["detection_lag_samples"]
    lines = [
        f"detector: {report.params.detector_signal} > {report.params.threshold:g}, "
        f"debounce {report.params.debounce}, delay {report.params.delay_samples} samples, "
        f"max_gap {report.params.max_gap}",
        f"contact onset      {at(report.onset_sample)}",
        f"detection          {at(d['detection_sample'])}"
        + ("" if lag is None else f"  lag {lag} samples after onset"),
        f"release            {at(d['release_sample'])}",
        f"recorded release   {at(report.recorded_release)}  "
        f"detection {at(report.recorded_detection)}",
        f"matches recording  {match}",
        "",
        f"{'perturbation':<12} {'result':<6} {'release':>8} {'faults':<16} reason",
    ]
    for c in report.cases:
        rel = "-" if c["release_sample"] is None else str(c["release_sample"])
        lines.append(
            f"{c['name']:<12} {'PASS' if c['passed'] else 'FAIL':<6} {rel:>8} "
            f"{','.join(c['faults']) or '-':<16} {c['description']}"
            + ("" if c["passed"] else f"  <- {c['reason']}")
        )
    lines.append("")
    lines.append("overall: " + ("PASS" if report.passed else "FAIL"))
    return "\n".join(lines)


def stream_from_arrays(
    series: Mapping[str, Any],
    sample_period: float,
    recorded_detection: int | None = None,
    recorded_release: int | None = None,
    onset_level: float = 0.0,
    has_recording: bool = False,
) -> Stream:
    """Build a Stream from arrays with keys sample_index (or t), wave_force, tip_acceleration."""
    if "sample_index" in series:
        ticks = np.asarray(series["sample_index"], dtype=np.int64)
    else:
        ticks = np.rint(np.asarray(series["t"]) / sample_period).astype(np.int64)
    return Stream(
        ticks,
        np.asarray(series["wave_force"], dtype=float),
        np.asarray(series["tip_acceleration"], dtype=float),
        sample_period,
        recorded_detection,
        recorded_release,
        onset_level,
        has_recording,
    )
