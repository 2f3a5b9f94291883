"""Station conformance (tiptrack.station.protocol.Station): what procedures and the runner see of a station.

Two kinds of implementation:

* full stations, which implement the whole protocol: the station factory's (``open_station("emulated")``).
  Its members are each of their protocol (or None where the station has no such device), its geometry, prompt
  timeout, stage placement, stage kinematics (with the certificate's terms), encoder steps and camera rig are
  there, the self-check passes, ``safe()`` reports every device and
  leaves it safe (the truth), ``close()`` reports the teardown;
* the test support's serial bench (``tiptrack_testing.emulated_bench.EmulatedBench``), a stand-in for the IMU
  and thermal procedures only. It lacks ``geometry``, ``prompt_timeout_s``, ``stage_placement``,
  ``stage_kinematics``, ``stage_encoder_steps``, ``camera_rig``, ``self_check`` and ``close``, its ``operator`` is None and its ``safe()`` returns None rather than a
  SafeReport: so it is not a Station, and is checked for what those procedures use (``name``, ``clock``,
  ``imu``, ``table``, ``chamber``, ``fixture``), which the full stations are checked for too.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, contextmanager
from typing import Any

import pytest

from tiptrack.devices.interfaces import CameraSet, Chamber, Fixture, ImuSource, Operator, RateTable, Stage
from tiptrack.frames import StagePlacement
from tiptrack.station import open_station
from tiptrack.station.config import GeometrySection
from tiptrack.station.protocol import Station
from tiptrack.station.report import DeviceCheck, SafeReport, SelfCheckReport
from tiptrack_testing.emulated_bench import EmulatedBench

pytestmark = pytest.mark.timeout(120)

# What the IMU calibration and the thermal procedures take from their station
# (tiptrack/procedures/imu_calibration_sequence.py and thermal.py).
PROCEDURE_MEMBERS = ("name", "clock", "imu", "table", "chamber", "fixture")
DEVICES: dict[str, type] = {"imu": ImuSource, "table": RateTable, "chamber": Chamber, "stage": Stage,
                            "cameras": CameraSet}


def _protocol_members(protocol: type) -> set[str]:
    """The protocol's attributes and methods, as it declares them."""
    names = set(getattr(protocol, "__annotations__", {}))
    return names | {name for name in vars(protocol) if not name.startswith("_")}


STATION_MEMBERS = _protocol_members(Station)


# --------------------------------------------------------------------------------------- implementations
def _factory_station(request: pytest.FixtureRequest) -> Any:
    return request.getfixturevalue("emulated_station")


def _serial_bench(request: pytest.FixtureRequest) -> Any:
    return request.getfixturevalue("serial_bench")


@contextmanager
def _fresh_factory_station() -> Iterator[Any]:
    with open_station("emulated", seed=2) as station:
        yield station


# Stations that implement the whole protocol: (the module's station, a fresh one to close).
FULL_STATIONS = [pytest.param(_factory_station, _fresh_factory_station, id="factory-Station")]
# Stations the IMU and thermal procedures run on (every full station, and the stand-ins for them).
PROCEDURE_STATIONS = [pytest.param(_factory_station, id="factory-Station"),
                      pytest.param(_serial_bench, id="EmulatedBench")]


def _devices_present(station: Any) -> int:
    return sum(getattr(station, member) is not None for member in DEVICES)


def _assert_a_clock(clock: Any) -> None:
    """tiptrack.clock.Clock (not runtime-checkable): its time in int ns, and sleeping lets that time pass."""
    for method in ("now_ns", "sleep", "wall_timeout", "waiting"):
        assert callable(getattr(clock, method, None)), method
    start = clock.now_ns()
    assert isinstance(start, int)
    clock.sleep(0.1)
    assert clock.now_ns() - start >= 100_000_000


# ------------------------------------------------------------------------------------------------ the tests
@pytest.mark.parametrize("station_of", PROCEDURE_STATIONS)
def test_what_the_imu_and_thermal_procedures_use_keeps_its_protocols(
    station_of: Callable[[pytest.FixtureRequest], Any], request: pytest.FixtureRequest
) -> None:
    station = station_of(request)
    assert isinstance(station.name, str) and station.name
    _assert_a_clock(station.clock)
    assert isinstance(station.imu, ImuSource)
    assert isinstance(station.table, RateTable)
    assert isinstance(station.chamber, Chamber)
    assert isinstance(station.fixture, Fixture)


@pytest.mark.parametrize(("station_of", "fresh"), FULL_STATIONS)
def test_a_full_station_is_a_station_whose_members_keep_their_protocols(
    station_of: Callable[[pytest.FixtureRequest], Any], fresh: Callable[[], AbstractContextManager[Any]],
    request: pytest.FixtureRequest,
) -> None:
    station = station_of(request)
    assert isinstance(station, Station)
    assert isinstance(station.name, str) and station.name
    _assert_a_clock(station.clock)
    for member, protocol in DEVICES.items():
        device = getattr(station, member)
        assert device is None or isinstance(device, protocol), member
    assert isinstance(station.operator, Operator)
    assert isinstance(station.fixture, Fixture)


@pytest.mark.parametrize(("station_of", "fresh"), FULL_STATIONS)
def test_a_full_station_has_its_geometry_and_passes_its_self_check(
    station_of: Callable[[pytest.FixtureRequest], Any], fresh: Callable[[], AbstractContextManager[Any]],
    request: pytest.FixtureRequest,
) -> None:
    station = station_of(request)
    assert isinstance(station.geometry, GeometrySection)
    assert isinstance(station.prompt_timeout_s, float) and station.prompt_timeout_s > 0
    assert isinstance(station.stage_placement(), StagePlacement)
    kinematics = station.stage_kinematics()
    assert len(kinematics.terms) > 0  # the certificate's error terms, each with its sigma
    steps = station.stage_encoder_steps()
    assert station.stage is None or set(steps) == set(station.stage.axes)
    assert all(0.0 < step < 1e-3 for step in steps.values())  # one count: under a micrometre or a milliradian
    rig = station.camera_rig()
    assert rig is not None
    if station.cameras is not None:
        assert len(rig) == len(station.cameras.identities())  # one rig camera per camera
    report = station.self_check()
    assert isinstance(report, SelfCheckReport) and report.ok, report.summary()
    assert all(isinstance(check, DeviceCheck) for check in report.devices)
    assert len(report.devices) == _devices_present(station)  # one check per device


@pytest.mark.parametrize(("station_of", "fresh"), FULL_STATIONS)
def test_a_full_stations_safe_reports_every_device_and_leaves_it_safe(
    station_of: Callable[[pytest.FixtureRequest], Any], fresh: Callable[[], AbstractContextManager[Any]],
    request: pytest.FixtureRequest,
) -> None:
    """The table spinning, the chamber heading for 40 degC, a stage axis enabled: after ``safe()`` the emulator's
    truth has the table at rest with its motors off, the chamber's set point back at the station file's safe
    ambient and no drive enabled; it can be called twice."""
    station = station_of(request)
    station.table.motor_on(1)
    station.table.spin(1, 60.0)
    station.chamber.set_setpoint_c(40.0)
    station.stage.enable(station.stage.axes[0])
    station.clock.sleep(1.0)
    for _ in range(2):
        report = station.safe()
        assert isinstance(report, SafeReport) and report.ok
        assert len(report.results) == _devices_present(station)  # one result per device
        station.clock.sleep(0.5)
        truth = station.truth()
        assert all(abs(axis["rate_dps"]) < 0.05 and not axis["motor_on"] for axis in truth["turntable"])
        assert truth["chamber"]["setpoint_c"] == pytest.approx(station.config.chamber.safe_ambient_c, abs=0.05)
        assert all(state != "OPERATION_ENABLED" for state in truth["stage"]["drive_state"].values())


@pytest.mark.parametrize(("station_of", "fresh"), FULL_STATIONS)
def test_a_full_stations_close_reports_the_teardown(
    station_of: Callable[[pytest.FixtureRequest], Any], fresh: Callable[[], AbstractContextManager[Any]],
) -> None:
    with fresh() as station:
        assert isinstance(station, Station)
        report = station.close()
        assert report is None or (isinstance(report, SafeReport) and report.ok)


def test_the_emulated_bench_lacks_only_what_the_imu_and_thermal_procedures_do_not_use(
    serial_bench: EmulatedBench,
) -> None:
    """Stated here so that a change to either side shows: the bench is not a Station, and what it lacks is not
    among what those procedures use."""
    missing = {name for name in STATION_MEMBERS if not hasattr(serial_bench, name)}
    assert missing == {"geometry", "prompt_timeout_s", "stage_placement", "stage_kinematics", "stage_encoder_steps",
                       "camera_rig", "self_check", "close"}
    assert not missing & set(PROCEDURE_MEMBERS)
    assert not isinstance(serial_bench, Station)
    assert serial_bench.operator is None  # no prompts: its fixture is motorized
    assert serial_bench.stage is None and serial_bench.cameras is None
    assert serial_bench.safe() is None  # tries every device; reports nothing
