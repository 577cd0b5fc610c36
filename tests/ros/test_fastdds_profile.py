"""The suite's Fast DDS profile: which file a process loads, and that a node really uses it.

A logger process started the suite's way (``python -m psmeid_ros.ros.logger_node``) maps a
shared-memory send segment of the profile's 4 MiB (Fast DDS's default is 512 KiB) and
prints no XML parser error; with a profile of the user's own in the environment that one
is loaded instead, and nothing of 4 MiB is mapped.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from collections.abc import Callable
from pathlib import Path

from psmeid_ros.interfaces.topics import SUITE_TOPICS
from psmeid_ros.ros.fastdds import ENV, PROFILES, use_suite_profiles
from tests.ros.conftest import Node, wait_until

NS = {"f": "http://www.eprosima.com"}
SEGMENT = 4 * 1024 * 1024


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
