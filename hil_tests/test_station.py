"""Stations (rig/station): the emulated station opens and self-checks, bad station files are refused with the
file, field and value named, and ``safe()`` leaves the emulated world's truth in a safe state."""

from __future__ import annotations

from pathlib import Path

import pytest
import serial
import yaml

from tiptrack.devices.errors import DeviceError
from tiptrack.devices.interfaces import Chamber, ImuSource, RateTable, Stage
from tiptrack.emulators.emulated_station import camera_support
from tiptrack.emulators.faults import Disconnect
from tiptrack.errors import InputError
from tiptrack.station import EmulatedOnly, Station, load_station, open_station
from tiptrack.station.config import STATIONS_DIR

pytestmark = pytest.mark.timeout(120)


@pytest.fixture
def station() -> Station:
    with open_station("emulated", seed=1, speed=None) as st:
        yield st


def test_the_emulated_station_opens_and_self_checks_ok(station: Station) -> None:
    st = station
    assert st.emulated and st.world is not None
    assert (st.cameras is not None) == camera_support()  # the core has the camera layer: the cameras are served
    assert isinstance(st.imu, ImuSource) and isinstance(st.table, RateTable)
    assert isinstance(st.chamber, Chamber) and isinstance(st.stage, Stage)
    report = st.check_report
    assert report is not None and report.ok, report.summary()
    expected = ["stage", "chamber", "turntable", "imu"] + (["cameras"] if camera_support() else [])
    assert sorted(c.device for c in report.devices) == sorted(expected)
    for check in report.devices:
        assert check.identity is not None and check.identity.model and check.firmware
        assert check.errors == () and check.problems == ()
    assert report["turntable"].identity.model == "ESP300"
    assert report["stage"].details["x"]["state"] == "SWITCH ON DISABLED"
    again = st.self_check()  # repeatable on an open station
    assert again.ok


def test_self_check_reports_an_error_in_the_queue(station: Station) -> None:
    # another program on the controller's line sends a command for an axis it does not have: error 9 is queued
    with serial.Serial(station.endpoints()["turntable"], 19200, timeout=0) as other:
        other.write(b"3MO\r")
    station.clock.sleep(0.5)
    report = station.self_check()
    assert not report.ok and report["turntable"].errors == ("TE 9: AXIS NUMBER OUT OF RANGE",)
    assert report["stage"].ok and report["imu"].ok and report["chamber"].ok
    assert station.self_check().ok  # reading the queue emptied it


def test_the_seed_sets_the_imus_true_errors() -> None:
    """The seed draws the IMU's parameters (turn-on biases, scale factors, misalignments); the truth's bias then
    wanders on from them in run time, so the drawn parameters are compared."""
    drawn = {}
    for seed in (1, 2, 1):
        with open_station("emulated", seed=seed) as st:
            parameters = st.emulator.bench.imu.parameters.to_dict()
            assert st.emulator.bench.imu.config.seed == seed
            drawn.setdefault(seed, []).append(str(parameters))
    assert drawn[1][0] == drawn[1][1]  # the same seed, the same unit
    assert drawn[1][0] != drawn[2][0]


def test_safe_leaves_the_truth_safe(station: Station) -> None:
    st = station
    st.table.motor_on(1)
    st.table.spin(1, 30.0)
    st.table.motor_on(2)
    st.table.move_to(2, 45.0, velocity_dps=10.0)
    st.chamber.ramp_to(45.0, rate_c_per_min=5.0)
    for axis in st.stage.axes:  # the linear carriages to 0.25 m at 5 mm/s, the wrist's axes to 0.25 rad at 5 mrad/s
        low, high = st.stage.travel(axis)
        assert low < 0.25 < high
        st.stage.enable(axis)
        st.stage.move_to(axis, 0.25, velocity=0.005)
    st.imu.start_stream(50.0)
    st.clock.sleep(2.0)
    moving = st.truth()
    assert moving["turntable"][0]["motor_on"] and abs(moving["turntable"][0]["rate_dps"]) > 1.0
    assert set(moving["stage"]["drive_state"].values()) == {"OPERATION_ENABLED"}

    report = st.safe()
    assert report.ok, report
    cameras = ["cameras"] if camera_support() else []
    assert [r.device for r in report.results] == cameras + ["imu", "turntable", "chamber", "stage"]  # reverse of set-up
    st.clock.sleep(1.0)
    truth = st.truth()
    for axis in truth["turntable"]:
        assert not axis["motor_on"] and axis["done"] and abs(axis["rate_dps"]) < 1e-3
    assert truth["chamber"]["setpoint_c"] == pytest.approx(st.config.chamber.safe_ambient_c)
    assert st.chamber.status_name() == "constant"  # the profile was terminated
    assert set(truth["stage"]["drive_state"]) == set(st.stage.axes)
    assert set(truth["stage"]["drive_state"].values()) == {"SWITCH_ON_DISABLED"}
    later = st.truth()["stage"]["position"]
    assert set(truth["stage"]["position"]) == set(st.stage.axes)
    for axis, position in truth["stage"]["position"].items():  # every axis, in m or rad
        # moved, never beyond the target, and at rest (the time the table's stop took first is run time too)
        assert 0.0 < position <= 0.25 + 1e-6 and later[axis] == pytest.approx(position, abs=1e-9), axis


def test_a_failing_teardown_is_reported_not_raised(station: Station) -> None:
    st = station
    st.inject("turntable", Disconnect())
    report = st.safe()
    assert not report["turntable"].ok and report["turntable"].error
    assert report["chamber"].ok and report["stage"].ok and report["imu"].ok


# --------------------------------------------------------------------------------------- station files
def _write(tmp_path: Path, document: dict) -> Path:
    path = tmp_path / "station.yaml"
    path.write_text(yaml.safe_dump(document))
    return path


def _bench() -> dict:
    return yaml.safe_load((STATIONS_DIR / "bench-example.yaml").read_text())


def test_both_shipped_station_files_validate() -> None:
    emulated = load_station("emulated")
    bench = load_station(STATIONS_DIR / "bench-example.yaml")
    assert emulated.emulated and not bench.emulated
    assert bench.turntable.port == "/dev/ttyUSB1" and bench.stage.axes["z"].node_id == 3
    for name in ("imu", "turntable", "chamber", "stage", "cameras"):  # the same drivers on both
        assert getattr(emulated, name).driver == getattr(bench, name).driver


@pytest.mark.parametrize(("edit", "field", "value"), [
    (lambda d: d["chamber"].update(address="one"), "chamber.address", "one"),
    (lambda d: d["imu"].update(driver="xsens"), "imu.driver", "xsens"),
    (lambda d: d["turntable"].pop("port"), "turntable.port", None),
    (lambda d: d["stage"]["axes"]["y"].update(node_id=200), "stage.axes.y.node_id", 200),
    (lambda d: d["chamber"]["limits"].update(max_c="hot"), "chamber.limits.max_c", "hot"),
    (lambda d: d.update(colour="blue"), "colour", "blue"),
    (lambda d: d["calibration"]["stage"].update(due="soon"), "calibration.stage.due", "soon"),
    (lambda d: d["calibration"]["chamber"].pop("certificate"), "calibration.chamber.certificate", None),
    (lambda d: d["product"].update(part_number=""), "product.part_number", ""),
])
def test_a_bad_station_file_names_file_field_and_value(tmp_path: Path, edit,  # noqa: ANN001
                                                       field: str, value: object) -> None:
    document = _bench()
    edit(document)
    path = _write(tmp_path, document)
    with pytest.raises(InputError) as raised:
        load_station(path)
    message = str(raised.value)
    assert str(path) in message and f": {field}:" in message, message
    if value is not None:
        assert repr(value) in message, message


def test_files_that_are_not_stations_are_refused(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="cannot read"):
        load_station(tmp_path / "missing.yaml")
    (tmp_path / "list.yaml").write_text("- 1\n- 2\n")
    with pytest.raises(InputError, match="mapping"):
        load_station(tmp_path / "list.yaml")
    (tmp_path / "bad.yaml").write_text("name: [unclosed\n")
    with pytest.raises(InputError, match="not valid YAML"):
        load_station(tmp_path / "bad.yaml")


def test_a_hardware_station_without_its_devices_fails_typed_and_has_no_backdoor(tmp_path: Path) -> None:
    document = _bench()
    for name in ("imu", "turntable", "chamber", "stage"):
        document[name]["port"] = str(tmp_path / f"no-{name}")
    with pytest.raises(DeviceError, match="cannot open"):
        open_station(load_station(_write(tmp_path, document)))
    with pytest.raises(InputError, match="emulated station only"):
        open_station(load_station(STATIONS_DIR / "bench-example.yaml"), speed=10.0)
    hardware = load_station(STATIONS_DIR / "bench-example.yaml")
    station = Station(hardware, clock=None, emulator=None)  # type: ignore[arg-type]  # never opened
    with pytest.raises(EmulatedOnly):
        station.truth()
