"""The station factory: from a validated station file to open drivers, on the emulated world or on the bench.

This is the one module that imports both the drivers (rig/devices) and the emulators (rig/emulators). Opening
an emulated station starts the whole emulated world (serial bench + stage + cameras on one simulated clock),
opens each driver on its emulated endpoint, and runs the self-check; a hardware station opens the same drivers
on the ports of the file, on the wall clock. ``close()`` puts every device safe (reverse order of set-up),
closes the drivers and stops the world.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from tiptrack.clock import Clock, WallClock
from tiptrack.devices.errors import DeviceError
from tiptrack.devices.esp300 import AxisLimits, Esp300Config, Esp300Table, error_message
from tiptrack.devices.imu_gx1 import Gx1Imu, Gx1ImuConfig
from tiptrack.devices.imu_mip import MipImu, MipImuConfig
from tiptrack.devices.interfaces import CameraSet, DeviceIdentity, Fixture, Operator
from tiptrack.devices.stage_canopen import CanopenStage, CanopenStageSettings, StageAxisSettings, state_of
from tiptrack.devices.watlow_f4 import ChamberLimits, WatlowF4Chamber, WatlowF4Config
from tiptrack.emulators.backdoor import InProcessChannel
from tiptrack.emulators.canopen_node402 import DriveSettings, RotaryDriveSettings
from tiptrack.emulators.chamber_physics import ChamberSpec
from tiptrack.emulators.emulated_stage import StageEmulatorConfig
from tiptrack.emulators.emulated_station import EmulatedStation, EmulatedStationSpec, camera_support
from tiptrack.emulators.faults import Fault
from tiptrack.emulators.imu_mip_server import MipDeviceConfig
from tiptrack.emulators.imu_physics import AXES, ImuMount, ImuPhysicsConfig, ImuUnitOverrides, TriadOverrides
from tiptrack.emulators.serial_bench import BenchSlot, SerialBenchConfig, slot_endpoint
from tiptrack.emulators.stage_geometry import StageGeometrySpec
from tiptrack.emulators.stage_physics import AxisSpec, RotaryAxisSpec, StageSpec
from tiptrack.emulators.turntable_geometry import TableGeometry, TableGeometryConfig
from tiptrack.emulators.turntable_physics import TableAxisSpec
from tiptrack.emulators.world import World
from tiptrack.errors import InputError, TipTrackError
from tiptrack.frames import StagePlacement
from tiptrack.stage_kinematics import StageKinematics, certificate_terms
from tiptrack.operators import EmulatedOperator, OperatorChoice, OperatorFixture, TerminalOperator, parse_operator
from tiptrack.operators.emulated import PersonAtEmulatedStation
from tiptrack.operators.recording import PromptLog, RecordingOperator
from tiptrack.station.backdoor_client import BackdoorClient
from tiptrack.station.config import (
    CanopenStageSection,
    Esp300Section,
    Gx1ImuSection,
    MipImuSection,
    StationConfig,
    WatlowF4Section,
    load_station,
)
from tiptrack.station.remote_clock import RemoteClock
from tiptrack.station.report import DeviceCheck, SafeReport, SafeResult, SelfCheckReport
from tiptrack.station.unit_profile import TriadProfile, UnitProfile, load_unit_profile, refuse_on_hardware


class EmulatedOnly(TipTrackError):
    """A backdoor call (truth, faults) on a hardware station."""


class StationCheckFailed(TipTrackError):
    """The self-check found a device that did not identify itself or reported errors; ``report`` has them."""

    def __init__(self, report: SelfCheckReport) -> None:
        super().__init__("station self-check failed:\n" + report.summary())
        self.report = report


@dataclass(frozen=True)
class EmulatorOverrides:
    """Test hooks: replace parts of the emulated world's configuration (None = the station's defaults). The
    IMU's ``seed`` is always ``open_station``'s ``seed``."""

    imu: ImuPhysicsConfig | None = None
    mip: MipDeviceConfig | None = None
    chamber: ChamberSpec | None = None
    table_axes: tuple[TableAxisSpec, ...] | None = None
    stage: StageEmulatorConfig | None = None
    step_ns: int | None = None
    table_geometry: TableGeometry | None = None  # None: drawn from the seed (or exact, by the station file)


# ---------------------------------------------------------------------------------- emulated world from config
def _triad_overrides(triad: TriadProfile) -> TriadOverrides:
    return TriadOverrides(
        scale_factor=tuple((AXES.index(axis), ppm * 1e-6) for axis, ppm in sorted(triad.scale_factor_ppm.items())),
        noise_scale=tuple((AXES.index(axis), k) for axis, k in sorted(triad.noise_density_scale.items())),
        dead_axes=() if triad.dead_axis is None else (AXES.index(triad.dead_axis),))


def unit_overrides(unit: UnitProfile, seed: int) -> ImuUnitOverrides:
    """A unit profile's IMU faults for the emulated IMU (its added noise seeded by the unit's ``seed``)."""
    return ImuUnitOverrides(gyro=_triad_overrides(unit.gyro), accel=_triad_overrides(unit.accel), noise_seed=seed)


def _quiet_step_ns(config: StationConfig, overrides: EmulatorOverrides) -> int | None:
    """The world's long step (ns), or None; an override of the fine step turns it off unless it is a divisor."""
    step_ns = overrides.step_ns or int(round(config.emulator.step_ms * 1e6))
    quiet_ns = int(round(config.emulator.quiet_step_ms * 1e6))
    if quiet_ns <= step_ns:
        return None
    if quiet_ns % step_ns:
        raise InputError(f"must be a multiple of the physics step ({step_ns / 1e6:g} ms)",
                         where="emulator.quiet_step_ms", value=config.emulator.quiet_step_ms)
    return quiet_ns


def stage_placement(config: StationConfig) -> StagePlacement:
    """The stage's placement in the navigation frame as the station file gives it (its nominal value)."""
    section = config.geometry.stage_placement
    return StagePlacement(origin_n=tuple(section.origin_m),
                          r_nav_stage=tuple(tuple(float(v) for v in row) for row in section.rotation))


def drawn_stage_placement(config: StationConfig, seed: int) -> StagePlacement:
    """The emulated stage's true placement: the station file's nominal one moved by an error drawn (with the world's
    ``seed``) within the file's standard uncertainties, per axis of the origin and of the rotation, as a real
    stage sits where its survey says only within the survey's uncertainty. The procedures see the nominal one
    (``Station.stage_placement``); the registration finds the rest."""
    section = config.geometry.stage_placement
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x5BA7]))
    origin = np.asarray(section.origin_m, dtype=float) + rng.normal(0.0, section.sigma_m, 3)
    angle = rng.normal(0.0, np.radians(section.sigma_deg), 3)  # a small rotation about the stage's axes
    theta = float(np.linalg.norm(angle))
    k = np.array([[0.0, -angle[2], angle[1]], [angle[2], 0.0, -angle[0]], [-angle[1], angle[0], 0.0]])
    turn = np.eye(3) + (np.sin(theta) / theta * k + (1 - np.cos(theta)) / theta**2 * k @ k if theta > 0 else 0.0)
    rotation = np.asarray(section.rotation, dtype=float) @ turn
    return StagePlacement(origin_n=tuple(float(v) for v in origin),
                          r_nav_stage=tuple(tuple(float(v) for v in row) for row in rotation))


def stage_kinematics(config: StationConfig) -> StageKinematics:
    """The stage's kinematics from the station file: its linear axes' travel, the wrist's centre and the
    certificate's terms (sigma and nominal, SI)."""
    section = config.stage
    if section is None:
        return StageKinematics()
    sigma = section.certificate.sigma_si()
    terms = certificate_terms(sigma)
    nominal = {t.name: section.certificate.nominal_si(t.name) for t in terms}
    travel = {name: (float(a.min_m), float(a.max_m)) for name, a in section.axes.items() if a.kind == "linear"}
    return StageKinematics(travel=travel, wrist_offset_m=tuple(section.wrist.centre_offset_m),
                           terms=certificate_terms(sigma, nominal))


def _stage_emulator(section: CanopenStageSection, seed: int) -> StageEmulatorConfig:
    """The emulated stage of a station file's stage section: each axis with its node id, travel, scale and (if
    given) its servo's bandwidth; the bus' bit rate; the SYNC period its producing drive has by default; the true
    stage's geometry drawn (with the world's ``seed``) within the certificate, with the wrist's centre offset.
    A linear axis keeps the emulator's own limits (its maximum velocity and acceleration, which the file's
    profile defaults stay below); a rotary axis' velocity and acceleration are its limits."""
    axes: dict[str, AxisSpec | RotaryAxisSpec] = {}
    drives: dict[str, DriveSettings | RotaryDriveSettings] = {}
    for name, a in section.axes.items():
        bandwidth = {"servo_natural_frequency_hz": a.bandwidth_hz} if a.bandwidth_hz is not None else {}
        if a.kind == "rotary":
            axes[name] = RotaryAxisSpec(travel_min_rad=math.radians(a.min_deg), travel_max_rad=math.radians(a.max_deg),
                                        max_velocity_rad_s=math.radians(a.velocity_deg_s),
                                        max_acceleration_rad_s2=math.radians(a.acceleration_deg_s2),
                                        start_rad=min(max(0.0, math.radians(a.min_deg)), math.radians(a.max_deg)),
                                        **bandwidth)
            drives[name] = RotaryDriveSettings(counts_per_rev=float(a.counts_per_rev),
                                               interpolation_period_s=section.sync.period_ms / 1e3)
        else:
            axes[name] = AxisSpec(travel_min_m=float(a.min_m), travel_max_m=float(a.max_m),
                                  start_m=min(max(0.0, float(a.min_m)), float(a.max_m)), **bandwidth)
            drives[name] = DriveSettings(counts_per_m=float(a.counts_per_m),
                                         interpolation_period_s=section.sync.period_ms / 1e3)
    linear = {a.counts_per_m for a in section.axes.values() if a.kind == "linear"}
    certificate = section.certificate
    names = [t.name for t in certificate_terms({})]
    geometry = StageGeometrySpec(sigma=certificate.sigma_si(), nominal={n: certificate.nominal_si(n) for n in names},
                                 wrist_offset_m=tuple(float(v) for v in section.wrist.centre_offset_m), seed=seed)
    producer = section.sync.producer_node if section.sync.producer == "node" else None
    return StageEmulatorConfig(
        node_ids={name: a.node_id for name, a in section.axes.items()},
        bitrate=section.bitrate,
        physics=StageSpec(axes=axes, geometry=geometry),
        drive=DriveSettings(counts_per_m=float(linear.pop())) if len(linear) == 1 else DriveSettings(),
        axis_drives=drives,
        sync_period_s=section.sync.period_ms / 1e3,
        sync_producer_node=producer,
    )


def slot_seeds(seed: int, count: int) -> list[int]:
    """The units' seeds of a multi-slot fixture: spawned from the station's ``seed`` (numpy's SeedSequence),
    one per slot in the station file's order."""
    return [int(child.generate_state(1)[0]) for child in np.random.SeedSequence(seed).spawn(count)]


def _bench_slots(config: StationConfig, imu: ImuPhysicsConfig, seed: int,
                 unit: UnitProfile | None) -> tuple[BenchSlot, ...]:
    """Every slot's unit: its own seed (slot_seeds), the slot's lever arm, the slot's unit profile (else the
    station's ``unit``)."""
    if config.slots and isinstance(config.imu, Gx1ImuSection):
        raise InputError("the emulated multi-slot fixture serves MIP units only", where=f"{config.source}: imu.driver",
                         value="gx1")
    out = []
    for slot, unit_seed in zip(config.slots, slot_seeds(seed, len(config.slots))):
        profile = load_unit_profile(slot.unit) if slot.unit is not None else unit
        physics = replace(imu, seed=unit_seed, mount=replace(imu.mount, lever_arm_m=tuple(slot.lever_arm_m)),
                          unit=(unit_overrides(profile, unit_seed) if profile is not None and not profile.golden
                                else ImuUnitOverrides()))
        change = tuple(float(v) for v in profile.tip.offset_change_m) if profile is not None else (0.0, 0.0, 0.0)
        out.append(BenchSlot(slot.name, physics, label=slot.label or "",
                             tip_offset_change_m=change))  # type: ignore[arg-type]
    return tuple(out)


def emulator_spec(config: StationConfig, seed: int = 1, speed: float | None = None,
                  overrides: EmulatorOverrides | None = None, tool_serial: str = "",
                  unit: UnitProfile | None = None) -> EmulatedStationSpec:
    """The emulated world a station file describes (its devices' addresses, node ids, the rig, where the stage
    and the divot are; the tool's label ``tool_serial``, default TT-<seed>), the unit as ``unit`` (a profile)
    says (None: as drawn)."""
    o = overrides or EmulatorOverrides()
    imu = replace(o.imu or ImuPhysicsConfig(), seed=seed)
    if unit is not None and not unit.golden:
        imu = replace(imu, unit=unit_overrides(unit, seed))
    bench = SerialBenchConfig(
        speed=speed,
        step_ns=o.step_ns or int(round(config.emulator.step_ms * 1e6)),
        quiet_step_ns=_quiet_step_ns(config, o),
        imu=imu,
        mip=o.mip or MipDeviceConfig(),
        serve_gx1=config.emulator.serve_gx1 or isinstance(config.imu, Gx1ImuSection),
        chamber=o.chamber or ChamberSpec(),
        modbus_address=config.chamber.address if config.chamber is not None else 1,
        slots=_bench_slots(config, imu, seed, unit),
        table_geometry=(o.table_geometry if o.table_geometry is not None else
                        TableGeometry.drawn(TableGeometryConfig(enabled=config.emulator.table_geometry), seed)),
        **({"table_axes": o.table_axes} if o.table_axes is not None else {}),
    )
    stage: StageEmulatorConfig | None = o.stage
    if stage is None and config.stage is not None:
        stage = _stage_emulator(config.stage, seed)
    serve_cameras = config.cameras is not None and config.emulator.serve_cameras and camera_support()
    geometry = None
    if serve_cameras and config.geometry.rig is not None:  # a calibration file's rig is not rendered (yet)
        from tiptrack.vision.rig_presets import rig_preset

        geometry = rig_preset(config.geometry.rig)
    return EmulatedStationSpec(bench=bench, stage=stage, cameras=serve_cameras, geometry=geometry,
                               camera_interface=config.emulator.camera_interface,
                               camera_pacing=config.emulator.camera_pacing, tool_serial=tool_serial,
                               placement=drawn_stage_placement(config, seed),
                               divot_offset_stage_m=tuple(config.geometry.divot.offset_stage_m),
                               **({"tip_offset_change_m": tuple(unit.tip.offset_change_m)}
                                  if unit is not None and any(unit.tip.offset_change_m) else {}))


# -------------------------------------------------------------------------------------------- drivers
def _imu_driver(section: MipImuSection | Gx1ImuSection, port: str, clock: Clock) -> MipImu | Gx1Imu:
    if isinstance(section, MipImuSection):
        return MipImu(MipImuConfig(port, baudrate=section.baudrate, timeout_s=section.timeout_s,
                                   retries=section.retries), clock)
    return Gx1Imu(Gx1ImuConfig(port, baudrate=section.baudrate, rate_hz=section.rate_hz,
                               timeout_s=section.timeout_s, retries=section.retries), clock)


def _table_driver(section: Esp300Section, port: str, clock: Clock) -> Esp300Table:
    axes = {number: AxisLimits(a.min_deg, a.max_deg, a.max_velocity_dps, a.max_acceleration_dps2)
            for number, a in section.axes.items()}
    return Esp300Table(Esp300Config(port, baudrate=section.baudrate, axes=axes, timeout_s=section.timeout_s,
                                    retries=section.retries, poll_s=section.poll_s,
                                    stop_timeout_s=section.stop_timeout_s), clock)


def _chamber_driver(section: WatlowF4Section, port: str, clock: Clock) -> WatlowF4Chamber:
    limits = ChamberLimits(section.limits.min_c, section.limits.max_c, section.limits.max_ramp_c_per_min)
    return WatlowF4Chamber(WatlowF4Config(port, address=section.address, baudrate=section.baudrate, limits=limits,
                                          safe_ambient_c=section.safe_ambient_c, timeout_s=section.timeout_s,
                                          retries=section.retries, poll_s=section.poll_s), clock)


def _stage_settings(section: CanopenStageSection, port: str) -> CanopenStageSettings:
    """The driver's settings from the station file's stage section, in SI (a rotary axis' degrees in radians)."""

    def axis(a: Any) -> StageAxisSettings:  # a StageAxisSection, complete for its kind (the file's validation)
        if a.kind == "rotary":
            rad = np.radians
            return StageAxisSettings(a.node_id, kind="rotary", counts_per_rev=float(a.counts_per_rev),
                                     min_rad=float(rad(a.min_deg)), max_rad=float(rad(a.max_deg)),
                                     velocity_rad_s=float(rad(a.velocity_deg_s)),
                                     acceleration_rad_s2=float(rad(a.acceleration_deg_s2)),
                                     position_window_rad=float(rad(a.position_window_deg)))
        return StageAxisSettings(a.node_id, a.counts_per_m, a.min_m, a.max_m, a.velocity_m_s, a.acceleration_m_s2,
                                 a.position_window_m)

    axes = {name: axis(a) for name, a in section.axes.items()}
    return CanopenStageSettings(port=port, axes=axes, interface=section.interface, bitrate=section.bitrate,
                                timeout_s=section.timeout_s, sdo_timeout_s=section.sdo_timeout_s,
                                heartbeat_ms=section.heartbeat_ms, sync_period_s=section.sync.period_ms / 1e3,
                                sync_producer=section.sync.producer, sync_producer_node=section.sync_producer_node())


def _open_cameras(config: StationConfig, endpoint: dict[str, Any] | None, clock: Clock) -> Any:
    # ---- CAMERA HOOK: the camera driver (rig/tiptrack/devices/cameras_aravis.py, a CameraSet) opens the station's
    # cameras: on hardware the file's addresses (or serials), emulated the emulated cameras' endpoint
    # {"addresses", "netns"}. None (Station.cameras is None) when there are none or the core lacks the camera
    # layer.
    section = config.cameras
    if section is None or not camera_support():
        return None
    if config.emulated:
        ids = list((endpoint or {}).get("addresses") or [])
        netns = (endpoint or {}).get("netns")
    else:
        ids, netns = list(section.addresses or section.serials), section.netns
    if not ids:
        return None
    from tiptrack.devices.cameras_aravis import AravisCameraSet, CameraSettings

    settings = CameraSettings(max_skew_s=section.max_skew_s, buffer_count=section.buffer_count)
    cameras = AravisCameraSet(ids, netns=netns, settings=settings, clock=clock)
    return cameras.open()


# -------------------------------------------------------------------------------------------- the station
class Station:
    """An open station (tiptrack.station.protocol.Station): its clock, devices, operator, fixture and geometry.
    Use ``open_station``; close with ``close()`` or a ``with`` block. ``emulator``,
    ``truth()``, ``inject()`` and ``clear()`` are the emulated world's backdoor, for tests: procedures see the
    protocol only."""

    def __init__(self, config: StationConfig, clock: Clock, emulator: EmulatedStation | None) -> None:
        self.config = config
        self.clock = clock
        self.emulator = emulator
        self.imu: MipImu | Gx1Imu | None = None
        # a multi-slot fixture: each slot's IMU driver by slot name (the first slot's is ``imu``); {} without slots
        self.slot_imus: dict[str, MipImu | Gx1Imu] = {}
        self.table: Esp300Table | None = None
        self.chamber: WatlowF4Chamber | None = None
        self.stage: CanopenStage | None = None
        self.cameras: CameraSet | None = None
        self.operator: Operator = TerminalOperator(clock)
        self.fixture: Fixture = OperatorFixture(self.operator)
        self.check_report: SelfCheckReport | None = None
        self.safe_report: SafeReport | None = None
        self._opened: list[str] = []  # device names in the order they were set up
        self._closed = False
        self._host: threading.Thread | None = None  # the thread the emulated world waits for (open_station)

    # ------------------------------------------------------------------------------------------- properties
    @property
    def emulated(self) -> bool:
        """The world is emulated in this process (tests; procedures never ask)."""
        return self.emulator is not None

    @property
    def world(self) -> World | None:
        """The emulated world (to add components to), None on hardware."""
        return self.emulator.world if self.emulator is not None else None

    @property
    def name(self) -> str:
        return self.config.name

    @property
    def prompt_timeout_s(self) -> float:
        return self.config.operator.prompt_timeout_s

    @property
    def geometry(self) -> Any:
        """The station file's geometry (tiptrack.station.config.GeometrySection): the rig, the stage placement
        and the divot, each with its uncertainty."""
        return self.config.geometry

    def stage_placement(self) -> StagePlacement:
        return stage_placement(self.config)

    def stage_kinematics(self) -> StageKinematics:
        """The reference stage's kinematics as its station file and certificate give them (nominal values and
        their sigmas); the nominal chain for a station without a stage section."""
        return stage_kinematics(self.config)

    def stage_encoder_steps(self) -> dict[str, float]:
        """Each stage axis' encoder step (SI: m or rad)."""
        section = self.config.stage
        if section is None:
            return {}
        return {name: (1.0 / a.counts_per_m if a.kind == "linear" else 2.0 * math.pi / a.counts_per_rev)
                for name, a in section.axes.items()}

    def endpoints(self) -> dict[str, Any]:
        """Where each device is served (emulated) or connected (hardware)."""
        if self.emulator is not None:
            return self.emulator.endpoints()
        return {name: getattr(section, "port", None) for name, section in self.config.devices().items()}

    def device(self, name: str) -> Any:
        if name.startswith("imu@"):
            return self.slot_imus[name[len("imu@"):]]
        return {"imu": self.imu, "turntable": self.table, "chamber": self.chamber, "stage": self.stage,
                "cameras": self.cameras}[name]

    def camera_rig(self) -> Any:
        """The rig geometry as a ``_core.CameraRig``: a preset's, or the station's rig calibration file's."""
        geometry = self.config.geometry
        if geometry.rig is not None:
            from tiptrack.vision.rig_presets import rig_preset

            return rig_preset(geometry.rig)
        from tiptrack.vision_calibration.opencv_yaml import load_rig_yaml

        assert geometry.calibration is not None
        return load_rig_yaml(geometry.calibration).to_camera_rig()

    # ----------------------------------------------------------------------------------------------- opening
    def _open_devices(self) -> None:
        endpoints = self.emulator.endpoints() if self.emulator is not None else {}

        def port(name: str, section: Any, endpoint: str | None = None) -> str:
            if self.emulator is None:
                return str(section.port)
            served = endpoints.get(endpoint or name)
            if not served:
                raise InputError(f"the emulated world serves no {endpoint or name!r}",
                                 where=f"{self.config.source}: {name}")
            return served["port"] if isinstance(served, dict) else str(served)

        c = self.config
        builders = {
            "stage": lambda s: CanopenStage(_stage_settings(s, port("stage", s)), self.clock),  # opens at once
            "chamber": lambda s: _chamber_driver(s, port("chamber", s), self.clock),
            "turntable": lambda s: _table_driver(s, port("turntable", s), self.clock),
            "imu": lambda s: _imu_driver(s, port("imu", s, "imu_gx1" if isinstance(s, Gx1ImuSection) else "imu"),
                                         self.clock),
        }
        attributes = {"stage": "stage", "chamber": "chamber", "turntable": "table", "imu": "imu"}
        for name, section in c.devices().items():  # set-up order: stage, chamber, turntable, imu
            driver = builders[name](section)
            setattr(self, attributes[name], driver)
            self._opened.append(name)
            if hasattr(driver, "open"):
                driver.open()
        for index, slot in enumerate(c.slots):  # a multi-slot fixture: the first slot's unit is ``imu``
            if index == 0:
                assert self.imu is not None
                self.slot_imus[slot.name] = self.imu
                continue
            assert c.imu is not None
            served = slot_endpoint(slot.name)
            where = port(served, c.imu.model_copy(update={"port": slot.port}), served)
            driver = _imu_driver(c.imu, where, self.clock)
            self.slot_imus[slot.name] = driver
            self._opened.append(served)
            driver.open()
        if c.cameras is not None:
            self.cameras = _open_cameras(c, endpoints.get("cameras"), self.clock)
            if self.cameras is not None:
                self._opened.append("cameras")

    # ------------------------------------------------------------------------------------------- self-check
    def self_check(self) -> SelfCheckReport:
        """Ask every device who it is (identity, firmware) and read its error queue / error registers."""
        checks = []
        for name in self._opened:
            checks.append(self._check(name))
        self.check_report = SelfCheckReport(tuple(checks))
        return self.check_report

    def _check(self, name: str) -> DeviceCheck:
        identity: DeviceIdentity | None = None
        errors: list[str] = []
        problems: list[str] = []
        details: dict[str, object] = {}
        try:
            if name == "imu" or name.startswith("imu@"):
                imu = self.device(name)
                assert imu is not None
                identity = imu.identity()
                stats = imu.statistics
                if stats.rejected_frames:
                    problems.append(f"{stats.rejected_frames} corrupt frames while opening")
            elif name == "turntable":
                assert self.table is not None
                identity = self.table.identity()
                errors += [f"TE {code}: {error_message(code)}" for code in self.table.errors()]
            elif name == "chamber":
                assert self.chamber is not None
                identity = self.chamber.identity()
                if not self.chamber.units_celsius():
                    problems.append("the controller does not display degC")
                details.update(pv_c=self.chamber.temperature_c(), setpoint_c=self.chamber.setpoint_c(),
                               status=self.chamber.status_name())
                limits = self.chamber.config.limits
                if not limits.min_c <= float(details["pv_c"]) <= limits.max_c:  # type: ignore[arg-type]
                    problems.append(f"PV {details['pv_c']} degC outside the limits {limits.min_c}..{limits.max_c}")
            elif name == "stage":
                assert self.stage is not None
                identity = self.stage.identity()
                for axis in self.stage.axes:
                    register = self.stage.read_object(axis, 0x1001)[0]
                    state = state_of(self.stage.statusword(axis))
                    details[axis] = {"state": state, "nmt": self.stage.nmt_state(axis), "error_register": register}
                    if register:
                        errors.append(f"{axis}: error register 0x1001 = 0x{register:02X}, "
                                      f"error code 0x{self.stage.error_code(axis):04X}")
                    if state in ("FAULT", "FAULT REACTION ACTIVE"):
                        errors.append(f"{axis}: drive in {state}")
            elif name == "cameras":
                identities = self.cameras.identities()
                identity = DeviceIdentity("cameras", ", ".join(i.model for i in identities),
                                          ", ".join(i.firmware for i in identities),
                                          " ".join(i.serial_number for i in identities))
                details["cameras"] = [i.port for i in identities]
        except DeviceError as error:
            problems.append(str(error))
        return DeviceCheck(name, identity, tuple(errors), tuple(problems), details)

    # ------------------------------------------------------------------------------------------- teardown
    def safe(self) -> SafeReport:
        """Every device to its safe state, in reverse order of set-up (IMU idle; table stopped, motors off;
        chamber profile terminated, set point ambient; stage quick stop then disabled). Each step is bounded by
        the driver's deadlines; a failure is reported in the result, never raised."""
        results = []
        for name in reversed(self._opened):
            device = self.device(name)
            try:
                device.safe()
                results.append(SafeResult(name, True))
            except (DeviceError, OSError) as error:
                results.append(SafeResult(name, False, str(error)))
        self.safe_report = SafeReport(tuple(results))
        return self.safe_report

    def close(self) -> SafeReport | None:
        """safe(), then close the drivers, then stop the emulated world. Idempotent."""
        if self._closed:
            return self.safe_report
        self._closed = True
        try:
            report = self.safe() if self._opened else None
        finally:
            for name in reversed(self._opened):
                try:
                    self.device(name).close()
                except (DeviceError, OSError):
                    pass
            self._opened.clear()
            try:
                self.operator.close()
            except (TipTrackError, OSError):
                pass
            if self.emulator is not None:
                self.emulator.stop()
                self.emulator.clock.ungate(self._host)
            if isinstance(self.clock, RemoteClock):
                self.clock.close()
        return report

    def __enter__(self) -> Station:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---------------------------------------------------------------------------------------- backdoor
    def _emulator(self, what: str) -> EmulatedStation:
        if self.emulator is None:
            raise EmulatedOnly(f"{what} needs an emulated station; {self.config.name!r} is hardware")
        return self.emulator

    def truth(self) -> dict[str, Any]:
        """The emulated world's truth at one instant (tiptrack.emulators.backdoor.Backdoor.truth)."""
        return self._emulator("truth()").backdoor.truth()

    def inject(self, endpoint: str, fault: Fault) -> None:
        """Inject a fault (tiptrack.emulators.faults) on an endpoint: 'imu', 'imu_gx1', 'turntable', 'chamber',
        'stage' (its serial line). Drive faults: ``st.emulator.stage.inject_drive_fault(axis, code)``."""
        self._emulator("inject()").backdoor.inject(endpoint, fault)

    def clear(self, endpoint: str) -> None:
        self._emulator("clear()").backdoor.clear(endpoint)


# ------------------------------------------------------------------------------- an emulator for other processes
def start_emulator(config: StationConfig, seed: int = 1, speed: float | None = 1.0, tool_serial: str = "",
                   await_host: bool = False, unit: UnitProfile | str | Path | None = None) -> EmulatedStation:
    """Start the emulated world of an emulated station file on its real transports, for clients in other
    processes (``tiptrack emulate``); stop it with ``stop()``. ``await_host``: the world holds at time 0 until a
    host gates it through the backdoor's clock (a station file written for it: remote_station_document).
    ``unit``: a unit profile (a shipped name, a file or a UnitProfile; None: the unit as drawn)."""
    if not config.emulated:
        raise InputError("is a hardware station; only an emulated station is served", where=str(config.source),
                         value=config.name)
    profile = load_unit_profile(unit) if unit is not None else None
    emulator = EmulatedStation(emulator_spec(config, seed=seed, speed=speed, tool_serial=tool_serial, unit=profile))
    if await_host:
        emulator.clock.await_host()
    emulator.start()
    return emulator


def remote_station_document(config: StationConfig, emulator: EmulatedStation, socket_path: str) -> dict[str, Any]:
    """A hardware-style station file for the running ``emulator``: every device's section of ``config`` with the
    emulator's endpoint as its port, the cameras' addresses and network namespace, the geometry, the station's ids,
    product and calibration certificates, and the clock from the emulator's backdoor socket. Any station tool can
    then be pointed at the emulator as at a bench."""
    endpoints = emulator.endpoints()
    document: dict[str, Any] = {"name": f"{config.name}-remote", "emulated": False,
                                "clock": {"source": "emulator", "socket": socket_path}}
    for name, section in config.devices().items():
        data = section.model_dump(mode="json", exclude_none=True)
        if name == "imu":
            served = endpoints["imu_gx1" if isinstance(section, Gx1ImuSection) else "imu"]
        elif name == "stage":
            served = (endpoints.get("stage") or {}).get("port")
        else:
            served = endpoints.get(name)
        if served is None:
            raise TipTrackError(f"the emulated world serves no {name}")
        data["port"] = served
        document[name] = data
    cameras = endpoints.get("cameras") or {}
    if config.cameras is not None and cameras.get("addresses") and cameras.get("interface") == "gige":
        document["cameras"] = {**config.cameras.model_dump(mode="json", exclude_none=True),
                               "addresses": list(cameras["addresses"]), "netns": cameras.get("netns")}
    document["geometry"] = config.geometry.model_dump(mode="json", exclude_none=True)
    # what a run records of the station: its ids, its product, its instruments' calibration certificates
    document.update(config.model_dump(mode="json", include={"station_id", "fixture_id", "product", "calibration"},
                                      exclude_none=True))
    return document


def make_operator(choice: str | OperatorChoice | Operator | None, config: StationConfig, clock: Clock,
                  emulator: EmulatedStation | None, person: Operator | None = None) -> Operator:
    """The station's operator: ``None`` is the emulated operator on the emulated station and a person at the
    terminal on a bench; ``terminal``; ``web`` (``person``, the station interface's operator, answers; the
    emulated world's hands then carry the action out, as for ``terminal``); ``emulated`` (the in-process
    world's, or that of the emulator a station file's clock points at); ``emulated:SOCKET`` (a ``tiptrack
    emulate`` in another process); or an Operator."""
    if choice is not None and not isinstance(choice, (str, OperatorChoice)):
        return choice
    if isinstance(choice, str):
        choice = parse_operator(choice)
    if choice is None:
        choice = OperatorChoice("emulated" if emulator is not None else "terminal")
    if choice.kind == "web" and person is None:
        raise InputError("the web operator answers at the station interface: start it with `tiptrack station "
                         "serve`", where="--operator", value=str(choice))
    if choice.kind in ("terminal", "web"):
        answering = person if choice.kind == "web" and person is not None else TerminalOperator(clock)
        if emulator is not None:  # a person answers; the emulated world's hands then do what they confirmed
            return PersonAtEmulatedStation(answering, EmulatedOperator(InProcessChannel(emulator.backdoor), clock))
        return answering
    if choice.socket is not None:
        return EmulatedOperator(BackdoorClient(choice.socket), clock, where=str(choice.socket))
    if emulator is not None:
        return EmulatedOperator(InProcessChannel(emulator.backdoor), clock)
    if config.clock.socket is not None:
        return EmulatedOperator(BackdoorClient(config.clock.socket), clock, where=config.clock.socket)
    raise InputError("the emulated operator needs an emulated station (or emulated:SOCKET, the backdoor socket of a "
                     "`tiptrack emulate`)", where="--operator", value=str(choice))


def open_station(config: StationConfig | str | Path = "emulated", *, seed: int = 1, speed: float | None = None,
                 overrides: EmulatorOverrides | None = None, require_ok: bool = True,
                 operator: str | OperatorChoice | Operator | None = None, tool_serial: str = "",
                 prompt_log: PromptLog | None = None, unit: UnitProfile | str | Path | None = None,
                 person: Operator | None = None) -> Station:
    """Open a station (a StationConfig, a built-in name or a file). Emulated: start the world (``seed`` seeds
    the IMU's true errors and the tool's build, ``speed`` is simulated seconds per wall second, None = as fast
    as possible, ``tool_serial`` is the label on the tool, default TT-<seed>), open the drivers on its
    endpoints. A station file whose clock is an emulator's (``tiptrack emulate --write-station``) runs on that
    world's time, gated like the in-process one. ``operator``: see ``make_operator``; ``prompt_log`` receives
    every prompt and its answer (tiptrack.operators.recording); ``person`` answers for ``operator='web'``.
    ``unit``: the emulated unit's profile (a shipped name, a file or a UnitProfile; None: the unit as drawn; refused on a hardware station). Then run the self-check;
    StationCheckFailed (with the report) if a device fails it and ``require_ok``. The station is closed again if
    anything fails while opening."""
    if not isinstance(config, StationConfig):
        config = load_station(config)
    if speed is not None and not speed > 0:
        raise InputError("must be positive or None (as fast as possible)", where="speed", value=speed)
    emulator: EmulatedStation | None = None
    if config.emulated:
        profile = load_unit_profile(unit) if unit is not None else None
        emulator = EmulatedStation(emulator_spec(config, seed, speed, overrides, tool_serial, profile))
        clock: Clock = emulator.clock
    else:
        if unit is not None:
            refuse_on_hardware(config.name, unit)
        if speed is not None or overrides is not None:
            raise InputError("speed and emulator overrides apply to an emulated station only",
                             where=str(config.source or config.name), value=speed)
        clock = RemoteClock(config.clock.socket) if config.clock.socket is not None else WallClock()
    station = Station(config, clock, emulator)
    try:
        if emulator is not None:
            # the world waits for this thread, the one that runs the procedures: it computes in no simulated time
            # (SimulatedClock, "The host gate")
            station._host = threading.current_thread()  # noqa: SLF001 - the factory's own step
            emulator.clock.gate(station._host)  # noqa: SLF001
            emulator.start()
        elif isinstance(clock, RemoteClock):
            clock.gate()  # the remote world waits for this thread likewise
        station.operator = make_operator(operator, config, clock, emulator, person)
        if prompt_log is not None:
            station.operator = RecordingOperator(station.operator, clock, prompt_log)
        station.fixture = OperatorFixture(station.operator, timeout_s=config.operator.prompt_timeout_s)
        station._open_devices()  # noqa: SLF001 - the factory's own step
        report = station.self_check()
        if require_ok and not report.ok:
            raise StationCheckFailed(report)
    except BaseException:
        station.close()
        raise
    return station
