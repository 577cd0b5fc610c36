"""The plant's and the trigger's runtimes wired to each other in one thread, as the
intra-process bus wires the nodes, with the real stepper and TriggerCore: a lockstep run
equals the offline simulation with the release the trigger commanded, sample for
sample, whatever the samples per message."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from psmeid_ros.bag.cdr import PlantBatch, status_index_state, unpack_plant_batch
from psmeid_ros.bag.cdr import unpack_plant_sample as unpack_sample
from psmeid_ros.interfaces.messages import OUTPUT_NAMES, PlantState
from psmeid_ros.model.beam import modal_reduction
from psmeid_ros.model.plant import Plant
from psmeid_ros.model.sensor import SensorModel
from psmeid_ros.model.simulate import resolve_params, simulate
from psmeid_ros.model.stepper import Stepper
from psmeid_ros.params.nodes import PlantSettings
from psmeid_ros.params.run_config import load_plant_params
from psmeid_ros.params.table import PLANT_NODE
from psmeid_ros.runtime.plant import PlantRuntime
from psmeid_ros.runtime.plant_core import PlantPorts
from psmeid_ros.runtime.trigger import TriggerPorts, TriggerRuntime
from psmeid_ros.trigger.core import TriggerCore, TriggerParams

PARAMS = Path(__file__).resolve().parents[2] / "params" / "paper.yaml"


@pytest.mark.parametrize("batch", [1, 7])
def test_a_lockstep_run_of_the_runtimes_equals_the_offline_simulation(batch: int) -> None:
    base = load_plant_params(PARAMS, ["damper=psmeid"], node=PLANT_NODE)
    modes = modal_reduction(base.EI, base.rho * base.area, base.L, base.n_elements, base.n_modes)
    params = resolve_params(base, modes)
    stepper = Stepper(Plant(params, modes), fast=True, locate_contacts=params.locate_contacts)
    stepper.prepare()
    rows: list[np.ndarray] = []
    states: list[int] = []
    plant: PlantRuntime
    trigger: TriggerRuntime

    def samples(data: bytes, decoded: object) -> None:
        if batch == 1:
            f = unpack_sample(data)
            rows.append(np.array(f[2:9]))
            states.append(f[11])
            trigger.on_sample(data)
        else:
            b = unpack_plant_batch(data)
            assert isinstance(b, PlantBatch)
            rows.extend(b.floats[:7].T.copy())
            states.extend(int(s) for s in b.plant_state)
            trigger.on_batch(b)

    plant = PlantRuntime(
        PlantSettings(),
        params,
        stepper,
        SensorModel(params),
        PlantPorts(samples=samples, clock=lambda data: None, all_acked=lambda: True),
        batch=batch,
    )
    period = params.sample_period_ns
    tp = TriggerParams(delay_samples=params.release_delay_samples)
    trigger = TriggerRuntime(
        TriggerCore(tp),
        tp,
        backend="python",
        send_release="at_detection",
        idle_timeout=0.0,
        ports=TriggerPorts(
            status=lambda data: plant.on_status(*status_index_state(data)),
            release=lambda k, due, k_det: plant.on_release(due, k_det, k * period),
            all_acked=lambda: True,
        ),
    )
    assert plant.start() is False
    assert plant.finishing and plant.fault is None
    assert trigger.ended and trigger.releases_sent == 1
    applied = plant.release_applied_sample
    assert applied is not None and applied == trigger.core.k_det + tp.delay_samples
    ref = simulate(base, release_step=applied * params.steps_per_sample)
    got = np.array(rows)
    assert got.shape == (params.n_samples + 1, len(OUTPUT_NAMES))
    for i, name in enumerate(OUTPUT_NAMES):
        np.testing.assert_array_equal(got[:, i], getattr(ref, name), err_msg=name)
    assert states == [int(PlantState.RUNNING)] * params.n_samples + [int(PlantState.FINISHED)]
    # the command comes back with the status of the message holding the detection
    k_det = trigger.core.k_det
    arrival = ((k_det - 1) // batch + 1) * batch
    assert plant.result()["release_arrival_sample"] == arrival
    assert plant.result()["command_slack_samples"] == applied - arrival
