"""ROS 2 parameter files (``<node>: ros__parameters: ...``) read by the pure core.

One file feeds every node: physics parameters sit under ``/**`` (all nodes), node-specific
ones under the node's name (``psmeid_plant``, ``psmeid_trigger``, ``psmeid_logger``).
The offline tools read the same file: :func:`load_plant_params` merges ``/**`` with the
``psmeid_plant`` section and validates it into :class:`PlantParams`.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import yaml

from psmeid_ros.errors import ParameterError, PsmeidError
from psmeid_ros.model.params import PlantParams, parse_set_overrides

__all__ = [
    "NODE_KEYS",
    "PLANT_NODE",
    "TRIGGER_NODE",
    "load_param_file",
    "load_plant_params",
    "split_physics",
]

PLANT_NODE = "psmeid_plant"
TRIGGER_NODE = "psmeid_trigger"
LOGGER_NODE = "psmeid_logger"

#: Keys owned by each node (not physics); filled by the node-config modules' specs.
NODE_KEYS: dict[str, frozenset[str]] = {
    PLANT_NODE: frozenset(
        {
            "mode",
            "real_time_factor",
            "status_timeout",
            "end_linger",
            "use_sim_time",
            "wait_for_peers",
            "peer_timeout",
            "clock_every",
        }
    ),
    TRIGGER_NODE: frozenset(
        {
            "detector_signal",
            "threshold",
            "debounce",
            "delay_samples",
            "max_gap",
            "stuck_samples",
            "use_sim_time",
            "wait_for_peers",
            "idle_timeout",
        }
    ),
    LOGGER_NODE: frozenset(
        {"bag_path", "chunk_size", "topics", "use_sim_time", "overwrite", "idle_timeout"}
    ),
}


def load_param_file(path: str | Path) -> dict[str, dict[str, Any]]:
    """Read a ROS 2 parameter file into ``{section: {key: value}}``.

    Raises:
        PsmeidError: missing/unreadable file or YAML syntax error (with line).
        ParameterError: a section without ``ros__parameters``.
    """
    p = Path(path)
    if not p.is_file():
        raise PsmeidError(f"parameter file '{p}' does not exist or is not a file")
    try:
        data = yaml.safe_load(p.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise PsmeidError(f"parameter file '{p}' is not valid YAML{where}: {problem}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise PsmeidError(f"parameter file '{p}' cannot be read: {exc}") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise PsmeidError(
            f"parameter file '{p}' must map node names to 'ros__parameters:' sections"
        )
    sections: dict[str, dict[str, Any]] = {}
    for name, body in data.items():
        if not isinstance(body, dict) or "ros__parameters" not in body:
            raise ParameterError(
                str(name),
                body,
                "a node section of the form '<node>: ros__parameters: {...}'",
                str(p),
            )
        params = body["ros__parameters"] or {}
        if not isinstance(params, dict):
            raise ParameterError(
                f"{name}.ros__parameters", params, "a mapping of parameters", str(p)
            )
        sections[str(name)] = _flatten(params)
    return sections


def _flatten(params: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """ROS nested parameter namespaces ``a: {b: 1}`` become ``a.b``."""
    out: dict[str, Any] = {}
    for key, value in params.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict) and value:
            out.update(_flatten(value, name + "."))
        else:
            out[name] = value
    return out


def node_values(sections: Mapping[str, Mapping[str, Any]], node: str) -> dict[str, Any]:
    """Parameters a node named ``node`` receives: ``/**`` then its own section."""
    merged: dict[str, Any] = {}
    for name in ("/**", node, f"/{node}"):
        merged.update(sections.get(name, {}))
    return merged


def split_physics(values: Mapping[str, Any], node: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """Split a node's parameters into (physics, node-specific); unknown keys stay in physics
    so that PlantParams rejects them with a suggestion."""
    own = NODE_KEYS.get(node, frozenset())
    physics = {k: v for k, v in values.items() if k not in own}
    node_part = {k: v for k, v in values.items() if k in own}
    return physics, node_part


def load_plant_params(
    path: str | Path | None,
    overrides: Iterable[str] | Mapping[str, Any] = (),
    *,
    node: str = PLANT_NODE,
) -> PlantParams:
    """Physics parameters from a file (``/**`` + the node's section) and ``--set`` overrides.

    Args:
        path: ROS 2 parameter file, or None for the built-in Table 1 defaults.
        overrides: ``key=value`` strings or a mapping, applied after the file.
        node: node whose section is merged with ``/**``.

    Raises:
        PsmeidError / ParameterError: the first problem found; nothing is run.
    """
    params = PlantParams()
    if path is not None:
        sections = load_param_file(path)
        known = set(NODE_KEYS) | {"/**"} | {f"/{n}" for n in NODE_KEYS}
        for name in sections:
            if name not in known:
                raise ParameterError(
                    name,
                    "section",
                    "a section named '/**', " + ", ".join(f"'{n}'" for n in NODE_KEYS),
                    str(path),
                )
        values = node_values(sections, node)
        if not values:
            raise PsmeidError(
                f"parameter file '{path}' has no parameters for node '{node}' "
                f"(expected a '/**' or '{node}' section)"
            )
        physics, _ = split_physics(values, node)
        params = PlantParams.from_mapping(physics, source=str(path), check_stability=False)
    extra = (
        parse_set_overrides(overrides) if not isinstance(overrides, Mapping) else dict(overrides)
    )
    if extra:
        physics, _ = split_physics(extra, node)
        params = PlantParams.from_mapping(
            physics, source="--set", base=params, check_stability=False
        )
    params.validate(check_stability=True)
    return params
