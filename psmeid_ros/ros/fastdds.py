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
"""

from __future__ import annotations

import os
from collections.abc import MutableMapping
from pathlib import Path

__all__ = ["ENV", "PROFILES", "use_suite_profiles"]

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
