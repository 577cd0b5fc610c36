"""The pure playback reader against the mcap library's own reading of the same files."""

from __future__ import annotations

import struct
from pathlib import Path

import pytest

from psmeid_ros.bag.playback import BagPlayback, ChannelInfo, clock_cdr, replay_qos
from psmeid_ros.bag.writer import make_qos
from psmeid_ros.errors import BagError
from tests.replay.conftest import (
    TS,
    chunk_messages,
    chunk_spans,
    flipped,
    mcap_of,
    reference_bag,
    rewritten,
    truncated,
)


def _all(mcap: Path) -> list[tuple[str, int, bytes]]:
    """(topic, log time, bytes) of every message, in file order, by the mcap library."""
    from mcap.records import Channel, Message
    from mcap.stream_reader import StreamReader

    topics: dict[int, str] = {}
    out = []
    with mcap.open("rb") as f:
        for rec in StreamReader(f, validate_crcs=True).records:
            if isinstance(rec, Channel):
                topics[rec.id] = rec.topic
            elif isinstance(rec, Message):
                out.append((topics[rec.channel_id], rec.log_time, bytes(rec.data)))
    return out


def _by_time(msgs: list[tuple[str, int, bytes]]) -> list[tuple[str, int, bytes]]:
    """Stably sorted by log time: what a replay must publish, in that order."""
    return [m for _, m in sorted(enumerate(msgs), key=lambda im: (im[1][1], im[0]))]


def _played(pb: BagPlayback) -> list[tuple[str, int, bytes]]:
    return [(m.topic, m.log_time_ns, m.data) for m in pb.messages()]


@pytest.mark.parametrize("form", ["directory", "plain-mcap"])
def test_intact_bag_plays_every_message_in_log_time_order(form: str) -> None:
    bag = reference_bag("psmeid")
    pb = BagPlayback(bag if form == "directory" else mcap_of(bag))
    want = _all(mcap_of(bag))
    # in log-time order (the recorder's file order need not be: it depends on which
    # subscription's callback ran first; the merge itself is tested on synthetic files)
    assert _played(pb) == _by_time(want)
    assert pb.damage() is None and pb.problems == []
    assert pb.profile == "ros2"
    # metadata.yaml's counts agree (directory only), and what was counted
    counts = {t: sum(1 for m in want if m[0] == t) for t in {m[0] for m in want}}
    assert pb.counts == counts
    if form == "directory":
        assert pb.expected_counts == counts
    else:
        assert pb.expected_counts is None
    types = {c.topic: c.msgtype for c in pb.channels.values()}
    assert types == {
        "/psmeid/plant/sample": "psmeid_msgs/msg/PlantSample",
        "/psmeid/trigger/status": "psmeid_msgs/msg/TriggerStatus",
        "/psmeid/trigger/release": "psmeid_msgs/msg/ReleaseCommand",
        "/clock": "rosgraph_msgs/msg/Clock",
    }


def test_selection_plays_only_those_topics_and_refuses_unknown_ones() -> None:
    bag = reference_bag("psmeid")
    pb = BagPlayback(bag, topics=["/psmeid/trigger/release"])
    played = _played(pb)
    assert [m for m in _all(mcap_of(bag)) if m[0] == "/psmeid/trigger/release"] == played
    assert len(played) == 1
    with pytest.raises(BagError, match=r"topic '/nope' is not in bag .*it has: /clock, "):
        pb.select(["/nope"])


@pytest.mark.parametrize("where", ["mid-file", "mid-last-chunk", "footer-magic"])
def test_truncated_file_plays_its_complete_chunks_then_reports(tmp_path: Path, where: str) -> None:
    src = mcap_of(reference_bag("psmeid"))
    spans = chunk_spans(src)
    chunks = chunk_messages(src)
    size = {
        "mid-file": spans[2][0] + spans[2][1] // 2,
        "mid-last-chunk": spans[-1][0] + 100,
        "footer-magic": src.stat().st_size - 3,
    }[where]
    pb = BagPlayback(truncated(src, tmp_path / "cut.mcap", size))
    played = _played(pb)
    complete = sum(1 for off, length, _, _ in spans if off + length <= size)
    want = _by_time([m for c in chunks[:complete] for m in c])
    assert played == want
    assert (len(played) == len(_all(src))) == (where == "footer-magic")
    damage = pb.damage()
    assert damage is not None and "truncated" in damage and "\n" not in damage
    assert pb.problems[-1].fatal


@pytest.mark.parametrize("chunk", [0, 2])
def test_bit_flip_skips_only_the_damaged_chunk(tmp_path: Path, chunk: int) -> None:
    # chunk 0 also holds the schema and channel records: the summary still names them
    src = mcap_of(reference_bag("psmeid"))
    chunks = chunk_messages(src)
    pb = BagPlayback(flipped(src, tmp_path / "flip.mcap", chunk))
    played = _played(pb)
    assert played == _by_time([m for i, c in enumerate(chunks) if i != chunk for m in c])
    damage = pb.damage()
    assert damage is not None
    assert f"the chunk at byte {chunk_spans(src)[chunk][0]} fails its CRC check" in damage


def test_truncated_file_without_summary_still_knows_its_channels(tmp_path: Path) -> None:
    # no summary: the channels come from a first pass over the records
    src = mcap_of(reference_bag("psmeid"))
    size = chunk_spans(src)[1][0]
    pb = BagPlayback(truncated(src, tmp_path / "cut.mcap", size))
    assert {c.topic for c in pb.channels.values()} >= {"/psmeid/plant/sample", "/clock"}
    assert len(_played(pb)) == len(chunk_messages(src)[0])


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda d: d / "missing.mcap", "does not exist"),
        (lambda d: _write(d / "empty.mcap", b""), "is empty (0 bytes)"),
        (lambda d: _write(d / "junk.mcap", b"PK\x03\x04" * 100), "is not an MCAP file"),
        (lambda d: _write(d / "magic.mcap", b"\x89MCAP0\r\n"), "has no readable MCAP header"),
        (lambda d: _dir(d / "nometa"), "has no metadata.yaml and 0 .mcap files"),
        (lambda d: _dir(d / "two", "a.mcap", "b.mcap"), "has no metadata.yaml and 2 .mcap"),
    ],
    ids=["missing", "empty", "not-mcap", "magic-only", "dir-without-files", "dir-two-mcaps"],
)
def test_unusable_files_are_refused_with_one_line(tmp_path: Path, make: object, message: str):
    path = make(tmp_path)  # type: ignore[operator]
    with pytest.raises(BagError) as err:
        BagPlayback(path)
    assert message in str(err.value) and "\n" not in str(err.value)


def test_non_ros2_profile_is_refused(tmp_path: Path) -> None:
    path = rewritten(mcap_of(reference_bag("psmeid")), tmp_path / "p.mcap", profile="")
    with pytest.raises(BagError, match="has MCAP profile '', not 'ros2': not a ROS 2 bag"):
        BagPlayback(path)


def test_directory_without_metadata_plays_its_only_mcap_with_a_note(tmp_path: Path) -> None:
    src = mcap_of(reference_bag("psmeid"))
    d = tmp_path / "bare"
    d.mkdir()
    (d / src.name).write_bytes(src.read_bytes())
    pb = BagPlayback(d)
    assert pb.note is not None and "no metadata.yaml" in pb.note
    assert _played(pb) == _by_time(_all(src))


def test_unknown_type_is_listed_not_decoded(tmp_path: Path) -> None:
    # playback never decodes: the renamed type is just a name the replayer will refuse
    src = mcap_of(reference_bag("psmeid"))
    path = rewritten(
        src, tmp_path / "u.mcap", rename={"psmeid_msgs/msg/PlantSample": "acme_msgs/msg/Widget"}
    )
    pb = BagPlayback(path)
    types = {c.topic: c.msgtype for c in pb.channels.values()}
    assert types["/psmeid/plant/sample"] == "acme_msgs/msg/Widget"
    assert _played(pb) == _by_time(_all(path))
    assert sorted(_all(path)) == sorted(_all(src))  # the bytes are the recorded ones


def test_clock_bytes_equal_rosbags_serialization() -> None:
    for ns in (0, 10_000, 1_999_999_999, 12_345_678_901):
        msg = TS.types["rosgraph_msgs/msg/Clock"](
            clock=TS.types["builtin_interfaces/msg/Time"](
                sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000
            )
        )
        assert clock_cdr(ns) == bytes(TS.serialize_cdr(msg, "rosgraph_msgs/msg/Clock"))


def test_replay_qos_follows_recorded_offers() -> None:
    def ch(topic: str, *offers: object) -> ChannelInfo:
        return ChannelInfo(1, topic, "std_msgs/msg/String", "ros2msg", "cdr", tuple(offers))

    rel, be = make_qos(reliable=True, depth=7), make_qos(reliable=False, depth=3)
    tl = make_qos(reliable=True, depth=5, transient_local=True)
    q = replay_qos(ch("/a", rel))
    assert (q.reliable, q.transient_local, q.depth) == (True, False, 7)
    # one best-effort offer makes the replay best effort (it matches every subscriber)
    q = replay_qos(ch("/a", rel, be))
    assert (q.reliable, q.depth) == (False, 7)
    assert replay_qos(ch("/a", tl)).transient_local
    assert not replay_qos(ch("/a", tl, rel)).transient_local
    # depth 0 (a remote offer as rclpy reports it): the suite topic's depth, else 1000
    assert replay_qos(ch("/psmeid/plant/sample", make_qos(reliable=True, depth=0))).depth == 4096
    assert replay_qos(ch("/x", make_qos(reliable=True, depth=0))).depth == 1000
    # nothing recorded: reliable, except /clock (best effort, as ROS's clock QoS)
    assert replay_qos(ch("/x")).reliable
    assert not replay_qos(ch("/clock")).reliable
    assert replay_qos(ch("/psmeid/plant/sample")).depth == 4096


def test_channel_usability() -> None:
    ok = ChannelInfo(1, "/a", "std_msgs/msg/String", "ros2msg", "cdr")
    assert ok.unusable is None
    assert "no schema" in (ChannelInfo(1, "/a", "", "", "cdr").unusable or "")
    assert "'json', not cdr" in (
        ChannelInfo(1, "/a", "std_msgs/msg/String", "ros2msg", "json").unusable or ""
    )
    assert "not a ROS 2 message type" in (
        ChannelInfo(1, "/a", "Foo", "jsonschema", "json").unusable or ""
    )


def _write(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


def _dir(path: Path, *files: str) -> Path:
    path.mkdir()
    for name in files:
        (path / name).write_bytes(b"\x89MCAP0\r\n" + struct.pack("<B", 1))
    return path


def _synthetic(path: Path, log_times: list[list[int]]) -> Path:
    """An mcap with one chunk per inner list, messages written in the order given."""
    from mcap.writer import Writer

    with path.open("wb") as f:
        w = Writer(f, chunk_size=1 << 20)
        w.start(profile="ros2", library="tests/replay")
        sid = w.register_schema("std_msgs/msg/Empty", "ros2msg", b"")
        cid = w.register_channel("/t", "cdr", sid)
        for chunk in log_times:
            for t in chunk:
                w.add_message(cid, t, t.to_bytes(8, "little"), t)
            w.flush()  # close the chunk
        w.finish()
    return path


def test_chunks_are_merged_into_log_time_order(tmp_path: Path) -> None:
    # out of order inside chunks and across neighbouring chunks (which overlap in time)
    chunks = [[30, 10, 20, 50], [40, 45, 70], [60, 65, 100, 80]]
    pb = BagPlayback(_synthetic(tmp_path / "s.mcap", chunks))
    assert [m.log_time_ns for m in pb.messages()] == sorted(t for c in chunks for t in c)
    assert pb.start_time_ns == 10


def test_a_late_chunk_is_merged_by_the_summary_or_comes_late_without_it(
    tmp_path: Path,
) -> None:
    # the third chunk starts at 5, before everything of the first two
    path = _synthetic(tmp_path / "s.mcap", [[10, 20], [30, 40], [5, 50]])
    # with a summary (its chunk index), the merge holds 10.. back: exactly sorted
    assert [m.log_time_ns for m in BagPlayback(path).messages()] == [5, 10, 20, 30, 40, 50]
    # cut off before the summary: 10 and 20 went out at the second chunk's start, so 5
    # comes late (before what is still pending), and nothing is lost
    data = path.read_bytes()
    # the footer (29-byte record + 8-byte magic) says where the summary starts; the
    # 13-byte DataEnd record is just before it
    summary_start = int.from_bytes(data[-28:-20], "little")
    assert data[summary_start - 13] == 0x0F  # DataEnd
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: summary_start - 13])
    pb = BagPlayback(cut)
    assert [m.log_time_ns for m in pb.messages()] == [10, 20, 5, 30, 40, 50]


def test_playback_is_pure() -> None:
    import subprocess
    import sys

    bag = reference_bag("psmeid")
    code = (
        "import sys\n"
        "from psmeid_ros.bag.playback import BagPlayback\n"
        f"n = sum(1 for _ in BagPlayback({str(bag)!r}).messages())\n"
        "bad = [m for m in sys.modules if m.startswith(('rclpy', 'rosidl', 'psmeid_msgs'))]\n"
        "print(n, ','.join(bad))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert proc.stdout.split() == [str(sum(1 for _ in BagPlayback(bag).messages()))]


def _with_logger_copy(src: Path, dest: Path) -> Path:
    """``src`` with every plant sample also on ``/psmeid/logger/sample`` (what the logger
    writes for a batched run), by the mcap writer."""
    from mcap.reader import make_reader
    from mcap.writer import Writer

    with src.open("rb") as f, dest.open("wb") as out:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        writer = Writer(out)
        writer.start(profile="ros2", library="tests/replay")
        sids = {
            sid: writer.register_schema(sc.name, sc.encoding, sc.data)
            for sid, sc in summary.schemas.items()
        }
        cids = {
            cid: writer.register_channel(
                ch.topic, ch.message_encoding, sids[ch.schema_id], ch.metadata
            )
            for cid, ch in summary.channels.items()
        }
        sample = next(c for c in summary.channels.values() if c.topic == "/psmeid/plant/sample")
        copy = writer.register_channel(
            "/psmeid/logger/sample",
            sample.message_encoding,
            sids[sample.schema_id],
            sample.metadata,
        )
        for _, ch, m in reader.iter_messages():
            writer.add_message(cids[ch.id], m.log_time, m.data, m.publish_time, m.sequence)
            if ch.topic == "/psmeid/plant/sample":
                writer.add_message(copy, m.log_time, m.data, m.publish_time, m.sequence)
        writer.finish()
    return dest


def test_replay_leaves_out_the_bag_only_logger_copy(tmp_path: Path) -> None:
    bag = _with_logger_copy(mcap_of(reference_bag("psmeid")), tmp_path / "copy.mcap")
    pb = BagPlayback(bag)
    assert "/psmeid/logger/sample" in pb.topics  # in the file
    assert "/psmeid/logger/sample" not in pb.playable
    played = {m.topic for m in pb.messages()}
    assert "/psmeid/logger/sample" not in played
    assert "/psmeid/plant/sample" in played and "/clock" in played
    with pytest.raises(BagError, match="exists only in bags"):
        pb.select(["/psmeid/logger/sample"])
