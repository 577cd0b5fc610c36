"""Damaged and unusable bags: replay, trigger-test and compare end with one clear line.

Stated expectations, per case:

- missing path, empty file, a non-ros2 profile (written with the mcap writer), a directory
  without metadata.yaml and without a single .mcap, an unknown message type: exit 2, one
  ``psmeid: error:`` line naming the problem, no traceback, nothing published;
- truncated file, a bit flipped inside a chunk: ``replay`` plays what can be read (checked
  by a listener against the mcap library's reading of the intact file) and then exits 2
  with one line saying what was lost; ``trigger-test``/``compare`` exit 2 with one line;
- a directory without metadata.yaml but with its .mcap: every command works (exit 0);
  ``replay`` warns in one line that it reads the .mcap without metadata.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from psmeid_ros.cli import main
from psmeid_ros.interfaces.topics import SAMPLE
from psmeid_ros.ros.qos import subscriber_qos
from tests.replay.conftest import (
    chunk_messages,
    chunk_spans,
    flipped,
    mcap_of,
    reference_bag,
    rewritten,
    truncated,
)
from tests.ros.conftest import psmeid, wait_until


def _missing(d: Path) -> Path:
    return d / "nothing-here"


def _empty(d: Path) -> Path:
    (d / "empty.mcap").write_bytes(b"")
    return d / "empty.mcap"


def _profile(d: Path) -> Path:
    return rewritten(mcap_of(reference_bag("psmeid")), d / "plain.mcap", profile="")


def _no_metadata_no_mcap(d: Path) -> Path:
    (d / "bag").mkdir()
    (d / "bag" / "notes.txt").write_text("not a bag\n")
    return d / "bag"


def _unknown_type(d: Path) -> Path:
    return rewritten(
        mcap_of(reference_bag("psmeid")),
        d / "widget.mcap",
        rename={"psmeid_msgs/msg/PlantSample": "acme_msgs/msg/Widget"},
    )


def _truncated(d: Path) -> Path:
    src = mcap_of(reference_bag("psmeid"))
    offset, length, _, _ = chunk_spans(src)[2]
    return truncated(src, d / "cut.mcap", offset + length // 2)


def _flipped(d: Path) -> Path:
    return flipped(mcap_of(reference_bag("psmeid")), d / "flip.mcap", 1)


#: case -> (builder, text the replay error line contains, text of the reader's error line)
REFUSED: dict[str, tuple[Callable[[Path], Path], str, str]] = {
    "missing": (_missing, "does not exist", "does not exist"),
    "empty": (_empty, "is empty (0 bytes)", "empty (0 bytes)"),
    "profile": (_profile, "has MCAP profile '', not 'ros2'", "'', not 'ros2'"),
    "no-metadata-no-mcap": (_no_metadata_no_mcap, "no metadata.yaml and 0 .mcap", "0 .mcap"),
    "unknown-type": (
        _unknown_type,
        "message type 'acme_msgs/msg/Widget' of topic '/psmeid/plant/sample' is unknown here",
        "acme_msgs/msg/Widget",
    ),
}
DAMAGED: dict[str, tuple[Callable[[Path], Path], str, str]] = {
    "truncated": (_truncated, "is truncated at byte", "is damaged"),
    "bit-flip": (_flipped, "fails its CRC check", "fails its CRC check"),
}


def _one_error_line(err: str) -> str:
    assert "Traceback" not in err
    lines = [ln for ln in err.strip().splitlines() if ln]
    assert len(lines) == 1, err
    assert lines[0].startswith("psmeid: error: ")
    return lines[0]


@pytest.mark.parametrize("case", sorted(REFUSED))
def test_replay_refuses_unusable_bags(
    ros_env: dict[str, str], tmp_path: Path, capsys: pytest.CaptureFixture[str], case: str
) -> None:
    # in this process (the real entry point): an escaping exception would fail the test
    build, text, _ = REFUSED[case]
    code = main(["replay", str(build(tmp_path)), "--delay", "0"])
    captured = capsys.readouterr()
    assert code == 2
    assert text in _one_error_line(captured.err)
    assert captured.out == ""  # nothing was played


@pytest.mark.parametrize("command", ["trigger-test", "compare"])
@pytest.mark.parametrize(
    "case",
    [*sorted(REFUSED), *sorted(DAMAGED)],
)
def test_readers_refuse_unusable_and_damaged_bags(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], command: str, case: str
) -> None:
    build, _, text = {**REFUSED, **DAMAGED}[case]
    code = main([command, str(build(tmp_path))])
    captured = capsys.readouterr()
    assert code == 2
    assert text in _one_error_line(captured.err)


@pytest.mark.parametrize("case", sorted(DAMAGED))
def test_replay_plays_what_can_be_read_then_reports(
    ros_env: dict[str, str], listen: Callable[..., Any], tmp_path: Path, case: str
) -> None:
    build, text, _ = DAMAGED[case]
    bad = build(tmp_path)
    src = mcap_of(reference_bag("psmeid"))
    chunks = [[d for t, _, d in c if t == SAMPLE.name] for c in chunk_messages(src)]
    if case == "truncated":  # the chunks wholly before the cut
        complete = sum(1 for off, n, _, _ in chunk_spans(src) if off + n <= bad.stat().st_size)
        want = [d for c in chunks[:complete] for d in c]
    else:  # all but chunk 1
        want = [d for i, c in enumerate(chunks) if i != 1 for d in c]
    intact = [d for c in chunks for d in c]
    from psmeid_msgs.msg import PlantSample

    listener = listen([(SAMPLE.name, PlantSample, subscriber_qos(SAMPLE))])
    proc = psmeid(
        [
            "replay",
            str(bad),
            "--topics",
            SAMPLE.name,
            "--wait-for-subscribers",
            "1",
            "--json",
        ],
        ros_env,
    )
    assert proc.returncode == 2
    line = _one_error_line(proc.stderr)
    result = json.loads(proc.stdout)
    assert text in line and result["damage"] in line
    assert result["published"][SAMPLE.name] == len(want)
    wait_until(lambda: len(listener.received[SAMPLE.name]) >= len(want), 10, "the samples")
    assert listener.received[SAMPLE.name] == want
    assert 0 < len(want) < len(intact)


def test_directory_without_metadata_works_everywhere(
    ros_env: dict[str, str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = tmp_path / "bare"
    bag.mkdir()
    shutil.copy(mcap_of(reference_bag("psmeid")), bag)
    proc = psmeid(["replay", str(bag), "--delay", "0", "--clock", "off"], ros_env)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.strip().splitlines() == [
        f"psmeid: warning: bag '{bag}' has no metadata.yaml: reading psmeid_0.mcap",
        # nobody listens in this test, and the replay says so
        "psmeid: warning: nobody subscribed to /psmeid/plant/sample, /psmeid/trigger/status, "
        "/psmeid/trigger/release: what was published there reached no one",
    ]
    assert main(["trigger-test", str(bag), "--json"]) == 0
    assert main(["compare", str(bag)]) == 0
    assert "Traceback" not in capsys.readouterr().err


def test_unknown_type_left_out_with_topics(ros_env: dict[str, str], tmp_path: Path) -> None:
    proc = psmeid(
        ["replay", str(_unknown_type(tmp_path)), "--topics", "/psmeid/trigger/release",
         "--delay", "0", "--clock", "off"],
        ros_env,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "1 messages (/psmeid/trigger/release 1)" in proc.stdout
