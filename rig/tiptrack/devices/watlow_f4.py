"""Thermal-chamber driver for a Watlow F4 controller over Modbus RTU (a :class:`~tiptrack.devices.interfaces.Chamber`).

The Modbus master is minimalmodbus (third party, on pyserial); this module only knows the F4's registers: PV
100, status 200, static set point 300, decimals 606, units 901 (1 = degC), profile engine 4000-4061 (profile,
step, edit action, step type, ramp rate x10 at 4043, target at 4044, end action 4060), and resume/pause/
terminate at 1209/1210/1217. Temperatures are signed registers scaled by 10^decimals; the driver reads the
decimals when it opens and sets the units to degC.

Every transaction has ``timeout_s`` of run time: minimalmodbus reads through a ClockedSerial, whose reads wait
on a Deadline of the station's clock. No answer raises DeviceTimeout; an answer with a bad CRC or layout is
retried (``retries``; never for the edit-action register, whose writes are not idempotent), then raises
DeviceProtocolError; a Modbus exception raises DeviceRejected with the exception code; a lost port raises
DeviceDisconnected. Set points and ramp rates outside the configured chamber limits are refused on the host
(DeviceLimitError) before anything is sent.

Wire trace (DEBUG on ``tiptrack.wire.<name>``, ``tiptrack.wire.chamber`` by default): every request and response
as hex with its function and register in words (``tx 01 03 00 64 00 01 c5 d5: unit 1 read holding registers (3)
PV (100) x1``, ``rx 01 03 02 00 eb f8 0b: read holding registers (3) PV (100) -> 235``). Errors are logged at
WARNING where they are raised, a retried request at INFO.

``wait_stable`` watches the PV on the run clock: it raises DeviceFault when the PV overshoots the target by
more than ``overshoot_limit_c`` or makes less than ``min_progress_c`` of progress toward it over
``stuck_window_s`` while still outside the tolerance.
"""

from __future__ import annotations

import logging
import math
import re
import termios
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TypeVar

import minimalmodbus
import serial

from tiptrack.clock import Clock
from tiptrack.devices.errors import (
    DeviceDisconnected,
    DeviceError,
    DeviceFault,
    DeviceLimitError,
    DeviceProtocolError,
    DeviceRejected,
    DeviceTimeout,
)
from tiptrack.devices import modbus_rtu as rtu
from tiptrack.devices.interfaces import DeviceIdentity, SafeOnExit
from tiptrack.devices.serial_port import ClockedSerial
from tiptrack.logs import format_bytes, logged, wire_logger

logger = logging.getLogger(__name__)

REGISTER_PV = 100
REGISTER_STATUS = 200
REGISTER_SETPOINT = 300
REGISTER_DECIMALS = 606
REGISTER_UNITS = 901
REGISTER_RESUME = 1209
REGISTER_PAUSE = 1210
REGISTER_TERMINATE = 1217
REGISTER_PROFILE = 4000
REGISTER_STEP = 4001
REGISTER_ACTION = 4002
REGISTER_STEP_TYPE = 4003
REGISTER_RAMP_RATE = 4043
REGISTER_TARGET = 4044
REGISTER_END_ACTION = 4060
REGISTER_CURRENT_SETPOINT = 4122

ACTION_INSERT_STEP = 2
ACTION_DELETE_PROFILE = 3
ACTION_RUN = 5
STEP_RAMP_RATE = 2
STEP_END = 5
END_HOLD = 0
UNITS_CELSIUS = 1

STATUS_NAMES = {0: "constant", 1: "constant", 2: "profile running", 3: "profile paused"}

REGISTER_NAMES = {
    REGISTER_PV: "PV",
    REGISTER_STATUS: "status",
    REGISTER_SETPOINT: "set point",
    REGISTER_DECIMALS: "decimals",
    REGISTER_UNITS: "units",
    REGISTER_RESUME: "resume",
    REGISTER_PAUSE: "pause",
    REGISTER_TERMINATE: "terminate",
    REGISTER_PROFILE: "profile",
    REGISTER_STEP: "step",
    REGISTER_ACTION: "edit action",
    REGISTER_STEP_TYPE: "step type",
    REGISTER_RAMP_RATE: "ramp rate",
    REGISTER_TARGET: "step target",
    REGISTER_END_ACTION: "end action",
    REGISTER_CURRENT_SETPOINT: "current set point",
}

_EXCEPTION_CODES = {
    "illegal function": 1,
    "illegal data address": 2,
    "illegal data value": 3,
    "device failure": 4,
    "device busy": 6,
    "negative acknowledge": 7,
}

T = TypeVar("T")


@dataclass(frozen=True)
class ChamberLimits:
    min_c: float = -40.0
    max_c: float = 130.0
    max_ramp_c_per_min: float = 5.0

    def __post_init__(self) -> None:
        if not self.min_c < self.max_c:
            raise ValueError(f"chamber limits: min_c {self.min_c} must be below max_c {self.max_c}")
        if not self.max_ramp_c_per_min > 0:
            raise ValueError("chamber limits: max_ramp_c_per_min must be positive")


@dataclass(frozen=True)
class WatlowF4Config:
    port: str
    address: int = 1
    baudrate: int = 19200
    limits: ChamberLimits = field(default_factory=ChamberLimits)
    safe_ambient_c: float = 23.0
    profile: int = 1  # the profile the driver owns for its ramps
    timeout_s: float = 1.0
    retries: int = 2
    poll_s: float = 5.0  # run time between PV readings in wait_stable
    stuck_window_s: float = 300.0
    min_progress_c: float = 0.3
    overshoot_limit_c: float = 3.0
    name: str = "chamber"

    def __post_init__(self) -> None:
        if not 1 <= self.address <= 247:
            raise ValueError(f"Watlow F4: Modbus address must lie in 1..247, got {self.address}")
        if not 1 <= self.profile <= 40:
            raise ValueError(f"Watlow F4: profile must lie in 1..40, got {self.profile}")
        if not self.limits.min_c <= self.safe_ambient_c <= self.limits.max_c:
            raise ValueError(f"Watlow F4: safe_ambient_c {self.safe_ambient_c} outside the chamber limits")
        for name in ("timeout_s", "poll_s", "stuck_window_s", "min_progress_c", "overshoot_limit_c"):
            if not getattr(self, name) > 0:
                raise ValueError(f"Watlow F4: {name} must be positive, got {getattr(self, name)!r}")


class ModbusTrace:
    """The wire trace of a Modbus RTU master (ClockedSerial's ``trace``): each frame as hex, then in words (the
    response read against the request before it). Formats nothing unless its logger is enabled for DEBUG."""

    def __init__(self, device: str, names: dict[int, str] | None = None) -> None:
        self.logger = wire_logger(device)
        self.names = names or {}
        self._request = b""

    def __call__(self, direction: str, data: bytes) -> None:
        if not self.logger.isEnabledFor(logging.DEBUG):
            return
        if direction == "tx":
            self._request = data
            words = rtu.describe_request(data, self.names)
        else:
            words = rtu.describe_response(data, self._request, self.names)
        self.logger.debug("%s %s: %s", direction, format_bytes(data, group=1), words)


def _exception_code(error: minimalmodbus.SlaveReportedException) -> int | None:
    text = str(error).lower()
    number = re.search(r"error code (\d+)", text)
    if number:
        return int(number.group(1))
    for phrase, code in _EXCEPTION_CODES.items():
        if phrase in text:
            return code
    return None


class WatlowF4Chamber(SafeOnExit):
    def __init__(self, config: WatlowF4Config, clock: Clock) -> None:
        self.config = config
        self.clock = clock
        self.device = f"{config.name} {config.port}"
        self.wire = ModbusTrace(config.name, REGISTER_NAMES)
        try:
            port = ClockedSerial(config.port, clock, config.timeout_s, trace=self.wire, baudrate=config.baudrate,
                                 bytesize=8, parity=serial.PARITY_NONE, stopbits=1)
            self._instrument = minimalmodbus.Instrument(port, config.address)
        except (serial.SerialException, OSError) as error:
            raise logged(logger, DeviceDisconnected(self.device, f"cannot open {config.port}: {error}")) from None
        self.wire.logger.debug("open %s at %d baud, unit %d", config.port, config.baudrate, config.address)
        self._instrument.clear_buffers_before_each_transaction = True
        self._decimals = 1
        self.retried = 0

    # ------------------------------------------------------------------------------------------ life cycle
    def open(self) -> DeviceIdentity:
        """Read the decimals, set the units to degC, and return the identity."""
        decimals = self._call(lambda: self._instrument.read_register(REGISTER_DECIMALS))
        if not 0 <= decimals <= 3:
            raise logged(logger, DeviceProtocolError(self.device, f"decimals register holds {decimals}"))
        self._decimals = int(decimals)
        if self._call(lambda: self._instrument.read_register(REGISTER_UNITS)) != UNITS_CELSIUS:
            self._write(REGISTER_UNITS, UNITS_CELSIUS, decimals=0)
        return self.identity()

    def close(self) -> None:
        try:
            self._instrument.serial.close()
        except (serial.SerialException, OSError):
            pass
        self.wire.logger.debug("closed %s", self.config.port)

    def identity(self) -> DeviceIdentity:
        return DeviceIdentity("chamber", "Watlow F4", "modbus", port=self.config.port)

    # ---------------------------------------------------------------------------------------------- modbus
    def _call(self, action: Callable[[], T], idempotent: bool = True) -> T:
        """One Modbus transaction with typed errors. A garbled answer is retried only for an idempotent request
        (a read, or a write of a value): an edit action repeated would, for example, insert a second step."""
        retries = self.config.retries if idempotent else 0
        for attempt in range(retries + 1):
            try:
                return action()
            except minimalmodbus.NoResponseError as error:
                raise logged(logger, DeviceTimeout(self.device, f"no answer within {self.config.timeout_s:g} s "
                                                   f"({error})")) from None
            except minimalmodbus.InvalidResponseError as error:
                if attempt == retries:
                    raise logged(logger, DeviceProtocolError(self.device, f"invalid answer: {error}")) from None
                self.retried += 1
                logger.info("%s: invalid answer (%s); asking again (%d of %d)", self.device, str(error), attempt + 1,
                            retries)
            except minimalmodbus.SlaveReportedException as error:
                raise logged(logger, DeviceRejected(self.device, f"Modbus exception: {error}",
                                                    code=_exception_code(error))) from None
            except serial.SerialTimeoutException as error:
                raise logged(logger, DeviceTimeout(self.device, f"request not sent within {self.config.timeout_s:g} s "
                                                   f"({error})")) from None
            except (serial.SerialException, OSError, termios.error) as error:
                raise logged(logger, DeviceDisconnected(self.device, str(error))) from None
        raise AssertionError("unreachable")  # pragma: no cover

    def _read_temperature(self, register: int) -> float:
        return float(self._call(lambda: self._instrument.read_register(register, self._decimals, signed=True)))

    def _write(self, register: int, value: float, decimals: int | None = None, signed: bool = False) -> None:
        places = self._decimals if decimals is None else decimals
        self._call(lambda: self._instrument.write_register(register, value, places, functioncode=6, signed=signed),
                   idempotent=register != REGISTER_ACTION)

    # -------------------------------------------------------------------------------------------- readings
    def temperature_c(self) -> float:
        return self._read_temperature(REGISTER_PV)

    def status(self) -> int:
        return int(self._call(lambda: self._instrument.read_register(REGISTER_STATUS)))

    def status_name(self) -> str:
        return STATUS_NAMES.get(self.status(), "unknown")

    def units_celsius(self) -> bool:
        return self._call(lambda: self._instrument.read_register(REGISTER_UNITS)) == UNITS_CELSIUS

    def setpoint_c(self) -> float:
        if self.status() in (2, 3):
            return self._read_temperature(REGISTER_CURRENT_SETPOINT)
        return self._read_temperature(REGISTER_SETPOINT)

    # ------------------------------------------------------------------------------------------- commands
    def _check_temperature(self, value_c: float, what: str) -> None:
        low, high = self.config.limits.min_c, self.config.limits.max_c
        if not math.isfinite(value_c) or not low <= value_c <= high:
            raise logged(logger, DeviceLimitError(self.device, f"{what} {value_c:g} degC outside the chamber limits "
                                                  f"[{low:g}, {high:g}]"))

    def set_setpoint_c(self, value_c: float) -> None:
        self._check_temperature(value_c, "set point")
        self._write(REGISTER_SETPOINT, value_c, signed=True)

    def ramp_to(self, target_c: float, rate_c_per_min: float) -> None:
        """Write a two-step profile (ramp at the rate to the target, end holding it) and run it."""
        self._check_temperature(target_c, "ramp target")
        limit = self.config.limits.max_ramp_c_per_min
        if not 0 < rate_c_per_min <= limit:
            raise logged(logger, DeviceLimitError(self.device, f"ramp rate {rate_c_per_min:g} degC/min outside "
                                                  f"(0, {limit:g}]"))
        if self.status() in (2, 3):
            self.terminate_profile()
        profile = self.config.profile
        self._write(REGISTER_PROFILE, profile, decimals=0)
        self._write(REGISTER_STEP, 1, decimals=0)
        self._write(REGISTER_ACTION, ACTION_DELETE_PROFILE, decimals=0)
        self._write(REGISTER_PROFILE, profile, decimals=0)  # a new profile holds one end step:
        self._write(REGISTER_STEP, 1, decimals=0)  # insert the ramp before it
        self._write(REGISTER_ACTION, ACTION_INSERT_STEP, decimals=0)
        self._write(REGISTER_STEP_TYPE, STEP_RAMP_RATE, decimals=0)
        self._write(REGISTER_RAMP_RATE, round(rate_c_per_min * 10), decimals=0)
        self._write(REGISTER_TARGET, target_c, signed=True)
        self._write(REGISTER_STEP, 2, decimals=0)
        self._write(REGISTER_STEP_TYPE, STEP_END, decimals=0)
        self._write(REGISTER_END_ACTION, END_HOLD, decimals=0)
        self._write(REGISTER_STEP, 1, decimals=0)
        self._write(REGISTER_ACTION, ACTION_RUN, decimals=0)

    def pause_profile(self) -> None:
        self._write(REGISTER_PAUSE, 1, decimals=0)

    def resume_profile(self) -> None:
        self._write(REGISTER_RESUME, 1, decimals=0)

    def terminate_profile(self) -> None:
        self._write(REGISTER_TERMINATE, 1, decimals=0)

    # ----------------------------------------------------------------------------------------------- waits
    def wait_stable(self, target_c: float, tolerance_c: float, hold_s: float, timeout_s: float) -> float:
        start = self.clock.now_ns()
        end = start + int(timeout_s * 1e9)
        inside_since: int | None = None
        first = self.temperature_c()
        approaching_up = target_c >= first
        window_start, window_distance = start, abs(target_c - first)
        while True:
            pv = self.temperature_c()
            now = self.clock.now_ns()
            beyond = (pv - target_c) if approaching_up else (target_c - pv)
            if beyond > self.config.overshoot_limit_c:
                raise logged(logger, DeviceFault(self.device, f"PV {pv:.2f} degC overshoots the target {target_c:g} "
                                                 f"by {beyond:.2f} degC"))
            distance = abs(target_c - pv)
            if distance <= tolerance_c:
                inside_since = now if inside_since is None else inside_since
                if now - inside_since >= int(hold_s * 1e9):
                    return pv
                window_start, window_distance = now, distance
            else:
                inside_since = None
                if now - window_start >= int(self.config.stuck_window_s * 1e9):
                    if window_distance - distance < self.config.min_progress_c:
                        raise logged(logger, DeviceFault(
                            self.device,
                            f"PV stuck at {pv:.2f} degC: {window_distance - distance:.2f} degC of progress toward "
                            f"{target_c:g} in {self.config.stuck_window_s:g} s",
                        ))
                    window_start, window_distance = now, distance
            if now >= end:
                raise logged(logger, DeviceTimeout(self.device, f"PV {pv:.2f} degC not stable at {target_c:g} after "
                                                   f"{timeout_s:g} s"))
            self.clock.sleep(self.config.poll_s)

    # ------------------------------------------------------------------------------------------------ safe
    def safe(self) -> None:
        """Terminate any profile, then set the static set point to the safe ambient value."""
        failures: list[DeviceError] = []
        for step in (self.terminate_profile, lambda: self.set_setpoint_c(self.config.safe_ambient_c)):
            try:
                step()
            except DeviceError as error:
                failures.append(error)
        if failures:
            raise failures[0]
