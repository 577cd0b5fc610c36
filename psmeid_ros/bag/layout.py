"""Where a bag's parts are: its ``.mcap``, its ``metadata.yaml``, its run parameters (pure).

One place for what the reader, the replay and the repair all need:

* :func:`read_metadata` reads ``rosbag2_bagfile_information`` from a bag directory;
* :func:`locate_bag` finds the ``.mcap`` of a bag directory (from its metadata, else the only
  one) or takes a plain ``.mcap``;
* :func:`custom_data` gives the run's ``custom_data`` (``psmeid.params`` ...). The writer
  stores it twice, in ``metadata.yaml`` and in an MCAP metadata record right after the
  header, so a plain ``.mcap`` given alone describes its run as its directory does.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from psmeid_ros.errors import BagError

__all__ = [
    "CUSTOM_DATA_RECORD",
    "BagLocation",
    "custom_data",
    "find_mcap",
    "locate_bag",
    "read_metadata",
]

#: MCAP metadata record written right after the header with ``custom_data``.
CUSTOM_DATA_RECORD = "psmeid.custom_data"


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
    the CRC-checked file), the bag directory's ``metadata.yaml``, the rosbag2
    ``serialized_metadata`` record.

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
