"""Fixtures for the firmware tests: toolchain install, builds, simulated streams.

The cross toolchain comes from tools/install_firmware_toolchain.sh (apt-get, once per
machine); tests that need it skip only where that script could not use apt. Builds are cached
by make in build/firmware/ (gitignored), or $PSMEID_FIRMWARE_BUILD.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from numpy.typing import NDArray

from psmeid_ros.firmware import toolchain as fw
from psmeid_ros.model import simulate
from psmeid_ros.params.physics import PlantParams

#: Thresholds for the paper's defaults: 2 N of wave compression (TriggerParams default);
#: 25 m/s^2 of tip acceleration (|a| starts at ~18 m/s^2 at contact, peaks at 90-150).
THRESHOLDS = {"wave_force": 2.0, "tip_acceleration": 25.0}


@dataclass(frozen=True)
class Recorded:
    """One simulated run as a recorded stream of one detector signal."""

    damper: str
    signal: str
    ticks: NDArray[np.uint64]
    values: NDArray[np.float64]
    delay_samples: int


@pytest.fixture(scope="session")
def host_lib() -> Path:
    """libtrigger.so built with host gcc."""
    if shutil.which("gcc") is None or shutil.which("make") is None:
        pytest.skip("host gcc/make not installed: cannot build firmware/trigger.c for ctypes")
    return fw.build("host")


@pytest.fixture(scope="session")
def cross_toolchain() -> None:
    """Install gcc-arm-none-eabi, newlib, qemu-system-arm if absent; skip if apt cannot."""
    said = fw.install_toolchain()
    missing = fw.cross_toolchain_missing()
    if missing is not None:
        pytest.skip(
            f"Cortex-M toolchain {missing}; tools/install_firmware_toolchain.sh: {said or '-'}"
        )


@pytest.fixture(scope="session")
def an385(cross_toolchain: None) -> Path:
    """The mps2-an385 (Cortex-M3) image."""
    return fw.build("mps2-an385")


@pytest.fixture(scope="session")
def an386(cross_toolchain: None) -> Path:
    """The mps2-an386 (Cortex-M4F) image."""
    return fw.build("mps2-an386")


@pytest.fixture(scope="session")
def recorded() -> dict[tuple[str, str], Recorded]:
    """Offline runs of none / pmeid / psmeid at the paper's defaults, both detector signals."""
    out = {}
    for damper in ("none", "pmeid", "psmeid"):
        params = PlantParams(damper=damper)
        res = simulate(params)
        ticks = np.arange(res.t.size, dtype=np.uint64)
        for signal in THRESHOLDS:
            values = np.asarray(getattr(res, signal), dtype=np.float64)
            out[damper, signal] = Recorded(
                damper, signal, ticks, values, params.release_delay_samples
            )
    return out
