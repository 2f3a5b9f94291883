"""The emulated station's backdoor: read the truth, inject faults, carry out an operator's action, and serve the
world's clock to a host in another process.

In process, :class:`Backdoor` is handed the world's parts. :class:`BackdoorSocket` serves the same calls as
JSON lines on a Unix socket (one request per line, one reply per line) for tools outside the process:

    {"op": "truth"}                                 -> {"ok": true, "truth": {...}}
    {"op": "inject", "endpoint": "imu", "fault": {"type": "GarbleBytes", "count": 1, "skip": 6}}
    {"op": "inject", "endpoint": "chamber", "fault": {"type": "ChamberStuck"}}
    {"op": "clear", "endpoint": "imu"}
    {"op": "stage", "call": "inject_drive_fault", "axis": "y", "code": 8976}   (see _STAGE_CALLS)
    {"op": "operator", "action": "move_tool", "parameters": {"place": "pivot"}}  -> {"ok": true, "answer": "done"}
    {"op": "operator_behaviour", "action": "move_tool", "behaviour": "ignore", "count": 1}
    {"op": "block_truth", "blocked": true}          (tests: every truth read raises from now on)
    {"op": "clock", "call": "info" | "now" | "gate" | "enter_wait" | "leave_wait" | "sleep_until", "t_ns": ...}

The operator ops are the emulated operator's hands (bench_hands.BenchHands): the action is carried out in the
world and the answer returned (``abort``, or null when a test told the hands to ignore the action).

**The clock ops** give a host in another process the in-process host gate (sim_clock, "The host gate"): after
``gate`` the connection's server thread stands for the remote host, so the world holds while that host runs
(between its requests) and steps only while it is inside a device wait (``enter_wait`` ... ``leave_wait``) or
asleep (``sleep_until``, answered once the world has delivered that instant). Every clock reply carries ``t_ns``,
the simulated time, which a gated host's time cannot pass before its next wait. A connection that closes leaves
its waits and its gate (tiptrack.station.remote_clock is the client).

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
    tool: Any = None  # the tool in the world (tool_motion.ToolMotion)
    hands: Any = None  # the emulated operator's hands (bench_hands.BenchHands)
    truth_blocked: bool = False  # a test switch: every truth read raises TruthBlocked

    # ------------------------------------------------------------------------------------------------ truth
    def _check_truth(self) -> None:
        if self.truth_blocked:
            raise TruthBlocked("the emulator's truth is blocked (a test switch): a verdict must not read it")

    def truth(self) -> dict[str, Any]:
        self._check_truth()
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
                # the linear axes in metres, every axis in SI with its kind, the drawn geometric errors, the stage's
                # true placement in nav (the tool's world's) and the wrist's true pose (EmulatedStage.truth)
                placement = getattr(getattr(self.tool, "config", None), "placement", None)
                out["stage"] = {
                    "position_m": self.stage.truth_m(),
                    "drive_state": {axis: drive.state.name for axis, drive in self.stage.drives.items()},
                    "nmt_state": {axis: drive.nmt_state for axis, drive in self.stage.drives.items()},
                    **self.stage.truth(placement),
                }
            if self.cameras is not None:
                out["cameras"] = self.cameras.truth()
            if self.tool is not None:
                out["tool"] = self.tool.truth_now(now * 1e-9)
            if self.hands is not None:
                out["operator"] = {"tool_serial": self.hands.tool_serial, "actions": len(self.hands.log)}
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

    def tool_truth(self, t_s: np.ndarray) -> dict[str, Any]:
        """The tool's exact pose at the times ``t_s`` (tool_motion.ToolMotion.truth), for tests and benchmarks
        (how good the stage's encoders are as the reference: tiptrack_testing.reference_truth)."""
        self._check_truth()
        if self.tool is None:
            raise KeyError("no tool in this world")
        return self.tool.truth(t_s)

    # ------------------------------------------------------------------------------------------- operator
    def operator(self, action: str, parameters: dict[str, Any] | None = None) -> dict[str, Any]:
        """Carry out an operator prompt's action in the world (bench_hands.BenchHands.act)."""
        if self.hands is None:
            raise KeyError("no operator's hands in this world (a station without the tool)")
        return self.hands.act(action, parameters)

    def operator_behaviour(self, action: str, behaviour: str, count: int = 1) -> None:
        if self.hands is None:
            raise KeyError("no operator's hands in this world (a station without the tool)")
        self.hands.behave(action, behaviour, count)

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


class TruthBlocked(RuntimeError):
    """The truth was read while a test had blocked it."""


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


class _RemoteHost:
    """The clock ops of one backdoor connection, served on its own thread (see the module text)."""

    def __init__(self, clock: Any) -> None:
        self.clock = clock
        self.gated = False
        self.waits = 0

    def call(self, name: str, request: dict[str, Any]) -> dict[str, Any]:
        clock = self.clock
        if name == "info":
            return {"t_ns": clock.now_ns(), "speed": clock.speed, "closed": clock.closed}
        if name == "now":
            return {"t_ns": clock.now_ns(), "closed": clock.closed}
        if name == "gate":
            clock.gate(threading.current_thread())
            self.gated = True
        elif name == "enter_wait":
            clock.enter_wait()
            self.waits += 1
        elif name == "leave_wait":
            if self.waits:
                clock.leave_wait()
                self.waits -= 1
        elif name == "sleep_until":
            clock.wait_until_ns(int(request["t_ns"]))
        else:
            raise ValueError(f"unknown clock call {name!r}; known: info, now, gate, enter_wait, leave_wait, "
                             "sleep_until")
        return {"t_ns": clock.now_ns(), "closed": clock.closed}

    def leave(self) -> None:
        if self.waits:
            self.clock.leave_all_waits()
            self.waits = 0
        if self.gated:
            self.clock.ungate(threading.current_thread())
            self.gated = False


def dispatch(backdoor: Backdoor, request: dict[str, Any], host: _RemoteHost | None = None) -> dict[str, Any]:
    """One backdoor request (the module text lists them) -> its reply; clock ops need a ``host``."""
    op = request.get("op")
    if op == "truth":
        return {"ok": True, "truth": backdoor.truth()}
    if op == "inject":
        backdoor.inject(str(request.get("endpoint", "")), fault_from_json(dict(request["fault"])))
        return {"ok": True}
    if op == "clear":
        backdoor.clear(str(request["endpoint"]))
        return {"ok": True}
    if op == "stage":
        arguments = {k: v for k, v in request.items() if k not in ("op", "call")}
        backdoor.stage_call(str(request.get("call", "")), **arguments)
        return {"ok": True}
    if op == "operator":
        return {"ok": True, **backdoor.operator(str(request.get("action", "")), dict(request.get("parameters") or {}))}
    if op == "operator_behaviour":
        backdoor.operator_behaviour(str(request.get("action", "")), str(request.get("behaviour", "")),
                                    int(request.get("count", 1)))
        return {"ok": True}
    if op == "block_truth":
        backdoor.truth_blocked = bool(request.get("blocked", True))
        return {"ok": True}
    if op == "clock":
        if host is None:
            raise ValueError("clock ops are served on the backdoor socket only")
        return {"ok": True, **host.call(str(request.get("call", "")), request)}
    raise ValueError(f"unknown op {op!r}")


class InProcessChannel:
    """The backdoor's requests in process (the same dispatch as the socket's, without the clock ops): what the
    emulated operator talks to on the in-process emulated station."""

    def __init__(self, backdoor: Backdoor) -> None:
        self.backdoor = backdoor

    def request(self, request: dict[str, Any]) -> dict[str, Any]:
        try:
            return dispatch(self.backdoor, request)
        except (ValueError, KeyError, TypeError, TruthBlocked) as error:
            return {"ok": False, "error": f"{type(error).__name__}: {error}"}

    def close(self) -> None:
        return None


class BackdoorSocket:
    """JSON-lines server for a Backdoor on a Unix socket path (one thread per client)."""

    def __init__(self, backdoor: Backdoor, path: str) -> None:
        self.backdoor = backdoor
        self.path = path
        if os.path.exists(path):
            os.unlink(path)
        self._server = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self._server.bind(path)
        self._server.listen(16)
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

    def _client(self, client: socket.socket) -> None:
        host = _RemoteHost(self.backdoor.world.clock)
        try:
            with client, client.makefile("rwb") as stream:
                for line in stream:
                    try:
                        reply = dispatch(self.backdoor, json.loads(line), host)
                    except (ValueError, KeyError, TypeError, TruthBlocked) as error:
                        reply = {"ok": False, "error": f"{type(error).__name__}: {error}"}
                    stream.write((json.dumps(reply) + "\n").encode())
                    stream.flush()
        except OSError:
            pass  # the client went away
        finally:
            host.leave()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._server.close()
        if os.path.exists(self.path):
            os.unlink(self.path)
