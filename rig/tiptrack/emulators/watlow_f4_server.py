"""A Watlow F4 chamber controller: Modbus RTU slave on a pseudo-terminal, and the controller's set-point and
profile engine as a world component driving the chamber physics.

Holding registers (signed 16-bit, temperatures scaled by 10^decimals, in the display units):

| register | meaning |
|---|---|
| 100 | input 1 process value (read only) |
| 200 | status: 0 constant set point, 2 profile running, 3 profile paused |
| 300 | static set point |
| 602, 603 | set-point range low, high (a static set point outside is refused: exception 3) |
| 606 | input 1 decimal places (0..3) |
| 901 | temperature units: 0 degF, 1 degC |
| 1209, 1210, 1217 | write 1: resume, pause, terminate the profile |
| 25 | write: save to EEPROM (accepted, no effect) |
| 4000, 4001, 4002 | profile number, step number, edit action (1 create profile, 2 insert step, 3 delete profile, 5 run from the step) |
| 4003 | step type (1 ramp time, 2 ramp rate, 3 soak, 5 end; reading a missing step gives 6) |
| 4009..4011 | step duration hours, minutes, seconds (ramp time, soak) |
| 4043 | ramp rate, units/min x 10 |
| 4044 | step target set point |
| 4060, 4061 | end action (0 hold, 1 control off, 2 all off, 3 idle at 4061), idle set point |
| 4100, 4101, 4122 | running profile, step, and its current set point |

Other addresses answer exception 2 (illegal data address), other function codes exception 1. Function codes
3, 6 and 16. Requests with a bad CRC or for another unit address get no answer, as on a real bus.

Faults: ``ErrorReply(code, command)`` answers the next request (for register ``command``, if given) with
exception ``code``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from tiptrack.devices import modbus_rtu as rtu
from tiptrack.emulators.chamber_physics import ChamberPhysics
from tiptrack.emulators.faults import ErrorReply
from tiptrack.emulators.pty_endpoint import PtyEndpoint
from tiptrack.emulators.world import World

STATUS_CONSTANT = 0
STATUS_RUNNING = 2
STATUS_PAUSED = 3

STEP_RAMP_TIME = 1
STEP_RAMP_RATE = 2
STEP_SOAK = 3
STEP_END = 5
STEP_MISSING = 6

END_HOLD = 0
END_CONTROL_OFF = 1
END_ALL_OFF = 2
END_IDLE = 3


@dataclass
class ProfileStep:
    kind: int = STEP_SOAK
    hours: int = 0
    minutes: int = 0
    seconds: int = 0
    rate_x10: int = 0  # units/min x 10
    target_c: float = 0.0
    end_action: int = END_HOLD
    idle_c: float = 0.0

    @property
    def duration_s(self) -> float:
        return self.hours * 3600.0 + self.minutes * 60.0 + self.seconds


@dataclass
class F4Controller:
    """The controller's state and profile engine (a world component; the Modbus server reads and writes it
    under ``world.lock``). Temperatures are degC inside; the registers convert to the display units."""

    chamber: ChamberPhysics
    name: str = "f4-controller"
    static_setpoint_c: float = 23.0
    setpoint_low_c: float = -40.0
    setpoint_high_c: float = 150.0
    decimals: int = 1
    celsius: bool = True
    status: int = STATUS_CONSTANT
    profiles: dict[int, list[ProfileStep]] = field(default_factory=dict)
    selected_profile: int = 1
    selected_step: int = 1
    running_profile: int = 0
    running_step: int = 0
    current_setpoint_c: float = 23.0
    control_on: bool = True
    _step_start_s: float = 0.0
    _step_elapsed_s: float = 0.0
    _step_start_c: float = 0.0

    def __post_init__(self) -> None:
        self.static_setpoint_c = self.chamber.spec.ambient_c
        self.current_setpoint_c = self.static_setpoint_c

    # ------------------------------------------------------------------------------------------------- units
    def to_display(self, celsius: float, rate: bool = False) -> float:
        if self.celsius:
            return celsius
        return celsius * 9.0 / 5.0 + (0.0 if rate else 32.0)

    def from_display(self, value: float, rate: bool = False) -> float:
        if self.celsius:
            return value
        return (value - (0.0 if rate else 32.0)) * 5.0 / 9.0

    # ------------------------------------------------------------------------------------------------ engine
    def start_profile(self, profile: int, step: int, now_s: float) -> None:
        steps = self.profiles.get(profile)
        if not steps or not 1 <= step <= len(steps):
            raise ValueError(f"profile {profile} has no step {step}")
        self.running_profile, self.running_step = profile, step
        self.status = STATUS_RUNNING
        self._enter_step(now_s)

    def _enter_step(self, now_s: float) -> None:
        self._step_start_s = now_s
        self._step_elapsed_s = 0.0
        self._step_start_c = self.current_setpoint_c

    def terminate(self) -> None:
        self.status = STATUS_CONSTANT
        self.running_profile = self.running_step = 0
        self.current_setpoint_c = self.static_setpoint_c
        self.control_on = True

    def step(self, t_ns: int, dt_ns: int) -> None:
        dt = dt_ns * 1e-9
        now = (t_ns + dt_ns) * 1e-9
        if self.status == STATUS_RUNNING:
            self._step_elapsed_s += dt
            self._advance(now)
        elif self.status == STATUS_CONSTANT:
            self.current_setpoint_c = self.static_setpoint_c
        self.chamber.setpoint_c = self.current_setpoint_c if self.control_on else self.chamber.spec.ambient_c

    def max_step_ns(self) -> int | None:
        """No limit: a running profile's ramp moves the set point by under 0.1 degC in the longest step, and the
        chamber follows it with a time constant of minutes."""
        return None

    def _advance(self, now: float) -> None:
        for _ in range(64):  # a few zero-length steps may complete in one world step
            steps = self.profiles.get(self.running_profile, [])
            if not 1 <= self.running_step <= len(steps):
                self.terminate()
                return
            s = steps[self.running_step - 1]
            elapsed = self._step_elapsed_s
            if s.kind == STEP_END:
                if s.end_action == END_IDLE:
                    self.static_setpoint_c = s.idle_c
                elif s.end_action == END_HOLD:
                    self.static_setpoint_c = self.current_setpoint_c
                else:
                    self.control_on = False
                self.status = STATUS_CONSTANT
                self.running_profile = self.running_step = 0
                if self.control_on:
                    self.current_setpoint_c = self.static_setpoint_c
                return
            if s.kind == STEP_RAMP_RATE:
                rate_c_per_s = self.from_display(s.rate_x10 / 10.0, rate=True) / 60.0
                span = s.target_c - self._step_start_c
                duration = abs(span) / rate_c_per_s if rate_c_per_s > 0 else 0.0
            else:
                duration = s.duration_s
                span = s.target_c - self._step_start_c if s.kind == STEP_RAMP_TIME else 0.0
            if elapsed < duration:
                if s.kind != STEP_SOAK:
                    self.current_setpoint_c = self._step_start_c + span * elapsed / duration
                return
            if s.kind != STEP_SOAK:
                self.current_setpoint_c = s.target_c
            overrun = elapsed - duration
            self.running_step += 1
            self._step_start_c = self.current_setpoint_c
            self._step_elapsed_s = overrun


class WatlowF4Server:
    """The Modbus RTU slave (runs in the endpoint's thread)."""

    def __init__(self, world: World, controller: F4Controller, address: int = 1, silence_s: float = 0.05) -> None:
        self.world = world
        self.controller = controller
        self.address = address
        self.silence_s = silence_s
        self._buffer = bytearray()
        self._last_byte = 0.0
        self._pending: list[ErrorReply] = []
        self.requests = 0
        self.crc_errors = 0

    def inject(self, fault: ErrorReply) -> None:
        self._pending.append(fault)

    # ---------------------------------------------------------------------------------------------- handler
    def on_bytes(self, data: bytes, endpoint: PtyEndpoint) -> None:
        self._buffer += data
        self._last_byte = time.monotonic()
        while self._buffer:
            length = rtu.request_length(self._buffer)
            if length is None or len(self._buffer) < length:
                return
            frame = bytes(self._buffer[:length])
            if not rtu.crc_ok(frame):
                self.crc_errors += 1
                self._buffer.clear()  # resynchronise on the next request, as after a bus silence
                return
            del self._buffer[:length]
            reply = self.handle(frame)
            if reply:
                endpoint.send(reply)

    def on_tick(self, endpoint: PtyEndpoint) -> None:
        # an incomplete frame followed by silence is discarded (the 3.5-character rule, generously in wall time)
        if self._buffer and time.monotonic() - self._last_byte > self.silence_s:
            self._buffer.clear()

    def handle(self, frame: bytes) -> bytes:
        address, function = frame[0], frame[1]
        if address != self.address:
            return b""
        self.requests += 1
        try:
            request = rtu.parse_request(frame)
        except rtu.ModbusFrameError as error:
            return rtu.exception_response(address, function, error.code)
        code = self._injected(request)
        if code is not None:
            return rtu.exception_response(address, function, code)
        with self.world.lock:
            try:
                if request.function == rtu.READ_HOLDING_REGISTERS:
                    values = [self._read(request.start + i) for i in range(request.count)]
                    return rtu.read_response(address, values)
                for i, value in enumerate(request.values):
                    self._write(request.start + i, value)
                return rtu.write_response(request)
            except rtu.ModbusFrameError as error:
                return rtu.exception_response(address, function, error.code)

    def _injected(self, request: rtu.Request) -> int | None:
        for i, fault in enumerate(self._pending):
            if fault.command is None or request.start <= int(fault.command) < request.start + max(1, request.count):
                if fault.count <= 1:
                    self._pending.pop(i)
                else:
                    self._pending[i] = ErrorReply(fault.code, fault.command, fault.count - 1)
                return fault.code
        return None

    # -------------------------------------------------------------------------------------------- registers
    def _scale(self) -> float:
        return 10.0 ** self.controller.decimals

    def _temperature_word(self, celsius: float, rate: bool = False) -> int:
        value = round(self.controller.to_display(celsius, rate) * self._scale())
        return max(-32768, min(32767, value)) & 0xFFFF

    def _temperature_value(self, word: int, rate: bool = False) -> float:
        signed = word - 0x10000 if word & 0x8000 else word
        return self.controller.from_display(signed / self._scale(), rate)

    def _step(self) -> ProfileStep | None:
        c = self.controller
        steps = c.profiles.get(c.selected_profile, [])
        return steps[c.selected_step - 1] if 1 <= c.selected_step <= len(steps) else None

    def _read(self, register: int) -> int:
        c = self.controller
        if register == 100:
            return self._temperature_word(c.chamber.pv_c())
        if register == 200:
            return c.status
        if register == 300:
            return self._temperature_word(c.static_setpoint_c)
        if register == 602:
            return self._temperature_word(c.setpoint_low_c)
        if register == 603:
            return self._temperature_word(c.setpoint_high_c)
        if register == 606:
            return c.decimals
        if register == 901:
            return 1 if c.celsius else 0
        if register in (1209, 1210, 1217, 25):
            return 0
        if register == 4000:
            return c.selected_profile
        if register == 4001:
            return c.selected_step
        if register == 4002:
            return 0
        if register == 4100:
            return c.running_profile
        if register == 4101:
            return c.running_step
        if register == 4122:
            return self._temperature_word(c.current_setpoint_c)
        step = self._step()
        if register == 4003:
            return step.kind if step is not None else STEP_MISSING
        if step is None and 4004 <= register <= 4061:
            raise rtu.ModbusFrameError(rtu.ILLEGAL_DATA_VALUE, f"no step {c.selected_step}")
        if step is not None:
            fields = {4009: step.hours, 4010: step.minutes, 4011: step.seconds, 4043: step.rate_x10,
                      4060: step.end_action}
            if register in fields:
                return fields[register]
            if register == 4044:
                return self._temperature_word(step.target_c)
            if register == 4061:
                return self._temperature_word(step.idle_c)
        raise rtu.ModbusFrameError(rtu.ILLEGAL_DATA_ADDRESS, f"register {register}")

    def _write(self, register: int, word: int) -> None:
        c = self.controller
        now = self.world.clock.now_ns() * 1e-9
        if register == 300:
            value = self._temperature_value(word)
            if not c.setpoint_low_c <= value <= c.setpoint_high_c:
                raise rtu.ModbusFrameError(rtu.ILLEGAL_DATA_VALUE, f"set point {value}")
            c.static_setpoint_c = value
            return
        if register in (602, 603):
            value = self._temperature_value(word)
            if register == 602:
                c.setpoint_low_c = value
            else:
                c.setpoint_high_c = value
            return
        if register == 606:
            if word > 3:
                raise rtu.ModbusFrameError(rtu.ILLEGAL_DATA_VALUE, f"decimals {word}")
            c.decimals = word
            return
        if register == 901:
            if word not in (0, 1):
                raise rtu.ModbusFrameError(rtu.ILLEGAL_DATA_VALUE, f"units {word}")
            c.celsius = word == 1
            return
        if register == 25:
            return
        if register == 1209:
            if word and c.status == STATUS_PAUSED:
                c.status = STATUS_RUNNING
            return
        if register == 1210:
            if word and c.status == STATUS_RUNNING:
                c.status = STATUS_PAUSED
            return
        if register == 1217:
            if word:
                c.terminate()
            return
        if register == 4000:
            if not 1 <= word <= 40:
                raise rtu.ModbusFrameError(rtu.ILLEGAL_DATA_VALUE, f"profile {word}")
            c.selected_profile = word
            return
        if register == 4001:
            if not 1 <= word <= 256:
                raise rtu.ModbusFrameError(rtu.ILLEGAL_DATA_VALUE, f"step {word}")
            c.selected_step = word
            return
        if register == 4002:
            self._action(word, now)
            return
        step = self._step()
        if step is None:
            raise rtu.ModbusFrameError(rtu.ILLEGAL_DATA_VALUE, f"no step {c.selected_step} in profile {c.selected_profile}")
        if register == 4003:
            if word not in (STEP_RAMP_TIME, STEP_RAMP_RATE, STEP_SOAK, STEP_END):
                raise rtu.ModbusFrameError(rtu.ILLEGAL_DATA_VALUE, f"step type {word}")
            step.kind = word
        elif register == 4009:
            step.hours = word
        elif register == 4010:
            step.minutes = min(word, 59)
        elif register == 4011:
            step.seconds = min(word, 59)
        elif register == 4043:
            if word == 0:
                raise rtu.ModbusFrameError(rtu.ILLEGAL_DATA_VALUE, "ramp rate 0")
            step.rate_x10 = word
        elif register == 4044:
            value = self._temperature_value(word)
            if not c.setpoint_low_c <= value <= c.setpoint_high_c:
                raise rtu.ModbusFrameError(rtu.ILLEGAL_DATA_VALUE, f"target {value}")
            step.target_c = value
        elif register == 4060:
            if word not in (END_HOLD, END_CONTROL_OFF, END_ALL_OFF, END_IDLE):
                raise rtu.ModbusFrameError(rtu.ILLEGAL_DATA_VALUE, f"end action {word}")
            step.end_action = word
        elif register == 4061:
            step.idle_c = self._temperature_value(word)
        else:
            raise rtu.ModbusFrameError(rtu.ILLEGAL_DATA_ADDRESS, f"register {register}")

    def _action(self, action: int, now: float) -> None:
        c = self.controller
        if action == 0:
            return
        if action == 1:  # create: the first free profile number becomes the selected one
            number = next((n for n in range(1, 41) if n not in c.profiles), None)
            if number is None:
                raise rtu.ModbusFrameError(rtu.SLAVE_DEVICE_FAILURE, "no free profile")
            c.profiles[number] = [ProfileStep(kind=STEP_END)]
            c.selected_profile, c.selected_step = number, 1
            return
        if action == 2:  # insert a step at the selected position
            steps = c.profiles.setdefault(c.selected_profile, [ProfileStep(kind=STEP_END)])
            if c.running_profile == c.selected_profile:
                raise rtu.ModbusFrameError(rtu.SLAVE_DEVICE_BUSY, "profile is running")
            if not 1 <= c.selected_step <= len(steps):
                raise rtu.ModbusFrameError(rtu.ILLEGAL_DATA_VALUE, f"step {c.selected_step}")
            steps.insert(c.selected_step - 1, ProfileStep(kind=STEP_SOAK, target_c=c.static_setpoint_c))
            return
        if action == 3:  # delete the selected profile
            if c.running_profile == c.selected_profile:
                raise rtu.ModbusFrameError(rtu.SLAVE_DEVICE_BUSY, "profile is running")
            c.profiles.pop(c.selected_profile, None)
            return
        if action == 5:
            try:
                c.start_profile(c.selected_profile, c.selected_step, now)
            except ValueError:
                raise rtu.ModbusFrameError(rtu.ILLEGAL_DATA_VALUE, "no such profile step") from None
            return
        raise rtu.ModbusFrameError(rtu.ILLEGAL_DATA_VALUE, f"action {action}")
