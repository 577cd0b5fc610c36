"""Every verb, sub-verb and option of ``psmeid`` carries help text (the whole parser tree)."""

from __future__ import annotations

import argparse

from psmeid_ros.cli import build_parser


def _missing(parser: argparse.ArgumentParser, path: list[str]) -> list[str]:
    """Verbs, sub-verbs and options of ``parser`` (recursively) without help text."""
    out: list[str] = []
    for action in parser._actions:  # argparse has no public walk over its actions
        if isinstance(action, argparse._HelpAction):
            continue
        where = " ".join(path)
        if isinstance(action, argparse._SubParsersAction):
            helps = {a.dest: a.help for a in action._choices_actions}
            for name, sub in action.choices.items():
                if not helps.get(name):
                    out.append(f"{where} {name}: verb without help")
                out += _missing(sub, [*path, name])
            continue
        name = "/".join(action.option_strings) or action.dest
        if not action.help or action.help == argparse.SUPPRESS:
            out.append(f"{where} {name}: no help")
        elif not action.option_strings and action.choices:
            # a positional sub-verb (e.g. firmware's action): each choice is described
            out += [
                f"{where} {name}: sub-verb {c!r} not described"
                for c in action.choices
                if f"{c}:" not in action.help
            ]
    return out


def test_every_verb_sub_verb_and_option_has_help() -> None:
    assert _missing(build_parser(), ["psmeid"]) == []


def test_the_walk_finds_a_missing_help() -> None:
    parser = argparse.ArgumentParser(prog="x")
    sub = parser.add_subparsers()
    verb = sub.add_parser("verb")
    verb.add_argument("--flag")
    verb.add_argument("what", choices=("a", "b"), help="a: the first")
    assert _missing(parser, ["x"]) == [
        "x verb: verb without help",
        "x verb --flag: no help",
        "x verb what: sub-verb 'b' not described",
    ]


def test_firmware_help_describes_each_action_and_board() -> None:
    text = build_parser()._subparsers._group_actions[0].choices["firmware"].format_help()
    for word in ("build:", "size:", "measure:", "stream:", "pil:", "mps2-an385 (Cortex-M3"):
        assert word in " ".join(text.split())
