"""``tiptrack imu-sim``: synthesize an IMU recording (exact increments from a trajectory, then the IMU error
model on top) and write it to HDF5 (layout in :mod:`tiptrack.h5io`).

Seeds: see :mod:`tiptrack.synthesis`; the whole file is deterministic for a seed.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

from tiptrack.errors import InputError
from tiptrack.h5io import ImuRecordingWriter
from tiptrack.outputs import prepare_output
from tiptrack.synthesis import (
    DEFAULT_LEVER_ARM_M,
    SubSeeds,
    build_trajectory,
    parse_lever_arm,
    parse_trajectory_option,
)
from tiptrack.units import parse_duration

BIAS_BLOCK = 1000  # samples between recorded true-bias epochs


@dataclass(frozen=True)
class ImuSimSettings:
    spec: str
    trajectory: str
    duration_s: float
    rate_hz: float
    seed: int
    out: Path
    case_temperature_c: float = 25.0
    lever_arm_m: tuple[float, float, float] = DEFAULT_LEVER_ARM_M
    errors: bool = True
    chunk: int = 100_000
    earth_rate: bool = False
    latitude_deg: float = 0.0
    trajectory_options: tuple[tuple[str, Any], ...] = ()


def _parameters_json(model: Any) -> str:
    def plain(value: Any) -> Any:
        if isinstance(value, dict):
            return {k: plain(v) for k, v in value.items()}
        if isinstance(value, np.ndarray):
            return value.tolist()
        return value

    return json.dumps(plain(model.parameters.to_dict()))


def validate(settings: ImuSimSettings) -> None:
    if not settings.rate_hz > 0:
        raise InputError("must be positive", where="--rate", value=settings.rate_hz)
    if settings.chunk < 1:
        raise InputError("must be at least 1", where="--chunk", value=settings.chunk)
    if round(settings.duration_s * settings.rate_hz) < 1:
        raise InputError("shorter than one sample at this rate", where="--duration", value=settings.duration_s)
    if not -90.0 <= settings.latitude_deg <= 90.0:
        raise InputError("must lie in [-90, 90] degrees", where="--latitude", value=settings.latitude_deg)
    prepare_output(settings.out, "--out")


def run_imu_sim(settings: ImuSimSettings, console: Console | None = None) -> int:
    """Generate the recording; returns the number of samples written."""
    from tiptrack import _core as core
    from tiptrack.imu_specs import load_spec

    validate(settings)
    seeds = SubSeeds.from_seed(settings.seed)
    spec = load_spec(settings.spec)  # validates the name even with --no-errors
    trajectory = build_trajectory(
        core,
        settings.trajectory,
        duration_s=settings.duration_s,
        lever_arm_m=settings.lever_arm_m,
        options=settings.trajectory_options,
        seed=seeds.trajectory,
    )
    model = None
    jitter_sigma_s = 0.0
    if settings.errors:
        parameters = core.draw_imu_parameters(spec, seeds.parameters)
        model = core.ImuErrorModel(spec, parameters, core.ErrorSwitches.all_on(), seeds.noise)
        jitter_sigma_s = float(model.sample_jitter_sigma)
    synthesizer = core.ImuSynthesizer(
        trajectory,
        rate_hz=settings.rate_hz,
        tip_offset_b=np.array(settings.lever_arm_m),
        earth_rate=settings.earth_rate,
        latitude_rad=np.radians(settings.latitude_deg),
        jitter_sigma_s=jitter_sigma_s,
        seed=seeds.jitter,
    )
    total = int(round(settings.duration_s * settings.rate_hz))
    attributes: dict[str, Any] = {
        "rate_hz": settings.rate_hz,
        "spec": str(spec.name),
        "seed": settings.seed,
        "trajectory": settings.trajectory,
        "duration_s": total / settings.rate_hz,
        "samples": total,
        "lever_arm_m": np.array(settings.lever_arm_m),
        "case_temperature_c": settings.case_temperature_c,
        "errors": settings.errors,
        "earth_rate": settings.earth_rate,
        "latitude_deg": settings.latitude_deg,
        "jitter_sigma_s": jitter_sigma_s,
        "sub_seeds_json": json.dumps(seeds.__dict__),
        "trajectory_options_json": json.dumps(
            {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in settings.trajectory_options}
        ),
        "unit_parameters_json": _parameters_json(model) if model is not None else "",
    }
    console = console or Console(stderr=True)
    columns = (TextColumn("imu-sim"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn())
    with ImuRecordingWriter(settings.out, attributes) as writer, Progress(*columns, console=console) as progress:
        task = progress.add_task("samples", total=total)
        for k0 in range(1, total + 1, settings.chunk):
            n = min(settings.chunk, total + 1 - k0)
            exact = synthesizer.increments(k0, n)
            truth = synthesizer.truth(k0, n)
            dt = exact["dt"]
            if model is None:
                dtheta, dvel = exact["dtheta"], exact["dvel"]
                temp = np.full(n, settings.case_temperature_c)
            else:
                dtheta, dvel, temp = _measure(model, exact, settings.case_temperature_c, writer)
            writer.append(
                "imu",
                t=exact["t"],
                t_ns=exact["t_ns"],
                dt=dt,
                dtheta=dtheta,
                dvel=dvel,
                gyro=dtheta / dt[:, None],
                accel=dvel / dt[:, None],
                temp=temp,
            )
            writer.append(
                "truth",
                t=exact["t"],
                dtheta=exact["dtheta"],
                dvel=exact["dvel"],
                tip_position=truth["tip_position"],
                tip_velocity=truth["tip_velocity"],
                tip_acceleration=truth["tip_acceleration"],
                q_nb=truth["tip_q_nb"],
                omega_b=truth["tip_omega_b"],
                omega_dot_b=truth["tip_omega_dot_b"],
                imu_position=truth["imu_position"],
                imu_velocity=truth["imu_velocity"],
                imu_acceleration=truth["imu_acceleration"],
            )
            progress.advance(task, n)
    return total


def _measure(
    model: Any, exact: dict[str, np.ndarray], case_temperature_c: float, writer: ImuRecordingWriter
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Apply the error model in blocks of BIAS_BLOCK samples, recording the true biases at each block end."""
    n = exact["t"].shape[0]
    dtheta = np.empty((n, 3))
    dvel = np.empty((n, 3))
    temp = np.empty(n)
    bias_t, gyro_bias, accel_bias = [], [], []
    for start in range(0, n, BIAS_BLOCK):
        stop = min(n, start + BIAS_BLOCK)
        measured = model.measure(
            exact["dtheta"][start:stop],
            exact["dvel"][start:stop],
            exact["dt"][start:stop],
            np.full(stop - start, case_temperature_c),
        )
        dtheta[start:stop] = measured["dtheta"]
        dvel[start:stop] = measured["dvel"]
        temp[start:stop] = measured["temperature_c"]
        bias_t.append(exact["t"][stop - 1])
        gyro_bias.append(np.asarray(model.true_gyro_bias))
        accel_bias.append(np.asarray(model.true_accel_bias))
    writer.append("truth/bias", t=np.array(bias_t), gyro=np.array(gyro_bias), accel=np.array(accel_bias))
    return dtheta, dvel, temp


def register(app: typer.Typer) -> None:
    """Add this command to the CLI."""

    @app.command("imu-sim")
    def imu_sim(
        out: Path = typer.Option(..., "--out", help="HDF5 file to write"),
        spec: str = typer.Option("3dm-gx1", "--spec", help="IMU parameter set (name or YAML path)"),
        trajectory: str = typer.Option("static", "--trajectory", help="trajectory name (see tiptrack._core)"),
        duration: str = typer.Option("60", "--duration", help="run length: 60, 90s, 10min, 3h"),
        rate: float = typer.Option(100.0, "--rate", help="output rate, Hz"),
        seed: int = typer.Option(1, "--seed", help="seed of every random draw"),
        temperature: float = typer.Option(25.0, "--temperature", help="case temperature, degC"),
        lever_arm: str = typer.Option("0,0,0.15", "--lever-arm", help="tip from IMU in body axes: x,y,z (m|cm|mm)"),
        no_errors: bool = typer.Option(False, "--no-errors", help="write the exact increments (ideal IMU)"),
        earth_rate: bool = typer.Option(False, "--earth-rate", help="include Earth rotation"),
        latitude: float = typer.Option(0.0, "--latitude", help="latitude for --earth-rate, degrees"),
        chunk: int = typer.Option(100_000, "--chunk", help="samples generated per block"),
        option: list[str] = typer.Option([], "--option", help="trajectory option KEY=VALUE (SI), repeatable"),
    ) -> None:
        """Synthesize an IMU recording along a trajectory and write it to HDF5."""
        settings = ImuSimSettings(
            spec=spec,
            trajectory=trajectory,
            duration_s=parse_duration(duration, where="--duration"),
            rate_hz=rate,
            seed=seed,
            out=out,
            case_temperature_c=temperature,
            lever_arm_m=parse_lever_arm(lever_arm),
            errors=not no_errors,
            chunk=chunk,
            earth_rate=earth_rate,
            latitude_deg=latitude,
            trajectory_options=tuple(parse_trajectory_option(o) for o in option),
        )
        samples = run_imu_sim(settings)
        typer.echo(f"wrote {samples} samples to {out}")
