"""How the runs of a sweep are executed: batched, on local processes or on a Dask cluster.

Every executor here is a *runner* of :mod:`psmeid_ros.analysis.sweep`, a callable
``runner(specs) -> list[RunSeries]`` that returns the same series as
:func:`~psmeid_ros.analysis.sweep.evaluate_run` applied to each spec (to rounding: the
batched integrator :func:`~psmeid_ros.model.batch.simulate_batch` reproduces
:func:`~psmeid_ros.model.simulate.simulate`; tests check it). Runs are cut into chunks of
up to ``chunk_size`` specs; a chunk is one task, integrated by one batched call.

- :func:`evaluate_specs`: one chunk, in this process (the unit of work of the others).
- :class:`LocalRunner` (default): chunks over a local process pool (one process per core).
- :class:`DaskRunner`: chunks as tasks of a Dask distributed cluster
  (``--scheduler tcp://host:port``); the workers need this package installed.

:func:`make_runner` picks one from the command-line options.
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import math
import os
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np

from psmeid_ros.analysis.sweep import RunSeries, RunsLostError, RunSpec
from psmeid_ros.errors import ParameterError, PsmeidError
from psmeid_ros.model.batch import DEFAULT_CHUNK, simulate_batch
from psmeid_ros.model.beam import BeamModes, modal_reduction
from psmeid_ros.model.plant import Plant
from psmeid_ros.model.simulate import slam_free_params
from psmeid_ros.params.physics import PlantParams

__all__ = [
    "DaskRunner",
    "LocalRunner",
    "RunsLostError",
    "check_scheduler_address",
    "evaluate_specs",
    "make_runner",
    "stability_limits",
]

#: Seconds to wait for a Dask scheduler before giving up.
DEFAULT_CONNECT_TIMEOUT = 10.0
#: Longest a sweep waits on a scheduler without a single worker, s.
NO_WORKER_TIMEOUT = 30.0
#: Step of the waits on a task, s (between them: is the scheduler there, has it workers).
POLL_S = 1.0


def evaluate_specs(specs: Sequence[RunSpec]) -> list[RunSeries]:
    """Batched ``[evaluate_run(s) for s in specs]`` in this process.

    Raises:
        PsmeidError: a spec asked for the stability check and its step is beyond the DP5
            bound (a plain PsmeidError with the ParameterError's message, like
            :func:`~psmeid_ros.analysis.sweep.evaluate_run`, so it crosses processes).
    """
    checked = [spec.params for spec in specs if spec.check_stability]
    for p, h_max in zip(checked, stability_limits(checked), strict=True):
        try:
            p.validate(check_stability=False)
            if p.dt > h_max:
                p.validate(check_stability=True)  # raises the usual ParameterError
        except PsmeidError as exc:
            raise PsmeidError(str(exc)) from None
    params = []
    for spec in specs:
        p = spec.params
        # the slam-free motion: the one rule of slam_free() (no damper, noise-free)
        params.append(p if spec.wave_contact else slam_free_params(p))
    flags = [spec.wave_contact for spec in specs]
    results = simulate_batch(params, wave_contact=flags, keep_states=False)
    return [RunSeries.from_result(r) for r in results]


def stability_limits(params_list: Sequence[PlantParams]) -> list[float]:
    """:func:`~psmeid_ros.model.plant.stability_limit` of many parameter sets at once.

    The same computation (every contact configuration's eigenvalues, the DP5 stability
    radius along each eigenvalue's direction, tiny rigid-body eigenvalues skipped), with one
    stacked eigenvalue call and one radius bisection for all of them; one by one, a sweep's
    per-point stability checks take two thirds of its time. Tests check equality with
    ``stability_limit``.
    """
    from psmeid_ros.model.plant import _radii

    if not params_list:
        return []
    mats, owner = [], []
    modes: dict[tuple[float, float, float, int, int], BeamModes] = {}
    for i, params in enumerate(params_list):
        probe = params if not isinstance(params.F_w, str) else dataclasses.replace(params, F_w=None)
        key = (probe.EI, probe.rho * probe.area, probe.L, probe.n_elements, probe.n_modes)
        if key not in modes:
            modes[key] = modal_reduction(*key)
        plant = Plant(probe, modes[key])
        for wave, damper in plant.configurations():
            mats.append(plant.affine(wave, damper, switch_closed=False)[0])
            owner.append(i)
    out = [math.inf] * len(params_list)
    by_size: dict[int, list[int]] = {}
    for j, mat in enumerate(mats):
        by_size.setdefault(mat.shape[0], []).append(j)
    for rows in by_size.values():
        lams = np.linalg.eigvals(np.stack([mats[j] for j in rows]))  # (configurations, size)
        mags = np.abs(lams)
        keep = mags > 1e-6 * mags.max(axis=1, keepdims=True)
        radii = np.full(lams.shape, np.inf)
        # one radius per distinct direction (_radii treats every direction on its own;
        # configurations the swept key does not enter repeat their eigenvalues exactly)
        angles, where = np.unique(np.angle(lams[keep]), return_inverse=True)
        radii[keep] = _radii(angles)[where] / mags[keep]
        for j, h in zip(rows, radii.min(axis=1).tolist(), strict=True):
            out[owner[j]] = min(out[owner[j]], h)
    return out


def _chunks(n: int, chunk_size: int, parts: int) -> list[range]:
    """Contiguous index ranges: at least ``parts`` of them when possible, each <= chunk_size."""
    count = max(math.ceil(n / chunk_size), min(parts, n), 1)
    size = math.ceil(n / count) if n else 0
    return [range(i, min(i + size, n)) for i in range(0, n, size)] if n else []


def _progress(total: int, progress: bool | None, desc: str) -> Any:
    from tqdm import tqdm

    wanted = sys.stderr.isatty() if progress is None else progress
    return tqdm(total=total, desc=desc, unit="run", delay=1.0, disable=not wanted)


class LocalRunner:
    """Chunks of runs on a local process pool (the default runner).

    Args:
        workers: processes; None = one per core (``os.cpu_count()``); 1 = in this process.
        chunk_size: runs per task (one batched integration).
        progress: tqdm bar on stderr; None = only on a terminal (shown after 1 s).
    """

    def __init__(
        self,
        workers: int | None = None,
        *,
        chunk_size: int = DEFAULT_CHUNK,
        progress: bool | None = None,
    ) -> None:
        if workers is not None and workers < 1:
            raise ParameterError("--workers", workers, "an integer >= 1", "command line")
        self.workers = workers or os.cpu_count() or 1
        self.chunk_size = chunk_size
        self.progress = progress

    def __call__(self, specs: Sequence[RunSpec]) -> list[RunSeries]:
        specs = list(specs)
        chunks = _chunks(len(specs), self.chunk_size, self.workers)
        out: list[RunSeries] = []
        with _progress(len(specs), self.progress, "runs") as bar:
            if self.workers == 1 or len(chunks) <= 1:
                for rng in chunks:
                    out.extend(evaluate_specs(specs[rng.start : rng.stop]))
                    bar.update(len(rng))
                return out
            workers = min(self.workers, len(chunks))
            with concurrent.futures.ProcessPoolExecutor(max_workers=workers) as pool:
                futures = [
                    pool.submit(evaluate_specs, specs[rng.start : rng.stop]) for rng in chunks
                ]
                for fut in concurrent.futures.as_completed(futures):
                    fut.result()  # raise the first failure early
                    bar.update(len(chunks[futures.index(fut)]))
                for fut in futures:
                    out.extend(fut.result())
        return out


def check_scheduler_address(address: str) -> str:
    """Validate a Dask scheduler address ``tcp://host:port`` (or ``tls://``, ``ws://``...).

    Raises:
        ParameterError: naming ``--scheduler``, the value and the expected form.
    """
    scheme, sep, rest = address.partition("://")
    host, colon, port = rest.rpartition(":")
    if scheme == "inproc":
        raise ParameterError(
            "--scheduler",
            address,
            "a scheduler another process can reach, tcp://host:port (an inproc:// scheduler "
            "lives inside the process that started it)",
            "command line",
        )
    ok = bool(sep) and scheme in ("tcp", "tls", "ucx", "ws", "wss")
    if ok:
        ok = bool(colon) and bool(host) and port.isdigit() and 0 < int(port) < 65536
    if not ok:
        raise ParameterError(
            "--scheduler", address, "a Dask scheduler address tcp://host:port", "command line"
        )
    return address


class DaskRunner:
    """Chunks of runs as tasks on a Dask distributed cluster.

    Args:
        scheduler: the scheduler's address, e.g. ``tcp://10.0.0.5:8786`` (start one with
            ``dask scheduler`` and workers with ``dask worker tcp://...``; every worker
            needs this package, the same version, installed).
        chunk_size: runs per task.
        timeout: seconds to wait for the scheduler.
        progress: tqdm bar on stderr; None = only on a terminal.

    The client connects per call and closes afterwards; results come back in the order
    of the specs.
    """

    def __init__(
        self,
        scheduler: str,
        *,
        chunk_size: int = DEFAULT_CHUNK,
        timeout: float = DEFAULT_CONNECT_TIMEOUT,
        progress: bool | None = None,
    ) -> None:
        self.scheduler = check_scheduler_address(scheduler)
        self.chunk_size = chunk_size
        self.timeout = timeout
        self.progress = progress

    def _connect(self) -> Any:
        import socket

        from distributed import Client

        host, _, port = self.scheduler.partition("://")[2].rpartition(":")
        try:  # first a plain connection: a Client that fails to start leaves a thread behind
            socket.create_connection((host.strip("[]"), int(port)), timeout=self.timeout).close()
        except OSError as exc:
            raise PsmeidError(
                f"cannot reach the Dask scheduler at {self.scheduler} within "
                f"{self.timeout:g} s ({exc.strerror or type(exc).__name__})"
            ) from None
        try:
            return Client(  # type: ignore[no-untyped-call]
                self.scheduler, timeout=self.timeout, set_as_default=False
            )
        except (OSError, TimeoutError) as exc:
            raise PsmeidError(
                f"cannot reach the Dask scheduler at {self.scheduler} within "
                f"{self.timeout:g} s ({type(exc).__name__}: {exc})"
            ) from None

    def __call__(self, specs: Sequence[RunSpec]) -> list[RunSeries]:
        """Every run's series, in the order of ``specs``.

        Raises:
            RunsLostError: the scheduler went away, or had no worker for
                :data:`NO_WORKER_TIMEOUT` s, before every task came back (the series
                already back are in it).
            PsmeidError: a task failed (its own error).
        """
        specs = list(specs)
        if not specs:
            return []
        done: dict[int, RunSeries] = {}
        with self._connect() as client:
            n_workers = max(1, len(client.scheduler_info().get("workers", {})))
            chunks = _chunks(len(specs), self.chunk_size, n_workers)
            futures = [
                client.submit(evaluate_specs, specs[rng.start : rng.stop], pure=False)
                for rng in chunks
            ]
            with _progress(len(specs), self.progress, "runs") as bar:
                for fut, rng in zip(futures, chunks, strict=True):
                    part = self._result(client, fut, done, len(specs))
                    done.update(zip(rng, part, strict=True))
                    bar.update(len(rng))
        return [done[i] for i in range(len(specs))]

    def _result(
        self, client: Any, fut: Any, done: dict[int, RunSeries], total: int
    ) -> list[RunSeries]:
        """One task's series, waiting in bounded steps: a scheduler that is gone, or that
        has had no worker for :data:`NO_WORKER_TIMEOUT` s, raises :class:`RunsLostError`."""
        import time

        idle_since: float | None = None
        while True:
            try:
                return list(fut.result(timeout=POLL_S))
            except PsmeidError:
                raise  # the task's own failure (e.g. a step beyond the DP5 bound)
            except TimeoutError:
                pass
            except Exception as exc:  # FutureCancelledError, CommClosedError, OSError ...
                raise RunsLostError(
                    f"lost the Dask scheduler at {self.scheduler} mid-sweep "
                    f"({type(exc).__name__}: {' '.join(str(exc).split())[:120]})",
                    done,
                    total,
                ) from None
            try:
                workers = len(client.scheduler_info().get("workers", {}))
            except Exception as exc:  # the scheduler went away while we waited
                raise RunsLostError(
                    f"lost the Dask scheduler at {self.scheduler} mid-sweep ({type(exc).__name__})",
                    done,
                    total,
                ) from None
            if client.status not in ("running", "connecting"):
                raise RunsLostError(
                    f"lost the Dask scheduler at {self.scheduler} mid-sweep (client "
                    f"{client.status})",
                    done,
                    total,
                )
            now = time.monotonic()
            if workers:
                idle_since = None
            elif idle_since is None:
                idle_since = now
            elif now - idle_since > NO_WORKER_TIMEOUT:
                raise RunsLostError(
                    f"the Dask scheduler at {self.scheduler} has had no worker for "
                    f"{NO_WORKER_TIMEOUT:g} s (workers killed or never started)",
                    done,
                    total,
                )


def make_runner(
    scheduler: str | None = None,
    *,
    workers: int | None = None,
    chunk_size: int = DEFAULT_CHUNK,
    progress: bool | None = None,
) -> LocalRunner | DaskRunner:
    """The runner for the command-line options: Dask when ``scheduler`` is given, else local.

    Args:
        scheduler: ``--scheduler tcp://host:port``, or None for local processes.
        workers: ``--workers`` (local processes; not allowed with a scheduler).
        chunk_size: runs per task.
        progress: progress bar (None: only on a terminal).

    Raises:
        ParameterError: a malformed address, or ``--workers`` with ``--scheduler``.
    """
    if scheduler is None:
        return LocalRunner(workers, chunk_size=chunk_size, progress=progress)
    if workers is not None:
        raise ParameterError(
            "--workers",
            workers,
            "not set together with --scheduler (the cluster's workers run the tasks)",
            "command line",
        )
    return DaskRunner(scheduler, chunk_size=chunk_size, progress=progress)
