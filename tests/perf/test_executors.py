"""Sweep executors: batched local runs and a real Dask cluster give the per-run results."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from psmeid_ros.analysis import executors
from psmeid_ros.analysis.sweep import RunSpec, evaluate_run, run_sweep
from psmeid_ros.cli import main
from psmeid_ros.errors import ParameterError, PsmeidError
from psmeid_ros.interfaces.messages import FLOAT_FIELDS
from psmeid_ros.params.physics import PlantParams

BASE = dataclasses.replace(PlantParams(), t_end=4e-3, peak_window=(0.0, 4e-3))
SERIES = ("t", *FLOAT_FIELDS)


def _specs() -> list[RunSpec]:
    r = dataclasses.replace
    specs = [
        RunSpec(r(BASE, damper=d, damper_mass_ratio=m))
        for d in ("none", "pmeid", "psmeid")
        for m in (0.005, 0.1)
    ]
    specs.append(RunSpec(r(BASE, x_d=0.15), check_stability=True))
    specs.append(RunSpec(BASE, wave_contact=False))  # slam-free motion
    return specs


def _assert_same(got, want):
    assert len(got) == len(want)
    for a, b in zip(got, want, strict=True):
        for name in SERIES:
            x, y = getattr(a, name), getattr(b, name)
            scale = max(float(np.max(np.abs(y))), 1e-30)
            assert np.max(np.abs(x - y)) <= 1e-10 * scale, name
        np.testing.assert_array_equal(a.switch_released, b.switch_released)
        assert a.release_time == b.release_time


@pytest.fixture(scope="module")
def reference():
    specs = _specs()
    return specs, [evaluate_run(s) for s in specs]


def test_batched_specs_equal_evaluate_run(reference):
    specs, want = reference
    _assert_same(executors.evaluate_specs(specs), want)


def test_local_process_pool_equals_evaluate_run(reference):
    specs, want = reference
    # chunk_size 3: three tasks on two processes
    _assert_same(executors.LocalRunner(2, chunk_size=3, progress=False)(specs), want)
    _assert_same(executors.LocalRunner(1, progress=False)(specs), want)


@pytest.mark.parametrize("processes", [False, True])
def test_dask_local_cluster_equals_local_run(reference, processes, tmp_path):
    distributed = pytest.importorskip("distributed")
    specs, want = reference
    with distributed.LocalCluster(
        n_workers=2 if processes else 1,
        threads_per_worker=1,
        processes=processes,
        dashboard_address=None,
        protocol="tcp://",  # a real tcp://host:port address, as --scheduler takes
        host="127.0.0.1",
    ) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        runner = executors.make_runner(cluster.scheduler_address, chunk_size=3, progress=False)
        assert isinstance(runner, executors.DaskRunner)
        _assert_same(runner(specs), want)
        # a whole sweep through the cluster equals the local sweep
        local = run_sweep(BASE, "damper_mass_ratio", [0.01, 0.2], workers=1, progress=False)
        remote = run_sweep(BASE, "damper_mass_ratio", [0.01, 0.2], runner=runner)
        for a, b in zip(remote.rows, local.rows, strict=True):
            assert a.keys() == b.keys()
            for key, value in b.items():
                if isinstance(value, float):
                    assert a[key] == pytest.approx(value, rel=1e-9, abs=1e-15), key
                else:
                    assert a[key] == value, key
        # and the command line: psmeid sweep --scheduler tcp://... writes the local CSV
        common = ["sweep", "--param", "x_d", "--values", "0.1", "0.4", "--no-plot", "--no-progress"]
        assert main([*common, "--out", str(tmp_path / "local"), "--workers", "1"]) == 0
        addr = cluster.scheduler_address
        assert main([*common, "--out", str(tmp_path / "dask"), "--scheduler", addr]) == 0
        local = (tmp_path / "local" / "x_d.csv").read_text().splitlines()
        remote = (tmp_path / "dask" / "x_d.csv").read_text().splitlines()
        assert len(remote) == len(local) == 5 and remote[0] == local[0]
        for a_line, b_line in zip(remote[1:], local[1:], strict=True):
            for a_cell, b_cell in zip(a_line.split(","), b_line.split(","), strict=True):
                try:
                    assert float(a_cell) == pytest.approx(float(b_cell), rel=1e-8)
                except ValueError:
                    assert a_cell == b_cell


def test_sweep_command_rejects_a_bad_scheduler(tmp_path, capsys):
    for bad, needle in (
        (["--scheduler", "localhost:8786"], "parameter '--scheduler' = 'localhost:8786'"),
        (["--scheduler", "tcp://127.0.0.1:8786", "--workers", "2"], "parameter '--workers'"),
    ):
        out = tmp_path / "o"
        rc = main(["sweep", "--param", "x_d", "--values", "0.1", "--out", str(out), *bad])
        err = capsys.readouterr().err.strip().splitlines()
        assert rc == 2 and len(err) == 1 and err[0].startswith("psmeid: error: "), err
        assert needle in err[0]


def test_task_failure_reaches_the_caller():
    # an unstable step: the stability check inside a task raises PsmeidError here
    bad = RunSpec(dataclasses.replace(BASE, dt=8e-6, sample_rate=125e3), check_stability=True)
    with pytest.raises(PsmeidError, match="dt"):
        executors.evaluate_specs([bad])
    with pytest.raises(PsmeidError, match="dt"):
        executors.LocalRunner(2, chunk_size=1, progress=False)([RunSpec(BASE), bad])


def test_scheduler_address_and_options_are_checked():
    assert executors.check_scheduler_address("tcp://10.0.0.5:8786") == "tcp://10.0.0.5:8786"
    for bad in ("10.0.0.5:8786", "tcp://host", "tcp://host:0", "http://h:1", "tcp://:8786"):
        with pytest.raises(ParameterError, match="--scheduler"):
            executors.check_scheduler_address(bad)
    with pytest.raises(ParameterError, match="--workers"):
        executors.make_runner("tcp://127.0.0.1:8786", workers=2)
    with pytest.raises(ParameterError, match="--workers"):
        executors.make_runner(None, workers=0)
    assert isinstance(executors.make_runner(None), executors.LocalRunner)


def test_unreachable_scheduler_is_one_clear_error():
    # nothing listens on port 9 (discard) of localhost in the test sandbox
    runner = executors.DaskRunner("tcp://127.0.0.1:9", timeout=1.0, progress=False)
    expected = r"cannot reach the Dask scheduler at tcp://127\.0\.0\.1:9 "
    with pytest.raises(PsmeidError, match=expected):
        runner([RunSpec(BASE)])


def test_batched_stability_limits_equal_stability_limit():
    from psmeid_ros.model.plant import stability_limit

    r = dataclasses.replace
    params = [
        r(BASE, damper=d, damper_mass_ratio=m)
        for d in ("none", "pmeid", "psmeid")
        for m in (0.005, 0.2)
    ]
    params += [r(BASE, zeta=0.05, c_cd=300.0), r(BASE, F_w="measured"), r(BASE, n_modes=3)]
    got = executors.stability_limits(params)
    assert got == [stability_limit(p) for p in params]
    assert len(set(got)) > 2 and executors.stability_limits([]) == []
