"""A station file: which driver talks to each device, on which port, with which settings, and the rig geometry.

A station is a YAML file validated here with pydantic. ``emulated: true`` (the built-in ``emulated`` station,
rig/tiptrack/data/stations/emulated.yaml) leaves the ports out: the emulated world assigns them when it starts. A
hardware station names a real port for every device it has. Any device section may be left out (a station
without a stage has ``Station.stage`` None). ``geometry`` says where things are, as a bench has them from its
drawings or a survey, each with its standard uncertainty: the camera rig, the stage in the navigation frame and
the pivot divot on the stage carriage. ``clock`` says where the station's time comes from: the wall clock (a
bench), or an emulated world in another process (a file written by ``tiptrack emulate --write-station``).
Traceability: ``station_id`` and ``fixture_id`` (the station's and its tool fixture's asset ids), ``product``
(the part number and revision a run tests unless ``tiptrack run --part-number/--revision`` say otherwise) and
``calibration`` (per instrument, the reference stage, rate table, chamber and cameras, its calibration certificate
and the date it is due; a run refuses to start on a lapsed one: tiptrack.run.traceability). This
module imports neither drivers nor the emulated world; the station factory (rig/tiptrack/station/factory.py)
turns the validated settings into both.

Errors: a file that cannot be read, is not YAML, or fails validation raises tiptrack.errors.InputError naming
the file, the field (dotted path, e.g. ``chamber.limits.max_c``) and the offending value.
"""

from __future__ import annotations

import datetime as _dt
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal

import yaml
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)

from tiptrack.errors import InputError

STATIONS_DIR = Path(__file__).resolve().parent.parent / "data" / "stations"
BUILT_IN = ("emulated", "emulated-fixture")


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
_LINEAR_DEFAULTS: dict[str, float] = {"counts_per_m": 1e7, "min_m": 0.0, "max_m": 0.300, "velocity_m_s": 0.02,
                                      "acceleration_m_s2": 0.2, "position_window_m": 2e-6}
# a wrist drive: a 22-bit absolute encoder, the wrist's +-35 deg, a brisk hand-like motion, a 1 mdeg window
_ROTARY_DEFAULTS: dict[str, float] = {"counts_per_rev": 4194304.0, "min_deg": -35.0, "max_deg": 35.0,
                                      "velocity_deg_s": 90.0, "acceleration_deg_s2": 900.0,
                                      "position_window_deg": 0.001}


class StageAxisSection(_Section):
    """One drive of the stage. ``kind: linear`` (the default): positions in metres (counts_per_m, min_m, max_m,
    velocity_m_s, acceleration_m_s2, position_window_m); ``kind: rotary`` (a wrist axis): degrees in the file,
    radians in the driver (counts_per_rev, min_deg, max_deg, velocity_deg_s, acceleration_deg_s2,
    position_window_deg). A setting of the other kind is an error. ``bandwidth_hz``: the emulated servo's natural
    frequency (the emulated world reads it; the driver ignores it; left out: the emulator's default)."""

    node_id: int = Field(ge=1, le=127)
    kind: Literal["linear", "rotary"] = "linear"
    counts_per_m: float | None = Field(None, gt=0)
    min_m: float | None = None
    max_m: float | None = None
    velocity_m_s: float | None = Field(None, gt=0)
    acceleration_m_s2: float | None = Field(None, gt=0)
    position_window_m: float | None = Field(None, gt=0)
    counts_per_rev: float | None = Field(None, gt=0)
    min_deg: float | None = None
    max_deg: float | None = None
    velocity_deg_s: float | None = Field(None, gt=0)
    acceleration_deg_s2: float | None = Field(None, gt=0)
    position_window_deg: float | None = Field(None, gt=0)
    bandwidth_hz: float | None = Field(None, gt=0)

    @model_validator(mode="before")
    @classmethod
    def _defaults_of_its_kind(cls, data: object) -> object:
        """Fill in the defaults of the axis' kind (the other kind's settings stay None)."""
        if not isinstance(data, dict):
            return data
        defaults = {"linear": _LINEAR_DEFAULTS, "rotary": _ROTARY_DEFAULTS}.get(data.get("kind", "linear"), {})
        return {**defaults, **data}

    @field_validator(*_LINEAR_DEFAULTS)
    @classmethod
    def _linear_only(cls, value: float | None, info: ValidationInfo) -> float | None:
        if value is not None and info.data.get("kind") == "rotary":
            raise ValueError(f"{info.field_name} is a linear axis' setting; a rotary axis takes "
                             f"{', '.join(_ROTARY_DEFAULTS)}")
        return value

    @field_validator(*_ROTARY_DEFAULTS)
    @classmethod
    def _rotary_only(cls, value: float | None, info: ValidationInfo) -> float | None:
        if value is not None and info.data.get("kind") == "linear":
            raise ValueError(f"{info.field_name} is a rotary axis' setting; a linear axis takes "
                             f"{', '.join(_LINEAR_DEFAULTS)} (or set kind: rotary)")
        return value

    @field_validator("max_m", "max_deg")
    @classmethod
    def _travel(cls, value: float | None, info: ValidationInfo) -> float | None:
        low = info.data.get(f"min_{info.field_name.removeprefix('max_')}")
        if value is not None and low is not None and not value > low:
            raise ValueError(f"{info.field_name} {value} must exceed {info.field_name.replace('max', 'min')} {low}")
        return value

    @model_validator(mode="after")
    def _complete(self) -> StageAxisSection:
        for name in (_LINEAR_DEFAULTS if self.kind == "linear" else _ROTARY_DEFAULTS):
            if getattr(self, name) is None:  # only when the file says null
                raise ValueError(f"{name} is required for a {self.kind} axis")
        return self


def _default_stage_axes() -> dict[str, StageAxisSection]:
    return {"x": StageAxisSection(node_id=1), "y": StageAxisSection(node_id=2), "z": StageAxisSection(node_id=3)}


class StageSyncSection(_Section):
    """The SYNC of cyclic synchronous streaming (Stage.stream): its period, and who produces it: ``node`` (a
    drive, ``producer_node``; left out: the first axis' node) or ``host`` (the driver, on the station's clock)."""

    period_ms: float = Field(4.0, gt=0)
    producer: Literal["node", "host"] = "node"
    producer_node: int | None = Field(None, ge=1, le=127)


class CertificateValue(_Section):
    """One geometric error of the certificate (k = 1): its ``nominal`` value (0 once the manufacturer's correction
    has taken it out; a number for every item alike, or per item, e.g. ``{x: 3.0, y: -1.5}``) and its ``sigma``,
    in the unit its name carries."""

    nominal: float | dict[str, float] = 0.0
    sigma: float = Field(ge=0)

    def nominal_of(self, item: str) -> float:
        if isinstance(self.nominal, dict):
            return float(self.nominal.get(item, 0.0))
        return float(self.nominal)


def _certificate(sigma: float) -> Any:
    return Field(default_factory=lambda: CertificateValue(sigma=sigma))


class StageCertificateSection(_Section):
    """The stage's calibration certificate: the geometric errors left after the manufacturer's corrections, each
    with its nominal value and its standard uncertainty (tiptrack.stage_kinematics names the terms). Items: the
    linear axes (x, y, z) for ``positioning_ppm``; an axis and a transverse direction (``x_y``: x's straightness
    along y) for ``straightness_um``; a pair (xy, xz, yz) for ``squareness_urad``; an axis and a rotation axis
    (``x_z``: x's carriage turning about z over its travel) for ``angular_urad``; the rotary axes (roll, pitch) for
    ``index_ppm``; a rotary axis and a component (``roll_c``, ``roll_s``) for ``wobble_urad`` and (``roll_a``,
    ``roll_b``) for ``axis_offset_um``."""

    # The default sigmas are those of a precision stage's certificate after the maker's error mapping: linear
    # positioning 5 ppm (1.5 um over 300 mm, laser interferometer), straightness 1 um over the travel (straight
    # edge), squareness 10 urad (2 arcsec) between each pair, carriage pitch/yaw/roll 10 urad over the travel
    # (autocollimator), rotary index 20 ppm of the angle (polygon and autocollimator), wobble 10 urad (2 arcsec)
    # per revolution and the rotary axis' line within 5 um of its nominal.
    positioning_ppm: CertificateValue = _certificate(5.0)
    straightness_um: CertificateValue = _certificate(1.0)
    squareness_urad: CertificateValue = _certificate(10.0)
    angular_urad: CertificateValue = _certificate(10.0)
    index_ppm: CertificateValue = _certificate(20.0)
    wobble_urad: CertificateValue = _certificate(10.0)
    axis_offset_um: CertificateValue = _certificate(5.0)

    # the groups of tiptrack.stage_kinematics.certificate_terms, and the prefix of their terms' names
    _GROUPS: ClassVar[dict[str, tuple[str, str]]] = {
        "positioning_ppm": ("scale_linear", "scale"), "straightness_um": ("straightness", "straightness"),
        "squareness_urad": ("squareness", "squareness"), "angular_urad": ("angular", "angular"),
        "index_ppm": ("scale_rotary", "scale"), "wobble_urad": ("wobble", "wobble"),
        "axis_offset_um": ("rotary_offset", "offset")}

    def sigma_si(self) -> dict[str, float]:
        """Each group's sigma in SI (relative, m, rad: every unit here is a millionth), keyed as
        tiptrack.stage_kinematics.certificate_terms takes them."""
        return {group: getattr(self, name).sigma / 1e6 for name, (group, _) in self._GROUPS.items()}

    def nominal_si(self, term: str) -> float:
        """The nominal value (SI) of a term named as tiptrack.stage_kinematics names it (``scale_x``,
        ``straightness_x_y``, ``squareness_xy``, ``angular_x_z``, ``scale_roll``, ``wobble_roll_c``,
        ``offset_roll_a``)."""
        prefix, _, item = term.partition("_")
        rotary = item.split("_")[0] in ("roll", "pitch")
        for name, (_, own_prefix) in self._GROUPS.items():
            if own_prefix == prefix and (prefix != "scale" or (name == "index_ppm") == rotary):
                return getattr(self, name).nominal_of(item) / 1e6
        raise KeyError(f"no certificate term {term!r}")


class StageWristSection(_Section):
    """The wrist on the carriage: its centre (where the roll and pitch axes cross) from the carriage point, in
    stage axes (m, nominal)."""

    centre_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)


class CanopenStageSection(_Section):
    """The reference stage: one CANopen CiA 402 drive per axis (the linear x, y, z and the rotary wrist axes),
    through python-can (slcan by default); ``sync`` for cyclic synchronous streaming, its calibration
    ``certificate`` and the ``wrist`` on the carriage."""

    driver: Literal["canopen"]
    interface: str = "slcan"
    port: str | None = None  # the adapter's serial port (slcan) or the python-can channel (e.g. can0)
    bitrate: int = Field(500_000, gt=0)
    axes: dict[str, StageAxisSection] = Field(default_factory=_default_stage_axes)
    timeout_s: float = Field(2.0, gt=0)
    sdo_timeout_s: float = Field(0.5, gt=0)
    heartbeat_ms: int = Field(100, ge=0)
    sync: StageSyncSection = Field(default_factory=StageSyncSection)
    certificate: StageCertificateSection = Field(default_factory=StageCertificateSection)
    wrist: StageWristSection = Field(default_factory=StageWristSection)

    @field_validator("axes")
    @classmethod
    def _distinct_nodes(cls, axes: dict[str, StageAxisSection]) -> dict[str, StageAxisSection]:
        if not axes:
            raise ValueError("at least one axis is required")
        ids = [a.node_id for a in axes.values()]
        if len(set(ids)) != len(ids):
            raise ValueError(f"node ids must be distinct, got {ids}")
        return axes

    @field_validator("sync")
    @classmethod
    def _producer_on_the_bus(cls, sync: StageSyncSection, info: ValidationInfo) -> StageSyncSection:
        nodes = sorted(a.node_id for a in (info.data.get("axes") or {}).values())
        if sync.producer_node is not None and nodes and sync.producer_node not in nodes:
            raise ValueError(f"producer_node {sync.producer_node} is none of the axes' nodes {nodes}")
        return sync

    def sync_producer_node(self) -> int:
        """The node that produces SYNC (``sync.producer: node``): the one named, else the first axis'."""
        return self.sync.producer_node or next(iter(self.axes.values())).node_id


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
    # receive buffers per camera (each a full image: 76.8 kB at 320 x 240, 1.3 MB at 1280 x 1024); the default
    # holds 2.4 s of frames at 20 fps, twice the longest a procedure leaves them unread (devices/cameras_aravis.py,
    # CameraSettings)
    buffer_count: int = Field(48, ge=2)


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
    # how the emulated GigE cameras send their frames (docs/cameras.md, "Pacing"): as soon as the world has rendered
    # them ("world": an unpaced world is not held to the host's frame rate in wall time, a paced one sends at its
    # speed factor), or at the host's frame rate in wall time, whatever the world's speed ("wall")
    camera_pacing: Literal["world", "wall"] = "world"
    # the emulated table's axes as a real table's: the azimuth axis a few arc-seconds off the vertical and the tilt
    # axis off orthogonal to it, drawn from the world's seed (emulators/turntable_geometry.py); false: exact
    table_geometry: bool = True


# ------------------------------------------------------------------------------------------ fixture slots
class SlotSection(_Section):
    """One slot of a multi-slot IMU fixture on the rate table's inner platform (``tiptrack run --batch``): its
    ``name``, where it holds its unit (``lever_arm_m``, from the table axes' intersection in inner-platform axes;
    the centripetal and tangential accelerations there are the table's motion at that lever arm) and, on a
    hardware station, the port of the unit's IMU (the first slot's IMU is the ``imu`` section's port; every other
    slot names its own, with the ``imu`` section's driver and settings). ``unit``: on the emulated station, the
    unit profile served in the slot (a batch file's per-slot ``unit`` sets it; refused on hardware), and ``label``
    the label on its tool, what the operator scans (a batch sets its unit's serial; refused on hardware)."""

    name: str = Field(min_length=1, pattern=r"^[A-Za-z0-9_-]+$")
    lever_arm_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    port: str | None = None
    unit: str | None = None
    label: str | None = None  # emulated station: the serial label on the slot's tool (a batch sets its unit's)


# --------------------------------------------------------------------------------------------- traceability
class ProductSection(_Section):
    """The product the station tests: a run's part number and revision unless its options say otherwise."""

    part_number: str = Field(min_length=1)
    revision: str = Field(min_length=1)


class CertificateSection(_Section):
    """An instrument's calibration certificate: its id and the date its calibration is due (valid through it)."""

    certificate: str = Field(min_length=1)
    due: _dt.date


INSTRUMENTS = ("stage", "turntable", "chamber", "cameras")  # the station's measuring instruments, in this order


class CalibrationSection(_Section):
    """The calibration certificate of each instrument the station has (the reference stage, the rate table, the
    thermal chamber, the cameras)."""

    stage: CertificateSection | None = None
    turntable: CertificateSection | None = None
    chamber: CertificateSection | None = None
    cameras: CertificateSection | None = None


class StationConfig(_Section):
    name: str
    emulated: bool = False
    station_id: str | None = Field(None, min_length=1)  # the station's asset id (left out: its name)
    fixture_id: str = ""  # the tool fixture's asset id
    product: ProductSection | None = None
    calibration: CalibrationSection = Field(default_factory=CalibrationSection)
    imu: ImuSection | None = None
    turntable: Esp300Section | None = None
    chamber: WatlowF4Section | None = None
    stage: CanopenStageSection | None = None
    cameras: AravisCamerasSection | None = None
    geometry: GeometrySection = Field(default_factory=lambda: GeometrySection(rig="thesis"))
    clock: ClockSection = Field(default_factory=ClockSection)
    operator: OperatorSection = Field(default_factory=OperatorSection)
    emulator: EmulatorSection = Field(default_factory=EmulatorSection)
    # a multi-slot IMU fixture on the rate table (None: one unit, the ``imu`` section's; see SlotSection)
    slots: tuple[SlotSection, ...] = ()
    source: Path | None = None  # the file it was read from (set by load_station)

    @model_validator(mode="after")
    def _slots(self) -> StationConfig:
        names = [slot.name for slot in self.slots]
        if len(set(names)) != len(names):
            raise ValueError(f"slot names must be distinct, got {names}")
        if self.slots and self.imu is None:
            raise ValueError("a fixture with slots needs the imu section (the slots' driver and settings)")
        return self

    def slot(self, name: str) -> SlotSection:
        for slot in self.slots:
            if slot.name == name:
                return slot
        raise KeyError(name)

    def devices(self) -> dict[str, BaseModel]:
        """The device sections present, in set-up order."""
        sections = {"stage": self.stage, "chamber": self.chamber, "turntable": self.turntable, "imu": self.imu}
        return {name: section for name, section in sections.items() if section is not None}

    @property
    def identity(self) -> str:
        """The station's id for records: ``station_id``, or its name."""
        return self.station_id or self.name

    def instruments(self) -> tuple[str, ...]:
        """The measuring instruments the station has (each needs a calibration certificate), in INSTRUMENTS order."""
        return tuple(name for name in INSTRUMENTS if getattr(self, name) is not None)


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
    if not config.emulated:
        for index, slot in enumerate(config.slots):
            if slot.unit is not None or slot.label is not None:
                field_name = "unit" if slot.unit is not None else "label"
                raise InputError("a slot's unit profile and label are the emulated station's only",
                                 where=f"{where}: slots.{index}.{field_name}", value=getattr(slot, field_name))
            if index and slot.port in (None, ""):
                raise InputError("on a hardware station every slot after the first names its IMU's port",
                                 where=f"{where}: slots.{index}.port", value=slot.port)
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
