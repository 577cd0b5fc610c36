"""The floor of the three-process wire: rclpy + Fast DDS alone, no physics, no trigger logic.

Three processes with the suite's message types, QoS depth and Fast DDS profile, each in the
leanest loop rclpy allows (a wait set on its subscriptions and ``take_message``: no
executor, no callbacks):

Also :func:`parts`: single rclpy calls in one process (a wait, a take, a publish with no
reader, the batch's pack and unpack).

- ``plant``: publishes a PlantSampleBatch of N zero samples at each absolute deadline
  (100 kHz, real-time factor 1: one message per N * 10 us) and waits for the answers
  in between;
- ``trigger``: takes each batch, unpacks it, and answers with a TriggerStatus;
- ``logger``: takes batches and statuses (writes nothing).

It reports, per N, the achieved real-time factor, each process's CPU time per message and
the round trip (batch published -> its status back at the plant, p50/p99). What the suite
adds on top of this (the physics, the trigger core, MCAP writing, integrity checks) is in
``realtime.py``'s costs; this is what no Python node on this wire can go below.

Run: ``.venv/bin/python benchmarks/dds_floor.py`` (part of ``realtime.py``).
"""

from __future__ import annotations

import json
import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path.insert(0, str(REPO))

PERIOD_NS = 10_000


def _role(role: str, n: int, seconds: float) -> None:  # pragma: no cover - subprocess
    import rclpy
    from psmeid_msgs.msg import PlantSampleBatch, TriggerStatus
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

    from psmeid_ros.bag.cdr import (
        pack_plant_batch,
        pack_trigger_status,
        status_index_state,
        unpack_plant_batch,
    )
    from psmeid_ros.interfaces.topics import SAMPLES, STATUS
    from psmeid_ros.ros import fastdds
    from psmeid_ros.ros.qos import publisher_qos

    fastdds.use_suite_profiles(os.environ)
    signal.alarm(int(seconds) + 100)  # a role that hangs ends itself (SIGALRM)
    rclpy.init()
    node = rclpy.create_node(f"floor_{role}")
    batches = int(seconds * 100_000 / n)

    def waiter(subs: list[Any]) -> Any:
        ws = _rclpy.WaitSet(len(subs), 0, 0, 0, 0, 0, node.context.handle)

        def wait_take(timeout_ns: int) -> list[tuple[Any, bytes]]:
            ws.clear_entities()
            for s in subs:
                ws.add_subscription(s.handle)
            ws.wait(timeout_ns)
            ready = ws.get_ready_entities("subscription")
            got: list[tuple[Any, bytes]] = []
            for s in subs:
                if s.handle.pointer in ready:
                    while True:
                        with s.handle:
                            m = s.handle.take_message(s.msg_type, True)
                        if m is None:
                            break
                        got.append((s, m[0]))
            return got

        return wait_take

    def cpu() -> float:
        r = resource.getrusage(resource.RUSAGE_SELF)
        return r.ru_utime + r.ru_stime

    out: dict[str, Any] = {"role": role}
    if role == "plant":
        pub = node.create_publisher(PlantSampleBatch, SAMPLES.name, publisher_qos(SAMPLES))
        sub = node.create_subscription(
            TriggerStatus, STATUS.name, lambda _m: None, publisher_qos(STATUS), raw=True
        )
        wait_take = waiter([sub])
        give_up = time.monotonic() + 30
        while pub.get_subscription_count() < 2 and time.monotonic() < give_up:
            time.sleep(0.01)
        time.sleep(0.5)
        outs = np.zeros((n, 7))
        err = np.zeros(n)
        rel = np.zeros(n, bool)
        state = np.zeros(n, np.uint8)
        wall = n * PERIOD_NS * 1e-9
        sent: dict[int, float] = {}
        rtt: list[float] = []

        def answers(timeout_ns: int) -> None:
            for _s, data in wait_take(timeout_ns):
                k, _, _ = status_index_state(data)
                t = sent.pop(k, None)
                if t is not None:
                    rtt.append(time.monotonic() - t)

        publish_s = 0.0
        c0, t0 = cpu(), time.monotonic()
        for j in range(batches):
            due = t0 + (j + 1) * wall
            while (w := due - time.monotonic()) > 0:
                answers(int(w * 1e9))
            g = j * n
            msg = pack_plant_batch(g * PERIOD_NS, g, PERIOD_NS, outs, err, rel, state)
            tp = time.perf_counter()
            pub.publish(msg)
            publish_s += time.perf_counter() - tp
            sent[g + n - 1] = time.monotonic()
        t1, c1 = time.monotonic(), cpu()
        end = time.monotonic() + 1.0
        while sent and time.monotonic() < end:
            answers(10_000_000)
        r = np.array(rtt) * 1e6
        out.update(
            achieved_real_time_factor=seconds / (t1 - t0),
            cpu_us_per_message=(c1 - c0) / batches * 1e6,
            publish_us_per_message=publish_s / batches * 1e6,
            round_trip_us={
                "p50": float(np.percentile(r, 50)) if r.size else None,
                "p99": float(np.percentile(r, 99)) if r.size else None,
            },
            answered=len(rtt),
            messages=batches,
        )
    else:
        sub = node.create_subscription(
            PlantSampleBatch, SAMPLES.name, lambda _m: None, publisher_qos(SAMPLES), raw=True
        )
        subs = [sub]
        pub = None
        if role == "trigger":
            pub = node.create_publisher(TriggerStatus, STATUS.name, publisher_qos(STATUS))
        else:
            subs.append(
                node.create_subscription(
                    TriggerStatus, STATUS.name, lambda _m: None, publisher_qos(STATUS), raw=True
                )
            )
        wait_take = waiter(subs)
        got = 0
        c0: float | None = None
        last = time.monotonic() + 60
        while got < batches and time.monotonic() < last:
            for s, data in wait_take(200_000_000):
                if c0 is None:
                    c0 = cpu()
                if s is not sub:
                    continue
                got += 1
                if pub is not None:
                    b = unpack_plant_batch(data)
                    b.floats[3].tolist()
                    k = b.first_sample_index + b.count - 1
                    pub.publish(pack_trigger_status(b.stamp_ns, k, 0, 0.0, 0, 0, 0, k + 1))
        c1 = cpu()
        out.update(cpu_us_per_message=(c1 - (c0 or c1)) / max(got, 1) * 1e6, received=got)
        time.sleep(1.5)  # the plant collects the last answers
    print(json.dumps(out), flush=True)
    node.destroy_node()
    rclpy.shutdown()


def parts(repeat: int = 2000) -> dict[str, float]:
    """What one rclpy call costs here, in one process, us per call: a wait on a wait set
    of two subscriptions with nothing to do (the executor's step), a take from an empty
    subscription (a poll), a publish of a 10-sample batch with no reader, and the
    suite's pack / unpack of that batch."""
    import rclpy
    from psmeid_msgs.msg import PlantSampleBatch
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

    from psmeid_ros.bag.cdr import pack_plant_batch, unpack_plant_batch
    from psmeid_ros.interfaces.topics import SAMPLES
    from psmeid_ros.ros.launch import private_domain
    from psmeid_ros.ros.qos import publisher_qos

    out: dict[str, float] = {}
    with private_domain():
        ctx = rclpy.Context()
        rclpy.init(context=ctx)
        try:
            node = rclpy.create_node("floor_parts", context=ctx)
            qos = publisher_qos(SAMPLES)
            a = node.create_subscription(
                PlantSampleBatch, "/floor/a", lambda _m: None, qos, raw=True
            )
            b = node.create_subscription(
                PlantSampleBatch, "/floor/b", lambda _m: None, qos, raw=True
            )
            pub = node.create_publisher(PlantSampleBatch, "/floor/c", qos)
            ws = _rclpy.WaitSet(2, 0, 0, 0, 0, 0, ctx.handle)
            n = 10
            data = pack_plant_batch(
                0,
                0,
                PERIOD_NS,
                np.zeros((n, 7)),
                np.zeros(n),
                np.zeros(n, bool),
                np.zeros(n, np.uint8),
            )

            def timed(fn: Any) -> float:
                fn()
                t0 = time.perf_counter()
                for _ in range(repeat):
                    fn()
                return (time.perf_counter() - t0) / repeat * 1e6

            def wait0() -> None:
                ws.clear_entities()
                ws.add_subscription(a.handle)
                ws.add_subscription(b.handle)
                ws.wait(0)

            def take() -> None:
                with a.handle:
                    a.handle.take_message(a.msg_type, True)

            out["wait_on_two_subscriptions_us"] = timed(wait0)
            out["take_from_empty_subscription_us"] = timed(take)
            out["publish_batch_no_reader_us"] = timed(lambda: pub.publish(data))
            out["pack_batch_us"] = timed(
                lambda: pack_plant_batch(
                    0,
                    0,
                    PERIOD_NS,
                    np.zeros((n, 7)),
                    np.zeros(n),
                    np.zeros(n, bool),
                    np.zeros(n, np.uint8),
                )
            )
            out["unpack_batch_us"] = timed(lambda: unpack_plant_batch(data))
            node.destroy_node()
        finally:
            rclpy.shutdown(context=ctx)
    return out


def floor(sizes: tuple[int, ...] = (10, 20, 50), seconds: float = 1.0) -> list[dict[str, Any]]:
    """One three-process run per batch size N; a row per N."""
    from psmeid_ros.ros.launch import private_domain

    rows = []
    for n in sizes:
        with private_domain() as domain:
            env = {
                **os.environ,
                "ROS_DOMAIN_ID": str(domain),
                "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
            }
            procs = {
                role: subprocess.Popen(
                    [sys.executable, __file__, "--role", role, str(n), str(seconds)],
                    env=env,
                    stdout=subprocess.PIPE,
                    text=True,
                )
                for role in ("logger", "trigger", "plant")
            }
            res = {}
            try:
                for role, p in procs.items():
                    try:
                        stdout, _ = p.communicate(timeout=120)
                    except subprocess.TimeoutExpired:
                        res[role] = {"error": "no answer within 120 s (killed)"}
                        continue
                    lines = [ln for ln in stdout.splitlines() if ln.startswith("{")]
                    res[role] = (
                        json.loads(lines[-1]) if lines else {"error": f"exit {p.returncode}"}
                    )
            finally:
                for p in procs.values():  # none may outlive its row (a spinning one would
                    if p.poll() is None:  # load the machine for every later measurement)
                        p.kill()
                        p.wait()
        plant = res["plant"]
        rows.append(
            {
                "samples_per_message": n,
                "messages_per_s": 100_000 / n,
                "achieved_real_time_factor": plant.get("achieved_real_time_factor"),
                "round_trip_us": plant.get("round_trip_us"),
                "answered": plant.get("answered"),
                "messages": plant.get("messages"),
                "cpu_us_per_message": {r: res[r].get("cpu_us_per_message") for r in res},
                "plant_publish_us_per_message": plant.get("publish_us_per_message"),
                "cpu_share_of_two_cores": sum(
                    (res[r].get("cpu_us_per_message") or 0.0) for r in res
                )
                * (100_000 / n)
                * 1e-6
                / 2,
            }
        )
        print(json.dumps(rows[-1]), flush=True)
    return rows


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--role":
        _role(sys.argv[2], int(sys.argv[3]), float(sys.argv[4]))
    else:
        print(json.dumps(parts()))
        floor()
