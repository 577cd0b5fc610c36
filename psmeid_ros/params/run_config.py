"""One run's configuration: read once, validated once, handed to every node (pure).

One ROS 2 parameter file feeds every node: physics parameters sit under ``/**`` (all
nodes), node-specific ones under the node's name (``psmeid_plant``, ``/**/psmeid_trigger``,
``psmeid_logger``). The file is read with rcl's meaning (:mod:`psmeid_ros.params.sources`:
repeated sections merge, wildcards match as rclpy matches them), so the offline tools read
it as the nodes do.

:meth:`RunConfig.load` takes the file and the overrides of a ``psmeid run`` (``--set``,
``--ros-args -p``, flags), works out what each node receives, and validates it all into a
frozen :class:`RunConfig`: the plant's physics, each node's settings, the trigger core's
values with its release delay resolved. In one process the nodes take this object
(``config=``); across processes :meth:`RunConfig.param_file_text` is the one parameter file
rcl reads for them. :func:`load_plant_params` is the physics part alone, for the offline
tools.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from psmeid_ros.errors import ParameterError, PsmeidError
from psmeid_ros.params.nodes import (
    LoggerSettings,
    PlantSettings,
    TriggerSettings,
    trigger_core_values,
)
from psmeid_ros.params.physics import PlantParams
from psmeid_ros.params.sources import (
    ParamFile,
    node_fqn,
    parse_set_overrides,
    read_param_file,
    route,
    split_physics,
)
from psmeid_ros.params.spec import ParamSpec, coerce
from psmeid_ros.params.table import (
    LOGGER_NODE,
    NODE_NAMES,
    NODE_PARAMS,
    PHYSICS_SPECS,
    PLANT_NODE,
    TRIGGER_NODE,
)

__all__ = [
    "NodeConfig",
    "RunConfig",
    "load_param_file",
    "load_plant_params",
]

#: The order nodes are checked in (and started in: the plant last).
CHECK_ORDER: tuple[str, ...] = (LOGGER_NODE, TRIGGER_NODE, PLANT_NODE)

_BOOL_SPEC = ParamSpec("bool")


def load_param_file(path: str | Path) -> dict[str, dict[str, Any]]:
    """Read a ROS 2 parameter file into ``{section: {key: value}}``, merged as rcl merges
    (see :mod:`psmeid_ros.params.sources`).

    Raises:
        PsmeidError: missing/unreadable file or YAML syntax error (with line).
        ParameterError: a section without ``ros__parameters``, a mixed or empty list.
    """
    return read_param_file(path).sections


def _load_physics(
    pf: ParamFile | None,
    overrides: Mapping[str, Any],
    node: str,
    namespace: str,
) -> PlantParams:
    params = PlantParams()
    if pf is not None:
        pf.check_reaches(NODE_NAMES, namespace)
        values = pf.values_for(node_fqn(node, namespace))
        if not values:
            raise PsmeidError(
                f"parameter file '{pf.source}' has no parameters for node '{node}' "
                f"(expected a '/**' or '{node}' section)"
            )
        physics, _ = split_physics(values, node, pf.source)
        params = PlantParams.from_mapping(physics, source=pf.source, check_stability=False)
    if overrides:
        physics, _ = split_physics(overrides, node, "--set")
        params = PlantParams.from_mapping(
            physics, source="--set", base=params, check_stability=False
        )
    params.validate(check_stability=True)
    return params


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
    pf = read_param_file(path) if path is not None else None
    extra = dict(overrides) if isinstance(overrides, Mapping) else parse_set_overrides(overrides)
    return _load_physics(pf, extra, node, namespace)


@dataclass(frozen=True)
class NodeConfig:
    """What one node of the run receives.

    Attributes:
        name: the node's name.
        values: every key it receives (physics and its own), canonical, as rcl would give
            them from the user's file and overrides.
        physics: its physics parameters.
    """

    name: str
    values: Mapping[str, Any]
    physics: PlantParams


@dataclass(frozen=True)
class RunConfig:
    """A validated run configuration.

    Attributes:
        physics: the plant's physics parameters (the DP5 step checked).
        plant, trigger, logger: the nodes' settings.
        trigger_core: the trigger core's keys (``TriggerParams``' fields), its
            ``delay_samples`` resolved (``-1``: from the trigger's physics).
        nodes: node name -> what it receives.
        namespace: the nodes' namespace.
        source: the parameter file (None: the built-in defaults).
    """

    physics: PlantParams
    plant: PlantSettings
    trigger: TriggerSettings
    logger: LoggerSettings
    trigger_core: Mapping[str, Any]
    nodes: Mapping[str, NodeConfig] = field(repr=False)
    namespace: str = "/"
    source: str | None = None

    @property
    def release_delay_samples(self) -> int:
        """The trigger's release delay, samples (what the plant's auto batch stays under)."""
        return int(self.trigger_core["delay_samples"])

    @classmethod
    def load(
        cls,
        params_file: str | Path | None,
        overrides: Iterable[str] | Mapping[str, Any] = (),
        *,
        nodes: Mapping[str, Mapping[str, Any]] | None = None,
        namespace: str = "/",
        bag_path: str | Path | None = None,
        origins: Mapping[str, str] | None = None,
    ) -> RunConfig:
        """Read the file once and validate everything each node will receive.

        Args:
            params_file: the ROS 2 parameter file (None: the built-in defaults).
            overrides: ``--set``/``-p`` values (``key=value`` strings or a mapping); a node
                key goes to the nodes owning it, anything else is physics, to every node.
            nodes: further node keys by node (``--mode``, ``--trigger`` ...).
            namespace: the nodes' namespace (from ``-r __ns:=``).
            bag_path: the logger's bag directory (``--out``).
            origins: key -> where an override came from when not ``--set`` (e.g.
                ``--ros-args -p``), for the messages.

        Raises:
            ParameterError / PsmeidError: the first problem found, in one line.
        """
        try:
            return cls._load(params_file, overrides, nodes, namespace, bag_path)
        except ParameterError as exc:
            where = (origins or {}).get(exc.key)
            if where is None or exc.source != "--set":
                raise
            raise ParameterError(exc.key, exc.value, exc.allowed, where) from None

    @classmethod
    def _load(
        cls,
        params_file: str | Path | None,
        overrides: Iterable[str] | Mapping[str, Any],
        nodes: Mapping[str, Mapping[str, Any]] | None,
        namespace: str,
        bag_path: str | Path | None,
    ) -> RunConfig:
        physics_raw, routed = route(overrides)
        for node, values in (nodes or {}).items():
            routed[node].update(values)
        pf = read_param_file(params_file) if params_file is not None else None
        # the physics first, the file's then the overrides' (their messages name them),
        # with the DP5 step checked
        physics = _load_physics(pf, physics_raw, PLANT_NODE, namespace)
        canonical = physics.as_mapping()
        given_physics = {k: canonical.get(k, v) for k, v in physics_raw.items()}
        if pf is None:
            pf = ParamFile("")
        source = str(params_file)  # for messages ("None": the built-in defaults)
        bag = None if bag_path is None else str(bag_path)
        pf.check_reaches(NODE_NAMES, namespace)
        received: dict[str, dict[str, Any]] = {}
        own: dict[str, dict[str, Any]] = {}
        settings: dict[str, Any] = {}
        node_physics: dict[str, PlantParams] = {}
        for node in CHECK_ORDER:
            _node_settings(node, routed[node], "--set", bag)
            given = {**given_physics, **routed[node]}
            if node == LOGGER_NODE and bag is not None:
                given["bag_path"] = bag
            # what rcl gives the node: the file's sections it matches, -p in '/**'
            values = pf.with_parameter_overrides(given).values_for(node_fqn(node, namespace))
            for key, value in given.items():
                if values.get(key) != value:
                    raise ParameterError(
                        key,
                        value,
                        f"a value that reaches {node}: a section of {source} matching it comes "
                        "after '/**' and sets this key, and rcl applies sections in file "
                        "order (put the node sections before '/**')",
                        "--set",
                    )
            phys, mine = split_physics(values, node, source)
            # what a node's section holds besides its own keys must be physics (the node
            # would refuse it at start): e.g. the plant's 'mode' under psmeid_trigger
            node_physics[node] = PlantParams.from_mapping(
                phys, source=source, check_stability=False
            )
            settings[node] = _node_settings(node, mine, source, bag)
            received[node] = values
            own[node] = mine
        plant: PlantSettings = settings[PLANT_NODE]
        trigger: TriggerSettings = settings[TRIGGER_NODE]
        logger: LoggerSettings = settings[LOGGER_NODE]
        _check_idle_timeouts(plant, trigger, logger)
        core = trigger_core_values(
            own[TRIGGER_NODE],
            default_delay=node_physics[TRIGGER_NODE].release_delay_samples,
            source=source,
        )
        _check_cpus(settings)
        _check_delay(int(core["delay_samples"]), physics)
        # the plant's physics as the node reads them (file and overrides at once) are the
        # physics checked above; should they differ, their step is checked too
        if node_physics[PLANT_NODE] == physics:
            node_physics[PLANT_NODE] = physics
        else:
            node_physics[PLANT_NODE].validate(check_stability=True)
        return cls(
            physics=node_physics[PLANT_NODE],
            plant=plant,
            trigger=trigger,
            logger=logger,
            trigger_core=core,
            nodes={
                n: NodeConfig(n, _canonical(n, received[n]), node_physics[n]) for n in NODE_NAMES
            },
            namespace=namespace,
            source=None if params_file is None else str(params_file),
        )

    def param_file_text(self) -> str:
        """The one ROS 2 parameter file of a multi-process run: a section per node (its
        fully qualified name) with what it receives, typed as rcl reads them back."""
        data = {
            node_fqn(n, self.namespace): {
                "ros__parameters": {k: _yaml_value(v) for k, v in cfg.values.items()}
            }
            for n, cfg in self.nodes.items()
        }
        return yaml.dump(data, Dumper=_Dumper, sort_keys=False, default_flow_style=None)

    def write_param_file(self, path: str | Path) -> Path:
        """Write :meth:`param_file_text` to ``path``; returns it."""
        p = Path(path)
        p.write_text(self.param_file_text(), encoding="utf-8")
        return p


class _Dumper(yaml.SafeDumper):
    """Every string quoted: rcl types an unquoted scalar itself (a bag path ``1e5`` would
    be a double)."""


def _quoted(dumper: yaml.SafeDumper, text: str) -> yaml.Node:
    return dumper.represent_scalar("tag:yaml.org,2002:str", text, style="'")


def _mapping(dumper: yaml.SafeDumper, data: dict[str, Any]) -> yaml.Node:
    pairs = [
        (dumper.represent_scalar("tag:yaml.org,2002:str", str(k)), dumper.represent_data(v))
        for k, v in data.items()
    ]  # names plain, values as typed
    return yaml.MappingNode("tag:yaml.org,2002:map", pairs, flow_style=False)


_Dumper.add_representer(str, _quoted)
_Dumper.add_representer(dict, _mapping)


def _canonical(node: str, values: Mapping[str, Any]) -> dict[str, Any]:
    table = NODE_PARAMS[node]
    out: dict[str, Any] = {}
    for key, raw in values.items():
        spec = PHYSICS_SPECS.get(key) or (table[key].spec if key in table else None)
        if spec is None:  # use_sim_time
            out[key] = coerce(key, raw, _BOOL_SPEC, None)
        else:
            out[key] = coerce(key, raw, spec, None)
    return out


def _yaml_value(value: Any) -> Any:
    """A canonical value as rcl reads it back to the type the node declares."""
    if value is None:
        return "auto"
    if isinstance(value, tuple):
        return list(value)
    return value


def _node_settings(
    node: str, values: Mapping[str, Any], source: str, bag: str | None
) -> PlantSettings | TriggerSettings | LoggerSettings:
    if node == PLANT_NODE:  # use_sim_time: true refused (the plant is the clock)
        return PlantSettings.from_mapping(values, source)
    values = {k: v for k, v in values.items() if k != "use_sim_time"}
    if node == LOGGER_NODE:
        extra = {} if bag is None else {"bag_path": bag}
        return LoggerSettings.from_mapping({**values, **extra}, source)
    settings = TriggerSettings.from_mapping(values, source)
    trigger_core_values(values, default_delay=0, source=source)
    return settings


def _check_cpus(settings: Mapping[str, Any]) -> None:
    """A ``cpu_affinity`` naming a CPU this process may not run on (the table's range
    cannot know the machine): refused before any node starts."""
    allowed = sorted(os.sched_getaffinity(0))
    for node, value in settings.items():
        cpu = int(getattr(value, "cpu_affinity", -1))
        if cpu >= 0 and cpu not in allowed:
            raise ParameterError(
                "cpu_affinity",
                cpu,
                f"-1 (no pinning) or a CPU of this machine: {_cpu_list(allowed)}",
                node,
            )


def _cpu_list(cpus: list[int]) -> str:
    if cpus == list(range(cpus[0], cpus[-1] + 1)) and len(cpus) > 2:
        return f"{cpus[0]}-{cpus[-1]}"
    return ", ".join(map(str, cpus))


def _check_delay(delay: int, physics: PlantParams) -> None:
    """A release delay longer than the run: the release could never come within it."""
    n = physics.n_samples
    if delay > n:
        raise ParameterError(
            "delay_samples",
            delay,
            f"-1 (from release_delay_factor) or 0 to {n} (the run's last sample: t_end = "
            f"{physics.t_end:g} s at {physics.sample_rate:g} Hz)",
            "psmeid_trigger",
        )


def _check_idle_timeouts(
    plant: PlantSettings, trigger: TriggerSettings, logger: LoggerSettings
) -> None:
    """In lockstep the plant may pause up to ``status_timeout`` between two samples: the
    trigger's and the logger's ``idle_timeout`` must be longer (or 0, off)."""
    if plant.mode != "lockstep":
        return
    for node, value in ((TRIGGER_NODE, trigger.idle_timeout), (LOGGER_NODE, logger.idle_timeout)):
        if 0 < value <= plant.status_timeout:
            raise ParameterError(
                "idle_timeout",
                value,
                f"0 (off) or more than the plant's status_timeout = {plant.status_timeout:g} s",
                node,
            )
