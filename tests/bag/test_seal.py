"""seal_bag: a bag whose writer stopped anywhere is closed in place as a prefix of it.

A bag is written (BagWriter, small chunks), then copies of its ``.mcap`` are cut at byte
offsets spread over the whole file (data section, the unfinished-chunk case, DataEnd,
summary, footer); each is sealed and read back with the ``mcap`` reader (CRCs checked)
and rosbags' AnyReader: it must be closed and intact and hold exactly the first n messages
of the original, byte for byte, for the n its chunks kept. A file with damage elsewhere
than at its end is refused, and a closed one is left alone.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader

from psmeid_ros.bag import BagWriter
from psmeid_ros.bag.check import bag_problems
from psmeid_ros.bag.seal import seal_bag
from psmeid_ros.errors import BagError
from tests.bag.conftest import TSTAT, cdr, trigger_status

TOPIC = "/psmeid/trigger/status"
N = 3000


def _messages(mcap: Path) -> list[tuple[int, bytes]]:
    with mcap.open("rb") as f:
        got = make_reader(f, validate_crcs=True).iter_messages(log_time_order=False)
        return [(m.log_time, bytes(m.data)) for _, _, m in got]


@pytest.fixture(scope="module")
def original(tmp_path_factory: pytest.TempPathFactory) -> Path:
    bag = tmp_path_factory.mktemp("seal") / "run"
    with BagWriter(bag, chunk_size=4096) as w:
        w.add_topic(TOPIC, TSTAT)
        for k in range(0, N, 50):
            w.write_batch(
                TOPIC,
                [cdr(trigger_status(j, j % 3)) for j in range(k, k + 50)],
                [j * 10_000 for j in range(k, k + 50)],
            )
    return bag


def _cut_copy(original: Path, tmp_path: Path, at: int) -> Path:
    bag = tmp_path / "run"
    bag.mkdir()
    shutil.copy(original / "run_0.mcap", bag / "run_0.mcap")
    with (bag / "run_0.mcap").open("r+b") as f:
        f.truncate(at)
    return bag


#: Where the copies are cut, as a fraction of the file: a sweep over the data section, and
#: the end of the file (the last chunk's message indexes, DataEnd, summary, footer).
CUTS = [round(0.02 + 0.0337 * k, 4) for k in range(29)] + [0.97, 0.98, 0.99, 0.995, 0.9999]


@pytest.mark.parametrize("fraction", CUTS)
def test_a_bag_cut_anywhere_is_sealed_as_a_prefix(
    fraction: float, original: Path, tmp_path: Path
) -> None:
    full = _messages(original / "run_0.mcap")
    size = (original / "run_0.mcap").stat().st_size
    bag = _cut_copy(original, tmp_path, int(size * fraction))
    report = seal_bag(bag)
    got = _messages(bag / "run_0.mcap")
    assert 0 < len(got) <= len(full)
    assert got == full[: len(got)]  # byte for byte, in order, no gap
    with AnyReader([bag]) as reader:
        assert [(t, bytes(raw)) for _, t, raw in reader.messages()] == got
    _, problems = bag_problems(bag)
    assert problems == []
    assert report.scan.message_count == len(got)
    print(f"\ncut at {fraction:.4f}: {len(got)} of {len(full)} messages kept")


def test_damage_before_the_end_is_refused(original: Path, tmp_path: Path) -> None:
    bag = _cut_copy(original, tmp_path, (original / "run_0.mcap").stat().st_size * 3 // 4)
    data = bytearray((bag / "run_0.mcap").read_bytes())
    data[len(data) // 3] ^= 0x40  # inside a chunk: its CRC fails
    (bag / "run_0.mcap").write_bytes(bytes(data))
    with pytest.raises(BagError, match=r"is damaged .*psmeid bag repair"):
        seal_bag(bag)
    assert (bag / "run_0.mcap").read_bytes() == bytes(data)  # left as it was


def test_a_closed_bag_is_left_alone(original: Path) -> None:
    before = (original / "run_0.mcap").read_bytes()
    with pytest.raises(BagError, match="closed already"):
        seal_bag(original)
    assert (original / "run_0.mcap").read_bytes() == before
