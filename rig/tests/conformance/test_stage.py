"""Stage conformance (tiptrack.devices.interfaces.Stage): every reference-stage driver, on the emulated drives'
bus (CiA 402 behind the emulated slcan adapter's serial line), keeps the protocol's promises. Positions are
metres; the effect of every call is checked in the emulator's truth (``st.truth()["stage"]``: each carriage's
position and each drive's CiA 402 state).

Implementations: the CANopen driver as the emulated station opens it (``st.stage``, CanopenStage), with the
travel of the station file.
"""

from __future__ import annotations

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
POSITION_TOLERANCE_M = 5e-6  # the drives' position window (2 um) and the encoder's noise
OVERCURRENT = 0x2310  # a CiA 402 error code the emulated drive can be faulted with


@dataclass(frozen=True)
class StageUnderTest:
    stage: Stage
    station: FactoryStation
    endpoint: str  # the serial line of the emulated CAN adapter (faults, byte counters)
    travel_m: dict[str, tuple[float, float]]  # the travel the driver was configured with, by axis


@contextmanager
def _canopen(station: FactoryStation) -> Iterator[StageUnderTest]:
    stage = station.stage
    assert isinstance(stage, CanopenStage) and station.config.stage is not None
    travel = {name: (a.min_m, a.max_m) for name, a in station.config.stage.axes.items()}
    yield StageUnderTest(stage, station, "stage", travel)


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


def _move_and_wait(under_test: StageUnderTest, axis: str, position_m: float) -> None:
    under_test.stage.enable(axis)
    under_test.stage.move_to(axis, position_m, velocity_m_s=0.05)
    under_test.stage.wait_reached(axis, 10.0)


# ------------------------------------------------------------------------------------------------ the tests
def test_is_a_stage_that_identifies_as_a_stage_with_named_axes(stage: StageUnderTest) -> None:
    assert isinstance(stage.stage, Stage)
    identity = stage.stage.identity()
    assert isinstance(identity, DeviceIdentity)
    assert identity.kind == "stage" and identity.model and identity.firmware
    axes = stage.stage.axes
    assert isinstance(axes, tuple) and all(isinstance(a, str) for a in axes)
    assert set(axes) == set(_truth(stage)["position_m"])


def test_enable_and_disable_switch_the_drives_power_stage(stage: StageUnderTest) -> None:
    for axis in stage.stage.axes:
        stage.stage.enable(axis)
        assert _drive_state(stage, axis) == "OPERATION_ENABLED"
        stage.stage.disable(axis)
        assert _drive_state(stage, axis) != "OPERATION_ENABLED"


def test_move_to_returns_at_once_and_wait_reached_ends_at_the_position_in_metres(stage: StageUnderTest) -> None:
    """Every axis from 10 mm to 50 mm at 20 mm/s (about 2 s of travel): the call returns while the carriage is
    still far from the target, wait_reached once it is there."""
    for axis in stage.stage.axes:
        _move_and_wait(stage, axis, 0.010)
        stage.stage.move_to(axis, 0.050, velocity_m_s=0.02)
        assert stage.stage.target_reached(axis) is False
        assert abs(_truth(stage)["position_m"][axis] - 0.050) > 0.020
        stage.stage.wait_reached(axis, 10.0)
        assert stage.stage.target_reached(axis) is True
        assert _truth(stage)["position_m"][axis] == pytest.approx(0.050, abs=POSITION_TOLERANCE_M)
        position = stage.stage.position_m(axis)
        assert isinstance(position, float) and position == pytest.approx(0.050, abs=POSITION_TOLERANCE_M)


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
    """Just past either end of every axis' configured travel, on enabled drives: DeviceLimitError, no byte on
    the adapter's line, and no carriage moves."""
    for axis in stage.stage.axes:
        stage.stage.enable(axis)
    positions = dict(_truth(stage)["position_m"])
    before = _bytes_from_host(stage)
    for axis, (low, high) in stage.travel_m.items():
        for target in (low - 0.001, high + 0.001):
            with pytest.raises(DeviceLimitError):
                stage.stage.move_to(axis, target)
    assert _bytes_from_host(stage) == before
    stage.station.clock.sleep(0.5)
    for axis, position in _truth(stage)["position_m"].items():
        assert position == pytest.approx(positions[axis], abs=POSITION_TOLERANCE_M)


def test_safe_halts_every_axis_disables_it_and_can_be_called_twice(stage: StageUnderTest) -> None:
    for axis in stage.stage.axes:
        stage.stage.enable(axis)
        low, high = stage.travel_m[axis]
        far = high - 0.01 if _truth(stage)["position_m"][axis] < (low + high) / 2 else low + 0.01
        stage.stage.move_to(axis, far, velocity_m_s=0.05)  # seconds of travel
    stage.station.clock.sleep(0.5)
    for _ in range(2):
        stage.stage.safe()
        stage.station.clock.sleep(STEP_S)
        halted = dict(_truth(stage)["position_m"])
        stage.station.clock.sleep(0.5)
        truth = _truth(stage)
        for axis in stage.stage.axes:
            assert truth["position_m"][axis] == pytest.approx(halted[axis], abs=POSITION_TOLERANCE_M)
            assert truth["drive_state"][axis] != "OPERATION_ENABLED"


def test_drives_that_do_not_answer_raise_device_timeout(stage: StageUnderTest) -> None:
    stage.station.inject(stage.endpoint, DropBytes(count=10**9))  # nothing from the adapter reaches the host
    with pytest.raises(DeviceTimeout):
        stage.stage.position_m(stage.stage.axes[0])
