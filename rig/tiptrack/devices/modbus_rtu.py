"""Modbus RTU framing: CRC-16/MODBUS, and the request/response layouts of function codes 3, 6 and 16.

A frame is ``address function data crc_lo crc_hi``. The CRC is CRC-16/MODBUS: reflected polynomial 0xA001,
initial value 0xFFFF, no final xor, sent low byte first. Check values: CRC of ASCII ``123456789`` is 0x4B37;
``11 03 00 6B 00 03`` (read three registers from 0x006B of unit 17) is followed by ``76 87``.

The host side of the chamber goes through minimalmodbus (a Modbus master that is not ours); this module is
what the emulated slave needs: split the byte stream into requests, check their CRC, build the responses and
exception responses (``address, function | 0x80, code``); and, for the master's wire trace, a frame in words
(``describe_request``, ``describe_response``: function, register, values; never raising on a garbled frame).
"""

from __future__ import annotations

import struct
from collections.abc import Mapping
from dataclasses import dataclass

READ_HOLDING_REGISTERS = 3
WRITE_SINGLE_REGISTER = 6
WRITE_MULTIPLE_REGISTERS = 16

ILLEGAL_FUNCTION = 1
ILLEGAL_DATA_ADDRESS = 2
ILLEGAL_DATA_VALUE = 3
SLAVE_DEVICE_FAILURE = 4
SLAVE_DEVICE_BUSY = 6

EXCEPTION_NAMES = {
    ILLEGAL_FUNCTION: "illegal function",
    ILLEGAL_DATA_ADDRESS: "illegal data address",
    ILLEGAL_DATA_VALUE: "illegal data value",
    SLAVE_DEVICE_FAILURE: "slave device failure",
    SLAVE_DEVICE_BUSY: "slave device busy",
}

FUNCTION_NAMES = {
    READ_HOLDING_REGISTERS: "read holding registers",
    WRITE_SINGLE_REGISTER: "write single register",
    WRITE_MULTIPLE_REGISTERS: "write multiple registers",
}


def _table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = (crc >> 1) ^ 0xA001 if crc & 1 else crc >> 1
        table.append(crc)
    return tuple(table)


_CRC_TABLE = _table()


def crc16(data: bytes | bytearray) -> int:
    crc = 0xFFFF
    for byte in data:
        crc = (crc >> 8) ^ _CRC_TABLE[(crc ^ byte) & 0xFF]
    return crc


def with_crc(frame: bytes) -> bytes:
    return frame + struct.pack("<H", crc16(frame))


def crc_ok(frame: bytes | bytearray) -> bool:
    return len(frame) >= 4 and crc16(frame[:-2]) == struct.unpack_from("<H", frame, len(frame) - 2)[0]


def request_length(buffer: bytes | bytearray) -> int | None:
    """The length of the request at the start of ``buffer`` from its function code, or None while too few
    bytes are there to tell. Unknown function codes count as the shortest frame (address, function, CRC)."""
    if len(buffer) < 2:
        return None
    function = buffer[1]
    if function in (READ_HOLDING_REGISTERS, WRITE_SINGLE_REGISTER):
        return 8
    if function == WRITE_MULTIPLE_REGISTERS:
        if len(buffer) < 7:
            return None
        return 9 + buffer[6]
    return 4


@dataclass(frozen=True)
class Request:
    address: int
    function: int
    start: int = 0
    count: int = 0
    values: tuple[int, ...] = ()


class ModbusFrameError(ValueError):
    """A request frame that does not parse; ``code`` is the exception code to answer with."""

    def __init__(self, code: int, message: str) -> None:
        self.code = code
        super().__init__(message)


def parse_request(frame: bytes) -> Request:
    """A CRC-checked request frame -> Request (the CRC is not checked here)."""
    address, function = frame[0], frame[1]
    body = frame[2:-2]
    if function == READ_HOLDING_REGISTERS:
        start, count = struct.unpack(">HH", body)
        if not 1 <= count <= 125:
            raise ModbusFrameError(ILLEGAL_DATA_VALUE, f"read of {count} registers")
        return Request(address, function, start, count)
    if function == WRITE_SINGLE_REGISTER:
        start, value = struct.unpack(">HH", body)
        return Request(address, function, start, 1, (value,))
    if function == WRITE_MULTIPLE_REGISTERS:
        start, count, byte_count = struct.unpack_from(">HHB", body)
        if byte_count != 2 * count or len(body) != 5 + byte_count or not 1 <= count <= 123:
            raise ModbusFrameError(ILLEGAL_DATA_VALUE, f"write of {count} registers in {byte_count} bytes")
        return Request(address, function, start, count, struct.unpack_from(f">{count}H", body, 5))
    raise ModbusFrameError(ILLEGAL_FUNCTION, f"function code {function}")


def read_response(address: int, values: tuple[int, ...] | list[int]) -> bytes:
    data = struct.pack(f">{len(values)}H", *[v & 0xFFFF for v in values])
    return with_crc(bytes((address, READ_HOLDING_REGISTERS, len(data))) + data)


def write_response(request: Request) -> bytes:
    if request.function == WRITE_SINGLE_REGISTER:
        return with_crc(struct.pack(">BBHH", request.address, request.function, request.start, request.values[0]))
    return with_crc(struct.pack(">BBHH", request.address, request.function, request.start, request.count))


def exception_response(address: int, function: int, code: int) -> bytes:
    return with_crc(bytes((address, (function | 0x80) & 0xFF, code)))


# ------------------------------------------------------------------------------------------ frames in words
def _function(code: int) -> str:
    return f"{FUNCTION_NAMES.get(code, 'function')} ({code})"


def _register(start: int, names: Mapping[int, str]) -> str:
    name = names.get(start)
    return f"{name} ({start})" if name else f"register {start}"


def describe_request(frame: bytes, names: Mapping[int, str] | None = None) -> str:
    """A request in words: 'unit 1 read holding registers (3) PV (100) x1', 'unit 1 write single register (6)
    set point (300) = 250'. ``names``: register names of the slave."""
    names = names or {}
    if len(frame) < 4:
        return f"short frame ({len(frame)} B)"
    crc = "" if crc_ok(frame) else ", bad CRC"
    try:
        request = parse_request(frame)
    except (ModbusFrameError, struct.error, IndexError) as error:
        return f"unit {frame[0]} {_function(frame[1])}: {error}{crc}"
    head = f"unit {request.address} {_function(request.function)} {_register(request.start, names)}"
    if request.function == READ_HOLDING_REGISTERS:
        return f"{head} x{request.count}{crc}"
    return f"{head} = {' '.join(str(v) for v in request.values)}{crc}"


def describe_response(frame: bytes, request: bytes = b"", names: Mapping[int, str] | None = None) -> str:
    """A response in words, given the request it answers: the registers read, the write echoed, or the exception
    ('exception 2 illegal data address to read holding registers (3)'); 'nothing' if none came."""
    if not frame:
        return "nothing"
    if len(frame) < 4:
        return f"short frame ({len(frame)} B)"
    if not crc_ok(frame):
        return "bad CRC"
    function = frame[1]
    if function & 0x80:
        code = frame[2]
        return f"exception {code} {EXCEPTION_NAMES.get(code, 'unknown')} to {_function(function & 0x7F)}"
    try:
        if function == READ_HOLDING_REGISTERS:
            values = struct.unpack_from(f">{frame[2] // 2}H", frame, 3)
            start = struct.unpack_from(">H", request, 2)[0] if len(request) >= 4 and request[1] == function else None
            where = f" {_register(start, names or {})}" if start is not None else ""
            return f"{_function(function)}{where} -> {' '.join(str(v) for v in values)}"
        if function in (WRITE_SINGLE_REGISTER, WRITE_MULTIPLE_REGISTERS):
            start, value = struct.unpack_from(">HH", frame, 2)
            what = "=" if function == WRITE_SINGLE_REGISTER else "x"
            return f"{_function(function)} {_register(start, names or {})} {what} {value} (echo)"
    except (struct.error, IndexError):
        return f"{_function(function)}: malformed"
    return _function(function)
