"""The segment path: one map per contact configuration over ``SEGMENT_SAMPLES`` samples.

In the steady state one map covers many samples at once (:class:`Segment`): the states
ahead are one product with the stacked powers of the sample map, and the outputs, the
step errors and a certificate that every stage keeps the contact configuration are fixed
rows applied to each sample's start state (one matrix product for the whole segment). The
:class:`~psmeid_ros.model.stepper.Stepper` keeps one :class:`Segment` per contact
configuration, built on first use (or by ``Stepper.prepare``), and hands out the samples
a segment certified.

Two implementations evaluate a segment (``kernel``, :func:`segment_library`): the C
sample map of :mod:`psmeid_ros.model.native` (the same certificate and rows, one sample
after the other, in one foreign call per segment; the default where a C compiler exists)
and numpy (one product with the stacked powers). They agree to rounding (about 1e-12 of
each signal's peak); one Stepper always uses one.
"""

from __future__ import annotations

import ctypes

import numpy as np
from numpy.typing import NDArray

from psmeid_ros.errors import ParameterError
from psmeid_ros.model.maps import GAP_MARGIN, ConfigMaps
from psmeid_ros.model.native import SegmentKernel, segment_kernel, unavailable_reason

__all__ = [
    "KERNELS",
    "SEGMENT_SAMPLES",
    "Segment",
    "SegmentBuffers",
    "segment_library",
]

FloatArray = NDArray[np.float64]

#: Implementations of the segment path: "auto" (C when it builds here, else numpy), "c",
#: "numpy" (see :func:`segment_library`).
KERNELS = ("auto", "c", "numpy")

#: Samples one segment map covers (see :class:`Segment`); the decomposition of a run
#: into segments depends only on the trajectory and the release, never on how many
#: samples a caller asks for at a time.
SEGMENT_SAMPLES = 100


class Segment:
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

    def __init__(self, aff: ConfigMaps, K: int, lib: ctypes.CDLL | None = None):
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
                lib,
            )

    def run_c(self, work: SegmentBuffers, y: FloatArray, count: int) -> int:
        """Up to ``count`` samples from the augmented state ``y`` through the C sample map,
        into ``work``; returns how many were certified (0: none, the per-sample path)."""
        assert self.native is not None
        work.y[:] = y
        return self.native.run_at(work.y_at, count, GAP_MARGIN, work.s_at, work.o_at, work.e_at)

    def run_numpy(
        self, y: FloatArray, count: int
    ) -> tuple[FloatArray, FloatArray, FloatArray, int] | None:
        """The ``K`` samples ahead of the augmented state ``y`` with numpy.

        Returns:
            (states (K, k) at the end of each sample, outputs (K, 7), error estimates (K,),
            n): the first n <= ``count`` samples are certified; None when not even the
            first one is (the per-sample path then takes it).
        """
        K, nc = self.K, self.ncheck
        if not (
            np.all(self.rows[:nc].dot(y) - self.bound.dot(np.abs(y)) > GAP_MARGIN)
            or self.gaps.dot(y).min() > GAP_MARGIN
        ):
            return None
        buf = np.empty((K + 1, self.k))
        buf[0] = y
        np.dot(self.powers, y, out=buf[1:].reshape(-1))  # the K states ahead
        starts = buf[:-1]
        # per-sample rows applied to the start states, laid out (row, sample) so that the
        # reductions below run along contiguous samples
        RT = self.rows @ starts.T
        margin = (RT[:nc] - self.bound @ np.abs(starts).T).min(axis=0)
        ok = margin > GAP_MARGIN
        if not ok.all():
            # where the bound is too coarse, the stage gaps themselves decide
            unsure = np.nonzero(~ok)[0]
            ok[unsure] = (starts[unsure] @ self.gaps.T).min(axis=1) > GAP_MARGIN
        n_ok = K if ok.all() else int(np.argmin(ok))
        e0 = nc + self.n_err
        return buf[1:], RT[e0:].T, np.abs(RT[nc:e0]).max(axis=0), min(n_ok, count)


class SegmentBuffers:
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


def segment_library(kernel: str, segment_samples: int) -> ctypes.CDLL | None:
    """The C library for ``kernel`` (one of :data:`KERNELS`), or None for numpy.

    "auto" takes C when it builds here; "c" refuses to run without it; no segments
    (``segment_samples`` <= 0) need no library.

    Raises:
        ParameterError: an unknown kernel, or "c" where the library does not build.
    """
    if kernel not in KERNELS:
        raise ParameterError("kernel", kernel, "one of " + ", ".join(KERNELS))
    if kernel == "numpy" or segment_samples <= 0:
        return None
    lib = segment_kernel()
    if kernel == "c" and lib is None:
        raise ParameterError("kernel", kernel, f"numpy or auto here ({unavailable_reason()})")
    return lib
