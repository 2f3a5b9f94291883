"""TipReference conformance (tiptrack.devices.interfaces.TipReference): every accuracy reference says what it
is (``source``) and, for n run times, gives n tip positions (n, 3) in metres and n attitudes (n, 3, 3), each a
rotation, where the tool's tip was then: checked against the emulator's truth of the tool at the present
instant, and with the tool pivoting in the divot (its tip stays there while the attitude turns).

Implementations: the emulated station's stand-in (``st.reference``: the emulated tool's pose from the emulator's
truth, until the stage's encoders serve as one).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest

from tiptrack.devices.interfaces import TipReference
from tiptrack.station.factory import Station as FactoryStation

pytestmark = pytest.mark.timeout(120)


@dataclass(frozen=True)
class ReferenceUnderTest:
    reference: TipReference
    station: FactoryStation  # its clock (run time) and the truth of the tool


@contextmanager
def _emulator_truth_reference(station: FactoryStation) -> Iterator[ReferenceUnderTest]:
    assert station.reference is not None
    yield ReferenceUnderTest(station.reference, station)


IMPLEMENTATIONS = [pytest.param(_emulator_truth_reference, id="EmulatorTruthReference")]


@pytest.fixture(scope="module", params=IMPLEMENTATIONS)
def reference(request: pytest.FixtureRequest, emulated_station: FactoryStation) -> Iterator[ReferenceUnderTest]:
    factory: Callable[[FactoryStation], Any] = request.param
    with factory(emulated_station) as under_test:
        yield under_test


def _now_s(under_test: ReferenceUnderTest) -> float:
    return under_test.station.clock.now_ns() * 1e-9


def _assert_rotations(c: np.ndarray) -> None:
    assert np.allclose(c @ np.transpose(c, (0, 2, 1)), np.eye(3), atol=1e-9)
    assert np.allclose(np.linalg.det(c), 1.0, atol=1e-9)


def _operator_hands(under_test: ReferenceUnderTest, action: str, place: str) -> None:
    reply = under_test.station.emulator.backdoor.operator(action, {"place": place})  # type: ignore[union-attr]
    assert reply["answer"] == "done"


# ------------------------------------------------------------------------------------------------ the tests
def test_is_a_tip_reference_that_says_what_it_is(reference: ReferenceUnderTest) -> None:
    assert isinstance(reference.reference, TipReference)
    assert isinstance(reference.reference.source, str) and reference.reference.source.strip()


@pytest.mark.parametrize("n", [1, 7])
def test_tip_pose_gives_one_position_and_one_rotation_per_time(reference: ReferenceUnderTest, n: int) -> None:
    t_s = _now_s(reference) - np.linspace(0.0, 1.0, n)[::-1]
    tip, attitude = reference.reference.tip_pose(t_s)
    tip, attitude = np.asarray(tip), np.asarray(attitude)
    assert tip.shape == (n, 3) and attitude.shape == (n, 3, 3)
    assert tip.dtype.kind == "f" and attitude.dtype.kind == "f"
    assert np.all(np.isfinite(tip)) and np.all(np.isfinite(attitude))
    _assert_rotations(attitude)


def test_tip_pose_now_is_where_the_truth_has_the_tip(reference: ReferenceUnderTest) -> None:
    """On the table and at the pivot (metres in the navigation frame, to 1 um)."""
    for place in ("table", "pivot"):
        _operator_hands(reference, "move_tool", place)
        reference.station.clock.sleep(0.5)
        truth = reference.station.truth()  # one instant: its time and the tool then
        tip, _ = reference.reference.tip_pose(np.array([truth["t_ns"] * 1e-9]))
        assert np.allclose(np.asarray(tip)[0], truth["tool"]["tip_n"], atol=1e-6), place


def test_tip_pose_of_a_tool_pivoting_in_the_divot_keeps_the_tip_there(reference: ReferenceUnderTest) -> None:
    """Seated at the pivot, the tool is pivoted about its tip from 2 s on: over 3 s of that, the tip stays in
    the divot (the truth's ``divot_n``, to 0.1 mm) while the attitude turns by more than 2 deg."""
    _operator_hands(reference, "move_tool", "pivot")
    _operator_hands(reference, "seat_tool", "pivot")
    seated_s = _now_s(reference)
    reference.station.clock.sleep(5.5)
    divot = np.asarray(reference.station.truth()["tool"]["divot_n"])
    tip, attitude = reference.reference.tip_pose(seated_s + np.linspace(2.5, 5.5, 13))
    tip, attitude = np.asarray(tip), np.asarray(attitude)
    _assert_rotations(attitude)
    assert np.allclose(tip, divot, atol=1e-4)
    turned = np.degrees(np.arccos(np.clip((np.trace(attitude[0].T @ attitude[-1]) - 1.0) / 2.0, -1.0, 1.0)))
    assert turned > 2.0
    _operator_hands(reference, "move_tool", "table")
