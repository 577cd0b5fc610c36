"""Shared pytest fixtures."""

from __future__ import annotations

import os
import tempfile

import psmeid_ros.model  # noqa: F401  (registers the model's step checks with the parameters)
from psmeid_ros.ros.fastdds import use_suite_profiles

# rclpy writes logs under ~/.ros/log unless told otherwise; keep test runs self-contained.
os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="psmeid-roslog-"))
# The suite's Fast DDS profile for this process too, before its first DDS participant
# (Fast DDS reads the profile file once per process): the test's own nodes and witnesses
# then have the suite's shared-memory sizes and reader queue limits, in any test order.
use_suite_profiles()
