"""Bag-test helpers: messages serialized by rosbags (independent of the writer under test)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from psmeid_ros.bag.types import suite_typestore

TS = suite_typestore()
PS = "psmeid_msgs/msg/PlantSample"
RC = "psmeid_msgs/msg/ReleaseCommand"
TSTAT = "psmeid_msgs/msg/TriggerStatus"
CLK = "rosgraph_msgs/msg/Clock"


def _time(ns: int) -> Any:
    return TS.types["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)


def _header(ns: int, frame_id: str = "") -> Any:
    return TS.types["std_msgs/msg/Header"](stamp=_time(ns), frame_id=frame_id)


def plant_sample(
    k: int,
    *,
    period_ns: int = 10_000,
    acc: float | None = None,
    released: bool = False,
    state: int = 0,
    frame_id: str = "",
) -> Any:
    """A PlantSample whose fields are simple functions of k."""
    return TS.types[PS](
        header=_header(k * period_ns, frame_id),
        sample_index=k,
        tip_displacement=1e-3 * k,
        tip_velocity=-0.5 + 1e-4 * k,
        tip_acceleration=float(-k if acc is None else acc),
        wave_force=2.0 * k,
        damper_force=0.5 * k,
        spring_force=3.0,
        damper_velocity=0.25,
        switch_released=released,
        local_error=1e-12 * k,
        plant_state=state,
    )


def release_command(k: int, det: int, delay: int, period_ns: int = 10_000) -> Any:
    return TS.types[RC](
        header=_header(k * period_ns),
        answers_sample=k,
        detection_sample=det,
        detection_stamp=_time(det * period_ns),
        delay_samples=delay,
        delay=delay * period_ns * 1e-9,
    )


def trigger_status(k: int, state: int, period_ns: int = 10_000) -> Any:
    return TS.types[TSTAT](
        header=_header(k * period_ns),
        sample_index=k,
        state=state,
        detector_value=0.5 * k,
        debounce_count=k % 3,
        delay_remaining=7,
        faults=0,
        release_free_until=k + 30,
    )


def clock(ns: int) -> Any:
    return TS.types[CLK](clock=_time(ns))


def cdr(msg: Any, *, little_endian: bool = True) -> bytes:
    return bytes(TS.serialize_cdr(msg, msg.__msgtype__, little_endian=little_endian))


@pytest.fixture
def bag_dir(tmp_path: Path) -> Path:
    return tmp_path / "run1"


def small_disk_available() -> bool:
    """Whether this process may mount a small tmpfs of its own (``unshare -rm``: a user
    and mount namespace; root is not needed where user namespaces are enabled)."""
    import shutil
    import subprocess

    if shutil.which("unshare") is None:
        return False
    probe = subprocess.run(
        ["unshare", "-rm", "sh", "-c", "mount -t tmpfs -o size=64k tmpfs /mnt || exit 1"],
        capture_output=True,
        check=False,
        timeout=30,
    )
    return probe.returncode == 0


def on_small_disk(mount: Path, size: str, script: str) -> list[str]:
    """The argv that runs shell ``script`` with a fresh tmpfs of ``size`` (``256k``,
    ``2m``) mounted at ``mount``: a real full disk (ENOSPC) without root; the mount
    lives as long as the script, so the script copies out what is to be read after."""
    mount.mkdir(parents=True, exist_ok=True)
    return [
        "unshare",
        "-rm",
        "sh",
        "-c",
        f"mount -t tmpfs -o size={size} tmpfs '{mount}' || exit 99\n{script}",
    ]
