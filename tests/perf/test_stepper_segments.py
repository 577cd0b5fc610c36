"""The stepper's segment path (maps over many samples) and its batch interface.

Correctness only: no timing (speed is measured by benchmarks/). The segment path must give
the per-step result to rounding, and the same numbers, bit for bit, however the samples
are asked for (one at a time, in batches of any size) and whether the release was known
from the start or set while samples were already integrated ahead. Every test runs with
both implementations of the segment path (the ``kernel`` fixture passes "c" and "numpy"
to every Stepper), and the two agree with each other to rounding.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest

from psmeid_ros.interfaces.messages import OUTPUT_NAMES
from psmeid_ros.model.plant import Plant
from psmeid_ros.model.segments import SEGMENT_SAMPLES
from psmeid_ros.model.simulate import simulate
from psmeid_ros.model.stepper import Stepper
from psmeid_ros.params.physics import PlantParams


@pytest.fixture(params=["c", "numpy"])
def kernel(request):
    """The segment path's implementation, passed to every Stepper of the test (and to
    simulate)."""
    return request.param


# 20 ms: contact, release, separation, then free flight long enough for whole segments
P = dataclasses.replace(PlantParams(), t_end=0.02)


def _singles(st: Stepper, n: int):
    outs = np.empty((n, 7))
    rel = np.empty(n, dtype=bool)
    err = np.empty(n)
    for i in range(n):
        o = st.advance_sample()
        outs[i] = [getattr(o, f) for f in OUTPUT_NAMES]
        rel[i], err[i] = o.switch_released, o.local_error
    return outs, rel, err


def _batches(st: Stepper, n: int, size: int):
    parts = []
    done = 0
    while done < n:
        c = min(size, n - done)
        parts.append(st.advance_batch(c))
        done += c
    return tuple(np.concatenate([p[i] for p in parts]) for i in range(4))


@functools.cache
def _plain_run(damper: str, kernel: str):
    """The plain stage-by-stage run of ``damper`` (no segment path: the same for every
    kernel, so one run serves both kernels' tests)."""
    p = dataclasses.replace(P, damper=damper, locate_contacts=False)
    rs = p.release_step if damper == "psmeid" else None
    plain = Stepper(Plant(p), fast=False, release_step=rs, kernel=kernel)
    assert plain.segment_samples == 0 and plain.kernel == "numpy"  # kernel-independent
    return _singles(plain, p.n_samples)


@pytest.mark.parametrize("damper", ["none", "psmeid"])
def test_segments_equal_plain_dp5_to_rounding(damper, kernel):
    p = dataclasses.replace(P, damper=damper, locate_contacts=False)
    plant = Plant(p)
    rs = p.release_step if damper == "psmeid" else None
    seg = Stepper(plant, release_step=rs, kernel=kernel)
    a, ra, ea = _singles(seg, p.n_samples)
    b, rb, eb = _plain_run(damper, "numpy")
    scale = np.max(np.abs(b), axis=0)
    assert np.all(np.max(np.abs(a - b), axis=0) <= 1e-9 * scale)
    assert np.array_equal(ra, rb)
    np.testing.assert_allclose(ea, eb, rtol=1e-6, atol=1e-6 * float(eb.max()))
    # the segment path carried most of the run (else this proves nothing)
    assert seg.segment_done > 0.5 * p.n_samples


@functools.cache
def _single_samples_and_offline(kernel: str):
    """One sample at a time and simulate() of P with ``kernel``: the references of every
    batch size (read only)."""
    stepper = Stepper(Plant(P), release_step=P.release_step, locate_contacts=True, kernel=kernel)
    return _singles(stepper, P.n_samples), simulate(P, release_step=P.release_step, kernel=kernel)


@pytest.mark.parametrize("size", [1, 7, 10, 50, 100, 333])
def test_batches_of_any_size_are_bit_identical_to_single_samples(size, kernel):
    plant = Plant(P)
    n = P.n_samples
    (a, ra, ea), sim = _single_samples_and_offline(kernel)
    st = Stepper(plant, release_step=P.release_step, locate_contacts=True, kernel=kernel)
    b, rb, eb, sb = _batches(st, n, size)
    assert np.array_equal(a, b) and np.array_equal(ra, rb) and np.array_equal(ea, eb)
    assert st.segment_done > 0.5 * n
    # and simulate() (the offline run) gives the same numbers
    for i, name in enumerate(OUTPUT_NAMES):
        assert np.array_equal(getattr(sim, name)[1:], b[:, i]), name
    assert np.array_equal(sim.states[1:], sb)
    assert np.array_equal(sim.switch_released[1:], rb)


@pytest.mark.parametrize("ahead", [1, 5, SEGMENT_SAMPLES - 1])
def test_release_set_while_integrated_ahead_equals_release_known_from_start(ahead, kernel):
    # the plant node learns the release while samples are already integrated ahead: the
    # samples after the release instant are redone, and the run equals the offline one
    plant = Plant(P)
    m = P.steps_per_sample
    r = 600  # release leaving sample 600, in free flight
    ref = _batches(
        Stepper(plant, release_step=r * m, locate_contacts=True, kernel=kernel), 900, 900
    )
    st = Stepper(plant, locate_contacts=True, kernel=kernel)
    parts = [st.advance_batch(r - ahead)]
    assert st._len > st._pos  # samples really were integrated ahead
    st.release_step = r * m
    parts.append(st.advance_batch(900 - (r - ahead)))
    for i in range(4):
        assert np.array_equal(np.concatenate([p[i] for p in parts]), ref[i])
    assert parts[1][1][ahead - 1] and not parts[0][1][-1]  # the flag flips at sample r


@pytest.mark.parametrize("damper", ["none", "psmeid"])
def test_c_sample_map_equals_numpy_segments_to_rounding(damper):
    p = dataclasses.replace(P, damper=damper)
    plant = Plant(p)
    rs = p.release_step if damper == "psmeid" else None
    c = Stepper(plant, release_step=rs, locate_contacts=True, kernel="c")
    npy = Stepper(plant, release_step=rs, locate_contacts=True, kernel="numpy")
    assert (c.kernel, npy.kernel) == ("c", "numpy")
    a = _batches(c, p.n_samples, 10)
    b = _batches(npy, p.n_samples, 10)
    scale = np.max(np.abs(b[0]), axis=0)
    # rounding only: 2,000 samples of contacts apart by about 1e-12 of each signal's peak
    # (a k_cw * (1 + 1e-9) change moves a_tip by 1e-9 of its peak)
    assert np.all(np.max(np.abs(a[0] - b[0]), axis=0) <= 1e-10 * scale)
    assert np.array_equal(a[1], b[1])  # the same switch flags
    assert c.segment_done == npy.segment_done > 0.9 * p.n_samples  # the same certificates
    # the steps across contact changes went through contact.c, with the same decisions
    assert c._fb is not None and npy._fb is None
    assert c.located_steps == npy.located_steps > 0
    assert (c.fallback_steps, c.plain_steps) == (npy.fallback_steps, npy.plain_steps)


@pytest.mark.parametrize("damper", ["none", "pmeid", "psmeid"])
def test_c_located_step_equals_python_located_step(damper, monkeypatch):
    # every step the numpy path locates, taken again by contact.c from the same state
    import psmeid_ros.model.stepper as stepper_mod
    from psmeid_ros.model.events import ROUNDING
    from psmeid_ros.model.maps import GAP_MARGIN

    seen = []
    real = stepper_mod.located_step

    def recording(y, *args):
        done = real(y.copy(), *args)
        seen.append((y.copy(), done))
        return done

    monkeypatch.setattr(stepper_mod, "located_step", recording)
    p = dataclasses.replace(P, damper=damper)
    plant = Plant(p)
    rs = p.release_step if damper == "psmeid" else None
    npy = Stepper(plant, release_step=rs, locate_contacts=True, kernel="numpy")
    npy.advance_batch(p.n_samples)
    assert len(seen) == npy.located_steps > 0
    fb = Stepper(plant, release_step=rs, locate_contacts=True, kernel="c")._fallback_kernel()
    assert fb is not None
    for y0, done in seen:
        assert done is not None
        fb.y[:] = y0
        closed = int(y0[-1] == 1.0)
        n, err, located = fb.run(1, closed, True, GAP_MARGIN, ROUNDING)
        assert (n, located) == (1, 1)  # the single map refused it in C too, and C located it
        y_py, err_py = done
        scale = np.abs(y_py) + np.abs(y0)
        assert np.all(np.abs(fb.y - y_py) <= 1e-12 * scale + 1e-300)
        assert err == pytest.approx(err_py, rel=1e-9, abs=1e-22)


def test_unknown_kernel_is_refused_with_its_name():
    from psmeid_ros.errors import ParameterError

    with pytest.raises(ParameterError, match="kernel"):
        Stepper(Plant(P), kernel="fortran")


def test_advance_outputs_gives_advance_batchs_numbers(kernel):
    # the plant node's path: the same outputs and errors, whatever the batch sizes
    plant = Plant(P)
    a = Stepper(plant, release_step=P.release_step, locate_contacts=True, kernel=kernel)
    b = Stepper(plant, release_step=P.release_step, locate_contacts=True, kernel=kernel)
    for size in (1, 7, 20, 100, 333, 1):
        outs, _, err, _ = a.advance_batch(size)
        outs2, err2 = b.advance_outputs(size)
        assert np.array_equal(outs, outs2) and np.array_equal(err, err2)
    assert a.sample_index == b.sample_index and a.located_steps == b.located_steps > 0
