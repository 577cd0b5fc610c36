"""A run's identity in the ROS graph: which endpoints of the suite's topics are this run's.

Two runs on one ROS domain have nodes of the same names on the same topics; the graph
tells them apart by their **enclave**. The launcher gives every run one of its own,
``/psmeid/run_<8 hex digits>`` (:func:`new_run_enclave`), as rcl's process-wide ROS
argument ``--ros-args --enclave``: each node process, the one-process run's context and
the live view's tap get it. rmw advertises a participant's enclave with its discovery
data, and ``Node.get_node_names_and_namespaces_with_enclaves()`` lists every node with its
enclave; the suite runs without SROS2 security (nothing is encrypted or signed), so the
enclave is a label here. Node names, namespaces, topics, ``-r`` rules, parameter-file
sections and ``ros2 param`` targets are the same with it as without it. Nodes started by
hand have the enclave rcl gives without ``--enclave``, ``/`` (or the one they are given):
they are one run with each other, and another run to a launched one.

An endpoint on a suite topic (a ``TopicEndpointInfo``: node name and namespace) is, by
its node's enclave(s) on the graph (:func:`classify`):

- **own**: its node is in this run's enclave (and in no other);
- **tap**: own, and the live view's tap ``psmeid_live`` (not a peer: the launcher says
  how many taps the run has, :data:`LIVE_TAP_ENV`, and the plant and the trigger wait for
  them besides their ``wait_for_peers``, so that the parameters stay what was asked);
- **foreign**: a suite node (plant, trigger, logger, live tap) of another enclave, or a
  node whose name and namespace are in this run and in another (the graph cannot tell
  whose endpoint it is): another run on this domain, which shares the topics. The nodes
  refuse to start on it and fail a run it appears in, naming it (:func:`foreign_line`);
- **bystander**: another node (``ros2 topic echo``, a recorder, a test's probe): a reader
  counts toward ``wait_for_peers`` as before; a publisher is counted by
  :class:`~psmeid_ros.integrity.PublisherWatch`;
- **unknown**: the graph does not name its node yet (the node's discovery data are on
  their way): not counted until it does.

The classification is pure; :class:`RunGraph` asks a node's graph for it.
"""

from __future__ import annotations

import os
import secrets
import weakref
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from psmeid_ros.integrity import PublisherWatch
from psmeid_ros.params.table import LOGGER_NODE, PLANT_NODE, TRIGGER_NODE

__all__ = [
    "DEFAULT_ENCLAVE",
    "LIVE_TAP_ENV",
    "NAME_WAIT_S",
    "SUITE_NODES",
    "Endpoint",
    "Peers",
    "RunGraph",
    "RunWatch",
    "bind",
    "classify",
    "counted_readers",
    "enclave_args",
    "enclave_of_args",
    "enforced_security",
    "foreign_line",
    "found_another_run",
    "live_nodes",
    "live_taps",
    "mark_ended",
    "new_run_enclave",
    "run_of",
]

#: The live view's tap node (:mod:`psmeid_ros.ros.live_tap`; not imported: no rclpy here).
LIVE_NODE = "psmeid_live"
#: The suite's node names: a node of one of these names in another enclave is another run.
SUITE_NODES = frozenset({PLANT_NODE, TRIGGER_NODE, LOGGER_NODE, LIVE_NODE})
#: rcl's enclave without ``--enclave`` (nodes started by hand).
DEFAULT_ENCLAVE = "/"
#: A launched run's enclave: this prefix and 8 hex digits.
RUN_ENCLAVE_PREFIX = "/psmeid/run_"
#: How rmw names an endpoint's node before that node's discovery data have arrived.
UNKNOWN_NODE_NAME = "_NODE_NAME_UNKNOWN_"
#: Environment variable the launcher sets for its nodes: how many live-view taps of the
#: run read through the middleware (absent: none).
LIVE_TAP_ENV = "PSMEID_LIVE_TAPS"
#: The hint of a foreign-run line.
RUN_HINT = "give each run its own ROS domain (psmeid run --domain-id auto)"
#: How every line naming another run begins.
FOREIGN_RUN = "foreign traffic: another run on this ROS domain: "
#: A node that found another run stays on the graph this long before it goes, s (wall):
#: discovery is mutual (two participants learn of each other within milliseconds on one
#: host), so the other run's nodes see this one too and refuse as well, rather than find
#: the domain empty once this run has gone.
REFUSAL_LINGER_S = 1.0


def new_run_enclave() -> str:
    """A fresh run enclave, ``/psmeid/run_<8 hex digits>``."""
    return RUN_ENCLAVE_PREFIX + secrets.token_hex(4)


def enforced_security(environ: Mapping[str, str] | None = None) -> str | None:
    """Why a launched run cannot start under enforced SROS2 security, or None.

    With ``ROS_SECURITY_ENABLE=true`` and ``ROS_SECURITY_STRATEGY=Enforce`` rcl starts a
    process only with the keys of its enclave; a run's enclave is made when the run starts
    (:func:`new_run_enclave`), so no keystore can hold keys for it. (Permissive, rcl's
    default strategy, starts a process whose enclave has no keys, without security.)
    """
    env = os.environ if environ is None else environ
    enabled = env.get("ROS_SECURITY_ENABLE", "").strip().lower() == "true"
    if not enabled or env.get("ROS_SECURITY_STRATEGY", "").strip() != "Enforce":
        return None
    return (
        "ROS_SECURITY_STRATEGY=Enforce: psmeid run gives each run an enclave of its own "
        f"({RUN_ENCLAVE_PREFIX}<8 hex digits>, made at start), which no keystore holds keys "
        "for; start the nodes by hand with enclaves of your keystore (python -m "
        "psmeid_ros.ros.plant_node --ros-args --enclave ...), or run without enforced security"
    )


def enclave_args(enclave: str) -> list[str]:
    """The ROS arguments (inside ``--ros-args``) that put a process in ``enclave``."""
    return ["--enclave", enclave]


def enclave_of_args(args: Sequence[str] | None) -> str:
    """The enclave rcl takes from a process's arguments: the last ``--enclave`` /
    ``-e`` value inside a ``--ros-args`` section (up to ``--``), else ``/``."""
    enclave = DEFAULT_ENCLAVE
    inside = False
    items = list(args or ())
    for i, arg in enumerate(items):
        if arg == "--ros-args":
            inside = True
        elif arg == "--":
            inside = False
        elif inside and arg in ("--enclave", "-e") and i + 1 < len(items):
            enclave = items[i + 1]
    return enclave


def live_taps(environ: Mapping[str, str] | None = None) -> int:
    """How many live-view taps of this run read through the middleware
    (:data:`LIVE_TAP_ENV`; 0 without it or for a value that is not a count)."""
    text = (os.environ if environ is None else environ).get(LIVE_TAP_ENV, "").strip()
    return int(text) if text.isdigit() else 0


_RUNS: weakref.WeakKeyDictionary[Any, str] = weakref.WeakKeyDictionary()


def bind(context: Any, args: Sequence[str] | None) -> None:
    """Note the enclave of a context initialised with ``args`` (what rcl took)."""
    _RUNS[context] = enclave_of_args(args)


def run_of(context: Any) -> str:
    """The enclave of a context (``/`` for one :func:`bind` never saw)."""
    return _RUNS.get(context, DEFAULT_ENCLAVE)


#: run enclaves whose run in this process is over (:func:`mark_ended`)
_ENDED: set[str] = set()


def mark_ended(context: Any) -> None:
    """Note that the run of ``context`` (its nodes destroyed, the context shut down) is
    over. A later run in the same process (``psmeid demo``: runs one after another) may
    still find that run's nodes in its graph for a while (the discovery data of a
    participant of this process that is gone); they are no run at all, not another run
    (:func:`live_nodes`). Only launched runs' enclaves are noted, never rcl's ``/``."""
    enclave = _RUNS.get(context)
    if enclave is not None and enclave.startswith(RUN_ENCLAVE_PREFIX):
        _ENDED.add(enclave)


def live_nodes(
    nodes: Iterable[tuple[str, str, str]], run: str, ended: Iterable[str] | None = None
) -> list[tuple[str, str, str]]:
    """The graph's ``nodes`` (name, namespace, enclave) without those of runs of this
    process that are over (``ended``, default: those :func:`mark_ended` noted; this
    run's own ``run`` is always kept)."""
    gone = set(_ENDED if ended is None else ended) - {run}
    return [n for n in nodes if n[2] not in gone]


@dataclass(frozen=True)
class Endpoint:
    """A publisher or subscription of a topic, as the graph shows it."""

    node_name: str
    node_namespace: str
    topic: str
    publisher: bool = False

    @property
    def node(self) -> str:
        """The node's fully qualified name."""
        return f"{self.node_namespace.rstrip('/')}/{self.node_name}"


@dataclass(frozen=True)
class Peers:
    """Endpoints sorted by run (see the module docstring)."""

    own: tuple[Endpoint, ...] = ()
    taps: tuple[Endpoint, ...] = ()
    bystanders: tuple[Endpoint, ...] = ()
    #: each with the other enclave(s) its node is in
    foreign: tuple[tuple[Endpoint, tuple[str, ...]], ...] = ()
    unknown: tuple[Endpoint, ...] = ()


def classify(
    endpoints: Iterable[Endpoint], nodes: Iterable[tuple[str, str, str]], run: str
) -> Peers:
    """Sort ``endpoints`` by run, given the graph's ``nodes`` (name, namespace, enclave)
    and this run's enclave ``run``."""
    enclaves: dict[tuple[str, str], set[str]] = {}
    for name, ns, enclave in nodes:
        enclaves.setdefault((name, ns or "/"), set()).add(enclave)
    own: list[Endpoint] = []
    taps: list[Endpoint] = []
    bystanders: list[Endpoint] = []
    foreign: list[tuple[Endpoint, tuple[str, ...]]] = []
    unknown: list[Endpoint] = []
    for ep in endpoints:
        found = enclaves.get((ep.node_name, ep.node_namespace or "/"))
        if ep.node_name == UNKNOWN_NODE_NAME or not found:
            unknown.append(ep)
            continue
        others = tuple(sorted(found - {run}))
        if others and (run in found or ep.node_name in SUITE_NODES):
            foreign.append((ep, others))
        elif run in found:
            (taps if ep.node_name == LIVE_NODE else own).append(ep)
        else:
            bystanders.append(ep)
    return Peers(tuple(own), tuple(taps), tuple(bystanders), tuple(foreign), tuple(unknown))


def counted_readers(peers: Peers, matched: int, taps: int) -> int:
    """The readers of a topic a publisher counts toward ``wait_for_peers``: the run's own
    (its live-view taps apart) and bystanders, at most as many as are matched beyond the
    taps; none while an endpoint's node is unknown or fewer than ``taps`` taps of the run
    are there (``matched``: the publisher's matched subscriptions)."""
    if peers.unknown or len(peers.taps) < taps:
        return 0
    return max(0, min(len(peers.own) + len(peers.bystanders), matched - len(peers.taps)))


def foreign_line(peers: Peers, run: str) -> str | None:
    """The one line naming another run's nodes on the suite's topics (None: none)."""
    if not peers.foreign:
        return None
    nodes = sorted({ep.node for ep, _ in peers.foreign})
    others = sorted({e for _, encl in peers.foreign for e in encl})
    return (
        f"{FOREIGN_RUN}{', '.join(nodes)} of enclave "
        f"{', '.join(others)} use(s) this run's topics (this run: enclave {run}); {RUN_HINT}"
    )


def found_another_run(fault: str | None) -> bool:
    """Whether a node's fault is another run on its topics (:func:`foreign_line`)."""
    return fault is not None and FOREIGN_RUN in fault


class RunGraph:
    """A node's view of the graph by run.

    The endpoints of :attr:`topics` are sorted again (:func:`classify`: a few ms of graph
    queries) only when their numbers have changed since the last time or an endpoint's
    node was not known then; otherwise the last sorting stands (counting the endpoints
    takes tens of microseconds).

    Args:
        node: the rclpy node asking (its context's enclave is this run's, :func:`run_of`).
        topics: the topics whose endpoints it sorts (and checks for another run).
    """

    def __init__(self, node: Any, topics: Iterable[str]) -> None:
        self.node = node
        self.run = run_of(node.context)
        self.taps = live_taps()
        self.topics = tuple(dict.fromkeys(topics))
        self._counts: tuple[int, ...] | None = None
        self._peers = Peers()

    def _endpoints(self, topic: str) -> list[Endpoint]:
        infos = [(i, False) for i in self.node.get_subscriptions_info_by_topic(topic)]
        infos += [(i, True) for i in self.node.get_publishers_info_by_topic(topic)]
        return [Endpoint(i.node_name, i.node_namespace, topic, pub) for i, pub in infos]

    def peers(self) -> Peers:
        """The endpoints of :attr:`topics` sorted by run, on the graph as it is now."""
        node = self.node
        counts = tuple(
            n
            for topic in self.topics
            for n in (node.count_publishers(topic), node.count_subscribers(topic))
        )
        if counts != self._counts or self._peers.unknown:
            eps = [ep for topic in self.topics for ep in self._endpoints(topic)]
            nodes = live_nodes(node.get_node_names_and_namespaces_with_enclaves(), self.run)
            self._peers, self._counts = classify(eps, nodes, self.run), counts
        return self._peers

    def readers(self, topic: str, matched: int) -> int:
        """Subscriptions of ``topic`` (one of :attr:`topics`) counted toward
        ``wait_for_peers`` (:func:`counted_readers`)."""
        return counted_readers(_of(self.peers(), topic), matched, self.taps)

    def foreign(self) -> str | None:
        """The line naming another run on :attr:`topics` (None: none)."""
        return foreign_line(self.peers(), self.run)

    def seen(self, topic: str) -> str:
        """The subscriptions of ``topic``, their nodes named, another run's marked."""
        peers = _of(self.peers(), topic)
        names = [ep.node for ep in (*peers.own, *peers.taps, *peers.bystanders)]
        names += [f"{ep.node} (enclave {', '.join(e)})" for ep, e in peers.foreign]
        names += ["a node not known yet" for _ in peers.unknown]
        return ", ".join(sorted(names)) or "none"


def _of(peers: Peers, topic: str) -> Peers:
    """The subscriptions of ``topic`` among ``peers``."""

    def keep(ep: Endpoint) -> bool:
        return ep.topic == topic and not ep.publisher

    return Peers(
        tuple(filter(keep, peers.own)),
        tuple(filter(keep, peers.taps)),
        tuple(filter(keep, peers.bystanders)),
        tuple(f for f in peers.foreign if keep(f[0])),
        tuple(filter(keep, peers.unknown)),
    )


#: How long a surplus publisher waits for the graph to name its node, s (wall): the graph
#: counts a new participant's endpoints before its nodes' names and enclaves arrive (rmw's
#: discovery data, within milliseconds on one host, up to about a second under load), and
#: until then another run's plant looks like any second publisher. Named another run's
#: within this time, the line says so; otherwise the surplus is reported as it is.
NAME_WAIT_S = 1.0


class RunWatch:
    """:class:`~psmeid_ros.integrity.PublisherWatch` with the run check first: another
    run's nodes on the watched topics, then more publishers than the run has.

    A surplus publisher seen while an endpoint's node is not known yet is held up to
    :data:`NAME_WAIT_S` (never dropped: it is reported then, or by :meth:`settle`), so
    that another run's is named as another run rather than counted.

    Args:
        node: the rclpy node asking.
        expected: topic (as the node resolved it) -> publishers the run has on it.
        period_s: shortest time between two graph queries, s (wall).
        graph: the graph by run (default: a :class:`RunGraph` of ``node``).
    """

    def __init__(
        self,
        node: Any,
        expected: Mapping[str, int],
        period_s: float = 0.1,
        graph: RunGraph | None = None,
    ) -> None:
        self.graph = RunGraph(node, expected) if graph is None else graph
        self.publishers = PublisherWatch(expected, period_s)
        self._next = 0.0
        self._held: tuple[str, float] | None = None  # a surplus fault and when it was seen

    @property
    def holding(self) -> bool:
        """Whether a surplus publisher's fault waits for its node's name."""
        return self._held is not None

    def check(self, count: Callable[[str], int], now: float) -> str | None:
        """A fault line (None: fine, or not checked yet); ``now`` in s."""
        if now >= self._next:
            self._next = now + self.publishers.period_s
            fault = self.graph.foreign()
            if fault is not None:
                self._held = None
                return fault
        fault = self.publishers.check(count, now)
        if fault is not None and self._held is None and self.graph.peers().unknown:
            self._held = (fault, now)  # perhaps another run's node, not named yet
        if self._held is None:
            return fault
        if now - self._held[1] < NAME_WAIT_S and self.graph.peers().unknown:
            return None
        return self.settle()

    def settle(self) -> str | None:
        """The held surplus fault now (another run's line if the graph names one by now),
        or None when nothing is held: for a node whose run is ending."""
        if self._held is None:
            return None
        held, self._held = self._held[0], None
        return self.graph.foreign() or held
