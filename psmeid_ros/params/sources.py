"""Where parameter values come from, read in pure Python (no rclpy): ROS 2 parameter files
with rcl's meaning, ``--set key=value`` and ``-p key:=value``, and the routing of each key
to the nodes that own it (:data:`psmeid_ros.params.table.TABLE`).

The nodes get their parameter files through rcl (``--params-file``: rcl_yaml_param_parser,
then rclpy's match of each section's node name against the node's fully qualified name);
the launcher, ``simulate``, ``paper``, ``sweep`` and ``trigger-test`` read the same files
here, by the same rules, so a file means one thing everywhere:

* **Sections.** A mapping whose value holds ``ros__parameters`` is a node section; the
  keys above it are namespaces joined with ``/`` (``/boat: {psmeid_trigger: ...}`` is
  ``/boat/psmeid_trigger``). A name without a leading ``/`` gets one.
* **Repeated keys merge.** rcl builds its tables from parse events: a section (or a
  parameter namespace) written twice is one section with the union of both, and a
  parameter given twice keeps the later value. (PyYAML's ``safe_load`` keeps only the last
  mapping, so it would read two ``/**`` sections as the second alone.)
* **Scalars** are typed as rcl types them (:func:`rcl_scalar`): ``1e-6`` is a double,
  ``yes`` a bool, a quoted value a string.
* **Parameter namespaces** ``a: {b: 1}`` are the parameter ``a.b``.
* **Lists** must hold one type (rcl refuses ``[1, 2.5]`` and ``[]``).
* **``-p key:=value``** after ``--params-file`` joins the ``/**`` section where it stands
  (:meth:`ParamFile.with_parameter_overrides`): a node section after ``/**`` beats it.
* **Matching.** A node ``/ns/name`` takes, in file order, every section whose name matches
  it, ``/*`` standing for one name token and ``/**`` for any number; later sections win.
  So ``/**``, ``/**/psmeid_trigger``, ``psmeid_trigger`` and ``/psmeid_trigger`` all reach the
  trigger of an un-namespaced run.

tests/ros/test_paramfile_rcl.py checks these rules against rcl itself (live nodes started
with the same files).

A key is routed by its owners in the table: a physics key reaches every node, a node key
the nodes that own it (:func:`route`), and a node's values split into physics and its own
(:func:`split_physics`), an unknown key refused with the closest name.
"""

from __future__ import annotations

import contextlib
import math
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from psmeid_ros.errors import ParameterError, PsmeidError
from psmeid_ros.params.spec import did_you_mean
from psmeid_ros.params.table import NODE_KEYS, NODE_NAMES, PHYSICS_SPECS

__all__ = [
    "ParamFile",
    "match_node",
    "node_fqn",
    "node_values",
    "parse_param_text",
    "parse_param_value",
    "parse_set_overrides",
    "rcl_scalar",
    "read_param_file",
    "route",
    "split_physics",
]

_PARAMS = "ros__parameters"


def node_fqn(name: str, namespace: str = "/") -> str:
    """``/namespace/name`` (the node's fully qualified name)."""
    ns = "/" + namespace.strip("/") if namespace.strip("/") else ""
    return f"{ns}/{name}"


def _pattern(section: str) -> re.Pattern[str]:
    """rclpy/rclcpp's node-name wildcard rule: ``/*`` -> one token, ``/**`` -> any."""
    name = section if section.startswith("/") else "/" + section
    parts = re.split(r"(/\*\*|/\*)", name)
    regex = "".join(
        r"(/\w+)*" if p == "/**" else r"(/\w+)" if p == "/*" else re.escape(p) for p in parts
    )
    return re.compile(regex)


def match_node(section: str, fqn: str) -> bool:
    """Whether a section named ``section`` reaches the node ``fqn``."""
    return _pattern(section).fullmatch(fqn) is not None


_RCL_TRUE = frozenset(["Y", "y", "yes", "Yes", "YES", "true", "True", "TRUE", "on", "On", "ON"])
_RCL_FALSE = frozenset(["N", "n", "no", "No", "NO", "false", "False", "FALSE", "off", "Off", "OFF"])
_RCL_SPECIAL = {
    ".nan": math.nan,
    ".NaN": math.nan,
    ".NAN": math.nan,
    ".inf": math.inf,
    ".Inf": math.inf,
    ".INF": math.inf,
    "-.inf": -math.inf,
    "-.Inf": -math.inf,
    "-.INF": -math.inf,
}
_C_INT = re.compile(r"\s*[+-]?(0[xX][0-9a-fA-F]+|0[0-7]*|[1-9][0-9]*)")
_C_FLOAT = re.compile(
    r"\s*[+-]?((\d+\.?\d*|\.\d+)([eE][+-]?\d+)?|0[xX][0-9a-fA-F.]+([pP][+-]?\d+)?|inf(inity)?|nan)",
    re.IGNORECASE,
)


def rcl_scalar(text: str) -> Any:
    """An unquoted scalar as rcl_yaml_param_parser types it: bool words, then a C long
    (``strtol`` base 0: ``0x1f``, ``017``), then a C double (``strtod``: ``1e-6``, ``inf``),
    else the string. (YAML 1.1, PyYAML's, reads ``1e-6`` as a string and ``017`` as 17.)"""
    if text in _RCL_TRUE:
        return True
    if text in _RCL_FALSE:
        return False
    if text in _RCL_SPECIAL:
        return _RCL_SPECIAL[text]
    if _C_INT.fullmatch(text):
        body = text.strip()
        sign = -1 if body.startswith("-") else 1
        body = body.lstrip("+-")
        base = 16 if body[:2].lower() == "0x" else 8 if body.startswith("0") and body != "0" else 10
        value = sign * int(body, base)
        if -(2**63) <= value < 2**63:
            return value
    if _C_FLOAT.fullmatch(text):
        body = text.strip()
        try:
            return float.fromhex(body) if "x" in body.lower() else float(body)
        except ValueError:
            pass
    return text


_PLAIN = "tag:psmeid:rcl-plain"


class _NoAliases(yaml.SafeLoader):
    """SafeLoader without anchors and aliases."""

    def compose_node(self, parent: Any, index: Any) -> Any:
        """Refuse anchors and aliases as rcl's parser does (``&a``, ``*a``, ``<<: *a``):
        a file is read one way by every command, in one process or through rcl."""
        event = self.peek_event()  # type: ignore[no-untyped-call]
        mark: Any = getattr(event, "start_mark", None)
        if isinstance(event, yaml.AliasEvent):
            raise yaml.composer.ComposerError(
                None,
                None,
                f"YAML aliases (*{event.anchor}) are not supported (rcl refuses them)",
                mark,
            )
        anchor = getattr(event, "anchor", None)
        if anchor is not None:
            raise yaml.composer.ComposerError(
                None,
                None,
                f"YAML anchors (&{anchor}) are not supported (rcl refuses them)",
                mark,
            )
        return super().compose_node(parent, index)


class _EventLoader(_NoAliases):
    """SafeLoader that types scalars and merges repeated keys as rcl's event parser does."""

    def resolve(self, kind: Any, value: Any, implicit: Any) -> Any:
        if kind is yaml.ScalarNode:
            return _PLAIN if implicit[0] else yaml.resolver.BaseResolver.DEFAULT_SCALAR_TAG
        return super().resolve(kind, value, implicit)  # type: ignore[no-untyped-call]


def _construct_plain(loader: _EventLoader, node: yaml.ScalarNode) -> Any:
    return rcl_scalar(str(loader.construct_scalar(node)))


def _construct_merging(loader: _EventLoader, node: yaml.MappingNode) -> dict[Any, Any]:
    out: dict[Any, Any] = {}
    loader.flatten_mapping(node)
    for key_node, value_node in node.value:
        if not isinstance(key_node, yaml.ScalarNode):
            raise yaml.constructor.ConstructorError(
                None, None, "a mapping key must be a name", key_node.start_mark
            )
        key = str(loader.construct_scalar(key_node))  # names, never typed (rcl: strings)
        value = loader.construct_object(value_node, deep=True)
        old = out.get(key)
        out[key] = _merge(old, value) if isinstance(old, dict) else value
    return out


def _merge(old: dict[Any, Any], new: Any) -> Any:
    if not isinstance(new, dict):
        return new
    merged = dict(old)
    for k, v in new.items():
        merged[k] = _merge(merged[k], v) if isinstance(merged.get(k), dict) else v
    return merged


_EventLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_merging)
_EventLoader.add_constructor(_PLAIN, _construct_plain)


@dataclass
class ParamFile:
    """A parameter file's node sections, merged as rcl merges them.

    Attributes:
        source: where it came from (a path, for messages).
        sections: node-name pattern (as spelled) -> flat parameters, in file order; a
            name written twice is one section holding both.
    """

    source: str
    sections: dict[str, dict[str, Any]] = field(default_factory=dict)

    def values_for(self, fqn: str) -> dict[str, Any]:
        """What a node ``fqn`` (``/psmeid_trigger``, ``/boat/psmeid_plant``) receives."""
        if not fqn.startswith("/"):
            fqn = "/" + fqn
        out: dict[str, Any] = {}
        for name, params in self.sections.items():
            if match_node(name, fqn):
                out.update(params)
        return out

    def with_parameter_overrides(self, values: Mapping[str, Any]) -> ParamFile:
        """The file as a node sees it with ``-p key:=value`` after ``--params-file``.

        rcl puts a ``-p`` value in the ``/**`` section, at that section's place: the
        file's own ``/**`` if it has one, else a new one after the file's sections. So a
        node section written after ``/**`` beats a ``-p`` for the same key (rcl's rule,
        checked against rcl in tests/ros/test_paramfile_rcl.py).
        """
        sections = {k: dict(v) for k, v in self.sections.items()}
        sections.setdefault("/**", {}).update(values)
        return ParamFile(source=self.source, sections=sections)

    def unmatched(self, fqns: Iterable[str]) -> list[str]:
        """Sections that reach none of the nodes ``fqns``."""
        fqns = list(fqns)
        return [s for s in self.sections if not any(match_node(s, f) for f in fqns)]

    def check_reaches(self, names: Iterable[str], namespace: str = "/") -> None:
        """Refuse a section that reaches none of the nodes (a typo in a node name).

        Raises:
            ParameterError: naming the section, with the closest node name.
        """
        names = list(names)
        fqns = [node_fqn(n, namespace) for n in names]
        for section in self.unmatched(fqns):
            hint = did_you_mean(section.strip("/").split("/")[-1], names)
            raise ParameterError(
                section,
                "section",
                "a section reaching one of the nodes " + ", ".join(fqns) + hint,
                self.source,
            )


def _rcl_type(value: Any) -> str:
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int):
        return "integer"
    if isinstance(value, float):
        return "double"
    return "string"


def _flatten(params: Mapping[Any, Any], source: str, prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in params.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            if not value:
                raise ParameterError(name, value, "a value or a parameter namespace", source)
            out.update(_flatten(value, source, name + "."))
            continue
        if isinstance(value, list):
            if not value:
                raise ParameterError(name, value, "a non-empty list (rcl refuses [])", source)
            kinds = {_rcl_type(v) for v in value}
            if len(kinds) > 1 or any(isinstance(v, (dict, list)) for v in value):
                raise ParameterError(
                    name, value, "a list of one type (rcl refuses mixed lists)", source
                )
        out[name] = value
    return out


def _sections(data: Mapping[Any, Any], source: str, prefix: str = "") -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for name, body in data.items():
        full = f"{prefix}/{str(name).strip('/')}" if prefix else str(name)
        if not isinstance(body, dict) or not body:
            raise ParameterError(
                str(full),
                body,
                "a node section of the form '<node>: ros__parameters: {...}'",
                source,
            )
        if _PARAMS in body:
            extra = [k for k in body if k != _PARAMS]
            if extra:
                raise ParameterError(
                    f"{full}.{extra[0]}",
                    body[extra[0]],
                    f"only {_PARAMS} in a node section",
                    source,
                )
            params = body[_PARAMS] or {}
            if not isinstance(params, dict):
                raise ParameterError(f"{full}.{_PARAMS}", params, "a mapping of parameters", source)
            out.setdefault(full, {}).update(_flatten(params, source))
        else:
            for sub, params in _sections(body, source, full).items():
                out.setdefault(sub, {}).update(params)
    return out


def parse_param_value(text: str, source: str) -> Any:
    """A ``-p name:=value`` value as rcl reads it (a YAML value, rcl's scalar typing).

    Raises:
        ParameterError: not a YAML scalar or list of one type.
    """
    try:
        value = yaml.load(text, Loader=_EventLoader)
    except (yaml.YAMLError, RecursionError):
        raise ParameterError(source, text, "a YAML value (number, word, [list])") from None
    if text.strip() == "" or isinstance(value, dict):
        raise ParameterError(source, text, "a YAML value (number, word, [list])")
    return _flatten({"v": value}, source)["v"]


def parse_param_text(text: str, source: str) -> ParamFile:
    """Parse parameter-file text (see the module docstring for the rules).

    Raises:
        PsmeidError: not YAML (with the line), or not a mapping of node sections.
        ParameterError: a malformed section or list.
    """
    try:
        data = yaml.load(text, Loader=_EventLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise PsmeidError(
            f"parameter file '{source}' is not valid YAML{where}: {problem}"
        ) from None
    except RecursionError:
        raise PsmeidError(f"parameter file '{source}' is nested too deeply") from None
    except ValueError as exc:  # an integer of more than 4,300 digits (Python's int limit)
        raise PsmeidError(
            f"parameter file '{source}' cannot be read: {str(exc).split(';')[0][:120]}"
        ) from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise PsmeidError(
            f"parameter file '{source}' must map node names to 'ros__parameters:' sections"
        )
    try:
        return ParamFile(source=source, sections=_sections(data, source))
    except RecursionError:
        raise PsmeidError(f"parameter file '{source}' is nested too deeply") from None


def read_param_file(path: str | Path) -> ParamFile:
    """Read a ROS 2 parameter file.

    Raises:
        PsmeidError: missing/unreadable file, or see :func:`parse_param_text`.
    """
    p = Path(path)
    if not p.is_file():
        raise PsmeidError(f"parameter file '{p}' does not exist or is not a file")
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise PsmeidError(f"parameter file '{p}' cannot be read: {exc}") from None
    return parse_param_text(text, str(p))


def node_values(
    sections: Mapping[str, Mapping[str, Any]], node: str, namespace: str = "/"
) -> dict[str, Any]:
    """Parameters the node ``node`` (in ``namespace``) receives: every section matching its
    fully qualified name, in file order (``/**``, ``/**/node``, ``node`` ...), as rcl does."""
    pf = ParamFile(source="", sections={k: dict(v) for k, v in sections.items()})
    return pf.values_for(node_fqn(node, namespace))


def parse_set_overrides(items: Iterable[str]) -> dict[str, Any]:
    """Parse ``key=value`` strings (from ``--set``) into a mapping.

    Values are read as YAML scalars/lists (``1e-6``, ``true``, ``[0, 0.01]``, ``psmeid``).

    Raises:
        ParameterError: an item is not of the form ``key=value``.
    """
    out: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ParameterError(item, item, "the form key=value", "--set")
        try:
            value = yaml.load(text, Loader=_NoAliases) if text.strip() else None
        except yaml.composer.ComposerError:  # an anchor or alias: rcl refuses them
            raise ParameterError(
                key, text, "a value without YAML anchors or aliases (rcl refuses them)", "--set"
            ) from None
        except (yaml.YAMLError, ValueError, RecursionError):  # 5,000 digits, 2,000 deep
            value = text
        if isinstance(value, str):  # YAML 1.1 reads 1e-6 (no dot) as a string
            with contextlib.suppress(ValueError):
                number = float(value)
                if math.isfinite(number) or "inf" in value.lower():
                    value = number  # (not 5,000 digits read as inf)
        if key in out and out[key] != value:
            raise ParameterError(key, value, _once(out[key], "--set"), "--set")
        out[key] = value
    return out


def _once(first: Any, source: str) -> str:
    return f"one value per key, given once ({source} gives it {first!r})"


def check_given_once(
    first: Mapping[str, Any], first_source: str, second: Mapping[str, Any], second_source: str
) -> None:
    """A key given in two sources of one command (``--set`` and ``--ros-args -p``) with
    two values is refused: neither would win silently.

    Raises:
        ParameterError: naming the key, the second value and the first.
    """
    for key in first:
        if key in second and second[key] != first[key]:
            raise ParameterError(key, second[key], _once(first[key], first_source), second_source)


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
        if key not in own and key not in PHYSICS_SPECS:
            hint = did_you_mean(str(key), [*PHYSICS_SPECS, *sorted(own)])
            raise ParameterError(
                key, value, f"a physics parameter or a parameter of {node}{hint}", source
            )
    physics = {k: v for k, v in values.items() if k not in own}
    node_part = {k: v for k, v in values.items() if k in own}
    return physics, node_part


def route(
    items: Iterable[str] | Mapping[str, Any], source: str = "--set"
) -> tuple[dict[str, Any], dict[str, dict[str, Any]]]:
    """Split ``--set key=value`` overrides (or ``-p`` values) into physics and node keys.

    Returns:
        (physics: key -> raw value, nodes: node name -> key -> raw value); a key owned by
        a node goes to every node owning it, anything else is physics (checked later, with
        the closest name).

    Raises:
        ParameterError: ``use_sim_time`` (the suite sets it) or ``bag_path`` (``--out``).
    """
    values = dict(items) if isinstance(items, Mapping) else parse_set_overrides(items)
    physics: dict[str, Any] = {}
    nodes: dict[str, dict[str, Any]] = {n: {} for n in NODE_NAMES}
    for key, value in values.items():
        if key == "use_sim_time":
            raise ParameterError(key, value, "set by the suite (plant false, trigger true)", source)
        if key == "bag_path":
            raise ParameterError(key, value, "given with --out", source)
        owners = [n for n in NODE_NAMES if key in NODE_KEYS[n]]
        if owners:
            for n in owners:
                nodes[n][key] = value
        else:
            physics[key] = value
    return physics, nodes
