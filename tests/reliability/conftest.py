"""Helpers of the reliability tests: a witness subscriber, /proc process trees, raw bags.

Real node processes run on a private ROS domain (``tests.ros.conftest``: RMWTestIsolator,
discovery on this host only, ROS_LOG_DIR in the test's tmp dir). The :class:`Witness` is an
rclpy node in the test process, on the same domain, that keeps every raw message it
receives: what the plant really published, to compare the bags with.
"""

from __future__ import annotations

import contextlib
import json
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import pytest

from psmeid_ros.bag import BagWriter, make_qos
from psmeid_ros.interfaces.topics import CLOCK, RELEASE, SAMPLE, STATUS, TopicSpec
from psmeid_ros.params.physics import PlantParams
from psmeid_ros.ros.launch import PLANT_RESULT_PREFIX
from tests.bag.conftest import (
    CLK,
    PS,
    RC,
    TSTAT,
    cdr,
    clock,
    plant_sample,
    release_command,
    trigger_status,
)
from tests.ros.conftest import Node, ros_env  # noqa: F401  (fixture)

__all__ = [
    "CASE_S",
    "DOMAIN_LINE",
    "RUN",
    "Witness",
    "alive",
    "descendants",
    "domain_node",
    "environ_of",
    "error_lines",
    "one_line",
    "plant_result",
    "publish_while_running",
    "raw_messages",
    "wait_lockstep_settled",
    "wait_quiet",
]

#: ``psmeid run`` through the real entry point.
RUN = [sys.executable, "-m", "psmeid_ros.cli", "run"]
#: Bound on a whole case (against hangs only).
CASE_S = 120
#: The run's information line naming its ROS domain (printed by every run, not an error).
DOMAIN_LINE = "psmeid: ROS domain "


def error_lines(err: str) -> list[str]:
    """The ``psmeid: error:`` lines of a run's stderr."""
    return [ln for ln in err.splitlines() if ln.startswith("psmeid: error:")]


def one_line(err: str) -> str:
    """The one line of a failed run's stderr besides its domain line (asserted: no
    traceback, no other line, a node's log lines included)."""
    assert "Traceback" not in err, err
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith(DOMAIN_LINE)]
    assert len(lines) == 1, err
    return lines[0]


@contextlib.contextmanager
def domain_node(env: dict[str, str], name: str) -> Iterator[Any]:
    """An rclpy node of the test process on the run's domain (``env``), its own context."""
    import rclpy
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions

    context = Context()
    try:
        rclpy.init(
            context=context,
            domain_id=int(env["ROS_DOMAIN_ID"]),
            signal_handler_options=SignalHandlerOptions.NO,
        )
        yield rclpy.create_node(name, context=context, enable_rosout=False)
    finally:
        if context.ok():
            rclpy.shutdown(context=context)


def publish_while_running(
    proc: subprocess.Popen[str], pub: Any, msg: Any, bound_s: float = 60.0
) -> tuple[str, str]:
    """Publish ``msg`` every 50 ms until ``proc`` ends (at most ``bound_s``); its output."""
    deadline = time.monotonic() + bound_s
    while proc.poll() is None and time.monotonic() < deadline:
        pub.publish(msg)
        time.sleep(0.05)
    return proc.communicate(timeout=CASE_S)


def _msg_class(spec: TopicSpec) -> Any:
    from psmeid_msgs.msg import PlantSample, ReleaseCommand, TriggerStatus
    from rosgraph_msgs.msg import Clock

    return {
        SAMPLE.name: PlantSample,
        RELEASE.name: ReleaseCommand,
        STATUS.name: TriggerStatus,
        CLOCK.name: Clock,
    }[spec.name]


#: Queue depth of the witness's subscriptions (more than the messages of any test run).
WITNESS_DEPTH = 65536


class Witness:
    """A subscriber in the test process keeping every raw message of some suite topics
    (the logger's QoS, but a queue deeper than any test run).

    Args:
        topics: the topics to subscribe (raw, with the logger's QoS).
        name: node name.
    """

    def __init__(self, topics: Sequence[TopicSpec], name: str = "reliability_witness") -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.experimental import EventsExecutor
        from rclpy.signals import SignalHandlerOptions
        from rclpy.task import Future

        from psmeid_ros.ros.qos import recorder_qos

        self.context = Context()
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(name, context=self.context)
        self.msgs: dict[str, list[bytes]] = {t.name: [] for t in topics}
        for spec in topics:
            store = self.msgs[spec.name]
            # deeper than any test run: this executor in the test process is slower than
            # the lockstep pipeline, and its keep-last queue must never overflow
            qos = recorder_qos(spec)
            qos.depth = WITNESS_DEPTH
            self.node.create_subscription(_msg_class(spec), spec.name, store.append, qos, raw=True)
        # the nodes' executor: the pipelined lockstep run outpaces a SingleThreadedExecutor
        # (it enables faulthandler on sys.stderr, which pytest's capture has no fd for)
        with contextlib.redirect_stderr(sys.__stderr__):
            self._ex = EventsExecutor(context=self.context)
        self._never: Any = Future()
        self._ex.add_node(self.node)
        self._stop = False
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop:
            self._ex.spin_until_future_complete(self._never, timeout_sec=0.05)

    def count(self, topic: TopicSpec) -> int:
        """Messages received so far on ``topic``."""
        return len(self.msgs[topic.name])

    def snapshot(self) -> dict[str, list[bytes]]:
        """A copy of everything received so far."""
        return {t: list(v) for t, v in self.msgs.items()}

    def close(self) -> None:
        """Stop spinning and leave the graph."""
        import rclpy

        self._stop = True
        self._thread.join(timeout=5)
        self._ex.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        if self.context.ok():
            rclpy.shutdown(context=self.context)


@pytest.fixture
def start_node(tmp_path: Path) -> Iterator[Callable[..., Node]]:
    """``start(name, args, env, out_dir=None)`` -> a node process (reaped at the end);
    ``out_dir`` keeps the output of several processes of one kind apart."""
    nodes: list[Node] = []

    def start(name: str, args: list[str], env: dict[str, str], out_dir: Path | None = None) -> Node:
        node = Node(name, args, env, out_dir or tmp_path / "nodes")
        nodes.append(node)
        return node

    yield start
    for node in nodes:
        node.reap()


@pytest.fixture
def witness(ros_env: dict[str, str], monkeypatch: pytest.MonkeyPatch) -> Iterator[Any]:  # noqa: F811
    """``make(topics)`` -> a :class:`Witness` on the test's domain (closed at the end)."""
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    made: list[Witness] = []

    def make(topics: Sequence[TopicSpec]) -> Witness:
        w = Witness(topics)
        made.append(w)
        return w

    yield make
    for w in made:
        w.close()


def wait_quiet(w: Witness, topics: Sequence[TopicSpec], quiet_s: float, timeout: float) -> None:
    """Wait until no message arrived on ``topics`` for ``quiet_s`` (bounded by ``timeout``)."""
    deadline = time.monotonic() + timeout
    last = [w.count(t) for t in topics]
    since = time.monotonic()
    while time.monotonic() - since < quiet_s:
        if time.monotonic() > deadline:
            raise AssertionError(f"the witness never went quiet within {timeout} s")
        time.sleep(0.05)
        now = [w.count(t) for t in topics]
        if now != last:
            last, since = now, time.monotonic()


def wait_lockstep_settled(w: Witness, quiet_s: float, timeout: float) -> None:
    """With the plant of a lockstep run paused: wait until the witness holds samples
    0..a-1 and statuses 0..b-1, both without gap, with |a - b| <= 1, and nothing more
    arrives for ``quiet_s``.

    |a - b| = 1: SIGSTOP can stop the plant in the middle of one publish, after the last
    sample went to the trigger but not yet to the witness (b = a + 1: the trigger answered
    it), or the other way round (b = a - 1: the trigger never got it); the one left out
    gets it only when the plant runs again. A reliable message lost in
    transport is only repaired at the writer's next heartbeat, so a witness may also lag
    behind the nodes for a while; this waits for that.
    """
    deadline = time.monotonic() + timeout
    while True:
        quiet = True
        try:
            wait_quiet(w, (SAMPLE, STATUS), quiet_s, max(0.1, deadline - time.monotonic()))
        except AssertionError:
            quiet = False
        samples = [sample_index(d) for d in w.msgs[SAMPLE.name]]
        status = [sample_index(d) for d in w.msgs[STATUS.name]]
        if (
            quiet
            and samples == list(range(len(samples)))
            and status == list(range(len(status)))
            and abs(len(status) - len(samples)) <= 1
        ):
            return
        if time.monotonic() > deadline:
            raise AssertionError(
                f"the witness has {len(samples)} samples (last {samples[-3:]}) and "
                f"{len(status)} statuses (last {status[-3:]}) after {timeout} s"
                + ("" if quiet else ", still arriving")
            )
        time.sleep(0.1)


# ------------------------------------------------------------------ processes (/proc)
def _ppids() -> dict[int, int]:
    out = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        # pid (comm) state ppid ...: comm may hold spaces, so split after the last ')'
        fields = stat[stat.rindex(")") + 2 :].split()
        if fields[0] != "Z":
            out[int(entry.name)] = int(fields[1])
    return out


def descendants(pid: int) -> set[int]:
    """Live (non-zombie) descendants of ``pid``, from a scan of /proc."""
    ppids = _ppids()
    found: set[int] = set()
    frontier = {pid}
    while frontier:
        frontier = {p for p, pp in ppids.items() if pp in frontier} - found
        found |= frontier
    return found


def alive(pids: set[int]) -> set[int]:
    """Which of ``pids`` still run (zombies count as gone)."""
    live = set(_ppids())
    return {p for p in pids if p in live}


def environ_of(pid: int) -> dict[str, str]:
    """The environment a process was started with (/proc/<pid>/environ)."""
    raw = (Path("/proc") / str(pid) / "environ").read_bytes()
    pairs = (item.split(b"=", 1) for item in raw.split(b"\0") if b"=" in item)
    return {k.decode(errors="replace"): v.decode(errors="replace") for k, v in pairs}


def cmdline_of(pid: int) -> list[str]:
    """argv of a process ([] if it is gone)."""
    try:
        raw = (Path("/proc") / str(pid) / "cmdline").read_bytes()
    except OSError:
        return []
    return [a.decode(errors="replace") for a in raw.split(b"\0") if a]


# ------------------------------------------------------------------ bags and reports
def write_suite_bag(
    path: Path, order: list[int] | None = None, n: int = 200, *, refused: str | None = None
) -> Path:
    """A bag of an ``n``-sample run on the four suite topics, written by ``BagWriter`` from
    rosbags-serialized messages (log time = sim stamp; 4 KiB chunks), in ``order``;
    ``refused``: marked as a refused run's bag with this fault line (``BagWriter.mark``)."""
    # the parameters of an n-sample run (the readers check a bag against its own run)
    t_end = (n - 1) * 10e-6
    run_params = PlantParams(t_end=t_end, peak_window=(0.0, t_end))
    params = json.dumps(run_params.as_mapping(), sort_keys=True)
    with BagWriter(path, chunk_size=4096, custom_data={"psmeid.params": params}) as w:
        w.add_topic(SAMPLE.name, PS, offered_qos_profiles=[make_qos(reliable=True, depth=4096)])
        w.add_topic(STATUS.name, TSTAT)
        w.add_topic(RELEASE.name, RC)
        w.add_topic(CLOCK.name, CLK)
        for k in order if order is not None else range(n):
            ns = k * 10_000
            state = 1 if k == n - 1 else 0
            msg = plant_sample(k, acc=-0.5 * k, released=k > 31, state=state)
            msg.wave_force = 40.0 if k >= 3 else 0.0
            w.write(SAMPLE.name, cdr(msg), ns)
            w.write(CLOCK.name, cdr(clock(ns)), ns)
            if k == 31:
                w.write(RELEASE.name, cdr(release_command(31, 3, 28)), ns)
            w.write(STATUS.name, cdr(trigger_status(k, 2 if k >= 31 else 0)), ns)
        if refused is not None:
            w.mark("psmeid.refused", refused)
    return path


def raw_messages(bag: Path) -> dict[str, list[tuple[int, bytes]]]:
    """Per topic, (log time, raw bytes) of every message, read with the ``mcap`` reader
    (CRCs validated), in log-time order."""
    from mcap.reader import make_reader

    from psmeid_ros.bag import find_mcap

    out: dict[str, list[tuple[int, bytes]]] = {}
    with find_mcap(bag).open("rb") as f:
        for _, channel, message in make_reader(f, validate_crcs=True).iter_messages(
            log_time_order=True
        ):
            out.setdefault(channel.topic, []).append((message.log_time, bytes(message.data)))
    return out


def plant_result(node: Node) -> dict[str, Any]:
    """The plant process's end-of-run report (its ``PSMEID_PLANT_RESULT`` stdout line)."""
    text = node.out_path.read_text(errors="replace")
    for line in reversed(text.splitlines()):
        if line.startswith(PLANT_RESULT_PREFIX):
            return dict(json.loads(line[len(PLANT_RESULT_PREFIX) :]))
    raise AssertionError(f"the plant printed no result:\n{text}\n{node.stderr}")


def sample_index(raw: bytes) -> int:
    """sample_index of a raw PlantSample or TriggerStatus."""
    from psmeid_ros.bag.cdr import header_u64

    return header_u64(raw)


def env_without_discovery(env: dict[str, str], value: str | None) -> dict[str, str]:
    """``env`` with ROS_AUTOMATIC_DISCOVERY_RANGE set to ``value`` (None: removed)."""
    out = dict(env)
    out.pop("ROS_AUTOMATIC_DISCOVERY_RANGE", None)
    if value is not None:
        out["ROS_AUTOMATIC_DISCOVERY_RANGE"] = value
    return out
