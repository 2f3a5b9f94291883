"""The emulated reference XYZ stage: the stage's physics in the world, one CiA 402 drive per axis on a CAN bus,
and an slcan adapter on a pseudo-terminal, plus the backdoor that reads truth and injects faults.

    stage = EmulatedStage(world)        # adds the physics and the drives to the world
    endpoint = stage.start()            # {"interface": "slcan", "port": "/dev/pts/N", "bitrate": 500000,
                                        #  "nodes": {"x": 1, "y": 2, "z": 3}, "counts_per_m": 1e7}
    ... python-can / canopen / tiptrack.devices.stage_canopen on endpoint["port"] ...
    stage.inject_drive_fault("y", 0x2310)
    stage.stop()

Every backdoor call takes ``world.lock``, so it lands between two physics steps. To put the stage behind the
station's socket backdoor, register ``stage.adapter.endpoint`` as its ``"stage"`` endpoint (byte faults and the
disconnect then work as for the serial devices); the drive faults are the methods below (and the backdoor's
``stage`` op). While a host's command is being answered the world's clock holds (tiptrack.emulators.line_hold).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from tiptrack.emulators.canopen_node402 import DriveSettings, Node402
from tiptrack.emulators.faults import ByteFault
from tiptrack.emulators.line_hold import line_busy
from tiptrack.emulators.slcan_adapter import SlcanAdapter, VirtualCanBus
from tiptrack.emulators.stage_physics import StagePhysics, StageSpec
from tiptrack.emulators.world import DEFAULT_STEP_NS, World


@dataclass(frozen=True)
class StageEmulatorConfig:
    node_ids: dict[str, int] = field(default_factory=lambda: {"x": 1, "y": 2, "z": 3})
    bitrate: int = 500_000
    physics: StageSpec = field(default_factory=StageSpec)
    drive: DriveSettings = field(default_factory=DriveSettings)

    def __post_init__(self) -> None:
        if set(self.node_ids) != set(self.physics.axes):
            raise ValueError(f"node ids {sorted(self.node_ids)} and physics axes {sorted(self.physics.axes)} differ")
        if len(set(self.node_ids.values())) != len(self.node_ids):
            raise ValueError(f"node ids must be distinct, got {self.node_ids}")


class EmulatedStage:
    def __init__(self, world: World, config: StageEmulatorConfig | None = None) -> None:
        self.world = world
        self.config = config or StageEmulatorConfig()
        self.physics = StagePhysics(self.config.physics)
        self.bus = VirtualCanBus(self.config.bitrate)
        with world.lock:
            world.add(self.physics)
            self.drives = {
                axis: world.add(Node402(node_id, self.physics.axis(axis), self.bus, self.config.drive, label=axis))
                for axis, node_id in self.config.node_ids.items()
            }
        self.adapter = SlcanAdapter(self.bus, world.clock, lock=world.lock)
        self._hold = None

    def start(self) -> dict:
        """Open the adapter's pty; the world's clock then holds while a host's command is being answered."""
        if self.adapter.endpoint is None:
            self.adapter.start()
            assert self.adapter.endpoint is not None
            self._hold = line_busy(self.adapter.endpoint, count_output=True)
            self.world.add_hold(self._hold)
        return self.endpoint()

    def stop(self) -> None:
        hold = getattr(self, "_hold", None)
        if hold is not None:
            self.world.remove_hold(hold)
            self._hold = None
        self.adapter.stop()

    def endpoint(self) -> dict:
        return {"interface": "slcan", "port": self.adapter.port, "bitrate": self.config.bitrate,
                "nodes": dict(self.config.node_ids), "counts_per_m": self.config.drive.counts_per_m}

    def eds(self, axis: str) -> str:
        """The drive's EDS file text (the same for every axis but the node id and label)."""
        return self.drives[axis].eds()

    # --- backdoor: truth ---
    def truth_m(self) -> dict[str, float]:
        with self.world.lock:
            return self.physics.truth_m()

    def drive_state(self, axis: str) -> str:
        with self.world.lock:
            return self.drives[axis].state.name

    # --- backdoor: faults ---
    def inject_drive_fault(self, axis: str, code: int, persistent: bool = False) -> None:
        """A drive fault on the bus: EMCY with ``code``, fault reaction, FAULT state with 0x603F = code."""
        with self.world.lock:
            self.drives[axis].inject_fault(code, persistent)

    def clear_fault_cause(self, axis: str) -> None:
        with self.world.lock:
            self.drives[axis].clear_fault_cause()

    def jam(self, axis: str, jammed: bool = True) -> None:
        """Block the carriage mechanically (the drive then trips on following error, 0x8611)."""
        with self.world.lock:
            self.physics.axis(axis).jammed = jammed

    def force_sdo_abort(self, axis: str, index: int, code: int, count: int = 1) -> None:
        with self.world.lock:
            self.drives[axis].force_sdo_abort(index, code, count)

    def silence_node(self, axis: str, silent: bool = True) -> None:
        """The drive's CAN transceiver is dead: it neither answers nor sends heartbeats."""
        with self.world.lock:
            self.drives[axis].silent = silent

    def power_cycle_drive(self, axis: str) -> None:
        with self.world.lock:
            self.drives[axis].power_cycle()

    def cut_cable(self, cut: bool = True) -> None:
        """The CAN cable between the adapter and the drives: no frame is acknowledged either way."""
        with self.world.lock:
            self.bus.cable_connected = not cut

    def unplug_adapter(self) -> None:
        """Pull the adapter's USB plug: the host's serial port goes dead."""
        self.adapter.unplug()

    def inject_line_fault(self, fault: ByteFault) -> None:
        """A fault on the serial line between the adapter and the host (tiptrack.emulators.faults)."""
        endpoint = self.adapter.endpoint
        if endpoint is None:
            raise RuntimeError("the stage is not started")
        endpoint.faults.inject(fault)

    def drop_frames_to_host(self, frames: int) -> None:
        self.adapter.drop_to_host(frames)

    def garble_frames_to_host(self, frames: int) -> None:
        self.adapter.garble_to_host(frames)


def main(argv: list[str] | None = None) -> int:
    """Serve the emulated stage alone: ``python -m tiptrack.emulators.emulated_stage [--speed S]``.

    Prints the endpoint as one JSON line, then reads backdoor commands from stdin, one per line, and answers
    each with one JSON line: ``truth``, ``state AXIS``, ``fault AXIS CODE [persistent]``, ``clear AXIS``,
    ``jam AXIS``, ``silence AXIS``, ``unplug``, ``quit``. Ends on ``quit`` or end of input.
    """
    import argparse
    import json
    import sys

    from tiptrack.emulators.sim_clock import SimulatedClock

    parser = argparse.ArgumentParser(prog="python -m tiptrack.emulators.emulated_stage")
    parser.add_argument("--speed", type=float, default=1.0, help="simulated-time speed factor (default 1)")
    parser.add_argument("--step-ms", type=float, default=DEFAULT_STEP_NS / 1e6,
                        help=f"physics step, ms (default {DEFAULT_STEP_NS / 1e6:g})")
    args = parser.parse_args(argv)
    world = World(SimulatedClock(speed=args.speed), step_ns=int(round(args.step_ms * 1e6)))
    stage = EmulatedStage(world)
    print(json.dumps({"stage": stage.start()}), flush=True)
    world.start()
    commands = {
        "truth": lambda: stage.truth_m(),
        "state": lambda axis: stage.drive_state(axis),
        "fault": lambda axis, code, *flag: stage.inject_drive_fault(axis, int(code, 0), persistent=bool(flag)),
        "clear": lambda axis: stage.clear_fault_cause(axis),
        "jam": lambda axis: stage.jam(axis),
        "silence": lambda axis: stage.silence_node(axis),
        "unplug": lambda: stage.unplug_adapter(),
    }
    try:
        for line in sys.stdin:
            words = line.split()
            if not words:
                continue
            if words[0] == "quit":
                break
            try:
                result = commands[words[0]](*words[1:])
                print(json.dumps({"ok": result}), flush=True)
            except (KeyError, TypeError, ValueError) as error:
                print(json.dumps({"error": f"{line.strip()!r}: {error}"}), flush=True)
    finally:
        world.stop()
        stage.stop()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
