"""Independent reference solutions for the physics tests (no code of the fixed-step path)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp

from psmeid_ros.model.plant import Plant
from psmeid_ros.params.physics import PlantParams

__all__ = ["BLAS_KERNELS", "dop853_reference", "with_blas_kernel"]


def dop853_reference(p: PlantParams, t_eval: np.ndarray) -> dict[str, np.ndarray]:
    """The same model integrated by scipy's adaptive DOP853 at rtol 1e-11, atol 1e-14 (an
    independent solver on ``Plant.rhs``; the release handled by a restart), at ``t_eval``."""
    plant = Plant(p)
    t_rel = p.release_step * p.dt if p.damper == "psmeid" else np.inf
    y0 = plant.initial_state()
    out = []
    segments = [(0.0, min(t_rel, p.t_end), True), (t_rel, p.t_end, False)]
    for t0, t1, closed in segments:
        if t0 >= t1:
            continue
        ts = t_eval[(t_eval >= t0) & (t_eval <= t1)]
        sol = solve_ivp(
            lambda _t, y, c=closed: plant.rhs(y, c),
            (t0, t1),
            y0,
            method="DOP853",
            rtol=1e-11,
            atol=1e-14,
            t_eval=ts,
            dense_output=True,
        )
        assert sol.success
        y0 = sol.sol(t1)
        for k, t in enumerate(sol.t):
            if out and t <= out[-1][0]:
                continue
            out.append((t, sol.y[:, k], closed))
    i = plant.idx
    acc = np.array([plant.phi_tip @ plant.rhs(y, c)[i.n : 2 * i.n] for _, y, c in out])
    ys = np.array([y for _, y, _ in out])
    return {
        "tip_acceleration": acc,
        "tip_velocity": ys[:, i.n : 2 * i.n] @ plant.phi_tip,
        "tip_displacement": ys[:, : i.n] @ plant.phi_tip,
        "wave_force": np.array([-plant.forces(y, c)[0] for _, y, c in out]),
    }


#: OpenBLAS's names for x86-64 kernel sets that every x86-64 CPU since 2013 can run.
BLAS_KERNELS = ("Nehalem", "Sandybridge", "Haswell")


def with_blas_kernel(kernel: str, code: str) -> list[dict[str, Any]]:
    """Run ``code`` in a fresh interpreter with OpenBLAS forced to ``kernel``'s routines
    (``OPENBLAS_CORETYPE``: the rounding of another CPU) and one BLAS thread; return the
    JSON objects it printed, one a line. Asserts that the kernel really was switched."""
    probe = (  # after the code: the libraries it loaded
        "\nimport threadpoolctl\n"
        "arch = sorted({i.get('architecture') for i in threadpoolctl.threadpool_info()"
        " if i['internal_api'] == 'openblas'})\n"
        "print(json.dumps({'arch': arch}))\n"
    )
    env = {**os.environ, "OPENBLAS_CORETYPE": kernel, "OPENBLAS_NUM_THREADS": "1"}
    proc = subprocess.run(
        [sys.executable, "-c", "import json\n" + code + probe],
        check=False,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 0, proc.stderr
    *out, last = (json.loads(line) for line in proc.stdout.splitlines())
    assert last["arch"] == [kernel]  # every OpenBLAS the code loaded really switched
    return out
