"""The live view in Foxglove (``--foxglove``), seen by the protocol's own JavaScript client.

Real runs (``psmeid run`` and ``psmeid replay``, the real command line, on a private ROS
domain) serve their topics on a free port; ``client.mjs`` (``@foxglove/ws-protocol`` under
node, installed by ``make setup``) connects, lists the channels, subscribes to each and
collects every message until the server closes. The run waits for it
(``--foxglove-wait``). What arrived is checked against the bag of the same run, read with
rosbags: each value equal to the recorded one at that sample, the stated decimation
stride, the state changes and the release command present. The bag's sample messages are
byte for byte those of the same run without ``--foxglove``.
"""

from __future__ import annotations

import json
import shutil
import signal
import socket
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest
from rosbags.highlevel import AnyReader

from psmeid_ros.bag.cdr import (
    pack_clock,
    pack_plant_batch,
    pack_plant_sample,
    pack_release_command,
    pack_trigger_status,
)
from psmeid_ros.live.core import LiveFeed, parse_address, stride_for
from tests.ros.conftest import PARAMS, REPO, isolated_env, psmeid

HERE = Path(__file__).resolve().parent
CLIENT = HERE / "client.mjs"
SAMPLE, SAMPLES, LOGGER_SAMPLE = (
    "/psmeid/plant/sample",
    "/psmeid/plant/samples",
    "/psmeid/logger/sample",
)
STATUS, RELEASE, CLOCK = "/psmeid/trigger/status", "/psmeid/trigger/release", "/clock"
LIVE = {SAMPLE, STATUS, RELEASE, CLOCK}
FLOATS = (
    "tip_displacement",
    "tip_velocity",
    "tip_acceleration",
    "wave_force",
    "damper_force",
    "spring_force",
    "damper_velocity",
    "local_error",
)


def _client_missing() -> str | None:
    if shutil.which("node") is None:
        return "node is not installed (Node.js 18+ and npm; then `make setup`)"
    if not (HERE / "node_modules" / "@foxglove" / "ws-protocol").is_dir():
        return "tests/foxglove/node_modules is missing: `make setup` runs `npm ci` there"
    return None


needs_client = pytest.mark.skipif(_client_missing() is not None, reason=str(_client_missing()))


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def served(args: list[str], env: dict[str, str], port: int) -> tuple[Any, dict[str, Any]]:
    """Run ``psmeid ARGS --foxglove 127.0.0.1:PORT --foxglove-wait 60`` and the client
    beside it; returns (the command's completed process, what the client collected)."""
    cmd = [
        sys.executable,
        "-m",
        "psmeid_ros.cli",
        *args,
        "--foxglove",
        f"127.0.0.1:{port}",
        "--foxglove-wait",
        "60",
    ]
    run = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        client = subprocess.run(
            ["node", str(CLIENT), f"ws://127.0.0.1:{port}", "60"],
            capture_output=True,
            text=True,
            timeout=150,
            check=False,
        )
        out, err = run.communicate(timeout=150)
    finally:
        if run.poll() is None:
            run.kill()
            run.wait()
    done = subprocess.CompletedProcess(cmd, run.returncode, out, err)
    assert done.returncode == 0, err
    assert client.returncode == 0, client.stderr
    return done, json.loads(client.stdout)


def bag_messages(bag: Path) -> dict[str, list[tuple[int, Any, bytes]]]:
    """topic -> [(log time, message, raw CDR)] of a bag, read with rosbags."""
    out: dict[str, list[tuple[int, Any, bytes]]] = {}
    with AnyReader([bag]) as reader:
        for conn, t, raw in reader.messages():
            out.setdefault(conn.topic, []).append((t, reader.deserialize(raw, conn.msgtype), raw))
    return out


def stamp(msg: Any) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def check_against_bag(got: dict[str, Any], bag: Path, stride: int) -> dict[str, list[Any]]:
    """Every live message equals the bag's message of the same sample, and the decimation is
    the one stated; returns the live bodies by topic."""
    channels = got["channels"]
    assert {c["topic"] for c in channels} == LIVE
    assert {(c["encoding"], c["schemaEncoding"]) for c in channels} == {("json", "jsonschema")}
    for c in channels:
        schema = json.loads(c["schema"])
        assert schema["type"] == "object" and "t" in schema["properties"]
    plant_doc = json.loads(next(c["schema"] for c in channels if c["topic"] == SAMPLE))
    said = "every sample" if stride == 1 else f"one sample in {stride} (sample_index % {stride}"
    assert said in plant_doc["description"]
    props = plant_doc["properties"]  # what a Plot panel reads: numbers, and a time
    assert {props[name]["type"] for name in FLOATS} == {"number"}
    assert props["switch_released"]["type"] == props["sample_index"]["type"] == "integer"
    assert props["t"]["type"] == "number" and "stamp" in props["header"]["properties"]

    live: dict[str, list[Any]] = {t: [] for t in LIVE}
    for m in got["messages"]:
        live[m["topic"]].append(m)
    rec = bag_messages(bag)
    per_sample = rec.get(SAMPLE) or rec[LOGGER_SAMPLE]  # a batched run: the logger's series
    samples = {int(msg.sample_index): msg for _, msg, _ in per_sample}

    # samples: each equal to the recorded one, the set the stated rule gives
    states = [int(samples[k].plant_state) for k in sorted(samples)]
    want = {k for k in samples if k % stride == 0 or k == 0 or states[k] != states[k - 1]}
    assert [m["body"]["sample_index"] for m in live[SAMPLE]] == sorted(want)
    assert want > {0, max(samples)}  # the first and the last (FINISHED) sample
    for m in live[SAMPLE]:
        body, msg = m["body"], samples[m["body"]["sample_index"]]
        for name in FLOATS:
            assert body[name] == getattr(msg, name), (name, body["sample_index"])
        assert body["switch_released"] == int(msg.switch_released)
        assert body["plant_state"] == msg.plant_state
        assert (
            int(m["logTime"])
            == stamp(msg)
            == body["header"]["stamp"]["sec"] * 10**9 + (body["header"]["stamp"]["nsec"])
        )
        assert body["t"] == stamp(msg) * 1e-9

    # statuses: the first of each window of `stride` samples, and every state change
    statuses = [msg for _, msg, _ in rec[STATUS]]
    want_status, window, state = [], -1, -1
    for msg in statuses:
        k, s = int(msg.sample_index), int(msg.state)
        if k // stride != window or s != state:
            want_status.append(msg)
        window, state = k // stride, s
    assert [m["body"]["sample_index"] for m in live[STATUS]] == [
        int(s.sample_index) for s in want_status
    ]
    for m, msg in zip(live[STATUS], want_status, strict=True):
        assert m["body"]["state"] == msg.state
        assert m["body"]["detector_value"] == msg.detector_value
        assert m["body"]["debounce_count"] == msg.debounce_count
    names = [m["body"]["state_name"] for m in live[STATUS]]
    assert "DETECTED" in names and names[-1] == "RELEASED"

    # the release command: the bag's, with every field
    (rel,) = [msg for _, msg, _ in rec[RELEASE]]
    (body,) = [m["body"] for m in live[RELEASE]]
    assert body["answers_sample"] == rel.answers_sample
    assert body["detection_sample"] == rel.detection_sample
    assert body["delay_samples"] == rel.delay_samples and body["delay"] == rel.delay
    assert body["t"] == stamp(rel) * 1e-9

    # /clock: recorded values, one per window of `stride` samples
    period = stamp(samples[1])
    clocks = {int(c.clock.sec) * 10**9 + int(c.clock.nanosec) for _, c, _ in rec[CLOCK]}
    got_clock = [
        m["body"]["clock"]["sec"] * 10**9 + m["body"]["clock"]["nsec"] for m in live[CLOCK]
    ]
    assert got_clock and set(got_clock) <= clocks
    windows = [ns // (period * stride) for ns in got_clock]
    assert windows == sorted(set(windows))
    return {t: [m["body"] for m in v] for t, v in live.items()}


def sample_bytes(bag: Path) -> list[bytes]:
    """The raw CDR of the plant's sample messages, in order."""
    rec = bag_messages(bag)
    return [raw for topic in (SAMPLE, SAMPLES) for _, _, raw in rec.get(topic, [])]


# ---------------------------------------------------------------------------- pure core
def test_stride_is_the_least_that_keeps_the_rate() -> None:
    assert stride_for(1e-5, 1.0, 1000.0) == 100
    assert stride_for(1e-5, 0.05, 1000.0) == 5
    assert stride_for(1e-5, 0.01, 1000.0) == 1
    assert stride_for(1e-5, 1.0, 300.0) == 334  # 100,000 / 300 = 333.3: 334 keeps under it


def test_feed_keeps_every_kth_sample_and_every_event() -> None:
    feed = LiveFeed(1000.0, 1.0, 10_000)  # 100 kHz samples at pace 1: one in 100
    kept = []
    for k in range(1001):
        state = 1 if k == 1000 else 0
        data = pack_plant_sample(k * 10_000, k, 0.0, 0.0, float(k), 0, 0, 0, 0, k > 40, 0, state)
        if feed.accept(SAMPLE, data):
            (msg,) = feed.convert(SAMPLE, data)
            kept.append(msg.body["sample_index"])
            assert msg.body["tip_acceleration"] == float(k) and msg.log_time_ns == k * 10_000
    assert kept == list(range(0, 1001, 100))
    statuses = [
        k
        for k in range(1001)
        if feed.accept(
            STATUS, pack_trigger_status(k * 10_000, k, int(k >= 7) + int(k >= 37), 0, 0, 0, 0, 0)
        )
    ]
    assert statuses == [0, 7, 37, *range(100, 1001, 100)]
    release = pack_release_command(70_000, 37, 7, 70_000, 30, 3e-4)
    assert feed.accept(RELEASE, release)
    (rel,) = feed.convert(RELEASE, release)
    assert rel.body["answers_sample"] == 37 and rel.body["delay"] == 3e-4
    clocks = [k for k in range(0, 1001, 10) if feed.accept(CLOCK, pack_clock(k * 10_000))]
    assert clocks == list(range(0, 1001, 100))


def test_feed_picks_a_batchs_samples_as_it_picks_single_ones() -> None:
    import numpy as np

    n = 25
    single, batched = LiveFeed(1000.0, 0.05, 10_000), LiveFeed(1000.0, 0.05, 10_000)
    want, got = [], []
    for first in range(0, 100, n):
        k = np.arange(first, first + n)
        floats = np.vstack([k * (i + 1.5) for i in range(8)]).astype(float)
        states = np.where(k == 99, 1, 0).astype(np.uint8)
        data = pack_plant_batch(
            first * 10_000, first, 10_000, floats[:7].T, floats[7], k > 50, states
        )
        assert batched.accept(SAMPLES, data)
        got += [m.body for m in batched.convert(SAMPLES, data)]
        for i in range(n):
            one = pack_plant_sample(
                int(k[i]) * 10_000,
                int(k[i]),
                *floats[:7, i],
                bool(k[i] > 50),
                floats[7, i],
                int(states[i]),
            )
            if single.accept(SAMPLE, one):
                want += [m.body for m in single.convert(SAMPLE, one)]
    assert got == want and [b["sample_index"] for b in got] == [*range(0, 100, 5), 99]


@pytest.mark.parametrize(
    ("value", "ok"),
    [("127.0.0.1:8765", True), ("[::1]:9000", True), ("localhost:1", True), ("8765", False),
     ("127.0.0.1:", False), (":8765", False), ("127.0.0.1:0", False), ("127.0.0.1:65536", False),
     ("127.0.0.1:http", False)],
)  # fmt: skip
def test_address_is_host_and_port_in_range(value: str, ok: bool) -> None:
    if ok:
        assert parse_address(value).port in (8765, 9000, 1)
    else:
        with pytest.raises(ValueError, match="--foxglove"):
            parse_address(value)


def test_a_path_after_foxglove_is_the_bag_not_the_address(tmp_path: Path) -> None:
    """``psmeid replay --foxglove BAG``: the default address, and BAG stays the positional;
    a word that is no path stays the address (and is refused there as one)."""
    from psmeid_ros.cli import build_parser
    from psmeid_ros.live.core import DEFAULT_ADDRESS
    from psmeid_ros.tools.live import default_address_before_path

    bag = str(tmp_path)
    argv = default_address_before_path(["replay", "--foxglove", bag])
    assert argv == ["replay", "--foxglove", DEFAULT_ADDRESS, bag]
    args = build_parser().parse_args(argv)
    assert (args.foxglove, args.bag) == (DEFAULT_ADDRESS, bag)
    assert default_address_before_path(["run", "--foxglove", "8765"])[-1] == "8765"
    assert default_address_before_path(["run", "--foxglove"]) == ["run", "--foxglove"]


def test_live_modules_do_not_import_rclpy() -> None:
    """The core, the server and the options load without rclpy (the nodes' readers in
    psmeid_ros.ros.live_tap are the only rclpy part)."""
    code = (
        "import sys, psmeid_ros.live.core, psmeid_ros.live.server, psmeid_ros.tools.live\n"
        "print(','.join(m for m in sys.modules if m.startswith(('rclpy', 'rosidl'))))"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert proc.stdout.strip() == ""


# ---------------------------------------------------------------------------- refusals
def test_bad_address_is_refused_in_one_line_before_anything_starts(tmp_path: Path) -> None:
    taken = socket.socket()
    taken.bind(("127.0.0.1", 0))
    taken.listen()
    busy = f"127.0.0.1:{taken.getsockname()[1]}"
    try:
        with isolated_env(tmp_path / "roslog") as env:
            for value, allowed in [
                (busy, "Address already in use"),
                ("no-such-host.invalid:8765", "HOST:PORT this machine can listen on"),
                ("127.0.0.1:70000", "PORT in 1-65535"),
                ("8765", "HOST:PORT"),
            ]:
                bag = tmp_path / "bag"
                proc = psmeid(["run", "--out", str(bag), "--foxglove", value], env, timeout=60)
                assert proc.returncode == 2, proc.stderr
                lines = proc.stderr.strip().splitlines()
                assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
                assert "'--foxglove'" in lines[0] and repr(value) in lines[0], lines[0]
                assert allowed in lines[0], lines[0]
                assert not bag.exists()  # nothing started, nothing written
            proc = psmeid(["run", "--out", str(bag), "--foxglove", "--foxglove-rate", "0"], env)
            assert proc.returncode == 2 and "'--foxglove-rate' = 0.0" in proc.stderr
            replay = ["replay", str(REPO / "bags" / "psmeid"), "--foxglove", "127.0.0.1:0"]
            proc = psmeid(replay, env)
            assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1
            assert "parameter '--foxglove' = '127.0.0.1:0' is invalid" in proc.stderr
            proc = psmeid(["run", "--out", str(bag), "--foxglove-wait", "5"], env)
            assert proc.returncode == 2 and "allowed only with --foxglove" in proc.stderr
            assert not bag.exists()
    finally:
        taken.close()


def port_is_free(port: int) -> bool:
    with socket.socket() as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
        return True


@contextmanager
def _cli(cmd: list[str], env: dict[str, str]) -> Iterator[subprocess.Popen[str]]:
    """``psmeid <cmd>`` started with its stderr piped; killed if a test leaves it running."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "psmeid_ros.cli", *cmd], env=env, stderr=subprocess.PIPE, text=True
    )
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_sigint_while_waiting_for_a_client_ends_at_once(tmp_path: Path) -> None:
    port = free_port()
    with isolated_env(tmp_path / "roslog") as env:
        bag = tmp_path / "bag"
        cmd = ["run", "--out", str(bag), "--foxglove", f"127.0.0.1:{port}", "--foxglove-wait", "60"]
        with _cli(cmd, env) as proc:
            assert proc.stderr is not None
            lines = [proc.stderr.readline() for _ in range(2)]
            assert "waiting up to 60 s (--foxglove-wait)" in lines[1], lines
            assert not port_is_free(port)  # listening
            proc.send_signal(signal.SIGINT)
            rest = proc.communicate(timeout=30)[1]
    assert proc.returncode == 130, rest
    assert rest.strip() == "psmeid: interrupted" and port_is_free(port)
    assert not bag.exists()


def test_sigint_mid_run_stops_the_server_with_the_run(tmp_path: Path) -> None:
    from tests.ros.conftest import bag_has_samples, wait_until

    port = free_port()
    with isolated_env(tmp_path / "roslog") as env:
        bag = tmp_path / "bag"
        slow = ["--mode", "paced", "--real-time-factor", "0.0005", "--in-process"]
        cmd = ["run", "--out", str(bag), *slow, "--foxglove", f"127.0.0.1:{port}"]
        with _cli(cmd, env) as proc:
            wait_until(bag_has_samples(bag), 60, "the run's first samples in the bag")
            assert not port_is_free(port)
            proc.send_signal(signal.SIGINT)
            err = proc.communicate(timeout=30)[1]
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1] == f"psmeid: interrupted; bag closed at {bag}"
    assert "Traceback" not in err and port_is_free(port)


# ---------------------------------------------------------------------------- real runs
@pytest.fixture(scope="module")
def lockstep(
    tmp_path_factory: pytest.TempPathFactory,
) -> Iterator[tuple[Path, dict[str, Any], str]]:
    """A lockstep run, a process per node (the live view reads through the middleware), one
    sample in 10 (--foxglove-rate 10000 at pace 1)."""
    if _client_missing() is not None:
        pytest.skip(str(_client_missing()))
    tmp = tmp_path_factory.mktemp("live-lockstep")
    with isolated_env(tmp / "roslog") as env:
        bag = tmp / "bag"
        args = ["run", "--params", str(PARAMS), "--out", str(bag), "--json"]
        done, got = served([*args, "--processes", "--foxglove-rate", "10000"], env, free_port())
    yield bag, got, done.stdout


@needs_client
def test_run_processes_serves_the_bags_values(lockstep: tuple[Path, dict[str, Any], str]) -> None:
    bag, got, stdout = lockstep
    assert got["server"]["name"] == "psmeid"
    live = check_against_bag(got, bag, stride=10)
    report = json.loads(stdout)["foxglove"]
    assert report["stride"] == 10
    assert report["sent"] == {t: len(v) for t, v in live.items()}


@needs_client
def test_run_processes_bag_is_the_same_without_the_live_view(
    lockstep: tuple[Path, dict[str, Any], str], tmp_path: Path
) -> None:
    bag, _, _ = lockstep
    with isolated_env(tmp_path / "roslog") as env:
        plain = tmp_path / "plain"
        proc = psmeid(["run", "--params", str(PARAMS), "--out", str(plain), "--processes"], env)
    assert proc.returncode == 0, proc.stderr
    with_live, without = sample_bytes(bag), sample_bytes(plain)
    assert len(with_live) == 1001 and with_live == without


@needs_client
def test_run_in_process_paced_serves_the_bags_values(tmp_path: Path) -> None:
    """Paced at real-time factor 0.05 in one process (the bus: batches of 25): one sample
    in 5 at the default 1000 samples per wall second; the bag's samples equal those of the
    same run without the live view."""
    paced = ["--mode", "paced", "--real-time-factor", "0.05", "--in-process"]
    with isolated_env(tmp_path / "roslog") as env:
        bag, plain = tmp_path / "bag", tmp_path / "plain"
        base = ["run", "--params", str(PARAMS), *paced]
        done, got = served([*base, "--out", str(bag)], env, free_port())
        proc = psmeid([*base, "--out", str(plain)], env)
    assert proc.returncode == 0, proc.stderr
    assert "one sample in 5" in done.stderr
    check_against_bag(got, bag, stride=5)
    with_live = sample_bytes(bag)
    assert len(with_live) == 41 and with_live == sample_bytes(plain)  # 1001 samples / 25


@needs_client
def test_replay_serves_the_replayed_values(
    lockstep: tuple[Path, dict[str, Any], str], tmp_path: Path
) -> None:
    """A replay at rate 0.5: one sample in 50 (100 kHz x 0.5 / 1000)."""
    bag, _, _ = lockstep
    with isolated_env(tmp_path / "roslog") as env:
        args = ["replay", str(bag), "--rate", "0.5", "--delay", "0", "--json"]
        done, got = served(args, env, free_port())
    check_against_bag(got, bag, stride=50)
    assert json.loads(done.stdout)["foxglove"]["stride"] == 50
