"""Figure for docs/fusion-eskf.md: the ESKF through a 2 s vision outage (true tip error, the filter's 3σ bound,
the integrity alarm, the RTS-smoothed error and the posterior Cramér–Rao bound).

    PYTHONPATH=<build>/py .venv/bin/python tools/bench/plot_eskf_outage.py [--out docs/figures/eskf_outage.png]

hand-3d, 10 s at 100 Hz, calibrated 3DM-GX1 noise (white + bias drift; bandwidth filter and saturation off),
tip fixes at 20 fps from the truth with 0.15 mm isotropic noise, no fixes in [4, 6) s. Prints the figures
it plots as JSON.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from tiptrack import _core  # noqa: E402
from tiptrack.imu_specs import load_spec  # noqa: E402

RATE_HZ, FPS, SIGMA_M, DURATION_S, OUTAGE = 100.0, 20.0, 0.15e-3, 10.0, (4.0, 6.0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("docs/figures/eskf_outage.png"))
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()

    trajectory = _core.Trajectory("hand-3d", seed=args.seed, duration_s=DURATION_S + 1.0)
    synthesizer = _core.ImuSynthesizer(trajectory, rate_hz=RATE_HZ)
    n = int(DURATION_S * RATE_HZ)
    exact = synthesizer.increments(1, n)
    switches = _core.ErrorSwitches(deterministic=False, thermal=False, saturation=False, bandwidth=False)
    model = _core.ImuErrorModel(load_spec("3dm-gx1"), _core.ImuParameters.ideal(), switches, args.seed + 10)
    measured = model.measure(exact["dtheta"], exact["dvel"], exact["dt"], np.full(n, 25.0))
    truth = synthesizer.truth(0, n + 1)
    times = np.arange(1, int(DURATION_S * FPS)) / FPS + 0.0037
    times = times[(times < OUTAGE[0]) | (times >= OUTAGE[1])]
    rng = np.random.default_rng(args.seed)
    fixes = trajectory.tip_states(times)["position"] + rng.normal(0.0, SIGMA_M, (len(times), 3))
    t_ns = np.round(times * 1e9).astype(np.int64)
    covariance = np.tile(np.eye(3) * SIGMA_M**2, (len(times), 1, 1))
    options = _core.EskfOptions.from_imu_model(model, ranges=False)
    initial = dict(initial_tip_position=truth["tip_position"][0], initial_tip_velocity=truth["tip_velocity"][0],
                   initial_q=truth["tip_q_nb"][0], initial_omega_b=truth["tip_omega_b"][0],
                   position_sigma_m=0.3e-3, attitude_sigma_rad=2e-3)
    out = _core.eskf_run(options, measured["dtheta"], measured["dvel"], exact["dt"], exact["t_ns"], **initial,
                         tip_t_ns=t_ns, tip_position=fixes, tip_covariance=covariance, smooth=True)
    bound = _core.eskf_pcrb(options, exact["dtheta"], exact["dvel"], exact["dt"], exact["t_ns"],
                            imu_position=truth["imu_position"], imu_velocity=truth["imu_velocity"],
                            imu_acceleration=truth["imu_acceleration"], imu_q=truth["imu_q_nb"],
                            imu_omega_b=truth["imu_omega_b"], imu_omega_dot_b=truth["imu_omega_dot_b"],
                            position_sigma_m=0.3e-3, attitude_sigma_rad=2e-3, tip_t_ns=t_ns, tip_covariance=covariance)

    t = out["t_ns"] * 1e-9
    error = np.linalg.norm(out["tip_position"] - truth["tip_position"], axis=1) * 1e3
    smoothed = np.linalg.norm(out["smoothed_tip_position"] - truth["tip_position"], axis=1) * 1e3
    pcrb = np.sqrt(np.trace(bound["tip_bound"], axis1=1, axis2=2)) * 1e3
    alarm = out["alarm"]
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.semilogy(t, error, label="filter: true tip error")
    ax.semilogy(t, out["tip_bound_m"] * 1e3, label="filter: 3σ bound (worst axis)")
    ax.semilogy(t, smoothed, label="RTS smoother: true tip error", alpha=0.8)
    ax.semilogy(t, pcrb, "k:", label="√trace PCRB")
    ax.axhline(1.0, color="r", lw=0.8)
    ax.fill_between(t, 1e-3, 1e3, where=alarm, color="r", alpha=0.12, label="integrity alarm")
    ax.axvspan(*OUTAGE, color="grey", alpha=0.15, label="no vision")
    ax.set_ylim(1e-3, 1e2)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("mm")
    ax.set_title(f"ESKF, hand-3d, 3DM-GX1, 20 fps fixes (σ 0.15 mm), seed {args.seed}")
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)

    inside = (t >= OUTAGE[0]) & (t < OUTAGE[1])
    alarm_start = float(t[np.argmax(alarm & (t >= OUTAGE[0]))])
    first_exceed = float(t[np.argmax(error > 1.0)]) if (error > 1.0).any() else None
    cleared = float(t[np.argmax(~alarm & (t >= OUTAGE[1]))])
    late = t >= 1.0
    print(json.dumps({
        "tip_rms_mm_outside_outage": round(float(np.sqrt(np.mean(error[late & ~inside] ** 2))), 4),
        "smoothed_tip_rms_mm_outside_outage": round(float(np.sqrt(np.mean(smoothed[late & ~inside] ** 2))), 4),
        "max_error_in_outage_mm": round(float(error[inside].max()), 3),
        "max_smoothed_error_in_outage_mm": round(float(smoothed[inside].max()), 3),
        "alarm_raised_s": alarm_start, "true_error_first_above_1mm_s": first_exceed, "alarm_cleared_s": cleared,
        "missed_samples": int(np.count_nonzero((error > 1.0) & ~alarm)),
        "pcrb_efficiency": round(_core.pcrb_efficiency(float(np.sqrt(np.mean((error[late] * 1e-3) ** 2))),
                                                       bound["tip_bound"], 100), 3),
        "figure": str(args.out),
    }))


if __name__ == "__main__":
    main()
