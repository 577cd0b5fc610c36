"""``psmeid firmware build|size|measure|stream|pil``: the trigger firmware on the emulated boards.

* ``build``: host library and both board images; prints their paths.
* ``size``: code sizes per board.
* ``measure``: exact instruction counts of trigger_step (ARMED mean, worst) and the deadline
  slack per sample at 100 kHz under -icount, on both cores; ``--json`` prints per core
  (``cortex-m3``, ``cortex-m4f``) ``armed_mean_instructions``, ``worst_instructions``,
  ``code_bytes`` and the slack figures.
* ``stream``: a stream (a recorded bag, or an offline simulation; optionally perturbed)
  decided on the board(s); every sample's full state compared with the Python core.
* ``pil``: the same stream sample by sample through the board in the loop (UART frames).
Trigger flags are trigger-test's (``--detector``, ``--threshold``, ``--debounce``,
``--delay-samples``, ``--max-gap``, ``--stuck-samples``, ``--params``). Exit status 0 when
every comparison holds, 1 when one differs, 2 on bad input.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

import numpy as np

from psmeid_ros.errors import ParameterError
from psmeid_ros.firmware.toolchain import BOARDS, CORE_NAMES, build, code_size
from psmeid_ros.params.physics import PlantParams
from psmeid_ros.params.table import DAMPER_TYPES
from psmeid_ros.tools.common import add_trigger_core_arguments
from psmeid_ros.trigger.core import STATE_ARMED, TriggerCore, TriggerParams

__all__ = ["ACTIONS", "add_arguments", "run"]

#: The sub-verbs and what each does (the ``--help`` text).
ACTIONS = {
    "build": "build the host library and the board image(s), print their paths",
    "size": "code sizes per board (trigger.o text, trigger_step, the whole image)",
    "measure": "instruction counts of trigger_step (ARMED mean, worst) and the deadline "
    "slack per sample at 100 kHz under QEMU -icount",
    "stream": "decide a stream (--bag, or an offline --damper run) on the board(s) and "
    "compare every sample's state with the Python core",
    "pil": "the same stream sample by sample through the board in the loop (UART frames)",
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "action",
        choices=ACTIONS,
        metavar="{" + ",".join(ACTIONS) + "}",
        help="; ".join(f"{name}: {text}" for name, text in ACTIONS.items()),
    )
    parser.add_argument(
        "--board",
        choices=(*BOARDS, "both"),
        default="both",
        help="emulated board: "
        + ", ".join(f"{b} ({text})" for b, text in BOARDS.items())
        + " or both (default: both)",
    )
    parser.add_argument("--bag", default=None, help="take the samples of this recorded bag")
    parser.add_argument(
        "--damper",
        choices=DAMPER_TYPES,
        default="psmeid",
        help="else simulate this damper offline (default psmeid)",
    )
    parser.add_argument("--perturb", default=None, help="a perturbation of trigger/perturb.py")
    parser.add_argument("--seed", type=int, default=0, help="seed of the perturbation")
    parser.add_argument(
        "--params",
        default=None,
        metavar="FILE",
        help="parameter file with a psmeid_trigger section",
    )
    add_trigger_core_arguments(parser)
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def _stream(args: argparse.Namespace) -> tuple[TriggerParams, np.ndarray, np.ndarray]:
    from psmeid_ros.tools.trigger_test import load_stream, trigger_params_for

    if args.bag:
        stream, plant = load_stream(args.bag, params_file=args.params)
        params = trigger_params_for(args, plant)
        ticks = np.asarray(stream.ticks, dtype=np.uint64)
        values = np.asarray(stream.signal(params.detector_signal), dtype=np.float64)
    else:
        from psmeid_ros.model import simulate

        plant = PlantParams(damper=args.damper)
        params = trigger_params_for(args, plant)
        res = simulate(plant)
        ticks = np.arange(res.t.size, dtype=np.uint64)
        values = np.asarray(getattr(res, params.detector_signal), dtype=np.float64)
    if args.perturb:
        from psmeid_ros.trigger.perturb import PERTURBATIONS

        if args.perturb not in PERTURBATIONS:
            raise ParameterError("--perturb", args.perturb, "one of " + ", ".join(PERTURBATIONS))
        ticks, values = PERTURBATIONS[args.perturb](ticks, values, seed=args.seed)
    return params, ticks, values


def _python_states(
    params: TriggerParams, ticks: np.ndarray, values: np.ndarray
) -> list[tuple[Any, ...]]:
    core = TriggerCore(params)
    out = []
    for k, x in zip(ticks.tolist(), values.tolist(), strict=True):
        a = core.step(int(k), float(x))
        out.append((a, core.state, core.faults, core.count, core.k_det, core.k_last))
    return out


def run(args: argparse.Namespace) -> int:
    boards = list(BOARDS) if args.board == "both" else [args.board]
    if args.action == "build":
        for target in ("host", *boards):
            print(build(target))
        return 0
    if args.action == "size":
        sizes = {CORE_NAMES[b]: code_size(b).__dict__ for b in boards}
        print(json.dumps(sizes, indent=2) if args.json else "\n".join(map(str, sizes.values())))
        return 0
    params, ticks, values = _stream(args)
    from psmeid_ros.firmware.job import Segment, first_difference

    seg = Segment.of(params, ticks, values)
    out: dict[str, Any] = {}
    ok = True
    for board in boards:
        name = CORE_NAMES[board]
        if args.action == "measure":
            from psmeid_ros.firmware.measure import count_instructions, slack_stats
            from psmeid_ros.firmware.qemu import run_table

            ic = count_instructions([seg], board=board)
            status, table = run_table([seg], board=board)
            armed = ic.in_states([STATE_ARMED])
            out[name] = {
                "armed_mean_instructions": round(sum(armed) / len(armed), 2) if armed else None,
                "armed_max_instructions": max(armed) if armed else None,
                "worst_instructions": ic.worst,
                "mean_instructions": round(ic.mean, 2),
                "code_bytes": code_size(board).trigger_text,
                "board_status": table.status,
                **slack_stats(table.records["slack"]).as_dict(),
            }
        elif args.action == "stream":
            from psmeid_ros.firmware.qemu import run_table

            status, table = run_table([seg], board=board)
            diff = first_difference(table.records, [seg])
            same = status == 0 and diff is None
            ok &= same
            out[name] = {
                "samples": int(table.records.size),
                "identical": same,
                "first_difference": diff,
                "board_status": table.status,
                "releases": int((table.records["action"] == 1).sum()),
            }
        else:
            from psmeid_ros.firmware.pil import PilBoard

            want = _python_states(params, ticks, values)
            got = []
            with PilBoard(params, board=board) as b:
                for k, x in zip(ticks.tolist(), values.tolist(), strict=True):
                    a = b.step(int(k), float(x))
                    got.append((a, b.state, b.faults, b.count, b.k_det, b.k_last))
                rt = np.asarray(b.round_trip_s) * 1e6
                slack = min(b.slack_us) if b.slack_us else None
            same = got == want
            ok &= same
            out[name] = {
                "samples": len(got),
                "identical": same,
                "round_trip_mean_us": round(float(rt.mean()), 1) if rt.size else None,
                "round_trip_p99_us": round(float(np.percentile(rt, 99)), 1) if rt.size else None,
                "slack_min_us": slack,
            }
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        for name, d in out.items():
            print(name + ": " + ", ".join(f"{k} {v}" for k, v in d.items()))
    return 0 if ok else 1
