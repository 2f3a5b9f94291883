"""The ``tiptrack`` command line. Each sub-command lives in its own module under ``tiptrack.commands``."""

from __future__ import annotations

import sys

import typer

from tiptrack import __version__
from tiptrack.commands import allan, calibrate_cameras, emulate, imu_sim, nav_sim, sim_trial
from tiptrack.commands import export_raw
from tiptrack.commands import sim_trial_study
from tiptrack.commands import table8_study
from tiptrack.commands import results as results_command
from tiptrack.commands import limits as limits_command
from tiptrack.commands import msa as msa_command
from tiptrack.commands import run as run_command
from tiptrack.commands import station as station_command
from tiptrack.errors import TipTrackError
from tiptrack.logs import console_logging

app = typer.Typer(
    name="tiptrack",
    help="TipTrack test rig: IMU simulation and analysis, strapdown navigation, camera calibration and trials.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

for command_module in (imu_sim, allan, nav_sim, calibrate_cameras, sim_trial, run_command, limits_command, emulate,
                       export_raw, results_command, msa_command, sim_trial_study, table8_study, station_command):
    command_module.register(app)


@app.command("version")
def version() -> None:
    """Print the software version."""
    typer.echo(__version__)


def main() -> None:
    """Console-script entry point: user errors become one line on stderr and exit code 2; the package's warnings
    (a device retried, timed out, refused) are written to stderr as they happen."""
    console_logging()
    try:
        app()
    except TipTrackError as error:
        typer.secho(f"error: {error}", err=True, fg=typer.colors.RED)
        sys.exit(2)


if __name__ == "__main__":
    main()
