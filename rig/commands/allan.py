"""``tiptrack allan``: Allan-deviation read-outs of an ``imu-sim`` (or recorded) HDF5 file."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Optional

import numpy as np
import typer

from tiptrack.errors import InputError


def _attribute(group: Any, names: tuple[str, ...]) -> Any:
    for name in names:
        if name in group.attrs:
            value = group.attrs[name]
            return value.decode() if isinstance(value, bytes) else value
    return None


def read_imu_h5(path: Path) -> tuple[np.ndarray, np.ndarray, float, Optional[str]]:
    """(gyro N×3 rad/s, accel N×3 m/s², rate Hz, spec name) from /imu/{t,gyro,accel}; InputError on bad input."""
    import h5py

    if not path.is_file():
        raise InputError("file not found", where=str(path))
    try:
        handle = h5py.File(path, "r")
    except OSError:
        raise InputError("not an HDF5 file", where=str(path)) from None
    with handle:
        arrays = {}
        for name in ("gyro", "accel"):
            key = f"imu/{name}"
            if key not in handle or not isinstance(handle[key], h5py.Dataset):
                raise InputError(f"missing dataset /{key}", where=str(path))
            data = np.asarray(handle[key][...], dtype=float)
            if data.ndim != 2 or data.shape[1] != 3 or data.shape[0] < 3:
                raise InputError(f"/{key} must be N×3 with N ≥ 3", where=str(path), value=data.shape)
            if not np.all(np.isfinite(data)):
                raise InputError(f"/{key} holds non-finite values", where=str(path))
            arrays[name] = data
        if arrays["gyro"].shape != arrays["accel"].shape:
            raise InputError("/imu/gyro and /imu/accel differ in shape", where=str(path))
        groups = [handle["imu"], handle]
        rate = next((r for g in groups if (r := _attribute(g, ("rate_hz", "sample_rate_hz"))) is not None), None)
        if rate is None and "imu/t" in handle:
            t = np.asarray(handle["imu/t"][...], dtype=float)
            if t.size >= 2 and np.all(np.diff(t) > 0):
                rate = 1.0 / float(np.median(np.diff(t)))
        if rate is None or not float(rate) > 0:
            raise InputError("no positive 'rate_hz' attribute and no usable /imu/t", where=str(path))
        spec = next((s for g in groups if (s := _attribute(g, ("spec", "spec_name", "imu_spec"))) is not None), None)
    return arrays["gyro"], arrays["accel"], float(rate), None if spec is None else str(spec)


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

    gyro, accel, rate, spec = read_imu_h5(path)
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
