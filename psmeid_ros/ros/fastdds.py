"""The suite's Fast DDS profile (pure: no rclpy).

Every process of the suite (plant, trigger, logger, replay, the launcher's children and
the benchmarks) loads ``fastdds_profiles.xml`` next to this module through
``FASTDDS_DEFAULT_PROFILES_FILE``, unless that variable is set already (a profile of
your own wins; give it at least the shared-memory sizes of this one) or another RMW than
Fast DDS is selected. The profile keeps Fast DDS's builtin transports and enlarges the
shared-memory transport: a 4 MiB send pool per participant and a 16,384-message receive
port, so that 50,000 samples/s between processes lose nothing (with the defaults, 512 KiB
and 512 messages, such a flood lost 40 % of the samples; docs/performance.md).

It is read when a process creates its first DDS participant, so it must be in the
environment before ``rclpy.init``: :func:`use_suite_profiles` does that.

A participant's shared-memory segment (``/dev/shm/fastdds_<16 hex>``, with its lock file
``..._el``; 0.5 or 4.75 MiB) is removed when the participant is destroyed; a process
killed by SIGKILL leaves it behind. :func:`clean_stale_segments` removes those of dead
participants (their lock file is no longer locked); ``psmeid run`` calls it at start.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import re
import time
from collections.abc import MutableMapping
from pathlib import Path

__all__ = ["ENV", "PROFILES", "clean_stale_segments", "use_suite_profiles"]

#: The suite's profile file.
PROFILES = Path(__file__).with_name("fastdds_profiles.xml")
#: The variable Fast DDS reads it from.
ENV = "FASTDDS_DEFAULT_PROFILES_FILE"
_FAST_DDS = ("", "rmw_fastrtps_cpp", "rmw_fastrtps_dynamic_cpp")


def use_suite_profiles(environ: MutableMapping[str, str] | None = None) -> str | None:
    """Point Fast DDS at the suite's profile in ``environ`` (default: this process's).

    Returns:
        the profile file Fast DDS will load (the user's own if ``ENV`` was set), or None
        when another RMW implementation is selected.
    """
    env = os.environ if environ is None else environ
    if env.get(ENV):
        return env[ENV]
    if env.get("RMW_IMPLEMENTATION", "") not in _FAST_DDS:
        return None
    env[ENV] = str(PROFILES)
    return str(PROFILES)


_SEGMENT = re.compile(r"fastdds_[0-9a-f]{16}")


def clean_stale_segments(shm: Path = Path("/dev/shm"), min_age_s: float = 10.0) -> list[str]:
    """Remove the shared-memory segments of Fast DDS participants that are gone.

    A live participant holds an exclusive ``flock`` on its segment's ``_el`` file (Fast
    DDS's robust exclusive lock); one killed by SIGKILL holds nothing, and its segment
    stays until removed. Only participant segments (``fastdds_<16 hex>``) whose lock file
    is older than ``min_age_s`` (s) and can be locked are removed, under that lock; the
    shared port segments (``fastdds_port*``) are left alone.

    Returns:
        the names of the segments removed.
    """
    removed: list[str] = []
    now = time.time()
    try:
        locks = list(shm.glob("fastdds_*_el"))
    except OSError:
        return removed
    for lock in locks:
        name = lock.name[: -len("_el")]
        if not _SEGMENT.fullmatch(name):
            continue
        try:
            if now - lock.stat().st_mtime < min_age_s:
                continue
            fd = os.open(lock, os.O_RDONLY)
        except OSError:
            continue
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                continue  # its participant is alive
            with contextlib.suppress(OSError):
                (shm / name).unlink(missing_ok=True)
                lock.unlink(missing_ok=True)
                removed.append(name)
        finally:
            os.close(fd)
    return removed
