"""``--ros-args`` given to a ``psmeid`` verb (pure): parameters and remapping rules.

``psmeid run ... --ros-args -p threshold:=3.0 -r /psmeid/plant/sample:=/hull/sample`` passes
``-p`` values beside ``--set`` (the same keys, the same checks: a physics key to every node,
a node key to its node) and ``-r`` rules to every node, as ``ros2 run`` would. ``-r
__ns:=/boat`` puts the nodes in a namespace. Values are read as rcl reads a ``-p`` value
(:func:`~psmeid_ros.params.sources.parse_param_value`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from psmeid_ros.errors import ParameterError
from psmeid_ros.params.sources import parse_param_value

__all__ = ["RosArgs", "parse_ros_args", "resolve_name", "split_ros_args"]

_PARAM = ("-p", "--param")
_REMAP = ("-r", "--remap")


@dataclass
class RosArgs:
    """Parsed ``--ros-args``.

    Attributes:
        params: ``-p`` name -> value (rcl's typing), in order.
        remaps: ``-r`` (from, to) topic rules, in order.
        namespace: ``-r __ns:=...`` (``/`` without).
    """

    params: dict[str, Any] = field(default_factory=dict)
    remaps: list[tuple[str, str]] = field(default_factory=list)
    namespace: str = "/"

    def node_args(self) -> list[str]:
        """The remapping part of a node's ``--ros-args`` (parameters go their own way)."""
        out: list[str] = []
        if self.namespace != "/":
            out += ["-r", f"__ns:={self.namespace}"]
        for a, b in self.remaps:
            out += ["-r", f"{a}:={b}"]
        return out


def split_ros_args(argv: Sequence[str]) -> tuple[list[str], list[str] | None]:
    """(the verb's own arguments, what follows ``--ros-args`` up to ``--``; None: absent)."""
    argv = list(argv)
    if "--ros-args" not in argv:
        return argv, None
    i = argv.index("--ros-args")
    rest = argv[i + 1 :]
    end = rest.index("--") if "--" in rest else len(rest)
    return argv[:i] + rest[end + 1 :], rest[:end]


def parse_ros_args(items: Sequence[str]) -> RosArgs:
    """Parse ``-p name:=value`` and ``-r from:=to`` (also ``--param``, ``--remap``).

    Raises:
        ParameterError: another ROS argument, a rule without ``:=``, a node-name remap.
    """
    out = RosArgs()
    it = iter(items)
    for flag in it:
        if flag not in (*_PARAM, *_REMAP):
            raise ParameterError(
                "--ros-args",
                flag,
                "-p name:=value or -r from:=to (also --param, --remap)",
            )
        rule = next(it, None)
        if rule is None or ":=" not in rule or rule.startswith(":="):
            raise ParameterError(f"--ros-args {flag}", rule, "name:=value")
        name, _, value = rule.partition(":=")
        if flag in _PARAM:
            out.params[name] = parse_param_value(value, f"--ros-args -p {name}")
        elif name == "__ns":
            if not value.startswith("/") or "//" in value:
                raise ParameterError("--ros-args -r __ns", value, "an absolute namespace")
            out.namespace = value.rstrip("/") or "/"
        elif name in ("__node", "__name"):
            raise ParameterError(
                "--ros-args -r __node", value, "the suite's node names (not remappable)"
            )
        else:
            if not value:
                raise ParameterError(f"--ros-args -r {name}", value, "a topic name")
            out.remaps.append((name, value))
    return out


def resolve_name(name: str, args: RosArgs) -> str:
    """A suite topic's resolved name: the first matching ``-r`` rule (absolute names), else
    the name (the suite's topics are absolute, so a namespace does not move them)."""
    for a, b in args.remaps:
        if a == name:
            return b if b.startswith("/") else (args.namespace.rstrip("/") + "/" + b)
    return name
