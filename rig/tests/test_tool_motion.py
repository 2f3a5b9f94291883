"""The tool in the emulated world (rig/tiptrack/emulators/tool_motion.py): exact pose derivatives against finite
differences of the pose, the stage track against the stage's own truth, the IMU's true increments against the
pose, and switching between the table, the stage and the pivot."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tiptrack.emulators.imu_physics import ImuErrorConfig, ImuPhysics, ImuPhysicsConfig
from tiptrack.emulators.stage_geometry import StageGeometrySpec
from tiptrack.emulators.stage_physics import StagePhysics, StageSpec, wrist_axes
from tiptrack.emulators.tool_motion import (
    Oscillation,
    ToolGeometry,
    ToolMotion,
    ToolMotionConfig,
    WristProgram,
    matrix_to_quaternion,
)
from tiptrack.emulators.turntable_physics import TurntablePhysics

GRAVITY = 9.80665
NO_ERRORS = ImuErrorConfig(white_noise=False, bias_drift=False, deterministic=False, thermal=False,
                           quantization=False, saturation=False, bandwidth=False)


def _skew_part(m: np.ndarray) -> np.ndarray:
    return 0.5 * np.stack([m[:, 2, 1] - m[:, 1, 2], m[:, 0, 2] - m[:, 2, 0], m[:, 1, 0] - m[:, 0, 1]], axis=1)


def _check_derivatives(tool: ToolMotion, times: np.ndarray, h: float = 1e-5, tol_rate: float = 1e-6,
                       tol_accel: float = 1e-5, big: float = 2e-4) -> None:
    pose = tool.pose(times)
    before, after = tool.pose(times - h), tool.pose(times + h)
    # C^T dC/dt = [omega x]
    c_dot = (after.c_nb - before.c_nb) / (2 * h)
    omega_fd = _skew_part(np.einsum("nji,njk->nik", pose.c_nb, c_dot))
    assert np.max(np.abs(omega_fd - pose.omega_b)) < tol_rate * max(1.0, np.max(np.abs(pose.omega_b)))
    omega_dot_fd = (after.omega_b - before.omega_b) / (2 * h)
    assert np.max(np.abs(omega_dot_fd - pose.omega_dot_b)) < tol_accel * max(1.0, np.max(np.abs(pose.omega_dot_b)))
    v_fd = (after.tip_n - before.tip_n) / (2 * h)
    assert np.max(np.abs(v_fd - pose.tip_velocity_n)) < 1e-7 + 1e-6 * np.max(np.abs(pose.tip_velocity_n))
    # the IMU point's acceleration (lever arm terms) against the second difference of its position
    r = tool.geometry.r_b
    p0, v0, a0 = pose.imu_point(r)
    pm, _, _ = before.imu_point(r)
    pp, _, _ = after.imu_point(r)
    # ``big``: inside one of the stage's pieces of constant acceleration (1 ms for the carriage, 0.2 ms the wrist's)
    pmm, _, _ = tool.pose(times - big).imu_point(r)
    ppp, _, _ = tool.pose(times + big).imu_point(r)
    a_fd = (ppp - 2 * p0 + pmm) / big**2
    assert np.max(np.abs((pp - pm) / (2 * h) - v0)) < 1e-7 + 1e-6 * np.max(np.abs(v0))
    assert np.max(np.abs(a_fd - a0)) < 2e-3 * max(1.0, np.max(np.abs(a0)))


def test_pivot_pose_derivatives_match_finite_differences_and_the_tip_stays_put() -> None:
    tool = ToolMotion(ToolMotionConfig(geometry=ToolGeometry((0.6e-3, -0.4e-3, 0.151))))
    tool.mount("pivot", 1.0)
    times = np.linspace(1.5, 20.0, 97)  # through the static start, the ramp and the motion
    _check_derivatives(tool, times)
    pose = tool.pose(times)
    assert np.ptp(pose.tip_n, axis=0).max() == 0.0
    assert np.degrees(np.max(np.linalg.norm(pose.omega_b, axis=1))) > 20.0  # it does pivot
    # the IMU point stays on the sphere of radius |r| about the tip
    p_a, _, _ = pose.imu_point(tool.geometry.r_b)
    assert np.allclose(np.linalg.norm(p_a - pose.tip_n, axis=1), np.linalg.norm(tool.geometry.r_b), atol=1e-12)


def _stage_with_moves(seconds: float = 3.0, dt_s: float = 0.05) -> StagePhysics:
    stage = StagePhysics()
    for name, target in (("x", 0.20), ("y", 0.10), ("z", 0.18)):
        axis = stage.axis(name)
        axis.set_enabled(True)
        axis.command_move(target, 0.1, 1.0, 1.0)
    t_ns = 0
    for _ in range(int(round(seconds / dt_s))):
        stage.step(t_ns, int(dt_s * 1e9))
        t_ns += int(dt_s * 1e9)
    return stage


def test_the_stage_track_is_the_stage_truth_and_its_derivatives_are_exact() -> None:
    stage = _stage_with_moves()
    truth = stage.truth_m()
    x, v, a = stage.track.sample(np.array([stage.track.end_s - 1e-12]))
    assert np.allclose(x[0], [truth["x"], truth["y"], truth["z"]], atol=1e-9)
    times = np.arange(200, 2900, 57) * 1e-3 + 0.5e-3  # mid-piece (1 ms pieces), not on their joints
    h = 1e-5
    xm, vm, _ = stage.track.sample(times - h)
    xp, vp, _ = stage.track.sample(times + h)
    x0, v0, a0 = stage.track.sample(times)
    assert np.max(np.abs((xp - xm) / (2 * h) - v0)) < 1e-9
    assert np.max(np.abs((vp - vm) / (2 * h) - a0)) < 1e-6
    assert np.max(np.abs(v0)) > 0.05  # it moved


def test_stage_pose_derivatives_with_the_wrist_moving() -> None:
    """The stage mount has no program of its own: the carriage and the wrist's drives move the tool (clamped with
    its tip off the wrist centre and its body turned), through the true stage's kinematics."""
    stage = StagePhysics(StageSpec(axes=wrist_axes(), geometry=StageGeometrySpec(
        sigma={"angular": 1e-5, "wobble": 1e-5, "rotary_offset": 5e-6, "squareness": 1e-5}, seed=3,
        wrist_offset_m=(0.0, 0.01, 0.04))))
    for name, target, speed in (("x", 0.20, 0.1), ("y", 0.10, 0.1), ("z", 0.18, 0.1), ("roll", 0.4, 0.3),
                                ("pitch", -0.3, 0.25)):
        axis = stage.axis(name)
        axis.set_enabled(True)
        axis.command_move(target, speed, 2 * speed, 2 * speed)
    for k in range(60):
        stage.step(k * 50_000_000, 50_000_000)
    tool = ToolMotion(ToolMotionConfig(geometry=ToolGeometry.drawn(3)), stage=stage)
    tool.mount("stage", 0.0)
    times = np.arange(100, 1800, 61) * 1e-3 + 0.1e-3  # inside the wrist's 0.2 ms pieces, while it turns
    _check_derivatives(tool, times, tol_accel=1e-4, big=5e-5)
    pose = tool.pose(times)
    assert np.degrees(np.max(np.linalg.norm(pose.omega_b, axis=1))) > 15.0  # the wrist turns it
    with pytest.raises(ValueError, match="no wrist program"):
        tool.mount("stage", 3.0, program=WristProgram.hand(3))


def _imu(tool: ToolMotion | None, table: TurntablePhysics | None = None) -> ImuPhysics:
    imu = ImuPhysics(ImuPhysicsConfig(seed=1, errors=NO_ERRORS), table=table)
    if tool is not None:
        imu.attach_tool(tool)
    return imu


def test_true_increments_on_the_moving_stage_integrate_the_carriage_exactly() -> None:
    """Tool level and still on the carriage (no wobble): the sum of the true velocity increments is the
    carriage's velocity change minus g t, to rounding (every 1 ms piece is integrated exactly)."""
    stage = StagePhysics()
    axis = stage.axis("x")
    axis.set_enabled(True)
    axis.command_move(0.25, 0.1, 1.0, 1.0)
    tool = ToolMotion(ToolMotionConfig(), stage=stage)
    tool.mount("stage", 0.0)  # clamped in a wrist that the XYZ stage lacks: level, the tip on the carriage
    imu = _imu(tool)
    queue = imu.subscribe()
    step = 50_000_000
    for k in range(40):
        stage.step(k * step, step)  # the stage first: no trailing step
        imu.step(k * step, step)
    batches = queue.take_until(40 * step)
    dvel = np.concatenate([b.true_dvel for b in batches])
    t_end = np.concatenate([b.t_ns for b in batches])[-1] * 1e-9
    assert dvel.shape[0] == 200 and abs(t_end - 2.0) < 1e-12
    _, v, _ = stage.track.sample(np.array([0.0, t_end]))
    expected = tool.config.placement.vector_to_nav(v[1] - v[0]) - np.array([0.0, 0.0, GRAVITY]) * t_end
    assert np.max(np.abs(dvel.sum(axis=0) - expected)) < 1e-12
    assert abs(v[1, 0]) > 0.05


def test_true_increments_in_the_divot_match_the_pose() -> None:
    tool = ToolMotion(ToolMotionConfig(geometry=ToolGeometry((0.5e-3, 0.2e-3, 0.149))))
    tool.mount("pivot", 0.0)
    imu = _imu(tool)
    queue = imu.subscribe()
    step = 50_000_000
    for k in range(160):  # 8 s: static, ramp, pivoting
        imu.step(k * step, step)
    batch = np.concatenate([b.true_dtheta for b in queue.take_until(160 * step)])
    stamps = np.arange(1, batch.shape[0] + 1) * 0.01
    c = tool.pose(np.concatenate([[0.0], stamps])).c_nb
    relative = np.einsum("nji,njk->nik", c[:-1], c[1:])  # C(t-h)^T C(t) = exp([dtheta x]) + coning O(h^3)
    angle = np.arccos(np.clip((np.einsum("nii->n", relative) - 1) / 2, -1, 1))
    axis = _skew_part(relative) / np.maximum(np.sin(angle), 1e-300)[:, None]
    rotvec = axis * angle[:, None]
    assert np.max(np.linalg.norm(batch, axis=1)) > 0.005
    # the increment is the integral of omega, not the rotation vector: they differ by the coning term, which
    # the two-sample correction (1/12) dtheta_{k-1} x dtheta_k captures to third order
    coning = np.cross(np.vstack([np.zeros(3), batch[:-1]]), batch) / 12.0
    coning_size = np.max(np.abs(rotvec - batch))
    assert coning_size > 1e-7
    assert np.max(np.abs(rotvec - batch - coning)) < 0.05 * coning_size  # what is left is higher order
    # static at first: the accelerometers read -g, the gyros nothing
    imu2 = _imu(tool)
    q2 = imu2.subscribe()
    imu2.step(0, step)
    b = q2.take_until(step)[0]
    assert np.allclose(b.true_dvel / 0.01, [0.0, 0.0, -GRAVITY], atol=1e-9)
    assert np.allclose(b.true_dtheta, 0.0, atol=1e-15)


def test_mount_switching_keeps_the_table_kinematics_and_follows_the_active_mount() -> None:
    table = TurntablePhysics()
    with_tool = ToolMotion(ToolMotionConfig(), table=table)
    imu_plain = _imu(None, table)
    imu_tool = _imu(with_tool, table)
    times = np.linspace(0.0, 1.0, 11)
    for a, b in zip(imu_plain.kinematics(times), imu_tool.kinematics(times)):
        assert np.array_equal(a, b)  # on the table: today's code path, bit for bit
    with_tool.mount("pivot", 0.0, program=WristProgram.pivoting(static_s=0.0, ramp_s=0.5))
    omega, force, _ = imu_tool.kinematics(np.array([3.0]))
    assert np.linalg.norm(omega) > 0.1  # pivoting now
    with pytest.raises(ValueError, match="no stage"):
        with_tool.mount("stage", 3.0)
    with pytest.raises(ValueError, match="unknown mount"):
        with_tool.mount("hand", 3.0)
    with_tool.mount("table", 4.0)
    for a, b in zip(imu_plain.kinematics(times), imu_tool.kinematics(times)):
        assert np.array_equal(a, b)
    assert [kind for _, kind in with_tool.mount_log] == ["table", "pivot", "table"]


def test_table_pose_agrees_with_the_table_kinematics() -> None:
    table = TurntablePhysics()
    tool = ToolMotion(ToolMotionConfig(), table=table)
    imu = _imu(None, table)
    # spin the azimuth axis and tilt the inner axis
    outer, inner = table.axis
    outer.motor_on = True
    inner.motor_on = True
    outer.plan_velocity(0.0, 40.0, 100.0)
    inner.plan_move(0.0, 30.0, 20.0, 50.0, 50.0)
    times = np.linspace(0.5, 3.0, 26)
    pose = tool.pose(times)
    omega, force, _ = imu.kinematics(times)
    assert np.max(np.abs(pose.omega_b - omega)) < 1e-12
    g_b = np.einsum("nji,j->ni", pose.c_nb, [0.0, 0.0, GRAVITY])
    assert np.max(np.abs(-g_b - force)) < 1e-12  # no lever arm: the specific force is gravity's reaction


def test_quaternion_of_the_attitude_round_trips() -> None:
    tool = ToolMotion()
    tool.mount("pivot", 0.0, program=WristProgram(Oscillation.random(np.random.default_rng(1), math.pi, 0.1, 0.5),
                                                  static_s=0.0, ramp_s=0.0))
    c = tool.pose(np.linspace(0.0, 30.0, 301)).c_nb
    q = matrix_to_quaternion(c)
    w, x, y, z = q.T
    back = np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], 1)
    assert np.max(np.abs(back - c)) < 1e-12
