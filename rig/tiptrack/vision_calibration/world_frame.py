"""The world frame of a calibrated rig and its registration to the navigation frame.

World frame (``--world-view``): the frame of one board pose, the board of image set NN (the ``NN`` of the
``<camera><NN>`` file names). Board frame as :class:`tiptrack.vision_calibration.board.BoardSpec` and the core's
``ChessboardSpec``: origin at the first inner corner (corner 0 of the detection order), x along a row (corner 0
towards corner 1), y along a column (corner 0 towards corner ``inner_cols``), z = x × y, into the board (away from
a camera that sees the printed side); metres, scaled by ``--square``. Seen from the printed side with x to the
right and y down, the board-corner square diagonally beyond corner 0 is dark; that tells corner 0 from the last
corner only on a board whose inner-corner counts differ in parity (9x6, 8x7), so only such boards may define a
world frame (:func:`board_is_symmetric`). The joint bundle adjustment holds that board
pose fixed at the identity (its gauge), so every camera must have seen it, and the σ of the camera poses it
reports are those of the poses in that board's frame.

Navigation frame (``--T-nav-board``): the surveyed pose of that board in the station's navigation frame,
``x_nav = T_nav_board · x_board``; since world ≡ board, ``T_nav_world = T_nav_board`` exactly, with the survey's
uncertainty carried along. The file (YAML or JSON)::

    T_nav_board:            # 4x4, rows; rotation block orthonormal to 1e-6, det +1; last row 0 0 0 1; metres
      - [1, 0, 0, 0.512]
      - [0, -1, 0, 0.250]
      - [0, 0, -1, 0.030]
      - [0, 0, 0, 1]
    sigma_m: 0.0005         # optional, with sigma_deg: standard uncertainty of each translation component, m
    sigma_deg: 0.05         # optional, with sigma_m: standard uncertainty of the rotation about each axis, deg
"""

from __future__ import annotations

import json
import logging
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import yaml

from tiptrack.errors import InputError
from tiptrack.vision_calibration.board import BoardSpec
from tiptrack.vision_calibration.images import _NAME, IMAGE_SUFFIXES, ImageSet

if TYPE_CHECKING:
    from tiptrack.vision_calibration.pipeline import CalibrationOutcome

log = logging.getLogger(__name__)

ORTHONORMAL_TOLERANCE = 1e-6  # max |RᵀR − I| of a surveyed rotation block
LAST_ROW_TOLERANCE = 1e-9
SURVEY_FIELDS = ("T_nav_board", "sigma_m", "sigma_deg")
BOARD_FRAME = ("origin at its first inner corner, x along a row (corner 0 to corner 1), y along a column "
               "(corner 0 to corner inner_cols), z = x cross y into the board, m")  # ASCII: cv::FileStorage reads it
_NUMBER = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?")


@dataclass(frozen=True)
class NavBoardSurvey:
    """The surveyed pose of the world-view board in the navigation frame (x_nav = T_nav_board · x_board)."""

    T_nav_board: np.ndarray  # 4x4, m
    source: str  # the file it was read from
    sigma_m: float | None = None  # standard uncertainty of each translation component, m
    sigma_rad: float | None = None  # standard uncertainty of the rotation about each axis, rad

    @property
    def sigma_T(self) -> np.ndarray | None:
        """σ in the rig file's pose layout: rotation vector x y z (rad), translation x y z (m); None if unknown."""
        if self.sigma_m is None or self.sigma_rad is None:
            return None
        return np.array([self.sigma_rad] * 3 + [self.sigma_m] * 3)


def board_is_symmetric(board: BoardSpec) -> bool:
    """True if the board looks the same turned by 180° (inner-corner counts of equal parity): corner 0 is then
    not a physical point the detector can tell from the opposite corner, so its frame is not a fiducial."""
    return (board.inner_cols + board.inner_rows) % 2 == 0


def resolve_world_view(spec: str, images: ImageSet) -> str:
    """The view id (the NN of the file names) that ``--world-view`` names: a board-pose number, compared as an
    integer (7, 07 and 007 are view 07), or an image's file name or stem (``cam2_07`` or ``cam2_07.png``)."""
    text = spec.strip()
    views = images.view_ids
    listed = _view_list(views)
    if text.isdigit():
        if text in views:
            return text
        matches = [v for v in views if int(v) == int(text)]
        if len(matches) == 1:
            return matches[0]
        if len(matches) > 1:
            raise InputError(f"ambiguous: board views {', '.join(matches)} have that number; give it as written "
                             f"in the file names", where="--world-view", value=spec)
        raise InputError(f"no board view with that number among the images (views are the NN of the "
                         f"<camera><NN> file names: {listed})", where="--world-view", value=spec)
    stem = Path(text).stem if Path(text).suffix.lower() in IMAGE_SUFFIXES else text
    match = _NAME.match(stem)
    if match is None:
        raise InputError(f"not a board view number or an image name (views are the NN of the <camera><NN> file "
                         f"names: {listed})", where="--world-view", value=spec)
    camera, view = match.group("camera"), match.group("view")
    if camera not in images.cameras or view not in images.cameras[camera]:
        raise InputError(f"no such image among the calibration images (views: {listed})", where="--world-view",
                         value=spec)
    return view


def _view_list(views: list[str]) -> str:
    if len(views) <= 8:
        return ", ".join(views)
    return f"{', '.join(views[:3])} ... {', '.join(views[-3:])} ({len(views)} views)"


def check_world_view_detected(view: str, spec: str, detections: dict[str, dict[str, np.ndarray]]) -> None:
    """The world view must carry a detected board in every camera: the joint adjustment holds it as its gauge."""
    seen = [name for name in detections if view in detections[name]]
    missing = [name for name in detections if view not in detections[name]]
    if not seen:
        raise InputError(f"the board of view {view} was not detected in any camera's image (see the rejected "
                         f"images)", where="--world-view", value=spec)
    if missing:
        raise InputError(f"the board of view {view} was not detected by camera(s) {', '.join(missing)} (only by "
                         f"{', '.join(seen)}); the world view must be seen by every camera", where="--world-view",
                         value=spec)


def load_nav_board(path: Path) -> NavBoardSurvey:
    """Reads and validates a ``--T-nav-board`` file (layout in the module docstring)."""
    path = Path(path)
    where = str(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise InputError("file does not exist", where="--T-nav-board", value=where) from None
    except OSError as error:
        raise InputError(f"cannot read ({error.strerror})", where="--T-nav-board", value=where) from None
    try:
        doc = json.loads(text) if path.suffix.lower() == ".json" else yaml.safe_load(text)
    except (json.JSONDecodeError, yaml.YAMLError) as error:
        raise InputError(f"not valid {'JSON' if path.suffix.lower() == '.json' else 'YAML'} "
                         f"({str(error).splitlines()[0]})", where=where) from None
    if not isinstance(doc, dict):
        raise InputError("must be a mapping with T_nav_board (and optionally sigma_m, sigma_deg)", where=where,
                         value=type(doc).__name__)
    unknown = sorted(str(key) for key in doc if key not in SURVEY_FIELDS)
    if unknown:
        raise InputError(f"unknown field(s) {', '.join(unknown)}; expected {', '.join(SURVEY_FIELDS)}", where=where)
    if "T_nav_board" not in doc:
        raise InputError("missing field T_nav_board (4x4 matrix, rows, m)", where=where)
    T = _pose_matrix(f"{where}: T_nav_board", doc["T_nav_board"])
    sigma = {key: _sigma(f"{where}: {key}", doc[key]) for key in ("sigma_m", "sigma_deg") if doc.get(key) is not None}
    if len(sigma) == 1:
        given = next(iter(sigma))
        other = "sigma_deg" if given == "sigma_m" else "sigma_m"
        raise InputError(f"{given} is given without {other}: give both or neither", where=f"{where}: {other}")
    if not sigma:
        log.info("%s gives no uncertainty: the rig file carries T_nav_world without sigma_T_nav_world", where)
    return NavBoardSurvey(T, where, sigma.get("sigma_m"),
                          math.radians(sigma["sigma_deg"]) if "sigma_deg" in sigma else None)


def _number(where: str, value: object) -> float:
    if isinstance(value, bool):
        raise InputError("must be a number", where=where, value=value)
    if isinstance(value, str) and _NUMBER.fullmatch(value.strip()):
        value = float(value)  # YAML 1.1 reads 1e-3 (no dot) as a string
    if not isinstance(value, (int, float)):
        raise InputError("must be a number", where=where, value=value)
    if not math.isfinite(value):
        raise InputError("must be finite", where=where, value=value)
    return float(value)


def _sigma(where: str, value: object) -> float:
    sigma = _number(where, value)
    if sigma < 0:
        raise InputError("a standard uncertainty must be >= 0", where=where, value=value)
    return sigma


def _pose_matrix(where: str, value: object) -> np.ndarray:
    rows = value if isinstance(value, list) else None
    if rows is None or len(rows) != 4 or not all(isinstance(row, list) and len(row) == 4 for row in rows):
        shape = (f"{len(rows)} rows of lengths {[len(r) if isinstance(r, list) else None for r in rows]}"
                 if rows is not None else type(value).__name__)
        raise InputError(f"must be a 4x4 matrix given as 4 rows of 4 numbers (got {shape})", where=where)
    T = np.array([[_number(f"{where}[{i}][{j}]", x) for j, x in enumerate(row)] for i, row in enumerate(rows)])
    if np.max(np.abs(T[3] - [0.0, 0.0, 0.0, 1.0])) > LAST_ROW_TOLERANCE:
        raise InputError("last row must be [0, 0, 0, 1]", where=where, value=T[3].tolist())
    R = T[:3, :3]
    error = float(np.max(np.abs(R.T @ R - np.eye(3))))
    if error > ORTHONORMAL_TOLERANCE:
        raise InputError(f"rotation block is not orthonormal: max |RᵀR − I| = {error:.3g} > "
                         f"{ORTHONORMAL_TOLERANCE:g}", where=where, value=R.tolist())
    if np.linalg.det(R) < 0:
        raise InputError("rotation block has determinant −1 (a reflection, not a rotation)", where=where,
                         value=R.tolist())
    return T


def register_to_nav(outcome: "CalibrationOutcome", survey: NavBoardSurvey) -> None:
    """Sets the outcome's T_nav_world to the surveyed pose of its world board (world ≡ that board's frame)."""
    if outcome.world_view is None:
        raise InputError("the rig has no world frame to register (calibrate with --stereo)", where="--T-nav-board",
                         value=survey.source)
    outcome.T_nav_world = np.array(survey.T_nav_board, dtype=float)
    outcome.sigma_T_nav_world = survey.sigma_T
    outcome.T_nav_world_source = f"T_nav_board of the board of view {outcome.world_view}, from {survey.source}"
    log.info("world frame (board of view %s) registered to nav with %s", outcome.world_view, survey.source)
