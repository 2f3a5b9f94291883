"""imu-sim and the HDF5 layout: a short run writes a readable file with the documented datasets and
attributes; the exact increments match the ideal IMU; bad arguments give one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from tiptrack import _core as core
from tiptrack.commands.imu_sim import ImuSimSettings, parse_lever_arm, run_imu_sim
from tiptrack.errors import InputError
from tiptrack.h5io import read_imu_recording

G = 9.80665


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "tiptrack.cli", *args], capture_output=True, text=True, timeout=120)


def test_trajectory_bindings_are_vectorized() -> None:
    assert "hand-3d" in core.trajectory_names()
    trajectory = core.Trajectory("pivot-cone", pivot_amplitude_rad=0.2)
    t = np.linspace(0.0, 2.0, 7)
    states = trajectory.tip_states(t)
    assert states["position"].shape == (7, 3) and states["q_nb"].shape == (7, 4)
    np.testing.assert_array_equal(states["position"], 0.0)  # the tip is the pivot
    np.testing.assert_allclose(np.linalg.norm(states["q_nb"], axis=1), 1.0, atol=1e-15)
    with pytest.raises(ValueError, match="valid names"):
        core.Trajectory("no-such-motion")
    with pytest.raises(KeyError):
        core.Trajectory("static", no_such_option=1.0)


def test_synthesizer_static_level_reads_minus_g() -> None:
    synthesizer = core.ImuSynthesizer(core.Trajectory("static"), rate_hz=200.0)
    inc = synthesizer.increments(1, 5)
    np.testing.assert_array_equal(inc["t_ns"], np.arange(1, 6) * 5_000_000)
    np.testing.assert_allclose(inc["dvel"], np.tile([0.0, 0.0, -G * 0.005], (5, 1)), rtol=1e-14, atol=1e-18)
    np.testing.assert_array_equal(inc["dtheta"], 0.0)
    truth = synthesizer.truth(1, 5)
    np.testing.assert_allclose(truth["imu_position"], np.tile([0.0, 0.0, -0.15], (5, 1)), atol=1e-16)


def _settings(tmp_path: Path, **overrides: object) -> ImuSimSettings:
    values: dict[str, object] = dict(
        spec="3dm-gx1", trajectory="hand-3d", duration_s=2.0, rate_hz=100.0, seed=1, out=tmp_path / "imu.h5",
        chunk=64,
    )
    values.update(overrides)
    return ImuSimSettings(**values)  # type: ignore[arg-type]


def test_no_errors_file_holds_the_exact_increments(tmp_path: Path) -> None:
    settings = _settings(tmp_path, errors=False)
    assert run_imu_sim(settings) == 200
    recording = read_imu_recording(settings.out)
    assert recording.samples == 200 and recording.rate_hz == 100.0
    np.testing.assert_allclose(recording.t, np.arange(1, 201) / 100.0, rtol=0, atol=1e-12)
    synthesizer = core.ImuSynthesizer(core.Trajectory("hand-3d", seed=json.loads(recording.attributes["sub_seeds_json"])["trajectory"]))
    expected = synthesizer.increments(1, 200)
    np.testing.assert_array_equal(recording.dtheta, expected["dtheta"])
    np.testing.assert_array_equal(recording.truth["dvel"], expected["dvel"])
    np.testing.assert_allclose(recording.gyro, expected["dtheta"] / 0.01, rtol=1e-15)
    np.testing.assert_array_equal(recording.temp, 25.0)
    assert recording.truth["q_nb"].shape == (200, 4)
    assert recording.attributes["errors"] is False or recording.attributes["errors"] == 0


def test_errors_file_layout_and_determinism(tmp_path: Path) -> None:
    first = _settings(tmp_path, out=tmp_path / "a.h5", trajectory="static")
    second = _settings(tmp_path, out=tmp_path / "b.h5", trajectory="static")
    run_imu_sim(first)
    run_imu_sim(second)
    with h5py.File(first.out, "r") as handle:
        for name in ("t", "gyro", "accel", "dtheta", "dvel", "temp", "t_ns", "dt"):
            assert f"imu/{name}" in handle
        assert handle["imu/t"].dtype == np.float64
        assert handle["imu/gyro"].shape == (200, 3)
        for name in ("tip_position", "tip_velocity", "q_nb", "omega_b", "dtheta", "dvel", "bias/gyro"):
            assert f"truth/{name}" in handle
        for key in ("rate_hz", "spec", "seed", "trajectory", "unit_parameters_json"):
            assert key in handle.attrs
    a, b = read_imu_recording(first.out), read_imu_recording(second.out)
    np.testing.assert_array_equal(a.gyro, b.gyro)
    assert a.attributes["spec"] == "3dm-gx1"
    assert "gyro" in (a.unit_parameters or {})
    # The errors are on: the static accelerometer differs from −g by the unit's bias and noise, but not by much.
    mean_accel = a.accel.mean(axis=0)
    assert np.abs(mean_accel - [0.0, 0.0, -G]).max() > 1e-4
    assert np.abs(mean_accel - [0.0, 0.0, -G]).max() < 0.5
    third = _settings(tmp_path, out=tmp_path / "c.h5", trajectory="static", seed=2)
    run_imu_sim(third)
    assert not np.array_equal(read_imu_recording(third.out).gyro, a.gyro)


def test_lever_arm_parsing() -> None:
    assert parse_lever_arm("0,0,0.15") == (0.0, 0.0, 0.15)
    assert parse_lever_arm("0,10,150mm") == pytest.approx((0.0, 0.01, 0.15))
    with pytest.raises(InputError):
        parse_lever_arm("0,0")


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (("--trajectory", "nope"), "--trajectory"),
        (("--spec", "no-such-imu"), "--spec"),
        (("--rate", "0"), "--rate"),
        (("--duration", "-3h"), "--duration"),
        (("--option", "bogus_field=1"), "bogus_field"),
    ],
)
def test_bad_arguments_give_one_line(tmp_path: Path, args: tuple[str, ...], needle: str) -> None:
    result = run_cli("imu-sim", "--out", str(tmp_path / "x.h5"), "--duration", "1", *args)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], result.stderr


def test_output_folder_is_created_and_an_unwritable_path_is_an_input_error(tmp_path: Path) -> None:
    created = run_cli("imu-sim", "--out", str(tmp_path / "new-dir" / "x.h5"), "--duration", "1")
    assert created.returncode == 0, created.stderr
    assert (tmp_path / "new-dir" / "x.h5").is_file()
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    result = run_cli("imu-sim", "--out", str(blocker / "x.h5"), "--duration", "1")
    assert result.returncode == 2 and "--out" in result.stderr and "Traceback" not in result.stderr


def test_reader_rejects_missing_and_invalid_files(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="not found"):
        read_imu_recording(tmp_path / "absent.h5")
    junk = tmp_path / "junk.h5"
    junk.write_text("not hdf5")
    with pytest.raises(InputError, match="HDF5"):
        read_imu_recording(junk)
    partial = tmp_path / "partial.h5"
    with h5py.File(partial, "w") as handle:
        handle["imu/t"] = np.arange(3.0)
    with pytest.raises(InputError, match="/imu/t_ns"):
        read_imu_recording(partial)
