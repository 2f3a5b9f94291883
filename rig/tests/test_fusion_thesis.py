"""The thesis' filters (continuous, switch, modified) and the reference estimators through the bindings:
``_core.run_tip_filter`` over arrays and ``_core.TipFilterRunner`` step by step (the same factory also builds
"eskf")."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from tiptrack import _core as core
from tiptrack.imu_specs import load_spec
from tiptrack.synthesis import measured_increments

SIGMA_M = 0.3e-3
LEVER_ARM = np.array([0.0, 0.0, 0.15])


@dataclass(frozen=True)
class Run:
    increments: dict
    truth: dict
    meas_t_ns: np.ndarray
    meas_position: np.ndarray
    meas_covariance: np.ndarray
    initial: dict
    model: object


def _run(trajectory: str = "planar-path", duration_s: float = 8.0, fps: float = 16.0, seed: int = 3) -> Run:
    """3dm-gx1 unit, calibrated (deterministic errors removed), tip fixes = truth + N(0, σ² I) at `fps`."""
    spec = load_spec("3dm-gx1")
    path = core.Trajectory(trajectory, seed=seed, duration_s=duration_s)
    synthesizer = core.ImuSynthesizer(path, rate_hz=100.0, tip_offset_b=LEVER_ARM)
    n = int(round(duration_s * 100.0))
    exact = synthesizer.increments(1, n)
    model = core.ImuErrorModel(spec, core.draw_imu_parameters(spec, seed), core.ErrorSwitches.all_on(), seed + 1)
    dtheta, dvel = measured_increments(model, exact, 25.0, calibrated=True)
    increments = {"dtheta": dtheta, "dvel": dvel, "dt": exact["dt"], "t_ns": exact["t_ns"]}
    truth = synthesizer.tip_states(exact["t_ns"] * 1e-9)
    frames = np.arange(0, int(duration_s * fps) + 1)
    meas_t_ns = np.round(frames / fps * 1e9).astype(np.int64)
    rng = np.random.default_rng(seed)
    meas_position = synthesizer.tip_states(meas_t_ns * 1e-9)["position"] + rng.normal(0.0, SIGMA_M, (frames.size, 3))
    start = synthesizer.tip_states(np.array([0.0]))
    initial = {"t_ns": 0, "tip_position": start["position"][0], "tip_velocity": start["velocity"][0],
               "q_nb": start["q_nb"][0], "omega_b": start["omega_b"][0]}
    return Run(increments, truth, meas_t_ns, meas_position, np.full((3, 3), 0.0) + np.eye(3) * SIGMA_M**2, initial,
               model)


@pytest.fixture(scope="module")
def planar() -> Run:
    return _run()


def _settings(run: Run) -> object:
    settings = core.TipFilterSettings()
    settings.lever_arm_b = LEVER_ARM
    settings.set_imu_noise(run.model)
    return settings


def _filter(name: str, run: Run, settings: object | None = None) -> dict:
    inc = run.increments
    return core.run_tip_filter(name, settings or _settings(run), run.initial, inc["dtheta"], inc["dvel"], inc["dt"],
                               inc["t_ns"], run.meas_t_ns, run.meas_position, run.meas_covariance)


def _rms_mm(out: dict, run: Run, after_s: float = 1.0) -> float:
    keep = out["t_ns"] * 1e-9 >= after_s
    error = out["tip_position"][keep] - run.truth["position"][keep]
    return float(np.sqrt(np.mean(np.sum(error**2, axis=1)))) * 1e3


def test_names() -> None:
    # The built-ins, plus TipTrack's ESKF added to the bindings' factory.
    assert core.tip_filter_names() == ["continuous", "switch", "modified", "vision-only", "sdins-only", "eskf"]


def test_every_filter_runs_over_arrays_and_reports_per_sample_and_per_measurement(planar: Run) -> None:
    n, m = planar.increments["t_ns"].size, planar.meas_t_ns.size
    for name in core.tip_filter_names():
        out = _filter(name, planar)
        assert out["filter"] == name
        assert out["tip_position"].shape == (n, 3) and out["q_nb"].shape == (n, 4)
        assert out["tip_position_covariance"].shape == (n, 3, 3)
        assert np.array_equal(out["t_ns"], planar.increments["t_ns"])
        assert out["update_outcome"].shape == (m,) and out["nis"].shape == (m,)
        assert np.all(out["valid"])  # vision-only has its first fix at t = 0
        assert np.all(out["update_outcome"] >= 0)  # every frame lies within the run
    assert np.all(_filter("sdins-only", planar)["update_outcome"] == 2)  # ignored


def test_thesis_filters_track_the_truth_within_the_vision_noise(planar: Run) -> None:
    # Vision noise alone: σ√3 = 0.52 mm (3-D RMS). Measured on this run: switch 0.547 mm, continuous 0.572 mm,
    # vision-only (held) 1.98 mm, modified (as written) 33.7 mm (2.42 mm on position differences alone),
    # SDINS alone 407 mm.
    vision_rms_mm = SIGMA_M * np.sqrt(3.0) * 1e3
    rms = {name: _rms_mm(_filter(name, planar), planar) for name in core.tip_filter_names()}
    assert rms["switch"] < 1.25 * vision_rms_mm
    assert rms["continuous"] < 1.25 * vision_rms_mm
    assert rms["vision-only"] > 2.0 * vision_rms_mm
    assert rms["switch"] < rms["vision-only"] / 3.0
    assert rms["modified"] < rms["sdins-only"] / 5.0
    assert rms["eskf"] < 1.25 * vision_rms_mm  # the factory's "eskf" plumbing (measured 0.506 mm)
    # The modified EKF with position differences only (eq. 4.4's velocity off) stays within 10 σ√3.
    settings = _settings(planar)
    settings.vision_velocity = False
    assert _rms_mm(_filter("modified", planar, settings), planar) < 10.0 * vision_rms_mm


def test_covariance_is_reported_where_the_filter_has_one(planar: Run) -> None:
    switch = _filter("switch", planar)
    assert np.all(np.isfinite(switch["tip_position_covariance"]))
    error = switch["tip_position"] - planar.truth["position"]
    keep = switch["t_ns"] * 1e-9 >= 1.0
    nees = np.einsum("ni,nij,nj->n", error[keep], np.linalg.inv(switch["tip_position_covariance"][keep]), error[keep])
    assert 1.0 < float(np.mean(nees)) < 9.0  # 3 dof
    assert np.all(np.isnan(_filter("modified", planar)["tip_position_covariance"]))
    assert np.all(np.isfinite(_filter("modified", planar)["attitude_covariance"]))
    assert np.all(np.isnan(_filter("sdins-only", planar)["tip_position_covariance"]))


def test_options_reach_the_filters(planar: Run) -> None:
    literal = _settings(planar)
    literal.continuous_noise = core.ContinuousNoise.frame_noise
    first_order = _settings(planar)
    first_order.thesis_propagation = core.ThesisPropagation.first_order
    base = _filter("continuous", planar)
    assert not np.array_equal(_filter("continuous", planar, literal)["tip_position"], base["tip_position"])
    assert not np.array_equal(_filter("continuous", planar, first_order)["tip_position"], base["tip_position"])
    assert _settings(planar).thesis_noise["gyro_density"] > 0.0


def test_runner_steps_like_the_array_run(planar: Run) -> None:
    inc, steps = planar.increments, 200
    runner = core.TipFilterRunner("switch", _settings(planar))
    runner.reset(planar.initial)
    nxt = 0
    outcomes = []

    def apply_due(now: int) -> None:
        nonlocal nxt
        while nxt < planar.meas_t_ns.size and planar.meas_t_ns[nxt] <= now:
            outcomes.append(runner.update_tip_position(int(planar.meas_t_ns[nxt]), planar.meas_position[nxt],
                                                       planar.meas_covariance))
            nxt += 1

    apply_due(0)
    for i in range(steps):
        runner.propagate(int(inc["t_ns"][i]), float(inc["dt"][i]), inc["dtheta"][i], inc["dvel"][i])
        apply_due(int(inc["t_ns"][i]))
    out = core.run_tip_filter("switch", _settings(planar), planar.initial, inc["dtheta"][:steps], inc["dvel"][:steps],
                              inc["dt"][:steps], inc["t_ns"][:steps], planar.meas_t_ns[:nxt],
                              planar.meas_position[:nxt], planar.meas_covariance)
    estimate = runner.estimate()
    assert outcomes == ["accepted"] * nxt
    assert estimate["t_ns"] == inc["t_ns"][steps - 1]
    assert np.array_equal(estimate["tip_position"], out["tip_position"][-1])
    assert np.array_equal(estimate["q_nb"], out["q_nb"][-1])
    assert runner.name == "switch" and runner.last_nis_dof == 6 and runner.last_nis == out["nis"][nxt - 1]


def test_late_measurements_wait_for_their_availability(planar: Run) -> None:
    inc = planar.increments
    late = planar.meas_t_ns + 30_000_000  # 30 ms camera latency
    out = core.run_tip_filter("switch", _settings(planar), planar.initial, inc["dtheta"], inc["dvel"], inc["dt"],
                              inc["t_ns"], planar.meas_t_ns, planar.meas_position, planar.meas_covariance,
                              meas_available_t_ns=late)
    assert np.all(out["update_outcome"][:-1] == 0)
    # The filter refers each frame to its exposure time (its prediction history), so 30 ms of latency costs only
    # the 30 ms more of SDINS before each correction: measured 0.547 → 0.640 mm.
    assert _rms_mm(out, planar) < 1.3 * _rms_mm(_filter("switch", planar), planar)


def test_bad_input_is_reported() -> None:
    settings = core.TipFilterSettings()
    initial = {"tip_position": np.zeros(3), "q_nb": np.array([1.0, 0, 0, 0])}
    args = (np.zeros((3, 3)), np.zeros((3, 3)), 0.01, np.array([1, 2, 3], dtype=np.int64), np.zeros(0, np.int64),
            np.zeros((0, 3)), np.zeros((0, 3, 3)))
    with pytest.raises(ValueError, match="imu_noise"):
        core.run_tip_filter("switch", settings, initial, *args)
    with pytest.raises(ValueError, match="unknown filter 'kalman'"):
        core.run_tip_filter("kalman", settings, initial, *args)
    with pytest.raises(KeyError, match="tip_position"):
        core.run_tip_filter("sdins-only", settings, {"q_nb": np.array([1.0, 0, 0, 0])}, *args)
    with pytest.raises(KeyError, match="unknown key"):
        core.run_tip_filter("sdins-only", settings, {**initial, "speed": 1.0}, *args)
    with pytest.raises(ValueError, match="dvel"):
        core.run_tip_filter("sdins-only", settings, initial, np.zeros((3, 3)), np.zeros((2, 3)), 0.01,
                            np.array([1, 2, 3], dtype=np.int64), np.zeros(0, np.int64), np.zeros((0, 3)),
                            np.zeros((0, 3, 3)))
    with pytest.raises(ValueError, match="order of availability"):
        core.run_tip_filter("vision-only", settings, initial, *args[:4], np.array([5, 3], dtype=np.int64),
                            np.zeros((2, 3)), np.eye(3) * 1e-8)
