"""ESKF throughput: TipTrack's C++ filter against the same error-state model written with FilterPy, from one run.

    .venv/bin/python tools/bench/bench_eskf_filterpy.py [--duration 20] [--filterpy-samples 3000]

Needs ``filterpy`` (``.venv/bin/pip install filterpy``) and the built bindings (``PYTHONPATH=<build>/py``).
Both filters get the same data: hand-3d at 100 Hz with the calibrated 3DM-GX1 noise (white + bias drift), tip
fixes at 20 Hz from the truth with 0.15 mm noise. The FilterPy filter is the 15-state model of
core/include/tiptrack/fusion/eskf_model.hpp: dense Φ and Q per step (``KalmanFilter.predict``, P ← ΦPΦᵀ + Q),
Joseph-form ``KalmanFilter.update`` for the fixes (FilterPy's update is the Joseph form), the error injected
into a numpy strapdown nominal (first-order attitude and velocity update, trapezoidal position: cheaper than
the C++ six-sample mechanization, which favours FilterPy). The C++ figure is ``_core.eskf_run`` over the
whole run (per-epoch output arrays included); rates are IMU samples per second of wall time, best of 3.
Prints a JSON object with both rates, their ratio and both tip RMS errors (as a check that the two filters
are the same model).
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import numpy as np
from filterpy.kalman import KalmanFilter

from tiptrack import _core
from tiptrack.imu_specs import load_spec

RATE_HZ = 100.0
GRAVITY = np.array([0.0, 0.0, 9.80665])
FIX_SIGMA_M = 0.15e-3


def skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def rotation(phi: np.ndarray) -> np.ndarray:
    angle = float(np.linalg.norm(phi))
    if angle < 1e-12:
        return np.eye(3) + skew(phi)
    k = skew(phi / angle)
    return np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * (k @ k)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def make_data(duration_s: float) -> dict[str, Any]:
    trajectory = _core.Trajectory("hand-3d", seed=1, duration_s=duration_s + 1.0)
    synthesizer = _core.ImuSynthesizer(trajectory, rate_hz=RATE_HZ)
    n = int(round(duration_s * RATE_HZ))
    exact = synthesizer.increments(1, n)
    switches = _core.ErrorSwitches(deterministic=False, thermal=False, saturation=False, bandwidth=False)
    model = _core.ImuErrorModel(load_spec("3dm-gx1"), _core.ImuParameters.ideal(), switches, 7)
    measured = model.measure(exact["dtheta"], exact["dvel"], exact["dt"], np.full(n, 25.0))
    truth = synthesizer.truth(0, n + 1)
    rng = np.random.default_rng(3)
    fix_epochs = np.arange(5, n + 1, 5)
    fixes = truth["tip_position"][fix_epochs] + rng.normal(0.0, FIX_SIGMA_M, (len(fix_epochs), 3))
    return {"exact": exact, "measured": measured, "truth": truth, "fix_epochs": fix_epochs, "fixes": fixes,
            "options": _core.EskfOptions.from_imu_model(model, ranges=False), "densities": model.noise_densities()}


def run_cpp(data: dict[str, Any]) -> tuple[float, float]:
    exact, measured, truth = data["exact"], data["measured"], data["truth"]
    t_fix = exact["t_ns"][data["fix_epochs"] - 1]
    covariance = np.tile(np.eye(3) * FIX_SIGMA_M**2, (len(t_fix), 1, 1))
    best, out = 0.0, None
    for _ in range(3):
        start = time.perf_counter()
        out = _core.eskf_run(data["options"], measured["dtheta"], measured["dvel"], exact["dt"], exact["t_ns"],
                             initial_tip_position=truth["tip_position"][0], initial_tip_velocity=truth["tip_velocity"][0],
                             initial_q=truth["tip_q_nb"][0], initial_omega_b=truth["tip_omega_b"][0],
                             tip_t_ns=t_fix, tip_position=data["fixes"], tip_covariance=covariance)
        best = max(best, len(exact["dt"]) / (time.perf_counter() - start))
    errors = np.linalg.norm(out["tip_position"] - truth["tip_position"], axis=1)
    return best, float(np.sqrt(np.mean(errors[100:] ** 2)))


def run_filterpy(data: dict[str, Any], samples: int) -> tuple[float, float]:
    exact, measured, truth = data["exact"], data["measured"], data["truth"]
    options, lever = data["options"], np.array([0.0, 0.0, 0.15])
    noise = options.noise
    fix_at = {int(k): data["fixes"][i] for i, k in enumerate(data["fix_epochs"])}
    best, rms = 0.0, 0.0
    for _ in range(3):
        kf = KalmanFilter(dim_x=15, dim_z=3)
        c = quat_to_matrix(truth["imu_q_nb"][0])
        p, v = truth["imu_position"][0].copy(), truth["imu_velocity"][0].copy()
        bg, ba = np.zeros(3), np.zeros(3)
        p0 = np.zeros((15, 15))
        p0[0:3, 0:3] = np.eye(3) * 0.5e-3**2
        p0[3:6, 3:6] = np.eye(3) * 1e-3**2
        p0[6:9, 6:9] = np.eye(3) * 0.01**2
        p0[9:12, 9:12] = np.eye(3) * options.initial.gyro_bias_sigma**2
        p0[12:15, 12:15] = np.eye(3) * options.initial.accel_bias_sigma**2
        kf.P = p0
        kf.R = np.eye(3) * FIX_SIGMA_M**2
        sum_sq, count = 0.0, 0
        start = time.perf_counter()
        for k in range(1, samples + 1):
            h = exact["dt"][k - 1]
            dtheta = measured["dtheta"][k - 1] - bg * h
            dvel = measured["dvel"][k - 1] - ba * h
            c_next = c @ rotation(dtheta)
            c_mean = 0.5 * (c + c_next)
            dv_n = c_mean @ dvel
            v_next = v + dv_n + GRAVITY * h
            p = p + 0.5 * (v + v_next) * h
            v, c = v_next, c_next
            phi = np.eye(15)
            phi[0:3, 3:6] = np.eye(3) * h
            phi[3:6, 6:9] = -skew(dv_n)
            phi[0:3, 6:9] = 0.5 * h * phi[3:6, 6:9]
            phi[3:6, 12:15] = -c_mean * h
            phi[0:3, 12:15] = 0.5 * h * phi[3:6, 12:15]
            phi[6:9, 9:12] = -c_mean * h
            q = np.zeros((15, 15))
            qa, qg = noise.accel_white**2, noise.gyro_white**2
            q[0:3, 0:3] = np.eye(3) * qa * h**3 / 3
            q[0:3, 3:6] = q[3:6, 0:3] = np.eye(3) * qa * h**2 / 2
            q[3:6, 3:6] = np.eye(3) * qa * h
            q[6:9, 6:9] = np.eye(3) * qg * h
            q[9:12, 9:12] = np.eye(3) * noise.gyro_bias_drift**2 * h
            q[12:15, 12:15] = np.eye(3) * noise.accel_bias_drift**2 * h
            kf.x = np.zeros((15, 1))
            kf.predict(F=phi, Q=q)
            if k in fix_at:
                lever_n = c @ lever
                hm = np.zeros((3, 15))
                hm[:, 0:3] = np.eye(3)
                hm[:, 6:9] = -skew(lever_n)
                residual = fix_at[k] - (p + lever_n)
                kf.x = np.zeros((15, 1))
                kf.update(residual.reshape(3, 1), H=hm)
                dx = kf.x.ravel()
                p, v = p + dx[0:3], v + dx[3:6]
                c = rotation(dx[6:9]) @ c
                bg, ba = bg + dx[9:12], ba + dx[12:15]
            if k > 100:
                sum_sq += float(np.sum((p + c @ lever - truth["tip_position"][k]) ** 2))
                count += 1
        best = max(best, samples / (time.perf_counter() - start))
        rms = float(np.sqrt(sum_sq / max(count, 1)))
    return best, rms


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=20.0, help="run length, s")
    parser.add_argument("--filterpy-samples", type=int, default=3000, help="IMU samples run through FilterPy")
    args = parser.parse_args()
    data = make_data(args.duration)
    samples = min(args.filterpy_samples, len(data["exact"]["dt"]))
    cpp_rate, cpp_rms = run_cpp(data)
    filterpy_rate, filterpy_rms = run_filterpy(data, samples)
    print(json.dumps({
        "cpp_samples_per_s": round(cpp_rate),
        "filterpy_samples_per_s": round(filterpy_rate),
        "ratio": round(cpp_rate / filterpy_rate, 1),
        "cpp_tip_rms_mm": round(cpp_rms * 1e3, 4),
        "filterpy_tip_rms_mm_first_samples": round(filterpy_rms * 1e3, 4),
        "filterpy_samples": samples,
        "fixes_per_s": 20,
    }))


if __name__ == "__main__":
    main()
