"""The committed reference bags, read once per session with the suite's reader."""

from __future__ import annotations

from pathlib import Path

import pytest

from psmeid_ros.bag import BagRun, read_run
from psmeid_ros.params.physics import PlantParams
from psmeid_ros.params.run_config import load_param_file
from psmeid_ros.params.sources import node_values
from psmeid_ros.params.table import TRIGGER_NODE
from psmeid_ros.trigger.core import TriggerParams
from tests.replay.conftest import PARAMS, REFERENCE, reference_bag

__all__ = ["REFERENCE", "SLAMS", "bag_params", "trigger_params"]

#: Reference bags with a slam (the trigger must release in them).
SLAMS = ("none", "pmeid", "psmeid", "twoslam")


def bag_params(run: BagRun) -> PlantParams:
    """The physics parameters the logger stored in the bag."""
    mapping = run.params_mapping()
    assert mapping, f"{run.path}: no psmeid.params in metadata.yaml"
    return PlantParams.from_mapping(mapping, source=str(run.path), check_stability=False)


def trigger_params(plant: PlantParams) -> TriggerParams:
    """The trigger configuration of the recording: paper.yaml's section, delay from physics."""
    section = node_values(load_param_file(PARAMS), TRIGGER_NODE)
    section.pop("use_sim_time", None)
    section.pop("wait_for_peers", None)
    return TriggerParams.from_mapping(section, default_delay=plant.release_delay_samples)


@pytest.fixture(scope="session")
def runs() -> dict[str, BagRun]:
    return {name: read_run(reference_bag(name)) for name in REFERENCE}


def bag_path(name: str) -> Path:
    return reference_bag(name)
