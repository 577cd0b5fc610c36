"""The C trigger core built for the host (gcc, ``libtrigger.so``) behind TriggerCore's API.

:func:`load_host_core` is the stable entry point for other parts of the suite (the trigger
node): it builds the library once and returns a :class:`HostTrigger`, which has the
methods and attributes of :class:`~psmeid_ros.trigger.core.TriggerCore` (``step``,
``reset``, ``delay_remaining``, ``release_free_until``, ``state``, ``faults``, ``count``,
``k_det``, ``k_last``, ``k_release``, ``value``, ...). The C state keeps 32-bit ticks;
the attributes here are the full ticks given (kept next to it: the tick at which the C core
accepted a sample, detected, released), so messages carry 64-bit sample indices.
"""

from __future__ import annotations

import ctypes
import struct
from pathlib import Path

import numpy as np

from psmeid_ros.errors import FirmwareError, ParameterError
from psmeid_ros.trigger.core import (
    ACTION_RELEASE,
    STATE_ARMED,
    STATE_DETECTED,
    STATE_RELEASED,
    TriggerParams,
    f32,
    release_free_until_of,
)

__all__ = ["HostTrigger", "extend_tick", "load_host_core"]

_U64_MAX = 2**64 - 1
_M32 = 0xFFFFFFFF


class _Params(ctypes.Structure):
    _fields_ = (
        ("detector", ctypes.c_uint32),
        ("threshold", ctypes.c_float),
        ("debounce", ctypes.c_uint32),
        ("delay_samples", ctypes.c_uint32),
        ("max_gap", ctypes.c_uint32),
        ("stuck_samples", ctypes.c_uint32),
    )


class _State(ctypes.Structure):
    _fields_ = (
        ("p", _Params),
        ("thr_bits", ctypes.c_uint32),
        ("level_mask", ctypes.c_uint32),
        ("gap_limit", ctypes.c_uint32),
        ("k_last", ctypes.c_uint32),
        ("last_bits", ctypes.c_uint32),
        ("same", ctypes.c_uint32),
        ("value", ctypes.c_float),
        ("state", ctypes.c_uint32),
        ("count", ctypes.c_uint32),
        ("seen", ctypes.c_uint32),
        ("faults", ctypes.c_uint32),
        ("k_det", ctypes.c_uint32),
        ("k_release", ctypes.c_uint32),
        ("duplicates", ctypes.c_uint32),
    )


_LIBS: dict[Path, ctypes.CDLL] = {}


def _load(path: Path) -> ctypes.CDLL:
    if path not in _LIBS:
        lib = ctypes.PyDLL(str(path))  # short calls: keep the interpreter (no GIL convoy)
        lib.trigger_init.argtypes = (ctypes.POINTER(_State), ctypes.POINTER(_Params))
        lib.trigger_init.restype = ctypes.c_int
        lib.trigger_reset.argtypes = (ctypes.POINTER(_State),)
        lib.trigger_reset.restype = None
        lib.trigger_step.argtypes = (ctypes.POINTER(_State), ctypes.c_uint32, ctypes.c_float)
        lib.trigger_step.restype = ctypes.c_int
        lib.trigger_delay_remaining.argtypes = (ctypes.POINTER(_State),)
        lib.trigger_delay_remaining.restype = ctypes.c_uint32
        lib.trigger_step_run.argtypes = (
            ctypes.POINTER(_State),
            ctypes.c_uint32,
            ctypes.c_void_p,
            ctypes.c_uint32,
            ctypes.POINTER(ctypes.c_int),
        )
        lib.trigger_step_run.restype = ctypes.c_uint32
        _LIBS[path] = lib
    return _LIBS[path]


def c_params(params: TriggerParams) -> tuple[int, int, int, int, int, int]:
    """``trigger_params_t`` as integers: detector, threshold float32 bits, then the counts."""
    (bits,) = struct.unpack("<I", struct.pack("<f", f32(params.threshold)))
    return (
        1 if params.detector_signal == "tip_acceleration" else 0,
        bits,
        params.debounce,
        params.delay_samples,
        params.max_gap,
        params.stuck_samples,
    )


def extend_tick(reference: int, low: int) -> int:
    """The full tick whose low 32 bits are ``low``, at or before ``reference`` (< 2**32 back)."""
    return reference - ((reference - low) & _M32)


class HostTrigger:
    """The C trigger (host build) with :class:`TriggerCore`'s API.

    Args:
        params: the same validated parameters the Python core takes.
        library: path of libtrigger.so (default: built by :func:`load_host_core`).

    Raises:
        FirmwareError: the library cannot be loaded, or trigger_init rejects parameters the
            Python core accepted (a divergence), or the struct layout differs.
    """

    def __init__(self, params: TriggerParams, library: str | Path) -> None:
        self.params = params
        self._lib = _load(Path(library))
        self._s = _State()
        self._ref = ctypes.byref(self._s)
        det, bits, deb, delay, gap, stuck = c_params(params)
        cp = _Params(det, struct.unpack("<f", struct.pack("<I", bits))[0], deb, delay, gap, stuck)
        if self._lib.trigger_init(self._ref, ctypes.byref(cp)) != 0:
            raise FirmwareError(f"firmware trigger_init rejected parameters {params!r}")
        if (self._s.p.debounce, self._s.p.delay_samples, self._s.p.stuck_samples) != (
            deb,
            delay,
            stuck,
        ) or self._s.thr_bits != bits:
            raise FirmwareError("trigger_state_t layout differs from the ctypes mirror")
        self._k_last = self._k_det = self._k_release = 0
        self._act = ctypes.c_int(0)
        self._act_p = ctypes.byref(self._act)

    def reset(self) -> None:
        """Back to ARMED with no history."""
        self._lib.trigger_reset(self._ref)
        self._k_last = self._k_det = self._k_release = 0

    def step(self, k: int, x: float) -> int:
        """Process sample tick ``k`` (0 <= k < 2**64) with input ``x``; return ACTION_*."""
        if not 0 <= k <= _U64_MAX:
            raise ParameterError("k", k, "a tick in [0, 2**64)")
        s = self._s
        before, k_last0, seen0 = s.state, s.k_last, s.seen
        action = int(self._lib.trigger_step(self._ref, k & _M32, x))
        if s.k_last != k_last0 or s.seen != seen0:  # accepted (or a gap fault)
            self._k_last = k
        if before == STATE_ARMED and s.state in (STATE_DETECTED, STATE_RELEASED):
            self._k_det = k
        if action == ACTION_RELEASE:
            self._k_release = k
        return action

    def run(self, first: int, values: np.ndarray) -> tuple[int, int]:
        """Step ticks ``first``, ``first + 1``, ... with ``values`` (float64) in one C call,
        up to and including the first sample that changes the state or asks for an action.

        The same decisions as :meth:`step` sample by sample (``trigger_step_run`` calls
        ``trigger_step`` on each); the trigger node's batch path.

        Returns:
            ``(m, action)``: samples stepped (1 .. len(values); 0 for none) and the last
            one's ACTION_*.
        """
        n = len(values)
        if n == 0:
            return 0, 0
        if first < 0 or first + n - 1 > _U64_MAX:
            raise ParameterError("k", first, "a tick in [0, 2**64)")
        x = np.ascontiguousarray(values, dtype=np.float64)
        s = self._s
        before, k_last0, seen0 = s.state, s.k_last, s.seen
        m = int(self._lib.trigger_step_run(self._ref, first & _M32, x.ctypes.data, n, self._act_p))
        action = self._act.value
        k = first + m - 1
        if s.k_last != k_last0 or s.seen != seen0:  # accepted (or a gap fault)
            self._k_last = extend_tick(k, s.k_last)
        if before == STATE_ARMED and s.state in (STATE_DETECTED, STATE_RELEASED):
            self._k_det = k
        if action == ACTION_RELEASE:
            self._k_release = k
        return m, action

    @property
    def delay_remaining(self) -> int:
        """Samples left before the release while DETECTED (0 otherwise)."""
        return int(self._lib.trigger_delay_remaining(self._ref))

    def release_free_until(self) -> int:
        """As :meth:`TriggerCore.release_free_until`, from the C state."""
        return release_free_until_of(
            self.state, self.seen, self.k_last, self.k_det, self.count, self.params
        )

    k_last = property(lambda self: self._k_last, doc="last tick accepted (full width)")
    k_det = property(lambda self: self._k_det, doc="detection tick (full width)")
    k_release = property(lambda self: self._k_release, doc="release tick (full width)")
    state = property(lambda self: int(self._s.state), doc="STATE_*")
    faults = property(lambda self: int(self._s.faults), doc="FAULT_* bitmask")
    count = property(lambda self: int(self._s.count), doc="debounce counter")
    seen = property(lambda self: int(self._s.seen), doc="0 before the first sample")
    last_bits = property(lambda self: int(self._s.last_bits), doc="last input, float32 bits")
    same = property(lambda self: int(self._s.same), doc="repeat counter")
    duplicates = property(lambda self: int(self._s.duplicates), doc="duplicates ignored")
    value = property(lambda self: float(self._s.value), doc="last input as float32")


def load_host_core(params: TriggerParams, *, out_dir: str | Path | None = None) -> HostTrigger:
    """Build (once; make skips it when current) and load the host C core for ``params``.

    The stable entry point for the trigger node and tools: the returned object's ``step(k,
    x)`` and attributes are those of TriggerCore.
    """
    from psmeid_ros.firmware.toolchain import build

    return HostTrigger(params, build("host", out_dir))
