"""One exception hierarchy for the whole suite.

Every error a user can cause derives from :class:`PsmeidError`; the command line
prints its message on one line and exits non-zero, without a traceback.
"""

from __future__ import annotations

__all__ = ["BagError", "FirmwareError", "ParameterError", "PsmeidError"]


class PsmeidError(Exception):
    """Root of every error raised on purpose by psmeid_ros."""


def shown(value: object, limit: int = 120) -> str:
    """``repr(value)`` for an error line: cut to about ``limit`` characters (an integer of
    thousands of digits, whose repr Python refuses past 4,300 digits, by its size)."""
    try:
        text = repr(value)
    except ValueError:
        digits = int(getattr(value, "bit_length", lambda: 0)() * 0.30103) + 1
        return f"<an integer of about {digits} digits>"
    if len(text) > limit:
        text = f"{text[: limit - 20]}... ({len(text)} characters)"
    return text


class ParameterError(PsmeidError, ValueError):
    """A parameter has a bad name, type or value.

    Args:
        key: the parameter name as the user wrote it.
        value: the offending value.
        allowed: a human-readable description of the allowed range.
        source: where the value came from (file, ``--set``, ROS parameter), optional.
    """

    def __init__(self, key: str, value: object, allowed: str, source: str | None = None) -> None:
        self.key = key
        self.value = value
        self.allowed = allowed
        self.source = source
        where = f" (from {source})" if source else ""
        name = key if len(key) <= 80 else key[:60] + "..."
        super().__init__(
            f"parameter '{name}' = {shown(value)}{where} is invalid: allowed {allowed}"
        )


class BagError(PsmeidError):
    """A bag cannot be written, opened or read as asked."""


class FirmwareError(PsmeidError):
    """The trigger firmware could not be built, loaded or run, or the board answered wrongly
    (a fail-safe, a protocol error, a QEMU that died)."""
