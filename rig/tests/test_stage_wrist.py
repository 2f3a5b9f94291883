"""The stage's wrist: rotary CiA 402 drives for roll and pitch (counts per revolution, travel limits, a 40 Hz servo
in radians), their exact piecewise-quadratic tracks, the station file's axes and bandwidths in the emulated stage,
and the tool clamped in the wrist: it moves only as the drives move it, its true pose the true stage's forward
kinematics at the axes' true positions (the geometric errors in the pose, never in the encoders), and the IMU's
rates from the same pose."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from tiptrack.emulators.emulated_stage import EmulatedStage, StageEmulatorConfig
from tiptrack.emulators.imu_physics import ImuErrorConfig, ImuPhysics, ImuPhysicsConfig
from tiptrack.emulators.sim_clock import SimulatedClock
from tiptrack.emulators.slcan_adapter import CanFrame
from tiptrack.emulators.stage_geometry import StageGeometrySpec
from tiptrack.emulators.stage_physics import RotaryAxisSpec, StagePhysics, StageSpec, wrist_axes
from tiptrack.emulators.tool_motion import WRIST_R_W_B, ToolGeometry, ToolMotion, ToolMotionConfig
from tiptrack.emulators.world import World
from tiptrack.frames import StagePlacement
from tiptrack.station.config import load_station
from tiptrack.station.factory import emulator_spec

COUNTS_PER_REV = 4194304
SIGMA = {"scale_linear": 5e-6, "straightness": 1e-6, "squareness": 1e-5, "angular": 1e-5, "scale_rotary": 2e-5,
         "wobble": 1e-5, "rotary_offset": 5e-6}
NO_ERRORS = ImuErrorConfig(white_noise=False, bias_drift=False, deterministic=False, thermal=False,
                           quantization=False, saturation=False, bandwidth=False)


class Bench:
    """The emulated stage in a world stepped by hand (no threads), and a bare SDO client on its bus."""

    def __init__(self, geometry: StageGeometrySpec | None = None) -> None:
        self.world = World(SimulatedClock(speed=None))
        config = StageEmulatorConfig(physics=StageSpec(axes=wrist_axes(), geometry=geometry))
        self.stage = EmulatedStage(self.world, config)
        self.frames: list[CanFrame] = []
        self.stage.bus.attach(self.frames.append)

    def sdo(self, axis: str, command: int, index: int, sub: int, value: int = 0, abort: bool = False) -> bytes:
        node = self.stage.config.node_ids[axis]
        self.frames.clear()
        request = struct.pack("<BHB", command, index, sub) + (value & 0xFFFFFFFF).to_bytes(4, "little")
        with self.world.lock:
            self.stage.bus.transmit(CanFrame(0x600 + node, request), self.frames.append)
        (answer,) = [f.data for f in self.frames if f.can_id == 0x580 + node]
        assert abort or answer[0] != 0x80, f"abort 0x{struct.unpack_from('<I', answer, 4)[0]:08X}"
        return answer

    def read_i32(self, axis: str, index: int, sub: int = 0) -> int:
        return struct.unpack_from("<i", self.sdo(axis, 0x40, index, sub), 4)[0]

    def write(self, axis: str, index: int, value: int, size: int, sub: int = 0) -> None:
        self.sdo(axis, {1: 0x2F, 2: 0x2B, 4: 0x23}[size], index, sub, value)

    def move(self, axis: str, target: float, velocity: float | None = None) -> None:
        """Enable and start a profile-position move to ``target`` (SI of the axis)."""
        scale = self.stage.drives[axis]._scale  # noqa: SLF001 - counts per SI unit, the drive's own
        for cw in (0x06, 0x07, 0x0F):
            self.write(axis, 0x6040, cw, 2)
        self.write(axis, 0x6060, 1, 1)
        if velocity is not None:
            self.write(axis, 0x6081, round(velocity * scale), 4)
            self.write(axis, 0x6083, round(10 * velocity * scale), 4)
            self.write(axis, 0x6084, round(10 * velocity * scale), 4)
        self.write(axis, 0x607A, round(target * scale), 4)
        self.write(axis, 0x6040, 0x3F, 2)
        self.write(axis, 0x6040, 0x0F, 2)


def test_rotary_drives_count_per_revolution_within_their_travel() -> None:
    bench = Bench()
    counts_per_rad = COUNTS_PER_REV / (2 * math.pi)
    for axis in ("roll", "pitch"):
        low, high = bench.read_i32(axis, 0x607D, 1), bench.read_i32(axis, 0x607D, 2)
        assert (low, high) == (round(-COUNTS_PER_REV * 35 / 360), round(COUNTS_PER_REV * 35 / 360))
        assert bench.read_i32(axis, 0x6502) == 0x81
    answer = bench.sdo("roll", 0x23, 0x607A, 0, round(0.7 * counts_per_rad), abort=True)  # 40 deg: beyond 35
    assert answer[0] == 0x80 and struct.unpack_from("<I", answer, 4)[0] == 0x06090031
    bench.move("roll", 0.3)
    bench.move("pitch", -0.2)
    bench.world.run_for(3.0)
    roll = bench.stage.physics.axis("roll")
    assert roll.kind == "rotary" and roll.position == pytest.approx(0.3, abs=2e-5)  # the 1 mdeg window
    assert bench.stage.physics.axis("pitch").position == pytest.approx(-0.2, abs=2e-5)
    # the encoder (0x6064) reads the joint angle in counts, its noise about one count
    counts = np.array([bench.read_i32("roll", 0x6064) for _ in range(50)])
    assert abs(counts.mean() / counts_per_rad - roll.position) < 5 * 1.5e-6 / math.sqrt(50) + 0.5 / counts_per_rad
    assert bench.stage.truth()["position"]["roll"] == roll.position
    assert bench.stage.drive_state("roll") == "OPERATION_ENABLED"


def test_the_wrist_servo_is_the_second_order_follower_at_its_bandwidth() -> None:
    """A demand step through a rotary axis' servo: its natural frequency shows in the overshoot's time, the
    damped period 2 pi / (wn sqrt(1 - zeta^2)) (to the integration's 2 %)."""
    spec = RotaryAxisSpec(encoder_noise_rad=0.0)
    physics = StagePhysics(StageSpec(axes={"roll": spec}))
    axis = physics.axis("roll")
    axis.set_enabled(True)
    # a 10 urad step in one sub-step: its feed-forward (50 mrad/s) keeps the acceleration below the motor's peak
    axis.command_interpolate(1e-5, spec.max_substep_s)
    trace = []
    for k in range(400):
        physics.step(int(k * 2e5), int(2e5))
        trace.append(axis.position)
    x = np.array(trace) - 1e-5
    crossings = np.flatnonzero(np.diff(np.sign(x)) != 0)
    half_period = np.diff(crossings).mean() * 2e-4
    wn = 2 * math.pi * spec.servo_natural_frequency_hz
    expected = math.pi / (wn * math.sqrt(1 - spec.servo_damping**2))
    assert spec.servo_natural_frequency_hz == 40.0 and spec.max_substep_s == pytest.approx(0.2e-3)
    assert half_period == pytest.approx(expected, rel=0.04)


def test_rotary_tracks_are_exact_piecewise_quadratics() -> None:
    physics = StagePhysics(StageSpec(axes=wrist_axes()))
    for name, target in (("roll", 0.5), ("pitch", -0.4), ("x", 0.1)):
        axis = physics.axis(name)
        axis.set_enabled(True)
        axis.command_move(target, 0.8 if name != "x" else 0.1, 4.0 if name != "x" else 1.0, 4.0)
    for k in range(40):
        physics.step(k * 50_000_000, 50_000_000)
    for name in ("roll", "pitch"):
        track = physics.track
        times = np.arange(50, 1950, 37) * 1e-3 + 0.1e-3  # inside the 0.2 ms pieces
        h = 1e-6
        xm, vm, _ = track.sample_axis(name, times - h)
        xp, vp, _ = track.sample_axis(name, times + h)
        x0, v0, a0 = track.sample_axis(name, times)
        assert np.max(np.abs((xp - xm) / (2 * h) - v0)) < 1e-9
        assert np.max(np.abs((vp - vm) / (2 * h) - a0)) < 1e-6
        assert np.max(np.abs(v0)) > 0.5  # it moved
        # continuous at the pieces' joints (C1): the ends of one piece are the next one's start
        joints = np.arange(100, 1900) * 0.2e-3
        below, above = track.sample_axis(name, joints - 1e-12), track.sample_axis(name, joints)
        assert np.max(np.abs(below[0] - above[0])) < 1e-12 and np.max(np.abs(below[1] - above[1])) < 1e-9
    assert physics.truth()["roll"] == physics.axis("roll").position


def test_the_station_file_sets_the_axes_bandwidths_and_the_certificate() -> None:
    config = load_station("emulated")
    spec = emulator_spec(config, seed=3)
    stage = spec.stage
    assert stage is not None and stage.node_ids == {"x": 1, "y": 2, "z": 3, "roll": 4, "pitch": 5}
    assert stage.bitrate == 1_000_000
    axes = stage.physics.axes
    assert axes["roll"].kind == "rotary" and axes["roll"].servo_natural_frequency_hz == 40.0
    assert axes["roll"].travel_max_rad == pytest.approx(math.radians(35.0))
    assert axes["x"].kind == "linear" and axes["x"].servo_natural_frequency_hz == 8.0
    assert stage.drive_settings("roll").counts_per_rev == COUNTS_PER_REV
    geometry = stage.physics.geometry
    assert geometry is not None and geometry.seed == 3 and geometry.sigma["squareness"] == pytest.approx(1e-5)
    faster = config.model_copy(update={"stage": config.stage.model_copy(update={"axes": {
        **config.stage.axes, "x": config.stage.axes["x"].model_copy(update={"bandwidth_hz": 12.0})}})})
    assert emulator_spec(faster).stage.physics.axes["x"].servo_natural_frequency_hz == 12.0


def _fk_truth(tool: ToolMotion, physics: StagePhysics, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The forward kinematics of the true axis positions through the shared chain with the drawn errors."""
    positions = {name: physics.track.sample_axis(name, t)[0] for name in physics.axes}
    w0, r_sw = physics.geometry.kinematics.wrist(positions, physics.geometry.errors)
    placement = tool.config.placement
    geometry = tool.geometry
    tip_n = placement.to_nav(w0 + np.einsum("nij,j->ni", r_sw, geometry.tip_w))
    c_nb = np.einsum("ij,njk,kl->nil", np.asarray(placement.r_nav_stage), r_sw, geometry.r_w_b)
    return tip_n, c_nb


def test_the_tool_moves_only_with_the_drives_and_its_pose_is_the_true_kinematics() -> None:
    bench = Bench(StageGeometrySpec(sigma=SIGMA, seed=11, wrist_offset_m=(0.0, 0.0, 0.02)))
    physics = bench.stage.physics
    tool = ToolMotion(ToolMotionConfig(geometry=ToolGeometry.drawn(11), placement=StagePlacement()),
                      stage=physics, lock=bench.world.lock)
    bench.world.run_for(0.5)
    tool.mount("stage", bench.world.clock.now_s())
    bench.world.run_for(1.0)
    still = tool.pose(np.linspace(0.6, 1.5, 10))
    assert np.ptp(still.tip_n, axis=0).max() == 0.0 and not np.any(still.omega_b)  # no program: the drives rest
    # as clamped, at roll = pitch = 0: C_nb = R_nav_stage R_W_b, the tool axis (body z) down in NED to its mrad
    assert np.allclose(still.c_nb[0], np.asarray(StagePlacement().r_nav_stage) @ tool.geometry.r_w_b, atol=1e-4)
    assert np.allclose(still.c_nb[0][:, 2], [0.0, 0.0, 1.0], atol=0.02)
    assert np.allclose(np.asarray(StagePlacement().r_nav_stage) @ WRIST_R_W_B, np.eye(3))  # nominally level
    start = bench.world.clock.now_s()
    bench.move("x", 0.12, 0.05)
    bench.move("roll", 0.35, 0.5)
    bench.move("pitch", -0.25, 0.4)
    bench.world.run_for(2.0)
    t = start + np.linspace(0.05, 1.95, 96)
    pose = tool.pose(t)
    tip_n, c_nb = _fk_truth(tool, physics, t)
    assert np.max(np.abs(pose.tip_n - tip_n)) < 1e-12 and np.max(np.abs(pose.c_nb - c_nb)) < 1e-12
    truth = tool.truth(t)
    assert np.max(np.abs(truth["tip_n"] - tip_n)) < 1e-12
    # the errors are in the pose: the nominal chain puts the tip elsewhere, by micrometres
    positions = {name: physics.track.sample_axis(name, t)[0] for name in physics.axes}
    w0, r_sw = physics.geometry.kinematics.wrist(positions, np.zeros_like(physics.geometry.errors))
    nominal_tip = tool.config.placement.to_nav(w0 + np.einsum("nij,j->ni", r_sw, tool.geometry.tip_w))
    assert 1e-7 < np.max(np.linalg.norm(pose.tip_n - nominal_tip, axis=1)) < 1e-4
    # never in the encoders: 0x6064 reads the joint position the physics has, to its noise
    for axis in ("x", "roll"):
        scale = bench.stage.drives[axis]._scale  # noqa: SLF001
        reading = np.mean([bench.read_i32(axis, 0x6064) for _ in range(20)]) / scale
        noise = physics.axis(axis).spec.encoder_noise
        assert abs(reading - physics.axis(axis).position) < 5 * noise / math.sqrt(20) + 0.5 / scale
    stage_truth = bench.stage.truth(StagePlacement())
    assert stage_truth["position"]["roll"] == physics.axis("roll").position
    assert set(stage_truth["geometry"]["errors"]) == set(physics.geometry.kinematics.error_names)
    w0_now, r_now = physics.geometry.wrist({n: np.array([a.position]) for n, a in physics.axes.items()})
    assert np.allclose(stage_truth["wrist"]["centre_stage_m"], w0_now[0], atol=1e-15)
    assert np.allclose(stage_truth["wrist"]["r_stage_wrist"], r_now[0], atol=1e-15)


def test_the_imu_on_the_stage_integrates_the_pose() -> None:
    """The IMU's true increments on the moving wrist are the integrals of the pose's body rate and specific force
    (tool_motion.imu_kinematics) over each sample: against five-point Gauss-Legendre on each 0.2 ms piece of the
    tracks (its nodes inside the piece: the accelerations jump at the joints), exact to rounding for the smooth
    integrand within a piece (the rule's error, h^10 times the tenth derivative, is far below 1e-15)."""
    physics = StagePhysics(StageSpec(axes=wrist_axes(), geometry=StageGeometrySpec(sigma=SIGMA, seed=2)))
    tool = ToolMotion(ToolMotionConfig(geometry=ToolGeometry.drawn(2)), stage=physics)
    tool.mount("stage", 0.0)
    for name, target, speed in (("roll", 0.5, 0.6), ("pitch", -0.4, 0.5), ("x", 0.1, 0.05)):
        axis = physics.axis(name)
        axis.set_enabled(True)
        axis.command_move(target, speed, 3 * speed, 3 * speed)
    imu = ImuPhysics(ImuPhysicsConfig(seed=1, errors=NO_ERRORS))
    imu.attach_tool(tool)
    queue = imu.subscribe()
    step = 50_000_000
    for k in range(30):  # 1.5 s: the wrist turns throughout, starting, cruising and braking
        physics.step(k * step, step)  # the stage first: the tool's track covers the IMU's samples
        imu.step(k * step, step)
    batches = queue.take_until(30 * step)
    dtheta = np.concatenate([b.true_dtheta for b in batches])
    dvel = np.concatenate([b.true_dvel for b in batches])
    period = 1.0 / imu.rate_hz
    piece = physics.finest_substep_s
    pieces = int(round(period / piece))
    nodes, weights = np.polynomial.legendre.leggauss(5)
    offsets = ((np.arange(pieces)[:, None] + 0.5 + 0.5 * nodes[None, :]) * piece).reshape(-1)
    w = np.tile(0.5 * piece * weights, pieces)
    worst_rate = worst_force = 0.0
    for k in range(10, dtheta.shape[0], 7):  # sample k covers [k T, (k + 1) T]
        omega, force, _ = tool.imu_kinematics(k * period + offsets, imu.config.gravity_m_s2)
        worst_rate = max(worst_rate, float(np.max(np.abs(w @ omega - dtheta[k]))))
        worst_force = max(worst_force, float(np.max(np.abs(w @ force - dvel[k]))))
    assert np.max(np.linalg.norm(dtheta, axis=1)) > 0.004  # it turns (0.6 rad/s: 6 mrad per 10 ms sample)
    assert worst_rate < 1e-15 and worst_force < 1e-13
