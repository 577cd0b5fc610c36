"""Sample-by-sample fixed-step DP5 integration of the plant, with an exact fast path.

The plain path is :func:`~psmeid_ros.model.dp5.dp5_step` on :meth:`Plant.rhs`, stage by
stage. Between contact changes the plant is affine, so one DP5 step in a fixed contact
configuration c is itself affine, ``s+ = P_c s + p_c``, and so is a block of the m steps
of one output sample.

The fast path works on the augmented state ``[s; 1; f]``: the constant 1 carries the
affine part and ``f`` (1 while the psmeid switch holds, else 0) carries the switch force,
which is the only thing the switch changes, so one set of maps per contact configuration
serves both switch states. Per configuration it precomputes one matrix whose product with
the augmented state gives at once the contact gaps at every stage of every step of the
block (signed so that the assumed configuration needs them positive), the steps'
local-error estimates (as +e and -e), the end state and the outputs at the end state. One
``np.minimum.reduceat`` then yields the smallest signed gap, minus the largest error and
the outputs, so a sample costs one matrix-vector product and one reduction.

When every stage gap has the sign of the assumed configuration with a margin of
``GAP_MARGIN``, the block result is the plain result up to rounding; otherwise the sample
falls back to single affine steps checked the same way, and those to a stage-by-stage
step whose every stage takes the affine derivative of the configuration its own stage
state is in (the plain step, with Plant.rhs evaluated in matrix form). A release inside a
sample sends that sample to single steps.

Segments: in the steady state one map covers ``SEGMENT_SAMPLES`` samples at once
(:class:`_Segment`): the states ahead are one product with the stacked powers of the
sample map, and the outputs, the step errors and a certificate that every stage keeps the
contact configuration are fixed rows applied to each sample's start state (one matrix
product for the whole segment). A segment runs from the current sample until the first
sample it cannot certify, the release instant, or ``SEGMENT_SAMPLES``; samples integrated
ahead are handed out by :meth:`Stepper.advance_sample` and :meth:`Stepper.advance_batch`
alike, and redone from the release instant when a release is set after they were
integrated. So the numbers depend only on the trajectory and the release, not on how many
samples a caller takes at a time: the plant node with any batch size and the offline
``simulate`` give the same bits.

The segment path has two implementations (``kernel``): the C sample map of
:mod:`psmeid_ros.model.native` (the same certificate and rows, one sample after the other,
in one foreign call per segment; the default where a C compiler exists) and numpy (one
product with the stacked powers). They agree to rounding (about 1e-12 of each signal's
peak); one process always uses one, so the plant node and the offline run agree to the bit.
With the C kernel the steps taken one at a time (a contact change or the release inside a
sample: single-step maps, then located contact changes) run in C too
(:class:`~psmeid_ros.model.native.FallbackKernel`, ``contact.c``: the same decisions as
:meth:`Stepper._single_step` and :func:`located_step`, about 30 µs instead of 300-750 µs
per sample); only a sliding contact's stage-by-stage step stays in Python.

Profile (pyinstrument, docs/performance.md): with the block map the time per sample is
Python/numpy call overhead (about 1-2 us per call on the reference machine), not
arithmetic; the layout above keeps it to two numpy calls per sample, and the C sample map
to one foreign call per segment.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from psmeid_ros.errors import ParameterError
from psmeid_ros.interfaces.messages import FLOAT_FIELDS, OUTPUT_FIELDS, OUTPUT_NAMES
from psmeid_ros.model.dp5 import N_STAGES, dp5_step
from psmeid_ros.model.dp5 import A as DP_A
from psmeid_ros.model.dp5 import B as DP_B
from psmeid_ros.model.dp5 import E as DP_E
from psmeid_ros.model.native import (
    FallbackKernel,
    SegmentKernel,
    segment_kernel,
    unavailable_reason,
)
from psmeid_ros.model.plant import Plant

__all__ = ["FLOAT_FIELDS", "GAP_MARGIN", "OUTPUT_FIELDS", "OUTPUT_NAMES", "SampleOutput", "Stepper"]

FloatArray = NDArray[np.float64]

#: A stage gap closer to 0 than this (m) is ambiguous: the fast path is not used.
GAP_MARGIN = 1e-12

#: OUTPUT_FIELDS (name, unit), OUTPUT_NAMES and FLOAT_FIELDS: the sample record's table
#: (:mod:`psmeid_ros.interfaces.messages`), re-exported here.

#: Contact configurations (wave in contact, damper in contact), in map order.
CONFIGS: tuple[tuple[bool, bool], ...] = (
    (False, False),
    (False, True),
    (True, False),
    (True, True),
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


_NEW = object.__new__
_REDUCE = np.minimum.reduceat


def _make_output(values: list[float], released: bool, error: float) -> SampleOutput:
    """A SampleOutput from the 7 output values, built without the frozen ``__init__``.

    Equal to ``SampleOutput(*values, released, error)`` (tests check it); the frozen
    dataclass ``__init__`` goes through ``object.__setattr__`` once per field, which was a
    fifth of the per-sample cost of the fast path.
    """
    out = _NEW(SampleOutput)
    d = out.__dict__
    (
        d["tip_displacement"],
        d["tip_velocity"],
        d["tip_acceleration"],
        d["wave_force"],
        d["damper_force"],
        d["spring_force"],
        d["damper_velocity"],
    ) = values
    d["switch_released"] = released
    d["local_error"] = error
    return out


# --------------------------------------------------------------------------- maps
# The helpers below are shared with psmeid_ros.model.batch (many parameter sets at once);
# every array may carry leading batch dimensions.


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

    Independent of the switch state (the spring force is f_ps, not f_ps + f_t).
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


def _step_polynomials() -> tuple[FloatArray, FloatArray]:
    """(g, e): for y' = L y one DP5 step of size tau is y + sum_k g_k (tau L)^k y, k = 1..6,
    and its embedded error estimate sum_k e_k (tau L)^k y (g_0 = 1, e_0 = 0)."""
    g, e = [1.0], [0.0]
    v = np.ones(N_STAGES)
    for _ in range(1, N_STAGES):
        g.append(float(DP_B @ v))
        e.append(float(DP_E @ v))
        v = DP_A @ v
    return np.array(g), np.array(e)


_G_POLY, _E_POLY = _step_polynomials()
#: Sub-intervals scanned for the first gap crossing inside a step (then bisection).
_EVENT_GRID = 16
#: Contact switches one step may locate before it gives up (a sliding contact).
_MAX_EVENTS = 4


_GRID = np.linspace(0.0, 1.0, _EVENT_GRID + 1)[1:]
#: A gap-derivative coefficient within this many ulps of the size of its terms is 0.
_ROUNDING = 64 * float(np.finfo(float).eps)


def _first_root(cs: list[float], lo: float, hi: float) -> float:
    """The root of the polynomial ``cs`` (highest power first) in [lo, hi], where it is
    >= 0 at lo and < 0 at hi: Newton's method kept inside the shrinking bracket."""
    x = 0.5 * (lo + hi)
    for _ in range(60):
        v = dv = 0.0
        for ck in cs:  # Horner on Python floats (value and derivative)
            dv = dv * x + v
            v = v * x + ck
        if v < 0.0:
            hi = x
        else:
            lo = x
        nx = x - v / dv if dv != 0.0 else 0.5 * (lo + hi)
        if not lo < nx < hi:
            nx = 0.5 * (lo + hi)
        if abs(nx - x) <= 1e-15 or hi - lo <= 1e-15:
            return nx
        x = nx
    return x


def located_step(
    y: FloatArray,
    h: float,
    generator: Callable[[bool, bool], FloatArray],
    Ga: FloatArray,
    has_damper: bool,
    D: FloatArray,
) -> tuple[FloatArray, float] | None:
    """One step of length h with the contact changes inside it located (event location).

    Within a contact configuration the plant is affine, so a DP5 step of any length tau is
    the polynomial ``sum_k g_k (tau Aa)^k`` applied to the augmented state, and so is every
    gap along it: the first tau at which a gap takes the wrong sign is found on that
    polynomial (a scan on ``_EVENT_GRID`` points, then Newton's method inside the bracket,
    to ~1e-15 h), the step is cut there, the contact
    flipped, and the rest of the step integrated in the new configuration. Each piece is an
    exact DP5 step of its affine system (no discontinuity inside), so the O(h) error of
    stepping across a contact change goes away. At a zero gap the configuration follows
    the sign of the gap's first non-vanishing derivative.

    Args:
        y: augmented state [s; 1; f] at the start.
        h: step, s.
        generator: (wave, damper) -> augmented generator Aa of that configuration.
        Ga: augmented gap rows (2, size + 2).
        has_damper: whether the damper gap exists.
        D: (tip displacement, x, y, z) rows (4, size), for the error estimate.

    Returns:
        (augmented state after h, max-abs error estimate summed over the pieces), or None
        when more than ``_MAX_EVENTS`` switches would be needed (a sliding contact; the
        caller falls back to the stage-by-stage step).
    """
    ncheck = 2 if has_damper else 1
    gw, gd = Ga.dot(y).tolist()
    cfg = [gw <= 0.0, has_damper and gd <= 0.0]
    left = h
    err = np.zeros(D.shape[0])
    grid = _GRID
    for _ in range(_MAX_EVENTS + 1):
        Aa = generator(cfg[0], cfg[1])
        powers = [y]
        for _k in range(N_STAGES - 1):
            powers.append(Aa.dot(powers[-1]))
        Pw = np.array(powers)  # (7, size + 2): Aa^k y
        taus = _G_POLY * left ** np.arange(N_STAGES)
        coef = (Ga[:ncheck] @ Pw.T) * taus  # gap(u * left)
        # each coefficient's rounding: a sum of terms as large as |Ga| @ |Aa^k y|
        noise = _ROUNDING * (np.abs(Ga[:ncheck]) @ np.abs(Pw).T) * np.abs(taus)
        sign = np.where(cfg[:ncheck], -1.0, 1.0)[:, None]
        coef = sign * coef  # positive while the configuration holds
        cut, which = 1.0, -1
        for i in range(ncheck):
            c = coef[i]
            if abs(c[0]) <= GAP_MARGIN:
                # at a zero gap: the first derivative that is not rounding decides (at
                # t = 0 the damper gap and its rate are both 0 in exact arithmetic)
                nz = np.nonzero(np.abs(c[1:]) > noise[i, 1:])[0]
                if nz.size and c[1 + nz[0]] < 0.0:
                    cut, which = 0.0, i
                    break
                c = c.copy()
                c[0] = 0.0
            vals = np.polyval(c[::-1], grid)
            bad = np.nonzero(vals < -GAP_MARGIN)[0]
            if bad.size:
                hi = float(grid[bad[0]])
                lo = float(grid[bad[0] - 1]) if bad[0] > 0 else 0.0
                hi = _first_root(c[::-1].tolist(), lo, hi)
                if hi < cut:
                    cut, which = hi, i
        tau = cut * left
        tp = tau ** np.arange(N_STAGES)
        y = (_G_POLY * tp) @ Pw
        y[-2] = 1.0
        err += np.abs(D @ ((_E_POLY * tp) @ Pw)[: D.shape[1]])
        left -= tau
        if which < 0 or left <= 0.0:
            return y, float(err.max())
        cfg[which] = not cfg[which]
    return None


class _Affine:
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
        # for the segment path (_Segment)
        self.ncheck = ncheck
        self.m = m
        self.signed_gaps = G
        self.n_err = 4 * m
        self.stage_maps = maps.stage_maps


#: Implementations of the segment path: "auto" (C when it builds here, else numpy), "c",
#: "numpy"; the default comes from $PSMEID_PLANT_KERNEL, else "auto".
KERNELS = ("auto", "c", "numpy")

#: Samples one segment map covers (see :class:`_Segment`); the decomposition of a run
#: into segments depends only on the trajectory and the release, never on how many
#: samples a caller asks for at a time.
SEGMENT_SAMPLES = 100


class _Segment:
    """Maps of one contact configuration over ``K`` samples, for the segment path.

    With the augmented state y_0 = [s; 1; f] at a sample, y_j = Q^j y_0 (Q the m-step map of
    one sample), so the K states ahead are one product with the stacked powers, and each
    sample's outputs, step errors and certificate are fixed rows applied to the state it
    starts from.

    Certificate: every stage state of the m steps leaving a sample y is S y for one of the
    7 m stage maps S of that sample (S = S_j P^i), so a stage gap is g S y = g y + g (S - I) y
    and ``|g (S - I) y| <= C |y|`` with ``C = max_S |g (S - I)|`` (elementwise). A sample
    whose signed gaps exceed ``C |y| + GAP_MARGIN`` keeps the configuration through every
    stage, as the per-sample block check requires; the bound is conservative (near a contact
    change a sample goes to the per-sample path instead).

    Attributes:
        powers: rows of Q^1 .. Q^K stacked, (K * k, k).
        rows: per-sample rows applied to the start state: signed gaps (ncheck), the m steps'
            error rows (4 m), the outputs at the sample's end state (7); (ncheck + 4 m + 7, k).
        bound: C above, (ncheck, k).
        gaps: the signed gaps of every stage of the sample's steps, ((6 m + 1) ncheck, k):
            the exact check where the bound is too coarse.
    """

    def __init__(self, aff: _Affine, K: int, lib: object = None):
        Q = aff.block[aff.block_state]
        k = Q.shape[0]
        pw = [Q]
        for _ in range(K - 1):
            pw.append(Q @ pw[-1])
        self.K = K
        self.k = k
        self.powers = np.ascontiguousarray(np.vstack(pw))
        nc = aff.ncheck
        G = aff.signed_gaps
        # stage maps of the m steps of one sample: S_j P^i, i < m, j < 7
        stage = aff.stage_maps  # (7, k, k) stage maps S_j of one step
        P = aff.single[aff.single_idx[2] :]
        C = np.zeros((nc, k))
        eye = np.eye(k)
        Pi = eye
        for _ in range(aff.m):
            for Sj in stage:
                C = np.maximum(C, np.abs(G @ (Sj @ Pi - eye)))
            Pi = P @ Pi
        self.bound = C
        # the signed gaps of every distinct stage of the sample's m steps (exact check)
        self.gaps = np.ascontiguousarray(aff.block[: aff.block_idx[1]])
        self.ncheck = nc
        E = aff.block[aff.block_idx[1] : aff.block_idx[1] + aff.n_err]
        self.n_err = E.shape[0]
        self.rows = np.ascontiguousarray(np.vstack([G, E, aff.block[aff.block_idx[3] :]]))
        #: the same maps for the C kernel (None: the numpy path)
        self.native: SegmentKernel | None = None
        if lib is not None:
            self.native = SegmentKernel(
                Q,
                G,
                E,
                aff.block[aff.block_idx[3] :],
                C,
                self.gaps,
                lib,  # type: ignore[arg-type]
            )


class _Work:
    """Output buffers of the C segment path, with their addresses (taken once)."""

    def __init__(self, K: int, k: int):
        self.y = np.zeros(k)
        self.states = np.zeros((K, k))
        self.outs = np.zeros((K, 7))
        self.errs = np.zeros(K)
        self.y_at = self.y.ctypes.data
        self.s_at = self.states.ctypes.data
        self.o_at = self.outs.ctypes.data
        self.e_at = self.errs.ctypes.data


class Stepper:
    """Integrates one run sample by sample.

    Args:
        plant: the model.
        fast: use the exact affine fast path (False: the plain stage-by-stage step only).
        release_step: integration step index from which the switch is open (None: only
            when :meth:`release` is called). Ignored unless the damper is psmeid.
        locate_contacts: cut a step at the contact changes inside it (:func:`located_step`)
            instead of stepping across them stage by stage. Not the plain DP5 any more at
            those few steps, and far more accurate there (the O(h) error of a step across
            a contact change goes away; docs/performance.md has the numbers). Off by
            default: the default reproduces the plain stage-by-stage DP5. With
            ``fast=False`` it uses single affine steps (no block maps).

    Attributes:
        state: current state vector (see :mod:`psmeid_ros.model.plant`); a view into the
            augmented state kept internally, valid until the next step. Assigning it is
            allowed.
        step_index: integration steps taken; time = step_index * dt.
        sample_index: samples produced after the t = 0 sample.
        block_samples: samples done by a map over whole samples (block or segment; for
            profiling).
        segment_done: of those, samples done by a segment map (:class:`_Segment`).
        segment_samples: samples one segment map covers (0: no segments, the per-sample
            block map only).
        fallback_steps: steps done one at a time (single affine map, or stage by stage).
        plain_steps: of those, steps done stage by stage (fast: each stage's derivative from
            its own configuration's affine form; not fast: Plant.rhs).
        located_steps: of those, steps cut at located contact changes (locate_contacts).
    """

    def __init__(
        self,
        plant: Plant,
        *,
        fast: bool = True,
        release_step: int | None = None,
        locate_contacts: bool = False,
        segment_samples: int = SEGMENT_SAMPLES,
        kernel: str | None = None,
    ):
        self.plant = plant
        self.h = plant.p.dt
        self.m = plant.p.steps_per_sample
        self.fast = fast
        self.locate_contacts = locate_contacts
        self.located_steps = 0
        self._size = plant.idx.size
        self._s = np.zeros(self._size + 2)
        self.state = plant.initial_state()
        self.step_index = 0
        self.sample_index = 0
        self._psmeid = plant.p.damper == "psmeid"
        self._rs = release_step if self._psmeid else None
        self._len = 0
        self.block_samples = 0
        self.fallback_steps = 0
        self.plain_steps = 0
        self._cache: dict[tuple[bool, bool], _Affine] = {}
        self._switch = switch_column(plant)
        self._K = np.empty((N_STAGES, self._size))
        self._Ka = np.empty((N_STAGES, self._size + 2))
        self._Ga = augmented_gap_rows(plant)
        self._D = displacement_rows(plant)
        self._last_error = 0.0
        # Contact configuration the state was last verified to be in (by a block's
        # end-stage gaps); only a hint: every block re-checks the gaps of its stage 0.
        self._cfg: tuple[bool, bool] | None = None
        self.segment_samples = segment_samples if fast else 0
        kernel = kernel or os.environ.get("PSMEID_PLANT_KERNEL", "auto")
        if kernel not in KERNELS:
            raise ParameterError("kernel", kernel, "one of " + ", ".join(KERNELS))
        lib = None if kernel == "numpy" or self.segment_samples <= 0 else segment_kernel()
        if kernel == "c" and lib is None and self.segment_samples > 0:
            raise ParameterError("kernel", kernel, f"numpy or auto here ({unavailable_reason()})")
        self._lib = lib
        self._fb: FallbackKernel | None = None  # the C step path, built on first use
        self._work = tuple(
            _Work(self.segment_samples, self._size + 2) for _ in range(2 if lib else 0)
        )
        self._turn = 0
        #: the segment path's implementation: "c" (segment.c through ctypes) or "numpy"
        self.kernel = "c" if lib is not None else "numpy"
        self.segment_done = 0
        self._segs: dict[tuple[bool, bool], _Segment] = {}
        # samples integrated ahead by a segment map, not handed out yet: rows
        # [_pos, _len) of (_p_state, _p_out, _p_err); row i is sample _p_first + i - _pos
        self._p_state = np.zeros((0, self._size + 2))
        self._p_out = np.zeros((0, 7))
        self._p_err = np.zeros(0)
        self._p_closed = False
        self._p_cfg: tuple[bool, bool] | None = None
        self._pos = 0
        self._len = 0

    # ------------------------------------------------------------------- state
    @property
    def state(self) -> FloatArray:
        """Current state vector, SI (a view: valid until the next step)."""
        return self._s[:-2]

    @state.setter
    def state(self, value: FloatArray) -> None:
        s = np.empty(self._size + 2)
        s[:-2] = value
        s[-2] = 1.0
        s[-1] = self._s[-1]
        self._s = s
        self._cfg = None
        self._len = self._pos = 0

    @property
    def release_step(self) -> int | None:
        """Integration step from which the switch is open (None: not yet)."""
        return self._rs

    @release_step.setter
    def release_step(self, value: int | None) -> None:
        self._rs = value
        if self._pos >= self._len:
            return
        if value is None or not self._p_closed:
            self._len = self._pos = 0
            return
        # keep the samples integrated ahead whose steps all had the switch closed
        first = self.sample_index + 1
        keep = max(0, value // self.m - first + 1)
        self._len = min(self._len, self._pos + keep)

    # ----------------------------------------------------------------- control
    @property
    def time(self) -> float:
        """Current time, s (integer step count times dt)."""
        return self.step_index * self.h

    def switch_closed_at(self, step: int) -> bool:
        """Whether the switch holds during integration step ``step``."""
        if not self._psmeid:
            return False
        return self.release_step is None or step < self.release_step

    def release(self) -> None:
        """Open the switch from the next integration step on (idempotent)."""
        if self.release_step is None or self.release_step > self.step_index:
            self.release_step = self.step_index

    # ----------------------------------------------------------------- stepping
    def _affine(self, wave: bool, damper: bool) -> _Affine:
        key = (wave, damper)
        aff = self._cache.get(key)
        if aff is None:
            aff = _Affine(self.plant, wave, damper, self._switch, self.m)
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

    def _stagewise_step(self) -> float:
        """One DP5 step stage by stage, each stage derivative from the affine form of the
        configuration that stage's own state is in (Plant.rhs up to rounding).

        The last fallback of the fast path: used where a contact changes inside the step.
        The switch state is the f entry of the augmented state.
        """
        h, y, K = self.h, self._s, self._Ka
        has_damper = self.plant.has_damper
        Y = y
        for j in range(N_STAGES):
            if j:
                Y = y + h * (DP_A[j, :j] @ K[:j])
            gap_w, gap_d = self._Ga.dot(Y).tolist()
            K[j] = self._affine(gap_w <= 0.0, has_damper and gap_d <= 0.0).Aa.dot(Y)
        self._s = Y  # FSAL: stage 6 is the 5th-order solution y + h * B @ K
        self.step_index += 1
        self.plain_steps += 1
        return float(np.max(np.abs(self._D @ (h * (DP_E @ K[:, :-2])))))

    def _single_step(self, closed: bool) -> float:
        self.fallback_steps += 1
        if not (self.fast or self.locate_contacts):
            return self._plain_step(closed)
        self._s[-1] = 1.0 if closed else 0.0
        cfg = self._config(self.state)
        if cfg is not None:
            aff = self._affine(*cfg)
            r = aff.single.dot(self._s)
            gap, neg_err, _ = _REDUCE(r, aff.single_idx).tolist()
            if gap > GAP_MARGIN:
                self._s = r[aff.single_idx[2] :]
                self.step_index += 1
                return -neg_err
        if self.locate_contacts:
            done = located_step(
                self._s,
                self.h,
                lambda w, d: self._affine(w, d).Aa,
                self._Ga,
                self.plant.has_damper,
                self._D,
            )
            if done is not None:
                self._s, err = done
                self.step_index += 1
                self.located_steps += 1
                return err
        return self._stagewise_step()

    def _fallback_kernel(self) -> FallbackKernel | None:
        """The C step-by-step path (None: the numpy one), built on first use."""
        fb = self._fb
        if fb is None and self._lib is not None and self.fast:
            ncheck = 2 if self.plant.has_damper else 1
            ng = N_STAGES * ncheck
            affs = [self._affine(*cfg) for cfg in CONFIGS]
            fb = self._fb = FallbackKernel(
                [a.Aa for a in affs],
                [np.vstack([a.single[: ng + 4], a.single[ng + 8 :]]) for a in affs],
                self._Ga,
                self._D,
                _G_POLY,
                _E_POLY,
                ncheck,
                self.h,
                self._lib,
            )
        return fb

    def _native_steps(self, fb: FallbackKernel, count: int) -> float:
        """``count`` steps one at a time through ``contact.c`` (:meth:`_single_step`'s
        decisions: single map, else located step, else the stage-by-stage step here).

        Returns:
            the largest error estimate of the steps, m.
        """
        err = 0.0
        y = fb.y
        while count > 0:
            start = self.step_index
            rs = self._rs
            if not self._psmeid:
                n_closed = 0
            elif rs is None:
                n_closed = count
            else:
                n_closed = min(max(rs - start, 0), count)
            y[:] = self._s
            n, e, located = fb.run(count, n_closed, self.locate_contacts, GAP_MARGIN, _ROUNDING)
            self._s = y.copy()
            err = max(err, e)
            self.step_index += n
            self.fallback_steps += n
            self.located_steps += located
            count -= n
            if count > 0:
                # a sliding contact (or no location): this step stage by stage
                self.fallback_steps += 1
                self._s[-1] = 1.0 if self.switch_closed_at(self.step_index) else 0.0
                err = max(err, self._stagewise_step())
                count -= 1
        return err

    def reset(self, release_step: int | None = None) -> None:
        """Back to the initial state at t = 0 (a new episode), keeping the maps built."""
        self.state = self.plant.initial_state()
        self._s[-1] = 0.0
        self.step_index = 0
        self.sample_index = 0
        self._rs = release_step if self._psmeid else None
        self._last_error = 0.0
        self._cfg = None
        self._len = self._pos = 0

    def prepare(self) -> None:
        """Build every contact configuration's maps now (a few ms each), so that the first
        samples of a real-time run do not pay for them."""
        for cfg in CONFIGS:
            self._affine(*cfg)
            if self.segment_samples > 0:
                self._segment(cfg)
        self._fallback_kernel()  # the C step path too (None without it)

    def _segment(self, cfg: tuple[bool, bool]) -> _Segment:
        seg = self._segs.get(cfg)
        if seg is None:
            seg = _Segment(self._affine(*cfg), self.segment_samples, self._lib)
            self._segs[cfg] = seg
        return seg

    def _fill(self) -> bool:
        """Integrate ahead with a segment map from the current sample (see :class:`_Segment`).

        Returns whether at least one sample was certified (else the caller takes the
        per-sample path for this sample). The samples certified depend only on the state,
        the contact configuration and the release step, so every caller, whatever it asks
        for at a time, gets the same numbers.
        """
        K = self.segment_samples
        if K <= 0:
            return False
        start, m = self.step_index, self.m
        rs = self._rs
        closed = self._psmeid and (rs is None or start < rs)
        limit = K
        if closed and rs is not None:
            limit = min(K, (rs - start) // m)  # samples whose steps all precede rs
            if limit <= 0:
                return False
        cfg = self._cfg or self._config(self._s[:-2])
        if cfg is None:
            return False
        seg = self._segs.get(cfg) or self._segment(cfg)
        y = self._s
        y[-1] = 1.0 if closed else 0.0
        if seg.native is not None:
            # two buffer sets in turn: the current state is a view into the other one
            w = self._work[self._turn]
            w.y[:] = y
            n = seg.native.run_at(w.y_at, min(K, limit), GAP_MARGIN, w.s_at, w.o_at, w.e_at)
            if n <= 0:
                return False
            self._turn ^= 1
            self._p_state, self._p_out, self._p_err = w.states, w.outs, w.errs
            self._p_closed = closed
            self._p_cfg = cfg
            self._pos, self._len = 0, n
            return True
        nc = seg.ncheck
        if not (
            np.all(seg.rows[:nc].dot(y) - seg.bound.dot(np.abs(y)) > GAP_MARGIN)
            or seg.gaps.dot(y).min() > GAP_MARGIN
        ):
            return False
        buf = np.empty((K + 1, seg.k))
        buf[0] = y
        np.dot(seg.powers, y, out=buf[1:].reshape(-1))  # the K states ahead
        starts = buf[:-1]
        # per-sample rows applied to the start states, laid out (row, sample) so that the
        # reductions below run along contiguous samples
        RT = seg.rows @ starts.T
        margin = (RT[:nc] - seg.bound @ np.abs(starts).T).min(axis=0)
        ok = margin > GAP_MARGIN
        if not ok.all():
            # where the bound is too coarse, the stage gaps themselves decide
            unsure = np.nonzero(~ok)[0]
            ok[unsure] = (starts[unsure] @ seg.gaps.T).min(axis=1) > GAP_MARGIN
        n_ok = K if ok.all() else int(np.argmin(ok))
        n = min(n_ok, limit)
        e0 = nc + seg.n_err
        self._p_state = buf[1:]
        self._p_out = RT[e0:].T
        self._p_err = np.abs(RT[nc:e0]).max(axis=0)
        self._p_closed = closed
        self._p_cfg = cfg
        self._pos, self._len = 0, n
        return True

    def _take(self, count: int) -> tuple[FloatArray, FloatArray, int, int]:
        """Hand out up to ``count`` samples integrated ahead: (outputs, errors, first, n)."""
        pos = self._pos
        n = min(count, self._len - pos)
        end = pos + n
        first = self.sample_index + 1
        self._s = self._p_state[end - 1]
        self._pos = end
        self.step_index += n * self.m
        self.sample_index += n
        self.segment_done += n
        self.block_samples += n
        self._cfg = self._p_cfg
        self._last_error = float(self._p_err[end - 1])
        return self._p_out[pos:end], self._p_err[pos:end], first, n

    def _released_from(self, first: int, n: int) -> NDArray[np.bool_]:
        rs = self._rs
        if not self._psmeid or rs is None:
            return np.zeros(n, dtype=bool)
        return (np.arange(first, first + n) * self.m) >= rs

    def advance_sample(self) -> SampleOutput:
        """Integrate the m steps of one sample period and return the outputs at its end."""
        if self._pos < self._len or (self.fast and self._fill()):
            out, err, first, _ = self._take(1)
            rs = self._rs
            released = self._psmeid and rs is not None and first * self.m >= rs
            return _make_output(out[0].tolist(), released, float(err[0]))
        return self._advance_one()

    def advance_batch(
        self, count: int
    ) -> tuple[FloatArray, NDArray[np.bool_], FloatArray, FloatArray]:
        """Integrate ``count`` samples; the same numbers as ``count`` :meth:`advance_sample`.

        Returns:
            (outputs (count, 7) in OUTPUT_NAMES order, switch_released (count,),
            local_error (count,), states (count, size) at each sample).
        """
        pos = self._pos
        if self._len - pos >= count > 0:
            # the common case: every sample asked for is integrated ahead already
            out, err, first, n = self._take(count)
            return (
                out.copy(),
                self._released_from(first, n),
                err.copy(),
                self._p_state[pos : pos + n, :-2].copy(),
            )
        outs = np.empty((count, 7))
        rel = np.empty(count, dtype=bool)
        errs = np.empty(count)
        states = np.empty((count, self._size))
        i = 0
        while i < count:
            if self._pos < self._len or (self.fast and self._fill()):
                pos = self._pos
                out, err, first, n = self._take(count - i)
                outs[i : i + n] = out
                errs[i : i + n] = err
                rel[i : i + n] = self._released_from(first, n)
                states[i : i + n] = self._p_state[pos : pos + n, :-2]
                i += n
            else:
                o = self._advance_one()
                outs[i] = (
                    o.tip_displacement,
                    o.tip_velocity,
                    o.tip_acceleration,
                    o.wave_force,
                    o.damper_force,
                    o.spring_force,
                    o.damper_velocity,
                )
                rel[i] = o.switch_released
                errs[i] = o.local_error
                states[i] = self._s[:-2]
                i += 1
        return outs, rel, errs, states

    def advance_outputs(self, count: int) -> tuple[FloatArray, FloatArray]:
        """:meth:`advance_batch` without the switch flags and states: (outputs (count, 7),
        local_error (count,)), the same numbers (the plant node's path)."""
        if self._len - self._pos >= count > 0:
            out, err, _, _ = self._take(count)
            return out.copy(), err.copy()
        outs, _, errs, _ = self.advance_batch(count)
        return outs, errs

    def _advance_one(self) -> SampleOutput:
        """One sample on the per-sample path (block map, else single steps)."""
        start = self.step_index
        m = self.m
        rs = self.release_step
        closed = self._psmeid and (rs is None or start < rs)
        if self.fast and (not closed or rs is None or start + m <= rs):
            # the switch state is the same for all m steps: try the block map
            cfg = self._cfg or self._config(self._s[:-2])
            if cfg is not None:
                aff = self._cache.get(cfg) or self._affine(*cfg)
                s = self._s
                s[-1] = 1.0 if closed else 0.0
                r = aff.block.dot(s)
                v = _REDUCE(r, aff.block_idx).tolist()
                if v[0] > GAP_MARGIN:
                    self._s = r[aff.block_state]
                    self._cfg = cfg  # the end-stage gaps passed the check
                    self.step_index = start + m
                    self.sample_index += 1
                    self.block_samples += 1
                    err = self._last_error = -v[1]
                    released = self._psmeid and not (rs is None or start + m < rs)
                    return _make_output(v[3:], released, err)
        err = 0.0
        fb = self._fallback_kernel()
        if fb is not None:
            err = self._native_steps(fb, m)
        else:
            for k in range(start, start + m):
                err = max(err, self._single_step(self.switch_closed_at(k)))
        self._cfg = None
        self.sample_index += 1
        self._last_error = err
        return self.output()

    def output(self) -> SampleOutput:
        """Outputs at the current state (switch state of the step about to start)."""
        closed = self.switch_closed_at(self.step_index)
        s = self.state
        aff = self._affine(*self.plant.config(s))
        v = (aff.out_W @ s + aff.out_w).tolist()
        return _make_output(v, self._psmeid and not closed, self._last_error)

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
