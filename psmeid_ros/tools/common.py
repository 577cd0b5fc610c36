"""Shared command-line plumbing: parameter options and output directories."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from psmeid_ros.config import load_plant_params
from psmeid_ros.errors import PsmeidError
from psmeid_ros.model.params import PlantParams

__all__ = [
    "DEFAULT_PARAMS",
    "add_domain_argument",
    "add_param_arguments",
    "domain_id",
    "ensure_out_dir",
    "params_from_args",
    "print_raw_peak_note",
]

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


def add_domain_argument(parser: argparse.ArgumentParser, *, default: str = "env") -> None:
    """``--domain-id ID|auto|env`` (see :func:`domain_id`)."""
    parser.add_argument(
        "--domain-id",
        type=domain_id,
        default=default,
        metavar="ID|auto|env",
        help="ROS_DOMAIN_ID: a number, 'auto' (a free one, reserved while the command runs) "
        f"or 'env' (the environment's) (default: {default})",
    )


def params_from_args(args: argparse.Namespace, **extra: object) -> PlantParams:
    """PlantParams from --params/--set plus tool options (``extra``, None = not given)."""
    path = args.params
    if path is None and DEFAULT_PARAMS.is_file():
        path = DEFAULT_PARAMS
    overrides = [*args.overrides]
    overrides += [f"{k}={v}" for k, v in extra.items() if v is not None]
    return load_plant_params(path, overrides)


def ensure_out_dir(path: str | Path) -> Path:
    """Create an output directory, or fail with one clear line."""
    out = Path(path)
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
