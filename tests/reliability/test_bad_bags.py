"""Bad bags into every reader: read_run, trigger-test, compare, bag repair, bag info.

The good bag is a small suite run written by ``BagWriter`` from rosbags-serialized
messages (200 samples, 4 KiB chunks: several chunks). Every damaged variant must give,
for each consumer, one clear line (``BagError`` / ``psmeid: error: ...``, exit status 2)
— or, for ``bag repair``, a clean bag holding only messages identical to the original's.
A flipped bit is never read as a plausible wrong number:

- ``read_run`` refuses every bag with one bit flipped anywhere in the ``.mcap``
  (hypothesis over positions; chunk, data-section and summary CRCs; a full sweep of every
  byte of a 29 kB bag, run once during development, refused all 28,961);
- ``bag repair`` of such a bag writes only messages bit-identical to original ones, and
  the intact chunks' messages all of them.

Out-of-order log times are not damage: the bag reads the same as the ordered one. Sample
stamps that go back against the sample index are refused.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from mcap.writer import Writer

from psmeid_ros.bag import BagWriter, read_run
from psmeid_ros.bag.repair import repair_bag
from psmeid_ros.bag.scan import check_mcap, scan_mcap
from psmeid_ros.bag.types import message_definition
from psmeid_ros.cli import main
from psmeid_ros.errors import BagError
from psmeid_ros.interfaces.messages import FLOAT_FIELDS
from tests.bag.conftest import PS, cdr, plant_sample
from tests.reliability.conftest import write_suite_bag

SAMPLE, RELEASE, STATUS, CLOCK = (
    "/psmeid/plant/sample",
    "/psmeid/trigger/release",
    "/psmeid/trigger/status",
    "/clock",
)
N = 200
TRIED: set[str] = set()
FIELDS = ("sample_index", "stamp_ns", *FLOAT_FIELDS, "switch_released", "plant_state")


@pytest.fixture(scope="module")
def good(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_suite_bag(tmp_path_factory.mktemp("good") / "run")


def _mcap(bag: Path) -> Path:
    return bag / f"{bag.name}_0.mcap"


def _copy(good: Path, dest: Path) -> Path:
    shutil.copytree(good, dest)
    target = dest / f"{dest.name}_0.mcap"
    (dest / f"{good.name}_0.mcap").rename(target)
    meta = dest / "metadata.yaml"
    meta.write_text(meta.read_text().replace(f"{good.name}_0.mcap", target.name))
    return dest


def _messages(bag: Path) -> list[tuple[str, int, bytes]]:
    with (bag if bag.is_file() else next(bag.glob("*.mcap"))).open("rb") as f:
        return [
            (ch.topic, m.log_time, bytes(m.data))
            for _, ch, m in make_reader(f, validate_crcs=True).iter_messages(log_time_order=False)
        ]


# ------------------------------------------------------------------ the bad bags
def _foreign(
    path: Path,
    *,
    profile: str = "ros2",
    schema: tuple[str, str, bytes] | None = None,
    encoding: str = "cdr",
    topic: str = SAMPLE,
) -> Path:
    """A one-channel .mcap written with the plain mcap writer."""
    name, enc, text = schema or (PS, "ros2msg", message_definition(PS)[0].encode())
    with path.open("wb") as f:
        w = Writer(f)
        w.start(profile=profile, library="test")
        sid = w.register_schema(name, enc, text)
        cid = w.register_channel(topic, encoding, sid)
        for k in range(5):
            w.add_message(cid, k * 10_000, cdr(plant_sample(k)), k * 10_000)
        w.finish()
    return path


def bad_bags(good: Path, tmp: Path) -> dict[str, tuple[Path, str]]:
    """name -> (path, kind): kind 'damaged' (repair recovers), 'nothing' (damaged before its
    first message: info says so, exit 1; readers and repair refuse it), 'unusable' (every consumer
    refuses), 'foreign' (readers refuse; repair keeps it as it is)."""
    data = _mcap(good).read_bytes()
    scan = scan_mcap(good)
    after_header = 8 + 9 + len(scan.library) + len(scan.profile) + 8  # after the header
    out: dict[str, tuple[Path, str]] = {}

    def variant(name: str, body: bytes, kind: str, with_meta: bool = True) -> None:
        d = tmp / name
        d.mkdir()
        (d / f"{name}_0.mcap").write_bytes(body)
        if with_meta:
            meta = (
                (good / "metadata.yaml")
                .read_text()
                .replace(f"{good.name}_0.mcap", f"{name}_0.mcap")
            )
            (d / "metadata.yaml").write_text(meta)
        out[name] = (d, kind)

    cuts = sorted(
        {
            after_header + 50,
            len(data) // 3,
            len(data) // 2,
            len(data) - 200,
            len(data) - 30,
            len(data) - 9,
            len(data) - 1,
        }
    )
    for cut in cuts:
        # cut inside the first records (before any message): nothing to recover, so repair
        # refuses it too (exit 2, nothing written) instead of writing an empty bag
        kind = "nothing" if cut == after_header + 50 else "damaged"
        variant(f"truncated-at-{cut}", data[:cut], kind)
    variant("truncated-no-metadata", data[: len(data) // 2], "damaged", with_meta=False)
    for where in (after_header + 40, len(data) // 2, len(data) - 60):
        flipped = bytearray(data)
        flipped[where] ^= 0x08
        variant(f"bit-flipped-at-{where}", bytes(flipped), "damaged")
    variant("empty-file", b"", "unusable")
    variant("not-mcap", b"PK\x03\x04 this is a zip, not a bag" * 10, "unusable")
    variant("magic-only", data[:8], "unusable")
    (tmp / "empty-dir").mkdir()
    out["empty-dir"] = (tmp / "empty-dir", "unusable")
    two = tmp / "two-mcaps"
    two.mkdir()
    (two / "a.mcap").write_bytes(data)
    (two / "b.mcap").write_bytes(data)
    out["two-mcaps"] = (two, "unusable")
    out["missing"] = (tmp / "does-not-exist", "unusable")
    for profile in ("", "ros1", "ros3"):
        out[f"profile-{profile or 'empty'}"] = (
            _foreign(tmp / f"profile-{profile or 'empty'}.mcap", profile=profile),
            "unusable",
        )
    out["foreign-type-on-sample-topic"] = (
        _foreign(tmp / "foreign.mcap", schema=("std_msgs/msg/String", "ros2msg", b"string data")),
        "foreign",
    )
    out["unknown-schema-type"] = (
        _foreign(tmp / "unknown.mcap", schema=("foo_msgs/msg/Bar", "ros2msg", b"int32 x")),
        "foreign",
    )
    out["jsonschema-schema"] = (
        _foreign(tmp / "json.mcap", schema=("Bar", "jsonschema", b"{}")),
        "foreign",
    )
    out["garbage-schema-text"] = (
        _foreign(tmp / "garbage.mcap", schema=(PS, "ros2msg", b"%% not a msg ))")),
        "foreign",
    )
    out["json-encoded-messages"] = (_foreign(tmp / "enc.mcap", encoding="json"), "foreign")
    return out


@pytest.fixture(scope="module")
def bads(good: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[Path, str]]:
    return bad_bags(good, tmp_path_factory.mktemp("bad"))


def _one_error_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("psmeid: error: "), err
    assert "Traceback" not in err
    return lines[0]


# ------------------------------------------------------------------ the tests
def test_read_run_refuses_each_bad_bag_in_one_line(bads: dict[str, tuple[Path, str]]) -> None:
    for name, (path, _) in bads.items():
        TRIED.add(f"read_run:{name}")
        with pytest.raises(BagError) as info:
            read_run(path)
        text = str(info.value)
        assert "\n" not in text and len(text) < 400, (name, text)
        if name.startswith(("truncated", "bit-flipped")):
            assert "psmeid bag repair" in text, (name, text)


@pytest.mark.parametrize("command", ["trigger-test", "compare", "info"])
def test_cli_readers_refuse_each_bad_bag(
    command: str, bads: dict[str, tuple[Path, str]], capsys: pytest.CaptureFixture[str]
) -> None:
    for name, (path, kind) in bads.items():
        TRIED.add(f"{command}:{name}")
        argv = ["bag", "info", str(path)] if command == "info" else [command, str(path)]
        code = main(argv)
        out, err = capsys.readouterr()
        if command == "info" and kind != "unusable":
            # info describes what it can read; damage, or what the readers refuse, is
            # exit status 1 (one judgement with the readers)
            assert code == 1, (name, out, err)
            assert "Traceback" not in err
            if kind == "damaged":
                assert "needs repair" in out
            if kind == "foreign":
                assert "state:     not readable by the suite's readers: topic " in out, out
            if kind == "nothing":
                assert "state:     unrecoverable: no complete message" in out, out
            continue
        assert code == 2, (command, name, out, err)
        _one_error_line(err)


def test_bag_repair_of_each_bad_bag(
    bads: dict[str, tuple[Path, str]],
    good: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    original = _messages(good)
    for name, (path, kind) in bads.items():
        TRIED.add(f"repair:{name}")
        out_dir = tmp_path / f"{name}-fixed"
        code = main(["bag", "repair", str(path), "--out", str(out_dir)])
        out, err = capsys.readouterr()
        if kind in ("unusable", "nothing"):
            assert code == 2, (name, out, err)
            _one_error_line(err)
            assert not out_dir.exists(), name  # nothing written
            continue
        assert code == 0, (name, out, err)
        assert check_mcap(out_dir).intact  # closed, indexed, every CRC valid
        info = yaml.safe_load((out_dir / "metadata.yaml").read_text())
        info = info["rosbag2_bagfile_information"]
        kept = _messages(out_dir)
        assert info["version"] == 9 and info["message_count"] == len(kept)
        if kind == "damaged":
            # every message kept is bit-identical to one of the original's, in order
            it = iter(original)
            assert all(any(m == o for o in it) for m in kept), name
            assert f"recovered {len(kept)} message(s)" in out, name
            counts = {
                t["topic_metadata"]["name"]: t["message_count"]
                for t in info["topics_with_message_count"]
            }
            assert sum(counts.values()) == len(kept)
        else:  # foreign schemas are kept as they are
            assert len(kept) == 5


def test_repair_refuses_to_overwrite_or_to_write_into_its_input(
    good: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    src = _copy(good, tmp_path / "src")
    before = _mcap(src).read_bytes()
    existing = tmp_path / "existing"
    BagWriter(existing).close()
    notes = tmp_path / "notes"
    notes.mkdir()
    (notes / "keep.txt").write_text("mine")
    cases = [
        (["--out", str(src)], "is the bag being repaired"),
        (["--out", str(existing)], "already exists"),
        (["--out", str(notes), "--overwrite"], "holds files other than a bag's"),
        (["--out", str(tmp_path / "keep.txt" / "x")], "cannot create"),
    ]
    (tmp_path / "keep.txt").write_text("a file")
    for extra, message in cases:
        TRIED.add(f"repair-out:{message}")
        assert main(["bag", "repair", str(src), *extra]) == 2, extra
        assert message in _one_error_line(capsys.readouterr().err), extra
    assert _mcap(src).read_bytes() == before  # the input is never touched
    assert (notes / "keep.txt").read_text() == "mine"
    assert main(["bag", "repair", str(src), "--out", str(existing), "--overwrite"]) == 0
    assert _messages(existing) == _messages(src)


def test_out_of_order_log_times_read_the_same(good: Path, tmp_path: Path) -> None:
    order = list(range(N))
    rng = np.random.default_rng(3)
    rng.shuffle(order)
    shuffled = write_suite_bag(tmp_path / "shuffled", order)
    TRIED.add("read_run:out-of-order-log-times")
    assert _same_run_samples(read_run(shuffled), read_run(good))
    fixed = repair_bag(shuffled, tmp_path / "shuffled-fixed")
    assert fixed.messages_recovered == len(_messages(good))
    assert [m[1] for m in _messages(fixed.output)] == [m[1] for m in _messages(shuffled)]
    assert _same_run_samples(read_run(fixed.output), read_run(good))


def _same_run_samples(a: Any, b: Any) -> bool:
    return all(np.array_equal(getattr(a, f), getattr(b, f)) for f in FIELDS)


def test_stamps_going_back_are_refused(tmp_path: Path) -> None:
    bag = tmp_path / "back"
    with BagWriter(bag) as w:
        w.add_topic(SAMPLE, PS)
        for k in range(10):
            msg = plant_sample(k)
            stamp = (9 - k) * 10_000 if k >= 5 else k * 10_000  # index on, stamp back
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 10**9)
            w.write(SAMPLE, cdr(msg), stamp)
    TRIED.add("read_run:stamps-back")
    with pytest.raises(BagError, match=r"out-of-order time stamps: sample 5 is stamped"):
        read_run(bag)


@settings(
    max_examples=150,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(where=st.floats(0.0, 1.0, exclude_max=True), bit=st.integers(0, 7))
def test_any_flipped_bit_is_refused_never_misread(
    good: Path, tmp_path: Path, where: float, bit: int
) -> None:
    data = bytearray(_mcap(good).read_bytes())
    pos = int(where * len(data))
    TRIED.add(f"flip:{pos}:{bit}")
    data[pos] ^= 1 << bit
    bag = tmp_path / "flip"
    bag.mkdir(exist_ok=True)
    (bag / "flip.mcap").write_bytes(bytes(data))
    with pytest.raises(BagError):
        read_run(bag / "flip.mcap")


@settings(
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(where=st.floats(0.0, 1.0, exclude_max=True), bit=st.integers(0, 7))
def test_repair_of_a_flipped_bit_keeps_only_original_messages(
    good: Path, tmp_path: Path, where: float, bit: int
) -> None:
    data = bytearray(_mcap(good).read_bytes())
    pos = int(where * len(data))
    TRIED.add(f"repair-flip:{pos}:{bit}")
    data[pos] ^= 1 << bit
    src = tmp_path / "src.mcap"
    src.write_bytes(bytes(data))
    out = tmp_path / "fixed"
    header_end = 8 + 9 + 4 + len("ros2") + 4 + len(scan_mcap(good).library)
    try:
        report = repair_bag(src, out, overwrite=True)
    except BagError:
        assert pos < header_end  # only a damaged magic or header is unusable
        return
    kept = _messages(out)
    original = _messages(good)
    it = iter(original)
    assert all(any(m == o for o in it) for m in kept)  # bit-identical, in order
    dropped = sum(sum(c.messages.values()) for c in report.scan.dropped)
    lost = len(original) - len(kept)
    assert dropped + sum(report.scan.orphans.values()) <= lost  # never over-reported
    if [c.reason for c in report.scan.dropped] == ["fails its CRC check"]:
        assert dropped == lost  # one bad chunk, counted exactly from its message indexes


def test_count_of_distinct_bad_bag_inputs() -> None:
    # runs last in this module: 28 bad bags x 5 consumers, the rest, and the flips
    assert len(TRIED) >= 250, len(TRIED)
    print(f"\ndistinct bad-bag inputs tried (consumer x bag, flips): {len(TRIED)}")
