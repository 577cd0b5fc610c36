"""Offline simulation of one run: the time histories the plant node would publish.

Time t = 0 is the first contact (the wave gap is zero then). Samples are taken at
k * sample_period, k = 0..n_samples (the k = 0 sample is the initial state).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from psmeid_ros.errors import PsmeidError
from psmeid_ros.interfaces.messages import OUTPUT_NAMES, SampleSeries
from psmeid_ros.model.beam import BeamModes, modal_reduction
from psmeid_ros.model.plant import Plant
from psmeid_ros.model.pulse import first_pulse
from psmeid_ros.model.sensor import SensorModel
from psmeid_ros.model.stepper import Stepper
from psmeid_ros.params.physics import PlantParams

__all__ = [
    "MAX_ESTIMATED_S",
    "MAX_RESULT_BYTES",
    "SimResult",
    "check_budget",
    "estimate_cost",
    "measured_force",
    "measurement_params",
    "resolve_params",
    "simulate",
    "slam_free",
    "slam_free_params",
    "step_rate_params",
]

FloatArray = NDArray[np.float64]


@dataclass
class SimResult(SampleSeries):
    """Sampled time histories of one run: the sample series of
    :class:`~psmeid_ros.interfaces.messages.SampleSeries` (``wave_force`` and
    ``tip_acceleration`` with the sensor noise if configured; ``switch_released``: switch open
    for the step leaving each sample), and:

    Attributes:
        params: the parameters used (F_w resolved).
        states: full state vector at each sample.
        release_step: integration step at which the switch opened (None: never).
        step_t: the integrator's step instants, s (every step, 1/dt; the samples' own
            instants when each sample is one step).
        step_tip_acceleration: the noise-free tip acceleration at ``step_t``, m/s^2: what
            the band-limited acceleration and the SRS are computed on, so that they do
            not depend on the publish rate (an ideal sampler at the publish rate aliases
            every mode above its Nyquist frequency).
    """

    params: PlantParams
    states: FloatArray
    release_step: int | None
    step_t: FloatArray | None = None
    step_tip_acceleration: FloatArray | None = None

    @property
    def release_time(self) -> float | None:
        """Release instant, s (None: never released)."""
        return None if self.release_step is None else self.release_step * self.params.dt


def measurement_params(params: PlantParams) -> PlantParams:
    """The run that ``F_w = 'measured'`` is measured on: no damper, noise-free sensors.

    The one rule for every path (:func:`resolve_params`, the batched
    :func:`~psmeid_ros.model.batch.simulate_batch`): F_w is a property of the physics, so
    the seeded sensor noise of the run it parameterises is not in it.
    """
    return dataclasses.replace(
        params, F_w=None, damper="none", sensor_noise_force=0.0, sensor_noise_acc=0.0
    )


def slam_free_params(params: PlantParams) -> PlantParams:
    """The parameters of the slam-free reference (integrated without wave contact):
    no damper, noise-free sensors (the reference is the true motion)."""
    return measurement_params(params)


def measured_force(result: SimResult) -> float:
    """``F_w = 'measured'`` from the run of :func:`measurement_params`: its first-pulse peak, N."""
    peak, _, _ = first_pulse(result.t, result.wave_force)
    return float(peak)


def resolve_params(params: PlantParams, modes: BeamModes | None = None) -> PlantParams:
    """Resolve ``F_w = 'measured'``: the peak of the no-damper run's first wave pulse
    (noise-free, see :func:`measurement_params`)."""
    if params.F_w != "measured":
        return params
    res = simulate(measurement_params(params), modes=modes)
    return dataclasses.replace(params, F_w=measured_force(res))


def _modes(params: PlantParams) -> BeamModes:
    return modal_reduction(
        params.EI, params.rho * params.area, params.L, params.n_elements, params.n_modes
    )


def simulate(
    params: PlantParams,
    *,
    release_step: int | str | None = "auto",
    fast: bool = True,
    modes: BeamModes | None = None,
    wave_contact: bool = True,
    locate_contacts: bool | None = None,
    kernel: str = "auto",
) -> SimResult:
    """Integrate one run over [0, t_end].

    Args:
        params: validated parameters.
        release_step: integration step at which a psmeid switch opens; None never;
            "auto": round(release_delay_factor * T_w / dt) steps after contact onset. Onset
            is t = 0 when ``wave_gap`` is 0, else the first sample instant at which the wave
            gap is closed (sample resolution).
        fast: use the exact affine fast path (False: plain stage-by-stage DP5).
        modes: precomputed beam modes (reused across runs of one beam).
        wave_contact: False gives the slam-free reference motion.
        locate_contacts: cut steps at located contact changes (see
            :class:`~psmeid_ros.model.stepper.Stepper`; not the plain DP5 at those steps);
            None: the parameter ``locate_contacts``.
        kernel: the Stepper's segment-path implementation ("auto", "c" or "numpy"; see
            :class:`~psmeid_ros.model.stepper.Stepper`).
    """
    modes = modes or _modes(params)
    params = resolve_params(params, modes)
    plant = Plant(params, modes, wave_contact=wave_contact)
    auto = release_step == "auto"
    onset_pending = auto and params.wave_gap > 0.0 and params.damper == "psmeid"
    rs = (None if onset_pending else params.release_step) if auto else release_step
    assert not isinstance(rs, str)
    locate = params.locate_contacts if locate_contacts is None else locate_contacts
    stepper = Stepper(plant, fast=fast, release_step=rs, locate_contacts=locate, kernel=kernel)
    n = params.n_samples + 1
    cols = np.empty((n, 7))
    released = np.zeros(n, dtype=bool)
    err = np.zeros(n)
    states = np.empty((n, plant.idx.size))
    sensor = SensorModel(params)
    out = stepper.output()
    for k in range(n):
        if k:
            out = stepper.advance_sample()
        out = sensor.apply(k, out)
        if onset_pending and wave_contact and plant.config(stepper.state)[0]:
            stepper.release_step = stepper.step_index + params.release_step
            onset_pending = False
        cols[k] = (
            out.tip_displacement,
            out.tip_velocity,
            out.tip_acceleration,
            out.wave_force,
            out.damper_force,
            out.spring_force,
            out.damper_velocity,
        )
        released[k] = out.switch_released
        err[k] = out.local_error
        states[k] = stepper.state
    rel = stepper.release_step
    if rel is not None and rel > stepper.step_index:
        rel = None
    t = np.arange(n, dtype=np.float64) * params.sample_period
    step_t, step_acc = t, cols[:, 2]
    if round(params.sample_period / params.dt) > 1 or sensor.active:
        # the step history: the same run (same release step) sampled at every step
        fine = simulate(
            step_rate_params(params),
            release_step=rel,
            fast=fast,
            modes=modes,
            wave_contact=wave_contact,
            locate_contacts=locate,
            kernel=kernel,
        )
        step_t, step_acc = fine.t, fine.tip_acceleration
    return SimResult(
        params=params,
        t=t,
        **{name: cols[:, i] for i, name in enumerate(OUTPUT_NAMES)},
        switch_released=released,
        local_error=err,
        states=states,
        release_step=rel,
        step_t=step_t,
        step_tip_acceleration=step_acc,
    )


def step_rate_params(params: PlantParams) -> PlantParams:
    """``params`` sampled at every integration step (sample_rate = 1/dt), noise-free: the
    run whose samples are the integrator's step history."""
    return dataclasses.replace(
        params, sample_rate=1.0 / params.dt, sensor_noise_force=0.0, sensor_noise_acc=0.0
    )


def slam_free(params: PlantParams, modes: BeamModes | None = None) -> SimResult:
    """The slam-free reference motion: same initial state, no wave contact, no damper."""
    return simulate(slam_free_params(params), modes=modes, wave_contact=False)


#: Cost of one DP5 step of the compiled stepper, s: a fixed part and a part per mode
#: (measured on the 2-core development machine, rounded up: 0.6 us per step at 5 modes,
#: about 15 us at 40).
STEP_COST_S = (0.5e-6, 0.4e-6)
#: Cost of one output sample per run (kept, summarised, written as .npz and .csv), s.
SAMPLE_COST_S = 20e-6
#: Longest estimated time an offline command is let run, s.
MAX_ESTIMATED_S = 300.0
#: Largest memory the sampled results of a command may take, bytes (2 GiB).
MAX_RESULT_BYTES = 2 << 30


def estimate_cost(params: PlantParams, runs: int = 1) -> tuple[float, int, int]:
    """(estimated time s, DP5 steps per run, bytes of the results) of ``runs`` offline
    runs of ``params`` (``dt`` resolved): steps x :data:`STEP_COST_S` + samples x
    :data:`SAMPLE_COST_S`, and samples x (the series + the state vector) x 8 bytes."""
    samples = params.n_samples + 1
    steps = params.n_samples * params.steps_per_sample
    per_step = STEP_COST_S[0] + STEP_COST_S[1] * params.n_modes
    seconds = runs * (steps * per_step + samples * SAMPLE_COST_S)
    width = len(OUTPUT_NAMES) + 3 + 2 * params.n_modes + 4  # series, t, flags; the state
    return seconds, steps, runs * samples * width * 8


def check_budget(params: PlantParams, runs: int = 1) -> None:
    """Refuse, before anything runs, what cannot finish within :data:`MAX_ESTIMATED_S` or
    fit in :data:`MAX_RESULT_BYTES` (:func:`estimate_cost`), in one line naming the
    parameters that set the cost.

    Raises:
        PsmeidError: over either bound.
    """
    seconds, steps, size = estimate_cost(params, runs)
    what = (
        f"{runs} run(s) of {steps:.3g} DP5 steps (t_end = {params.t_end:g} s / dt = "
        f"{params.dt:g} s) with n_modes = {params.n_modes}, {params.n_samples + 1:,} samples "
        f"each (sample_rate = {params.sample_rate:g} Hz)"
    )
    if seconds > MAX_ESTIMATED_S:
        raise PsmeidError(
            f"refused: {what} would take about {seconds:.3g} s, more than the "
            f"{MAX_ESTIMATED_S:g} s bound of an offline command; shorten t_end, raise dt or "
            "simulate fewer runs (--damper)"
        )
    if size > MAX_RESULT_BYTES:
        raise PsmeidError(
            f"refused: {what} would hold about {size / 2**30:.3g} GiB of results, more than "
            f"the {MAX_RESULT_BYTES / 2**30:g} GiB bound; shorten t_end or lower sample_rate"
        )
