"""The tool in the emulated world: where it is mounted and how it moves, with exact derivatives.

The tool is the pen of the tracker: the IMU (3DM-GX1) at its top end, the stylus tip at the lever arm
``tip_offset_b`` (IMU origin to tip, IMU = body axes; body z runs along the tool axis towards the tip, so a
level identity attitude is a vertical tool with the tip below the IMU: core/sim/trajectory.hpp), the IR tip
marker centred on the tip and the retro-reflective shaft marker ``shaft_marker_distance_m`` up the axis
(``ToolModel.ir_pen``: tip marker at the tool-frame origin, shaft marker at +0.12 m along tool z = body -z).

**Mounts** (one at a time, chosen by the harness through the station; ``ToolMotion.mount``):

* ``table`` — on the two-axis rate table inside the chamber. The IMU's kinematics are the table's
  (imu_physics.py keeps that code path unchanged); the pose here is only for the truth.
* ``stage`` — clamped in the reference stage's wrist, in view of the cameras. The tool moves only because the
  stage's drives move it: the carriage (x, y, z) and the wrist's roll and pitch, whatever the harness commands
  through the CANopen drives (profile moves, or the set-points it streams in cyclic synchronous mode). The
  pose is the true stage's forward kinematics (stage_geometry.py: the shared chain with the stage's drawn
  geometric errors) at the axes' true positions, which stage_physics.py records as exact piecewise-quadratic
  tracks (``StageTrack``), so position, rate and acceleration are exact at any instant. The clamp holds the tip
  at ``tip_w_m`` in wrist axes (a few tenths of a millimetre from the wrist centre) and the body frame at
  ``R_W_b = diag(1, -1, -1) exp([mount_error_rad]x)``: nominally body x along the wrist's x and body z (the
  tool axis, towards the tip) along the wrist's -z, so at roll = pitch = 0 the tool points down into the
  workspace; both drawn per tool (``ToolGeometry.drawn``).
* ``pivot`` — the tip seated in a divot (a conical seat on a block fixed to the parked carriage); a wrist
  actuator pivots the tool about its tip (``WristProgram.pivoting``): a cone of the tool axis plus roll and pitch
  swings and a turn about the axis (default ±20°/±12°/±12°/±30°, 0.5–0.9 Hz, as a hand pivots a pen). The tip
  does not move; the tip calibration recovers the lever arm from this motion. The program starts from rest at
  the mount time: ``static_s`` at the base attitude (for levelling), then a quintic smoothstep envelope over
  ``ramp_s`` brings the oscillation in (C2, so the IMU sees no jump).

**Kinematics at the pivot** (``pose``): attitude ``C_nb = C_base · Rz(psi) Ry(theta) Rx(phi)`` with the
program's Euler angles; with ``s = sin``, ``c = cos``

    omega_b = [phi' - psi' s(theta),  theta' c(phi) + psi' s(phi) c(theta),  -theta' s(phi) + psi' c(phi) c(theta)]

and its exact time derivative (``_omega_dot``).

**Kinematics on the stage**: with the stage frame in nav ``(o, R)`` (the placement), the true wrist from
stage_geometry.py (its centre ``W0(t)`` with two derivatives, ``R_S_W(t)`` with its body rate ``omega_W`` and
``omega_W'`` in wrist axes) and the clamp ``(t_W, R_W_b)``,

    C_nb = R R_S_W R_W_b,     omega_b = R_W_b^T omega_W,     omega_b' = R_W_b^T omega_W'
    p_P  = o + R (W0 + R_S_W t_W),   p_P' = R (W0' + R_S_W (omega_W x t_W)),
    p_P'' = R (W0'' + R_S_W (omega_W' x t_W + omega_W x (omega_W x t_W)))

(``R`` and ``R_W_b`` are constant, so they only carry the rates into body axes). With the nominal stage
(R_S_W = Rx(q_r) Ry(q_p)) the wrist's body rate reduces to ``omega_W = Ry(q_p)^T (q_r', 0, 0) + (0, q_p', 0)``
= ``(q_r' cos q_p, q_p', q_r' sin q_p)`` and ``omega_W' = (q_r'' cos q_p - q_r' q_p' sin q_p, q_p'',
q_r'' sin q_p + q_r' q_p' cos q_p)``; the wobble and the carriage tilt add their small rotations by the
composition rule of stage_geometry.py, exactly.

**The IMU point** on any mount: the tip position ``p_P``, the IMU point ``p_A = p_P - C r`` and, since
``C' = C [omega x]``,

    a_A = a_P - C (omega' x r + omega x (omega x r)),     f_b = C^T (a_A - g_n),    g_n = [0, 0, g]

which is thesis eq. 2.23 solved for the accelerometer. imu_physics.py integrates rate and specific force over
each sample interval by two-point Gauss-Legendre on sub-intervals no longer than ``quadrature_step_s`` (on the
stage its finest sub-step, so every piece of constant axis acceleration is integrated on its own).

**Truth for the cameras and the trials**: ``pose_source(t_s) -> (C_nb (n,3,3), p_tip_n (n,3))`` — the body
attitude and the *tip* position (the convention of core/sim trajectories and render_tool_motion.hpp:
R_nav_tool = C_nb diag(1, -1, -1), tool origin = tip); ``truth(t_s)`` adds the IMU point, rates and the mount.
The stage track keeps ``history_s`` of motion (180 s by default): ask for the truth of a trial before it ages
out. All public queries take the world's lock when one was given.
"""

from __future__ import annotations

import functools
import math
import threading
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from tiptrack.emulators.stage_geometry import cross3, small_rotation
from tiptrack.emulators.stage_physics import StagePhysics
from tiptrack.frames import StagePlacement, euler_zyx_matrix, matrix_to_quaternion
from tiptrack.tool_drawing import DRAWING

MOUNTS = ("table", "stage", "pivot")
LINEAR_AXES = ("x", "y", "z")
WRIST_R_W_B = np.diag([1.0, -1.0, -1.0])  # the clamp's nominal body frame in wrist axes: body z along wrist -z
CLAMP_TIP_SIGMA_M = 0.2e-3  # the tip's place in the clamp, per wrist axis: a few tenths of a mm off the centre
CLAMP_MOUNT_SIGMA_RAD = 2e-3  # the clamp's turn of the body frame, per axis: a few mrad


# ------------------------------------------------------------------------------------------ the tool itself
@dataclass(frozen=True)
class ToolGeometry:
    """The truth of one tool: the lever arm IMU origin -> tip in body axes, and the tip -> shaft-marker
    distance along the tool axis (the rendered pen's, 0.12 m); the drawing (tiptrack.tool_drawing) as built."""

    tip_offset_b: tuple[float, float, float] = DRAWING.tip_offset_b
    shaft_marker_distance_m: float = DRAWING.shaft_marker_distance_m
    imu_to_shaft_marker_m: float = DRAWING.imu_to_shaft_marker_m
    tip_w_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  # in the stage's wrist clamp: the tip, wrist axes
    mount_error_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)  # the clamp's turn: R_W_b = WRIST_R_W_B exp([.]x)

    @classmethod
    def drawn(cls, seed: int, lateral_sigma_m: float = 0.5e-3, clamp_tip_sigma_m: float = CLAMP_TIP_SIGMA_M,
              clamp_mount_sigma_rad: float = CLAMP_MOUNT_SIGMA_RAD) -> ToolGeometry:
        """A tool as built: the IMU board a little off the tool axis (seeded, ``lateral_sigma_m`` per axis).
        Along the axis the stylus is the drawing's 0.150 m (the rendered pen's marker spacing is fixed at
        0.12 m, and the shaft marker sits on the housing 0.030 m from the IMU origin). In the stage's wrist clamp
        its tip sits ``clamp_tip_sigma_m`` per axis off the wrist centre and its body frame is turned by
        ``clamp_mount_sigma_rad`` per axis (a stream of its own, so the lever arm is as before)."""
        rng = np.random.default_rng(np.random.SeedSequence([seed, 0x7001]))
        dx, dy = rng.normal(0.0, lateral_sigma_m, 2)
        clamp = np.random.default_rng(np.random.SeedSequence([seed, 0x7003]))
        tip_w = clamp.normal(0.0, clamp_tip_sigma_m, 3)
        turn = clamp.normal(0.0, clamp_mount_sigma_rad, 3)
        return cls(tip_offset_b=(float(dx), float(dy), DRAWING.tip_offset_b[2]),
                   tip_w_m=tuple(float(v) for v in tip_w),  # type: ignore[arg-type]
                   mount_error_rad=tuple(float(v) for v in turn))  # type: ignore[arg-type]

    @property
    def r_b(self) -> np.ndarray:
        return np.asarray(self.tip_offset_b, dtype=float)

    @property
    def tip_w(self) -> np.ndarray:
        return np.asarray(self.tip_w_m, dtype=float)

    @functools.cached_property
    def r_w_b(self) -> np.ndarray:
        """The body frame in wrist axes, as clamped (made once: the stage's every pose asks for it)."""
        zero = np.zeros((1, 3))
        turn = small_rotation(np.asarray(self.mount_error_rad, dtype=float)[None], zero, zero).r[0]
        made = WRIST_R_W_B @ turn
        made.flags.writeable = False  # shared by every caller
        return made

    @property
    def shaft_marker_b(self) -> np.ndarray:
        """Shaft-marker centre relative to the IMU origin, body axes (tool axis = body z)."""
        return self.r_b - np.array([0.0, 0.0, self.shaft_marker_distance_m])


# ---------------------------------------------------------------------------------------- oscillations
@dataclass(frozen=True)
class Oscillation:
    """Per axis (3) a sum of sinusoids ``sum_k A sin(2 pi f t + phase)``; arrays of shape (3, K)."""

    amplitudes: np.ndarray
    frequencies_hz: np.ndarray
    phases: np.ndarray

    @classmethod
    def none(cls) -> Oscillation:
        z = np.zeros((3, 1))
        return cls(z, z.copy(), z.copy())

    @classmethod
    def random(cls, rng: np.random.Generator, amplitude: float | tuple[float, float, float], min_hz: float,
               max_hz: float, components: int = 3) -> Oscillation:
        """Seeded: per axis ``components`` frequencies log-uniform in [min_hz, max_hz], random phases, and
        amplitudes that add up to the axis' bound ``amplitude`` (so |value| <= amplitude)."""
        bound = np.broadcast_to(np.asarray(amplitude, dtype=float), (3,))
        weights = rng.dirichlet(np.ones(components), size=3)
        freqs = np.exp(rng.uniform(math.log(min_hz), math.log(max_hz), size=(3, components)))
        phases = rng.uniform(0.0, 2.0 * math.pi, size=(3, components))
        return cls(weights * bound[:, None], freqs, phases)

    def __add__(self, other: Oscillation) -> Oscillation:
        return Oscillation(np.concatenate([self.amplitudes, other.amplitudes], axis=1),
                           np.concatenate([self.frequencies_hz, other.frequencies_hz], axis=1),
                           np.concatenate([self.phases, other.phases], axis=1))

    def evaluate(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Value, first and second derivative, each (n, 3)."""
        w = 2.0 * math.pi * self.frequencies_hz  # (3, K)
        arg = t_s[:, None, None] * w[None] + self.phases[None]  # (n, 3, K)
        s, c = np.sin(arg), np.cos(arg)
        a = self.amplitudes[None]
        return (a * s).sum(-1), (a * w * c).sum(-1), -(a * w * w * s).sum(-1)


def _smoothstep(t_s: np.ndarray, start_s: float, ramp_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Quintic 6u^5 - 15u^4 + 10u^3 from 0 at start_s to 1 at start_s + ramp_s, and its two derivatives."""
    if ramp_s <= 0:
        on = (t_s >= start_s).astype(float)
        return on, np.zeros_like(on), np.zeros_like(on)
    u = np.clip((t_s - start_s) / ramp_s, 0.0, 1.0)
    inside = (u > 0.0) & (u < 1.0)
    value = u**3 * (10.0 - 15.0 * u + 6.0 * u * u)
    d1 = np.where(inside, 30.0 * u * u * (1.0 - u) ** 2 / ramp_s, 0.0)
    d2 = np.where(inside, 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u) / ramp_s**2, 0.0)
    return value, d1, d2


@dataclass(frozen=True)
class WristProgram:
    """What the hand at the pivot does (the ``pivot`` mount): Euler-angle oscillation (roll, pitch, yaw about the
    tip, rad) and a translation of the tip (nav axes, m; unused in the divot), both faded in after ``static_s``
    over ``ramp_s`` from the mount time; ``base_euler_rad`` (roll, pitch, yaw, z-y-x) is the attitude at rest."""

    attitude: Oscillation = field(default_factory=Oscillation.none)
    position: Oscillation = field(default_factory=Oscillation.none)
    base_euler_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)
    static_s: float = 0.0
    ramp_s: float = 1.0

    @classmethod
    def hand(cls, seed: int, wobble_rad: float = math.radians(5.0), wobble_hz: tuple[float, float] = (0.1, 0.6),
             tremor_attitude_rad: float = math.radians(0.1), tremor_position_m: float = 0.2e-3,
             tremor_hz: tuple[float, float] = (2.5, 17.0), base_euler_rad: tuple[float, float, float] = (
                 math.radians(15.0), 0.0, 0.0), static_s: float = 0.0, ramp_s: float = 1.0) -> WristProgram:
        """Slow hand-like wobble plus physiological tremor (default ±5° at 0.1-0.6 Hz, tremor 2.5-17 Hz, ±0.1°
        and ±0.2 mm per axis, as core/sim/tremor.hpp): a motion a test may give the pivot mount, or a trajectory
        for the stage's drives to follow (the stage mount itself has no program)."""
        rng = np.random.default_rng(np.random.SeedSequence([seed, 0x7002]))
        attitude = Oscillation.random(rng, wobble_rad, *wobble_hz) + Oscillation.random(rng, tremor_attitude_rad,
                                                                                         *tremor_hz)
        position = Oscillation.random(rng, tremor_position_m, *tremor_hz)
        return cls(attitude, position, base_euler_rad, static_s, ramp_s)

    @classmethod
    def pivoting(cls, cone_rad: float = math.radians(20.0), cone_hz: float = 0.5,
                 swing_rad: float = math.radians(12.0), swing_hz: tuple[float, float] = (0.7, 0.9),
                 twist_rad: float = math.radians(30.0), twist_hz: float = 0.6, static_s: float = 2.0,
                 ramp_s: float = 2.0) -> WristProgram:
        """The pivot mount's default: the tool axis traces a cone (roll = A cos, pitch = A sin) with roll and
        pitch swings on top and a turn about the tool axis, all about the tip; the tool starts vertical and
        still for ``static_s`` (levelling)."""
        amplitudes = np.array([[cone_rad, swing_rad], [cone_rad, swing_rad], [twist_rad, 0.0]])
        freqs = np.array([[cone_hz, swing_hz[0]], [cone_hz, swing_hz[1]], [twist_hz, 0.0]])
        phases = np.array([[0.5 * math.pi, 0.3], [0.0, 1.1], [0.0, 0.0]])
        return cls(Oscillation(amplitudes, freqs, phases), Oscillation.none(), (0.0, 0.0, 0.0), static_s, ramp_s)

    def evaluate(self, t_s: np.ndarray, t0_s: float) -> tuple[np.ndarray, ...]:
        """Euler angles and tip offset with derivatives: (e, e', e'', d, d', d''), each (n, 3)."""
        tau = t_s - t0_s
        s0, s1, s2 = (x[:, None] for x in _smoothstep(tau, self.static_s, self.ramp_s))

        def faded(osc: Oscillation) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            x, xd, xdd = osc.evaluate(tau)
            return s0 * x, s1 * x + s0 * xd, s2 * x + 2.0 * s1 * xd + s0 * xdd

        e, ed, edd = faded(self.attitude)
        d, dd, ddd = faded(self.position)
        return e, ed, edd, d, dd, ddd


# ------------------------------------------------------------------------------------------- rotations
def _omega(e: np.ndarray, ed: np.ndarray) -> np.ndarray:
    phi, theta = e[:, 0], e[:, 1]
    fd, td, pd = ed[:, 0], ed[:, 1], ed[:, 2]
    sf, cf, st, ct = np.sin(phi), np.cos(phi), np.sin(theta), np.cos(theta)
    return np.stack([fd - pd * st, td * cf + pd * sf * ct, -td * sf + pd * cf * ct], axis=1)


def _omega_dot(e: np.ndarray, ed: np.ndarray, edd: np.ndarray) -> np.ndarray:
    phi, theta = e[:, 0], e[:, 1]
    fd, td, pd = ed[:, 0], ed[:, 1], ed[:, 2]
    fdd, tdd, pdd = edd[:, 0], edd[:, 1], edd[:, 2]
    sf, cf, st, ct = np.sin(phi), np.cos(phi), np.sin(theta), np.cos(theta)
    x = fdd - pdd * st - pd * td * ct
    y = tdd * cf - td * fd * sf + pdd * sf * ct + pd * fd * cf * ct - pd * td * sf * st
    z = -tdd * sf - td * fd * cf + pdd * cf * ct - pd * fd * sf * ct - pd * td * cf * st
    return np.stack([x, y, z], axis=1)


# --------------------------------------------------------------------------------------------- the pose
@dataclass(frozen=True)
class ToolPose:
    """The tool's exact kinematics at n instants: attitude C_nb (n,3,3), body rate and its derivative (rad/s,
    rad/s^2, body axes), and the tip's position, velocity and acceleration (nav, m)."""

    t_s: np.ndarray
    c_nb: np.ndarray
    omega_b: np.ndarray
    omega_dot_b: np.ndarray
    tip_n: np.ndarray
    tip_velocity_n: np.ndarray
    tip_acceleration_n: np.ndarray

    def imu_point(self, r_b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity and acceleration (nav) of the IMU origin A = P - C r."""
        w, wd = self.omega_b, self.omega_dot_b
        r = np.broadcast_to(r_b, w.shape)
        wr = cross3(w, r)
        p = self.tip_n - np.einsum("nij,nj->ni", self.c_nb, r)
        v = self.tip_velocity_n - np.einsum("nij,nj->ni", self.c_nb, wr)
        a = self.tip_acceleration_n - np.einsum("nij,nj->ni", self.c_nb, cross3(wd, r) + cross3(w, wr))
        return p, v, a


@dataclass(frozen=True)
class ToolMotionConfig:
    geometry: ToolGeometry = field(default_factory=ToolGeometry)
    placement: StagePlacement = field(default_factory=StagePlacement)
    table_centre_n: tuple[float, float, float] = (0.0, 0.0, 0.0)  # truth only: the table is inside the chamber
    divot_offset_stage_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  # divot block on the carriage
    quadrature_step_s: float = 1e-3  # the stage's sub-step


@dataclass
class _Mount:
    kind: str
    t0_s: float
    program: WristProgram
    divot_n: np.ndarray | None = None


class ToolMotion:
    """The tool's pose in the world for the active mount (see the module text). ``lock``: the world's lock,
    taken by the public queries. Mounting switches at the current simulated time (call between world steps,
    i.e. under the lock or with the world stopped)."""

    name = "tool"

    def __init__(self, config: ToolMotionConfig | None = None, table: Any = None, stage: StagePhysics | None = None,
                 platform_from_imu: np.ndarray | None = None, lever_arm_platform_m: np.ndarray | None = None,
                 lock: threading.RLock | None = None) -> None:
        self.config = config or ToolMotionConfig()
        self.table = table
        self.stage = stage
        self._platform_from_imu = np.eye(3) if platform_from_imu is None else np.asarray(platform_from_imu, float)
        self._lever_arm_platform = np.zeros(3) if lever_arm_platform_m is None else np.asarray(lever_arm_platform_m,
                                                                                                float)
        self._lock = lock or threading.RLock()
        self._mount = _Mount("table", 0.0, WristProgram())
        self.mount_log: list[tuple[float, str]] = [(0.0, "table")]

    # ----------------------------------------------------------------------------------------- mounting
    @property
    def mount_kind(self) -> str:
        return self._mount.kind

    @property
    def geometry(self) -> ToolGeometry:
        return self.config.geometry

    def remount_on_table(self, platform_from_imu: np.ndarray) -> None:
        """The IMU turned on its table fixture (the truth of the table mount follows ImuPhysics.remount)."""
        with self._lock:
            self._platform_from_imu = np.asarray(platform_from_imu, dtype=float).copy()

    def set_geometry(self, geometry: ToolGeometry) -> None:
        """Put another tool in the world (its lever arm is the truth from now on)."""
        with self._lock:
            self.config = replace(self.config, geometry=geometry)

    def mount(self, kind: str, t_s: float, program: WristProgram | None = None, seed: int = 1) -> None:
        """Mount the tool at simulated time ``t_s``: ``table``, ``stage`` (clamped in the wrist: it moves only
        with the stage's drives, so no program) or ``pivot`` (default: the pivoting program; the divot is on the
        carriage where it is now, so the stage must stay parked while pivoting). ``seed`` is kept for callers of
        the former wrist programs; it draws nothing."""
        if kind not in MOUNTS:
            raise ValueError(f"unknown mount {kind!r}; choose one of {', '.join(MOUNTS)}")
        with self._lock:
            if kind == "table":
                mount = _Mount("table", t_s, WristProgram())
            elif kind == "stage":
                if self.stage is None:
                    raise ValueError("the world has no stage to mount the tool on")
                if program is not None:
                    raise ValueError("on the stage the tool moves only with the stage's drives: no wrist program")
                mount = _Mount("stage", t_s, WristProgram())
            else:
                divot = self._carriage_n(np.array([t_s]))[0] if self.stage is not None else np.asarray(
                    self.config.table_centre_n, float)
                divot = divot + self.config.placement.vector_to_nav(np.asarray(self.config.divot_offset_stage_m))
                mount = _Mount("pivot", t_s, program or WristProgram.pivoting(), divot_n=divot)
            self._mount = mount
            self.mount_log.append((t_s, kind))

    # ------------------------------------------------------------------------------------------- queries
    @property
    def quadrature_step_s(self) -> float:
        """The IMU's quadrature sub-interval: on the stage no longer than its finest sub-step (the wrist's)."""
        if self._mount.kind == "stage" and self.stage is not None:
            return min(self.config.quadrature_step_s, self.stage.finest_substep_s)
        return self.config.quadrature_step_s

    def available_until_s(self) -> float:
        """Up to when the pose is exact: the end of the stage's recorded motion on the stage, else forever."""
        if self._mount.kind == "stage" and self.stage is not None:
            return self.stage.track.end_s
        return math.inf

    def _carriage_n(self, t_s: np.ndarray) -> np.ndarray:
        assert self.stage is not None
        axes = tuple(a for a in LINEAR_AXES if a in self.stage.axes)
        try:
            x, _, _ = self.stage.track.sample(t_s, axes)
        except ValueError:  # nothing recorded yet: where the carriage is
            x = np.tile([self.stage.axes[a].position for a in axes], (t_s.shape[0], 1))
        return self.config.placement.to_nav(x)

    def _stage_tracks(self, t: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Every stage axis' position, velocity and acceleration at ``t`` (where it is, at rest, before the
        stage has recorded any motion)."""
        assert self.stage is not None
        tracks = {}
        for name, axis in self.stage.axes.items():
            try:
                tracks[name] = self.stage.track.sample_axis(name, t)
            except ValueError:
                zero = np.zeros(t.shape[0])
                tracks[name] = (np.full(t.shape[0], axis.position), zero, zero.copy())
        return tracks

    def _stage_pose(self, t: np.ndarray) -> ToolPose:
        """The module text's "Kinematics on the stage"."""
        assert self.stage is not None
        wrist = self.stage.geometry.motion(self._stage_tracks(t))
        geometry = self.geometry
        r_w_b = geometry.r_w_b
        tip, tip_v, tip_a = wrist.point(geometry.tip_w)
        placement = self.config.placement
        r_ns = np.asarray(placement.r_nav_stage, dtype=float)
        c_nb = np.einsum("ij,njk,kl->nil", r_ns, wrist.rotation.r, r_w_b)
        omega_b = wrist.rotation.omega @ r_w_b  # rows: R_W_b^T omega_W
        omega_dot_b = wrist.rotation.omega_dot @ r_w_b
        return ToolPose(t, c_nb, omega_b, omega_dot_b, placement.to_nav(tip), placement.vector_to_nav(tip_v),
                        placement.vector_to_nav(tip_a))

    def pose(self, t_s: np.ndarray) -> ToolPose:
        """Exact kinematics at the times ``t_s`` (s) for the active mount."""
        with self._lock:
            t = np.atleast_1d(np.asarray(t_s, dtype=float))
            m = self._mount
            if m.kind == "table":
                return self._table_pose(t)
            if m.kind == "stage":
                return self._stage_pose(t)
            e, ed, edd, d, dd, ddd = m.program.evaluate(t, m.t0_s)
            base = euler_zyx_matrix(np.asarray(m.program.base_euler_rad, float)[None])[0]
            c = base[None] @ euler_zyx_matrix(e)
            omega = _omega(e, ed)
            omega_dot = _omega_dot(e, ed, edd)
            assert m.divot_n is not None
            p = np.broadcast_to(m.divot_n, e.shape).copy()
            pv, pa = np.zeros_like(p), np.zeros_like(p)
            return ToolPose(t, c, omega, omega_dot, p, pv, pa)

    def _table_pose(self, t: np.ndarray) -> ToolPose:
        n = t.shape[0]
        if self.table is not None:
            (th1, w1, a1), (th2, w2, a2) = self.table.sample(t)[:2]
            th1, w1, a1, th2, w2, a2 = (np.radians(x) for x in (th1, w1, a1, th2, w2, a2))
        else:
            th1 = w1 = a1 = th2 = w2 = a2 = np.zeros(n)
        if self.table is not None and not self.table.geometry.exact:  # the table's true axes (turntable_geometry)
            platform_from_nav, omega_p, omega_dot_p = self.table.platform_motion(t)
            c_inner = np.ascontiguousarray(np.swapaxes(platform_from_nav, 1, 2))
        else:
            zero = np.zeros(n)
            c_inner = euler_zyx_matrix(np.stack([th2, zero, th1], axis=1))  # Rz(theta1) Rx(theta2)
            s2, c2 = np.sin(th2), np.cos(th2)
            omega_p = np.stack([w2, s2 * w1, c2 * w1], axis=1)
            omega_dot_p = np.stack([a2, c2 * w2 * w1 + s2 * a1, -s2 * w2 * w1 + c2 * a1], axis=1)
        mount = self._platform_from_imu
        c_nb = c_inner @ mount
        omega_b = omega_p @ mount  # = mount^T omega_p per row
        omega_dot_b = omega_dot_p @ mount
        # the IMU sits at the lever arm on the platform; the tip beyond it by r_b
        lever = self._lever_arm_platform
        pose_imu = ToolPose(t, c_inner, omega_p, omega_dot_p, np.tile(self.config.table_centre_n, (n, 1)),
                            np.zeros((n, 3)), np.zeros((n, 3)))
        p_a, v_a, a_a = pose_imu.imu_point(-lever)  # the point at +lever from the centre
        r_p = mount @ self.geometry.r_b  # tip offset in platform axes
        tip = ToolPose(t, c_inner, omega_p, omega_dot_p, p_a, v_a, a_a).imu_point(-r_p)
        return ToolPose(t, c_nb, omega_b, omega_dot_b, *tip)

    def pose_source(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For the cameras: (C_nb (n,3,3), tip position in nav (n,3)) at the times ``t_s``."""
        pose = self.pose(t_s)
        return pose.c_nb, pose.tip_n

    def tool_frame_pose_source(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For the emulated cameras (gige_cameras.py): the renderer's tool frame, R_nav_tool = C_nb diag(1,-1,-1)
        (origin at the tip, +z up the shaft), and the tip position in nav."""
        pose = self.pose(t_s)
        return pose.c_nb @ np.diag([1.0, -1.0, -1.0]), pose.tip_n

    def truth(self, t_s: np.ndarray | float) -> dict[str, Any]:
        """The tool's truth at ``t_s`` (arrays over the times): mount, tip position and velocity, attitude
        (C_nb and quaternion [w,x,y,z]), body rate, the IMU origin's position, the geometry."""
        with self._lock:
            pose = self.pose(np.atleast_1d(np.asarray(t_s, dtype=float)))
            imu_p, _, _ = pose.imu_point(self.geometry.r_b)
            m = self._mount
            return {
                "mount": m.kind,
                "mounted_at_s": m.t0_s,
                "t_s": pose.t_s,
                "tip_n": pose.tip_n,
                "tip_velocity_n": pose.tip_velocity_n,
                "c_nb": pose.c_nb,
                "q_nb": matrix_to_quaternion(pose.c_nb),
                "omega_b": pose.omega_b,
                "imu_n": imu_p,
                "tip_offset_b": self.geometry.r_b.copy(),
                "shaft_marker_distance_m": self.geometry.shaft_marker_distance_m,
                "divot_n": None if m.divot_n is None else m.divot_n.copy(),
                "tip_w": self.geometry.tip_w.copy(),
                "r_w_b": self.geometry.r_w_b,
            }

    def truth_now(self, t_s: float) -> dict[str, Any]:
        """``truth`` at one instant, as JSON-able scalars and lists (for the backdoor)."""
        out = self.truth(np.array([t_s]))
        return {
            "mount": out["mount"],
            "mounted_at_s": out["mounted_at_s"],
            "tip_n": out["tip_n"][0].tolist(),
            "tip_velocity_n": out["tip_velocity_n"][0].tolist(),
            "q_nb": out["q_nb"][0].tolist(),
            "omega_b": out["omega_b"][0].tolist(),
            "imu_n": out["imu_n"][0].tolist(),
            "tip_offset_b": out["tip_offset_b"].tolist(),
            "shaft_marker_distance_m": out["shaft_marker_distance_m"],
            "divot_n": None if out["divot_n"] is None else out["divot_n"].tolist(),
            "tip_w": out["tip_w"].tolist(),
            "r_w_b": out["r_w_b"].tolist(),
        }

    # ------------------------------------------------------------------------------------- IMU kinematics
    def imu_kinematics(self, t_s: np.ndarray, gravity_m_s2: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Body rate (rad/s), specific force at the IMU origin (m/s^2), both in IMU axes, and C_nb, at t_s
        (not for the table mount, whose kinematics imu_physics.py computes itself)."""
        pose = self.pose(t_s)
        _, _, a_a = pose.imu_point(self.geometry.r_b)
        g = np.array([0.0, 0.0, gravity_m_s2])
        force = np.einsum("nji,nj->ni", pose.c_nb, a_a - g)
        return pose.omega_b, force, pose.c_nb
