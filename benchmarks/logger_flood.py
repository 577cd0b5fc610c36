"""Logger throughput: PlantSample messages per second the logger records, no drops.

Run from the repository root::

    .venv/bin/python benchmarks/logger_flood.py                       # 20k, 50k, 80k, inf
    .venv/bin/python benchmarks/logger_flood.py --rates 50000 --duration 3 --json out.json

What it measures: for each target rate R (messages/s; ``inf``: as fast as this process can
publish), ONE logger process is started the way the suite runs it
(``python -m psmeid_ros.ros.logger_node --ros-args -p bag_path:=...``, Fast DDS, a private
ROS domain, discovery limited to this host, the suite's Fast DDS profile
``psmeid_ros/ros/fastdds_profiles.xml`` in both processes). This process then publishes raw
``psmeid_msgs/PlantSample`` CDR (``psmeid_ros.bag.cdr.pack_plant_sample``) on
``/psmeid/plant/sample`` with the suite's publisher QoS (reliable, keep last 4096) at the
steady rate R for ``duration_s`` s: message k is due at ``k / R`` s after the first one
(``time.perf_counter``); whatever is due is published in one small burst and the loop
sleeps otherwise, so it never runs ahead of the schedule (a publish the writer refuses,
Fast DDS's history being full of unacknowledged messages, is retried every ms and counted:
``publish_refusals``, back-pressure from the logger). That makes N = R * duration_s
messages, sample_index 0..N-1, stamps k * 10,000 ns; the last one carries STATE_FINISHED,
so the logger closes its bag by itself (drain idle). With ``inf`` the loop publishes
without pause for ``duration_s`` s and then one STATE_FINISHED sample. The publisher waits
for all its messages to be acknowledged, the logger process is waited for, and its bag is
read back with an independent reader (``rosbags.highlevel.AnyReader``, full
deserialisation): recorded count, drops = N - recorded, and whether the recorded indices
are exactly 0..N-1 in order (no drop, no duplicate).

Per run it records: target rate, achieved publish rate ((N - 1) / publish wall time, wall
clock from the first publish to the return of the last: N messages exactly on schedule at R
give R), recorded count, drops, missing and
duplicate indices (the first missing ones, and the missing ones as [first, length] runs:
scattered singles point at the transport, runs of a queue depth at a full queue), the
logger's own count (its ``closed bag``
log line) and the queued messages it took while closing, its exit status, and CPU time
(user + sys) per published message of the logger process from the first publish to its exit
(``RUSAGE_CHILDREN`` minus its start-up CPU read from ``/proc``) and of the publisher
(``time.process_time`` over the publish loop), in microseconds. The machine's load average
(1, 5, 15 min) before and after is recorded too; the machine is shared and both processes
(plus Fast DDS threads) compete for its cores, so rates are wall-clock figures of that.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import re
import resource
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from psmeid_ros.ros.fastdds import ENV, use_suite_profiles

REPO = Path(__file__).resolve().parents[1]

#: Longest wait for the publisher to see the logger's subscription, s.
MATCH_TIMEOUT_S = 30.0
#: Pause after matching, so that the logger's reader has matched the writer too, s.
SETTLE_S = 0.5
#: Longest wait for every message to be acknowledged, s.
ACK_TIMEOUT_S = 60.0
#: Longest wait for the logger process to close its bag and exit, s.
EXIT_TIMEOUT_S = 60.0
#: The logger's own idle timeout (closes the bag when the end sample never arrives), s.
LOGGER_IDLE_TIMEOUT_S = 5.0
#: Longest the publisher retries one message its writer refuses, s.
PUBLISH_STALL_S = 10.0
#: Sim-time step between sample stamps, ns.
STAMP_STEP_NS = 10_000

_CLOSED = re.compile(r"closed bag (?P<path>\S+): (?P<counts>.*)$")
_DRAINED = re.compile(r"recorded (?P<n>\d+) queued message")

__all__ = ["logger_flood", "main", "print_rows"]


def _ros_env(domain_id: int, log_dir: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_LOG_DIR"] = str(log_dir)
    env["PYTHONUNBUFFERED"] = "1"
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO), env.get("PYTHONPATH")) if p)
    use_suite_profiles(env)  # the suite's Fast DDS profile, for both ends
    return env


def _children_cpu_s() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def _proc_cpu_s(pid: int) -> float:
    """User + sys CPU time of a running process so far, s (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _stop(proc: subprocess.Popen[bytes]) -> int:
    """Wait for ``proc``; SIGINT it after EXIT_TIMEOUT_S, kill it 10 s later."""
    try:
        return proc.wait(timeout=EXIT_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGINT)
    try:
        return proc.wait(timeout=10.0)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.wait()


def _retry(publish: Callable[[bytes], None], data: bytes, error: type[Exception]) -> int:
    """Publish ``data`` the writer refused (its history full of unacknowledged messages,
    i.e. back-pressure), retrying every ms for PUBLISH_STALL_S; returns the refusals."""
    refused = 1
    deadline = time.monotonic() + PUBLISH_STALL_S
    while True:
        time.sleep(0.001)
        try:
            publish(data)
            return refused
        except error:
            refused += 1
            if time.monotonic() > deadline:
                raise


def _publish(pub: Any, rate: float, duration_s: float) -> dict[str, Any]:
    """Publish the flood: messages, publish wall time s, publisher CPU s, refusals."""
    from psmeid_msgs.msg import PlantSample
    from rclpy.impl.implementation_singleton import rclpy_implementation

    from psmeid_ros.bag.cdr import pack_plant_sample

    error: type[Exception] = rclpy_implementation.RCLError
    running, finished = PlantSample.STATE_RUNNING, PlantSample.STATE_FINISHED
    paced = math.isfinite(rate)
    n = max(1, round(rate * duration_s)) if paced else 0
    publish = pub.publish
    clock = time.perf_counter
    k = refused = 0
    c0 = time.process_time()
    t0 = clock()
    while True:
        now = clock() - t0
        if paced:
            if k >= n:
                break
            due = min(n, int(now * rate) + 1)  # messages whose due time k / rate has come
            if due <= k:
                time.sleep(max(0.0, k / rate - now))  # ahead of schedule: give the cores up
                continue
        else:
            due = k + 64
            if now >= duration_s:
                n = due = k + 1
        while k < due:
            state = finished if k == n - 1 else running
            data = pack_plant_sample(
                k * STAMP_STEP_NS, k, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0, 0.0, state
            )
            try:
                publish(data)
            except error:
                refused += _retry(publish, data, error)
            k += 1
        if not paced and k == n:
            break
    wall = clock() - t0
    return {"n": k, "wall": wall, "cpu": time.process_time() - c0, "refused": refused}


def _read_indices(bag: Path, topic: str) -> list[int]:
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        return [
            int(reader.deserialize(raw, c.msgtype).sample_index)
            for c, _, raw in reader.messages(connections=conns)
        ]


def _logger_counts(stderr: str, topic: str) -> tuple[int | None, int]:
    """(the logger's own count of ``topic`` from its 'closed bag' line, queued taken at close)."""
    own: int | None = None
    drained = 0
    for line in stderr.splitlines():
        m = _CLOSED.search(line)
        if m:
            for name, count in re.findall(r"(/[\w/]+) (\d+)", m["counts"]):
                if name == topic:
                    own = int(count)
        d = _DRAINED.search(line)
        if d:
            drained = int(d["n"])
    return own, drained


def _runs(indices: list[int]) -> list[list[int]]:
    """Sorted indices as [first, length] runs of consecutive ones."""
    runs: list[list[int]] = []
    for k in indices:
        if runs and runs[-1][0] + runs[-1][1] == k:
            runs[-1][1] += 1
        else:
            runs.append([k, 1])
    return runs


def _counts(
    rate: float, duration_s: float, n: int, wall: float, indices: list[int]
) -> dict[str, Any]:
    """Published vs recorded: the fields every run reports."""
    seen = set(indices)
    missing = sorted(set(range(n)) - seen)
    return {
        "target_rate_msg_per_s": rate if math.isfinite(rate) else None,
        "target": f"{rate:,.0f}" if math.isfinite(rate) else "inf",
        "duration_s": duration_s,
        "published": n,
        "publish_wall_s": wall,
        # N messages on schedule at R take (N - 1) / R from the first publish to the last
        "achieved_rate_msg_per_s": (n - 1) / wall if wall > 0 and n > 1 else None,
        "recorded": len(indices),
        "drops": n - len(indices),
        "missing": len(missing),
        "duplicates": len(indices) - len(seen),
        "first_missing": missing[:10],
        "missing_runs": _runs(missing)[:50],
        "indices_complete": indices == list(range(n)),
    }


def _one_run(rate: float, duration_s: float, domain_id: int, work: Path) -> dict[str, Any]:
    """A logger process flooded from this process (the ROS environment set for rclpy.init
    here, restored after)."""
    from psmeid_ros.ros.launch import environ

    env = _ros_env(domain_id, work / "roslog")
    keys = ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOG_DIR", ENV)
    with environ({k: env[k] for k in keys}):
        return _flood_logger_process(rate, duration_s, domain_id, work, env)


def _flood_logger_process(
    rate: float, duration_s: float, domain_id: int, work: Path, env: dict[str, str]
) -> dict[str, Any]:
    import rclpy
    from psmeid_msgs.msg import PlantSample
    from rclpy.context import Context
    from rclpy.duration import Duration
    from rclpy.signals import SignalHandlerOptions

    from psmeid_ros.interfaces.topics import SAMPLE
    from psmeid_ros.ros.qos import publisher_qos

    bag = work / "bag"
    err_path = work / "logger.stderr"
    cpu0 = _children_cpu_s()
    with err_path.open("wb") as err:
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "psmeid_ros.ros.logger_node",
                "--ros-args",
                "-p",
                f"bag_path:={bag}",
                "-p",
                f"idle_timeout:={LOGGER_IDLE_TIMEOUT_S}",
            ],
            env=env,
            cwd=REPO,
            stdout=subprocess.DEVNULL,
            stderr=err,
        )
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO)
    code: int | None = None
    try:
        node = rclpy.create_node("logger_flood_source", context=ctx)
        pub = node.create_publisher(PlantSample, SAMPLE.name, publisher_qos(SAMPLE))
        deadline = time.monotonic() + MATCH_TIMEOUT_S
        while pub.get_subscription_count() < 1:
            if proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(
                    f"the logger's subscription never matched (logger exit {proc.poll()}): "
                    f"{err_path.read_text(errors='replace')[-2000:]}"
                )
            time.sleep(0.05)
        time.sleep(SETTLE_S)
        startup_cpu = _proc_cpu_s(proc.pid)
        sent = _publish(pub, rate, duration_s)
        n, wall, pub_cpu = sent["n"], sent["wall"], sent["cpu"]
        a0 = time.perf_counter()
        acked = bool(pub.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT_S)))
        ack_wait = time.perf_counter() - a0
        code = _stop(proc)
        node.destroy_node()
    finally:
        if code is None:
            proc.kill()
            proc.wait()
        rclpy.shutdown(context=ctx)
    logger_cpu = _children_cpu_s() - cpu0 - startup_cpu
    stderr = err_path.read_text(errors="replace")
    own, drained = _logger_counts(stderr, SAMPLE.name)
    indices = _read_indices(bag, SAMPLE.name) if (bag / "metadata.yaml").exists() else []
    return {
        **_counts(rate, duration_s, n, wall, indices),
        "logger_count": own,
        "logger_drained_at_close": drained,
        "logger_exit_code": code,
        "publish_refusals": sent["refused"],
        "all_acked": acked,
        "ack_wait_s": ack_wait,
        "publisher_cpu_us_per_msg": 1e6 * pub_cpu / n,
        "logger_cpu_us_per_msg": 1e6 * logger_cpu / n,
        "logger_cpu_s": logger_cpu,
        "logger_startup_cpu_s": startup_cpu,
    }


def _one_run_in_process(
    rate: float, duration_s: float, domain_id: int, work: Path
) -> dict[str, Any]:
    """The logger node and the source on one executor in this process (as ``psmeid run
    --in-process`` runs the suite): the source publishes what is due on a 1 ms steady
    timer, the suite's own spin loop (``run_nodes``) serves both."""
    from psmeid_msgs.msg import PlantSample
    from rclpy.clock import Clock as RosClock
    from rclpy.clock_type import ClockType
    from rclpy.duration import Duration
    from rclpy.node import Node

    from psmeid_ros.bag.cdr import pack_plant_sample
    from psmeid_ros.interfaces.topics import SAMPLE
    from psmeid_ros.ros.logger_node import LoggerNode
    from psmeid_ros.ros.qos import publisher_qos
    from psmeid_ros.ros.spin import run_nodes

    if not math.isfinite(rate):
        raise ValueError("in-process floods are paced: give a finite rate")
    bag = work / "bag"
    n = max(1, round(rate * duration_s))
    running, finished = PlantSample.STATE_RUNNING, PlantSample.STATE_FINISHED
    box: dict[str, Any] = {}

    class Source(Node):
        def __init__(self, context: Any) -> None:
            super().__init__("logger_flood_source", context=context)
            self.done = False
            self.exit_code = 0
            self.k = 0
            self.t0: float | None = None
            self.wall = 0.0
            self._pub = self.create_publisher(PlantSample, SAMPLE.name, publisher_qos(SAMPLE))
            steady = RosClock(clock_type=ClockType.STEADY_TIME)
            self._timer = self.create_timer(0.001, self._tick, clock=steady)
            self._matched_at: float | None = None

        def _tick(self) -> None:
            now = time.perf_counter()
            if self.t0 is None:
                if self._pub.get_subscription_count() < 1:
                    return
                self._matched_at = self._matched_at or now
                if now - self._matched_at < SETTLE_S:
                    return
                self.t0 = now
            if self.k >= n:
                if self._pub.wait_for_all_acked(Duration(seconds=0)):
                    self._timer.cancel()
                    self.done = True
                return
            due = min(n, int((now - self.t0) * rate) + 1)
            publish = self._pub.publish
            while self.k < due:
                k = self.k
                state = finished if k == n - 1 else running
                publish(
                    pack_plant_sample(
                        k * STAMP_STEP_NS, k, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0, 0.0, state
                    )
                )
                self.k += 1
            if self.k >= n:
                self.wall = time.perf_counter() - self.t0

        def shutdown(self) -> None:
            self.done = True

    def make_logger(ctx: Any) -> LoggerNode:
        node = LoggerNode(context=ctx, cli_args=["--ros-args", "-p", f"bag_path:={bag}"])
        box["logger"] = node
        return node

    def make_source(ctx: Any) -> Source:
        box["source"] = Source(ctx)
        return box["source"]

    env = _ros_env(domain_id, work / "roslog")
    c0 = time.process_time()
    from psmeid_ros.ros.launch import environ

    with environ({k: env[k] for k in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOG_DIR")}):
        result = run_nodes(
            [make_logger, make_source],
            args=["--ros-args", "--log-level", "warn"],
            domain_id=domain_id,
        )
    cpu = time.process_time() - c0
    logger, source = box["logger"], box["source"]
    indices = _read_indices(bag, SAMPLE.name) if (bag / "metadata.yaml").exists() else []
    return {
        "mode": "in-process",
        **_counts(rate, duration_s, source.k, source.wall, indices),
        "logger_count": logger.writer.topics.get(SAMPLE.name),
        "logger_exit_code": result.code,
        "process_cpu_us_per_msg": 1e6 * cpu / n,
    }


def logger_flood(
    rates: Sequence[float],
    duration_s: float = 3.0,
    *,
    repeat: int = 1,
    in_process: bool = False,
) -> dict:
    """Flood one logger process per rate (and repeat) with PlantSample; count what it keeps.

    Args:
        rates: target publish rates, messages/s (``math.inf``: unpaced).
        duration_s: publishing time per run, s (N = rate * duration_s messages).
        repeat: runs per rate (each with its own logger process and bag).
        in_process: the logger node and the source on one executor in this process
            (``psmeid run --in-process``) instead of a logger process.

    Returns:
        JSON-serialisable results: ``runs`` (one row per run, in order; see the module
        docstring), the ROS domain, RMW and the load average before and after.
    """
    domain_id = random.randint(200, 230)
    out: dict[str, Any] = {
        "what": "logger flood: PlantSample published at a steady rate vs recorded in the bag",
        "units": "rates msg/s (wall clock), times s, CPU us/msg",
        "duration_s": duration_s,
        "repeat": repeat,
        "domain_id": domain_id,
        "mode": "in-process" if in_process else "logger process",
        "rmw": os.environ.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp (default)"),
        "cpus": os.cpu_count(),
        "loadavg_before": list(os.getloadavg()),
        "runs": [],
    }
    for rate in rates:
        for _ in range(repeat):
            with tempfile.TemporaryDirectory(prefix="psmeid-logger-flood-") as d:
                one = _one_run_in_process if in_process else _one_run
                out["runs"].append(one(float(rate), duration_s, domain_id, Path(d)))
    out["loadavg_after"] = list(os.getloadavg())
    return out


def print_rows(results: dict[str, Any]) -> None:
    """One line per run."""
    for r in results["runs"]:
        extra = "" if r["indices_complete"] else " (indices NOT 0..N-1)"
        achieved = r["achieved_rate_msg_per_s"] or 0.0
        if r.get("mode") == "in-process":
            where = "in one process"
            cpu = f"process CPU {r['process_cpu_us_per_msg']:.1f} us/msg"
        else:
            where = "logger process"
            cpu = (
                f"logger CPU {r['logger_cpu_us_per_msg']:.1f} us/msg, "
                f"publisher CPU {r['publisher_cpu_us_per_msg']:.1f} us/msg"
            )
        print(
            f"logger flood ({where}), target {r['target']} msg/s  published "
            f"{r['published']:,} at {achieved:,.0f} msg/s  recorded {r['recorded']:,}  "
            f"drops {r['drops']:,}{extra}  [logger says {r['logger_count']}, exit "
            f"{r['logger_exit_code']}, {cpu}]"
        )
    la0, la1 = results["loadavg_before"], results["loadavg_after"]
    print(f"load average before {la0[0]:.2f} {la0[1]:.2f}, after {la1[0]:.2f} {la1[1]:.2f}")


def _rates(text: str) -> list[float]:
    return [math.inf if t.strip().lower() == "inf" else float(t) for t in text.split(",") if t]


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rates", type=_rates, default=[20_000.0, 50_000.0, 80_000.0, math.inf])
    ap.add_argument("--duration", type=float, default=3.0, help="publishing time per run, s")
    ap.add_argument("--repeat", type=int, default=1, help="runs per rate")
    ap.add_argument("--json", type=Path, help="write the results here")
    ap.add_argument(
        "--in-process", action="store_true", help="logger node and source on one executor"
    )
    args = ap.parse_args(argv)
    results = logger_flood(
        args.rates, args.duration, repeat=args.repeat, in_process=args.in_process
    )
    print_rows(results)
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
