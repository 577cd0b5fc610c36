"""Single nodes started for real: bad parameters, a missing trigger, missing peers."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from psmeid_ros.bag import read_run, verify_crcs
from psmeid_ros.bag.writer import BagWriter
from tests.ros.conftest import PARAMS, Node

BASE = ["--params-file", str(PARAMS)]


@pytest.mark.parametrize(
    ("node", "override", "key", "value"),
    [
        ("plant", "mode:=fast", "mode", "'fast'"),
        ("plant", "dt:=-1.0", "dt", "-1.0"),
        ("trigger", "threshold:=-2.0", "threshold", "-2.0"),
        ("logger", "chunk_size:=10", "chunk_size", "10"),
    ],
)
def test_bad_parameter_stops_the_node_with_one_clear_line(
    ros_env: dict[str, str],
    start_node: Callable[..., Node],
    tmp_path: Path,
    node: str,
    override: str,
    key: str,
    value: str,
) -> None:
    extra = ["-p", f"bag_path:={tmp_path / 'bag'}"] if node == "logger" else []
    proc = start_node(node, [*BASE, *extra, "-p", override], ros_env)
    assert proc.wait(timeout=30) == 2
    err = proc.stderr
    assert "Traceback" not in err
    (line,) = [ln for ln in err.splitlines() if ": error: " in ln]
    assert line.startswith(f"psmeid_{node}: error: parameter '{key}' = {value}")
    assert "allowed" in line
    assert not (tmp_path / "bag").exists() or node != "logger"


def test_logger_refuses_to_overwrite_a_bag(
    ros_env: dict[str, str], start_node: Callable[..., Node], tmp_path: Path
) -> None:
    BagWriter(tmp_path / "old").close()
    before = (tmp_path / "old" / "metadata.yaml").read_text()
    proc = start_node("logger", [*BASE, "-p", f"bag_path:={tmp_path / 'old'}"], ros_env)
    assert proc.wait(timeout=30) == 2
    assert "already exists" in proc.stderr and "Traceback" not in proc.stderr
    assert (tmp_path / "old" / "metadata.yaml").read_text() == before


def test_missing_trigger_in_lockstep_is_a_clear_fault(
    ros_env: dict[str, str], start_node: Callable[..., Node], tmp_path: Path
) -> None:
    bag = tmp_path / "fault"
    logger = start_node("logger", [*BASE, "-p", f"bag_path:={bag}"], ros_env)
    plant = start_node(
        "plant", [*BASE, "-p", "wait_for_peers:=1", "-p", "status_timeout:=0.5"], ros_env
    )
    assert plant.wait(timeout=60) == 3
    assert "no trigger status for sample 0 within status_timeout = 0.5 s" in plant.stderr
    assert "Traceback" not in plant.stderr
    # the logger saw the fault sample, closed the bag and ended by itself
    assert logger.wait(timeout=30) == 0
    run = read_run(bag)
    assert run.faulted and not run.complete
    np.testing.assert_array_equal(run.sample_index, [0, 1])
    assert run.plant_state.tolist() == [0, 2]
    assert verify_crcs(bag) == sum(run.topic_counts.values())


def test_missing_peers_end_the_plant_with_a_fault(
    ros_env: dict[str, str], start_node: Callable[..., Node]
) -> None:
    plant = start_node("plant", [*BASE, "-p", "peer_timeout:=0.5"], ros_env)
    assert plant.wait(timeout=60) == 3
    assert "only 0 of 2 subscriber(s) of /psmeid/plant/sample" in plant.stderr
    assert "Traceback" not in plant.stderr


def test_run_command_rejects_bad_input_before_starting(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from psmeid_ros.cli import main

    cases = [
        (["--set", "threshold=0"], "parameter 'threshold' = 0"),
        (["--set", "detector_signal=pressure"], "parameter 'detector_signal' = 'pressure'"),
        (["--set", "wait_for_peers=-1"], "parameter 'wait_for_peers' = -1"),
        (["--set", "status_timeout=0"], "parameter 'status_timeout' = 0"),
        (["--set", "nope=1"], "parameter 'nope' = 1"),
        (["--mode", "paced", "--real-time-factor", "-1"], "parameter 'real_time_factor' = -1.0"),
    ]
    for extra, message in cases:
        assert main(["run", "--out", str(tmp_path / "b"), *extra]) == 2, extra
        err = capsys.readouterr().err
        assert err.startswith(f"psmeid: error: {message}"), err
        assert len(err.splitlines()) == 1
        assert not (tmp_path / "b").exists()
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "x").write_text("")
    assert main(["run", "--out", str(tmp_path / "b")]) == 2
    assert "already exists (use --overwrite" in capsys.readouterr().err


def test_rclpy_and_rosbags_serialize_identically() -> None:
    """The logger stores rclpy's bytes; the readers decode them with rosbags."""
    from psmeid_msgs.msg import PlantSample
    from rclpy.serialization import deserialize_message, serialize_message

    from psmeid_ros.bag.cdr import pack_plant_sample
    from psmeid_ros.bag.types import suite_typestore

    msg = PlantSample()
    msg.header.stamp.sec, msg.header.stamp.nanosec = 1, 230_000
    msg.header.frame_id = "hull"
    msg.sample_index = 123
    msg.tip_acceleration = -94.64
    msg.wave_force = 67.79
    msg.switch_released = True
    msg.local_error = 5.8e-9
    msg.plant_state = PlantSample.STATE_FINISHED
    raw = serialize_message(msg)
    ts = suite_typestore()
    other = ts.deserialize_cdr(raw, "psmeid_msgs/msg/PlantSample")
    assert other.tip_acceleration == -94.64 and other.sample_index == 123
    assert other.header.frame_id == "hull" and other.plant_state == 1
    again = bytes(ts.serialize_cdr(other, "psmeid_msgs/msg/PlantSample"))
    # same layout and length; only alignment padding may differ (rclpy leaves it unset)
    assert len(again) == len(raw)
    assert deserialize_message(again, PlantSample) == msg
    # the plant's packed bytes are what rclpy decodes to the same message
    packed = pack_plant_sample(
        1_000_230_000, 123, 0.0, 0.0, -94.64, 67.79, 0.0, 0.0, 0.0, True, 5.8e-9, 1
    )
    msg.header.frame_id = ""
    assert deserialize_message(packed, PlantSample) == msg
    assert len(packed) == len(serialize_message(msg))
