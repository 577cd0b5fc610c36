"""ROS 2 parameter files (``<node>: ros__parameters: ...``) read by the pure core.

One file feeds every node: physics parameters sit under ``/**`` (all nodes), node-specific
ones under the node's name (``psmeid_plant``, ``/**/psmeid_trigger``, ``psmeid_logger``).
The file is read with rcl's meaning (:mod:`psmeid_ros.interfaces.paramfile`: repeated
sections merge, wildcards match as rclpy matches them), so the offline tools read it as
the nodes do: :func:`load_plant_params` takes what ``psmeid_plant`` receives and validates
it into :class:`PlantParams`.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from psmeid_ros.errors import ParameterError, PsmeidError
from psmeid_ros.interfaces.nodes import LOGGER_NODE, NODE_PARAMS, PLANT_NODE, TRIGGER_NODE
from psmeid_ros.interfaces.paramfile import ParamFile, node_fqn, read_param_file
from psmeid_ros.model.params import PARAMETER_SPECS, PlantParams, parse_set_overrides

__all__ = [
    "LOGGER_NODE",
    "NODE_KEYS",
    "PLANT_NODE",
    "TRIGGER_NODE",
    "load_param_file",
    "load_plant_params",
    "node_values",
    "read_param_file",
    "split_physics",
]

#: Keys owned by each node (not physics): its table in :mod:`psmeid_ros.interfaces.nodes`
#: and rclpy's ``use_sim_time``.
NODE_KEYS: dict[str, frozenset[str]] = {
    node: frozenset(table) | {"use_sim_time"} for node, table in NODE_PARAMS.items()
}


def load_param_file(path: str | Path) -> dict[str, dict[str, Any]]:
    """Read a ROS 2 parameter file into ``{section: {key: value}}``, merged as rcl merges
    (see :mod:`psmeid_ros.interfaces.paramfile`).

    Raises:
        PsmeidError: missing/unreadable file or YAML syntax error (with line).
        ParameterError: a section without ``ros__parameters``, a mixed or empty list.
    """
    return read_param_file(path).sections


def node_values(
    sections: Mapping[str, Mapping[str, Any]], node: str, namespace: str = "/"
) -> dict[str, Any]:
    """Parameters the node ``node`` (in ``namespace``) receives: every section matching its
    fully qualified name, in file order (``/**``, ``/**/node``, ``node`` ...), as rcl does."""
    pf = ParamFile(source="", sections={k: dict(v) for k, v in sections.items()})
    return pf.values_for(node_fqn(node, namespace))


def split_physics(
    values: Mapping[str, Any], node: str, source: str | None = None
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Split a node's parameters into (physics, node-specific).

    Raises:
        ParameterError: a key that is neither physics nor the node's, with the closest of
            both (``treshold`` -> ``threshold``).
    """
    own = NODE_KEYS.get(node, frozenset())
    for key, value in values.items():
        if key not in own and key not in PARAMETER_SPECS:
            near = difflib.get_close_matches(str(key), [*PARAMETER_SPECS, *sorted(own)], n=1)
            hint = f"; did you mean '{near[0]}'?" if near else ""
            raise ParameterError(
                key, value, f"a physics parameter or a parameter of {node}{hint}", source
            )
    physics = {k: v for k, v in values.items() if k not in own}
    node_part = {k: v for k, v in values.items() if k in own}
    return physics, node_part


def load_plant_params(
    path: str | Path | None,
    overrides: Iterable[str] | Mapping[str, Any] = (),
    *,
    node: str = PLANT_NODE,
    namespace: str = "/",
) -> PlantParams:
    """Physics parameters from a file (``/**`` + the node's section) and ``--set`` overrides.

    Args:
        path: ROS 2 parameter file, or None for the built-in Table 1 defaults.
        overrides: ``key=value`` strings or a mapping, applied after the file.
        node: the node whose sections are merged (rcl's matching of section names).
        namespace: the nodes' namespace.

    Raises:
        PsmeidError / ParameterError: the first problem found; nothing is run.
    """
    params = PlantParams()
    if path is not None:
        pf = read_param_file(path)
        pf.check_reaches(NODE_PARAMS, namespace)
        values = pf.values_for(node_fqn(node, namespace))
        if not values:
            raise PsmeidError(
                f"parameter file '{path}' has no parameters for node '{node}' "
                f"(expected a '/**' or '{node}' section)"
            )
        physics, _ = split_physics(values, node, str(path))
        params = PlantParams.from_mapping(physics, source=str(path), check_stability=False)
    extra = (
        parse_set_overrides(overrides) if not isinstance(overrides, Mapping) else dict(overrides)
    )
    if extra:
        physics, _ = split_physics(extra, node, "--set")
        params = PlantParams.from_mapping(
            physics, source="--set", base=params, check_stability=False
        )
    params.validate(check_stability=True)
    return params
