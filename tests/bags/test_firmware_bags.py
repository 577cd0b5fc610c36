"""Every reference bag through the Python TriggerCore and the C firmware trigger (host build).

The recorded wave-force stream (and each perturbation of ``psmeid trigger-test``'s matrix
applied to it) is stepped through both cores side by side with
``tests.firmware.lockstep.lockstep``, which asserts equal actions and equal state after
every sample; the decisions must also be the release command recorded in the bag.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from psmeid_ros.analysis.trigger_test import default_cases
from psmeid_ros.bag import BagRun
from psmeid_ros.firmware import toolchain as fw
from psmeid_ros.tools.trigger_test import load_stream
from psmeid_ros.trigger.core import ACTION_RELEASE, STATE_DETECTED, STATE_RELEASED
from tests.bags.conftest import REFERENCE, bag_params, bag_path, trigger_params
from tests.firmware.lockstep import lockstep


@pytest.fixture(scope="session")
def host_lib() -> Path:
    """libtrigger.so built with host gcc (as tests/firmware builds it)."""
    if shutil.which("gcc") is None or shutil.which("make") is None:
        pytest.skip("host gcc/make not installed: cannot build firmware/trigger.c for ctypes")
    return fw.build("host")


@pytest.mark.parametrize("name", REFERENCE)
def test_recorded_stream_decided_identically_by_c_and_python(
    runs: dict[str, BagRun], host_lib: Path, name: str
) -> None:
    run = runs[name]
    params = trigger_params(bag_params(run))
    assert params.detector_signal == "wave_force"
    ticks = run.sample_index.astype(np.uint64)
    decisions = lockstep(params, ticks, run.wave_force, host_lib)
    if name == "noslam":
        assert decisions == [] and run.releases == []
        return
    (rel,) = run.releases
    (_, k_det, _, s_det), (_, k_rel, action, s_rel) = decisions
    assert (s_det, s_rel, action) == (STATE_DETECTED, STATE_RELEASED, ACTION_RELEASE)
    assert (k_det, k_rel) == (rel.detection_sample, rel.answers_sample)


@pytest.mark.parametrize("name", REFERENCE)
def test_perturbed_recorded_streams_decided_identically(host_lib: Path, name: str) -> None:
    stream, plant = load_stream(bag_path(name))
    base = trigger_params(plant)
    cases = default_cases(stream, base, seed=0)
    assert len(cases) >= 6
    released = 0
    for case in cases:
        p = case.params or base
        ticks, values = case.apply(stream.ticks.copy(), stream.signal(p.detector_signal).copy())
        decisions = lockstep(p, np.asarray(ticks, dtype=np.uint64), values, host_lib)
        released += any(d[2] == ACTION_RELEASE for d in decisions)
    # not vacuous: in slam bags the benign perturbations still release
    assert (released >= 5) == (name != "noslam")
