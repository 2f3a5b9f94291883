"""The IMU calibration and the thermal tests at the station level, run through
``open_station`` on the emulated station, against the emulator's truth.

* five seeds (five units with different true errors): accel and gyro scale factors within 100 ppm,
  misalignments within 0.01 deg, accel bias within 0.1 mg, gyro bias within 0.01 deg/s, the bias truth being
  the emulator's bias averaged over the test (minus the g-sensitivity's share, which the calibration carries as
  G). Slow (half a minute each): the acceptance measurement at the limits, which sit 3.1-3.7 of the fit's
  honest sigmas from zero (accel bias, accel scale factor), so five units x twelve terms miss one by chance
  in a few percent of runs; CI checks one unit against 4 sigma (rig/tests/test_imu_calibration.py).
* soak and ramp, each after the unit's own calibration: the bias residual over -20..60 degC after
  compensation is at most 10 % of the uncompensated spread, for both triads; the simulated time of each is
  recorded in the comparison. Slow (two minutes).

The station is the production one, as ``tiptrack run`` opens it (speed None, its own steps); the bias truth is
averaged over the test's span (first window start to last window end). The figures of a run are printed
(pytest -s) for docs/procedures-imu.md.
"""

from __future__ import annotations

import pytest

from tiptrack.procedures.imu_calibration import ImuCalibrationConfig, run_imu_calibration
from tiptrack_testing.imu_calibration_truth import TruthRecorder, compare, thermal_bias_check
from tiptrack.procedures.thermal import RampConfig, SoakConfig, compare_soak_ramp, run_ramp, run_soak

LIMITS = {"accel_scale_ppm": 100.0, "gyro_scale_ppm": 100.0, "accel_misalignment_deg": 0.01,
          "gyro_misalignment_deg": 0.01, "accel_bias_mg": 0.1, "gyro_bias_dps": 0.01}


def _open(station_name: str, seed: int):  # noqa: ANN202
    from tiptrack.station import load_station, open_station

    return open_station(load_station(station_name), seed=seed)


def _calibrate(station_name: str, seed: int) -> dict[str, float]:
    if station_name != "emulated":
        pytest.skip("the truth comparison needs the emulated station")
    with _open(station_name, seed) as st:
        physics = st.emulator.bench.imu
        truth = TruthRecorder(physics)
        result = run_imu_calibration(st, ImuCalibrationConfig())
        average = truth.stop(result.span_ns)
    worst = compare(result.calibration, physics, average).worst()
    print(f"seed {seed}: {worst}, simulated {result.simulated_s:.0f} s, wall {result.wall_s:.1f} s")
    return worst


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_calibration_recovers_one_unit(station_name: str) -> None:
    worst = _calibrate(station_name, 31)
    assert all(worst[k] <= LIMITS[k] for k in LIMITS), worst


@pytest.mark.slow
@pytest.mark.timeout(1200)
@pytest.mark.parametrize("seed", [32, 33, 34, 35])  # with seed 31 above: five units (the sequence and the
# bias model were designed on seeds 36-48; these are fresh)
def test_calibration_recovers_four_more_units(station_name: str, seed: int) -> None:
    worst = _calibrate(station_name, seed)
    assert all(worst[k] <= LIMITS[k] for k in LIMITS), worst


@pytest.mark.slow
@pytest.mark.timeout(3600)
def test_soak_and_ramp_compensate_the_bias_after_the_units_calibration(station_name: str) -> None:
    if station_name != "emulated":
        pytest.skip("the truth comparison needs the emulated station")
    seed = 3
    results = {}
    for kind in ("soak", "ramp"):
        with _open(station_name, seed) as st:
            calibration = run_imu_calibration(st, ImuCalibrationConfig()).calibration
            if kind == "soak":
                result = run_soak(st, SoakConfig(calibration=calibration))
            else:
                result = run_ramp(st, RampConfig(calibration=calibration))
            physics = st.emulator.bench.imu
            checks = {triad: thermal_bias_check(result.model, physics, triad) for triad in ("gyro", "accel")}
        print(f"{kind}: simulated {result.simulated_s:.0f} s, wall {result.wall_s:.1f} s, "
              + ", ".join(f"{t} {c.compensated:.4g} of {c.uncompensated:.4g}" for t, c in checks.items()))
        for triad, check in checks.items():
            assert check.fraction <= 0.10, (kind, triad, check)
        results[kind] = result
    comparison = {m["name"]: m["value"] for m in compare_soak_ramp(results["soak"], results["ramp"])}
    assert comparison["thermal.soak.simulated_time"] > 0 and comparison["thermal.ramp.simulated_time"] > 0
