"""The nodes' and the launcher's promises, as a matrix of real runs on private domains.

Each case starts ``psmeid run`` (the real entry point) and asserts its exit status, that
it says what happened in one ``psmeid:`` line, and that no traceback reaches the user:

- foreign: a ReleaseCommand from a publisher that lives about 50 ms, on the domain of a
  run whose trigger stays ARMED (``threshold=1e9``): the switch never opens (no sample
  of the bag is flagged released), the run names the foreign command and ends 3;
- signals: SIGINT or SIGTERM at moments from start-up to the middle of the run, and to a
  one-process run with a large bag (:data:`BIG_BAG_BYTES`): one line, status 130 / 143
  (docs/reliability.md), the bag closed and intact, and the launcher gone within the
  stop-time bound (a promise on shutdown, not a speed measurement: see
  :data:`STOP_BOUND_S`);
- refusals up front: values that cannot work are refused before any node starts, with one
  line naming the parameter, the value and what is allowed;
- ``--timeout`` in one process (lockstep and paced), a node stopped mid-run, a plant
  fault before sample 0 (in one process and in three): one line naming what happened.

The stop times measured are printed (``pytest -s``) as the run's distribution.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from psmeid_ros.interfaces.topics import RELEASE, SAMPLE
from tests.reliability.conftest import (
    CASE_S,
    RUN,
    domain_node,
    env_without_discovery,
    raw_messages,
)
from tests.reliability.conftest import one_line as _one_line
from tests.ros.conftest import bag_has_samples, wait_until

#: Longest a ``psmeid run`` may take to exit after SIGINT/SIGTERM, s: the documented bound
#: of the launcher's shutdown (docs/reliability.md).
STOP_BOUND_S = 2.0

#: (case, s from the signal to the end of the suite) of every signal case run here
STOP_TIMES: list[tuple[str, float]] = []


# ------------------------------------------------------------------ foreign
#: Whole runs tried until one short-lived publisher's command reached the plant (the plant
#: names it in its refusal). A run whose graph checks saw the publisher first ends
#: (correctly) before any command reached the plant; every run is checked either way.
FOREIGN_RUNS = 6


def _foreign_run(env: dict[str, str], bag: Path) -> tuple[bool, int, str, str, float]:
    """One held run with short-lived foreign publishers: (acked, status, out, err, lived)."""
    from psmeid_msgs.msg import ReleaseCommand
    from rclpy.duration import Duration

    from psmeid_ros.ros.qos import publisher_qos

    held = ["--set", "threshold=1e9", "--set", "t_end=0.5"]  # ARMED to the end
    proc = subprocess.Popen(
        [*RUN, "--out", str(bag), "--domain-id", "env", "--processes", *held],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    lived = 0.0
    delivered = False
    try:
        with domain_node(env, "short_lived") as node:
            wait_until(bag_has_samples(bag), 90, "the run's first samples")
            cmd = ReleaseCommand()
            cmd.detection_sample = 100  # published long ago: only the trigger can refute it
            cmd.answers_sample = 131
            # publishers that live 60 ms each (between two graph checks of the plant),
            # until one was matched by both readers of the topic (the plant and the
            # logger) and saw its command acknowledged by them
            for _ in range(80):
                if proc.poll() is not None or delivered:
                    break
                t0 = time.monotonic()
                pub = node.create_publisher(ReleaseCommand, RELEASE.name, publisher_qos(RELEASE))
                while time.monotonic() - t0 < 0.045 and pub.get_subscription_count() < 2:
                    time.sleep(0.001)
                if pub.get_subscription_count() >= 2:
                    pub.publish(cmd)
                    left = max(0.0, 0.06 - (time.monotonic() - t0))
                    delivered = bool(pub.wait_for_all_acked(Duration(seconds=left)))
                while time.monotonic() - t0 < 0.06:
                    time.sleep(0.001)
                node.destroy_publisher(pub)
                lived = time.monotonic() - t0
                time.sleep(0.2)
            out, err = proc.communicate(timeout=CASE_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return delivered, proc.returncode, out, err, lived


def test_a_short_lived_foreign_release_is_never_applied(
    ros_env: dict[str, str], tmp_path: Path
) -> None:
    from psmeid_msgs.msg import PlantSample
    from rclpy.serialization import deserialize_message

    env = env_without_discovery(ros_env, "LOCALHOST")
    seen: list[str] = []
    for k in range(FOREIGN_RUNS):
        bag = tmp_path / f"bag{k}"
        delivered, status, out, err, lived = _foreign_run(env, bag)
        # every run: refused in one line naming the foreign traffic, the switch never open
        assert status == 3, err
        line = _one_line(err)
        assert line.startswith("psmeid: error:") and "foreign traffic" in line, err
        assert out == ""
        raw = raw_messages(bag)
        flags = [deserialize_message(d, PlantSample).switch_released for _, d in raw[SAMPLE.name]]
        assert flags and not any(flags)  # the switch never opened
        # the command reached the plant when the plant itself refused it, by the trigger's
        # own status for the commanded sample
        refused_by_plant = "never decided" in line and "ARMED" in line
        seen.append(f"run {k}: acked={delivered} lived {lived * 1e3:.0f} ms: {line[:110]}")
        if refused_by_plant:
            break
    print("\nforeign release:\n  " + "\n  ".join(seen))
    assert refused_by_plant, "no foreign command reached the plant:\n" + "\n".join(seen)


# ---------------------------------------------------------------- refusals
def _other_cpu() -> int:
    return max(os.sched_getaffinity(0)) + 1


REFUSED = {
    "cpu_affinity": (["--set", f"cpu_affinity={_other_cpu()}"], "'cpu_affinity'"),
    "delay_samples": (["--set", "delay_samples=1000000"], "'delay_samples' = 1000000"),
    "out-newline": (["--out-suffix", "a\nb"], "line break"),
    "set-and-p": (["--set", "threshold=3", "--ros-args", "-p", "threshold:=50.0"], "one value"),
    "set-and-p-damper": (["--set", "damper=none", "--ros-args", "-p", "damper:=psmeid"], "once"),
    "set-twice": (["--set", "threshold=3", "--set", "threshold=4"], "'threshold' = 4"),
}


@pytest.mark.parametrize("case", sorted(REFUSED))
def test_refused_up_front_in_one_line(case: str, ros_env: dict[str, str], tmp_path: Path) -> None:
    extra, needle = REFUSED[case]
    out = str(tmp_path / "bag")
    if extra[:1] == ["--out-suffix"]:
        out, extra = out + extra[1], []
    proc = subprocess.run(
        [*RUN, "--out", out, "--domain-id", "env", *extra],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=CASE_S,
        check=False,
    )
    assert proc.returncode == 2, proc.stderr
    line = _one_line(proc.stderr)
    assert line.startswith("psmeid: error:") and needle in line, line
    assert not any(tmp_path.iterdir()), "nothing written for a refused run"
    print(f"\n{case}: {line[:150]}")


# ------------------------------------------------------------------ bounds
@pytest.mark.parametrize("mode", ["lockstep", "paced"])
def test_timeout_stops_a_run_in_one_process(
    mode: str, ros_env: dict[str, str], tmp_path: Path
) -> None:
    # lockstep t_end=50 s (5,000,001 samples: at 200k-500k samples/s, 10 s or more) or
    # paced at a hundredth of real time (100 s): --timeout 3 must end it
    slow = ["--set", "t_end=50"] if mode == "lockstep" else ["--set", "t_end=1"]
    slow += ["--mode", mode, *(["--real-time-factor", "0.01"] if mode == "paced" else [])]
    bag = str(tmp_path / "bag")
    proc = subprocess.run(
        [*RUN, "--out", bag, "--domain-id", "env", "--in-process", "--timeout", "3", *slow],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=CASE_S,
        check=False,
    )
    assert proc.returncode == 2, proc.stderr
    line = _one_line(proc.stderr)
    assert line == "psmeid: error: the run did not end within --timeout 3 s", line


#: The "big" signal case: the bag holds this much when the signal comes, bytes (a
#: one-process lockstep run whose logger must not fall behind the plant: what it holds
#: unrecorded at the signal is recorded before the bag closes).
BIG_BAG_BYTES = 60_000_000


def _bag_bytes(bag: Path, at_least: int) -> Callable[[], bool]:
    mcap = bag / f"{bag.name}_0.mcap"
    return lambda: mcap.exists() and mcap.stat().st_size >= at_least


def _stop_time(
    env: dict[str, str], bag: Path, layout: str, sig: signal.Signals, at: str
) -> tuple[int, str, float]:
    """Start a long run, signal the launcher at ``at`` (a delay in s; "mid": once the bag
    holds samples; "big": once it holds BIG_BAG_BYTES); returns (status, stderr, s from the
    signal to the exit)."""
    t_end = "100" if at == "big" else "2"
    proc = subprocess.Popen(
        [*RUN, "--out", str(bag), "--domain-id", "env", layout, "--set", f"t_end={t_end}"],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        if at == "mid":
            wait_until(bag_has_samples(bag), 90, "the run's first samples")
        elif at == "big":
            wait_until(_bag_bytes(bag, BIG_BAG_BYTES), 600, f"a bag of {BIG_BAG_BYTES} bytes")
        else:
            time.sleep(float(at))
        t = time.monotonic()
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=CASE_S)
        return proc.returncode, err, time.monotonic() - t
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


SIGNAL_CASES = [
    ("--processes", signal.SIGINT, "0.3"),
    ("--processes", signal.SIGTERM, "1.0"),
    ("--processes", signal.SIGINT, "mid"),
    ("--processes", signal.SIGTERM, "mid"),
    ("--in-process", signal.SIGINT, "mid"),
    ("--in-process", signal.SIGTERM, "mid"),
    ("--in-process", signal.SIGINT, "big"),
]


@pytest.mark.parametrize(("layout", "sig", "at"), SIGNAL_CASES)
def test_a_signal_at_any_moment_ends_the_run_in_one_line_within_the_bound(
    layout: str, sig: signal.Signals, at: str, ros_env: dict[str, str], tmp_path: Path
) -> None:
    code, err, took = _stop_time(ros_env, tmp_path / "bag", layout, sig, at)
    STOP_TIMES.append((f"{layout} {sig.name} at {at}", took))
    print(f"\n{layout} {sig.name} at {at}: status {code}, exit {took:.2f} s after the signal")
    assert code == 130, err
    line = _one_line(err)
    assert line.startswith("psmeid: interrupted"), line
    assert took <= STOP_BOUND_S, f"{took:.2f} s from {sig.name} to exit"
    if at in ("mid", "big"):
        raw = raw_messages(tmp_path / "bag")  # closed and intact: every CRC checks
        assert raw.get(SAMPLE.name) or raw.get("/psmeid/plant/samples")


NODE_SIGNAL_CASES = [
    ("psmeid_trigger", signal.SIGTERM),
    ("psmeid_logger", signal.SIGINT),
    ("psmeid_plant", signal.SIGTERM),
]


@pytest.mark.parametrize(("node", "sig"), NODE_SIGNAL_CASES)
def test_a_node_stopped_mid_run_ends_the_suite_within_the_bound(
    node: str, sig: signal.Signals, ros_env: dict[str, str], tmp_path: Path
) -> None:
    from tests.reliability.conftest import alive, descendants

    bag = tmp_path / "bag"
    proc = subprocess.Popen(
        [*RUN, "--out", str(bag), "--domain-id", "env", "--processes", "--set", "t_end=2"],
        env=ros_env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    module = {
        "psmeid_trigger": "trigger_node",
        "psmeid_logger": "logger_node",
        "psmeid_plant": "plant_node",
    }[node]
    try:
        wait_until(bag_has_samples(bag), 90, "the run's first samples")
        kids = descendants(proc.pid)
        target = [p for p in kids if module in Path(f"/proc/{p}/cmdline").read_text()]
        assert len(target) == 1, kids
        t = time.monotonic()
        os.kill(target[0], sig)
        _, err = proc.communicate(timeout=CASE_S)
        took = time.monotonic() - t
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    STOP_TIMES.append((f"{node} {sig.name}", took))
    print(f"\n{node} {sig.name}: status {proc.returncode}, suite gone {took:.2f} s after it")
    assert proc.returncode == 3, err
    line = _one_line(err)
    assert line.startswith("psmeid: error:") and node in line, line
    assert not alive(kids), "a node outlived the launcher"
    assert took <= STOP_BOUND_S, f"{took:.2f} s from {sig.name} to {node} to the suite's end"


# ------------------------------------------------------- messages that mislead
@pytest.mark.parametrize("layout", ["--in-process", "--processes"])
def test_a_plant_fault_before_sample_0_is_the_one_line(
    layout: str, ros_env: dict[str, str], tmp_path: Path
) -> None:
    lonely = ["--set", "wait_for_peers=64", "--set", "peer_timeout=2"]
    proc = subprocess.run(
        [*RUN, "--out", str(tmp_path / "bag"), "--domain-id", "env", layout, *lonely],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=CASE_S,
        check=False,
    )
    assert proc.returncode == 3, proc.stderr
    line = _one_line(proc.stderr)
    assert line.startswith("psmeid: error: psmeid_plant: fault: only "), line
    assert "peer_timeout = 2 s" in line, line


#: The cases the distribution runs by itself when no signal case ran before it (the file's
#: test alone, or selected with -k).
OWN_STOP_CASES = [("--processes", signal.SIGTERM, "mid"), ("--in-process", signal.SIGINT, "mid")]


def test_stop_time_distribution(ros_env: dict[str, str], tmp_path: Path) -> None:
    """The stop times of this session's signal cases, or of its own two runs if none ran:
    printed as the distribution, each within the bound."""
    if not STOP_TIMES:
        for k, (layout, sig, at) in enumerate(OWN_STOP_CASES):
            code, err, took = _stop_time(ros_env, tmp_path / f"bag{k}", layout, sig, at)
            assert code == 130, err
            assert _one_line(err).startswith("psmeid: interrupted"), err
            STOP_TIMES.append((f"{layout} {sig.name} at {at}", took))
    times = sorted(t for _, t in STOP_TIMES)
    print(
        f"\nstop times over {len(times)} signal cases: min {times[0]:.2f} s, median "
        f"{times[len(times) // 2]:.2f} s, max {times[-1]:.2f} s (bound {STOP_BOUND_S:g} s)"
    )
    assert times[-1] <= STOP_BOUND_S, STOP_TIMES
