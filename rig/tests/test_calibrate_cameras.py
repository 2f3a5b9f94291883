"""calibrate-cameras on the real stereo set and its input errors.

The real photographs are read from $TIPTRACK_STEREO_REAL or shared/data/stereo-real beside the checkout (or above
it); the tests skip only if they are absent.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from tiptrack.commands.calibrate_cameras import register
from tiptrack.errors import InputError
from tiptrack.vision_calibration.opencv_yaml import RigFile


def _real_set() -> Path:
    """$TIPTRACK_STEREO_REAL, else shared/data/stereo-real beside the checkout or any folder above it."""
    if os.environ.get("TIPTRACK_STEREO_REAL"):
        return Path(os.environ["TIPTRACK_STEREO_REAL"])
    repo = Path(__file__).resolve().parents[2]
    for folder in [repo, *repo.parents]:
        candidate = folder / "shared" / "data" / "stereo-real"
        if candidate.is_dir():
            return candidate
    return repo.parent / "shared" / "data" / "stereo-real"


REAL_SET = _real_set()
SQUARE = "24mm"


def _app() -> typer.Typer:
    app = typer.Typer()
    register(app)

    @app.command("noop", hidden=True)
    def _noop() -> None:  # a second command keeps typer from collapsing to a single-command app
        pass

    return app


def run(*args: str):
    return CliRunner().invoke(_app(), ["calibrate-cameras", *args])


@pytest.fixture(scope="module")
def real_run(tmp_path_factory):
    if not REAL_SET.is_dir():
        pytest.skip(f"real stereo set not found at {REAL_SET}")
    out = tmp_path_factory.mktemp("real")
    result = run("--images", str(REAL_SET), "--board", "9x6", "--square", SQUARE, "--stereo",
                 "--out", str(out / "cams.yaml"), "--json", str(out / "summary.json"),
                 "--kalibr", str(out / "camchain.yaml"))
    assert result.exit_code == 0, (result.output, result.exception)
    return out, json.loads((out / "summary.json").read_text())


def _cv2_reference(summary):
    cv2 = pytest.importorskip("cv2")
    from tiptrack.vision_calibration.board import BoardSpec
    from tiptrack.vision_calibration.images import discover_images
    from tiptrack.vision_calibration.pipeline import detect_all

    spec = BoardSpec.parse("9x6", SQUARE)
    detections, _, sizes = detect_all(discover_images(REAL_SET), spec)
    objp = np.asarray(spec.to_core().object_points(), dtype=np.float32)
    single = {}
    for name, views in detections.items():
        pts = [views[v].astype(np.float32) for v in sorted(views)]
        rms, K, D, _, _ = cv2.calibrateCamera([objp] * len(pts), pts, sizes[name], None, None)
        single[name] = (rms, K, D)
    common = sorted(set(detections["left"]) & set(detections["right"]))
    rms, *_rest, R, T, _E, _F = cv2.stereoCalibrate(
        [objp] * len(common), [detections["left"][v].astype(np.float32) for v in common],
        [detections["right"][v].astype(np.float32) for v in common], single["left"][1], single["left"][2],
        single["right"][1], single["right"][2], sizes["left"], flags=cv2.CALIB_FIX_INTRINSIC)
    return single, float(np.linalg.norm(T))


def test_real_set_matches_plain_cv2(real_run):
    _, summary = real_run
    single, cv2_baseline = _cv2_reference(summary)
    for camera in summary["cameras"]:
        cv2_rms = single[camera["name"]][0]
        print(f"{camera['name']}: rms {camera['rms_px']:.4f} px, cv2.calibrateCamera {cv2_rms:.4f} px")
        assert abs(camera["rms_px"] - cv2_rms) <= 0.05 * cv2_rms
    baseline = summary["stereo"]["baseline_m"]
    print(f"baseline {baseline * 1e3:.3f} mm, cv2.stereoCalibrate {cv2_baseline * 1e3:.3f} mm")
    assert abs(baseline - cv2_baseline) <= 0.01 * cv2_baseline


def test_real_set_summary_keys_and_files(real_run):
    out, summary = real_run
    for camera in summary["cameras"]:
        assert {"name", "rms_px", "image_size", "K", "D"} <= set(camera)
        assert camera["image_size"] == [640, 512]
    assert {"baseline_m", "rotation_deg", "rms_px"} <= set(summary["stereo"])
    assert all({"image", "reason"} <= set(r) for r in summary["rejected"])
    assert len(summary["rejected"]) < 5  # 50 good photographs: only a few may fail detection
    from tiptrack.vision_calibration.opencv_yaml import load_rig_yaml

    rig = load_rig_yaml(out / "cams.yaml")
    assert [c.name for c in rig.cameras] == ["left", "right"]
    assert all(c.T_world_cam is not None and c.sigma_T_world_cam is not None for c in rig.cameras)
    assert (out / "camchain.yaml").exists()


@pytest.mark.parametrize(
    "args, message",
    [
        (["--images", "/nonexistent/dir", "--square", "24mm"], "does not exist"),
        (["--images", ".", "--board", "9by6", "--square", "24mm"], "--board"),
        (["--images", ".", "--board", "9x6", "--square", "lots"], "--square"),
    ],
)
def test_bad_inputs_are_one_line_input_errors(args, message, tmp_path):
    result = run(*args, "--out", str(tmp_path / "c.yaml"))
    assert isinstance(result.exception, InputError)
    assert message in str(result.exception) and "\n" not in str(result.exception)


def test_empty_folder_and_no_detections(tmp_path):
    result = run("--images", str(tmp_path), "--square", "24mm", "--out", str(tmp_path / "c.yaml"))
    assert isinstance(result.exception, InputError) and "no calibration images" in str(result.exception)
    import numpy as np

    blank = tmp_path / "left01.pgm"
    blank.write_bytes(b"P5 64 48 255\n" + bytes(64 * 48))
    result = run("--images", str(tmp_path), "--square", "24mm", "--out", str(tmp_path / "c.yaml"))
    assert isinstance(result.exception, InputError) and "no 9x6 chessboard detected" in str(result.exception)



# ------------------------------------------------------------------------------------------ world frame choice
# A known three-camera rig renders a 7x6-square board (6x5 inner corners, 30 mm) in 12 poses that every camera
# sees, view 13 with cam3's image blanked (so seen by cam1 and cam2 only) and view 14 blank in every camera.
# Tolerances are the bundle's own σ (its covariance scaled by the a-posteriori variance factor Σr² / (m − n),
# i.e. by the residuals) times a coverage factor.

WORLD_SQUARES = (7, 6)
WORLD_SQUARE_M = 0.03
WORLD_ARGS = ("--board", "6x5", "--square", "30mm")
COVERAGE = 4.0


def _rotation(axis: str, angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return {"x": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]), "y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
            "z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])}[axis]


def _se3(R: np.ndarray, t) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def _rotvec(R: np.ndarray) -> np.ndarray:
    """Rotation vector of R (angle < π), the parametrisation whose σ the bundle reports."""
    angle = np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))
    axis = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    return axis * (0.5 if angle < 1e-12 else angle / (2 * np.sin(angle)))


def _write_pgm(path: Path, image: np.ndarray) -> None:
    path.write_bytes(f"P5 {image.shape[1]} {image.shape[0]} 255\n".encode() + np.ascontiguousarray(image).tobytes())


@pytest.fixture(scope="module")
def rendered_rig(tmp_path_factory):
    """(image folder, SyntheticTruth) of the rendered session described above; ≈ 1 s."""
    from tiptrack import _core
    from tiptrack.vision_calibration.opencv_yaml import CameraFileEntry, RigFile
    from tiptrack.vision_calibration.synthetic_truth import SyntheticTruth

    names, models, poses = ["cam1", "cam2", "cam3"], [], []
    for x in (-0.12, 0.0, 0.12):
        models.append(_core.CameraModel(600.0, 600.0, 320.0, 240.0, k1=-0.05, width=640, height=480))
        poses.append(_se3(_rotation("y", -np.arctan2(x, 0.6)), [x, 0.0, 0.0]))
    T_nav_world = _se3(_rotation("z", 0.5) @ _rotation("x", np.pi), [1.0, 2.0, 0.5])
    rig = _core.CameraRig(models, poses, T_nav_world, names)
    renderer, scene = _core.FrameRenderer(_core.RenderOptions()), _core.RenderScene()
    grid_centre = np.array([(WORLD_SQUARES[0] - 2) / 2, (WORLD_SQUARES[1] - 2) / 2, 0.0]) * WORLD_SQUARE_M
    rng = np.random.default_rng(1)
    folder = tmp_path_factory.mktemp("rendered-rig")
    boards: dict[str, np.ndarray] = {}
    for v in range(1, 15):
        R = _rotation("x", rng.uniform(-0.4, 0.4)) @ _rotation("y", rng.uniform(-0.4, 0.4)) @ _rotation(
            "z", rng.uniform(-0.3, 0.3))
        centre = np.array([rng.uniform(-0.05, 0.05), rng.uniform(-0.04, 0.04), rng.uniform(0.5, 0.7)])
        view = f"{v:02d}"
        boards[view] = _se3(R, centre - R @ grid_centre)
        scene.set_board(WORLD_SQUARES, WORLD_SQUARE_M, boards[view], border_m=0.015)
        images, _ = renderer.render_rig(rig, scene, 0.0, v)
        for c, image in enumerate(images):
            image = np.asarray(image)
            if view == "14" or (view == "13" and c == 2):
                image = np.full_like(image, 20)  # no board in this image
            _write_pgm(folder / f"{names[c]}_{view}.pgm", image)
    truth_cams = [CameraFileEntry(n, 640, 480, np.asarray(m.K), np.zeros(5), T_world_cam=T)
                  for n, m, T in zip(names, models, poses)]
    return folder, SyntheticTruth(RigFile(truth_cams, T_nav_world, "truth"), boards)


@dataclass
class _Run:
    rig: RigFile  # as load_rig_yaml reads it back
    summary: dict
    output: str
    out: Path


def _calibrate(folder: Path, out: Path, *extra: str) -> _Run:
    from tiptrack.vision_calibration.opencv_yaml import load_rig_yaml

    out.mkdir(exist_ok=True)
    result = run("--images", str(folder), *WORLD_ARGS, "--stereo", "--out", str(out / "cams.yaml"),
                 "--json", str(out / "summary.json"), "--kalibr", str(out / "camchain.yaml"), *extra)
    assert result.exit_code == 0, (result.output, result.exception)
    return _Run(load_rig_yaml(out / "cams.yaml"), json.loads((out / "summary.json").read_text()), result.output, out)


@pytest.fixture(scope="module")
def default_world(rendered_rig, tmp_path_factory) -> _Run:
    return _calibrate(rendered_rig[0], tmp_path_factory.mktemp("default"))


@pytest.fixture(scope="module")
def chosen_view(default_world) -> str:
    """A view seen by every camera other than the default's world view, so that choosing it changes the frame."""
    return next(f"{v:02d}" for v in range(1, 13) if f"{v:02d}" != default_world.summary["world_frame_view"])


def _pose_errors(rig, truth, view: str):
    """Per camera of `rig` (world = board of `view`): name, rotation-vector error (rad), centre error (m) and their
    σ from the rig file, against the truth T_board_cam = T_world_board⁻¹ · T_world_cam."""
    true_cams = {c.name: c for c in truth.rig.cameras}
    board_from_world = np.linalg.inv(truth.T_world_board[view])
    for camera in rig.cameras:
        true = board_from_world @ true_cams[camera.name].T_world_cam
        yield (camera.name, _rotvec(camera.T_world_cam[:3, :3]) - _rotvec(true[:3, :3]),
               camera.T_world_cam[:3, 3] - true[:3, 3], camera.sigma_T_world_cam[:3], camera.sigma_T_world_cam[3:])


def _assert_within_sigma(rig, truth, view: str) -> None:
    for name, drot, dcentre, srot, scentre in _pose_errors(rig, truth, view):
        print(f"{name}: centre error {np.round(dcentre * 1e3, 3)} mm (σ {np.round(scentre * 1e3, 3)}), "
              f"rotation error {np.round(drot * 1e3, 3)} mrad (σ {np.round(srot * 1e3, 3)})")
        assert np.all(srot > 0) and np.all(scentre > 0), name
        assert np.all(np.abs(drot) <= COVERAGE * srot), name
        assert np.all(np.abs(dcentre) <= COVERAGE * scentre), name


def test_help_names_the_world_frame_options():
    result = run("--help")
    assert result.exit_code == 0
    for text in ("--world-view", "--T-nav-board", "NN of the file names", "best-fitting view", "T_nav_board"):
        assert text in " ".join(result.output.split()), text


def test_default_world_stays_the_best_fit_view_with_identity_nav(default_world, rendered_rig):
    rig, summary = default_world.rig, default_world.summary
    assert summary["world_frame_chosen_by"] == rig.world_view_chosen_by == "best fit"
    assert rig.world_view == summary["world_frame_view"]
    assert np.array_equal(rig.T_nav_world, np.eye(4)) and summary["T_nav_world"] == np.eye(4).tolist()
    assert rig.sigma_T_nav_world is None and summary["sigma_T_nav_world"] is None
    _assert_within_sigma(rig, rendered_rig[1], rig.world_view)


def test_world_view_gives_camera_poses_in_that_board_frame(rendered_rig, default_world, chosen_view, tmp_path):
    import yaml

    folder, truth = rendered_rig
    chosen = _calibrate(folder, tmp_path, "--world-view", str(int(chosen_view)))  # 4 names view 04
    rig, summary = chosen.rig, chosen.summary
    assert rig.world_view == summary["world_frame_view"] == chosen_view
    assert rig.world_view_chosen_by == summary["world_frame_chosen_by"] == "--world-view"
    assert f"board pose of image set '{chosen_view}', chosen with --world-view" in rig.world_frame
    assert f"world: board of view {chosen_view} (--world-view)" in chosen.output
    assert np.array_equal(rig.T_nav_world, np.eye(4))
    _assert_within_sigma(rig, truth, chosen_view)
    # The choice matters: the default run's cameras are far outside that tolerance in the frame of this board.
    for name, _, dcentre, _, scentre in _pose_errors(default_world.rig, truth, chosen_view):
        assert np.linalg.norm(dcentre) > 10 * COVERAGE * np.linalg.norm(scentre), name
    # Intrinsics and relative poses do not depend on the gauge: the Kalibr chains (camera-to-camera, no world
    # frame) of both runs agree to far below their σ.
    chain, default_chain = (yaml.safe_load((r.out / "camchain.yaml").read_text()) for r in (chosen, default_world))
    assert list(chain) == ["cam0", "cam1", "cam2"]
    sigma_centre = min(float(np.min(c.sigma_T_world_cam[3:])) for c in rig.cameras)
    for key in ("cam1", "cam2"):
        T, T_default = np.array(chain[key]["T_cn_cnm1"]), np.array(default_chain[key]["T_cn_cnm1"])
        assert np.abs(T[:3, 3] - T_default[:3, 3]).max() < 0.01 * sigma_centre
        assert np.allclose(chain[key]["intrinsics"], default_chain[key]["intrinsics"], rtol=1e-6)


def test_T_nav_board_gives_camera_centres_in_nav(rendered_rig, chosen_view, tmp_path):
    import yaml

    from tiptrack.vision_calibration.synthetic_truth import compare_with_truth

    folder, truth = rendered_rig
    T_nav_board = truth.rig.T_nav_world @ truth.T_world_board[chosen_view]  # the survey, here exact
    survey = tmp_path / "holder.yaml"
    survey.write_text(yaml.safe_dump({"T_nav_board": T_nav_board.tolist(), "sigma_m": 0.0005, "sigma_deg": 0.05}))
    # the image stem names the view too
    registered = _calibrate(folder, tmp_path / "out", "--world-view", f"cam2_{chosen_view}", "--T-nav-board",
                            str(survey))
    rig, summary = registered.rig, registered.summary
    assert rig.world_view == chosen_view
    assert np.array_equal(rig.T_nav_world, T_nav_board) and summary["T_nav_world"] == T_nav_board.tolist()
    expected_sigma = [np.radians(0.05)] * 3 + [0.0005] * 3
    assert np.allclose(rig.sigma_T_nav_world, expected_sigma)
    assert np.allclose(summary["sigma_T_nav_world"], expected_sigma)
    assert str(survey) in rig.T_nav_world_source and rig.T_nav_world_source == summary["T_nav_world_source"]
    assert f"T_nav_world: T_nav_board from {survey}" in registered.output
    # Camera centres in nav through the rig's own T_nav_world, against the truth.
    result = compare_with_truth(rig, chosen_view, truth, use_rig_registration=True)
    sigma = {c.name: np.linalg.norm(c.sigma_T_world_cam[3:]) for c in rig.cameras}
    for camera in result.cameras:
        print(f"{camera.name}: centre error in nav {camera.centre_error_m * 1e3:.3f} mm, "
              f"|σ| {sigma[camera.name] * 1e3:.3f} mm")
        assert camera.centre_error_m <= COVERAGE * sigma[camera.name]
    # The core's CameraRig of the file (what projection and triangulation use) carries the same registration.
    core_rig = rig.to_camera_rig()
    assert np.array_equal(core_rig.T_nav_world, T_nav_board) and core_rig.names == ["cam1", "cam2", "cam3"]
    assert np.allclose(core_rig.T_world_cam(1), rig.cameras[1].T_world_cam)
    # The same survey as JSON gives the same rig file.
    survey_json = tmp_path / "holder.json"
    survey_json.write_text(json.dumps({"T_nav_board": T_nav_board.tolist(), "sigma_m": 5e-4, "sigma_deg": 0.05}))
    again = _calibrate(folder, tmp_path / "again", "--world-view", chosen_view, "--T-nav-board", str(survey_json))
    assert np.array_equal(again.rig.T_nav_world, T_nav_board)
    assert np.allclose(again.rig.sigma_T_nav_world, expected_sigma)
    cv2 = pytest.importorskip("cv2")
    fs = cv2.FileStorage(str(registered.out / "cams.yaml"), cv2.FILE_STORAGE_READ)
    assert np.array_equal(fs.getNode("T_nav_world").mat(), T_nav_board)
    assert fs.getNode("world_frame_view").string() == chosen_view
    assert np.allclose(fs.getNode("sigma_T_nav_world").mat().ravel(), expected_sigma)


@pytest.mark.parametrize(
    "view, message",
    [
        ("99", "no board view with that number among the images"),
        ("-1", "not a board view number or an image name"),
        ("cam9_04", "no such image among the calibration images"),
        ("cam1_99.pgm", "no such image among the calibration images"),
        ("14", "the board of view 14 was not detected in any camera's image"),
        ("cam1_13", "the board of view 13 was not detected by camera(s) cam3 (only by cam1, cam2)"),
    ],
)
def test_bad_world_views_are_one_line_input_errors(rendered_rig, view, message, tmp_path):
    result = run("--images", str(rendered_rig[0]), *WORLD_ARGS, "--stereo", "--world-view", view,
                 "--out", str(tmp_path / "c.yaml"))
    assert isinstance(result.exception, InputError), result.output
    text = str(result.exception)
    assert text.startswith("--world-view:") and message in text and f"(got {view!r})" in text and "\n" not in text
    assert not (tmp_path / "c.yaml").exists()


@pytest.mark.parametrize(
    "args, where, message",
    [
        (["--world-view", "04"], "--world-view", "needs --stereo"),
        (["--T-nav-board", "nav.yaml"], "--T-nav-board", "needs --stereo"),
        (["--stereo", "--T-nav-board", "nav.yaml"], "--T-nav-board", "needs --world-view"),
        (["--stereo", "--world-view", "04", "--board", "7x5"], "--board", "looks the same turned by 180 degrees"),
        (["--stereo", "--world-view", "04", "--T-nav-board", "/nonexistent/nav.yaml"], "--T-nav-board",
         "file does not exist"),
    ],
)
def test_world_frame_combinations_that_make_no_sense_are_refused(args, where, message, tmp_path):
    result = run("--images", str(tmp_path), "--square", "30mm", *args, "--out", str(tmp_path / "c.yaml"))
    assert isinstance(result.exception, InputError), result.output
    text = str(result.exception)
    assert text.startswith(f"{where}:") and message in text and "(got '" in text and "\n" not in text


_GOOD = [[0.0, 1.0, 0.0, 0.5], [1.0, 0.0, 0.0, 0.25], [0.0, 0.0, -1.0, 0.03], [0.0, 0.0, 0.0, 1.0]]


@pytest.mark.parametrize(
    "content, field, message",
    [
        ({"T_nav_board": _GOOD[:3]}, "T_nav_board", "must be a 4x4 matrix given as 4 rows of 4 numbers"),
        ({"T_nav_board": [row[:3] for row in _GOOD]}, "T_nav_board", "must be a 4x4 matrix"),
        ({"T_nav_board": sum(_GOOD, [])}, "T_nav_board", "must be a 4x4 matrix"),
        ({"T_nav_board": [[1.00001, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}, "T_nav_board",
         "rotation block is not orthonormal"),
        ({"T_nav_board": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, -1, 0], [0, 0, 0, 1]]}, "T_nav_board", "determinant −1"),
        ({"T_nav_board": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1]]}, "T_nav_board",
         "last row must be [0, 0, 0, 1]"),
        ({"T_nav_board": [[1, 0, 0, "x"], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}, "T_nav_board[0][3]",
         "must be a number"),
        ({"T_nav_board": [[1, 0, 0, float("nan")], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}, "T_nav_board[0][3]",
         "must be finite"),
        ({"sigma_m": 0.001}, "", "missing field T_nav_board"),
        ({"T_nav_board": _GOOD, "sigma_mm": 0.5}, "", "unknown field(s) sigma_mm"),
        ({"T_nav_board": _GOOD, "sigma_m": 0.001}, "sigma_deg", "sigma_m is given without sigma_deg"),
        ({"T_nav_board": _GOOD, "sigma_m": -0.001, "sigma_deg": 0.1}, "sigma_m", "must be >= 0"),
        ([1, 2, 3], "", "must be a mapping"),
    ],
)
def test_bad_T_nav_board_files_are_one_line_input_errors(content, field, message, tmp_path):
    import yaml

    from tiptrack.vision_calibration.world_frame import load_nav_board

    path = tmp_path / "nav.yaml"
    path.write_text(yaml.safe_dump(content))
    with pytest.raises(InputError) as error:
        load_nav_board(path)
    text = str(error.value)
    assert text.startswith(f"{path}: {field}" if field else f"{path}:") and message in text and "\n" not in text


def test_T_nav_board_file_accepts_yaml_exponents_and_reads_json_as_json(tmp_path):
    from tiptrack.vision_calibration.world_frame import load_nav_board

    (tmp_path / "nav.yaml").write_text("T_nav_board: " + json.dumps(_GOOD) + "\nsigma_m: 5e-4\nsigma_deg: 1e-1\n")
    survey = load_nav_board(tmp_path / "nav.yaml")  # YAML 1.1 reads 5e-4 as a string; it is taken as a number
    assert np.array_equal(survey.T_nav_board, _GOOD) and survey.sigma_m == 5e-4
    assert survey.sigma_rad == pytest.approx(np.radians(0.1))
    (tmp_path / "nav.json").write_text('{"T_nav_board": ' + json.dumps(_GOOD) + "}")
    survey = load_nav_board(tmp_path / "nav.json")
    assert survey.sigma_T is None
    (tmp_path / "bad.json").write_text('{"T_nav_board": [1, 2,}')
    with pytest.raises(InputError, match=r"bad.json: not valid JSON"):
        load_nav_board(tmp_path / "bad.json")


def test_world_view_numbers_compare_as_integers_and_refuse_ambiguity():
    from tiptrack.vision_calibration.images import ImageSet
    from tiptrack.vision_calibration.world_frame import resolve_world_view

    images = ImageSet({"left": {"07": Path("left07.png"), "7": Path("left7.png"), "10": Path("left10.png")}})
    assert resolve_world_view("10", images) == "10" and resolve_world_view("010", images) == "10"
    assert resolve_world_view("07", images) == "07" and resolve_world_view("left7", images) == "7"
    with pytest.raises(InputError, match="ambiguous: board views 07, 7"):
        resolve_world_view("007", images)
