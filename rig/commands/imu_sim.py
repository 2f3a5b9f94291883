"""``tiptrack imu-sim``: synthesize an IMU recording (exact increments from a trajectory, then the IMU error
model on top) and write it to HDF5 (layout in :mod:`tiptrack.h5io`).

Seeds: the one ``--seed`` is expanded (numpy SeedSequence) into independent seeds for the trajectory, the
unit's parameter draw, the model's noise and the sampling jitter, so that the streams are uncorrelated and the
whole file is deterministic for a seed.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

from tiptrack.errors import InputError
from tiptrack.h5io import ImuRecordingWriter
from tiptrack.units import parse_duration

DEFAULT_LEVER_ARM_M = (0.0, 0.0, 0.15)
BIAS_BLOCK = 1000  # samples between recorded true-bias epochs
_LENGTH_UNITS = {"": 1.0, "m": 1.0, "cm": 1e-2, "mm": 1e-3}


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


@dataclass(frozen=True)
class SubSeeds:
    trajectory: int
    parameters: int
    noise: int
    jitter: int

    @staticmethod
    def from_seed(seed: int) -> SubSeeds:
        words = np.random.SeedSequence(seed).generate_state(4, dtype=np.uint64)
        # Keep them within int64 so that they survive HDF5 attributes and pybind11 conversions alike.
        values = [int(w) >> 1 for w in words]
        return SubSeeds(*values)


def parse_lever_arm(text: str) -> tuple[float, float, float]:
    """'0,0,0.15' (m) or '0,0,150mm' / '0mm,0mm,150mm' -> metres."""
    parts = [p.strip() for p in str(text).split(",")]
    if len(parts) != 3:
        raise InputError("lever arm needs three comma-separated components x,y,z", where="--lever-arm", value=text)
    unit_match = re.fullmatch(r".*?([a-zA-Z]+)", parts[-1])
    shared_unit = unit_match.group(1).lower() if unit_match else ""
    values = []
    for part in parts:
        match = re.fullmatch(r"([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*([a-zA-Z]*)", part)
        unit = (match.group(2).lower() or shared_unit) if match else None
        if not match or unit not in _LENGTH_UNITS:
            raise InputError("not a length; use numbers with m, cm or mm", where="--lever-arm", value=text)
        values.append(float(match.group(1)) * _LENGTH_UNITS[unit])
    return (values[0], values[1], values[2])


def parse_trajectory_option(text: str) -> tuple[str, Any]:
    """'coning_half_angle_rad=0.0349' or 'turntable_step_rates_rad_s=0,0.5,1' -> (key, value), SI units."""
    key, sep, value = str(text).partition("=")
    key = key.strip()
    if not sep or not key:
        raise InputError("use KEY=VALUE (a TrajectoryOptions field, SI units)", where="--option", value=text)
    try:
        numbers = [float(v) for v in value.split(",")]
    except ValueError:
        raise InputError("value must be a number or comma-separated numbers", where="--option", value=text) from None
    if key in {"seed", "hand_components", "tremor_components"}:
        return key, int(numbers[0])
    return key, numbers[0] if len(numbers) == 1 else numbers


def _build_trajectory(core: Any, settings: ImuSimSettings, seeds: SubSeeds) -> Any:
    if settings.trajectory not in core.trajectory_names():
        raise InputError(
            f"unknown trajectory; valid: {', '.join(core.trajectory_names())}",
            where="--trajectory",
            value=settings.trajectory,
        )
    options = dict(settings.trajectory_options)
    options.setdefault("seed", seeds.trajectory)
    options.setdefault("duration_s", settings.duration_s)
    options.setdefault("tip_offset_b", np.array(settings.lever_arm_m))
    try:
        return core.Trajectory(settings.trajectory, **options)
    except KeyError as error:
        raise InputError(str(error).strip("'\""), where="--option") from None
    except (ValueError, TypeError) as error:
        raise InputError(str(error), where="--trajectory", value=settings.trajectory) from None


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
    parent = settings.out.expanduser().resolve().parent
    if not parent.is_dir():
        raise InputError("output directory does not exist", where="--out", value=str(settings.out))


def run_imu_sim(settings: ImuSimSettings, console: Console | None = None) -> int:
    """Generate the recording; returns the number of samples written."""
    from tiptrack import _core as core
    from tiptrack.imu_specs import load_spec

    validate(settings)
    seeds = SubSeeds.from_seed(settings.seed)
    spec = load_spec(settings.spec)  # validates the name even with --no-errors
    trajectory = _build_trajectory(core, settings, seeds)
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
