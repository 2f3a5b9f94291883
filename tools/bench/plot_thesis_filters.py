"""Tracks of the thesis' filters against truth and vision (the counterpart of thesis Figs. 75-76), through the
bindings: planar path, 3dm-gx1 calibrated unit, tip fixes = truth + N(0, (0.3 mm)² I) at 16 and 5 fps.

    PYTHONPATH=build/<dir>/py .venv/bin/python tools/bench/plot_thesis_filters.py docs/figures/fusion-thesis-tracks.png
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from tiptrack import _core as core
from tiptrack.imu_specs import load_spec
from tiptrack.synthesis import measured_increments

SIGMA_M = 0.3e-3
LEVER_ARM = np.array([0.0, 0.0, 0.15])
WINDOW_S = (6.0, 7.5)


def simulate(fps: float, seed: int = 1, duration_s: float = 10.0) -> dict:
    spec = load_spec("3dm-gx1")
    path = core.Trajectory("planar-path", seed=seed, duration_s=duration_s)
    synthesizer = core.ImuSynthesizer(path, rate_hz=100.0, tip_offset_b=LEVER_ARM)
    n = int(round(duration_s * 100.0))
    exact = synthesizer.increments(1, n)
    model = core.ImuErrorModel(spec, core.draw_imu_parameters(spec, seed), core.ErrorSwitches.all_on(), seed + 1)
    dtheta, dvel = measured_increments(model, exact, 25.0, calibrated=True)
    frames = np.arange(0, int(duration_s * fps) + 1)
    meas_t_ns = np.round(frames / fps * 1e9).astype(np.int64)
    rng = np.random.default_rng(seed)
    fixes = synthesizer.tip_states(meas_t_ns * 1e-9)["position"] + rng.normal(0.0, SIGMA_M, (frames.size, 3))
    start = synthesizer.tip_states(np.array([0.0]))
    initial = {"t_ns": 0, "tip_position": start["position"][0], "tip_velocity": start["velocity"][0],
               "q_nb": start["q_nb"][0], "omega_b": start["omega_b"][0]}
    settings = core.TipFilterSettings()
    settings.lever_arm_b = LEVER_ARM
    settings.set_imu_noise(model)
    t_fine = np.arange(WINDOW_S[0], WINDOW_S[1], 0.001)
    out = {"t_ns": exact["t_ns"], "truth": synthesizer.tip_states(t_fine)["position"], "meas_t_ns": meas_t_ns,
           "fixes": fixes}
    for name in ("continuous", "switch", "modified"):
        out[name] = core.run_tip_filter(name, settings, initial, dtheta, dvel, exact["dt"],
                                        exact["t_ns"], meas_t_ns, fixes, np.eye(3) * SIGMA_M**2)["tip_position"]
    return out


def main(path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 3, figsize=(13.5, 8.2))
    for row, fps in enumerate((16.0, 5.0)):
        run = simulate(fps)
        t = run["t_ns"] * 1e-9
        keep = (t >= WINDOW_S[0]) & (t < WINDOW_S[1])
        tm = run["meas_t_ns"] * 1e-9
        keep_m = (tm >= WINDOW_S[0]) & (tm < WINDOW_S[1])
        for col, name in enumerate(("continuous", "switch", "modified")):
            ax = axes[row, col]
            ax.plot(run["truth"][:, 0] * 1e3, run["truth"][:, 1] * 1e3, "k-", lw=0.8, label="truth")
            ax.plot(run[name][keep, 0] * 1e3, run[name][keep, 1] * 1e3, ".-", ms=2.5, lw=0.6, label=f"{name} (100 Hz)")
            ax.plot(run["fixes"][keep_m, 0] * 1e3, run["fixes"][keep_m, 1] * 1e3, "rs", ms=4, mfc="none",
                    label=f"vision ({fps:g} fps)")
            ax.set_title(f"{name}, {fps:g} fps")
            ax.set_xlabel("x [mm]")
            ax.set_ylabel("y [mm]")
            ax.set_aspect("equal", adjustable="datalim")
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7)
    fig.suptitle(f"Thesis filters on the planar path, t = {WINDOW_S[0]:g}–{WINDOW_S[1]:g} s (3dm-gx1, σ = 0.3 mm)")
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    print(f"wrote {path}")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "docs/figures/fusion-thesis-tracks.png")
