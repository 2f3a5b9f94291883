"""Monte-Carlo of triangulation on a rig with one bad camera.

Each frame: a point uniform in a cube around the workspace centre, seen by every camera, pixel noise
N(0, sigma_px²) per axis; in a fraction of the frames one camera's pixel is moved by `outlier_px` in a uniform
random direction. Returns the 3-D errors (m) of the thesis pair average and of the robust N-view method, for the
clean and the corrupted runs (the same points and noise, so the comparison is paired)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tiptrack import _core


@dataclass(frozen=True)
class MonteCarloResult:
    errors_m: dict[str, np.ndarray]  # keys: "<method>/<clean|corrupted>"
    bad_rejected: float  # fraction of corrupted frames where the robust method dropped the bad camera

    def p95_mm(self) -> dict[str, float]:
        return {k: float(np.percentile(v, 95) * 1e3) for k, v in self.errors_m.items()}

    def rms_mm(self) -> dict[str, float]:
        return {k: float(np.sqrt(np.mean(v**2)) * 1e3) for k, v in self.errors_m.items()}


def run(
    rig: _core.CameraRig,
    centre: np.ndarray,
    frames: int,
    seed: int,
    sigma_px: float = 0.5,
    outlier_px: float = 15.0,
    outlier_fraction: float = 0.10,
    bad_camera: int = 1,
    half_size_m: float = 0.1,
) -> MonteCarloResult:
    rng = np.random.default_rng(seed)
    points: list[np.ndarray] = []
    pixels: list[np.ndarray] = []
    while len(points) < frames:
        p = np.asarray(centre) + rng.uniform(-half_size_m, half_size_m, 3)
        uv = rig.project(p[None, :])[:, 0, :]
        if np.isfinite(uv).all():
            points.append(p)
            pixels.append(uv)
    truth = np.array(points)
    clean = np.array(pixels) + rng.normal(0.0, sigma_px, (frames, len(rig), 2))
    corrupted = clean.copy()
    bad = rng.random(frames) < outlier_fraction
    angle = rng.uniform(0.0, 2 * np.pi, frames)
    corrupted[bad, bad_camera, 0] += outlier_px * np.cos(angle[bad])
    corrupted[bad, bad_camera, 1] += outlier_px * np.sin(angle[bad])
    errors: dict[str, np.ndarray] = {}
    rejected = float("nan")
    for method in ("thesis", "robust"):
        for label, px in (("clean", clean), ("corrupted", corrupted)):
            estimate, ok, inlier = _core.triangulate_batch(rig, px, method, sigma_px, 3.0)
            error = np.linalg.norm(estimate - truth, axis=1)
            error[~ok] = np.inf
            errors[f"{method}/{label}"] = error
            if method == "robust" and label == "corrupted" and bad.any():
                rejected = float(np.mean(~inlier[bad, bad_camera]))
    return MonteCarloResult(errors_m=errors, bad_rejected=rejected)
