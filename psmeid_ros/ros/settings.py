"""Node-specific parameters of the plant, trigger and logger as typed settings (pure).

Physics parameters (the ``/**`` section) become :class:`~psmeid_ros.model.params.PlantParams`;
a node's own keys are checked against its table in :mod:`psmeid_ros.interfaces.nodes`
(one validation, one-line :class:`~psmeid_ros.errors.ParameterError`: key, value, range).
The command line uses these before starting any node, the nodes again at start.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from psmeid_ros.errors import ParameterError
from psmeid_ros.interfaces.nodes import (
    IDLE_TIMEOUT_S,
    LOGGER_NODE,
    MODES,
    NODE_PARAMS,
    PLANT_NODE,
    TRIGGER_BACKENDS,
    TRIGGER_NODE,
    validate_node_values,
)

__all__ = [
    "IDLE_TIMEOUT_S",
    "MODES",
    "PLANT_RESULT_PREFIX",
    "TRIGGER_BACKENDS",
    "LoggerSettings",
    "PlantSettings",
    "TriggerSettings",
]

#: Line prefix of the plant process's end-of-run report on stdout (then one JSON object).
PLANT_RESULT_PREFIX = "PSMEID_PLANT_RESULT "

#: The trigger node's keys that are not the trigger core's.
_TRIGGER_SETTINGS = (
    "wait_for_peers",
    "idle_timeout",
    "backend",
    "firmware_board",
    "send_release",
    "cpu_affinity",
    "thread_priority",
    "lock_memory",
)


def _default(node: str, key: str) -> Any:
    return NODE_PARAMS[node][key].default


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
        samples_per_message: N samples per message: 1 publishes ``PlantSample`` on
            ``/psmeid/plant/sample``, N > 1 ``PlantSampleBatch`` on ``/psmeid/plant/samples``;
            0 (the default) lets the plant choose (:func:`~psmeid_ros.interfaces.nodes.
            auto_batch`): ``AUTO_PACED_BATCH`` (25), at most the release delay (of the
            trigger on the bus, which may be set apart from the physics), when paced on the
            intra-process bus, else 1.
        actuation: ``at_due`` (a release command is applied at the sample it names when it
            arrives in time, else on arrival) or ``on_arrival`` (always on arrival).
        episodes: paced: run the slam this many times back to back (one long-lived suite):
            after an episode's last sample the plant resets to t = 0 and flags the next
            sample STATE_EPISODE (the trigger re-arms); indices and stamps run on.
        cpu_affinity: the CPU the process is pinned to (-1: none).
        thread_priority: SCHED_FIFO priority 1..99 of every thread (0: normal scheduling).
        lock_memory: lock the process's memory (mlockall) against page faults.
    """

    mode: str = _default(PLANT_NODE, "mode")
    real_time_factor: float = _default(PLANT_NODE, "real_time_factor")
    status_timeout: float = _default(PLANT_NODE, "status_timeout")
    end_linger: float = _default(PLANT_NODE, "end_linger")
    wait_for_peers: int = _default(PLANT_NODE, "wait_for_peers")
    peer_timeout: float = _default(PLANT_NODE, "peer_timeout")
    clock_every: int = _default(PLANT_NODE, "clock_every")
    samples_per_message: int = _default(PLANT_NODE, "samples_per_message")
    actuation: str = _default(PLANT_NODE, "actuation")
    episodes: int = _default(PLANT_NODE, "episodes")
    cpu_affinity: int = _default(PLANT_NODE, "cpu_affinity")
    thread_priority: int = _default(PLANT_NODE, "thread_priority")
    lock_memory: bool = _default(PLANT_NODE, "lock_memory")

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

    wait_for_peers: int = _default(TRIGGER_NODE, "wait_for_peers")
    idle_timeout: float = _default(TRIGGER_NODE, "idle_timeout")
    backend: str = _default(TRIGGER_NODE, "backend")
    firmware_board: str = _default(TRIGGER_NODE, "firmware_board")
    send_release: str = _default(TRIGGER_NODE, "send_release")
    cpu_affinity: int = _default(TRIGGER_NODE, "cpu_affinity")
    thread_priority: int = _default(TRIGGER_NODE, "thread_priority")
    lock_memory: bool = _default(TRIGGER_NODE, "lock_memory")

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], source: str | None = None) -> TriggerSettings:
        """Validate ``wait_for_peers``, ``idle_timeout``, ``backend`` and
        ``firmware_board`` (the core's keys go to ``TriggerParams``)."""
        own = {k: v for k, v in values.items() if k in _TRIGGER_SETTINGS}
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
    chunk_size: int = _default(LOGGER_NODE, "chunk_size")
    topics: tuple[str, ...] = _default(LOGGER_NODE, "topics")
    overwrite: bool = _default(LOGGER_NODE, "overwrite")
    idle_timeout: float = _default(LOGGER_NODE, "idle_timeout")
    unbatch: bool = _default(LOGGER_NODE, "unbatch")
    bag_writer: str = _default(LOGGER_NODE, "bag_writer")
    cpu_affinity: int = _default(LOGGER_NODE, "cpu_affinity")
    thread_priority: int = _default(LOGGER_NODE, "thread_priority")
    lock_memory: bool = _default(LOGGER_NODE, "lock_memory")

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], source: str | None = None) -> LoggerSettings:
        """Validate the logger's keys.

        Raises:
            ParameterError: the first bad key or value (``bag_path`` is required).
        """
        kw = validate_node_values(LOGGER_NODE, values, source)
        kw.pop("use_sim_time", None)
        return cls(**kw)
