"""Publish-rate independence, the sensor chain, gravity and the Rayleigh forms.

- Band-limited ratios (500 Hz, 1 kHz, 2 kHz) and the shock-velocity ratio of
  ``params/converged.yaml`` from ``psmeid simulate``'s path (summarize) agree within 0.005
  at sample rates 10 kHz, 100 kHz and 1 MHz: they are computed on the step history.
- Bags of published samples (written here with the project's writer and read back by its
  reader, as ``psmeid compare`` reads a recorded run): the band-limited ratio agrees with
  the step history's within 0.005 where the samples represent the model, and is refused
  with one line naming the Nyquist frequency and the highest mode where they do not.
- The sensor chain's filter is the analog Butterworth (against scipy), and in the plant it
  filters what is published (against scipy's digital Butterworth on the unfiltered 1 MHz
  history).
- a_tip(0+) with the weight as a point force at L/2 heads to 0 (all modes: 0), distributed
  it is -g at every point but the pin.
"""

from __future__ import annotations

import dataclasses
import functools
import json
from pathlib import Path

import numpy as np
import pytest
from scipy import signal

from psmeid_ros.analysis.compare import compare_runs
from psmeid_ros.analysis.peaks import band_rate_refusal
from psmeid_ros.analysis.summary import summarize
from psmeid_ros.bag import BagWriter, make_qos, read_run
from psmeid_ros.interfaces.messages import FLOAT_FIELDS
from psmeid_ros.model.beam import modal_reduction
from psmeid_ros.model.plant import Plant, butterworth_chain
from psmeid_ros.model.simulate import SimResult, simulate
from psmeid_ros.params.physics import PlantParams
from psmeid_ros.params.run_config import load_plant_params
from tests.bag.conftest import PS, cdr, plant_sample

REPO = Path(__file__).resolve().parents[2]
CONVERGED = REPO / "params" / "converged.yaml"
PAPER = REPO / "params" / "paper.yaml"
SAMPLE = "/psmeid/plant/sample"
BANDS = (500.0, 1000.0, 2000.0)
RATES = (10_000.0, 100_000.0, 1_000_000.0)


def converged(**changes: object) -> PlantParams:
    return dataclasses.replace(load_plant_params(CONVERGED), **changes)


@functools.cache
def _simulated(p: PlantParams) -> SimResult:
    """simulate(p), once per parameter set for the whole module (read only: the rate tests
    share the same runs)."""
    return simulate(p)


def _ratios(p: PlantParams) -> dict[str, float]:
    runs = {d: _simulated(dataclasses.replace(p, damper=d)) for d in ("none", "psmeid")}
    out = {}
    for bw in BANDS:
        s = summarize(dataclasses.replace(p, acc_bandwidth_hz=bw), runs)
        assert s["band_refused"] is None
        out[f"band {bw:g}"] = s["runs"]["psmeid"]["acc_ratio_band"]
    r = s["runs"]
    out["shock v"] = r["psmeid"]["shock_max_tip_vel_m_s"] / r["none"]["shock_max_tip_vel_m_s"]
    return out


def test_simulate_is_independent_of_the_sample_rate() -> None:
    got = {rate: _ratios(converged(sample_rate=rate)) for rate in RATES}
    ref = got[1_000_000.0]
    for rate, ratios in got.items():
        for key, value in ratios.items():
            assert value == pytest.approx(ref[key], abs=0.005), (rate, key)
    # the converged numbers (docs/physics.md; the full FEM: 0.548 / 0.868 / 1.055)
    assert ref["band 500"] == pytest.approx(0.548, abs=0.002)
    assert ref["band 1000"] == pytest.approx(0.868, abs=0.002)
    assert ref["band 2000"] == pytest.approx(1.055, abs=0.002)
    # the samples themselves alias at 10 kHz: a band ratio from them is far off (0.70)
    p = converged(sample_rate=10_000.0)
    runs = {
        d: dataclasses.replace(
            _simulated(dataclasses.replace(p, damper=d)), step_t=None, step_tip_acceleration=None
        )
        for d in ("none", "psmeid")
    }
    s = summarize(p, runs)
    assert s["runs"]["psmeid"]["acc_ratio_band"] is None
    assert "Nyquist frequency 5000 Hz" in s["band_refused"]


def _write_bag(path: Path, res: SimResult) -> Path:
    p = res.params
    custom = {"psmeid.params": json.dumps(p.as_mapping())}
    with BagWriter(path, custom_data=custom) as w:
        w.add_topic(SAMPLE, PS, offered_qos_profiles=[make_qos(reliable=True, depth=4096)])
        n = res.t.size
        for k in range(n):
            msg = plant_sample(k, period_ns=p.sample_period_ns, state=1 if k == n - 1 else 0)
            for name in FLOAT_FIELDS:
                setattr(msg, name, float(getattr(res, name)[k]))
            msg.switch_released = bool(res.switch_released[k])
            w.write(SAMPLE, cdr(msg), k * p.sample_period_ns)
    return path


@pytest.mark.parametrize("rate", RATES, ids=["10k", "100k", "1M"])
def test_bags_of_published_samples_agree_or_refuse(tmp_path: Path, rate: float) -> None:
    p = converged(sample_rate=rate)
    res = {d: _simulated(dataclasses.replace(p, damper=d)) for d in ("none", "psmeid")}
    bags = {d: read_run(_write_bag(tmp_path / d, r)) for d, r in res.items()}
    table = compare_runs(bags, baseline="none")
    steps = compare_runs(res, baseline="none")
    assert steps["band_refused"] is None
    want = steps["runs"]["psmeid"]["acc_ratio_band"]
    highest = float(modal_reduction(p.EI, p.rho * p.area, p.L, 48, 20).frequencies_hz[-1])
    if rate == 10_000.0:
        # 5 kHz Nyquist below the 14.1 kHz mode: refused, with the numbers named
        note = table["band_refused"]
        assert note == band_rate_refusal(rate, highest, 8, 10_000.0)
        assert "Nyquist frequency 5000 Hz" in note and f"{highest:.6g} Hz" in note
        assert "\n" not in note
        assert table["runs"]["psmeid"]["acc_ratio_band"] is None
    else:
        assert table["band_refused"] is None
        assert table["runs"]["psmeid"]["acc_ratio_band"] == pytest.approx(want, abs=0.005)


@pytest.mark.parametrize("order", range(1, 9))
def test_chain_is_the_analog_butterworth(order: int) -> None:
    A, B, C = butterworth_chain(order, 4000.0)
    w = 2 * np.pi * np.geomspace(10.0, 1e5, 30)
    ours = np.array([C @ np.linalg.solve(1j * wi * np.eye(order) - A, B) for wi in w])
    b, a = signal.butter(order, 2 * np.pi * 4000.0, analog=True)
    _, ref = signal.freqs(b, a, w)
    np.testing.assert_allclose(ours, ref, rtol=1e-9, atol=1e-12)


def test_chain_filters_what_is_published() -> None:
    p = converged(sample_rate=1e6, damper="psmeid")
    raw = simulate(dataclasses.replace(p, sensor_filter_order=0))
    chained = _simulated(p)  # converged.yaml: 8 poles at 10 kHz
    assert (p.sensor_filter_order, p.sensor_filter_hz) == (8, 10_000.0)
    sos = signal.butter(8, 10_000.0, fs=1e6, output="sos")
    for name in ("tip_acceleration", "wave_force"):
        x = getattr(raw, name)
        ref = signal.sosfilt(sos, x, zi=signal.sosfilt_zi(sos) * x[0])[0]
        got = getattr(chained, name)
        # bilinear against the exact analog filter: 1e-3 of the peak at 1 MHz
        assert np.max(np.abs(got - ref)) < 1e-3 * np.max(np.abs(ref)), name
        assert np.max(np.abs(got - x)) > 0.05 * np.max(np.abs(x)), name  # it does filter
    # the displacement and velocity are not sensed through the chain
    np.testing.assert_allclose(chained.tip_velocity, raw.tip_velocity, rtol=0, atol=1e-12)
    # the fast path is the plain stage-by-stage DP5 with the chain's states too
    q = dataclasses.replace(p, sample_rate=1e5, t_end=0.002)
    fast, plain = simulate(q), simulate(q, fast=False)
    np.testing.assert_allclose(fast.tip_acceleration, plain.tip_acceleration, atol=1e-8)
    np.testing.assert_allclose(fast.wave_force, plain.wave_force, atol=1e-9)


def test_paper_yaml_has_no_chain() -> None:
    p = load_plant_params(PAPER)
    assert p.sensor_filter_order == 0
    assert Plant(p).idx.size == 2 * p.n_modes + 6


def _a0(p: PlantParams, xs: tuple[float, ...]) -> list[float]:
    plant = Plant(dataclasses.replace(p, damper="none"))
    n = p.n_modes
    ds = plant.rhs(plant.initial_state(), True)
    return [float(plant.modes.shape_at(x) @ ds[n : 2 * n]) for x in xs]


def test_initial_acceleration_point_and_distributed_weight() -> None:
    base = converged(sensor_filter_order=0)
    # point force at L/2 (Eq. 7): the modal sum at the tip heads to the continuum's 0 slowly
    assert _a0(dataclasses.replace(base, n_modes=5), (0.6,))[0] == pytest.approx(-18.12, abs=0.01)
    assert _a0(base, (0.6,))[0] == pytest.approx(-7.58, abs=0.01)
    every = dataclasses.replace(base, n_modes=97)  # all 97 DOFs of 48 elements
    assert abs(_a0(every, (0.6,))[0]) < 1e-6
    # distributed: every point but the pin starts at -g (all modes: exact)
    dist = dataclasses.replace(every, gravity="distributed")
    assert _a0(dist, (0.15, 0.3, 0.45, 0.6)) == pytest.approx([-base.g] * 4, rel=1e-6)
    # the converged model's 20 modes are near it at the tip
    tip20 = _a0(dataclasses.replace(base, gravity="distributed"), (0.6,))[0]
    assert tip20 == pytest.approx(-base.g, abs=0.3)
    # and the stepper's first published sample says the same
    out = simulate(dataclasses.replace(dist, n_modes=20, t_end=1e-5, damper="none"))
    assert out.tip_acceleration[0] == pytest.approx(tip20, rel=1e-12)


def test_rayleigh_forms_differ_only_on_the_rigid_rotation() -> None:
    p = converged(rayleigh_alpha=13.763, rayleigh_beta=8.517e-6)
    el = Plant(p).modal_c
    st = Plant(dataclasses.replace(p, rayleigh_form="standard")).modal_c
    assert el[0] == 0.0 and st[0] == pytest.approx(13.763)
    np.testing.assert_array_equal(el[1:], st[1:])
    w = Plant(p).omega[1:]
    np.testing.assert_allclose(el[1:], 13.763 + 8.517e-6 * w**2, rtol=1e-12)


@pytest.mark.parametrize("batched", [False, True], ids=["per-run", "batched"])
def test_sweeps_and_convergence_are_independent_of_the_sample_rate(batched: bool) -> None:
    from psmeid_ros.analysis.convergence import run_point
    from psmeid_ros.analysis.executors import evaluate_specs
    from psmeid_ros.analysis.sweep import run_sweep

    got = {}
    for rate in (10_000.0, 100_000.0):
        base = converged(sample_rate=rate)
        runner = evaluate_specs if batched else None
        sweep = run_sweep(base, "damper_mass_ratio", [0.005, 0.05], ("psmeid",), runner=runner)
        got[rate] = list(sweep.column("acc_ratio_band", "psmeid"))
        if not batched:
            point = run_point("modes", base)
            got[rate].append(point.runs["psmeid"]["acc_ratio_band"])
    assert got[10_000.0] == pytest.approx(got[100_000.0], abs=0.005)
    assert got[100_000.0][0] == pytest.approx(0.868, abs=0.002)
