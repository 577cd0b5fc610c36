"""The map algebra of the fast paths: one DP5 step, or a block of them, in one contact
configuration as an affine map on the augmented state.

Between contact changes the plant is affine, so one DP5 step in a fixed contact
configuration c is itself affine, ``s+ = P_c s + p_c``, and so is a block of the m steps
of one output sample. The maps work on the augmented state ``[s; 1; f]``: the constant 1
carries the affine part and ``f`` (1 while the psmeid switch holds, else 0) carries the
switch force, which is the only thing the switch changes, so one set of maps per contact
configuration serves both switch states.

:func:`affine_maps` builds, from a configuration's augmented generator, the rows whose
product with the augmented state gives at once the contact gaps at every stage of every
step of the block (signed so that the assumed configuration needs them positive), the
steps' local-error estimates, the end state and the outputs at the end state. The
helpers are shared by the single-run :class:`~psmeid_ros.model.stepper.Stepper`
(:class:`ConfigMaps` lays them out for it) and by :mod:`psmeid_ros.model.batch` (many
parameter sets at once); every array may carry leading batch dimensions.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from psmeid_ros.model.dp5 import N_STAGES
from psmeid_ros.model.dp5 import A as DP_A
from psmeid_ros.model.dp5 import B as DP_B
from psmeid_ros.model.dp5 import E as DP_E
from psmeid_ros.model.plant import Plant

__all__ = [
    "CONFIGS",
    "E_POLY",
    "GAP_MARGIN",
    "G_POLY",
    "AffineMaps",
    "ConfigMaps",
    "affine_maps",
    "augmented_gap_rows",
    "augmented_generator",
    "displacement_rows",
    "output_rows",
    "step_polynomials",
    "switch_column",
]

FloatArray = NDArray[np.float64]

#: A stage gap closer to 0 than this (m) is ambiguous: the fast path is not used.
GAP_MARGIN = 1e-12

#: Contact configurations (wave in contact, damper in contact), in map order.
CONFIGS: tuple[tuple[bool, bool], ...] = (
    (False, False),
    (False, True),
    (True, False),
    (True, True),
)


def displacement_rows(plant: Plant) -> FloatArray:
    """Rows giving (tip displacement, x, y, z) from a state-like vector, (4, size)."""
    i = plant.idx
    D = np.zeros((4, i.size))
    D[0, : i.n] = plant.phi_tip
    D[1, i.x] = 1.0
    D[2, i.y] = 1.0
    D[3, i.z] = 1.0
    return D


def output_rows(
    plant: Plant, Amat: FloatArray, b: FloatArray, wave: bool, damper: bool
) -> tuple[FloatArray, FloatArray]:
    """(W, w) with the 7 SampleOutput values = W s + w in one contact configuration.

    Independent of the switch state (the spring force is f_ps, not f_ps + f_t). With a
    sensor chain (``sensor_filter_order`` > 0) the tip acceleration and the wave force are
    its filters' outputs: what the sensors report.
    """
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
    if i.n_filter:
        # what the sensors report: the anti-alias filters' outputs
        C = plant.chain[2]
        W[2], w[2] = 0.0, 0.0
        W[3], w[3] = 0.0, 0.0
        W[2, i.fa : i.ff] = C
        W[3, i.ff : i.size] = C
    return W, w


def switch_column(plant: Plant) -> FloatArray:
    """d(ds/dt)/d(f): what the holding switch adds to the derivative (0 unless psmeid)."""
    _, b_closed = plant.affine(False, False, True)
    _, b_open = plant.affine(False, False, False)
    return b_closed - b_open


def augmented_generator(
    plant: Plant, wave: bool, damper: bool, switch: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Aa with d/dt [s; 1; f] = Aa [s; 1; f] in one contact configuration, and its (A, b).

    Args:
        plant: the model.
        wave, damper: the contact configuration.
        switch: :func:`switch_column` of the plant.

    Returns:
        (Aa of shape (size + 2, size + 2), A, b of the open switch).
    """
    size = plant.idx.size
    Amat, b = plant.affine(wave, damper, False)
    Aa = np.zeros((size + 2, size + 2))
    Aa[:size, :size] = Amat
    Aa[:size, size] = b
    Aa[:size, size + 1] = switch
    return Aa, Amat, b


def augmented_gap_rows(plant: Plant) -> FloatArray:
    """(gap_w, gap_d) = Ga [s; 1; f], shape (2, size + 2)."""
    return np.hstack([plant.gap_rows, plant.gap_offset[:, None], np.zeros((2, 1))])


class AffineMaps(NamedTuple):
    """DP5 maps of one contact configuration on the augmented state (leading dims = batch).

    Attributes:
        stage_gaps: signed gaps of the 7 stages of one step, (..., 7 * ncheck, size + 2),
            stage-major (positive = the assumed configuration holds).
        step_error: embedded error estimate of (tip displacement, x, y, z), (..., 4, size+2).
        step: one step, (..., size + 2, size + 2).
        block_gaps: signed gaps of every distinct stage of m steps (stage 6 of step k is
            stage 0 of step k+1), (..., (6 m + 1) * ncheck, size + 2).
        block_errors: the step_error rows of the m steps, (..., 4 m, size + 2).
        block: m steps, (..., size + 2, size + 2).
        block_outputs: the 7 outputs at the block's end state, (..., 7, size + 2).
        stage_maps: the stage maps S_j of one step (stage state = S_j y), (7, ..., k, k).
    """

    stage_gaps: FloatArray
    step_error: FloatArray
    step: FloatArray
    block_gaps: FloatArray
    block_errors: FloatArray
    block: FloatArray
    block_outputs: FloatArray
    stage_maps: FloatArray


def affine_maps(
    Aa: FloatArray,
    signed_gaps: FloatArray,
    D: FloatArray,
    outputs: FloatArray,
    h: float,
    m: int,
) -> AffineMaps:
    """Build the DP5 maps of one configuration from its augmented generator.

    Args:
        Aa: augmented generator(s), (..., k, k) with k = size + 2.
        signed_gaps: gap rows times the sign the configuration needs, (..., ncheck, k).
        D: (tip displacement, x, y, z) rows, (..., 4, k).
        outputs: output rows at a state of this configuration, (..., 7, k).
        h: step, s.
        m: steps per block (per output sample).
    """
    k = Aa.shape[-1]
    lead = Aa.shape[:-2]
    eye = np.broadcast_to(np.eye(k), (*lead, k, k))
    # Stage maps Y_j = S_j [s; 1; f], K_j = Aa S_j.
    S = np.empty((N_STAGES, *lead, k, k))
    KS = np.empty_like(S)
    KS_flat = KS.reshape(N_STAGES, -1)
    S[0] = eye
    KS[0] = Aa
    for j in range(1, N_STAGES):
        S[j] = eye + h * (DP_A[j, :j] @ KS_flat[:j]).reshape(*lead, k, k)
        KS[j] = Aa @ S[j]
    P = S[-1]  # FSAL: stage 6 is the 5th-order solution
    Eerr = h * (DP_E @ KS_flat).reshape(*lead, k, k)
    # (7, ..., nc, k) -> (..., 7 * nc, k), stage-major
    SG = np.moveaxis(signed_gaps @ S, 0, -3)
    nc = signed_gaps.shape[-2]
    stage_gaps = SG.reshape(*lead, N_STAGES * nc, k)
    step_error = D @ Eerr
    # Block of m steps: [s_j; 1; f] = P^j [s_0; 1; f], j = 0..m.
    powers = [eye]
    for _ in range(m):
        powers.append(P @ powers[-1])
    Pk = np.stack(powers[:m], axis=-3)  # (..., m, k, k)
    first6 = stage_gaps[..., None, : (N_STAGES - 1) * nc, :]  # (..., 1, 6 nc, k)
    block_gaps = np.concatenate(
        [
            (first6 @ Pk).reshape(*lead, m * (N_STAGES - 1) * nc, k),
            stage_gaps[..., :nc, :] @ powers[m],
        ],
        axis=-2,
    )
    block_errors = (step_error[..., None, :, :] @ Pk).reshape(*lead, 4 * m, k)
    return AffineMaps(
        stage_gaps=stage_gaps,
        step_error=step_error,
        step=P,
        block_gaps=block_gaps,
        block_errors=block_errors,
        block=powers[m],
        block_outputs=outputs @ powers[m],
        stage_maps=S,
    )


def step_polynomials() -> tuple[FloatArray, FloatArray]:
    """(g, e): for y' = L y one DP5 step of size tau is y + sum_k g_k (tau L)^k y, k = 1..6,
    and its embedded error estimate sum_k e_k (tau L)^k y (g_0 = 1, e_0 = 0)."""
    g, e = [1.0], [0.0]
    v = np.ones(N_STAGES)
    for _ in range(1, N_STAGES):
        g.append(float(DP_B @ v))
        e.append(float(DP_E @ v))
        v = DP_A @ v
    return np.array(g), np.array(e)


#: (g, e) of :func:`step_polynomials` (the DP5 tableau as polynomials).
G_POLY, E_POLY = step_polynomials()


class ConfigMaps:
    """The maps of one contact configuration, laid out for the single-run stepper.

    Attributes:
        Aa: augmented generator (for the stage-by-stage fallback).
        single: rows = signed gaps of one step's 7 stages, +errors (4), -errors (4), the
            step (size + 2 rows); ``reduceat(r, single_idx)`` -> (min gap, -max error, junk).
        block: rows = signed block gaps, +-errors (8 per step), the m-step map (size + 2),
            the 7 outputs at the end; ``reduceat(r, block_idx)`` -> (min gap, -max error,
            junk, 7 outputs).
        out_W, out_w: outputs at a state in this configuration (non-augmented).
    """

    def __init__(self, plant: Plant, wave: bool, damper: bool, switch: FloatArray, m: int):
        size = plant.idx.size
        Aa, Amat, b = augmented_generator(plant, wave, damper, switch)
        ncheck = 2 if plant.has_damper else 1
        sign = np.where([wave, damper][:ncheck], -1.0, 1.0)[:, None]
        G = sign * augmented_gap_rows(plant)[:ncheck]
        D = np.hstack([displacement_rows(plant), np.zeros((4, 2))])
        out_W, out_w = output_rows(plant, Amat, b, wave, damper)
        out_aug = np.hstack([out_W, out_w[:, None], np.zeros((7, 1))])
        maps = affine_maps(Aa, G, D, out_aug, plant.p.dt, m)
        self.Aa = Aa
        ng1 = maps.stage_gaps.shape[0]
        e = maps.step_error
        self.single = np.vstack([maps.stage_gaps, e, -e, maps.step])
        self.single_idx = np.array([0, ng1, ng1 + 8])
        ng = maps.block_gaps.shape[0]
        E = maps.block_errors
        self.block = np.vstack([maps.block_gaps, E, -E, maps.block, maps.block_outputs])
        e1 = ng + 2 * E.shape[0]
        o0 = e1 + size + 2
        self.block_idx = np.array([0, ng, e1, *range(o0, o0 + 7)])
        self.block_state = slice(e1, o0)
        self.out_W, self.out_w = out_W, out_w
        # for the segment path (psmeid_ros.model.segments.Segment)
        self.ncheck = ncheck
        self.m = m
        self.signed_gaps = G
        self.n_err = 4 * m
        self.stage_maps = maps.stage_maps
