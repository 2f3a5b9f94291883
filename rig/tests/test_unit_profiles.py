"""Unit profiles (rig/tiptrack/station/unit_profile.py, the emulated IMU's ImuUnitOverrides and the tool's tip
change): the shipped profiles load, a bad file is refused naming the file, the field and the value, a profile
shows in the emulated unit's truth and in a short read of its samples, and without one (or with the golden unit)
the emulated unit is bit for bit as before."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tiptrack.errors import InputError
from tiptrack.station.unit_profile import UNITS_DIR, load_unit_profile, shipped_units

pytestmark = pytest.mark.timeout(120)

SHIPPED = ("golden", "noisy-gyro-x", "gyro-scale-z-out", "dead-gyro-y", "cracked-tip")
SEED = 3
READ_SAMPLES = 200  # 2 s at 100 Hz


# ------------------------------------------------------------------------------------------------ the files
def test_the_shipped_profiles_load_under_their_own_names() -> None:
    assert set(SHIPPED) <= set(shipped_units())
    for name in shipped_units():
        profile = load_unit_profile(name)
        assert profile.name == name and profile.base == "drawn" and profile.description
        assert profile.source == UNITS_DIR / f"{name}.yaml" and profile.sha256 and len(profile.sha256) == 64
        assert profile.golden == (name == "golden"), name
    assert load_unit_profile(str(UNITS_DIR / "golden.yaml")) == load_unit_profile("golden")  # a path works too


@pytest.mark.parametrize(("text", "field", "value"), [
    ("name: u\nflavour: bad\n", "flavour", "bad"),  # an unknown key
    ("name: u\ngyro: {noise_density_scale: {x: 0.5}}\n", "gyro.noise_density_scale.x", "0.5"),  # below 1
    ("name: u\ngyro: {noise_density_scale: {x: loud}}\n", "gyro.noise_density_scale.x", "loud"),  # a wrong type
    ("name: u\ngyro: {noise_density_scale: {w: 2.0}}\n", "gyro.noise_density_scale.w", "w"),  # no such axis
    ("name: u\naccel: {scale_factor_ppm: {z: 200000}}\n", "accel.scale_factor_ppm.z", "200000"),
    ("name: u\ngyro: {dead_axis: q}\n", "gyro.dead_axis", "q"),
    ("name: u\nbase: measured\n", "base", "measured"),
    ("name: u\ntip: {offset_change_m: [0, 0, 0.2]}\n", "tip.offset_change_m.2", "0.2"),
    ("name: u\ntip: {offset_change_m: [0, 0.001]}\n", "tip.offset_change_m", "0.001"),
    ("name: u\ngyro: {dead_axis: x, noise_density_scale: {x: 3}}\n", "gyro", "dead_axis"),
    ("name: 'bad name'\n", "name", "bad name"),
])
def test_a_bad_profile_is_refused_naming_the_file_the_field_and_the_value(tmp_path: Path, text: str, field: str,
                                                                          value: str) -> None:
    path = tmp_path / "unit.yaml"
    path.write_text(text)
    with pytest.raises(InputError) as error:
        load_unit_profile(path)
    message = str(error.value)
    assert str(path) in message and f"{path}: {field}" in message and value in message, message


def test_an_unknown_name_is_refused_listing_the_shipped_profiles() -> None:
    with pytest.raises(InputError, match=r"--unit:.*golden.*'no-such-unit'"):
        load_unit_profile("no-such-unit")


# -------------------------------------------------------------------------------------- the emulated unit
def _read(profile: str | None, count: int = READ_SAMPLES) -> tuple[Any, Any, dict[str, Any]]:
    """Open the emulated station (seed SEED) with ``profile``, read ``count`` samples at rest; the truth."""
    from tiptrack.station import load_station, open_station

    with open_station(load_station("emulated"), seed=SEED, speed=None, unit=profile) as st:
        imu = st.emulator.bench.imu
        truth = {"parameters": imu.parameters.to_dict(), "densities": imu.white_noise_densities(),
                 "tip_offset_b": np.asarray(st.emulator.tool.geometry.tip_offset_b)}
        st.imu.start_stream(100.0)
        batch = st.imu.read(count)
        st.imu.safe()
    return batch.dtheta, batch.dvel, truth


@pytest.fixture(scope="module")
def drawn() -> tuple[Any, Any, dict[str, Any]]:
    return _read(None)


def _same_parameters(a: dict[str, Any], b: dict[str, Any], skip: tuple[str, str] | None = None) -> None:
    for triad in ("gyro", "accel"):
        for name, value in a[triad].items():
            if (triad, name) != skip:
                assert np.array_equal(value, b[triad][name]), (triad, name)
    assert np.array_equal(a["g_sensitivity"], b["g_sensitivity"])


def test_without_a_profile_or_with_the_golden_unit_the_unit_is_bit_for_bit_as_drawn(drawn: Any) -> None:
    from tiptrack import _core
    from tiptrack.imu_specs import load_spec
    from tiptrack.synthesis import SubSeeds

    dtheta, dvel, truth = drawn
    expected = _core.draw_imu_parameters(load_spec("3dm-gx1"), SubSeeds.from_seed(SEED).parameters).to_dict()
    _same_parameters(truth["parameters"], expected)
    golden_dtheta, golden_dvel, golden = _read("golden")
    _same_parameters(golden["parameters"], truth["parameters"])
    assert np.array_equal(golden_dtheta, dtheta) and np.array_equal(golden_dvel, dvel)
    assert np.array_equal(golden["tip_offset_b"], truth["tip_offset_b"])


def test_a_noisy_gyro_axis_shows_in_the_truth_and_in_its_samples(drawn: Any) -> None:
    dtheta, dvel, truth = _read("noisy-gyro-x")
    k = load_unit_profile("noisy-gyro-x").gyro.noise_density_scale["x"]
    assert np.allclose(truth["densities"]["gyro"], truth["densities"]["gyro"][1] * np.array([k, 1.0, 1.0]))
    _same_parameters(truth["parameters"], drawn[2]["parameters"])  # the drawn parameters are untouched
    assert np.array_equal(dtheta[:, 1:], drawn[0][:, 1:]) and np.array_equal(dvel, drawn[1])  # the rest too
    # at rest the samples' spread is the white noise (the bias drift over 2 s is a few % of it); a std over n
    # samples has a relative sampling error 1/sqrt(2n), so the ratio's is that of three stds combined
    spread = dtheta.std(axis=0)
    ratio = spread[0] / spread[1:].mean()
    sigma = k * np.sqrt(1.0 / (2 * len(dtheta)) + 1.0 / (4 * len(dtheta)))
    assert abs(ratio - k) < 4.0 * sigma, (ratio, k, sigma)


def test_a_dead_gyro_axis_reads_a_constant(drawn: Any) -> None:
    dtheta, dvel, truth = _read("dead-gyro-y")
    assert np.all(dtheta[:, 1] == 0.0) and truth["densities"]["gyro"][1] == 0.0
    assert np.array_equal(dtheta[:, [0, 2]], drawn[0][:, [0, 2]]) and np.array_equal(dvel, drawn[1])


def test_an_out_of_tolerance_scale_factor_is_the_units_truth(drawn: Any) -> None:
    _, _, truth = _read("gyro-scale-z-out", count=1)
    scale = truth["parameters"]["gyro"]["scale_factor"]
    assert scale[2] == pytest.approx(30000e-6, abs=0.0)
    assert np.array_equal(scale[:2], drawn[2]["parameters"]["gyro"]["scale_factor"][:2])
    _same_parameters(truth["parameters"], drawn[2]["parameters"], skip=("gyro", "scale_factor"))


def test_a_cracked_tip_moves_the_tools_true_lever_arm(drawn: Any) -> None:
    _, _, truth = _read("cracked-tip", count=1)
    change = np.asarray(load_unit_profile("cracked-tip").tip.offset_change_m)
    assert np.array_equal(truth["tip_offset_b"], drawn[2]["tip_offset_b"] + change)
    _same_parameters(truth["parameters"], drawn[2]["parameters"])


def test_a_hardware_station_refuses_a_unit_profile(tmp_path: Path) -> None:
    from tiptrack.run.runner import RunSettings, run_production
    from tiptrack.station import load_station, open_station
    from tiptrack.station.config import STATIONS_DIR
    from tiptrack_testing.stand_in_station import stand_in_opener

    bench = STATIONS_DIR / "bench-example.yaml"
    with pytest.raises(InputError, match=r"--unit:.*emulated station only.*what it is.*'golden'"):
        open_station(load_station(bench), unit="golden")
    settings = RunSettings(tool_serial="TT-000003", out=tmp_path, station=str(bench), unit="golden")
    with pytest.raises(InputError, match=r"--unit:.*emulated station only.*'golden'"):
        run_production(settings, [], stand_in_opener())
    assert not (tmp_path / "TT-000003").exists()


def test_the_run_records_the_profile_and_opens_the_station_with_it(tmp_path: Path) -> None:
    from tiptrack.run.runner import RunSettings, run_production
    from tiptrack_testing.stand_in_station import StandInStation

    opened: list[dict[str, Any]] = []

    def opener(config: Any, **kwargs: Any) -> StandInStation:
        opened.append(kwargs)
        return StandInStation()

    settings = RunSettings(tool_serial="TT-000003", out=tmp_path / "out", operator_name="carol", unit="cracked-tip")
    outcome = run_production(settings, [], opener)
    record = json.loads((outcome.folder / "record.json").read_text())
    assert record["station"]["unit_profile"]["name"] == "cracked-tip"
    assert record["station"]["unit_profile"]["sha256"] == load_unit_profile("cracked-tip").sha256
    assert opened and opened[0]["unit"].name == "cracked-tip"
    plain = run_production(RunSettings(tool_serial="TT-000003", out=tmp_path / "plain", operator_name="carol"), [],
                           opener)
    assert "unit_profile" not in json.loads((plain.folder / "record.json").read_text())["station"]
    assert "unit" not in opened[-1]


def test_tiptrack_emulate_refuses_a_bad_profile_before_the_world_starts() -> None:
    from tiptrack.commands.emulate import serve

    with pytest.raises(InputError, match=r"--unit:.*'no-such-unit'"):
        serve("emulated", 1, None, None, unit="no-such-unit")
