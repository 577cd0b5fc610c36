"""Sample-by-sample fixed-step DP5 integration of the plant, with an exact fast path.

The plain path is :func:`~psmeid_ros.model.dp5.dp5_step` on :meth:`Plant.rhs`, stage by
stage. Between contact changes the plant is affine, so one DP5 step in a fixed contact
configuration c is itself affine, ``s+ = P_c s + p_c``, and so is a block of the m steps
of one output sample. The fast path precomputes, per configuration and switch state, one
matrix W whose product with the state gives at once the contact gaps at every stage of
every step of the block, the steps' local-error estimates and the end state. When every
stage gap has the sign of the assumed configuration with a margin of ``GAP_MARGIN``, the
block result is the plain result up to rounding; otherwise the sample falls back to
single affine steps checked the same way, and those to the plain step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from psmeid_ros.model.dp5 import A as DP_A
from psmeid_ros.model.dp5 import E as DP_E
from psmeid_ros.model.dp5 import N_STAGES, dp5_step
from psmeid_ros.model.plant import Plant

__all__ = ["GAP_MARGIN", "SampleOutput", "Stepper"]

FloatArray = NDArray[np.float64]

#: A stage gap closer to 0 than this (m) is ambiguous: the fast path is not used.
GAP_MARGIN = 1e-12

#: Names and units of the per-sample outputs, in order.
OUTPUT_FIELDS: tuple[tuple[str, str], ...] = (
    ("tip_displacement", "m"),
    ("tip_velocity", "m/s"),
    ("tip_acceleration", "m/s^2"),
    ("wave_force", "N"),
    ("damper_force", "N"),
    ("spring_force", "N"),
    ("damper_velocity", "m/s"),
)


@dataclass(frozen=True)
class SampleOutput:
    """Outputs at one sample instant (SI; forces as contact compressions)."""

    tip_displacement: float
    tip_velocity: float
    tip_acceleration: float
    wave_force: float
    damper_force: float
    spring_force: float
    damper_velocity: float
    switch_released: bool
    local_error: float


class _Affine:
    """Precomputed affine maps for one (configuration, switch) pair."""

    def __init__(self, plant: Plant, wave: bool, damper: bool, closed: bool, h: float, m: int):
        size = plant.idx.size
        Amat, b = plant.affine(wave, damper, closed)
        # Stage maps Y_j = S_j s + sig_j, K_j = A Y_j + b.
        S = [np.eye(size)]
        sig = [np.zeros(size)]
        KS, Ks = [Amat], [b.copy()]
        for j in range(1, N_STAGES):
            Sj = np.eye(size) + h * sum(DP_A[j, l] * KS[l] for l in range(j))
            sj = h * sum(DP_A[j, l] * Ks[l] for l in range(j))
            S.append(Sj)
            sig.append(sj)
            KS.append(Amat @ Sj)
            Ks.append(Amat @ sj + b)
        P, p = S[-1], sig[-1]
        Eerr = h * sum(DP_E[j] * KS[j] for j in range(N_STAGES))
        eerr = h * sum(DP_E[j] * Ks[j] for j in range(N_STAGES))
        G = plant.gap_rows
        D = _displacement_rows(plant)
        ncheck = 2 if plant.has_damper else 1
        G = G[:ncheck]
        # Single step: rows = stage gaps (7*ncheck), errors (4), end state.
        stage_gap = np.vstack([G @ Sj for Sj in S])
        g0 = plant.gap_offset[:ncheck]
        stage_off = np.concatenate([G @ sj + g0 for sj in sig])
        self.single_W = np.vstack([stage_gap, D @ Eerr, P])
        self.single_w = np.concatenate([stage_off, D @ eerr, p])
        # Block of m steps from s_k: s_{k+j} = Pj s + pj.
        rows, offs = [], []
        err_rows, err_offs = [], []
        Pj, pj = np.eye(size), np.zeros(size)
        for _ in range(m):
            rows.append(stage_gap @ Pj)
            offs.append(stage_gap @ pj + stage_off)
            err_rows.append(D @ Eerr @ Pj)
            err_offs.append(D @ (Eerr @ pj + eerr))
            Pj, pj = P @ Pj, P @ pj + p
        self.block_W = np.vstack([*rows, *err_rows, Pj])
        self.block_w = np.concatenate([*offs, *err_offs, pj])
        self.n_gap_single = stage_gap.shape[0]
        self.n_gap_block = self.n_gap_single * m
        self.n_err_block = 4 * m
        self.ncheck = ncheck
        want = [wave, damper][:ncheck]
        self.sign = np.tile(np.where(want, -1.0, 1.0), N_STAGES * m)
        self.sign_single = self.sign[: self.n_gap_single]
        # Outputs at a state in this configuration: rows for the SampleOutput fields.
        self.out_W, self.out_w = _output_rows(plant, Amat, b, wave, damper)


def _displacement_rows(plant: Plant) -> FloatArray:
    """Rows giving (tip displacement, x, y, z) from a state-like vector."""
    i = plant.idx
    D = np.zeros((4, i.size))
    D[0, : i.n] = plant.phi_tip
    D[1, i.x] = 1.0
    D[2, i.y] = 1.0
    D[3, i.z] = 1.0
    return D


def _output_rows(
    plant: Plant, Amat: FloatArray, b: FloatArray, wave: bool, damper: bool
) -> tuple[FloatArray, FloatArray]:
    p, i = plant.p, plant.idx
    n = i.n
    W = np.zeros((7, i.size))
    w = np.zeros(7)
    W[0, :n] = plant.phi_tip
    W[1, n : 2 * n] = plant.phi_tip
    W[2] = plant.phi_tip @ Amat[n : 2 * n]
    w[2] = plant.phi_tip @ b[n : 2 * n]
    if wave and plant.wave_contact:  # compression = -f_w
        W[3, :n] = -p.k_cw * plant.phi_w
        W[3, n : 2 * n] = -p.c_cw * plant.phi_w
        W[3, i.x] = p.k_cw
        W[3, i.x + 1] = p.c_cw
    if plant.has_damper:
        if damper:  # compression = -f_d
            W[4, :n] = p.k_cd * plant.phi_d
            W[4, n : 2 * n] = p.c_cd * plant.phi_d
            W[4, i.y] = -p.k_cd
            W[4, i.y + 1] = -p.c_cd
        W[5, i.z] = plant.k_ps
        W[5, i.y] = -plant.k_ps
        w[5] = -plant.k_ps * plant.x_ps
        W[6, i.z + 1] = 1.0
    return W, w


class Stepper:
    """Integrates one run sample by sample.

    Args:
        plant: the model.
        fast: use the exact affine fast path (False: the plain stage-by-stage step only).
        release_step: integration step index from which the switch is open (None: only
            when :meth:`release` is called). Ignored unless the damper is psmeid.

    Attributes:
        state: current state vector (see :mod:`psmeid_ros.model.plant`).
        step_index: integration steps taken; time = step_index * dt.
        sample_index: samples produced after the t = 0 sample.
        fallback_steps: steps that needed the single-step or plain path (for profiling).
    """

    def __init__(self, plant: Plant, *, fast: bool = True, release_step: int | None = None):
        self.plant = plant
        self.h = plant.p.dt
        self.m = plant.p.steps_per_sample
        self.fast = fast
        self.state = plant.initial_state()
        self.step_index = 0
        self.sample_index = 0
        self.release_step = release_step if plant.p.damper == "psmeid" else None
        self.fallback_steps = 0
        self.plain_steps = 0
        self._cache: dict[tuple[bool, bool, bool], _Affine] = {}
        self._K = np.empty((N_STAGES, plant.idx.size))
        self._D = _displacement_rows(plant)
        self._last_error = 0.0

    # ----------------------------------------------------------------- control
    @property
    def time(self) -> float:
        """Current time, s (integer step count times dt)."""
        return self.step_index * self.h

    def switch_closed_at(self, step: int) -> bool:
        """Whether the switch holds during integration step ``step``."""
        if self.plant.p.damper != "psmeid":
            return False
        return self.release_step is None or step < self.release_step

    def release(self) -> None:
        """Open the switch from the next integration step on (idempotent)."""
        if self.release_step is None or self.release_step > self.step_index:
            self.release_step = self.step_index

    # ----------------------------------------------------------------- stepping
    def _affine(self, wave: bool, damper: bool, closed: bool) -> _Affine:
        key = (wave, damper, closed)
        aff = self._cache.get(key)
        if aff is None:
            aff = _Affine(self.plant, wave, damper, closed, self.h, self.m)
            self._cache[key] = aff
        return aff

    def _config(self, s: FloatArray) -> tuple[bool, bool] | None:
        """Contact configuration, or None when a gap is within GAP_MARGIN of 0."""
        gap_w, gap_d = self.plant.gaps(s)
        if abs(gap_w) <= GAP_MARGIN or (self.plant.has_damper and abs(gap_d) <= GAP_MARGIN):
            return None
        return gap_w < 0.0, self.plant.has_damper and gap_d < 0.0

    def _plain_step(self, closed: bool) -> float:
        fun = lambda _t, y: self.plant.rhs(y, closed)  # noqa: E731
        y_new, err, _ = dp5_step(fun, self.time, self.state, self.h, self._K)
        self.state = y_new
        self.step_index += 1
        self.plain_steps += 1
        return float(np.max(np.abs(self._D @ err)))

    def _single_step(self, closed: bool) -> float:
        cfg = self._config(self.state) if self.fast else None
        if cfg is not None:
            aff = self._affine(cfg[0], cfg[1], closed)
            r = aff.single_W @ self.state + aff.single_w
            gaps = r[: aff.n_gap_single]
            if np.all(gaps * aff.sign_single > GAP_MARGIN):
                self.state = r[aff.n_gap_single + 4 :]
                self.step_index += 1
                self.fallback_steps += 1
                return float(np.max(np.abs(r[aff.n_gap_single : aff.n_gap_single + 4])))
        return self._plain_step(closed)

    def advance_sample(self) -> SampleOutput:
        """Integrate the m steps of one sample period and return the outputs at its end."""
        start = self.step_index
        closed = self.switch_closed_at(start)
        uniform = closed == self.switch_closed_at(start + self.m - 1)
        err = -1.0
        if self.fast and uniform:
            cfg = self._config(self.state)
            if cfg is not None:
                aff = self._affine(cfg[0], cfg[1], closed)
                r = aff.block_W @ self.state + aff.block_w
                if np.all(r[: aff.n_gap_block] * aff.sign > GAP_MARGIN):
                    e0 = aff.n_gap_block
                    err = float(np.max(np.abs(r[e0 : e0 + aff.n_err_block])))
                    self.state = r[e0 + aff.n_err_block :]
                    self.step_index += self.m
        if err < 0.0:
            err = 0.0
            for k in range(start, start + self.m):
                err = max(err, self._single_step(self.switch_closed_at(k)))
        self.sample_index += 1
        self._last_error = err
        return self.output()

    def output(self) -> SampleOutput:
        """Outputs at the current state (switch state of the step about to start)."""
        closed = self.switch_closed_at(self.step_index)
        wave, damper = self.plant.config(self.state)
        aff = self._affine(wave, damper, closed)
        v = aff.out_W @ self.state + aff.out_w
        return SampleOutput(
            tip_displacement=float(v[0]),
            tip_velocity=float(v[1]),
            tip_acceleration=float(v[2]),
            wave_force=float(v[3]),
            damper_force=float(v[4]),
            spring_force=float(v[5]),
            damper_velocity=float(v[6]),
            switch_released=self.plant.p.damper == "psmeid" and not closed,
            local_error=self._last_error,
        )

    def output_reference(self) -> SampleOutput:
        """Outputs from the plain formulas (independent of the affine maps; for tests)."""
        plant, i = self.plant, self.plant.idx
        closed = self.switch_closed_at(self.step_index)
        s = self.state
        f_w, f_d, f_ps, _ = plant.forces(s, closed)
        ds = plant.rhs(s, closed)
        return SampleOutput(
            tip_displacement=float(plant.phi_tip @ s[: i.n]),
            tip_velocity=float(plant.phi_tip @ s[i.n : 2 * i.n]),
            tip_acceleration=float(plant.phi_tip @ ds[i.n : 2 * i.n]),
            wave_force=-f_w,
            damper_force=-f_d,
            spring_force=f_ps,
            damper_velocity=float(s[i.z + 1]) if plant.has_damper else 0.0,
            switch_released=plant.p.damper == "psmeid" and not closed,
            local_error=self._last_error,
        )
