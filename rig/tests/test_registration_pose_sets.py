"""A registration pose counts the frame sets missing between its first and last set on the free-run grid
(rig/tiptrack/procedures/registration.py): what it warns about when the receive buffers overflowed within a pose."""

from __future__ import annotations

import numpy as np

from tiptrack.procedures.registration import _sets_missing

PERIOD_NS = 50_000_000  # 20 fps


def test_consecutive_sets_miss_none_and_each_gap_counts_the_periods_it_skips() -> None:
    grid = 8_700 * 10**9 + PERIOD_NS * np.arange(10, dtype=np.int64)
    assert _sets_missing(grid, 20.0) == 0
    assert _sets_missing(np.delete(grid, [3]), 20.0) == 1
    assert _sets_missing(np.delete(grid, [3, 4, 7]), 20.0) == 3
    assert _sets_missing(grid[:1], 20.0) == 0 and _sets_missing(grid[:0], 20.0) == 0
