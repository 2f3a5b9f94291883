"""``tiptrack table8-study``: the thesis' Table 8 against the truth on the study engine — every trajectory x camera
rate cell, N trials each with its seed spawned from one root seed, the six filters on each trial's same inputs,
in process, on a local Dask cluster or on a running one (:mod:`tiptrack.studies.table8_study`, docs/studies.md).
With ``--db URL --study NAME`` each trial is stored as it finishes and the table run again resumes."""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path
from typing import Optional

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

from tiptrack.errors import InputError
from tiptrack.outputs import prepare_output
from tiptrack.sim_trial import TRAJECTORIES
from tiptrack.studies.table8_study import KIND, Table8Settings, markdown, run_table8, settings_json
from tiptrack.units import parse_duration

log = logging.getLogger(__name__)


def _rates(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(part) for part in text.split(","))
    except ValueError:
        raise InputError("comma-separated frame rates, e.g. 20,16,10,5", where="--rates", value=text) from None


def register(app: typer.Typer) -> None:
    """Add this command to the CLI."""

    @app.command("table8-study")
    def table8_study(
        root_seed: int = typer.Option(..., "--root-seed", help="root of the trials' seeds (SeedSequence spawn)"),
        seeds: int = typer.Option(20, "--seeds", help="trials per cell (trajectory x camera rate)"),
        rates: str = typer.Option("20,16,10,5", "--rates", help="camera rates of the rows, frame sets per second"),
        trajectories: str = typer.Option(",".join(TRAJECTORIES), "--trajectories",
                                         help=f"comma-separated: {', '.join(TRAJECTORIES)}"),
        duration: str = typer.Option("60", "--duration", help="run length of each trial: 60, 90s, 2min"),
        on_time: bool = typer.Option(True, "--on-time/--no-on-time",
                                     help="also the ESKF with every fix on time (renders each world twice)"),
        workers: Optional[int] = typer.Option(
            None, "--workers", help="local Dask worker processes (default: one per core); 0 or 1 runs in process"),
        scheduler: Optional[str] = typer.Option(
            None, "--scheduler", help="address of a running Dask scheduler, e.g. tcp://host:8786"),
        out: Optional[Path] = typer.Option(None, "--out", help="write the table as Markdown here"),
        json_path: Optional[Path] = typer.Option(None, "--json", help="write every trial's seed and figures here"),
        db: Optional[str] = typer.Option(
            None, "--db", help="results database URL to store each trial in as it finishes; needs --study"),
        study_name: Optional[str] = typer.Option(
            None, "--study", help="the study's name in --db: run again, it runs only the trials not yet finished"),
    ) -> None:
        """The thesis' Table 8 against the truth: per trajectory and camera rate, --seeds simulated trials (each
        seeded by its child of SeedSequence(--root-seed)), the modified, switch, continuous, ESKF, vision-only and
        SDINS-only filters on each trial's same inputs; the median and inter-quartile range of the tip and attitude
        RMS per cell, and the ESKF's detail, as Markdown (--out). The trials run in process or on Dask; with
        --db URL --study NAME an interrupted table resumes without repeating finished trials."""
        settings = Table8Settings(trajectories=tuple(t.strip() for t in trajectories.split(",") if t.strip()),
                                  rates_fps=_rates(rates), seeds_per_cell=seeds,
                                  duration_s=parse_duration(duration, where="--duration"), on_time=on_time)
        settings.validate()
        if (db is None) != (study_name is None):
            raise InputError("--db and --study go together (a study is stored under its name in a database)",
                             where="--study" if db is not None else "--db")
        out = prepare_output(out, "--out")
        json_path = prepare_output(json_path, "--json")
        console = Console(stderr=True)
        store = None
        if db is not None and study_name is not None:
            from tiptrack.studies.study_store import open_study

            store = open_study(db, study_name, KIND, root_seed, settings_json(settings))
        total = len(settings.cells())
        start = time.monotonic()
        try:
            with Progress(TextColumn("table8-study"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                          console=console, transient=True) as bar:
                task = bar.add_task("trials", total=total)
                study = run_table8(settings, root_seed, workers=workers, scheduler=scheduler, store=store,
                                   progress=lambda done, of: bar.update(task, completed=done, total=of))
        finally:
            if store is not None:
                store.close()
        wall = time.monotonic() - start
        if scheduler:
            where = f"on the Dask scheduler {scheduler}"
        elif workers in (0, 1):
            where = "in process"
        elif workers is None:
            where = "on a local Dask cluster, one worker per core"
        else:
            where = f"on a local Dask cluster of {workers} workers"
        command = (f"tiptrack table8-study --root-seed {root_seed} --seeds {seeds} --rates {rates} "
                   f"--trajectories {trajectories} --duration {duration}" + ("" if on_time else " --no-on-time"))
        text = markdown(study, command + (f" --out {out}" if out else ""), wall, where)
        if out is not None:
            out.write_text(text)
            console.print(f"wrote {out}")
        else:
            typer.echo(text)
        if json_path is not None:
            cells = study.cells
            json_path.write_text(json.dumps({
                "command": "table8-study", "root_seed": root_seed, "settings": settings_json(settings),
                "trials": [{"index": o.index, "seed": o.seed.value, "trajectory": cells[o.index].trajectory,
                            "camera_fps": cells[o.index].camera_fps, "ok": o.ok, "value": o.value, "error": o.error}
                           for o in study.outcomes]}, indent=1) + "\n")
            console.print(f"wrote {json_path}")
        if study.failed:
            log.warning("%d of %d trials failed", len(study.failed), len(study.outcomes))
            raise typer.Exit(code=1)
