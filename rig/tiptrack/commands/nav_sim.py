"""``tiptrack nav-sim``: strapdown navigation alone on synthesized data; tip-error growth with and without
sensor errors (the computation is in :mod:`tiptrack.nav_sim`)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import typer
from rich.console import Console
from rich.table import Table

from tiptrack.nav_sim import CASES, CaseResult, NavSimSettings, plot, run_nav_sim, to_json_dict
from tiptrack.outputs import prepare_output
from tiptrack.synthesis import parse_lever_arm, parse_trajectory_option
from tiptrack.units import parse_duration


def _print_table(results: list[CaseResult], settings: NavSimSettings, console: Console) -> None:
    table = Table(title=f"nav-sim: {settings.trajectory}, {settings.rate_hz:g} Hz, seed {settings.seed}, "
                        f"{settings.spec} (tip error, mm)")
    for column in ("case", "t [s]", "RMS [0,t]", "max [0,t]", "at t", "attitude at t [deg]"):
        table.add_column(column, justify="right" if column != "case" else "left")
    for result in results:
        for i, c in enumerate(result.checkpoints):
            table.add_row(result.name if i == 0 else "", f"{c.t_s:g}", f"{c.tip_error_rms_m * 1e3:.4g}",
                          f"{c.tip_error_max_m * 1e3:.4g}", f"{c.tip_error_m * 1e3:.4g}",
                          f"{c.attitude_error_deg:.3g}")
    console.print(table)


def register(app: typer.Typer) -> None:
    """Add this command to the CLI."""

    @app.command("nav-sim")
    def nav_sim(
        trajectory: str = typer.Option("hand-3d", "--trajectory", help="trajectory name (as imu-sim)"),
        duration: str = typer.Option("60", "--duration", help="run length: 60, 90s, 10min"),
        rate: float = typer.Option(100.0, "--rate", help="IMU rate, Hz"),
        seed: int = typer.Option(1, "--seed", help="seed of the trajectory and of the IMU unit and its noise"),
        spec: str = typer.Option("3dm-gx1", "--spec", help="IMU parameter set for the cases with sensor errors"),
        lever_arm: str = typer.Option("0,0,0.15", "--lever-arm", help="tip from IMU in body axes: x,y,z (m|cm|mm)"),
        samples: int = typer.Option(6, "--samples", help="increments in coning/sculling terms: 2 (thesis) to 6"),
        case: list[str] = typer.Option(list(CASES), "--case", help=f"case(s) to run: {', '.join(CASES)}"),
        option: list[str] = typer.Option([], "--option", help="trajectory option KEY=VALUE (SI), repeatable"),
        json_path: Optional[Path] = typer.Option(None, "--json", help="write the figures as JSON here"),
        plot_path: Optional[Path] = typer.Option(None, "--plot", help="write a PNG of the error growth here"),
    ) -> None:
        """Run SDINS alone on a synthesized trajectory and report tip-error growth (RMS and max at 1, 10 and
        60 s) for a perfect IMU, a calibrated unit and an uncalibrated unit."""
        settings = NavSimSettings(
            trajectory=trajectory,
            duration_s=parse_duration(duration, where="--duration"),
            rate_hz=rate,
            seed=seed,
            spec=spec,
            lever_arm_m=parse_lever_arm(lever_arm),
            samples=samples,
            trajectory_options=tuple(parse_trajectory_option(o) for o in option),
            cases=tuple(case),
        )
        settings.validate()
        json_path = prepare_output(json_path, "--json")
        plot_path = prepare_output(plot_path, "--plot")
        console = Console(stderr=True)
        with console.status(f"nav-sim: {', '.join(settings.cases)} on {trajectory}"):
            results = run_nav_sim(settings)
        _print_table(results, settings, Console())
        if json_path is not None:
            json_path.write_text(json.dumps(to_json_dict(settings, results), indent=2) + "\n")
            console.print(f"wrote {json_path}")
        if plot_path is not None:
            plot(results, plot_path, f"nav-sim: {trajectory}, {rate:g} Hz, seed {seed}")
            console.print(f"wrote {plot_path}")
