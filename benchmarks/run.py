"""Every performance comparison of docs/performance.md in one run: a table of times and
ratios + JSON.

Run from the repository root::

    .venv/bin/python benchmarks/run.py            # full run, ~1 min
    .venv/bin/python benchmarks/run.py --quick    # 3 rounds, no Dask cluster

What it measures (PlantParams defaults: PSMEID, m_d = 0.005 m_beam, 10 ms window,
fixed DP5 with h = 1 us, i.e. 10,000 steps in 1,000 samples of 10 steps):

1. Single configuration, per step: the library (``simulate()`` whole call; the Stepper's
   sample loop with its maps built), the plain stage-by-stage numpy DP5 loop
   (``simulate(fast=False)``), a compiled C loop of the same DP5 step on the same
   affine/contact model (benchmarks/dp5_contact.c, gcc -O2, ctypes), and
   ``scipy.integrate.solve_ivp`` RK45 over the same window. Errors of each against a tight
   DOP853 reference (rtol 1e-11, atol 1e-14; DOP853 at rtol 1e-13 and Radau agree with it to
   ~1e-10), at the 1,001 sample instants.
2. Batched: configuration-steps per second of ``simulate_batch`` vs single ``simulate`` calls.
3. Executors: the paper's Fig. 9 and Fig. 10 sweeps through the sweep library with each runner.
4. Real time (benchmarks/realtime.py): the suite paced at real-time factor 1, 100 kHz.

Times are the best of ``--rounds`` interleaved rounds (wall clock, ``time.perf_counter``;
every item is timed once per round, so a busy spell of the shared machine spoils a round of
every item rather than every run of one); the minimum CPU time (``time.process_time``) is
kept beside it. The load average before and after is recorded.
The BLAS is limited to one thread for the single-core numbers (threadpoolctl).
``OPENBLAS_CORETYPE`` / ``OPENBLAS_L2_SIZE`` set in the environment are removed for this
command only (the script re-executes itself without them, and records that).
"""

from __future__ import annotations

import argparse
import ctypes
import dataclasses
import json
import math
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
_OVERRIDES = ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE")


def _reexec_without_openblas_overrides() -> dict[str, str]:
    """Drop OpenBLAS overrides for this command only; returns what was removed."""
    removed = {k: os.environ[k] for k in _OVERRIDES if k in os.environ}
    if removed and not os.environ.get("PSMEID_BENCH_REEXEC"):
        env = {k: v for k, v in os.environ.items() if k not in _OVERRIDES}
        env["PSMEID_BENCH_REEXEC"] = json.dumps(removed)
        os.execve(sys.executable, [sys.executable, *sys.argv], env)
    return json.loads(os.environ.get("PSMEID_BENCH_REEXEC", "{}")) or removed


# only as the command: a module that imports this one (the docs' tests) keeps its process
REMOVED_ENV = _reexec_without_openblas_overrides() if __name__ == "__main__" else {}

import numpy as np  # noqa: E402
import scipy  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402

from psmeid_ros.model import batch as batch_mod  # noqa: E402
from psmeid_ros.model.maps import (  # noqa: E402
    CONFIGS,
    displacement_rows,
    output_rows,
    switch_column,
)
from psmeid_ros.model.plant import Plant  # noqa: E402
from psmeid_ros.model.simulate import SimResult, simulate  # noqa: E402
from psmeid_ros.model.stepper import Stepper  # noqa: E402
from psmeid_ros.params.physics import PlantParams  # noqa: E402

FloatArray = np.ndarray


# ----------------------------------------------------------------------- timing
@dataclasses.dataclass
class Timing:
    wall_s: float
    cpu_s: float


def best_of(fn: Callable[[], Any], repeat: int) -> tuple[Timing, Any]:
    """Best wall time of ``repeat`` calls (and that call's CPU time and result)."""
    best: Timing | None = None
    result = None
    for _ in range(repeat):
        w0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        t = Timing(time.perf_counter() - w0, time.process_time() - c0)
        if best is None or t.wall_s < best.wall_s:
            best, result = t, out
    assert best is not None
    return best, result


class Interleaved:
    """Timings taken in rounds over all items (A B C A B C ...), best wall time kept per item.

    On a shared machine a busy spell then spoils one round of every item instead of all
    runs of one item, so ratios between items stay meaningful. CPU time is the minimum
    over the rounds too.
    """

    def __init__(self) -> None:
        self.items: dict[str, tuple[Callable[[], Any], int]] = {}
        self.best: dict[str, Timing] = {}
        self.result: dict[str, Any] = {}

    def add(self, name: str, fn: Callable[[], Any], every: int = 1) -> None:
        """Time ``fn`` in every ``every``-th round."""
        self.items[name] = (fn, every)

    def run(self, rounds: int) -> None:
        for r in range(rounds):
            for name, (fn, every) in self.items.items():
                if r % every:
                    continue
                with _one_thread():
                    w0, c0 = time.perf_counter(), time.process_time()
                    out = fn()
                    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
                old = self.best.get(name)
                if old is None or wall < old.wall_s:
                    self.result[name] = out
                self.best[name] = Timing(
                    min(wall, old.wall_s) if old else wall, min(cpu, old.cpu_s) if old else cpu
                )


# ------------------------------------------------------------------- machine info
def machine_info() -> dict[str, Any]:
    cpu = platform.processor() or ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    info: dict[str, Any] = {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "gcc": _gcc_version(),
        "load_average_start": list(os.getloadavg()),
        "openblas_env_removed_for_this_run": REMOVED_ENV,
    }
    try:
        from threadpoolctl import threadpool_info

        info["blas"] = [
            {k: d.get(k) for k in ("internal_api", "version", "architecture", "num_threads")}
            for d in threadpool_info()
        ]
    except ImportError:
        info["blas"] = "threadpoolctl not installed"
    return info


def _gcc_version() -> str | None:
    gcc = shutil.which("gcc")
    if gcc is None:
        return None
    out = subprocess.run([gcc, "--version"], capture_output=True, text=True, check=False)
    return out.stdout.splitlines()[0] if out.stdout else None


def _one_thread() -> Any:
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        import contextlib

        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


# ------------------------------------------------------------------- references
def solve_ivp_run(p: PlantParams, method: str, rtol: float, atol: float) -> dict[str, Any]:
    """The model's plain right-hand side through solve_ivp, restarted at the release."""
    plant = Plant(p)
    t_eval = np.arange(p.n_samples + 1) * p.sample_period
    t_rel = p.release_step * p.dt if p.damper == "psmeid" else math.inf
    segments = [(0.0, min(t_rel, p.t_end), True), (t_rel, p.t_end, False)]
    y0 = plant.initial_state()
    ys, closed_flags, nfev = [], [], 0
    for t0, t1, closed in segments:
        if t0 >= t1:
            continue
        last = t1 >= p.t_end
        ts = t_eval[(t_eval >= t0 - 1e-15) & ((t_eval <= t1 + 1e-15) if last else (t_eval < t1))]
        sol = solve_ivp(
            lambda _t, y, c=closed: plant.rhs(y, c),
            (t0, t1),
            y0,
            method=method,
            rtol=rtol,
            atol=atol,
            t_eval=ts,
            dense_output=True,
        )
        if not sol.success:
            raise RuntimeError(f"solve_ivp {method} failed: {sol.message}")
        y0 = sol.sol(t1)
        nfev += sol.nfev
        ys.append(sol.y.T)
        closed_flags += [closed] * len(sol.t)
    Y = np.vstack(ys)
    return {"states": Y, "closed": closed_flags, "nfev": nfev, "plant": plant}


def signals_of(run: dict[str, Any]) -> dict[str, FloatArray]:
    plant, i = run["plant"], run["plant"].idx
    Y = run["states"]
    acc = np.array(
        [
            plant.phi_tip @ plant.rhs(y, c)[i.n : 2 * i.n]
            for y, c in zip(Y, run["closed"], strict=True)
        ]
    )
    return {
        "tip_acceleration": acc,
        "tip_velocity": Y[:, i.n : 2 * i.n] @ plant.phi_tip,
        "tip_displacement": Y[:, : i.n] @ plant.phi_tip,
        "wave_force": np.array(
            [-plant.forces(y, c)[0] for y, c in zip(Y, run["closed"], strict=True)]
        ),
    }


def errors(sig: dict[str, FloatArray], ref: dict[str, FloatArray]) -> dict[str, float]:
    """Max |x - ref| / max |ref| per signal, and the relative error of the peak |a_tip|."""
    out = {}
    for name, r in ref.items():
        scale = float(np.max(np.abs(r)))
        out[name] = float(np.max(np.abs(sig[name] - r)) / scale)
    a, r = sig["tip_acceleration"], ref["tip_acceleration"]
    out["peak_tip_acceleration"] = float(
        abs(np.max(np.abs(a)) - np.max(np.abs(r))) / np.max(np.abs(r))
    )
    return out


def signals_of_result(res: SimResult) -> dict[str, FloatArray]:
    return {
        "tip_acceleration": res.tip_acceleration,
        "tip_velocity": res.tip_velocity,
        "tip_displacement": res.tip_displacement,
        "wave_force": res.wave_force,
    }


# --------------------------------------------------------------------- the C peer
def build_c(tmp: Path, flags: tuple[str, ...]) -> ctypes.CDLL | None:
    gcc = shutil.which("gcc")
    if gcc is None:
        return None
    lib = tmp / f"libdp5_contact{''.join(flags).replace('=', '_')}.so"
    src = str(HERE / "dp5_contact.c")
    subprocess.run([gcc, *flags, "-shared", "-fPIC", "-o", str(lib), src, "-lm"], check=True)
    dll = ctypes.CDLL(str(lib))
    dbl = ctypes.POINTER(ctypes.c_double)
    dll.dp5_run.argtypes = [
        ctypes.c_int,
        ctypes.c_int,
        ctypes.c_int,
        ctypes.c_double,
        ctypes.c_long,
        ctypes.c_int,
        dbl,
        dbl,
        dbl,
        dbl,
        dbl,
        ctypes.c_int,
        dbl,
        dbl,
        dbl,
        dbl,
        dbl,
        dbl,
    ]
    dll.dp5_run.restype = ctypes.c_int
    dll.dp5_run_structured.argtypes = [
        ctypes.c_int,
        ctypes.c_int,
        ctypes.c_int,
        ctypes.c_double,
        ctypes.c_long,
        ctypes.c_int,
        *([dbl] * 9),
    ]
    dll.dp5_run_structured.restype = ctypes.c_int
    return dll


def c_model(p: PlantParams) -> dict[str, Any]:
    """The library's model matrices, in the C loop's layout."""
    plant = Plant(p)
    N = plant.idx.size
    A = np.zeros((4, N, N))
    b = np.zeros((4, N))
    oW = np.zeros((4, 7, N))
    ow = np.zeros((4, 7))
    for c, (wave, damper) in enumerate(CONFIGS):
        A[c], b[c] = plant.affine(wave, damper, False)
        oW[c], ow[c] = output_rows(plant, A[c], b[c], wave, damper)
    return {
        "plant": plant,
        "A": A,
        "b": b,
        "sw": switch_column(plant),
        "G": np.ascontiguousarray(plant.gap_rows),
        "g0": np.ascontiguousarray(plant.gap_offset),
        "D": displacement_rows(plant),
        "oW": oW,
        "ow": ow,
    }


def c_run(dll: ctypes.CDLL, p: PlantParams, model: dict[str, Any]) -> dict[str, FloatArray]:
    def ptr(a: FloatArray) -> Any:
        return np.ascontiguousarray(a, dtype=np.float64).ctypes.data_as(
            ctypes.POINTER(ctypes.c_double)
        )

    plant = model["plant"]
    n_steps = p.n_samples * p.steps_per_sample
    y = plant.initial_state().copy()
    outs = np.zeros((p.n_samples + 1, 7))
    errs = np.zeros(p.n_samples + 1)
    keep = [model[k] for k in ("A", "b", "sw", "G", "g0", "D", "oW", "ow")]
    rc = dll.dp5_run(
        plant.idx.size,
        n_steps,
        p.steps_per_sample,
        p.dt,
        p.release_step if p.damper == "psmeid" else -1,
        int(p.damper == "psmeid"),
        *(ptr(a) for a in keep[:5]),
        int(plant.has_damper),
        *(ptr(a) for a in keep[5:]),
        y.ctypes.data_as(ctypes.POINTER(ctypes.c_double)),
        outs.ctypes.data_as(ctypes.POINTER(ctypes.c_double)),
        errs.ctypes.data_as(ctypes.POINTER(ctypes.c_double)),
    )
    if rc != 0:
        raise RuntimeError("dp5_run failed")
    return {
        "tip_displacement": outs[:, 0],
        "tip_velocity": outs[:, 1],
        "tip_acceleration": outs[:, 2],
        "wave_force": outs[:, 3],
        "local_error": errs,
    }


def c_structured_inputs(p: PlantParams) -> dict[str, Any]:
    """Plant.rhs's coefficients for the hand-written C right-hand side."""
    plant = Plant(p)
    P = np.array(
        [
            p.k_cw,
            p.c_cw,
            p.m_w,
            p.k_w,
            p.c_w,
            p.wave_gap,
            p.k_cd,
            p.c_cd,
            p.m_c,
            plant.m_d,
            p.k_d,
            p.c_d,
            plant.k_ps,
            plant.x_ps,
            plant.f_hold,
            plant.f_g,
            plant.g_damper,
            float(plant.wave_contact),
            float(plant.has_damper),
        ]
    )
    return {
        "plant": plant,
        "arrays": [
            P,
            plant.omega**2,
            plant.modal_c,
            plant.phi_w,
            plant.phi_d,
            plant.phi_g,
            plant.phi_tip,
        ],
    }


def c_run_structured(dll: ctypes.CDLL, p: PlantParams, inp: dict[str, Any]) -> dict[str, Any]:
    plant = inp["plant"]
    arrays = [np.ascontiguousarray(a, dtype=np.float64) for a in inp["arrays"]]
    s = plant.initial_state().copy()
    outs = np.zeros((p.n_samples + 1, 4))
    errs = np.zeros(p.n_samples + 1)
    dptr = ctypes.POINTER(ctypes.c_double)
    rc = dll.dp5_run_structured(
        plant.idx.n,
        p.n_samples * p.steps_per_sample,
        p.steps_per_sample,
        p.dt,
        p.release_step if p.damper == "psmeid" else -1,
        int(p.damper == "psmeid"),
        *(a.ctypes.data_as(dptr) for a in arrays),
        s.ctypes.data_as(dptr),
        outs.ctypes.data_as(dptr),
        errs.ctypes.data_as(dptr),
    )
    if rc != 0:
        raise RuntimeError("dp5_run_structured failed")
    names = ("tip_displacement", "tip_velocity", "tip_acceleration", "wave_force")
    return {**{k: outs[:, i] for i, k in enumerate(names)}, "local_error": errs}


# -------------------------------------------------------------------- sections
def single_section(p: PlantParams, rounds: int, tmp: Path) -> dict[str, Any]:
    """Single configuration: every solver on the same 10 ms window."""
    steps = p.n_samples * p.steps_per_sample
    out: dict[str, Any] = {"steps": steps, "window_s": p.t_end, "dt_s": p.dt}
    t_ref, ref_run = best_of(lambda: solve_ivp_run(p, "DOP853", 1e-11, 1e-14), 1)
    ref = signals_of(ref_run)
    out["reference"] = {
        "method": "DOP853 rtol=1e-11 atol=1e-14",
        "wall_s": t_ref.wall_s,
        "nfev": ref_run["nfev"],
    }
    bench = Interleaved()
    bench.add("library simulate()", lambda: simulate(p))
    plant = Plant(p)
    warm = Stepper(plant, release_step=p.release_step, locate_contacts=p.locate_contacts)
    for _ in range(p.n_samples):
        warm.advance_sample()

    def warm_loop() -> Stepper:
        st = Stepper(plant, release_step=p.release_step, locate_contacts=p.locate_contacts)
        st._cache = warm._cache  # maps built: the steady-state cost per sample
        for _ in range(p.n_samples):
            st.advance_sample()
        return st

    bench.add("library Stepper loop (maps built)", warm_loop)
    bench.add(
        "library simulate(locate_contacts=False), plain steps",
        lambda: simulate(p, locate_contacts=False),
    )
    short = dataclasses.replace(p, t_end=1e-3, peak_window=(0.0, 1e-3))
    plain_steps = short.n_samples * short.steps_per_sample
    bench.add(
        "plain numpy stage-by-stage DP5",
        lambda: simulate(short, fast=False, locate_contacts=False),
        every=3,
    )
    model = c_model(p)
    structured = c_structured_inputs(p)
    c_names = []
    for flags in (("-O2",), ("-O3", "-march=native")):
        dll = build_c(tmp, flags)
        if dll is not None:
            name = f"C loop, gcc {' '.join(flags)} (same DP5 step, same model)"
            bench.add(name, lambda d=dll: c_run(d, p, model))
            c_names.append(name)
            name = f"C loop, gcc {' '.join(flags)}, hand-written rhs"
            bench.add(name, lambda d=dll: c_run_structured(d, p, structured))
            c_names.append(name)
    ivp = ((1e-6, 1e-6), (1e-6, 1e-9), (1e-5, 1e-8), (1e-4, 1e-7))
    for rtol, atol in ivp:
        bench.add(
            f"solve_ivp RK45 rtol={rtol:g} atol={atol:g}",
            lambda r=rtol, a=atol: solve_ivp_run(p, "RK45", r, a),
            every=2,
        )
    bench.run(rounds)
    rows: dict[str, Any] = {}
    # the C loops take the plain fixed step: compared with the library's plain run
    res = bench.result["library simulate(locate_contacts=False), plain steps"]
    for name, t in bench.best.items():
        n = plain_steps if name.startswith("plain") else steps
        row: dict[str, Any] = _per_step(t, n)
        got = bench.result[name]
        if name.startswith("library simulate("):
            row["errors"] = errors(signals_of_result(got), ref)
        elif name.startswith("library Stepper"):
            row.update(
                block_samples=got.block_samples,
                fallback_steps=got.fallback_steps,
                stagewise_steps=got.plain_steps,
            )
        elif name.startswith("plain"):
            row["note"] = f"{n} steps (1 ms window); same results as the library to rounding"
        elif name in c_names:
            row["errors"] = errors(got, ref)
            row["max_rel_diff_vs_library"] = max(
                float(np.max(np.abs(got[k] - getattr(res, k))) / np.max(np.abs(getattr(res, k))))
                for k in ("tip_acceleration", "tip_velocity", "tip_displacement", "wave_force")
            )
        else:
            row["nfev"] = got["nfev"]
            row["errors"] = errors(signals_of(got), ref)
        rows[name] = row
    if not c_names:
        rows["C loop"] = {"skipped": "no gcc"}
    out["rows"] = rows
    return out


#: n_modes of the cost-per-mode rows (5 = the paper, 20 = params/converged.yaml).
MODES_ROWS = (5, 12, 20)
#: n_elements of those rows (params/converged.yaml's mesh; the cost follows n_modes only).
MODES_ELEMENTS = 48


def modes_section(p: PlantParams, rounds: int) -> dict[str, Any]:
    """Per-step cost against the number of modes kept (interleaved rounds): the library's
    simulate(), its Stepper loop with the maps built, and batched configuration-steps."""
    from psmeid_ros.model.batch import simulate_batch

    bench = Interleaved()
    models = {}
    for n in MODES_ROWS:
        q = PlantParams.from_mapping(
            {"n_modes": n, "n_elements": MODES_ELEMENTS, "dt": "auto"}, base=p
        )
        models[n] = q
        plant = Plant(q)
        warm = Stepper(plant, release_step=q.release_step, locate_contacts=q.locate_contacts)
        for _ in range(q.n_samples):
            warm.advance_sample()

        def warm_loop(q: PlantParams = q, plant: Plant = plant, warm: Stepper = warm) -> None:
            st = Stepper(plant, release_step=q.release_step, locate_contacts=q.locate_contacts)
            st._cache = warm._cache
            for _ in range(q.n_samples):
                st.advance_sample()

        bench.add(f"{n} modes: simulate()", lambda q=q: simulate(q))
        bench.add(f"{n} modes: Stepper loop (maps built)", warm_loop)
        batch = [dataclasses.replace(q, release_delay_factor=0.05 + 0.002 * i) for i in range(64)]
        bench.add(f"{n} modes: simulate_batch (64 configs)", lambda b=batch: simulate_batch(b))
    bench.run(rounds)
    rows: dict[str, Any] = {}
    for n, q in models.items():
        steps = q.n_samples * q.steps_per_sample
        top = float(Plant(q).modes.frequencies_hz[-1])
        for kind in ("simulate()", "Stepper loop (maps built)", "simulate_batch (64 configs)"):
            name = f"{n} modes: {kind}"
            t = bench.best[name]
            row: dict[str, Any] = {"n_modes": n, "highest_mode_hz": top, "dt_s": q.dt}
            if kind.startswith("simulate_batch"):
                row.update(_rate(t, 64 * steps))
                row["us_per_config_step"] = t.wall_s / (64 * steps) * 1e6
            else:
                row.update(_per_step(t, steps))
            rows[name] = row
    return {"n_elements": MODES_ELEMENTS, "rows": rows}


def print_modes(m: dict[str, Any]) -> None:
    print(
        f"\n== Cost per mode kept: n_modes {', '.join(map(str, MODES_ROWS))} on "
        f"{m['n_elements']} elements, dt auto, 10 ms window =="
    )
    base = {}
    for name, r in m["rows"].items():
        kind = name.split(": ", 1)[1]
        us = r.get("us_per_step", r.get("us_per_config_step"))
        base.setdefault(kind, us)
        print(
            f"{name:55s} {us:9.3f} us/{'config-' if 'batch' in kind else ''}step  "
            f"{us / base[kind]:5.2f}x 5 modes  (highest mode {r['highest_mode_hz'] / 1e3:.1f} kHz, "
            f"dt {r['dt_s'] * 1e6:g} us)"
        )


def _per_step(t: Timing, steps: int) -> dict[str, float]:
    return {
        "wall_s": t.wall_s,
        "cpu_s": t.cpu_s,
        "us_per_step": t.wall_s / steps * 1e6,
        "cpu_us_per_step": t.cpu_s / steps * 1e6,
    }


def batch_section(p: PlantParams, rounds: int) -> dict[str, Any]:
    """Configuration-steps per second, batched and one by one (interleaved rounds)."""
    ratios = np.linspace(0.005, 0.25, 32)
    points = [
        dataclasses.replace(p, damper=d, damper_mass_ratio=float(r))
        for d in ("pmeid", "psmeid")
        for r in ratios
    ]
    steps = len(points) * p.n_samples * p.steps_per_sample
    batch_mod.simulate_batch(points[:2])  # imports, first-call costs
    bench = Interleaved()
    bench.add(
        "batched simulate_batch (64 configs, chunk 64)",
        lambda: batch_mod.simulate_batch(points, keep_states=False),
    )
    bench.add(
        "batched simulate_batch (256 configs, 4 chunks)",
        lambda: batch_mod.simulate_batch(points * 4, keep_states=False),
        every=2,
    )
    bench.add(
        "batched, locate_contacts=False (64 configs)",
        lambda: batch_mod.simulate_batch(points, keep_states=False, locate_contacts=False),
        every=2,
    )
    bench.add("single simulate() one by one", lambda: [simulate(q) for q in points], every=2)
    bench.run(rounds)
    out: dict[str, Any] = {"configurations": len(points), "config_steps": steps}
    for name, t in bench.best.items():
        out[name] = _rate(t, steps * (4 if "256" in name else 1))
    return out


def _rate(t: Timing, config_steps: int) -> dict[str, float]:
    return {
        "wall_s": t.wall_s,
        "cpu_s": t.cpu_s,
        "config_steps_per_s": config_steps / t.wall_s,
        "cpu_config_steps_per_s": config_steps / t.cpu_s if t.cpu_s > 0 else math.nan,
    }


def executor_section(p: PlantParams, use_dask: bool, rounds: int) -> dict[str, Any]:
    from psmeid_ros.analysis import executors
    from psmeid_ros.analysis.paper import PaperPlan
    from psmeid_ros.analysis.sweep import Sweep, run_specs, run_sweeps

    plan = PaperPlan()
    sweeps = [Sweep(p, "damper_mass_ratio", plan.mass_ratios, label="fig9")]
    for r in plan.position_mass_ratios:
        base = p.with_overrides({"damper_mass_ratio": r}, "bench")
        xs = tuple(float(round(v * p.L, 12)) for v in plan.positions_over_L)
        sweeps.append(Sweep(base, "x_d", xs, label=f"fig10_mr{r:g}"))
    counted: list[int] = []

    def count(specs: Any) -> list[Any]:
        counted.append(len(specs))
        return executors.evaluate_specs(specs)

    run_sweeps(sweeps, runner=count)
    n_runs = counted[0]
    out: dict[str, Any] = {
        "sweeps": "Fig. 9 (50 mass ratios) + Fig. 10 (39 positions x 2 mass ratios), "
        "PMEID and PSMEID, with their no-damper and slam-free runs",
        "runs": n_runs,
    }
    reference = None
    runners: list[tuple[str, Callable[[Any], Any]]] = [
        (
            "sweep.run_specs (one simulate() per run, 2 processes)",
            lambda s: run_specs(s, workers=2, progress=False),
        ),
        ("executors.LocalRunner(1) batched, in process", executors.LocalRunner(1, progress=False)),
        ("executors.LocalRunner(2) batched, 2 processes", executors.LocalRunner(2, progress=False)),
    ]
    cluster = None
    if use_dask:
        from distributed import LocalCluster

        w0 = time.perf_counter()
        cluster = LocalCluster(
            n_workers=2,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            protocol="tcp://",
            host="127.0.0.1",
        )
        out["dask_cluster_start_s"] = time.perf_counter() - w0
        runners.append(
            (
                "executors.DaskRunner, LocalCluster 2 processes",
                executors.DaskRunner(cluster.scheduler_address, progress=False),
            )
        )
    bench = Interleaved()
    for name, runner in runners:
        bench.add(name, lambda r=runner: run_sweeps(sweeps, runner=r))
    try:
        bench.run(rounds)
        for name, t in bench.best.items():
            rows = [row for res in bench.result[name] for row in res.rows]
            same = None
            if reference is None:
                reference = rows
            else:
                same = _max_rel_row_diff(rows, reference)
            out[name] = {"wall_s": t.wall_s, "max_rel_diff_vs_first": same}
    finally:
        if cluster is not None:
            cluster.close()
    return out


def _max_rel_row_diff(rows: list[dict[str, Any]], ref: list[dict[str, Any]]) -> float:
    worst = 0.0
    for a, b in zip(rows, ref, strict=True):
        for k, v in b.items():
            if isinstance(v, float) and math.isfinite(v) and isinstance(a[k], float):
                worst = max(worst, abs(a[k] - v) / max(abs(v), 1e-300))
            elif a[k] != v:
                return math.inf
    return worst


#: Sim time of each ROS suite run, s: 10,001 samples, long enough for the steady rate (a
#: 1,001-sample run is dominated by its first samples: map building, first publishes).
ROS_T_END_S = 0.1


def ros_section(repeat: int) -> dict[str, Any]:
    """Lockstep throughput of the ROS 2 suite (psmeid_ros.ros, another engineer's part),
    measured by launching it as ``psmeid run`` does: in one process and as 3 processes."""
    try:
        import rclpy  # noqa: F401

        from psmeid_ros.ros.launch import LaunchPlan, launch
    except ImportError as exc:
        return {"status": f"TODO: ROS suite not runnable here ({exc})"}
    import random

    out: dict[str, Any] = {"status": "measured", "t_end_s": ROS_T_END_S}
    os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="psmeid-bench-roslog-"))
    for in_process in (True, False):
        best: dict[str, Any] | None = None
        for _ in range(repeat):
            with tempfile.TemporaryDirectory(prefix="psmeid-bench-ros-") as d:
                plan = LaunchPlan(
                    bag=Path(d) / "bag",
                    physics={"t_end": ROS_T_END_S},
                    in_process=in_process,
                    discovery="localhost",
                    domain_id=random.randint(110, 190),
                    timeout_s=300.0,
                    log_dir=Path(d) / "logs",
                )
                w0 = time.perf_counter()
                res = launch(plan)
                wall = time.perf_counter() - w0
                if res.plant is None or any(res.exit_codes.values()):
                    return {"status": f"TODO: the ROS suite run failed: {res.error_lines()}"}
                n = int(res.plant["samples_published"])
                t_run = float(res.plant["run_wall_time_s"])
                recorded = _bag_sample_count(Path(d) / "bag")
                row = {
                    "samples_published": n,
                    "samples_recorded": recorded,
                    "run_wall_time_s": t_run,
                    "samples_per_s": n / t_run,
                    "launch_wall_s": wall,
                    "mode": res.plant.get("mode"),
                }
            if best is None or row["samples_per_s"] > best["samples_per_s"]:
                best = row
        out["in one process (EventsExecutor)" if in_process else "three processes"] = best
    sys.path.insert(0, str(HERE))
    from logger_flood import logger_flood

    # a steady 25,000 and the target's 50,000 msg/s, and as fast as the publisher goes
    out["logger_flood"] = logger_flood([25_000.0, 50_000.0, math.inf], duration_s=2.0)
    return out


def _bag_sample_count(bag: Path) -> int | None:
    """Messages on the plant sample topic in the bag, read back with rosbags."""
    try:
        from rosbags.highlevel import AnyReader
    except ImportError:
        return None
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic.endswith("/plant/sample")]
        return sum(1 for _ in reader.messages(connections=conns))


# ------------------------------------------------------------------------ table
def print_table(results: dict[str, Any]) -> None:
    s = results["single"]
    rows = s["rows"]
    lib = rows["library simulate()"]
    print(
        f"\n== Single configuration: fixed DP5 h = {s['dt_s'] * 1e6:g} us, "
        f"{s['steps']} steps, {s['window_s'] * 1e3:g} ms window =="
    )
    print(f"reference: {s['reference']['method']} ({s['reference']['wall_s']:.2f} s)")
    cols = ("us/step", "run ms", "vs lib", "err a_tip", "err peak")
    head = f"{'':55s} " + " ".join(f"{c:>9s}" for c in cols)
    print(head)
    print("-" * len(head))
    for name, r in rows.items():
        if "us_per_step" not in r:
            print(f"{name:55s} {r}")
            continue
        ratio = r["us_per_step"] / lib["us_per_step"]
        e = r.get("errors")
        ea = f"{e['tip_acceleration']:.1e}" if e else "-"
        ep = f"{e['peak_tip_acceleration']:.1e}" if e else "-"
        ms = r["us_per_step"] * s["steps"] / 1e3
        print(f"{name:55s} {r['us_per_step']:9.3f} {ms:9.2f} {ratio:8.2f}x {ea:>9s} {ep:>9s}")
    b = results["batch"]
    print(f"\n== Batched: {b['configurations']} configurations x 10,000 steps ==")
    single = b["single simulate() one by one"]["config_steps_per_s"]
    for name, r in b.items():
        if isinstance(r, dict):
            print(
                f"{name:55s} {r['config_steps_per_s'] / 1e6:7.2f} M config-steps/s "
                f"({r['cpu_config_steps_per_s'] / 1e6:5.2f} M per CPU-s) "
                f"{r['config_steps_per_s'] / single:6.1f}x single"
            )
    ex = results.get("executors")
    if ex:
        print(f"\n== Executors: {ex['sweeps']}; {ex['runs']} runs ==")
        first = None
        for name, r in ex.items():
            if isinstance(r, dict):
                first = first or r["wall_s"]
                diff = r["max_rel_diff_vs_first"]
                d = "-" if diff is None else f"{diff:.1e}"
                print(
                    f"{name:55s} {r['wall_s']:7.2f} s {first / r['wall_s']:6.1f}x  "
                    f"max rel diff of rows {d}"
                )
        if "dask_cluster_start_s" in ex:
            print(f"(Dask LocalCluster start-up, not included: {ex['dask_cluster_start_s']:.1f} s)")
    if "modes" in results:
        print_modes(results["modes"])
    ros = results["ros"]
    print(
        f"\n== ROS 2 suite, lockstep, 100 kHz sample rate (psmeid run, "
        f"{round(ROS_T_END_S * 1e5) + 1:,} samples) =="
    )
    if ros["status"] != "measured":
        print(ros["status"])
    for name, r in ros.items():
        if isinstance(r, dict) and "samples_per_s" in r:
            print(
                f"{name:55s} {r['samples_per_s']:9.0f} samples/s  "
                f"(published {r['samples_published']}, recorded {r['samples_recorded']})"
            )
    if "logger_flood" in ros:
        from logger_flood import print_rows

        print_rows(ros["logger_flood"])
    m = results["machine"]
    print(
        f"\nmachine: {m['cpu']}, {m['cores']} cores, Python {m['python']}, numpy {m['numpy']}, "
        f"scipy {m['scipy']}, load average {m['load_average_start']} -> {m['load_average_end']}"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(HERE / "results.json"), help="JSON file to write")
    ap.add_argument("--rounds", type=int, default=8, help="timing rounds (best is kept)")
    ap.add_argument("--quick", action="store_true", help="3 rounds, no Dask cluster")
    ap.add_argument("--no-dask", action="store_true", help="skip the Dask LocalCluster row")
    ap.add_argument("--no-executors", action="store_true", help="skip the sweep executors")
    ap.add_argument("--no-ros", action="store_true", help="skip the ROS 2 suite rows")
    ap.add_argument(
        "--only",
        choices=("modes",),
        default=None,
        help="run only these rows and update their entry in --out (the other rows kept)",
    )
    ap.add_argument(
        "--no-realtime",
        action="store_true",
        help="skip the real-time rows (benchmarks/realtime.py)",
    )
    args = ap.parse_args(argv)
    repeat = 3 if args.quick else max(1, args.rounds)
    p = PlantParams()
    if args.only == "modes":
        out = Path(args.out)
        kept = json.loads(out.read_text()) if out.is_file() else {}
        t0 = time.perf_counter()
        kept["modes"] = modes_section(p, repeat)
        kept["modes"]["machine"] = {**machine_info(), "load_average_end": list(os.getloadavg())}
        kept["modes"]["total_s"] = time.perf_counter() - t0
        out.write_text(json.dumps(kept, indent=2, default=float) + "\n")
        print_modes(kept["modes"])
        print(f"\nupdated 'modes' in {out} ({kept['modes']['total_s']:.0f} s)")
        return 0
    results: dict[str, Any] = {"machine": machine_info(), "params": "PlantParams() defaults"}
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="psmeid-bench-") as tmp:
        results["single"] = single_section(p, repeat, Path(tmp))
    results["batch"] = batch_section(p, repeat)
    results["modes"] = modes_section(p, repeat)
    if not args.no_executors:
        results["executors"] = executor_section(
            p, use_dask=not (args.quick or args.no_dask), rounds=1 if args.quick else 2
        )
    results["ros"] = (
        ros_section(1 if args.quick else 3) if not args.no_ros else {"status": "skipped"}
    )
    if not (args.no_ros or args.no_realtime):
        sys.path.insert(0, str(HERE))
        from realtime import realtime_section
        from realtime_render import plot, table

        results["realtime"] = realtime_section(args.quick)
        plot(results["realtime"]["slams"], HERE.parent / "docs" / "img" / "realtime-lateness.png")
        print(table(results["realtime"]))
    results["machine"]["load_average_end"] = list(os.getloadavg())
    results["total_s"] = time.perf_counter() - t0
    Path(args.out).write_text(json.dumps(results, indent=2, default=float) + "\n")
    print_table(results)
    print(f"\nwrote {args.out} ({results['total_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
