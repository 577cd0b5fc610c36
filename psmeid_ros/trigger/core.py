"""The slam trigger as it would run on a microcontroller: a pure, tick-based state machine.

No ROS import, no allocation that grows with the run, integer tick arithmetic, and the
detector evaluated in IEEE float32 (the arithmetic of a Cortex-M4F FPU, and what the C99
port in ``firmware/`` does), so decisions are identical on the host and on the target.

Per plant sample k (an unsigned tick count; time = k * sample period) the core gets the
detector input and decides::

    ARMED    --(|x| or x > threshold for `debounce` consecutive samples)--> DETECTED at k_det
    DETECTED --(k - k_det >= delay_samples)--> RELEASED: one release command at that k
    any      --(non-finite input, gap > max_gap, index backwards)--> FAULT (no release is
               sent any more; from RELEASED too: the release went out, the link fault is
               still reported)
    ARMED, DETECTED before the due tick --(input frozen for stuck_samples)--> FAULT
    RELEASED: never releases again
    FAULT: terminal until reset()

On the due tick the release depends on time only: a plateau reaching ``stuck_samples`` on
that very sample (a sensor saturated at the slam peak) does not cancel it; a frozen input
earlier in the delay does.

Inputs: ``wave_force`` compares the signed compression (N) with the threshold;
``tip_acceleration`` compares |a| (m/s^2). A sample repeating the last index with the same
value is a duplicate and ignored (counted in ``duplicates``); a repeated index with another
value, or a smaller index, is ``FAULT_CLOCK_BACKWARDS``. Up to ``max_gap`` missing samples are
tolerated (the delay counts ticks, not messages, so the release stays on time or is sent at
the first sample received after it is due); more is ``FAULT_MISSING``.

Ticks are compared modulo 2**32, as the firmware does with its 32-bit ticks: with
d = (k - k_last) mod 2**32, 1 <= d < 2**31 is a later sample, d = 0 a repeat and
d >= 2**31 backwards. A free-running 32-bit hardware tick (wrapping after 11.9 h at
100 kHz) therefore runs on across its wrap. The attributes keep the full ticks given.
``duplicates`` saturates at 2**32 - 1 and ``same`` counts modulo 2**32, like the C uint32s
(``same`` is only compared with ``stuck_samples`` <= 1e6).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from psmeid_ros.interfaces.messages import NEVER, TRIGGER_STATE_NAMES, TriggerState
from psmeid_ros.params.nodes import (
    F32_MIN_NORMAL,
    f32,
    resolve_delay_samples,
    trigger_core_values,
)
from psmeid_ros.params.physics import PlantParams
from psmeid_ros.params.table import TRIGGER_CORE_KEYS, default

__all__ = [
    "ACTION_NONE",
    "ACTION_RELEASE",
    "F32_MIN_NORMAL",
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
    "release_free_until_of",
]

# States (psmeid_msgs/TriggerStatus, as plain ints for the per-sample arithmetic) and fault
# bits: the same numbers as psmeid_msgs/TriggerStatus and firmware/trigger.h.
STATE_ARMED = int(TriggerState.ARMED)
STATE_DETECTED = int(TriggerState.DETECTED)
STATE_RELEASED = int(TriggerState.RELEASED)
STATE_FAULT = int(TriggerState.FAULT)
STATE_NAMES = TRIGGER_STATE_NAMES

FAULT_NAN = 1
FAULT_MISSING = 2
FAULT_CLOCK_BACKWARDS = 4
FAULT_STUCK = 8

ACTION_NONE = 0
ACTION_RELEASE = 1

#: ``delay_samples`` of a TriggerParams built without one: the table's default (-1)
#: resolved against the default physics (round(0.1 T_w / sample period) = 28).
_DEFAULT_DELAY = resolve_delay_samples(default("delay_samples"), PlantParams())

_F32 = struct.Struct("<f")
_U32_MAX = 2**32 - 1
_U32_MASK = 0xFFFFFFFF
_HALF = 2**31


@dataclass(frozen=True)
class TriggerParams:
    """Trigger configuration (the firmware's ``trigger_params_t``).

    Attributes:
        detector_signal: ``wave_force`` (N) or ``tip_acceleration`` (m/s^2).
        threshold: detector level, in the signal's unit, in [FLT_MIN, 1e9]: positive and a
            normal float32 after rounding, so that the firmware's exact integer compare of
            the float32 bits is valid (a subnormal threshold, below 1.2e-38, is refused).
        debounce: consecutive samples above threshold to detect (>= 1).
        delay_samples: samples from detection to release (default: the table's -1, that is
            round(release_delay_factor T_w / sample period) of the default physics: 28).
        max_gap: missing samples tolerated between two received ones.
        stuck_samples: FAULT when the input stays bit-identical and nonzero for this many
            samples while ARMED/DETECTED (0 disables; a true zero is a valid idle value).
    """

    detector_signal: str = default("detector_signal")
    threshold: float = default("threshold")
    debounce: int = default("debounce")
    delay_samples: int = _DEFAULT_DELAY
    max_gap: int = default("max_gap")
    stuck_samples: int = default("stuck_samples")

    def __post_init__(self) -> None:
        # the trigger's rows of the table (psmeid_ros.params.table): one validation
        given = {k: getattr(self, k) for k in TRIGGER_CORE_KEYS}
        for key, value in trigger_core_values(given, default_delay=None).items():
            object.__setattr__(self, key, value)

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], *, default_delay: int) -> TriggerParams:
        """Build from node parameters; ``delay_samples`` -1 or absent means ``default_delay``.

        Raises:
            ParameterError: a bad value (the node table's one-line message).
        """
        return cls(**trigger_core_values(values, default_delay=default_delay))


class TriggerCore:
    """Fixed-size trigger state; :meth:`step` once per received sample.

    All attributes are plain ints/floats (the C struct ``trigger_state_t``):
    ``state``, ``faults`` (bitmask), ``count`` (debounce counter), ``k_det`` (detection
    tick), ``k_last`` (last tick seen), ``seen`` (0 before the first sample), ``last_bits``
    (last input as float32 bits, any NaN as 0x7fc00000, for duplicates/stuck), ``same``
    (repeat counter), ``duplicates``, ``value`` (last detector value as float32), ``k_release``.
    The C struct keeps the low 32 bits of the ticks; here they are the full ticks given.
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
        return max(0, self.params.delay_samples - ((self.k_last - self.k_det) & _U32_MASK))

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
        return release_free_until_of(
            self.state, self.seen, self.k_last, self.k_det, self.count, self.params
        )

    def skip_quiet(self, first: int, values: Any) -> int:
        """Step the longest prefix of samples first, first + 1, ... (inputs ``values``, a
        float64 array) in which nothing can happen, all at once; return its length.

        Nothing happens to a sample that is the next tick (or within ``max_gap``, for the
        first), finite, and: ARMED, at or below the threshold (stuck detection off);
        DETECTED, before the release tick (stuck detection off); RELEASED or FAULT.
        The state afterwards is bit for bit what :meth:`step` sample by sample leaves
        (tests check it): the per-sample path of a batch for the quiet stretches between
        events. Returns 0 when the first sample is not quiet (step it one by one).
        """
        import numpy as np

        n = len(values)
        if n == 0:
            return 0
        p = self.params
        if self.seen and (first <= self.k_last or first - self.k_last - 1 > p.max_gap):
            return 0
        state = self.state
        if n <= _QUIET_SCALAR_MAX and not (state < STATE_RELEASED and p.stuck_samples):
            m = self._skip_whole(first, values)
            if m:
                return m
        with np.errstate(over="ignore", invalid="ignore"):
            v32 = np.asarray(values, dtype=np.float64).astype(np.float32)
        ok = np.isfinite(v32)  # a non-finite input is a fault in every state
        if state < STATE_RELEASED:
            if p.stuck_samples:
                return 0
            if state == STATE_ARMED:
                level = np.abs(v32) if self._abs else v32
                ok &= level <= np.float32(self._thr)
            else:  # DETECTED: up to the tick before the release
                left = self.k_det + p.delay_samples - first
                ok[max(0, left) :] = False
        m = n if ok.all() else int(np.argmin(ok))
        if m == 0:
            return 0
        v32 = v32[:m]
        bits = v32.view(np.uint32).copy()
        bits[np.isnan(v32)] = _NAN_BITS
        prev = np.empty(m, dtype=np.uint32)
        prev[0] = self.last_bits
        prev[1:] = bits[:-1]
        eq = (bits == prev) & (v32 != 0)
        if not self.seen:
            eq[0] = False
        same = self.same + m if eq.all() else m - 1 - int(np.nonzero(~eq)[0][-1])
        same &= _U32_MASK  # as the C uint32
        self.seen = 1
        self.k_last = first + m - 1
        self.last_bits = int(bits[-1])
        self.same = same
        self.value = float(v32[-1])
        if state == STATE_ARMED:
            self.count = 0
        return m

    def _skip_whole(self, first: int, values: Any) -> int:
        """:meth:`skip_quiet` for a short batch that is quiet as a whole, on Python floats
        (a few numpy calls cost more than the batch's arithmetic): returns its length, or 0
        when any sample is not quiet, not finite or not a float32 (then the array path
        decides). Called with the gap already checked and stuck detection off."""
        n = len(values)
        try:
            packed = _f32_struct(n).pack(*values.tolist())
        except OverflowError:  # beyond float32: the array path (inf, a fault)
            return 0
        v32 = _f32_struct(n).unpack(packed)
        state = self.state
        if state == STATE_ARMED:
            lo = -self._thr if self._abs else -_F32_MAX
            if not all(lo <= x <= self._thr for x in v32):
                return 0
        else:
            if state == STATE_DETECTED and self.k_det + self.params.delay_samples - first < n:
                return 0  # the release tick is in it
            if not all(-_F32_MAX <= x <= _F32_MAX for x in v32):
                return 0  # NaN or inf: a fault
        bits = _u32_struct(n).unpack(packed)
        # the repeat counter: the run of nonzero values equal to the one before at the end
        j = n - 1
        prev = bits[j - 1] if j else self.last_bits
        while j >= 0 and bits[j] == prev and v32[j] != 0 and (j or self.seen):
            j -= 1
            prev = bits[j - 1] if j > 0 else self.last_bits
        same = self.same + n if j < 0 else n - 1 - j
        self.same = same & _U32_MASK  # as the C uint32
        self.seen = 1
        self.k_last = first + n - 1
        self.last_bits = bits[-1]
        self.value = v32[-1]
        if state == STATE_ARMED:
            self.count = 0
        return n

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
        same = 0
        if self.seen:
            d = (k - self.k_last) & _U32_MASK
            if d == 0 and bits == self.last_bits:
                self.duplicates = min(self.duplicates + 1, _U32_MAX)
                return ACTION_NONE
            if d == 0 or d >= _HALF:
                return self._fault(FAULT_CLOCK_BACKWARDS)
            if d - 1 > p.max_gap:
                self.k_last = k
                return self._fault(FAULT_MISSING)
            if bits == self.last_bits and v != 0.0:
                same = (self.same + 1) & _U32_MASK  # as the C uint32 (trigger.h)
        self.seen = 1
        self.k_last = k
        self.last_bits = bits
        self.same = same
        self.value = v
        if v != v or v in (math.inf, -math.inf):  # noqa: PLR0124  (NaN, as the C core tests it)
            return self._fault(FAULT_NAN)
        if self.state >= STATE_RELEASED:
            return ACTION_NONE
        if self.state == STATE_DETECTED and ((k - self.k_det) & _U32_MASK) >= p.delay_samples:
            self.state = STATE_RELEASED
            self.k_release = k
            return ACTION_RELEASE
        if p.stuck_samples and same >= p.stuck_samples:
            return self._fault(FAULT_STUCK)
        if self.state == STATE_ARMED:
            level = abs(v) if self._abs else v
            if level > self._thr:
                self.count += 1  # <= debounce <= 1e6: no wrap in the C uint32 either
                if self.count >= p.debounce:
                    self.state = STATE_DETECTED
                    self.k_det = k
                    if p.delay_samples == 0:
                        self.state = STATE_RELEASED
                        self.k_release = k
                        return ACTION_RELEASE
            else:
                self.count = 0
        return ACTION_NONE


def release_free_until_of(
    state: int, seen: int, k_last: int, k_det: int, count: int, params: TriggerParams
) -> int:
    """:meth:`TriggerCore.release_free_until` from the state fields (any core's)."""
    if state >= STATE_RELEASED:
        return NEVER
    if not seen:
        return -1
    if state == STATE_DETECTED:
        earliest = max(k_last + 1, k_det + params.delay_samples)
    else:
        earliest = k_last + (params.debounce - count) + params.delay_samples
    return min(earliest - 1, NEVER)


_NAN_BITS = 0x7FC00000
#: skip_quiet: batches up to this long are first tried whole on Python floats
_QUIET_SCALAR_MAX = 64
#: the largest finite float32
_F32_MAX = struct.unpack("<f", struct.pack("<I", 0x7F7FFFFF))[0]
_F32_STRUCTS: dict[int, struct.Struct] = {}
_U32_STRUCTS: dict[int, struct.Struct] = {}


def _f32_struct(n: int) -> struct.Struct:
    """n little-endian float32 (packing rounds to nearest, as numpy's cast does, and
    refuses what would round to inf)."""
    st = _F32_STRUCTS.get(n)
    if st is None:
        st = _F32_STRUCTS[n] = struct.Struct(f"<{n}f")
    return st


def _u32_struct(n: int) -> struct.Struct:
    st = _U32_STRUCTS.get(n)
    if st is None:
        st = _U32_STRUCTS[n] = struct.Struct(f"<{n}I")
    return st


def _bits(v: float) -> int:
    """IEEE float32 bit pattern of v (v already float32-representable).

    Every NaN gives the canonical quiet NaN's bits: whether a double->float conversion keeps
    a NaN's sign and payload differs by platform (x86 keeps them, ARM soft-float does not), so
    they must not decide duplicates/stuck (firmware/trigger.h does the same).
    """
    if v != v:  # noqa: PLR0124  (NaN, as firmware/trigger.h tests it)
        return _NAN_BITS
    return int.from_bytes(_F32.pack(v), "little")
