"""Rate-table driver for a Newport ESP300/301 motion controller (a :class:`~tiptrack.devices.interfaces.RateTable`).

ASCII over serial: ``[axis]CC[parameter]`` commands, ``;``-joined, CR-terminated; ``?`` queries answer one
CR LF line. The driver sets every axis to degrees (``SN7``) when it opens, and checks each request against its
configured limits (travel, velocity, acceleration) before anything is sent: a request outside them raises
DeviceLimitError. After every command it reads the error queue (``TE?``, in the same line, so it costs one round
trip) and raises DeviceRejected with the controller's code if the command was refused; further queued errors
are drained into the message.

Deadlines: every exchange has ``timeout_s`` of run time. A garbled answer to a query (one that does not parse)
is asked again, up to ``retries`` times, then raises DeviceProtocolError. ``TE?`` is never asked again: reading
the queue removes the entry, so a garbled error read raises DeviceProtocolError at once. Before each exchange the
driver drops stale input (a late answer to a query that timed out).

Wire trace (tiptrack.logs.ExchangeTrace, DEBUG on ``tiptrack.wire.<name>``, ``tiptrack.wire.turntable`` by
default): one line per exchange, the text sent and the answer (``1PA10.00000;TE? -> 0``); a poll that keeps
getting the same answer (``1MD? -> 0`` while a move runs) is one line and then a count. Errors are logged at
WARNING where they are raised, a query asked again at INFO.

Error codes (ESP300 manual): 0 none, 6 command does not exist, 7 parameter out of range, 9 axis number out of
range, 37 axis number missing, 38 command parameter missing; axis errors are ``axis * 100 + NN``: 06/07
positive/negative software limit, 10 maximum velocity exceeded, 11 maximum acceleration exceeded, 13 motor not
enabled.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

from tiptrack.clock import Clock
from tiptrack.devices.deadline import Deadline
from tiptrack.devices.errors import DeviceError, DeviceLimitError, DeviceProtocolError, DeviceRejected, DeviceTimeout
from tiptrack.devices.interfaces import DeviceIdentity, SafeOnExit
from tiptrack.devices.serial_port import SerialPort, SerialSettings
from tiptrack.logs import ExchangeTrace, logged, text_line

logger = logging.getLogger(__name__)

NO_ERROR = 0
COMMAND_DOES_NOT_EXIST = 6
PARAMETER_OUT_OF_RANGE = 7
AXIS_OUT_OF_RANGE = 9
AXIS_MISSING = 37
PARAMETER_MISSING = 38
AXIS_POSITIVE_SOFTWARE_LIMIT = 6
AXIS_NEGATIVE_SOFTWARE_LIMIT = 7
AXIS_MAX_VELOCITY_EXCEEDED = 10
AXIS_MAX_ACCELERATION_EXCEEDED = 11
AXIS_MOTOR_NOT_ENABLED = 13
DEGREES = 7

_MESSAGES = {
    NO_ERROR: "NO ERROR DETECTED",
    COMMAND_DOES_NOT_EXIST: "COMMAND DOES NOT EXIST",
    PARAMETER_OUT_OF_RANGE: "PARAMETER OUT OF RANGE",
    AXIS_OUT_OF_RANGE: "AXIS NUMBER OUT OF RANGE",
    AXIS_MISSING: "AXIS NUMBER MISSING",
    PARAMETER_MISSING: "COMMAND PARAMETER MISSING",
}
_AXIS_MESSAGES = {
    AXIS_POSITIVE_SOFTWARE_LIMIT: "POSITIVE SOFTWARE LIMIT DETECTED",
    AXIS_NEGATIVE_SOFTWARE_LIMIT: "NEGATIVE SOFTWARE LIMIT DETECTED",
    AXIS_MAX_VELOCITY_EXCEEDED: "MAXIMUM VELOCITY EXCEEDED",
    AXIS_MAX_ACCELERATION_EXCEEDED: "MAXIMUM ACCELERATION EXCEEDED",
    AXIS_MOTOR_NOT_ENABLED: "MOTOR NOT ENABLED",
}


def error_message(code: int) -> str:
    if code >= 100:
        return f"AXIS {code // 100} {_AXIS_MESSAGES.get(code % 100, 'AXIS ERROR')}"
    return _MESSAGES.get(code, "UNKNOWN ERROR")


@dataclass(frozen=True)
class AxisLimits:
    """Host-side limits of one axis. min_deg/max_deg None = continuous rotation."""

    min_deg: float | None = None
    max_deg: float | None = None
    max_velocity_dps: float = 300.0
    max_acceleration_dps2: float = 500.0

    def __post_init__(self) -> None:
        if (self.min_deg is None) != (self.max_deg is None):
            raise ValueError("axis limits: give both min_deg and max_deg, or neither")
        if self.min_deg is not None and not self.min_deg < self.max_deg:  # type: ignore[operator]
            raise ValueError(f"axis limits: min_deg {self.min_deg} must be below max_deg {self.max_deg}")
        if not self.max_velocity_dps > 0 or not self.max_acceleration_dps2 > 0:
            raise ValueError("axis limits: max_velocity_dps and max_acceleration_dps2 must be positive")

    @property
    def limited(self) -> bool:
        return self.min_deg is not None


@dataclass(frozen=True)
class Esp300Config:
    port: str
    baudrate: int = 19200
    axes: dict[int, AxisLimits] = field(
        default_factory=lambda: {1: AxisLimits(), 2: AxisLimits(min_deg=-90.0, max_deg=90.0)}
    )
    timeout_s: float = 1.0
    retries: int = 1
    poll_s: float = 0.05  # run time between 'motion done' polls
    stop_timeout_s: float = 30.0  # safe(): run time allowed for the axes to come to rest
    name: str = "turntable"

    def __post_init__(self) -> None:
        if not self.axes or any(a < 1 for a in self.axes):
            raise ValueError(f"ESP300: axes must be numbered from 1, got {sorted(self.axes)}")
        for name in ("timeout_s", "poll_s", "stop_timeout_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"ESP300: {name} must be positive, got {getattr(self, name)!r}")


class Esp300Table(SafeOnExit):
    def __init__(self, config: Esp300Config, clock: Clock) -> None:
        self.config = config
        self.clock = clock
        self.device = f"{config.name} {config.port}"
        self.wire = ExchangeTrace(config.name)
        self._port = SerialPort(SerialSettings(config.port, config.baudrate), self.device, trace=False)
        self._version = ""
        self.requeries = 0

    @property
    def axes(self) -> tuple[int, ...]:
        return tuple(sorted(self.config.axes))

    # ------------------------------------------------------------------------------------------ life cycle
    def open(self) -> DeviceIdentity:
        """Identify the controller, drain its error queue, set every axis to degrees."""
        self._port.discard_input()
        identity = self.identity()
        self.errors()
        for axis in self.axes:
            self.command(f"{axis}SN{DEGREES}")
            units = self.query(f"{axis}SN?")
            if units.strip() != str(DEGREES):
                raise logged(logger, DeviceProtocolError(self.device, f"axis {axis} reports units {units!r}, "
                                                         "expected degrees"))
        return identity

    def close(self) -> None:
        self.wire.flush()
        self._port.close()

    # --------------------------------------------------------------------------------------------- exchange
    def _send(self, line: str, deadline: Deadline) -> None:
        self._port.write((line + "\r").encode("ascii"), deadline)

    def _exchange(self, line: str, poll: bool = False) -> str:
        """One line sent, its answer read; traced (``poll``: a request that only reads, see the module doc)."""
        deadline = Deadline(self.clock, self.config.timeout_s)
        dropped = self._port.discard_input()
        if dropped:
            self.wire.event("discarded %d stale bytes", dropped)
        try:
            self._send(line, deadline)
            raw = self._port.read_until(b"\n", deadline)
        except DeviceError as error:  # logged at WARNING where raised (the serial port)
            self.wire.exchange(line, f"({type(error).__name__})")
            raise
        self.wire.exchange(line, text_line(raw), poll)
        return raw.decode("ascii", "replace").strip()

    def query(self, line: str) -> str:
        """One query line, its answer (text, stripped)."""
        return self._exchange(line, poll=True)

    def query_number(self, line: str) -> float:
        for attempt in range(self.config.retries + 1):
            answer = self._exchange(line, poll=True)
            try:
                return float(answer)
            except ValueError:
                if attempt == self.config.retries:
                    raise logged(logger, DeviceProtocolError(
                        self.device, f"answer {answer!r} to {line!r} is not a number")) from None
                self.requeries += 1
                logger.info("%s: answer %r to %r is not a number; asking again", self.device, answer, line)
        raise AssertionError("unreachable")  # pragma: no cover

    def _read_error(self, answer: str, line: str) -> int:
        try:
            return int(answer)
        except ValueError:
            raise logged(logger, DeviceProtocolError(
                self.device, f"error queue answer {answer!r} after {line!r}")) from None

    def command(self, line: str) -> None:
        """Send a command line and check the error queue in the same exchange."""
        answer = self._exchange(f"{line};TE?")
        code = self._read_error(answer, line)
        if code == NO_ERROR:
            return
        more = self.errors()
        detail = f"; also queued: {', '.join(f'{c} {error_message(c)}' for c in more)}" if more else ""
        raise logged(logger, DeviceRejected(self.device, f"{line!r} refused: {error_message(code)}{detail}",
                                            code=code))

    def errors(self) -> list[int]:
        """Drain the error queue (at most its ten entries)."""
        found = []
        for _ in range(10):
            code = self._read_error(self._exchange("TE?"), "TE?")
            if code == NO_ERROR:
                break
            found.append(code)
        return found

    def identity(self) -> DeviceIdentity:
        self._version = self._version or self.query("VE?")
        words = self._version.split()
        model = words[0] if words else "ESP"
        firmware = words[2] if len(words) > 2 and words[1].lower() == "version" else self._version
        return DeviceIdentity("turntable", model, firmware, port=self.config.port)

    # ------------------------------------------------------------------------------------------------ checks
    def _limits(self, axis: int) -> AxisLimits:
        if axis not in self.config.axes:
            raise logged(logger, DeviceLimitError(self.device, f"no axis {axis}; configured axes {self.axes}"))
        return self.config.axes[axis]

    def _check_velocity(self, axis: int, velocity_dps: float) -> None:
        limits = self._limits(axis)
        if not 0 < velocity_dps <= limits.max_velocity_dps or not math.isfinite(velocity_dps):
            raise logged(logger, DeviceLimitError(
                self.device, f"axis {axis}: velocity {velocity_dps:g} deg/s outside (0, {limits.max_velocity_dps:g}]"
            ))

    def _check_position(self, axis: int, angle_deg: float) -> None:
        limits = self._limits(axis)
        if not math.isfinite(angle_deg):
            raise logged(logger, DeviceLimitError(self.device, f"axis {axis}: target {angle_deg!r} is not a number"))
        if limits.limited and not limits.min_deg <= angle_deg <= limits.max_deg:  # type: ignore[operator]
            raise logged(logger, DeviceLimitError(
                self.device, f"axis {axis}: target {angle_deg:g} deg outside [{limits.min_deg:g}, {limits.max_deg:g}]"
            ))

    # ------------------------------------------------------------------------------------------------ motion
    def motor_on(self, axis: int) -> None:
        self._limits(axis)
        self.command(f"{axis}MO")

    def motor_off(self, axis: int) -> None:
        self._limits(axis)
        self.command(f"{axis}MF")

    def set_acceleration(self, axis: int, acceleration_dps2: float, deceleration_dps2: float | None = None) -> None:
        limits = self._limits(axis)
        for value in (acceleration_dps2, deceleration_dps2 if deceleration_dps2 is not None else acceleration_dps2):
            if not 0 < value <= limits.max_acceleration_dps2:
                raise logged(logger, DeviceLimitError(
                    self.device, f"axis {axis}: acceleration {value:g} deg/s^2 outside (0, {limits.max_acceleration_dps2:g}]"
                ))
        decel = deceleration_dps2 if deceleration_dps2 is not None else acceleration_dps2
        self.command(f"{axis}AC{acceleration_dps2:.5f};{axis}AG{decel:.5f}")

    def move_to(self, axis: int, angle_deg: float, velocity_dps: float | None = None) -> None:
        self._check_position(axis, angle_deg)
        prefix = ""
        if velocity_dps is not None:
            self._check_velocity(axis, velocity_dps)
            prefix = f"{axis}VA{velocity_dps:.5f};"
        self.command(f"{prefix}{axis}PA{angle_deg:.5f}")

    def move_by(self, axis: int, delta_deg: float, velocity_dps: float | None = None) -> None:
        if self._limits(axis).limited:
            self._check_position(axis, self.position_deg(axis) + delta_deg)
        prefix = ""
        if velocity_dps is not None:
            self._check_velocity(axis, velocity_dps)
            prefix = f"{axis}VA{velocity_dps:.5f};"
        self.command(f"{prefix}{axis}PR{delta_deg:.5f}")

    def spin(self, axis: int, rate_dps: float) -> None:
        """Rate mode at ``rate_dps`` (negative = reverse). Only on continuous axes: on one with travel limits the
        controller would run into them, so the request is refused here."""
        limits = self._limits(axis)
        if rate_dps == 0:
            self.stop(axis)
            return
        if limits.limited:
            raise logged(logger, DeviceLimitError(self.device, f"axis {axis} has travel limits; rate mode is for "
                                                  "continuous axes"))
        self._check_velocity(axis, abs(rate_dps))
        self.command(f"{axis}VA{abs(rate_dps):.5f};{axis}MV{'+' if rate_dps > 0 else '-'}")

    def stop(self, axis: int) -> None:
        self._limits(axis)
        self.command(f"{axis}ST")

    def home(self, axis: int) -> None:
        self._limits(axis)
        self.command(f"{axis}OR")

    def position_deg(self, axis: int) -> float:
        self._limits(axis)
        return self.query_number(f"{axis}TP?")

    def velocity_dps(self, axis: int) -> float:
        self._limits(axis)
        return self.query_number(f"{axis}TV?")

    def is_done(self, axis: int) -> bool:
        self._limits(axis)
        return self.query_number(f"{axis}MD?") == 1.0

    def wait_done(self, axis: int, timeout_s: float) -> None:
        # a Deadline, as every driver's wait: a starved host polling an emulated table at full speed must not
        # see the run-time budget pass between two polls (the world ran 60 s ahead under a load of 3 on 2 cores)
        deadline = Deadline(self.clock, timeout_s)
        while not self.is_done(axis):
            if deadline.expired:
                raise logged(logger, DeviceTimeout(self.device, f"axis {axis} still moving after {timeout_s:g} s"))
            self.clock.sleep(self.config.poll_s)

    # -------------------------------------------------------------------------------------------------- safe
    def safe(self) -> None:
        """Stop every axis, wait (bounded) until its motion is done, then switch every motor off."""
        failures: list[DeviceError] = []
        try:
            self.command("ST")
        except DeviceError as error:
            failures.append(error)
        for axis in self.axes:
            try:  # 'motion done': the profile has ended and the platform is inside its in-position window
                self.wait_done(axis, self.config.stop_timeout_s)
            except DeviceError as error:
                failures.append(error)
        for axis in self.axes:
            try:
                self.motor_off(axis)
            except DeviceError as error:
                failures.append(error)
        if failures:
            raise failures[0]
