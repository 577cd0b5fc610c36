"""Every key lives in the one parameter table, and every derived place holds exactly its
rows: the settings dataclasses, TriggerParams, PlantParams, the ROS declarations, the
routing of ``--set``, the sweep's key lists (README's and docs/ros.md's tables:
tests/bag/test_docs_tables.py)."""

from __future__ import annotations

import dataclasses
from typing import Any

import pytest

import psmeid_ros.model  # noqa: F401  (the step checks)
from psmeid_ros.analysis import sweep
from psmeid_ros.params.nodes import (
    TRIGGER_SETTINGS_KEYS,
    LoggerSettings,
    PlantSettings,
    TriggerSettings,
)
from psmeid_ros.params.physics import PlantParams
from psmeid_ros.params.sources import route
from psmeid_ros.params.table import (
    DAMPER_ONLY,
    LOGGER_NODE,
    NODE_NAMES,
    NODE_PARAMS,
    NOT_SWEPT,
    PHYSICS_SPECS,
    PLANT_NODE,
    STABILITY_NEUTRAL,
    SWITCH_ONLY,
    TABLE,
    TRIGGER_CORE_KEYS,
    TRIGGER_NODE,
    tagged,
)
from psmeid_ros.trigger.core import TriggerParams


def _fields(cls: type, leave_out: tuple[str, ...] = ()) -> dict[str, Any]:
    return {f.name: f.default for f in dataclasses.fields(cls) if f.name not in leave_out}


def test_every_row_has_a_role_owners_and_a_check() -> None:
    for key, param in TABLE.items():
        assert param.owners and set(param.owners) <= set(NODE_NAMES), key
        assert param.role in ("physics", "node", "core"), key
        assert param.spec.doc, key
        if param.role == "physics":
            assert param.owners == NODE_NAMES and param.read_only, key
        if param.role == "core":
            assert param.owners == (TRIGGER_NODE,), key
    assert set(PHYSICS_SPECS) | {k for t in NODE_PARAMS.values() for k in t} == set(TABLE)


def test_plant_params_fields_are_the_physics_rows_with_their_defaults() -> None:
    fields = _fields(PlantParams, ("source", "dt_auto"))
    assert set(fields) == set(PHYSICS_SPECS)
    for key, value in fields.items():
        assert value == TABLE[key].default, key


@pytest.mark.parametrize(
    ("cls", "keys"),
    [
        (PlantSettings, tuple(NODE_PARAMS[PLANT_NODE])),
        (TriggerSettings, TRIGGER_SETTINGS_KEYS),
        (LoggerSettings, tuple(NODE_PARAMS[LOGGER_NODE])),
    ],
)
def test_settings_fields_are_their_node_rows_with_their_defaults(
    cls: type, keys: tuple[str, ...]
) -> None:
    fields = _fields(cls)
    assert list(fields) == list(keys)
    for key, value in fields.items():
        if TABLE[key].default is None:  # required (bag_path)
            assert value is dataclasses.MISSING, key
        else:
            assert value == TABLE[key].default, key


def test_the_trigger_node_rows_are_settings_or_core_and_core_is_trigger_params() -> None:
    assert set(TRIGGER_SETTINGS_KEYS) | set(TRIGGER_CORE_KEYS) == set(NODE_PARAMS[TRIGGER_NODE])
    assert not set(TRIGGER_SETTINGS_KEYS) & set(TRIGGER_CORE_KEYS)
    fields = _fields(TriggerParams)
    assert tuple(fields) == TRIGGER_CORE_KEYS
    for key, value in fields.items():
        want = TABLE[key].default
        if key == "delay_samples":  # -1: from the physics, here the default physics
            assert want == -1
            want = PlantParams().release_delay_samples
        assert value == want, key


class _Recorder:
    """What declare_node_parameters declares, without a ROS context."""

    def __init__(self) -> None:
        self.declared: dict[str, Any] = {}

    def has_parameter(self, name: str) -> bool:
        return False

    def declare_parameter(self, name: str, value: Any, desc: Any, ignore_override: bool) -> None:
        self.declared[name] = desc

    def add_on_set_parameters_callback(self, fn: Any) -> None: ...

    def add_post_set_parameters_callback(self, fn: Any) -> None: ...


@pytest.mark.parametrize("node", NODE_NAMES)
def test_ros_declarations_are_the_node_rows(node: str) -> None:
    from psmeid_ros.ros.params import declare_node_parameters

    rec = _Recorder()
    given = {"bag_path": "/tmp/never"} if node == LOGGER_NODE else {}
    declare_node_parameters(rec, node, given)  # type: ignore[arg-type]
    assert set(rec.declared) == {k for k, p in TABLE.items() if node in p.owners}
    for key, desc in rec.declared.items():
        assert desc.read_only == TABLE[key].read_only, key


def test_set_routing_follows_the_owners() -> None:
    values = {k: p.default for k, p in TABLE.items() if k != "bag_path"}
    physics, nodes = route(values)
    assert set(physics) == set(PHYSICS_SPECS)
    for node in NODE_NAMES:
        assert set(nodes[node]) == set(NODE_PARAMS[node]) - {"bag_path"}


def test_sweep_key_lists_are_tagged_physics_rows() -> None:
    assert tagged(DAMPER_ONLY) == sweep.DAMPER_ONLY_KEYS
    assert tagged(SWITCH_ONLY) == sweep.SWITCH_ONLY_KEYS
    assert tagged(STABILITY_NEUTRAL) == tuple(
        k for k in PHYSICS_SPECS if k in sweep.STABILITY_NEUTRAL_KEYS
    )
    assert set(sweep.sweepable_parameters()) == set(PHYSICS_SPECS) - set(tagged(NOT_SWEPT))
    for tag in (DAMPER_ONLY, SWITCH_ONLY, STABILITY_NEUTRAL, NOT_SWEPT):
        assert set(tagged(tag)) <= set(PHYSICS_SPECS), tag
    # a switch-only key is a damper-only key: a no-damper run has no switch either
    assert set(tagged(SWITCH_ONLY)) <= set(tagged(DAMPER_ONLY))


def test_the_firmware_boards_of_the_table_are_the_toolchains() -> None:
    from psmeid_ros.firmware.toolchain import BOARDS
    from psmeid_ros.params.table import FIRMWARE_BOARDS

    assert set(FIRMWARE_BOARDS) == set(BOARDS)
