"""A refused run's bag: marked by its writer, reported by the readers, refused by the tools.

A logger that closes its bag on foreign traffic (another run on its ROS domain) marks it:
custom_data ``psmeid.refused`` = its fault line, in ``metadata.yaml`` and in a second
``psmeid.custom_data`` record of the ``.mcap`` written at close. Here the bags are written
with ``BagWriter`` (and ``WriterProcess``) and marked as the logger marks them; every one
is read back with the ``mcap`` library's reader and with yaml, then through ``read_run``
and the real command line: ``bag info`` says it in one line (exit 0: the bag is intact),
``compare`` and ``trigger-test`` end with exit status 2 and one ``psmeid: error:`` line,
``replay`` warns in one line. An unmarked bag of the same run carries no mark and passes.
The bag of a real refused run is tests/ros/test_identity.py's.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
import yaml
from mcap.reader import make_reader

from psmeid_ros.bag import find_mcap, read_run
from psmeid_ros.bag.check import REFUSED_KEY, bag_problems, refusal
from psmeid_ros.bag.layout import CUSTOM_DATA_RECORD
from psmeid_ros.bag.repair import repair_bag
from psmeid_ros.bag.writer_process import WriterProcess
from psmeid_ros.cli import main
from psmeid_ros.integrity import ForeignTrafficError
from psmeid_ros.ros.identity import FOREIGN_RUN
from tests.bag.conftest import TSTAT, cdr, trigger_status
from tests.reliability.conftest import write_suite_bag

#: A fault line as the logger's (psmeid_ros.ros.identity.foreign_line).
LINE = (
    f"{FOREIGN_RUN}/psmeid_plant of enclave /psmeid/run_other use(s) this run's topics "
    "(this run: enclave /psmeid/run_this); give each run its own ROS domain"
)
SAYS = "is a refused run's bag and may hold another run's messages"


def custom_records(bag: Path) -> list[dict[str, str]]:
    """The ``psmeid.custom_data`` records of the bag's ``.mcap``, in file order, read with
    the ``mcap`` library's reader."""
    with find_mcap(bag).open("rb") as f:
        return [
            dict(m.metadata)
            for m in make_reader(f, validate_crcs=True).iter_metadata()
            if m.name == CUSTOM_DATA_RECORD
        ]


def yaml_custom(bag: Path) -> dict[str, Any]:
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    return dict(info["custom_data"] or {})


def _cli(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = main(argv)
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    return code, out, err


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("bags")
    return {
        "refused": write_suite_bag(root / "refused", refused=LINE),
        "normal": write_suite_bag(root / "normal"),
    }


def test_the_mark_is_in_metadata_yaml_and_in_the_last_custom_data_record(
    bags: dict[str, Path],
) -> None:
    refused, normal = bags["refused"], bags["normal"]
    records = custom_records(refused)
    # the record after the header (written at open) and the one written at close
    assert len(records) == 2, records
    assert REFUSED_KEY not in records[0] and records[1][REFUSED_KEY] == LINE
    assert records[0]["psmeid.params"] == records[1]["psmeid.params"]  # the whole custom_data
    assert yaml_custom(refused) == records[1]
    # an unmarked bag: one record, no mark anywhere
    assert [REFUSED_KEY in r for r in custom_records(normal)] == [False]
    assert REFUSED_KEY not in yaml_custom(normal)
    # the bag is intact and readable: the mark is no damage
    for bag in (refused, normal):
        assert bag_problems(bag)[1] == [], bag


def test_read_run_exposes_the_mark_and_refuses_when_asked(bags: dict[str, Path]) -> None:
    run = read_run(bags["refused"])
    assert run.refused == LINE and run.n_samples == 200
    assert read_run(bags["normal"]).refused is None
    # a plain .mcap carries it too (its own record)
    assert read_run(find_mcap(bags["refused"])).refused == LINE
    with pytest.raises(ForeignTrafficError, match="refused run's bag") as got:
        read_run(bags["refused"], refused_ok=False)
    assert str(bags["refused"]) in str(got.value) and LINE in str(got.value)
    assert read_run(bags["normal"], refused_ok=False).refused is None


def test_bag_info_says_it_in_one_line(
    bags: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    code, out, _ = _cli(["bag", "info", str(bags["refused"])], capsys)
    assert code == 0, out  # intact
    lines = [ln for ln in out.splitlines() if ln.startswith("refused:")]
    # the line docs/reliability.md shows
    assert lines == [f"refused:   bag '{bags['refused']}' {SAYS} (its logger: {LINE})"], out
    assert "state:     intact" in out
    code, out, _ = _cli(["bag", "info", str(bags["refused"]), "--json"], capsys)
    assert code == 0 and json.loads(out)["refused"] == LINE
    code, out, _ = _cli(["bag", "info", str(bags["normal"])], capsys)
    assert code == 0 and "refused:" not in out and SAYS not in out
    code, out, _ = _cli(["bag", "info", str(bags["normal"]), "--json"], capsys)
    assert code == 0 and json.loads(out)["refused"] is None


@pytest.mark.parametrize("verb", ["compare", "trigger-test"])
def test_compare_and_trigger_test_refuse_it(
    verb: str, bags: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    refused = str(bags["refused"])
    code, out, err = _cli([verb, refused], capsys)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == 2 and out == "", (out, err)
    assert len(lines) == 1 and lines[0].startswith("psmeid: error: "), err
    assert f"bag '{refused}' {SAYS}" in lines[0] and FOREIGN_RUN in lines[0], lines[0]
    # the same run unmarked passes (trigger-test: its own verdict, 0 or 1, never 2)
    extra = [] if verb == "compare" else ["--no-perturb"]
    code, out, err = _cli([verb, str(bags["normal"]), *extra], capsys)
    assert code in ((0,) if verb == "compare" else (0, 1)) and "psmeid: error" not in err, err
    # compare with a good bag first: still refused, naming the refused one
    if verb == "compare":
        code, _, err = _cli([verb, str(bags["normal"]), refused], capsys)
        assert code == 2 and f"bag '{refused}' {SAYS}" in err, err


def test_the_runs_line_says_its_bag_is_marked(bags: dict[str, Path]) -> None:
    """What ``psmeid run``'s one line says of the bag it read back (``_holds``): a marked
    bag is said to be marked, an unmarked one is not."""
    from psmeid_ros.params.physics import PlantParams
    from psmeid_ros.ros.launch import LaunchResult
    from psmeid_ros.tools.run import RunRecord, _holds

    said = {}
    for name, bag in bags.items():
        run = read_run(bag)
        params = PlantParams.from_mapping(run.params_mapping())
        launched = LaunchResult(bag=bag, exit_codes={}, plant=None, wall_time_s=0.0)
        said[name] = _holds(RunRecord(params, launched, run, messages_verified=0))
    marked = "(marked psmeid.refused: it may hold another run's)"
    assert said["refused"].endswith(f"last sample FINISHED {marked}"), said
    assert " covers " in said["normal"] and marked not in said["normal"], said


def test_repair_keeps_the_mark(bags: dict[str, Path], tmp_path: Path) -> None:
    report = repair_bag(bags["refused"], tmp_path / "repaired")
    assert custom_records(report.output)[-1][REFUSED_KEY] == LINE
    assert yaml_custom(report.output)[REFUSED_KEY] == LINE
    assert read_run(report.output).refused == LINE


def test_a_mark_in_metadata_yaml_alone_counts(bags: dict[str, Path], tmp_path: Path) -> None:
    """A bag whose .mcap record lacks the mark but whose metadata.yaml has it (a writer
    that could not write the record at close) is still a refused run's."""
    import shutil

    bag = Path(shutil.copytree(bags["normal"], tmp_path / "yaml-only"))
    doc = yaml.safe_load((bag / "metadata.yaml").read_text())
    doc["rosbag2_bagfile_information"]["custom_data"][REFUSED_KEY] = LINE
    (bag / "metadata.yaml").write_text(yaml.safe_dump(doc))
    scan, problems = bag_problems(bag)
    assert problems == [] and refusal(scan.metadata, bag) == LINE
    assert read_run(bag).refused == LINE


def test_the_writer_process_marks_the_bag(tmp_path: Path) -> None:
    """The logger's writer in a child process (one-process runs): the mark crosses the pipe."""
    proc = WriterProcess(tmp_path / "proc", custom_data={"psmeid.params": "{}"})
    proc.add_topic("/psmeid/trigger/status", TSTAT)
    proc.write_batch("/psmeid/trigger/status", [cdr(trigger_status(0, 0))], [0])
    proc.mark(REFUSED_KEY, LINE)
    proc.close()
    assert proc.returncode == 0
    records = custom_records(tmp_path / "proc")
    assert records == [{"psmeid.params": "{}"}, {"psmeid.params": "{}", REFUSED_KEY: LINE}]
    assert yaml_custom(tmp_path / "proc") == records[-1]


def test_replay_warns_in_one_line(bags: dict[str, Path], ros_env: dict[str, str]) -> None:
    from tests.ros.conftest import psmeid

    fast = ["--rate", "100", "--delay", "0", "--ack-timeout", "0"]
    proc = psmeid(["replay", str(bags["refused"]), *fast], ros_env, timeout=90)
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr
    warned = [ln for ln in proc.stderr.splitlines() if SAYS in ln]
    assert len(warned) == 1 and warned[0].startswith("psmeid: warning: "), proc.stderr
    assert LINE in warned[0]
