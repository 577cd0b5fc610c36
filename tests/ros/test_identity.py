"""A run's identity in the ROS graph (psmeid_ros/ros/identity.py): its enclave.

- Pure: endpoints sorted by run from the graph's (name, namespace, enclave) list; what a
  publisher counts toward ``wait_for_peers``; the enclave rcl takes from a process's
  arguments; the one line naming another run.
- Real nodes: two contexts of different enclaves on one private domain are told apart by
  the graph (what the classification relies on); nodes started by hand (rcl's enclave
  ``/``) beside a launched run on its domain: both sides refuse in one line naming the
  other's nodes and enclave, and the hand-started logger's bag is marked a refused run's
  (``psmeid.refused``), which ``bag info`` says and ``compare``/``trigger-test`` refuse;
  a ``--foxglove`` run with a process per node keeps the
  user's ``wait_for_peers`` on its nodes (the tap is counted by the run's identity) and
  records the same parameters as the run without the live view.
"""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from psmeid_ros.bag import read_run
from psmeid_ros.bag.check import refusal
from psmeid_ros.bag.layout import mcap_file
from psmeid_ros.bag.scan import check_mcap
from psmeid_ros.integrity import ForeignTrafficError, publisher_fault
from psmeid_ros.ros.identity import (
    DEFAULT_ENCLAVE,
    FOREIGN_RUN,
    LIVE_TAP_ENV,
    NAME_WAIT_S,
    RUN_ENCLAVE_PREFIX,
    Endpoint,
    RunWatch,
    classify,
    counted_readers,
    enclave_of_args,
    enforced_security,
    foreign_line,
    live_nodes,
    live_taps,
    new_run_enclave,
)
from psmeid_ros.ros.launch import LaunchPlan
from tests.ros.conftest import PARAMS, Node, wait_until

A, B = "/psmeid/run_aaaaaaaa", "/psmeid/run_bbbbbbbb"
TOPIC = "/psmeid/plant/sample"


def _ep(name: str, ns: str = "/", publisher: bool = False) -> Endpoint:
    return Endpoint(name, ns, TOPIC, publisher)


# ----------------------------------------------------------------------------- pure
def test_endpoints_are_sorted_by_their_nodes_enclave() -> None:
    nodes = [
        ("psmeid_logger", "/", A),
        ("psmeid_trigger", "/", A),
        ("psmeid_live", "/", A),
        ("psmeid_trigger", "/boat", B),  # another run in another namespace
        ("recorder", "/", "/"),  # a bystander (ros2 bag record, a probe)
    ]
    eps = [
        _ep("psmeid_logger"),
        _ep("psmeid_trigger"),
        _ep("psmeid_live"),
        _ep("psmeid_trigger", "/boat"),
        _ep("recorder"),
        _ep("_NODE_NAME_UNKNOWN_", "_NODE_NAMESPACE_UNKNOWN_"),
        _ep("psmeid_plant"),  # endpoint seen, node not listed yet
    ]
    peers = classify(eps, nodes, A)
    assert [e.node for e in peers.own] == ["/psmeid_logger", "/psmeid_trigger"]
    assert [e.node for e in peers.taps] == ["/psmeid_live"]
    assert [e.node for e in peers.bystanders] == ["/recorder"]
    assert [(e.node, encl) for e, encl in peers.foreign] == [("/boat/psmeid_trigger", (B,))]
    assert len(peers.unknown) == 2
    # seen from the other run, this run's suite nodes are the foreign ones
    other = classify(eps, nodes, B)
    assert [e.node for e, _ in other.foreign] == [
        "/psmeid_logger",
        "/psmeid_trigger",
        "/psmeid_live",
    ]
    assert [e.node for e in other.own] == ["/boat/psmeid_trigger"]


def test_a_name_in_two_runs_is_foreign_whoever_asks() -> None:
    """Two runs with the same node names and namespace: an endpoint of that name cannot
    be told apart, and another run shares the topics: foreign for both."""
    nodes = [("psmeid_logger", "/", A), ("psmeid_logger", "/", B)]
    for run, other in ((A, B), (B, A)):
        peers = classify([_ep("psmeid_logger")], nodes, run)
        assert not peers.own and [encl for _, encl in peers.foreign] == [(other,)]
    # a bystander name in two enclaves, neither of them this run's: a bystander
    peers = classify([_ep("probe")], [("probe", "/", "/"), ("probe", "/", B)], A)
    assert [e.node for e in peers.bystanders] == ["/probe"]


def test_hand_started_nodes_are_one_run_in_rcls_enclave() -> None:
    nodes = [("psmeid_logger", "/", DEFAULT_ENCLAVE), ("psmeid_trigger", "/", DEFAULT_ENCLAVE)]
    peers = classify([_ep("psmeid_logger"), _ep("psmeid_trigger")], nodes, DEFAULT_ENCLAVE)
    assert len(peers.own) == 2 and not peers.foreign
    launched = classify([_ep("psmeid_logger")], nodes, A)
    assert [encl for _, encl in launched.foreign] == [(DEFAULT_ENCLAVE,)]


def test_nodes_of_a_run_over_in_this_process_are_no_other_run() -> None:
    """psmeid demo runs one run after another in one process: the graph of the next may
    still hold the last run's nodes for a while. Their enclave was noted as over
    (mark_ended, when the run's context was shut down): they are left out, so that the
    same names in this run are its own, not another run's."""
    old, new, other = "/psmeid/run_00000001", "/psmeid/run_00000002", "/psmeid/run_00000003"
    nodes = [
        ("psmeid_logger", "/", old),
        ("psmeid_logger", "/", new),
        ("psmeid_logger", "/", other),
    ]
    assert live_nodes(nodes, new, ended=[old]) == nodes[1:]
    assert live_nodes(nodes, new, ended=[old, new]) == nodes[1:]  # never this run's own
    reader = Endpoint("psmeid_logger", "/", "/psmeid/plant/sample")
    assert classify([reader], live_nodes(nodes[:2], new, ended=[old]), new).own == (reader,)
    assert classify([reader], nodes[:2], new).foreign  # without it: "another run"


def test_counted_readers() -> None:
    own = (_ep("psmeid_logger"), _ep("psmeid_trigger"))
    tap = (_ep("psmeid_live"),)
    peers = classify([*own, *tap], [(e.node_name, "/", A) for e in (*own, *tap)], A)
    assert counted_readers(peers, matched=3, taps=1) == 2
    assert counted_readers(peers, matched=3, taps=0) == 2  # a tap is never a peer
    assert counted_readers(peers, matched=2, taps=1) == 1  # one not matched yet
    no_tap = classify(own, [(e.node_name, "/", A) for e in own], A)
    assert counted_readers(no_tap, matched=2, taps=1) == 0  # the run's tap not there yet
    assert counted_readers(no_tap, matched=2, taps=0) == 2
    unknown = classify([*own, _ep("_NODE_NAME_UNKNOWN_")], [(e.node_name, "/", A) for e in own], A)
    assert counted_readers(unknown, matched=3, taps=0) == 0  # whose is it? not yet known
    foreign = classify([*own, _ep("psmeid_trigger", "/x")], [("psmeid_trigger", "/x", B)], A)
    assert counted_readers(foreign, matched=3, taps=0) == 0  # own ones not listed: unknown


class _Graph:
    """A graph by run that the test sets (the real one is a live graph, whose discovery
    order cannot be made to race on demand): ``eps`` endpoints and ``nodes`` listed."""

    def __init__(self) -> None:
        self.eps: list[Endpoint] = []
        self.nodes: list[tuple[str, str, str]] = []

    def peers(self) -> Any:
        return classify(self.eps, self.nodes, A)

    def foreign(self) -> str | None:
        return foreign_line(self.peers(), A)


def test_a_surplus_publisher_waits_for_its_nodes_name() -> None:
    """Another run's plant publishing on this run's sample topic is counted before the graph
    names its node: the surplus waits (at most NAME_WAIT_S) and, once named, is said as
    another run; a surplus whose node stays unknown, or is a bystander, is said as a
    surplus publisher; a held one is said by settle() when the run ends first."""
    pubs = {TOPIC: 1}
    own = _ep("psmeid_plant", publisher=True)
    other = _ep("_NODE_NAME_UNKNOWN_", "_NODE_NAMESPACE_UNKNOWN_", publisher=True)

    def watch() -> tuple[RunWatch, _Graph]:
        graph = _Graph()
        graph.eps, graph.nodes = [own, other], [("psmeid_plant", "/", A)]
        return RunWatch(None, pubs, period_s=0.1, graph=graph), graph

    # named another run's within the wait: the line names it
    w, graph = watch()
    assert w.check(lambda t: 2, 0.0) is None and w.holding
    assert w.check(lambda t: 2, 0.2) is None
    graph.eps = [own, _ep("psmeid_plant", "/boat", publisher=True)]
    graph.nodes.append(("psmeid_plant", "/boat", B))
    line = w.check(lambda t: 2, 0.3)
    assert line is not None and line.startswith(FOREIGN_RUN) and B in line and not w.holding
    # never named: after NAME_WAIT_S the surplus itself (counted while held or not)
    w, graph = watch()
    assert w.check(lambda t: 2, 0.0) is None
    assert w.check(lambda t: 1, NAME_WAIT_S / 2) is None  # gone again: still held
    line = w.check(lambda t: 1, NAME_WAIT_S + 0.01)
    assert line == publisher_fault(TOPIC, 2)
    # named a bystander: said at once as a surplus publisher
    w, graph = watch()
    assert w.check(lambda t: 2, 0.0) is None
    graph.eps, graph.nodes = (
        [own, _ep("probe", publisher=True)],
        [*graph.nodes, ("probe", "/", "/")],
    )
    assert w.check(lambda t: 2, 0.1) == publisher_fault(TOPIC, 2)
    # the run ends while it is held: settle() says it, once
    w, graph = watch()
    assert w.check(lambda t: 2, 0.0) is None
    assert w.settle() == publisher_fault(TOPIC, 2) and w.settle() is None
    # nothing unknown: a surplus is said at once, as before
    w, graph = watch()
    graph.eps = [own]
    assert w.check(lambda t: 2, 0.0) == publisher_fault(TOPIC, 2) and not w.holding


def test_enclave_of_args_reads_what_rcl_reads() -> None:
    assert enclave_of_args(None) == "/"
    assert enclave_of_args(["prog", "--enclave", A]) == "/"  # not a ROS argument
    assert enclave_of_args(["prog", "--ros-args", "-p", "a:=1", "--enclave", A]) == A
    assert enclave_of_args(["--ros-args", "-e", A, "--", "--enclave", B]) == A
    assert enclave_of_args(["--ros-args", "--enclave", A, "--enclave", B]) == B


def test_every_plan_has_a_run_enclave_of_its_own(tmp_path: Path) -> None:
    a, b = LaunchPlan(bag=tmp_path / "a"), LaunchPlan(bag=tmp_path / "b")
    assert a.enclave.startswith(RUN_ENCLAVE_PREFIX) and a.enclave != b.enclave
    assert len(new_run_enclave()) == len(RUN_ENCLAVE_PREFIX) + 8
    args = a.node_args("psmeid_plant")
    assert enclave_of_args(args) == a.enclave
    assert LIVE_TAP_ENV not in a.environment()
    a.live = lambda topic, data: None
    assert live_taps(a.environment()) == 1  # a process per node: the tap reads through DDS
    a.in_process = True
    assert live_taps(a.environment()) == 0  # on the bus: no middleware reader


def test_enforced_security_is_refused_before_anything_starts(tmp_path: Path) -> None:
    """A run's enclave is made at its start, so a keystore cannot hold its keys: under
    ROS_SECURITY_STRATEGY=Enforce rcl would not start its nodes. Refused in one line
    (exit 2, no bag); the Permissive strategy and security off are not refused."""
    on = {"ROS_SECURITY_ENABLE": "true"}
    assert enforced_security({}) is None
    assert enforced_security(on) is None  # rcl's default strategy, Permissive
    assert enforced_security({**on, "ROS_SECURITY_STRATEGY": "Permissive"}) is None
    assert enforced_security({"ROS_SECURITY_STRATEGY": "Enforce"}) is None  # security off
    env = {**os.environ, **on, "ROS_SECURITY_STRATEGY": "Enforce"}
    bag = tmp_path / "bag"
    proc = subprocess.run(
        [sys.executable, "-m", "psmeid_ros.cli", "run", "--out", str(bag)],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(
        "psmeid: error: ROS_SECURITY_STRATEGY=Enforce: psmeid run gives each run an enclave"
    ), lines
    assert not bag.exists() and not proc.stdout


def test_the_foreign_line_names_the_other_runs_nodes_and_enclave() -> None:
    nodes = [("psmeid_plant", "/", B), ("psmeid_logger", "/", B), ("psmeid_logger", "/", A)]
    peers = classify([_ep("psmeid_logger"), _ep("psmeid_plant", publisher=True)], nodes, A)
    line = foreign_line(peers, A)
    assert line == (
        "foreign traffic: another run on this ROS domain: /psmeid_logger, /psmeid_plant of "
        f"enclave {B} use(s) this run's topics (this run: enclave {A}); give each run its "
        "own ROS domain (psmeid run --domain-id auto)"
    )
    assert foreign_line(classify([_ep("psmeid_logger")], nodes[2:], A), A) is None


# ------------------------------------------------------------------------ real nodes
@contextlib.contextmanager
def _context(env: dict[str, str], enclave: str | None) -> Iterator[Any]:
    import rclpy
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions

    from psmeid_ros.ros import identity

    ctx = Context()
    args = ["--ros-args", "--enclave", enclave] if enclave else None
    rclpy.init(
        args=args,
        context=ctx,
        domain_id=int(env["ROS_DOMAIN_ID"]),
        signal_handler_options=SignalHandlerOptions.NO,
    )
    identity.bind(ctx, args)
    try:
        yield ctx
    finally:
        rclpy.shutdown(context=ctx)


def test_the_graph_tells_two_runs_of_the_same_names_apart(ros_env: dict[str, str]) -> None:
    """Two contexts of enclaves A and B, each with a node ``psmeid_logger`` reading the
    sample topic, and a probe in rcl's ``/``: each run's RunGraph names the other's
    logger as foreign (with its enclave) and counts the probe as a bystander."""
    from psmeid_msgs.msg import PlantSample

    from psmeid_ros.ros.identity import RunGraph

    with _context(ros_env, A) as ca, _context(ros_env, B) as cb, _context(ros_env, None) as cp:
        made = []
        for ctx, name in ((ca, "psmeid_logger"), (cb, "psmeid_logger"), (cp, "probe")):
            node = __import__("rclpy").create_node(name, context=ctx, enable_rosout=False)
            node.create_subscription(PlantSample, TOPIC, lambda m: None, 10)
            made.append(node)
        graphs = [RunGraph(made[0], [TOPIC]), RunGraph(made[1], [TOPIC])]

        def settled() -> bool:
            return all(
                len(g.node.get_subscriptions_info_by_topic(TOPIC)) == 3
                and len(g.node.get_node_names_and_namespaces_with_enclaves()) >= 3
                for g in graphs
            )

        wait_until(settled, 30, "three readers on the graph")
        for g, other in zip(graphs, (B, A), strict=True):
            line = g.foreign()
            assert line is not None and f"/psmeid_logger of enclave {other} " in line, line
            assert f"(this run: enclave {g.run})" in line
            peers = g.peers()
            assert [e.node for e in peers.bystanders] == ["/probe"]
        for node in made:
            node.destroy_node()


def _run(args: list[str], env: dict[str, str]) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "psmeid_ros.cli", "run", "--params", str(PARAMS), *args],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def test_a_launched_run_and_hand_started_nodes_refuse_each_other(
    ros_env: dict[str, str], start_node: Callable[..., Node], tmp_path: Path
) -> None:
    """A logger started by hand (rcl's enclave ``/``) is on the domain; a launched run
    there refuses in one line naming it, and the hand-started logger fails naming the
    launched run's nodes; the run's bag holds its own messages only, and the logger's bag
    (which may hold some of the run's) is marked a refused run's."""
    hand_bag = tmp_path / "hand"
    logger = start_node(
        "logger", ["--params-file", str(PARAMS), "-p", f"bag_path:={hand_bag}"], ros_env
    )
    wait_until(lambda: "recording" in logger.stderr, 30, "the hand-started logger")
    # 100 ms simulated, paced to about 7 s of wall time whatever the machine's speed: the
    # run's new participants and the logger's discover each other within it (here at once
    # or up to about 3 s late; a run shorter than the discovery would pass, rightly: neither
    # would have matched the other's endpoints)
    run_args = ["--out", str(tmp_path / "run"), "--domain-id", "env", "--set", "t_end=0.1"]
    run_args += ["--mode", "paced", "--real-time-factor", "0.015"]
    proc = _run([*run_args, "--processes"], ros_env)
    try:
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 3, err
    lines = [ln for ln in err.splitlines() if ln.startswith("psmeid: error:")]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert "foreign traffic: another run on this ROS domain: " in lines[0]
    assert "/psmeid_logger of enclave / use(s)" in lines[0], lines[0]
    assert out == ""
    assert logger.wait(timeout=30) == 3
    hand = [ln for ln in logger.stderr.splitlines() if ln.startswith("psmeid_logger: fault:")]
    assert len(hand) == 1 and f"of enclave {RUN_ENCLAVE_PREFIX}" in hand[0], logger.stderr
    assert "(this run: enclave /)" in hand[0]
    # neither records the other's run: the hand-started logger publishes nothing, so the
    # run's bag holds at most the run's own first samples (recorded before its graph named
    # the logger); the logger's bag is marked (below) whatever it took of the run's
    run_bag = tmp_path / "run"
    if (run_bag / "metadata.yaml").is_file() and check_mcap(mcap_file(run_bag)).message_count:
        run = read_run(run_bag)
        assert run.duplicates == 0
        assert run.sample_index.tolist() == list(range(run.n_samples))
    # the hand-started logger closed its bag on the other run: the bag is marked, and
    # the tools say so (the run's own bag too, where its logger was the one to refuse)
    fault = hand[0].removeprefix("psmeid_logger: fault: ").split("; closing the bag")[0]
    _assert_refused_bag(hand_bag, fault, ros_env)
    if lines[0].startswith("psmeid: error: psmeid_logger: fault: "):
        # the launcher's line: the logger's fault, then what the bag holds
        run_fault = lines[0].removeprefix("psmeid: error: psmeid_logger: fault: ")
        _assert_refused_bag(tmp_path / "run", run_fault.split("; closing the bag")[0], ros_env)


def _assert_refused_bag(bag: Path, fault: str, env: dict[str, str]) -> None:
    """``bag`` is a refused run's, marked with ``fault``: read back with the ``mcap``
    library's reader (the last ``psmeid.custom_data`` record) and with yaml
    (``metadata.yaml``), through ``read_run``, and by the real command line: ``bag info``
    (exit 0, one line), ``compare`` and ``trigger-test`` (exit 2, one line naming the bag
    and its mark)."""
    import yaml
    from mcap.reader import make_reader

    from tests.ros.conftest import psmeid

    assert fault.startswith(FOREIGN_RUN), fault
    with mcap_file(bag).open("rb") as f:
        records = [
            dict(m.metadata)
            for m in make_reader(f, validate_crcs=True).iter_metadata()
            if m.name == "psmeid.custom_data"
        ]
    assert records and records[-1].get("psmeid.refused") == fault, (bag, records)
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["custom_data"]["psmeid.refused"] == fault
    # the readers' judgement: the mark, and read_run refusing the bag before decoding it
    assert refusal(check_mcap(mcap_file(bag)).metadata, bag) == fault
    with pytest.raises(ForeignTrafficError, match="refused run's bag") as refused:
        read_run(bag, refused_ok=False)
    assert fault in str(refused.value)
    says = f"bag '{bag}' is a refused run's bag and may hold another run's messages"
    info = psmeid(["bag", "info", str(bag)], env)
    assert info.returncode == 0, info.stdout + info.stderr  # intact: the mark is no damage
    marked = [ln for ln in info.stdout.splitlines() if ln.startswith("refused:")]
    assert len(marked) == 1 and says in marked[0] and fault in marked[0], info.stdout
    for verb in ("compare", "trigger-test"):
        proc = psmeid([verb, str(bag)], env)
        err = [ln for ln in proc.stderr.splitlines() if ln.strip()]
        assert proc.returncode == 2 and proc.stdout == "", (verb, proc.stderr)
        assert len(err) == 1 and err[0].startswith(f"psmeid: error: {says}"), (verb, err)
        assert fault in err[0] and "Traceback" not in proc.stderr


def _params(
    env: dict[str, str], nodes: list[str], name: str, proc: subprocess.Popen[str]
) -> dict[str, Any]:
    """Integer parameter ``name`` of each of ``nodes``, asked over their parameter
    services by one probe while ``proc`` (the run) is still going."""
    from rclpy.parameter_client import AsyncParameterClient

    from tests.ros.conftest import probe_node

    got: dict[str, Any] = {}
    with probe_node(env, "identity_probe") as (probe, executor):
        for node in nodes:
            client = AsyncParameterClient(probe, f"/{node}")
            deadline = time.monotonic() + 60
            while not client.wait_for_services(timeout_sec=0.5):
                assert time.monotonic() < deadline and proc.poll() is None, f"no {node}"
            future = client.get_parameters([name])
            executor.spin_until_future_complete(future, timeout_sec=20.0)
            assert future.result() is not None, f"no answer from {node}"
            got[node] = future.result().values[0].integer_value
    return got


def test_a_foxglove_run_keeps_the_users_wait_for_peers(
    ros_env: dict[str, str], tmp_path: Path
) -> None:
    """A process per node with ``--foxglove``: the live view's tap is one more reader
    through the middleware, counted by the run's identity (PSMEID_LIVE_TAPS), so the
    plant's and the trigger's ``wait_for_peers`` stay the asked 2 (``ros2 param get``
    during the run) and the bag's parameter record is the one of the same run without
    the live view; the run ends 0 with every sample."""
    from tests.foxglove.test_live_view import free_port

    # 10 ms of simulated time at RTF 0.002: 5 s of run for the probe to ask in
    paced = ["--mode", "paced", "--real-time-factor", "0.002", "--processes", "--json"]
    bag = tmp_path / "live"
    proc = _run(
        ["--out", str(bag), "--domain-id", "env", *paced, "--foxglove", f"127.0.0.1:{free_port()}"],
        ros_env,
    )
    try:
        got = _params(ros_env, ["psmeid_plant", "psmeid_trigger"], "wait_for_peers", proc)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    assert got == {"psmeid_plant": 2, "psmeid_trigger": 2}
    report = json.loads(out)
    assert report["samples_recorded"] == 1001
    # the plant waited for the tap too: the live view has the first sample of every
    # window of ``stride`` samples and the last (FINISHED), and the release command
    live = report["foxglove"]
    kept = {k for k in range(1001) if k % live["stride"] == 0} | {1000}
    assert live["sent"]["/psmeid/plant/sample"] == len(kept), live
    assert live["sent"]["/psmeid/trigger/release"] == 1, live
    plain = tmp_path / "plain"
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "psmeid_ros.cli",
            "run",
            "--params",
            str(PARAMS),
            "--out",
            str(plain),
        ],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    assert read_run(bag).params_mapping() == read_run(plain).params_mapping()
