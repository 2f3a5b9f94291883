"""Fixture conformance (tiptrack.devices.interfaces.Fixture): every fixture, asked to turn the IMU or move the
tool, has done it when the call returns, as the emulator's truth shows: ``mount_imu`` turns the emulated IMU on
the table's platform (the specific force at rest, read through the station's IMU, turns with the mounting) and
``mounting`` reports it (None before the first turn: a new run does not know it); ``move_tool`` puts the tool at
each place (the truth's ``tool.mount``); ``seat_tool("pivot")`` holds the tool still in the divot for 2 s and then
pivots it about its tip.

Implementations:

* the emulated station's fixture (``st.fixture``: OperatorFixture, whose prompts the emulated operator carries
  out in the world);
* the serial bench's motorized IMU fixture (``EmulatedBench().fixture``: RemountFixture, a test-support stand-in).
  The serial bench has no tool, no stage and no pivot (its ``move_tool`` and ``seat_tool`` raise ValueError by
  design), so the tool moves are skipped for it and only ``mount_imu`` and ``mounting`` are checked.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest

from tiptrack.clock import Clock
from tiptrack.devices.interfaces import TOOL_PLACES, Fixture, ImuSource, RateTable
from tiptrack.procedures.imu_calibration_sequence import MOUNT_A, MOUNT_X, Mount
from tiptrack.station.factory import Station as FactoryStation
from tiptrack_testing.emulated_bench import EmulatedBench

pytestmark = pytest.mark.timeout(120)

RATE_HZ = 100.0
SAMPLES = 50
FORCE_TOLERANCE_M_S2 = 0.3  # the accelerometer's bias (it stays in IMU axes when the IMU turns) and its noise
STILL_S = 2.0  # seat_tool: the tool is held still this long from the answer on


@dataclass(frozen=True)
class FixtureUnderTest:
    fixture: Fixture
    initial_mounting: str | None  # ``mounting`` as the implementation was handed out, before any test
    imu: ImuSource  # the IMU the fixture turns, read through its driver
    table: RateTable
    clock: Clock
    truth: Callable[[], dict[str, Any]]
    tool_truth: Callable[[np.ndarray], dict[str, Any]] | None  # the tool's pose at given times; None: no tool
    no_tool: str = ""  # why the tool moves are not checked ("" : they are)


@contextmanager
def _operator_fixture(request: pytest.FixtureRequest) -> Iterator[FixtureUnderTest]:
    station: FactoryStation = request.getfixturevalue("emulated_station")
    assert station.imu is not None and station.table is not None and station.emulator is not None
    yield FixtureUnderTest(station.fixture, station.fixture.mounting, station.imu, station.table, station.clock,
                           station.truth, station.emulator.backdoor.tool_truth)


@contextmanager
def _remount_fixture(request: pytest.FixtureRequest) -> Iterator[FixtureUnderTest]:
    bench: EmulatedBench = request.getfixturevalue("serial_bench")
    yield FixtureUnderTest(bench.fixture, bench.fixture.mounting, bench.imu, bench.table, bench.clock, bench.truth,
                           None, no_tool="the serial bench has no tool, stage or pivot: RemountFixture turns the IMU "
                                         "only, its move_tool and seat_tool raise ValueError by design")


IMPLEMENTATIONS = [
    pytest.param(_operator_fixture, id="OperatorFixture-emulated-operator"),
    pytest.param(_remount_fixture, id="RemountFixture-serial-bench"),
]


@pytest.fixture(scope="module", params=IMPLEMENTATIONS)
def fixture(request: pytest.FixtureRequest) -> Iterator[FixtureUnderTest]:
    with request.param(request) as under_test:
        yield under_test


def _with_tool(under_test: FixtureUnderTest) -> Callable[[np.ndarray], dict[str, Any]]:
    if under_test.tool_truth is None:
        pytest.skip(under_test.no_tool)
    return under_test.tool_truth


def _specific_force(under_test: FixtureUnderTest) -> np.ndarray:
    """The mean specific force (m/s^2, IMU axes) over SAMPLES samples, the table at rest."""
    under_test.imu.start_stream(RATE_HZ)
    try:
        batch = under_test.imu.read(SAMPLES)
    finally:
        under_test.imu.stop_stream()
    if batch.accel is not None:
        return batch.accel.mean(axis=0)
    assert batch.dvel is not None
    return batch.dvel.sum(axis=0) * RATE_HZ / SAMPLES


def _mount(under_test: FixtureUnderTest, mount: Mount) -> np.ndarray:
    under_test.fixture.mount_imu(mount.name, mount.matrix)
    return _specific_force(under_test)


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    """The angle of the rotation between two attitudes."""
    cosine = (np.trace(a.T @ b) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0))))


# ------------------------------------------------------------------------------------------------ the tests
def test_is_a_fixture_that_does_not_know_the_mounting_until_it_is_turned(fixture: FixtureUnderTest) -> None:
    assert isinstance(fixture.fixture, Fixture)
    assert fixture.initial_mounting is None


def test_mount_imu_turns_the_imu_on_the_platform_and_mounting_reports_it(fixture: FixtureUnderTest) -> None:
    """Mounting A (IMU axes along the platform's) then X (IMU x along the platform y, y along z): gravity's
    reaction, constant in platform axes, turns in IMU axes by C_X^T C_A; measured on the level table at rest."""
    fixture.table.safe()
    table = fixture.truth()["turntable"]
    assert all(abs(axis["rate_dps"]) < 0.05 for axis in table) and abs(table[1]["angle_deg"]) < 0.01  # tilt 0

    force_a = _mount(fixture, MOUNT_A)
    assert fixture.fixture.mounting == MOUNT_A.name
    force_x = _mount(fixture, MOUNT_X)
    assert fixture.fixture.mounting == MOUNT_X.name

    expected = MOUNT_X.matrix.T @ MOUNT_A.matrix @ force_a
    assert np.linalg.norm(force_x - force_a) > 10.0  # gravity moved to another IMU axis
    assert np.allclose(force_x, expected, atol=FORCE_TOLERANCE_M_S2), (force_x, expected)
    if fixture.tool_truth is not None:
        assert fixture.truth()["tool"]["mount"] == "table"  # the tool's IMU is in its fixture on the table


@pytest.mark.parametrize("place", ["pivot", "stage", "table"])
def test_move_tool_puts_the_tool_at_the_place(fixture: FixtureUnderTest, place: str) -> None:
    _with_tool(fixture)
    assert place in TOOL_PLACES
    fixture.fixture.move_tool(place)
    assert fixture.truth()["tool"]["mount"] == place


def test_seat_tool_at_the_pivot_holds_the_tool_still_then_pivots_it_about_its_tip(fixture: FixtureUnderTest) -> None:
    """From the answer on: the attitude and the tip do not change for 2 s; from 3 s to 5 s the attitude turns
    (by more than 2 deg) while the tip stays in the divot (within 0.1 mm)."""
    tool_truth = _with_tool(fixture)
    fixture.fixture.move_tool("pivot")
    fixture.fixture.seat_tool("pivot")
    answered_s = fixture.clock.now_ns() * 1e-9
    fixture.clock.sleep(5.5)
    still = tool_truth(answered_s + np.array([0.0, 0.5 * STILL_S, 0.95 * STILL_S]))
    pivoting = tool_truth(answered_s + np.array([3.0, 4.0, 5.0]))
    assert fixture.truth()["tool"]["mount"] == "pivot"

    c_still, tip_still = np.asarray(still["c_nb"]), np.asarray(still["tip_n"])
    c_pivot, tip_pivot = np.asarray(pivoting["c_nb"]), np.asarray(pivoting["tip_n"])
    assert all(_angle_deg(c_still[0], c) < 1e-6 for c in c_still)
    assert np.allclose(tip_still, tip_still[0], atol=1e-9)
    assert max(_angle_deg(c_still[0], c) for c in c_pivot) > 2.0
    assert np.allclose(tip_pivot, tip_still[0], atol=1e-4)
    fixture.fixture.move_tool("table")
