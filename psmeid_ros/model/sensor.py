"""Sensor model: seeded white noise on the published wave force and tip acceleration.

The sensor chain's anti-alias low-pass (``sensor_filter_order``, ``sensor_filter_hz``) is
analog, so it is integrated with the plant (its states are part of the state vector,
:func:`~psmeid_ros.model.plant.butterworth_chain`): the outputs the stepper hands over are
already its output at each sample instant, and the noise here is the converter's, added
after it.

The physics is integrated noise-free; what a sensor reports is ``true + sigma * n_k`` with
n_k standard normal, drawn from a generator keyed by (sensor_seed, sample index k), so a
sample's noise depends only on its index (lockstep, offline and replayed runs agree).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from psmeid_ros.model.stepper import SampleOutput
from psmeid_ros.params.physics import PlantParams

__all__ = ["SensorModel"]


class SensorModel:
    """Adds the configured sensor noise to sample outputs (identity when both sigmas are 0)."""

    def __init__(self, params: PlantParams) -> None:
        self.sigma_force = params.sensor_noise_force
        self.sigma_acc = params.sensor_noise_acc
        self.seed = params.sensor_seed
        self.active = self.sigma_force > 0.0 or self.sigma_acc > 0.0

    def noise(self, k: int) -> tuple[float, float]:
        """(force noise [N], acceleration noise [m/s^2]) of sample k."""
        n = np.random.default_rng([self.seed, k]).standard_normal(2)
        return float(self.sigma_force * n[0]), float(self.sigma_acc * n[1])

    def apply_batch(self, first: int, outputs: np.ndarray) -> None:
        """Add the noise of samples first, first + 1, ... to (N, 7) outputs in place
        (OUTPUT_NAMES order: tip_acceleration column 2, wave_force column 3); the same
        numbers as :meth:`apply` sample by sample."""
        if not self.active:
            return
        for i in range(outputs.shape[0]):
            df, da = self.noise(first + i)
            outputs[i, 3] = outputs[i, 3] + df
            outputs[i, 2] = outputs[i, 2] + da

    def apply(self, k: int, out: SampleOutput) -> SampleOutput:
        """The sample as the sensors report it."""
        if not self.active:
            return out
        df, da = self.noise(k)
        return dataclasses.replace(
            out, wave_force=out.wave_force + df, tip_acceleration=out.tip_acceleration + da
        )
