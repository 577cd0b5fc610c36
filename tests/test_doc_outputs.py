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
    ("docs/reliability.md", "psmeid run --out bags/psmeid --mode paced --processes "
     "--real-time-factor 0.001 --domain-id auto"):
        "a logger SIGKILLed mid-run at a random moment; tests/reliability/test_logger_signals.py",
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
        # the reserved domain; samples per wall second
        (_DOMAIN, (r"\(\d+ samples/s\)", "(<n> samples/s)")),
    ("docs/ros.md", "psmeid run --params params/paper.yaml --damper psmeid --out "
     "results/psmeid-doc --json"):
        # the reserved domain; the wall times, the pace they give, and how far the plant ran
        # ahead of the trigger's answers (a race between the two processes)
        (
            _DOMAIN,
            (
                r'"(ros_domain_id|wall_time_s|run_wall_time_s|achieved_real_time_factor|'
                r'max_lead_samples)": [0-9.e+-]+',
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
