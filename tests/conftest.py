"""Shared pytest fixtures."""

from __future__ import annotations

import os
import signal
import tempfile

import psmeid_ros.model  # noqa: F401  (registers the model's step checks with the parameters)
from psmeid_ros.ros.fastdds import use_suite_profiles

# rclpy writes logs under ~/.ros/log unless told otherwise; keep test runs self-contained.
os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="psmeid-roslog-"))
# The suite's Fast DDS profile for this process too, before its first DDS participant
# (Fast DDS reads the profile file once per process): the test's own nodes and witnesses
# then have the suite's shared-memory sizes and reader queue limits, in any test order.
use_suite_profiles()

# The signal tests send SIGINT to commands they start and expect Python's default handling
# (KeyboardInterrupt from the first line on). A test run started as a background job of a
# non-interactive shell (``cmd &``) inherits SIGINT ignored, and so would every command it
# starts: Python then installs no handler, and a SIGINT before the launcher's own handler
# (or during ``--foxglove-wait``) is lost. A handler here is reset to the default across
# ``exec``, so the commands start as from a terminal.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)
