"""Shared pytest fixtures."""

from __future__ import annotations

import os
import tempfile

# rclpy writes logs under ~/.ros/log unless told otherwise; keep test runs self-contained.
os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="psmeid-roslog-"))
