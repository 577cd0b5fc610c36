"""Fast DDS shared-memory segments of a node killed by SIGKILL are removed by its launcher.

A real three-process run on the test's private domain; its plant is killed with SIGKILL
mid-run (it cannot remove its own segments). Once ``psmeid run`` has exited, the plant's
segments (``/dev/shm/fastdds_<16 hex>`` and their ``_el`` lock files, those whose lock
it held before the kill, from ``/proc/locks``) are gone, while the segments of a participant alive
beside the run (one in the test process, on the same domain) are untouched.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import time
from pathlib import Path

from psmeid_ros.interfaces.topics import RELEASE
from psmeid_ros.ros.launch import KILLED_SEGMENT_AGE_S
from tests.reliability.conftest import CASE_S, RUN, descendants, domain_node, one_line
from tests.ros.conftest import bag_has_samples, wait_until

SHM = Path("/dev/shm")
_SEGMENT = re.compile(r"fastdds_[0-9a-f]{16}")


def _segments(pid: int) -> set[str]:
    """The participant segments a process owns: those whose ``_el`` lock file it holds
    the flock of (``/proc/locks``; it also maps its peers' segments, to write into)."""
    inodes = set()
    for line in Path("/proc/locks").read_text().splitlines():
        fields = line.split()
        if len(fields) > 5 and fields[1] == "FLOCK" and fields[4] == str(pid):
            inodes.add(int(fields[5].rsplit(":", 1)[1]))
    owned = set()
    for lock in SHM.glob("fastdds_*_el"):
        name = lock.name[: -len("_el")]
        try:
            if _SEGMENT.fullmatch(name) and lock.stat().st_ino in inodes:
                owned.add(name)
        except OSError:
            continue
    return owned


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_text()
    except OSError:
        return ""


def test_a_killed_nodes_segments_are_removed_and_no_others(
    ros_env: dict[str, str], tmp_path: Path
) -> None:
    from psmeid_msgs.msg import ReleaseCommand

    from psmeid_ros.ros.qos import subscriber_qos

    bag = tmp_path / "bag"
    with domain_node(ros_env, "bystander") as node:
        # a live participant beside the run, with a reader the run's trigger matches
        node.create_subscription(
            ReleaseCommand, RELEASE.name, lambda _: None, subscriber_qos(RELEASE)
        )
        proc = subprocess.Popen(
            [*RUN, "--out", str(bag), "--domain-id", "env", "--processes", "--set", "t_end=2"],
            env=ros_env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        try:
            wait_until(bag_has_samples(bag), 90, "the run's first samples")
            plants = [p for p in descendants(proc.pid) if "plant_node" in _cmdline(p)]
            assert len(plants) == 1, plants
            killed = _segments(plants[0])
            own = _segments(os.getpid())
            assert killed and own, (killed, own)  # each participant maps its own
            assert not killed & own
            # the launcher removes only segments older than KILLED_SEGMENT_AGE_S (younger
            # ones may be a participant starting up; the next start removes them): the
            # plant is killed once its segments are that old
            oldest = min((SHM / f"{n}_el").stat().st_mtime for n in killed)
            while time.time() - oldest < KILLED_SEGMENT_AGE_S + 0.2:
                time.sleep(0.05)
            assert proc.poll() is None, "the run ended before its plant could be killed"
            os.kill(plants[0], signal.SIGKILL)
            _, err = proc.communicate(timeout=CASE_S)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        assert proc.returncode == 3, err
        line = one_line(err)
        assert "psmeid_plant ended before the run was complete (killed by SIGKILL)" in line
        left = {name for name in killed if (SHM / name).exists() or (SHM / f"{name}_el").exists()}
        assert not left, f"the killed plant's segments are still there: {sorted(left)}"
        kept = {name for name in own if (SHM / name).exists() and (SHM / f"{name}_el").exists()}
        assert kept == own, f"a live participant's segments were removed: {sorted(own - kept)}"
    print(f"\nkilled plant: {len(killed)} segment(s) removed; the bystander kept {len(own)}")
