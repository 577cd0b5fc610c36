"""One judgement of a bag: what every reader refuses, what ``bag info`` reports (pure).

:func:`bag_problems` lists everything wrong with a bag, in one line each: the scanner's
defects of the ``.mcap`` (:func:`~psmeid_ros.bag.scan.scan_mcap`: framing, chunk,
data-section and summary CRCs, a footer) and what makes its structure unreadable for the
suite's readers (:func:`structure_problems`): a ``metadata.yaml`` that is not rosbag2
metadata, names a missing file, a storage other than ``mcap``, a split bag, a rosbag2
version the reader does not know, a topic without a ROS 2 schema or not CDR-encoded, and
a suite topic recorded with another message type. ``read_run``, ``replay`` and
``bag info`` (text and ``--json``) all take their verdict from here, so no bag one of them
refuses is called intact by another.

:func:`run_parameters_record` gives the run's parameter record from inside the ``.mcap``
(the one source of a bag's facts) and says when the ``metadata.yaml`` disagrees with it.

:func:`refusal` says whether the bag is a refused run's (custom_data
:data:`REFUSED_KEY`, the logger's fault line): its logger closed it on foreign traffic (another
run, or a publisher the run does not have, on its topics), so it may hold messages of
that other run. The bag is intact; ``compare`` and ``trigger-test`` refuse it
(:func:`refused_line`), ``bag info`` and ``replay`` say so.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from psmeid_ros.bag.layout import (
    CUSTOM_DATA_RECORD,
    ROS2_SCHEMA_ENCODINGS,
    custom_data,
    locate_bag,
    metadata_problem,
    read_metadata,
)
from psmeid_ros.errors import BagError
from psmeid_ros.interfaces.topics import CLOCK, LOGGER_SAMPLE, RELEASE, SAMPLE, SAMPLES, STATUS

if TYPE_CHECKING:
    from psmeid_ros.bag.scan import McapScan

__all__ = [
    "MAX_ROSBAG2_VERSION",
    "PARAMS_KEY",
    "REFUSED_KEY",
    "SUITE_TOPIC_TYPES",
    "bag_problems",
    "holds_no_sample",
    "refusal",
    "refused_line",
    "run_parameters_record",
    "structure_problems",
]

#: Newest ``metadata.yaml`` version the reader (rosbags' ``Reader``) knows.
MAX_ROSBAG2_VERSION = 9
#: The custom_data key of the run's physics parameters (JSON).
PARAMS_KEY = "psmeid.params"
#: The custom_data key marking a refused run's bag: the logger's fault line.
REFUSED_KEY = "psmeid.refused"
#: The suite's topics and their message types (ROS 2 names).
SUITE_TOPIC_TYPES: dict[str, str] = {
    SAMPLE.name: "psmeid_msgs/msg/PlantSample",
    SAMPLES.name: "psmeid_msgs/msg/PlantSampleBatch",
    LOGGER_SAMPLE.name: "psmeid_msgs/msg/PlantSample",
    RELEASE.name: "psmeid_msgs/msg/ReleaseCommand",
    STATUS.name: "psmeid_msgs/msg/TriggerStatus",
    CLOCK.name: "rosgraph_msgs/msg/Clock",
}


def _ros_type(schema_name: str) -> str:
    """``pkg/msg/Name`` of a schema name (``pkg/Name`` spelled without ``msg``)."""
    parts = schema_name.split("/")
    return f"{parts[0]}/msg/{parts[1]}" if len(parts) == 2 else schema_name


def _schema_problem(schema: Any) -> str | None:
    """Why rosbags cannot parse a ROS 2 schema's definition (None: it can)."""
    from rosbags.typesys import get_types_from_idl, get_types_from_msg
    from rosbags.typesys.base import TypesysError

    try:
        text = bytes(schema.data).decode()
        if schema.encoding == "ros2idl":
            get_types_from_idl(text)
        else:
            get_types_from_msg(text.split("\n" + "=" * 80 + "\n")[0], str(schema.name))
    except (TypesysError, UnicodeDecodeError, ValueError) as exc:
        return f"cannot be parsed ({type(exc).__name__})"
    return None


def structure_problems(path: str | Path, scan: McapScan) -> list[str]:
    """What keeps the suite's readers from reading a bag whose ``.mcap`` is ``scan``
    (empty: nothing). One line each, without the scanner's own defects."""
    p = Path(path)
    out: list[str] = []
    if p.is_dir():
        problem = metadata_problem(p)
        if problem is not None:
            out.append(f"its metadata.yaml {problem}")
        else:
            try:
                locate_bag(p, strict=True)
            except BagError as exc:
                out.append(str(exc))
            info = read_metadata(p, strict=False) or {}
            version = info.get("version")
            if isinstance(version, int) and not 1 <= version <= MAX_ROSBAG2_VERSION:
                out.append(
                    f"its metadata.yaml has version {version} (the reader knows 1 to "
                    f"{MAX_ROSBAG2_VERSION})"
                )
    for ch in scan.channels.values():
        schema = scan.schemas.get(ch.schema_id)
        if schema is None or schema.encoding not in ROS2_SCHEMA_ENCODINGS:
            kind = "no schema" if schema is None else f"a '{schema.encoding}' schema"
            out.append(f"topic {ch.topic} has {kind}, not a ROS 2 message type")
            continue
        if ch.message_encoding != "cdr":
            out.append(f"topic {ch.topic} is encoded '{ch.message_encoding}', not cdr")
        parsed = _schema_problem(schema)
        if parsed is not None:
            out.append(f"topic {ch.topic}: its schema {schema.name} {parsed}")
            continue
        want = SUITE_TOPIC_TYPES.get(ch.topic)
        if want is not None and _ros_type(str(schema.name)) != want:
            out.append(f"topic {ch.topic} has type {schema.name}, expected {want}")
    return out


def bag_problems(path: str | Path, scan: McapScan | None = None) -> tuple[McapScan, list[str]]:
    """The bag's scan and everything wrong with it (empty list: intact and readable).

    Raises:
        BagError: no such bag, not MCAP, not a ROS 2 bag (what the scanner refuses).
    """
    from psmeid_ros.bag.scan import scan_mcap

    if scan is None:
        scan = scan_mcap(path)
    unclosed = [] if scan.closed or scan.problems else ["it is not closed"]
    return scan, [*scan.problems, *unclosed, *structure_problems(path, scan)]


def holds_no_sample(path: str | Path) -> str | None:
    """For a bag that is intact and readable: what it holds, said as "holds ... and no plant
    sample" (None: it is damaged or unreadable, or it holds plant samples)."""
    try:
        scan, problems = bag_problems(path)
    except BagError:
        return None
    counts = scan.topic_counts()
    if problems or counts.get(SAMPLE.name) or counts.get(SAMPLES.name):
        return None
    if counts.get(LOGGER_SAMPLE.name):
        return None
    held = ", ".join(f"{t} {n}" for t, n in sorted(counts.items()) if n)
    return (
        f"holds {scan.message_count} message(s){f' ({held})' if held else ''} and no plant sample"
    )


def run_parameters_record(
    scan: McapScan, directory: Path | None
) -> tuple[dict[str, Any] | None, str | None]:
    """The run's physics parameters (``psmeid.params``) from inside the ``.mcap``, and one
    line when the bag directory's ``metadata.yaml`` carries other ones (None: they agree,
    or there is no such file).

    The ``.mcap``'s own :data:`~psmeid_ros.bag.layout.CUSTOM_DATA_RECORD` record is the
    source (it is inside the CRC-checked file); a bag written by another writer carries
    its custom_data in ``metadata.yaml`` or the rosbag2 record only, taken from there.
    """
    import json

    data, source = custom_data(scan.metadata, directory)
    text = data.get(PARAMS_KEY)
    try:
        params = None if text is None else dict(json.loads(text))
    except (ValueError, TypeError):
        raise BagError(
            f"bag '{scan.path}': its {PARAMS_KEY} record is not a JSON mapping"
        ) from None
    note = None
    if directory is not None and scan.metadata.get(CUSTOM_DATA_RECORD):
        info = read_metadata(directory, strict=False) or {}
        said = info.get("custom_data")
        other = said.get(PARAMS_KEY) if isinstance(said, dict) else None
        if other is not None:
            try:
                theirs: Any = json.loads(str(other))
            except ValueError:
                theirs = other
            if theirs != params:
                diff = (
                    sorted(
                        k
                        for k in set(params or {}) | set(theirs)
                        if (params or {}).get(k) != theirs.get(k)
                    )
                    if isinstance(theirs, dict)
                    else []
                )
                keys = f" ({', '.join(diff[:5])}{', ...' if len(diff) > 5 else ''})" if diff else ""
                note = (
                    f"bag '{directory}': its metadata.yaml gives other run parameters{keys} than "
                    f"the .mcap's own record; the .mcap's are used ({source})"
                )
    return params, note


def refusal(metadata: Mapping[str, Mapping[str, str]], directory: Path | None) -> str | None:
    """The fault line a refused run's bag is marked with (None: not marked).

    Either place counts: the ``.mcap``'s custom_data record (the last one, written at
    close) or the bag directory's ``metadata.yaml``.

    Args:
        metadata: the ``.mcap``'s metadata records by name (``McapScan.metadata``).
        directory: the bag directory (None: a plain ``.mcap``).
    """
    mark = custom_data(metadata, directory)[0].get(REFUSED_KEY)
    if mark is None and directory is not None:
        said = (read_metadata(directory, strict=False) or {}).get("custom_data")
        if isinstance(said, dict) and said.get(REFUSED_KEY) is not None:
            mark = str(said[REFUSED_KEY])
    return mark


def refused_line(path: str | Path, mark: str) -> str:
    """One line: the bag at ``path`` is a refused run's, marked ``mark``."""
    return (
        f"bag '{path}' is a refused run's bag and may hold another run's messages "
        f"(its logger: {mark})"
    )
