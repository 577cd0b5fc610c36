"""Compare the board's out records with the Python core, sample for sample."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from psmeid_ros.firmware.job import Segment, first_difference


def assert_same_records(board: np.ndarray, segments: Sequence[Segment]) -> None:
    """Every state field of every sample equal (NaN values: both NaN)."""
    diff = first_difference(board, segments)
    assert diff is None, diff
