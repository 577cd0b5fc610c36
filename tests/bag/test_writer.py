"""BagWriter: rosbag2 layout, metadata v9, schemas, QoS, CRCs, bounded chunks, refusals.

Every bag is read back with readers that are not the writer: rosbags' AnyReader (decodes
through the embedded schemas and checks the type hashes) and the ``mcap`` library's
reader with CRC validation.
"""

from __future__ import annotations

import json
import sys
import zlib
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from mcap.stream_reader import CRCValidationError
from rosbags.highlevel import AnyReader
from rosbags.rosbag2.metadata import parse_qos

from psmeid_ros.bag import BagWriter, make_qos, verify_crcs
from psmeid_ros.bag.types import message_definition
from psmeid_ros.errors import BagError
from tests.bag.conftest import (
    CLK,
    PS,
    RC,
    TSTAT,
    cdr,
    clock,
    plant_sample,
    release_command,
    trigger_status,
)

SAMPLE, RELEASE, STATUS, CLOCK = (
    "/psmeid/plant/sample",
    "/psmeid/trigger/release",
    "/psmeid/trigger/status",
    "/clock",
)
Q_REL = make_qos(reliable=True, depth=4096)
Q_CLK = make_qos(reliable=False, depth=1)


def write_run(path: Path, n: int = 200, *, chunk_size: int = 64 * 1024, **kw: object) -> BagWriter:
    """A small run on the four suite topics; log time = sim stamp."""
    w = BagWriter(path, chunk_size=chunk_size, **kw)  # type: ignore[arg-type]
    w.add_topic(SAMPLE, PS, offered_qos_profiles=[Q_REL])
    w.add_topic(STATUS, TSTAT, offered_qos_profiles=[Q_REL])
    w.add_topic(RELEASE, RC, offered_qos_profiles=[make_qos(reliable=True, depth=16)])
    w.add_topic(CLOCK, CLK, offered_qos_profiles=[Q_CLK])
    for k in range(n):
        ns = k * 10_000
        state = 1 if k == n - 1 else 0
        w.write(SAMPLE, cdr(plant_sample(k, released=k > 50, state=state)), ns)
        w.write(CLOCK, cdr(clock(ns)), ns)
        if k == 50:
            w.write(RELEASE, cdr(release_command(50, 22, 28)), ns)
        w.write(STATUS, cdr(trigger_status(k, 2 if k >= 50 else 0)), ns)
    return w


def installed_hash(msgtype: str) -> str:
    """RIHS01 hash computed by rosidl when psmeid_msgs was built (not by rosbags)."""
    name = msgtype.rsplit("/", 1)[1]
    data = json.loads((Path(sys.prefix) / "share/psmeid_msgs/msg" / f"{name}.json").read_text())
    return next(h["hash_string"] for h in data["type_hashes"] if h["type_name"] == msgtype)


def test_layout_and_metadata_v9(bag_dir: Path) -> None:
    write_run(bag_dir, 120).close()
    assert sorted(p.name for p in bag_dir.iterdir()) == ["metadata.yaml", "run1_0.mcap"]
    info = yaml.safe_load((bag_dir / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9
    assert info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"] == ["run1_0.mcap"]
    assert info["message_count"] == 120 * 3 + 1
    assert info["starting_time"]["nanoseconds_since_epoch"] == 0
    assert info["duration"]["nanoseconds"] == 119 * 10_000
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    assert topics[SAMPLE]["message_count"] == 120
    assert topics[RELEASE]["message_count"] == 1
    meta = topics[SAMPLE]["topic_metadata"]
    assert meta["type"] == PS
    assert meta["serialization_format"] == "cdr"
    assert meta["type_description_hash"] == installed_hash(PS)
    qos = meta["offered_qos_profiles"]
    assert isinstance(qos, list) and qos[0]["reliability"] == "reliable"
    assert qos[0]["history"] == "keep_last" and qos[0]["depth"] == 4096
    assert parse_qos(qos) == [Q_REL]
    clk = topics[CLOCK]["topic_metadata"]["offered_qos_profiles"][0]
    assert clk["reliability"] == "best_effort" and clk["depth"] == 1


def test_anyreader_decodes_every_message(bag_dir: Path) -> None:
    write_run(bag_dir, 80).close()
    seen: dict[str, list[object]] = {}
    with AnyReader([bag_dir]) as reader:
        for conn, t, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            seen.setdefault(conn.topic, []).append((t, msg))
        qos = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}  # type: ignore[union-attr]
    assert len(seen[SAMPLE]) == 80 and len(seen[STATUS]) == 80 and len(seen[CLOCK]) == 80
    for t, msg in seen[SAMPLE]:
        k = msg.sample_index  # type: ignore[attr-defined]
        assert t == k * 10_000
        assert msg.tip_acceleration == -k  # type: ignore[attr-defined]
        assert msg.wave_force == 2.0 * k  # type: ignore[attr-defined]
    ((_, cmd),) = seen[RELEASE]
    assert (cmd.answers_sample, cmd.detection_sample, cmd.delay_samples) == (50, 22, 28)  # type: ignore[attr-defined]
    assert qos[SAMPLE] == [Q_REL] and qos[CLOCK] == [Q_CLK]


def test_plain_mcap_opens_alone(bag_dir: Path) -> None:
    write_run(bag_dir, 60).close()
    with AnyReader([bag_dir / "run1_0.mcap"]) as reader:
        assert sum(1 for _ in reader.messages()) == 60 * 3 + 1


def test_mcap_reader_crcs_schemas_channels(bag_dir: Path) -> None:
    write_run(bag_dir, 150, chunk_size=4096).close()
    with (bag_dir / "run1_0.mcap").open("rb") as f:
        reader = make_reader(f, validate_crcs=True)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary is not None
        schemas = {s.name: s for s in summary.schemas.values()}
        assert schemas[PS].encoding == "ros2msg"
        assert schemas[PS].data.decode() == message_definition(PS)[0]
        assert "=" * 80 + "\nMSG: std_msgs/Header" in schemas[PS].data.decode()
        channels = {c.topic: c for c in summary.channels.values()}
        assert channels[SAMPLE].message_encoding == "cdr"
        assert channels[SAMPLE].metadata["topic_type_hash"] == installed_hash(PS)
        assert parse_qos(channels[CLOCK].metadata["offered_qos_profiles"]) == [Q_CLK]
        n = sum(1 for _ in reader.iter_messages())
        assert n == 150 * 3 + 1
        # every chunk carries the CRC of its records, and there are several (bounded) chunks
        assert len(summary.chunk_indexes) >= 5
        f.seek(0)
        data = f.read()
    for idx in summary.chunk_indexes:
        assert idx.uncompressed_size <= 4096 + 512
        # chunk record: opcode(1) len(8) start(8) end(8) size(8) crc(4) compression(4+0)
        # records(8 + n)
        start = idx.chunk_start_offset + 1 + 8 + 8 + 8 + 8
        crc = int.from_bytes(data[start : start + 4], "little")
        first = start + 4 + 4 + 8
        records = data[first : first + idx.uncompressed_size]
        assert crc != 0 and crc == zlib.crc32(records)
    assert verify_crcs(bag_dir) == 150 * 3 + 1


def test_flipped_bit_in_a_chunk_is_detected(bag_dir: Path) -> None:
    write_run(bag_dir, 150, chunk_size=4096).close()
    path = bag_dir / "run1_0.mcap"
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    idx = summary.chunk_indexes[len(summary.chunk_indexes) // 2]
    data = bytearray(path.read_bytes())
    pos = idx.chunk_start_offset + idx.chunk_length - 100  # inside the chunk's records
    data[pos] ^= 0x10
    path.write_bytes(bytes(data))
    with pytest.raises(BagError, match="damaged"):
        verify_crcs(bag_dir)
    with path.open("rb") as f, pytest.raises(CRCValidationError):
        for _ in make_reader(f, validate_crcs=True).iter_messages():
            pass


def test_refuses_to_overwrite(bag_dir: Path) -> None:
    write_run(bag_dir, 5).close()
    with pytest.raises(BagError, match="already exists"):
        BagWriter(bag_dir)
    w = BagWriter(bag_dir, overwrite=True)
    w.close()
    info = yaml.safe_load((bag_dir / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["message_count"] == 0


def test_never_removes_a_directory_that_is_not_a_bag(tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("keep me")
    with pytest.raises(BagError, match="other than a bag"):
        BagWriter(tmp_path, overwrite=True)
    assert (tmp_path / "notes.txt").read_text() == "keep me"


def test_close_is_idempotent_and_final(bag_dir: Path) -> None:
    with write_run(bag_dir, 3) as w:
        pass
    w.close()
    with pytest.raises(BagError, match="closed"):
        w.write(SAMPLE, cdr(plant_sample(3)), 30_000)
    with pytest.raises(BagError, match="closed"):
        w.add_topic("/other", PS)


def test_bad_use_is_a_clear_error(bag_dir: Path) -> None:
    with pytest.raises(BagError, match="chunk_size"):
        BagWriter(bag_dir, chunk_size=10)
    w = BagWriter(bag_dir)
    with pytest.raises(BagError, match="not registered"):
        w.write(SAMPLE, b"\x00\x01\x00\x00" + bytes(8), 0)
    w.add_topic(SAMPLE, PS)
    with pytest.raises(BagError, match="already registered"):
        w.add_topic(SAMPLE, PS)
    with pytest.raises(BagError, match="unknown"):
        w.add_topic("/x", "nope_msgs/msg/Nothing")
    w.close()


def test_write_batch_equals_single_writes(tmp_path: Path) -> None:
    """A batch is the same records as message-by-message writes: same file bytes after
    the header, counts and time range; the mcap reader sees sequences 1..n in order."""
    msgs = [cdr(plant_sample(k)) for k in range(300)]
    stamps = [k * 10_000 for k in range(300)]
    one, batch = BagWriter(tmp_path / "one"), BagWriter(tmp_path / "batch")
    for w in (one, batch):
        w.add_topic(SAMPLE, PS, offered_qos_profiles=[Q_REL])
    for m, t in zip(msgs, stamps, strict=True):
        one.write(SAMPLE, m, t)
    batch.write_batch(SAMPLE, msgs[:120], stamps[:120])
    batch.write_batch(SAMPLE, [], [])
    batch.write_batch(SAMPLE, msgs[120:], stamps[120:])
    for w in (one, batch):
        assert w.topics == {SAMPLE: 300} and w.message_count == 300
        assert (w.metadata()["starting_time"], w.metadata()["duration"]) == (
            {"nanoseconds_since_epoch": 0},
            {"nanoseconds": 2_990_000},
        )
        w.close()
    got = {}
    for name in ("one", "batch"):
        with (tmp_path / name / f"{name}_0.mcap").open("rb") as f:
            got[name] = [
                (m.sequence, m.log_time, m.publish_time, m.data)
                for _, _, m in make_reader(f).iter_messages(log_time_order=False)
            ]
    assert (
        got["one"]
        == got["batch"]
        == [(k + 1, t, t, m) for k, (t, m) in enumerate(zip(stamps, msgs, strict=True))]
    )


def test_bad_batches_are_clear_errors_and_keep_what_came_before(bag_dir: Path) -> None:
    w = BagWriter(bag_dir)
    w.add_topic(SAMPLE, PS)
    good = cdr(plant_sample(1))
    with pytest.raises(BagError, match=r"2 message\(s\) but 1 log time"):
        w.write_batch(SAMPLE, [good, good], [0])
    with pytest.raises(BagError, match=r"log time -1 ns .* allowed an integer 0 \.\. 2\*\*64 - 1"):
        w.write_batch(SAMPLE, [good, good, good], [5, 6, -1])
    with pytest.raises(BagError, match="log time 18446744073709551616"):
        w.write(SAMPLE, good, 2**64)
    with pytest.raises(BagError, match="message 0 on '/psmeid/plant/sample' is str, not bytes"):
        w.write_batch(SAMPLE, ["text"], [7])  # type: ignore[list-item]
    assert w.topics == {SAMPLE: 2}  # the two good messages before the bad stamp
    w.close()
    with AnyReader([bag_dir]) as reader:
        assert [t for _, t, _ in reader.messages()] == [5, 6]


def test_custom_data_round_trip(bag_dir: Path) -> None:
    BagWriter(bag_dir, custom_data={"psmeid.params": '{"dt": 1e-06}'}).close()
    info = yaml.safe_load((bag_dir / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["custom_data"] == {"psmeid.params": '{"dt": 1e-06}'}
    with AnyReader([bag_dir]) as reader:
        assert reader.connections == []


_FILL = """
import sys
from psmeid_ros.bag import BagWriter
from psmeid_ros.errors import BagError
from tests.bag.conftest import TSTAT, cdr, trigger_status
w = BagWriter(sys.argv[1], chunk_size=8192)
w.add_topic("/psmeid/trigger/status", TSTAT)
written = 0
try:
    for k in range(0, 100_000, 50):
        w.write_batch(
            "/psmeid/trigger/status",
            [cdr(trigger_status(j, 0)) for j in range(k, k + 50)],
            [j * 10_000 for j in range(k, k + 50)],
        )
        written = k + 50
        if k % 1000 == 0:
            w.flush()
except BagError as exc:
    print("write:", exc)
try:
    w.close()
except BagError as exc:
    print("close:", exc)
print("handed over", written)
"""


def test_a_full_disk_is_one_error_and_leaves_a_closed_bag(tmp_path: Path) -> None:
    """A real full disk (a 256 KiB tmpfs): the writer raises one BagError naming it
    (foxglove's per-message McapError logging never reaches stderr), and the bag is
    closed in place with what reached the disk: every CRC checks (mcap reader), rosbags
    reads it, and it holds a gapless prefix of what was written."""
    import subprocess

    from psmeid_ros.bag.check import bag_problems
    from tests.bag.conftest import on_small_disk, small_disk_available

    if not small_disk_available():
        pytest.skip("no user/mount namespace here to mount a small tmpfs in")
    mount, out = tmp_path / "mnt", tmp_path / "copy"
    repo = Path(__file__).resolve().parents[2]
    script = f"'{sys.executable}' -c '{_FILL}' '{mount}/bag'; cp -r '{mount}/bag' '{out}'"
    proc = subprocess.run(
        on_small_disk(mount, "256k", script),
        capture_output=True,
        text=True,
        cwd=repo,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == "", proc.stderr[:2000]  # no McapError storm, no traceback
    lines = proc.stdout.splitlines()
    assert lines[0].startswith("write: disk full while writing bag"), lines
    assert lines[1].startswith("close: disk full while writing bag"), lines
    assert "the bag is closed with the" in lines[1], lines
    handed = int(lines[2].split()[-1])
    with (out / "bag_0.mcap").open("rb") as f:
        stamps = [m.log_time for _, _, m in make_reader(f, validate_crcs=True).iter_messages()]
    with AnyReader([out]) as reader:
        assert sum(1 for _ in reader.messages()) == len(stamps)
    assert 0 < len(stamps) < handed
    assert sorted(stamps) == [j * 10_000 for j in range(len(stamps))]
    assert f"the {len(stamps)} message(s)" in lines[1]
    _, problems = bag_problems(out)
    assert problems == []
    assert sorted(p.name for p in out.iterdir()) == ["bag_0.mcap", "metadata.yaml"]
