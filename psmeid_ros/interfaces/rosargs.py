"""``--ros-args`` given to a ``psmeid`` verb (pure): parameters and remapping rules.

``psmeid run ... --ros-args -p threshold:=3.0 -r /psmeid/plant/sample:=/hull/sample`` passes
``-p`` values beside ``--set`` (the same keys, the same checks: a physics key to every node,
a node key to its node) and ``-r`` rules to every node, as ``ros2 run`` would. ``-r
__ns:=/boat`` puts the nodes in a namespace. Values are read as rcl reads a ``-p`` value
(:func:`~psmeid_ros.params.sources.parse_param_value`). ``--params-file FILE`` is the run's
parameter file (the one ``--params`` names: the run reads it once). ``--log-level LEVEL``
and ``--log-level NAME:=LEVEL`` (a logger, e.g. ``psmeid_plant``) go to every node as rcl
takes them. ``--enclave`` is refused: the launcher gives each run an enclave of its own,
its identity in the ROS graph (:mod:`psmeid_ros.ros.identity`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from psmeid_ros.errors import ParameterError
from psmeid_ros.params.sources import parse_param_value

__all__ = ["LOG_LEVELS", "RosArgs", "parse_ros_args", "resolve_name", "split_ros_args"]

_PARAM = ("-p", "--param")
_REMAP = ("-r", "--remap")
_PARAMS_FILE = ("--params-file",)
_LOG_LEVEL = ("--log-level",)
_ENCLAVE = ("-e", "--enclave")
#: rcl's severities (``--log-level``), case-insensitive as rcl reads them.
LOG_LEVELS = ("debug", "info", "warn", "error", "fatal")
_ALLOWED = (
    "-p name:=value, -r from:=to, --params-file FILE, --log-level [NAME:=]LEVEL "
    "(also --param, --remap)"
)


@dataclass
class RosArgs:
    """Parsed ``--ros-args``.

    Attributes:
        params: ``-p`` name -> value (rcl's typing), in order.
        remaps: ``-r`` (from, to) topic rules, in order.
        namespace: ``-r __ns:=...`` (``/`` without).
        params_files: ``--params-file`` paths, in order.
        log_levels: ``--log-level`` values (``LEVEL`` or ``NAME:=LEVEL``), in order.
    """

    params: dict[str, Any] = field(default_factory=dict)
    remaps: list[tuple[str, str]] = field(default_factory=list)
    namespace: str = "/"
    params_files: list[str] = field(default_factory=list)
    log_levels: list[str] = field(default_factory=list)

    def log_args(self) -> list[str]:
        """The ``--log-level`` part of a node's (or a process's) ROS arguments."""
        out: list[str] = []
        for level in self.log_levels:
            out += ["--log-level", level]
        return out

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
    """Parse ``-p name:=value``, ``-r from:=to`` (also ``--param``, ``--remap``),
    ``--params-file FILE`` and ``--log-level [NAME:=]LEVEL``.

    Raises:
        ParameterError: another ROS argument (``--enclave`` with its reason), a rule
            without ``:=``, a node-name remap, a log level rcl does not know.
    """
    out = RosArgs()
    it = iter(items)
    for flag in it:
        if flag in _ENCLAVE:
            raise ParameterError(
                f"--ros-args {flag}",
                next(it, None),
                "no enclave: the launcher gives each run an enclave of its own, its identity "
                "in the ROS graph (nodes started by hand take --enclave as rcl does)",
            )
        if flag not in (*_PARAM, *_REMAP, *_PARAMS_FILE, *_LOG_LEVEL):
            raise ParameterError("--ros-args", flag, _ALLOWED)
        if flag in _PARAMS_FILE:
            path = next(it, None)
            if not path or path.startswith("-"):
                raise ParameterError("--ros-args --params-file", path, "a parameter file path")
            out.params_files.append(path)
            continue
        if flag in _LOG_LEVEL:
            out.log_levels.append(_log_level(next(it, None)))
            continue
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


def _log_level(text: str | None) -> str:
    """A ``--log-level`` value checked as rcl checks it: ``LEVEL`` or ``NAME:=LEVEL``."""
    if text is None or text.startswith("-"):
        raise ParameterError(
            "--ros-args --log-level", text, f"[NAME:=]LEVEL, LEVEL one of {', '.join(LOG_LEVELS)}"
        )
    name, sep, level = text.rpartition(":=")
    where = f"--ros-args --log-level {name}" if sep else "--ros-args --log-level"
    if sep and not name:
        raise ParameterError(where, text, "a logger name before ':=' (e.g. psmeid_plant)")
    if level.lower() not in LOG_LEVELS:
        raise ParameterError(where, level, ", ".join(LOG_LEVELS))
    return text


def resolve_name(name: str, args: RosArgs) -> str:
    """A suite topic's resolved name: the first matching ``-r`` rule (absolute names), else
    the name (the suite's topics are absolute, so a namespace does not move them)."""
    for a, b in args.remaps:
        if a == name:
            return b if b.startswith("/") else (args.namespace.rstrip("/") + "/" + b)
    return name
