"""TipTrack's ESKF through the bindings (``_core.eskf_run``, ``_core.eskf_pcrb``): short synthesized runs with
the 3DM-GX1 noise, tip fixes from the truth plus isotropic 0.15 mm noise, tolerances from the χ² distribution.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest

from tiptrack import _core
from tiptrack.imu_specs import load_spec

RATE_HZ = 100.0
FIX_SIGMA_M = 0.15e-3


@dataclass(frozen=True)
class Run:
    synthesizer: Any
    exact: dict[str, np.ndarray]
    measured: dict[str, np.ndarray]
    truth: dict[str, np.ndarray]  # epochs 0..N (tip_* and imu_*)
    fix_t_ns: np.ndarray
    fix_position: np.ndarray
    fix_covariance: np.ndarray
    options: Any


def make_run(duration_s: float = 6.0, seed: int = 1, fps: float = 20.0, outage: tuple[float, float] | None = None) -> Run:
    trajectory = _core.Trajectory("hand-3d", seed=seed, duration_s=duration_s + 1.0)
    synthesizer = _core.ImuSynthesizer(trajectory, rate_hz=RATE_HZ)
    n = int(round(duration_s * RATE_HZ))
    exact = synthesizer.increments(1, n)
    switches = _core.ErrorSwitches(deterministic=False, thermal=False, saturation=False, bandwidth=False)
    model = _core.ImuErrorModel(load_spec("3dm-gx1"), _core.ImuParameters.ideal(), switches, seed + 10)
    measured = model.measure(exact["dtheta"], exact["dvel"], exact["dt"], np.full(n, 25.0))
    truth = synthesizer.truth(0, n + 1)
    times = np.arange(1, int(duration_s * fps)) / fps + 0.0037
    if outage is not None:
        times = times[(times < outage[0]) | (times >= outage[1])]
    rng = np.random.default_rng(seed)
    tip_positions = trajectory.tip_states(times)["position"]
    options = _core.EskfOptions.from_imu_model(model, ranges=False)
    return Run(
        synthesizer=synthesizer,
        exact=exact,
        measured=measured,
        truth=truth,
        fix_t_ns=np.round(times * 1e9).astype(np.int64),
        fix_position=tip_positions + rng.normal(0.0, FIX_SIGMA_M, tip_positions.shape),
        fix_covariance=np.tile(np.eye(3) * FIX_SIGMA_M**2, (len(times), 1, 1)),
        options=options,
    )


def run_filter(run: Run, **kwargs: Any) -> dict[str, Any]:
    truth = run.truth
    return _core.eskf_run(
        run.options,
        run.measured["dtheta"],
        run.measured["dvel"],
        run.exact["dt"],
        run.exact["t_ns"],
        initial_tip_position=truth["tip_position"][0],
        initial_tip_velocity=truth["tip_velocity"][0],
        initial_q=truth["tip_q_nb"][0],
        initial_omega_b=truth["tip_omega_b"][0],
        position_sigma_m=0.3e-3,
        velocity_sigma_m_s=1e-3,
        attitude_sigma_rad=2e-3,
        **{"tip_t_ns": run.fix_t_ns, "tip_position": run.fix_position, "tip_covariance": run.fix_covariance, **kwargs},
    )


def tip_errors(run: Run, positions: np.ndarray) -> np.ndarray:
    return np.linalg.norm(positions - run.truth["tip_position"], axis=1)


def test_estimates_follow_the_truth_within_their_covariance() -> None:
    run = make_run()
    out = run_filter(run)
    n = len(run.exact["dt"]) + 1
    assert out["tip_position"].shape == (n, 3) and out["tip_covariance"].shape == (n, 3, 3)
    assert np.all(out["tip_outcome"] == 0)
    # Mean NIS of the fixes inside the two-sided 99 % band of χ²₃ averaged over the fixes.
    nis = out["tip_nis"]
    count = len(nis)
    low = _core.chi_square_quantile(0.005, 3 * count) / count
    high = _core.chi_square_quantile(0.995, 3 * count) / count
    assert low < nis.mean() < high
    # Tip error against the filter's own σ after the first second: RMS within a factor 1.5 of √(mean trace P).
    late = slice(100, None)
    rms = np.sqrt(np.mean(tip_errors(run, out["tip_position"])[late] ** 2))
    sigma = np.sqrt(np.mean(np.trace(out["tip_covariance"][late], axis1=1, axis2=2)))
    assert sigma / 1.5 < rms < 1.5 * sigma
    # The alarm of the start (the initial bound) clears one dwell after the first fixes bring the bound down.
    assert not out["alarm"][int((0.5 + _core.IntegrityOptions().clear_dwell_s) * RATE_HZ):].any()


def test_gate_rejects_an_outlier_and_arrival_times_delay_delivery() -> None:
    run = make_run(duration_s=3.0)
    position = run.fix_position.copy()
    position[30] += np.array([0.0, 4e-3, 0.0])
    out = _core.eskf_run(
        run.options, run.measured["dtheta"], run.measured["dvel"], run.exact["dt"], run.exact["t_ns"],
        initial_tip_position=run.truth["tip_position"][0], initial_tip_velocity=run.truth["tip_velocity"][0],
        initial_q=run.truth["tip_q_nb"][0], initial_omega_b=run.truth["tip_omega_b"][0],
        position_sigma_m=0.3e-3, attitude_sigma_rad=2e-3,
        tip_t_ns=run.fix_t_ns, tip_position=position, tip_covariance=run.fix_covariance,
        tip_arrival_t_ns=run.fix_t_ns + 50_000_000,
    )
    assert out["tip_outcome"][30] == 1
    assert np.count_nonzero(out["tip_outcome"] == 0) == len(position) - 1 - np.count_nonzero(out["tip_outcome"] == 2)
    assert out["diagnostics"]["replayed_epochs"] > 100  # every fix arrived 50 ms late and was replayed


def test_alarm_during_an_outage_and_smoother_improves_on_the_filter() -> None:
    run = make_run(duration_s=7.0, outage=(3.0, 4.5))
    out = run_filter(run, smooth=True)
    t = out["t_ns"] * 1e-9
    errors = tip_errors(run, out["tip_position"])
    exceed = errors > 1e-3
    assert exceed.any(), "the outage should let the error grow past 1 mm"
    assert not np.any(exceed & ~out["alarm"]), "no epoch may exceed 1 mm without an alarm"
    assert out["alarm"][(t > 3.3) & (t < 4.5)].all()
    clear_dwell = _core.IntegrityOptions().clear_dwell_s
    assert not out["alarm"][t > 5.0 + clear_dwell].any()  # cleared after re-anchoring and the dwell
    assert out["alarm"][(t > 4.5) & (t < 4.5 + clear_dwell)].all()  # held for the dwell
    smoothed = tip_errors(run, out["smoothed_tip_position"])
    assert np.sqrt(np.mean(smoothed**2)) < np.sqrt(np.mean(errors**2))


def test_pcrb_bounds_the_error_and_the_efficiency_is_near_one() -> None:
    run = make_run(duration_s=6.0, seed=2)
    out = run_filter(run)
    truth = run.truth
    bound = _core.eskf_pcrb(
        run.options, run.exact["dtheta"], run.exact["dvel"], run.exact["dt"], run.exact["t_ns"],
        imu_position=truth["imu_position"], imu_velocity=truth["imu_velocity"],
        imu_acceleration=truth["imu_acceleration"], imu_q=truth["imu_q_nb"], imu_omega_b=truth["imu_omega_b"],
        imu_omega_dot_b=truth["imu_omega_dot_b"], position_sigma_m=0.3e-3, attitude_sigma_rad=2e-3,
        tip_t_ns=run.fix_t_ns, tip_covariance=run.fix_covariance,
    )
    assert bound["tip_bound"].shape == out["tip_covariance"].shape
    # The filter's covariance along its estimate is close to the bound along the truth (same model).
    ratio = np.trace(out["tip_covariance"][100:], axis1=1, axis2=2) / np.trace(bound["tip_bound"][100:], axis1=1, axis2=2)
    assert 0.8 < np.median(ratio) < 1.25
    rms = float(np.sqrt(np.mean(tip_errors(run, out["tip_position"])[100:] ** 2)))
    efficiency = _core.pcrb_efficiency(rms, bound["tip_bound"], 100)
    manual = rms / np.sqrt(np.mean(np.trace(bound["tip_bound"][100:], axis1=1, axis2=2)))
    assert efficiency == pytest.approx(manual)
    assert 0.6 < efficiency < 1.5


def test_input_errors_name_the_argument() -> None:
    run = make_run(duration_s=0.5)
    with pytest.raises(ValueError, match="dvel"):
        _core.eskf_run(run.options, run.measured["dtheta"], run.measured["dvel"][:-1], run.exact["dt"],
                       run.exact["t_ns"], initial_tip_position=np.zeros(3))
    with pytest.raises(ValueError, match="tip_covariance"):
        _core.eskf_run(run.options, run.measured["dtheta"], run.measured["dvel"], run.exact["dt"], run.exact["t_ns"],
                       initial_tip_position=np.zeros(3), tip_t_ns=run.fix_t_ns, tip_position=run.fix_position,
                       tip_covariance=np.zeros((1, 3, 3)))
    options = _core.EskfOptions()
    options.snapshot_stride = 0
    with pytest.raises(ValueError, match="snapshot_stride"):
        _core.eskf_run(options, run.measured["dtheta"], run.measured["dvel"], run.exact["dt"], run.exact["t_ns"],
                       initial_tip_position=np.zeros(3))


def test_the_accuracy_trials_call_keeps_working_and_reports_the_new_state() -> None:
    """The signature the accuracy trial uses (limits only) still works; the steady state and the consistency
    alarm come back per epoch, the re-initializations in the diagnostics."""
    run = make_run(duration_s=3.0)
    out = run_filter(run, tip_limit_m=1e-3, attitude_limit_rad=np.radians(1.0))
    for key in ("alarm", "alarm_steady", "consistency_alarm"):
        assert out[key].shape == (len(run.exact["dt"]) + 1,) and out[key].dtype == bool, key
    assert out["diagnostics"]["reinitializations"] == 0
    assert not out["consistency_alarm"].any()
    blinking = run_filter(run, clear_dwell_s=0.0, steady_raises=0)
    assert np.count_nonzero(np.diff(blinking["alarm"].astype(int)) == 1) >= np.count_nonzero(
        np.diff(out["alarm"].astype(int)) == 1)
    with pytest.raises(ValueError, match="clear_dwell_s"):
        run_filter(run, clear_dwell_s=-1.0)


def test_a_corrupted_calibration_is_alarmed_and_the_filter_reinitializes() -> None:
    """1 % scale error in both triads: without the consistency test the filter is lost; with it (the options
    from the spec, which size the re-initialization) every epoch over 1 mm is alarmed and the error comes back."""
    run = make_run(duration_s=8.0, seed=3)
    switches = _core.ErrorSwitches(deterministic=False, thermal=False, saturation=False, bandwidth=False)
    model = _core.ImuErrorModel(load_spec("3dm-gx1"), _core.ImuParameters.ideal(), switches, 13)
    options = _core.EskfOptions.from_imu_model(model, ranges=True)
    options.lever_arm_b = run.options.lever_arm_b
    measured = {"dtheta": run.measured["dtheta"] * 1.01, "dvel": run.measured["dvel"] * 1.01}
    corrupted = Run(run.synthesizer, run.exact, measured, run.truth, run.fix_t_ns, run.fix_position,
                    run.fix_covariance, options)
    out = run_filter(corrupted)
    errors = tip_errors(corrupted, out["tip_position"])
    t = out["t_ns"] * 1e-9
    assert out["diagnostics"]["reinitializations"] >= 1
    assert not np.any((errors > 1e-3) & ~out["alarm"]), "every epoch over 1 mm under the alarm"
    assert out["consistency_alarm"].any()
    assert np.all(errors[t > 5.0] < 1e-3)
    options.consistency.enabled = False
    lost = run_filter(Run(run.synthesizer, run.exact, measured, run.truth, run.fix_t_ns, run.fix_position,
                          run.fix_covariance, options))
    assert tip_errors(corrupted, lost["tip_position"])[-1] > 10e-3
