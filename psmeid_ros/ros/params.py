"""Declared ROS parameters of the suite's nodes, from the parameter table.

Each node declares every parameter it reads (its rows of
:data:`~psmeid_ros.params.table.TABLE`: the physics and its own options) with a
``ParameterDescriptor``: the
description with its unit and allowed range, the ROS type, an integer/floating-point range
where the bound is closed, and ``read_only`` where a change in the middle of a run is unsafe
(all physics; the plant's mode, the trigger's detector ...). ``ros2 param list/describe``
show them; ``ros2 param set`` of a settable one is checked by the same
:func:`~psmeid_ros.params.spec.coerce` as at start and refused with its one-line message.

The values come from rcl (``--params-file``, ``-p``) as overrides, read through rclpy's
public API: the node is created with ``automatically_declare_parameters_from_overrides``,
:func:`received_parameters` reads what was declared from them, and
:func:`declare_node_parameters` declares each again with its descriptor. A key the table
does not know is refused at start (rclpy would drop it silently), with the closest name.
In one process the nodes take their values from the run's
:class:`~psmeid_ros.params.run_config.RunConfig` instead.
"""

from __future__ import annotations

import array
import math
from collections.abc import Callable, Mapping
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

import psmeid_ros.model.plant  # noqa: F401  (registers the model's step checks: dt, dt: auto)
from psmeid_ros.errors import ParameterError
from psmeid_ros.params.spec import ParamSpec, coerce
from psmeid_ros.params.table import (
    NODE_PARAMS,
    PHYSICS_SPECS,
    PLANT_NODE,
    TABLE,
    TRIGGER_NODE,
    Param,
)

__all__ = [
    "declare_node_parameters",
    "descriptor",
    "received_parameters",
    "ros_default",
]

#: rclpy's own parameters (declared by rclpy, not by the suite).
_RCLPY_OWN = frozenset({"use_sim_time", "start_type_description_service"})

#: use_sim_time as the suite sets it, by node: (the value it must keep, why), the rule a
#: run-time set follows as the start-up check does (PlantSettings refuses true at start)
SIM_TIME_RULES = {
    PLANT_NODE: (False, "false (the plant publishes /clock itself)"),
    TRIGGER_NODE: (True, "true (the trigger's clock follows the samples' stamps)"),
}

_ROS_TYPES = {
    "float": ParameterType.PARAMETER_DOUBLE,
    "int": ParameterType.PARAMETER_INTEGER,
    "bool": ParameterType.PARAMETER_BOOL,
    "str": ParameterType.PARAMETER_STRING,
    "text": ParameterType.PARAMETER_STRING,
    "str_list": ParameterType.PARAMETER_STRING_ARRAY,
    "window": ParameterType.PARAMETER_DOUBLE_ARRAY,
}


def _plain(value: Any) -> Any:
    if isinstance(value, (array.array, list, tuple)):
        return list(value)
    return value


def received_parameters(node: Node, *, keep: tuple[str, ...] = ()) -> dict[str, Any]:
    """What rcl gave the node (``--params-file`` sections, ``-p``), as plain values;
    rclpy's own parameters left out unless named in ``keep``.

    The node must have been created with ``automatically_declare_parameters_from_overrides``
    (and before :func:`declare_node_parameters`): every override is then a declared
    parameter, read here with ``get_parameters_by_prefix``."""
    out: dict[str, Any] = {}
    for name, param in node.get_parameters_by_prefix("").items():
        if (name in _RCLPY_OWN or name.startswith("qos_overrides.")) and name not in keep:
            continue
        if param.type_ == Parameter.Type.NOT_SET:
            continue
        out[name] = _plain(param.value)
    return out


def ros_default(key: str, value: Any, spec: ParamSpec) -> Any:
    """A canonical value as the ROS parameter holds it (``None`` -> ``'auto'``, tuples ->
    lists, floats as floats)."""
    if value is None:
        return "auto"
    if spec.kind == "float" or (spec.kind == "float_or_auto" and not isinstance(value, str)):
        return float(value)
    if isinstance(value, tuple):
        return [float(v) for v in value] if spec.kind == "window" else list(value)
    return value


def descriptor(name: str, spec: ParamSpec, *, read_only: bool) -> ParameterDescriptor:
    """The ROS descriptor of one parameter (description with unit and range)."""
    unit = f" [{spec.unit}]" if spec.unit else ""
    desc = ParameterDescriptor(
        name=name,
        description=f"{spec.doc}{unit}",
        additional_constraints=f"allowed: {spec.describe()}",
        read_only=read_only,
    )
    kind = _ROS_TYPES.get(spec.kind)
    if kind is None:  # float_or_auto: a number, 'auto' (or 'measured')
        desc.dynamic_typing = True
    else:
        desc.type = kind
    # a numeric range object only where rclpy never checks a set against it (read-only):
    # rclpy checks ranges before the node's own check, with its own words; a settable
    # parameter is refused by the node's check, with the message given at start
    closed = read_only and spec.lo is not None and spec.hi is not None and not spec.lo_open
    if closed and spec.kind == "int":
        desc.integer_range = [
            IntegerRange(from_value=int(spec.lo or 0), to_value=int(spec.hi or 0), step=1)
        ]
    elif closed and spec.kind == "float" and math.isfinite(spec.hi or math.inf):
        desc.floating_point_range = [
            FloatingPointRange(from_value=float(spec.lo or 0.0), to_value=float(spec.hi or 0.0))
        ]
    return desc


def declare_node_parameters(
    node: Node,
    node_name: str,
    given: Mapping[str, Any],
    *,
    physics: bool = True,
    on_change: Callable[[dict[str, Any]], None] | None = None,
) -> None:
    """Declare the node's parameters with descriptors, holding the validated values.

    Call after the node has validated ``given`` (its overrides): each declared value is
    the canonical form of the given value, or the default.

    Args:
        node: the rclpy node.
        node_name: its table in :data:`NODE_PARAMS`.
        given: the values the node received (:func:`received_parameters`, or its part of
            the run's configuration).
        physics: also declare every physics key (read-only).
        on_change: called with ``{key: canonical value}`` after an accepted run-time set.
    """
    table: dict[str, Param] = NODE_PARAMS[node_name]
    names: list[tuple[str, Any, ParameterDescriptor]] = []
    if physics:
        for key, spec in PHYSICS_SPECS.items():
            value = coerce(key, given[key], spec, None) if key in given else TABLE[key].default
            names.append(
                (key, ros_default(key, value, spec), descriptor(key, spec, read_only=True))
            )
    for key, param in table.items():
        raw = given.get(key, param.default)
        value = coerce(key, raw, param.spec, None) if raw is not None else ""
        names.append(
            (
                key,
                ros_default(key, value, param.spec),
                descriptor(key, param.spec, read_only=param.read_only),
            )
        )
    for key, value, desc in names:
        if node.has_parameter(key):  # declared from its override, without a descriptor
            node.undeclare_parameter(key)
        node.declare_parameter(key, value, desc, ignore_override=True)

    source = f"a parameter set on {node_name}"

    def check(params: list[Parameter[Any]]) -> SetParametersResult:
        for p in params:
            rule = SIM_TIME_RULES.get(node_name)
            if p.name == "use_sim_time" and rule is not None and p.value != rule[0]:
                error = ParameterError(p.name, p.value, rule[1], source)
                return SetParametersResult(successful=False, reason=str(error))
            if p.name in _RCLPY_OWN:
                continue
            param = table.get(p.name)
            if param is None:  # physics: read-only, refused by rclpy before this
                return SetParametersResult(
                    successful=False, reason=f"parameter '{p.name}' cannot change during a run"
                )
            try:
                coerce(p.name, _plain(p.value), param.spec, source)
            except ParameterError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def applied(params: list[Parameter[Any]]) -> None:
        changed = {
            p.name: coerce(p.name, _plain(p.value), table[p.name].spec, source)
            for p in params
            if p.name in table
        }
        if changed and on_change is not None:
            on_change(changed)

    node.add_on_set_parameters_callback(check)
    node.add_post_set_parameters_callback(applied)
