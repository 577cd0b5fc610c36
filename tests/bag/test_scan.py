"""The scanner as the one check of every read: a run's bag is scanned once and decoded once.

The reference bags are bags the suite recorded. The counts wrap the real scanner, the real
rosbags reader and the real ``mcap`` reader: every one of them still runs.
"""

from __future__ import annotations

import io
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

import mcap.reader
import mcap.writer as mcap_writer
import numpy as np
import pytest
import rosbags.highlevel
from mcap import records
from mcap.opcode import Opcode

from psmeid_ros.bag import mcap_file, read_run, verify_crcs
from psmeid_ros.bag import scan as scanner
from psmeid_ros.bag.scan import check_mcap
from psmeid_ros.interfaces.messages import FLOAT_FIELDS
from psmeid_ros.tools.run import read_recorded
from tests.replay.conftest import reference_bag


@pytest.fixture
def calls(monkeypatch: pytest.MonkeyPatch) -> Counter[str]:
    """How often the scanner, rosbags' reader and the ``mcap`` reader are entered."""
    seen: Counter[str] = Counter()

    def counting(name: str, real: Callable[..., Any]) -> Callable[..., Any]:
        def call(*args: Any, **kwargs: Any) -> Any:
            seen[name] += 1
            return real(*args, **kwargs)

        return call

    monkeypatch.setattr(scanner, "_scan", counting("scan", scanner._scan))
    monkeypatch.setattr(
        rosbags.highlevel, "AnyReader", counting("decode", rosbags.highlevel.AnyReader)
    )
    monkeypatch.setattr(
        mcap.reader, "make_reader", counting("mcap reader", mcap.reader.make_reader)
    )
    return seen


def test_a_run_scans_and_decodes_its_bag_once(calls: Counter[str]) -> None:
    bag = reference_bag("psmeid")
    run, checked = read_recorded(bag)
    assert calls == {"scan": 1, "decode": 1}
    calls.clear()
    alone = read_run(bag)  # the same run, read on its own (it scans for itself)
    assert calls == {"scan": 1, "decode": 1}
    calls.clear()
    assert checked == verify_crcs(bag) == sum(run.topic_counts.values())
    assert calls == {"scan": 1, "mcap reader": 1}
    np.testing.assert_array_equal(run.stamp_ns, alone.stamp_ns)
    for name in FLOAT_FIELDS:
        np.testing.assert_array_equal(getattr(run, name), getattr(alone, name))
    assert run.releases == alone.releases and run.custom_data == alone.custom_data


def test_read_run_takes_only_a_scan_of_its_own_intact_bag(tmp_path: Path) -> None:
    bag, other = reference_bag("psmeid"), reference_bag("none")
    with pytest.raises(ValueError, match="not a check of the intact bag"):
        read_run(bag, scan=check_mcap(other))
    cut = tmp_path / "cut.mcap"
    data = mcap_file(bag).read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match="not a check of the intact bag"):
        read_run(cut, scan=scanner.scan_mcap(cut))


def test_the_scanner_frames_every_mcap_opcode_with_the_library_record() -> None:
    table = scanner._RECORDS
    assert set(table) == set(Opcode)
    for op, cls in table.items():
        assert cls is getattr(records, cls.__name__)
        assert cls.__name__.lower() == Opcode(op).name.replace("_", "").lower()


def test_a_chunk_head_cut_at_the_end_of_a_growing_bag_is_no_chunk(tmp_path: Path) -> None:
    """A bag read while it is written can end inside a chunk's head. The resynchronising
    probe must not read past the file: a record whose length leaves no room for its
    compression name and data length is not a chunk start (the scan says the file is
    damaged, it does not raise)."""
    mcap = tmp_path / "cut.mcap"
    head = scanner._CHUNK_HEAD.pack(0, 0, 0, 0xDEADBEEF, 5)  # 5-byte compression name
    length = len(head) + 8  # room for the data length only without the name
    junk = b"\xff" * 16  # a record that does not parse: the scan resynchronises after it
    start = io.BytesIO()
    mcap_writer.Writer(start).start(profile="ros2", library="test")  # magic and header
    cut = scanner._REC_HEAD.pack(Opcode.CHUNK, length) + head + b"\0" * 8
    mcap.write_bytes(start.getvalue() + junk + cut)
    scan = scanner.scan_mcap(mcap)
    assert scan.problems  # damaged, said in words; no struct.error
