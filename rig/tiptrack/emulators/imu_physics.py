"""The IMU in the emulated world: true motion from the mount the tool is on (the rate table by default, or the
reference stage / the pivot divot through tool_motion.py), temperature from the chamber, errors from
the one IMU measurement model (``tiptrack._core.ImuErrorModel``, the same object the calibrator and the
filter use), samples generated in batches.

**Samples.** Sample k (k >= 1) is the increment over ((k-1) T, k T] with T = 1 / rate, stamped k T on the
simulated clock. A world step from t to t + dt generates every sample whose stamp falls in (t, t + dt], in one
call of the model, and hands the batch to the subscribers (the MIP and 3DM-GX1 servers), which release it once
the clock has reached t + dt. So the stream never runs ahead of simulated time, and a 2-hour soak costs one
batch per world step.

**Kinematics** (the IMU on the table's inner platform, the table in the chamber, workspace NED with gravity
along +z). Axis 1 (outer) turns about the nav z axis by theta1, axis 2 (inner) about the outer frame's x axis
by theta2: ``C_n_inner = Rz(theta1) Rx(theta2)``. In inner-platform axes

    omega   = [w2, sin(theta2) w1, cos(theta2) w1]
    omega'  = [a2, cos(theta2) w2 w1 + sin(theta2) a1, -sin(theta2) w2 w1 + cos(theta2) a1]
    f       = omega' x r + omega x (omega x r) - [0, sin(theta2) g, cos(theta2) g]

for an IMU at lever arm r from the axes' intersection; the IMU triad is related to the platform by the
mounting rotation ``platform_from_imu`` (body vectors = its transpose times platform vectors). Earth rate is
off unless configured (then ``Omega [cos(lat), 0, -sin(lat)]`` in nav axes is added). The true increments
are the interval integrals of omega and f, by Simpson's rule on the interval's ends and midpoint (exact for the
table's piecewise-quadratic angles away from the profile's corners).

**Other mounts** (``attach_tool``, then the tool's ``mount("stage" | "pivot")``): rate and specific force come
from the tool's exact pose derivatives (tool_motion.py: omega_b, and f_b = C^T (a_A - g_n) at the IMU origin,
lever arm included), Earth rate ``C^T Omega_n`` when configured, the field ``C^T m_n``. The interval integrals are
two-point Gauss-Legendre on sub-intervals no longer than the tool's ``quadrature_step_s`` (1 ms: the stage's
sub-steps, so each piece of constant carriage acceleration is integrated exactly and no node falls on a joint). Samples are generated only
up to the end of the stage's recorded motion (``available_until_s``): when the world steps the IMU before the
stage, the stage-mounted IMU's samples trail by one world step (they are still stamped at their own times).
Off the table the case sits at ``ambient_c`` (the chamber is not around it).

The case temperature comes from the chamber (its IMU-case lag), else ``ambient_c``; the model adds the
sensor's own lag and every error the switches enable. The misalignment's change with the sensor temperature,
which the core's model does not carry, is added to its output (``thermal_misalignment``,
imu_thermal_misalignment.py: on by default, off with its switch or the model's ``thermal``; a dead axis still
reads 0, the unit's extra noise comes after it), and so is a thermal hysteresis loop, a bias that depends on the
temperature's history (``thermal_hysteresis``, imu_thermal_hysteresis.py: on by default, off with its switch or
the model's ``thermal``). Nor does the core's model carry the gyro's g²-sensitivity, a
rate error in products of the specific force's components (``g2_sensitivity``, imu_g2_sensitivity.py: on by
default, off with its switch or the model's ``deterministic``): it is added to the model's input, the rate the
gyro senses, so that it passes the unit's scale factor, bandwidth and quantization as a rate does (the batch's
true increments stay the motion's).

**A unit's own faults** (``ImuUnitOverrides``, a unit profile's IMU part; the default changes nothing, bit for
bit): a triad axis' true scale-factor error set to a value (in the drawn parameters, before the model is built,
so the noise streams are untouched); an axis' white noise raised to ``k`` times the spec's density (independent
white noise of density ``sqrt(k^2 - 1) N``, from a stream of its own, through the triad's bandwidth filter, added
to the model's output, which is then clamped and rounded to the LSB again); a dead axis, whose increments read
exactly 0 (the model still runs for it: its other axes are as drawn).
"""

from __future__ import annotations

import math
import threading
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tiptrack.emulators.chamber_physics import ChamberPhysics
from tiptrack.emulators.imu_g2_sensitivity import G2Sensitivity, G2SensitivityConfig, force_products
from tiptrack.emulators.imu_output_grid import OutputGrid
from tiptrack.emulators.imu_thermal_hysteresis import ThermalHysteresis, ThermalHysteresisConfig
from tiptrack.emulators.imu_thermal_misalignment import ThermalMisalignment, ThermalMisalignmentConfig
from tiptrack.emulators.turntable_physics import TurntablePhysics

EARTH_RATE_RAD_S = 7.292115e-5


@dataclass(frozen=True)
class ImuErrorConfig:
    """Which error groups of the model are on (all by default; the names of ``_core.ErrorSwitches``)."""

    white_noise: bool = True
    bias_drift: bool = True
    deterministic: bool = True
    thermal: bool = True
    quantization: bool = True
    saturation: bool = True
    bandwidth: bool = True

    def switches(self, core: Any) -> Any:
        return core.ErrorSwitches(**self.__dict__)


AXES = ("x", "y", "z")


@dataclass(frozen=True)
class TriadOverrides:
    """One triad's overrides: ``scale_factor`` per axis index (the true error, a fraction: 3e-3 = 3000 ppm),
    ``noise_scale`` per axis index (white-noise density as a multiple, at least 1, of the spec's) and the
    ``dead_axes`` (indices) whose increments read 0."""

    scale_factor: tuple[tuple[int, float], ...] = ()
    noise_scale: tuple[tuple[int, float], ...] = ()
    dead_axes: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        for index, k in self.noise_scale:
            if not k >= 1.0:
                raise ValueError(f"noise scale of axis {index} must be at least 1, got {k!r}")
        for index in (*(i for i, _ in self.scale_factor), *(i for i, _ in self.noise_scale), *self.dead_axes):
            if index not in (0, 1, 2):
                raise ValueError(f"axis index must be 0, 1 or 2, got {index!r}")

    @property
    def changes_noise(self) -> bool:
        return any(k != 1.0 for _, k in self.noise_scale) or bool(self.dead_axes)

    def noise_scales(self) -> np.ndarray:
        """The white-noise density multiple of each axis (0 for a dead one)."""
        scales = np.ones(3)
        for index, k in self.noise_scale:
            scales[index] = k
        scales[list(self.dead_axes)] = 0.0
        return scales


@dataclass(frozen=True)
class ImuUnitOverrides:
    """A unit's own IMU faults on top of its drawn parameters (the default: none). ``noise_seed`` seeds the added
    noise's stream (the unit's seed)."""

    gyro: TriadOverrides = field(default_factory=TriadOverrides)
    accel: TriadOverrides = field(default_factory=TriadOverrides)
    noise_seed: int = 1

    @property
    def empty(self) -> bool:
        return self.gyro == TriadOverrides() and self.accel == TriadOverrides()

    def apply(self, parameters: Any, core: Any) -> Any:
        """The drawn ``parameters`` with the scale-factor overrides (the same object when there are none)."""
        if not (self.gyro.scale_factor or self.accel.scale_factor):
            return parameters
        values = parameters.to_dict()
        for name, triad in (("gyro", self.gyro), ("accel", self.accel)):
            scale = np.array(values[name]["scale_factor"], dtype=float)
            for index, value in triad.scale_factor:
                scale[index] = value
            values[name]["scale_factor"] = scale
        return core.ImuParameters.from_dict(values)


class _UnitNoise:
    """What a unit's overrides do to the measured increments: on a noisy axis, white rate noise of density
    ``sqrt(k^2 - 1) N`` through the triad's own bandwidth (the model's 2nd-order Butterworth, when on), then the
    sum clamped to the range and rounded to the LSB as the model does; a dead axis reads 0."""

    def __init__(self, overrides: ImuUnitOverrides, spec: Any, errors: ImuErrorConfig,
                 densities: dict[str, Any]) -> None:
        from scipy.signal import butter

        self.overrides = overrides
        self._rng = np.random.default_rng(np.random.SeedSequence([overrides.noise_seed, 0x7101]))
        self._triads: dict[str, dict[str, Any]] = {}
        for name in ("gyro", "accel"):
            triad = getattr(overrides, name)
            spec_triad = getattr(spec, name)
            cutoff = float(spec_triad.bandwidth_hz)
            cutoff = min(cutoff, 0.45 * float(spec.sample_rate_hz))  # the core's effective_bandwidth_hz
            self._triads[name] = {
                "noisy": [index for index, k in triad.noise_scale if k != 1.0],
                "extra": np.sqrt(np.maximum(triad.noise_scales() ** 2 - 1.0, 0.0))
                * float(densities[name]["white_noise_density"]),
                "filter": butter(2, cutoff, fs=float(spec.sample_rate_hz)) if errors.bandwidth and cutoff > 0 else None,
                "state": np.zeros((2, 3)),
                "grid": OutputGrid.of(spec_triad, errors),
                "dead": list(triad.dead_axes)}

    def apply(self, dtheta: np.ndarray, dvel: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
        from scipy.signal import lfilter

        out = []
        for name, values in (("gyro", dtheta), ("accel", dvel)):
            t = self._triads[name]
            values = np.array(values, dtype=float)
            if t["noisy"]:  # one (n, 3) draw per triad and batch: the stream does not depend on the batching
                rate = self._rng.standard_normal(values.shape) * (t["extra"] / math.sqrt(h))  # sigma N / sqrt(dt)
                if t["filter"] is not None:
                    b, a = t["filter"]
                    rate, t["state"] = lfilter(b, a, rate, axis=0, zi=t["state"])
                cols = t["noisy"]
                values[:, cols] = t["grid"].snap(values[:, cols] / h + rate[:, cols]) * h
            if t["dead"]:
                values[:, t["dead"]] = 0.0
            out.append(values)
        return out[0], out[1]


@dataclass(frozen=True)
class ImuMount:
    lever_arm_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  # in inner-platform axes
    platform_from_imu: tuple[tuple[float, float, float], ...] = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


@dataclass(frozen=True)
class ImuPhysicsConfig:
    spec: str = "3dm-gx1"
    seed: int = 1
    errors: ImuErrorConfig = field(default_factory=ImuErrorConfig)
    rate_hz: float | None = None  # None: the spec's sample rate
    earth_rate: bool = False
    latitude_deg: float = 45.0
    gravity_m_s2: float = 9.80665
    ambient_c: float = 25.0
    mag_field_n_gauss: tuple[float, float, float] = (0.21, 0.0, 0.43)
    mount: ImuMount = field(default_factory=ImuMount)
    unit: ImuUnitOverrides = field(default_factory=ImuUnitOverrides)  # a unit profile's IMU faults (none)
    # the misalignment's change with temperature (imu_thermal_misalignment.py; also off with errors.thermal)
    thermal_misalignment: ThermalMisalignmentConfig = field(default_factory=ThermalMisalignmentConfig)
    # the thermal hysteresis loop of the biases (imu_thermal_hysteresis.py; also off with errors.thermal)
    thermal_hysteresis: ThermalHysteresisConfig = field(default_factory=ThermalHysteresisConfig)
    # the gyro's g²-sensitivity (imu_g2_sensitivity.py; also off with errors.deterministic)
    g2_sensitivity: G2SensitivityConfig = field(default_factory=G2SensitivityConfig)


@dataclass(frozen=True)
class ImuSampleBatch:
    """Consecutive samples: stamps (ns), measured increments (rad, m/s), sensor temperature (degC), the
    magnetic field in body axes (gauss, for the 3DM-GX1), and the truth (exact increments, the model's total
    gyro and accel bias at the batch's last sample)."""

    t_ns: np.ndarray
    dt_s: float
    dtheta: np.ndarray
    dvel: np.ndarray
    temperature_c: np.ndarray
    mag_b: np.ndarray
    true_dtheta: np.ndarray
    true_dvel: np.ndarray
    true_gyro_bias: np.ndarray
    true_accel_bias: np.ndarray

    def __len__(self) -> int:
        return int(self.t_ns.shape[0])


class SampleQueue:
    """Batches for one subscriber (thread-safe). Bounded: beyond ``max_batches`` the oldest are dropped and
    counted, so a subscriber that stops draining cannot exhaust memory.

    A batch is taken once the clock has reached both its last stamp and its ``release_ns``: the end of the world
    step that made it (ImuPhysics.step). On the stage the tool's pose is known only up to the stage's recorded
    motion, so a step makes the samples of the step before; they are due when made, and an endpoint thread that
    happened to tick during the step (its idle wake, a hold's wake-up) sent them before the step's advance, so that
    the host woke in the middle of the step or after it by chance (docs/cameras.md, "The host's reads on simulated
    time")."""

    def __init__(self, max_batches: int = 200_000) -> None:
        self._batches: deque[ImuSampleBatch] = deque()
        self._release: deque[int] = deque()  # per batch: the run time from which it may be taken
        self._lock = threading.Lock()
        self.max_batches = max_batches
        self.dropped_batches = 0

    def put(self, batch: ImuSampleBatch, release_ns: int | None = None) -> None:
        with self._lock:
            self._batches.append(batch)
            self._release.append(int(batch.t_ns[-1]) if release_ns is None else max(int(release_ns),
                                                                                    int(batch.t_ns[-1])))
            while len(self._batches) > self.max_batches:
                self._batches.popleft()
                self._release.popleft()
                self.dropped_batches += 1

    def pending_samples(self) -> int:
        """Samples put and not taken yet."""
        with self._lock:
            return sum(len(batch) for batch in self._batches)

    def take_until(self, now_ns: int) -> list[ImuSampleBatch]:
        """Every batch whose last stamp and release are at or before ``now_ns``."""
        out = []
        with self._lock:
            while self._batches and self._release[0] <= now_ns:
                out.append(self._batches.popleft())
                self._release.popleft()
        return out


def _rotation_columns(theta1: np.ndarray, theta2: np.ndarray) -> tuple[np.ndarray, ...]:
    return np.sin(theta1), np.cos(theta1), np.sin(theta2), np.cos(theta2)


class ImuPhysics:
    """The IMU as a world component. ``table``/``chamber`` None: static and level, at ``ambient_c``."""

    name = "imu"

    def __init__(
        self,
        config: ImuPhysicsConfig = ImuPhysicsConfig(),
        table: TurntablePhysics | None = None,
        chamber: ChamberPhysics | None = None,
    ) -> None:
        from tiptrack import _core
        from tiptrack.imu_specs import load_spec
        from tiptrack.synthesis import SubSeeds

        self.config = config
        self.table = table
        self.chamber = chamber
        self.spec = load_spec(config.spec)
        seeds = SubSeeds.from_seed(config.seed)
        self.parameters = config.unit.apply(_core.draw_imu_parameters(self.spec, seeds.parameters), _core)
        self.model = _core.ImuErrorModel(self.spec, self.parameters, config.errors.switches(_core), seeds.noise)
        self.unit = config.unit
        self._unit_noise = (None if config.unit.empty else
                            _UnitNoise(config.unit, self.spec, config.errors, self.model.noise_densities()))
        tm = config.thermal_misalignment
        self.thermal_misalignment = (ThermalMisalignment(tm, config.seed, self.spec, config.errors)
                                     if tm.enabled and config.errors.thermal else None)
        th = config.thermal_hysteresis
        self.thermal_hysteresis = (ThermalHysteresis(th, config.seed, self.spec, config.errors)
                                   if th.enabled and config.errors.thermal else None)
        g2 = config.g2_sensitivity
        self.g2_sensitivity = (G2Sensitivity(g2, config.seed)
                               if g2.enabled and config.errors.deterministic else None)
        rate = config.rate_hz if config.rate_hz is not None else float(self.spec.sample_rate_hz)
        if not rate > 0:
            raise ValueError(f"IMU sample rate must be positive, got {rate!r}")
        self.rate_hz = rate
        self.period_ns = int(round(1e9 / rate))
        mount = np.asarray(config.mount.platform_from_imu, dtype=float)
        if mount.shape != (3, 3) or not np.allclose(mount @ mount.T, np.eye(3), atol=1e-9):
            raise ValueError("IMU mount: platform_from_imu must be a 3x3 rotation matrix")
        self._imu_from_platform = mount.T
        self._lever_arm = np.asarray(config.mount.lever_arm_m, dtype=float)
        self._subscribers: list[SampleQueue] = []
        self._lock = threading.Lock()
        self.samples_generated = 0
        self.last_batch: ImuSampleBatch | None = None
        self.tool: Any = None  # a tool_motion.ToolMotion once attached
        self._next_sample: int | None = None  # index k of the next sample to generate (stamp k * period)

    def remount(self, platform_from_imu: np.ndarray) -> None:
        """Turn the IMU on its fixture: from the next sample on, its axes relate to the table's inner platform by
        ``platform_from_imu`` (a rotation). Call between world steps (under the world's lock)."""
        matrix = np.asarray(platform_from_imu, dtype=float)
        if matrix.shape != (3, 3) or not np.allclose(matrix @ matrix.T, np.eye(3), atol=1e-9):
            raise ValueError("IMU mount: platform_from_imu must be a 3x3 rotation matrix")
        self._imu_from_platform = matrix.T.copy()

    def attach_tool(self, tool: Any) -> None:
        """Take the kinematics from ``tool`` (a tool_motion.ToolMotion) whenever it is not on the table."""
        self.tool = tool

    @property
    def on_table(self) -> bool:
        return self.tool is None or self.tool.mount_kind == "table"

    # ---------------------------------------------------------------------------------------------- plumbing
    def subscribe(self, max_batches: int = 200_000) -> SampleQueue:
        queue = SampleQueue(max_batches)
        with self._lock:
            self._subscribers.append(queue)
        return queue

    def unsubscribe(self, queue: SampleQueue) -> None:
        with self._lock:
            if queue in self._subscribers:
                self._subscribers.remove(queue)

    @property
    def noise_densities(self) -> dict[str, Any]:
        return dict(self.model.noise_densities())

    def white_noise_densities(self) -> dict[str, np.ndarray]:
        """The true white-noise density of each axis (the spec's times a unit's scale; 0 on a dead axis)."""
        densities = self.model.noise_densities()
        return {name: float(densities[name]["white_noise_density"]) * getattr(self.unit, name).noise_scales()
                for name in ("gyro", "accel")}

    # ------------------------------------------------------------------------------------------- kinematics
    def kinematics(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Body rate (rad/s), specific force (m/s^2) and the magnetic field (gauss), all in IMU axes, at ``t_s``."""
        if not self.on_table:
            return self._tool_kinematics(t_s)
        n = t_s.shape[0]
        g = self.config.gravity_m_s2
        if self.table is not None and not self.table.geometry.exact:
            # the table's true axes (turntable_geometry.py): gravity, the Earth's rate and the field reach the
            # platform through its true platform_from_nav
            platform_from_nav, omega, omega_dot = self.table.platform_motion(t_s)
            force = -g * platform_from_nav[:, :, 2]  # the specific force at rest, (0, 0, -g) in nav

            def nav_to_platform(v_n: np.ndarray) -> np.ndarray:
                return platform_from_nav @ v_n
        else:
            if self.table is not None:
                (th1, w1, a1), (th2, w2, a2) = self.table.sample(t_s)[:2]
                th1, w1, a1, th2, w2, a2 = (np.radians(x) for x in (th1, w1, a1, th2, w2, a2))
            else:
                th1 = w1 = a1 = th2 = w2 = a2 = np.zeros(n)
            s1, c1, s2, c2 = _rotation_columns(th1, th2)
            omega = np.stack([w2, s2 * w1, c2 * w1], axis=1)
            omega_dot = np.stack([a2, c2 * w2 * w1 + s2 * a1, -s2 * w2 * w1 + c2 * a1], axis=1)
            force = -np.stack([np.zeros(n), s2 * g, c2 * g], axis=1)

            def nav_to_platform(v_n: np.ndarray) -> np.ndarray:
                x, y, z = v_n
                outer = np.stack([c1 * x + s1 * y, -s1 * x + c1 * y, np.full(n, z)], axis=1)
                return np.stack([outer[:, 0], c2 * outer[:, 1] + s2 * outer[:, 2],
                                 -s2 * outer[:, 1] + c2 * outer[:, 2]], axis=1)
        if np.any(self._lever_arm):
            r = np.broadcast_to(self._lever_arm, (n, 3))
            force = force + np.cross(omega_dot, r) + np.cross(omega, np.cross(omega, r))
        if self.config.earth_rate:
            lat = np.radians(self.config.latitude_deg)
            omega = omega + nav_to_platform(EARTH_RATE_RAD_S * np.array([np.cos(lat), 0.0, -np.sin(lat)]))
        mag = nav_to_platform(np.asarray(self.config.mag_field_n_gauss, dtype=float))
        to_body = self._imu_from_platform
        return omega @ to_body.T, force @ to_body.T, mag @ to_body.T

    def _tool_kinematics(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        omega, force, c_nb = self.tool.imu_kinematics(t_s, self.config.gravity_m_s2)
        if self.config.earth_rate:
            lat = np.radians(self.config.latitude_deg)
            earth_n = EARTH_RATE_RAD_S * np.array([np.cos(lat), 0.0, -np.sin(lat)])
            omega = omega + np.einsum("nji,j->ni", c_nb, earth_n)
        mag = np.einsum("nji,j->ni", c_nb, np.asarray(self.config.mag_field_n_gauss, dtype=float))
        return omega, force, mag

    def max_step_ns(self) -> int | None:
        """On the table no limit (the table states its own; a stream is its server's activity, serial_bench); a
        tool in motion (its track is filled step by step) needs the fine step."""
        return None if self.on_table else 0

    def next_sample_ns(self, now_ns: int) -> int:
        """The stamp of the next sample the IMU generates (before its first step: the first after ``now_ns``)."""
        index = self._next_sample if self._next_sample is not None else now_ns // self.period_ns + 1
        return index * self.period_ns

    # ------------------------------------------------------------------------------------------------- step
    def step(self, t_ns: int, dt_ns: int) -> None:
        period = self.period_ns
        if self._next_sample is None:
            self._next_sample = t_ns // period + 1
        end_ns = t_ns + dt_ns
        on_table = self.on_table
        if not on_table:
            available = self.tool.available_until_s()
            if available < end_ns * 1e-9:
                end_ns = int(round(available * 1e6)) * 1000  # to the microsecond: float times
        first = self._next_sample
        last = end_ns // period
        if last < first:
            return
        self._next_sample = last + 1
        stamps = np.arange(first, last + 1, dtype=np.int64) * period
        n = stamps.shape[0]
        h = period * 1e-9
        ends = stamps * 1e-9
        if on_table:  # Simpson on the interval's ends and midpoint (the table's profiles are piecewise quadratic)
            nodes = np.array([-h, -0.5 * h, 0.0])
            weights = np.array([1.0, 4.0, 1.0]) * (h / 6.0)
        else:  # two-point Gauss-Legendre on each of m panels: exact for cubics, never on a stage piece's joint
            panels = max(1, math.ceil(h / self.tool.quadrature_step_s - 1e-9))
            width = h / panels
            centres = -h + width * (np.arange(panels) + 0.5)
            offset = width / (2.0 * math.sqrt(3.0))
            nodes = np.stack([centres - offset, centres + offset], axis=1).reshape(-1)
            weights = np.full(nodes.shape[0], 0.5 * width)
        times = (ends[:, None] + nodes[None, :]).reshape(-1)
        omega, force, mag = self.kinematics(times)
        points = nodes.shape[0]
        omega = omega.reshape(n, points, 3)
        force = force.reshape(n, points, 3)
        if on_table:  # bit for bit today's sum
            true_dtheta = np.ascontiguousarray((omega[:, 0] + 4.0 * omega[:, 1] + omega[:, 2]) * (h / 6.0))
            true_dvel = np.ascontiguousarray((force[:, 0] + 4.0 * force[:, 1] + force[:, 2]) * (h / 6.0))
        else:
            true_dtheta = np.ascontiguousarray(np.einsum("p,npi->ni", weights, omega))
            true_dvel = np.ascontiguousarray(np.einsum("p,npi->ni", weights, force))
        if not on_table:
            case = np.full(n, self.config.ambient_c)
        elif self.chamber is not None:
            case = self.chamber.case_temperature_c(stamps)
        else:
            case = np.full(n, self.config.ambient_c)
        sensed_dtheta = true_dtheta  # the rate the gyro senses: the motion's, and its g² term (imu_g2_sensitivity.py)
        if self.g2_sensitivity is not None:
            products = force_products(force, weights / h)
            sensed_dtheta = np.ascontiguousarray(self.g2_sensitivity.sensed(true_dtheta, products, h))
        measured = self.model.measure(sensed_dtheta, true_dvel, np.full(n, h), np.ascontiguousarray(case, dtype=float))
        dtheta, dvel = np.asarray(measured["dtheta"]), np.asarray(measured["dvel"])
        if self.thermal_misalignment is not None:
            dtheta, dvel = self.thermal_misalignment.apply(dtheta, dvel, true_dtheta, true_dvel,
                                                           np.asarray(measured["temperature_c"]), h)
        if self.thermal_hysteresis is not None:
            dtheta, dvel = self.thermal_hysteresis.apply(dtheta, dvel, np.asarray(measured["temperature_c"]), h)
        if self._unit_noise is not None:
            dtheta, dvel = self._unit_noise.apply(dtheta, dvel, h)
        batch = ImuSampleBatch(
            t_ns=stamps,
            dt_s=h,
            dtheta=dtheta,
            dvel=dvel,
            temperature_c=np.asarray(measured["temperature_c"]),
            mag_b=mag.reshape(n, points, 3)[:, -1],  # at (or, off the table, next to) the sample's stamp
            true_dtheta=true_dtheta,
            true_dvel=true_dvel,
            true_gyro_bias=np.asarray(self.model.true_gyro_bias, dtype=float).copy(),
            true_accel_bias=np.asarray(self.model.true_accel_bias, dtype=float).copy(),
        )
        self.samples_generated += n
        self.last_batch = batch
        with self._lock:
            subscribers = tuple(self._subscribers)
        for queue in subscribers:
            queue.put(batch, release_ns=t_ns + dt_ns)  # taken once the step has advanced the clock (SampleQueue)
