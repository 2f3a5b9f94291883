"""The emulated reference stage: the stage's physics in the world (the linear x, y, z axes and the rotary wrist
axes roll and pitch), one CiA 402 drive per axis on a CAN bus, and an slcan adapter on a pseudo-terminal, plus
the backdoor that reads truth and injects faults.

    stage = EmulatedStage(world)        # adds the physics and the drives to the world
    endpoint = stage.start()            # {"interface": "slcan", "port": "/dev/pts/N", "bitrate": 500000,
                                        #  "nodes": {"x": 1, ..., "pitch": 5}, "counts_per_m": 1e7,
                                        #  "axes": {"x": {"kind": "linear", "counts_per_m": 1e7}, ...}}
    ... python-can / canopen / tiptrack.devices.stage_canopen on endpoint["port"] ...
    stage.inject_drive_fault("y", 0x2310)
    stage.stop()

The drives stream in cyclic synchronous position mode with PDOs and SYNC (canopen_node402.py); while they do, the
world steps on the SYNCs and the adapter hands their frames to the host as the bus' timing allows
(slcan_adapter.py). The true stage carries the geometric errors drawn from the station's certificate
(stage_geometry.py; ``truth()`` reports them): they move what the wrist carries, never the encoders.

Every backdoor call takes ``world.lock``, so it lands between two physics steps. To put the stage behind the
station's socket backdoor, register ``stage.adapter.endpoint`` as its ``"stage"`` endpoint (byte faults and the
disconnect then work as for the serial devices); the drive faults are the methods below (and the backdoor's
``stage`` op). While a host's command is being answered the world's clock holds (tiptrack.emulators.line_hold).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tiptrack.emulators.canopen_node402 import AnyDriveSettings, DriveSettings, Node402, RotaryDriveSettings
from tiptrack.emulators.faults import ByteFault
from tiptrack.emulators.line_hold import line_busy
from tiptrack.emulators.slcan_adapter import SlcanAdapter, VirtualCanBus
from tiptrack.emulators.stage_physics import StagePhysics, StageSpec, wrist_axes
from tiptrack.emulators.world import DEFAULT_STEP_NS, World

def _default_node_ids() -> dict[str, int]:
    return {"x": 1, "y": 2, "z": 3, "roll": 4, "pitch": 5}


@dataclass(frozen=True)
class StageEmulatorConfig:
    """The emulated stage: its drives' node ids, the bus' bit rate, the physics (axes, noise seed, true geometry),
    the linear axes' drive settings (``drive``), the rotary ones' (``rotary_drive``) and any axis' own
    (``axis_drives``); the SYNC period the producing drive (``sync_producer_node``, default the first) has by
    default in 0x1006."""

    node_ids: dict[str, int] = field(default_factory=_default_node_ids)
    bitrate: int = 500_000  # a station that streams sets 1 Mbit/s (its file's stage.bitrate)
    physics: StageSpec = field(default_factory=lambda: StageSpec(axes=wrist_axes()))
    drive: DriveSettings = field(default_factory=DriveSettings)
    rotary_drive: RotaryDriveSettings = field(default_factory=RotaryDriveSettings)
    axis_drives: dict[str, AnyDriveSettings] = field(default_factory=dict)
    sync_period_s: float = 0.004  # the SYNC producer's default 0x1006 (the host sets it before it streams)
    sync_producer_node: int | None = None  # which drive has it (None: the first)

    def __post_init__(self) -> None:
        if set(self.node_ids) != set(self.physics.axes):
            raise ValueError(f"node ids {sorted(self.node_ids)} and physics axes {sorted(self.physics.axes)} differ")
        if len(set(self.node_ids.values())) != len(self.node_ids):
            raise ValueError(f"node ids must be distinct, got {self.node_ids}")
        unknown = set(self.axis_drives) - set(self.node_ids)
        if unknown:
            raise ValueError(f"drive settings for axes the stage lacks: {sorted(unknown)}")
        if self.sync_producer_node is not None and self.sync_producer_node not in self.node_ids.values():
            raise ValueError(f"the SYNC producer {self.sync_producer_node} is none of the nodes {self.node_ids}")
        if not self.sync_period_s > 0:
            raise ValueError(f"sync_period_s must be positive, got {self.sync_period_s!r}")

    @property
    def producer_node(self) -> int:
        return self.sync_producer_node or next(iter(self.node_ids.values()))

    def drive_settings(self, axis: str) -> AnyDriveSettings:
        if axis in self.axis_drives:
            return self.axis_drives[axis]
        return self.rotary_drive if self.physics.axes[axis].kind == "rotary" else self.drive


class EmulatedStage:
    def __init__(self, world: World, config: StageEmulatorConfig | None = None) -> None:
        self.world = world
        self.config = config or StageEmulatorConfig()
        self.physics = StagePhysics(self.config.physics)
        self.bus = VirtualCanBus(self.config.bitrate)
        with world.lock:
            world.add(self.physics)
            self.drives = {
                axis: world.add(Node402(node_id, self.physics.axis(axis), self.bus,
                                        self.config.drive_settings(axis), label=axis,
                                        cycle_period_us=self._cycle_period_us(node_id)))
                for axis, node_id in self.config.node_ids.items()
            }
        self.adapter = SlcanAdapter(self.bus, world.clock, lock=world.lock)
        world.add_listener(self.adapter.after_step)  # frames that waited for the clock go to the host
        self._hold = None

    def _cycle_period_us(self, node_id: int) -> int:
        return int(round(self.config.sync_period_s * 1e6)) if node_id == self.config.producer_node else 0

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
        self.world.remove_listener(self.adapter.after_step)
        self.adapter.stop()

    def endpoint(self) -> dict:
        """The adapter's port and bit rate, the drives' node ids, the linear drives' counts per metre and every
        axis' kind and scale."""
        axes: dict[str, dict[str, Any]] = {}
        for axis in self.config.node_ids:
            settings = self.config.drive_settings(axis)
            if isinstance(settings, RotaryDriveSettings):
                axes[axis] = {"kind": "rotary", "counts_per_rev": settings.counts_per_rev}
            else:
                axes[axis] = {"kind": "linear", "counts_per_m": settings.counts_per_m}
        return {"interface": "slcan", "port": self.adapter.port, "bitrate": self.config.bitrate,
                "nodes": dict(self.config.node_ids), "counts_per_m": self.config.drive.counts_per_m, "axes": axes}

    def eds(self, axis: str) -> str:
        """The drive's EDS file text (the same for every axis but the node id and label)."""
        return self.drives[axis].eds()

    # --- backdoor: truth ---
    def truth_m(self) -> dict[str, float]:
        """The linear axes' true positions (m)."""
        with self.world.lock:
            return self.physics.truth_m()

    def truth(self, placement: Any = None) -> dict[str, Any]:
        """The stage's truth now (JSON-able): every axis' true position (SI: m, rad; what a perfect encoder reads)
        and its servo's following error, the drawn geometric errors (with the certificate's nominal and sigma),
        the wrist's true pose in the stage frame (its centre and R_S_W) and, given the stage's true placement in
        nav (tiptrack.frames.StagePlacement), there too; and the streaming state (SYNCs produced and received,
        TPDOs sent, RPDOs received per drive)."""
        with self.world.lock:
            axes = self.physics.axes
            positions = self.physics.truth()
            motion = self.physics.geometry.motion({name: (np.array([a.position]), np.array([a.velocity]),
                                                          np.zeros(1)) for name, a in axes.items()})
            w0, r = motion.w0[0], motion.rotation.r[0]
            out: dict[str, Any] = {
                "position": positions,
                "kind": {name: a.kind for name, a in axes.items()},
                "following_error": {name: a.following_error for name, a in axes.items()},
                "geometry": self.physics.geometry.describe(),
                "wrist": {"centre_stage_m": w0.tolist(), "r_stage_wrist": r.tolist()},
                "encoder_latency_s": 0.0,  # the position actual is latched at the SYNC instant itself
                "streaming": {name: {"mode": drive.mode, "sync_producer": drive.producing_sync,
                                     "syncs_produced": drive.syncs_produced, "syncs_received": drive.syncs_received,
                                     "tpdos_sent": drive.tpdos_sent, "rpdos_received": drive.rpdos_received}
                              for name, drive in self.drives.items()},
            }
            if placement is not None:
                out["placement"] = {"origin_n": list(placement.origin_n),
                                    "r_nav_stage": [list(row) for row in placement.r_nav_stage]}
                out["wrist"]["centre_n"] = placement.to_nav(w0[None])[0].tolist()
                out["wrist"]["r_nav_wrist"] = (np.asarray(placement.r_nav_stage, dtype=float) @ r).tolist()
            return out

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
    each with one JSON line: ``truth`` (every axis' true position, SI), ``state AXIS``, ``fault AXIS CODE
    [persistent]``, ``clear AXIS``, ``jam AXIS``, ``silence AXIS``, ``unplug``, ``quit``. Ends on ``quit`` or end
    of input.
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
        "truth": lambda: stage.truth()["position"],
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
