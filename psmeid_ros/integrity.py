"""Run integrity: foreign traffic on the suite's topics and what a bag covers (pure).

Small checks the nodes, the launcher and the readers call; none imports rclpy, so a node
rework keeps them by calling the same functions.

- :func:`publisher_fault`: more publishers on a suite topic than the run has (another run,
  or a rogue publisher, on the same ROS domain).
- :func:`status_fault` / :func:`release_fault`: what the plant receives answers a sample it
  never published, or repeats an answer (a second trigger).
- :func:`stream_faults`: the recorded stream of a bag: sample indices that repeat or jump,
  statuses and releases answering samples that were never recorded, a second release.
- :class:`Coverage`: the sim-time interval a bag holds, and :func:`check_window` refusing
  a peak window it does not cover.

Times in s (sim time), sample indices k (sample k at ``k * sample_period``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from psmeid_ros.errors import PsmeidError

__all__ = [
    "Coverage",
    "ForeignTrafficError",
    "IncompleteBagError",
    "PublisherWatch",
    "check_window",
    "coverage_of",
    "publisher_fault",
    "release_fault",
    "status_fault",
    "stream_faults",
]

#: The hint every foreign-traffic line ends with.
FOREIGN_HINT = "another run or publisher on this ROS_DOMAIN_ID? (psmeid run --domain-id auto)"


class ForeignTrafficError(PsmeidError):
    """Messages on the suite's topics that the run's own nodes did not send."""


class IncompleteBagError(PsmeidError):
    """A bag does not cover the sim-time window a result needs."""


def publisher_fault(topic: str, count: int, expected: int = 1) -> str | None:
    """A fault line when ``topic`` has more than ``expected`` publishers (None: fine)."""
    if count <= expected:
        return None
    return (
        f"foreign traffic: {count} publishers on {topic} (the run has {expected}); {FOREIGN_HINT}"
    )


class PublisherWatch:
    """The publisher count of some topics, checked at most every ``period_s`` (s, wall).

    Args:
        expected: topic (as the node resolved it) -> publishers the run has on it.
        period_s: shortest time between two graph queries.
    """

    def __init__(self, expected: Mapping[str, int], period_s: float = 0.1) -> None:
        self.expected = dict(expected)
        self.period_s = period_s
        self._next = 0.0

    def check(self, count: Callable[[str], int], now: float) -> str | None:
        """A fault line when a topic has more publishers than expected (None: fine, or
        not checked yet); ``count(topic)`` is the node's graph query, ``now`` in s."""
        if now < self._next:
            return None
        self._next = now + self.period_s
        for topic, expected in self.expected.items():
            fault = publisher_fault(topic, count(topic), expected)
            if fault is not None:
                return fault
        return None


def status_fault(k: int, published_last: int, answered_last: int) -> str | None:
    """A status for sample ``k`` received by the plant, which published samples
    0..``published_last`` and already had answers up to ``answered_last``.

    Returns a fault line for an answer to a sample never published, or for an answer
    repeated (two triggers answer), else None.
    """
    if k > published_last:
        return (
            f"foreign traffic: a trigger status answers sample {k}, which this plant never "
            f"published (last published: {published_last}); {FOREIGN_HINT}"
        )
    if 0 <= k <= answered_last:
        return (
            f"foreign traffic: sample {k} answered twice (answers up to {answered_last} "
            f"already received): a second trigger; {FOREIGN_HINT}"
        )
    return None


def release_fault(answers_sample: int, published_last: int, have_release: bool) -> str | None:
    """A release command received by the plant: a second one, or one answering a sample
    never published, is foreign (None: fine)."""
    if have_release:
        return (
            f"foreign traffic: a second release command (answers sample {answers_sample}); "
            f"{FOREIGN_HINT}"
        )
    if answers_sample > published_last:
        return (
            f"foreign traffic: a release command answers sample {answers_sample}, which this "
            f"plant never published (last published: {published_last}); {FOREIGN_HINT}"
        )
    return None


def stream_faults(
    sample_index: NDArray[np.int64],
    duplicates: int,
    status_index: NDArray[np.int64] | None,
    release_answers: Sequence[int],
    *,
    complete: bool = False,
) -> list[str]:
    """What is wrong with a recorded run's message stream (empty: nothing).

    A status or release answering a sample after the last one recorded is foreign only
    in a ``complete`` bag: a run cut short can hold the answer to a sample that was in
    flight to the logger when it ended. In a bag with samples missing, answers to the
    missing ones are lost data (the sample index jump is reported), not foreign.

    Args:
        sample_index: recorded sample indices, sorted, duplicates already dropped.
        duplicates: samples dropped because their index was already recorded.
        status_index: the recorded statuses' sample indices, in record order (None: none).
        release_answers: ``answers_sample`` of each recorded release command.
    """
    out: list[str] = []
    n = int(sample_index.size)
    if duplicates:
        out.append(f"foreign traffic: {duplicates} sample index(es) recorded twice; {FOREIGN_HINT}")
    if n and not np.array_equal(sample_index, np.arange(n)):
        gaps = np.nonzero(np.diff(sample_index) != 1)[0]
        if int(sample_index[0]) != 0:
            where = f"the first recorded sample is {int(sample_index[0])}, not 0"
        else:
            i = int(gaps[0])
            where = f"sample {int(sample_index[i])} is followed by {int(sample_index[i + 1])}"
        out.append(f"sample indices jump: {where} ({n} samples recorded)")
    last = int(sample_index[-1]) if n else -1
    gapless = bool(n) and int(sample_index[0]) == 0 and last == n - 1

    def stray(k: int) -> bool:
        # only a gapless bag tells: with samples missing (a dropped chunk), an answer to
        # a missing sample is lost data, not foreign traffic
        return gapless and (k < 0 or (complete and k > last))

    if status_index is not None and status_index.size:
        uniq, counts = np.unique(status_index, return_counts=True)
        if np.any(counts > 1):
            k = int(uniq[np.argmax(counts > 1)])
            out.append(
                f"foreign traffic: {int(np.sum(counts - 1))} trigger status(es) repeat a "
                f"sample (first: {k}): a second trigger; {FOREIGN_HINT}"
            )
        strays = [int(k) for k in uniq if stray(int(k))]
        if strays:
            out.append(
                f"foreign traffic: {len(strays)} trigger status(es) answer samples never "
                f"recorded (first: {strays[0]}); {FOREIGN_HINT}"
            )
    if len(release_answers) > 1:
        out.append(
            f"foreign traffic: {len(release_answers)} release commands recorded (answering "
            f"samples {', '.join(str(k) for k in release_answers[:5])}); a run sends at most "
            f"one; {FOREIGN_HINT}"
        )
    stray_rel = [k for k in release_answers if stray(k)]
    if stray_rel:
        out.append(
            f"foreign traffic: a release command answers sample {stray_rel[0]}, which was "
            f"never recorded; {FOREIGN_HINT}"
        )
    return out


@dataclass(frozen=True)
class Coverage:
    """The sim-time interval a bag holds.

    Attributes:
        first_s, last_s: first and last sample time, s.
        n_samples: samples recorded.
        expected_samples: samples of the whole run (``n_samples`` of its parameters + 1).
        end_s: sim time of the run's last sample (its ``t_end``), s.
        gaps: (after, before) sample times around each missing stretch, s.
    """

    first_s: float
    last_s: float
    n_samples: int
    expected_samples: int
    end_s: float
    gaps: tuple[tuple[float, float], ...] = ()

    @property
    def complete(self) -> bool:
        """Every sample of the run is there."""
        return self.n_samples >= self.expected_samples and not self.gaps

    def describe(self) -> str:
        """``covers 0-5.370 ms of 0-10.000 ms (538 of 1001 samples, ...)``."""
        text = (
            f"covers {self.first_s * 1e3:.3f}-{self.last_s * 1e3:.3f} ms of "
            f"0-{self.end_s * 1e3:.3f} ms ({self.n_samples} of {self.expected_samples} samples"
        )
        if self.gaps:
            a, b = self.gaps[0]
            text += f"; {len(self.gaps)} gap(s), the first {a * 1e3:.3f}-{b * 1e3:.3f} ms"
        return text + ")"

    def missing_in(self, window: tuple[float, float], period: float) -> str | None:
        """What of ``window`` (clipped to the run, s) the bag lacks (None: all there)."""
        t0 = max(0.0, window[0])
        t1 = min(self.end_s, window[1])
        if self.n_samples == 0:
            return "no samples"
        tol = 0.5 * period
        if self.first_s > t0 + tol:
            return f"{t0 * 1e3:.3f}-{self.first_s * 1e3:.3f} ms"
        if self.last_s < t1 - tol:
            return f"{self.last_s * 1e3:.3f}-{t1 * 1e3:.3f} ms"
        for a, b in self.gaps:
            if b > t0 and a < t1:
                return f"{a * 1e3:.3f}-{b * 1e3:.3f} ms"
        return None


def coverage_of(t: NDArray[np.float64], period: float, expected_samples: int) -> Coverage:
    """The coverage of sorted sample times ``t`` (s) of a run of ``expected_samples``
    samples every ``period`` s."""
    end = (expected_samples - 1) * period
    if t.size == 0:
        return Coverage(0.0, 0.0, 0, expected_samples, end)
    d = np.diff(t)
    idx = np.nonzero(d > 1.5 * period)[0]
    gaps = tuple((float(t[i]), float(t[i + 1])) for i in idx)
    return Coverage(float(t[0]), float(t[-1]), int(t.size), expected_samples, end, gaps)


def check_window(
    cov: Coverage, window: tuple[float, float], period: float, *, what: str, partial: bool
) -> str | None:
    """Refuse peaks over ``window`` (s) that ``cov`` does not cover.

    Returns:
        None when the window is covered; with ``partial``, the mark to print next to the
        peaks (``partial: ...``).

    Raises:
        IncompleteBagError: the window is not covered and ``partial`` is False.
    """
    missing = cov.missing_in(window, period)
    if missing is None:
        return None
    text = (
        f"{what} {cov.describe()}; the peak window "
        f"{window[0] * 1e3:g}-{window[1] * 1e3:g} ms lacks {missing}"
    )
    if not partial:
        raise IncompleteBagError(f"{text} (--partial gives the peaks over what is there, marked)")
    return f"partial: {text}"
