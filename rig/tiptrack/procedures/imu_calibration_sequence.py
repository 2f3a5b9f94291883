"""The calibration sequence on the two-axis table: static orientations and spins, recorded into windows.

**The table and what it can excite.** Axis 1 (outer, azimuth) turns about the vertical, axis 2 (inner, tilt)
about the outer frame's horizontal x; the IMU sits on the inner platform (turntable_physics.py). In platform
axes gravity is ``-g [0, sin(tilt), cos(tilt)]`` whatever the azimuth, and an azimuth spin at rate w is
``w [0, sin(tilt), cos(tilt)]``: both always lie in the platform's y-z plane. So with one mounting the IMU
never sees gravity or a spin along the direction of the tilt axis, and three of the nine terms of each
triad's matrix (and of the g-sensitivity) are not observable. The sequence therefore runs in two mountings of
the IMU on its fixture (``Mount``), turned through the station's ``fixture`` (the operator, prompted with a
picture of the orientation, or a motorized fixture). The defaults: ``A`` (IMU axes = platform axes) and ``S`` (the IMU's (1,1,1) along
the tilt axis, so that every IMU axis has 0.816 of its length in the plane the table excites). The tilt travel
(+-90 deg on the ESP300 driver's default limits) covers half of that plane's circle: an axis sees both signs of
gravity, though not always the full +-1 g; spins reach both signs by the sign of the rate.

**Windows.** Each static orientation is held for ``settle_s`` (discarded) plus ``static_dwell_s`` (the window);
each spin segment likewise after the rate ramp. Spins run in ABBA order (+w, -w, -w, +w) so that a bias drifting
linearly in time cancels from the scale factor. Every window passes the steadiness test of
``static_detection.py`` or the sequence stops with its diagnostic.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tiptrack.clock import Clock
from tiptrack.devices.interfaces import Fixture, ImuSource, RateTable
from tiptrack.procedures.imu_calibration_estimation import Window, centripetal_operator
from tiptrack.procedures.static_detection import StaticDetectionError, StaticDetectorConfig, require_steady
from tiptrack.station.protocol import Station

logger = logging.getLogger(__name__)

STANDARD_GRAVITY = 9.80665
EARTH_RATE_RAD_S = 7.292115e-5
AZIMUTH, TILT = 1, 2

Progress = Callable[[float, str], None]
RawSink = Callable[[str, dict[str, np.ndarray]], None]


def _no_progress(_fraction: float, _message: str) -> None:
    return None


def _no_sink(_name: str, _arrays: dict[str, np.ndarray]) -> None:
    return None


def _skew_mount() -> tuple[tuple[float, ...], ...]:
    """A rotation whose IMU (1,1,1) direction is the platform x (tilt) axis."""
    e = np.ones(3) / math.sqrt(3.0)
    a = np.array([1.0, -1.0, 0.0]) / math.sqrt(2.0)
    b = np.cross(e, a)
    imu_from_platform = np.stack([e, a, b], axis=1)  # columns: platform x, y, z in IMU axes
    platform_from_imu = imu_from_platform.T
    return tuple(tuple(float(v) for v in row) for row in platform_from_imu)


@dataclass(frozen=True)
class Mount:
    name: str
    platform_from_imu: tuple[tuple[float, ...], ...]

    @property
    def matrix(self) -> np.ndarray:
        return np.asarray(self.platform_from_imu, dtype=float)


MOUNT_A = Mount("A", ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)))
# The three calibration mountings put each IMU axis once along the platform y (both signs of gravity and of an
# azimuth spin, by the tilt) and once along the platform z (spins of both signs, gravity of one): every axis is
# spun in two mountings. (The first X mounting had IMU y along the tilt axis, so the y gyro was spun in
# one mounting only: its scale-factor sigma was 30 ppm against 13-17 ppm for x and z, and fresh units came out
# at up to 109 ppm from truth. The accelerometer's y, likewise, was its worst axis.)
MOUNT_X = Mount("X", ((0.0, 0.0, 1.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0)))  # IMU x along the platform y, y along z
MOUNT_Y = Mount("Y", ((-1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, -1.0)))  # IMU y along y, z upside down
MOUNT_Z = Mount("Z", ((0.0, 1.0, 0.0), (0.0, 0.0, 1.0), (1.0, 0.0, 0.0)))  # IMU z along y, x along z
MOUNT_S = Mount("S", _skew_mount())


@dataclass(frozen=True)
class SequenceConfig:
    """The plan. Angles in degrees, rates in deg/s, times in seconds of run time."""

    mounts: tuple[Mount, ...] = (MOUNT_X, MOUNT_Y, MOUNT_Z)
    # 12 tilts 15 deg apart, visited in steps of 105 deg so that consecutive windows differ in both sin and cos
    # (the bias wanders between windows; far-apart neighbours make each pair informative)
    static_tilts_deg: tuple[float, ...] = (-90.0, 15.0, -60.0, 45.0, -30.0, 75.0, 0.0, -75.0, 30.0, -45.0, 60.0,
                                           -15.0)
    # Many short windows rather than few long ones: the 3DM-GX1's bias wanders by ~0.2 mg / 0.02 deg/s within
    # 10-30 s (its Gauss-Markov bank), which a longer window does not average away, while neighbours a few
    # seconds apart share most of it; so the scale factors come from many quick contrasts. Against the
    # emulator's truth (ten units each, docs/procedures-imu.md): 6 s statics x 3 passes and 8 s spins x 2
    # cycles gave an honest accel scale-factor sigma of 37 ppm; 3 s x 6 passes and 4 s x 4 cycles give 28 ppm
    # (gyro 21 -> 16.5 ppm) for 20 % more table time (~3300 s).
    static_repeats: int = 6  # passes over the tilts per mounting
    holdout_tilts_deg: tuple[float, ...] = (-52.5, 37.5)  # validation orientations, not fitted
    static_dwell_s: float = 3.0
    settle_s: float = 0.5
    spin_rates_dps: tuple[float, ...] = (90.0, 180.0, 270.0)
    holdout_rates_dps: tuple[float, ...] = (135.0,)
    spin_segment_s: float = 4.0
    spin_cycles: int = 4  # cycles of four windows per rate
    spin_tilts_deg: dict[str, tuple[float, ...]] | None = None  # per mount; None = derived from the mount
    rate_hz: float = 100.0
    move_velocity_dps: float = 150.0
    acceleration_dps2: float = 400.0
    tilt_limits_deg: tuple[float, float] = (-90.0, 90.0)
    gravity_m_s2: float = STANDARD_GRAVITY
    earth_rate: bool = False
    latitude_deg: float = 45.0
    detector: StaticDetectorConfig = field(default_factory=StaticDetectorConfig)
    move_timeout_s: float = 60.0
    # statics spread between the spin sets (interleaved_plan) rather than all before them
    interleave: bool = True
    # where the IMU's accelerometers sit from the table axes' intersection (m, inner-platform axes), nominally: a
    # spin reads the centripetal force w x (w x r) there, which the spins' reference force carries, and the
    # accelerometer's fit estimates the nominal's correction per mounting (imu_calibration_estimation.
    # lever_arm_columns). On the axis the nominal is 0 and the correction is still fitted: no unit's proof masses
    # are on the axis to the 0.01 mm that would make 22 mg/mm at 270 deg/s negligible (docs/procedures-imu.md).
    # A multi-slot fixture's slot: the station file's lever arm (the batch sets it). None: the spins' reference
    # force is gravity alone and no correction is fitted (a unit known to be on the axis)
    lever_arm_m: tuple[float, float, float] | None = (0.0, 0.0, 0.0)
    # a window the static detector judges not steady: "stop" raises StaticDetectionError (the phase stops: the
    # IMU calibration, whose every window serves its mounting's observability), "skip" keeps its raw stream,
    # marks it (RecordedWindow.unsteady) and goes on (the thermal cycle's slices, dozens of like windows hours
    # apart, where one disturbed window must not cost a unit its cycle)
    unsteady_windows: str = "stop"

    def __post_init__(self) -> None:
        if self.unsteady_windows not in ("stop", "skip"):
            raise ValueError(f"IMU sequence: unsteady_windows must be 'stop' or 'skip', got {self.unsteady_windows!r}")

    def spin_tilts(self, mount: Mount) -> tuple[float, ...]:
        """Tilts at which an azimuth spin puts the most rate on each IMU axis that the mounting lets the table
        excite (>= 0.5 of its length in the platform y-z plane)."""
        if self.spin_tilts_deg is not None and mount.name in self.spin_tilts_deg:
            return self.spin_tilts_deg[mount.name]
        r = mount.matrix
        tilts = []
        for i in range(3):
            y, z = r[1, i], r[2, i]
            if math.hypot(y, z) < 0.5:
                continue
            phi = math.degrees(math.atan2(y, z))
            if phi > 90.0:
                phi -= 180.0
            if phi < -90.0:
                phi += 180.0
            phi = min(max(phi, self.tilt_limits_deg[0]), self.tilt_limits_deg[1])
            tilts.append(round(phi, 3))
        return tuple(tilts)

    def planned_duration_s(self) -> float:
        statics = len(self.static_tilts_deg) * self.static_repeats + len(self.holdout_tilts_deg)
        per_static = self.static_dwell_s + self.settle_s + 2.0
        spins = sum(len(self.spin_tilts(m)) for m in self.mounts) * (len(self.spin_rates_dps) + len(self.holdout_rates_dps))
        per_spin = 4 * self.spin_cycles * (self.spin_segment_s + self.settle_s + 1.5)
        return len(self.mounts) * statics * per_static + spins * per_spin


@dataclass
class CalibrationRig:
    """What the sequence drives, taken from a station: the clock, the IMU stream, the table, the IMU's
    temperature (a callable returning degC, or None) and the fixture (None: one mounting only)."""

    clock: Clock
    imu: ImuSource
    table: RateTable
    temperature: Callable[[], float] | None = None
    fixture: Fixture | None = None

    @staticmethod
    def from_station(station: Station) -> CalibrationRig:
        """The station's clock, IMU (and its own temperature reading), rate table and fixture."""
        if station.imu is None or station.table is None:
            raise ValueError(f"the IMU calibration needs the station's IMU and rate table; {station.name!r} has "
                             f"{'no IMU' if station.imu is None else 'no rate table'}")
        return CalibrationRig(clock=station.clock, imu=station.imu, table=station.table,
                              temperature=station.imu.temperature_c, fixture=station.fixture)


@dataclass
class RecordedWindow:
    window: Window
    holdout: bool
    raw: dict[str, np.ndarray]
    # the static detector's verdict when it judged the window not steady and the plan skips such windows
    # (SequenceConfig.unsteady_windows = "skip"): the message; the window is then not to be fitted
    unsteady: str = ""


@dataclass
class Samples:
    t_ns: np.ndarray
    dtheta: np.ndarray
    dvel: np.ndarray


class SampleGapError(RuntimeError):
    pass


class Recorder:
    """IMU windows: the stream is started once the table has settled, the window is its first samples, and it
    is stopped again. So no sample of a move or a ramp is ever buffered, whatever the stream's lag behind the
    run clock (the emulated world runs ahead of the reader at speed None; a serial line buffers), and a window
    never depends on mapping device time to run time. A window with a gap in its device time is refused."""

    def __init__(self, rig: CalibrationRig, rate_hz: float) -> None:
        self.rig = rig
        self.rate_hz = rate_hz
        self.period_ns = int(round(1e9 / rate_hz))
        self.samples_read = 0
        # run time allowed for a stream command's reply (a generous margin over the device's own timeout)
        self.command_timeout_s = 10.0
        self.stale_dropped = 0

    def window(self, seconds: float) -> Samples:
        """``seconds`` of contiguous samples from a freshly started stream. Samples before a gap in device time
        are stale (buffered before the stream was stopped: a resumed stream may deliver them first) and are
        dropped; a window that cannot be made contiguous within a few top-ups fails with SampleGapError."""
        count = max(1, int(round(seconds * self.rate_hz)))
        imu = self.rig.imu
        imu.start_stream(self.rate_hz, timeout_s=self.command_timeout_s)
        try:
            have = self._read(count)
            for _ in range(4):
                gaps = np.flatnonzero((np.diff(have.t_ns) > 1.5 * self.period_ns) | (np.diff(have.t_ns) <= 0))
                if gaps.size == 0 and have.t_ns.shape[0] >= count:
                    break
                if gaps.size:
                    cut = int(gaps[-1]) + 1
                    self.stale_dropped += cut
                    have = Samples(have.t_ns[cut:], have.dtheta[cut:], have.dvel[cut:])
                more = self._read(count - have.t_ns.shape[0]) if have.t_ns.shape[0] < count else None
                if more is not None:
                    have = Samples(np.concatenate([have.t_ns, more.t_ns]), np.concatenate([have.dtheta, more.dtheta]),
                                   np.concatenate([have.dvel, more.dvel]))
            else:
                raise SampleGapError(f"IMU window of {count} samples keeps gaps in its device time: the stream "
                                     f"loses samples")
        finally:
            imu.stop_stream(timeout_s=self.command_timeout_s)
        return have

    def _read(self, count: int) -> Samples:
        # generous in run time: at a finite speed factor a starved host reads slower than the world streams
        batch = self.rig.imu.read(count, timeout_s=max(300.0, 10.0 * count / self.rate_hz))
        self.samples_read += count
        return Samples(np.asarray(batch.t_ns, dtype=np.int64), np.asarray(batch.dtheta), np.asarray(batch.dvel))

    def settle(self, seconds: float) -> None:
        if seconds > 0:
            self.rig.clock.sleep(seconds)

    def until_done(self, axes: tuple[int, ...], timeout_s: float) -> None:
        for axis in axes:
            self.rig.table.wait_done(axis, timeout_s)

    def temperature(self) -> float:
        return float(self.rig.temperature()) if self.rig.temperature is not None else float("nan")


def platform_gravity(tilt_deg: float, g: float) -> np.ndarray:
    t = math.radians(tilt_deg)
    return -g * np.array([0.0, math.sin(t), math.cos(t)])


def platform_spin(tilt_deg: float, rate_dps: float) -> np.ndarray:
    t = math.radians(tilt_deg)
    return math.radians(rate_dps) * np.array([0.0, math.sin(t), math.cos(t)])


def platform_centripetal(rate_platform: np.ndarray, lever_arm_m: tuple[float, float, float]) -> np.ndarray:
    """The specific force w x (w x r) of a point at r (inner-platform axes) on the platform turning at a constant
    w (platform axes): what a unit off the azimuth axis reads in a spin besides gravity."""
    return centripetal_operator(rate_platform) @ np.asarray(lever_arm_m, dtype=float)


def platform_earth_rate(azimuth_deg: float, tilt_deg: float, latitude_deg: float) -> np.ndarray:
    lat = math.radians(latitude_deg)
    w_n = EARTH_RATE_RAD_S * np.array([math.cos(lat), 0.0, -math.sin(lat)])
    a, t = math.radians(azimuth_deg), math.radians(tilt_deg)
    rz = np.array([[math.cos(a), -math.sin(a), 0.0], [math.sin(a), math.cos(a), 0.0], [0.0, 0.0, 1.0]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, math.cos(t), -math.sin(t)], [0.0, math.sin(t), math.cos(t)]])
    return (rz @ rx).T @ w_n


def _window(label: str, kind: str, mount: Mount, batch: Any, rate_platform: np.ndarray,
            force_platform: np.ndarray, temperatures: tuple[float, float], duration_s: float,
            rate_hz: float, detector: StaticDetectorConfig, lever_arm_free: bool = False,
            skip_unsteady: bool = False) -> RecordedWindow:
    dt = 1.0 / rate_hz
    gyro = np.asarray(batch.dtheta) / dt
    accel = np.asarray(batch.dvel) / dt
    unsteady = ""
    try:
        require_steady(label, gyro, accel, rate_hz, detector)
    except StaticDetectionError as error:
        if not skip_unsteady:
            raise
        unsteady = str(error)
        logger.warning("IMU window skipped: %s", error)
    to_imu = mount.matrix.T
    t0, t1 = temperatures
    window = Window(
        label=label, kind=kind, rate=to_imu @ rate_platform, force=to_imu @ force_platform,
        gyro=gyro.mean(axis=0), accel=accel.mean(axis=0),
        gyro_var=_variance_of_mean(gyro), accel_var=_variance_of_mean(accel), duration_s=duration_s,
        t_start_ns=int(batch.t_ns[0]), temperature_c=0.5 * (t0 + t1),
        temperature_rate_c_s=(t1 - t0) / duration_s if duration_s > 0 else 0.0, mount=mount.name,
        lever_arm_free=lever_arm_free)
    raw = {"t_ns": np.asarray(batch.t_ns), "dtheta": np.asarray(batch.dtheta), "dvel": np.asarray(batch.dvel)}
    return RecordedWindow(window=window, holdout=False, raw=raw, unsteady=unsteady)


def _variance_of_mean(x: np.ndarray, block: int = 25) -> np.ndarray:
    """Variance of a window mean from the scatter of block means (counts the band-limit's correlation)."""
    blocks = x.shape[0] // block
    if blocks < 4:
        return np.var(x, axis=0) / x.shape[0]
    means = x[: blocks * block].reshape(blocks, block, 3).mean(axis=1)
    return np.var(means, axis=0, ddof=1) / blocks


def run_static(rec: Recorder, config: SequenceConfig, mount: Mount, tilt_deg: float, label: str,
               azimuth_deg: float = 0.0) -> RecordedWindow:
    table = rec.rig.table
    # the azimuth is continuous and does not change the gravity in platform axes: the nearest turn will do
    here = float(table.position_deg(AZIMUTH))
    table.move_to(AZIMUTH, 360.0 * round((here - azimuth_deg) / 360.0) + azimuth_deg, config.move_velocity_dps)
    table.move_to(TILT, tilt_deg, config.move_velocity_dps)
    rec.until_done((AZIMUTH, TILT), config.move_timeout_s)
    rec.settle(config.settle_s)
    tilt_actual = float(table.position_deg(TILT))
    azimuth_actual = float(table.position_deg(AZIMUTH))
    t0 = rec.temperature()
    batch = rec.window(config.static_dwell_s)
    t1 = rec.temperature()
    rate = platform_earth_rate(azimuth_actual, tilt_actual, config.latitude_deg) if config.earth_rate else np.zeros(3)
    return _window(label, "static", mount, batch, rate, platform_gravity(tilt_actual, config.gravity_m_s2),
                   (t0, t1), config.static_dwell_s, config.rate_hz, config.detector,
                   skip_unsteady=config.unsteady_windows == "skip")


def run_spin_set(rec: Recorder, config: SequenceConfig, mount: Mount, tilt_deg: float, rate_dps: float,
                 label: str) -> list[RecordedWindow]:
    """The windows of one spin rate, ``4 * spin_cycles`` of them.

    At a tilt other than +-90 deg the azimuth rate reverses in ABBA order (+w, -w, -w, +w) at a constant tilt:
    a bias drifting linearly cancels from the scale factor, and the specific force is the same in every window,
    so the gyro's g-sensitivity G f is an even term (with the bias, a|u| and n u^2), apart from the scale factor.

    At +-90 deg (an IMU axis along the platform y) each cycle walks the four combinations of tilt and rate sign,
    changing one of them per window: (+90, +w), (-90, +w), (-90, -w), (+90, -w). That axis' rate then alternates
    sign from window to window (its scale factor is measured between neighbours, seconds apart, which the bias
    wander cannot fake), its gravity changes sign every two windows (the same for the accelerometer), and over a
    cycle rate and specific force are uncorrelated, so G_yy is not confounded with the scale factor. (The first
    version flipped the tilt alone: rate and gravity reversed together and G_yy g was odd like the scale factor.)"""
    table = rec.rig.table
    both_tilts = abs(abs(tilt_deg) - 90.0) < 1e-6
    if both_tilts:
        plan = [(tilt_deg, 1.0), (-tilt_deg, 1.0), (-tilt_deg, -1.0), (tilt_deg, -1.0)] * config.spin_cycles
    else:
        plan = [(tilt_deg, sign) for sign in (1.0, -1.0, -1.0, 1.0) * config.spin_cycles]
    out = []
    current_rate = 0.0
    current_tilt = None
    for k, (tilt, sign) in enumerate(plan):
        w = sign * rate_dps
        if tilt != current_tilt:
            table.move_to(TILT, tilt, config.move_velocity_dps)
            rec.until_done((TILT,), config.move_timeout_s)
            tilt_actual = float(table.position_deg(TILT))
            current_tilt = tilt
            moved = True
        else:
            moved = False
        if w != current_rate:
            table.spin(AZIMUTH, w)
            rec.settle(abs(w - current_rate) / config.acceleration_dps2 + config.settle_s)
            current_rate = w
        elif moved:
            rec.settle(config.settle_s)
        t0 = rec.temperature()
        batch = rec.window(config.spin_segment_s)
        t1 = rec.temperature()
        rate_platform = platform_spin(tilt_deg=tilt_actual, rate_dps=w)
        if config.earth_rate:
            # the Earth rate's vertical part turns with the platform like the spin; its horizontal part averages out
            vertical = -EARTH_RATE_RAD_S * math.sin(math.radians(config.latitude_deg))  # nav z (down) component
            rate_platform = rate_platform + platform_spin(tilt_actual, math.degrees(-vertical))
        force_platform = platform_gravity(tilt_actual, config.gravity_m_s2)
        if config.lever_arm_m is not None:
            force_platform = force_platform + platform_centripetal(rate_platform, config.lever_arm_m)
        out.append(_window(f"{label} tilt {tilt:+g} {w:+g}dps #{k}", "rate", mount, batch, rate_platform,
                           force_platform, (t0, t1), config.spin_segment_s, config.rate_hz, config.detector,
                           lever_arm_free=config.lever_arm_m is not None,
                           skip_unsteady=config.unsteady_windows == "skip"))
    table.stop(AZIMUTH)
    rec.until_done((AZIMUTH,), config.move_timeout_s)
    return out


def interleaved_plan(statics: list[Any], spin_sets: list[Any], interleave: bool = True
                     ) -> list[tuple[str, Any]]:
    """The order of one mounting's steps: ("static", (index, step)) and ("spin", step).

    Interleaved (the default), the statics are spread in equal chunks before, between and after the spin sets.
    During a spin set the spun axis' bias is not seen directly (its even terms a|u| + n u^2 are fitted from the
    same windows), so the fit interpolates the bias wander across it from the statics on either side; with all
    the statics first, that gap was a whole mounting's spins (~600 s, where the 3DM-GX1 wanders by several
    0.01 deg/s), with the chunks it is one spin set (~80 s). Same windows, same time."""
    numbered = [("static", (index, step)) for index, step in enumerate(statics)]
    spins = [("spin", step) for step in spin_sets]
    if not interleave or not spins:
        return numbered + spins
    slots = len(spins) + 1
    plan: list[tuple[str, Any]] = []
    for k in range(slots):
        plan.extend(numbered[k * len(numbered) // slots:(k + 1) * len(numbered) // slots])
        if k < len(spins):
            plan.append(spins[k])
    return plan


def ensure_mounting(rig: CalibrationRig, config: SequenceConfig, mount: Mount) -> None:
    """The IMU in ``mount`` on its fixture: unless the fixture says it is there already, the table's tilt goes
    to 0 and the fixture is turned (an operator prompt with the orientation's picture). Without a fixture the
    IMU stays as it is."""
    if rig.fixture is None or rig.fixture.mounting == mount.name:
        return
    rig.table.motor_on(TILT)
    rig.table.move_to(TILT, 0.0, config.move_velocity_dps)
    rig.table.wait_done(TILT, config.move_timeout_s)
    rig.fixture.mount_imu(mount.name, mount.matrix)


def steady_windows(recorded: list[RecordedWindow]) -> list[Window]:
    """The windows to fit: those the static detector did not judge unsteady (SequenceConfig.unsteady_windows)."""
    return [r.window for r in recorded if not r.unsteady]


def run_sequence(rig: CalibrationRig, config: SequenceConfig, progress: Progress = _no_progress,
                 raw_sink: RawSink = _no_sink, name: str = "imu_calibration",
                 mounts: tuple[Mount, ...] | None = None) -> list[RecordedWindow]:
    """Run the whole plan (every mounting; the last one is left on the fixture). Returns the windows in time
    order, hold-outs marked."""
    mounts = config.mounts if mounts is None else mounts
    if len(mounts) > 1 and rig.fixture is None:
        raise ValueError(
            "the calibration needs the IMU in more than one mounting (one mounting leaves three terms of each "
            "triad's matrix unobservable on this table) but the station has no fixture to turn it")
    table = rig.table
    for axis in (AZIMUTH, TILT):
        table.motor_on(axis)
        table.set_acceleration(axis, config.acceleration_dps2)
    rec = Recorder(rig, config.rate_hz)
    out: list[RecordedWindow] = []
    steps_total = sum(len(config.static_tilts_deg) * config.static_repeats + len(config.holdout_tilts_deg)
                      + len(config.spin_tilts(m)) * (len(config.spin_rates_dps) + len(config.holdout_rates_dps))
                      for m in mounts)
    done = 0
    for mount in mounts:
        ensure_mounting(rig, config, mount)
        statics = [(t, False) for t in config.static_tilts_deg * config.static_repeats]
        # interleave the hold-outs so that they sample the same part of the bias wander
        for k, t in enumerate(config.holdout_tilts_deg):
            statics.insert(min(len(statics), (k + 1) * len(statics) // (len(config.holdout_tilts_deg) + 1)),
                           (t, True))
        rates = [(r, False) for r in config.spin_rates_dps] + [(r, True) for r in config.holdout_rates_dps]
        spin_sets = [(tilt, rate, holdout) for tilt in config.spin_tilts(mount) for rate, holdout in rates]
        for kind, step in interleaved_plan(statics, spin_sets, config.interleave):
            if kind == "static":
                index, (tilt, holdout) = step
                label = f"{mount.name} #{index} tilt {tilt:+g}" + (" (hold-out)" if holdout else "")
                recorded = run_static(rec, config, mount, tilt, label)
                recorded.holdout = holdout
                out.append(recorded)
                raw_sink(f"{name}/{label}", recorded.raw)
                done += 1
                progress(done / steps_total, label)
                continue
            tilt, rate, holdout = step
            label = f"{mount.name} spin at tilt {tilt:+g}" + (" (hold-out)" if holdout else "")
            for recorded in run_spin_set(rec, config, mount, tilt, rate, label):
                recorded.holdout = holdout
                out.append(recorded)
                raw_sink(f"{name}/{recorded.window.label}", recorded.raw)
            done += 1
            progress(done / steps_total, f"{label} {rate:g} deg/s")
    table.move_to(TILT, 0.0, config.move_velocity_dps)
    table.wait_done(TILT, config.move_timeout_s)
    return out
