"""Command-line bad input: wrong paths, unwritable outputs, existing bags.

Every case runs the real entry point (``psmeid_ros.cli.main``) in-process and must end
with exit status 2, exactly one ``psmeid: error: ...`` line naming the path, no traceback,
and nothing created at the output path. ``psmeid run`` refuses an existing bag unless
``--overwrite`` is given, and even then never removes a directory that holds other files;
with ``--overwrite`` it replaces an old bag (one real in-process run).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from psmeid_ros.bag import BagWriter, read_run
from psmeid_ros.cli import main
from tests.reliability.conftest import write_suite_bag
from tests.ros.conftest import PARAMS, psmeid

TRIED: set[str] = set()


def _error(capsys: pytest.CaptureFixture[str]) -> str:
    out, err = capsys.readouterr()
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("psmeid: error: "), (out, err)
    assert "Traceback" not in err
    return lines[0]


@pytest.fixture
def paths(tmp_path: Path) -> dict[str, Path]:
    a_file = tmp_path / "a-file"
    a_file.write_text("not a directory")
    bag = tmp_path / "bag"
    BagWriter(bag).close()
    return {
        "good": write_suite_bag(tmp_path / "good"),
        "missing": tmp_path / "does-not-exist",
        "missing_yaml": tmp_path / "nope.yaml",
        "under_file": a_file / "out",  # a parent that is a file: cannot be created
        "deep_under_file": a_file / "x" / "y" / "out",
        "bag": bag,
        "tmp": tmp_path,
    }


def test_wrong_paths(paths: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    missing, yaml_ = str(paths["missing"]), str(paths["missing_yaml"])
    out = str(paths["tmp"] / "out")
    cases = [
        (["run", "--params", yaml_, "--out", out], yaml_),
        (["run", "--params", str(paths["tmp"]), "--out", out], str(paths["tmp"])),
        (["simulate", "--params", yaml_, "--out", out], yaml_),
        (["sweep", "--params", yaml_, "--out", out, "--param", "k_ps", "--values", "1e4"], yaml_),
        (["trigger-test", missing], missing),
        (["trigger-test", str(paths["good"]), "--params", yaml_], yaml_),
        (["compare", missing], missing),
        (["compare", str(paths["good"]), missing], missing),
        (["bag", "info", missing], missing),
        (["bag", "repair", missing], missing),
        (["paper", "--params", yaml_, "--out", out], yaml_),
    ]
    for argv, named in cases:
        TRIED.add(" ".join(argv[:2]) + ":missing")
        code = main(argv)
        line = _error(capsys)
        assert code == 2, argv
        assert named in line, (argv, line)
        assert not Path(out).exists(), argv


def test_unwritable_outputs(paths: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    bag = str(paths["good"])
    for key in ("under_file", "deep_under_file"):
        target = str(paths[key])
        cases = [
            ["run", "--params", str(PARAMS), "--out", target],
            ["simulate", "--out", target],
            ["compare", bag, "--out", target],
            ["bag", "repair", bag, "--out", target],
            ["demo", "--out", target],
            ["paper", "--out", target],
            ["sweep", "--out", target, "--param", "k_ps", "--values", "1e4"],
        ]
        for argv in cases:
            TRIED.add(f"{argv[0]}:{key}")
            try:
                code = main(argv)
            except SystemExit as exc:  # an argparse usage error would be a test bug
                pytest.fail(f"{argv}: usage error {exc}")
            line = _error(capsys)
            assert code == 2, (argv, line)
            assert "cannot create" in line or "not a directory" in line, (argv, line)
            assert not Path(target).exists()


def test_existing_bag_refused_unless_overwrite(
    paths: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    bag = paths["bag"]
    before = (bag / "metadata.yaml").read_text()
    notes = paths["tmp"] / "notes"
    notes.mkdir()
    (notes / "keep.txt").write_text("mine")
    cases = [
        (["run", "--out", str(bag)], "already exists (use --overwrite"),
        (["run", "--out", str(notes)], "already exists (use --overwrite"),
        (["bag", "repair", str(bag), "--out", str(bag)], "is the bag being repaired"),
    ]
    for argv, message in cases:
        TRIED.add(" ".join(argv[:2]) + ":exists")
        assert main(argv) == 2, argv
        assert message in _error(capsys), argv
    assert (bag / "metadata.yaml").read_text() == before
    assert (notes / "keep.txt").read_text() == "mine"


def test_overwrite_replaces_a_bag_but_never_other_files(
    ros_env: dict[str, str], paths: dict[str, Path]
) -> None:
    # a real run (in one process, as a subprocess: the command line as a user runs it)
    short = ["--set", "t_end=0.0005", "--set", "peak_window=[0.0, 0.0005]"]
    notes = paths["tmp"] / "notes"
    notes.mkdir()
    (notes / "keep.txt").write_text("mine")
    TRIED.add("run:overwrite-non-bag")
    base = ["run", "--in-process", "--discovery", "off", "--overwrite", "--out"]
    done = psmeid([*base, str(notes), *short], ros_env)
    assert done.returncode == 2
    (line,) = done.stderr.strip().splitlines()
    assert "holds files other than a bag's" in line and "Traceback" not in done.stderr
    assert (notes / "keep.txt").read_text() == "mine"
    TRIED.add("run:overwrite-bag")
    bag = paths["bag"]
    done = psmeid([*base, str(bag), *short], ros_env)
    assert done.returncode == 0, done.stderr
    assert read_run(bag).n_samples == 51  # the new run replaced the empty old bag


def test_count_of_cli_bad_inputs() -> None:
    assert len(TRIED) >= 25, len(TRIED)
    print(f"\ndistinct command-line bad inputs tried: {len(TRIED)}")
