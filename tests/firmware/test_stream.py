"""Stream files: the documented binary layout, read back with an independent reader."""

from __future__ import annotations

import math
import struct
from pathlib import Path

import numpy as np
import pytest

from psmeid_ros.errors import ParameterError
from psmeid_ros.trigger.firmware import FirmwareError, read_stream, write_stream


def independent_read(path: Path) -> tuple[int, int, list[tuple[int, float]]]:
    """Parse the format as firmware/board/main.c documents it, with struct only."""
    data = path.read_bytes()
    magic, version, size, n = struct.unpack_from("<4sHHQ", data, 0)
    assert magic == b"PSST"
    fmt = "<Qf" if size == 4 else "<Qd"
    rec = struct.calcsize(fmt)
    assert rec == 8 + size  # packed, no padding
    assert len(data) == 16 + n * rec
    return version, size, [struct.unpack_from(fmt, data, 16 + i * rec) for i in range(n)]


@pytest.mark.parametrize("value_type", ["float64", "float32"])
def test_round_trip(tmp_path: Path, value_type: str) -> None:
    ticks = np.array([0, 1, 1, 7, 2**64 - 1], dtype=np.uint64)
    values = [1.5, -0.0, math.nan, 1e39, 0.1]
    path = write_stream(tmp_path / "s.bin", ticks, values, value_type=value_type)
    version, size, recs = independent_read(path)
    assert (version, size) == (1, 4 if value_type == "float32" else 8)
    assert [r[0] for r in recs] == [0, 1, 1, 7, 2**64 - 1]
    got = [r[1] for r in recs]
    if value_type == "float64":
        assert got[:2] == [1.5, -0.0] and math.copysign(1, got[1]) < 0
        assert math.isnan(got[2]) and got[3] == 1e39 and got[4] == 0.1
    else:
        assert got[0] == 1.5 and math.isnan(got[2]) and got[3] == math.inf
        assert got[4] == struct.unpack("<f", struct.pack("<f", 0.1))[0] != 0.1
    t2, v2 = read_stream(path)
    np.testing.assert_array_equal(t2, ticks)
    np.testing.assert_array_equal(v2, np.array(got), strict=True)


def test_plain_lists_and_empty(tmp_path: Path) -> None:
    write_stream(tmp_path / "a.bin", [3, 4], [1.0, 2.0])
    assert independent_read(tmp_path / "a.bin")[2] == [(3, 1.0), (4, 2.0)]
    write_stream(tmp_path / "e.bin", [], [])
    assert independent_read(tmp_path / "e.bin")[2] == []


def test_writer_rejects_bad_input(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match="value_type"):
        write_stream(tmp_path / "x.bin", [0], [0.0], value_type="int16")
    with pytest.raises(ParameterError, match="ticks/values"):
        write_stream(tmp_path / "x.bin", [0, 1], [0.0])
    with pytest.raises(ParameterError, match="'ticks'"):
        write_stream(tmp_path / "x.bin", [-1], [0.0])
    with pytest.raises(ParameterError, match="'ticks'"):
        write_stream(tmp_path / "x.bin", [0.5], [0.0])


def test_reader_rejects_malformed(tmp_path: Path) -> None:
    good = write_stream(tmp_path / "g.bin", [0, 1], [1.0, 2.0]).read_bytes()
    for name, data in {
        "short": good[:10],
        "magic": b"XXXX" + good[4:],
        "truncated": good[:-1],
        "version": good[:4] + struct.pack("<H", 2) + good[6:],
    }.items():
        (tmp_path / name).write_bytes(data)
        with pytest.raises(FirmwareError):
            read_stream(tmp_path / name)
