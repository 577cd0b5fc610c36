"""Every parameter of the suite in one table (pure: no rclpy).

One row per key: its check (kind, range, unit, one-line meaning: a
:class:`~psmeid_ros.params.spec.ParamSpec`), its default, the nodes that read it, its role
and whether it may change during a run. Everything else is derived from here: the
dataclasses of :mod:`~psmeid_ros.params.physics` and :mod:`~psmeid_ros.params.nodes`
(fields and defaults), the trigger core's keys, the routing of ``--set`` / ``-p`` values,
the ROS descriptors (``psmeid_ros.ros.params``), the sweep's key lists and the docs'
tables (a test keeps README and docs/ros.md equal to them).

Roles:

* ``physics``: the beam-wave-damper model's parameters
  (:class:`~psmeid_ros.params.physics.PlantParams`); every node receives them (the
  ``/**`` section of a parameter file) and holds them read-only.
* ``node``: an option of the nodes in ``owners``.
* ``core``: a trigger option the decision core reads
  (:class:`~psmeid_ros.trigger.core.TriggerParams`, the firmware's ``trigger_params_t``).

``read_only``: a change in the middle of a run would make it something else (a detector
that changes its threshold, a plant that switches from lockstep to paced); rclpy refuses
a set of a read-only parameter. The others may be set at run time and are validated with
the same one-line message as at start.

``tags`` say what a physics key affects, for the sweeps: :data:`DAMPER_ONLY` (the
no-damper run ignores it), :data:`SWITCH_ONLY` (a PMEID run ignores it),
:data:`STABILITY_NEUTRAL` (it does not enter the linearised system matrices, so cannot
move the DP5 stability bound) and :data:`NOT_SWEPT` (a sweep cannot vary it).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

from psmeid_ros.interfaces.topics import SUITE_TOPICS
from psmeid_ros.params.spec import ParamSpec

__all__ = [
    "ACTUATION_MODES",
    "AUTO_PACED_BATCH",
    "BAG_WRITERS",
    "DAMPER_ONLY",
    "DAMPER_TYPES",
    "DETECTOR_SIGNALS",
    "FIRMWARE_BOARDS",
    "GRAVITY_MODELS",
    "IDLE_TIMEOUT_S",
    "LOGGER_NODE",
    "MODES",
    "NODE_KEYS",
    "NODE_NAMES",
    "NODE_PARAMS",
    "NOT_SWEPT",
    "PHYSICS_SPECS",
    "PLANT_NODE",
    "RAYLEIGH_FORMS",
    "RCLPY_KEYS",
    "SEND_RELEASE",
    "STABILITY_NEUTRAL",
    "SWITCH_ONLY",
    "TABLE",
    "TRIGGER_BACKENDS",
    "TRIGGER_CORE_KEYS",
    "TRIGGER_NODE",
    "ActuationMode",
    "DamperType",
    "Param",
    "default",
    "node_defaults",
    "tagged",
]

PLANT_NODE = "psmeid_plant"
TRIGGER_NODE = "psmeid_trigger"
LOGGER_NODE = "psmeid_logger"
NODE_NAMES: tuple[str, ...] = (PLANT_NODE, TRIGGER_NODE, LOGGER_NODE)

#: rclpy's own parameters a node may be given (``use_sim_time``: the plant refuses true,
#: the trigger and logger always run on sim time).
RCLPY_KEYS = frozenset({"use_sim_time"})

DamperType = Literal["none", "pmeid", "psmeid"]
DAMPER_TYPES: tuple[str, ...] = ("none", "pmeid", "psmeid")
MODES = ("lockstep", "paced")
#: How a paced plant keeps its pace: ``causal`` stalls where the trigger's answers do not
#: yet allow the next sample (``release_free_until``), ``free`` never waits.
PACING_MODES: tuple[str, ...] = ("causal", "free")
#: Rayleigh damping conventions: ``elastic`` (alpha M + beta K on the elastic modes only,
#: the rigid rotation about the hinge undamped) or ``standard`` (C = alpha M + beta K on
#: every mode, so alpha also brakes the rigid rotation).
RAYLEIGH_FORMS = ("elastic", "standard")
#: The hull's weight: ``point`` (the paper's Eq. 7, m_beam g at L/2) or ``distributed``
#: (rho A g along the beam, its consistent load vector).
GRAVITY_MODELS = ("point", "distributed")
#: How the plant applies a release command: ``at_due`` at the sample it names when it came
#: in time (else on arrival), ``on_arrival`` always on arrival.
ActuationMode = Literal["at_due", "on_arrival"]
ACTUATION_MODES: tuple[str, ...] = ("at_due", "on_arrival")
DETECTOR_SIGNALS = ("wave_force", "tip_acceleration")
#: Trigger-node deciders: the Python core, the firmware board under QEMU in the loop, or
#: the firmware's C core built for the host (ctypes).
TRIGGER_BACKENDS = ("python", "firmware", "c99")
#: QEMU boards of the firmware backend.
FIRMWARE_BOARDS = ("mps2-an386", "mps2-an385")
SEND_RELEASE = ("at_detection", "when_due")
BAG_WRITERS = ("auto", "node", "process")

#: Default ``idle_timeout`` of the trigger and the logger, s (wall): longer than the plant's
#: default ``status_timeout`` (2 s), the longest legitimate pause between two samples of a
#: lockstep run.
IDLE_TIMEOUT_S = 5.0
#: ``samples_per_message: 0`` paced on the bus: samples per message. One interpreter runs
#: the three nodes, and its cost per message is mostly fixed (the publish with the trigger's
#: decisions and the logger's inbox), so fewer, larger messages leave it more room: with 25
#: per message it kept 100 kHz at real-time factor 1 on a 2-core machine in every recorded
#: run, busy 44-50 % of the time on a fast VM and up to 97 % on a throttled one, where 20
#: per message was up to 84 % busy already on the fast one
#: (benchmarks/results-realtime-runs.md); and 25 stays under the paper's release delay
#: (28 samples).
AUTO_PACED_BATCH = 25

DAMPER_ONLY = "damper_only"
SWITCH_ONLY = "switch_only"
STABILITY_NEUTRAL = "stability_neutral"
NOT_SWEPT = "not_swept"

Role = Literal["physics", "node", "core"]


@dataclass(frozen=True)
class Param:
    """One row of the table.

    Attributes:
        spec: its check (kind, range, unit, one-line meaning).
        default: value when no file or argument gives one (None: derived for physics keys
            such as ``m_d``; required for a node key such as ``bag_path``).
        owners: the nodes that read it.
        role: ``physics``, ``node`` or ``core`` (see the module docstring).
        read_only: refused at run time.
        tags: what a physics key affects (see the module docstring).
    """

    spec: ParamSpec
    default: Any
    owners: tuple[str, ...]
    role: Role
    read_only: bool = True
    tags: frozenset[str] = field(default_factory=frozenset)


_ALL = NODE_NAMES
_P, _T, _L = (PLANT_NODE,), (TRIGGER_NODE,), (LOGGER_NODE,)


def _phys(kind: str, default: Any, doc: str, *tags: str, **kw: Any) -> Param:
    return Param(ParamSpec(kind, doc=doc, **kw), default, _ALL, "physics", True, frozenset(tags))


def _node(
    owners: tuple[str, ...],
    kind: str,
    default: Any,
    doc: str,
    *,
    read_only: bool = True,
    role: Role = "node",
    **kw: Any,
) -> Param:
    return Param(ParamSpec(kind, doc=doc, **kw), default, owners, role, read_only)


_D, _S, _N = DAMPER_ONLY, SWITCH_ONLY, STABILITY_NEUTRAL
_POS: dict[str, Any] = {"lo": 0.0, "lo_open": True}  # an open lower bound at 0

#: The table, in documentation order: physics first (Table 1 of the paper with the
#: corrections of docs/physics.md), then the node options in an order that keeps each
#: node's own list in its documented order.
TABLE: dict[str, Param] = {
    # ------------------------------------------------------------------ physics
    "rho": _phys("float", 8400.0, "beam mass density", hi=1e6, unit="kg/m^3", **_POS),
    "E": _phys("float", 120e9, "beam elastic modulus", hi=1e13, unit="Pa", **_POS),
    "L": _phys("float", 0.6, "beam (hull) length, hinge to tip", hi=1e3, unit="m", **_POS),
    "width": _phys("float", 0.06, "beam width b", hi=1e2, unit="m", **_POS),
    "thickness": _phys("float", 0.008, "beam thickness h", hi=1e2, unit="m", **_POS),
    "m_d": _phys(
        "float_or_auto",
        None,
        "damper mass (auto: damper_mass_ratio * m_beam)",
        _D,
        hi=1e6,
        unit="kg",
        **_POS,
    ),
    "damper_mass_ratio": _phys(
        "float", 0.005, "m_d / m_beam, used when m_d is not given", _D, hi=100.0, **_POS
    ),
    "m_c": _phys("float", 0.12e-3, "damper contact mass", _D, hi=1e6, unit="kg", **_POS),
    "m_w": _phys("float", 0.1, "wave mass", hi=1e6, unit="kg", **_POS),
    "k_cd": _phys("float", 5e6, "damper contact stiffness", _D, hi=1e12, unit="N/m", **_POS),
    "c_cd": _phys("float", 80.0, "damper contact damping", _D, lo=0.0, hi=1e9, unit="N s/m"),
    "k_cw": _phys("float", 5e5, "wave contact stiffness", hi=1e12, unit="N/m", **_POS),
    "c_cw": _phys("float", 0.0, "wave contact damping", lo=0.0, hi=1e9, unit="N s/m"),
    "k_w": _phys("float", 2000.0, "wave stiffness", lo=0.0, hi=1e12, unit="N/m"),
    "c_w": _phys("float", 0.0, "wave damping", lo=0.0, hi=1e9, unit="N s/m"),
    "k_d": _phys("float", 0.0, "damper-mass ground stiffness", _D, lo=0.0, hi=1e12, unit="N/m"),
    "c_d": _phys("float", 0.0, "damper-mass ground damping", _D, lo=0.0, hi=1e9, unit="N s/m"),
    "k_ps": _phys(
        "float_or_auto",
        None,
        "pre-straining spring stiffness (auto: Eq. 16)",
        _D,
        hi=1e12,
        unit="N/m",
        **_POS,
    ),
    "x_ps": _phys(
        "float_or_auto",
        None,
        "spring initial deflection (auto: Eq. 19)",
        _D,
        _S,
        _N,
        lo=0.0,
        hi=10.0,
        unit="m",
    ),
    "F_w": _phys(
        "float_or_auto",
        None,
        "excitation amplitude for Eq. 19 (auto: v0 sqrt(k_cw m_w); measured: no-damper peak)",
        _D,
        _S,
        _N,
        hi=1e9,
        unit="N",
        choices=("measured",),
        **_POS,
    ),
    "omega0": _phys(
        "float", 1.0, "initial hull angular velocity", _N, hi=1e3, unit="rad/s", **_POS
    ),
    "g": _phys("float", 9.81, "gravitational acceleration", _N, lo=0.0, hi=1e3, unit="m/s^2"),
    "gravity": _phys(
        "str",
        "point",
        "hull weight: point (Eq. 7, m_beam g at L/2) | distributed (consistent load of rho A g)",
        _N,
        choices=GRAVITY_MODELS,
    ),
    "zeta": _phys("float", 0.0, "modal damping ratio (elastic modes)", lo=0.0, hi=0.999),
    "rayleigh_alpha": _phys(
        "float",
        0.0,
        "mass-proportional Rayleigh damping: adds alpha/(2 w_i) to each elastic mode's zeta",
        lo=0.0,
        hi=1e6,
        unit="1/s",
    ),
    "rayleigh_beta": _phys(
        "float",
        0.0,
        "stiffness-proportional Rayleigh damping: adds beta w_i/2 to each elastic mode's zeta",
        lo=0.0,
        hi=1e-2,
        unit="s",
    ),
    "rayleigh_form": _phys(
        "str",
        "elastic",
        "Rayleigh convention: elastic (the rigid rotation undamped) | standard (alpha M + beta K "
        "on every mode, alpha also on the rigid rotation)",
        choices=RAYLEIGH_FORMS,
    ),
    "n_modes": _phys("int", 5, "modes kept (rigid + elastic)", lo=1, hi=10_000),
    "n_elements": _phys("int", 20, "FEM beam elements", lo=1, hi=2_000),
    "x_w": _phys("float_or_auto", None, "wave contact position (auto: L/2)", lo=0.0, unit="m"),
    "wave_gap": _phys(
        "float",
        0.0,
        "initial hull-wave gap at x_w (0: contact at t = 0)",
        lo=0.0,
        hi=100.0,
        unit="m",
    ),
    "x_d": _phys("float_or_auto", None, "damper position (auto: L/2)", _D, lo=0.0, unit="m"),
    "release_delay_factor": _phys(
        "float",
        0.1,
        "switch release delay after contact onset, in T_w",
        _D,
        _S,
        _N,
        lo=0.0,
        hi=10.0,
    ),
    "dt": _phys(
        "float_or_auto",
        1e-6,
        "fixed DP5 integration step (auto: follows the fastest dynamics kept, see auto_dt)",
        hi=1e-2,
        unit="s",
        **_POS,
    ),
    "t_end": _phys("float", 0.01, "simulated time", _N, hi=100.0, unit="s", **_POS),
    "sample_rate": _phys(
        "float", 100e3, "sensor/output sample rate", _N, hi=1e9, unit="Hz", **_POS
    ),
    "peak_window": _phys("window", (0.0, 0.01), "[t0, t1] window for peak measures", _N, unit="s"),
    "acc_bandwidth_hz": _phys(
        "float",
        1000.0,
        "-3 dB corner of the accelerometer chain (4th-order Butterworth low-pass, causal)",
        _N,
        hi=1e7,
        unit="Hz",
        **_POS,
    ),
    "sensor_filter_order": _phys(
        "int",
        0,
        "anti-alias low-pass before the sampler on tip_acceleration and wave_force: "
        "Butterworth order (0: none, ideal sampling)",
        lo=0,
        hi=8,
    ),
    "sensor_filter_hz": _phys(
        "float",
        10000.0,
        "-3 dB corner of the anti-alias low-pass (used when sensor_filter_order > 0)",
        hi=1e5,
        unit="Hz",
        **_POS,
    ),
    "sensor_noise_force": _phys(
        "float",
        0.0,
        "sigma of white noise on the published wave_force",
        lo=0.0,
        hi=1e6,
        unit="N",
    ),
    "sensor_noise_acc": _phys(
        "float",
        0.0,
        "sigma of white noise on tip_acceleration",
        lo=0.0,
        hi=1e6,
        unit="m/s^2",
    ),
    "sensor_seed": _phys("int", 0, "seed of the sensor noise", lo=0, hi=2**32 - 1),
    "locate_contacts": _phys(
        "bool", True, "cut DP5 steps at located contact changes (more accurate; see performance.md)"
    ),
    "damper": _phys("str", "psmeid", "damper type", NOT_SWEPT, choices=DAMPER_TYPES),
    "damper_gravity": _phys("bool", False, "also apply gravity to m_c and m_d", _D, _N),
    # ------------------------------------------------------------ node options
    "mode": _node(
        _P,
        "str",
        "lockstep",
        "lockstep: wait for the trigger's status of every sample; paced: free-running",
        choices=MODES,
    ),
    "real_time_factor": _node(
        _P,
        "float",
        1.0,
        "paced mode: sim seconds per wall second",
        hi=1000.0,
        read_only=False,
        **_POS,
    ),
    "pacing": _node(
        _P,
        "str",
        "causal",
        "paced mode: causal stalls rather than integrate past the trigger's release_free_until "
        "(every release at its sample); free never waits (the latency test)",
        choices=PACING_MODES,
    ),
    "status_timeout": _node(
        _P,
        "float",
        2.0,
        "lockstep: longest wait for a sample's trigger status, then a fault (wall)",
        hi=3600.0,
        unit="s",
        read_only=False,
        **_POS,
    ),
    "end_linger": _node(
        _P,
        "float",
        0.2,
        "time the node stays up after the last sample (wall)",
        lo=0.0,
        hi=60.0,
        unit="s",
        read_only=False,
    ),
    "detector_signal": _node(
        _T, "str", "wave_force", "the detector's input", role="core", choices=DETECTOR_SIGNALS
    ),
    "threshold": _node(
        _T,
        "float",
        2.0,
        "detector level, in the signal's unit (N for wave_force, m/s^2 for tip_acceleration)",
        role="core",
        hi=1e9,
        **_POS,
    ),
    "debounce": _node(
        _T,
        "int",
        2,
        "consecutive samples above the threshold to detect",
        role="core",
        lo=1,
        hi=1_000_000,
    ),
    "delay_samples": _node(
        _T,
        "int",
        -1,
        "samples from detection to release (-1: round(release_delay_factor T_w / period))",
        role="core",
        lo=-1,
        hi=1_000_000,
    ),
    "max_gap": _node(
        _T,
        "int",
        2,
        "missing samples tolerated between two received ones",
        role="core",
        lo=0,
        hi=1_000_000,
    ),
    "stuck_samples": _node(
        _T,
        "int",
        0,
        "FAULT when the nonzero input stays bit-identical this many samples (0: off)",
        role="core",
        lo=0,
        hi=1_000_000,
    ),
    "wait_for_peers": _node(
        (PLANT_NODE, TRIGGER_NODE),
        "int",
        2,
        "subscriptions of its topics to wait for before the run starts (0: none)",
        lo=0,
        hi=64,
    ),
    "peer_timeout": _node(
        _P,
        "float",
        30.0,
        "longest wait for those peers, then a fault (wall)",
        hi=3600.0,
        unit="s",
        **_POS,
    ),
    "clock_every": _node(
        _P,
        "int",
        10,
        "publish /clock with every this many samples (and the last)",
        lo=1,
        hi=1_000_000,
    ),
    "backlog_max": _node(
        _P,
        "int",
        16384,
        "one process: messages the logger may hold unrecorded; past that lockstep and "
        "causal pacing wait for it (stalls counted), free pacing ends the run with a fault",
        lo=1,
        hi=1_000_000,
    ),
    "samples_per_message": _node(
        _P,
        "int",
        0,
        "samples per message: 1 PlantSample each, N > 1 PlantSampleBatch of N; 0: auto "
        f"(paced in one process: {AUTO_PACED_BATCH}, at most the trigger's release "
        "delay; else 1)",
        lo=0,
        hi=10_000,
    ),
    "actuation": _node(
        _P,
        "str",
        "at_due",
        "at_due: a release at the sample it names when it came in time, else on arrival; "
        "on_arrival: always on arrival",
        choices=ACTUATION_MODES,
    ),
    "episodes": _node(
        _P,
        "int",
        1,
        "paced: slams back to back in one run (the plant resets, the trigger re-arms)",
        lo=1,
        hi=100_000,
    ),
    "bag_path": _node(_L, "text", None, "bag directory to create"),
    "chunk_size": _node(_L, "int", 64 * 1024, "MCAP chunk bound", lo=1024, hi=1 << 30, unit="B"),
    "topics": _node(
        _L,
        "str_list",
        tuple(t.name for t in SUITE_TOPICS),
        "topics to record (suite topics, before remapping)",
        choices=tuple(t.name for t in SUITE_TOPICS),
    ),
    "overwrite": _node(_L, "bool", False, "replace an existing bag at bag_path"),
    "idle_timeout": _node(
        (TRIGGER_NODE, LOGGER_NODE),
        "float",
        IDLE_TIMEOUT_S,
        "once messages arrived, end the node (exit 3) after this long without one (0: never)",
        lo=0.0,
        hi=3600.0,
        unit="s",
        read_only=False,
    ),
    "backend": _node(
        _T,
        "str",
        "python",
        "who decides: python (TriggerCore) or firmware (the Cortex-M board under QEMU, "
        "processor in the loop)",
        choices=TRIGGER_BACKENDS,
    ),
    "firmware_board": _node(
        _T,
        "str",
        "mps2-an386",
        "QEMU board of the firmware backend (mps2-an386 Cortex-M4F, mps2-an385 Cortex-M3)",
        choices=FIRMWARE_BOARDS,
    ),
    "send_release": _node(
        _T,
        "str",
        "at_detection",
        "at_detection: the command at the detection, naming its due sample; when_due: at it",
        choices=SEND_RELEASE,
    ),
    "unbatch": _node(
        _L,
        "bool",
        True,
        "also write each batch's samples one by one on /psmeid/logger/sample",
    ),
    "bag_writer": _node(
        _L,
        "str",
        "auto",
        "process: the bag written by a child process; node: by the node; auto: process "
        "when the logger shares its process with other nodes (--in-process)",
        choices=BAG_WRITERS,
    ),
    # real-time hygiene, the same three keys on every node (psmeid_ros.rt)
    "cpu_affinity": _node(
        _ALL, "int", -1, "pin the process to this CPU (-1: no pinning)", lo=-1, hi=1023
    ),
    "thread_priority": _node(
        _ALL,
        "int",
        0,
        "SCHED_FIFO priority of every thread of the process (0: normal)",
        lo=0,
        hi=99,
    ),
    "lock_memory": _node(_ALL, "bool", False, "lock the process's memory (mlockall)"),
}

#: The physics keys' checks, in documentation order.
PHYSICS_SPECS: dict[str, ParamSpec] = {k: p.spec for k, p in TABLE.items() if p.role == "physics"}

#: Each node's own parameters (not physics), in documentation order.
NODE_PARAMS: dict[str, dict[str, Param]] = {
    node: {k: p for k, p in TABLE.items() if p.role != "physics" and node in p.owners}
    for node in NODE_NAMES
}

#: The trigger keys its decision core reads (TriggerParams' fields).
TRIGGER_CORE_KEYS: tuple[str, ...] = tuple(k for k, p in TABLE.items() if p.role == "core")


#: Keys each node takes besides physics: its options and rclpy's own.
NODE_KEYS: dict[str, frozenset[str]] = {
    node: frozenset(table) | RCLPY_KEYS for node, table in NODE_PARAMS.items()
}


def default(key: str) -> Any:
    """The table's default of ``key``."""
    return TABLE[key].default


def tagged(tag: str) -> tuple[str, ...]:
    """Physics keys carrying ``tag``, in table order."""
    return tuple(k for k, p in TABLE.items() if tag in p.tags)


def node_defaults(node: str) -> dict[str, Any]:
    """The defaults of a node's own parameters (required ones left out)."""
    return {k: p.default for k, p in NODE_PARAMS[node].items() if p.default is not None}
