"""calibrate-cameras on the real stereo set (issue 3 acceptance 2) and its input errors.

The real photographs are read from $TIPTRACK_STEREO_REAL or shared/data/stereo-real beside the checkout (or above
it); the tests skip only if they are absent.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from tiptrack.commands.calibrate_cameras import register
from tiptrack.errors import InputError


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
