"""Progress lines of a long job, on a terminal only.

A run's progress goes to stderr when stderr is a terminal (``sys.stderr.isatty()``), at
most :data:`MAX_LINES_PER_S` lines a second: nothing is added to ``--json`` or to a pipe.
:class:`RunProgress` follows the plant of a one-process run (its samples published, read
from another thread: one integer) and prints sim time, samples and the achieved real-time
factor (sim time over the wall time since the first sample was seen).
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any, TextIO

__all__ = ["MAX_LINES_PER_S", "ClockFollower", "RunProgress", "launch_with_progress", "on_terminal"]

#: At most this many progress lines a second.
MAX_LINES_PER_S = 2.0


def on_terminal(stream: TextIO | None = None) -> bool:
    """Whether progress lines go out: the stream (stderr) is a terminal."""
    s = sys.stderr if stream is None else stream
    try:
        return bool(s.isatty())
    except (AttributeError, ValueError):
        return False


class RunProgress:
    """A thread printing ``sim t s of T s, N of M samples, achieved real-time factor F``.

    Args:
        samples: returns the samples published so far (None: not started).
        sample_period: s per sample.
        total: samples of the run.
        stream: where the lines go (stderr).
    """

    def __init__(
        self,
        samples: Callable[[], int | None],
        sample_period: float,
        total: int,
        stream: TextIO | None = None,
    ) -> None:
        self._samples = samples
        self._dt = sample_period
        self._total = total
        self._stream = sys.stderr if stream is None else stream
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="psmeid_progress", daemon=True)
        self.lines = 0

    def start(self) -> RunProgress:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)

    def line(self, n: int, wall: float) -> str:
        sim = max(0, n - 1) * self._dt
        text = f"psmeid: sim {sim:.4f} s of {(self._total - 1) * self._dt:.4f} s, {n} of "
        text += f"{self._total} samples"
        if wall > 0 and n > 1:
            text += f", achieved real-time factor {sim / wall:.4f}"
        return text

    def _loop(self) -> None:
        first: float | None = None
        last = -1
        while not self._stop.wait(1.0 / MAX_LINES_PER_S):
            n = self._samples()
            if n is None or n <= 0 or n == last:
                continue
            now = time.monotonic()
            if first is None:
                first = now
            last = n
            print(self.line(n, now - first), file=self._stream, flush=True)
            self.lines += 1


class ClockFollower:
    """The run's sim time from its ``/clock`` (a process per node): a best-effort reader in
    its own rclpy context and thread, on the run's domain. The suite's checks of foreign
    traffic count publishers; this node publishes nothing.

    Args:
        domain_id: the run's ROS domain.
        environment: the run's environment (discovery range), set while the reader starts.
        remaps: the run's ``-r`` rules (``--ros-args`` form, without ``--ros-args``): a
            remapped ``/clock`` is followed where the nodes publish it.
    """

    def __init__(
        self, domain_id: int, environment: dict[str, str], remaps: Sequence[str] = ()
    ) -> None:
        self._domain = domain_id
        self._env = environment
        self._remaps = list(remaps)
        self._ns: int | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, name="psmeid_clock", daemon=True)

    def start(self) -> ClockFollower:
        self._thread.start()
        return self

    def sim_ns(self) -> int | None:
        """The last /clock stamp, ns (None: none yet)."""
        return self._ns

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=3.0)

    def _spin(self) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import qos_profile_sensor_data
        from rclpy.signals import SignalHandlerOptions
        from rosgraph_msgs.msg import Clock

        from psmeid_ros.ros.launch import environ

        ctx = Context()
        with environ(self._env):
            rclpy.init(
                args=[],
                context=ctx,
                domain_id=self._domain,
                signal_handler_options=SignalHandlerOptions.NO,
            )
        try:
            node = rclpy.create_node(
                "psmeid_progress",
                context=ctx,
                cli_args=["--ros-args", *self._remaps] if self._remaps else None,
                enable_rosout=False,
                start_parameter_services=False,
            )

            def take(msg: Clock) -> None:
                self._ns = msg.clock.sec * 1_000_000_000 + msg.clock.nanosec

            node.create_subscription(Clock, "/clock", take, qos_profile_sensor_data)
            executor = SingleThreadedExecutor(context=ctx)
            executor.add_node(node)
            while not self._stop.is_set():
                executor.spin_once(timeout_sec=0.1)
            executor.shutdown()
            node.destroy_node()
        finally:
            rclpy.shutdown(context=ctx)


def launch_with_progress(
    plan: Any, params: Any, launch: Callable[[Any], Any], domain_line: str
) -> Any:
    """``launch(plan)`` with, on a terminal, ``domain_line`` first and progress lines while
    it runs: in one process from the plant's count of samples published (``plan.watch``),
    with a process per node from the run's /clock (:class:`ClockFollower`)."""
    if not on_terminal():
        return launch(plan)
    print(domain_line, file=sys.stderr, flush=True)
    shown: list[RunProgress] = []
    follower: ClockFollower | None = None
    dt = params.sample_period
    if plan.in_process:
        episodes = plan.config.plant.episodes if plan.config is not None else 1
        total = (params.n_samples + 1) * max(1, episodes)

        def watch(node: Any) -> None:
            runtime = node.runtime
            shown.append(RunProgress(lambda: runtime.samples_published, dt, total).start())

        plan.watch = watch
    elif plan.domain_id is not None:
        clock = follower = ClockFollower(plan.domain_id, plan.environment(), plan.remaps).start()

        def samples() -> int | None:
            ns = clock.sim_ns()
            return None if ns is None else round(ns * 1e-9 / dt) + 1

        shown.append(RunProgress(samples, dt, params.n_samples + 1).start())
    try:
        return launch(plan)
    finally:
        for p in shown:
            p.stop()
        if follower is not None:
            follower.stop()
