"""Camera rig files in OpenCV FileStorage YAML (readable by cv::FileStorage / cv2.FileStorage), and a loader
that validates what it reads.

Layout (units in the field ``units``)::

    %YAML:1.0
    ---
    format: tiptrack-cameras
    version: 1
    units: "..."
    world_frame: "..."                    # the world frame in words
    world_frame_view: "07"                # the NN of the world board's images (only with extrinsics)
    world_frame_chosen_by: "--world-view" # or "best fit" (only with extrinsics)
    T_nav_world: !!opencv-matrix 4x4      # x_nav = T_nav_world · x_world, m
    T_nav_world_source: "..."             # where T_nav_world comes from (a survey file, or identity)
    sigma_T_nav_world: !!opencv-matrix 1x6  # σ rotation vector x y z (rad), translation x y z (m) (optional)
    cameras:
       - name: left
         image_width: 640
         image_height: 512
         K: !!opencv-matrix 3x3           # px
         D: !!opencv-matrix 1x5           # k1 k2 p1 p2 k3
         sigma_K: !!opencv-matrix 1x4     # σ fx fy cx cy, px
         sigma_D: !!opencv-matrix 1x5
         rms_px: 0.16
         T_world_cam: !!opencv-matrix 4x4 # x_world = T_world_cam · x_cam, m   (only with extrinsics)
         sigma_T_world_cam: !!opencv-matrix 1x6  # σ rotvec x y z (rad), centre x y z (m)
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from tiptrack.errors import InputError

FORMAT = "tiptrack-cameras"
VERSION = 1
UNITS = ("K and sigma_K in px; D = OpenCV (k1, k2, p1, p2, k3), dimensionless; T_* 4x4 homogeneous, "
         "translation in m; sigma_T_world_cam = rotation vector x y z (rad), camera centre x y z (m)")


@dataclass
class CameraFileEntry:
    name: str
    width: int
    height: int
    K: np.ndarray
    D: np.ndarray
    sigma_K: np.ndarray | None = None
    sigma_D: np.ndarray | None = None
    rms_px: float | None = None
    T_world_cam: np.ndarray | None = None
    sigma_T_world_cam: np.ndarray | None = None


@dataclass
class RigFile:
    cameras: list[CameraFileEntry]
    T_nav_world: np.ndarray
    world_frame: str = ""
    world_view: str | None = None  # the NN of the world board's images
    world_view_chosen_by: str | None = None  # "--world-view" or "best fit"
    sigma_T_nav_world: np.ndarray | None = None  # rotation vector x y z (rad), translation x y z (m)
    T_nav_world_source: str = ""

    def to_camera_rig(self):  # -> tiptrack._core.CameraRig
        """The core's CameraRig of this file (cameras, T_world_cam, T_nav_world), for code that projects or
        triangulates; needs extrinsics (a file written with --stereo)."""
        from tiptrack import _core

        missing = [c.name for c in self.cameras if c.T_world_cam is None]
        if missing:
            raise InputError("has no T_world_cam (calibrate with --stereo)", where="cameras", value=missing)
        models = [_core.CameraModel.from_opencv(c.K, np.ravel(c.D), c.width, c.height) for c in self.cameras]
        return _core.CameraRig(models, [c.T_world_cam for c in self.cameras], self.T_nav_world,
                               [c.name for c in self.cameras])


def _matrix(name: str, m: np.ndarray, indent: str) -> str:
    m = np.atleast_2d(np.asarray(m, dtype=float))
    data = ", ".join(repr(float(x)) for x in m.ravel())
    return (f"{indent}{name}: !!opencv-matrix\n{indent}   rows: {m.shape[0]}\n{indent}   cols: {m.shape[1]}\n"
            f"{indent}   dt: d\n{indent}   data: [ {data} ]\n")


def _quoted(text: str) -> str:
    """A double-quoted scalar that YAML and cv::FileStorage read back as written."""
    return '"' + str(text).replace("\\", "\\\\").replace('"', '\\"') + '"'


def write_rig_yaml(path: Path, rig: RigFile) -> None:
    text = "%YAML:1.0\n---\n"
    text += f"format: {FORMAT}\nversion: {VERSION}\nunits: \"{UNITS}\"\n"
    text += f"world_frame: {_quoted(rig.world_frame)}\n"
    if rig.world_view is not None:
        text += f"world_frame_view: {_quoted(rig.world_view)}\n"
    if rig.world_view_chosen_by is not None:
        text += f"world_frame_chosen_by: {_quoted(rig.world_view_chosen_by)}\n"
    text += _matrix("T_nav_world", rig.T_nav_world, "")
    if rig.T_nav_world_source:
        text += f"T_nav_world_source: {_quoted(rig.T_nav_world_source)}\n"
    if rig.sigma_T_nav_world is not None:
        text += _matrix("sigma_T_nav_world", np.reshape(rig.sigma_T_nav_world, (1, 6)), "")
    text += "cameras:\n"
    for cam in rig.cameras:
        text += f"   - name: \"{cam.name}\"\n"
        inner = "     "
        text += f"{inner}image_width: {cam.width}\n{inner}image_height: {cam.height}\n"
        text += _matrix("K", cam.K, inner) + _matrix("D", np.reshape(cam.D, (1, 5)), inner)
        if cam.sigma_K is not None:
            text += _matrix("sigma_K", np.reshape(cam.sigma_K, (1, 4)), inner)
        if cam.sigma_D is not None:
            text += _matrix("sigma_D", np.reshape(cam.sigma_D, (1, 5)), inner)
        if cam.rms_px is not None:
            text += f"{inner}rms_px: {float(cam.rms_px)!r}\n"
        if cam.T_world_cam is not None:
            text += _matrix("T_world_cam", cam.T_world_cam, inner)
        if cam.sigma_T_world_cam is not None:
            text += _matrix("sigma_T_world_cam", np.reshape(cam.sigma_T_world_cam, (1, 6)), inner)
    Path(path).write_text(text)


class _Loader(yaml.SafeLoader):
    pass


def _opencv_matrix(loader: yaml.SafeLoader, node: yaml.Node) -> dict:
    return {"__opencv_matrix__": True, **loader.construct_mapping(node, deep=True)}


_Loader.add_constructor("tag:yaml.org,2002:opencv-matrix", _opencv_matrix)


def _as_matrix(where: str, value: object, shape: tuple[int, int]) -> np.ndarray:
    if not isinstance(value, dict) or not value.get("__opencv_matrix__"):
        raise InputError("not an !!opencv-matrix", where=where, value=value)
    try:
        rows, cols, data = int(value["rows"]), int(value["cols"]), [float(x) for x in value["data"]]
    except (KeyError, TypeError, ValueError) as error:
        raise InputError(f"malformed matrix ({error})", where=where) from None
    if (rows, cols) != shape or len(data) != rows * cols:
        raise InputError(f"must be {shape[0]}x{shape[1]}", where=where, value=f"{rows}x{cols}, {len(data)} values")
    matrix = np.array(data).reshape(shape)
    if not np.all(np.isfinite(matrix)):
        raise InputError("has non-finite values", where=where, value=data)
    return matrix


def _check_pose(where: str, T: np.ndarray) -> None:
    R = T[:3, :3]
    if not np.allclose(T[3], [0, 0, 0, 1], atol=1e-9):
        raise InputError("last row must be [0, 0, 0, 1]", where=where, value=T[3].tolist())
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise InputError("rotation block is not a rotation matrix", where=where, value=R.round(6).tolist())


def load_rig_yaml(path: Path) -> RigFile:
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as error:
        raise InputError(f"cannot read ({error.strerror})", where=str(path)) from None
    if text.startswith("%YAML:1.0"):
        text = text.split("\n", 1)[1]  # OpenCV's directive is not YAML 1.1; the rest is plain YAML
    try:
        doc = yaml.load(text, Loader=_Loader)
    except yaml.YAMLError as error:
        raise InputError(f"not valid YAML ({str(error).splitlines()[0]})", where=str(path)) from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise InputError(f"not a {FORMAT} file", where=f"{path}: format", value=(doc or {}).get("format") if isinstance(doc, dict) else None)
    if doc.get("version") != VERSION:
        raise InputError(f"unsupported version, expected {VERSION}", where=f"{path}: version", value=doc.get("version"))
    T_nav_world = _as_matrix(f"{path}: T_nav_world", doc.get("T_nav_world"), (4, 4))
    _check_pose(f"{path}: T_nav_world", T_nav_world)
    entries = doc.get("cameras")
    if not isinstance(entries, list) or not entries:
        raise InputError("must be a non-empty list", where=f"{path}: cameras", value=entries)
    cameras = []
    for i, entry in enumerate(entries):
        where = f"{path}: cameras[{i}]"
        if not isinstance(entry, dict):
            raise InputError("must be a mapping", where=where, value=entry)
        name = entry.get("name")
        if not isinstance(name, str) or not name:
            raise InputError("must be a non-empty string", where=f"{where}.name", value=name)
        sizes = []
        for key in ("image_width", "image_height"):
            value = entry.get(key)
            if not isinstance(value, int) or value <= 0:
                raise InputError("must be a positive integer", where=f"{where}.{key}", value=value)
            sizes.append(value)
        K = _as_matrix(f"{where}.K", entry.get("K"), (3, 3))
        if K[0, 0] <= 0 or K[1, 1] <= 0 or not np.allclose(K[2], [0, 0, 1]) or K[1, 0] != 0 or K[2, 0] != 0:
            raise InputError("must be [[fx, s, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0", where=f"{where}.K", value=K.tolist())
        D = _as_matrix(f"{where}.D", entry.get("D"), (1, 5)).ravel()
        camera = CameraFileEntry(name, sizes[0], sizes[1], K, D)
        if "sigma_K" in entry:
            camera.sigma_K = _as_matrix(f"{where}.sigma_K", entry["sigma_K"], (1, 4)).ravel()
        if "sigma_D" in entry:
            camera.sigma_D = _as_matrix(f"{where}.sigma_D", entry["sigma_D"], (1, 5)).ravel()
        for key in ("sigma_K", "sigma_D"):
            value = getattr(camera, key)
            if value is not None and np.any(value < 0):
                raise InputError("standard deviations must be >= 0", where=f"{where}.{key}", value=value.tolist())
        if "rms_px" in entry:
            camera.rms_px = float(entry["rms_px"])
        if "T_world_cam" in entry:
            camera.T_world_cam = _as_matrix(f"{where}.T_world_cam", entry["T_world_cam"], (4, 4))
            _check_pose(f"{where}.T_world_cam", camera.T_world_cam)
        if "sigma_T_world_cam" in entry:
            camera.sigma_T_world_cam = _as_matrix(f"{where}.sigma_T_world_cam", entry["sigma_T_world_cam"], (1, 6)).ravel()
        cameras.append(camera)
    names = [c.name for c in cameras]
    if len(set(names)) != len(names):
        raise InputError("camera names must be unique", where=f"{path}: cameras", value=names)
    rig = RigFile(cameras, T_nav_world, str(doc.get("world_frame", "")))
    for key, attribute in (("world_frame_view", "world_view"), ("world_frame_chosen_by", "world_view_chosen_by"),
                           ("T_nav_world_source", "T_nav_world_source")):
        if key in doc:
            if not isinstance(doc[key], str):
                raise InputError("must be a string", where=f"{path}: {key}", value=doc[key])
            setattr(rig, attribute, doc[key])
    if "sigma_T_nav_world" in doc:
        sigma = _as_matrix(f"{path}: sigma_T_nav_world", doc["sigma_T_nav_world"], (1, 6)).ravel()
        if np.any(sigma < 0):
            raise InputError("standard deviations must be >= 0", where=f"{path}: sigma_T_nav_world",
                             value=sigma.tolist())
        rig.sigma_T_nav_world = sigma
    return rig
