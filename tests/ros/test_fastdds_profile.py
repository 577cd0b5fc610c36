"""The suite's Fast DDS profile: which file a process loads, and that a node really uses it.

A logger process started the suite's way (``python -m psmeid_ros.ros.logger_node``) maps a
shared-memory send segment of the profile's 4 MiB (Fast DDS's default is 512 KiB) and
prints no XML parser error; with a profile of the user's own in the environment that one
is loaded instead, and nothing of 4 MiB is mapped. A writer's heartbeat comes every 20 ms:
a sample is acknowledged by the logger's reader well within a second (Fast DDS's 3 s
default: about 3 s after the previous acknowledgement).
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from collections.abc import Callable
from pathlib import Path

from psmeid_ros.interfaces.topics import SUITE_TOPICS
from psmeid_ros.ros.fastdds import ENV, PROFILES, use_suite_profiles
from tests.ros.conftest import Node, probe_node, wait_until

NS = {"f": "http://www.eprosima.com"}
SEGMENT = 4 * 1024 * 1024
HEARTBEAT_NS = 20_000_000  # the writers' heartbeat period (Fast DDS's default: 3 s)


def test_profile_file_is_fast_dds_xml_with_the_documented_sizes() -> None:
    root = ET.parse(PROFILES).getroot()
    (shm,) = [
        d
        for d in root.iterfind(".//f:transport_descriptor", NS)
        if d.findtext("f:type", namespaces=NS) == "SHM"
    ]
    assert int(shm.findtext("f:segment_size", namespaces=NS) or 0) == SEGMENT
    assert int(shm.findtext("f:port_queue_capacity", namespaces=NS) or 0) == 16384
    (participant,) = root.iterfind(".//f:participant", NS)
    assert participant.get("is_default_profile") == "true"
    used = [t.text for t in participant.iterfind(".//f:userTransports/f:transport_id", NS)]
    declared = [t.text for t in root.iterfind(".//f:transport_descriptor/f:transport_id", NS)]
    assert used == declared and len(used) == 2  # shared memory and UDPv4, as the builtins
    (reader,) = root.iterfind(".//f:data_reader", NS)
    assert reader.get("is_default_profile") == "true"
    limit = int(reader.findtext(".//f:resourceLimitsQos/f:max_samples", namespaces=NS) or 0)
    # a reader's keep-last queue holds at most max_samples: the logger's depth must fit
    assert limit >= max(s.record_depth for s in SUITE_TOPICS) > 5000  # Fast DDS's default
    (writer,) = root.iterfind(".//f:data_writer", NS)
    assert writer.get("is_default_profile") == "true"
    period = writer.find("f:times/f:heartbeat_period", NS)
    assert period is not None
    sec, nsec = (int(period.findtext(f"f:{k}", namespaces=NS) or 0) for k in ("sec", "nanosec"))
    assert (sec, nsec) == (0, HEARTBEAT_NS)


def test_which_profile_a_process_loads() -> None:
    env: dict[str, str] = {}
    assert use_suite_profiles(env) == str(PROFILES) and env[ENV] == str(PROFILES)
    mine = {ENV: "/etc/my_profiles.xml"}
    assert use_suite_profiles(mine) == "/etc/my_profiles.xml" and len(mine) == 1
    other = {"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"}
    assert use_suite_profiles(other) is None and ENV not in other
    fast = {"RMW_IMPLEMENTATION": "rmw_fastrtps_cpp"}
    assert use_suite_profiles(fast) == str(PROFILES)


def _shm_mappings(pid: int) -> dict[str, int]:
    """Fast DDS shared-memory segments mapped by ``pid``: path -> bytes mapped."""
    sizes: dict[str, int] = {}
    for line in Path(f"/proc/{pid}/maps").read_text().splitlines():
        m = re.match(r"([0-9a-f]+)-([0-9a-f]+) \S+ \S+ \S+ \S+\s+(/dev/shm/fastdds_\w+)$", line)
        if m and not m[3].endswith("_el") and "port" not in m[3]:
            sizes[m[3]] = sizes.get(m[3], 0) + int(m[2], 16) - int(m[1], 16)
    return sizes


def _started_logger(
    start_node: Callable[..., Node], env: dict[str, str], bag: Path
) -> tuple[Node, dict[str, int]]:
    logger = start_node("logger", ["-p", f"bag_path:={bag}", "-p", "idle_timeout:=0.0"], env)
    wait_until(lambda: "recording" in logger.stderr, 30, "the logger to start")
    return logger, _shm_mappings(logger.proc.pid)


def test_a_suite_node_sends_from_the_profiles_segment(
    ros_env: dict[str, str], start_node: Callable[..., Node], tmp_path: Path
) -> None:
    env = {k: v for k, v in ros_env.items() if k != ENV}
    logger, maps = _started_logger(start_node, env, tmp_path / "suite")
    assert max(maps.values(), default=0) >= SEGMENT, maps
    logger.proc.terminate()
    assert logger.wait(timeout=10) == 0, logger.stderr
    assert "XMLPARSER" not in logger.stderr + logger.out_path.read_text(errors="replace")


def test_a_profile_of_the_users_own_wins(
    ros_env: dict[str, str], start_node: Callable[..., Node], tmp_path: Path
) -> None:
    mine = tmp_path / "mine.xml"
    mine.write_text(
        '<?xml version="1.0" encoding="UTF-8" ?>\n'
        '<dds xmlns="http://www.eprosima.com"><profiles></profiles></dds>\n'
    )
    logger, maps = _started_logger(start_node, {**ros_env, ENV: str(mine)}, tmp_path / "own")
    assert maps and max(maps.values()) < SEGMENT, maps  # Fast DDS's default 512 KiB
    logger.proc.terminate()
    assert logger.wait(timeout=10) == 0, logger.stderr


def test_a_sample_is_acknowledged_within_the_profiles_heartbeat(
    ros_env: dict[str, str], start_node: Callable[..., Node], tmp_path: Path
) -> None:
    """A reliable reader acknowledges only when the writer's heartbeat asks. After one
    acknowledgement, the next periodic heartbeat comes one period later: a second sample
    published 0.1 s after the first was acknowledged waits for it, about 3 s with Fast
    DDS's default, one 20 ms period with the profile (this test process loads it too)."""
    import time

    from psmeid_msgs.msg import TriggerStatus
    from rclpy.duration import Duration

    from psmeid_ros.bag.cdr import pack_trigger_status
    from psmeid_ros.interfaces.topics import STATUS
    from psmeid_ros.ros.qos import publisher_qos

    logger, _ = _started_logger(start_node, ros_env, tmp_path / "acks")
    with probe_node(ros_env, "ack_probe") as (node, _executor):
        pub = node.create_publisher(TriggerStatus, STATUS.name, publisher_qos(STATUS))  # type: ignore[attr-defined]
        wait_until(lambda: pub.get_subscription_count() >= 1, 30, "the logger's reader")

        def acked_after(k: int, bound_s: float) -> float:
            pub.publish(pack_trigger_status(k * 10_000, k, 0, 0.0, 0, 0, 0, k))
            t0 = time.monotonic()
            while not pub.wait_for_all_acked(Duration(seconds=0)):
                assert time.monotonic() - t0 < bound_s, f"sample {k} not acknowledged"
                time.sleep(0.002)
            return time.monotonic() - t0

        acked_after(0, 10.0)  # the reader matched on its side: it has acknowledged once
        time.sleep(0.1)
        second = acked_after(1, 10.0)
    logger.proc.terminate()
    logger.wait(timeout=10)
    assert second < 1.0, f"acknowledged after {second:.3f} s: the 3 s default heartbeat?"
