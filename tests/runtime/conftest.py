"""Fakes for driving the runtimes without rclpy: a clock that moves only when asked, a
stepper with known outputs, and ports that record what the runtime sends."""

from __future__ import annotations

import dataclasses
import threading
from collections.abc import Callable
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from psmeid_ros.bag.cdr import stamp_ns, unpack_plant_batch, unpack_plant_sample
from psmeid_ros.interfaces.messages import OUTPUT_NAMES
from psmeid_ros.params.nodes import PlantSettings
from psmeid_ros.runtime.plant import PlantRuntime
from psmeid_ros.runtime.plant_core import PlantPorts

PERIOD_NS = 10_000  # 100 kHz
STEPS = 4  # integration steps per sample


class FakeClock:
    """Monotonic seconds that advance only by sleeps, waits and :meth:`advance`."""

    def __init__(self, t: float = 1000.0) -> None:
        self.t = t
        self.sleeps: list[float] = []

    def now(self) -> float:
        return self.t

    def advance(self, seconds: float) -> None:
        self.t += seconds

    def sleep(self, seconds: float) -> None:
        self.sleeps.append(seconds)
        self.t += max(seconds, 0.0)

    def wait(self, seconds: float, stop: threading.Event) -> None:
        if not stop.is_set():
            self.t += max(seconds, 0.0)


class FakeStepper:
    """Sample j of an episode has every output equal to j (local error j / 1000); each
    call may cost ``cost`` s of the fake clock."""

    def __init__(self, clock: FakeClock, cost: float = 0.0) -> None:
        self.clock = clock
        self.cost = cost
        self.j = 0
        self.calls: list[int] = []
        self.resets = 0
        self.release_step: int | None = None
        self.fail_at: int | None = None  # raise when asked past this sample

    def advance_outputs(self, count: int) -> tuple[np.ndarray, np.ndarray]:
        if self.fail_at is not None and self.j + count > self.fail_at:
            raise RuntimeError("integrator blew up")
        self.clock.advance(self.cost)
        rows = np.arange(self.j + 1, self.j + count + 1, dtype=float)
        self.j += count
        self.calls.append(count)
        outs = np.repeat(rows[:, None], len(OUTPUT_NAMES), axis=1)
        return outs, rows / 1000.0

    def output(self) -> Any:
        return SimpleNamespace(**{f: float(self.j) for f in OUTPUT_NAMES}, local_error=0.0)

    def reset(self, release_step: int | None = None) -> None:
        self.j = 0
        self.resets += 1
        self.release_step = release_step


class NoSensor:
    def apply_batch(self, first: int, outs: np.ndarray) -> None:
        pass


@dataclasses.dataclass
class Sent:
    """One message the runtime sent: its kind, when (fake clock), its samples as
    (global index, stamp ns, switch_released, plant_state) and for /clock its stamp."""

    kind: str
    at: float
    samples: list[tuple[int, int, bool, int]]
    stamp: int = -1
    decoded: object = None


class Wire:
    """Records the runtime's messages and log lines; ``acked`` answers all_acked."""

    def __init__(self, clock: FakeClock, single: bool) -> None:
        self.clock = clock
        self.single = single  # PlantSample messages (else PlantSampleBatch)
        self.sent: list[Sent] = []
        self.lines: dict[str, list[str]] = {"info": [], "note": [], "warning": [], "fault": []}
        self.acked: Callable[[], bool] = lambda: True
        self.ack_polls = 0
        self.slices = 0
        self.on_samples: Callable[[Sent], None] | None = None

    def samples(self, data: bytes, decoded: object) -> None:
        if self.single:
            f = unpack_plant_sample(data)
            rows = [(f[1], f[0], f[9], f[11])]
        else:
            b = unpack_plant_batch(data)
            rows = [
                (
                    b.first_sample_index + i,
                    b.stamp_ns + i * b.sample_period_ns,
                    bool(b.switch_released[i]),
                    int(b.plant_state[i]),
                )
                for i in range(b.count)
            ]
        sent = Sent("samples", self.clock.now(), rows, decoded=decoded)
        self.sent.append(sent)
        if self.on_samples is not None:
            self.on_samples(sent)

    def clock_msg(self, data: bytes) -> None:
        self.sent.append(Sent("clock", self.clock.now(), [], stamp=stamp_ns(data)))

    def all_acked(self) -> bool:
        self.ack_polls += 1
        return self.acked()

    def next_slice(self) -> None:
        self.slices += 1

    def ports(self) -> PlantPorts:
        return PlantPorts(
            samples=self.samples,
            clock=self.clock_msg,
            all_acked=self.all_acked,
            next_slice=self.next_slice,
            info=self.lines["info"].append,
            note=self.lines["note"].append,
            warning=self.lines["warning"].append,
            fault=self.lines["fault"].append,
        )

    # what went out
    def rows(self) -> list[tuple[int, int, bool, int]]:
        return [r for s in self.sent if s.kind == "samples" for r in s.samples]

    def indices(self) -> list[int]:
        return [r[0] for r in self.rows()]

    def messages(self) -> list[Sent]:
        return [s for s in self.sent if s.kind == "samples"]

    def clocks(self) -> list[int]:
        return [s.stamp for s in self.sent if s.kind == "clock"]


def physics(n_samples: int, damper: str = "psmeid") -> Any:
    """The resolved parameters the runtime reads."""
    return SimpleNamespace(
        n_samples=n_samples,
        steps_per_sample=STEPS,
        sample_period_ns=PERIOD_NS,
        sample_period=PERIOD_NS * 1e-9,
        damper=damper,
    )


@dataclasses.dataclass
class Rig:
    clock: FakeClock
    stepper: FakeStepper
    wire: Wire
    runtime: PlantRuntime


@pytest.fixture
def make_rig() -> Callable[..., Rig]:
    def make(
        n: int = 20,
        *,
        batch: int = 1,
        cost: float = 0.0,
        bus: bool = False,
        defer_clock0: bool = False,
        damper: str = "psmeid",
        **settings: Any,
    ) -> Rig:
        clock = FakeClock()
        stepper = FakeStepper(clock, cost)
        wire = Wire(clock, batch == 1)
        rt = PlantRuntime(
            dataclasses.replace(PlantSettings(), **settings),
            physics(n, damper),
            stepper,
            NoSensor(),
            wire.ports(),
            batch=batch,
            bus=bus,
            defer_clock0=defer_clock0,
            realtime_lines=["cpu affinity: not set"],
            clock=clock,
        )
        return Rig(clock, stepper, wire, rt)

    return make
