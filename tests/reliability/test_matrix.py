"""A generated matrix of bad inputs, each through the real entry point, counted.

Every case is a command line built from the cross product of commands x bad values (bad
parameter values from a file and from ``--set``, output paths the OS cannot take, bad
``--timeout`` and sweep grids, bags with a bad ``metadata.yaml``, bags that do not cover
their peak window, repaired bags missing a chunk). Each one runs
``psmeid_ros.cli.main`` in-process and is sorted into exactly one outcome:

- ``clear``: exit status 2, exactly one ``psmeid: error:`` line, and nothing written at
  its output path (or exit 1 from ``bag info`` with ``needs repair`` for a damaged bag);
- ``traceback``: any exception out of ``main`` (must stay 0);
- ``silent``: exit status 0 for a case that must be refused, or an accepted case whose
  output is not what it must be (must stay 0);
- ``ok``: a case that must succeed (``--partial``, ``F_w=measured``) and did, correctly.

The counts are printed and asserted: tried, clear, ok, traceback 0, silent 0.
"""

from __future__ import annotations

import io
import json
import shutil
from collections.abc import Callable
from contextlib import redirect_stderr, redirect_stdout
from dataclasses import dataclass
from pathlib import Path

import pytest

from psmeid_ros.cli import main
from tests.bags.conftest import bag_path
from tests.ros.conftest import PARAMS

COUNTS: dict[str, int] = {}


@dataclass
class Case:
    name: str
    argv: list[str]
    out: Path | None = None  # must not exist afterwards (refusals)
    expect: str = "clear"  # or "ok" (with ``check``), or "info" (bag info: exit 1)
    check: Callable[[str], bool] | None = None
    codes: tuple[int, ...] = (0,)  # exit statuses of an accepted case


def _run(case: Case) -> str:
    out, err = io.StringIO(), io.StringIO()
    try:
        with redirect_stdout(out), redirect_stderr(err):
            code = main(case.argv)
    except BaseException as exc:
        return f"traceback: {type(exc).__name__}: {str(exc)[:200]}"
    text, errors = out.getvalue(), err.getvalue()
    lines = [ln for ln in errors.splitlines() if ln.strip()]
    if case.expect == "ok":
        good = code in case.codes and (case.check is None or case.check(text))
        return "ok" if good else f"silent: exit {code}, {text[-300:]} {errors[-300:]}"
    if case.expect == "info":
        good = code == 1 and "needs repair" in text and not errors
        return "clear" if good else f"silent: exit {code}: {text[-300:]}"
    if code == 0:
        return f"silent: exit 0: {text[-200:]}"
    if code != 2 or len(lines) != 1 or not lines[0].startswith("psmeid: error: "):
        return f"unclear: exit {code}: {errors[-400:]}"
    if case.out is not None and case.out.exists():
        return f"half-written: {case.out} exists after: {lines[0]}"
    return "clear"


def _params_file(tmp: Path, name: str, body: str) -> Path:
    p = tmp / f"{name}.yaml"
    p.write_text("/**:\n  ros__parameters:\n" + body)
    return p


def _copy_bag(src: Path, dest: Path) -> Path:
    shutil.copytree(src, dest)
    return dest


def _cut_and_repair(tmp: Path, name: str, cut: int) -> Path:
    """The reference PSMEID bag cut at byte ``cut``, repaired (a cut at 150,190 bytes keeps
    0-5.37 ms)."""
    d = tmp / name
    d.mkdir()
    data = next(bag_path("psmeid").glob("*.mcap")).read_bytes()
    (d / f"{name}_0.mcap").write_bytes(data[:cut])
    assert main(["bag", "repair", str(d), "--out", str(tmp / f"{name}-repaired")]) == 0
    return tmp / f"{name}-repaired"


def _drop_middle_chunk(tmp: Path) -> Path:
    """The reference PSMEID bag with one bit flipped inside its second chunk, repaired:
    that chunk is dropped, the bag has a gap."""
    from mcap.reader import make_reader

    src = next(bag_path("psmeid").glob("*.mcap"))
    with src.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    chunk = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)[1]
    data = bytearray(src.read_bytes())
    data[chunk.chunk_start_offset + chunk.chunk_length // 2] ^= 0x10
    d = tmp / "flipped"
    d.mkdir()
    (d / "flipped_0.mcap").write_bytes(bytes(data))
    assert main(["bag", "repair", str(d), "--out", str(tmp / "flipped-repaired")]) == 0
    return tmp / "flipped-repaired"


def cases(tmp: Path) -> list[Case]:
    params = str(PARAMS)
    out: list[Case] = []
    # ---- bad parameter values, from a file and from --set, for every physics command
    deep = "[" * 2000 + "]" * 2000
    huge = "9" * 5000
    values = {
        "nested-2000-deep": deep,
        "5000-digit-int": huge,
        "5000-digit-negative": "-" + huge,
        "nan": ".nan",
        "peak-window-after-t-end": "[0.02, 0.03]",
    }
    for vname, text in values.items():
        key = "peak_window" if vname.startswith("peak") else "x_d"
        f = _params_file(tmp, f"{vname}-file", f"    {key}: {text}\n")
        for command in ("simulate", "sweep", "run"):
            target = tmp / f"{command}-{vname}"
            base = [command, "--out", str(target)]
            if command == "sweep":
                base += ["--param", "k_ps", "--values", "15000", "--no-plot"]
            out.append(Case(f"{command} file {vname}", [*base, "--params", str(f)], target))
            out.append(
                Case(
                    f"{command} --set {vname}",
                    [*base, "--params", params, "--set", f"{key}={text}"],
                    target,
                )
            )
    # ---- output paths the OS cannot take
    for pname, path in {
        "300-char-name": tmp / ("n" * 300),
        "4200-byte-path": Path(str(tmp) + "/d" * 2100),
    }.items():
        for command in ("simulate", "sweep", "run", "compare"):
            argv = [command, "--out", str(path)]
            if command == "sweep":
                argv += ["--param", "k_ps", "--values", "15000", "--no-plot"]
            if command == "compare":
                argv = ["compare", str(bag_path("psmeid")), "--out", str(path)]
            out.append(Case(f"{command} --out {pname}", argv, None))
        rep = ["bag", "repair", str(bag_path("psmeid")), "--out", str(path)]
        out.append(Case(f"bag repair --out {pname}", rep, None))
    # ---- run: bad --timeout (refused before any node starts)
    for t in ("0", "nan", "-1", "inf"):
        target = tmp / f"run-timeout-{t}"
        argv = ["run", "--params", params, "--out", str(target), "--timeout", t]
        out.append(Case(f"run --timeout {t}", argv, target))
    # ---- sweep: grids past the bound, a scheduler with --workers
    for n in ("0", "-1", "10001", "100000000", "1e400", "x"):
        target = tmp / f"sweep-range-{n}"
        argv = ["sweep", "--params", params, "--param", "x_d", "--range", "0.1", "0.5", n]
        out.append(Case(f"sweep --range N={n}", [*argv, "--out", str(target)], target))
    target = tmp / "sweep-scheduler-workers"
    argv = ["sweep", "--params", params, "--param", "x_d", "--values", "0.1"]
    argv += ["--scheduler", "tcp://127.0.0.1:1", "--workers", "2", "--out", str(target)]
    out.append(Case("sweep --scheduler with --workers", argv, target))
    # ---- sweep with F_w=measured: a documented value, must give the right numbers
    for noise in ("0", "0.5"):
        target = tmp / f"sweep-measured-{noise}"
        argv = ["sweep", "--params", params, "--param", "k_ps", "--values", "15000"]
        argv += ["--set", "F_w=measured", "--set", f"sensor_noise_force={noise}", "--no-plot"]
        out.append(
            Case(
                f"sweep F_w=measured noise {noise}",
                [*argv, "--out", str(target)],
                expect="ok",
                check=lambda text, t=target: _measured_row_is_right(t),
            )
        )
    # ---- bags with a bad metadata.yaml: readers refuse naming repair, info says so
    for mname, body in {
        "zeroed": b"\0" * 3000,
        "garbage": bytes(range(256)) * 8,
        "list-valued": b"- 1\n- 2\n",
        "no-fields": b"rosbag2_bagfile_information:\n  version: 9\n",
    }.items():
        bag = _copy_bag(bag_path("psmeid"), tmp / f"meta-{mname}")
        (bag / "metadata.yaml").write_bytes(body)
        out.extend(
            Case(f"{command} metadata {mname}", [command, str(bag)])
            for command in ("compare", "trigger-test")
        )
        out.append(Case(f"bag info metadata {mname}", ["bag", "info", str(bag)], expect="info"))
    # ---- bags that do not cover their peak window: refused, or marked with --partial
    cut = _cut_and_repair(tmp, "cut", 150_190)
    gap = _drop_middle_chunk(tmp)
    for bname, bag in {"cut-repaired": cut, "dropped-chunk": gap}.items():
        for command in ("compare", "trigger-test"):
            out.append(Case(f"{command} {bname}", [command, str(bag)], None))
            out.append(
                Case(
                    f"{command} {bname} --partial",
                    [command, str(bag), "--partial", "--json"],
                    expect="ok",
                    check=_partial_marked,
                    # trigger-test: 1 = a check failed (a gap is MISSING samples for it)
                    codes=(0, 1) if command == "trigger-test" else (0,),
                )
            )
    return out


def _partial_marked(text: str) -> bool:
    data = json.loads(text)
    if "runs" in data:  # compare
        return all(str(r.get("partial", "")).startswith("partial: ") for r in data["runs"].values())
    return str(data.get("partial", "")).startswith("partial: ")  # trigger-test


def _measured_row_is_right(out_dir: Path) -> bool:
    """The sweep row of F_w=measured: x_ps from Eq. 19 with the measured first-pulse peak."""
    import csv

    from psmeid_ros.model.simulate import resolve_params
    from psmeid_ros.params.run_config import load_plant_params

    rows = list(csv.DictReader((out_dir / "k_ps.csv").open()))
    row = next(r for r in rows if r["damper"] == "psmeid")
    noise = float(out_dir.name.rsplit("-", 1)[1])
    p = load_plant_params(
        PARAMS,
        {"F_w": "measured", "k_ps": 15000.0, "damper": "psmeid", "sensor_noise_force": noise},
    )
    expected = resolve_params(p).x_ps_eff
    return abs(float(row["x_ps_m"]) - expected) <= 1e-9 * expected


def test_generated_bad_input_matrix(tmp_path: Path) -> None:
    results = {}
    for case in cases(tmp_path):
        results[case.name] = _run(case)
    counts = {"tried": len(results)}
    for kind in ("clear", "ok", "traceback", "silent", "unclear", "half-written"):
        counts[kind] = sum(1 for r in results.values() if r.split(":")[0] == kind)
    COUNTS.update(counts)
    print("\n" + json.dumps(counts))
    bad = {n: r for n, r in results.items() if r not in ("clear", "ok")}
    assert not bad, json.dumps(bad, indent=1)[:6000]
    assert counts["traceback"] == 0 and counts["silent"] == 0
    assert counts["clear"] + counts["ok"] == counts["tried"] >= 70


def test_repair_keeps_the_records_of_a_cut_first_chunk(tmp_path: Path) -> None:
    """A file cut inside its first chunk: repair keeps that chunk's complete records, each
    bit-identical to the original's, in order (it recovered 0 before)."""
    from mcap.reader import make_reader

    src = next(bag_path("psmeid").glob("*.mcap"))
    with src.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    first = min(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    cut = first.chunk_start_offset + first.chunk_length // 3
    repaired = _cut_and_repair(tmp_path, "first", cut)

    def messages(path: Path) -> list[tuple[str, int, bytes]]:
        with path.open("rb") as f:
            return [
                (ch.topic, m.log_time, bytes(m.data))
                for _, ch, m in make_reader(f, validate_crcs=True).iter_messages(
                    log_time_order=False
                )
            ]

    kept = messages(next(repaired.glob("*.mcap")))
    original = messages(src)
    assert len(kept) > 50
    assert kept == original[: len(kept)]  # the first chunk's records, as written
    print(f"\ncut at byte {cut} inside the first chunk: {len(kept)} messages kept")


@pytest.mark.parametrize("with_partial", [False, True])
def test_compare_on_a_repaired_bag_that_misses_the_peak(
    tmp_path: Path, with_partial: bool, capsys: pytest.CaptureFixture[str]
) -> None:
    """A repaired bag that keeps 0-5.37 ms: its peak would read 54.42 m/s^2 (ratio 0.575)
    against the true 94.64, so compare refuses it, or marks it as partial."""
    cut = _cut_and_repair(tmp_path, "cut", 150_190)
    capsys.readouterr()
    code = main(["compare", str(cut), *(["--partial"] if with_partial else [])])
    out, err = capsys.readouterr()
    if with_partial:
        assert code == 0
        assert "partial: bag '" in out and "covers 0.000-" in out and "lacks" in out
    else:
        assert code == 2 and out == ""
        assert "the peak window 0-10 ms lacks" in err and "--partial" in err
        print(f"\n{err.strip()}")


def test_replay_states_what_the_bag_covers(ros_env: dict[str, str], tmp_path: Path) -> None:
    """``psmeid replay`` says what of its run a bag held: the whole run for a reference
    bag, ``partial`` for the repaired 0-5.49 ms bag."""
    from tests.ros.conftest import psmeid

    cut = _cut_and_repair(tmp_path, "cut", 150_190)
    said = {}
    for name, bag in {"whole": bag_path("psmeid"), "cut": cut}.items():
        proc = psmeid(["replay", str(bag), "--rate", "1000", "--json"], ros_env, timeout=90)
        assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr
        said[name] = json.loads(proc.stdout)["coverage"]
    assert said["whole"] == "the bag covers 0.000-10.000 ms of 0-10.000 ms (1001 of 1001 samples)"
    assert said["cut"].startswith("partial: the bag covers 0.000-5.490 ms of 0-10.000 ms (550 of")
    print(f"\nreplay: {said}")


def test_a_failed_write_in_simulate_leaves_nothing(tmp_path: Path) -> None:
    """A write that fails half-way (here the OS refuses to grow a file past 64 KiB:
    RLIMIT_FSIZE, EFBIG; a full disk, ENOSPC, takes the same path and was checked by hand
    on a tiny tmpfs): one line naming the cause, exit 2, and no output directory left."""
    import resource
    import signal
    import subprocess
    import sys

    def limit() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write fails instead of a kill
        resource.setrlimit(resource.RLIMIT_FSIZE, (64 * 1024, 64 * 1024))

    out = tmp_path / "sim"
    cli = [sys.executable, "-m", "psmeid_ros.cli", "simulate", "--params", str(PARAMS)]
    done = subprocess.run(
        [*cli, "--out", str(out), "--no-plot"],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
        preexec_fn=limit,
    )
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and len(lines) == 1, done.stderr
    assert lines[0].startswith(f"psmeid: error: cannot write the output into '{out}'")
    assert "File too large" in lines[0]
    assert not out.exists()  # nothing half-written
    print(f"\n{lines[0]}")
