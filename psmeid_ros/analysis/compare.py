"""Peak comparison of several recorded (or simulated) runs against a baseline run."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from psmeid_ros.analysis.peaks import band_history, band_rate_refusal, measure_run
from psmeid_ros.errors import BagError
from psmeid_ros.model.beam import modal_reduction
from psmeid_ros.model.simulate import slam_free
from psmeid_ros.params.physics import PlantParams

__all__ = [
    "compare_runs",
    "derived_facts",
    "format_comparison",
    "params_of",
    "resolve_params",
]


def params_of(run: Any) -> PlantParams:
    """The parameters a run was made with: a bag's own record (``psmeid.params``), else
    the ones :func:`resolve_params` gave it, else ``run.params`` (an offline run).

    Raises:
        BagError: a bag without a parameter record that :func:`resolve_params` has not
            resolved (no defaults are assumed for it).
    """
    mapping = run.params_mapping() if hasattr(run, "params_mapping") else None
    if mapping:
        return PlantParams.from_mapping(mapping, source="bag metadata", check_stability=False)
    given = getattr(run, "params", None)
    if isinstance(given, PlantParams):
        return given
    if hasattr(run, "params_mapping"):
        raise BagError(_no_record(run, derived_facts(run)))
    return PlantParams()


def derived_facts(run: Any) -> dict[str, Any]:
    """What a recorded run's data say of its parameters without a record: the sample
    period from the stamps (``sample_rate``, Hz: when they are evenly spaced) and the
    damper type (``none``: damper and spring forces and the damper velocity all zero;
    ``psmeid``: the switch was released; otherwise not derivable from the data)."""
    out: dict[str, Any] = {}
    stamps = np.asarray(run.stamp_ns, dtype=np.int64)
    steps = np.diff(stamps) // np.maximum(np.diff(run.sample_index), 1)
    if steps.size and int(steps.min()) == int(steps.max()) and int(steps[0]) > 0:
        out["sample_rate"] = 1e9 / int(steps[0])
    quiet = all(
        not np.any(np.asarray(getattr(run, f)))
        for f in ("damper_force", "spring_force", "damper_velocity")
    )
    if quiet:
        out["damper"] = "none"
    elif bool(np.any(run.switch_released)):
        out["damper"] = "psmeid"
    return out


def _no_record(run: Any, facts: Mapping[str, Any]) -> str:
    said = []
    if "sample_rate" in facts:
        said.append(f"sample period {1e6 / facts['sample_rate']:g} us")
    said.append(f"damper {facts['damper']}" if "damper" in facts else "damper not derivable")
    return (
        f"bag '{run.path}' holds no run parameters (no psmeid.params record: not written by "
        f"psmeid run); give the run's parameter file with --params FILE (from the data: "
        f"{', '.join(said)})"
    )


def resolve_params(run: Any, params_file: str | Path | None) -> tuple[PlantParams, str | None]:
    """The parameters of a recorded run, and one line to print when they are not its own.

    A bag carrying its record gives those (``params_file`` is not needed). A bag without
    one (another writer's) is refused unless ``params_file`` is given; then that file's
    parameters are used, with what the data say (:func:`derived_facts`) taking precedence
    for the damper type, and a sample period the stamps contradict refused. The result is
    kept on the run (``run.params``) for :func:`params_of`.

    Raises:
        BagError: no record and no ``params_file``, or the file's sample rate is not the
            bag's.
    """
    from psmeid_ros.params.run_config import load_plant_params

    mapping = run.params_mapping()
    if mapping:
        return params_of(run), None
    facts = derived_facts(run)
    if params_file is None:
        raise BagError(_no_record(run, facts))
    params = load_plant_params(params_file)
    rate = facts.get("sample_rate")
    if rate is not None and abs(rate - params.sample_rate) > 1e-6 * rate:
        raise BagError(
            f"bag '{run.path}' holds no run parameters and its stamps give a sample rate of "
            f"{rate:g} Hz, not the {params.sample_rate:g} Hz of --params {params_file}"
        )
    note = f"bag '{run.path}' holds no run parameters: using --params {params_file}"
    damper = facts.get("damper")
    if damper is not None and damper != params.damper:
        params = params.with_overrides({"damper": damper}, source=f"{run.path} data")
        note += f", with damper '{damper}' from the bag's data"
    run.params = params
    return params, note


def compare_runs(runs: Mapping[str, Any], baseline: str | None = None) -> dict[str, Any]:
    """Peak measures of every run; ratios against ``baseline`` (default: the first run).

    Shock velocity/displacement are against the offline slam-free motion of each run's own
    parameters (stored in the bag), sampled at the run's instants. Band-limited peaks of
    a recorded run come from its samples, and are refused (None, with the reason in
    ``band_refused``) when their Nyquist frequency is below the model's highest mode.
    """
    if not runs:
        raise ValueError("no runs to compare")
    base = baseline or next(iter(runs))
    rows: dict[str, Any] = {}
    measures = {}
    refused: list[str] = []
    for label, run in runs.items():
        params = params_of(run)
        free = slam_free(params)
        highest = float(
            modal_reduction(
                params.EI, params.rho * params.area, params.L, params.n_elements, params.n_modes
            ).frequencies_hz[-1]
        )
        if band_history(run) is None:
            note = band_rate_refusal(
                params.sample_rate, highest, params.sensor_filter_order, params.sensor_filter_hz
            )
            if note and note not in refused:
                refused.append(note)
        damper = params.damper
        # a recorded run knows the sample whose outgoing step first had the switch open
        applied = getattr(run, "release_applied_sample", None)
        release = None if applied is None else applied * params.sample_period
        if release is None:
            release = getattr(run, "release_time", None)
        m = measure_run(
            run,
            damper=damper,
            window=params.peak_window,
            baseline_max_acc=None,
            slam_free=free,
            release_time=release,
            acc_bandwidth_hz=params.acc_bandwidth_hz,
            highest_mode_hz=highest,
            chain=(params.sensor_filter_order, params.sensor_filter_hz),
        )
        measures[label] = m
        rows[label] = {"damper": damper, "path": str(getattr(run, "path", label)), **m.as_dict()}
    ref = measures[base].max_abs_tip_acc_m_s2
    ref_band = measures[base].max_abs_tip_acc_band_m_s2
    for label, m in measures.items():
        rows[label]["acc_ratio"] = m.max_abs_tip_acc_m_s2 / ref if ref else None
        band = m.max_abs_tip_acc_band_m_s2
        rows[label]["acc_ratio_band"] = band / ref_band if band is not None and ref_band else None
    return {"baseline": base, "band_refused": "; ".join(refused) or None, "runs": rows}


_COLS = (
    ("damper", "damper", None),
    ("max_abs_tip_acc_m_s2", "max|a_tip| m/s2", "{:.2f}"),
    ("acc_ratio", "ratio", "{:.3f}"),
    ("max_abs_tip_acc_band_m_s2", "max|a_band| m/s2", "{:.2f}"),
    ("acc_ratio_band", "band ratio", "{:.3f}"),
    ("shock_max_tip_vel_m_s", "shock v mm/s", "{:.2f}"),
    ("shock_max_tip_disp_m", "shock d um", "{:.2f}"),
    ("release_time_s", "release ms", "{:.3f}"),
    ("final_damper_velocity_m_s", "v_d end m/s", "{:.3f}"),
)
_SCALE = {"shock_max_tip_vel_m_s": 1e3, "shock_max_tip_disp_m": 1e6, "release_time_s": 1e3}


def format_comparison(table: Mapping[str, Any]) -> str:
    """Plain-text table of :func:`compare_runs`."""
    head = ["run", *(c[1] for c in _COLS)]
    rows = [head]
    for label, row in table["runs"].items():
        cells = [label + (" *" if label == table["baseline"] else "")]
        for key, _, fmt in _COLS:
            v = row.get(key)
            if v is None:
                cells.append("-")
            elif fmt is None:
                cells.append(str(v))
            else:
                cells.append(fmt.format(v * _SCALE.get(key, 1.0)))
        rows.append(cells)
    widths = [max(len(r[i]) for r in rows) for i in range(len(head))]
    lines = ["  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    refused = table.get("band_refused")
    return "\n".join(lines) + "\n(* = baseline of the ratios)" + (f"\n{refused}" if refused else "")
