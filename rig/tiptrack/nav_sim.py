"""SDINS alone on synthesized data: how fast the tool-tip error grows with a perfect IMU, with a calibrated
3DM-GX1 and with an uncalibrated one (what ``tiptrack nav-sim`` runs).

Each case runs the same trajectory and the same strapdown navigator (core/nav, default options: six-sample
coning/sculling, exact interval form of eq. 2.23 for the tip), started from the exact state at t = 0 with the
increments before t = 0 supplied as history, so that the tip error measures the mechanization and the sensor,
not an alignment:

- ``ideal``: the exact increments (no sensor errors): the mechanization's own error;
- ``calibrated``: the unit's measurements with its deterministic errors removed by the model's inverse (what a
  perfect calibration leaves: white noise, bias instability, rate random walk, quantization, bandwidth, jitter);
- ``uncalibrated``: the raw measurements of the unit (every error term of the spec).

Tip error = |p_tip − p_tip,true| at each sample; the report gives its RMS and maximum over [0, t] and its value
at t for the check-points t = 1, 10 and 60 s (those within the run), and the attitude error.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from tiptrack.errors import InputError
from tiptrack.synthesis import DEFAULT_LEVER_ARM_M, SubSeeds, build_trajectory, measured_increments

CHECKPOINTS_S = (1.0, 10.0, 60.0)
CASES = ("ideal", "calibrated", "uncalibrated")


@dataclass(frozen=True)
class NavSimSettings:
    trajectory: str = "hand-3d"
    duration_s: float = 60.0
    rate_hz: float = 100.0
    seed: int = 1
    spec: str = "3dm-gx1"
    lever_arm_m: tuple[float, float, float] = DEFAULT_LEVER_ARM_M
    case_temperature_c: float = 25.0
    samples: int = 6  # increments in the coning/sculling terms (2 = the thesis' two-sample form)
    trajectory_options: tuple[tuple[str, Any], ...] = ()
    cases: tuple[str, ...] = CASES

    def validate(self) -> None:
        if not self.rate_hz > 0:
            raise InputError("must be positive", where="--rate", value=self.rate_hz)
        if round(self.duration_s * self.rate_hz) < 2:
            raise InputError("shorter than two samples at this rate", where="--duration", value=self.duration_s)
        if not 2 <= self.samples <= 6:
            raise InputError("must be between 2 (thesis two-sample form) and 6", where="--samples",
                             value=self.samples)
        unknown = [c for c in self.cases if c not in CASES]
        if unknown or not self.cases:
            raise InputError(f"cases must be among {', '.join(CASES)}", where="--case", value=",".join(self.cases))


@dataclass(frozen=True)
class Checkpoint:
    t_s: float
    tip_error_rms_m: float  # over [0, t]
    tip_error_max_m: float  # over [0, t]
    tip_error_m: float  # at t
    attitude_error_deg: float  # at t


@dataclass
class CaseResult:
    name: str
    description: str
    checkpoints: list[Checkpoint]
    t_s: np.ndarray = field(repr=False)
    tip_error_m: np.ndarray = field(repr=False)
    attitude_error_deg: np.ndarray = field(repr=False)

    def summary(self) -> dict[str, Any]:
        return {"name": self.name, "description": self.description,
                "checkpoints": [asdict(c) for c in self.checkpoints]}


_DESCRIPTIONS = {
    "ideal": "exact increments, no sensor errors (the mechanization's own error)",
    "calibrated": "unit's measurements with its deterministic errors removed (noise, bias instability, RRW, "
    "quantization, bandwidth, jitter remain)",
    "uncalibrated": "raw measurements of the unit, every error term of the spec",
}


def _attitude_error_deg(q: np.ndarray, q_true: np.ndarray) -> np.ndarray:
    """Angle of q_true⁻¹ ⊗ q for [w, x, y, z] rows, as 2·atan2(|v|, |w|) (no arccos round-off near zero)."""
    w0, v0 = q_true[:, :1], -q_true[:, 1:]
    w1, v1 = q[:, :1], q[:, 1:]
    w = w0 * w1 - np.sum(v0 * v1, axis=1, keepdims=True)
    v = w0 * v1 + w1 * v0 + np.cross(v0, v1)
    return np.degrees(2.0 * np.arctan2(np.linalg.norm(v, axis=1), np.abs(w[:, 0])))


def _checkpoints(t: np.ndarray, tip_error: np.ndarray, attitude_error: np.ndarray, duration_s: float
                 ) -> list[Checkpoint]:
    times = [c for c in CHECKPOINTS_S if c <= duration_s + 1e-9]
    if not times or abs(times[-1] - duration_s) > 1e-9:
        times.append(duration_s)
    out = []
    for checkpoint in times:
        last = int(np.searchsorted(t, checkpoint - 1e-9)) + 1
        last = min(max(last, 1), t.shape[0])
        window = tip_error[:last]
        out.append(Checkpoint(t_s=round(float(t[last - 1]), 6), tip_error_rms_m=float(np.sqrt(np.mean(window**2))),
                              tip_error_max_m=float(np.max(window)), tip_error_m=float(tip_error[last - 1]),
                              attitude_error_deg=float(attitude_error[last - 1])))
    return out


def run_nav_sim(settings: NavSimSettings) -> list[CaseResult]:
    """Run every requested case; deterministic for a seed."""
    from tiptrack import _core as core
    from tiptrack.imu_specs import load_spec

    settings.validate()
    seeds = SubSeeds.from_seed(settings.seed)
    spec = load_spec(settings.spec)
    trajectory = build_trajectory(core, settings.trajectory, duration_s=settings.duration_s,
                                  lever_arm_m=settings.lever_arm_m, options=settings.trajectory_options,
                                  seed=seeds.trajectory)
    lever_arm = np.array(settings.lever_arm_m)
    history = settings.samples - 1
    total = int(round(settings.duration_s * settings.rate_hz))
    results = []
    for case in settings.cases:
        errors = case != "ideal"
        model = None
        if errors:
            parameters = core.draw_imu_parameters(spec, seeds.parameters)
            model = core.ImuErrorModel(spec, parameters, core.ErrorSwitches.all_on(), seeds.noise)
        synthesizer = core.ImuSynthesizer(
            trajectory, rate_hz=settings.rate_hz, tip_offset_b=lever_arm,
            jitter_sigma_s=float(model.sample_jitter_sigma) if model is not None else 0.0, seed=seeds.jitter)
        # Samples 1-history … total: the first `history` (k ≤ 0) only prime the multi-sample terms.
        exact = synthesizer.increments(1 - history, total + history)
        dtheta, dvel, dt = exact["dtheta"], exact["dvel"], exact["dt"]
        if model is not None:
            dtheta, dvel = measured_increments(model, exact, settings.case_temperature_c,
                                               calibrated=case == "calibrated")
        t0_ns = int(exact["t_ns"][history - 1]) if history else 0
        start = synthesizer.imu_states(np.array([t0_ns * 1e-9]))
        options = core.StrapdownOptions()
        options.samples = settings.samples
        navigator = core.Strapdown(start["position"][0], start["velocity"][0], start["q_nb"][0], options,
                                   lever_arm_b=lever_arm, omega_b=start["omega_b"][0], t_ns=t0_ns)
        if history:
            navigator.prime(dtheta[:history], dvel[:history], dt[:history])
        out = navigator.run(dtheta[history:], dvel[history:], dt[history:], exact["t_ns"][history:])
        t = out["t_ns"] * 1e-9
        truth = synthesizer.tip_states(t)
        tip_error = np.linalg.norm(out["tip_position"] - truth["position"], axis=1)
        attitude_error = _attitude_error_deg(out["q"], truth["q_nb"])
        results.append(CaseResult(name=case, description=_DESCRIPTIONS[case],
                                  checkpoints=_checkpoints(t, tip_error, attitude_error, total / settings.rate_hz),
                                  t_s=t, tip_error_m=tip_error, attitude_error_deg=attitude_error))
    return results


def to_json_dict(settings: NavSimSettings, results: list[CaseResult]) -> dict[str, Any]:
    return {
        "command": "nav-sim",
        "settings": {**asdict(settings), "trajectory_options": dict(settings.trajectory_options)},
        "tip_error_definition": "|p_tip - p_tip,true| (m); rms and max over [0, t], value at t",
        "cases": {r.name: r.summary() for r in results},
    }


def plot(results: list[CaseResult], path: Any, title: str) -> None:
    """Tip error (log scale) against time per case, with the check-points marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_tip, ax_att) = plt.subplots(1, 2, figsize=(12.5, 4.6))
    for result in results:
        floor = 1e-9
        (line,) = ax_tip.semilogy(result.t_s, np.maximum(result.tip_error_m * 1e3, floor * 1e3), lw=1.0,
                                  label=result.name)
        ax_att.semilogy(result.t_s, np.maximum(result.attitude_error_deg, 1e-9), lw=1.0, color=line.get_color(),
                        label=result.name)
        for c in result.checkpoints:
            ax_tip.plot([c.t_s], [max(c.tip_error_m * 1e3, floor * 1e3)], "o", ms=4, color=line.get_color())
    ax_tip.axhline(1.0, color="k", ls=":", lw=0.8, label="1 mm")
    ax_tip.set_xlabel("time [s]")
    ax_tip.set_ylabel("tip position error [mm]")
    ax_tip.set_title("tool-tip error, SDINS alone")
    ax_att.set_xlabel("time [s]")
    ax_att.set_ylabel("attitude error [deg]")
    ax_att.set_title("attitude error")
    for ax in (ax_tip, ax_att):
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
