"""How one parameter is checked: the one table-driven validation of the suite (pure).

Every parameter the suite reads (:data:`psmeid_ros.params.table.TABLE`: physics and node
options) has a :class:`ParamSpec`; :func:`coerce`
checks a raw value (YAML, ``--set``, ``-p``, a ROS parameter set at run time) against it
and raises the one-line :class:`~psmeid_ros.errors.ParameterError` naming the key, the
value and the allowed range. Nodes, launcher and offline tools all use it, so a value is
refused with the same words wherever it is given.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from psmeid_ros.errors import ParameterError

__all__ = ["ParamSpec", "closest", "coerce", "did_you_mean"]


def closest(word: str, known: Iterable[str]) -> str | None:
    """The known name closest to a mistyped one (``treshold`` -> ``threshold``), or None."""
    near = difflib.get_close_matches(word, list(known), n=1, cutoff=0.6)
    return near[0] if near else None


def did_you_mean(word: str, known: Iterable[str]) -> str:
    """``"; did you mean 'threshold'?"`` for a mistyped name, or ``""``: the tail of the
    suite's unknown-name messages (keys, node sections)."""
    near = closest(word, known)
    return f"; did you mean '{near}'?" if near else ""


@dataclass(frozen=True)
class ParamSpec:
    """How one parameter is checked.

    Attributes:
        kind: ``float``, ``int``, ``str`` (one of ``choices``), ``text`` (any non-empty
            string), ``str_list`` (a non-empty list of ``choices``), ``bool``, ``window``
            (two floats) or ``float_or_auto`` (a float or ``None``/``"auto"``, ``F_w`` also
            ``"measured"``).
        lo, hi: inclusive bounds for numbers; ``lo_open`` makes the lower bound exclusive.
        choices: allowed strings for ``str`` parameters.
        unit: SI unit, for messages and docs.
        doc: one-line meaning.
    """

    kind: str
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    choices: tuple[str, ...] = ()
    unit: str = ""
    doc: str = ""

    def describe(self) -> str:
        """Human-readable allowed range."""
        if self.kind == "str":
            return "one of " + ", ".join(repr(c) for c in self.choices)
        if self.kind == "text":
            return "a non-empty string"
        if self.kind == "str_list":
            return "a list of " + ", ".join(self.choices)
        if self.kind == "bool":
            return "true or false"
        lo = "-inf" if self.lo is None else f"{self.lo:g}"
        hi = "inf" if self.hi is None else f"{self.hi:g}"
        bracket = "(" if self.lo_open else "["
        unit = f" {self.unit}" if self.unit else ""
        rng = f"{bracket}{lo}, {hi}]{unit}"
        if self.kind == "int":
            return f"an integer in {rng}"
        if self.kind == "window":
            return f"two numbers [t0, t1] with 0 <= t0 < t1, in {unit.strip() or 's'}"
        if self.kind == "float_or_auto":
            extra = " or 'measured'" if "measured" in self.choices else ""
            return f"a finite number in {rng}, or 'auto' (null){extra}"
        return f"a finite number in {rng}"


def coerce(key: str, value: Any, spec: ParamSpec, source: str | None) -> Any:
    """Check one raw value against its spec and return it in canonical type."""

    def bad() -> ParameterError:
        return ParameterError(key, value, spec.describe(), source)

    if spec.kind == "bool":
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("true", "false"):
            return value.lower() == "true"
        raise bad()
    if spec.kind == "str":
        if isinstance(value, str) and value in spec.choices:
            return value
        raise bad()
    if spec.kind == "text":
        if isinstance(value, str) and value.strip():
            return value
        raise bad()
    if spec.kind == "str_list":
        if isinstance(value, str) or not isinstance(value, (list, tuple)) or not value:
            raise bad()
        if any(not isinstance(v, str) or v not in spec.choices for v in value):
            raise bad()
        return tuple(dict.fromkeys(value))
    if spec.kind == "window":
        if not isinstance(value, (list, tuple)) or len(value) != 2:
            raise bad()
        t0, t1 = (_number(key, v, spec, source) for v in value)
        if not (0.0 <= t0 < t1):
            raise bad()
        return (t0, t1)
    if spec.kind == "float_or_auto":
        if value is None or (isinstance(value, str) and value.lower() == "auto"):
            return None
        if isinstance(value, str) and value in spec.choices:
            return value
    if spec.kind == "int":
        if isinstance(value, bool):
            raise bad()
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        if isinstance(value, str):
            try:
                value = int(value)
            except ValueError:
                raise bad() from None
        if not isinstance(value, int):
            raise bad()
        _check_range(key, float(value), spec, source, value)
        return value
    return _number(key, value, spec, source)


def _number(key: str, value: Any, spec: ParamSpec, source: str | None) -> float:
    """A finite float within the spec's bounds (numeric strings such as YAML's ``5e6`` accepted)."""
    if isinstance(value, bool):
        raise ParameterError(key, value, spec.describe(), source)
    if isinstance(value, str):
        try:
            number = float(value)
        except ValueError:
            raise ParameterError(key, value, spec.describe(), source) from None
    elif isinstance(value, (int, float)):
        number = float(value)
    else:
        raise ParameterError(key, value, spec.describe(), source)
    _check_range(key, number, spec, source, value)
    return number


def _check_range(key: str, number: float, spec: ParamSpec, source: str | None, raw: Any) -> None:
    ok = math.isfinite(number)
    if ok and spec.lo is not None:
        ok = number > spec.lo if spec.lo_open else number >= spec.lo
    if ok and spec.hi is not None:
        ok = number <= spec.hi
    if not ok:
        raise ParameterError(key, raw, spec.describe(), source)
