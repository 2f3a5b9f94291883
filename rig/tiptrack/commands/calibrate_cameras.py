"""``tiptrack calibrate-cameras``: chessboard calibration of one camera, a stereo pair or an N-camera rig."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

from tiptrack.errors import InputError

HELP = """Calibrate cameras from chessboard photographs.

Image naming: all images in one folder as <camera><NN>.<ext> (png, jpg, bmp, tif, pgm), e.g. left01.jpg and
right01.jpg, or cam1_07.png ... cam4_07.png. <camera> names the camera; NN numbers the board pose, and images
with the same NN were taken at the same instant. Cameras are ordered by name; name them so that neighbours are
adjacent (pairwise stereo runs on neighbours).

Without --stereo each camera is calibrated alone (Zhang). With --stereo neighbours are stereo-calibrated
(thesis 3.1.4), then one bundle adjustment refines all intrinsics, camera poses and board poses.

World frame (--stereo only): by default the board pose seen by all cameras with the best fit (thesis 3.1.5;
reported as world_frame_view), and T_nav_world is the identity. --world-view N makes the board of view N the
world frame instead: views are numbered by the NN of the file names (cam1_07.png is view 07; 7, 07 and the stem
cam1_07 all name it), and every camera must have detected that board. Board frame: origin at the first inner
corner, x along a row (corner 0 to 1), y along a column (corner 0 to the first corner of the next row), z = x
cross y into the board, m. --T-nav-board FILE (needs --world-view) gives that board's surveyed pose in the
navigation frame (YAML/JSON: T_nav_board 4x4 rows in m, optional sigma_m and sigma_deg); the rig then carries
T_nav_world = T_nav_board. The Kalibr camchain has no world frame and is the same either way."""


# Rich re-wraps help text: keep each paragraph on one line.
_HELP_TEXT = "\n\n".join(" ".join(paragraph.split()) for paragraph in HELP.split("\n\n"))


def register(app: typer.Typer) -> None:
    app.command("calibrate-cameras", help=_HELP_TEXT)(calibrate_cameras)


def calibrate_cameras(
    images: Path = typer.Option(..., "--images", help="folder of <camera><NN> images"),
    board: str = typer.Option("9x6", "--board", help="inner corners COLSxROWS"),
    square: str = typer.Option(..., "--square", help="square edge, e.g. 24mm"),
    stereo: bool = typer.Option(False, "--stereo", help="calibrate extrinsics: pairwise stereo + joint bundle adjustment"),
    out: Path = typer.Option(Path("cams.yaml"), "--out", help="OpenCV FileStorage YAML"),
    json_path: Path | None = typer.Option(None, "--json", help="summary JSON"),
    kalibr: Path | None = typer.Option(None, "--kalibr", help="also write a Kalibr camchain.yaml"),
    fix_k3: bool = typer.Option(False, "--fix-k3", help="hold k3 = 0 (thesis / Kalibr 4-coefficient model)"),
    huber: float = typer.Option(0.0, "--huber", help="Huber loss threshold in px for the bundle adjustment (0 = off)"),
    world_view: str | None = typer.Option(
        None, "--world-view", metavar="N",
        help="board view whose board frame becomes the world frame: the NN of the file names (7 = 07) or an image "
             "stem (cam1_07); default: the best-fitting view seen by all cameras. Needs --stereo"),
    nav_board: Path | None = typer.Option(
        None, "--T-nav-board", metavar="FILE",
        help="YAML/JSON with T_nav_board (4x4, rows, m) of the --world-view board in the navigation frame, optional "
             "sigma_m, sigma_deg; written as T_nav_world. Needs --world-view"),
) -> None:
    from tiptrack.vision_calibration.board import BoardSpec
    from tiptrack.vision_calibration.images import discover_images
    from tiptrack.vision_calibration.kalibr import write_camchain
    from tiptrack.vision_calibration.opencv_yaml import write_rig_yaml
    from tiptrack.vision_calibration.pipeline import calibrate, detect_all
    from tiptrack.vision_calibration.summary import rig_file, write_summary
    from tiptrack.vision_calibration.world_frame import (board_is_symmetric, check_world_view_detected,
                                                         load_nav_board, register_to_nav, resolve_world_view)

    spec = BoardSpec.parse(board, square)
    if world_view is not None and not stereo:
        raise InputError("needs --stereo: without it no camera poses are estimated, so there is no world frame",
                         where="--world-view", value=world_view)
    if nav_board is not None and not stereo:
        raise InputError("needs --stereo: without it no camera poses are estimated, so there is no world frame",
                         where="--T-nav-board", value=str(nav_board))
    if nav_board is not None and world_view is None:
        raise InputError("needs --world-view naming the view of the surveyed board (the default world view is "
                         "chosen by fit and is not in general the surveyed board)", where="--T-nav-board",
                         value=str(nav_board))
    if world_view is not None and board_is_symmetric(spec):
        raise InputError(f"a {spec.inner_cols}x{spec.inner_rows} board looks the same turned by 180 degrees, so its "
                         f"first inner corner is not a fixed physical point and cannot define the world frame of "
                         f"--world-view; use a board whose inner-corner counts differ in parity (e.g. 9x6)",
                         where="--board", value=board)
    survey = load_nav_board(nav_board) if nav_board is not None else None
    found = discover_images(images)
    world_view_id = resolve_world_view(world_view, found) if world_view is not None else None
    console = Console(stderr=True)
    total = sum(len(v) for v in found.cameras.values())
    with Progress(TextColumn("detecting corners"), BarColumn(), MofNCompleteColumn(), TextColumn("{task.description}"),
                  TimeRemainingColumn(), console=console, transient=True) as progress:
        task = progress.add_task("", total=total)
        detections, rejected, sizes = detect_all(found, spec, lambda name: progress.update(task, advance=1, description=name))
    for r in rejected:
        console.print(f"[yellow]rejected[/yellow] {r.image}: {r.reason}")
    if all(not views for views in detections.values()):
        raise InputError(f"no {spec.inner_cols}x{spec.inner_rows} chessboard detected in any image", where=str(images))
    if world_view_id is not None:
        check_world_view_detected(world_view_id, world_view, detections)
    outcome = calibrate(detections, sizes, spec, rejected, stereo=stereo, fix_k3=fix_k3, huber_px=huber,
                        world_view=world_view_id)
    if survey is not None:
        register_to_nav(outcome, survey)
    rig = rig_file(outcome)
    write_rig_yaml(out, rig)
    if json_path:
        write_summary(json_path, outcome)
    if kalibr:
        write_camchain(kalibr, rig)
    for camera in outcome.cameras:
        typer.echo(f"{camera.name}: {camera.view_count} views, rms {camera.rms_px:.3f} px, "
                   f"fx {camera.K[0, 0]:.2f} fy {camera.K[1, 1]:.2f} px"
                   + (f", joint rms {camera.rms_px_joint:.3f} px" if camera.rms_px_joint is not None else ""))
    for pair in outcome.bundle_stereo:
        typer.echo(f"{pair.left}-{pair.right}: baseline {pair.baseline_m * 1e3:.2f} mm, rotation {pair.rotation_deg:.3f} deg")
    if outcome.world_view is not None:
        typer.echo(f"world: board of view {outcome.world_view} ({outcome.world_view_chosen_by}); T_nav_world: "
                   + (f"T_nav_board from {survey.source}" if survey is not None else "identity"))
    typer.echo(f"wrote {out}" + (f", {json_path}" if json_path else "") + (f", {kalibr}" if kalibr else ""))
