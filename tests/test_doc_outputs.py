"""Every block of README.md and docs/*.md that shows a ``psmeid`` command's output is that
command's output today.

A block is a fenced code block with a ``$ psmeid ...`` (or ``$ .venv/bin/psmeid ...``)
line; the lines after each ``$`` line, up to the next one, are what it prints (stdout, then
stderr). Each such block is run here in a scratch directory that sees the checkout's
``bags/`` and ``params/`` (on a private ROS domain: ``psmeid replay`` publishes) and
compared after normalising only wall times (``0.7 s``); a line ``...`` stands for any
lines (an elision in the doc), ``$ echo $?`` checks the exit status of the command before.
Blocks that cannot run here are listed in :data:`NOT_RUN` with the reason and where they
are checked instead; a new block is either runnable or listed (a test fails otherwise).
"""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from tests.ros.conftest import isolated_env

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]

#: (file, first command of the block) -> why it does not run here, and what checks it.
NOT_RUN: dict[tuple[str, str], str] = {
    ("README.md", "psmeid run --params params/paper.yaml --damper psmeid --out results/realtime "
     "--mode paced --real-time-factor 1"):
        "a paced real-time run: nearly every figure is the machine's (RTF, deadline misses, "
        "lateness); tests/ros/test_intra_process.py runs it and compares the block with "
        "those figures normalised",
    ("docs/paper.md", "psmeid paper --out docs/paper"):
        "about 100 s of work; test_paper_block_is_the_committed_report checks its lines "
        "against docs/paper/paper.json, written by the same run",
    ("docs/reliability.md", "psmeid bag info bags/psmeid"):
        "a bag whose logger (started by hand) was SIGKILLed mid-run at a random moment; "
        "tests/reliability/test_logger_signals.py",
    ("docs/replay.md", "psmeid reference-bags --out bags"):
        "records the committed reference bags (five ROS runs); tests/bags/test_reference_bags.py",
    ("docs/replay.md", "python -m psmeid_ros.ros.trigger_node --ros-args --params-file "
     "params/paper.yaml -p use_sim_time:=true -p wait_for_peers:=0 &"):
        "a live trigger node in the background; tests/replay/test_live_trigger.py, and the "
        "replay line by test_live_trigger_replay_line",
    ("docs/replay.md", "psmeid replay plain.mcap"):
        "needs hand-made broken files (plain, widget, empty); tests/replay/test_damaged.py",
    ("docs/ros.md", "psmeid demo --out results/demo"):
        "three ROS runs and a paced one; tests/ros/test_demo.py runs the demo and compares "
        "this block (and README's) with wall times, paths and the paced run's RTF normalised",
}  # fmt: skip

#: (file, first command of the block) -> the machine's figures it shows besides wall times,
#: as (pattern, replacement) pairs applied to the doc and to the output alike.
_DOMAIN = (r"ROS domain \d+ \(a free one", "ROS domain <n> (a free one")
MACHINE: dict[tuple[str, str], tuple[tuple[str, str], ...]] = {
    ("docs/ros.md", "psmeid run --params params/paper.yaml --damper psmeid --out "
     "results/psmeid-doc"):
        # the reserved domain; samples per wall second; how far ahead of its due sample the
        # release command arrived (in lockstep at or before it: where, is a race)
        (
            _DOMAIN,
            (r"\(\d+ samples/s\)", "(<n> samples/s)"),
            (r"arrived \d+ samples ahead", "arrived <n> samples ahead"),
        ),
    ("docs/ros.md", "psmeid run --params params/paper.yaml --damper psmeid --out "
     "results/psmeid-doc --json"):
        # the reserved domain; the wall times, the pace they give, how far the plant ran
        # ahead of the trigger's answers and where the release command met it (races
        # between the processes; in lockstep the command is always in time)
        (
            _DOMAIN,
            (
                r'"(ros_domain_id|wall_time_s|run_wall_time_s|achieved_real_time_factor|'
                r'max_lead_samples|command_slack_samples|arrival_sample)": [0-9.e+-]+',
                r'"\1": <n>',
            ),
        ),
}  # fmt: skip

_PROMPT = re.compile(r"^\$ (.*)$")
_TIME = re.compile(r"\b\d+(?:\.\d+)? s\b")


@dataclass
class Step:
    command: str
    expected: list[str]
    prompt: str = ""  # the doc's own ``$`` line(s)


@dataclass
class Block:
    doc: str
    line: int  # 1-based line of the opening fence
    end: int  # 1-based line of the closing fence
    steps: list[Step]

    @property
    def key(self) -> tuple[str, str]:
        return (self.doc, self.steps[0].command)


def _clean(command: str) -> str:
    """The command without ``.venv/bin/``, a trailing comment and continuation lines."""
    command = command.replace(".venv/bin/", "")
    return " ".join(shlex.split(command, comments=True))


def blocks() -> Iterator[Block]:
    """The command-output blocks of the docs."""
    for path in DOCS:
        lines = path.read_text(encoding="utf-8").splitlines()
        i = 0
        while i < len(lines):
            if not lines[i].startswith("```"):
                i += 1
                continue
            start, i = i, i + 1
            body = []
            while i < len(lines) and not lines[i].startswith("```"):
                body.append(lines[i])
                i += 1
            i += 1
            steps: list[Step] = []
            for k, text in enumerate(body):
                m = _PROMPT.match(text)
                if m:
                    command, prompt = m.group(1), text
                    while command.endswith("\\") and k + 1 < len(body):  # continued
                        prompt += "\n" + body[k + 1]
                        body[k + 1] = body[k + 1].strip()
                        command = command[:-1] + body[k + 1]
                        body[k + 1] = "\x00"
                    steps.append(Step(_clean(command), [], prompt))
                elif steps and text != "\x00":
                    steps[-1].expected.append(text)
            if any(re.match(r"(psmeid|python -m psmeid_ros)", s.command) for s in steps):
                yield Block(str(path.relative_to(ROOT)), start + 1, i, steps)


def _matches(expected: list[str], actual: str, machine: tuple[tuple[str, str], ...] = ()) -> bool:
    """``actual`` equals ``expected`` after normalising wall times (and the block's
    :data:`MACHINE` figures); ``...`` is any lines."""

    def normal(text: str) -> str:
        for pattern, replacement in machine:
            text = re.sub(pattern, replacement, text)
        return _TIME.sub("<s>", text)

    pattern = "".join(
        r"(?:.*\n)*?"
        if e.strip() == "..."
        else ".*?".join(re.escape(normal(part)) for part in e.split("...")) + r"\n"
        for e in expected
    )
    text = normal(actual.rstrip("\n") + "\n")
    return re.fullmatch(pattern, text) is not None


def _scratch(tmp: Path) -> Path:
    tmp.mkdir(parents=True)
    for name in ("bags", "params"):
        (tmp / name).symlink_to(ROOT / name)
    return tmp


def _ours(step: Step) -> bool:
    """A command of this project (``psmeid ...`` or ``python -m psmeid_ros...``)."""
    return re.match(r"(psmeid |python -m psmeid_ros\.)", step.command) is not None


def _block_env(block: Block, env: dict[str, str]) -> dict[str, str]:
    """The environment a block runs in: a private ROS domain, or, for a block that shows
    the domain a run reserves, none exported (the run then reserves a free one itself)."""
    if _DOMAIN in MACHINE.get(block.key, ()):
        return {k: v for k, v in env.items() if k != "ROS_DOMAIN_ID"}
    return env


def _run(step: Step, cwd: Path, env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    argv = shlex.split(step.command)
    if _ours(step):
        if argv[0] == "psmeid":
            argv = [sys.executable, "-m", "psmeid_ros.cli", *argv[1:]]
        else:  # python -m psmeid_ros.<module>: a node started by hand
            argv = [sys.executable, *argv[1:]]
        return subprocess.run(
            argv, cwd=cwd, env=env, capture_output=True, text=True, timeout=300, check=False
        )
    return subprocess.run(  # a plain shell step of the doc (e.g. head -c N file > cut)
        step.command, shell=True, cwd=cwd, env=env, capture_output=True, text=True, check=False
    )


RUNNABLE = [b for b in blocks() if b.key not in NOT_RUN]


def test_every_listed_block_exists() -> None:
    keys = {b.key for b in blocks()}
    assert [k for k in NOT_RUN if k not in keys] == []
    assert [k for k in MACHINE if k not in keys or k in NOT_RUN] == []


@pytest.mark.parametrize("block", RUNNABLE, ids=[f"{b.doc}:{b.line}" for b in RUNNABLE])
def test_block_is_what_the_command_prints(block: Block, tmp_path: Path) -> None:
    cwd = _scratch(tmp_path / "cwd")
    with isolated_env(tmp_path / "roslog") as ros_env:
        env = _block_env(block, ros_env)
        last: subprocess.CompletedProcess[str] | None = None
        for step in block.steps:
            if step.command == "echo $?":
                assert last is not None
                assert step.expected == [str(last.returncode)], (block.doc, block.line)
                continue
            last = _run(step, cwd, env)
            if not _ours(step):
                assert last.returncode == 0, last.stderr
                continue
            actual = last.stdout + last.stderr
            machine = MACHINE.get(block.key, ()) if step is block.steps[0] else ()
            assert _matches(step.expected, actual, machine), (
                f"{block.doc}:{block.line}: `{step.command}` prints (paste it, or fix the "
                f"tool):\n{actual}"
            )


def test_the_matcher_normalises_only_times() -> None:
    assert _matches(["wrote x (22 rows, 0.7 s)"], "wrote x (22 rows, 12.5 s)\n")
    assert not _matches(["wrote x (22 rows, 0.7 s)"], "wrote x (21 rows, 0.7 s)\n")
    assert _matches(["a", "...", "d"], "a\nb\nc\nd\n")
    assert not _matches(["a", "d"], "a\nb\nd\n")
    assert not _matches(["1439 messages"], "1116 messages\n")
    assert _matches(["allowed one of rho, E, ..."], "allowed one of rho, E, L, width\n")
    assert not _matches(["allowed one of rho, E, ..."], "allowed one of rho, L\n")
    machine = MACHINE[("docs/ros.md", next(k[1] for k in MACHINE if k[1].endswith("--json")))]
    assert _matches(['  "wall_time_s": 11.74,'], '  "wall_time_s": 5.4285,\n', machine)
    assert not _matches(['  "samples_recorded": 1001,'], '  "samples_recorded": 1000,\n', machine)


def test_paper_block_is_the_committed_report() -> None:
    """docs/paper.md's ``psmeid paper`` lines are those of the run that wrote docs/paper."""
    import json

    doc = (ROOT / "docs" / "paper.md").read_text(encoding="utf-8")
    data = json.loads((ROOT / "docs" / "paper" / "paper.json").read_text(encoding="utf-8"))
    report = (ROOT / "docs" / "paper" / "report.md").read_text(encoding="utf-8")
    fem = ", ".join(f"{f:.3f}" for f in data["table2"]["fem_hz"])
    assert f"Table 2 FEM [Hz]: {fem}\n" in doc
    fig7 = data["fig7"]
    assert (
        f"T_w = {fig7['T_w_s'] * 1e3:.4f} ms, release {fig7['release_time_s'] * 1e3:.3f} ms, "
        f"final damper velocity {fig7['final_damper_velocity_m_s']:.3f} m/s (paper 2.4)\n"
    ) in doc
    variants = data["findings"]["variants"]
    order = sorted(variants, key=lambda k: ("band" not in k, -int(k.split()[0])))
    budgets = ", ".join(
        f"{k}: "
        + (
            "never"
            if variants[k]["delay"]["budget_vs_pmeid"] is None
            else f"{variants[k]['delay']['budget_vs_pmeid']:.3f}"
        )
        for k in order
    )
    assert f"PSMEID beats PMEID from the nominal release delay up to {budgets} T_w" in doc
    m = re.search(r"\((\d+) simulations in ([0-9.]+) s\)", report)
    assert m, "report.md names its runs and wall time"
    assert f"wrote docs/paper/report.md ({data['n_runs']} runs, " in doc
    assert m.group(1) == str(data["n_runs"])


def _outputs(block: Block, tmp: Path) -> list[str]:
    """The block as the commands print it today (``$`` lines kept)."""
    cwd = _scratch(tmp / "cwd")
    out: list[str] = []
    with isolated_env(tmp / "roslog") as ros_env:
        env = _block_env(block, ros_env)
        last: subprocess.CompletedProcess[str] | None = None
        for step in block.steps:
            out.append(step.prompt)
            if step.command == "echo $?":
                out.append(str(last.returncode if last else ""))
                continue
            last = _run(step, cwd, env)
            if _ours(step):
                out += (last.stdout + last.stderr).rstrip("\n").split("\n")
    return out


def write_blocks() -> list[str]:
    """Rewrite every runnable block without an elision (``...``) from its commands; returns
    the blocks rewritten (``python -m tests.test_doc_outputs --write``)."""
    import tempfile

    done = []
    by_doc: dict[str, list[Block]] = {}
    for b in RUNNABLE:
        if not any("..." in e for st in b.steps for e in st.expected):
            by_doc.setdefault(b.doc, []).append(b)
    for doc, found in by_doc.items():
        path = ROOT / doc
        lines = path.read_text(encoding="utf-8").split("\n")
        for b in sorted(found, key=lambda b: -b.line):  # bottom up: line numbers hold
            with tempfile.TemporaryDirectory() as tmp:
                lines[b.line : b.end - 1] = _outputs(b, Path(tmp))
            done.append(f"{doc}:{b.line}")
        path.write_text("\n".join(lines), encoding="utf-8")
    return done


#: Fenced blocks of the docs without a ``$`` line (not run by
#: :func:`test_block_is_what_the_command_prints`) and not a ``sh`` list of commands:
#: (file, first line) -> what checks it, or why nothing can.
UNPROMPTED: dict[tuple[str, str], str] = {
    ("README.md", "running none through the suite (three processes) ..."):
        "`make demo`'s output: tests/ros/test_demo.py",
    ("README.md", "bag: bags/psmeid covers 0.000-10.000 ms of 0-10.000 ms (1001 of 1001 samples)"):
        "`psmeid trigger-test bags/psmeid`: tests/bags/test_trigger_test_cli.py",
    ("README.md", "== Single configuration: fixed DP5 h = 1 us, 10000 steps, 10 ms window =="):
        "benchmarks/run.py's table of the committed results: tests/perf/test_run_doc.py",
    ("docs/performance.md",
     "== Single configuration: fixed DP5 h = 1 us, 10000 steps, 10 ms window =="):
        "benchmarks/run.py's table of the committed results: tests/perf/test_run_doc.py",
    ("docs/firmware.md", "psmeid firmware build                 # paths of the host library "
     "and both images"):
        "a list of commands, no output shown",
    ("docs/paper.md", "psmeid sweep --param NAME (--values V [V ...] | --range A B N)"):
        "a synopsis, no output shown",
    ("docs/paper.md", "psmeid convergence [--params FILE] [--set KEY=VALUE] [--modes N ...] "
     "[--elements N ...]"):
        "a synopsis, no output shown",
    ("docs/replay.md", "psmeid replay BAG [--rate R] [--topics T ...] [--loop] "
     "[--domain-id ID|auto|env]"):
        "a synopsis, no output shown",
    ("docs/paper.md", "from psmeid_ros.analysis.sweep import run_sweep"):
        "an example of the API, no output shown",
    ("docs/performance.md", "from psmeid_ros.model.batch import simulate_batch, "
     "slam_free_batch"):
        "an example of the API, no output shown",
    ("docs/performance.md", "from psmeid_ros.analysis.executors import make_runner"):
        "an example of the API, no output shown",
    ("docs/reliability.md", "psmeid: error: psmeid_trigger ended before the run was complete "
     "(killed by SIGKILL); psmeid_plant: fault: lockstep: no trigger status for sample 1537 "
     "within status_timeout = 0.5 s (is psmeid_trigger running?); readers of "
     "/psmeid/plant/sample: ...; the bag '.../bag' covers 0.000-15.380 ms of 0-1000.000 ms "
     "(1539 of 100001 samples), last sample FAULT"):
        "a node killed at a moment of the run: the runs of "
        "tests/reliability/test_run_supervision.py compare their lines with these, the "
        "moment's figures (samples, ms) and the path normalised",
    ("docs/reliability.md", "psmeid_trigger: fault: no plant sample for idle_timeout = 1 s "
     "after sample 939 (is psmeid_plant running?); stopping"):
        "a plant killed at a moment of the run: the run of tests/reliability/test_node_faults.py "
        "compares its lines with these, the moment's figures normalised",
    ("docs/reliability.md", "psmeid: error: psmeid_logger ended before the run was complete "
     "(exit status 1); psmeid_logger: fault: disk full while writing bag '.../bag': No space "
     "left on device; the bag is closed with the 15664 message(s) written; the bag '.../bag' "
     "covers 0.000-72.010 ms of 0-1000.000 ms (7202 of 100001 samples), last sample RUNNING"):
        "a full disk at a moment of the run: the three-process run of "
        "tests/reliability/test_run_bag_faults.py compares its line with this, the moment's "
        "figures and the path normalised",
    ("docs/reliability.md", "psmeid: error: psmeid_logger ended before the run was complete "
     "(killed by SIGKILL); the bag '.../bag' covers 0.000-2.660 ms of 0-10.000 ms (267 of 1001 "
     "samples), last sample RUNNING"):
        "a logger process killed at a moment of the run: the run of "
        "tests/reliability/test_run_bag_faults.py compares its line with this, the moment's "
        "figures and the path normalised",
    ("docs/reliability.md", '  "bad_runs": 0, "elapsed_s": 135.2,'):
        "benchmarks/soak.json's figures: test_soak_block_is_the_committed_soak",
    ("docs/ros.md", "bags/psmeid-doc/"):
        "test_bag_layout_block",
    ("docs/ros.md", "from psmeid_ros.bag import read_run, verify_crcs"):
        "test_ros_python_block_prints_its_comments",
}  # fmt: skip


def fenced(doc: str, first: str) -> list[str]:
    """The lines of the fenced block of ``doc`` (a path under the checkout) that begins with
    the line ``first``."""
    lines = (ROOT / doc).read_text(encoding="utf-8").splitlines()
    for i, line in enumerate(lines[:-1]):
        if line.startswith("```") and lines[i + 1] == first:
            end = next(k for k in range(i + 1, len(lines)) if lines[k].startswith("```"))
            return lines[i + 1 : end]
    raise AssertionError(f"{doc}: no block begins with {first!r}")


def _unprompted() -> Iterator[tuple[str, str, str]]:
    """(file, language, first line) of every fenced block without a ``$`` line."""
    for path in DOCS:
        lines = path.read_text(encoding="utf-8").splitlines()
        i = 0
        while i < len(lines):
            if lines[i].startswith("```"):
                lang, body = lines[i][3:].strip(), []
                i += 1
                while i < len(lines) and not lines[i].startswith("```"):
                    body.append(lines[i])
                    i += 1
                if body and not any(_PROMPT.match(b) for b in body):
                    yield str(path.relative_to(ROOT)), lang, body[0]
            i += 1


def test_every_block_without_a_prompt_is_listed() -> None:
    """A block that shows output without its ``$`` line says here what checks it."""
    found = {(doc, first) for doc, lang, first in _unprompted() if lang != "sh"}
    assert sorted(found - set(UNPROMPTED)) == []
    assert sorted(set(UNPROMPTED) - found) == []


def shape(line: str) -> re.Pattern[str]:
    """A doc's output line as a pattern: each number any number (the figures of the moment
    a run was hit), ``...`` any text."""
    parts = re.split(r"(\.\.\.|\d+(?:\.\d+)?)", line)
    return re.compile(
        "".join(
            ".*?" if p == "..." else r"\d+(?:\.\d+)?" if p and p[0].isdigit() else re.escape(p)
            for p in parts
        )
    )


def test_shape_keeps_the_words() -> None:
    doc = "psmeid_trigger: fault: no plant sample after sample 939 (is psmeid_plant running?)"
    assert shape(doc).fullmatch(doc.replace("939", "12"))
    assert not shape(doc).fullmatch(doc.replace("plant sample", "sample"))
    assert shape("readers: ...; the bag '.../bag'").fullmatch("readers: a, b; the bag '/t/x/bag'")


def test_soak_block_is_the_committed_soak() -> None:
    """docs/reliability.md's soak figures are benchmarks/soak.json's (as rounded there)."""
    import json

    block = fenced("docs/reliability.md", '  "bad_runs": 0, "elapsed_s": 135.2,')
    shown = json.loads("{" + " ".join(block) + "}")
    data = json.loads((ROOT / "benchmarks" / "soak.json").read_text(encoding="utf-8"))
    for key, value in shown.items():
        decimals = len(str(value).partition(".")[2])
        assert round(data[key], decimals) == value, (key, data[key])
    assert len(shown) == 9


def test_bag_layout_block() -> None:
    """docs/ros.md's bag layout is that of a bag the suite wrote (bags/psmeid, by
    ``psmeid reference-bags``), read with the ``mcap`` reader and PyYAML."""
    import yaml
    from mcap.reader import make_reader

    head, meta, mcap_line = fenced("docs/ros.md", "bags/psmeid-doc/")
    name = head.rstrip("/").rsplit("/", 1)[1]
    bag = ROOT / "bags" / "psmeid"
    files = [ln.split()[0].replace(name, bag.name) for ln in (meta, mcap_line)]
    assert sorted(p.name for p in bag.iterdir()) == sorted(files)
    said = re.search(r"metadata version (\d+), storage (\w+)", meta)
    assert said is not None, meta
    version, storage = said.groups()
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert (info["version"], info["storage_identifier"]) == (int(version), storage)
    said = re.search(r"profile (\w+); (\w+) schemas; (\w+) channels", mcap_line)
    assert said is not None, mcap_line
    profile, schemas, channels = said.groups()
    with (bag / files[1]).open("rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        summary = reader.get_summary()
    assert summary is not None
    assert header.profile == profile
    assert {s.encoding for s in summary.schemas.values()} == {schemas}
    assert {c.message_encoding for c in summary.channels.values()} == {channels}


def test_ros_python_block_prints_its_comments(monkeypatch: pytest.MonkeyPatch) -> None:
    """docs/ros.md's Python example, run in the checkout: each expression gives the value
    its comment shows, and the plain .mcap reads as the same run as its directory."""
    import ast

    import numpy as np

    monkeypatch.chdir(ROOT)
    block = fenced("docs/ros.md", "from psmeid_ros.bag import read_run, verify_crcs")
    ns: dict[str, Any] = {}
    shown = 0
    for line in block:
        code, _, comment = (part.strip() for part in line.partition("#"))
        try:
            compiled = compile(code, "docs/ros.md", "eval")
        except SyntaxError:
            exec(code, ns)
            continue
        want = ast.literal_eval(re.split(r"\s{2,}", comment)[0])
        assert eval(compiled, ns) == want, line
        shown += 1
    assert shown == 3
    from psmeid_ros.bag import read_run

    plain = read_run("bags/psmeid/psmeid_0.mcap")  # the first line's comment
    assert np.array_equal(plain.t, ns["run"].t)
    assert np.array_equal(plain.tip_acceleration, ns["run"].tip_acceleration)


def test_live_trigger_replay_line(tmp_path: Path) -> None:
    """The replay line of docs/replay.md's live-trigger block (the trigger node beside it
    is tests/replay/test_live_trigger.py's) is what the replay prints."""
    doc = (ROOT / "docs" / "replay.md").read_text(encoding="utf-8")
    want = next(
        ln for ln in doc.splitlines() if ln.startswith("replayed bags/psmeid at rate 1 (clock")
    )
    step = Step("psmeid replay bags/psmeid --topics /psmeid/plant/sample /clock", [want])
    with isolated_env(tmp_path / "roslog") as env:
        proc = _run(step, _scratch(tmp_path / "cwd"), env)
    assert proc.returncode == 0, proc.stderr
    assert _matches([want], proc.stdout.splitlines()[0]), proc.stdout


def test_flipped_chunk_sentence() -> None:
    """docs/replay.md's sentence on a bit flipped in chunk 1 of the psmeid bag."""
    import tempfile

    from psmeid_ros.bag.playback import BagPlayback
    from tests.replay.conftest import flipped, mcap_of, reference_bag

    with tempfile.TemporaryDirectory() as tmp:
        bag = flipped(mcap_of(reference_bag("psmeid")), Path(tmp) / "flip.mcap", 1)
        pb = BagPlayback(bag)
        for _ in pb.messages():
            pass
        damage = pb.damage()
    assert damage is not None
    said = damage.split("is damaged: ", 1)[1]
    doc = " ".join((ROOT / "docs" / "replay.md").read_text(encoding="utf-8").split())
    assert f"`... is damaged: {said}`" in doc, said


if __name__ == "__main__":
    if sys.argv[1:] == ["--write"]:
        print("\n".join(write_blocks()))
    else:
        for b in RUNNABLE:
            print(f"{b.doc}:{b.line}: " + "; ".join(s.command for s in b.steps))
