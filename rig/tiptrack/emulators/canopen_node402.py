"""A CANopen (CiA 301) servo drive with the CiA 402 device profile, one per stage axis, on the emulated CAN bus.

Written from the specifications, independent of any CANopen library (the host side uses the ``canopen``
package, so the two meet only on the wire). A drive moves a linear axis (positions in counts of
``counts_per_m``) or a rotary one (counts of ``counts_per_rev``); velocities are counts/s, accelerations
counts/s^2.

CiA 301 services
    * NMT slave (COB-ID 0x000 ``[cs, node]``; cs 0x01 start, 0x02 stop, 0x80 pre-operational, 0x81 reset
      node, 0x82 reset communication), boot-up ``0x700+n [00]``, heartbeat producer (0x1017, ms) and node
      guarding (RTR on 0x700+n).
    * SDO server on 0x600+n (requests) / 0x580+n (responses): expedited and segmented upload and download,
      with the toggle bit checked, client aborts honoured, block transfer refused (0x05040001). SDO is served
      in PRE-OPERATIONAL and OPERATIONAL, not in STOPPED.
    * EMCY producer on 0x80+n: ``[error code (u16 LE), error register (0x1001), 5 bytes manufacturer]`` on
      every fault, and error code 0x0000 when the fault is reset. Errors are kept in 0x1003.
    * SYNC consumer (PRE-OPERATIONAL and OPERATIONAL) on the COB-ID of 0x1005 (default 0x80), and SYNC producer
      when 0x1005 bit 30 is set and the communication cycle period 0x1006 (us) is not 0: a SYNC (no data) at
      every multiple of the period on the simulated clock. While the node produces, bits 0..29 of 0x1005 cannot
      change (0x06090030); a 29-bit COB-ID is refused (0x06090030).
    * One receive PDO (RPDO1: communication 0x1400, mapping 0x1600) and one transmit PDO (TPDO1: 0x1800,
      0x1A00), processed in OPERATIONAL only. Communication record: sub 1 the COB-ID (bit 31 set: the PDO does
      not exist; bit 30 on a TPDO: no RTR; bit 29 must be 0, an 11-bit CAN-ID), sub 2 the transmission type. A
      TPDO takes 0..240 (0: at a SYNC when its data changed; n: at every n-th SYNC, counted from the PDO's
      creation); an RPDO 0..240 (synchronous: its data takes effect at the next SYNC after it has wholly
      arrived on the bus) or 254/255 (at once). Other types are refused (0x06090030); so are CAN-IDs of CiA
      301's restricted set and a change of the CAN-ID while the PDO exists (0x06090030). A TPDO whose COB-ID
      allows RTR is also sent on an RTR for it. Mapping record: sub 0 the number of mapped objects (0..8), subs
      1..8 the entries ``index << 16 | subindex << 8 | bits``, whole objects only (Granularity 8). CiA 301's
      procedure: the mapping can change only while the PDO does not exist (else 0x08000022), an entry only
      while sub 0 is 0 (else 0x08000022); an entry naming no object is refused with 0x06020000, one that cannot
      be mapped in that direction (see PDOMapping in the EDS) or with a length other than the object's with
      0x06040041; a sub 0 beyond 8, or whose entries exceed 64 bits, with 0x06040042. An RPDO shorter than its
      mapping is not processed (counted in ``rpdo_length_errors``).

Abort codes used: 0x05030000 toggle bit not alternated, 0x05040001 command specifier not valid, 0x06010001
read of a write-only object, 0x06010002 write to a read-only object, 0x06020000 object does not exist,
0x06040041 object cannot be mapped, 0x06040042 mapping exceeds the PDO length, 0x06070010 data length does not
match, 0x06090011 sub-index does not exist, 0x06090030 value range exceeded, 0x06090031 value too high,
0x06090032 value too low, 0x08000022 not possible in the present device state.

CiA 402 state machine (controlword 0x6040, statusword 0x6041). Statusword values under their masks:
not ready 0x00/0x4F, switch on disabled 0x40/0x4F, ready to switch on 0x21/0x6F, switched on 0x23/0x6F,
operation enabled 0x27/0x6F, quick stop active 0x07/0x6F, fault reaction active 0x0F/0x4F, fault 0x08/0x4F;
bit 4 voltage enabled, bit 9 remote, bit 10 target reached, bit 11 internal limit active, bit 12 set-point
acknowledge, bit 13 following error. Controlword commands: shutdown ``0xxx x110``, switch on ``0xxx 0111``,
enable operation ``0xxx 1111`` (also straight from ready to switch on), disable voltage ``0xxx xx0x``, quick
stop ``0xxx x01x``, disable operation ``0xxx 0111`` from operation enabled, fault reset on the rising edge of
bit 7. Quick stop ramps at 0x6085; with option code 0x605A 1..4 the drive then switches on-disabled, with 5..8
it stays in quick stop active (from where enable operation resumes).

Modes (0x6060, shown in 0x6061; 0x6502 = 0x81: profile position and cyclic synchronous position).

Profile position mode (0x6060 = 1): a rising edge of controlword bit 4 (new set-point) takes 0x607A (bit 6:
relative), 0x6081, 0x6083, 0x6084 and sets statusword bit 12; bit 12 clears when bit 4 is cleared. With bit 5
(change set immediately) the move is retargeted at once, otherwise one set-point is buffered until the running
move ends. Bit 8 halts (ramp at 0x6084) and releasing it resumes. Target reached (bit 10) is set once the profile
is complete and the actual position has stayed within the position window 0x6067 for 0x6068 ms. Absolute targets
outside the software position limits 0x607D are refused when 0x607A is written by SDO (0x06090031 / 0x06090032);
a relative set-point that would leave them is clipped to the limit and sets bit 11.

Cyclic synchronous position mode (0x6060 = 8): at every SYNC the drive takes the target 0x607A (usually from the
RPDO, absolute counts; outside 0x607D it is clipped to the limit and sets bit 11) as its set-point and
interpolates linearly to it over the interpolation time period 0x60C2 (sub 1 value, sub 2 index: value *
10^index s; stage_physics.py, "the interpolator"). Statusword bit 12 says the drive follows the set-points (set
while enabled and not halted), bit 10 is not used (0), bit 13 is the following error. Bit 8 halts (ramp at
0x6084; set-points are ignored until it is released). The TPDO at a SYNC carries the values latched at that
SYNC (the position actual quantized to counts with the encoder's noise, the statusword), before the SYNC's
set-point takes effect.

In both modes a following error (0x60F4, demand minus actual) beyond 0x6065 for longer than 0x6066 ms sets bit
13 and faults the drive with error code 0x8611; in cyclic synchronous mode a set-point step the servo cannot
follow within the window does so.

While the drive is in cyclic synchronous mode, enabled and OPERATIONAL, or produces SYNC, it asks the world for
steps that end on the multiples of its interpolation period and of its SYNC period (``max_step_ns``): the world
then steps on the SYNCs.
"""

from __future__ import annotations

import math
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
ABORT_NOT_MAPPABLE = 0x06040041
ABORT_MAPPING_LENGTH = 0x06040042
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

# --- CiA 301 communication objects ---
COB_ID_INVALID = 1 << 31  # a PDO's COB-ID: the PDO does not exist
COB_ID_NO_RTR = 1 << 30  # a TPDO's COB-ID: no RTR allowed
COB_ID_FRAME = 1 << 29  # a 29-bit CAN-ID (not supported)
SYNC_GENERATE = 1 << 30  # 0x1005: this node produces SYNC
SYNC_COB_ID = 0x80
MAX_MAPPED = 8  # entries of a mapping record (one byte each at least: Granularity 8)
MAX_PDO_BITS = 64


def interpolation_time(period_s: float) -> tuple[int, int]:
    """0x60C2's (value, index) for a period: value * 10^index s, value 1..255, index -6..0 (the largest index
    that represents it exactly, to a millionth)."""
    for index in range(0, -7, -1):
        value = period_s / 10.0**index
        if 1 <= round(value) <= 255 and abs(value - round(value)) <= 1e-6 * value:
            return int(round(value)), index
    raise ValueError(f"an interpolation period of {period_s!r} s is no whole number (1..255) of 1 s .. 1 us")


def restricted_can_id(can_id: int) -> bool:
    """CiA 301's restricted CAN-IDs (NMT, the reserved ranges, the default SDO and NMT error control ones)."""
    return (can_id <= 0x07F or 0x101 <= can_id <= 0x180 or 0x581 <= can_id <= 0x5FF or 0x601 <= can_id <= 0x67F
            or 0x6E0 <= can_id <= 0x6FF or 0x701 <= can_id <= 0x7FF)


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
    pdo: str = ""  # "rx": mappable into an RPDO, "tx": into a TPDO, "rxtx": both, "": not mappable
    after_write: Callable[[], None] | None = None  # once the value is stored

    def __post_init__(self) -> None:
        self.value: Value = self.default

    @property
    def bits(self) -> int:
        return 8 * (self.dtype.size or 0)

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
        if self.after_write is not None:
            self.after_write()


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

    def eds(self, product: str, node_id: int, bitrate: int = 500_000) -> str:
        """The object dictionary as an EDS file (CiA 306), for third-party tools: every object with its access,
        default, limits and PDO mapping flag; the number of PDOs; byte granularity."""
        kinds = {"VAR": 0x7, "ARRAY": 0x8, "RECORD": 0x9}
        rx = sum(1 for i in self.objects if 0x1400 <= i < 0x1600)
        tx = sum(1 for i in self.objects if 0x1800 <= i < 0x1A00)
        lines = ["[FileInfo]", f"FileName={product.replace(' ', '_')}.eds", "FileVersion=1", "FileRevision=0",
                 "EDSVersion=4.0", f"Description={product}", "CreatedBy=tiptrack emulator", "",
                 "[DeviceInfo]", "VendorName=TipTrack (emulated)", "VendorNumber=0x00000000",
                 f"ProductName={product}", "ProductNumber=0x04020001", "RevisionNumber=0x00010000",
                 "BaudRate_125=1", "BaudRate_250=1", "BaudRate_500=1", "BaudRate_1000=1",
                 "SimpleBootUpSlave=1", f"Granularity={8 if rx or tx else 0}", f"NrOfRXPDO={rx}", f"NrOfTXPDO={tx}",
                 "LSS_Supported=0", "",
                 "[DeviceComissioning]", f"NodeID={node_id}", f"Baudrate={bitrate // 1000}", ""]

        def var_lines(section: str, e: OdEntry) -> list[str]:
            out = [f"[{section}]", f"ParameterName={e.name}", "ObjectType=0x7", f"DataType=0x{e.dtype.code:04X}",
                   f"AccessType={e.access}", f"DefaultValue={e.default}", f"PDOMapping={1 if e.pdo else 0}"]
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
SW_FOLLOWS_SETPOINTS = 1 << 12  # cyclic synchronous position mode: the drive follows the set-points
SW_FOLLOWING_ERROR = 1 << 13

CW_NEW_SETPOINT = 1 << 4
CW_CHANGE_IMMEDIATELY = 1 << 5
CW_RELATIVE = 1 << 6
CW_FAULT_RESET = 1 << 7
CW_HALT = 1 << 8

MODE_PROFILE_POSITION = 1
MODE_CYCLIC_SYNC_POSITION = 8
SUPPORTED_MODES = (0, MODE_PROFILE_POSITION, MODE_CYCLIC_SYNC_POSITION)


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
    """A linear axis' drive: counts per metre and its defaults in metres."""

    counts_per_m: float = 1e7  # 0.1 um per count
    profile_velocity_m_s: float = 0.02
    profile_acceleration_m_s2: float = 0.2
    quick_stop_deceleration_m_s2: float = 2.0
    position_window_m: float = 10e-6
    position_window_time_ms: int = 10
    following_error_window_m: float = 5e-3
    following_error_timeout_ms: int = 20
    interpolation_period_s: float = 0.004  # 0x60C2's default: the station's SYNC period
    vendor_id: int = 0x00000000
    product_code: int = 0x04020001
    revision: int = 0x00010000

    kind = "linear"

    @property
    def counts_per_unit(self) -> float:
        return self.counts_per_m

    @property
    def profile_velocity(self) -> float:
        return self.profile_velocity_m_s

    @property
    def profile_acceleration(self) -> float:
        return self.profile_acceleration_m_s2

    @property
    def quick_stop_deceleration(self) -> float:
        return self.quick_stop_deceleration_m_s2

    @property
    def position_window(self) -> float:
        return self.position_window_m

    @property
    def following_error_window(self) -> float:
        return self.following_error_window_m


@dataclass(frozen=True)
class RotaryDriveSettings:
    """A rotary (wrist) axis' drive: counts per revolution (a 22-bit encoder by default) and its defaults in
    radians: a brisk 30 deg/s profile at 300 deg/s^2, quick stop at 1800 deg/s^2, a 1 mdeg window and a 2 deg
    following-error window (a wrist at 40 Hz lags a 900 deg/s^2 acceleration by a / wn^2 = 0.01 deg)."""

    counts_per_rev: float = 4194304.0
    profile_velocity_rad_s: float = math.radians(30.0)
    profile_acceleration_rad_s2: float = math.radians(300.0)
    quick_stop_deceleration_rad_s2: float = math.radians(1800.0)
    position_window_rad: float = math.radians(0.001)
    position_window_time_ms: int = 10
    following_error_window_rad: float = math.radians(2.0)
    following_error_timeout_ms: int = 20
    interpolation_period_s: float = 0.004  # 0x60C2's default: the station's SYNC period
    vendor_id: int = 0x00000000
    product_code: int = 0x04020001  # the same drive model as the linear axes', another encoder
    revision: int = 0x00010000

    kind = "rotary"

    @property
    def counts_per_unit(self) -> float:
        return self.counts_per_rev / (2.0 * math.pi)

    @property
    def profile_velocity(self) -> float:
        return self.profile_velocity_rad_s

    @property
    def profile_acceleration(self) -> float:
        return self.profile_acceleration_rad_s2

    @property
    def quick_stop_deceleration(self) -> float:
        return self.quick_stop_deceleration_rad_s2

    @property
    def position_window(self) -> float:
        return self.position_window_rad

    @property
    def following_error_window(self) -> float:
        return self.following_error_window_rad


AnyDriveSettings = DriveSettings | RotaryDriveSettings


@dataclass
class _Setpoint:
    target: int
    velocity: int
    acceleration: int
    deceleration: int


@dataclass
class _Pdo:
    """One PDO's communication and mapping as the node uses them (from the OD, refreshed on every write)."""

    cob_id: int  # the CAN-ID (11 bits)
    valid: bool
    rtr: bool  # an RTR for it is answered (TPDO, bit 30 clear)
    transmission_type: int
    entries: list[OdEntry]
    length: int  # bytes


class Node402:
    """One axis drive: a World component (its timers run on simulated time) and a station on the CAN bus."""

    def __init__(self, node_id: int, axis: StageAxis, bus: VirtualCanBus, settings: AnyDriveSettings | None = None,
                 label: str | None = None, cycle_period_us: int = 0) -> None:
        if not 1 <= node_id <= 127:
            raise ValueError(f"CANopen node id must be 1..127, got {node_id}")
        self.node_id = node_id
        self.name = f"stage-drive-{node_id}"
        self.axis = axis
        self.bus = bus
        if settings is None:
            settings = RotaryDriveSettings() if axis.kind == "rotary" else DriveSettings()
        if settings.kind != axis.kind:
            raise ValueError(f"a {settings.kind} drive's settings for the {axis.kind} axis {axis.name!r}")
        self.settings = settings
        self._scale = settings.counts_per_unit  # counts per metre or per radian
        self.label = label or axis.name
        self.cycle_period_us = int(cycle_period_us)  # 0x1006's default (the station's SYNC producer has its period)
        self.powered = True
        self.silent = False  # fault injection: transceiver dead (receives and sends nothing)
        self.nmt_state = NMT_INITIALISING
        self.state = DriveState.NOT_READY_TO_SWITCH_ON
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
        # CiA 301 communication: SYNC, PDOs (refreshed from the OD by _comm_changed)
        self._sync_cob_id = SYNC_COB_ID
        self._sync_period_ns = 0
        self._next_sync_ns: int | None = None  # the producer's next SYNC (None: not producing)
        self._rpdo: _Pdo | None = None
        self._tpdo: _Pdo | None = None
        self._rpdo_pending: list[tuple[int, bytes]] = []  # synchronous RPDOs not yet applied: (arrival, data)
        self._tpdo_syncs = 0  # SYNCs since the TPDO was created (every n-th sends)
        self._tpdo_last: bytes | None = None  # transmission type 0: what was sent last
        self.syncs_received = 0
        self.syncs_produced = 0
        self.tpdos_sent = 0
        self.rpdos_received = 0
        self.rpdo_length_errors = 0
        self.od = self._build_od()
        bus.attach(self.on_frame)
        self._boot()

    # --- object dictionary ---
    def _counts(self, value: float) -> int:
        """A position (velocity, acceleration) in the axis' unit as counts."""
        return int(round(value * self._scale))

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
        od.add_var(OdEntry(0x1005, 0, "COB-ID SYNC message", UNSIGNED32, "rw", SYNC_COB_ID,
                           on_write=self._on_sync_cob_id, after_write=self._comm_changed))
        od.add_var(OdEntry(0x1006, 0, "Communication cycle period", UNSIGNED32, "rw", self.cycle_period_us,
                           after_write=self._comm_changed))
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
        self._add_pdo(od, "rx", 0x1400, 0x1600, 0x200 + n, 0xFF, [0x60400010])  # CiA 402's RPDO1: controlword
        self._add_pdo(od, "tx", 0x1800, 0x1A00, 0x180 + n, 1, [0x60410010])  # CiA 402's TPDO1: statusword
        od.add_var(OdEntry(0x2100, 0, "Axis label", VISIBLE_STRING, "rw", self.label, max_length=32))
        od.add_var(OdEntry(0x603F, 0, "Error code", UNSIGNED16, "ro", 0, pdo="tx"))
        od.add_var(OdEntry(0x6040, 0, "Controlword", UNSIGNED16, "rw", 0, on_write=self._on_controlword, pdo="rx"))
        od.add_var(OdEntry(0x6041, 0, "Statusword", UNSIGNED16, "ro", 0, on_read=self.statusword, pdo="tx"))
        od.add_var(OdEntry(0x605A, 0, "Quick stop option code", INTEGER16, "rw", 2, 0, 8))
        od.add_var(OdEntry(0x6060, 0, "Modes of operation", INTEGER8, "rw", 0, on_write=self._on_mode, pdo="rx"))
        od.add_var(OdEntry(0x6061, 0, "Modes of operation display", INTEGER8, "ro", 0,
                           on_read=lambda: self.od[0x6060, 0].value, pdo="tx"))
        od.add_var(OdEntry(0x6062, 0, "Position demand value", INTEGER32, "ro", 0,
                           on_read=lambda: self._counts(self.axis.demand), pdo="tx"))
        od.add_var(OdEntry(0x6064, 0, "Position actual value", INTEGER32, "ro", 0,
                           on_read=lambda: self._counts(self.axis.encoder()), pdo="tx"))
        od.add_var(OdEntry(0x6065, 0, "Following error window", UNSIGNED32, "rw",
                           self._counts(s.following_error_window)))
        od.add_var(OdEntry(0x6066, 0, "Following error time out", UNSIGNED16, "rw", s.following_error_timeout_ms))
        od.add_var(OdEntry(0x6067, 0, "Position window", UNSIGNED32, "rw", self._counts(s.position_window)))
        od.add_var(OdEntry(0x6068, 0, "Position window time", UNSIGNED16, "rw", s.position_window_time_ms))
        od.add_var(OdEntry(0x606C, 0, "Velocity actual value", INTEGER32, "ro", 0,
                           on_read=lambda: self._counts(self.axis.velocity), pdo="tx"))
        od.add_var(OdEntry(0x607A, 0, "Target position", INTEGER32, "rw", self._counts(spec.start),
                           on_write=self._on_target, pdo="rx"))
        od.add_compound(0x607D, "Software position limit", "ARRAY", [
            OdEntry(0x607D, 0, "Highest sub-index supported", UNSIGNED8, "const", 2),
            OdEntry(0x607D, 1, "Min position limit", INTEGER32, "rw", self._counts(spec.travel_min)),
            OdEntry(0x607D, 2, "Max position limit", INTEGER32, "rw", self._counts(spec.travel_max)),
        ])
        max_v = self._counts(spec.max_velocity)
        od.add_var(OdEntry(0x607F, 0, "Max profile velocity", UNSIGNED32, "rw", max_v, 1, max_v))
        od.add_var(OdEntry(0x6081, 0, "Profile velocity", UNSIGNED32, "rw", self._counts(s.profile_velocity), 1,
                           i32_max))
        max_a = self._counts(spec.max_acceleration)
        od.add_var(OdEntry(0x6083, 0, "Profile acceleration", UNSIGNED32, "rw",
                           self._counts(s.profile_acceleration), 1, i32_max))
        od.add_var(OdEntry(0x6084, 0, "Profile deceleration", UNSIGNED32, "rw",
                           self._counts(s.profile_acceleration), 1, i32_max))
        od.add_var(OdEntry(0x6085, 0, "Quick stop deceleration", UNSIGNED32, "rw",
                           self._counts(s.quick_stop_deceleration), 1, i32_max))
        period_value, period_index = interpolation_time(s.interpolation_period_s)
        od.add_compound(0x60C2, "Interpolation time period", "RECORD", [
            OdEntry(0x60C2, 0, "Highest sub-index supported", UNSIGNED8, "const", 2),
            OdEntry(0x60C2, 1, "Interpolation time period value", UNSIGNED8, "rw", period_value),
            OdEntry(0x60C2, 2, "Interpolation time index", INTEGER8, "rw", period_index, -6, 0),  # 10^index s
        ])
        od.add_var(OdEntry(0x60C5, 0, "Max acceleration", UNSIGNED32, "ro", max_a))
        od.add_var(OdEntry(0x60F4, 0, "Following error actual value", INTEGER32, "ro", 0,
                           on_read=lambda: self._counts(self.axis.following_error), pdo="tx"))
        od.add_var(OdEntry(0x6502, 0, "Supported drive modes", UNSIGNED32, "ro", 0x00000081))  # pp, csp
        return od

    def _add_pdo(self, od: ObjectDictionary, direction: str, communication: int, mapping: int, can_id: int,
                 transmission_type: int, entries: list[int]) -> None:
        """A PDO's communication and mapping records (CiA 301), not existing at first (COB-ID bit 31), with the
        device profile's default mapping."""
        label = "RPDO1" if direction == "rx" else "TPDO1"
        cob_id = COB_ID_INVALID | can_id | (COB_ID_NO_RTR if direction == "tx" else 0)
        changed = self._comm_changed
        od.add_compound(communication, f"{label} communication parameter", "RECORD", [
            OdEntry(communication, 0, "Highest sub-index supported", UNSIGNED8, "const", 2),
            OdEntry(communication, 1, f"COB-ID used by {label}", UNSIGNED32, "rw", cob_id,
                    on_write=lambda v: self._on_pdo_cob_id(direction, int(v)), after_write=changed),
            OdEntry(communication, 2, "Transmission type", UNSIGNED8, "rw", transmission_type,
                    on_write=lambda v: self._on_transmission_type(direction, int(v)), after_write=changed),
        ])
        records = [OdEntry(mapping, 0, "Number of mapped application objects in PDO", UNSIGNED8, "rw", len(entries),
                           on_write=lambda v: self._on_mapping_count(direction, int(v)), after_write=changed)]
        for k in range(1, MAX_MAPPED + 1):
            default = entries[k - 1] if k <= len(entries) else 0
            records.append(OdEntry(mapping, k, f"Application object {k}", UNSIGNED32, "rw", default,
                                   on_write=lambda v: self._on_mapping_entry(direction, int(v)),
                                   after_write=changed))
        od.add_compound(mapping, f"{label} mapping parameter", "RECORD", records)

    def _clear_error_history(self) -> None:
        """Writing 0 to 0x1003:00 empties the pre-defined error field (CiA 301)."""
        for entry in self.od.objects[0x1003].entries.values():
            entry.value = 0

    def eds(self) -> str:
        return self.od.eds(f"TipTrack stage drive {self.label}", self.node_id, self.bus.bitrate)

    # --- CAN ---
    def _send(self, can_id: int, data: bytes) -> None:
        if self.silent or not self.powered:
            return
        self.bus.transmit(CanFrame(can_id, bytes(data)), self.on_frame, at_ns=self._now_ns)

    def on_frame(self, frame: CanFrame) -> None:
        if self.silent or not self.powered or frame.extended:
            return
        n = self.node_id
        can_id = frame.can_id
        if can_id == 0x000 and not frame.remote:
            self._on_nmt(frame.data)
        elif can_id == 0x600 + n and not frame.remote:
            if self.nmt_state in (NMT_PRE_OPERATIONAL, NMT_OPERATIONAL):
                self.sdo_requests += 1
                self._on_sdo(frame.data)
        elif can_id == 0x700 + n and frame.remote:
            self._send(0x700 + n, bytes([self._guard_toggle | self.nmt_state]))
            self._guard_toggle ^= 0x80
        elif can_id == self._sync_cob_id and not frame.remote:
            if self.nmt_state in (NMT_PRE_OPERATIONAL, NMT_OPERATIONAL):
                if frame.queued_ns is not None and frame.queued_ns > self._now_ns:
                    self._now_ns = frame.queued_ns  # a producer's SYNC in the world's step, before this node's
                self._on_sync()
        elif self.nmt_state == NMT_OPERATIONAL:
            rpdo, tpdo = self._rpdo, self._tpdo
            if rpdo is not None and can_id == rpdo.cob_id and not frame.remote:
                self._on_rpdo(rpdo, frame)
            elif tpdo is not None and can_id == tpdo.cob_id and frame.remote and tpdo.rtr:
                self._send_tpdo(tpdo)

    # --- NMT ---
    def _boot(self) -> None:
        """Power-on / reset node: application and communication objects to defaults, boot-up message."""
        self.od.reset(lambda index: True)
        self._reset_application()
        self._comm_changed()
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
        self._comm_changed()
        if bootup:
            self._send(0x700 + self.node_id, b"\x00")

    def _on_nmt(self, data: bytes) -> None:
        if len(data) < 2 or data[1] not in (0, self.node_id):
            return
        command = data[0]
        if command == 0x01:
            if self.nmt_state != NMT_OPERATIONAL:
                self._tpdo_syncs, self._tpdo_last = 0, None
                self._rpdo_pending.clear()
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
        self._comm_changed()

    def _on_heartbeat_time(self, value: Value) -> None:
        period_ms = int(value)
        self._next_heartbeat_ns = self._now_ns + period_ms * 1_000_000 if period_ms > 0 else None

    # --- SYNC and PDOs (CiA 301) ---
    def _comm_changed(self) -> None:
        """Take the SYNC and PDO objects' present values into use (after a write, a reset, an NMT change)."""
        od = getattr(self, "od", None)
        if od is None:  # while the dictionary is being built
            return
        sync = int(od[0x1005, 0].value)
        self._sync_cob_id = sync & 0x7FF
        period_ns = int(od[0x1006, 0].value) * 1000
        producing = bool(sync & SYNC_GENERATE) and period_ns > 0 and self.nmt_state in (NMT_PRE_OPERATIONAL,
                                                                                         NMT_OPERATIONAL)
        if not producing:
            self._next_sync_ns = None
        elif self._next_sync_ns is None or period_ns != self._sync_period_ns:
            self._next_sync_ns = (self._now_ns // period_ns + 1) * period_ns  # on the period's multiples
        self._sync_period_ns = period_ns
        self.bus.announce_sync(self, period_ns if self._next_sync_ns is not None else None)
        rpdo, tpdo = self._pdo(0x1400, 0x1600, "rx"), self._pdo(0x1800, 0x1A00, "tx")
        if tpdo is not None and (self._tpdo is None or self._tpdo.cob_id != tpdo.cob_id):
            self._tpdo_syncs, self._tpdo_last = 0, None  # a PDO created: its SYNCs count from here
        if rpdo is None:
            self._rpdo_pending.clear()
        self._rpdo, self._tpdo = rpdo, tpdo

    def _pdo(self, communication: int, mapping: int, direction: str) -> _Pdo | None:
        """A PDO as the node uses it, None while it does not exist."""
        cob = int(self.od[communication, 1].value)
        if cob & COB_ID_INVALID:
            return None
        count = int(self.od[mapping, 0].value)
        entries = []
        for k in range(1, count + 1):
            value = int(self.od[mapping, k].value)
            entries.append(self.od.entry(value >> 16, (value >> 8) & 0xFF))
        return _Pdo(cob & 0x7FF, True, direction == "tx" and not cob & COB_ID_NO_RTR,
                    int(self.od[communication, 2].value), entries, sum(e.bits for e in entries) // 8)

    def _records(self, direction: str) -> tuple[int, int]:
        return (0x1400, 0x1600) if direction == "rx" else (0x1800, 0x1A00)

    def _on_sync_cob_id(self, value: Value) -> None:
        v, current = int(value), int(self.od[0x1005, 0].value)
        if v & COB_ID_FRAME or v & 0x1FFFF800:
            raise SdoAbort(ABORT_RANGE)  # 11-bit CAN-IDs only
        if current & SYNC_GENERATE and (v ^ current) & 0x3FFFFFFF:
            raise SdoAbort(ABORT_RANGE)  # bits 0..29 cannot change while the node produces SYNC

    def _on_pdo_cob_id(self, direction: str, value: int) -> None:
        communication, _ = self._records(direction)
        current = int(self.od[communication, 1].value)
        if value & COB_ID_FRAME or value & 0x1FFFF800:
            raise SdoAbort(ABORT_RANGE)  # 11-bit CAN-IDs only
        if not value & COB_ID_INVALID:
            if not current & COB_ID_INVALID and (value ^ current) & 0x7FF:
                raise SdoAbort(ABORT_RANGE)  # the CAN-ID cannot change while the PDO exists
            if restricted_can_id(value & 0x7FF):
                raise SdoAbort(ABORT_RANGE)

    def _on_transmission_type(self, direction: str, value: int) -> None:
        allowed = value <= 240 or (direction == "rx" and value in (254, 255))
        if not allowed:
            raise SdoAbort(ABORT_RANGE)  # RTR-only (252, 253) and event-driven TPDOs (254, 255) are not supported

    def _mapping_editable(self, direction: str) -> tuple[int, int]:
        communication, mapping = self._records(direction)
        if not int(self.od[communication, 1].value) & COB_ID_INVALID:
            raise SdoAbort(ABORT_DEVICE_STATE)  # destroy the PDO first (COB-ID bit 31)
        return communication, mapping

    def _on_mapping_entry(self, direction: str, value: int) -> None:
        _, mapping = self._mapping_editable(direction)
        if int(self.od[mapping, 0].value) != 0:
            raise SdoAbort(ABORT_DEVICE_STATE)  # disable the mapping first (sub 0 = 0)
        if value == 0:
            return
        self._mapped_entry(direction, value)

    def _mapped_entry(self, direction: str, value: int) -> OdEntry:
        index, subindex, bits = value >> 16, (value >> 8) & 0xFF, value & 0xFF
        obj = self.od.objects.get(index)
        if obj is None or subindex not in obj.entries:
            raise SdoAbort(ABORT_NO_OBJECT)
        entry = obj.entries[subindex]
        readable = entry.access != "wo"
        writable = entry.access in ("rw", "wo")
        if direction not in entry.pdo or (direction == "tx" and not readable) or (direction == "rx" and not writable):
            raise SdoAbort(ABORT_NOT_MAPPABLE)
        if bits != entry.bits:
            raise SdoAbort(ABORT_NOT_MAPPABLE)  # whole objects only
        return entry

    def _on_mapping_count(self, direction: str, value: int) -> None:
        _, mapping = self._mapping_editable(direction)
        if value > MAX_MAPPED:
            raise SdoAbort(ABORT_MAPPING_LENGTH)
        bits = 0
        for k in range(1, value + 1):
            entry = int(self.od[mapping, k].value)
            if entry == 0:
                raise SdoAbort(ABORT_NOT_MAPPABLE)
            bits += self._mapped_entry(direction, entry).bits
        if bits > MAX_PDO_BITS:
            raise SdoAbort(ABORT_MAPPING_LENGTH)

    def _on_rpdo(self, rpdo: _Pdo, frame: CanFrame) -> None:
        data = bytes(frame.data)
        if len(data) < rpdo.length:
            self.rpdo_length_errors += 1  # CiA 301: not processed
            return
        self.rpdos_received += 1
        if rpdo.transmission_type <= 240:  # synchronous: at the next SYNC after it has arrived
            arrival = frame.t_ns if frame.t_ns is not None else self._now_ns
            self._rpdo_pending.append((arrival, data))
        else:
            self._apply_rpdo(rpdo, data)

    def _apply_rpdo(self, rpdo: _Pdo, data: bytes) -> None:
        offset = 0
        for entry in rpdo.entries:
            size = entry.bits // 8
            chunk, offset = data[offset:offset + size], offset + size
            if entry.index == 0x607A:  # a target by PDO is not refused: the set-point is clipped at the SYNC
                entry.value = struct.unpack(entry.dtype.fmt or "<i", chunk)[0]
                continue
            try:
                entry.write_bytes(chunk)
            except SdoAbort:
                pass  # a PDO has no answer: a value the object refuses is dropped

    def _tpdo_data(self, tpdo: _Pdo) -> bytes:
        return b"".join(entry.read_bytes() for entry in tpdo.entries)

    def _send_tpdo(self, tpdo: _Pdo, data: bytes | None = None) -> None:
        self._send(tpdo.cob_id, self._tpdo_data(tpdo) if data is None else data)
        self.tpdos_sent += 1

    def _on_sync(self) -> None:
        """A SYNC, now: the TPDO with what is latched now, then the synchronous RPDOs that have arrived, then (in
        cyclic synchronous position mode, enabled) the new set-point."""
        self.syncs_received += 1
        if self.nmt_state == NMT_OPERATIONAL:
            tpdo = self._tpdo
            if tpdo is not None:
                self._tpdo_syncs += 1
                if tpdo.transmission_type == 0:
                    data = self._tpdo_data(tpdo)
                    if data != self._tpdo_last:
                        self._send_tpdo(tpdo, data)
                        self._tpdo_last = data
                elif self._tpdo_syncs % tpdo.transmission_type == 0:
                    self._send_tpdo(tpdo)
            rpdo = self._rpdo
            if rpdo is not None and self._rpdo_pending:
                arrived = [p for p in self._rpdo_pending if p[0] <= self._now_ns]
                self._rpdo_pending = [p for p in self._rpdo_pending if p[0] > self._now_ns]
                for _, data in arrived:
                    self._apply_rpdo(rpdo, data)
        if (self.state is DriveState.OPERATION_ENABLED and not self._halted
                and int(self.od[0x6060, 0].value) == MODE_CYCLIC_SYNC_POSITION):
            self._csp_setpoint()

    def _interpolation_period_s(self) -> float:
        value, index = int(self.od[0x60C2, 1].value), int(self.od[0x60C2, 2].value)
        return value * 10.0**index

    def _csp_setpoint(self) -> None:
        low, high = int(self.od[0x607D, 1].value), int(self.od[0x607D, 2].value)
        target = int(self.od[0x607A, 0].value)
        self._internal_limit = not low <= target <= high
        target = min(max(target, low), high)
        period = self._interpolation_period_s()
        if period > 0:
            self.axis.command_interpolate(target / self._scale, period)

    def _produce_syncs(self) -> None:
        """The SYNCs due by now (the producer's; at most one per world step while the world steps on them)."""
        while self._next_sync_ns is not None and self._next_sync_ns <= self._now_ns:
            self._next_sync_ns += self._sync_period_ns
            self.syncs_produced += 1
            self._send(self._sync_cob_id, b"")
            self._on_sync()  # the producer consumes its own SYNC (the bus does not echo a frame to its sender)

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
    @property
    def mode(self) -> int:
        return int(self.od[0x6060, 0].value)

    def statusword(self) -> int:
        word = self.state.value | SW_REMOTE
        if self.state not in (DriveState.NOT_READY_TO_SWITCH_ON, DriveState.SWITCH_ON_DISABLED):
            word |= SW_VOLTAGE_ENABLED
        if self.state is DriveState.OPERATION_ENABLED or self.state is DriveState.QUICK_STOP_ACTIVE:
            if self.mode == MODE_CYCLIC_SYNC_POSITION:
                if self.state is DriveState.OPERATION_ENABLED and not self._halted:
                    word |= SW_FOLLOWS_SETPOINTS
            else:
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
                self.od[0x607A, 0].value = self._counts(self.axis.position)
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
                self.axis.command_stop(self.od[0x6085, 0].value / self._scale)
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
        if self.state is S.OPERATION_ENABLED:
            if self.mode == MODE_PROFILE_POSITION:
                self._profile_position_bits(cw, previous)
            elif self.mode == MODE_CYCLIC_SYNC_POSITION:
                self._cyclic_bits(cw)

    def _on_mode(self, value: Value) -> None:
        mode = int(value)
        if mode not in SUPPORTED_MODES:
            raise SdoAbort(ABORT_RANGE)
        if self.state is DriveState.OPERATION_ENABLED and self._moving:
            raise SdoAbort(ABORT_DEVICE_STATE)
        cyclic = MODE_CYCLIC_SYNC_POSITION
        if (mode == cyclic) != (self.mode == cyclic) and self.state in _POWERED:
            # the demand holds where it is; in cyclic synchronous mode the next SYNC's target moves it
            self.axis.command_hold()
            self._setpoint = self._buffered = None
            self._moving, self._target_reached, self._setpoint_ack = False, True, False
            self._halted = bool(self._controlword & CW_HALT)

    def _on_target(self, value: Value) -> None:
        limits = self.od.objects[0x607D].entries
        relative = bool(self._controlword & CW_RELATIVE) and self.mode != MODE_CYCLIC_SYNC_POSITION
        if not relative:
            if int(value) < int(limits[1].value):
                raise SdoAbort(ABORT_TOO_LOW)
            if int(value) > int(limits[2].value):
                raise SdoAbort(ABORT_TOO_HIGH)

    def _cyclic_bits(self, cw: int) -> None:
        """Halt (bit 8) in cyclic synchronous position mode: ramp to rest at 0x6084, set-points ignored until
        it is released."""
        halt = bool(cw & CW_HALT)
        if halt and not self._halted:
            self._halted = True
            self.axis.command_stop(self.od[0x6084, 0].value / self._scale)
        elif not halt and self._halted:
            self._halted = False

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
            self.axis.command_stop(self.od[0x6084, 0].value / self._scale)
        elif not halt and self._halted:
            self._halted = False
            if self._setpoint is not None and self._moving:
                self._start(self._setpoint)

    def _read_setpoint(self, cw: int) -> _Setpoint:
        od = self.od
        target = int(od[0x607A, 0].value)
        if cw & CW_RELATIVE:
            base = self._setpoint.target if self._setpoint is not None else self._counts(self.axis.demand)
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
        c = self._scale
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
            self.axis.command_stop(self.od[0x6085, 0].value / self._scale)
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
    @property
    def streaming(self) -> bool:
        """In cyclic synchronous position mode, enabled and OPERATIONAL: it takes a set-point at every SYNC."""
        return (self.state is DriveState.OPERATION_ENABLED and self.nmt_state == NMT_OPERATIONAL
                and self.mode == MODE_CYCLIC_SYNC_POSITION)

    @property
    def producing_sync(self) -> bool:
        return self._next_sync_ns is not None

    def max_step_ns(self) -> int | None:
        """The fine step while the drive moves, stops or reacts to a fault; enabled and holding still (its axis
        at rest, nothing commanded) it watches a following error that stays zero, so no limit. A heartbeat alone
        does not need the fine step (it is then sent once per step). While it produces SYNC, the step ends on its
        next SYNC; while it streams, on the next multiple of its interpolation period (the world steps on the
        SYNCs, whoever produces them)."""
        limits = []
        if self._next_sync_ns is not None:
            limits.append(max(1, self._next_sync_ns - self._now_ns))
        if self.streaming:
            period_ns = int(round(self._interpolation_period_s() * 1e9))
            if period_ns > 0:
                limits.append(period_ns - self._now_ns % period_ns)
        if limits:
            return min(limits)
        if self.state is DriveState.OPERATION_ENABLED:
            return None if not self._moving and self.axis.quiet else 0
        return None if self.state not in _STEPPED else 0

    def step(self, t_ns: int, dt_ns: int) -> None:
        self._now_ns = t_ns + dt_ns
        self._step_drive(dt_ns)
        if self._next_sync_ns is not None:
            self._produce_syncs()

    def _step_drive(self, dt_ns: int) -> None:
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
        error = abs(self._counts(self.axis.encoder()) - self._setpoint.target) if self._setpoint else 0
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
        error = abs(self._counts(self.axis.following_error))
        if error > int(self.od[0x6065, 0].value):
            self._following_ns += dt_ns
            self._following_error = True
            if self._following_ns > int(self.od[0x6066, 0].value) * 1_000_000:
                self.inject_fault(ERROR_FOLLOWING)
        else:
            self._following_ns = 0
            self._following_error = False
