"""The simulated trial (what ``tiptrack sim-trial`` runs): a trajectory, the 3DM-GX1's measurements, every
camera of the rig rendered at the camera rate, detection, robust N-view triangulation, one filter at the IMU
rate, and its figures against the truth. The pipeline is in the C++ core (core/include/tiptrack/fusion/); this
module validates the settings, parses the occlusion windows and writes the JSON and the plot.

JSON keys (scripts rely on them): tip_rms_mm, tip_p95_mm, tip_max_mm, attitude_rms_deg, output_rate_hz,
nees_mean, nis_mean, pcrb_efficiency, alarm_episodes (list of {start_s, end_s, max_true_error_mm}),
alarm_missed_samples, plus the inputs under ``settings`` and what vision delivered under ``vision``.
Figures that do not exist for a filter (the attitude of vision-only, the NEES of sdins-only) are null.
"""

from __future__ import annotations

import math
import re
from dataclasses import asdict, dataclass, field
from typing import Any, Callable, Optional

import numpy as np

from tiptrack.errors import InputError

FILTERS = ("continuous", "switch", "modified", "eskf", "vision-only", "sdins-only")
TRAJECTORIES = ("planar-path", "hand-3d")
RIGS = ("thesis",)
DETECTORS = ("subpixel", "thesis")
CAMERA_COUNT = {"thesis": 4}
METRIC_KEYS = ("tip_rms_mm", "tip_p95_mm", "tip_max_mm", "attitude_rms_deg", "output_rate_hz", "nees_mean",
               "nis_mean", "pcrb_efficiency", "alarm_episodes", "alarm_missed_samples")

_OCCLUSION = re.compile(r"^\s*cam(\d+)\s*:\s*([0-9]*\.?[0-9]+)\s*(?:s\s*)?-\s*([0-9]*\.?[0-9]+)\s*s?\s*$", re.I)


@dataclass(frozen=True)
class Occlusion:
    camera: int  # 1-based, as the user spells it (cam1 … cam4)
    start_s: float
    end_s: float

    def spelled(self) -> str:
        return f"cam{self.camera}:{self.start_s:g}-{self.end_s:g}s"


def parse_occlusion(text: str, camera_count: int, where: str = "--occlude") -> Occlusion:
    """'cam2:10-12s' (or 'cam2:10s-12s', 'cam2:10-12') -> Occlusion(2, 10.0, 12.0); InputError naming the
    option and the value otherwise."""
    match = _OCCLUSION.match(str(text))
    if not match:
        raise InputError("use camN:START-ENDs, e.g. cam2:10-12s", where=where, value=text)
    camera, start, end = int(match.group(1)), float(match.group(2)), float(match.group(3))
    if not 1 <= camera <= camera_count:
        raise InputError(f"camera must be cam1 … cam{camera_count} on this rig", where=where, value=text)
    if not end > start:
        raise InputError("the end must come after the start", where=where, value=text)
    return Occlusion(camera, start, end)


@dataclass(frozen=True)
class SimTrialSettings:
    rig: str = "thesis"
    camera_fps: float = 16.0
    filter: str = "eskf"
    trajectory: str = "hand-3d"
    duration_s: float = 60.0
    seed: int = 1
    occlusions: tuple[Occlusion, ...] = ()
    detector: str = "subpixel"
    camera_latency_s: float = 0.03
    compensate_bandwidth: bool = True
    #: A corrupted IMU calibration: the scale error it leaves in both triads (0.01 = every gain 1 % high).
    calibration_scale_error: float = 0.0

    def validate(self) -> None:
        def choice(value: str, options: tuple[str, ...], where: str) -> None:
            if value not in options:
                raise InputError(f"must be one of {', '.join(options)}", where=where, value=value)

        choice(self.rig, RIGS, "--rig")
        choice(self.filter, FILTERS, "--filter")
        choice(self.trajectory, TRAJECTORIES, "--trajectory")
        choice(self.detector, DETECTORS, "--detector")
        if not (self.camera_fps > 0 and self.camera_fps <= 100):
            raise InputError("must be in (0, 100] frames per second (the IMU rate bounds it)", where="--camera-fps",
                             value=self.camera_fps)
        if not self.duration_s > 0:
            raise InputError("must be positive", where="--duration", value=self.duration_s)
        if self.seed < 0:
            raise InputError("must not be negative", where="--seed", value=self.seed)
        if not 0 <= self.camera_latency_s <= 1:
            raise InputError("must be in [0, 1] s", where="--camera-latency", value=self.camera_latency_s)
        if not -0.5 < self.calibration_scale_error < 0.5:
            raise InputError("must be in (-0.5, 0.5) (a fraction: 0.01 = 1 %)", where="--calibration-scale-error",
                             value=self.calibration_scale_error)
        for occlusion in self.occlusions:
            if occlusion.start_s >= self.duration_s:
                raise InputError(f"starts after the end of the run ({self.duration_s:g} s)", where="--occlude",
                                 value=occlusion.spelled())


@dataclass
class SimTrialResult:
    settings: SimTrialSettings
    metrics: dict[str, Any]
    vision: dict[str, Any]
    series: dict[str, np.ndarray] = field(repr=False)


def run_sim_trial(settings: SimTrialSettings, progress: Optional[Callable[[float], None]] = None) -> SimTrialResult:
    """Render, detect, triangulate and filter; deterministic for a seed."""
    from tiptrack import _core as core

    settings.validate()
    occlusions = [(o.camera - 1, o.start_s, o.end_s) for o in settings.occlusions]
    try:
        inputs = core.sim_trial_inputs(rig=settings.rig, trajectory=settings.trajectory,
                                       duration_s=settings.duration_s, camera_fps=settings.camera_fps,
                                       seed=settings.seed, occlusions=occlusions, detector=settings.detector,
                                       camera_latency_s=settings.camera_latency_s,
                                       compensate_bandwidth=settings.compensate_bandwidth, filter=settings.filter,
                                       progress=progress,
                                       gyro_calibration_scale_error=settings.calibration_scale_error,
                                       accel_calibration_scale_error=settings.calibration_scale_error)
        run = core.run_trial_filter(inputs, settings.filter)
    except ValueError as error:
        raise InputError(str(error), where="sim-trial") from None
    return SimTrialResult(settings=settings, metrics=dict(run["metrics"]), vision=dict(inputs.vision),
                          series=dict(run["series"]))


def _finite_or_none(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def to_json_dict(result: SimTrialResult) -> dict[str, Any]:
    settings = asdict(result.settings)
    settings["occlusions"] = [o.spelled() for o in result.settings.occlusions]
    out: dict[str, Any] = {key: _finite_or_none(result.metrics[key]) for key in METRIC_KEYS}
    out["alarm_episodes"] = [{k: _finite_or_none(v) for k, v in e.items()} for e in result.metrics["alarm_episodes"]]
    out.update({
        "command": "sim-trial",
        "settings": settings,
        "counts": {k: result.metrics[k] for k in ("samples", "alarm_samples", "fixes_accepted", "fixes_rejected",
                                                  "shafts_accepted", "reinitializations")},
        "continuity": {k: _finite_or_none(v) if not isinstance(v, list) else list(v)
                       for k, v in result.metrics["continuity"].items()},
        "vision": {k: _finite_or_none(v) for k, v in result.vision.items()},
        "definitions": {
            "tip_error": "|p_tip - p_tip,true| at every IMU epoch (mm)",
            "attitude_error": "angle of q_true * q_est^-1 (deg); null for vision-only",
            "nees_mean": "tip-position NEES (3 dof) over the epochs with a covariance",
            "nis_mean": "tip-fix NIS (3 dof) of the filter's updates",
            "pcrb_efficiency": "tip RMS / sqrt(mean trace of the tip PCRB of the ESKF model)",
            "alarm_missed_samples": "epochs with true tip error > 1 mm and no integrity alarm",
            "continuity": "false-alarm episodes: raised in normal running (after 2 s, outside occlusions and 1 s "
                          "after them) with the true error <= 1 mm throughout; alarm_share: of normal running",
            "reinitializations": "the ESKF's re-initializations from vision (its consistency test failed)",
        },
    })
    return out


def plot(result: SimTrialResult, path: Any) -> None:
    """Tip error against time with the alarm episodes shaded, and the error histogram."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = result.settings
    t, error_mm = result.series["t_s"], result.series["tip_error_m"] * 1e3
    fig, (ax_t, ax_h) = plt.subplots(1, 2, figsize=(13, 4.6), gridspec_kw={"width_ratios": [2.3, 1]})
    ax_t.semilogy(t, np.maximum(error_mm, 1e-4), lw=0.7, label="true tip error")
    bound = result.series["tip_bound_m"] * 1e3
    if np.isfinite(bound).any():
        ax_t.semilogy(t, np.where(np.isfinite(bound), bound, np.nan), lw=0.7, color="tab:orange", alpha=0.8,
                      label="3σ bound (integrity)")
    for i, episode in enumerate(result.metrics["alarm_episodes"]):
        ax_t.axvspan(episode["start_s"], episode["end_s"], color="tab:red", alpha=0.15,
                     label="alarm" if i == 0 else None)
    for o in s.occlusions:
        ax_t.axvspan(o.start_s, o.end_s, ymin=0.0, ymax=0.04, color="k", alpha=0.5)
    ax_t.axhline(1.0, color="k", ls=":", lw=0.8, label="1 mm")
    ax_t.set_xlabel("time [s]")
    ax_t.set_ylabel("tip error [mm]")
    ax_t.grid(True, which="both", alpha=0.3)
    ax_t.legend(fontsize=8, loc="upper right")
    finite = error_mm[np.isfinite(error_mm)]
    if finite.size:
        ax_h.hist(finite, bins=60, color="tab:blue", alpha=0.8)
        m = result.metrics
        for value, name, style in ((m["tip_rms_mm"], "RMS", "-"), (m["tip_p95_mm"], "p95", "--")):
            ax_h.axvline(value, color="k", ls=style, lw=0.9, label=f"{name} {value:.3g} mm")
        ax_h.legend(fontsize=8)
    ax_h.set_xlabel("tip error [mm]")
    ax_h.set_ylabel("epochs")
    fig.suptitle(f"sim-trial: {s.filter}, {s.trajectory}, {s.camera_fps:g} fps, {s.duration_s:g} s, seed {s.seed}"
                 + (f", occluded {' '.join(o.spelled() for o in s.occlusions)}" if s.occlusions else ""))
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
