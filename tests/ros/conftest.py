"""Real nodes on an isolated ROS domain: helpers shared by the ROS tests.

Every test (or module-scoped run) gets a ROS_DOMAIN_ID reserved by
``rmw_test_fixture_implementation.RMWTestIsolator``, discovery limited to this host and
its own ROS_LOG_DIR. Node processes are started with the venv's python and always reaped.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
PARAMS = REPO / "params" / "paper.yaml"
MODULES = {
    "plant": "psmeid_ros.ros.plant_node",
    "trigger": "psmeid_ros.ros.trigger_node",
    "logger": "psmeid_ros.ros.logger_node",
}


@contextmanager
def isolated_env(log_dir: Path) -> Iterator[dict[str, str]]:
    """Environment of a private ROS domain on this host only."""
    from rmw_test_fixture_implementation import RMWTestIsolator

    saved = os.environ.get("ROS_DOMAIN_ID")
    with RMWTestIsolator():
        env = dict(os.environ)
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        env["ROS_LOG_DIR"] = str(log_dir)
        env["PYTHONUNBUFFERED"] = "1"
        env["PYTHONPATH"] = str(REPO)
        yield env
    if saved is None:
        os.environ.pop("ROS_DOMAIN_ID", None)
    else:
        os.environ["ROS_DOMAIN_ID"] = saved


@pytest.fixture
def ros_env(tmp_path: Path) -> Iterator[dict[str, str]]:
    with isolated_env(tmp_path / "roslog") as env:
        yield env


@contextmanager
def probe_node(env: dict[str, str], name: str) -> Iterator[tuple[object, object]]:
    """(an in-test rclpy node on the test's domain, its executor), torn down after."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    ctx = Context()
    rclpy.init(
        context=ctx,
        domain_id=int(env["ROS_DOMAIN_ID"]),
        signal_handler_options=SignalHandlerOptions.NO,
    )
    node = rclpy.create_node(name, context=ctx, enable_rosout=False)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    try:
        yield node, executor
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)


class Node:
    """One node process with its output in files."""

    def __init__(self, name: str, args: list[str], env: dict[str, str], out_dir: Path):
        out_dir.mkdir(parents=True, exist_ok=True)
        self.name = name
        self.out_path = out_dir / f"{name}.out"
        self.err_path = out_dir / f"{name}.err"
        self._out = self.out_path.open("wb")
        self._err = self.err_path.open("wb")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", MODULES[name], "--ros-args", *args],
            stdout=self._out,
            stderr=self._err,
            stdin=subprocess.DEVNULL,
            env=env,
        )

    def wait(self, timeout: float) -> int:
        try:
            return self.proc.wait(timeout=timeout)
        finally:
            if self.proc.poll() is not None:
                self._out.close()
                self._err.close()

    @property
    def stderr(self) -> str:
        if not self._err.closed:
            self._err.flush()
        return self.err_path.read_text(errors="replace")

    def reap(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=3)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._out.close()
        self._err.close()


@pytest.fixture
def start_node(tmp_path: Path) -> Iterator[Callable[..., Node]]:
    nodes: list[Node] = []

    def start(name: str, args: list[str], env: dict[str, str]) -> Node:
        node = Node(name, args, env, tmp_path / "nodes")
        nodes.append(node)
        return node

    yield start
    for node in nodes:
        node.reap()


def psmeid(
    args: list[str], env: dict[str, str], timeout: float = 120
) -> subprocess.CompletedProcess[str]:
    """Run the ``psmeid`` command line (the real entry point) to completion."""
    return subprocess.run(
        [sys.executable, "-m", "psmeid_ros.cli", *args],
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


def wait_until(pred: Callable[[], bool], timeout: float, what: str) -> None:
    """Poll ``pred`` until true (not an assertion on speed: a bound against hangs)."""
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.05)


def bag_has_samples(bag: Path) -> Callable[[], bool]:
    """For :func:`wait_until`: the bag being written holds plant samples (single or batched)
    in a chunk on disk.

    A first chunk can hold trigger statuses only: in paced mode the plant starts once it
    has matched its two readers, but the logger's reader matches the plant's writer on
    its own, a little later (discovery runs both ways independently), and what the plant
    sent before that reaches the logger through the reliable protocol's repair (37-136 ms
    after the first chunk, measured; docs/reliability.md).
    """
    from psmeid_ros.bag.scan import scan_mcap
    from psmeid_ros.interfaces.topics import SAMPLE, SAMPLES

    mcap = bag / f"{bag.name}_0.mcap"

    def has() -> bool:
        if not (mcap.is_file() and mcap.stat().st_size > 4096):
            return False
        scan = scan_mcap(mcap)
        ids = [i for i, ch in scan.channels.items() if ch.topic in (SAMPLE.name, SAMPLES.name)]
        return any(scan.counts.get(i, 0) > 0 for i in ids)

    return has


def domain_processes(domain_id: str) -> list[int]:
    """Pids of live processes whose environment has ROS_DOMAIN_ID=domain_id."""
    needle = f"ROS_DOMAIN_ID={domain_id}".encode()
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            environ = (entry / "environ").read_bytes().split(b"\0")
            state = (entry / "stat").read_text().split()[2]
        except OSError:
            continue
        if needle in environ and state != "Z":
            pids.append(int(entry.name))
    return pids
