"""The accuracy trial's camera rates grouped into acquisitions: one motion per path at the highest rate, every
rate that divides it scored on every k-th frame set."""

from __future__ import annotations

from tiptrack.procedures.accuracy_trial import acquisition_groups


def test_a_rate_that_divides_the_highest_shares_its_acquisition_by_decimation() -> None:
    assert acquisition_groups((20.0, 5.0)) == [(20.0, {20.0: 1, 5.0: 4})]
    assert acquisition_groups((5.0, 20.0, 10.0)) == [(20.0, {5.0: 4, 20.0: 1, 10.0: 2})]


def test_a_rate_that_does_not_divide_gets_an_acquisition_of_its_own() -> None:
    assert acquisition_groups((20.0, 15.0, 5.0)) == [(20.0, {20.0: 1, 5.0: 4}), (15.0, {15.0: 1})]
    assert acquisition_groups((30.0,)) == [(30.0, {30.0: 1})]
