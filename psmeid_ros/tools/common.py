"""Shared command-line plumbing: parameter options and output directories."""

from __future__ import annotations

import argparse
import contextlib
import os
import shutil
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import psmeid_ros.model.plant  # noqa: F401  (registers the model's step checks: dt, dt: auto)
from psmeid_ros.errors import PsmeidError
from psmeid_ros.params.physics import PlantParams
from psmeid_ros.params.run_config import load_plant_params
from psmeid_ros.params.table import TABLE, TRIGGER_CORE_KEYS

__all__ = [
    "DEFAULT_PARAMS",
    "add_domain_argument",
    "add_param_arguments",
    "check_path",
    "domain_id",
    "ensure_out_dir",
    "env_domain_id",
    "params_from_args",
    "print_raw_peak_note",
    "staged_output",
]

#: Longest file name (one path component) and path Linux takes, bytes.
NAME_MAX, PATH_MAX = 255, 4096

#: params/paper.yaml of the checkout when run from it, else the built-in Table 1 defaults.
DEFAULT_PARAMS = Path(__file__).resolve().parents[2] / "params" / "paper.yaml"


def add_param_arguments(parser: argparse.ArgumentParser) -> None:
    """--params FILE and repeatable --set key=value."""
    parser.add_argument(
        "--params",
        metavar="FILE",
        default=None,
        help="ROS 2 parameter file (default: params/paper.yaml, Table 1 of the paper)",
    )
    parser.add_argument(
        "--set",
        dest="overrides",
        metavar="KEY=VALUE",
        action="append",
        default=[],
        help="override one parameter (repeatable), validated like the file",
    )


def add_trigger_core_arguments(parser: argparse.ArgumentParser) -> None:
    """One option per key of the trigger's decision core, from the parameter table:
    ``--detector`` for ``detector_signal``, ``--<key>`` (dashes for underscores) for the
    others, each with the table's type, choices and meaning; unset options keep the
    parameter file's value."""
    for key in TRIGGER_CORE_KEYS:
        spec = TABLE[key].spec
        flag = "--detector" if key == "detector_signal" else "--" + key.replace("_", "-")
        kind: dict[str, Any] = {}
        if spec.kind in ("int", "float"):
            kind["type"] = int if spec.kind == "int" else float
        elif spec.choices:
            kind["choices"] = spec.choices
        unit = f" [{spec.unit}]" if spec.unit else ""
        parser.add_argument(
            flag,
            dest=key,
            default=None,
            help=f"{spec.doc}{unit} (default: the parameter file's)",
            **kind,
        )


def domain_id(text: str) -> int | str:
    """``--domain-id``: a ROS_DOMAIN_ID in [0, 232], ``auto`` (a free one, reserved for the
    command) or ``env`` (the environment's). One meaning in every verb that takes it."""
    if text in ("auto", "env"):
        return text
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a number, 'auto' or 'env'") from None
    if not 0 <= value <= 232:
        raise argparse.ArgumentTypeError(f"{value} is outside [0, 232]")
    return value


def env_domain_id() -> int:
    """The exported ROS_DOMAIN_ID (0, rmw's default, when it is not set or empty).

    Raises:
        PsmeidError: a value that is not an integer in [0, 232].
    """
    text = os.environ.get("ROS_DOMAIN_ID", "").strip()
    if not text:
        return 0
    try:
        value = domain_id(text)
    except argparse.ArgumentTypeError as exc:
        raise PsmeidError(f"ROS_DOMAIN_ID={text!r} in the environment: {exc}") from None
    if not isinstance(value, int):
        raise PsmeidError(f"ROS_DOMAIN_ID={text!r} in the environment is not a number")
    return value


def add_domain_argument(parser: argparse.ArgumentParser, *, default: str = "env") -> None:
    """``--domain-id ID|auto|env`` (see :func:`domain_id`). ``default='auto'`` means: the
    exported ROS_DOMAIN_ID when there is one (as every ROS tool), else a free domain."""
    shown = default
    if default == "auto":
        shown = "the exported ROS_DOMAIN_ID, else auto"
        if os.environ.get("ROS_DOMAIN_ID", "").strip():
            default = "env"
    parser.add_argument(
        "--domain-id",
        type=domain_id,
        default=default,
        metavar="ID|auto|env",
        help="ROS_DOMAIN_ID: a number, 'auto' (a free one, reserved while the command runs) "
        f"or 'env' (the environment's) (default: {shown})",
    )


def params_from_args(args: argparse.Namespace, **extra: object) -> PlantParams:
    """PlantParams from --params/--set plus tool options (``extra``, None = not given)."""
    path = args.params
    if path is None and DEFAULT_PARAMS.is_file():
        path = DEFAULT_PARAMS
    overrides = [*args.overrides]
    overrides += [f"{k}={v}" for k, v in extra.items() if v is not None]
    return load_plant_params(path, overrides)


def check_path(path: str | Path, what: str) -> Path:
    """Refuse a path the OS cannot take (a name over 255 bytes, a path over 4,096), in one
    line, before anything is started or written."""
    p = Path(path)
    raw = os.fsencode(str(p))
    shown = str(p) if len(str(p)) <= 80 else f"{str(p)[:60]}... ({len(str(p))} characters)"
    if len(raw) >= PATH_MAX:
        raise PsmeidError(
            f"{what} '{shown}' is too long: {len(raw)} bytes (at most {PATH_MAX - 1})"
        )
    for part in p.parts:
        if len(os.fsencode(part)) > NAME_MAX:
            raise PsmeidError(
                f"{what} '{shown}' has a name of {len(os.fsencode(part))} bytes (at most "
                f"{NAME_MAX} per name)"
            )
    return p


def ensure_out_dir(path: str | Path) -> Path:
    """Create an output directory, or fail with one clear line."""
    out = check_path(path, "output directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise PsmeidError(f"cannot create output directory '{out}': {exc.strerror}") from None
    if not os.access(out, os.W_OK):
        raise PsmeidError(f"output directory '{out}' is not writable")
    return out


def print_raw_peak_note(params: PlantParams) -> None:
    """One line on stderr when a raw peak tip acceleration was reported from a model the
    convergence study shows unconverged (``simulate``, ``run`` and ``compare`` call it)."""
    from psmeid_ros.analysis.convergence import raw_peak_note

    note = raw_peak_note(params)
    if note:
        print(note, file=sys.stderr)


@contextlib.contextmanager
def staged_output(out: Path, *, created: bool) -> Iterator[Path]:
    """Write a command's files into a staging directory inside ``out``, then move them in.

    If writing fails (a full disk, ENOSPC; any OSError), the staging directory is removed,
    and ``out`` too when this command ``created`` it and it is empty, so nothing
    half-written stays; the error is one line naming the cause.

    Raises:
        PsmeidError: a write failed.
    """
    stage = out / f".psmeid-partial-{os.getpid()}"
    try:
        stage.mkdir()
        yield stage
        for f in sorted(stage.iterdir()):
            f.replace(out / f.name)
        stage.rmdir()
    except OSError as exc:
        shutil.rmtree(stage, ignore_errors=True)
        if created:
            with contextlib.suppress(OSError):
                out.rmdir()  # only if empty
        cause = exc.strerror or str(exc)
        where = f" ({Path(str(exc.filename)).name})" if exc.filename else ""
        raise PsmeidError(f"cannot write the output into '{out}'{where}: {cause}") from None
