"""Sample-by-sample fixed-step DP5 integration of the plant, with an exact fast path.

The plain path is :func:`~psmeid_ros.model.dp5.dp5_step` on :meth:`Plant.rhs`, stage by
stage. Between contact changes the plant is affine, so one DP5 step in a fixed contact
configuration is itself an affine map on the augmented state ``[s; 1; f]``, and so is the
block of the m steps of one output sample (:mod:`psmeid_ros.model.maps`). Per
configuration one matrix gives at once the signed contact gaps at every stage of every
step of the block, the steps' local-error estimates (as +e and -e), the end state and the
outputs at the end state. One ``np.minimum.reduceat`` then yields the smallest signed
gap, minus the largest error and the outputs, so a sample costs one matrix-vector product
and one reduction.

The paths, fastest first:

1. Segments (:mod:`psmeid_ros.model.segments`): in the steady state one map covers
   ``SEGMENT_SAMPLES`` samples. A segment runs from the current sample until the first
   sample it cannot certify, the release instant, or ``SEGMENT_SAMPLES``; samples
   integrated ahead are handed out by :meth:`Stepper.advance_sample`,
   :meth:`Stepper.advance_batch` and :meth:`Stepper.advance_outputs` alike, and redone
   from the release instant when a release is set after they were integrated. So the
   numbers depend only on the trajectory and the release, not on how many samples a
   caller takes at a time: the plant node with any batch size and the offline
   ``simulate`` give the same bits.
2. The block map of one sample: when every stage gap has the sign of the assumed
   configuration with a margin of ``GAP_MARGIN``, the block result is the plain result up
   to rounding.
3. Single affine steps, checked the same way (a release inside a sample sends that sample
   here).
4. With ``locate_contacts``, a step cut at its located contact changes
   (:func:`~psmeid_ros.model.events.located_step`).
5. A stage-by-stage step whose every stage takes the affine derivative of the
   configuration its own stage state is in (the plain step, with Plant.rhs evaluated in
   matrix form).

The kernel (``Stepper(kernel=...)``) chooses the implementation of the segment path: the
C sample map of :mod:`psmeid_ros.model.native` ("c"; "auto", the default, takes it where
a C compiler exists) or numpy. They agree to rounding (about 1e-12 of each signal's
peak); one Stepper always uses one, so runs with the same kernel agree to the bit. With
the C kernel the steps taken one at a time (paths 3 and 4) run in C too
(:class:`~psmeid_ros.model.native.FallbackKernel`, ``contact.c``: the same decisions as
:meth:`Stepper._single_step` and ``located_step``, about 30 µs instead of 300-750 µs per
sample); only a sliding contact's stage-by-stage step stays in Python.

Profile (pyinstrument, docs/performance.md): with the block map the time per sample is
Python/numpy call overhead (about 1-2 us per call on the reference machine), not
arithmetic; the layout above keeps it to two numpy calls per sample, and the C sample map
to one foreign call per segment.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from psmeid_ros.model.dp5 import N_STAGES, dp5_step
from psmeid_ros.model.dp5 import A as DP_A
from psmeid_ros.model.dp5 import E as DP_E
from psmeid_ros.model.events import ROUNDING, located_step
from psmeid_ros.model.maps import (
    CONFIGS,
    E_POLY,
    G_POLY,
    GAP_MARGIN,
    ConfigMaps,
    augmented_gap_rows,
    displacement_rows,
    switch_column,
)
from psmeid_ros.model.native import FallbackKernel
from psmeid_ros.model.plant import Plant
from psmeid_ros.model.segments import (
    SEGMENT_SAMPLES,
    Segment,
    SegmentBuffers,
    segment_library,
)

__all__ = ["SEGMENT_SAMPLES", "SampleOutput", "Stepper"]

FloatArray = NDArray[np.float64]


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

    Equal to ``SampleOutput(*values, released, error)`` (tests check it). The frozen
    dataclass ``__init__`` sets each of the nine fields through ``object.__setattr__``,
    nine calls per sample on the per-sample path; this fills the instance dict at once.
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


class Stepper:
    """Integrates one run sample by sample.

    Args:
        plant: the model.
        fast: use the exact affine fast path (False: the plain stage-by-stage step only).
        release_step: integration step index from which the switch is open (None: only
            when :meth:`release` is called). Ignored unless the damper is psmeid.
        locate_contacts: cut a step at the contact changes inside it
            (:func:`~psmeid_ros.model.events.located_step`) instead of stepping across
            them stage by stage. Not the plain DP5 any more at those few steps, and far
            more accurate there (the O(h) error of a step across a contact change goes
            away; docs/performance.md has the numbers). Off by default: the default
            reproduces the plain stage-by-stage DP5. With ``fast=False`` it uses single
            affine steps (no block maps).
        segment_samples: samples one segment map covers (0: no segments).
        kernel: the segment path's implementation, one of
            :data:`~psmeid_ros.model.segments.KERNELS`: "auto" (the C sample map where it
            builds here, else numpy), "c" (refused where it does not build) or "numpy".
            The caller chooses it; nothing else does (a run's plant node and its offline
            ``simulate`` agree to the bit when they use the same kernel).

    Attributes:
        state: current state vector (see :mod:`psmeid_ros.model.plant`); a view into the
            augmented state kept internally, valid until the next step. Assigning it is
            allowed.
        step_index: integration steps taken; time = step_index * dt.
        sample_index: samples produced after the t = 0 sample.
        block_samples: samples done by a map over whole samples (block or segment; for
            profiling).
        segment_done: of those, samples done by a segment map (:class:`Segment`).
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
        kernel: str = "auto",
    ):
        self.plant = plant
        self.h = plant.p.dt
        self.m = plant.p.steps_per_sample
        self.fast = fast
        self.locate_contacts = locate_contacts
        self.located_steps = 0
        self._size = plant.idx.size
        self._s = np.zeros(self._size + 2)
        #: the state at t = 0, kept for each new episode (building it takes ~0.3 ms)
        self._initial = plant.initial_state()
        self.state = self._initial.copy()
        self.step_index = 0
        self.sample_index = 0
        self._psmeid = plant.p.damper == "psmeid"
        self._rs = release_step if self._psmeid else None
        self._len = 0
        self.block_samples = 0
        self.fallback_steps = 0
        self.plain_steps = 0
        self._cache: dict[tuple[bool, bool], ConfigMaps] = {}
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
        lib = segment_library(kernel, self.segment_samples)
        self._lib = lib
        self._fb: FallbackKernel | None = None  # the C step path, built on first use
        self._work = tuple(
            SegmentBuffers(self.segment_samples, self._size + 2) for _ in range(2 if lib else 0)
        )
        self._turn = 0
        #: the segment path's implementation: "c" (segment.c through ctypes) or "numpy"
        self.kernel = "c" if lib is not None else "numpy"
        self.segment_done = 0
        self._segs: dict[tuple[bool, bool], Segment] = {}
        # samples integrated ahead by a segment map, not handed out yet: rows [_pos, _len)
        # of (_p_state, _p_out, _p_err); row i is sample sample_index + 1 + i - _pos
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
    def _affine(self, wave: bool, damper: bool) -> ConfigMaps:
        key = (wave, damper)
        aff = self._cache.get(key)
        if aff is None:
            aff = ConfigMaps(self.plant, wave, damper, self._switch, self.m)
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
                G_POLY,
                E_POLY,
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
            n, e, located = fb.run(count, n_closed, self.locate_contacts, GAP_MARGIN, ROUNDING)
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
        self.state = self._initial.copy()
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

    def _segment(self, cfg: tuple[bool, bool]) -> Segment:
        seg = self._segs.get(cfg)
        if seg is None:
            seg = Segment(self._affine(*cfg), self.segment_samples, self._lib)
            self._segs[cfg] = seg
        return seg

    def _fill(self) -> bool:
        """Integrate ahead with a segment map from the current sample (see :class:`Segment`).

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
            n = seg.run_c(w, y, limit)
            if n <= 0:
                return False
            self._turn ^= 1
            self._p_state, self._p_out, self._p_err = w.states, w.outs, w.errs
        else:
            done = seg.run_numpy(y, limit)
            if done is None:
                return False
            self._p_state, self._p_out, self._p_err, n = done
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
        acc, force = float(plant.phi_tip @ ds[i.n : 2 * i.n]), -f_w
        if i.n_filter:  # the sensor chain's outputs
            C = plant.chain[2]
            acc, force = float(C @ s[i.fa : i.ff]), float(C @ s[i.ff : i.size])
        return SampleOutput(
            tip_displacement=float(plant.phi_tip @ s[: i.n]),
            tip_velocity=float(plant.phi_tip @ s[i.n : 2 * i.n]),
            tip_acceleration=acc,
            wave_force=force,
            damper_force=-f_d,
            spring_force=f_ps,
            damper_velocity=float(s[i.z + 1]) if plant.has_damper else 0.0,
            switch_released=plant.p.damper == "psmeid" and not closed,
            local_error=self._last_error,
        )
