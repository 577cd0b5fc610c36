"""The live view's pure core: the address, the decimation and the message -> JSON mapping.

``psmeid run --foxglove`` and ``psmeid replay --foxglove`` serve the suite's topics over the
Foxglove WebSocket protocol (:mod:`psmeid_ros.live.server`); this module decides what is
sent and what it looks like, from the messages' CDR bytes, without rclpy or foxglove.

Channels (JSON encoding, JSON-schema schemas a Foxglove Plot panel reads directly: every
value a number field, ``t`` the sim time in s, ``header.stamp`` the same as ROS time; each
message's log time is its sim time in ns):

- ``/psmeid/plant/sample``: the plant's samples (from ``/psmeid/plant/sample`` or, one
  message per sample, from the batches of ``/psmeid/plant/samples``): tip displacement,
  velocity and acceleration, wave, damper and spring forces, damper velocity, the switch
  state (``switch_released`` 0/1), the local-error estimate and the plant state;
- ``/psmeid/trigger/status``: the trigger's state and its detector input (the sensed
  signal the trigger decides on, float32-rounded), debounce count, delay left and faults;
- ``/psmeid/trigger/release``: every release command;
- ``/clock``: the sim time.

Decimation (:class:`LiveFeed`): every k-th sample, by sample index (``sample_index % k ==
0``), with k = ceil(sample_rate x pace / rate): at most ``rate`` samples per wall second
at the pace the run asks for (``pace``: the real-time factor of a paced run, 1 in
lockstep, ``--rate`` in a replay). The trigger's statuses and ``/clock``: the first of
each window of k samples (``sample_index // k``; one status per sample gives the same
samples as the plant's, one per batch the first batch in each window). Events are never
decimated away: every sample whose plant state differs from the one before (the first,
an episode's first, the last FINISHED or FAULT sample), every status whose trigger state
differs from the one before (DETECTED, RELEASED, FAULT), and every release command.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from typing import Any

from psmeid_ros.bag.cdr import (
    stamp_ns,
    unpack_plant_batch,
    unpack_plant_sample,
    unpack_release_command,
    unpack_trigger_status,
)
from psmeid_ros.errors import BagError, ParameterError
from psmeid_ros.interfaces.messages import (
    PLANT_SAMPLE_FIELDS,
    PLANT_STATE_NAMES,
    TRIGGER_STATE_NAMES,
    TRIGGER_STATUS_FIELDS,
)
from psmeid_ros.interfaces.topics import CLOCK, RELEASE, SAMPLE, SAMPLES, STATUS

__all__ = [
    "DEFAULT_ADDRESS",
    "DEFAULT_RATE_HZ",
    "LIVE_CHANNELS",
    "LiveAddress",
    "LiveFeed",
    "LiveMessage",
    "decimation_text",
    "parse_address",
    "schemas",
    "stride_for",
]

#: ``--foxglove`` given without a value.
DEFAULT_ADDRESS = "127.0.0.1:8765"
#: ``--foxglove-rate`` default: samples per wall second a browser's plot keeps up with.
DEFAULT_RATE_HZ = 1000.0
#: Largest ``--foxglove-rate``, Hz.
MAX_RATE_HZ = 1e6

#: The live channels, in the order they are advertised.
LIVE_CHANNELS: tuple[str, ...] = (SAMPLE.name, STATUS.name, RELEASE.name, CLOCK.name)

_NS = 1_000_000_000
#: Sizes of PlantSample and TriggerStatus in the suite's own layout (empty frame_id, LE).
_SAMPLE_SIZE, _STATUS_SIZE = 101, 68
_U64 = struct.Struct("<Q")


@dataclass(frozen=True)
class LiveAddress:
    """Where the live server listens."""

    host: str
    port: int
    given: str

    @property
    def url(self) -> str:
        """The address a Foxglove client opens."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"ws://{host}:{self.port}"


_ALLOWED = "HOST:PORT with PORT in 1-65535 (e.g. 127.0.0.1:8765, [::1]:8765)"


def parse_address(value: str, option: str = "--foxglove") -> LiveAddress:
    """``HOST:PORT`` (``[v6]:PORT`` for an IPv6 host) of the live server.

    Raises:
        ParameterError: no host, no port, or a port outside 1-65535.
    """
    text = value.strip()
    host, sep, port = text.rpartition(":")
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    if not sep or not host or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise ParameterError(option, value, _ALLOWED)
    return LiveAddress(host, int(port), value)


def check_rate(rate_hz: float, option: str = "--foxglove-rate") -> float:
    """The decimation's cap, Hz.

    Raises:
        ParameterError: not a number in (0, 1e6].
    """
    if not (math.isfinite(rate_hz) and 0 < rate_hz <= MAX_RATE_HZ):
        raise ParameterError(
            option, rate_hz, f"a number of samples per wall second in (0, {MAX_RATE_HZ:g}]"
        )
    return float(rate_hz)


def stride_for(sample_period_s: float, pace: float, rate_hz: float) -> int:
    """k of "every k-th sample": the least k that keeps ``rate_hz`` samples per wall second
    at ``pace`` sim seconds per wall second, for samples ``sample_period_s`` apart."""
    per_wall_s = pace / sample_period_s  # samples per wall second, all of them
    return max(1, math.ceil(per_wall_s / rate_hz - 1e-9))


def decimation_text(stride: int | None, rate_hz: float, pace: float) -> str:
    """How the live view decimates, in one sentence (help, schemas, start-up line)."""
    head = (
        "every sample"
        if stride == 1
        else f"one sample in {stride} (sample_index % {stride} == 0)"
        if stride is not None
        else "one sample in k (sample_index % k == 0)"
    )
    return (
        f"{head}: k = ceil(sample_rate x pace / rate) for at most {rate_hz:g} samples per "
        f"wall second at a pace of {pace:g} sim s per wall s; statuses and /clock: the "
        "first of each window of k samples; plant and trigger state changes and release "
        "commands are always sent"
    )


@dataclass(frozen=True)
class LiveMessage:
    """One message for a live channel: its topic, its JSON body and its log time (sim
    time, ns)."""

    topic: str
    body: dict[str, Any]
    log_time_ns: int


def _stamp(ns: int) -> dict[str, int]:
    sec, nsec = divmod(int(ns), _NS)
    return {"sec": sec, "nsec": nsec}


class LiveFeed:
    """Decimation and mapping of the suite's messages for the live channels (pure).

    :meth:`accept` is the cheap look the publishing thread takes at each message (a few
    header bytes); :meth:`convert` maps an accepted message to the channels' JSON bodies
    (and picks the samples of a batch). Each is called from one thread only.

    Args:
        rate_hz: at most this many samples per wall second (at ``pace``).
        pace: sim seconds per wall second the run asks for.
        sample_period_ns: ns between samples (None: learnt from the first sample with an
            index > 0, or from a batch's header).
    """

    def __init__(self, rate_hz: float, pace: float, sample_period_ns: int | None) -> None:
        self.rate_hz = float(rate_hz)
        self.pace = float(pace)
        self.sample_period_ns: int | None = None
        self.stride: int | None = None
        if sample_period_ns:
            self._set_period(int(sample_period_ns))
        # accept()'s state (the publishing thread)
        self._plant_state = -1
        self._trigger_state = -1
        self._status_window = -1
        self._clock_window = -1
        # convert()'s state (the server's worker thread)
        self._batch_state = -1

    def _set_period(self, period_ns: int) -> None:
        self.sample_period_ns = period_ns
        self.stride = stride_for(period_ns * 1e-9, self.pace, self.rate_hz)

    def _kept(self, k: int) -> bool:
        stride = self.stride
        return stride is None or k % stride == 0

    # ---------------------------------------------------------------- publishing thread
    def accept(self, topic: str, data: bytes) -> bool:
        """Whether ``data`` on the suite topic ``topic`` goes to the live view (batches:
        always; :meth:`convert` picks their samples). Undecodable data: False."""
        try:
            if topic == SAMPLE.name:
                if len(data) == _SAMPLE_SIZE and data[1] == 1 and data[12] == 1:
                    # the suite's own layout (little-endian, empty frame_id): two reads
                    k, state = _U64.unpack_from(data, 20)[0], data[100]
                else:
                    fields = unpack_plant_sample(data)
                    k, state = int(fields[1]), int(fields[11])
                if self.stride is None and k > 0:
                    self._set_period(round(stamp_ns(data) / k))
                changed = state != self._plant_state
                self._plant_state = state
                return changed or self._kept(k)
            if topic == STATUS.name:
                if len(data) == _STATUS_SIZE and data[1] == 1 and data[12] == 1:
                    k, state = _U64.unpack_from(data, 20)[0], data[28]
                else:
                    status = unpack_trigger_status(data)
                    k, state = int(status[1]), int(status[2])
                changed = state != self._trigger_state
                self._trigger_state = state
                window = k // (self.stride or 1)
                first = window != self._status_window
                self._status_window = window
                return changed or first
            if topic == CLOCK.name:
                period, stride = self.sample_period_ns, self.stride
                if period is None or stride is None:
                    return True
                window = stamp_ns(data) // (period * stride)
                if window == self._clock_window:
                    return False
                self._clock_window = window
                return True
        except BagError:
            return False
        return topic in (SAMPLES.name, RELEASE.name)

    # ---------------------------------------------------------------- worker thread
    def convert(self, topic: str, data: bytes) -> list[LiveMessage]:
        """The live messages of one accepted message (undecodable data: none)."""
        try:
            if topic == SAMPLE.name:
                return [self._sample(*unpack_plant_sample(data))]
            if topic == SAMPLES.name:
                return self._batch(data)
            if topic == STATUS.name:
                return [self._status(*unpack_trigger_status(data))]
            if topic == RELEASE.name:
                return [self._release(*unpack_release_command(data))]
            if topic == CLOCK.name:
                ns = stamp_ns(data)
                return [LiveMessage(CLOCK.name, {"clock": _stamp(ns), "t": ns * 1e-9}, ns)]
        except BagError:
            return []
        return []

    @staticmethod
    def _sample(
        stamp: int,
        k: int,
        d: float,
        v: float,
        a: float,
        fw: float,
        fd: float,
        fs: float,
        vd: float,
        released: bool,
        err: float,
        state: int,
    ) -> LiveMessage:
        body = {
            "header": {"stamp": _stamp(stamp), "frame_id": ""},
            "t": stamp * 1e-9,
            "sample_index": int(k),
            "tip_displacement": d,
            "tip_velocity": v,
            "tip_acceleration": a,
            "wave_force": fw,
            "damper_force": fd,
            "spring_force": fs,
            "damper_velocity": vd,
            "switch_released": int(bool(released)),
            "local_error": err,
            "plant_state": int(state),
            "plant_state_name": _name(PLANT_STATE_NAMES, state),
        }
        return LiveMessage(SAMPLE.name, body, int(stamp))

    def _batch(self, data: bytes) -> list[LiveMessage]:
        b = unpack_plant_batch(data)
        if b.count == 0:
            return []
        if self.stride is None and b.sample_period_ns > 0:
            self._set_period(b.sample_period_ns)
        stride = self.stride or 1
        states = b.plant_state.tolist()
        out = []
        for i in range(b.count):
            k = b.first_sample_index + i
            state = int(states[i])
            changed = state != self._batch_state
            self._batch_state = state
            if not (changed or k % stride == 0):
                continue
            f = b.floats[:, i].tolist()
            out.append(
                self._sample(
                    b.stamp_ns + i * b.sample_period_ns,
                    k,
                    f[0],
                    f[1],
                    f[2],
                    f[3],
                    f[4],
                    f[5],
                    f[6],
                    bool(b.switch_released[i]),
                    f[7],
                    state,
                )
            )
        return out

    @staticmethod
    def _status(
        stamp: int, k: int, state: int, det: float, deb: int, rem: int, faults: int, free: int
    ) -> LiveMessage:
        body = {
            "header": {"stamp": _stamp(stamp), "frame_id": ""},
            "t": stamp * 1e-9,
            "sample_index": int(k),
            "state": int(state),
            "state_name": _name(TRIGGER_STATE_NAMES, state),
            "detector_value": det,
            "debounce_count": int(deb),
            "delay_remaining": int(rem),
            "faults": int(faults),
        }
        return LiveMessage(STATUS.name, body, int(stamp))

    @staticmethod
    def _release(
        stamp: int, due: int, det: int, det_stamp: int, n: int, delay: float
    ) -> LiveMessage:
        body = {
            "header": {"stamp": _stamp(stamp), "frame_id": ""},
            "t": stamp * 1e-9,
            "answers_sample": int(due),
            "detection_sample": int(det),
            "detection_stamp": _stamp(det_stamp),
            "detection_time": det_stamp * 1e-9,
            "delay_samples": int(n),
            "delay": delay,
        }
        return LiveMessage(RELEASE.name, body, int(stamp))


def _name(names: tuple[str, ...], value: int) -> str:
    return names[value] if 0 <= value < len(names) else f"UNKNOWN({value})"


_TIME = {
    "type": "object",
    "description": "sim time (ROS builtin_interfaces/Time)",
    "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}},
}
_HEADER = {
    "type": "object",
    "description": "std_msgs/Header: stamp = sim time of the sample",
    "properties": {"stamp": _TIME, "frame_id": {"type": "string"}},
}
_T = {"type": "number", "description": "sim time, s (= header.stamp = the log time)"}


def _doc(field: str, table: tuple[Any, ...]) -> str:
    for f in table:
        if f.name == field:
            return f"{f.doc}, {f.unit}" if f.unit else str(f.doc)
    return field


def schemas(decimation: str) -> dict[str, tuple[str, dict[str, Any]]]:
    """Live topic -> (schema name, JSON schema); ``decimation`` is said in each
    description."""
    plant: dict[str, Any] = {"header": _HEADER, "t": _T}
    for f in PLANT_SAMPLE_FIELDS:
        kind = "number" if f.msg_type == "float64" else "integer"
        doc = _doc(f.name, PLANT_SAMPLE_FIELDS)
        if f.name == "switch_released":
            doc += " (0: held, 1: released)"
        plant[f.name] = {"type": kind, "description": doc}
    plant["plant_state_name"] = {"type": "string", "description": "plant_state by name"}
    status: dict[str, Any] = {"header": _HEADER, "t": _T}
    for f in TRIGGER_STATUS_FIELDS:
        if f.name == "release_free_until":
            continue
        kind = "number" if f.msg_type == "float64" else "integer"
        status[f.name] = {"type": kind, "description": _doc(f.name, TRIGGER_STATUS_FIELDS)}
    status["state_name"] = {"type": "string", "description": "state by name"}
    release = {
        "header": _HEADER,
        "t": {"type": "number", "description": "sim time the command was sent at, s"},
        "answers_sample": {"type": "integer", "description": "the due sample"},
        "detection_sample": {"type": "integer", "description": "the sample of the detection"},
        "detection_stamp": _TIME,
        "detection_time": {"type": "number", "description": "sim time of the detection, s"},
        "delay_samples": {"type": "integer", "description": "samples from detection to release"},
        "delay": {"type": "number", "description": "delay_samples x sample period, s"},
    }
    clock = {"clock": _TIME, "t": _T}
    every = f"Decimation: {decimation}."
    docs = {
        SAMPLE.name: ("psmeid_live/PlantSample", plant, f"Plant samples (SI, +up). {every}"),
        STATUS.name: ("psmeid_live/TriggerStatus", status, f"Trigger statuses. {every}"),
        RELEASE.name: ("psmeid_live/ReleaseCommand", release, "Every release command."),
        CLOCK.name: ("psmeid_live/Clock", clock, f"Sim time. {every}"),
    }
    return {
        topic: (
            name,
            {"title": name, "description": text, "type": "object", "properties": props},
        )
        for topic, (name, props, text) in docs.items()
    }
