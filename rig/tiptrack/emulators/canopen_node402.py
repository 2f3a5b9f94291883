"""A CANopen (CiA 301) servo drive with the CiA 402 device profile, one per stage axis, on the emulated CAN bus.

Written from the specifications, independent of any CANopen library (the host side uses the ``canopen``
package, so the two meet only on the wire).

CiA 301 services
    * NMT slave (COB-ID 0x000 ``[cs, node]``; cs 0x01 start, 0x02 stop, 0x80 pre-operational, 0x81 reset
      node, 0x82 reset communication), boot-up ``0x700+n [00]``, heartbeat producer (0x1017, ms) and node
      guarding (RTR on 0x700+n).
    * SDO server on 0x600+n (requests) / 0x580+n (responses): expedited and segmented upload and download,
      with the toggle bit checked, client aborts honoured, block transfer refused (0x05040001). SDO is served
      in PRE-OPERATIONAL and OPERATIONAL, not in STOPPED.
    * EMCY producer on 0x80+n: ``[error code (u16 LE), error register (0x1001), 5 bytes manufacturer]`` on
      every fault, and error code 0x0000 when the fault is reset. Errors are kept in 0x1003.

Abort codes used: 0x05030000 toggle bit not alternated, 0x05040001 command specifier not valid, 0x06010001
read of a write-only object, 0x06010002 write to a read-only object, 0x06020000 object does not exist,
0x06070010 data length does not match, 0x06090011 sub-index does not exist, 0x06090030 value range exceeded,
0x06090031 value too high, 0x06090032 value too low, 0x08000022 not possible in the present device state.

CiA 402 state machine (controlword 0x6040, statusword 0x6041). Statusword values under their masks:
not ready 0x00/0x4F, switch on disabled 0x40/0x4F, ready to switch on 0x21/0x6F, switched on 0x23/0x6F,
operation enabled 0x27/0x6F, quick stop active 0x07/0x6F, fault reaction active 0x0F/0x4F, fault 0x08/0x4F;
bit 4 voltage enabled, bit 9 remote, bit 10 target reached, bit 11 internal limit active, bit 12 set-point
acknowledge, bit 13 following error. Controlword commands: shutdown ``0xxx x110``, switch on ``0xxx 0111``,
enable operation ``0xxx 1111`` (also straight from ready to switch on), disable voltage ``0xxx xx0x``, quick
stop ``0xxx x01x``, disable operation ``0xxx 0111`` from operation enabled, fault reset on the rising edge of
bit 7. Quick stop ramps at 0x6085; with option code 0x605A 1..4 the drive then switches on-disabled, with 5..8
it stays in quick stop active (from where enable operation resumes).

Profile position mode (0x6060 = 1, the only mode in 0x6502): a rising edge of controlword bit 4 (new
set-point) takes 0x607A (bit 6: relative), 0x6081, 0x6083, 0x6084 and sets statusword bit 12; bit 12 clears
when bit 4 is cleared. With bit 5 (change set immediately) the move is retargeted at once, otherwise one
set-point is buffered until the running move ends. Bit 8 halts (ramp at 0x6084) and releasing it resumes.
Target reached (bit 10) is set once the profile is complete and the actual position has stayed within the
position window 0x6067 for 0x6068 ms. A following error beyond 0x6065 for longer than 0x6066 ms sets bit 13
and faults the drive with error code 0x8611. Absolute targets outside the software position limits 0x607D are
refused when 0x607A is written (0x06090031 / 0x06090032); a relative set-point that would leave them is
clipped to the limit and sets bit 11.

Positions are in counts of ``counts_per_m`` (velocities counts/s, accelerations counts/s^2).
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum

from tiptrack.emulators.slcan_adapter import CanFrame, VirtualCanBus
from tiptrack.emulators.stage_physics import StageAxis

# --- CiA 301 data types (codes as in EDS files) ---


@dataclass(frozen=True)
class DataType:
    code: int
    name: str
    fmt: str | None  # struct format, None for strings

    @property
    def size(self) -> int | None:
        return struct.calcsize(self.fmt) if self.fmt else None


INTEGER8 = DataType(0x02, "INTEGER8", "<b")
INTEGER16 = DataType(0x03, "INTEGER16", "<h")
INTEGER32 = DataType(0x04, "INTEGER32", "<i")
UNSIGNED8 = DataType(0x05, "UNSIGNED8", "<B")
UNSIGNED16 = DataType(0x06, "UNSIGNED16", "<H")
UNSIGNED32 = DataType(0x07, "UNSIGNED32", "<I")
VISIBLE_STRING = DataType(0x09, "VISIBLE_STRING", None)

# --- abort codes ---
ABORT_TOGGLE = 0x05030000
ABORT_COMMAND = 0x05040001
ABORT_WRITE_ONLY = 0x06010001
ABORT_READ_ONLY = 0x06010002
ABORT_NO_OBJECT = 0x06020000
ABORT_LENGTH = 0x06070010
ABORT_NO_SUBINDEX = 0x06090011
ABORT_RANGE = 0x06090030
ABORT_TOO_HIGH = 0x06090031
ABORT_TOO_LOW = 0x06090032
ABORT_DEVICE_STATE = 0x08000022

# --- NMT ---
NMT_INITIALISING = 0x00
NMT_STOPPED = 0x04
NMT_OPERATIONAL = 0x05
NMT_PRE_OPERATIONAL = 0x7F

# --- error codes (CiA 301 / 402 EMCY) ---
ERROR_FOLLOWING = 0x8611


class SdoAbort(Exception):
    def __init__(self, code: int) -> None:
        super().__init__(f"SDO abort 0x{code:08X}")
        self.code = code


Value = int | str


@dataclass
class OdEntry:
    index: int
    subindex: int
    name: str
    dtype: DataType
    access: str  # "ro", "rw", "wo", "const"
    default: Value
    minimum: int | None = None
    maximum: int | None = None
    max_length: int = 32  # strings
    on_write: Callable[[Value], None] | None = None  # raises SdoAbort to refuse
    on_read: Callable[[], Value] | None = None

    def __post_init__(self) -> None:
        self.value: Value = self.default

    def read_bytes(self) -> bytes:
        if self.access == "wo":
            raise SdoAbort(ABORT_WRITE_ONLY)
        value = self.on_read() if self.on_read is not None else self.value
        if self.dtype.fmt is None:
            return str(value).encode("ascii")
        return struct.pack(self.dtype.fmt, int(value))

    def write_bytes(self, data: bytes) -> None:
        if self.access in ("ro", "const"):
            raise SdoAbort(ABORT_READ_ONLY)
        if self.dtype.fmt is None:
            if len(data) > self.max_length:
                raise SdoAbort(ABORT_LENGTH)
            try:
                value: Value = data.decode("ascii")
            except UnicodeDecodeError:
                raise SdoAbort(ABORT_RANGE) from None
        else:
            if len(data) != self.dtype.size:
                raise SdoAbort(ABORT_LENGTH)
            value = struct.unpack(self.dtype.fmt, data)[0]
            if self.minimum is not None and value < self.minimum:
                raise SdoAbort(ABORT_TOO_LOW)
            if self.maximum is not None and value > self.maximum:
                raise SdoAbort(ABORT_TOO_HIGH)
        if self.on_write is not None:
            self.on_write(value)
        self.value = value


@dataclass
class OdObject:
    index: int
    name: str
    kind: str  # "VAR", "ARRAY", "RECORD"
    entries: dict[int, OdEntry]


class ObjectDictionary:
    def __init__(self) -> None:
        self.objects: dict[int, OdObject] = {}

    def add_var(self, entry: OdEntry) -> OdEntry:
        self.objects[entry.index] = OdObject(entry.index, entry.name, "VAR", {0: entry})
        return entry

    def add_compound(self, index: int, name: str, kind: str, entries: list[OdEntry]) -> None:
        self.objects[index] = OdObject(index, name, kind, {e.subindex: e for e in entries})

    def entry(self, index: int, subindex: int) -> OdEntry:
        obj = self.objects.get(index)
        if obj is None:
            raise SdoAbort(ABORT_NO_OBJECT)
        entry = obj.entries.get(subindex)
        if entry is None:
            raise SdoAbort(ABORT_NO_SUBINDEX)
        return entry

    def __getitem__(self, key: tuple[int, int]) -> OdEntry:
        return self.entry(*key)

    def reset(self, indices: Callable[[int], bool]) -> None:
        for obj in self.objects.values():
            if indices(obj.index):
                for e in obj.entries.values():
                    e.value = e.default

    def eds(self, product: str, node_id: int) -> str:
        """The object dictionary as an EDS file (CiA 306), for third-party tools."""
        kinds = {"VAR": 0x7, "ARRAY": 0x8, "RECORD": 0x9}
        lines = ["[FileInfo]", f"FileName={product.replace(' ', '_')}.eds", "FileVersion=1", "FileRevision=0",
                 "EDSVersion=4.0", f"Description={product}", "CreatedBy=tiptrack emulator", "",
                 "[DeviceInfo]", "VendorName=TipTrack (emulated)", "VendorNumber=0x00000000",
                 f"ProductName={product}", "ProductNumber=0x04020001", "RevisionNumber=0x00010000",
                 "BaudRate_125=1", "BaudRate_250=1", "BaudRate_500=1", "BaudRate_1000=1",
                 "SimpleBootUpSlave=1", "Granularity=0", "NrOfRXPDO=0", "NrOfTXPDO=0", "LSS_Supported=0", "",
                 "[DeviceComissioning]", f"NodeID={node_id}", "Baudrate=500", ""]

        def var_lines(section: str, e: OdEntry) -> list[str]:
            out = [f"[{section}]", f"ParameterName={e.name}", "ObjectType=0x7", f"DataType=0x{e.dtype.code:04X}",
                   f"AccessType={e.access}", f"DefaultValue={e.default}", "PDOMapping=0"]
            if e.minimum is not None:
                out.append(f"LowLimit={e.minimum}")
            if e.maximum is not None:
                out.append(f"HighLimit={e.maximum}")
            return out + [""]

        groups = {"MandatoryObjects": [0x1000, 0x1001, 0x1018]}
        groups["OptionalObjects"] = [i for i in sorted(self.objects) if i not in groups["MandatoryObjects"]
                                     and not 0x2000 <= i < 0x6000]
        groups["ManufacturerObjects"] = [i for i in sorted(self.objects) if 0x2000 <= i < 0x6000]
        for group, indices in groups.items():
            lines += [f"[{group}]", f"SupportedObjects={len(indices)}"]
            lines += [f"{n + 1}=0x{index:04X}" for n, index in enumerate(indices)] + [""]
        for index in sorted(self.objects):
            obj = self.objects[index]
            if obj.kind == "VAR":
                lines += var_lines(f"{index:04X}", obj.entries[0])
                continue
            lines += [f"[{index:04X}]", f"ParameterName={obj.name}", f"ObjectType=0x{kinds[obj.kind]:X}",
                      f"SubNumber={len(obj.entries)}", ""]
            for sub in sorted(obj.entries):
                lines += var_lines(f"{index:04X}sub{sub:X}", obj.entries[sub])
        return "\n".join(lines)


# --- the CiA 402 state machine ---


class DriveState(Enum):
    NOT_READY_TO_SWITCH_ON = 0x0000
    SWITCH_ON_DISABLED = 0x0040
    READY_TO_SWITCH_ON = 0x0021
    SWITCHED_ON = 0x0023
    OPERATION_ENABLED = 0x0027
    QUICK_STOP_ACTIVE = 0x0007
    FAULT_REACTION_ACTIVE = 0x000F
    FAULT = 0x0008


SW_VOLTAGE_ENABLED = 1 << 4
SW_WARNING = 1 << 7
SW_REMOTE = 1 << 9
SW_TARGET_REACHED = 1 << 10
SW_INTERNAL_LIMIT = 1 << 11
SW_SETPOINT_ACK = 1 << 12
SW_FOLLOWING_ERROR = 1 << 13

CW_NEW_SETPOINT = 1 << 4
CW_CHANGE_IMMEDIATELY = 1 << 5
CW_RELATIVE = 1 << 6
CW_FAULT_RESET = 1 << 7
CW_HALT = 1 << 8

MODE_PROFILE_POSITION = 1


def controlword_command(cw: int) -> str:
    """The device-control command of a controlword (bits 0-3, fault reset handled separately)."""
    if not cw & 0x02:
        return "disable voltage"
    if not cw & 0x04:
        return "quick stop"
    if not cw & 0x01:
        return "shutdown"
    if not cw & 0x08:
        return "switch on"
    return "enable operation"


_POWERED = (DriveState.OPERATION_ENABLED, DriveState.QUICK_STOP_ACTIVE, DriveState.FAULT_REACTION_ACTIVE)
_STEPPED = frozenset(_POWERED)


@dataclass(frozen=True)
class DriveSettings:
    counts_per_m: float = 1e7  # 0.1 um per count
    profile_velocity_m_s: float = 0.02
    profile_acceleration_m_s2: float = 0.2
    quick_stop_deceleration_m_s2: float = 2.0
    position_window_m: float = 10e-6
    position_window_time_ms: int = 10
    following_error_window_m: float = 5e-3
    following_error_timeout_ms: int = 20
    vendor_id: int = 0x00000000
    product_code: int = 0x04020001
    revision: int = 0x00010000


@dataclass
class _Setpoint:
    target: int
    velocity: int
    acceleration: int
    deceleration: int


class Node402:
    """One axis drive: a World component (its timers run on simulated time) and a station on the CAN bus."""

    def __init__(self, node_id: int, axis: StageAxis, bus: VirtualCanBus, settings: DriveSettings | None = None,
                 label: str | None = None) -> None:
        if not 1 <= node_id <= 127:
            raise ValueError(f"CANopen node id must be 1..127, got {node_id}")
        self.node_id = node_id
        self.name = f"stage-drive-{node_id}"
        self.axis = axis
        self.bus = bus
        self.settings = settings or DriveSettings()
        self.label = label or axis.name
        self.powered = True
        self.silent = False  # fault injection: transceiver dead (receives and sends nothing)
        self.nmt_state = NMT_INITIALISING
        self.state = DriveState.NOT_READY_TO_SWITCH_ON
        self.od = self._build_od()
        self._now_ns = 0
        self._next_heartbeat_ns: int | None = None
        self._guard_toggle = 0
        self._transfer: dict | None = None
        self._forced_aborts: dict[int, list[int]] = {}
        self._fault_persistent = False
        self._controlword = 0
        self._setpoint: _Setpoint | None = None  # the move being executed
        self._buffered: _Setpoint | None = None
        self._target_reached = True
        self._setpoint_ack = False
        self._halted = False
        self._internal_limit = False
        self._moving = False
        self._window_ns = 0
        self._following_ns = 0
        self._following_error = False
        self.sdo_requests = 0
        bus.attach(self.on_frame)
        self._boot()

    # --- object dictionary ---
    def _m(self, metres: float) -> int:
        return int(round(metres * self.settings.counts_per_m))

    def _build_od(self) -> ObjectDictionary:
        s, spec, n = self.settings, self.axis.spec, self.node_id
        od = ObjectDictionary()
        i32_max = 2**31 - 1
        od.add_var(OdEntry(0x1000, 0, "Device type", UNSIGNED32, "ro", 0x00020192))
        od.add_var(OdEntry(0x1001, 0, "Error register", UNSIGNED8, "ro", 0))
        history = [OdEntry(0x1003, 0, "Number of errors", UNSIGNED8, "rw", 0, 0, 0,
                           on_write=lambda _: self._clear_error_history())]
        history += [OdEntry(0x1003, k, f"Standard error field {k}", UNSIGNED32, "ro", 0) for k in range(1, 5)]
        od.add_compound(0x1003, "Pre-defined error field", "ARRAY", history)
        od.add_var(OdEntry(0x1008, 0, "Manufacturer device name", VISIBLE_STRING, "const",
                           f"TipTrack stage drive {self.label}"))
        od.add_var(OdEntry(0x1009, 0, "Manufacturer hardware version", VISIBLE_STRING, "const", "1.0"))
        od.add_var(OdEntry(0x100A, 0, "Manufacturer software version", VISIBLE_STRING, "const", "emulator 1.0"))
        od.add_var(OdEntry(0x1014, 0, "COB-ID EMCY", UNSIGNED32, "ro", 0x80 + n))
        od.add_var(OdEntry(0x1017, 0, "Producer heartbeat time", UNSIGNED16, "rw", 0,
                           on_write=self._on_heartbeat_time))
        od.add_compound(0x1018, "Identity object", "RECORD", [
            OdEntry(0x1018, 0, "Highest sub-index supported", UNSIGNED8, "const", 4),
            OdEntry(0x1018, 1, "Vendor-ID", UNSIGNED32, "ro", s.vendor_id),
            OdEntry(0x1018, 2, "Product code", UNSIGNED32, "ro", s.product_code),
            OdEntry(0x1018, 3, "Revision number", UNSIGNED32, "ro", s.revision),
            OdEntry(0x1018, 4, "Serial number", UNSIGNED32, "ro", 0x5A000000 + n),
        ])
        od.add_var(OdEntry(0x2100, 0, "Axis label", VISIBLE_STRING, "rw", self.label, max_length=32))
        od.add_var(OdEntry(0x603F, 0, "Error code", UNSIGNED16, "ro", 0))
        od.add_var(OdEntry(0x6040, 0, "Controlword", UNSIGNED16, "rw", 0, on_write=self._on_controlword))
        od.add_var(OdEntry(0x6041, 0, "Statusword", UNSIGNED16, "ro", 0, on_read=self.statusword))
        od.add_var(OdEntry(0x605A, 0, "Quick stop option code", INTEGER16, "rw", 2, 0, 8))
        od.add_var(OdEntry(0x6060, 0, "Modes of operation", INTEGER8, "rw", 0, on_write=self._on_mode))
        od.add_var(OdEntry(0x6061, 0, "Modes of operation display", INTEGER8, "ro", 0,
                           on_read=lambda: self.od[0x6060, 0].value))
        od.add_var(OdEntry(0x6062, 0, "Position demand value", INTEGER32, "ro", 0,
                           on_read=lambda: self._m(self.axis.demand_m)))
        od.add_var(OdEntry(0x6064, 0, "Position actual value", INTEGER32, "ro", 0,
                           on_read=lambda: self._m(self.axis.encoder_m())))
        od.add_var(OdEntry(0x6065, 0, "Following error window", UNSIGNED32, "rw", self._m(s.following_error_window_m)))
        od.add_var(OdEntry(0x6066, 0, "Following error time out", UNSIGNED16, "rw", s.following_error_timeout_ms))
        od.add_var(OdEntry(0x6067, 0, "Position window", UNSIGNED32, "rw", self._m(s.position_window_m)))
        od.add_var(OdEntry(0x6068, 0, "Position window time", UNSIGNED16, "rw", s.position_window_time_ms))
        od.add_var(OdEntry(0x606C, 0, "Velocity actual value", INTEGER32, "ro", 0,
                           on_read=lambda: self._m(self.axis.velocity_m_s)))
        od.add_var(OdEntry(0x607A, 0, "Target position", INTEGER32, "rw", self._m(spec.start_m),
                           on_write=self._on_target))
        od.add_compound(0x607D, "Software position limit", "ARRAY", [
            OdEntry(0x607D, 0, "Highest sub-index supported", UNSIGNED8, "const", 2),
            OdEntry(0x607D, 1, "Min position limit", INTEGER32, "rw", self._m(spec.travel_min_m)),
            OdEntry(0x607D, 2, "Max position limit", INTEGER32, "rw", self._m(spec.travel_max_m)),
        ])
        max_v = self._m(spec.max_velocity_m_s)
        od.add_var(OdEntry(0x607F, 0, "Max profile velocity", UNSIGNED32, "rw", max_v, 1, max_v))
        od.add_var(OdEntry(0x6081, 0, "Profile velocity", UNSIGNED32, "rw", self._m(s.profile_velocity_m_s), 1,
                           i32_max))
        max_a = self._m(spec.max_acceleration_m_s2)
        od.add_var(OdEntry(0x6083, 0, "Profile acceleration", UNSIGNED32, "rw",
                           self._m(s.profile_acceleration_m_s2), 1, i32_max))
        od.add_var(OdEntry(0x6084, 0, "Profile deceleration", UNSIGNED32, "rw",
                           self._m(s.profile_acceleration_m_s2), 1, i32_max))
        od.add_var(OdEntry(0x6085, 0, "Quick stop deceleration", UNSIGNED32, "rw",
                           self._m(s.quick_stop_deceleration_m_s2), 1, i32_max))
        od.add_var(OdEntry(0x60C5, 0, "Max acceleration", UNSIGNED32, "ro", max_a))
        od.add_var(OdEntry(0x6502, 0, "Supported drive modes", UNSIGNED32, "ro", 0x00000001))
        return od

    def _clear_error_history(self) -> None:
        """Writing 0 to 0x1003:00 empties the pre-defined error field (CiA 301)."""
        for entry in self.od.objects[0x1003].entries.values():
            entry.value = 0

    def eds(self) -> str:
        return self.od.eds(f"TipTrack stage drive {self.label}", self.node_id)

    # --- CAN ---
    def _send(self, can_id: int, data: bytes) -> None:
        if self.silent or not self.powered:
            return
        self.bus.transmit(CanFrame(can_id, bytes(data)), self.on_frame)

    def on_frame(self, frame: CanFrame) -> None:
        if self.silent or not self.powered or frame.extended:
            return
        n = self.node_id
        if frame.can_id == 0x000 and not frame.remote:
            self._on_nmt(frame.data)
        elif frame.can_id == 0x600 + n and not frame.remote:
            if self.nmt_state in (NMT_PRE_OPERATIONAL, NMT_OPERATIONAL):
                self.sdo_requests += 1
                self._on_sdo(frame.data)
        elif frame.can_id == 0x700 + n and frame.remote:
            self._send(0x700 + n, bytes([self._guard_toggle | self.nmt_state]))
            self._guard_toggle ^= 0x80

    # --- NMT ---
    def _boot(self) -> None:
        """Power-on / reset node: application and communication objects to defaults, boot-up message."""
        self.od.reset(lambda index: True)
        self._reset_application()
        self._enter_pre_operational(bootup=True)

    def _reset_application(self) -> None:
        self.axis.set_enabled(False)
        self.state = DriveState.SWITCH_ON_DISABLED  # NOT READY TO SWITCH ON passes at once (transition 1)
        self._fault_persistent = False
        self._controlword = 0
        self._setpoint = self._buffered = None
        self._target_reached, self._setpoint_ack, self._halted, self._moving = True, False, False, False
        self._internal_limit = self._following_error = False

    def _enter_pre_operational(self, bootup: bool) -> None:
        self.nmt_state = NMT_PRE_OPERATIONAL
        self._transfer = None
        self._next_heartbeat_ns = None
        self._on_heartbeat_time(int(self.od[0x1017, 0].value))
        if bootup:
            self._send(0x700 + self.node_id, b"\x00")

    def _on_nmt(self, data: bytes) -> None:
        if len(data) < 2 or data[1] not in (0, self.node_id):
            return
        command = data[0]
        if command == 0x01:
            self.nmt_state = NMT_OPERATIONAL
        elif command == 0x02:
            self.nmt_state = NMT_STOPPED
            self._transfer = None
        elif command == 0x80:
            self.nmt_state = NMT_PRE_OPERATIONAL
        elif command == 0x81:
            self._boot()
        elif command == 0x82:
            self.od.reset(lambda index: 0x1000 <= index < 0x2000)
            self._enter_pre_operational(bootup=True)

    def _on_heartbeat_time(self, value: Value) -> None:
        period_ms = int(value)
        self._next_heartbeat_ns = self._now_ns + period_ms * 1_000_000 if period_ms > 0 else None

    # --- SDO server ---
    def _sdo_reply(self, data: bytes) -> None:
        self._send(0x580 + self.node_id, data.ljust(8, b"\x00"))

    def _abort(self, index: int, subindex: int, code: int) -> None:
        self._transfer = None
        self._sdo_reply(struct.pack("<BHBI", 0x80, index, subindex, code))

    def _check_forced_abort(self, index: int) -> None:
        codes = self._forced_aborts.get(index)
        if codes:
            code = codes.pop(0)
            if not codes:
                del self._forced_aborts[index]
            raise SdoAbort(code)

    def _on_sdo(self, raw: bytes) -> None:
        data = bytes(raw).ljust(8, b"\x00")
        command = data[0]
        ccs = command >> 5
        index, subindex = struct.unpack_from("<HB", data, 1)
        if ccs == 4:  # abort from the client
            self._transfer = None
            return
        if ccs in (0, 3):
            self._on_segment(ccs, command, data)
            return
        if ccs not in (1, 2):
            self._abort(index, subindex, ABORT_COMMAND)
            return
        self._transfer = None  # a new initiate ends any transfer in progress
        try:
            self._check_forced_abort(index)
            entry = self.od.entry(index, subindex)
            if ccs == 2:
                payload = entry.read_bytes()
                if 0 < len(payload) <= 4:
                    reply = bytes([0x43 | ((4 - len(payload)) << 2)]) + data[1:4] + payload
                else:
                    reply = bytes([0x41]) + data[1:4] + struct.pack("<I", len(payload))
                    self._transfer = {"kind": "upload", "index": index, "subindex": subindex,
                                      "data": payload, "offset": 0, "toggle": 0}
                self._sdo_reply(reply)
                return
            expedited, size_indicated = bool(command & 0x02), bool(command & 0x01)
            if expedited:
                if entry.dtype.fmt is None:
                    length = 4 - ((command >> 2) & 0x3) if size_indicated else 4
                    value = data[4:4 + length].rstrip(b"\x00") if not size_indicated else data[4:4 + length]
                else:
                    length = 4 - ((command >> 2) & 0x3) if size_indicated else entry.dtype.size or 4
                    value = data[4:4 + length]
                entry.write_bytes(value)
                self._sdo_reply(bytes([0x60]) + data[1:4])
                return
            if entry.access in ("ro", "const"):
                raise SdoAbort(ABORT_READ_ONLY)
            size = struct.unpack_from("<I", data, 4)[0] if size_indicated else None
            if size is not None and entry.dtype.fmt is None and size > entry.max_length:
                raise SdoAbort(ABORT_LENGTH)
            self._transfer = {"kind": "download", "index": index, "subindex": subindex, "size": size,
                              "buffer": bytearray(), "toggle": 0}
            self._sdo_reply(bytes([0x60]) + data[1:4])
        except SdoAbort as abort:
            self._abort(index, subindex, abort.code)

    def _on_segment(self, ccs: int, command: int, data: bytes) -> None:
        transfer = self._transfer
        wanted = "download" if ccs == 0 else "upload"
        if transfer is None or transfer["kind"] != wanted:
            self._abort(0, 0, ABORT_COMMAND)
            return
        index, subindex = transfer["index"], transfer["subindex"]
        toggle = (command >> 4) & 1
        if toggle != transfer["toggle"]:
            self._abort(index, subindex, ABORT_TOGGLE)
            return
        transfer["toggle"] ^= 1
        if ccs == 3:
            payload, offset = transfer["data"], transfer["offset"]
            chunk = payload[offset:offset + 7]
            transfer["offset"] = offset + len(chunk)
            last = transfer["offset"] >= len(payload)
            self._sdo_reply(bytes([(toggle << 4) | ((7 - len(chunk)) << 1) | int(last)]) + chunk)
            if last:
                self._transfer = None
            return
        unused = (command >> 1) & 0x7
        transfer["buffer"].extend(data[1:8 - unused])
        if command & 0x01:  # last segment
            self._transfer = None
            value = bytes(transfer["buffer"])
            if transfer["size"] is not None and len(value) != transfer["size"]:
                self._abort(index, subindex, ABORT_LENGTH)
                return
            try:
                self.od.entry(index, subindex).write_bytes(value)
            except SdoAbort as abort:
                self._abort(index, subindex, abort.code)
                return
        self._sdo_reply(bytes([0x20 | (toggle << 4)]))

    # --- CiA 402 ---
    def statusword(self) -> int:
        word = self.state.value | SW_REMOTE
        if self.state not in (DriveState.NOT_READY_TO_SWITCH_ON, DriveState.SWITCH_ON_DISABLED):
            word |= SW_VOLTAGE_ENABLED
        if self.state is DriveState.OPERATION_ENABLED or self.state is DriveState.QUICK_STOP_ACTIVE:
            if self._target_reached:
                word |= SW_TARGET_REACHED
            if self._setpoint_ack:
                word |= SW_SETPOINT_ACK
            if self._following_error:
                word |= SW_FOLLOWING_ERROR
            if self._internal_limit:
                word |= SW_INTERNAL_LIMIT
        return word

    def _set_state(self, state: DriveState) -> None:
        was_enabled = self.state is DriveState.OPERATION_ENABLED
        self.state = state
        if state is DriveState.OPERATION_ENABLED and not was_enabled:
            if not self.axis.enabled:
                self.axis.set_enabled(True)
                self.od[0x607A, 0].value = self._m(self.axis.position_m)
                self._target_reached = True
                self._setpoint = self._buffered = None
                self._moving = False
            self._halted = bool(self._controlword & CW_HALT)
        elif state not in _POWERED:
            self.axis.set_enabled(False)
            self._setpoint = self._buffered = None
            self._moving = self._setpoint_ack = False

    def _on_controlword(self, value: Value) -> None:
        cw, previous = int(value), self._controlword
        self._controlword = cw
        state = self.state
        if state is DriveState.FAULT:
            if cw & CW_FAULT_RESET and not previous & CW_FAULT_RESET:
                self._fault_reset()
            return
        if state is DriveState.FAULT_REACTION_ACTIVE:
            return
        command = controlword_command(cw)
        S = DriveState
        if command == "disable voltage":
            self._set_state(S.SWITCH_ON_DISABLED)
        elif command == "quick stop":
            if state is S.OPERATION_ENABLED:
                self.state = S.QUICK_STOP_ACTIVE
                self.axis.command_stop(self.od[0x6085, 0].value / self.settings.counts_per_m)
                self._moving = False
            elif state in (S.READY_TO_SWITCH_ON, S.SWITCHED_ON):
                self._set_state(S.SWITCH_ON_DISABLED)
        elif command == "shutdown":
            if state in (S.SWITCH_ON_DISABLED, S.SWITCHED_ON, S.OPERATION_ENABLED):
                self._set_state(S.READY_TO_SWITCH_ON)
        elif command == "switch on":
            if state in (S.READY_TO_SWITCH_ON, S.OPERATION_ENABLED):
                self._set_state(S.SWITCHED_ON)
        elif command == "enable operation":
            if state in (S.READY_TO_SWITCH_ON, S.SWITCHED_ON):
                self._set_state(S.OPERATION_ENABLED)
            elif state is S.QUICK_STOP_ACTIVE and int(self.od[0x605A, 0].value) >= 5:
                self._set_state(S.OPERATION_ENABLED)
        if self.state is S.OPERATION_ENABLED and int(self.od[0x6060, 0].value) == MODE_PROFILE_POSITION:
            self._profile_position_bits(cw, previous)

    def _on_mode(self, value: Value) -> None:
        if int(value) not in (0, MODE_PROFILE_POSITION):
            raise SdoAbort(ABORT_RANGE)
        if self.state is DriveState.OPERATION_ENABLED and self._moving:
            raise SdoAbort(ABORT_DEVICE_STATE)

    def _on_target(self, value: Value) -> None:
        limits = self.od.objects[0x607D].entries
        relative = bool(self._controlword & CW_RELATIVE)
        if not relative:
            if int(value) < int(limits[1].value):
                raise SdoAbort(ABORT_TOO_LOW)
            if int(value) > int(limits[2].value):
                raise SdoAbort(ABORT_TOO_HIGH)

    def _profile_position_bits(self, cw: int, previous: int) -> None:
        if cw & CW_NEW_SETPOINT and not previous & CW_NEW_SETPOINT:
            if self._buffered is None or cw & CW_CHANGE_IMMEDIATELY:
                setpoint = self._read_setpoint(cw)
                self._setpoint_ack = True
                if self._setpoint is None or not self._moving or cw & CW_CHANGE_IMMEDIATELY:
                    self._buffered = None
                    self._start(setpoint)
                else:
                    self._buffered = setpoint
        elif not cw & CW_NEW_SETPOINT and previous & CW_NEW_SETPOINT:
            self._setpoint_ack = False
        halt = bool(cw & CW_HALT)
        if halt and not self._halted:
            self._halted = True
            self.axis.command_stop(self.od[0x6084, 0].value / self.settings.counts_per_m)
        elif not halt and self._halted:
            self._halted = False
            if self._setpoint is not None and self._moving:
                self._start(self._setpoint)

    def _read_setpoint(self, cw: int) -> _Setpoint:
        od = self.od
        target = int(od[0x607A, 0].value)
        if cw & CW_RELATIVE:
            base = self._setpoint.target if self._setpoint is not None else self._m(self.axis.demand_m)
            target += base
        low, high = int(od[0x607D, 1].value), int(od[0x607D, 2].value)
        self._internal_limit = not low <= target <= high
        target = min(max(target, low), high)
        velocity = min(int(od[0x6081, 0].value), int(od[0x607F, 0].value))
        return _Setpoint(target, velocity, int(od[0x6083, 0].value), int(od[0x6084, 0].value))

    def _start(self, setpoint: _Setpoint) -> None:
        self._setpoint = setpoint
        self._moving = True
        self._target_reached = False
        self._window_ns = 0
        if self._halted:
            return
        c = self.settings.counts_per_m
        self.axis.command_move(setpoint.target / c, setpoint.velocity / c, setpoint.acceleration / c,
                               setpoint.deceleration / c)

    # --- faults ---
    def inject_fault(self, code: int, persistent: bool = False) -> None:
        """A drive fault (e.g. 0x2310 over-current, 0x4310 over-temperature, 0x7305 encoder)."""
        if self.state in (DriveState.FAULT, DriveState.FAULT_REACTION_ACTIVE):
            self._fault_persistent = self._fault_persistent or persistent
            return
        self._fault_persistent = persistent
        self.od[0x603F, 0].value = code
        register = 0x01 | {0x2: 0x02, 0x3: 0x04, 0x4: 0x08, 0x8: 0x20}.get(code >> 12, 0x80)
        self.od[0x1001, 0].value = register
        history = self.od.objects[0x1003].entries
        for k in range(4, 1, -1):
            history[k].value = history[k - 1].value
        history[1].value = code
        history[0].value = min(int(history[0].value) + 1, 4)
        if self.nmt_state != NMT_STOPPED:
            self._send(0x80 + self.node_id, struct.pack("<HB5s", code, register, b""))
        self._moving = False
        self._setpoint = self._buffered = None
        if self.state in _POWERED:
            self.state = DriveState.FAULT_REACTION_ACTIVE
            self.axis.command_stop(self.od[0x6085, 0].value / self.settings.counts_per_m)
        else:
            self.state = DriveState.FAULT

    def clear_fault_cause(self) -> None:
        """The cause of a persistent fault is gone; the next fault reset will succeed."""
        self._fault_persistent = False

    def _fault_reset(self) -> None:
        if self._fault_persistent:
            return
        self.od[0x603F, 0].value = 0
        self.od[0x1001, 0].value = 0
        self._following_error = False
        self._set_state(DriveState.SWITCH_ON_DISABLED)
        if self.nmt_state != NMT_STOPPED:
            self._send(0x80 + self.node_id, bytes(8))

    def force_sdo_abort(self, index: int, code: int, count: int = 1) -> None:
        """The next ``count`` SDO requests for ``index`` are answered with abort ``code``."""
        self._forced_aborts.setdefault(index, []).extend([code] * count)

    def power_cycle(self) -> None:
        """Power off and on: the drive reboots (boot-up message, PRE-OPERATIONAL, switch on disabled)."""
        self._boot()

    # --- world component ---
    def max_step_ns(self) -> int | None:
        """The fine step while the drive moves, stops or reacts to a fault; enabled and holding still (its axis
        at rest, nothing commanded) it watches a following error that stays zero, so no limit. A heartbeat alone
        does not need the fine step (it is then sent once per step)."""
        if self.state is DriveState.OPERATION_ENABLED:
            return None if not self._moving and self.axis.quiet else 0
        return None if self.state not in _STEPPED else 0

    def step(self, t_ns: int, dt_ns: int) -> None:
        self._now_ns = t_ns + dt_ns
        if self._next_heartbeat_ns is None and self.state not in _STEPPED:
            return  # nothing timed to do: no heartbeat, no motion to watch
        if self._next_heartbeat_ns is not None and self._now_ns >= self._next_heartbeat_ns:
            period_ns = int(self.od[0x1017, 0].value) * 1_000_000
            self._send(0x700 + self.node_id, bytes([self.nmt_state]))
            self._next_heartbeat_ns += period_ns
            if self._next_heartbeat_ns <= self._now_ns:
                self._next_heartbeat_ns = self._now_ns + period_ns
        state = self.state
        if state is DriveState.FAULT_REACTION_ACTIVE:
            if self.axis.profile_done:
                self._set_state(DriveState.FAULT)
            return
        if state is DriveState.QUICK_STOP_ACTIVE:
            if self.axis.profile_done and int(self.od[0x605A, 0].value) <= 4:
                self._set_state(DriveState.SWITCH_ON_DISABLED)
            return
        if state is not DriveState.OPERATION_ENABLED:
            return
        self._monitor_following_error(dt_ns)
        if self.state is not DriveState.OPERATION_ENABLED or not self._moving:
            return
        if self._halted:
            self._target_reached = self.axis.profile_done
            return
        if not self.axis.profile_done:
            self._window_ns = 0
            return
        error = abs(self._m(self.axis.encoder_m()) - self._setpoint.target) if self._setpoint else 0
        if error <= int(self.od[0x6067, 0].value):
            self._window_ns += dt_ns
            if self._window_ns >= int(self.od[0x6068, 0].value) * 1_000_000:
                if self._buffered is not None:
                    buffered, self._buffered = self._buffered, None
                    self._start(buffered)
                else:
                    self._target_reached = True
                    self._moving = False
        else:
            self._window_ns = 0

    def _monitor_following_error(self, dt_ns: int) -> None:
        error = abs(self._m(self.axis.following_error_m))
        if error > int(self.od[0x6065, 0].value):
            self._following_ns += dt_ns
            self._following_error = True
            if self._following_ns > int(self.od[0x6066, 0].value) * 1_000_000:
                self.inject_fault(ERROR_FOLLOWING)
        else:
            self._following_ns = 0
            self._following_error = False
