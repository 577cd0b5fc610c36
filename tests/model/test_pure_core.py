"""The pure core never imports rclpy (nodes import the core, never the reverse)."""

from __future__ import annotations

import subprocess
import sys

CORE = [
    "psmeid_ros.model",
    "psmeid_ros.model.stepper",
    "psmeid_ros.params",
    "psmeid_ros.params.run_config",
    "psmeid_ros.interfaces.messages",
    "psmeid_ros.interfaces.rosargs",
    "psmeid_ros.interfaces.docs",
    "psmeid_ros.bag.layout",
    "psmeid_ros.trigger.core",
    "psmeid_ros.analysis.peaks",
    "psmeid_ros.analysis.summary",
    "psmeid_ros.cli",
    "psmeid_ros.tools.simulate",
    "psmeid_ros.live.core",
    "psmeid_ros.live.server",
    "psmeid_ros.tools.live",
]


def test_core_modules_do_not_import_rclpy():
    code = (
        "import sys\n"
        + "".join(f"import {m}\n" for m in CORE)
        + "bad = [m for m in sys.modules if m.startswith(('rclpy', 'rosidl', 'psmeid_msgs'))]\n"
        + "print(','.join(bad))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert proc.stdout.strip() == ""
