"""read_run: samples back as SimResult-like arrays; cdr helpers; crash resilience; purity."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from mcap.exceptions import EndOfFile, RecordLengthLimitExceeded
from mcap.reader import NonSeekingReader
from rosbags.highlevel import AnyReader

from psmeid_ros.analysis.summary import summarize
from psmeid_ros.bag import BagWriter, make_qos, read_run
from psmeid_ros.bag.cdr import (
    header_u64,
    pack_clock,
    pack_plant_sample,
    pack_release_command,
    pack_trigger_status,
    plant_sample_index_state,
    plant_sample_state,
    stamp_ns,
    status_index_state,
    unpack_plant_sample,
)
from psmeid_ros.bag.playback import BagPlayback
from psmeid_ros.bag.repair import repair_bag
from psmeid_ros.bag.scan import scan_mcap
from psmeid_ros.bag.types import suite_typestore
from psmeid_ros.errors import BagError
from psmeid_ros.interfaces.messages import FLOAT_FIELDS
from psmeid_ros.model.simulate import simulate
from psmeid_ros.params.physics import PlantParams
from tests.bag.conftest import (
    PS,
    RC,
    TSTAT,
    cdr,
    clock,
    plant_sample,
    release_command,
    trigger_status,
)

SAMPLE, RELEASE, STATUS = (
    "/psmeid/plant/sample",
    "/psmeid/trigger/release",
    "/psmeid/trigger/status",
)
REPO = Path(__file__).resolve().parents[2]


def _sample_from(res: object, k: int, period_ns: int, state: int) -> bytes:
    msg = plant_sample(k, period_ns=period_ns, state=state)
    for name in FLOAT_FIELDS:
        setattr(msg, name, float(getattr(res, name)[k]))
    msg.switch_released = bool(res.switch_released[k])
    return cdr(msg)


def test_offline_run_round_trips_and_summarizes(tmp_path: Path) -> None:
    params = PlantParams(t_end=0.002)
    res = simulate(params)
    n = res.t.size
    bag = tmp_path / "sim"
    with BagWriter(bag) as w:
        w.add_topic(SAMPLE, PS, offered_qos_profiles=[make_qos(reliable=True, depth=4096)])
        for k in range(n):
            state = 1 if k == n - 1 else 0
            w.write(SAMPLE, _sample_from(res, k, params.sample_period_ns, state), k * 10_000)
    run = read_run(bag)
    assert run.n_samples == n and run.complete and not run.faulted
    np.testing.assert_array_equal(run.sample_index, np.arange(n))
    np.testing.assert_allclose(run.t, res.t, rtol=0, atol=1e-15)
    for name in ("tip_acceleration", "tip_velocity", "wave_force", "damper_force", "local_error"):
        np.testing.assert_array_equal(getattr(run, name), getattr(res, name))
    np.testing.assert_array_equal(run.switch_released, res.switch_released)
    # the analysis takes a bag run like an offline one given the same samples (the offline
    # run without its step history, which a bag does not carry)
    a = summarize(params, {"psmeid": run}, release_times={"psmeid": res.release_time})
    sampled = dataclasses.replace(res, step_t=None, step_tip_acceleration=None)
    b = summarize(params, {"psmeid": sampled}, release_times={"psmeid": res.release_time})
    # (times from integer-ns stamps differ from k * period in the last bit only)
    assert a["runs"]["psmeid"] == pytest.approx(b["runs"]["psmeid"], rel=1e-12, abs=1e-15)
    # and the band-limited peak from the samples is the step history's within 0.005
    c = summarize(params, {"psmeid": res}, release_times={"psmeid": res.release_time})
    band = "max_abs_tip_acc_band_m_s2"
    assert a["runs"]["psmeid"][band] == pytest.approx(c["runs"]["psmeid"][band], rel=0.005)


def test_release_status_clock_duplicates(tmp_path: Path) -> None:
    bag = tmp_path / "b"
    with BagWriter(bag) as w:
        w.add_topic(SAMPLE, PS)
        w.add_topic(RELEASE, RC)
        w.add_topic(STATUS, TSTAT)
        w.add_topic("/clock", "rosgraph_msgs/msg/Clock")
        for k in range(40):
            w.write(SAMPLE, cdr(plant_sample(k, released=k >= 31, state=2 if k == 39 else 0)), k)
            w.write(STATUS, cdr(trigger_status(k, 0)), k)
            w.write("/clock", cdr(clock(k * 10_000)), k)
        w.write(SAMPLE, cdr(plant_sample(5)), 5)  # a repeated index is dropped
        w.write(RELEASE, cdr(release_command(30, 2, 28)), 30)
    run = read_run(bag / "b_0.mcap")
    assert run.n_samples == 40 and run.duplicates == 1
    assert run.faulted and not run.complete
    assert run.release_applied_sample == 30
    (rel,) = run.releases
    assert (rel.answers_sample, rel.detection_sample, rel.delay_samples) == (30, 2, 28)
    assert rel.stamp_ns == 300_000 and rel.detection_stamp_ns == 20_000
    assert run.status is not None and run.status.sample_index.tolist() == list(range(40))
    assert run.clock_ns.tolist() == [k * 10_000 for k in range(40)]
    assert run.topic_counts[SAMPLE] == 41


def test_reader_errors_are_clear(tmp_path: Path) -> None:
    with pytest.raises(BagError, match="does not exist"):
        read_run(tmp_path / "missing")
    empty = tmp_path / "empty"
    BagWriter(empty).close()
    with pytest.raises(BagError, match="no message on /psmeid/plant/sample"):
        read_run(empty)
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all")
    with pytest.raises(BagError, match="cannot be read"):
        read_run(junk)


@pytest.mark.parametrize("little", [True, False])
@pytest.mark.parametrize("frame_id", ["", "hull", "a-longer-frame-id"])
def test_cdr_fields_without_decoding(little: bool, frame_id: str) -> None:
    data = cdr(plant_sample(12345, period_ns=7, state=2, frame_id=frame_id), little_endian=little)
    assert stamp_ns(data) == 12345 * 7
    assert plant_sample_index_state(data) == (12345, 2)
    assert plant_sample_state(data) == 2
    assert header_u64(data) == 12345
    status = cdr(trigger_status(77, 1), little_endian=little)
    assert header_u64(status) == 77
    assert stamp_ns(cdr(clock(3 * 10**9 + 5), little_endian=little)) == 3 * 10**9 + 5
    with pytest.raises(BagError):
        stamp_ns(data[:6])
    with pytest.raises(BagError):
        plant_sample_index_state(data[:30])
    with pytest.raises(BagError):
        plant_sample_state(data[:30])


def test_plant_state_fast_path_reads_the_suites_own_layout() -> None:
    """The one-byte read of the packed (little-endian, empty frame_id) layout agrees with
    the full unpacking for every state."""
    for state in range(256):
        data = pack_plant_sample(5, 9, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, True, 1e-9, state)
        assert plant_sample_state(data) == unpack_plant_sample(data)[11] == state


def test_packed_messages_decode_with_rosbags() -> None:
    ts = suite_typestore()
    values = (0.1, -0.2, 94.5, 67.75, 41.0, 15.5, 2.8, True, 5.8e-9, 1)
    raw = pack_plant_sample(1_230_000_000 + 45, 123, *values)
    msg = ts.deserialize_cdr(raw, PS)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1, 230_000_045)
    assert msg.header.frame_id == "" and msg.sample_index == 123
    got = (
        msg.tip_displacement,
        msg.tip_velocity,
        msg.tip_acceleration,
        msg.wave_force,
        msg.damper_force,
        msg.spring_force,
        msg.damper_velocity,
        msg.switch_released,
        msg.local_error,
        msg.plant_state,
    )
    assert got == values
    assert raw == cdr(msg)  # rosbags writes the same bytes (zero padding)
    assert unpack_plant_sample(raw) == (1_230_000_045, 123, *values)
    status = pack_trigger_status(70_000, 7, 2, 3.5, 2, 0, 4, 2**64 - 1)
    smsg = ts.deserialize_cdr(status, TSTAT)
    assert (smsg.sample_index, smsg.state, smsg.detector_value) == (7, 2, 3.5)
    assert (smsg.debounce_count, smsg.delay_remaining, smsg.faults) == (2, 0, 4)
    assert smsg.release_free_until == 2**64 - 1
    assert status == cdr(smsg) and status_index_state(status) == (7, 2, 2**64 - 1)
    assert ts.deserialize_cdr(pack_clock(3 * 10**9 + 1), "rosgraph_msgs/msg/Clock").clock.sec == 3
    release = pack_release_command(2 * 10**9 + 30_000, 31, 3, 2 * 10**9 + 30_000, 28, 2.8e-4)
    rmsg = ts.deserialize_cdr(release, RC)
    assert (rmsg.header.stamp.sec, rmsg.header.stamp.nanosec, rmsg.header.frame_id) == (
        2,
        30_000,
        "",
    )
    assert (rmsg.answers_sample, rmsg.detection_sample, rmsg.delay_samples) == (31, 3, 28)
    assert (rmsg.detection_stamp.sec, rmsg.detection_stamp.nanosec, rmsg.delay) == (
        2,
        30_000,
        2.8e-4,
    )
    assert release == cdr(rmsg)  # the bytes rosbags (and Fast DDS) carry: zero padding


@pytest.mark.parametrize("little", [True, False])
def test_unpack_any_frame_id_and_byte_order(little: bool) -> None:
    msg = plant_sample(99, period_ns=10_000, released=True, state=2, frame_id="hull_frame")
    fields = unpack_plant_sample(cdr(msg, little_endian=little))
    assert fields[:2] == (990_000, 99) and fields[4] == -99.0 and fields[9] is True
    assert fields[11] == 2
    status = cdr(trigger_status(41, 1), little_endian=little)
    assert status_index_state(status) == (41, 1, 71)


def test_killed_writer_loses_at_most_its_open_chunk(tmp_path: Path) -> None:
    """A writer killed before close: the complete chunks are on disk and readable.

    The open chunk is left as a chunk header with the writer's placeholder length
    (2**64 - 1), which the mcap library refuses (record length limit); a file cut at a
    record boundary ends in EndOfFile instead.
    """
    bag = tmp_path / "crash"
    script = textwrap.dedent(
        f"""
        import os, sys
        sys.path.insert(0, {str(REPO)!r})
        from psmeid_ros.bag import BagWriter
        from tests.bag.conftest import PS, cdr, plant_sample
        w = BagWriter({str(bag)!r}, chunk_size=4096)
        w.add_topic("/psmeid/plant/sample", PS)
        for k in range(500):
            w.write("/psmeid/plant/sample", cdr(plant_sample(k)), k * 10_000)
        os.kill(os.getpid(), 9)
        """
    )
    proc = subprocess.run([sys.executable, "-c", script], check=False, timeout=60)
    assert proc.returncode == -9
    assert not (bag / "metadata.yaml").exists()
    got = []
    with (bag / "crash_0.mcap").open("rb") as f:
        reader = NonSeekingReader(f, validate_crcs=True)
        with pytest.raises((EndOfFile, RecordLengthLimitExceeded)):
            for _, _, message in reader.iter_messages(log_time_order=False):
                got.append(message.log_time)
    record = 31 + 101  # message record overhead + one PlantSample
    assert got == [k * 10_000 for k in range(len(got))]
    assert len(got) >= 500 - 4096 // record - 1
    scan = scan_mcap(bag / "crash_0.mcap")
    assert any("unfinished Chunk record" in p for p in scan.problems), scan.problems
    # the unfinished chunk streams to disk as it fills: repair keeps its complete records
    if scan.unfinished_at is None:  # nothing complete of it on disk yet
        assert [d.reason for d in scan.dropped] == [
            "unfinished (its writer stopped before closing it)"
        ]
    else:
        assert scan.dropped == [] and scan.salvaged > 0
    played = BagPlayback(bag)  # replay plays the closed chunks and names the repair
    assert [m.log_time_ns for m in played.messages()] == [k * 10_000 for k in range(len(got))]
    if scan.unfinished_at is not None:
        (problem,) = played.problems
        assert "unfinished chunk" in problem.what and "psmeid bag repair" in problem.what
    fixed = tmp_path / "fixed"
    report = repair_bag(bag, fixed)
    with AnyReader([fixed]) as anyreader:  # an independent reader
        kept = [t for _, t, _ in anyreader.messages()]
    assert kept == [k * 10_000 for k in range(len(got) + scan.salvaged)]
    assert report.messages_recovered == len(kept) <= 500
    assert 500 - len(kept) <= 4096 // record + 1  # what never reached the OS: < 1 chunk


def test_pure_modules_do_not_import_rclpy() -> None:
    code = (
        "import sys; import psmeid_ros.bag, psmeid_ros.bag.reader, psmeid_ros.interfaces.topics, "
        "psmeid_ros.params.nodes, psmeid_ros.ros.launch, psmeid_ros.tools.run; "
        "print(json.dumps(sorted(m for m in sys.modules if m.startswith('rclpy'))))"
    )
    out = subprocess.run(
        [sys.executable, "-c", "import json; " + code],
        check=True,
        capture_output=True,
        text=True,
        timeout=60,
        env={**os.environ, "PYTHONPATH": str(REPO)},
    )
    assert json.loads(out.stdout.strip().splitlines()[-1]) == []
