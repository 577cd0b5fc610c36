"""Named phases of a long offline job (``psmeid paper``, ``convergence``, ``sweep``) on stderr.

On a terminal each phase prints one line when it starts (``psmeid paper: [3/9] the
convergence study ...``) and one when it ends with its wall time; the run bars of
:mod:`psmeid_ros.analysis.executors` appear between them. Off a terminal (a pipe, a file,
``--json``) nothing is printed, so the output stays what the command documents.
"""

from __future__ import annotations

import contextlib
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from typing import Any, TextIO

__all__ = ["Phases", "progress_wanted"]


def progress_wanted(progress: bool | None) -> bool:
    """``progress`` as given, or (None) whether stderr is a terminal."""
    return sys.stderr.isatty() if progress is None else progress


class Phases:
    """The phases of one command, numbered when their count is known.

    Args:
        command: printed first on each line, e.g. ``psmeid paper``.
        total: number of phases (None: unnumbered).
        progress: True / False, or None for "only when stderr is a terminal".
        stream: where the lines go (default: stderr).
    """

    def __init__(
        self,
        command: str,
        total: int | None = None,
        *,
        progress: bool | None = None,
        stream: TextIO | None = None,
    ) -> None:
        self.command = command
        self.total = total
        self.enabled = progress_wanted(progress)
        self.stream = stream
        self.count = 0
        self.start = time.perf_counter()

    def _print(self, text: str) -> None:
        if self.enabled:
            print(f"{self.command}: {text}", file=self.stream or sys.stderr, flush=True)

    @contextlib.contextmanager
    def __call__(self, name: str) -> Iterator[None]:
        """One phase: a line when it starts, a line with its wall time when it ends."""
        self.count += 1
        tag = f"[{self.count}/{self.total}] " if self.total else ""
        self._print(f"{tag}{name} ...")
        t0 = time.perf_counter()
        yield
        self._print(f"{tag}{name}: done in {time.perf_counter() - t0:.1f} s")

    def wrap(self, unit: str) -> Callable[[Iterable[Any]], Iterable[Any]]:
        """A wrapper of an iterable that shows a tqdm bar of ``unit`` when enabled."""

        def bar(items: Iterable[Any]) -> Iterable[Any]:
            if not self.enabled:
                return items
            from tqdm import tqdm

            listed = list(items)
            return tqdm(listed, unit=unit, file=self.stream or sys.stderr, leave=False)

        return bar

    def elapsed(self) -> float:
        """Seconds since the phases were created (the job's wall time so far)."""
        return time.perf_counter() - self.start
