"""The tools' matrix: bags from other writers, one judgement of a bag, full disks, bounds,
YAML aliases, Dask clusters that go away; each case through the real entry point.

Every case asserts exactly its exit status, no traceback on stderr, and one line there
(``psmeid: error: ...`` for a refusal, or the one ``psmeid: note:`` a use names).
"""

from __future__ import annotations

import contextlib
import functools
import io
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import pytest
import yaml

from psmeid_ros.bag.check import bag_problems, holds_no_sample, run_parameters_record
from psmeid_ros.bag.scan import scan_mcap
from psmeid_ros.cli import main
from tests.bags.conftest import bag_path
from tests.ros.conftest import PARAMS


def _cli(argv: list[str]) -> tuple[int, str, str]:
    """``main(argv)`` in this process: (exit status, stdout, stderr); an exception out of
    it fails the test (a traceback)."""
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


def _lines(err: str) -> list[str]:
    """stderr's lines, without the raw-peak convergence note (a note on the model's
    convergence every peak table carries, not about the case)."""
    return [
        ln
        for ln in err.splitlines()
        if ln.strip() and "do not converge in the number of modes" not in ln
    ]


def _refused(code: int, err: str, *, status: int = 2, says: str = "") -> str:
    assert "Traceback" not in err, err
    lines = _lines(err)
    assert code == status, (code, err)
    assert len(lines) == 1 and lines[0].startswith("psmeid: error: "), err
    assert says in lines[0], (says, lines[0])
    return lines[0]


# ------------------------------------------------------------------ bags of another writer
def rosbags_copy(src: Path, dest: Path, *, topics: set[str] | None = None) -> Path:
    """The bag ``src`` rewritten by ``rosbags.rosbag2.Writer`` (version 9, mcap) with the
    suite's message types and the same raw messages, but no run-parameter record."""
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import StoragePlugin, Writer

    with (
        AnyReader([src]) as reader,
        Writer(dest, version=9, storage_plugin=StoragePlugin.MCAP) as w,
    ):
        conns = {}
        for c in reader.connections:
            if topics is not None and c.topic not in topics:
                continue
            conns[c.id] = w.add_connection(
                c.topic,
                c.msgtype,
                msgdef=c.msgdef.data,
                rihs01=c.digest,
                serialization_format="cdr",
                offered_qos_profiles=c.ext.offered_qos_profiles,
            )
        for c, t, raw in reader.messages():
            if c.id in conns:
                w.write(conns[c.id], t, raw)
    return dest


@pytest.fixture(scope="module")
def foreign(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    tmp = tmp_path_factory.mktemp("foreign")
    return {name: rosbags_copy(bag_path(name), tmp / f"rb-{name}") for name in ("none", "psmeid")}


def test_bags_without_parameters_are_refused_or_read_with_params(
    foreign: dict[str, Path], tmp_path: Path
) -> None:
    """compare and trigger-test refuse a bag without a run-parameter record in one line
    saying what its data give; with --params they use the file, the damper type from the
    data (a no-damper bag is never labelled psmeid), and say so in one note line."""
    nodamp = foreign["none"]
    assert scan_mcap(nodamp).metadata.get("psmeid.custom_data") is None
    for argv in (["compare", str(nodamp)], ["trigger-test", str(nodamp), "--no-perturb"]):
        line = _refused(*_cli(argv)[::2], says="holds no run parameters")
        assert "--params FILE" in line and "damper none" in line and "sample period 10 us" in line
    code, out, err = _cli(["compare", str(nodamp), "--params", str(PARAMS), "--json"])
    assert code == 0 and "Traceback" not in err
    notes = _lines(err)
    assert len(notes) == 1 and notes[0].startswith("psmeid: note: "), err
    assert "damper 'none' from the bag's data" in notes[0]
    row = json.loads(out)["runs"]["rb-none"]
    assert row["damper"] == "none", row  # not the file's psmeid
    assert row["release_time_s"] is None and row["final_damper_velocity_m_s"] is None, row
    # a PSMEID bag: the damper type from the data is the file's, no override said
    code, out, err = _cli(["compare", str(foreign["psmeid"]), "--params", str(PARAMS), "--json"])
    assert code == 0 and json.loads(out)["runs"]["rb-psmeid"]["damper"] == "psmeid"
    assert "from the bag's data" not in err
    # a file whose sample rate the stamps contradict is refused
    other = tmp_path / "fast.yaml"
    other.write_text("/**:\n  ros__parameters:\n    sample_rate: 200000.0\n")
    _refused(*_cli(["compare", str(nodamp), "--params", str(other)])[::2], says="sample rate")


def test_one_source_of_the_run_parameters(tmp_path: Path) -> None:
    """The run's parameters come from the record inside the .mcap; a metadata.yaml that
    says otherwise is named in one line (replay prints it), never used."""
    bag = shutil.copytree(bag_path("psmeid"), tmp_path / "edited")
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())
    info = meta["rosbag2_bagfile_information"]
    params = json.loads(info["custom_data"]["psmeid.params"])
    params["t_end"] = 0.005
    info["custom_data"]["psmeid.params"] = json.dumps(params)
    (bag / "metadata.yaml").write_text(yaml.safe_dump(meta))
    mapping, note = run_parameters_record(scan_mcap(bag), bag)
    assert mapping is not None and mapping["t_end"] == pytest.approx(0.01)
    assert note is not None and "(t_end)" in note and "the .mcap's are used" in note
    assert run_parameters_record(scan_mcap(bag_path("psmeid")), bag_path("psmeid"))[1] is None


# ------------------------------------------------------------------ one judgement of a bag
def _variants(tmp: Path) -> dict[str, Path]:
    good = bag_path("psmeid")
    out: dict[str, Path] = {}

    def edit(name: str, change: object) -> None:
        d = shutil.copytree(good, tmp / name)
        meta = d / "metadata.yaml"
        if callable(change):
            change(d, meta)
        out[name] = d

    edit("empty-metadata", lambda d, m: m.write_text(""))
    edit("missing-mcap", lambda d, m: m.write_text(m.read_text().replace("_0.mcap", "_9.mcap")))
    edit(
        "sqlite3",
        lambda d, m: m.write_text(
            m.read_text().replace("storage_identifier: mcap", "storage_identifier: sqlite3")
        ),
    )
    edit(
        "version-99", lambda d, m: m.write_text(m.read_text().replace("version: 9", "version: 99"))
    )
    return out


def test_bag_info_text_and_json_are_the_readers_judgement(tmp_path: Path) -> None:
    """bag info (text and --json) is not intact, exit 1, for every bag the readers refuse;
    the readers refuse each in one line; a good bag is intact in all three."""
    for name, bag in _variants(tmp_path).items():
        code, out, err = _cli(["bag", "info", str(bag)])
        assert code == 1 and "state:     intact" not in out and not err, (name, out, err)
        code, out, err = _cli(["bag", "info", "--json", str(bag)])
        facts = json.loads(out)
        assert code == 1 and facts["intact"] is False and facts["problems"], (name, out)
        _refused(*_cli(["trigger-test", str(bag), "--no-perturb"])[::2])
        assert bag_problems(bag)[1], name
    code, out, _ = _cli(["bag", "info", "--json", str(bag_path("psmeid"))])
    assert code == 0 and json.loads(out)["intact"] is True


def test_an_intact_bag_without_plant_samples_is_said_to_be_so(tmp_path: Path) -> None:
    """The launcher's line for a bag with no plant sample says what the bag holds when it
    is intact (not "not readable"), and nothing for a damaged one."""
    clock_only = rosbags_copy(bag_path("psmeid"), tmp_path / "clock", topics={"/clock"})
    from tests.reliability.conftest import raw_messages

    n = len(raw_messages(clock_only)["/clock"])  # the mcap library's count
    said = holds_no_sample(clock_only)
    assert said == f"holds {n} message(s) (/clock {n}) and no plant sample", said
    assert holds_no_sample(bag_path("psmeid")) is None


# ------------------------------------------------------------------ full disks
def _limited(argv: list[str], limit: int = 4 * 1024) -> subprocess.CompletedProcess[str]:
    """The command line with files limited to ``limit`` bytes (RLIMIT_FSIZE: a write past
    it fails with EFBIG, the path a full disk, ENOSPC, takes)."""
    import resource

    def cap() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return subprocess.run(
        [sys.executable, "-m", "psmeid_ros.cli", *argv],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
        preexec_fn=cap,
        env={**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])},
    )


@pytest.mark.parametrize(
    "argv",
    [
        ["sweep", "--param", "damper_mass_ratio", "--values", "0.01", "0.02", "--no-progress"],
        ["compare", str(bag_path("psmeid")), str(bag_path("none"))],
        ["convergence", "--modes", "3", "4", "--elements", "6", "8"],
    ],
    ids=["sweep", "compare", "convergence"],
)
def test_a_failed_write_is_one_line_and_leaves_nothing(argv: list[str], tmp_path: Path) -> None:
    out = tmp_path / "out"
    extra = ["--elements-study-modes", "3"] if argv[0] == "convergence" else []
    done = _limited([*argv, *extra, "--out", str(out)])
    line = _refused(done.returncode, done.stderr)
    assert line.startswith(f"psmeid: error: cannot write the output into '{out}'"), line
    assert "File too large" in line
    assert not out.exists()


def test_bag_repair_of_a_symlink_loop(tmp_path: Path) -> None:
    d = tmp_path / "loop"
    d.mkdir()
    (d / "loop_0.mcap").symlink_to(d / "loop_0.mcap")
    _refused(*_cli(["bag", "repair", str(d)])[::2], says="symlink loop")
    (tmp_path / "self").symlink_to(tmp_path / "self")
    _refused(*_cli(["bag", "info", str(tmp_path / "self")])[::2], says="symlink loop")


# ------------------------------------------------------------------ bounds and the FEM
@pytest.mark.parametrize(
    ("sets", "says"),
    [(["dt=1e-12"], "dt = 1e-12 s"), (["t_end=100"], "t_end = 100 s")],
)
def test_simulations_that_cannot_finish_are_refused_up_front(
    sets: list[str], says: str, tmp_path: Path
) -> None:
    argv = ["simulate", "--out", str(tmp_path / "s")]
    for s in sets:
        argv += ["--set", s]
    line = _refused(*_cli(argv)[::2], says=says)
    assert "300 s bound" in line and not (tmp_path / "s").exists()


def test_a_fine_mesh_simulates(tmp_path: Path) -> None:
    """200 elements (past the dense eigen-solution's range) run; the frequencies printed are
    the analytic pinned-free ones (to the 3 decimals printed)."""
    code, out, err = _cli(
        [
            "simulate",
            "--set",
            "n_elements=200",
            "--damper",
            "none",
            "--no-plot",
            "--out",
            str(tmp_path / "fine"),
        ]
    )
    assert code == 0 and "Traceback" not in err, err
    from psmeid_ros.model.beam import analytic_frequencies
    from psmeid_ros.params.physics import PlantParams

    p = PlantParams()
    said = [float(f) for f in out.splitlines()[0].removeprefix("modes [Hz]: ").split(", ")]
    exact = analytic_frequencies(p.EI, p.rho * p.area, p.L, 5)
    assert said == pytest.approx(list(exact), rel=1e-5, abs=1e-3), out[:80]


# ------------------------------------------------------------------ one YAML reading
def test_yaml_anchors_and_aliases_are_refused_as_rcl_does(tmp_path: Path) -> None:
    f = tmp_path / "alias.yaml"
    f.write_text("/**:\n  ros__parameters:\n    m_w: &w 0.2\n    sensor_noise_force: *w\n")
    for verb in (["simulate"], ["sweep", "--param", "x_d", "--values", "0.3"]):
        _refused(
            *_cli([*verb, "--params", str(f), "--out", str(tmp_path / "o")])[::2],
            says="YAML anchors (&w) are not supported",
        )
    _refused(
        *_cli(["simulate", "--set", "m_w=&a 0.2", "--out", str(tmp_path / "o")])[::2],
        says="anchors or aliases",
    )
    assert not (tmp_path / "o").exists()


# ------------------------------------------------------------------ Dask
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextlib.contextmanager
def _dask(
    workers: int,
) -> Iterator[tuple[str, subprocess.Popen[bytes], list[subprocess.Popen[bytes]]]]:
    """A real scheduler and ``workers`` nanny-less workers, each its own process."""
    bindir = Path(sys.executable).parent
    port = _free_port()
    addr = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])}
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "env": env}
    sched = subprocess.Popen(
        [
            str(bindir / "dask"),
            "scheduler",
            "--host",
            "127.0.0.1",
            "--port",
            str(port),
            "--no-dashboard",
        ],
        **quiet,  # type: ignore[arg-type]
    )
    procs = []
    try:
        deadline = time.monotonic() + 60
        while True:
            with contextlib.suppress(OSError), socket.create_connection(("127.0.0.1", port), 1):
                break
            assert time.monotonic() < deadline, "the scheduler did not start"
            time.sleep(0.2)
        procs = [
            subprocess.Popen(
                [
                    str(bindir / "dask"),
                    "worker",
                    addr,
                    "--nthreads",
                    "1",
                    "--no-nanny",
                    "--no-dashboard",
                ],
                **quiet,  # type: ignore[arg-type]
            )
            for _ in range(workers)
        ]
        yield addr, sched, procs
    finally:
        for p in [*procs, sched]:
            if p.poll() is None:
                p.kill()
            p.wait(timeout=30)


def _finished_tasks(dask_scheduler: object) -> int:
    """Tasks whose results the scheduler holds (run on the scheduler)."""
    tasks = getattr(dask_scheduler, "tasks", {})
    return sum(1 for t in tasks.values() if t.state == "memory")


def test_dask_address_that_no_command_can_reach() -> None:
    _refused(
        *_cli(["sweep", "--param", "x_d", "--values", "0.3", "--scheduler", "inproc://nothing"])[
            ::2
        ],
        says="--scheduler",
    )


def test_dask_cluster_lost_mid_sweep_keeps_the_rows(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Workers killed mid-sweep (the scheduler left with none: the wait is bounded), then
    a scheduler killed mid-sweep: one line, exit 3, the rows computed kept in a
    ``.partial.csv``; never a traceback."""
    from psmeid_ros.analysis import executors

    monkeypatch.setattr(executors, "NO_WORKER_TIMEOUT", 3.0)
    monkeypatch.setattr(
        executors, "make_runner", functools.partial(executors.make_runner, chunk_size=4)
    )
    values = [f"{0.004 + 0.001 * i:.3f}" for i in range(40)]
    for kill in ("workers", "scheduler"):
        out = tmp_path / kill
        with _dask(1) as (addr, sched, workers):
            victims = workers if kill == "workers" else [sched]
            csv = out / ".psmeid-wait"  # (never written: the killer waits on the first rows)

            def killer(addr: str, victims: list[subprocess.Popen[bytes]]) -> None:
                """Kill once the scheduler holds 3 finished tasks (at most 60 s on)."""
                from distributed import Client

                with Client(addr, timeout=30, set_as_default=False) as watch:
                    deadline = time.monotonic() + 60
                    while time.monotonic() < deadline:
                        held = watch.run_on_scheduler(_finished_tasks)
                        if held >= 3:
                            break
                        time.sleep(0.1)
                    for v in victims:
                        v.send_signal(signal.SIGKILL)

            threading.Thread(target=killer, args=(addr, victims), daemon=True).start()
            started = time.monotonic()
            code, _, err = _cli(
                [
                    "sweep",
                    "--param",
                    "damper_mass_ratio",
                    "--values",
                    *values,
                    "--no-progress",
                    "--no-plot",
                    "--scheduler",
                    addr,
                    "--out",
                    str(out),
                ]
            )
            took = time.monotonic() - started
        line = _refused(code, err, status=3)
        assert ("no worker for 3 s" if kill == "workers" else "lost the Dask scheduler") in line
        assert took < 90, took
        assert not csv.exists()
        # the values whose runs came back before the kill are kept, and only those
        partial = out / "damper_mass_ratio.partial.csv"
        assert "computed value(s) are in" in line, line
        rows = partial.read_text().splitlines()
        kept = int(line.split(" of 40 sweep values computed")[0].rsplit("; ", 1)[-1])
        assert 3 <= kept < len(values) and len(rows) == 1 + 2 * kept, (kept, len(rows))
        assert not (out / "damper_mass_ratio.csv").exists()
        print(f"\n{kill}: {line} ({took:.1f} s)")


# ------------------------------------------------------------------ replay
def _flip_in_summary(src: Path, dest: Path) -> Path:
    """``src`` with one bit flipped inside its summary section (its CRC then fails)."""
    import struct

    d = shutil.copytree(src, dest)
    mcap = next(d.glob("*.mcap"))
    data = bytearray(mcap.read_bytes())
    footer = len(data) - 8 - (1 + 8 + 20)  # opcode, length, two offsets, CRC; the magic
    (summary_start,) = struct.unpack_from("<Q", data, footer + 9)
    data[summary_start + 30] ^= 0x01
    mcap.write_bytes(bytes(data))
    return d


def test_replay_judges_a_bag_as_the_readers_do(ros_env: dict[str, str], tmp_path: Path) -> None:
    """replay refuses a bag whose summary fails its CRC (exit 2, one line, nothing played);
    of a bag whose metadata.yaml gives another t_end it judges coverage from the .mcap's
    record and names the disagreement in one warning."""
    from tests.ros.conftest import psmeid

    flipped = _flip_in_summary(bag_path("psmeid"), tmp_path / "flipped")
    assert scan_mcap(flipped).summary == "damaged"
    fast = ["--rate", "100", "--delay", "0", "--ack-timeout", "0"]
    proc = psmeid(["replay", str(flipped), *fast], ros_env, timeout=90)
    _refused(proc.returncode, proc.stderr, says="the summary section fails its CRC check")
    assert proc.stdout == ""

    edited = shutil.copytree(bag_path("psmeid"), tmp_path / "edited")
    meta = yaml.safe_load((edited / "metadata.yaml").read_text())
    custom = meta["rosbag2_bagfile_information"]["custom_data"]
    params = json.loads(custom["psmeid.params"])
    params["t_end"] = 0.005
    custom["psmeid.params"] = json.dumps(params)
    (edited / "metadata.yaml").write_text(yaml.safe_dump(meta))
    proc = psmeid(["replay", str(edited), *fast, "--json"], ros_env, timeout=90)
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr
    said = json.loads(proc.stdout)["coverage"]
    assert said == "the bag covers 0.000-10.000 ms of 0-10.000 ms (1001 of 1001 samples)"
    warned = [ln for ln in proc.stderr.splitlines() if "metadata.yaml gives other" in ln]
    assert len(warned) == 1 and "(t_end)" in warned[0], proc.stderr
