"""The message constants are defined once (psmeid_ros.interfaces.messages) and equal the
``.msg`` files'; the runtimes are pure (no rclpy, no generated message types)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from psmeid_ros.interfaces.messages import (
    NEVER,
    PLANT_STATE_NAMES,
    TRIGGER_STATE_NAMES,
    PlantState,
    TriggerState,
)

MSG = Path(__file__).resolve().parents[2] / "msg_defs" / "msg"


def _constants(name: str, prefix: str = "STATE_") -> dict[str, int]:
    out = {}
    for line in (MSG / f"{name}.msg").read_text().splitlines():
        m = re.match(rf"^uint\d+\s+{prefix}(\w+)=(\d+)", line)
        if m:
            out[m.group(1)] = int(m.group(2))
    return out


@pytest.mark.parametrize("msg", ["PlantSample", "PlantSampleBatch"])
def test_plant_states_equal_the_message_definitions(msg: str) -> None:
    assert _constants(msg) == {s.name: s.value for s in PlantState}
    assert PLANT_STATE_NAMES == ("RUNNING", "FINISHED", "FAULT", "EPISODE")


def test_trigger_states_equal_the_message_definition() -> None:
    assert _constants("TriggerStatus") == {s.name: s.value for s in TriggerState}
    assert tuple(_constants("TriggerStatus")) == TRIGGER_STATE_NAMES


def test_every_copy_of_a_state_comes_from_the_one_definition() -> None:
    from psmeid_ros.bag import reader
    from psmeid_ros.model import protocol
    from psmeid_ros.trigger import core

    assert (core.STATE_ARMED, core.STATE_DETECTED, core.STATE_RELEASED, core.STATE_FAULT) == (
        0,
        1,
        2,
        3,
    )
    assert core.STATE_NAMES is TRIGGER_STATE_NAMES
    assert core.NEVER is NEVER and NEVER == 2**64 - 1
    assert protocol.NEVER is NEVER
    assert (reader.STATE_RUNNING, reader.STATE_FINISHED, reader.STATE_FAULT) == (0, 1, 2)


def test_the_runtimes_do_not_import_rclpy() -> None:
    code = (
        "import sys\n"
        "import psmeid_ros.runtime.plant, psmeid_ros.runtime.trigger, psmeid_ros.runtime.logger\n"
        "bad = [m for m in sys.modules if m.startswith(('rclpy', 'rosidl', 'psmeid_msgs'))]\n"
        "print(','.join(bad))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert proc.stdout.strip() == ""
