"""``tiptrack allan``: Allan-deviation read-outs of an ``imu-sim`` (or recorded) HDF5 file."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Optional

import typer

from tiptrack.h5io import read_rate_samples
from tiptrack.outputs import prepare_output


def _print_table(results: list[Any], source: str) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"Allan read-outs: {source}")
    for column in ("sensor", "axis", "white noise", "bias instability", "at tau", "rate random walk"):
        table.add_column(column, justify="right" if column not in ("sensor", "axis") else "left")
    for result in results:
        units = result.units
        for r in result.readouts:
            rrw = (f"{r.rate_random_walk_eng:.3g} {units['rate_random_walk']}" if r.rate_random_walk_resolved
                   else "not resolved")
            table.add_row(result.sensor, r.axis, f"{r.white_noise_density_eng:.4g} {units['white_noise_density']}",
                          f"{r.bias_instability_eng:.4g} {units['bias_instability']}",
                          f"{r.bias_instability_tau_s:.0f} s", rrw)
    Console().print(table)


def run_allan(path: Path, json_path: Optional[Path], plot_path: Optional[Path]) -> dict[str, Any]:
    from tiptrack.allan_analysis import analyse, plot, to_json_dict

    json_path = prepare_output(json_path, "--json")
    plot_path = prepare_output(plot_path, "--plot")
    gyro, accel, rate, spec = read_rate_samples(path)
    results = [analyse("gyro", gyro, rate), analyse("accel", accel, rate)]
    _print_table(results, str(path))
    report = to_json_dict(results, str(path), rate, spec)
    if json_path is not None:
        json_path.write_text(json.dumps(report, indent=1))
    if plot_path is not None:
        plot(results, plot_path, f"{path.name} ({spec or 'unknown spec'}, {rate:g} Hz, {gyro.shape[0]} samples)")
    return report


def register(app: typer.Typer) -> None:
    """Add this command to the CLI."""

    @app.command("allan")
    def allan(
        imu_file: Path = typer.Argument(..., help="HDF5 with /imu/gyro (N×3 rad/s), /imu/accel (N×3 m/s²)"),
        json_out: Optional[Path] = typer.Option(None, "--json", help="write read-outs and ADEV curves here"),
        plot_out: Optional[Path] = typer.Option(None, "--plot", help="write a log-log ADEV plot (PNG) here"),
    ) -> None:
        """Overlapping Allan deviation: ARW/VRW at 1 s, bias instability (min/0.664), rate random walk."""
        run_allan(imu_file, json_out, plot_out)
