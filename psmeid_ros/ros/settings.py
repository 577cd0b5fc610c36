"""Node-specific parameters of the plant, trigger and logger (pure: no rclpy).

Physics parameters (the ``/**`` section) become :class:`~psmeid_ros.model.params.PlantParams`;
the keys listed in :data:`psmeid_ros.config.NODE_KEYS` for a node are checked here, with
the same one-line :class:`~psmeid_ros.errors.ParameterError` (key, value, allowed range).
The command line uses these before starting any node, the nodes again at start.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from psmeid_ros.errors import ParameterError
from psmeid_ros.ros.topics import SUITE_TOPICS

__all__ = [
    "IDLE_TIMEOUT_S",
    "MODES",
    "PLANT_RESULT_PREFIX",
    "LoggerSettings",
    "PlantSettings",
    "TriggerSettings",
]

MODES = ("lockstep", "paced")

#: Line prefix of the plant process's end-of-run report on stdout (then one JSON object).
PLANT_RESULT_PREFIX = "PSMEID_PLANT_RESULT "

#: Default ``idle_timeout`` of the trigger and the logger, s (wall): longer than the plant's
#: default ``status_timeout`` (2 s), the longest legitimate pause between two samples of a
#: lockstep run.
IDLE_TIMEOUT_S = 5.0


def _float(
    key: str, value: Any, lo: float, hi: float, source: str | None, *, lo_open: bool
) -> float:
    bracket = "(" if lo_open else "["
    allowed = f"a finite number in {bracket}{lo:g}, {hi:g}]"
    if isinstance(value, bool):
        raise ParameterError(key, value, allowed, source)
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ParameterError(key, value, allowed, source) from None
    ok = math.isfinite(number) and (number > lo if lo_open else number >= lo) and number <= hi
    if not ok:
        raise ParameterError(key, value, allowed, source)
    return number


def _int(key: str, value: Any, lo: int, hi: int, source: str | None) -> int:
    allowed = f"an integer in [{lo}, {hi}]"
    if isinstance(value, float) and value.is_integer():
        value = int(value)
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise ParameterError(key, value, allowed, source)
    return value


def _bool(key: str, value: Any, source: str | None) -> bool:
    if isinstance(value, bool):
        return value
    if isinstance(value, str) and value.lower() in ("true", "false"):
        return value.lower() == "true"
    raise ParameterError(key, value, "true or false", source)


def _idle_timeout(value: Any, source: str | None) -> float:
    return _float("idle_timeout", value, 0.0, 3600.0, source, lo_open=False)


def _unknown(values: Mapping[str, Any], known: set[str], source: str | None) -> None:
    for key, value in values.items():
        if key not in known:
            raise ParameterError(key, value, "one of " + ", ".join(sorted(known)), source)


@dataclass(frozen=True)
class PlantSettings:
    """How the plant node runs (wall-clock quantities in s).

    Attributes:
        mode: ``lockstep`` (wait for the trigger's status of every sample: deterministic)
            or ``paced`` (free-running at ``real_time_factor``).
        real_time_factor: sim seconds per wall second in paced mode.
        status_timeout: lockstep: longest wait for a sample's trigger status before a
            fault ends the run, s (wall).
        end_linger: time the node stays up after the last sample, s (wall).
        wait_for_peers: subscriptions of the sample topic to wait for before sample 0
            (2: trigger and logger; 0: start at once).
        peer_timeout: longest wait for those peers, s (wall); then a fault.
        clock_every: publish ``/clock`` with every this many samples (and with the last):
            10 = 10 kHz sim clock at the 100 kHz sample rate; 1 = with every sample.
    """

    mode: str = "lockstep"
    real_time_factor: float = 0.01
    status_timeout: float = 2.0
    end_linger: float = 0.2
    wait_for_peers: int = 2
    peer_timeout: float = 30.0
    clock_every: int = 10

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], source: str | None = None) -> PlantSettings:
        """Validate the plant's own keys (``use_sim_time`` must be false: the plant is the
        clock).

        Raises:
            ParameterError: the first bad key or value.
        """
        values = dict(values)
        known = {
            "mode",
            "real_time_factor",
            "status_timeout",
            "end_linger",
            "wait_for_peers",
            "peer_timeout",
            "clock_every",
            "use_sim_time",
        }
        _unknown(values, known, source)
        if _bool("use_sim_time", values.pop("use_sim_time", False), source):
            raise ParameterError(
                "use_sim_time", True, "false (the plant publishes /clock itself)", source
            )
        kw: dict[str, Any] = {}
        if "mode" in values:
            mode = values["mode"]
            if mode not in MODES:
                raise ParameterError("mode", mode, "one of 'lockstep', 'paced'", source)
            kw["mode"] = mode
        if "real_time_factor" in values:
            kw["real_time_factor"] = _float(
                "real_time_factor", values["real_time_factor"], 0.0, 1000.0, source, lo_open=True
            )
        if "status_timeout" in values:
            kw["status_timeout"] = _float(
                "status_timeout", values["status_timeout"], 0.0, 3600.0, source, lo_open=True
            )
        if "end_linger" in values:
            kw["end_linger"] = _float(
                "end_linger", values["end_linger"], 0.0, 60.0, source, lo_open=False
            )
        if "wait_for_peers" in values:
            kw["wait_for_peers"] = _int("wait_for_peers", values["wait_for_peers"], 0, 64, source)
        if "peer_timeout" in values:
            kw["peer_timeout"] = _float(
                "peer_timeout", values["peer_timeout"], 0.0, 3600.0, source, lo_open=True
            )
        if "clock_every" in values:
            kw["clock_every"] = _int("clock_every", values["clock_every"], 1, 1_000_000, source)
        return cls(**kw)


@dataclass(frozen=True)
class TriggerSettings:
    """Trigger-node keys that are not the trigger core's.

    Attributes:
        wait_for_peers: subscriptions the status and release publishers must each have
            (plant and logger: 2) before the node subscribes to the samples, so that the
            plant, which waits for that subscription, starts only when every answer will
            be delivered and recorded.
        idle_timeout: once samples have arrived, end the node (exit status 3, one fault
            line) when none has arrived for this long, s (wall; 0: wait forever).
    """

    wait_for_peers: int = 2
    idle_timeout: float = IDLE_TIMEOUT_S

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], source: str | None = None) -> TriggerSettings:
        """Validate ``wait_for_peers`` and ``idle_timeout`` (the core's keys go to
        ``TriggerParams``)."""
        kw: dict[str, Any] = {}
        if "wait_for_peers" in values:
            kw["wait_for_peers"] = _int("wait_for_peers", values["wait_for_peers"], 0, 64, source)
        if "idle_timeout" in values:
            kw["idle_timeout"] = _idle_timeout(values["idle_timeout"], source)
        return cls(**kw)


@dataclass(frozen=True)
class LoggerSettings:
    """The logger's keys.

    Attributes:
        bag_path: bag directory to create.
        chunk_size: MCAP chunk bound, bytes.
        topics: topics to record (suite topics only: their types are known).
        overwrite: replace an existing bag at ``bag_path``.
        idle_timeout: once messages have arrived, close the bag and end the node (exit
            status 3, one fault line) when nothing has arrived for this long, s (wall;
            0: wait forever).
    """

    bag_path: str
    chunk_size: int = 64 * 1024
    topics: tuple[str, ...] = field(default_factory=lambda: tuple(t.name for t in SUITE_TOPICS))
    overwrite: bool = False
    idle_timeout: float = IDLE_TIMEOUT_S

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], source: str | None = None) -> LoggerSettings:
        """Validate the logger's keys.

        Raises:
            ParameterError: the first bad key or value (``bag_path`` is required).
        """
        values = dict(values)
        _unknown(
            values,
            {"bag_path", "chunk_size", "topics", "overwrite", "idle_timeout", "use_sim_time"},
            source,
        )
        path = values.get("bag_path")
        if not isinstance(path, str) or not path.strip():
            raise ParameterError("bag_path", path, "a non-empty directory path for the bag", source)
        kw: dict[str, Any] = {"bag_path": path}
        if "chunk_size" in values:
            kw["chunk_size"] = _int("chunk_size", values["chunk_size"], 1024, 1 << 30, source)
        if "overwrite" in values:
            kw["overwrite"] = _bool("overwrite", values["overwrite"], source)
        if "idle_timeout" in values:
            kw["idle_timeout"] = _idle_timeout(values["idle_timeout"], source)
        if "topics" in values:
            topics = values["topics"]
            names = {t.name for t in SUITE_TOPICS}
            allowed = "a list of suite topics: " + ", ".join(sorted(names))
            if isinstance(topics, str) or not isinstance(topics, Sequence) or not topics:
                raise ParameterError("topics", topics, allowed, source)
            for name in topics:
                if name not in names:
                    raise ParameterError("topics", list(topics), allowed, source)
            kw["topics"] = tuple(dict.fromkeys(topics))
        if "use_sim_time" in values:
            _bool("use_sim_time", values["use_sim_time"], source)
        return cls(**kw)
