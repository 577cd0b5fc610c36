"""The suite's nodes and each node's own parameters: one table per node (pure: no rclpy).

From these tables come the validation of a node's keys (start and run time alike), the
ROS parameter declarations with their descriptors (``psmeid_ros.ros.params``), the keys a
parameter file's node section may hold, and README's node parameter tables (a test keeps
them equal). The physics parameters every node also receives (the ``/**`` section) are
:data:`psmeid_ros.model.params.PARAMETER_SPECS`.

``read_only``: a change in the middle of a run would make it something else (a detector
that changes its threshold, a plant that switches from lockstep to paced); rclpy refuses
a set of a read-only parameter. The others may be set at run time and are validated with
the same one-line message as at start.
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from psmeid_ros.errors import ParameterError
from psmeid_ros.interfaces.spec import ParamSpec, coerce
from psmeid_ros.interfaces.topics import SUITE_TOPICS

__all__ = [
    "ACTUATION_MODES",
    "AUTO_PACED_BATCH",
    "BAG_WRITERS",
    "DETECTOR_SIGNALS",
    "FIRMWARE_BOARDS",
    "IDLE_TIMEOUT_S",
    "LOGGER_NODE",
    "MODES",
    "NODE_NAMES",
    "NODE_PARAMS",
    "PLANT_NODE",
    "SEND_RELEASE",
    "TRIGGER_BACKENDS",
    "TRIGGER_NODE",
    "NodeParam",
    "auto_batch",
    "node_defaults",
    "validate_node_values",
]

PLANT_NODE = "psmeid_plant"
TRIGGER_NODE = "psmeid_trigger"
LOGGER_NODE = "psmeid_logger"
NODE_NAMES: tuple[str, ...] = (PLANT_NODE, TRIGGER_NODE, LOGGER_NODE)

MODES = ("lockstep", "paced")
DETECTOR_SIGNALS = ("wave_force", "tip_acceleration")
#: Trigger-node deciders: the Python core, the firmware board under QEMU in the loop, or
#: the firmware's C core built for the host (ctypes).
TRIGGER_BACKENDS = ("python", "firmware", "c99")
#: QEMU boards of the firmware backend.
FIRMWARE_BOARDS = ("mps2-an386", "mps2-an385")

#: Default ``idle_timeout`` of the trigger and the logger, s (wall): longer than the plant's
#: default ``status_timeout`` (2 s), the longest legitimate pause between two samples of a
#: lockstep run.
IDLE_TIMEOUT_S = 5.0


@dataclass(frozen=True)
class NodeParam:
    """One node option.

    Attributes:
        spec: its check (kind, range, unit, one-line meaning).
        default: value when no file or argument gives one (None: required).
        read_only: refused at run time (see the module docstring).
    """

    spec: ParamSpec
    default: Any
    read_only: bool = True


def _p(kind: str, default: Any, doc: str, *, read_only: bool = True, **kw: Any) -> NodeParam:
    return NodeParam(ParamSpec(kind, doc=doc, **kw), default, read_only)


_IDLE = _p(
    "float",
    IDLE_TIMEOUT_S,
    "once messages arrived, end the node (exit 3) after this long without one (0: never)",
    lo=0.0,
    hi=3600.0,
    unit="s",
    read_only=False,
)
ACTUATION_MODES = ("at_due", "on_arrival")
SEND_RELEASE = ("at_detection", "when_due")
BAG_WRITERS = ("auto", "node", "process")
#: ``samples_per_message: 0`` paced on the bus: samples per message. One interpreter runs
#: the three nodes, and its cost per message is mostly fixed (the publish with the trigger's
#: decisions and the logger's inbox), so fewer, larger messages leave it more room: with 25
#: per message it kept 100 kHz at real-time factor 1 on a 2-core machine in every recorded
#: run, busy 44-50 % of the time on a fast VM and up to 97 % on a throttled one, where 20
#: per message was up to 84 % busy already on the fast one
#: (benchmarks/results-realtime-runs.md); and 25 stays under the paper's release delay
#: (28 samples).
AUTO_PACED_BATCH = 25

#: Real-time hygiene, the same three keys on every node (psmeid_ros.rt).
_REALTIME: dict[str, NodeParam] = {
    "cpu_affinity": _p("int", -1, "pin the process to this CPU (-1: no pinning)", lo=-1, hi=1023),
    "thread_priority": _p(
        "int", 0, "SCHED_FIFO priority of every thread of the process (0: normal)", lo=0, hi=99
    ),
    "lock_memory": _p("bool", False, "lock the process's memory (mlockall)"),
}
_PEERS = _p(
    "int",
    2,
    "subscriptions of its topics to wait for before the run starts (0: none)",
    lo=0,
    hi=64,
)

#: Each node's own parameters (``use_sim_time`` is rclpy's: the plant refuses true, the
#: trigger and logger always run on sim time).
NODE_PARAMS: dict[str, dict[str, NodeParam]] = {
    PLANT_NODE: {
        "mode": _p(
            "str",
            "lockstep",
            "lockstep: wait for the trigger's status of every sample; paced: free-running",
            choices=MODES,
        ),
        "real_time_factor": _p(
            "float",
            1.0,
            "paced mode: sim seconds per wall second",
            lo=0.0,
            lo_open=True,
            hi=1000.0,
            read_only=False,
        ),
        "status_timeout": _p(
            "float",
            2.0,
            "lockstep: longest wait for a sample's trigger status, then a fault (wall)",
            lo=0.0,
            lo_open=True,
            hi=3600.0,
            unit="s",
            read_only=False,
        ),
        "end_linger": _p(
            "float",
            0.2,
            "time the node stays up after the last sample (wall)",
            lo=0.0,
            hi=60.0,
            unit="s",
            read_only=False,
        ),
        "wait_for_peers": _PEERS,
        "peer_timeout": _p(
            "float",
            30.0,
            "longest wait for those peers, then a fault (wall)",
            lo=0.0,
            lo_open=True,
            hi=3600.0,
            unit="s",
        ),
        "clock_every": _p(
            "int",
            10,
            "publish /clock with every this many samples (and the last)",
            lo=1,
            hi=1_000_000,
        ),
        "samples_per_message": _p(
            "int",
            0,
            "samples per message: 1 PlantSample each, N > 1 PlantSampleBatch of N; 0: auto "
            f"(paced in one process: {AUTO_PACED_BATCH}, at most the trigger's release "
            "delay; else 1)",
            lo=0,
            hi=10_000,
        ),
        "actuation": _p(
            "str",
            "at_due",
            "at_due: a release at the sample it names when it came in time, else on arrival; "
            "on_arrival: always on arrival",
            choices=ACTUATION_MODES,
        ),
        "episodes": _p(
            "int",
            1,
            "paced: slams back to back in one run (the plant resets, the trigger re-arms)",
            lo=1,
            hi=100_000,
        ),
        **_REALTIME,
    },
    TRIGGER_NODE: {
        "detector_signal": _p(
            "str", "wave_force", "the detector's input", choices=DETECTOR_SIGNALS
        ),
        "threshold": _p(
            "float",
            2.0,
            "detector level, in the signal's unit (N for wave_force, m/s^2 for tip_acceleration)",
            lo=0.0,
            lo_open=True,
            hi=1e9,
        ),
        "debounce": _p(
            "int", 2, "consecutive samples above the threshold to detect", lo=1, hi=1_000_000
        ),
        "delay_samples": _p(
            "int",
            -1,
            "samples from detection to release (-1: round(release_delay_factor T_w / period))",
            lo=-1,
            hi=1_000_000,
        ),
        "max_gap": _p(
            "int", 2, "missing samples tolerated between two received ones", lo=0, hi=1_000_000
        ),
        "stuck_samples": _p(
            "int",
            0,
            "FAULT when the nonzero input stays bit-identical this many samples (0: off)",
            lo=0,
            hi=1_000_000,
        ),
        "wait_for_peers": _PEERS,
        "idle_timeout": _IDLE,
        "backend": _p(
            "str",
            "python",
            "who decides: python (TriggerCore) or firmware (the Cortex-M board under QEMU, "
            "processor in the loop)",
            choices=TRIGGER_BACKENDS,
        ),
        "firmware_board": _p(
            "str",
            "mps2-an386",
            "QEMU board of the firmware backend (mps2-an386 Cortex-M4F, mps2-an385 Cortex-M3)",
            choices=FIRMWARE_BOARDS,
        ),
        "send_release": _p(
            "str",
            "at_detection",
            "at_detection: the command at the detection, naming its due sample; when_due: at it",
            choices=SEND_RELEASE,
        ),
        **_REALTIME,
    },
    LOGGER_NODE: {
        "bag_path": _p("text", None, "bag directory to create"),
        "chunk_size": _p("int", 64 * 1024, "MCAP chunk bound", lo=1024, hi=1 << 30, unit="B"),
        "topics": _p(
            "str_list",
            tuple(t.name for t in SUITE_TOPICS),
            "topics to record (suite topics, before remapping)",
            choices=tuple(t.name for t in SUITE_TOPICS),
        ),
        "overwrite": _p("bool", False, "replace an existing bag at bag_path"),
        "idle_timeout": _IDLE,
        "unbatch": _p(
            "bool", True, "also write each batch's samples one by one on /psmeid/logger/sample"
        ),
        "bag_writer": _p(
            "str",
            "auto",
            "process: the bag written by a child process; node: by the node; auto: process "
            "when the logger shares its process with other nodes (--in-process)",
            choices=BAG_WRITERS,
        ),
        **_REALTIME,
    },
}


def auto_batch(mode: str, on_bus: bool, release_delay_samples: int) -> int:
    """``samples_per_message: 0``: the batch size a plant chooses itself.

    Paced on the intra-process bus, :data:`AUTO_PACED_BATCH` samples, but never more than
    the release delay (a batch that outlasts the delay releases late by construction:
    the command can only be applied from the next batch on); otherwise 1 (PlantSample
    messages, as every run before batches).
    """
    if mode == "paced" and on_bus:
        return max(1, min(AUTO_PACED_BATCH, release_delay_samples))
    return 1


def node_defaults(node: str) -> dict[str, Any]:
    """The defaults of a node's own parameters (required ones left out)."""
    return {k: p.default for k, p in NODE_PARAMS[node].items() if p.default is not None}


def _closest(key: str, known: Mapping[str, Any]) -> str:
    near = difflib.get_close_matches(key, known, n=1)
    return f"; did you mean '{near[0]}'?" if near else ""


def validate_node_values(
    node: str, values: Mapping[str, Any], source: str | None = None, *, partial: bool = False
) -> dict[str, Any]:
    """Check a node's own keys against its table.

    Args:
        node: one of :data:`NODE_NAMES`.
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
            out[key] = coerce(key, raw, ParamSpec("bool"), source)
            continue
        if key not in table:
            raise ParameterError(
                key, raw, f"a parameter of {node}" + _closest(str(key), table), source
            )
        out[key] = coerce(key, raw, table[key].spec, source)
    if not partial:
        for key, param in table.items():
            if param.default is None and key not in out:
                raise ParameterError(key, None, param.spec.describe(), source)
    return out
