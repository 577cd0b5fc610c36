"""The slam trigger as it would run on a microcontroller: a pure, tick-based state machine.

No ROS import, no allocation that grows with the run, integer tick arithmetic, and the
detector evaluated in IEEE float32 (the arithmetic of a Cortex-M4F FPU, and what the C99
port in ``firmware/`` does), so decisions are identical on the host and on the target.

Per plant sample k (an unsigned tick count; time = k * sample period) the core gets the
detector input and decides::

    ARMED    --(|x| or x > threshold for `debounce` consecutive samples)--> DETECTED at k_det
    DETECTED --(k - k_det >= delay_samples)--> RELEASED: one release command at that k
    any      --(non-finite input, gap > max_gap, index backwards,
                input frozen for stuck_samples)--> FAULT (no release is ever sent)
    RELEASED: never releases again; a later input fault is still reported (-> FAULT)
    FAULT: terminal until reset()

Inputs: ``wave_force`` compares the signed compression (N) with the threshold;
``tip_acceleration`` compares |a| (m/s^2). A sample repeating the last index with the same
value is a duplicate and ignored (counted in ``duplicates``); a repeated index with another
value, or a smaller index, is ``FAULT_CLOCK_BACKWARDS``. Up to ``max_gap`` missing samples are
tolerated (the delay counts ticks, not messages, so the release stays on time or is sent at
the first sample received after it is due); more is ``FAULT_MISSING``.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from psmeid_ros.errors import ParameterError
from psmeid_ros.interfaces.nodes import DETECTOR_SIGNALS, NODE_PARAMS, TRIGGER_NODE
from psmeid_ros.interfaces.spec import coerce

__all__ = [
    "ACTION_NONE",
    "ACTION_RELEASE",
    "CORE_KEYS",
    "DETECTOR_SIGNALS",
    "FAULT_CLOCK_BACKWARDS",
    "FAULT_MISSING",
    "FAULT_NAN",
    "FAULT_STUCK",
    "NEVER",
    "STATE_ARMED",
    "STATE_DETECTED",
    "STATE_FAULT",
    "STATE_NAMES",
    "STATE_RELEASED",
    "TriggerCore",
    "TriggerParams",
    "f32",
]

# States and fault bits: the same numbers as psmeid_msgs/TriggerStatus and firmware/trigger.h.
STATE_ARMED = 0
STATE_DETECTED = 1
STATE_RELEASED = 2
STATE_FAULT = 3
STATE_NAMES = ("ARMED", "DETECTED", "RELEASED", "FAULT")

FAULT_NAN = 1
FAULT_MISSING = 2
FAULT_CLOCK_BACKWARDS = 4
FAULT_STUCK = 8

ACTION_NONE = 0
ACTION_RELEASE = 1

#: ``release_free_until`` once no release can come any more (2**64 - 1, the uint64 max).
NEVER = 2**64 - 1

#: TriggerParams' fields (the trigger node's keys the core owns), checked against the
#: trigger node's parameter table.
CORE_KEYS = (
    "detector_signal",
    "threshold",
    "debounce",
    "delay_samples",
    "max_gap",
    "stuck_samples",
)

_F32 = struct.Struct("<f")
_U32_MAX = 2**32 - 1


def f32(x: float) -> float:
    """Round a Python float to the nearest IEEE float32 (inf beyond the range, NaN kept)."""
    try:
        return float(_F32.unpack(_F32.pack(x))[0])
    except OverflowError:
        return math.copysign(math.inf, x)


@dataclass(frozen=True)
class TriggerParams:
    """Trigger configuration (the firmware's ``trigger_params_t``).

    Attributes:
        detector_signal: ``wave_force`` (N) or ``tip_acceleration`` (m/s^2).
        threshold: detector level, in the signal's unit (> 0).
        debounce: consecutive samples above threshold to detect (>= 1).
        delay_samples: samples from detection to release, round(0.1 T_w / sample period).
        max_gap: missing samples tolerated between two received ones.
        stuck_samples: FAULT when the input stays bit-identical and nonzero for this many
            samples while ARMED/DETECTED (0 disables; a true zero is a valid idle value).
    """

    detector_signal: str = "wave_force"
    threshold: float = 2.0
    debounce: int = 2
    delay_samples: int = 28
    max_gap: int = 2
    stuck_samples: int = 0

    def __post_init__(self) -> None:
        # the trigger node's table (psmeid_ros.interfaces.nodes): one validation everywhere
        table = NODE_PARAMS[TRIGGER_NODE]
        for key in CORE_KEYS:
            value = getattr(self, key)
            checked = coerce(key, value, table[key].spec, None)
            if key == "delay_samples" and checked < 0:
                raise ParameterError(key, value, "an integer in [0, 1000000]")
            object.__setattr__(self, key, checked)
        if not f32(self.threshold) > 0.0:  # the firmware compares in float32
            raise ParameterError("threshold", self.threshold, "a number above the float32 minimum")

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], *, default_delay: int) -> TriggerParams:
        """Build from node parameters; ``delay_samples`` -1 or absent means ``default_delay``.

        Raises:
            ParameterError: a bad value (the node table's one-line message).
        """
        table = NODE_PARAMS[TRIGGER_NODE]
        kw = {k: coerce(k, values[k], table[k].spec, None) for k in CORE_KEYS if k in values}
        if kw.get("delay_samples", -1) == -1:
            kw["delay_samples"] = default_delay
        return cls(**kw)


class TriggerCore:
    """Fixed-size trigger state; :meth:`step` once per received sample.

    All attributes are plain ints/floats (the C struct ``trigger_state_t``):
    ``state``, ``faults`` (bitmask), ``count`` (debounce counter), ``k_det`` (detection
    tick), ``k_last`` (last tick seen), ``seen`` (0 before the first sample), ``last_bits``
    (last input as float32 bits, any NaN as 0x7fc00000, for duplicates/stuck), ``same``
    (repeat counter), ``duplicates``, ``value`` (last detector value as float32), ``k_release``.
    """

    __slots__ = (
        "_abs",
        "_thr",
        "count",
        "duplicates",
        "faults",
        "k_det",
        "k_last",
        "k_release",
        "last_bits",
        "params",
        "same",
        "seen",
        "state",
        "value",
    )

    def __init__(self, params: TriggerParams) -> None:
        self.params = params
        self._thr = f32(params.threshold)
        self._abs = params.detector_signal == "tip_acceleration"
        self.reset()

    def reset(self) -> None:
        """Back to ARMED with no history."""
        self.state = STATE_ARMED
        self.faults = 0
        self.count = 0
        self.k_det = 0
        self.k_last = 0
        self.k_release = 0
        self.seen = 0
        self.last_bits = 0
        self.same = 0
        self.duplicates = 0
        self.value = 0.0

    @property
    def delay_remaining(self) -> int:
        """Samples left before the release while DETECTED (0 otherwise)."""
        if self.state != STATE_DETECTED:
            return 0
        return max(0, self.params.delay_samples - (self.k_last - self.k_det))

    def release_free_until(self) -> int:
        """The last sample tick that no release can answer, given the samples seen so far.

        Used for lockstep lookahead: a plant may integrate on from every sample up to this
        tick without waiting for the trigger, and the run stays the same. ARMED with
        counter c after tick k: the earliest detection is at k + (debounce - c), the
        earliest release ``delay_samples`` later, so this is one tick before that.
        DETECTED: one tick before k_det + delay_samples (at least k). RELEASED or FAULT:
        no release ever comes again, :data:`NEVER`. Before the first sample: -1. The
        bound is exact: feeding samples above the threshold at every tick from k + 1 on
        releases at exactly this + 1 (tests check both ways).
        """
        if self.state >= STATE_RELEASED:
            return NEVER
        if not self.seen:
            return -1
        p = self.params
        if self.state == STATE_DETECTED:
            earliest = max(self.k_last + 1, self.k_det + p.delay_samples)
        else:
            earliest = self.k_last + (p.debounce - self.count) + p.delay_samples
        return min(earliest - 1, NEVER)

    def _fault(self, bit: int) -> int:
        self.faults |= bit
        self.state = STATE_FAULT
        return ACTION_NONE

    def step(self, k: int, x: float) -> int:
        """Process sample tick ``k`` with detector input ``x``; return ACTION_*.

        ``x`` is the wave compression in N or the tip acceleration in m/s^2, as
        configured. Returns ACTION_RELEASE exactly once per run, on the tick at which the
        release is due; the plant then releases from the next sample on.
        """
        v = f32(x)
        bits = _bits(v)
        p = self.params
        if self.seen:
            if k == self.k_last and bits == self.last_bits:
                self.duplicates += 1
                return ACTION_NONE
            if k <= self.k_last:
                return self._fault(FAULT_CLOCK_BACKWARDS)
            if k - self.k_last - 1 > p.max_gap:
                self.k_last = k
                return self._fault(FAULT_MISSING)
        same = self.same + 1 if (self.seen and bits == self.last_bits and v != 0.0) else 0
        self.seen = 1
        self.k_last = k
        self.last_bits = bits
        self.same = same
        self.value = v
        if self.state >= STATE_RELEASED:
            return ACTION_NONE
        if v != v or v in (math.inf, -math.inf):
            return self._fault(FAULT_NAN)
        if p.stuck_samples and same >= p.stuck_samples:
            return self._fault(FAULT_STUCK)
        if self.state == STATE_ARMED:
            level = abs(v) if self._abs else v
            if level > self._thr:
                self.count = min(self.count + 1, _U32_MAX)
                if self.count >= p.debounce:
                    self.state = STATE_DETECTED
                    self.k_det = k
            else:
                self.count = 0
        if self.state == STATE_DETECTED and k - self.k_det >= p.delay_samples:
            self.state = STATE_RELEASED
            self.k_release = k
            return ACTION_RELEASE
        return ACTION_NONE


_NAN_BITS = 0x7FC00000


def _bits(v: float) -> int:
    """IEEE float32 bit pattern of v (v already float32-representable).

    Every NaN gives the canonical quiet NaN's bits: whether a double->float conversion keeps
    a NaN's sign and payload differs by platform (x86 keeps them, ARM soft-float does not), so
    they must not decide duplicates/stuck (firmware/trigger.h does the same).
    """
    if v != v:
        return _NAN_BITS
    return int.from_bytes(_F32.pack(v), "little")
