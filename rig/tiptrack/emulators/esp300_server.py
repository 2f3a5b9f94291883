"""A Newport ESP300/301 motion controller driving the two-axis rate table, on a pseudo-terminal.

ASCII, CR-terminated lines; several commands per line joined by ``;``; a command is ``[axis]CC[parameter]``
with ``?`` for queries. Answers to the queries of one line go back on one line, comma-separated, ended by CR
LF. Errors do not answer: they go into the error queue (ten deep), read one at a time, oldest first, with
``TE?`` (0 = none) or ``TB?`` (code, timestamp, message).

Implemented: ``VE?`` / ``*IDN?``, ``TE?``, ``TB?``; per axis ``PA PR VA AC AG VU AU MV+ MV- ST MO MF MO? OR DH
TP? TV? DP? DV? MD? SN SL SR`` (setters and queries where the real controller has them); ``ST`` and ``AB``
without an axis act on all axes. Units are degrees only (``SN7``; any other unit is refused with error 7).

**Read-only commands answer with or without the ``?``.** ``VE TE TB`` and, per axis, ``TP TV DP DV MD`` only
read: ``1TP`` answers as ``1TP?`` does (the manual's examples write ``3TP?``; pymeasure's ESP300 driver sends
``1TP``). A command that also sets needs the ``?`` to read: ``1MO`` turns the motor on, ``1SL`` without a value
is refused with error 38 (parameter missing), ``1SL?`` reads the limit. ``*IDN?`` keeps its ``?`` (IEEE 488.2).

Error codes are those of :mod:`tiptrack.devices.esp300` (the ESP300 manual's table). A move that would break
a limit is refused and its error queued, as the controller does.

Faults: ``ErrorReply(code, command)`` refuses the next command with mnemonic ``command`` (without one: the next
command that is not a query) and queues ``code``.
"""

from __future__ import annotations

import math
import re
from collections import deque
from dataclasses import dataclass

from tiptrack.devices.esp300 import (
    AXIS_MAX_ACCELERATION_EXCEEDED,
    AXIS_MAX_VELOCITY_EXCEEDED,
    AXIS_MISSING,
    AXIS_MOTOR_NOT_ENABLED,
    AXIS_NEGATIVE_SOFTWARE_LIMIT,
    AXIS_OUT_OF_RANGE,
    AXIS_POSITIVE_SOFTWARE_LIMIT,
    COMMAND_DOES_NOT_EXIST,
    DEGREES,
    NO_ERROR,
    PARAMETER_MISSING,
    PARAMETER_OUT_OF_RANGE,
    error_message,
)
from tiptrack.emulators.faults import ErrorReply
from tiptrack.emulators.pty_endpoint import PtyEndpoint
from tiptrack.emulators.turntable_physics import TurntablePhysics
from tiptrack.emulators.world import World

_COMMAND = re.compile(r"^\s*(\d+)?\s*(\*IDN|[A-Za-z]{2})\s*(\?|[+-]|[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)?\s*$")
_GLOBAL = {"VE", "*IDN", "TE", "TB", "ST", "AB"}
_AXIS = {"PA", "PR", "VA", "AC", "AG", "VU", "AU", "MV", "ST", "MO", "MF", "OR", "DH", "TP", "TV", "DP", "DV",
         "MD", "SN", "SL", "SR"}
_MOTION = {"PA", "PR", "MV", "OR"}
_READ_ONLY = {"VE", "TE", "TB", "TP", "TV", "DP", "DV", "MD"}  # a query with or without its "?"


@dataclass
class _AxisSettings:
    velocity: float
    acceleration: float
    deceleration: float
    max_velocity: float
    max_acceleration: float
    left_limit: float
    right_limit: float
    target: float


class _Refused(Exception):
    def __init__(self, code: int) -> None:
        self.code = code
        super().__init__(code)


class Esp300Server:
    def __init__(self, world: World, table: TurntablePhysics, version: str = "ESP300 Version 3.08 TipTrack emulator") -> None:
        self.world = world
        self.table = table
        self.version = version
        self._line = bytearray()
        self.errors: deque[tuple[int, int]] = deque(maxlen=10)  # (code, timestamp ms)
        self._pending: list[ErrorReply] = []
        self.settings = []
        for axis in table.axis:
            spec = axis.spec
            self.settings.append(_AxisSettings(
                velocity=spec.velocity_dps,
                acceleration=spec.acceleration_dps2,
                deceleration=spec.acceleration_dps2,
                max_velocity=spec.max_velocity_dps,
                max_acceleration=spec.max_acceleration_dps2,
                left_limit=spec.travel_min_deg if spec.limited else -math.inf,
                right_limit=spec.travel_max_deg if spec.limited else math.inf,
                target=spec.start_deg,
            ))
        self.commands_seen = 0

    def inject(self, fault: ErrorReply) -> None:
        self._pending.append(fault)

    # ---------------------------------------------------------------------------------------------- handler
    def on_bytes(self, data: bytes, endpoint: PtyEndpoint) -> None:
        self._line += data
        while True:
            ends = [i for i in (self._line.find(b"\r"), self._line.find(b"\n")) if i >= 0]
            if not ends:
                return
            end = min(ends)
            line = bytes(self._line[:end]).decode("ascii", "replace")
            del self._line[: end + 1]
            if line.strip():
                reply = self.execute_line(line)
                if reply is not None:
                    endpoint.send((reply + "\r\n").encode("ascii"))

    def on_tick(self, endpoint: PtyEndpoint) -> None:
        return None

    def _queue_error(self, code: int) -> None:
        self.errors.append((code, self.world.clock.now_ns() // 1_000_000))

    def execute_line(self, line: str) -> str | None:
        answers: list[str] = []
        with self.world.lock:
            for text in line.split(";"):
                if not text.strip():
                    continue
                self.commands_seen += 1
                try:
                    answer = self._execute(text)
                except _Refused as refused:
                    self._queue_error(refused.code)
                    continue
                if answer is not None:
                    answers.append(answer)
        return ",".join(answers) if answers else None

    # ---------------------------------------------------------------------------------------------- commands
    def _injected(self, mnemonic: str, query: bool) -> int | None:
        """A pending ErrorReply for this command: one naming it, or one naming none (the next non-query)."""
        for i, fault in enumerate(self._pending):
            if (fault.command is None and not query) or str(fault.command).upper() == mnemonic:
                if fault.count <= 1:
                    self._pending.pop(i)
                else:
                    self._pending[i] = ErrorReply(fault.code, fault.command, fault.count - 1)
                return fault.code
        return None

    def _execute(self, text: str) -> str | None:
        match = _COMMAND.match(text)
        if not match:
            raise _Refused(COMMAND_DOES_NOT_EXIST)
        axis_text, mnemonic, parameter = match.groups()
        mnemonic = mnemonic.upper()
        if mnemonic not in _GLOBAL | _AXIS:
            raise _Refused(COMMAND_DOES_NOT_EXIST)
        query = parameter == "?" or (parameter is None and mnemonic in _READ_ONLY)
        injected = self._injected(mnemonic, query)
        if injected is not None:
            raise _Refused(injected)
        now = self.world.clock.now_ns() * 1e-9
        if axis_text is None:
            if mnemonic in ("VE", "*IDN") and query:
                return self.version
            if mnemonic == "TE" and query:
                return str(self.errors.popleft()[0] if self.errors else NO_ERROR)
            if mnemonic == "TB" and query:
                code, stamp = self.errors.popleft() if self.errors else (NO_ERROR, 0)
                return f"{code}, {stamp}, {error_message(code)}"
            if mnemonic in ("ST", "AB"):
                for index in range(len(self.table.axis)):
                    self._stop(index, now, abort=mnemonic == "AB")
                return None
            raise _Refused(AXIS_MISSING if mnemonic in _AXIS else COMMAND_DOES_NOT_EXIST)
        number = int(axis_text)
        if not 1 <= number <= len(self.table.axis):
            raise _Refused(AXIS_OUT_OF_RANGE)
        if mnemonic not in _AXIS:
            raise _Refused(COMMAND_DOES_NOT_EXIST)
        return self._axis_command(number, mnemonic, parameter, query, now)

    def _value(self, parameter: str | None) -> float:
        if parameter is None or parameter in ("?", "+", "-"):
            raise _Refused(PARAMETER_MISSING)
        return float(parameter)

    def _stop(self, index: int, now: float, abort: bool = False) -> None:
        axis = self.table.axis[index]
        settings = self.settings[index]
        rate = axis.spec.max_acceleration_dps2 if abort else settings.deceleration
        if not axis.is_done(now) or axis.rate_mode:
            axis.plan_velocity(now, 0.0, rate)
        if abort:
            axis.motor_on = False

    def _axis_command(self, number: int, mnemonic: str, parameter: str | None, query: bool, now: float
                      ) -> str | None:
        index = number - 1
        axis = self.table.axis[index]
        s = self.settings[index]
        error_base = number * 100
        reading = axis.position_offset_deg

        if query:
            if mnemonic == "TP":
                return f"{axis.state(now).angle_deg + reading:.5f}"
            if mnemonic == "TV":
                return f"{axis.state(now).rate_dps:.5f}"
            if mnemonic == "DP":
                return f"{axis.demand_state(now).angle_deg + reading:.5f}"
            if mnemonic == "DV":
                return f"{axis.demand_state(now).rate_dps:.5f}"
            if mnemonic == "MD":
                return "1" if axis.is_done(now) else "0"
            if mnemonic == "MO":
                return "1" if axis.motor_on else "0"
            if mnemonic == "SN":
                return str(DEGREES)
            values = {"PA": s.target, "VA": s.velocity, "AC": s.acceleration, "AG": s.deceleration,
                      "VU": s.max_velocity, "AU": s.max_acceleration, "SL": s.left_limit, "SR": s.right_limit}
            if mnemonic in values:
                return f"{values[mnemonic]:.5f}"
            raise _Refused(COMMAND_DOES_NOT_EXIST)

        if mnemonic in _MOTION and not axis.motor_on:
            raise _Refused(error_base + AXIS_MOTOR_NOT_ENABLED)
        if mnemonic == "MO":
            axis.motor_on = True
            return None
        if mnemonic == "MF":
            if not axis.is_done(now):
                axis.plan_velocity(now, 0.0, axis.spec.coast_deceleration_dps2)
            axis.motor_on = False
            return None
        if mnemonic == "ST":
            self._stop(index, now)
            return None
        if mnemonic == "DH":
            axis.define_position(now, 0.0 if parameter is None else self._value(parameter))
            s.target = axis.demand_state(now).angle_deg + axis.position_offset_deg
            return None
        if mnemonic == "OR":
            axis.position_offset_deg = 0.0
            axis.plan_move(now, 0.0, s.velocity, s.acceleration, s.deceleration)
            s.target = 0.0
            return None
        if mnemonic == "MV":
            if parameter not in ("+", "-"):
                raise _Refused(PARAMETER_MISSING if parameter is None else PARAMETER_OUT_OF_RANGE)
            sign = 1.0 if parameter == "+" else -1.0
            if axis.spec.limited:
                limit = s.right_limit if sign > 0 else s.left_limit
                axis.plan_move(now, limit - reading, s.velocity, s.acceleration, s.deceleration)
                s.target = limit
            else:
                axis.plan_velocity(now, sign * s.velocity, s.acceleration)
            return None
        if mnemonic in ("PA", "PR"):
            value = self._value(parameter)
            target = value if mnemonic == "PA" else axis.demand_state(now).angle_deg + reading + value
            if target > s.right_limit:
                raise _Refused(error_base + AXIS_POSITIVE_SOFTWARE_LIMIT)
            if target < s.left_limit:
                raise _Refused(error_base + AXIS_NEGATIVE_SOFTWARE_LIMIT)
            axis.plan_move(now, target - reading, s.velocity, s.acceleration, s.deceleration)
            s.target = target
            return None
        value = self._value(parameter)
        if mnemonic == "SN":
            if value != DEGREES:
                raise _Refused(PARAMETER_OUT_OF_RANGE)
            return None
        if mnemonic in ("VA", "VU"):
            if not value > 0:
                raise _Refused(PARAMETER_OUT_OF_RANGE)
            if mnemonic == "VA":
                if value > s.max_velocity:
                    raise _Refused(error_base + AXIS_MAX_VELOCITY_EXCEEDED)
                s.velocity = value
            else:
                if value > axis.spec.max_velocity_dps:
                    raise _Refused(PARAMETER_OUT_OF_RANGE)
                s.max_velocity = value
                s.velocity = min(s.velocity, value)
            return None
        if mnemonic in ("AC", "AG", "AU"):
            if not value > 0:
                raise _Refused(PARAMETER_OUT_OF_RANGE)
            if mnemonic == "AU":
                if value > axis.spec.max_acceleration_dps2:
                    raise _Refused(PARAMETER_OUT_OF_RANGE)
                s.max_acceleration = value
                s.acceleration = min(s.acceleration, value)
                s.deceleration = min(s.deceleration, value)
                return None
            if value > s.max_acceleration:
                raise _Refused(error_base + AXIS_MAX_ACCELERATION_EXCEEDED)
            if mnemonic == "AC":
                s.acceleration = value
            else:
                s.deceleration = value
            return None
        if mnemonic in ("SL", "SR"):
            if axis.spec.limited:
                low, high = axis.spec.travel_min_deg, axis.spec.travel_max_deg
                if not low <= value <= high:  # type: ignore[operator]
                    raise _Refused(PARAMETER_OUT_OF_RANGE)
            if mnemonic == "SL":
                s.left_limit = value
            else:
                s.right_limit = value
            return None
        raise _Refused(COMMAND_DOES_NOT_EXIST)
