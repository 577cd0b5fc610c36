"""The pure parameter-file reader against rcl's own parser: the same files, the same values.

Each case is a parameter file; a real rclpy node (its own context, private domain) is built
with ``--params-file`` and ``automatically_declare_parameters_from_overrides``, so it holds
what rcl_yaml_param_parser and rclpy's section matching give it. The pure reader
(``psmeid_ros.params.sources``), which the launcher and the offline tools use, must
give the same parameters, with the same types, to the same node.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from psmeid_ros.errors import ParameterError, PsmeidError
from psmeid_ros.params.sources import node_fqn, read_param_file
from tests.ros.conftest import isolated_env

CASES: dict[str, str] = {
    "two-wildcard-sections-merge": (
        "/**:\n  ros__parameters:\n    m_d: 0.048384\n    zeta: 0.01\n"
        "/**:\n  ros__parameters:\n    zeta: 0.02\n    t_end: 0.004\n"
    ),
    "wildcards-and-names": (
        "/**:\n  ros__parameters:\n    a: 1\n    b: 1\n    c: 1\n    d: 1\n    e: 1\n"
        "/**/psmeid_trigger:\n  ros__parameters:\n    b: 2\n"
        "psmeid_trigger:\n  ros__parameters:\n    c: 3\n"
        "/psmeid_trigger:\n  ros__parameters:\n    d: 4\n"
        "/*:\n  ros__parameters:\n    e: 5\n"
        "/**/psmeid_plant:\n  ros__parameters:\n    f: 6\n"
        "/boat/psmeid_trigger:\n  ros__parameters:\n    g: 7\n"
    ),
    "namespace-keys-and-parameter-namespaces": (
        "/boat:\n  psmeid_trigger:\n    ros__parameters:\n      ns:\n        x: 1\n"
        "        y: [a, b]\n      threshold: 2.5\n"
        "/**:\n  ros__parameters:\n    window: [0.0, 0.01]\n    flags: [true, false]\n"
    ),
    "scalar-typing": (
        "/**:\n  ros__parameters:\n    small: 1e-6\n    big: 1.0e+9\n    word: auto\n"
        "    quoted: '5'\n    yes_word: yes\n    off_word: Off\n    hex: 0x10\n"
        "    neg: -3\n    dotted: 2.\n    inf: .inf\n"
    ),
    "repeated-parameter-last-wins": (
        "psmeid_trigger:\n  ros__parameters:\n    threshold: 1.0\n    threshold: 4.0\n"
    ),
}

#: (node name, namespace) of the nodes each case is read for.
NODES = [("psmeid_trigger", "/"), ("psmeid_plant", "/"), ("psmeid_trigger", "/boat")]


def _plain(value: Any) -> Any:
    if isinstance(value, (list, tuple)) or type(value).__name__ == "array":
        return [_plain(v) for v in value]
    return value


@pytest.fixture(scope="module")
def rcl_node_values(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node
    from rclpy.signals import SignalHandlerOptions

    log = tmp_path_factory.mktemp("roslog")
    with isolated_env(log):
        ctx = Context()
        rclpy.init(context=ctx, signal_handler_options=SignalHandlerOptions.NO)
        made: list[Any] = []

        def values(
            path: Path, name: str, namespace: str, extra: tuple[str, ...] = ()
        ) -> dict[str, Any]:
            node = Node(
                name,
                namespace=namespace,
                context=ctx,
                cli_args=["--ros-args", "--params-file", str(path), *extra],
                automatically_declare_parameters_from_overrides=True,
                start_parameter_services=False,
                enable_rosout=False,
            )
            made.append(node)
            return {
                name: _plain(p.value)
                for name, p in node.get_parameters_by_prefix("").items()
                if name not in ("use_sim_time", "start_type_description_service")
            }

        try:
            yield values
        finally:
            for node in made:
                node.destroy_node()
            rclpy.shutdown(context=ctx)


def _same(a: dict[str, Any], b: dict[str, Any]) -> bool:
    if a.keys() != b.keys():
        return False
    for k, v in a.items():
        w = b[k]
        if type(v) is not type(w):
            return False
        if isinstance(v, float) and math.isnan(v):
            if not math.isnan(w):
                return False
        elif v != w:
            return False
    return True


@pytest.mark.parametrize("case", sorted(CASES))
def test_pure_reader_gives_each_node_what_rcl_gives_it(
    rcl_node_values: Any, tmp_path: Path, case: str
) -> None:
    path = tmp_path / f"{case}.yaml"
    path.write_text(CASES[case])
    pure = read_param_file(path)
    for name, namespace in NODES:
        ours = pure.values_for(node_fqn(name, namespace))
        theirs = rcl_node_values(path, name, namespace)
        assert _same(ours, theirs), (case, name, namespace, ours, theirs)


@pytest.mark.parametrize("case", sorted(CASES))
def test_dash_p_after_the_file_joins_the_wildcard_section_as_in_rcl(
    rcl_node_values: Any, tmp_path: Path, case: str
) -> None:
    # -p lands in '/**' at its place: node sections after '/**' beat it (rcl's order rule;
    # psmeid run refuses a --set that would not reach its node for that reason)
    path = tmp_path / f"{case}.yaml"
    path.write_text(CASES[case])
    given = {"b": 30, "threshold": 9.5, "zeta": 0.5, "new_key": "x"}
    extra = tuple(a for k, v in given.items() for a in ("-p", f"{k}:={v}"))
    pure = read_param_file(path).with_parameter_overrides(given)
    for name, namespace in NODES:
        ours = pure.values_for(node_fqn(name, namespace))
        theirs = rcl_node_values(path, name, namespace, extra)
        assert _same(ours, theirs), (case, name, namespace, ours, theirs)
    # the rule matters in these cases: a node section after '/**' keeps its own value
    if case == "wildcards-and-names":
        assert pure.values_for("/psmeid_trigger")["b"] == 2
    if case == "repeated-parameter-last-wins":  # no '/**' in the file: -p's comes last
        assert pure.values_for("/psmeid_trigger")["threshold"] == 9.5


def test_the_cases_exercise_what_they_claim(tmp_path: Path) -> None:
    # two /** sections: the union, the later value of a repeated key (PyYAML kept the last)
    path = tmp_path / "p.yaml"
    path.write_text(CASES["two-wildcard-sections-merge"])
    got = read_param_file(path).values_for("/psmeid_plant")
    assert got == {"m_d": 0.048384, "zeta": 0.02, "t_end": 0.004}
    path.write_text(CASES["wildcards-and-names"])
    trig = read_param_file(path).values_for("/psmeid_trigger")
    assert trig == {"a": 1, "b": 2, "c": 3, "d": 4, "e": 5}
    assert read_param_file(path).values_for("/boat/psmeid_trigger")["g"] == 7


def test_the_run_parameter_file_gives_each_node_its_configuration(
    rcl_node_values: Any, tmp_path: Path
) -> None:
    # a process per node: psmeid run writes one file, rcl reads each node's section back
    # to the values (and types) the run's configuration validated
    import psmeid_ros.model  # noqa: F401  (the step checks)
    from psmeid_ros.params.run_config import RunConfig

    user = tmp_path / "user.yaml"
    user.write_text(
        "/**:\n  ros__parameters:\n    t_end: 0.002\n    dt: auto\n    damper: none\n"
        "    peak_window: [0.0, 0.002]\n    m_d: 0.001\n"
        "/**/psmeid_trigger:\n  ros__parameters:\n    threshold: 3\n    delay_samples: 7\n"
    )
    config = RunConfig.load(
        user, ["zeta=0.01", "mode=paced"], namespace="/boat", bag_path=tmp_path / "1e5"
    )
    path = config.write_param_file(tmp_path / "run.yaml")
    for name, node in config.nodes.items():
        want = {
            k: "auto" if v is None else list(v) if isinstance(v, tuple) else v
            for k, v in node.values.items()
        }
        theirs = rcl_node_values(path, name, "/boat")
        assert _same(want, theirs), (name, want, theirs)
    assert config.nodes["psmeid_logger"].values["bag_path"] == str(tmp_path / "1e5")
    assert config.release_delay_samples == 7


@pytest.mark.parametrize(
    "text",
    [
        "/**:\n  ros__parameters:\n    peak_window: [0, 0.01]\n",  # mixed int/double list
        "/**:\n  ros__parameters:\n    topics: []\n",  # empty list
    ],
)
def test_lists_rcl_refuses_are_refused_before_a_node_starts(
    rcl_node_values: Any, tmp_path: Path, text: str
) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ParameterError):
        read_param_file(path)
    with pytest.raises(Exception):  # noqa: B017 - rclpy raises its own RCLError types
        rcl_node_values(path, "psmeid_plant", "/")


def test_not_yaml_is_one_line(tmp_path: Path) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text("/**:\n  ros__parameters:\n    rho: [1, 2\n")
    with pytest.raises(PsmeidError, match="not valid YAML at line"):
        read_param_file(path)
