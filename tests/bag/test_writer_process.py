"""WriterProcess: the bag written by a child process is the bag BagWriter writes.

Bags are read back with rosbags' AnyReader and the ``mcap`` reader (CRCs checked), not with
the writer. The child's own failure modes are provoked for real: an invalid log time, a
bag that exists, a logger killed with SIGKILL, signals sent to the child.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader

from psmeid_ros.bag import BagWriter, make_qos
from psmeid_ros.bag.cdr import pack_plant_batch, unbatch_plant_batch, unpack_plant_batch
from psmeid_ros.bag.writer_process import WriterProcess
from psmeid_ros.errors import BagError
from tests.bag.conftest import CLK, TSTAT, cdr, clock, trigger_status

BATCH, SAMPLE, STATUS, CLOCK = (
    "/psmeid/plant/samples",
    "/psmeid/logger/sample",
    "/psmeid/trigger/status",
    "/clock",
)
PSB, PS = "psmeid_msgs/msg/PlantSampleBatch", "psmeid_msgs/msg/PlantSample"
Q = [make_qos(reliable=True, depth=4096)]


def _batches(n_batches: int, size: int) -> list[bytes]:
    rng = np.random.default_rng(7)
    out = []
    for b in range(n_batches):
        first = b * size
        states = np.zeros(size, dtype=np.uint8)
        if b == n_batches - 1:
            states[-1] = 1  # FINISHED
        out.append(
            pack_plant_batch(
                first * 10_000,
                first,
                10_000,
                rng.normal(size=(size, 7)),
                rng.random(size),
                np.arange(first, first + size) > 40,
                states,
            )
        )
    return out


def _write(w: BagWriter | WriterProcess, batches: list[bytes]) -> None:
    """The logger's sequence: topics, then per poll batches (with copies), status, clock."""
    w.add_topic(BATCH, PSB, offered_qos_profiles=Q)
    w.add_topic(SAMPLE, PS, offered_qos_profiles=Q)
    w.add_topic(STATUS, TSTAT, offered_qos_profiles=Q)
    w.add_topic(CLOCK, CLK, offered_qos_profiles=[make_qos(reliable=False, depth=1)])
    for i in range(0, len(batches), 5):
        poll = batches[i : i + 5]
        stamps = [unpack_plant_batch(d).stamp_ns for d in poll]
        if isinstance(w, WriterProcess):
            n = sum(unpack_plant_batch(d).count for d in poll)
            w.write_plant_batches(BATCH, poll, stamps, SAMPLE, n)
        else:
            w.write_batch(BATCH, poll, stamps)
            for d in poll:
                copies, ts = unbatch_plant_batch(unpack_plant_batch(d))
                w.write_batch(SAMPLE, copies, ts)
        last = [unpack_plant_batch(d) for d in poll]
        ks = [b.first_sample_index + b.count - 1 for b in last]
        w.write_batch(STATUS, [cdr(trigger_status(k, 0)) for k in ks], [k * 10_000 for k in ks])
        w.write_batch(CLOCK, [cdr(clock(k * 10_000)) for k in ks], [k * 10_000 for k in ks])
        if i == 10:
            w.flush()
    w.close()


def _read(bag: Path) -> list[tuple[str, int, bytes]]:
    with AnyReader([bag]) as reader:
        return [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]


def test_the_child_writes_the_bag_the_node_writer_writes(tmp_path: Path) -> None:
    batches = _batches(40, 20)
    _write(BagWriter(tmp_path / "node"), batches)
    proc = WriterProcess(tmp_path / "proc", custom_data={"psmeid.params": "{}"})
    _write(proc, batches)
    node, child = _read(tmp_path / "node"), _read(tmp_path / "proc")
    assert len(node) == 40 + 800 + 2 * 40
    assert sorted(child) == sorted(node)
    # the copies are in the bag as PlantSample, one per sample, stamped per sample
    copies = [m for m in child if m[0] == SAMPLE]
    assert [t for _, t, _ in copies] == [k * 10_000 for k in range(800)]
    # the counts the logger reports are the bag's own
    assert proc.topics == {BATCH: 40, SAMPLE: 800, STATUS: 40, CLOCK: 40}
    info = yaml.safe_load((tmp_path / "proc" / "metadata.yaml").read_text())
    info = info["rosbag2_bagfile_information"]
    assert info["message_count"] == proc.message_count == 920
    assert info["custom_data"] == {"psmeid.params": "{}"}
    with (tmp_path / "proc" / "proc_0.mcap").open("rb") as f:
        assert sum(1 for _ in make_reader(f, validate_crcs=True).iter_messages()) == 920


def test_an_existing_bag_is_refused_as_by_the_node_writer(tmp_path: Path) -> None:
    BagWriter(tmp_path / "run").close()
    before = sorted(p.name for p in (tmp_path / "run").iterdir())
    with pytest.raises(BagError) as node:
        BagWriter(tmp_path / "run")
    with pytest.raises(BagError) as child:
        WriterProcess(tmp_path / "run")
    assert str(child.value) == str(node.value)
    assert sorted(p.name for p in (tmp_path / "run").iterdir()) == before


def test_a_write_error_reaches_the_logger_and_the_bag_stays_readable(tmp_path: Path) -> None:
    w = WriterProcess(tmp_path / "run")
    w.add_topic(STATUS, TSTAT, offered_qos_profiles=Q)
    w.write_batch(STATUS, [cdr(trigger_status(k, 0)) for k in range(10)], list(range(10)))
    w.write_batch(STATUS, [cdr(trigger_status(10, 0))], [-5])  # not a valid log time
    with pytest.raises(BagError, match=r"log time -5 ns .* invalid"):
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:  # raised by the first call after it arrived
            w.flush()
            time.sleep(0.01)
    with pytest.raises(BagError, match="log time -5"):
        w.close()
    assert [t for _, t, _ in _read(tmp_path / "run")] == list(range(10))


_KILLED = textwrap.dedent(
    """
    import os, signal, sys
    from psmeid_ros.bag.writer_process import WriterProcess
    from tests.bag.conftest import TSTAT, cdr, trigger_status
    w = WriterProcess(sys.argv[1])
    w.add_topic("/psmeid/trigger/status", TSTAT)
    for k in range(100):
        w.write_batch("/psmeid/trigger/status", [cdr(trigger_status(k, 0))], [k * 10_000])
    print(w.pid, flush=True)
    os.kill(os.getpid(), signal.SIGKILL)
    """
)


def _wait_gone(pid: int, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while Path(f"/proc/{pid}").exists():
        stat = Path(f"/proc/{pid}/stat").read_text() if Path(f"/proc/{pid}/stat").exists() else ""
        if stat.split(") ")[-1].startswith("Z"):  # a zombie: it has exited
            return
        assert time.monotonic() < deadline, f"writer process {pid} still running"
        time.sleep(0.02)


def test_a_logger_killed_with_sigkill_leaves_a_readable_bag(tmp_path: Path) -> None:
    repo = Path(__file__).resolve().parents[2]
    out = subprocess.run(
        [sys.executable, "-c", _KILLED, str(tmp_path / "run")],
        check=False,
        capture_output=True,
        text=True,
        cwd=repo,
        timeout=60,
    )
    assert out.returncode == -signal.SIGKILL
    _wait_gone(int(out.stdout.split()[0]))
    got = _read(tmp_path / "run")
    assert [t for _, t, _ in got] == [k * 10_000 for k in range(100)]
    assert (tmp_path / "run" / "metadata.yaml").exists()


def test_the_child_outlives_sigint_and_sigterm_until_the_logger_closes(tmp_path: Path) -> None:
    w = WriterProcess(tmp_path / "run")
    w.add_topic(STATUS, TSTAT, offered_qos_profiles=Q)
    w.write_batch(STATUS, [cdr(trigger_status(0, 0))], [0])
    for sig in (signal.SIGINT, signal.SIGTERM):  # Ctrl-C and a launcher's stop reach it too
        os.kill(w.pid, sig)
    time.sleep(0.2)
    w.write_batch(STATUS, [cdr(trigger_status(1, 0))], [10_000])
    w.close()
    assert [t for _, t, _ in _read(tmp_path / "run")] == [0, 10_000]
    assert w.returncode == 0


def test_a_child_killed_mid_run_leaves_a_closed_bag_of_what_it_wrote(tmp_path: Path) -> None:
    """SIGKILL to the writer child while it writes: the logger's next call raises one
    BagError naming the kill, and close() seals the bag in place: every CRC checks
    (mcap reader), rosbags reads it, and it holds a gapless prefix of what was handed
    over (the records of the chunk the child was filling included, as far as complete)."""
    # (not a bound on what is lost: the pipe's content dies with the child)
    from psmeid_ros.bag.check import bag_problems

    w = WriterProcess(tmp_path / "run", chunk_size=4096)
    w.add_topic(STATUS, TSTAT, offered_qos_profiles=Q)
    k = 0
    for _ in range(40):  # several chunks, the last one open
        w.write_batch(
            STATUS,
            [cdr(trigger_status(j, 0)) for j in range(k, k + 25)],
            [j * 10_000 for j in range(k, k + 25)],
        )
        k += 25
    w.flush()
    w.write_batch(
        STATUS,
        [cdr(trigger_status(j, 0)) for j in range(k, k + 10)],
        [j * 10_000 for j in range(k, k + 10)],
    )
    k += 10
    os.kill(w.pid, signal.SIGKILL)
    # raised by the first call after the child has died (all its threads: the main
    # thread shows as a zombie while another one still ends)
    with pytest.raises(BagError, match=r"bag writer process \(pid \d+\) .* killed by SIGKILL"):
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            w.write_batch(STATUS, [cdr(trigger_status(k, 0))], [k * 10_000])
            k += 1
            time.sleep(0.01)
    with pytest.raises(BagError, match=r"killed by SIGKILL; the bag is closed with the (\d+) "):
        w.close()
    got = _read(tmp_path / "run")
    with (tmp_path / "run" / "run_0.mcap").open("rb") as f:
        checked = [m.log_time for _, _, m in make_reader(f, validate_crcs=True).iter_messages()]
    assert sorted(checked) == [t for _, t, _ in got]
    assert 0 < len(got) <= k  # what was still in the pipe is lost with the child
    assert [t for _, t, _ in got] == [j * 10_000 for j in range(len(got))]
    _, problems = bag_problems(tmp_path / "run")
    assert problems == []
