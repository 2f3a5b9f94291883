"""``tiptrack sim-trial-study``: a Monte-Carlo study of the simulated trial — N trials with seeds spawned from
one root seed, in process, on a local Dask cluster or on a running one, and the distribution of the figures
(:mod:`tiptrack.studies.sim_trial_study`, docs/studies.md). With ``--db URL --study NAME`` each trial is stored in
the results database as it finishes, and the study run again resumes (:mod:`tiptrack.studies.study_store`)."""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Optional

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table

from tiptrack.outputs import prepare_output
from tiptrack.sim_trial import CAMERA_COUNT, DETECTORS, FILTERS, RIGS, TRAJECTORIES, SimTrialSettings, parse_occlusion
from tiptrack.errors import InputError
from tiptrack.studies.sim_trial_study import KIND, SimTrialStudy, run_study, settings_json, study_json
from tiptrack.units import parse_duration

log = logging.getLogger(__name__)


def _print_summary(study: SimTrialStudy, console: Console) -> None:
    s = study.settings
    table = Table(title=f"sim-trial-study: {s.filter} on {s.trajectory}, {s.rig} rig, {s.camera_fps:g} fps, "
                        f"{s.duration_s:g} s, {len(study.outcomes)} runs, root seed {study.root_seed}")
    for column in ("figure", "n", "mean", "std", "p5", "p50", "p95", "max"):
        table.add_column(column, justify="left" if column == "figure" else "right")

    def fmt(value: Optional[float]) -> str:
        return "n/a" if value is None else format(value, ".4g")

    for key, summary in study.summary().items():
        table.add_row(key, str(summary.n), fmt(summary.mean), fmt(summary.std), fmt(summary.p5), fmt(summary.p50),
                      fmt(summary.p95), fmt(summary.max))
    console.print(table)
    for outcome in study.failed:
        console.print(f"trial {outcome.index} (sim-trial --seed {outcome.seed.value}) failed: {outcome.error}")


def register(app: typer.Typer) -> None:
    """Add this command to the CLI."""

    @app.command("sim-trial-study")
    def sim_trial_study(
        runs: int = typer.Option(..., "--runs", help="number of trials"),
        root_seed: int = typer.Option(..., "--root-seed", help="root of the trials' seeds (SeedSequence spawn)"),
        workers: Optional[int] = typer.Option(
            None, "--workers", help="local Dask worker processes (default: one per core); 0 or 1 runs in process"),
        scheduler: Optional[str] = typer.Option(
            None, "--scheduler", help="address of a running Dask scheduler, e.g. tcp://host:8786"),
        rig: str = typer.Option("thesis", "--rig", help=f"camera rig preset: {', '.join(RIGS)}"),
        camera_fps: float = typer.Option(16.0, "--camera-fps", help="camera frame rate (frame sets per second)"),
        filter_name: str = typer.Option("eskf", "--filter", help=f"estimator: {', '.join(FILTERS)}"),
        trajectory: str = typer.Option("hand-3d", "--trajectory", help=f"motion: {' | '.join(TRAJECTORIES)}"),
        duration: str = typer.Option("60", "--duration", help="run length of each trial: 60, 90s, 2min"),
        occlude: list[str] = typer.Option([], "--occlude",
                                          help="camN:START-ENDs, camera N sees nothing then (repeatable)"),
        detector: str = typer.Option("subpixel", "--detector", help=f"marker detector: {', '.join(DETECTORS)}"),
        camera_latency: float = typer.Option(0.03, "--camera-latency", help="fix delivery after mid-exposure, s"),
        calibration_scale_error: float = typer.Option(
            0.0, "--calibration-scale-error",
            help="a corrupted IMU calibration: scale error left in both triads (0.01 = 1 %)"),
        json_path: Optional[Path] = typer.Option(None, "--json",
                                                 help="write the summary and every trial's seed and figures here"),
        db: Optional[str] = typer.Option(
            None, "--db", help="results database URL (e.g. sqlite:///out/studies.sqlite) to store each trial in as it "
                               "finishes; needs --study (default: none, nothing stored)"),
        study_name: Optional[str] = typer.Option(
            None, "--study", help="the study's name in --db: run again, it runs only the trials not yet finished "
                                  "(failed ones are stored as failed and run again); the same name with another "
                                  "root seed or other settings is refused"),
    ) -> None:
        """Monte-Carlo study of sim-trial: run N trials, each seeded by its child of SeedSequence(--root-seed),
        in process or on Dask, and report the mean, standard deviation and percentiles of the tip and attitude
        errors and the other figures. A trial's seed reproduces it alone with `tiptrack sim-trial --seed`.
        With --db URL --study NAME every trial is stored as it finishes and an interrupted study resumes: run
        again, it runs only the trials not yet finished (a failed trial is stored as failed and run again), and
        the summary and --json cover every trial, the finished ones read back from the database."""
        cameras = CAMERA_COUNT.get(rig, 0)
        settings = SimTrialSettings(
            rig=rig, camera_fps=camera_fps, filter=filter_name, trajectory=trajectory,
            duration_s=parse_duration(duration, where="--duration"),
            occlusions=tuple(parse_occlusion(o, cameras) for o in occlude) if cameras else (),
            detector=detector, camera_latency_s=camera_latency, calibration_scale_error=calibration_scale_error)
        settings.validate()
        if (db is None) != (study_name is None):
            raise InputError("--db and --study go together (a study is stored under its name in a database)",
                             where="--study" if db is not None else "--db")
        json_path = prepare_output(json_path, "--json")
        console = Console(stderr=True)
        store = None
        if db is not None and study_name is not None:
            from tiptrack.studies.study_store import open_study

            if runs < 1:
                raise InputError("must be at least 1", where="--runs", value=runs)
            store = open_study(db, study_name, KIND, root_seed, settings_json(settings))
        try:
            with Progress(TextColumn("sim-trial-study"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                          console=console, transient=True) as bar:
                task = bar.add_task("trials", total=runs)
                study = run_study(settings, runs, root_seed, workers=workers, scheduler=scheduler, store=store,
                                  progress=lambda done, total: bar.update(task, completed=done, total=total))
        finally:
            if store is not None:
                store.close()
        _print_summary(study, Console())
        if json_path is not None:
            json_path.write_text(json.dumps(study_json(study), indent=2) + "\n")
            console.print(f"wrote {json_path}")
        if study.failed:
            log.warning("%d of %d trials failed", len(study.failed), len(study.outcomes))
            raise typer.Exit(code=1)


