"""Where a bag's parts are: its ``.mcap``, its ``metadata.yaml``, its run parameters (pure).

One place for what the writer, the reader, the replay and the repair all need:

* the file layout the suite writes: :func:`mcap_file` (``<bag>/<bag>_0.mcap``),
  :data:`PROFILE`, :data:`ROS2_SCHEMA_ENCODINGS`, :data:`CHUNK_SIZE`, and
  :data:`UNFINISHED_LENGTH`, the length a chunk keeps until its writer closes it;
* :func:`read_metadata` reads ``rosbag2_bagfile_information`` from a bag directory and
  :func:`metadata_problem` says what is wrong with one;
* :func:`locate_bag` finds the ``.mcap`` of a bag directory (from its metadata, else the only
  one) or takes a plain ``.mcap``;
* :func:`custom_data` gives the run's ``custom_data`` (``psmeid.params`` ...). The writer
  stores it twice, in ``metadata.yaml`` and in an MCAP metadata record right after the
  header, so a plain ``.mcap`` given alone describes its run as its directory does. An
  entry added while recording (``psmeid.refused``: the run was refused) is written in a
  second such record at close; the last record of the name is the bag's custom_data.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from psmeid_ros.errors import BagError, shown
from psmeid_ros.params.table import default

__all__ = [
    "CHUNK_SIZE",
    "CUSTOM_DATA_RECORD",
    "PROFILE",
    "RESERVE_FILE",
    "ROS2_SCHEMA_ENCODINGS",
    "UNFINISHED_LENGTH",
    "BagLocation",
    "custom_data",
    "find_mcap",
    "locate_bag",
    "mcap_file",
    "metadata_problem",
    "read_metadata",
]

#: MCAP metadata record written right after the header with ``custom_data`` (and again at
#: close when an entry was added while recording; the last one counts).
CUSTOM_DATA_RECORD = "psmeid.custom_data"
#: MCAP header profile of ROS 2 bags.
PROFILE = "ros2"
#: Schema encodings whose messages are ROS 2 types named by the schema.
ROS2_SCHEMA_ENCODINGS = ("ros2msg", "ros2idl")
#: Chunk bound of the bags the suite writes (and repairs), bytes of records: the logger's
#: ``chunk_size`` default.
CHUNK_SIZE: int = default("chunk_size")
#: The record length an MCAP writer leaves in a chunk it has not closed yet (mcap-rust,
#: the suite's writer): it seeks back and fills in the real one when it closes the chunk.
UNFINISHED_LENGTH = 2**64 - 1
#: Space a writer holds in its bag directory while it records (a file of this name), freed
#: to close the bag in place should the disk fill up (psmeid_ros.bag.seal).
RESERVE_FILE = "seal-reserve.tmp"


def mcap_file(directory: str | Path) -> Path:
    """The ``.mcap`` of a bag directory as the suite writes it: ``<bag>/<bag>_0.mcap``
    (rosbag2's name for the first file of a bag)."""
    d = Path(directory)
    return d / f"{d.name}_0.mcap"


def read_metadata(directory: str | Path, *, strict: bool = True) -> dict[str, Any] | None:
    """``rosbag2_bagfile_information`` of a bag directory.

    Returns:
        the mapping; None when the directory has no ``metadata.yaml`` (or, with
        ``strict=False``, an unreadable one).

    Raises:
        BagError: (strict) a ``metadata.yaml`` that is not YAML or not a rosbag2 mapping.
    """
    import yaml

    meta = Path(directory) / "metadata.yaml"
    if not meta.is_file():
        return None
    try:
        doc = yaml.safe_load(meta.read_text(encoding="utf-8"))
        info = doc["rosbag2_bagfile_information"]
        if not isinstance(info, dict):
            raise TypeError("rosbag2_bagfile_information is not a mapping")
    except (
        OSError,
        UnicodeDecodeError,
        yaml.YAMLError,
        KeyError,
        TypeError,
        RecursionError,
    ) as exc:
        if not strict:
            return None
        reason = " ".join(str(exc).split())[:200]
        raise BagError(
            f"bag '{directory}' has an unreadable metadata.yaml ({type(exc).__name__}: {reason}); "
            "`psmeid bag repair` rewrites it from the .mcap"
        ) from None
    return info


#: Fields of ``rosbag2_bagfile_information`` the readers need, with their types.
_METADATA_FIELDS: dict[str, type | tuple[type, ...]] = {
    "version": int,
    "storage_identifier": str,
    "relative_file_paths": list,
    "message_count": int,
    "topics_with_message_count": list,
}


def metadata_problem(directory: Path) -> str | None:
    """What is wrong with a bag directory's ``metadata.yaml`` (None: fine, or absent).

    A zeroed, garbage or list-valued file, or one without the fields the readers need,
    is a problem: the bag needs repair (``psmeid bag repair`` writes a new one).
    """
    import yaml

    meta = directory / "metadata.yaml"
    if not meta.exists():
        return None
    try:
        text = meta.read_text(encoding="utf-8")
        data = yaml.safe_load(text)
    except (OSError, UnicodeDecodeError) as exc:
        return f"cannot be read ({getattr(exc, 'strerror', None) or type(exc).__name__})"
    except (yaml.YAMLError, ValueError, RecursionError):
        return "is not valid YAML"
    if not isinstance(data, dict) or not isinstance(data.get("rosbag2_bagfile_information"), dict):
        found = type(data).__name__ if data is not None else "empty"
        return f"is not rosbag2 metadata (no 'rosbag2_bagfile_information' mapping; {found})"
    info = data["rosbag2_bagfile_information"]
    for key, want in _METADATA_FIELDS.items():
        value = info.get(key)
        if not isinstance(value, want) or isinstance(value, bool):
            return f"has no valid '{key}' (found {shown(value, 40)})"
    return None


@dataclass(frozen=True)
class BagLocation:
    """A bag as found on disk.

    Attributes:
        mcap: the ``.mcap`` file to read.
        directory: the bag directory (None: a plain ``.mcap`` was given).
        metadata: its ``rosbag2_bagfile_information`` (None: none or unreadable).
        note: something the user should know (e.g. the metadata is missing).
    """

    mcap: Path
    directory: Path | None
    metadata: dict[str, Any] | None
    note: str | None = None


def locate_bag(path: str | Path, *, strict: bool = True) -> BagLocation:
    """Find a bag's ``.mcap``: a plain file, or the one a bag directory's metadata names
    (else its only ``.mcap``).

    Args:
        path: a rosbag2 bag directory or an ``.mcap`` file.
        strict: refuse an unreadable ``metadata.yaml``, a non-mcap storage, a split bag
            or a named file that is missing (False: tolerate them and look for the only
            ``.mcap``, as repair must).

    Raises:
        BagError: no such path, or no single ``.mcap`` to read.
    """
    p = Path(path)
    if p.is_file():
        return BagLocation(mcap=p, directory=None, metadata=None)
    if not p.exists():
        if p.is_symlink():
            raise BagError(
                f"bag '{p}' is a symbolic link that leads nowhere (a symlink loop, or its "
                "target is missing)"
            )
        raise BagError(f"bag '{p}' does not exist")
    if not p.is_dir():
        raise BagError(f"bag '{p}' is neither a bag directory nor an .mcap file")
    info = read_metadata(p, strict=strict)
    if info:
        names = info.get("relative_file_paths")
        files = [p / str(n) for n in names] if isinstance(names, list) else []
        if strict:
            storage = info.get("storage_identifier", "mcap")
            if storage != "mcap":
                raise BagError(f"bag '{p}' is stored as '{storage}', only mcap bags are supported")
            if len(files) > 1:
                raise BagError(f"bag '{p}' is split into {len(files)} files: not supported")
            if files and not files[0].is_file():
                raise BagError(f"bag '{p}': its metadata.yaml names '{files[0].name}', not found")
        if len(files) == 1 and files[0].is_file():
            return BagLocation(mcap=files[0], directory=p, metadata=info)
    found = sorted(p.glob("*.mcap"))
    if len(found) != 1:
        what = "no metadata.yaml and " if strict and not info else ""
        raise BagError(f"bag '{p}' has {what}{len(found)} .mcap files, expected 1")
    note = None if info else f"bag '{p}' has no metadata.yaml: reading {found[0].name}"
    return BagLocation(mcap=found[0], directory=p, metadata=info, note=note)


def find_mcap(path: str | Path, *, strict: bool = True) -> Path:
    """The ``.mcap`` of :func:`locate_bag`."""
    return locate_bag(path, strict=strict).mcap


def _strings(mapping: Mapping[Any, Any]) -> dict[str, str]:
    return {str(k): str(v) for k, v in mapping.items()}


def custom_data(
    mcap_metadata: Mapping[str, Mapping[str, str]], directory: Path | None
) -> tuple[dict[str, str], str | None]:
    """The run's ``custom_data`` and where it came from (None: nowhere).

    Looked up in this order: the ``.mcap``'s own :data:`CUSTOM_DATA_RECORD` record (inside
    the CRC-checked file; the last one of the file), the bag directory's ``metadata.yaml``,
    the rosbag2 ``serialized_metadata`` record.

    Args:
        mcap_metadata: the MCAP metadata records by name (``McapScan.metadata``).
        directory: the bag directory (None: a plain ``.mcap``).
    """
    import yaml

    record = mcap_metadata.get(CUSTOM_DATA_RECORD)
    if record:
        return _strings(record), f"the bag's '{CUSTOM_DATA_RECORD}' record"
    info = read_metadata(directory, strict=False) if directory is not None else None
    if info and isinstance(info.get("custom_data"), dict):
        return _strings(info["custom_data"]), "the metadata.yaml"
    serialized = (mcap_metadata.get("rosbag2") or {}).get("serialized_metadata")
    if serialized:
        try:
            custom = yaml.safe_load(serialized).get("custom_data")
        except (yaml.YAMLError, AttributeError, RecursionError):
            custom = None
        if isinstance(custom, dict):
            return _strings(custom), "the bag's 'rosbag2' record"
    return {}, None
