"""``tiptrack sim-trial``: the simulated trial — render, detect, triangulate, fuse and score against the truth
(the computation is in :mod:`tiptrack.sim_trial` and the C++ core)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table

from tiptrack.outputs import prepare_output
from tiptrack.sim_trial import (CAMERA_COUNT, DETECTORS, FILTERS, RIGS, TRAJECTORIES, SimTrialResult,
                                SimTrialSettings, parse_occlusion, plot, run_sim_trial, to_json_dict)
from tiptrack.units import parse_duration


def _print_summary(result: SimTrialResult, console: Console) -> None:
    m, s = result.metrics, result.settings
    table = Table(title=f"sim-trial: {s.filter} on {s.trajectory}, {s.rig} rig, {s.camera_fps:g} fps, "
                        f"{s.duration_s:g} s, seed {s.seed}")
    table.add_column("figure")
    table.add_column("value", justify="right")

    def fmt(value: object, digits: str = ".4g") -> str:
        return "n/a" if value is None or (isinstance(value, float) and value != value) else format(value, digits)

    for label, key in (("tip RMS [mm]", "tip_rms_mm"), ("tip p95 [mm]", "tip_p95_mm"), ("tip max [mm]", "tip_max_mm"),
                       ("attitude RMS [deg]", "attitude_rms_deg"), ("output rate [Hz]", "output_rate_hz"),
                       ("NEES mean (3 dof)", "nees_mean"), ("NIS mean (3 dof)", "nis_mean"),
                       ("PCRB efficiency", "pcrb_efficiency")):
        table.add_row(label, fmt(m[key]))
    table.add_row("alarm episodes", str(len(m["alarm_episodes"])))
    table.add_row("samples > 1 mm without alarm", str(m["alarm_missed_samples"]))
    c = m["continuity"]
    table.add_row("false-alarm episodes / min of normal running", fmt(c["false_episodes_per_minute"], ".3g"))
    table.add_row("alarm share of normal running", fmt(100.0 * c["alarm_share"], ".3g") + " %")
    table.add_row("re-initializations", str(m["reinitializations"]))
    table.add_row("tip fixes / frame sets", f"{result.vision['tip_fixes']} / {result.vision['frame_sets']}")
    table.add_row("fix error RMS [mm]", fmt(result.vision["fix_error_rms_mm"]))
    console.print(table)


def register(app: typer.Typer) -> None:
    """Add this command to the CLI."""

    @app.command("sim-trial")
    def sim_trial(
        rig: str = typer.Option("thesis", "--rig", help=f"camera rig preset: {', '.join(RIGS)}"),
        camera_fps: float = typer.Option(16.0, "--camera-fps", help="camera frame rate (frame sets per second)"),
        filter_name: str = typer.Option("eskf", "--filter", help=f"estimator: {', '.join(FILTERS)}"),
        trajectory: str = typer.Option("hand-3d", "--trajectory", help=f"motion: {' | '.join(TRAJECTORIES)}"),
        duration: str = typer.Option("60", "--duration", help="run length: 60, 90s, 2min"),
        seed: int = typer.Option(1, "--seed", help="seed of the motion, the IMU unit and noise, and the images"),
        occlude: list[str] = typer.Option([], "--occlude",
                                          help="camN:START-ENDs, camera N sees nothing then (repeatable)"),
        detector: str = typer.Option("subpixel", "--detector", help=f"marker detector: {', '.join(DETECTORS)}"),
        camera_latency: float = typer.Option(0.03, "--camera-latency", help="fix delivery after mid-exposure, s"),
        calibration_scale_error: float = typer.Option(
            0.0, "--calibration-scale-error",
            help="a corrupted IMU calibration: scale error left in both triads (0.01 = 1 %)"),
        json_path: Optional[Path] = typer.Option(None, "--json", help="write the figures as JSON here"),
        plot_path: Optional[Path] = typer.Option(None, "--plot", help="write a PNG (error vs time, histogram)"),
    ) -> None:
        """Simulated trial: render every camera, detect the markers, triangulate, run the chosen filter at the
        IMU rate and report the tip and attitude errors against the truth, consistency, the PCRB efficiency and
        the integrity alarms."""
        cameras = CAMERA_COUNT.get(rig, 0)
        settings = SimTrialSettings(
            rig=rig, camera_fps=camera_fps, filter=filter_name, trajectory=trajectory,
            duration_s=parse_duration(duration, where="--duration"), seed=seed,
            occlusions=tuple(parse_occlusion(o, cameras) for o in occlude) if cameras else (),
            detector=detector, camera_latency_s=camera_latency, calibration_scale_error=calibration_scale_error)
        settings.validate()
        json_path = prepare_output(json_path, "--json")
        plot_path = prepare_output(plot_path, "--plot")
        console = Console(stderr=True)
        with Progress(TextColumn("sim-trial: rendering and detecting"), BarColumn(), TextColumn("{task.percentage:>3.0f} %"),
                      TimeRemainingColumn(), console=console, transient=True) as bar:
            task = bar.add_task("frames", total=1.0)
            result = run_sim_trial(settings, progress=lambda fraction: bar.update(task, completed=fraction))
        _print_summary(result, Console())
        if json_path is not None:
            json_path.write_text(json.dumps(to_json_dict(result), indent=2) + "\n")
            console.print(f"wrote {json_path}")
        if plot_path is not None:
            plot(result, plot_path)
            console.print(f"wrote {plot_path}")
