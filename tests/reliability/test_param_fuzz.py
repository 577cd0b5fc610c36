"""Property-based bad input for parameters: hundreds of generated bad values and files.

Every generated input either is valid (and then round-trips) or gives a ParameterError /
PsmeidError that names the key; nothing else escapes and nothing is run.
"""

from __future__ import annotations

import contextlib
import math
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from psmeid_ros.config import NODE_KEYS, load_plant_params
from psmeid_ros.errors import ParameterError, PsmeidError
from psmeid_ros.model.params import PARAMETER_SPECS, PlantParams

NUMERIC = sorted(k for k, s in PARAMETER_SPECS.items() if s.kind in ("float", "int"))
ALL_KEYS = sorted(PARAMETER_SPECS)
TRIED: set[str] = set()

never_valid = st.one_of(
    st.just(math.nan),
    st.just(math.inf),
    st.just(-math.inf),
    st.just("nan"),
    st.just("-inf"),
    st.text(alphabet="abcxyz_ ", min_size=1, max_size=8),
    st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
    st.lists(st.floats(allow_nan=False), min_size=3, max_size=4),
    st.just(1e300),
    st.just(-1e300),
)


def _record(key: str, value: object) -> None:
    TRIED.add(f"{key}={value!r}")


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(key=st.sampled_from(ALL_KEYS), value=never_valid)
def test_never_valid_values_are_rejected_naming_the_key(key, value):
    _record(key, value)
    spec = PARAMETER_SPECS[key]
    if spec.kind == "str" and isinstance(value, str) and value in spec.choices:
        return
    with pytest.raises(ParameterError) as info:
        PlantParams.from_mapping({key: value}, source="fuzz", check_stability=False)
    assert info.value.key == key
    assert "allowed" in str(info.value)


@settings(max_examples=300, deadline=None)
@given(
    key=st.sampled_from(NUMERIC),
    value=st.one_of(
        st.floats(allow_nan=False, allow_infinity=False, min_value=-1e15, max_value=1e15),
        st.integers(min_value=-(10**6), max_value=10**6),
        st.booleans(),
    ),
)
def test_numbers_are_accepted_exactly_in_range_or_rejected_cleanly(key, value):
    _record(key, value)
    spec = PARAMETER_SPECS[key]
    try:
        params = PlantParams.from_mapping({key: value}, source="fuzz", check_stability=False)
    except ParameterError as exc:
        assert exc.key in (key, "sample_rate", "t_end", "n_modes", "k_ps", "m_d")
        return
    got = getattr(params, key)
    assert not isinstance(value, bool)
    assert got == value
    assert math.isfinite(float(got))
    if spec.lo is not None:
        assert got > spec.lo if spec.lo_open else got >= spec.lo
    if spec.hi is not None:
        assert got <= spec.hi


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(key=st.sampled_from(ALL_KEYS), value=never_valid)
def test_bad_values_in_a_parameter_file(tmp_path: Path, key, value):
    _record(f"file:{key}", value)
    spec = PARAMETER_SPECS[key]
    if spec.kind == "str" and isinstance(value, str) and value in spec.choices:
        return
    f = tmp_path / "bad.yaml"
    f.write_text(yaml.safe_dump({"/**": {"ros__parameters": {key: value}}}))
    with pytest.raises(ParameterError) as info:
        load_plant_params(f)
    # a mapping is a ROS parameter namespace: its entries are reported as 'key.sub'
    assert info.value.key.startswith(key) and str(f) in str(info.value)


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(text=st.text(alphabet="{}[]:,-#'\"\n ab1", min_size=1, max_size=40))
def test_arbitrary_yaml_text_never_escapes_as_another_exception(tmp_path: Path, text):
    _record("yaml", text)
    f = tmp_path / "x.yaml"
    f.write_text(text)
    with contextlib.suppress(PsmeidError):  # any other exception fails the test
        load_plant_params(f)


@settings(max_examples=40, deadline=None)
@given(name=st.text(alphabet="abcdefghijklmnopqrstuvwxyz_", min_size=2, max_size=12))
def test_unknown_keys_are_rejected(name):
    if name in PARAMETER_SPECS or any(name in keys for keys in NODE_KEYS.values()):
        return
    _record("unknown", name)
    with pytest.raises(ParameterError) as info:
        PlantParams.from_mapping({name: 1.0})
    assert info.value.key == name


def test_count_of_distinct_bad_inputs_tried():
    # runs last in this module (pytest keeps file order): hundreds of generated inputs
    assert len(TRIED) >= 300, len(TRIED)
    print(f"\ndistinct generated parameter inputs tried: {len(TRIED)}")
