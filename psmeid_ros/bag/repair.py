"""Rebuild a rosbag2 MCAP bag from what is on disk (pure: no rclpy): the rewriter.

:func:`repair_bag` writes a clean bag — the messages of every complete chunk whose CRC is
valid (and the complete records of an unfinished last chunk), in file order and byte for
byte, with a fresh summary, indexes and a ``metadata.yaml`` (version 9) counted from what
was written, like ``ros2 bag reindex`` — and returns a :class:`RepairReport` of what was
recovered per topic and what was dropped. What is readable, and what is damaged, is the
scanner's finding (:func:`psmeid_ros.bag.scan.scan_mcap`); the report's text is rendered
by ``psmeid bag repair`` (:mod:`psmeid_ros.tools.bag`). The damaged input is never
modified.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

import psmeid_ros
from psmeid_ros.bag.layout import (
    CHUNK_SIZE,
    CUSTOM_DATA_RECORD,
    PROFILE,
    custom_data,
    find_mcap,
    mcap_file,
)
from psmeid_ros.bag.scan import McapScan, scan_mcap
from psmeid_ros.bag.writer import prepare_bag_dir
from psmeid_ros.errors import BagError

__all__ = ["RepairReport", "bag_metadata", "default_output", "repair_bag"]


@dataclass
class RepairReport:
    """What :func:`repair_bag` did.

    Attributes:
        source: the ``.mcap`` read.
        output: the bag directory written.
        scan: the scan of the source.
        recovered: messages written per topic.
        start_ns, end_ns: log-time range written.
        custom_data_from: where ``custom_data`` came from (None: nowhere).
    """

    source: Path
    output: Path
    scan: McapScan
    recovered: dict[str, int]
    start_ns: int
    end_ns: int
    custom_data_from: str | None

    @property
    def messages_recovered(self) -> int:
        """Messages written."""
        return sum(self.recovered.values())


def default_output(path: str | Path) -> Path:
    """``<bag>-repaired`` next to the bag directory (or next to a plain ``.mcap``)."""
    p = Path(path)
    stem = p.stem if p.is_file() else p.name
    return p.with_name(f"{stem}-repaired")


def _qos_list(text: str) -> list[Any]:
    if not text:
        return []
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        return []
    return value if isinstance(value, list) else []


def repair_bag(
    path: str | Path, out: str | Path | None = None, *, overwrite: bool = False
) -> RepairReport:
    """Write a clean bag from the intact chunks of ``path`` (see the module docstring).

    Args:
        path: a bag directory or an ``.mcap`` (never modified).
        out: bag directory to create (default ``<bag>-repaired`` next to it).
        overwrite: replace an existing bag at ``out`` (only ever a directory holding
            nothing but a bag's files).

    Raises:
        BagError: unreadable input (not MCAP, not ``ros2``, empty), or ``out`` exists,
            is the input, or cannot be written.
    """
    from mcap.writer import CompressionType, Writer

    src = find_mcap(path, strict=False)
    bag_dir = Path(path) if Path(path).is_dir() else None
    target = Path(out) if out is not None else default_output(path)
    # os.path.realpath: a symlink loop stays a path (Path.resolve raises RuntimeError), and
    # the scan below refuses it in one line (ELOOP when it is opened)
    real = [Path(os.path.realpath(p)) for p in (target, src, src.parent)]
    if real[0] in real[1:] or (bag_dir is not None and real[0] == Path(os.path.realpath(bag_dir))):
        raise BagError(f"--out '{target}' is the bag being repaired: choose another directory")
    scan = scan_mcap(src)  # first pass: definitions, counts, damage (raises on unusable input)
    if scan.message_count == 0:
        raise BagError(
            f"bag file '{src}' holds no message that can be recovered ("
            + ("; ".join(scan.problems[:2]) or "it holds none")
            + "): nothing written"
        )
    custom, custom_from = custom_data(scan.metadata, bag_dir)
    prepare_bag_dir(target, overwrite=overwrite)
    mcap_out = mcap_file(target)
    recovered: dict[int, int] = {}
    span: list[int] = []  # [first, last] log time written
    try:
        with mcap_out.open("xb") as f:
            w = Writer(
                f,
                chunk_size=CHUNK_SIZE,
                compression=CompressionType.NONE,
                enable_crcs=True,
                enable_data_crcs=True,
            )
            w.start(
                profile=PROFILE,
                library=f"psmeid_ros {psmeid_ros.__version__} (mcap; repaired from: "
                f"{scan.library})",
            )
            if custom:
                w.add_metadata(CUSTOM_DATA_RECORD, custom)
            schema_ids = {
                sid: w.register_schema(s.name, s.encoding, s.data)
                for sid, s in scan.schemas.items()
            }
            channel_ids = {
                cid: w.register_channel(
                    ch.topic,
                    ch.message_encoding,
                    schema_ids.get(ch.schema_id, 0),
                    dict(ch.metadata),
                )
                for cid, ch in scan.channels.items()
            }

            def write(msg: Any) -> None:
                cid = int(msg.channel_id)
                new = channel_ids.get(cid)
                if new is None:
                    return
                w.add_message(new, msg.log_time, msg.data, msg.publish_time, msg.sequence)
                recovered[cid] = recovered.get(cid, 0) + 1
                t = int(msg.log_time)
                if span:
                    span[0], span[1] = min(span[0], t), max(span[1], t)
                else:
                    span[:] = [t, t]

            second = scan_mcap(src, on_message=write)
            if second.counts != scan.counts:  # the file changed under us
                raise BagError(f"bag file '{src}' changed while it was being repaired")
            start, end = span if span else (0, 0)
            per_topic: dict[str, int] = {}
            for cid, ch in scan.channels.items():
                per_topic[ch.topic] = per_topic.get(ch.topic, 0) + recovered.get(cid, 0)
            info = bag_metadata(mcap_out.name, scan, recovered, start, end, custom)
            w.add_metadata(
                "rosbag2",
                {
                    "serialized_metadata": yaml.safe_dump(
                        info, default_flow_style=False, sort_keys=False
                    )
                },
            )
            w.finish()  # type: ignore[no-untyped-call]
        meta = target / "metadata.yaml"
        tmp = meta.with_suffix(".yaml.tmp")
        tmp.write_text(
            yaml.safe_dump(
                {"rosbag2_bagfile_information": info}, default_flow_style=False, sort_keys=False
            ),
            encoding="utf-8",
        )
        tmp.replace(meta)
    except OSError as exc:
        raise BagError(f"cannot write the repaired bag '{target}': {exc.strerror}") from None
    return RepairReport(src, target, scan, per_topic, start, end, custom_from)


def bag_metadata(
    name: str,
    scan: McapScan,
    recovered: Mapping[int, int],
    start: int,
    end: int,
    custom: Mapping[str, str],
) -> dict[str, Any]:
    """rosbag2 ``metadata.yaml`` (version 9) of the repaired file, counted from it."""
    count = sum(recovered.values())
    duration = end - start if count else 0
    topics = []
    for cid, ch in scan.channels.items():
        schema = scan.schemas.get(ch.schema_id)
        topics.append(
            {
                "topic_metadata": {
                    "name": ch.topic,
                    "type": "" if schema is None else schema.name,
                    "serialization_format": ch.message_encoding,
                    "offered_qos_profiles": _qos_list(ch.metadata.get("offered_qos_profiles", "")),
                    "type_description_hash": ch.metadata.get("topic_type_hash", ""),
                },
                "message_count": int(recovered.get(cid, 0)),
            }
        )
    ros_distro = "kilted"
    serialized = (scan.metadata.get("rosbag2") or {}).get("serialized_metadata")
    if serialized:
        with contextlib.suppress(yaml.YAMLError, AttributeError):
            ros_distro = str(yaml.safe_load(serialized).get("ros_distro") or ros_distro)
    return {
        "version": 9,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": duration},
        "starting_time": {"nanoseconds_since_epoch": start if count else 0},
        "message_count": count,
        "topics_with_message_count": topics,
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [name],
        "files": [
            {
                "path": name,
                "starting_time": {"nanoseconds_since_epoch": start if count else 0},
                "duration": {"nanoseconds": duration},
                "message_count": count,
            }
        ],
        "custom_data": dict(custom) or None,
        "ros_distro": ros_distro,
    }
