"""Independent reference solutions for the physics tests (no code of the fixed-step path)."""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from psmeid_ros.model.params import PlantParams
from psmeid_ros.model.plant import Plant

__all__ = ["dop853_reference"]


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
