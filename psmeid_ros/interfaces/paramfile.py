"""ROS 2 parameter files read with rcl's meaning, in pure Python (no rclpy).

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
  mapping: two ``/**`` sections were once read as the second alone.)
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
"""

from __future__ import annotations

import difflib
import math
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from psmeid_ros.errors import ParameterError, PsmeidError

__all__ = [
    "ParamFile",
    "match_node",
    "node_fqn",
    "parse_param_text",
    "parse_param_value",
    "rcl_scalar",
    "read_param_file",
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


class _EventLoader(yaml.SafeLoader):
    """SafeLoader that types scalars and merges repeated keys as rcl's event parser does."""

    def resolve(self, kind: Any, value: Any, implicit: Any) -> Any:
        if kind is yaml.ScalarNode:
            return _PLAIN if implicit[0] else yaml.resolver.BaseResolver.DEFAULT_SCALAR_TAG
        return super().resolve(kind, value, implicit)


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
            near = difflib.get_close_matches(section.strip("/").split("/")[-1], names, n=1)
            hint = f"; did you mean '{near[0]}'?" if near else ""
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
