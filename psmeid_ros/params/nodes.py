"""The nodes' own parameters as typed settings, built from the table (pure).

Physics parameters (the ``/**`` section) become :class:`~psmeid_ros.params.physics.PlantParams`;
a node's own keys are checked against its rows of :data:`psmeid_ros.params.table.TABLE`
(one validation, one-line :class:`~psmeid_ros.errors.ParameterError`: key, value, range).
Each settings class holds exactly its node's rows (the trigger's: those its decision core
does not read), with the table's defaults; tests/model/test_param_table.py ties them.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from psmeid_ros.errors import ParameterError
from psmeid_ros.params.physics import PlantParams
from psmeid_ros.params.spec import ParamSpec, coerce, did_you_mean
from psmeid_ros.params.table import (
    AUTO_PACED_BATCH,
    LOGGER_NODE,
    NODE_PARAMS,
    PLANT_NODE,
    TRIGGER_CORE_KEYS,
    TRIGGER_NODE,
    default,
    node_defaults,
)

__all__ = [
    "F32_MIN_NORMAL",
    "TRIGGER_SETTINGS_KEYS",
    "LoggerSettings",
    "PlantSettings",
    "TriggerSettings",
    "auto_batch",
    "f32",
    "resolve_delay_samples",
    "trigger_core_values",
    "validate_node_values",
]

#: The trigger node's keys that are not the trigger core's.
TRIGGER_SETTINGS_KEYS: tuple[str, ...] = tuple(
    k for k in NODE_PARAMS[TRIGGER_NODE] if k not in TRIGGER_CORE_KEYS
)

_BOOL = ParamSpec("bool")
_F32 = struct.Struct("<f")
#: Smallest normal float32 (FLT_MIN): thresholds below it are refused (the firmware
#: compares the float32 bits of a value and of the threshold as integers).
F32_MIN_NORMAL = 2.0**-126


def f32(x: float) -> float:
    """Round a Python float to the nearest IEEE float32 (inf beyond the range, NaN kept)."""
    try:
        return float(_F32.unpack(_F32.pack(x))[0])
    except OverflowError:
        return math.copysign(math.inf, x)


def trigger_core_values(
    values: Mapping[str, Any], *, default_delay: int | None, source: str | None = None
) -> dict[str, Any]:
    """The trigger core's keys of ``values`` checked against the table, defaults filled in.

    Args:
        values: raw values; keys other than the core's are ignored.
        default_delay: what ``delay_samples`` -1 (or absent) stands for; None: -1 refused.
        source: where the values came from, for messages.

    Raises:
        ParameterError: a bad value, a negative delay, a threshold that is no normal
            float32 (below 1.2e-38).
    """
    table = NODE_PARAMS[TRIGGER_NODE]
    out = {k: table[k].default for k in TRIGGER_CORE_KEYS}
    out.update(
        {k: coerce(k, values[k], table[k].spec, source) for k in TRIGGER_CORE_KEYS if k in values}
    )
    if default_delay is not None and out["delay_samples"] == -1:
        out["delay_samples"] = default_delay
    if out["delay_samples"] < 0:
        raise ParameterError(
            "delay_samples", values.get("delay_samples", -1), "an integer in [0, 1000000]", source
        )
    if not f32(out["threshold"]) >= F32_MIN_NORMAL:
        raise ParameterError(
            "threshold",
            out["threshold"],
            "a finite number in [1.1754944e-38, 1e9] (a normal float32)",
            source,
        )
    return out


def validate_node_values(
    node: str, values: Mapping[str, Any], source: str | None = None, *, partial: bool = False
) -> dict[str, Any]:
    """Check a node's own keys against its rows of the table.

    Args:
        node: one of the node names.
        values: raw values by key (``use_sim_time`` is checked as a bool and kept).
        source: where they came from, for messages.
        partial: only the given keys (a run-time set); else the defaults are filled in and a
            required key must be present.

    Returns:
        the canonical values (defaults filled in unless ``partial``).

    Raises:
        ParameterError: the first unknown key, bad value or missing required key.
    """
    table = NODE_PARAMS[node]
    out: dict[str, Any] = {} if partial else node_defaults(node)
    for key, raw in values.items():
        if key == "use_sim_time":
            out[key] = coerce(key, raw, _BOOL, source)
            continue
        if key not in table:
            raise ParameterError(
                key, raw, f"a parameter of {node}" + did_you_mean(str(key), table), source
            )
        out[key] = coerce(key, raw, table[key].spec, source)
    if not partial:
        for key, param in table.items():
            if param.default is None and key not in out:
                raise ParameterError(key, None, param.spec.describe(), source)
    return out


def resolve_delay_samples(value: int, physics: PlantParams) -> int:
    """The trigger's ``delay_samples``: ``-1`` (the table's default) is
    ``round(release_delay_factor T_w / sample period)`` of the physics."""
    return physics.release_delay_samples if value == -1 else value


def auto_batch(mode: str, on_bus: bool, release_delay_samples: int) -> int:
    """``samples_per_message: 0``: the batch size a plant chooses itself.

    Paced on the intra-process bus, :data:`~psmeid_ros.params.table.AUTO_PACED_BATCH`
    samples, but never more than the release delay (a batch that outlasts the delay
    releases late by construction: the command can only be applied from the next batch
    on); otherwise 1 (PlantSample messages).
    """
    if mode == "paced" and on_bus:
        return max(1, min(AUTO_PACED_BATCH, release_delay_samples))
    return 1


@dataclass(frozen=True)
class PlantSettings:
    """How the plant node runs (wall-clock quantities in s).

    Attributes:
        mode: ``lockstep`` (wait for the trigger's status of every sample: deterministic)
            or ``paced`` (free-running at ``real_time_factor``).
        real_time_factor: sim seconds per wall second in paced mode.
        pacing: paced mode: ``causal`` (the plant stalls rather than integrate past the
            trigger's ``release_free_until``: every release lands at its sample, stalls
            counted) or ``free`` (never waits: a late release is applied late).
        status_timeout: lockstep: longest wait for a sample's trigger status before a
            fault ends the run, s (wall).
        end_linger: time the node stays up after the last sample, s (wall).
        wait_for_peers: subscriptions of the sample topic to wait for before sample 0
            (2: trigger and logger; 0: start at once).
        peer_timeout: longest wait for those peers, s (wall); then a fault.
        clock_every: publish ``/clock`` with every this many samples (and with the last):
            10 = 10 kHz sim clock at the 100 kHz sample rate; 1 = with every sample.
        backlog_max: in one process, the messages the logger may hold unrecorded (its
            inbox on the intra-process bus); past that a lockstep or causal plant waits
            until half is left (a causal wait counts as a stall), a free one ends the run
            with a fault (it never waits).
        samples_per_message: N samples per message: 1 publishes ``PlantSample`` on
            ``/psmeid/plant/sample``, N > 1 ``PlantSampleBatch`` on ``/psmeid/plant/samples``;
            0 (the default) lets the plant choose (:func:`auto_batch`):
            ``AUTO_PACED_BATCH`` (25), at most the trigger's release delay (which may be
            set apart from the physics: the run's configuration resolves it), when paced
            on the intra-process bus, else 1.
        actuation: ``at_due`` (a release command is applied at the sample it names when it
            arrives in time, else on arrival) or ``on_arrival`` (always on arrival).
        episodes: paced: run the slam this many times back to back (one long-lived suite):
            after an episode's last sample the plant resets to t = 0 and flags the next
            sample STATE_EPISODE (the trigger re-arms); indices and stamps run on.
        cpu_affinity: the CPU the process is pinned to (-1: none).
        thread_priority: SCHED_FIFO priority 1..99 of every thread (0: normal scheduling).
        lock_memory: lock the process's memory (mlockall) against page faults.
    """

    mode: str = default("mode")
    real_time_factor: float = default("real_time_factor")
    pacing: str = default("pacing")
    status_timeout: float = default("status_timeout")
    end_linger: float = default("end_linger")
    wait_for_peers: int = default("wait_for_peers")
    peer_timeout: float = default("peer_timeout")
    clock_every: int = default("clock_every")
    backlog_max: int = default("backlog_max")
    samples_per_message: int = default("samples_per_message")
    actuation: str = default("actuation")
    episodes: int = default("episodes")
    cpu_affinity: int = default("cpu_affinity")
    thread_priority: int = default("thread_priority")
    lock_memory: bool = default("lock_memory")

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], source: str | None = None) -> PlantSettings:
        """Validate the plant's own keys (``use_sim_time`` must be false: the plant is the
        clock).

        Raises:
            ParameterError: the first bad key or value.
        """
        kw = validate_node_values(PLANT_NODE, values, source)
        if kw.pop("use_sim_time", False):
            raise ParameterError(
                "use_sim_time", True, "false (the plant publishes /clock itself)", source
            )
        if kw["episodes"] > 1 and kw["mode"] != "paced":
            raise ParameterError("episodes", kw["episodes"], "1 unless mode is 'paced'", source)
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
        backend: who decides: ``python`` (TriggerCore) or ``firmware`` (the board
            application under QEMU, processor in the loop: psmeid_ros.firmware.pil).
        firmware_board: the QEMU board of the firmware backend (mps2-an385: Cortex-M3,
            mps2-an386: Cortex-M4F).
        send_release: ``at_detection`` (the command goes out at detection, naming the due
            sample detection + delay_samples: the plant applies it then) or ``when_due``.
        cpu_affinity, thread_priority, lock_memory: as the plant's.
    """

    wait_for_peers: int = default("wait_for_peers")
    idle_timeout: float = default("idle_timeout")
    backend: str = default("backend")
    firmware_board: str = default("firmware_board")
    send_release: str = default("send_release")
    cpu_affinity: int = default("cpu_affinity")
    thread_priority: int = default("thread_priority")
    lock_memory: bool = default("lock_memory")

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], source: str | None = None) -> TriggerSettings:
        """Validate ``wait_for_peers``, ``idle_timeout``, ``backend`` and
        ``firmware_board`` (the core's keys go to ``TriggerParams``)."""
        own = {k: v for k, v in values.items() if k in TRIGGER_SETTINGS_KEYS}
        kw = validate_node_values(TRIGGER_NODE, own, source, partial=True)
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
        unbatch: also write the samples of each ``PlantSampleBatch`` one by one as
            ``PlantSample`` on ``/psmeid/logger/sample`` (a time series in Foxglove).
        bag_writer: who writes the bag: ``node`` (the node's own thread), ``process`` (a
            child process, :class:`~psmeid_ros.bag.writer_process.WriterProcess`), or
            ``auto``: ``process`` when the logger shares its process with other nodes.
        cpu_affinity, thread_priority, lock_memory: as the plant's.
    """

    bag_path: str
    chunk_size: int = default("chunk_size")
    topics: tuple[str, ...] = default("topics")
    overwrite: bool = default("overwrite")
    idle_timeout: float = default("idle_timeout")
    unbatch: bool = default("unbatch")
    bag_writer: str = default("bag_writer")
    cpu_affinity: int = default("cpu_affinity")
    thread_priority: int = default("thread_priority")
    lock_memory: bool = default("lock_memory")

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], source: str | None = None) -> LoggerSettings:
        """Validate the logger's keys.

        Raises:
            ParameterError: the first bad key or value (``bag_path`` is required).
        """
        kw = validate_node_values(LOGGER_NODE, values, source)
        kw.pop("use_sim_time", None)
        return cls(**kw)
