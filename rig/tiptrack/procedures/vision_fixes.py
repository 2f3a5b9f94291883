"""From camera frame sets to tip and shaft-marker positions in the navigation frame, with covariances: the
core's detectors (FrameSetTracker: the sub-pixel trackers of the tip and the shaft marker, told apart by flux)
and the core's N-view triangulation (robust, with its covariance from the detector's pixel covariance).

The frames are the station's cameras' (``Station.cameras.read_frame_set``: images and timestamps).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, fields

import numpy as np

@dataclass(frozen=True)
class MarkerFixes:
    """Per frame set: time (ns), tip and shaft marker in nav (F, 3; NaN where not triangulated), their
    covariances (F, 3, 3, m^2) and the number of cameras used."""

    t_ns: np.ndarray
    tip_n: np.ndarray
    tip_covariance: np.ndarray
    shaft_n: np.ndarray
    shaft_covariance: np.ndarray
    tip_cameras: np.ndarray
    shaft_cameras: np.ndarray

    def select(self, keep: np.ndarray) -> MarkerFixes:
        """The frame sets where ``keep`` (a mask or indices) holds."""
        return MarkerFixes(*(getattr(self, f.name)[keep] for f in fields(self)))

    @property
    def tip_ok(self) -> np.ndarray:
        return np.all(np.isfinite(self.tip_n), axis=1)

    @property
    def shaft_ok(self) -> np.ndarray:
        return np.all(np.isfinite(self.shaft_n), axis=1)

    def shaft_directions(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Unit vectors tip -> shaft marker (nav), their covariance (first order, rank 2) and the mask."""
        ok = self.tip_ok & self.shaft_ok
        d = self.shaft_n - self.tip_n
        length = np.linalg.norm(d, axis=1)
        u = d / np.where(ok, length, 1.0)[:, None]
        cov_d = self.tip_covariance + self.shaft_covariance
        proj = np.eye(3)[None] - u[:, :, None] * u[:, None, :]
        cov_u = proj @ cov_d @ proj / np.where(ok, length, 1.0)[:, None, None] ** 2
        return u, cov_u, ok


def frame_set_time_ns(frame_set) -> int:  # noqa: ANN001 - a FrameSet of the station's cameras
    """A frame set's instant: the median of its cameras' timestamps (ns)."""
    return int(np.median(np.asarray(frame_set.t_ns)))


def _sigma_px(covariance: np.ndarray) -> np.ndarray:
    """Per camera the isotropic pixel sigma the triangulation takes (sqrt of the larger eigenvalue)."""
    ev = np.linalg.eigvalsh(np.where(np.isfinite(covariance), covariance, 0.0))
    return np.sqrt(np.maximum(ev[..., -1], 1e-6))


class MarkerTracker:
    """Frame sets in, fixes out, one set at a time (a live acquisition needs no frame kept): the trackers'
    state (their regions of interest) carries from one set to the next."""

    def __init__(self, rig, min_cameras: int = 2, frame_rate_hz: float | None = None) -> None:  # noqa: ANN001
        from tiptrack import _core

        self._core = _core
        self.rig = rig
        self.min_cameras = min_cameras
        # with the rate, a marker's last-seen position counts for blends for 0.15 s, not 3 frames
        # (core/.../vision/detect_frame_set.hpp, FrameSetOptions::for_frame_rate)
        self._tracker = _core.FrameSetTracker(len(rig), 2, frame_rate_hz=frame_rate_hz)
        t_nav = np.asarray(rig.T_nav_world)
        self._r_nw, self._p_nw = t_nav[:3, :3], t_nav[:3, 3]
        self._rows: list[tuple] = []

    def add(self, t_ns: int, images: np.ndarray) -> None:
        result = self._tracker.track(np.ascontiguousarray(images))
        pixel = np.asarray(result["pixel"], dtype=float)  # (N, 2 markers, 2)
        found = np.asarray(result["found"], dtype=bool)
        cov = np.asarray(result["covariance"], dtype=float)
        out: list = [int(t_ns)]
        for marker in range(2):
            px = np.where(found[:, marker, None], pixel[:, marker], np.nan)
            if int(found[:, marker].sum()) < self.min_cameras:
                out += [np.full(3, np.nan), np.full((3, 3), np.nan), 0]
                continue
            r = self._core.triangulate(self.rig, px, "robust", _sigma_px(cov[:, marker]))
            if not r["ok"]:
                out += [np.full(3, np.nan), np.full((3, 3), np.nan), 0]
                continue
            point = self._r_nw @ np.asarray(r["point"]) + self._p_nw
            covariance = self._r_nw @ np.asarray(r["covariance"]) @ self._r_nw.T
            out += [point, covariance, int(r["used"])]
        self._rows.append(tuple(out))

    def fixes(self) -> MarkerFixes:
        if not self._rows:
            empty3 = np.empty((0, 3))
            return MarkerFixes(np.empty(0, np.int64), empty3, np.empty((0, 3, 3)), empty3.copy(),
                               np.empty((0, 3, 3)), np.empty(0, int), np.empty(0, int))
        cols = list(zip(*self._rows))
        return MarkerFixes(np.asarray(cols[0], np.int64), np.stack(cols[1]), np.stack(cols[2]), np.stack(cols[4]),
                           np.stack(cols[5]), np.asarray(cols[3]), np.asarray(cols[6]))


def measure_markers(rig, frames: Iterable[tuple[int, np.ndarray]], min_cameras: int = 2) -> MarkerFixes:  # noqa: ANN001
    """Track the tip and shaft markers through the frame sets and triangulate both in every set."""
    tracker = MarkerTracker(rig, min_cameras)
    for t_ns, images in frames:
        tracker.add(t_ns, images)
    return tracker.fixes()
