"""Chamber conformance (tiptrack.devices.interfaces.Chamber): every thermal-chamber driver, on the emulated
controller's serial line, keeps the protocol's promises. Temperatures are degC and ramp rates degC/min (the
chamber's own world); the effect of every call is checked in the emulator's truth (``st.truth()["chamber"]``:
the air temperature, the set point the loop follows, the peak). A write reaches the emulated loop at its next
physics step, so the truth is read after a short run-time sleep.

Implementations: the Watlow F4 driver as the emulated station opens it (``st.chamber``, WatlowF4Chamber), with
the limits and the safe ambient of the station file and the driver's overshoot bound.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import pytest

from tiptrack.devices.errors import DeviceFault, DeviceLimitError, DeviceTimeout
from tiptrack.devices.interfaces import Chamber, DeviceIdentity
from tiptrack.devices.watlow_f4 import WatlowF4Chamber
from tiptrack.emulators.faults import ChamberOvershoot, ChamberStuck, DropBytes
from tiptrack.station.factory import Station as FactoryStation

pytestmark = pytest.mark.timeout(120)

SETTLE_WALL_S = 0.2  # wall time for the endpoint's thread to take in whatever the host wrote
STEP_S = 0.5  # run time for a write to reach the emulated loop (its next physics step)
PV_TOLERANCE_C = 0.15  # the PV's noise (0.02 degC) and the controller's one decimal


@dataclass(frozen=True)
class ChamberUnderTest:
    chamber: Chamber
    station: FactoryStation
    endpoint: str  # the emulated controller's endpoint (faults, byte counters)
    min_c: float
    max_c: float
    max_ramp_c_per_min: float
    safe_ambient_c: float
    overshoot_bound_c: float  # wait_stable's configured overshoot bound


@contextmanager
def _watlow_f4(station: FactoryStation) -> Iterator[ChamberUnderTest]:
    chamber = station.chamber
    assert isinstance(chamber, WatlowF4Chamber)
    limits = chamber.config.limits
    yield ChamberUnderTest(chamber, station, "chamber", limits.min_c, limits.max_c, limits.max_ramp_c_per_min,
                           chamber.config.safe_ambient_c, chamber.config.overshoot_limit_c)


IMPLEMENTATIONS = [pytest.param(_watlow_f4, id="WatlowF4Chamber")]


@pytest.fixture(scope="module", params=IMPLEMENTATIONS)
def opened(request: pytest.FixtureRequest, emulated_station: FactoryStation) -> Iterator[ChamberUnderTest]:
    factory: Callable[[FactoryStation], Any] = request.param
    with factory(emulated_station) as under_test:
        yield under_test


@pytest.fixture
def chamber(opened: ChamberUnderTest) -> Iterator[ChamberUnderTest]:
    """The implementation; afterwards the line and the loop are healthy again and the chamber safe."""
    yield opened
    station = opened.station
    station.clear(opened.endpoint)
    station.inject(opened.endpoint, ChamberStuck(False))
    station.inject(opened.endpoint, ChamberOvershoot(damping_ratio=None))
    opened.chamber.safe()


# ------------------------------------------------------------------------------------------------ helpers
def _truth(under_test: ChamberUnderTest) -> dict[str, Any]:
    return under_test.station.truth()["chamber"]


def _after_a_step(under_test: ChamberUnderTest) -> dict[str, Any]:
    under_test.station.clock.sleep(STEP_S)
    return _truth(under_test)


def _bytes_from_host(under_test: ChamberUnderTest) -> int:
    time.sleep(SETTLE_WALL_S)
    return int(under_test.station.emulator.backdoor.endpoints[under_test.endpoint].bytes_in)  # type: ignore[union-attr]


def _elapsed_s(under_test: ChamberUnderTest, start_ns: int) -> float:
    return (under_test.station.clock.now_ns() - start_ns) * 1e-9


# ------------------------------------------------------------------------------------------------ the tests
def test_is_a_chamber_that_identifies_as_a_chamber(chamber: ChamberUnderTest) -> None:
    assert isinstance(chamber.chamber, Chamber)
    identity = chamber.chamber.identity()
    assert isinstance(identity, DeviceIdentity)
    assert identity.kind == "chamber" and identity.model and identity.firmware


def test_the_temperature_and_the_set_point_are_the_controllers_in_degc(chamber: ChamberUnderTest) -> None:
    """At the emulator's ambient (23 degC: in kelvin or degF the values would be far off)."""
    pv = chamber.chamber.temperature_c()
    setpoint = chamber.chamber.setpoint_c()
    truth = _truth(chamber)
    assert isinstance(pv, float) and isinstance(setpoint, float)
    assert pv == pytest.approx(truth["air_c"], abs=PV_TOLERANCE_C)
    assert setpoint == pytest.approx(truth["setpoint_c"], abs=0.05)


def test_set_setpoint_sets_the_loops_set_point(chamber: ChamberUnderTest) -> None:
    chamber.chamber.set_setpoint_c(28.5)
    assert chamber.chamber.setpoint_c() == pytest.approx(28.5, abs=0.05)
    assert _after_a_step(chamber)["setpoint_c"] == pytest.approx(28.5, abs=0.05)


def test_ramp_to_ramps_the_set_point_at_the_rate_then_holds_the_target(chamber: ChamberUnderTest) -> None:
    """5 degC/min to 45 degC (at least 3.4 min of ramp from the 23..28.5 degC the module leaves the set point
    at): the loop's set point (the truth, each reading at its own instant) rises at 5 degC/min, the
    controller's active set point (the profile's) is that value to within the few seconds of run time a reading
    takes, and once the ramp is over both hold the target."""
    chamber.chamber.set_setpoint_c(23.0)
    chamber.chamber.ramp_to(45.0, 5.0)
    chamber.station.clock.sleep(12.0)
    first = chamber.station.truth()  # one instant: its time and the chamber then
    chamber.station.clock.sleep(48.0)
    second = chamber.station.truth()
    rise_c = second["chamber"]["setpoint_c"] - first["chamber"]["setpoint_c"]
    rate_c_per_min = rise_c / ((second["t_ns"] - first["t_ns"]) * 1e-9) * 60.0
    assert rate_c_per_min == pytest.approx(5.0, abs=0.1)
    assert chamber.chamber.setpoint_c() == pytest.approx(second["chamber"]["setpoint_c"], abs=0.25)
    chamber.station.clock.sleep(240.0)
    assert chamber.chamber.setpoint_c() == pytest.approx(45.0, abs=0.05)
    chamber.station.clock.sleep(30.0)
    assert chamber.chamber.setpoint_c() == pytest.approx(45.0, abs=0.05)
    assert _truth(chamber)["setpoint_c"] == pytest.approx(45.0, abs=0.05)


def test_terminate_profile_ends_the_ramp(chamber: ChamberUnderTest) -> None:
    chamber.chamber.ramp_to(40.0, 5.0)
    chamber.station.clock.sleep(20.0)
    chamber.chamber.terminate_profile()
    held = chamber.chamber.setpoint_c()
    chamber.station.clock.sleep(30.0)  # 2.5 degC more of ramp, had it gone on
    assert chamber.chamber.setpoint_c() == pytest.approx(held, abs=0.05)
    assert _truth(chamber)["setpoint_c"] == pytest.approx(held, abs=0.05)


def test_wait_stable_returns_the_pv_once_it_has_held_within_the_tolerance(chamber: ChamberUnderTest) -> None:
    chamber.chamber.set_setpoint_c(26.0)
    start_ns = chamber.station.clock.now_ns()
    pv = chamber.chamber.wait_stable(26.0, tolerance_c=0.5, hold_s=30.0, timeout_s=1800.0)
    assert isinstance(pv, float) and abs(pv - 26.0) <= 0.5
    assert abs(_truth(chamber)["air_c"] - 26.0) <= 0.5 + PV_TOLERANCE_C
    assert _elapsed_s(chamber, start_ns) >= 30.0  # at least the hold


def test_wait_stable_raises_device_fault_when_the_pv_stops_moving_toward_the_target(
    chamber: ChamberUnderTest,
) -> None:
    """The air no longer follows the controller (ChamberStuck) 20 s into a step to 30 degC."""
    chamber.chamber.set_setpoint_c(30.0)
    chamber.station.clock.sleep(20.0)
    chamber.station.inject(chamber.endpoint, ChamberStuck())
    with pytest.raises(DeviceFault):
        chamber.chamber.wait_stable(30.0, tolerance_c=0.5, hold_s=30.0, timeout_s=3600.0)
    assert abs(_truth(chamber)["air_c"] - 30.0) > 0.5  # it was still outside the tolerance


def test_wait_stable_raises_device_fault_when_the_pv_overshoots_beyond_the_bound(chamber: ChamberUnderTest) -> None:
    """An underdamped loop (damping 0.1, ChamberOvershoot) on a step to 5 degC above the PV: the fault comes once
    the air is past the target by the configured bound (by the truth's peak)."""
    start_c = chamber.chamber.temperature_c()
    target_c = round(start_c + 5.0, 1)
    chamber.station.inject(chamber.endpoint, ChamberOvershoot(damping_ratio=0.1))
    chamber.chamber.set_setpoint_c(target_c)
    with pytest.raises(DeviceFault):
        chamber.chamber.wait_stable(target_c, tolerance_c=0.3, hold_s=60.0, timeout_s=3600.0)
    assert _truth(chamber)["peak_air_c"] - target_c >= chamber.overshoot_bound_c - PV_TOLERANCE_C


def test_set_points_and_ramps_outside_the_limits_are_refused_before_anything_is_sent(
    chamber: ChamberUnderTest,
) -> None:
    setpoint_before = _after_a_step(chamber)["setpoint_c"]
    before = _bytes_from_host(chamber)
    requests: list[Callable[[], None]] = [
        lambda: chamber.chamber.set_setpoint_c(chamber.max_c + 10.0),
        lambda: chamber.chamber.set_setpoint_c(chamber.min_c - 10.0),
        lambda: chamber.chamber.set_setpoint_c(float("nan")),
        lambda: chamber.chamber.ramp_to(chamber.max_c + 10.0, 1.0),
        lambda: chamber.chamber.ramp_to(chamber.min_c - 10.0, 1.0),
        lambda: chamber.chamber.ramp_to(30.0, 2.0 * chamber.max_ramp_c_per_min),
        lambda: chamber.chamber.ramp_to(30.0, 0.0),
    ]
    for request in requests:
        with pytest.raises(DeviceLimitError):
            request()
    assert _bytes_from_host(chamber) == before
    assert _after_a_step(chamber)["setpoint_c"] == pytest.approx(setpoint_before, abs=1e-9)


def test_safe_terminates_the_profile_sets_the_safe_ambient_and_can_be_called_twice(chamber: ChamberUnderTest) -> None:
    chamber.chamber.ramp_to(40.0, 5.0)
    chamber.station.clock.sleep(30.0)
    assert _truth(chamber)["setpoint_c"] > chamber.safe_ambient_c + 1.0  # the profile is running
    for _ in range(2):
        chamber.chamber.safe()
        assert chamber.chamber.setpoint_c() == pytest.approx(chamber.safe_ambient_c, abs=0.05)
        assert _after_a_step(chamber)["setpoint_c"] == pytest.approx(chamber.safe_ambient_c, abs=0.05)
    chamber.station.clock.sleep(30.0)  # no profile left to move it
    assert _truth(chamber)["setpoint_c"] == pytest.approx(chamber.safe_ambient_c, abs=0.05)


def test_a_controller_that_does_not_answer_raises_device_timeout(chamber: ChamberUnderTest) -> None:
    chamber.station.inject(chamber.endpoint, DropBytes(count=10**8))
    with pytest.raises(DeviceTimeout):
        chamber.chamber.temperature_c()
