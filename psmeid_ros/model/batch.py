"""Many parameter sets integrated together: the fixed-step DP5 of :mod:`stepper`, vectorised.

:func:`simulate_batch` runs B parameter sets ("configurations") side by side with numpy
arrays of shape (B, ...). It uses the same exact affine maps as the single-run
:class:`~psmeid_ros.model.stepper.Stepper` (built by the same
:func:`~psmeid_ros.model.maps.affine_maps`, stacked over configurations and contact
configurations) and the same decisions, so a batched run equals the single run to
rounding (tests check it).

Per output sample every configuration b holds in ``W_cur[b]`` the block map of the contact
configuration its state is in; one batched matrix-vector product (``np.matmul`` over the
stack) gives the signed stage gaps, error estimates, end state and outputs of all B
configurations. ``W_cur[b]`` is rewritten only when configuration b changes contact
configuration (a few times per run), so nothing is gathered per sample. A configuration
whose block check fails (a stage gap within ``GAP_MARGIN`` of changing sign, or a release
inside the sample) does that sample step by step, vectorised over the failing
configurations: one affine step with its own stage check, and where that fails too, the
stage-by-stage step in which every stage takes the affine derivative of its own
configuration. The switch state is the ``f`` entry of the augmented state ``[s; 1; f]``.

Runs are grouped by their array shapes (modes, steps per sample, samples, dt) and
integrated in chunks of ``chunk_size`` configurations (memory about 0.3 MB per
configuration, plus the kept states).
"""

from __future__ import annotations

import contextlib
import dataclasses
from collections.abc import Sequence
from contextlib import AbstractContextManager

import numpy as np
from numpy.typing import NDArray

from psmeid_ros.interfaces.messages import OUTPUT_NAMES
from psmeid_ros.model.beam import BeamModes, modal_reduction
from psmeid_ros.model.dp5 import N_STAGES
from psmeid_ros.model.dp5 import A as DP_A
from psmeid_ros.model.dp5 import E as DP_E
from psmeid_ros.model.events import located_step
from psmeid_ros.model.maps import (
    CONFIGS,
    GAP_MARGIN,
    affine_maps,
    augmented_gap_rows,
    augmented_generator,
    displacement_rows,
    output_rows,
    switch_column,
)
from psmeid_ros.model.plant import Plant
from psmeid_ros.model.sensor import SensorModel
from psmeid_ros.model.simulate import (
    SimResult,
    measured_force,
    measurement_params,
    simulate,
    slam_free_params,
    step_rate_params,
)
from psmeid_ros.params.physics import PlantParams

__all__ = ["DEFAULT_CHUNK", "simulate_batch", "slam_free_batch"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]

#: Configurations integrated together by default (throughput is flat from ~32 to ~128 on
#: the reference machine; larger chunks leave the L2 cache).
DEFAULT_CHUNK = 64

#: sign of (gap_w, gap_d) each contact configuration needs (contact: gap <= 0 -> -gap > 0)
_SIGNS = np.array([[-1.0 if w else 1.0, -1.0 if d else 1.0] for w, d in CONFIGS])


def _beam_key(p: PlantParams) -> tuple[float, float, float, int, int]:
    return (p.EI, p.rho * p.area, p.L, p.n_elements, p.n_modes)


def _shape_key(p: PlantParams) -> tuple[int, float, int, int, int]:
    return (p.n_modes, p.dt, p.steps_per_sample, p.n_samples, p.sensor_filter_order)


def simulate_batch(
    params_list: Sequence[PlantParams],
    *,
    wave_contact: bool | Sequence[bool] = True,
    keep_states: bool = True,
    chunk_size: int = DEFAULT_CHUNK,
    modes: dict[tuple[float, float, float, int, int], BeamModes] | None = None,
    locate_contacts: bool | None = None,
) -> list[SimResult]:
    """Integrate many runs together; the same results as :func:`simulate` one by one.

    Each run releases a psmeid switch at ``params.release_step`` (the ``"auto"`` of
    :func:`~psmeid_ros.model.simulate.simulate`).

    Args:
        params_list: validated parameter sets (any mix of damper types, positions, masses,
            springs, release delays, beams; ``F_w='measured'`` is resolved by a batched
            no-damper run first).
        wave_contact: False gives slam-free reference motions (one flag, or one per run).
        keep_states: keep the full state history (``SimResult.states``); False leaves it
            with zero rows to save memory.
        chunk_size: configurations integrated together.
        modes: beam modes by ``(EI, rho*A, L, n_elements, n_modes)``, reused and filled.
        locate_contacts: cut steps at located contact changes, as
            ``Stepper(locate_contacts=True)`` (more accurate; not the plain DP5 there);
            None: each run's parameter ``locate_contacts``.

    Returns:
        One :class:`SimResult` per parameter set, in order.
    """
    n = len(params_list)
    flags = [wave_contact] * n if isinstance(wave_contact, bool) else list(wave_contact)
    if len(flags) != n:
        raise ValueError(f"wave_contact has {len(flags)} flags for {n} parameter sets")
    if chunk_size < 1:
        raise ValueError(f"chunk_size must be >= 1, got {chunk_size}")
    cache = {} if modes is None else modes
    params = _resolve_measured(list(params_list), cache, chunk_size)
    groups: dict[tuple[int, float, int, int, int, bool], list[int]] = {}
    locate = [p.locate_contacts if locate_contacts is None else locate_contacts for p in params]
    for i, p in enumerate(params):
        groups.setdefault((*_shape_key(p), locate[i]), []).append(i)
    results: list[SimResult | None] = [None] * n
    for idx in groups.values():
        for c0 in range(0, len(idx), chunk_size):
            part = idx[c0 : c0 + chunk_size]
            plants = []
            for i in part:
                p = params[i]
                key = _beam_key(p)
                if key not in cache:
                    cache[key] = modal_reduction(*key)
                plants.append(Plant(p, cache[key], wave_contact=flags[i]))
            with _one_blas_thread():
                chunk = _Chunk(plants, locate_contacts=locate[part[0]])
                chunk_results = chunk.run(keep_states)
            for i, res in zip(part, chunk_results, strict=True):
                results[i] = _with_sensor_noise(res)
    done = [r for r in results if r is not None]
    _with_step_history(done, flags, cache, chunk_size, locate_contacts)
    return done


def _with_step_history(
    results: list[SimResult],
    flags: list[bool],
    cache: dict[tuple[float, float, float, int, int], BeamModes],
    chunk_size: int,
    locate_contacts: bool | None,
) -> None:
    """Attach each run's step history (the noise-free tip acceleration at every
    integration step, as :func:`~psmeid_ros.model.simulate.simulate` does), integrating
    the runs sampled coarser than their step once more at the step rate."""
    coarse = [
        i
        for i, r in enumerate(results)
        if round(r.params.sample_period / r.params.dt) > 1 or SensorModel(r.params).active
    ]
    for i, r in enumerate(results):
        if i not in coarse:
            r.step_t, r.step_tip_acceleration = r.t, r.tip_acceleration
    if not coarse:
        return
    fine = simulate_batch(
        [step_rate_params(results[i].params) for i in coarse],
        wave_contact=[flags[i] for i in coarse],
        keep_states=False,
        chunk_size=chunk_size,
        modes=cache,
        locate_contacts=locate_contacts,
    )
    for i, f in zip(coarse, fine, strict=True):
        results[i].step_t, results[i].step_tip_acceleration = f.t, f.tip_acceleration


def _with_sensor_noise(res: SimResult) -> SimResult:
    """Add the run's seeded sensor noise, sample by sample, as :func:`simulate` does."""
    sensor = SensorModel(res.params)
    if sensor.active:
        noise = np.array([sensor.noise(k) for k in range(res.t.size)])
        res.wave_force = res.wave_force + noise[:, 0]
        res.tip_acceleration = res.tip_acceleration + noise[:, 1]
    return res


def _one_blas_thread() -> AbstractContextManager[object]:
    """One BLAS thread while integrating: the products are many and tiny (16-18 columns),
    and a second thread only adds synchronisation (measured: up to 1.5x slower)."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - a dependency, but not needed for correctness
        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


def slam_free_batch(
    params_list: Sequence[PlantParams], *, keep_states: bool = True
) -> list[SimResult]:
    """The slam-free motions of :func:`~psmeid_ros.model.simulate.slam_free`, batched."""
    base = [slam_free_params(p) for p in params_list]
    return simulate_batch(base, wave_contact=False, keep_states=keep_states)


def _resolve_measured(
    params: list[PlantParams],
    cache: dict[tuple[float, float, float, int, int], BeamModes],
    chunk_size: int,
) -> list[PlantParams]:
    """``F_w='measured'``: the first-pulse peak of the no-damper run, measured by the one
    rule (:func:`~psmeid_ros.model.simulate.resolve_params`, the single-run integrator),
    so that a batched run and ``simulate()`` resolve the same F_w to the last bit; one
    measurement per distinct measurement run (a mass-ratio sweep shares one)."""
    del chunk_size  # the measurement runs are single runs
    measured: dict[PlantParams, float] = {}
    out = list(params)
    for i, p in enumerate(params):
        if p.F_w != "measured":
            continue
        base = measurement_params(p)
        if base not in measured:
            key = _beam_key(p)
            if key not in cache:
                cache[key] = modal_reduction(*key)
            measured[base] = measured_force(simulate(base, modes=cache[key]))
        out[i] = dataclasses.replace(p, F_w=measured[base])
    return out


class _Chunk:
    """B plants with equal array shapes, integrated together.

    Array names: B configurations, C = 4 contact configurations (order of
    :data:`~psmeid_ros.model.maps.CONFIGS`), k = size + 2 (augmented state), R rows of
    the block map = signed gaps (ng) | errors (4 m) | end state (k) | outputs (7).
    """

    def __init__(self, plants: Sequence[Plant], *, locate_contacts: bool = False):
        p0 = plants[0].p
        self.plants = list(plants)
        self.B = B = len(plants)
        self.N = N = plants[0].idx.size
        self.k = k = N + 2
        self.m = m = p0.steps_per_sample
        self.h = p0.dt
        self.K = p0.n_samples
        C = len(CONFIGS)
        Aa = np.zeros((B, C, k, k))
        out = np.zeros((B, C, 7, k))
        G = np.zeros((B, 2, k))
        D = np.zeros((B, 1, 4, k))
        for b, plant in enumerate(plants):
            switch = switch_column(plant)
            for c, (wave, damper) in enumerate(CONFIGS):
                Aa[b, c], Amat, vec = augmented_generator(plant, wave, damper, switch)
                W, w = output_rows(plant, Amat, vec, wave, damper)
                out[b, c, :, :N] = W
                out[b, c, :, N] = w
            G[b] = augmented_gap_rows(plant)
            D[b, 0, :, :N] = displacement_rows(plant)
        maps = affine_maps(Aa, _SIGNS[None, :, :, None] * G[:, None], D, out, self.h, m)
        self.Aa = Aa
        self.G = G
        self.D = D[:, 0]
        self.out = out
        self.ng = ng = maps.block_gaps.shape[-2]
        self.e1 = e1 = ng + 4 * m
        self.s1 = s1 = e1 + k
        # block map split in two products: the signed gaps, and the rest (errors | end
        # state | outputs), which is written straight into the per-sample record
        self.W_gaps = np.ascontiguousarray(maps.block_gaps)
        self.W_rest = np.concatenate([maps.block_errors, maps.block, maps.block_outputs], axis=-2)
        self.R = s1 + 7
        self.ng1 = maps.stage_gaps.shape[-2]
        self.W1 = np.concatenate([maps.stage_gaps, maps.step_error, maps.step], axis=-2)
        self.psmeid = np.array([pl.p.damper == "psmeid" for pl in plants])
        self.has_damper = np.array([pl.has_damper for pl in plants])
        # as simulate(): with a wave gap the release delay counts from the first sample at
        # which the wave contact is closed (onset pending until then; a slam-free run never
        # has one). Like simulate(), the onset sets release_step whatever the damper type;
        # only a psmeid switch opens.
        self.delay = [pl.p.release_step for pl in plants]
        self.pending = np.array([bool(pl.p.wave_gap > 0.0) for pl in plants])
        rs = [
            pl.p.release_step if pl.p.damper == "psmeid" and not pend else None
            for pl, pend in zip(plants, self.pending, strict=True)
        ]
        self.release_steps: list[int | None] = rs
        # a switch that never opens: release at "infinity" (beyond the last step)
        self.never = never = (self.K + 1) * m + 1
        self.rs = np.array([never if r is None else r for r in rs], dtype=np.int64)
        self.locate_contacts = locate_contacts
        self.block_samples = 0
        self.fallback_steps = 0
        self.plain_steps = 0
        self.located_steps = 0

    # ------------------------------------------------------------------ helpers
    def _closed(self, step: int, idx: IntArray) -> FloatArray:
        """f = 1.0 where the switch holds during integration step ``step``."""
        return (self.psmeid[idx] & (step < self.rs[idx])).astype(float)

    def _gaps(self, s: FloatArray, idx: IntArray) -> FloatArray:
        """(gap_w, gap_d) of configurations ``idx`` at augmented states s, (len(idx), 2)."""
        return np.matmul(self.G[idx], s[:, :, None])[:, :, 0]

    def _config(self, s: FloatArray, idx: IntArray) -> tuple[IntArray, BoolArray]:
        """Contact configuration index by the Stepper's rule, and where it is ambiguous."""
        gaps = self._gaps(s, idx)
        ambiguous = np.abs(gaps).min(axis=1) <= GAP_MARGIN
        c = 2 * (gaps[:, 0] < 0.0) + (gaps[:, 1] < 0.0)
        return c, ambiguous

    def _contact(self, s: FloatArray, idx: IntArray) -> IntArray:
        """Contact configuration index by Plant.config's rule (gap <= 0 is contact)."""
        gaps = self._gaps(s, idx)
        return 2 * (gaps[:, 0] <= 0.0) + (gaps[:, 1] <= 0.0)

    def _outputs(self, s: FloatArray, idx: IntArray) -> FloatArray:
        c = self._contact(s, idx)
        return np.matmul(self.out[idx, c], s[:, :, None])[:, :, 0]

    def _switch_tables(self) -> tuple[FloatArray, BoolArray, list[bool]]:
        """Per sample: f at its first step, where a release falls inside, and whether any."""
        starts = np.arange(self.K)[:, None] * self.m
        f_table = (self.psmeid & (starts < self.rs)).astype(float)
        inside = (starts < self.rs) & (self.rs < starts + self.m) & self.psmeid
        return f_table, inside, inside.any(axis=1).tolist()

    def _onsets(self, s: FloatArray, n: int) -> bool:
        """Start the release delay of pending runs whose wave contact closed at sample n."""
        idx = np.nonzero(self.pending)[0]
        wave = self._contact(s[idx], idx) >= 2
        for b in idx[wave].tolist():
            rs = n * self.m + self.delay[b]
            if self.psmeid[b]:
                self.rs[b] = rs
                self.release_steps[b] = rs
            self.pending[b] = False
        return bool(wave.any())

    # ----------------------------------------------------------------- stepping
    def _stagewise(self, y: FloatArray, idx: IntArray) -> tuple[FloatArray, FloatArray]:
        """Stage-by-stage DP5 step, each stage from its own configuration (vectorised)."""
        h = self.h
        K = np.empty((N_STAGES, *y.shape))
        K_flat = K.reshape(N_STAGES, -1)
        Y = y
        for j in range(N_STAGES):
            if j:
                Y = y + h * (DP_A[j, :j] @ K_flat[:j]).reshape(y.shape)
            c = self._contact(Y, idx)
            K[j] = np.matmul(self.Aa[idx, c], Y[:, :, None])[:, :, 0]
        e = h * (DP_E @ K_flat).reshape(y.shape)
        err = np.matmul(self.D[idx], e[:, :, None])[:, :, 0]
        self.plain_steps += len(idx)
        return Y, np.abs(err).max(axis=1)

    def _located(self, s: FloatArray, e: FloatArray, bad: IntArray, idx: IntArray) -> IntArray:
        """Located steps (one configuration at a time: they are a few per run) for rows
        ``bad`` of s; returns the rows that still need the stage-by-stage step."""
        left = []
        N = self.N
        for j in bad.tolist():
            b = int(idx[j])
            gens = self.Aa[b]

            def generator(wave: bool, damper: bool, gens: FloatArray = gens) -> FloatArray:
                return gens[2 * int(wave) + int(damper)]

            done = located_step(
                s[j],
                self.h,
                generator,
                self.G[b],
                bool(self.has_damper[b]),
                self.D[b][:, :N],
            )
            if done is None:
                left.append(j)
            else:
                s[j], e[j] = done
                self.located_steps += 1
        return np.array(left, dtype=np.intp)

    def _step_by_step(self, s: FloatArray, idx: IntArray, start: int) -> FloatArray:
        """The m steps of one sample for configurations ``idx`` (s updated in place).

        Returns:
            The max error estimate of each configuration over the m steps.
        """
        ng1, k = self.ng1, self.k
        err = np.zeros(len(idx))
        for step in range(start, start + self.m):
            s[:, -1] = self._closed(step, idx)
            c, ambiguous = self._config(s, idx)
            r = np.matmul(self.W1[idx, c], s[:, :, None])[:, :, 0]
            ok = ~ambiguous & (r[:, :ng1].min(axis=1) > GAP_MARGIN)
            e = np.abs(r[:, ng1 : ng1 + 4]).max(axis=1)
            if ok.all():
                s[:] = r[:, ng1 + 4 : ng1 + 4 + k]
            else:
                s[ok] = r[ok, ng1 + 4 : ng1 + 4 + k]
                bad = np.nonzero(~ok)[0]
                if self.locate_contacts:
                    bad = self._located(s, e, bad, idx)
                if bad.size:
                    s[bad], e[bad] = self._stagewise(s[bad], idx[bad])
            np.maximum(err, e, out=err)
            self.fallback_steps += len(idx)
        return err

    def run(self, keep_states: bool) -> list[SimResult]:
        B, N, k, m, K = self.B, self.N, self.k, self.m, self.K
        ng = self.ng
        every = np.arange(B)
        # rec[n] = the rest-of-block product of sample n: errors (4m) | state (k) | outputs
        rec = np.empty((K + 1, B, self.R - ng))
        st0 = self.e1 - ng
        st1 = st0 + k
        s = rec[0, :, st0:st1]
        for b, plant in enumerate(self.plants):
            s[b, :N] = plant.initial_state()
        s[:, N] = 1.0
        s[:, N + 1] = self._closed(0, every)
        rec[0, :, :st0] = 0.0
        rec[0, :, st1:] = self._outputs(s, every)
        f_table, inside, any_inside = self._switch_tables()
        if self.pending.any() and self._onsets(s, 0):
            f_table, inside, any_inside = self._switch_tables()
        # block map of each configuration's current contact configuration (where known)
        Wg = np.zeros((B, ng, k))
        Wr = np.zeros((B, self.R - ng, k))
        gaps = np.empty((B, ng, 1))
        known = np.zeros(B, dtype=bool)
        n_unknown = B
        for n in range(1, K + 1):
            s[:, N + 1] = f_table[n - 1]
            s3 = s[:, :, None]
            np.matmul(Wg, s3, out=gaps)
            if not n_unknown and not any_inside[n - 1] and gaps.min() > GAP_MARGIN:
                np.matmul(Wr, s3, out=rec[n, :, :, None])
                s = rec[n, :, st0:st1]
                self.block_samples += B
                if self.pending.any() and self._onsets(s, n):
                    f_table, inside, any_inside = self._switch_tables()
                continue
            ok = known & ~inside[n - 1] & (gaps[:, :, 0].min(axis=1) > GAP_MARGIN)
            good = np.nonzero(ok)[0]
            bad = np.nonzero(~ok)[0]
            rec[n, good] = np.matmul(Wr[good], s3[good])[:, :, 0]
            self.block_samples += len(good)
            sb = s[bad]
            errs = self._step_by_step(sb, bad, (n - 1) * m)
            rec[n, bad, :st0] = 0.0
            rec[n, bad, 0] = errs
            rec[n, bad, st0:st1] = sb
            rec[n, bad, st1:] = self._outputs(sb, bad)
            c, ambiguous = self._config(sb, bad)
            known[bad] = ~ambiguous
            n_unknown = B - int(known.sum())
            sure = bad[~ambiguous]
            Wg[sure] = self.W_gaps[sure, c[~ambiguous]]
            Wr[sure] = self.W_rest[sure, c[~ambiguous]]
            s = rec[n, :, st0:st1]
            if self.pending.any() and self._onsets(s, n):
                f_table, inside, any_inside = self._switch_tables()
        err = np.abs(rec[:, :, :st0]).max(axis=2)
        out = rec[:, :, st1:]
        states = rec[:, :, st0 : st0 + N] if keep_states else rec[:0, :, :N]
        return self._results(out, err, states)

    def _results(self, out: FloatArray, err: FloatArray, states: FloatArray) -> list[SimResult]:
        K, m = self.K, self.m
        res = []
        steps = np.arange(K + 1) * m
        for b, plant in enumerate(self.plants):
            p = plant.p
            t = np.arange(K + 1, dtype=np.float64) * np.float64(p.sample_period)  # as simulate()
            rel = self.release_steps[b]
            if rel is None or not self.psmeid[b]:
                released = np.zeros(K + 1, dtype=bool)
            else:
                released = steps >= rel
            if rel is not None and rel > K * m:
                rel = None
            res.append(
                SimResult(
                    params=p,
                    t=t,
                    **{name: out[:, b, i].copy() for i, name in enumerate(OUTPUT_NAMES)},
                    switch_released=released,
                    local_error=err[:, b].copy(),
                    states=states[:, b].copy(),
                    release_step=rel,
                )
            )
        return res
