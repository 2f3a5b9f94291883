"""What ``imu-sim`` and ``nav-sim`` share: seed expansion, trajectory construction and the parsing of the
trajectory-related command-line arguments.

Seeds: the one ``--seed`` is expanded (numpy SeedSequence) into independent seeds for the trajectory, the
unit's parameter draw, the model's noise and the sampling jitter, so that the streams are uncorrelated and a
run is deterministic for a seed.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

import numpy as np

from tiptrack.errors import InputError
from tiptrack.units import parse_signed_length

DEFAULT_LEVER_ARM_M = (0.0, 0.0, 0.15)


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
    """'0,0,0.15' (m) or '0,0,150mm' (a unit on the last component applies to bare ones) -> metres."""
    parts = [p.strip() for p in str(text).split(",")]
    if len(parts) != 3:
        raise InputError("lever arm needs three comma-separated components x,y,z", where="--lever-arm", value=text)
    unit = re.fullmatch(r".*?([a-zA-Z]+)", parts[-1])
    try:
        x, y, z = (parse_signed_length(p, where="--lever-arm", default_unit=unit.group(1) if unit else "")
                   for p in parts)
    except InputError:
        raise InputError("not a length; use numbers with m, cm or mm", where="--lever-arm", value=text) from None
    return (x, y, z)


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


def build_trajectory(
    core: Any,
    name: str,
    *,
    duration_s: float,
    lever_arm_m: tuple[float, float, float],
    options: tuple[tuple[str, Any], ...],
    seed: int,
) -> Any:
    """A ``_core.Trajectory``; unknown names and bad options raise :class:`InputError` naming the argument."""
    if name not in core.trajectory_names():
        raise InputError(f"unknown trajectory; valid: {', '.join(core.trajectory_names())}", where="--trajectory",
                         value=name)
    values = dict(options)
    values.setdefault("seed", seed)
    values.setdefault("duration_s", duration_s)
    values.setdefault("tip_offset_b", np.array(lever_arm_m))
    try:
        return core.Trajectory(name, **values)
    except KeyError as error:
        raise InputError(str(error).strip("'\""), where="--option") from None
    except (ValueError, TypeError) as error:
        raise InputError(str(error), where="--trajectory", value=name) from None


def measured_increments(
    model: Any, exact: dict[str, np.ndarray], case_temperature_c: float, *, calibrated: bool
) -> tuple[np.ndarray, np.ndarray]:
    """(dtheta, dvel) the unit ``model`` reports for the exact increments at a constant case temperature; with
    ``calibrated`` its deterministic and thermal errors are then removed by the model's inverse (what a perfect
    calibration leaves: noise, bias drift, quantization, bandwidth)."""
    dt = exact["dt"]
    measured = model.measure(exact["dtheta"], exact["dvel"], dt, np.full(dt.shape[0], case_temperature_c))
    if not calibrated:
        return measured["dtheta"], measured["dvel"]
    corrected = model.correct(measured["dtheta"], measured["dvel"], dt, measured["temperature_c"],
                              measured["temperature_rate_c_per_s"])
    return corrected["dtheta"], corrected["dvel"]
