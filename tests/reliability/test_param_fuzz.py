"""Property-based bad input for parameters: hundreds of generated bad values and files.

Every generated input either is valid (and then round-trips) or gives a ParameterError /
PsmeidError that names the key; nothing else escapes and nothing is run.
"""

from __future__ import annotations

import contextlib
import math
import os
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from psmeid_ros.errors import ParameterError, PsmeidError
from psmeid_ros.params.physics import PlantParams
from psmeid_ros.params.run_config import load_plant_params
from psmeid_ros.params.sources import _RCL_FALSE, _RCL_TRUE
from psmeid_ros.params.table import NODE_KEYS, PHYSICS_SPECS

NUMERIC = sorted(k for k, s in PHYSICS_SPECS.items() if s.kind in ("float", "int"))
ALL_KEYS = sorted(PHYSICS_SPECS)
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
    spec = PHYSICS_SPECS[key]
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
    spec = PHYSICS_SPECS[key]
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
    spec = PHYSICS_SPECS[key]
    if spec.kind == "str" and isinstance(value, str) and value in spec.choices:
        return
    if spec.kind == "bool" and isinstance(value, str) and value in _RCL_TRUE | _RCL_FALSE:
        return  # a boolean in a parameter file, as rcl reads it (y, n, on, off, ...)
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
    if name in PHYSICS_SPECS or any(name in keys for keys in NODE_KEYS.values()):
        return
    _record("unknown", name)
    with pytest.raises(ParameterError) as info:
        PlantParams.from_mapping({name: 1.0})
    assert info.value.key == name


# ------------------------------------------------------------------ node keys
_NAN_INF = st.sampled_from([math.nan, math.inf, -math.inf, "nan", "inf"])
_JUNK = st.one_of(
    st.text(alphabet="abcxyz_ ", min_size=1, max_size=8),
    st.lists(st.integers(), min_size=2, max_size=3),
    st.dictionaries(st.text(alphabet="ab", min_size=1, max_size=2), st.integers(), max_size=1),
)


def _bad_float(lo: float, hi: float) -> st.SearchStrategy[object]:
    """Never in [lo, hi]: non-finite, below, far above, wrong type."""
    return st.one_of(
        _NAN_INF,
        st.floats(max_value=lo, exclude_max=True, allow_nan=False, allow_infinity=False),
        st.floats(min_value=hi * 10 + 1, max_value=1e300, allow_nan=False),
        _JUNK,
        st.booleans(),
    )


def _bad_int(lo: int, hi: int) -> st.SearchStrategy[object]:
    return st.one_of(
        st.integers(max_value=lo - 1),
        st.integers(min_value=hi + 1),
        st.floats(0.1, 0.9).map(lambda f: lo + f),  # not an integer
        _NAN_INF,
        _JUNK,
        st.booleans(),
    )


#: (node, key) -> values that are never valid for it (from the validators' stated ranges)
NODE_BAD: dict[tuple[str, str], st.SearchStrategy[object]] = {
    ("psmeid_plant", "mode"): st.one_of(
        st.text(max_size=8).filter(lambda t: t not in ("lockstep", "paced")), st.integers()
    ),
    ("psmeid_plant", "real_time_factor"): _bad_float(0.0, 1000.0).filter(lambda v: v != 0.0),
    ("psmeid_plant", "status_timeout"): _bad_float(0.0, 3600.0),
    ("psmeid_plant", "end_linger"): _bad_float(0.0, 60.0),
    ("psmeid_plant", "peer_timeout"): _bad_float(0.0, 3600.0),
    ("psmeid_plant", "wait_for_peers"): _bad_int(0, 64),
    ("psmeid_trigger", "detector_signal"): st.one_of(
        st.text(max_size=8).filter(lambda t: t not in ("wave_force", "tip_acceleration")),
        st.floats(),
    ),
    ("psmeid_trigger", "threshold"): _bad_float(0.0, 1e9),
    ("psmeid_trigger", "debounce"): _bad_int(1, 1_000_000),
    ("psmeid_trigger", "delay_samples"): _bad_int(0, 1_000_000).filter(lambda v: v != -1),
    ("psmeid_trigger", "max_gap"): _bad_int(0, 1_000_000),
    ("psmeid_trigger", "stuck_samples"): _bad_int(0, 1_000_000),
    ("psmeid_trigger", "wait_for_peers"): _bad_int(0, 64),
    ("psmeid_trigger", "idle_timeout"): _bad_float(0.0, 3600.0),
    ("psmeid_logger", "chunk_size"): _bad_int(1024, 1 << 30),
    ("psmeid_logger", "overwrite"): st.one_of(
        st.integers(), st.text(max_size=5).filter(lambda t: t.lower() not in ("true", "false"))
    ),
    ("psmeid_logger", "topics"): st.one_of(
        st.just([]),
        st.text(min_size=1, max_size=6),
        st.lists(st.text(alphabet="/abc", min_size=1, max_size=6), min_size=1, max_size=3),
    ),
    ("psmeid_logger", "idle_timeout"): _bad_float(0.0, 3600.0),
}


@settings(
    max_examples=400, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.data())
def test_bad_node_values_are_rejected_before_anything_starts(tmp_path: Path, data) -> None:
    from psmeid_ros.ros.launch import LaunchPlan

    node, key = data.draw(st.sampled_from(sorted(NODE_BAD)))
    value = data.draw(NODE_BAD[(node, key)])
    _record(f"{node}.{key}", value)
    plan = LaunchPlan(bag=tmp_path / "never", nodes={node: {key: value}})
    with pytest.raises(ParameterError) as info:
        plan.validate()
    assert info.value.key == key, (node, key, value, str(info.value))
    assert "allowed" in str(info.value)
    assert not (tmp_path / "never").exists()


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(name=st.text(alphabet="abcdefghijklmnopqrstuvwxyz_/*", min_size=1, max_size=14))
def test_a_file_for_another_node_is_refused(tmp_path: Path, name: str) -> None:
    # (psmeid run reads the file with load_plant_params before anything else); a name that
    # reaches a suite node by rcl's wildcard rules (/**, /*, psmeid_plant ...) is not another's
    from psmeid_ros.params.sources import match_node, node_fqn

    if any(match_node(name, node_fqn(node)) for node in NODE_KEYS):
        return
    _record("section", name)
    f = tmp_path / "other.yaml"
    f.write_text(yaml.safe_dump({name: {"ros__parameters": {"fps": 30}}}))
    with pytest.raises(ParameterError) as info:
        load_plant_params(f)
    assert info.value.key == name and str(f) in str(info.value)


def _foreign_keys() -> list[tuple[str, str]]:
    """(node, key): a key only other nodes own, put in this node's section."""
    out = []
    for node in NODE_KEYS:
        for keys in NODE_KEYS.values():
            out.extend((node, key) for key in sorted(keys - NODE_KEYS[node] - {"bag_path"}))
    return sorted(set(out))


@pytest.mark.parametrize(("node", "key"), _foreign_keys())
def test_a_key_in_the_wrong_node_section_is_refused(tmp_path: Path, node: str, key: str) -> None:
    from psmeid_ros.ros.launch import LaunchPlan

    _record(f"misplaced:{node}", key)
    f = tmp_path / "p.yaml"
    f.write_text(
        yaml.safe_dump(
            {"/**": {"ros__parameters": {"t_end": 0.001}}, node: {"ros__parameters": {key: 1}}}
        )
    )
    with pytest.raises(ParameterError) as info:
        LaunchPlan(bag=tmp_path / "never", params_file=f).validate()
    assert info.value.key == key and str(f) in str(info.value)


def test_bad_parameter_files_start_and_write_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from psmeid_ros.cli import main

    files = {
        "missing": None,
        "yaml-syntax": "/**:\n  ros__parameters:\n    dt: [1e-6\n",
        "not-a-mapping": "- just\n- a list\n",
        "no-ros__parameters": "/**:\n  dt: 1.0e-6\n",
        "nan-physics": "/**:\n  ros__parameters:\n    dt: .nan\n",
        "other-node": "camera:\n  ros__parameters:\n    fps: 30\n",
        "misplaced-key": "/**:\n  ros__parameters: {}\npsmeid_logger:\n"
        "  ros__parameters:\n    threshold: 3.0\n",
        "bad-node-value": "/**:\n  ros__parameters: {}\npsmeid_trigger:\n"
        "  ros__parameters:\n    debounce: 0\n",
        "binary": None,
    }
    for name, text in files.items():
        _record("file", name)
        f = tmp_path / f"{name}.yaml"
        if name == "binary":
            f.write_bytes(b"\xff\xfe\x00garbage")
        elif text is not None:
            f.write_text(text)
        out = tmp_path / f"bag-{name}"
        before = set(Path("/proc").iterdir())
        assert main(["run", "--params", str(f), "--out", str(out)]) == 2, name
        err = capsys.readouterr().err
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("psmeid: error: "), (name, err)
        assert str(f) in lines[0] or name == "misplaced-key", (name, err)
        assert not out.exists(), name  # nothing written
        new = {p for p in set(Path("/proc").iterdir()) - before if p.name.isdigit()}
        children = [p for p in new if _ppid(p) == os.getpid()]
        assert children == [], name  # nothing started


def _ppid(proc: Path) -> int:
    try:
        stat = (proc / "stat").read_text()
    except OSError:
        return -1
    return int(stat[stat.rindex(")") + 2 :].split()[1])


def test_count_of_distinct_bad_inputs_tried():
    # runs last in this module (pytest keeps file order): hundreds of generated inputs
    assert len(TRIED) >= 800, len(TRIED)
    print(f"\ndistinct generated parameter inputs tried: {len(TRIED)}")
