"""The whole emulated station on one world: the serial bench (IMU on the rate table inside the chamber, each on
its pseudo-terminal), the XYZ stage (CiA 402 drives behind an slcan adapter), the emulated cameras, and the tool
itself (tool_motion.ToolMotion: its IMU is the bench's, mounted on the table, at the pivot or on the stage), all
stepped on one simulated clock, with one backdoor. The operator's hands (bench_hands.BenchHands) move the tool
and turn the IMU on its fixture when an operator prompt asks for it (the backdoor's ``operator`` op).

    station = EmulatedStation(EmulatedStationSpec(bench=SerialBenchConfig(speed=None)))
    endpoints = station.start()   # {"imu": "/dev/pts/4", ..., "stage": {"port": ..., "nodes": {...}}, "cameras": ...}
    station.backdoor.truth()      # the table, the chamber, the IMU's true errors, the stage, the endpoints
    station.stop()

The station factory (rig/tiptrack/station/factory.py) and ``tiptrack emulate`` build on this; drivers never import it.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from tiptrack.emulators.backdoor import Backdoor, BackdoorSocket
from tiptrack.emulators.bench_hands import BenchHands
from tiptrack.emulators.emulated_stage import EmulatedStage, StageEmulatorConfig
from tiptrack.emulators.serial_bench import SerialBench, SerialBenchConfig
from tiptrack.emulators.sim_clock import SimulatedClock
from tiptrack.emulators.tool_motion import ToolGeometry, ToolMotion, ToolMotionConfig
from tiptrack.emulators.world import World
from tiptrack.frames import StagePlacement


@dataclass(frozen=True)
class EmulatedStationSpec:
    bench: SerialBenchConfig = field(default_factory=SerialBenchConfig)  # its speed and step are the world's
    stage: StageEmulatorConfig | None = field(default_factory=StageEmulatorConfig)  # None: no stage
    cameras: bool = True  # serve the emulated cameras when the core supports them (see camera_support)
    geometry: Any = None  # the camera rig the cameras render (a _core.CameraRig); None: no cameras
    camera_interface: str = "auto"  # tiptrack.emulators.gige_cameras: "auto" | "gige" | "fake"
    camera_pacing: str = "world"  # tiptrack.emulators.gige_cameras: "world" | "wall" (docs/cameras.md, "Pacing")
    camera_fps: float = 20.0
    tool_serial: str = ""  # the label on the tool in the world (what the operator scans); "" = TT-<seed>
    placement: StagePlacement = field(default_factory=StagePlacement)  # the stage in the navigation frame
    divot_offset_stage_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  # the divot block on the carriage
    # a unit profile's cracked tip: the tool's true lever arm IMU -> tip (body axes) moved by this from as drawn
    tip_offset_change_m: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def seed(self) -> int:
        return int(self.bench.imu.seed)

    @property
    def label(self) -> str:
        return self.tool_serial or f"TT-{self.seed:06d}"


def camera_support() -> bool:
    """Whether the installed core has the emulated GigE cameras and the acquisition layer (the cameras work,
    rig/tiptrack/emulators/gige_cameras.py + core/.../emulated_gige_camera.hpp)."""
    try:
        from tiptrack import _core
    except ImportError:
        return False
    return all(hasattr(_core, name) for name in ("EmulatedCameraFeed", "EmulatedGigeCamera", "FrameRenderer",
                                                   "CameraSet"))


def _no_cameras() -> dict[str, Any]:
    return {"addresses": [], "netns": None}


class EmulatedStation:
    def __init__(self, spec: EmulatedStationSpec | None = None) -> None:
        self.spec = spec or EmulatedStationSpec()
        self.bench = SerialBench(self.spec.bench)
        self.world: World = self.bench.world
        self.clock: SimulatedClock = self.bench.clock
        self.stage = EmulatedStage(self.world, self.spec.stage) if self.spec.stage is not None else None
        slots = self.spec.bench.slots
        # the first slot's unit is the bench's IMU, in the station's tool: that slot's profile's tip change
        self.tool = self._tool(tip_change=slots[0].tip_offset_change_m if slots else self.spec.tip_offset_change_m)
        self.backdoor: Backdoor = self.bench.backdoor
        self.backdoor.stage = self.stage
        self.backdoor.tool = self.tool
        self.hands = BenchHands(self.world, self.bench.imu, self.tool, tool_serial=self.spec.label, seed=self.spec.seed)
        self.hands.fixture_imus = [u for u in self.bench.slot_imus.values() if u is not self.bench.imu]
        # a multi-slot fixture: every slot's unit is in a tool of its own (drawn from the unit's seed)
        tip_changes = {slot.name: slot.tip_offset_change_m for slot in slots}
        self.slot_tools: dict[str, ToolMotion] = {
            name: (self.tool if unit is self.bench.imu else self._tool(unit, int(unit.config.seed), tip_changes[name]))
            for name, unit in self.bench.slot_imus.items()}
        self.hands.slot_tools = {name: (self.bench.slot_imus[name], tool) for name, tool in self.slot_tools.items()}
        self.hands.slot_labels = {slot.name: slot.label or f"TT-{int(slot.imu.seed) % 1_000_000:06d}"
                                  for slot in self.spec.bench.slots}
        self.backdoor.hands = self.hands
        self.cameras: Any = None  # the emulated camera set, once the camera hook starts one
        self._camera_endpoint: dict[str, Any] = _no_cameras()
        self._stage_endpoint: dict[str, Any] | None = None
        self._socket: BackdoorSocket | None = None
        self._started = False

    def _tool(self, imu: Any = None, seed: int | None = None,
              tip_change: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> ToolMotion:
        """The tool in the world, built as drawn plus its own offsets (seeded), its IMU the bench's (or ``imu``, a
        slot's unit, with its ``seed``), on the table; its tip moved by ``tip_change`` (a cracked tip)."""
        imu = imu if imu is not None else self.bench.imu
        mount = imu.config.mount
        geometry = ToolGeometry.drawn(self.spec.seed if seed is None else seed)
        if any(tip_change):
            moved = np.add(geometry.tip_offset_b, tip_change)
            geometry = replace(geometry, tip_offset_b=tuple(float(v) for v in moved))  # type: ignore[arg-type]
        tool = ToolMotion(
            ToolMotionConfig(geometry=geometry, placement=self.spec.placement,
                             divot_offset_stage_m=self.spec.divot_offset_stage_m),
            table=self.bench.table, stage=self.stage.physics if self.stage is not None else None,
            platform_from_imu=np.asarray(mount.platform_from_imu, dtype=float),
            lever_arm_platform_m=np.asarray(mount.lever_arm_m, dtype=float), lock=self.world.lock)
        with self.world.lock:
            imu.attach_tool(tool)
        return tool

    # ------------------------------------------------------------------------------------------ life cycle
    def start(self) -> dict[str, Any]:
        """Open every endpoint, then start the world; returns the endpoints (see ``endpoints``)."""
        if self._started:
            return self.endpoints()
        try:
            if self.stage is not None:
                self._stage_endpoint = self.stage.start()
                assert self.stage.adapter.endpoint is not None
                self.backdoor.endpoints["stage"] = self.stage.adapter.endpoint
            self._camera_endpoint = self._start_cameras()
            self.bench.start()
        except BaseException:
            self.stop()
            raise
        self._started = True
        return self.endpoints()

    def _start_cameras(self) -> dict[str, Any]:
        # ---- CAMERA HOOK: the emulated GigE cameras (rig/tiptrack/emulators/gige_cameras.py) join the world here. They
        # render once something gives them the tool's pose (``station.cameras.pose_source``, e.g. the tool-on-
        # stage motion). Without the camera core, or without a rig, the station serves no cameras.
        if not self.spec.cameras or self.spec.geometry is None or not camera_support():
            return _no_cameras()
        from tiptrack.emulators.gige_cameras import EmulatedCameraSet

        self.cameras = EmulatedCameraSet(self.world, self.spec.geometry, fps=self.spec.camera_fps,
                                         interface=self.spec.camera_interface, pacing=self.spec.camera_pacing)
        served = self.cameras.start()
        self.backdoor.cameras = self.cameras
        self.hands.cameras = self.cameras  # they render the tool once it is moved into their view
        return {"addresses": list(served["addresses"]), "netns": served["netns"],
                "interface": served["interface"], "serial_numbers": list(served["serial_numbers"])}

    def stop(self) -> None:
        if self._socket is not None:
            self._socket.close()
            self._socket = None
        if self.cameras is not None:
            self.cameras.stop()
            self.cameras = None
            self.backdoor.cameras = None
            self.hands.cameras = None
        self.bench.stop()
        if self.stage is not None:
            self.stage.stop()
        self._started = False

    def __enter__(self) -> EmulatedStation:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # ------------------------------------------------------------------------------------------- endpoints
    def endpoints(self) -> dict[str, Any]:
        """The devices' transports: ``imu``, ``turntable``, ``chamber`` (and ``imu_gx1``) pty paths; ``stage``
        {"port", "interface", "bitrate", "nodes", "counts_per_m"} or None; ``cameras`` {"addresses", "netns"};
        ``backdoor`` {"unix_socket": path} once ``serve_backdoor`` was called."""
        out: dict[str, Any] = dict(self.bench.endpoints())
        out["stage"] = dict(self._stage_endpoint) if self._stage_endpoint is not None else None
        out["cameras"] = dict(self._camera_endpoint)
        out["backdoor"] = {"unix_socket": self._socket.path} if self._socket is not None else None
        return out

    def serve_backdoor(self, path: str) -> BackdoorSocket:
        """Serve the backdoor as JSON lines on a Unix socket at ``path`` (tiptrack.emulators.backdoor)."""
        if self._socket is None:
            self._socket = BackdoorSocket(self.backdoor, path)
        return self._socket
