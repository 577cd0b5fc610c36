"""Read a recorded run back: a bag directory or a plain ``.mcap`` (pure: no rclpy).

:func:`read_run` decodes with rosbags' ``AnyReader`` (types from the schemas embedded in
the bag, hashes checked against them) and returns :class:`BagRun`, whose sample arrays
have ``SimResult``'s names and units so that the analysis functions
(``psmeid_ros.analysis.summary.summarize``, ``plots.plot_runs``) take it as they take an
offline run. :func:`verify_crcs` reads every chunk with the ``mcap`` library's reader,
CRCs checked. Both first check the whole file with the scanner,
:func:`psmeid_ros.bag.scan.check_mcap` (record framing, chunk, data-section and summary
CRCs, a footer): a damaged or unclosed file raises ``BagError`` naming the defect and
``psmeid bag repair``, so a flipped bit is never decoded into a plausible wrong number.
A caller that has checked the file already passes its scan to :func:`read_run`, which
then decodes it without scanning it again.

A run's samples come from whichever sample topic the bag holds: ``PlantSample`` per
sample on ``/psmeid/plant/sample`` (batch size 1: lockstep runs and the reference bags), or the
``PlantSampleBatch`` messages on ``/psmeid/plant/samples``; the logger's one-by-one copy of
the batches (``/psmeid/logger/sample``) must then agree with them, sample for sample.

A refused run's bag (its logger closed it on foreign traffic: custom_data
``psmeid.refused``, :func:`psmeid_ros.bag.check.refusal`) may hold another run's messages:
:attr:`BagRun.refused` gives the mark, and ``read_run(..., refused_ok=False)`` (``psmeid
compare``, ``trigger-test``) raises ``ForeignTrafficError`` for it before decoding.

``switch_released`` is as published: the state of the switch when sample k was taken.
The plant applies a release command *after* publishing the sample it answers (before
integrating on), so the first sample flagged is the one after the release instant;
:attr:`BagRun.release_applied_sample` gives that instant's sample.
"""

from __future__ import annotations

import dataclasses
import json
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from psmeid_ros.bag.layout import (
    custom_data,
    find_mcap,
    locate_bag,
)
from psmeid_ros.errors import BagError
from psmeid_ros.interfaces.messages import FLOAT_FIELDS, PlantState, SampleSeries
from psmeid_ros.interfaces.topics import CLOCK, LOGGER_SAMPLE, RELEASE, SAMPLE, SAMPLES, STATUS

if TYPE_CHECKING:
    from psmeid_ros.bag.scan import McapScan

__all__ = ["BagRun", "ReleaseRecord", "StatusSeries", "find_mcap", "read_run", "verify_crcs"]

FloatArray = NDArray[np.float64]

#: PlantSample.plant_state values (psmeid_msgs/PlantSample).
STATE_RUNNING, STATE_FINISHED, STATE_FAULT = (
    PlantState.RUNNING,
    PlantState.FINISHED,
    PlantState.FAULT,
)


@dataclass(frozen=True)
class ReleaseRecord:
    """One recorded ``psmeid_msgs/ReleaseCommand``.

    Attributes:
        stamp_ns: header stamp, ns of sim time (= answers_sample * sample period).
        answers_sample: the plant sample the command answers.
        detection_sample: sample index at which the slam was detected.
        detection_stamp_ns: sim time of detection, ns.
        delay_samples: samples counted from detection to the command.
        delay_s: delay_samples * sample period, s.
        sent_sample: the sample at which the trigger sent it: the recorded sample stamped
            like the command (-1 when none is; bags of triggers that sent it when due:
            answers_sample).
    """

    stamp_ns: int
    answers_sample: int
    detection_sample: int
    detection_stamp_ns: int
    delay_samples: int
    delay_s: float
    sent_sample: int = -1


@dataclass
class StatusSeries:
    """Recorded ``psmeid_msgs/TriggerStatus`` messages, in record order."""

    sample_index: NDArray[np.int64]
    state: NDArray[np.uint8]
    detector_value: FloatArray
    debounce_count: NDArray[np.int64]
    delay_remaining: NDArray[np.int64]
    faults: NDArray[np.int64]
    #: lockstep lookahead of each status (0 in bags recorded before the field existed)
    release_free_until: NDArray[np.uint64]


@dataclass
class BagRun(SampleSeries):
    """The plant samples of one recorded run, sorted by sample index (SI units): the sample
    series of :class:`~psmeid_ros.interfaces.messages.SampleSeries` (``t`` from the header
    stamps; ``switch_released`` as published), and:

    Attributes:
        path: the ``.mcap`` file read.
        stamp_ns: the stamps, integer ns.
        sample_index: k of each sample.
        plant_state: PlantSample.STATE_* of each sample.
        releases: the release commands recorded.
        status: the trigger status messages recorded.
        clock_ns: the ``/clock`` values recorded, ns.
        topic_counts: messages per topic in the bag.
        custom_data: the run's custom_data (``psmeid.params`` ...): from the ``.mcap``'s
            own record, so a plain ``.mcap`` carries it too (see :mod:`~psmeid_ros.bag.layout`).
        duplicates: samples dropped because their index was already seen.
        refused: the logger's fault line when the bag is a refused run's (custom_data
            ``psmeid.refused``: it may hold another run's messages), else None.
    """

    path: Path
    stamp_ns: NDArray[np.int64]
    sample_index: NDArray[np.int64]
    plant_state: NDArray[np.uint8]
    releases: list[ReleaseRecord] = field(default_factory=list)
    status: StatusSeries | None = None
    clock_ns: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    topic_counts: dict[str, int] = field(default_factory=dict)
    custom_data: dict[str, str] = field(default_factory=dict)
    duplicates: int = 0
    refused: str | None = None
    #: the run's parameters given from outside (``--params``) for a bag without its own
    #: record (PlantParams; set by ``psmeid_ros.analysis.compare.resolve_params``)
    params: Any = None

    @property
    def n_samples(self) -> int:
        """Plant samples recorded."""
        return int(self.sample_index.size)

    @property
    def complete(self) -> bool:
        """Indices 0..n-1 without gap, the last one flagged FINISHED."""
        n = self.n_samples
        return (
            n > 0
            and bool(np.array_equal(self.sample_index, np.arange(n)))
            and int(self.plant_state[-1]) == STATE_FINISHED
        )

    @property
    def faulted(self) -> bool:
        """A sample flagged STATE_FAULT was recorded."""
        return bool(np.any(self.plant_state == STATE_FAULT))

    @property
    def release_applied_sample(self) -> int | None:
        """Sample k whose outgoing step first had the switch open (None: never released)."""
        idx = np.nonzero(self.switch_released)[0]
        if idx.size == 0:
            return None
        return int(self.sample_index[idx[0]]) - 1

    def params_mapping(self) -> dict[str, Any] | None:
        """The physics parameters the logger stored in the bag (``psmeid.params``)."""
        text = self.custom_data.get("psmeid.params")
        return None if text is None else dict(json.loads(text))


def verify_crcs(path: str | Path) -> int:
    """Read every message with the ``mcap`` reader, chunk CRCs validated.

    Returns:
        the number of messages read.

    Raises:
        BagError: a CRC mismatch or a damaged file (with the reader's message).
    """
    from mcap.exceptions import McapError
    from mcap.reader import make_reader
    from mcap.stream_reader import CRCValidationError

    from psmeid_ros.bag.scan import check_mcap

    check_mcap(path)  # framing, every CRC (chunks, data section, summary), closed
    mcap_path = find_mcap(path)
    count = 0
    try:
        with mcap_path.open("rb") as f:
            reader = make_reader(f, validate_crcs=True)
            for _ in reader.iter_messages():
                count += 1
    except CRCValidationError as exc:
        raise BagError(f"bag '{mcap_path}' is damaged: {exc}") from None
    except (McapError, ValueError, EOFError, OSError) as exc:
        raise BagError(f"bag '{mcap_path}' cannot be read: {type(exc).__name__}: {exc}") from None
    return count


def _reason(exc: BaseException) -> str:
    """One line saying why a reader gave up (multi-line parser messages joined)."""
    text = " ".join(str(exc).split())
    if "end magic is invalid" in text:
        return (
            "the .mcap ends without its MCAP footer (cut off while recording?); "
            "`psmeid bag repair` rebuilds it from the complete chunks"
        )
    if "Chunk checksum mismatch" in text:
        return "a chunk fails its CRC check (the file is damaged)"
    if len(text) > 240:
        text = text[:237] + "..."
    return f"{type(exc).__name__}: {text}"


def read_run(
    path: str | Path,
    *,
    scan: McapScan | None = None,
    sample_topic: str = SAMPLE.name,
    batch_topic: str = SAMPLES.name,
    release_topic: str = RELEASE.name,
    status_topic: str = STATUS.name,
    clock_topic: str = CLOCK.name,
    refused_ok: bool = True,
) -> BagRun:
    """Decode the plant samples, release commands and trigger status of a recorded run.

    Args:
        path: a bag directory (rosbag2 layout) or a ``.mcap`` file.
        scan: ``check_mcap(path)``'s result when the caller has checked the file already
            (it is not scanned again); None: it is checked here.
        sample_topic, batch_topic, release_topic, status_topic, clock_topic: topic names
            (remapped); a default name the bag lacks is its only topic of that type (a bag
            recorded under ``-r``, whose channels carry the resolved names).
        refused_ok: False: a refused run's bag raises (it may mix two runs).

    Raises:
        BagError: the bag cannot be opened or decoded, or holds no plant sample.
        ForeignTrafficError: ``refused_ok`` is False and the bag is a refused run's.
    """
    from rosbags.highlevel import AnyReader
    from rosbags.highlevel.anyreader import AnyReaderError
    from rosbags.rosbag2.errors import ReaderError
    from rosbags.serde.errors import SerdeError
    from rosbags.typesys.base import TypesysError

    from psmeid_ros.bag.check import refusal, refused_line, structure_problems
    from psmeid_ros.bag.scan import check_mcap

    p = Path(path)
    if not p.exists():
        raise BagError(f"bag '{p}' does not exist")
    # every CRC and the framing first: a damaged file is refused, never decoded
    if scan is None:
        scan = check_mcap(p)
    elif not scan.intact or scan.path != find_mcap(p, strict=False):
        raise ValueError(f"read_run: the scan given is not a check of the intact bag '{p}'")
    problems = structure_problems(p, scan)  # the one judgement (bag info gives the same)
    if problems:
        fix = (
            f"; `psmeid bag repair {p}` writes a new bag with a good one"
            if problems[0].startswith("its metadata.yaml")
            else ""
        )
        line = problems[0] if problems[0].startswith("bag '") else f"bag '{p}': {problems[0]}"
        raise BagError(line + fix)
    where = locate_bag(p)
    refused = refusal(scan.metadata, where.directory)
    if refused is not None and not refused_ok:
        from psmeid_ros.integrity import ForeignTrafficError

        raise ForeignTrafficError(refused_line(p, refused))
    target = p if where.directory is None or where.metadata else where.mcap
    samples: dict[int, tuple[Any, ...]] = {}
    batched: dict[int, tuple[Any, ...]] = {}
    copies: dict[int, tuple[Any, ...]] = {}
    duplicates = 0
    batch_duplicates = 0
    releases: list[ReleaseRecord] = []
    status_rows: list[tuple[int, int, float, int, int, int, int]] = []
    clock: list[int] = []
    counts: dict[str, int] = {}
    expected = {
        sample_topic: "psmeid_msgs/msg/PlantSample",
        batch_topic: "psmeid_msgs/msg/PlantSampleBatch",
        LOGGER_SAMPLE.name: "psmeid_msgs/msg/PlantSample",
        release_topic: "psmeid_msgs/msg/ReleaseCommand",
        status_topic: "psmeid_msgs/msg/TriggerStatus",
        clock_topic: "rosgraph_msgs/msg/Clock",
    }
    try:
        with AnyReader([target]) as reader:
            # recorded under a remap (-r /psmeid/plant/sample:=/hull/sample): a suite topic
            # asked for by its default name is the bag's only topic of that type
            topics = {c.topic for c in reader.connections}
            for default in (SAMPLE, RELEASE, STATUS, CLOCK):
                name = next(
                    k
                    for k, v in expected.items()
                    if v == default.msgtype and k != LOGGER_SAMPLE.name
                )
                if name == default.name and name not in topics:
                    same = {
                        c.topic
                        for c in reader.connections
                        if c.msgtype == default.msgtype and c.topic != LOGGER_SAMPLE.name
                    }
                    if len(same) == 1:
                        del expected[name]
                        expected[same.pop()] = default.msgtype
            sample_topic, release_topic, status_topic, clock_topic = (
                next(k for k, v in expected.items() if v == t.msgtype and k != LOGGER_SAMPLE.name)
                for t in (SAMPLE, RELEASE, STATUS, CLOCK)
            )
            for conn in reader.connections:
                want = expected.get(conn.topic)
                if want is not None and conn.msgtype != want:
                    raise BagError(
                        f"bag '{p}': topic {conn.topic} has type {conn.msgtype}, expected {want}"
                    )
            for conn, _, raw in reader.messages():
                counts[conn.topic] = counts.get(conn.topic, 0) + 1
                if conn.topic not in expected:
                    continue
                msg: Any = reader.deserialize(raw, conn.msgtype)
                if conn.topic == batch_topic:
                    first = int(msg.first_sample_index)
                    stamp0 = int(msg.header.stamp.sec) * 1_000_000_000 + int(
                        msg.header.stamp.nanosec
                    )
                    period = int(msg.sample_period_ns)
                    arrays = [np.asarray(getattr(msg, f), dtype=np.float64) for f in FLOAT_FIELDS]
                    rel = np.asarray(msg.switch_released, dtype=bool)
                    pst = np.frombuffer(bytes(msg.plant_state), dtype=np.uint8)
                    count = int(msg.count)
                    if any(c.size != count for c in arrays) or rel.size != count:
                        raise BagError(
                            f"bag '{p}': a PlantSampleBatch of {count} samples holds arrays "
                            f"of {sorted({c.size for c in arrays})}"
                        )
                    values = np.column_stack(arrays).tolist()
                    for i in range(count):
                        k = first + i
                        if k in batched:
                            batch_duplicates += 1
                            continue
                        batched[k] = (stamp0 + i * period, *values[i], bool(rel[i]), int(pst[i]))
                    continue
                if conn.topic in (sample_topic, LOGGER_SAMPLE.name):
                    k = int(msg.sample_index)
                    target_rows = samples if conn.topic == sample_topic else copies
                    if k in target_rows:
                        if conn.topic == sample_topic:
                            duplicates += 1
                        continue
                    stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(
                        msg.header.stamp.nanosec
                    )
                    target_rows[k] = (
                        stamp,
                        *(float(getattr(msg, f)) for f in FLOAT_FIELDS),
                        bool(msg.switch_released),
                        int(msg.plant_state),
                    )
                elif conn.topic == release_topic:
                    releases.append(
                        ReleaseRecord(
                            stamp_ns=int(msg.header.stamp.sec) * 1_000_000_000
                            + int(msg.header.stamp.nanosec),
                            answers_sample=int(msg.answers_sample),
                            detection_sample=int(msg.detection_sample),
                            detection_stamp_ns=int(msg.detection_stamp.sec) * 1_000_000_000
                            + int(msg.detection_stamp.nanosec),
                            delay_samples=int(msg.delay_samples),
                            delay_s=float(msg.delay),
                        )
                    )
                elif conn.topic == status_topic:
                    status_rows.append(
                        (
                            int(msg.sample_index),
                            int(msg.state),
                            float(msg.detector_value),
                            int(msg.debounce_count),
                            int(msg.delay_remaining),
                            int(msg.faults),
                            int(getattr(msg, "release_free_until", 0)),
                        )
                    )
                else:
                    clock.append(int(msg.clock.sec) * 1_000_000_000 + int(msg.clock.nanosec))
    except BagError:
        raise
    except (
        AnyReaderError,
        ReaderError,
        SerdeError,
        TypesysError,
        OSError,
        ValueError,
        KeyError,
        IndexError,
        struct.error,
        UnicodeDecodeError,
    ) as exc:
        raise BagError(f"bag '{p}' cannot be read: {_reason(exc)}") from None
    if batched:
        if samples:
            raise BagError(f"bag '{p}' holds samples on both {sample_topic} and {batch_topic}")
        for k, row in copies.items():
            if batched.get(k) != row:
                raise BagError(
                    f"bag '{p}': the logger's copy of sample {k} on {LOGGER_SAMPLE.name} "
                    f"differs from the batch on {batch_topic}"
                )
        samples, duplicates = batched, batch_duplicates
    elif not samples and copies:
        samples = copies
    if not samples:
        raise BagError(f"bag '{p}' holds no message on {sample_topic} or {batch_topic}")
    order = sorted(samples)
    rows = [samples[k] for k in order]
    stamp_ns = np.array([r[0] for r in rows], dtype=np.int64)
    back = np.nonzero(np.diff(stamp_ns) <= 0)[0]
    if back.size:
        i = int(back[0])
        raise BagError(
            f"bag '{p}' has out-of-order time stamps: sample {order[i + 1]} is stamped "
            f"{int(stamp_ns[i + 1])} ns, not after sample {order[i]} at {int(stamp_ns[i])} ns"
        )
    floats = np.array([r[1:9] for r in rows], dtype=np.float64)
    status = None
    if status_rows:
        cols = list(zip(*status_rows, strict=True))
        status = StatusSeries(
            sample_index=np.array(cols[0], dtype=np.int64),
            state=np.array(cols[1], dtype=np.uint8),
            detector_value=np.array(cols[2], dtype=np.float64),
            debounce_count=np.array(cols[3], dtype=np.int64),
            delay_remaining=np.array(cols[4], dtype=np.int64),
            faults=np.array(cols[5], dtype=np.int64),
            release_free_until=np.array(cols[6], dtype=np.uint64),
        )
    series = {name: floats[:, i].copy() for i, name in enumerate(FLOAT_FIELDS)}
    by_stamp = dict(zip(stamp_ns.tolist(), order, strict=True))
    releases = [dataclasses.replace(r, sent_sample=by_stamp.get(r.stamp_ns, -1)) for r in releases]
    return BagRun(
        path=where.mcap,
        t=stamp_ns.astype(np.float64) * 1e-9,
        stamp_ns=stamp_ns,
        sample_index=np.array(order, dtype=np.int64),
        switch_released=np.array([r[9] for r in rows], dtype=bool),
        plant_state=np.array([r[10] for r in rows], dtype=np.uint8),
        releases=releases,
        status=status,
        clock_ns=np.array(clock, dtype=np.int64),
        topic_counts=counts,
        custom_data=custom_data(scan.metadata, where.directory)[0],
        duplicates=duplicates,
        refused=refused,
        **series,
    )
