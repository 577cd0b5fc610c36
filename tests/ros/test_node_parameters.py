"""Every node parameter is a declared ROS parameter: a rclpy parameter client on live nodes
lists, describes and (where allowed) sets each one, and a bad set is refused with the
one-line message the node prints at start for the same value.

(Before: ``list_parameters`` on psmeid_trigger showed 37 physics keys and no ``threshold``,
``describe`` returned nothing, ``set`` failed with "undeclared parameter".)
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from psmeid_ros.params.table import (
    LOGGER_NODE,
    NODE_PARAMS,
    PHYSICS_SPECS,
    PLANT_NODE,
    TRIGGER_NODE,
)
from tests.ros.conftest import PARAMS, Node, probe_node, wait_until

BASE = ["--params-file", str(PARAMS)]
SHORT = {"plant": PLANT_NODE, "trigger": TRIGGER_NODE, "logger": LOGGER_NODE}

#: A valid new value for each settable parameter (checked to differ from the default).
NEW_VALUE = {
    "real_time_factor": 0.02,
    "status_timeout": 1.5,
    "end_linger": 0.3,
    "idle_timeout": 7.0,
}
#: An invalid value for each (out of range).
BAD_VALUE = {
    "real_time_factor": -1.0,
    "status_timeout": 0.0,
    "end_linger": 61.0,
    "idle_timeout": -2.0,
}


@pytest.fixture
def client(ros_env: dict[str, str]) -> Iterator[Any]:
    with probe_node(ros_env, "param_probe") as (node, executor):
        node.probe_executor = executor  # type: ignore[attr-defined]
        yield node


def _call(node: Any, future: Any) -> Any:
    node.probe_executor.spin_until_future_complete(future, timeout_sec=20.0)
    assert future.done(), "parameter service did not answer within 20 s"
    return future.result()


def _start_line(node: str, key: str, value: float, env: dict[str, str], tmp: Path) -> str:
    """The line a node prints at start for a bad value (exit status 2)."""
    extra = ["-p", f"bag_path:={tmp / 'never'}"] if node == "logger" else []
    mod = f"psmeid_ros.ros.{node}_node"
    proc = subprocess.run(
        [sys.executable, "-m", mod, "--ros-args", *BASE, *extra, "-p", f"{key}:={value}"],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert proc.returncode == 2, proc.stderr
    (line,) = [ln for ln in proc.stderr.splitlines() if ": error: " in ln]
    return line


@pytest.mark.parametrize("short", sorted(SHORT))
def test_list_describe_and_set_every_parameter_on_a_live_node(
    short: str,
    client: Any,
    ros_env: dict[str, str],
    start_node: Callable[..., Node],
    tmp_path: Path,
) -> None:
    from rcl_interfaces.msg import ParameterType
    from rclpy.parameter import Parameter, parameter_value_to_python
    from rclpy.parameter_client import AsyncParameterClient

    name = SHORT[short]
    extra = ["-p", f"bag_path:={tmp_path / 'bag'}"] if short == "logger" else []
    # the plant waits for its peers (a long peer_timeout keeps it up); the others wait too
    live = start_node(
        short,
        [*BASE, *extra, "-p", "peer_timeout:=120.0"] if short == "plant" else [*BASE, *extra],
        ros_env,
    )
    pc = AsyncParameterClient(client, f"/{name}")
    wait_until(lambda: pc.wait_for_services(timeout_sec=0.5), 30, f"{name}'s parameter services")

    table = NODE_PARAMS[name]
    listed = set(_call(client, pc.list_parameters()).result.names)
    assert set(table) <= listed, set(table) - listed
    assert set(PHYSICS_SPECS) <= listed, set(PHYSICS_SPECS) - listed

    keys = sorted(set(table) | set(PHYSICS_SPECS))
    descs = {d.name: d for d in _call(client, pc.describe_parameters(keys)).descriptors}
    for key in keys:
        d = descs[key]
        spec = table[key].spec if key in table else PHYSICS_SPECS[key]
        assert d.description.startswith(spec.doc) and spec.doc, key
        if spec.unit:
            assert f"[{spec.unit}]" in d.description, key
        assert spec.describe() in d.additional_constraints, key
        assert d.read_only == (table[key].read_only if key in table else True), key
        want = {"float": ParameterType.PARAMETER_DOUBLE, "int": ParameterType.PARAMETER_INTEGER}
        if spec.kind in want:
            assert d.type == want[spec.kind], key

    values = _call(client, pc.get_parameters(list(table))).values
    got = dict(zip(table, values, strict=True))
    assert got[next(iter(table))].type != ParameterType.PARAMETER_NOT_SET

    for key, param in table.items():
        if param.read_only:
            same = Parameter(key, value=parameter_value_to_python(got[key]))
            res = _call(client, pc.set_parameters([same]))
            assert not res.results[0].successful, key
            assert "read-only" in res.results[0].reason, (key, res.results[0].reason)
            continue
        new = NEW_VALUE[key]
        assert new != param.default
        res = _call(client, pc.set_parameters([Parameter(key, value=new)]))
        assert res.results[0].successful, (key, res.results[0].reason)
        back = _call(client, pc.get_parameters([key])).values[0]
        assert back.double_value == new, key
        wait_until(lambda k=key: f"parameters set: {{'{k}'" in live.stderr, 10, f"{key} applied")
        bad = BAD_VALUE[key]
        res = _call(client, pc.set_parameters([Parameter(key, value=bad)]))
        reason = res.results[0].reason
        assert not res.results[0].successful and "\n" not in reason, (key, reason)
        assert " is invalid: " in reason, reason
        at_start = _start_line(short, key, bad, ros_env, tmp_path)
        assert reason.split(" is invalid: ")[1] == at_start.split(" is invalid: ")[1], key
        assert reason.startswith(f"parameter '{key}' = {bad!r}"), reason
    # a physics parameter cannot change during a run
    res = _call(client, pc.set_parameters([Parameter("rho", value=7000.0)]))
    assert not res.results[0].successful
    assert live.proc.poll() is None, live.stderr


@pytest.mark.parametrize(("short", "refused"), [("plant", True), ("trigger", False)])
def test_use_sim_time_set_at_run_time_follows_the_start_up_rule(
    short: str,
    refused: bool,
    client: Any,
    ros_env: dict[str, str],
    start_node: Callable[..., Node],
    tmp_path: Path,
) -> None:
    """The plant is the clock (``use_sim_time: true`` refused at start and at run time);
    the trigger runs on sim time from the samples' stamps (``false`` refused at run time);
    the value the suite gives each is accepted, and the node keeps it."""
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    name = SHORT[short]
    args = [*BASE, "-p", "peer_timeout:=120.0"] if short == "plant" else BASE
    live = start_node(short, args, ros_env)
    pc = AsyncParameterClient(client, f"/{name}")
    wait_until(lambda: pc.wait_for_services(timeout_sec=0.5), 30, f"{name}'s parameter services")
    res = _call(client, pc.set_parameters([Parameter("use_sim_time", value=refused)]))
    reason = res.results[0].reason
    assert not res.results[0].successful, reason
    want = "false (the plant publishes /clock itself)" if refused else "true (the trigger's"
    assert reason.startswith(f"parameter 'use_sim_time' = {refused!r}"), reason
    assert want in reason and "\n" not in reason, reason
    if short == "plant":  # the same words as at start
        at_start = _start_line(short, "use_sim_time", "true", ros_env, tmp_path)  # type: ignore[arg-type]
        assert reason.split(" is invalid: ")[1] == at_start.split(" is invalid: ")[1]
    back = _call(client, pc.get_parameters(["use_sim_time"])).values[0]
    assert back.bool_value is (not refused)
    res = _call(client, pc.set_parameters([Parameter("use_sim_time", value=not refused)]))
    assert res.results[0].successful, res.results[0].reason
    assert live.proc.poll() is None, live.stderr
