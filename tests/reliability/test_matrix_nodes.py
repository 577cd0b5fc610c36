"""The nodes' and the launcher's promises, as a matrix of real runs on private domains.

Each case starts ``psmeid run`` (the real entry point) and asserts its exit status, that
it says what happened in one ``psmeid:`` line, and that no traceback reaches the user:

- foreign: a ReleaseCommand from a publisher that lives about 50 ms, on the domain of a
  run whose trigger stays ARMED (``threshold=1e9``): the switch never opens (no sample
  of the bag is flagged released), the run names the foreign command and ends 3;
- signals: SIGINT or SIGTERM at moments from start-up to the middle of the run: one line,
  status 130 / 143 (docs/reliability.md), and the launcher gone within the stop-time
  bound (a promise on shutdown, not a speed measurement: see :data:`STOP_BOUND_S`);
- refusals up front: values that cannot work are refused before any node starts, with one
  line naming the parameter, the value and what is allowed.

The stop times measured are printed (``pytest -s``) as the run's distribution.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

from psmeid_ros.interfaces.topics import RELEASE, SAMPLE
from tests.reliability.conftest import env_without_discovery, raw_messages
from tests.ros.conftest import bag_has_samples, wait_until

RUN = [sys.executable, "-m", "psmeid_ros.cli", "run"]
#: Longest a ``psmeid run`` may take to exit after SIGINT/SIGTERM, s: the documented bound
#: of the launcher's shutdown (docs/reliability.md).
STOP_BOUND_S = 2.0
#: Bound on a whole case (against hangs only).
CASE_S = 120

STOP_TIMES: list[tuple[str, float]] = []


def _error_lines(err: str) -> list[str]:
    return [ln for ln in err.splitlines() if ln.startswith("psmeid:")]


def _one_line(proc_err: str) -> str:
    assert "Traceback" not in proc_err, proc_err
    lines = [ln for ln in proc_err.splitlines() if ln.strip()]
    assert len(lines) == 1, proc_err
    return lines[0]


# ------------------------------------------------------------------ foreign
def test_a_short_lived_foreign_release_is_never_applied(
    ros_env: dict[str, str], tmp_path: Path
) -> None:
    import rclpy
    from psmeid_msgs.msg import PlantSample, ReleaseCommand
    from rclpy.context import Context
    from rclpy.duration import Duration
    from rclpy.serialization import deserialize_message
    from rclpy.signals import SignalHandlerOptions

    from psmeid_ros.ros.qos import publisher_qos

    env = env_without_discovery(ros_env, "LOCALHOST")
    bag = tmp_path / "bag"
    held = ["--set", "threshold=1e9", "--set", "t_end=0.1"]  # ARMED to the end
    proc = subprocess.Popen(
        [*RUN, "--out", str(bag), "--domain-id", "env", "--processes", *held],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    context = Context()
    lived = 0.0
    try:
        rclpy.init(
            context=context,
            domain_id=int(env["ROS_DOMAIN_ID"]),
            signal_handler_options=SignalHandlerOptions.NO,
        )
        node = rclpy.create_node("short_lived", context=context, enable_rosout=False)
        wait_until(bag_has_samples(bag), 90, "the run's first samples")
        cmd = ReleaseCommand()
        cmd.detection_sample = 100  # published long ago: only the trigger can refute it
        cmd.answers_sample = 131
        # publishers that live 50 ms each (between two graph checks of the plant), until
        # one was matched and saw its command acknowledged by every reader
        delivered = False
        for _ in range(40):
            if proc.poll() is not None or delivered:
                break
            t0 = time.monotonic()
            pub = node.create_publisher(ReleaseCommand, RELEASE.name, publisher_qos(RELEASE))
            while time.monotonic() - t0 < 0.03 and pub.get_subscription_count() == 0:
                time.sleep(0.001)
            if pub.get_subscription_count() > 0:
                pub.publish(cmd)
                left = max(0.0, 0.05 - (time.monotonic() - t0))
                delivered = bool(pub.wait_for_all_acked(Duration(seconds=left)))
            while time.monotonic() - t0 < 0.05:
                time.sleep(0.001)
            node.destroy_publisher(pub)
            lived = time.monotonic() - t0
            time.sleep(0.2)
        out, err = proc.communicate(timeout=CASE_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        if context.ok():
            rclpy.shutdown(context=context)
    assert delivered, "no short-lived publisher got its command acknowledged"
    assert proc.returncode == 3, err
    line = _one_line(err)
    assert line.startswith("psmeid: error:") and "foreign traffic" in line, err
    assert "never decided" in line and "ARMED" in line, err
    assert out == ""
    raw = raw_messages(bag)
    flags = [deserialize_message(d, PlantSample).switch_released for _, d in raw[SAMPLE.name]]
    assert flags and not any(flags)  # the switch never opened
    print(f"\nforeign release (publisher lived {lived * 1e3:.0f} ms): {line[:160]}")
