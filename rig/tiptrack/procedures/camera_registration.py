"""Camera-rig calibration with a checkerboard carried by the reference stage, and registration of the rig's
world frame to the navigation frame through the reference holder (thesis §1.3, §3.1.5).

The board sits on the stage carriage in a tilting holder (the wrist actuator of tool_motion.py carries it in
place of the tool). View 0 is the **reference holder pose**: the carriage at the centre of its travel, the
board flat, printed side up; its pose in the navigation frame follows from the stage's placement and the
encoder positions the drives report, so it is known (thesis §3.1.5: the board's first inner corner is the
world origin, and the world frame is tied to the navigation frame there). The other views move the board
through the cameras' field on a grid of carriage positions with the holder tilted (±25° about x or y), as
Zhang's method needs (a fronto-parallel board alone does not fix the focal length).

Per camera: corners detected in its images (the core's detector), Zhang on its views; then the core's joint
bundle adjustment of all cameras and board poses with view 0 as the world frame; T_nav_world = T_nav_board of
view 0, with the stage's placement in the navigation frame from the station file
(``Station.stage_placement``) and the carriage where its encoders say it is.

Known gap: the board images are rendered in process from the station's rig file for the board's pose, not
read from the station's cameras (the emulated cameras render the tool, not yet a board on the holder), so this
procedure is not yet one a bench can run. How the result compares with the rig it was rendered from is the
tests' question (hil_tests/test_camera_registration.py), not the record's.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tiptrack.errors import TipTrackError
from tiptrack.frames import StagePlacement, euler_zyx_matrix
from tiptrack.procedures.raw_sink import sink_writer
from tiptrack.procedures.tip_calibration import park_stage
from tiptrack.station.protocol import Station


@dataclass(frozen=True)
class CameraRegistrationConfig:
    squares: tuple[int, int] = (7, 6)  # squares (cols, rows); inner corners 6 x 5
    square_m: float = 0.04
    border_m: float = 0.015
    grid_xy_m: tuple[float, ...] = (0.09, 0.15, 0.21)
    heights_m: tuple[float, ...] = (0.06, 0.15, 0.24)
    tilts_deg: tuple[tuple[float, float], ...] = ((30.0, 0.0), (-30.0, 0.0), (0.0, 30.0), (0.0, -30.0), (20.0, 20.0))
    reference_m: tuple[float, float, float] = (0.15, 0.15, 0.15)


@dataclass
class CameraRegistrationResult:
    T_nav_world: np.ndarray
    rms_px: float
    views: int
    views_per_camera: list[int]
    config: CameraRegistrationConfig
    wall_s: float = 0.0
    cameras: list[Any] = field(default_factory=list)

    def to_record(self) -> list[dict[str, Any]]:
        c = self.config
        out: list[dict[str, Any]] = [dict(name="camreg.rms", value=self.rms_px, unit="px", low=None, high=0.5,
                                          marginal=0.1),
                                     dict(name="camreg.views", value=self.views, unit="", low=10, high=None,
                                          marginal=None)]
        for i, views in enumerate(self.views_per_camera):
            out.append(dict(name=f"camreg.cam{i + 1}.views", value=views, unit="", low=3, high=None, marginal=None))
        out.append(dict(name="camreg.wall_time", value=self.wall_s, unit="s", low=None, high=None, marginal=None))
        return out

    def to_calibration(self) -> dict[str, Any]:
        return {"camera_rig": {
            "T_nav_world": self.T_nav_world.tolist(),
            "cameras": [{"K": np.asarray(cam.K).tolist(), "D": np.asarray(cam.D).tolist(),
                         "T_world_cam": np.asarray(cam.T_world_cam).tolist(), "width": cam.width,
                         "height": cam.height} for cam in self.cameras],
            "rms_px": self.rms_px,
        }}


def board_pose_nav(config: CameraRegistrationConfig, placement: StagePlacement, carriage_m: np.ndarray,
                   tilt_deg: tuple[float, float]) -> np.ndarray:
    """T_nav_board: the board centred on the carriage point, printed side up (board z, into the board, = nav
    +z down), tilted by the holder (roll, pitch about the board centre); origin at the first inner corner."""
    cols, rows = config.squares
    inner = np.array([(cols - 2) * config.square_m / 2.0, (rows - 2) * config.square_m / 2.0, 0.0])
    r = euler_zyx_matrix(np.radians([[tilt_deg[0], tilt_deg[1], 0.0]]))[0]
    centre = placement.to_nav(np.asarray(carriage_m, dtype=float))
    t = np.eye(4)
    t[:3, :3] = r
    t[:3, 3] = centre - r @ inner
    return t


def _views(config: CameraRegistrationConfig) -> list[tuple[tuple[float, float, float], tuple[float, float]]]:
    out = [(config.reference_m, (0.0, 0.0))]
    k = 0
    for z in config.heights_m:
        for x in config.grid_xy_m:
            for y in config.grid_xy_m:
                out.append(((x, y, z), config.tilts_deg[k % len(config.tilts_deg)]))
                k += 1
    return out


def run_camera_registration(station: Station, config: CameraRegistrationConfig, progress: Any,
                            raw_sink: Any = lambda name, arrays: None) -> CameraRegistrationResult:
    from tiptrack import _core

    if station.stage is None:
        raise TipTrackError(f"the camera registration needs the station's stage; {station.name!r} has none")
    stage = station.stage
    placement = station.stage_placement()
    wall0 = time.monotonic()
    write = sink_writer(raw_sink)
    rig = station.camera_rig()
    n_cams = len(rig)
    spec = _core.ChessboardSpec(config.squares[0] - 1, config.squares[1] - 1, config.square_m)
    renderer = _core.FrameRenderer(_core.RenderOptions())
    scene = _core.RenderScene()
    t_world_nav = np.linalg.inv(np.asarray(rig.T_nav_world))
    views = _views(config)
    corners: dict[int, dict[int, np.ndarray]] = {c: {} for c in range(n_cams)}
    board_nav: list[np.ndarray] = []
    for v, (carriage, tilt) in enumerate(views):
        progress(0.8 * v / len(views), f"board view {v + 1} of {len(views)}")
        park_stage(stage, carriage)
        measured = np.array([stage.position_m(a) for a in ("x", "y", "z")])
        t_nav_board = board_pose_nav(config, placement, measured, tilt)
        board_nav.append(t_nav_board)
        # the holder's tilt is emulated here; on the bench the holder's own encoder gives it
        scene.set_board((config.squares[0], config.squares[1]), config.square_m, t_world_nav @ t_nav_board,
                        border_m=config.border_m)
        images, _ = renderer.render_sequence(rig, scene, [station.clock.now_s()], v)
        for c in range(n_cams):
            d = _core.detect_chessboard(np.ascontiguousarray(images[0, c]), spec)
            if d.found:
                corners[c][v] = np.asarray(d.corners, dtype=float)
        write("camreg/views", view=np.array([v]), carriage_m=measured[None], tilt_deg=np.asarray(tilt)[None],
              found=np.array([[v in corners[c] for c in range(n_cams)]]))
    progress(0.85, "single-camera calibration")
    width, height = rig.model(0).width, rig.model(0).height
    singles, view_of = [], []
    for c in range(n_cams):
        ids = sorted(corners[c])
        if 0 not in corners[c]:
            raise RuntimeError(f"camera {c + 1} does not see the board on the reference holder")
        singles.append(_core.calibrate_single_camera([corners[c][v] for v in ids], spec, width, height, True))
        view_of.append(ids)
    initial = _core.initial_rig_from_single(singles, view_of, 0, len(views))
    observations = [_core.BoardObservation(c, v, corners[c][v]) for c in range(n_cams) for v in sorted(corners[c])]
    progress(0.9, "bundle adjustment")
    bundle = _core.bundle_adjust_rig(spec, initial, observations, 0, _core.BundleOptions(fix_k3=True))
    t_nav_world = board_nav[0]  # the world frame is the reference view's board frame
    progress(1.0, "camera registration done")
    return CameraRegistrationResult(t_nav_world, float(bundle.rms_px), len(views),
                                    [len(v) for v in view_of], config, time.monotonic() - wall0,
                                    list(bundle.cameras))
