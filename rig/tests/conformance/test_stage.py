"""Stage conformance (tiptrack.devices.interfaces.Stage): every reference-stage driver, on the emulated drives'
bus (CiA 402 behind the emulated slcan adapter's serial line), keeps the protocol's promises on every axis,
linear and rotary. Positions are in each axis' SI unit (``Stage.axis_kind``: metres on a linear axis, radians on
a rotary one) and the moves are the same fractions of each axis' travel (``Stage.travel``); the effect of every
call is checked in the emulator's truth (``st.truth()["stage"]``: each axis' true position in its SI unit, its
kind, and each drive's CiA 402 state).

Implementations: the CANopen driver as the emulated station opens it (``st.stage``, CanopenStage: the linear
x, y, z and the wrist's roll and pitch), with the travel it reports.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import pytest

from tiptrack.devices.errors import DeviceLimitError, DeviceTimeout
from tiptrack.devices.interfaces import DeviceIdentity, Stage
from tiptrack.devices.stage_canopen import CanopenStage
from tiptrack.emulators.faults import DropBytes
from tiptrack.station.factory import Station as FactoryStation

pytestmark = pytest.mark.timeout(120)

SETTLE_WALL_S = 0.2  # wall time for the endpoint's thread to take in whatever the host wrote
STEP_S = 0.2  # run time for a command to show in the drives' truth
POSITION_TOLERANCE = {  # the drives' position windows (2 um, 0.001 deg) and the encoders' noise, SI by kind
    "linear": 5e-6,
    "rotary": math.radians(0.003),
}
OVERCURRENT = 0x2310  # a CiA 402 error code the emulated drive can be faulted with


@dataclass(frozen=True)
class StageUnderTest:
    stage: Stage
    station: FactoryStation
    endpoint: str  # the serial line of the emulated CAN adapter (faults, byte counters)
    travel: dict[str, tuple[float, float]]  # the travel the driver allows (Stage.travel), by axis, SI
    tolerance: dict[str, float]  # how close a position settles to its target, by axis, SI


@contextmanager
def _canopen(station: FactoryStation) -> Iterator[StageUnderTest]:
    stage = station.stage
    assert isinstance(stage, CanopenStage)
    travel = {axis: stage.travel(axis) for axis in stage.axes}
    tolerance = {axis: POSITION_TOLERANCE[stage.axis_kind(axis)] for axis in stage.axes}
    yield StageUnderTest(stage, station, "stage", travel, tolerance)


IMPLEMENTATIONS = [pytest.param(_canopen, id="CanopenStage")]


@pytest.fixture(scope="module", params=IMPLEMENTATIONS)
def opened(request: pytest.FixtureRequest, emulated_station: FactoryStation) -> Iterator[StageUnderTest]:
    factory: Callable[[FactoryStation], Any] = request.param
    with factory(emulated_station) as under_test:
        yield under_test


@pytest.fixture
def stage(opened: StageUnderTest) -> Iterator[StageUnderTest]:
    """The implementation; afterwards its line is cleared of faults and every axis halted and disabled."""
    yield opened
    opened.station.clear(opened.endpoint)
    opened.stage.safe()


# ------------------------------------------------------------------------------------------------ helpers
def _truth(under_test: StageUnderTest) -> dict[str, Any]:
    return under_test.station.truth()["stage"]


def _drive_state(under_test: StageUnderTest, axis: str) -> str:
    under_test.station.clock.sleep(STEP_S)
    return str(_truth(under_test)["drive_state"][axis])


def _bytes_from_host(under_test: StageUnderTest) -> int:
    time.sleep(SETTLE_WALL_S)
    return int(under_test.station.emulator.backdoor.endpoints[under_test.endpoint].bytes_in)  # type: ignore[union-attr]


def _inject_drive_fault(under_test: StageUnderTest, axis: str) -> None:
    backdoor = under_test.station.emulator.backdoor  # type: ignore[union-attr]
    backdoor.stage_call("inject_drive_fault", axis=axis, code=OVERCURRENT)


def _position(under_test: StageUnderTest, axis: str) -> float:
    """The axis' true position, SI of the axis."""
    return float(_truth(under_test)["position"][axis])


def _in_travel(under_test: StageUnderTest, axis: str, fraction: float) -> float:
    """The position ``fraction`` of the way along the axis' travel."""
    low, high = under_test.travel[axis]
    return low + fraction * (high - low)


def _move_and_wait(under_test: StageUnderTest, axis: str, position: float) -> None:
    low, high = under_test.travel[axis]
    under_test.stage.enable(axis)
    under_test.stage.move_to(axis, position, velocity=(high - low) / 6)
    under_test.stage.wait_reached(axis, 10.0)


# ------------------------------------------------------------------------------------------------ the tests
def test_is_a_stage_that_identifies_as_a_stage_with_named_axes(stage: StageUnderTest) -> None:
    assert isinstance(stage.stage, Stage)
    identity = stage.stage.identity()
    assert isinstance(identity, DeviceIdentity)
    assert identity.kind == "stage" and identity.model and identity.firmware
    axes = stage.stage.axes
    assert isinstance(axes, tuple) and all(isinstance(a, str) for a in axes)
    truth = _truth(stage)
    assert set(axes) == set(truth["position"])
    for axis in axes:
        assert stage.stage.axis_kind(axis) == truth["kind"][axis]
        low, high = stage.stage.travel(axis)
        assert isinstance(low, float) and isinstance(high, float) and low < high


def test_enable_and_disable_switch_the_drives_power_stage(stage: StageUnderTest) -> None:
    for axis in stage.stage.axes:
        stage.stage.enable(axis)
        assert _drive_state(stage, axis) == "OPERATION_ENABLED"
        stage.stage.disable(axis)
        assert _drive_state(stage, axis) != "OPERATION_ENABLED"


def test_move_to_returns_at_once_and_wait_reached_ends_at_the_position_in_si(stage: StageUnderTest) -> None:
    """Every axis from 1/30 to 1/6 of its travel in about 2 s (on the built-in station the linear axes 10 mm to
    50 mm at 20 mm/s, the wrist's -32.7 deg to -23.3 deg at 4.7 deg/s): the call returns while the axis is still
    far from the target, wait_reached once it is there, and position() reads it back in the axis' unit."""
    for axis in stage.stage.axes:
        start, target = _in_travel(stage, axis, 1 / 30), _in_travel(stage, axis, 1 / 6)
        tolerance = stage.tolerance[axis]
        _move_and_wait(stage, axis, start)
        stage.stage.move_to(axis, target, velocity=(target - start) / 2.0)
        assert stage.stage.target_reached(axis) is False
        assert abs(_position(stage, axis) - target) > (target - start) / 2
        stage.stage.wait_reached(axis, 10.0)
        assert stage.stage.target_reached(axis) is True
        assert _position(stage, axis) == pytest.approx(target, abs=tolerance)
        position = stage.stage.position(axis)
        assert isinstance(position, float) and position == pytest.approx(target, abs=tolerance)


def test_enable_resets_a_drive_fault_first(stage: StageUnderTest) -> None:
    axis = stage.stage.axes[0]
    _inject_drive_fault(stage, axis)
    assert _drive_state(stage, axis) == "FAULT"
    stage.stage.enable(axis)
    assert _drive_state(stage, axis) == "OPERATION_ENABLED"


def test_fault_reset_takes_the_drive_out_of_its_fault(stage: StageUnderTest) -> None:
    axis = stage.stage.axes[-1]
    _inject_drive_fault(stage, axis)
    assert _drive_state(stage, axis) == "FAULT"
    stage.stage.fault_reset(axis)
    assert _drive_state(stage, axis) not in ("FAULT", "FAULT_REACTION_ACTIVE")


def test_moves_outside_the_travel_are_refused_before_anything_is_sent(stage: StageUnderTest) -> None:
    """Just past either end of every axis' travel (by 1/300 of it: 1 mm, 0.23 deg on the built-in station), on
    enabled drives: DeviceLimitError, no byte on the adapter's line, and no axis moves."""
    for axis in stage.stage.axes:
        stage.stage.enable(axis)
    positions = dict(_truth(stage)["position"])
    before = _bytes_from_host(stage)
    for axis in stage.stage.axes:
        for target in (_in_travel(stage, axis, -1 / 300), _in_travel(stage, axis, 1 + 1 / 300)):
            with pytest.raises(DeviceLimitError):
                stage.stage.move_to(axis, target)
    assert _bytes_from_host(stage) == before
    stage.station.clock.sleep(0.5)
    for axis in stage.stage.axes:
        assert _position(stage, axis) == pytest.approx(positions[axis], abs=stage.tolerance[axis])


def test_safe_halts_every_axis_disables_it_and_can_be_called_twice(stage: StageUnderTest) -> None:
    """Every axis sent towards the far end of its travel at 1/6 of the travel per second (seconds of travel),
    then safe() half a second later: every axis stands still and no drive stays enabled, twice."""
    for axis in stage.stage.axes:
        stage.stage.enable(axis)
        low, high = stage.travel[axis]
        near_low = _position(stage, axis) < (low + high) / 2
        far = _in_travel(stage, axis, 29 / 30 if near_low else 1 / 30)
        stage.stage.move_to(axis, far, velocity=(high - low) / 6)
    stage.station.clock.sleep(0.5)
    for _ in range(2):
        stage.stage.safe()
        stage.station.clock.sleep(STEP_S)
        halted = dict(_truth(stage)["position"])
        stage.station.clock.sleep(0.5)
        truth = _truth(stage)
        for axis in stage.stage.axes:
            assert truth["position"][axis] == pytest.approx(halted[axis], abs=stage.tolerance[axis])
            assert truth["drive_state"][axis] != "OPERATION_ENABLED"


def test_drives_that_do_not_answer_raise_device_timeout(stage: StageUnderTest) -> None:
    stage.station.inject(stage.endpoint, DropBytes(count=10**9))  # nothing from the adapter reaches the host
    with pytest.raises(DeviceTimeout):
        stage.stage.position(stage.stage.axes[0])
