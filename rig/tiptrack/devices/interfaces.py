"""The contract between the procedures and the station: the small interfaces every driver and every emulated
stand-in implements, one per device (docs/architecture.md).

Procedures see an ``ImuSource``, a ``RateTable``, a ``Chamber``, a ``Stage``, a ``CameraSet``, an ``Operator`` and
a ``Fixture``, never a protocol or an emulator; the station that holds them is ``tiptrack.station.protocol.Station``.
Each protocol has a conformance test (rig/tests/conformance/) that its driver, on the emulator's real transport,
and every stand-in pass. Every method
that talks to the device takes its deadline from the station's clock (an optional ``timeout_s`` in run time
overrides the driver's default) and raises the typed errors of :mod:`tiptrack.devices.errors`. ``safe()`` puts
the device in its safe state and is meant for teardown: it tries every step even when one fails, then raises
the first failure.

Units: SI inside (rad, rad/s, m/s, m, ns), except where the device's own world is degrees and degC: the rate
table works in degrees (its controller is set to degrees), the chamber in degC (see docs/decisions.md).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, TypeVar, runtime_checkable

import numpy as np

_Driver = TypeVar("_Driver", bound="SafeOnExit")


class SafeOnExit:
    """Context management shared by the drivers: ``open()`` on entry; on exit, whatever happened,
    ``safe()`` and then ``close()`` (the device is left safe even when the block raised)."""

    def open(self) -> Any:
        raise NotImplementedError

    def safe(self) -> None:
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError

    def __enter__(self: _Driver) -> _Driver:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        try:
            self.safe()
        finally:
            self.close()


@dataclass(frozen=True)
class DeviceIdentity:
    """Who answered: for the station's self-check and the record."""

    kind: str  # 'imu', 'turntable', 'chamber', 'stage'
    model: str
    firmware: str
    serial_number: str = ""
    port: str = ""


@dataclass(frozen=True)
class ImuBatch:
    """Consecutive IMU samples, arrays of equal length N: ``t_ns`` (device time of each sample, int64 ns),
    ``dtheta`` (N x 3, rad) and ``dvel`` (N x 3, m/s) over the interval ending at t_ns, ``gyro`` (N x 3, rad/s),
    ``accel`` (N x 3, m/s^2) and ``temperature_c`` (N, the sensor temperature the device reported with the
    sample, degC). A field the device was not asked for, or does not stream, is None."""

    t_ns: np.ndarray
    dtheta: np.ndarray | None = None
    dvel: np.ndarray | None = None
    gyro: np.ndarray | None = None
    accel: np.ndarray | None = None
    temperature_c: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.t_ns.shape[0])


@dataclass
class StreamStatistics:
    """What a stream reader has seen so far: good samples, rejected frames (bad checksum or layout, counted and
    skipped), missing samples (gaps in the device time), and samples out of order (time not increasing)."""

    samples: int = 0
    rejected_frames: int = 0
    missing_samples: int = 0
    out_of_order: int = 0
    skipped_bytes: int = 0


@runtime_checkable
class ImuSource(Protocol):
    def identity(self) -> DeviceIdentity: ...

    def start_stream(self, rate_hz: float, timeout_s: float | None = None) -> None:
        """Configure the message and start streaming at ``rate_hz`` (a divisor of the base rate)."""

    def read(self, count: int, timeout_s: float | None = None) -> ImuBatch:
        """The next ``count`` samples of the stream; DeviceTimeout if they do not all arrive in time."""

    def stop_stream(self, timeout_s: float | None = None) -> None: ...

    def temperature_c(self, timeout_s: float | None = None) -> float:
        """The sensor's own temperature (degC), through the IMU's own protocol on its own port: while streaming,
        the last reading the stream carried; idle, asked for by command. DeviceRejected where the device cannot
        tell it in its present state (a 3DM-GX1 in continuous mode)."""

    @property
    def statistics(self) -> StreamStatistics: ...

    def safe(self) -> None:
        """Stop streaming and put the IMU in idle."""


@runtime_checkable
class RateTable(Protocol):
    """A multi-axis rate/position table, angles in degrees, rates in deg/s. Axes are numbered from 1."""

    @property
    def axes(self) -> tuple[int, ...]: ...

    def identity(self) -> DeviceIdentity: ...

    def motor_on(self, axis: int) -> None: ...

    def motor_off(self, axis: int) -> None: ...

    def move_to(self, axis: int, angle_deg: float, velocity_dps: float | None = None) -> None:
        """Start an absolute move (limits checked first); returns at once, see ``wait_done``."""

    def move_by(self, axis: int, delta_deg: float, velocity_dps: float | None = None) -> None: ...

    def spin(self, axis: int, rate_dps: float) -> None:
        """Rate mode: turn at ``rate_dps`` (sign = direction) until ``stop``."""

    def stop(self, axis: int) -> None: ...

    def set_acceleration(self, axis: int, acceleration_dps2: float) -> None:
        """The axis' acceleration and deceleration for moves, spins and stops (limits checked first)."""

    def home(self, axis: int) -> None: ...

    def position_deg(self, axis: int) -> float: ...

    def velocity_dps(self, axis: int) -> float: ...

    def is_done(self, axis: int) -> bool: ...

    def wait_done(self, axis: int, timeout_s: float) -> None: ...

    def errors(self) -> list[int]:
        """Drain the controller's error queue."""

    def safe(self) -> None:
        """Stop every axis and switch its motor off."""


@runtime_checkable
class Chamber(Protocol):
    """A thermal chamber, temperatures in degC, ramp rates in degC/min."""

    def identity(self) -> DeviceIdentity: ...

    def temperature_c(self) -> float:
        """The process value (air temperature)."""

    def setpoint_c(self) -> float:
        """The active set point (the profile's while one runs)."""

    def set_setpoint_c(self, value_c: float) -> None: ...

    def ramp_to(self, target_c: float, rate_c_per_min: float) -> None:
        """Ramp through the controller's profile engine at ``rate_c_per_min``, then hold at ``target_c``."""

    def terminate_profile(self) -> None: ...

    def wait_stable(self, target_c: float, tolerance_c: float, hold_s: float, timeout_s: float) -> float:
        """Wait until the PV stays within ``tolerance_c`` of ``target_c`` for ``hold_s``; DeviceFault if it
        stops moving toward the target or overshoots beyond the configured bound. Returns the last PV."""

    def safe(self) -> None:
        """Terminate any profile and set the set point to the safe ambient value."""


@dataclass(frozen=True)
class StageRecord:
    """What a cyclic synchronous streaming session (``Stage.stream``) recorded, one entry per SYNC, arrays of
    equal length n: ``sync_index`` (n, int64: 0 for the session's first SYNC, then one per SYNC received),
    ``sync_t_ns`` (n, int64: the host-side time of each SYNC on the station's clock, when it arrived or, from a
    host producer, when it was sent), ``positions`` {axis: (n,) float64} (each axis' position actual latched at
    that SYNC, SI of the axis: m or rad; NaN where its TPDO never came), ``statusword`` {axis: (n,) uint16} (0
    where missing), ``setpoints`` {axis: (n,) float64} (the set-point that took effect at that SYNC, SI; the
    drive's position at the start for SYNC 0). Counts: ``missing`` {axis: SYNCs whose TPDO from that axis never
    came}, ``late`` {axis: TPDOs that came after the next SYNC (their value is kept)}, ``setpoints_late`` (SYNCs
    whose next set-points were sent after that next SYNC was due). ``period_s`` is the SYNC period."""

    sync_index: np.ndarray
    sync_t_ns: np.ndarray
    positions: dict[str, np.ndarray]
    statusword: dict[str, np.ndarray]
    setpoints: dict[str, np.ndarray]
    missing: dict[str, int]
    late: dict[str, int]
    setpoints_late: int
    period_s: float

    def __len__(self) -> int:
        return int(self.sync_index.shape[0])

    @property
    def axes(self) -> tuple[str, ...]:
        return tuple(self.positions)


@runtime_checkable
class StageStream(Protocol):
    """A running streaming session (``Stage.stream``); a context manager whose exit stops it (and raises what
    stopped the set-points, unless ``wait`` or ``stop`` in the block already has). ``cycles`` is the number of
    SYNCs recorded so far."""

    @property
    def cycles(self) -> int: ...

    def wait(self, cycles: int, timeout_s: float | None = None) -> None:
        """Wait (on the station's clock) until ``cycles`` SYNCs have been recorded. Raises what stopped the
        session's set-points meanwhile: DeviceLimitError (a set-point outside the travel or too fast, never
        sent: the drives hold the last one), DeviceFault (a drive faulted, seen in its TPDO's statusword), or the
        error the ``setpoints`` callable raised; DeviceTimeout when the SYNCs do not come in time."""

    def record(self) -> StageRecord:
        """What has been recorded so far (after ``stop``: the whole session)."""

    def stop(self, timeout_s: float | None = None) -> StageRecord:
        """End the session: the SYNC producer stopped, every streamed drive back in profile position mode
        (left enabled, where the set-points left it); returns the record. Raises, after all that, what
        stopped the set-points (as ``wait``)."""

    def __enter__(self) -> StageStream: ...

    def __exit__(self, *exc: object) -> None: ...


@runtime_checkable
class Stage(Protocol):
    """The reference stage (CANopen CiA 402 drives, one per axis), in SI: linear axes ('x', 'y', 'z') in metres,
    rotary wrist axes ('roll', 'pitch') in radians. Implemented in stage_canopen.py.

    Besides the profile-position moves, ``stream`` drives axes in cyclic synchronous position mode: a SYNC every
    ``period_s``, on each SYNC the set-points for the next one, and every axis' position actual latched at every
    SYNC (a ``StageRecord``)."""

    @property
    def axes(self) -> tuple[str, ...]: ...

    def identity(self) -> DeviceIdentity: ...

    def axis_kind(self, axis: str) -> str:
        """'linear' (metres) or 'rotary' (radians)."""

    def travel(self, axis: str) -> tuple[float, float]:
        """The travel the host allows (min, max; SI of the axis): the station file's, narrowed by the drive's
        software limits."""

    def enable(self, axis: str) -> None:
        """Walk the drive's state machine to 'operation enabled' (resetting a fault first if there is one)."""

    def disable(self, axis: str) -> None: ...

    def move_to(self, axis: str, position: float, velocity: float | None = None) -> None:
        """Start a profile-position move to ``position`` (SI of the axis) at ``velocity`` (m/s or rad/s; None:
        the axis' default); limits checked first (DeviceLimitError, nothing sent); returns at once."""

    def position(self, axis: str) -> float:
        """The position actual, SI of the axis (m or rad)."""

    def position_m(self, axis: str) -> float:
        """``position`` of a linear axis, in metres (DeviceLimitError for a rotary one)."""

    def target_reached(self, axis: str) -> bool: ...

    def wait_reached(self, axis: str, timeout_s: float) -> None: ...

    def fault_reset(self, axis: str) -> None: ...

    def stream(self, axes: Sequence[str], setpoints: Callable[[int, float], Mapping[str, float]],
               period_s: float | None = None) -> StageStream:
        """Start cyclic synchronous streaming of ``axes`` (each enabled first, then switched to cyclic synchronous
        position mode) with a SYNC every ``period_s`` (None: the station file's). On SYNC k the driver sends
        every axis' set-point for SYNC k+1, ``setpoints(k + 1, t_s)`` {axis: position, SI}, ``t_s`` the run time
        SYNC k+1 is due (SYNC 0's time plus k+1 periods); SYNC 0 holds the drives where they are. ``setpoints``
        runs on the driver's receiving thread: it must return quickly and not call the stage. Returns once the
        first SYNC has come (DeviceTimeout if none does). End the trajectory at rest: ``stop`` holds the drives at
        the last set-point."""

    def safe(self) -> None:
        """End any streaming session (the drives back in profile position mode), then halt every axis and
        disable its power stage."""


@dataclass(frozen=True)
class FrameSet:
    """One frame per camera within the set's skew bound: ``images`` (N x H x W uint8, Mono8), ``t_ns`` (N,
    int64: each camera's device timestamp; the emulated cameras stamp simulated time), ``frame_id`` (N,) and
    ``skew_ns`` (max - min of t_ns)."""

    images: np.ndarray
    t_ns: np.ndarray
    frame_id: np.ndarray
    skew_ns: int

    def __len__(self) -> int:
        return int(self.images.shape[0])


@dataclass(frozen=True)
class CameraStatistics:
    """What a camera set has seen: per camera (tuples of N) complete frames, dropped frames (gaps in the frame
    counter), incomplete buffers (lost packets) and stream underruns; for the set, frame sets handed out, sets
    refused because their skew exceeded the bound, and frames discarded to realign after a refusal."""

    frames: tuple[int, ...]
    dropped: tuple[int, ...]
    incomplete: tuple[int, ...]
    underruns: tuple[int, ...]
    frame_sets: int = 0
    refused_for_skew: int = 0
    discarded_frames: int = 0


@runtime_checkable
class CameraSet(Protocol):
    """N synchronised cameras (GigE Vision / USB3 Vision through Aravis, or V4L2). Implemented in
    cameras_aravis.py."""

    def identities(self) -> tuple[DeviceIdentity, ...]: ...

    def start(self, fps: float | None = None, trigger: str = "free_run", timeout_s: float | None = None) -> None:
        """Mono8, the configured exposure, and either free run at ``fps`` or ``trigger`` 'software' /
        'hardware' (the camera's trigger line); then acquisition starts."""

    def software_trigger(self, timeout_s: float | None = None) -> None: ...

    def read_frame_set(self, timeout_s: float | None = None) -> FrameSet:
        """The next frame set; DeviceTimeout if none is complete in time (DeviceProtocolError if only
        incomplete frames arrived: lost packets)."""

    @property
    def statistics(self) -> CameraStatistics: ...

    def stop(self) -> None: ...

    def safe(self) -> None:
        """Stop acquisition."""


# --------------------------------------------------------------------------------------------- the operator
PROMPT_ACTIONS = ("mount_imu", "move_tool", "seat_tool", "scan_serial", "confirm")
TOOL_PLACES = ("table", "pivot", "stage")


@dataclass(frozen=True)
class Prompt:
    """What the station asks of the person (or robot cell) at the bench.

    ``action`` is machine-readable (``PROMPT_ACTIONS``): ``mount_imu`` (``parameters``: ``mounting``, its name, and
    ``platform_from_imu``, the 3 x 3 rotation of IMU axes into the table platform's), ``move_tool`` and
    ``seat_tool`` (``place``: one of ``TOOL_PLACES``), ``scan_serial`` (the answer is the scanned text) and
    ``confirm``. ``text`` says it for a person, ``picture`` draws it where that helps (monospace text art; the
    fixture orientation), ``timeout_s`` is how long the run waits for the answer, in the station's run time.
    ``parameters`` are JSON-able."""

    action: str
    text: str
    parameters: dict[str, Any] = field(default_factory=dict)
    picture: str | None = None
    timeout_s: float = 600.0

    def __post_init__(self) -> None:
        if self.action not in PROMPT_ACTIONS:
            raise ValueError(f"unknown prompt action {self.action!r}; the actions are {', '.join(PROMPT_ACTIONS)}")
        if not self.timeout_s > 0:
            raise ValueError(f"a prompt's timeout must be positive, got {self.timeout_s!r}")

    @property
    def expects_text(self) -> bool:
        """The answer is a value (a scanned serial), not a confirmation."""
        return self.action == "scan_serial"


@dataclass(frozen=True)
class Answer:
    """The operator's answer: ``value`` is ``done`` for a confirmed action or the text entered (``scan_serial``);
    ``by`` says who answered (the operator implementation, or a person's name)."""

    value: str
    by: str


@runtime_checkable
class TipReference(Protocol):
    """The accuracy trial's reference: where the tool's tip was and how the tool was turned, at given times
    (navigation frame). ``source`` says what the reference is, for the record."""

    @property
    def source(self) -> str: ...

    def tip_pose(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(tip position (n, 3) m, attitude C_nb (n, 3, 3)) at the run times ``t_s`` (n,)."""


@runtime_checkable
class Operator(Protocol):
    """The person or robot cell at the bench. ``prompt`` shows the prompt and waits for the answer: it raises
    ``OperatorTimeout`` when none comes within the prompt's timeout and ``OperatorAborted`` when the operator
    aborts (tiptrack.devices.errors); the run then ends ABORTED through the bounded teardown."""

    @property
    def name(self) -> str: ...

    def prompt(self, prompt: Prompt) -> Answer: ...

    def close(self) -> None: ...


@runtime_checkable
class Fixture(Protocol):
    """What moves the tool between the test positions: the operator (prompts with pictures) or a motorized
    fixture implementing the same calls. Each call returns once the tool is there. ``mounting`` is the IMU
    fixture's orientation as last turned (None until then: a new run does not know it)."""

    @property
    def mounting(self) -> str | None: ...

    def mount_imu(self, mounting: str, platform_from_imu: np.ndarray) -> None:
        """The tool's IMU in its fixture on the rate table's inner platform, turned to the named orientation
        (``platform_from_imu``: IMU axes to platform axes, a rotation). The table is at rest, tilt 0."""

    def move_tool(self, place: str) -> None:
        """The tool to ``place`` (``TOOL_PLACES``): ``table`` (in the IMU fixture on the rate table), ``pivot`` (the
        tip in the divot on the stage carriage, the tool upright and still), ``stage`` (in the stage's tool holder,
        with its hand-like motion)."""

    def seat_tool(self, place: str) -> None:
        """At ``pivot``: the tip seated in the divot; from the answer on the tool is held still for 2 s and then
        pivoted about its tip until the phase ends."""
