"""The emulated station's backdoor: read the truth, inject faults.

In process, :class:`Backdoor` is handed the world's parts. :class:`BackdoorSocket` serves the same calls as
JSON lines on a Unix socket (one request per line, one reply per line) for tools outside the process:

    {"op": "truth"}                                 -> {"ok": true, "truth": {...}}
    {"op": "inject", "endpoint": "imu", "fault": {"type": "GarbleBytes", "count": 1, "skip": 6}}
    {"op": "inject", "endpoint": "chamber", "fault": {"type": "ChamberStuck"}}
    {"op": "clear", "endpoint": "imu"}
    {"op": "stage", "call": "inject_drive_fault", "axis": "y", "code": 8976}   (see _STAGE_CALLS)

The stage's serial line is the endpoint ``"stage"`` (byte faults, Disconnect); its drive faults are the
``"stage"`` op's calls on the EmulatedStage.

Byte faults and disconnects go to the named endpoint, ``ErrorReply`` to its protocol server, chamber faults
to the chamber physics. The truth is read under the world's lock, so it is one consistent instant.
"""

from __future__ import annotations

import json
import os
import socket
import threading
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from tiptrack.emulators import faults as fault_types
from tiptrack.emulators.chamber_physics import ChamberPhysics
from tiptrack.emulators.imu_physics import ImuPhysics
from tiptrack.emulators.pty_endpoint import PtyEndpoint
from tiptrack.emulators.turntable_physics import TurntablePhysics
from tiptrack.emulators.world import World

_FAULTS = {
    name: getattr(fault_types, name)
    for name in ("DropBytes", "GarbleBytes", "DelayBytes", "Disconnect", "ErrorReply", "ChamberStuck", "ChamberOvershoot")
}


_STAGE_CALLS = {  # socket "stage" op: call -> the EmulatedStage method's keyword arguments
    "inject_drive_fault": ("axis", "code", "persistent"),
    "clear_fault_cause": ("axis",),
    "jam": ("axis", "jammed"),
    "silence_node": ("axis", "silent"),
    "power_cycle_drive": ("axis",),
    "force_sdo_abort": ("axis", "index", "code", "count"),
    "cut_cable": ("cut",),
    "drop_frames_to_host": ("frames",),
    "garble_frames_to_host": ("frames",),
}


@dataclass
class Backdoor:
    world: World
    endpoints: dict[str, PtyEndpoint] = field(default_factory=dict)
    servers: dict[str, Any] = field(default_factory=dict)  # endpoint name -> protocol handler with inject()
    imu: ImuPhysics | None = None
    table: TurntablePhysics | None = None
    chamber: ChamberPhysics | None = None
    stage: Any = None  # an EmulatedStage (tiptrack.emulators.emulated_stage), when the world has one
    cameras: Any = None  # an EmulatedCameraSet (tiptrack.emulators.gige_cameras), when the world has one

    # ------------------------------------------------------------------------------------------------ truth
    def truth(self) -> dict[str, Any]:
        with self.world.lock:
            now = self.world.clock.now_ns()
            out: dict[str, Any] = {"t_ns": now}
            if self.table is not None:
                axes = []
                for axis in self.table.axis:
                    state = axis.state(now * 1e-9)
                    axes.append({
                        "angle_deg": state.angle_deg,
                        "rate_dps": state.rate_dps,
                        "motor_on": axis.motor_on,
                        "done": axis.is_done(now * 1e-9),
                    })
                out["turntable"] = axes
            if self.chamber is not None:
                c = self.chamber
                out["chamber"] = {
                    "air_c": c.air_c,
                    "imu_case_c": c.case_c,
                    "setpoint_c": c.setpoint_c,
                    "peak_air_c": c.peak_air_c,
                    "stuck": c.stuck,
                    "damping_override": c.damping_override,
                }
            if self.imu is not None:
                imu = self.imu
                batch = imu.last_batch
                out["imu"] = {
                    "samples_generated": imu.samples_generated,
                    "sensor_temperature_c": float(imu.model.sensor_temperature_c),
                    "gyro_bias_rad_s": np.asarray(imu.model.true_gyro_bias).tolist(),
                    "accel_bias_m_s2": np.asarray(imu.model.true_accel_bias).tolist(),
                    "true_rate_rad_s": (batch.true_dtheta[-1] / batch.dt_s).tolist() if batch is not None else None,
                }
            if self.stage is not None:
                out["stage"] = {
                    "position_m": self.stage.truth_m(),
                    "drive_state": {axis: drive.state.name for axis, drive in self.stage.drives.items()},
                    "nmt_state": {axis: drive.nmt_state for axis, drive in self.stage.drives.items()},
                }
            if self.cameras is not None:
                out["cameras"] = self.cameras.truth()
            out["endpoints"] = {
                name: {
                    "path": e.path,
                    "connected": e.connected,
                    "overrun_bytes": e.overrun_bytes,
                    "faults": asdict(e.faults.counters),
                    "error": None if e.error is None else repr(e.error),
                }
                for name, e in self.endpoints.items()
            }
            return out

    # --------------------------------------------------------------------------------------------- faults
    def inject(self, endpoint: str, fault: fault_types.Fault) -> None:
        if endpoint == "cameras":  # DropFrames, LosePackets, ClearCameraFaults (tiptrack.emulators.gige_cameras)
            if self.cameras is None:
                raise KeyError("no cameras in this world")
            self.cameras.inject(fault)
            return
        if isinstance(fault, (fault_types.ChamberStuck, fault_types.ChamberOvershoot)):
            if self.chamber is None:
                raise KeyError("no chamber in this world")
            with self.world.lock:
                if isinstance(fault, fault_types.ChamberStuck):
                    self.chamber.stuck = fault.stuck
                else:
                    self.chamber.damping_override = fault.damping_ratio
            return
        if endpoint not in self.endpoints:
            raise KeyError(f"no endpoint {endpoint!r}; have {sorted(self.endpoints)}")
        if isinstance(fault, fault_types.ErrorReply):
            server = self.servers[endpoint]
            with self.world.lock:
                server.inject(fault)
            return
        target = self.endpoints[endpoint]
        if isinstance(fault, fault_types.Disconnect):
            target.disconnect()
            return
        target.faults.inject(fault)
        target.wake()

    def clear(self, endpoint: str) -> None:
        if endpoint not in self.endpoints:
            raise KeyError(f"no endpoint {endpoint!r}; have {sorted(self.endpoints)}")
        self.endpoints[endpoint].faults.clear()

    def stage_call(self, call: str, **arguments: Any) -> None:
        """A stage fault by name (``_STAGE_CALLS``), e.g.
        ``stage_call("inject_drive_fault", axis="y", code=0x2310)``."""
        if self.stage is None:
            raise KeyError("no stage in this world")
        if call not in _STAGE_CALLS:
            raise ValueError(f"unknown stage call {call!r}; known: {sorted(_STAGE_CALLS)}")
        unknown = set(arguments) - set(_STAGE_CALLS[call])
        if unknown:
            raise ValueError(f"stage call {call!r} takes {list(_STAGE_CALLS[call])}, not {sorted(unknown)}")
        getattr(self.stage, call)(**arguments)


_CAMERA_FAULTS = ("DropFrames", "LosePackets", "ClearCameraFaults")


def fault_from_json(spec: dict[str, Any]) -> fault_types.Fault:
    kind = spec.get("type")
    arguments = {k: v for k, v in spec.items() if k != "type"}
    if kind in _CAMERA_FAULTS:
        from tiptrack.emulators import gige_cameras

        return getattr(gige_cameras, kind)(**arguments)
    if kind not in _FAULTS:
        raise ValueError(f"unknown fault type {kind!r}; known: {sorted(_FAULTS) + list(_CAMERA_FAULTS)}")
    if "direction" in arguments:
        arguments["direction"] = fault_types.Direction(arguments["direction"])
    return _FAULTS[kind](**arguments)


class BackdoorSocket:
    """JSON-lines server for a Backdoor on a Unix socket path (one thread per client)."""

    def __init__(self, backdoor: Backdoor, path: str) -> None:
        self.backdoor = backdoor
        self.path = path
        if os.path.exists(path):
            os.unlink(path)
        self._server = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self._server.bind(path)
        self._server.listen(4)
        self._server.settimeout(0.2)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, name="tiptrack-backdoor", daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        while not self._stop.is_set():
            try:
                client, _ = self._server.accept()
            except (TimeoutError, OSError):
                continue
            threading.Thread(target=self._client, args=(client,), daemon=True).start()

    def _handle(self, request: dict[str, Any]) -> dict[str, Any]:
        op = request.get("op")
        if op == "truth":
            return {"ok": True, "truth": self.backdoor.truth()}
        if op == "inject":
            self.backdoor.inject(str(request.get("endpoint", "")), fault_from_json(dict(request["fault"])))
            return {"ok": True}
        if op == "clear":
            self.backdoor.clear(str(request["endpoint"]))
            return {"ok": True}
        if op == "stage":
            arguments = {k: v for k, v in request.items() if k not in ("op", "call")}
            self.backdoor.stage_call(str(request.get("call", "")), **arguments)
            return {"ok": True}
        raise ValueError(f"unknown op {op!r}")

    def _client(self, client: socket.socket) -> None:
        with client, client.makefile("rwb") as stream:
            for line in stream:
                try:
                    reply = self._handle(json.loads(line))
                except (ValueError, KeyError, TypeError) as error:
                    reply = {"ok": False, "error": str(error)}
                stream.write((json.dumps(reply) + "\n").encode())
                stream.flush()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._server.close()
        if os.path.exists(self.path):
            os.unlink(self.path)
