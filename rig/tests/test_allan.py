"""Allan analysis and the ``tiptrack allan`` command on HDF5 made here from the model."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from tiptrack import _core
from tiptrack.imu_specs import load_spec

G = 9.80665
DEG = math.pi / 180.0


def write_static_h5(path: Path, seconds: float, seed: int = 1, spec_name: str = "3dm-gx1") -> None:
    """A static, level run through the full model, laid out as ``tiptrack imu-sim`` writes it."""
    spec = load_spec(spec_name)
    rate = spec.sample_rate_hz
    n = int(seconds * rate)
    dt = np.full(n, 1.0 / rate)
    dvel = np.zeros((n, 3))
    dvel[:, 2] = -G / rate
    model = _core.ImuErrorModel(spec, _core.ImuParameters.draw(spec, seed), _core.ErrorSwitches(), seed)
    out = model.measure(np.zeros((n, 3)), dvel, dt, np.full(n, 25.0))
    with h5py.File(path, "w") as f:
        group = f.create_group("imu")
        group["t"] = np.arange(1, n + 1) / rate
        group["gyro"] = out["dtheta"] * rate
        group["accel"] = out["dvel"] * rate
        group["temp"] = out["temperature_c"]
        f.attrs["rate_hz"] = rate
        f.attrs["spec"] = spec_name


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "tiptrack.cli", *args], capture_output=True, text=True,
                          timeout=120)


def test_white_noise_read_out_on_ten_minutes_of_model_output() -> None:
    # 10 min at 100 Hz: ADEV(1 s) rests on 600 clusters (≈3 % scatter, less after the 0.5–2 s fit); the
    # bias instability adds < 1 % at 1 s. 10 % then fails a wrong √Δt or a wrong unit conversion.
    spec = load_spec("3dm-gx1")
    n = 60000
    dvel = np.zeros((n, 3))
    dvel[:, 2] = -G * 0.01
    model = _core.ImuErrorModel(spec, _core.ImuParameters.draw(spec, 2), _core.ErrorSwitches(), 2)
    out = model.measure(np.zeros((n, 3)), dvel, np.full(n, 0.01), np.full(n, 25.0))
    gyro = _core.overlapping_allan_deviation(out["dtheta"] * 100.0, 100.0)
    accel = _core.overlapping_allan_deviation(out["dvel"] * 100.0, 100.0)
    for r in gyro["readouts"]:
        assert r["white_noise_density"] / spec.gyro.white_noise_density == pytest.approx(1.0, abs=0.1)
    for r in accel["readouts"]:
        assert r["white_noise_density"] / spec.accel.white_noise_density == pytest.approx(1.0, abs=0.1)
    assert gyro["adev"].shape == (gyro["tau"].size, 3)
    assert np.all(gyro["cluster_count"] == 60000 // gyro["cluster_size"])


def test_cli_writes_table_json_and_plot(tmp_path: Path) -> None:
    h5 = tmp_path / "imu.h5"
    write_static_h5(h5, 600.0)
    out_json, out_png = tmp_path / "out.json", tmp_path / "adev.png"
    result = run_cli("allan", str(h5), "--json", str(out_json), "--plot", str(out_png))
    assert result.returncode == 0, result.stderr
    assert "deg/sqrt(h)" in result.stdout and "mg/sqrt(Hz)" in result.stdout
    report = json.loads(out_json.read_text())
    assert report["spec"] == "3dm-gx1" and report["sample_rate_hz"] == 100.0
    gyro = report["sensors"]["gyro"]
    assert len(gyro["adev_si"]) == 3 and len(gyro["adev_si"][0]) == len(gyro["tau_s"])
    for axis in gyro["readouts"]:
        assert axis["white_noise_density_eng"] == pytest.approx(3.5, rel=0.1)
        assert axis["white_noise_density_si"] == pytest.approx(axis["white_noise_density_eng"] * DEG / 60.0)
    for axis in report["sensors"]["accel"]["readouts"]:
        assert axis["white_noise_density_eng"] == pytest.approx(0.4, rel=0.1)
    assert out_png.stat().st_size > 10_000 and out_png.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize("case", ["missing", "not_hdf5", "no_dataset"])
def test_cli_bad_input_is_one_line(tmp_path: Path, case: str) -> None:
    path = tmp_path / "x.h5"
    if case == "not_hdf5":
        path.write_text("hello")
    elif case == "no_dataset":
        with h5py.File(path, "w") as f:
            f["imu/gyro"] = np.zeros((10, 3))
    result = run_cli("allan", str(path))
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    expected = {"missing": "not found", "not_hdf5": "not a readable HDF5", "no_dataset": "/imu/accel"}[case]
    assert expected in lines[0]
