"""The serial half of the emulated station, assembled: one world with the rate table, the chamber and the IMU
mounted on the table inside it, and each device on its own pseudo-terminal in its own protocol.

    with SerialBench(SerialBenchConfig(speed=50)) as bench:
        bench.endpoints()  # {'imu': '/dev/pts/5', 'imu_gx1': '/dev/pts/6', 'turntable': ..., 'chamber': ...}
        bench.backdoor.inject('imu', GarbleBytes(skip=6))

Components are stepped in the order table, chamber, chamber controller, IMU, so that the IMU's batch for a step
sees the table's motion and the case temperature of that same step. The station factory (and ``tiptrack
emulate``) build on this; drivers never import it.

Every line holds the world's clock while a request is in flight (``hold_while_busy``, World.add_hold): bytes
from the host not yet read by the endpoint, or being answered, or an answer (or stream data) the host is still
reading. So a device answers at the simulated time its request arrived, and a stream never outruns a live
reader, even when the machine gives the endpoint and host threads little CPU. A host that stops reading
releases the hold after tiptrack.emulators.line_hold.OUTPUT_HOLD_S (its UART then overruns, as a real one).

**The MIP unit's packets** (``mip_release``). "sample": each data packet leaves at its own instant, as a real
unit's (one every 10 ms at 100 Hz): the stream limits the world's step to the time to its next packet, so the
world steps on every packet's instant and the endpoint writes that packet in that step. "step": the packets of
one world step leave together at its end (up to 25 at the long stream step), each with its own 0xD5 stamp,
which costs a fraction of the world steps. "auto" (the default) is "sample" while the clock is paced slowly
enough that a sample period lasts at least ``MIP_SAMPLE_WALL_NS`` (2 ms) of wall time (speed 5 or less at
100 Hz; ``tiptrack emulate`` serves third-party clients at speed 1), and "step" when it is paced faster or runs
unpaced: a world step with its hand-overs costs about 1.4 ms of wall time here, so per-packet steps would hold
a 100 Hz stream to about 7 times real time whatever the speed factor asks, while the host (the MIP driver) reads
the device time. Both give the same samples.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from tiptrack.emulators.backdoor import Backdoor
from tiptrack.emulators.chamber_physics import ChamberPhysics, ChamberSpec
from tiptrack.emulators.esp300_server import Esp300Server
from tiptrack.emulators.imu_gx1_server import Gx1DeviceConfig, Gx1ImuServer
from tiptrack.emulators.imu_mip_server import MipDeviceConfig, MipImuServer
from tiptrack.emulators.imu_physics import ImuPhysics, ImuPhysicsConfig
from tiptrack.emulators.line_hold import line_busy
from tiptrack.emulators.pty_endpoint import PtyEndpoint
from tiptrack.emulators.sim_clock import SimulatedClock
from tiptrack.emulators.turntable_geometry import TableGeometry
from tiptrack.emulators.turntable_physics import TableAxisSpec, TurntablePhysics
from tiptrack.emulators.watlow_f4_server import F4Controller, WatlowF4Server
from tiptrack.emulators.world import DEFAULT_STEP_NS, QUIET_STEP_NS, STREAM_STEP_NS, World


MIP_RELEASES = ("auto", "sample", "step")
MIP_SAMPLE_WALL_NS = 2_000_000  # "auto" releases per sample while a sample period lasts this long in wall time


def _default_axes() -> tuple[TableAxisSpec, ...]:
    return (
        TableAxisSpec(name="azimuth"),
        TableAxisSpec(name="tilt", travel_min_deg=-95.0, travel_max_deg=95.0),
    )


@dataclass(frozen=True)
class BenchSlot:
    """One slot of a multi-slot IMU fixture on the table: its name and its unit (seed, lever arm, profile)."""

    name: str
    imu: ImuPhysicsConfig
    label: str = ""  # the serial label on the slot's tool ("" = TT-<its seed>)
    # the slot's unit profile's cracked tip: its tool's true lever arm IMU -> tip (body axes) moved by this
    tip_offset_change_m: tuple[float, float, float] = (0.0, 0.0, 0.0)


def slot_endpoint(name: str) -> str:
    """The endpoint name of a slot's IMU (its pty; the backdoor's ``inject`` target), e.g. ``imu@2``."""
    return f"imu@{name}"


@dataclass(frozen=True)
class SerialBenchConfig:
    speed: float | None = 20.0  # simulated seconds per wall second; None = as fast as the machine goes
    step_ns: int = DEFAULT_STEP_NS
    # the world's long step while nothing moves or streams (World: "Long steps"); None = always step_ns
    quiet_step_ns: int | None = QUIET_STEP_NS
    imu: ImuPhysicsConfig = field(default_factory=ImuPhysicsConfig)
    mip: MipDeviceConfig = field(default_factory=MipDeviceConfig)
    gx1: Gx1DeviceConfig = field(default_factory=Gx1DeviceConfig)
    serve_gx1: bool = True
    table_axes: tuple[TableAxisSpec, ...] = field(default_factory=_default_axes)
    # the table's geometric errors (turntable_geometry.py): exact here; the station factory draws a station's own
    table_geometry: TableGeometry = field(default_factory=TableGeometry)
    chamber: ChamberSpec = field(default_factory=ChamberSpec)
    modbus_address: int = 1
    max_pending_bytes: int = 1 << 20
    # when the MIP unit's data packets leave (the module text): "sample", each at its own instant; "step", a
    # world step's packets together at its end; "auto", "sample" on a clock paced slowly enough, else "step"
    mip_release: str = "auto"
    # a multi-slot fixture: every slot's unit on the table, each its own MIP unit on its own pty (``imu@NAME``);
    # the first slot's unit is the bench's IMU (``imu``, and ``imu`` is ignored); () = the one ``imu``
    slots: tuple[BenchSlot, ...] = ()

    def __post_init__(self) -> None:
        if self.mip_release not in MIP_RELEASES:
            raise ValueError(f"mip_release must be one of {', '.join(MIP_RELEASES)}, got {self.mip_release!r}")


class SerialBench:
    def __init__(self, config: SerialBenchConfig = SerialBenchConfig()) -> None:
        self.config = config
        self.clock = SimulatedClock(speed=config.speed)
        self.world = World(self.clock, step_ns=config.step_ns, quiet_step_ns=config.quiet_step_ns)
        self.table = TurntablePhysics(axes=config.table_axes, geometry=config.table_geometry)
        self.chamber = ChamberPhysics(config.chamber)
        self.controller = F4Controller(self.chamber)
        self.imu = ImuPhysics(config.slots[0].imu if config.slots else config.imu, self.table, self.chamber)
        # every slot's unit (the first is ``imu``), each a component of its own after the table and chamber
        self.slot_imus: dict[str, ImuPhysics] = {}
        for index, slot in enumerate(config.slots):
            unit = self.imu if index == 0 else ImuPhysics(slot.imu, self.table, self.chamber)
            if index:
                unit.name = slot_endpoint(slot.name)
            self.slot_imus[slot.name] = unit
        for component in (self.table, self.chamber, self.controller, self.imu,
                          *[u for u in self.slot_imus.values() if u is not self.imu]):
            self.world.add(component)
        self.servers: dict[str, object] = {
            "imu": MipImuServer(self.imu, config.mip),
            "turntable": Esp300Server(self.world, self.table),
            "chamber": WatlowF4Server(self.world, self.controller, address=config.modbus_address),
        }
        if config.serve_gx1:
            self.servers["imu_gx1"] = Gx1ImuServer(self.imu, config.gx1)
        for slot in config.slots[1:]:
            self.servers[slot_endpoint(slot.name)] = MipImuServer(self.slot_imus[slot.name], config.mip)
        self.ports: dict[str, PtyEndpoint] = {
            name: PtyEndpoint(name, self.clock, server, max_pending=config.max_pending_bytes)  # type: ignore[arg-type]
            for name, server in self.servers.items()
        }
        for name, port in self.ports.items():
            if name in ("imu", "imu_gx1") or name.startswith("imu@"):
                # only a streaming unit needs its endpoint's tick after every step; an idle one takes what is
                # due when the host writes (wants_step_ticks), so no endpoint thread wakes for nothing
                self.world.add_listener(lambda _now, port=port, server=self.servers[name]:
                                        port.wake() if server.wants_step_ticks else None)
        for port in self.ports.values():
            self.hold_while_busy(port)
        for server in self.servers.values():
            if isinstance(server, MipImuServer) and self.mip_per_sample:  # each packet at its instant
                server.release_per_sample = True
                self.world.add_activity(lambda server=server: self._until_packet_ns(server))
            elif hasattr(server, "streaming"):  # a stream limits the step (World, "Longer steps")
                self.world.add_activity(lambda server=server: STREAM_STEP_NS if server.streaming else None)
        # the first slot's endpoint is the bench's ``imu`` under its slot name too (faults by slot)
        aliases = {slot_endpoint(config.slots[0].name): "imu"} if config.slots else {}
        self.backdoor = Backdoor(self.world, {**self.ports, **{a: self.ports[n] for a, n in aliases.items()}},
                                 {**self.servers, **{a: self.servers[n] for a, n in aliases.items()}},
                                 self.imu, self.table, self.chamber)
        self._aliases = aliases
        self._started = False

    @property
    def mip_per_sample(self) -> bool:
        """Whether the MIP unit's data packets leave at their own instants (``mip_release``; "auto": while a
        sample period lasts at least MIP_SAMPLE_WALL_NS of wall time at the speed factor)."""
        release, speed = self.config.mip_release, self.config.speed
        if release != "auto":
            return release == "sample"
        return speed is not None and self.imu.period_ns / speed >= MIP_SAMPLE_WALL_NS

    def _until_packet_ns(self, server: MipImuServer) -> int | None:
        """The MIP stream's limit on the world's step: the time to its next data packet, so that a step ends on
        each packet's instant (World, "Shorter steps"). A packet already due (its samples made, not yet sent;
        or, for an IMU on the stage, samples that trail the clock) asks for one base period."""
        now = self.clock.now_ns()
        due = server.next_packet_ns(now)
        if due is None:
            return None
        return due - now if due > now else self.imu.period_ns

    def hold_while_busy(self, endpoint: PtyEndpoint, count_output: bool = True) -> None:
        """Keep the world's clock still while a request to ``endpoint`` is in flight (see ``line_busy``)."""
        self.world.add_hold(line_busy(endpoint, count_output))

    def endpoints(self) -> dict[str, str]:
        out = {name: port.path for name, port in self.ports.items()}
        out.update({alias: self.ports[name].path for alias, name in self._aliases.items()})
        return out

    def start(self) -> SerialBench:
        if not self._started:
            for port in self.ports.values():
                port.start()
            self.world.start()
            self._started = True
        return self

    def stop(self) -> None:
        self.world.stop()
        for port in self.ports.values():
            port.stop()
        for name, server in self.servers.items():
            if name in ("imu", "imu_gx1") or name.startswith("imu@"):
                unit = self.imu if not name.startswith("imu@") else self.slot_imus[name[len("imu@"):]]
                unit.unsubscribe(server._queue)  # type: ignore[attr-defined]  # noqa: SLF001 - the bench owns both ends
        self._started = False

    def __enter__(self) -> SerialBench:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
