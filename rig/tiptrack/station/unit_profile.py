"""A unit profile: an emulated unit with known faults, the emulated form of a factory's golden unit and its
known-bad limit samples (a station proves it catches what it must on them).

A profile is a YAML file validated here with pydantic (docs/serial-devices.md, "Unit profiles")::

    name: gyro-scale-z-out
    description: the gyro's z scale factor 3000 ppm out, past the calibration's limit
    base: drawn                 # the unit's true parameters drawn by the IMU spec and the seed, as without one
    gyro:
      scale_factor_ppm: {z: 3000}     # the true scale-factor error of an axis (set, not added)
      noise_density_scale: {x: 5.0}   # an axis' white noise at k (>= 1) times the spec's density
      dead_axis: y                    # an axis whose increments read exactly 0
    accel: {...}                # the same three for the accelerometer
    tip:
      offset_change_m: [0, 0, 0.0015] # a cracked tip: the true lever arm IMU -> tip (body axes) moved by this

``tiptrack run --unit`` and ``tiptrack emulate --unit`` take a shipped profile's name (rig/tiptrack/data/units)
or a file. This module imports neither drivers nor the emulated world; the station factory turns a profile into
the emulated world's overrides. Errors: tiptrack.errors.InputError naming the file, the field and the value.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from tiptrack.errors import InputError

UNITS_DIR = Path(__file__).resolve().parent.parent / "data" / "units"
Axis = Literal["x", "y", "z"]
AXES: tuple[Axis, ...] = ("x", "y", "z")


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class TriadProfile(_Section):
    """One triad's faults (gyro or accel), per axis x, y, z: ``scale_factor_ppm`` (the true scale-factor error,
    within +-100000 ppm), ``noise_density_scale`` (white noise at k times the spec's density, 1 <= k <= 1000: the
    emulator adds noise, it cannot take the drawn noise away) and ``dead_axis`` (its increments read 0)."""

    scale_factor_ppm: dict[Axis, Annotated[float, Field(ge=-1e5, le=1e5, allow_inf_nan=False)]] = Field(
        default_factory=dict)
    noise_density_scale: dict[Axis, Annotated[float, Field(ge=1.0, le=1000.0, allow_inf_nan=False)]] = Field(
        default_factory=dict)
    dead_axis: Axis | None = None

    @model_validator(mode="after")
    def _dead_is_quiet(self) -> TriadProfile:
        if self.dead_axis is not None and self.dead_axis in self.noise_density_scale:
            raise ValueError(f"dead_axis {self.dead_axis} reads 0; it takes no noise_density_scale")
        return self

    @property
    def empty(self) -> bool:
        return not (self.scale_factor_ppm or self.noise_density_scale or self.dead_axis)


class TipProfile(_Section):
    """The tool's tip: ``offset_change_m`` moves the true lever arm IMU -> tip (body axes, m; each within 50 mm)."""

    offset_change_m: tuple[Annotated[float, Field(ge=-0.05, le=0.05, allow_inf_nan=False)], ...] = (0.0, 0.0, 0.0)

    @field_validator("offset_change_m")
    @classmethod
    def _three(cls, value: tuple[float, ...]) -> tuple[float, ...]:
        if len(value) != 3:
            raise ValueError("takes three components (x, y, z)")
        return value


class UnitProfile(_Section):
    name: str = Field(min_length=1, pattern=r"^[A-Za-z0-9][A-Za-z0-9._-]*$")
    description: str = ""
    base: Literal["drawn"] = "drawn"
    gyro: TriadProfile = Field(default_factory=TriadProfile)
    accel: TriadProfile = Field(default_factory=TriadProfile)
    tip: TipProfile = Field(default_factory=TipProfile)
    source: Path | None = None  # the file it was read from (set by load_unit_profile)
    sha256: str | None = None  # of that file's bytes

    @property
    def golden(self) -> bool:
        """No overrides: the unit as drawn."""
        return self.gyro.empty and self.accel.empty and not any(self.tip.offset_change_m)

    def record(self) -> dict[str, Any]:
        """What a run records of the profile: its name, description, file and the file's SHA-256."""
        return {"name": self.name, "description": self.description,
                "source": str(self.source) if self.source else None, "sha256": self.sha256}


def refuse_on_hardware(station: str, unit: object) -> None:
    """A unit profile on a hardware station: refused (a real unit is what it is)."""
    raise InputError(f"a unit profile applies to an emulated station only; {station!r} is hardware and its unit "
                     "is what it is", where="--unit", value=str(getattr(unit, "name", unit)))


def shipped_units() -> list[str]:
    """The names of the profiles shipped in rig/tiptrack/data/units."""
    return sorted(p.stem for p in UNITS_DIR.glob("*.yaml"))


def _field(loc: tuple[int | str, ...]) -> str:
    return ".".join(str(part) for part in loc if part != "[key]")


def resolve_unit_path(name_or_path: str | Path) -> Path:
    """A shipped profile's name (``golden``), else a file path."""
    text = str(name_or_path)
    if isinstance(name_or_path, str) and "/" not in text and not text.endswith((".yaml", ".yml")):
        shipped = UNITS_DIR / f"{text}.yaml"
        if shipped.is_file():
            return shipped
        raise InputError(f"is neither a shipped unit profile ({', '.join(shipped_units())}) nor a file",
                         where="--unit", value=text)
    return Path(name_or_path).expanduser()


def load_unit_profile(name_or_path: str | Path | UnitProfile) -> UnitProfile:
    """Read and validate a unit profile (a shipped name or a file)."""
    if isinstance(name_or_path, UnitProfile):
        return name_or_path
    path = resolve_unit_path(name_or_path)
    try:
        raw = path.read_bytes()
    except OSError as error:
        raise InputError(f"cannot read the unit profile ({error.strerror})", where=str(path)) from None
    try:
        data = yaml.safe_load(raw)
    except yaml.YAMLError as error:
        raise InputError(f"is not valid YAML ({error})", where=str(path)) from None
    if not isinstance(data, dict):
        raise InputError("a unit profile is a mapping (name, description, base, gyro, accel, tip)", where=str(path),
                         value=data)
    for key in ("source", "sha256"):
        if key in data:
            raise InputError("is set by the loader, not the file", where=f"{path}: {key}", value=data[key])
    try:
        return UnitProfile.model_validate({**data, "source": path, "sha256": hashlib.sha256(raw).hexdigest()})
    except ValidationError as error:
        first = error.errors()[0]
        field = _field(first["loc"]) or "(top level)"
        message = first["msg"].removeprefix("Value error, ")
        raise InputError(message, where=f"{path}: {field}", value=first.get("input")) from None
