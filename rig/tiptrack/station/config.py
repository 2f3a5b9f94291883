"""A station file: which driver talks to each device, on which port, with which settings, and the rig geometry.

A station is a YAML file validated here with pydantic. ``emulated: true`` (the built-in ``emulated`` station,
rig/tiptrack/data/stations/emulated.yaml) leaves the ports out: the emulated world assigns them when it starts. A
hardware station names a real port for every device it has. Any device section may be left out (a station
without a stage has ``Station.stage`` None). ``geometry`` says where things are, as a bench has them from its
drawings or a survey, each with its standard uncertainty: the camera rig, the stage in the navigation frame and
the pivot divot on the stage carriage. ``clock`` says where the station's time comes from: the wall clock (a
bench), or an emulated world in another process (a file written by ``tiptrack emulate --write-station``). This
module imports neither drivers nor the emulated world; the station factory (rig/tiptrack/station/factory.py)
turns the validated settings into both.

Errors: a file that cannot be read, is not YAML, or fails validation raises tiptrack.errors.InputError naming
the file, the field (dotted path, e.g. ``chamber.limits.max_c``) and the offending value.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from tiptrack.errors import InputError

STATIONS_DIR = Path(__file__).resolve().parent.parent / "data" / "stations"
BUILT_IN = ("emulated",)


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


# --------------------------------------------------------------------------------------------------- the IMU
class MipImuSection(_Section):
    """A MicroStrain IMU speaking MIP (3DM-GX3/GX4/GX5 family)."""

    driver: Literal["mip"]
    port: str | None = None
    baudrate: int = Field(115200, gt=0)
    timeout_s: float = Field(1.0, gt=0)
    retries: int = Field(2, ge=0)


class Gx1ImuSection(_Section):
    """The thesis' 3DM-GX1, binary protocol."""

    driver: Literal["gx1"]
    port: str | None = None
    baudrate: int = Field(38400, gt=0)
    rate_hz: float = Field(100.0, gt=0)
    timeout_s: float = Field(1.0, gt=0)
    retries: int = Field(2, ge=0)


ImuSection = Annotated[MipImuSection | Gx1ImuSection, Field(discriminator="driver")]


# ---------------------------------------------------------------------------------------------- rate table
class TableAxisSection(_Section):
    """Host-side limits of one table axis (degrees); min/max left out = continuous rotation."""

    min_deg: float | None = None
    max_deg: float | None = None
    max_velocity_dps: float = Field(300.0, gt=0)
    max_acceleration_dps2: float = Field(500.0, gt=0)

    @model_validator(mode="after")
    def _travel(self) -> TableAxisSection:
        if (self.min_deg is None) != (self.max_deg is None):
            raise ValueError("give both min_deg and max_deg, or neither (continuous rotation)")
        if self.min_deg is not None and not self.min_deg < self.max_deg:  # type: ignore[operator]
            raise ValueError(f"min_deg {self.min_deg} must be below max_deg {self.max_deg}")
        return self


def _default_table_axes() -> dict[int, TableAxisSection]:
    return {1: TableAxisSection(), 2: TableAxisSection(min_deg=-90.0, max_deg=90.0)}


class Esp300Section(_Section):
    """A Newport ESP300/301 motion controller driving the two-axis rate table (axes numbered from 1)."""

    driver: Literal["esp300"]
    port: str | None = None
    baudrate: int = Field(19200, gt=0)
    axes: dict[int, TableAxisSection] = Field(default_factory=_default_table_axes)
    timeout_s: float = Field(1.0, gt=0)
    retries: int = Field(1, ge=0)
    poll_s: float = Field(0.05, gt=0)
    stop_timeout_s: float = Field(30.0, gt=0)

    @field_validator("axes")
    @classmethod
    def _axes_from_one(cls, axes: dict[int, TableAxisSection]) -> dict[int, TableAxisSection]:
        if not axes or any(number < 1 for number in axes):
            raise ValueError(f"axes must be numbered from 1, got {sorted(axes)}")
        return axes


# ------------------------------------------------------------------------------------------------- chamber
class ChamberLimitsSection(_Section):
    min_c: float = -40.0
    max_c: float = 130.0
    max_ramp_c_per_min: float = Field(5.0, gt=0)

    @model_validator(mode="after")
    def _range(self) -> ChamberLimitsSection:
        if not self.min_c < self.max_c:
            raise ValueError(f"min_c {self.min_c} must be below max_c {self.max_c}")
        return self


class WatlowF4Section(_Section):
    """A Watlow F4 temperature controller over Modbus RTU."""

    driver: Literal["watlow_f4"]
    port: str | None = None
    baudrate: int = Field(19200, gt=0)
    address: int = Field(1, ge=1, le=247)
    limits: ChamberLimitsSection = Field(default_factory=ChamberLimitsSection)
    safe_ambient_c: float = 23.0
    timeout_s: float = Field(1.0, gt=0)
    retries: int = Field(2, ge=0)
    poll_s: float = Field(5.0, gt=0)

    @model_validator(mode="after")
    def _ambient_inside_limits(self) -> WatlowF4Section:
        if not self.limits.min_c <= self.safe_ambient_c <= self.limits.max_c:
            raise ValueError(f"safe_ambient_c {self.safe_ambient_c} is outside the limits "
                             f"{self.limits.min_c}..{self.limits.max_c}")
        return self


# --------------------------------------------------------------------------------------------------- stage
class StageAxisSection(_Section):
    node_id: int = Field(ge=1, le=127)
    counts_per_m: float = Field(1e7, gt=0)
    min_m: float = 0.0
    max_m: float = 0.300
    velocity_m_s: float = Field(0.02, gt=0)
    acceleration_m_s2: float = Field(0.2, gt=0)
    position_window_m: float = Field(2e-6, gt=0)

    @model_validator(mode="after")
    def _travel(self) -> StageAxisSection:
        if not self.max_m > self.min_m:
            raise ValueError(f"max_m {self.max_m} must exceed min_m {self.min_m}")
        return self


def _default_stage_axes() -> dict[str, StageAxisSection]:
    return {"x": StageAxisSection(node_id=1), "y": StageAxisSection(node_id=2), "z": StageAxisSection(node_id=3)}


class CanopenStageSection(_Section):
    """The XYZ reference stage: one CANopen CiA 402 drive per axis, through python-can (slcan by default)."""

    driver: Literal["canopen"]
    interface: str = "slcan"
    port: str | None = None  # the adapter's serial port (slcan) or the python-can channel (e.g. can0)
    bitrate: int = Field(500_000, gt=0)
    axes: dict[str, StageAxisSection] = Field(default_factory=_default_stage_axes)
    timeout_s: float = Field(2.0, gt=0)
    sdo_timeout_s: float = Field(0.5, gt=0)
    heartbeat_ms: int = Field(100, ge=0)

    @field_validator("axes")
    @classmethod
    def _distinct_nodes(cls, axes: dict[str, StageAxisSection]) -> dict[str, StageAxisSection]:
        if not axes:
            raise ValueError("at least one axis is required")
        ids = [a.node_id for a in axes.values()]
        if len(set(ids)) != len(ids):
            raise ValueError(f"node ids must be distinct, got {ids}")
        return axes


# ------------------------------------------------------------------------------------------------- cameras
class AravisCamerasSection(_Section):
    """GigE Vision / USB3 Vision cameras through Aravis, by address or serial (the cameras driver,
    rig/tiptrack/devices/cameras_aravis.py, reads these; emulated stations get their addresses from the emulator)."""

    driver: Literal["aravis"]
    addresses: list[str] = Field(default_factory=list)
    serials: list[str] = Field(default_factory=list)
    netns: str | None = None  # a network namespace the cameras are reached in (`nsenter --net=` path)
    trigger: Literal["software", "hardware"] = "software"
    max_skew_s: float = Field(0.002, gt=0)


# ------------------------------------------------------------------------------------------------ geometry
def _rotation(value: list[list[float]], name: str) -> list[list[float]]:
    import numpy as np

    m = np.asarray(value, dtype=float)
    if m.shape != (3, 3) or not np.allclose(m @ m.T, np.eye(3), atol=1e-6) or np.linalg.det(m) < 0:
        raise ValueError(f"{name} must be a 3 x 3 rotation (orthonormal, determinant +1)")
    return value


class StagePlacementSection(_Section):
    """Where the reference stage sits in the navigation frame (nav = origin_m + rotation * stage), from the
    bench's drawings or a survey, with the standard uncertainty of each. The defaults put the stage's travel
    centre (0.15, 0.15, 0.15) m on the thesis rig's workspace centre, axes as the rig world's (tiptrack.frames)."""

    origin_m: tuple[float, float, float] = (-0.014, 0.750, -0.089)
    rotation: list[list[float]] = Field(default_factory=lambda: [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
    sigma_m: float = Field(0.5e-3, ge=0)  # per axis, of the origin
    sigma_deg: float = Field(0.05, ge=0)  # per axis, of the rotation

    @field_validator("rotation")
    @classmethod
    def _orthonormal(cls, value: list[list[float]]) -> list[list[float]]:
        return _rotation(value, "rotation")


class DivotSection(_Section):
    """The pivot divot (the conical seat the tip calibration pivots in) on the stage carriage: its offset from
    the carriage's reference point in stage axes, and its standard uncertainty per axis."""

    offset_stage_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    sigma_m: float = Field(0.1e-3, ge=0)


class GeometrySection(_Section):
    """The camera rig: a preset name (tiptrack.vision.rig_presets, e.g. ``thesis``) or a calibration file
    (tiptrack.rig.v1 YAML, relative to the station file), exactly one; the stage's placement in the navigation
    frame and the divot on its carriage."""

    rig: str | None = None
    calibration: Path | None = None
    stage_placement: StagePlacementSection = Field(default_factory=StagePlacementSection)
    divot: DivotSection = Field(default_factory=DivotSection)

    @model_validator(mode="after")
    def _one(self) -> GeometrySection:
        if (self.rig is None) == (self.calibration is None):
            raise ValueError("give exactly one of rig (a preset name) or calibration (a file)")
        return self


# ------------------------------------------------------------------------------------------------ operator
class OperatorSection(_Section):
    """The person (or robot cell) at the bench: how long a prompt waits for its answer (run time)."""

    prompt_timeout_s: float = Field(600.0, gt=0)


# --------------------------------------------------------------------------------------------------- clock
class ClockSection(_Section):
    """Where the station's time comes from: ``wall`` (a bench), or ``emulator``: an emulated world in another
    process, through its backdoor ``socket`` (tiptrack.station.remote_clock; written by ``tiptrack emulate
    --write-station``). An emulated station (``emulated: true``) runs on its own world's clock and leaves this out."""

    source: Literal["wall", "emulator"] = "wall"
    socket: str | None = None

    @model_validator(mode="after")
    def _socket(self) -> ClockSection:
        if (self.source == "emulator") != (self.socket is not None):
            raise ValueError("source: emulator needs the emulator's backdoor socket (and wall none)")
        return self


# ------------------------------------------------------------------------------------------------ emulator
class EmulatorSection(_Section):
    """Settings of the emulated world (ignored on a hardware station)."""

    step_ms: float = Field(50.0, gt=0)
    # the long step while nothing moves, streams or renders (a soak's dwell); 0 = always step_ms. A multiple of
    # step_ms (the emulated world's "Long steps", docs/decisions.md)
    quiet_step_ms: float = Field(1000.0, ge=0)
    serve_gx1: bool = True  # also serve the IMU as a 3DM-GX1 on a second pty (endpoint imu_gx1)
    serve_cameras: bool = True  # serve the rig's cameras (when the core has the camera layer)
    # GigE Vision cameras in a network namespace, Aravis' in-process fake, or the first that works (docs/cameras.md)
    camera_interface: Literal["auto", "gige", "fake"] = "auto"


class StationConfig(_Section):
    name: str
    emulated: bool = False
    imu: ImuSection | None = None
    turntable: Esp300Section | None = None
    chamber: WatlowF4Section | None = None
    stage: CanopenStageSection | None = None
    cameras: AravisCamerasSection | None = None
    geometry: GeometrySection = Field(default_factory=lambda: GeometrySection(rig="thesis"))
    clock: ClockSection = Field(default_factory=ClockSection)
    operator: OperatorSection = Field(default_factory=OperatorSection)
    emulator: EmulatorSection = Field(default_factory=EmulatorSection)
    source: Path | None = None  # the file it was read from (set by load_station)

    def devices(self) -> dict[str, BaseModel]:
        """The device sections present, in set-up order."""
        sections = {"stage": self.stage, "chamber": self.chamber, "turntable": self.turntable, "imu": self.imu}
        return {name: section for name, section in sections.items() if section is not None}


# ------------------------------------------------------------------------------------------------- loading
def _field(loc: tuple[int | str, ...]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif part in ("mip", "gx1") and out in ("imu",):  # pydantic's union tag: not a field of the file
            continue
        else:
            out += f".{part}" if out else str(part)
    return out or "(top level)"


def _value_at(document: object, loc: tuple[int | str, ...]) -> object:
    node = document
    for part in loc:
        if isinstance(node, dict) and part in node:
            node = node[part]
        elif isinstance(node, list) and isinstance(part, int) and 0 <= part < len(node):
            node = node[part]
        elif part in ("mip", "gx1"):
            continue
        else:
            return None
    return node


def _input_error(where: str, document: object, error: ValidationError) -> InputError:
    first = error.errors()[0]
    loc = tuple(first["loc"])
    field = _field(loc)
    kind = first["type"]
    if kind == "missing":
        message = "is required"
    elif kind == "extra_forbidden":
        message = "is not a known setting"
    elif kind == "union_tag_invalid":
        expected = first.get("ctx", {}).get("expected_tags", "")
        message = f"unknown driver; choose {expected}"
        field = f"{field}.driver"
    else:
        message = first["msg"].removeprefix("Value error, ")
    more = len(error.errors()) - 1
    if more:
        message += f" (and {more} more problem{'s' if more > 1 else ''})"
    value = first.get("input") if kind not in ("missing", "union_tag_invalid") else None
    if kind == "union_tag_invalid":
        value = _value_at(document, loc + ("driver",))
    if isinstance(value, dict):
        value = None if kind == "missing" else value
    return InputError(message, where=f"{where}: {field}", value=value)


def parse_station(document: object, where: str, source: Path | None = None) -> StationConfig:
    """Validate a station document (the parsed YAML); ``where`` names it in errors."""
    if not isinstance(document, dict):
        raise InputError("a station file must be a mapping of sections", where=where, value=type(document).__name__)
    try:
        config = StationConfig.model_validate({**document, "source": source})
    except ValidationError as error:
        raise _input_error(where, document, error) from None
    if not config.emulated:
        for name, section in config.devices().items():
            if getattr(section, "port", None) in (None, ""):
                raise InputError("a hardware station needs a port for every device it has (or set emulated: true)",
                                 where=f"{where}: {name}.port", value=getattr(section, "port", None))
    if config.emulated and config.clock.source != "wall":
        raise InputError("an emulated station runs on its own world's clock; leave clock out", where=f"{where}: clock",
                         value=config.clock.source)
    if config.geometry.calibration is not None and source is not None and not config.geometry.calibration.is_absolute():
        config = config.model_copy(update={"geometry": config.geometry.model_copy(update={
            "calibration": (source.parent / config.geometry.calibration).resolve()})})
    if config.geometry.calibration is not None and not config.geometry.calibration.exists():
        raise InputError("calibration file not found", where=f"{where}: geometry.calibration",
                         value=str(config.geometry.calibration))
    return config


def station_path(name_or_path: str | Path) -> Path:
    """A built-in station's file (``emulated``), or the path given."""
    if isinstance(name_or_path, str) and name_or_path in BUILT_IN:
        return STATIONS_DIR / f"{name_or_path}.yaml"
    return Path(name_or_path)


def load_station(name_or_path: str | Path = "emulated") -> StationConfig:
    """Read and validate a station: a built-in name (``emulated``) or a YAML file."""
    path = station_path(name_or_path)
    try:
        text = path.read_text()
    except OSError as error:
        known = ", ".join(BUILT_IN)
        raise InputError(f"cannot read the station file ({error.strerror}); built-in stations: {known}",
                         where=str(path)) from None
    try:
        document = yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise InputError(f"not valid YAML ({str(error).splitlines()[0]})", where=str(path)) from None
    return parse_station(document, str(path), source=path.resolve())
