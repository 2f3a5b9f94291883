"""Static accuracy, after the practice of ASTM F2554 for optical tracking systems: the tool held still by the
stage at the points of a grid in the workspace, at several wrist orientations each, every pose visited more than
once; at each pose the tracker's tip (the cameras' fixes averaged over ``frames`` frame sets: at rest the fused
solution is the cameras') against the reference (the stage's encoders through the registration: reference_model).

Reported as the practice reports them, in mm: the mean error vector (the bias) and its length, the RMS of the
error's length, its 95th percentile and its maximum over every visit; the repeatability (the RMS over the poses
of the scatter of a pose's visits about their mean); and the spread over the orientations at one point (the
grid's centre: the largest distance between its orientations' mean tips). Each figure with the reference's
expanded uncertainty (reference_budget over the poses, no time alignment: the tool is still). The RMS is judged
only if the limits file gives ``static.rms`` a limit (the shipped file does not: this tool has no static product
limit), by the decision rule with that uncertainty.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from tiptrack.errors import TipTrackError
from tiptrack.limits import PhaseLimits, default_phase_limits
from tiptrack.procedures.accuracy_trial import park
from tiptrack.procedures.raw_sink import sink_writer
from tiptrack.procedures.reference_budget import ReferenceBudget, reference_budget
from tiptrack.procedures.reference_model import Registration, reference_pose
from tiptrack.station.protocol import Station


@dataclass(frozen=True)
class StaticAccuracyConfig:
    grid_m: tuple[tuple[float, float, float], ...] = tuple(
        (x, y, z) for x in (0.09, 0.15, 0.21) for y in (0.09, 0.15, 0.21) for z in (0.10, 0.20))
    centre_m: tuple[float, float, float] = (0.15, 0.15, 0.15)
    orientations_deg: tuple[tuple[float, float], ...] = ((15.0, 0.0), (30.0, -15.0), (0.0, 15.0))
    repeats: int = 2
    frames: int = 20
    camera_fps: float = 20.0
    settle_s: float = 0.3
    registration: Registration | None = None
    limits: PhaseLimits = field(default_factory=lambda: default_phase_limits("static_accuracy"))

    @staticmethod
    def from_calibration(calibration: dict[str, Any], limits: PhaseLimits | None = None) -> StaticAccuracyConfig:
        reference = calibration.get("reference")
        config = StaticAccuracyConfig(registration=Registration.from_dict(reference) if reference else None)
        return config if limits is None else replace(config, limits=limits)

    def poses(self) -> list[tuple[int, dict[str, float]]]:
        """(pose key, set-points) for every visit: the grid and the centre, each at every orientation, the whole
        pattern ``repeats`` times (a pose's key is the same on every visit)."""
        points = list(self.grid_m) + [self.centre_m]
        out = []
        for _ in range(self.repeats):
            key = 0
            for x, y, z in points:
                for roll, pitch in self.orientations_deg:
                    out.append((key, {"x": x, "y": y, "z": z, "roll": math.radians(roll),
                                      "pitch": math.radians(pitch)}))
                    key += 1
        return out


@dataclass
class StaticAccuracyResult:
    config: StaticAccuracyConfig
    keys: np.ndarray  # (v,) the pose of each visit
    errors_n: np.ndarray  # (v, 3) tracker - reference, nav, m
    budget: ReferenceBudget
    centre_keys: tuple[int, ...] = ()
    wall_s: float = 0.0
    reference_n: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    t_s: np.ndarray = field(default_factory=lambda: np.zeros(0))  # each visit's mean frame time (station clock)

    @property
    def lengths(self) -> np.ndarray:
        return np.linalg.norm(self.errors_n, axis=1)

    def figures(self) -> dict[str, float]:
        e, lengths = self.errors_n, self.lengths
        bias = e.mean(axis=0)
        scatter = []
        for key in np.unique(self.keys):
            visits = e[self.keys == key]
            if visits.shape[0] > 1:
                scatter.append(np.sum((visits - visits.mean(axis=0)) ** 2, axis=1).sum() / (visits.shape[0] - 1))
        means = [e[self.keys == key].mean(axis=0) for key in self.centre_keys]
        spread = max((float(np.linalg.norm(a - b)) for a in means for b in means), default=float("nan"))
        return {"bias": float(np.linalg.norm(bias)), "bias_x": float(bias[0]), "bias_y": float(bias[1]),
                "bias_z": float(bias[2]), "rms": float(np.sqrt(np.mean(lengths**2))),
                "p95": float(np.percentile(lengths, 95)), "max": float(lengths.max()),
                "repeatability": float(np.sqrt(np.mean(scatter))) if scatter else float("nan"),
                "orientation_spread": spread}

    def to_record(self) -> list[dict[str, Any]]:
        u = self.budget.expanded_tip_m * 1e3
        rms = self.config.limits["static.rms"]
        out = []
        for name, value in self.figures().items():
            if name == "rms":
                out.append(self.config.limits.measure("static.rms", value * 1e3, "mm",
                                                      uncertainty=u if rms.judged else None))
            else:
                out.append(dict(name=f"static.{name}", value=value * 1e3, unit="mm", low=None, high=None,
                                marginal=None))
        out.append(dict(name="static.reference_uncertainty", value=u, unit="mm", low=None, high=None, marginal=None))
        out.append(dict(name="static.visits", value=int(self.keys.size), unit="", low=None, high=None, marginal=None))
        out.append(dict(name="static.wall_time", value=self.wall_s, unit="s", low=None, high=None, marginal=None))
        out += self.budget.to_record("static")
        return out

    def to_report(self) -> dict[str, Any]:
        return {"static_accuracy": {"errors_mm": (self.errors_n * 1e3).tolist(), "keys": self.keys.tolist(),
                                    "figures_mm": {k: v * 1e3 for k, v in self.figures().items()},
                                    "budget": self.budget.to_report()}}


def run_static_accuracy(station: Station, config: StaticAccuracyConfig, progress: Any,
                        raw_sink: Any = lambda name, arrays: None) -> StaticAccuracyResult:
    from tiptrack.procedures.vision_fixes import MarkerTracker, frame_set_time_ns

    if station.stage is None or station.cameras is None:
        raise TipTrackError(f"the static accuracy test needs the station's stage and cameras ({station.name!r})")
    if config.registration is None:
        raise TipTrackError("the static accuracy test is scored against the stage's encoders through the "
                            "registration: run the registration phase first")
    wall0 = time.monotonic()
    write = sink_writer(raw_sink)
    stage, cameras, clock = station.stage, station.cameras, station.clock
    visits = config.poses()
    park(stage, visits[0][1])
    station.fixture.move_tool("stage")
    rig = station.camera_rig()
    kinematics = station.stage_kinematics()
    keys, errors, references, times, encoder = [], [], [], [], {a: [] for a in stage.axes}
    cameras.start(fps=config.camera_fps)
    try:
        for k, (key, target) in enumerate(visits):
            progress(k / len(visits), f"visit {k + 1} of {len(visits)}")
            park(stage, target)
            clock.sleep(config.settle_s)
            positions = {a: stage.position(a) for a in stage.axes}
            settled_ns = int(round(clock.now_s() * 1e9))
            tracker = MarkerTracker(rig, frame_rate_hz=config.camera_fps)
            taken = 0
            while taken < config.frames:
                frame_set = cameras.read_frame_set()
                t_ns = frame_set_time_ns(frame_set)
                if t_ns >= settled_ns:
                    tracker.add(t_ns, np.asarray(frame_set.images))
                    taken += 1
            fixes = tracker.fixes()
            if fixes.tip_ok.sum() < config.frames // 2:
                raise TipTrackError(f"static accuracy visit {k + 1}: the tip was fixed in {int(fixes.tip_ok.sum())} "
                                    f"of {config.frames} frame sets")
            tip = fixes.tip_n[fixes.tip_ok].mean(axis=0)
            ref = reference_pose(kinematics, {a: np.array([v]) for a, v in positions.items()},
                                 config.registration).tip_n[0]
            keys.append(key)
            times.append(float(np.mean(fixes.t_ns[fixes.tip_ok])) * 1e-9)
            errors.append(tip - ref)
            references.append(ref)
            for a, v in positions.items():
                encoder[a].append(v)
            write("static/visits", key=np.array([key]), tracker_n=tip[None], reference_n=ref[None])
    finally:
        cameras.stop()
    positions = {a: np.asarray(v) for a, v in encoder.items()}
    budget = reference_budget(kinematics, positions, config.registration, station.stage_encoder_steps(), 0.0,
                              np.zeros((1, 3)), np.zeros((1, 3)))
    per_point = len(config.orientations_deg)
    centre = len(config.grid_m)  # the centre is the last point of the pattern
    centre_keys = tuple(range(centre * per_point, (centre + 1) * per_point))
    progress(1.0, "static accuracy done")
    return StaticAccuracyResult(config, np.asarray(keys), np.asarray(errors), budget, centre_keys,
                                time.monotonic() - wall0, np.asarray(references), np.asarray(times))
