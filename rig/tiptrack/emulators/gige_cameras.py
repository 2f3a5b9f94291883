"""The emulated camera rig: one Aravis GigE Vision fake camera per rig camera, fed from the world's renderer.

At every camera frame instant t_k = k / fps of the simulated clock (once the clock has reached it), the
component renders each camera's image of the tool's markers with the C++ renderer (tiptrack._core
FrameRenderer, the rig's camera models and poses) for the tool pose at t_k, and publishes it to that camera's
feed (C++ EmulatedCameraFeed). ``fps`` is each camera's rate until a host configures one: then the camera's
frame instants follow the AcquisitionFrameRate the host set (read back from the camera every step), on that
rate's own grid k / rate, as a real free-running camera's would. The fake camera's fill-pattern callback (C++, on
Aravis' fake-camera thread) sends the oldest published frame, stamped t_k in ns, through GVSP: a host acquiring
through Aravis gets images timestamped in simulated time. See core/include/tiptrack/devices/emulated_gige_camera.hpp
and docs/cameras.md.

Pacing (``pacing``, docs/cameras.md "Pacing"): ``"world"`` (the default) has each fake camera's stream loop come
round every millisecond, so that a frame goes out as soon as the world has published it: as fast as the world
renders when it runs unpaced (speed None), at the speed factor when it is paced. ``"wall"`` sends at the host's
frame rate in wall time, whatever the world's speed (the fake camera's own pacing; the world then waits for it,
``backlogged``). Either way the host reads back the AcquisitionFrameRate it set, and the world renders on that
rate's grid. The in-process fallback is always paced in wall time.

Software trigger: a camera the host has set to TriggerSource Software publishes nothing on the free-run grid;
the world takes the host's TriggerSoftware (which lands in a register of the camera's own that only the world
consumes) at its first step after it, renders and publishes that camera's frame exposed at that world time, and
has the fake camera send it: a triggered set is exposed at the trigger. A hardware trigger line is configured
but never fires (Aravis' fake camera has no lines).

Transport (``start()`` returns the endpoints):

* ``interface="gige"``: GigE Vision on loopback, one address each. One camera serves 127.0.0.1 in the
  process' own namespace; more than one (or ``netns=True``) run in a private network namespace
  ``tiptrack-<pid>[-n]`` (``ip netns add``; lo up with 127.0.0.1 … 127.0.0.N), so that each can own UDP port
  3956 and Aravis' discovery lists them all: ``nsenter --net=/run/netns/tiptrack-<pid> arv-tool-0.8``.
* ``interface="fake"``: the explicit in-process fallback (no sockets, no namespace): the ids are
  ``fake:<serial>``, which only a host in this process can open (AravisCameraSet opens them as Aravis'
  in-process fake device fed from the same feeds). Lost packets cannot be emulated there.
* ``interface="auto"``: gige, or fake if a namespace cannot be made (not root, no ``ip``).

Faults (``inject``): ``DropFrames(count, camera)`` loses the next frames entirely on the wire (the host sees a
frame-counter gap), ``LosePackets(ratio, frames, camera)`` loses each GVSP packet of the next frames with
probability ``ratio`` (Aravis' fake camera's own "gvsp-lost-ratio"; the fake camera does not answer packet
resend requests, so the frames arrive incomplete), ``ClearCameraFaults()``. ``camera=None`` means all.

The tool pose comes from ``pose_source(t_s) -> (R_nav_body (n,3,3), p_nav_body (n,3))`` in the rig's
navigation frame; the body frame is the tool frame of the renderer (origin at the tip sphere's centre, +z up
the shaft). The world frame of the rig is T_world_nav = inverse(rig.T_nav_world).
"""

from __future__ import annotations

import os
import shutil
import subprocess
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from tiptrack import _core
from tiptrack.emulators.world import World

PoseSource = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]

_HISTORY = 64  # rendered frames kept for truth look-ups (per camera set)
_VELOCITY_STEP_S = 1e-3
# The world waits while an acquiring camera has this many frames published and not yet sent: under wall pacing
# the fake camera sends in wall time at the host's rate, so an unpaced world must not run ahead of it (a 5 fps
# acquisition, whose host waits up to 200 ms for a set, let the IMU line's hold lapse and the world overran the
# feeds by 1.6 s); under world pacing it bounds the world while a fake camera's thread waits for the CPU
BACKLOG_FRAMES = 2
PACINGS = ("world", "wall")  # the cameras' pacing (module docstring)


@dataclass(frozen=True)
class DropFrames:
    count: int = 1
    camera: int | None = None


@dataclass(frozen=True)
class LosePackets:
    ratio: float = 0.2
    frames: int = 1  # -1: until cleared
    camera: int | None = None


@dataclass(frozen=True)
class ClearCameraFaults:
    camera: int | None = None


CameraFault = DropFrames | LosePackets | ClearCameraFaults


def _check_pacing(pacing: str) -> None:
    if pacing not in PACINGS:
        raise ValueError(f"pacing must be one of {PACINGS}, got {pacing!r}")


def constant_pose_source(R_nav_body: np.ndarray, p_nav_body: np.ndarray) -> PoseSource:
    """A tool that does not move."""
    R = np.asarray(R_nav_body, dtype=float).reshape(3, 3)
    p = np.asarray(p_nav_body, dtype=float).reshape(3)

    def source(t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n = np.asarray(t_s).shape[0]
        return np.repeat(R[None], n, axis=0), np.repeat(p[None], n, axis=0)

    return source


def _pose_matrix(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


def _rotation_vector(R: np.ndarray) -> np.ndarray:
    """log map of a rotation matrix (rad)."""
    cos = np.clip((np.trace(R) - 1.0) * 0.5, -1.0, 1.0)
    angle = float(np.arccos(cos))
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if angle < 1e-9:
        return 0.5 * w
    return angle / (2.0 * np.sin(angle)) * w


def remove_orphaned_netns(directory: str = "/run/netns") -> list[str]:
    """Deletes the namespaces ``tiptrack-<pid>[-n]`` whose process is gone (a killed emulator cannot remove its
    own); a live process's namespace, or one whose pid was reused, is kept. Returns the deleted names."""
    removed: list[str] = []
    try:
        names = os.listdir(directory)
    except OSError:
        return removed
    for name in names:
        if not name.startswith("tiptrack-"):
            continue
        pid = name[len("tiptrack-"):].split("-")[0]
        if pid.isdigit() and not os.path.exists(f"/proc/{pid}"):
            _delete_netns(f"{directory}/{name}")
            if not os.path.exists(f"{directory}/{name}"):
                removed.append(name)
    return removed


def _make_netns(name_prefix: str, count: int) -> str:
    """Creates /run/netns/<name> with lo up and 127.0.0.1..count; returns the path (raises OSError). Namespaces
    left behind by killed emulators are removed first."""
    ip = shutil.which("ip")
    if ip is None:
        raise OSError("the 'ip' tool (iproute2) is not installed")
    remove_orphaned_netns()
    for suffix in [""] + [f"-{k}" for k in range(1, 50)]:
        name = name_prefix + suffix
        if not os.path.exists(f"/run/netns/{name}"):
            break
    else:
        raise OSError("no free network namespace name")
    result = subprocess.run([ip, "netns", "add", name], capture_output=True, text=True, timeout=10)
    if result.returncode != 0:
        raise OSError(f"ip netns add {name}: {result.stderr.strip()}")
    try:
        commands = [[ip, "-n", name, "link", "set", "lo", "up"]]
        commands += [[ip, "-n", name, "addr", "add", f"127.0.0.{k}/8", "dev", "lo"] for k in range(2, count + 1)]
        for command in commands:
            r = subprocess.run(command, capture_output=True, text=True, timeout=10)
            if r.returncode != 0:
                raise OSError(f"{' '.join(command)}: {r.stderr.strip()}")
    except BaseException:
        _delete_netns(f"/run/netns/{name}")
        raise
    return f"/run/netns/{name}"


def _delete_netns(path: str) -> None:
    ip = shutil.which("ip")
    if ip is not None and path.startswith("/run/netns/"):
        subprocess.run([ip, "netns", "del", os.path.basename(path)], capture_output=True, timeout=10)


class EmulatedCameraSet:
    """A world component (name ``cameras``) that renders the rig's frames on simulated time and serves them as
    GigE Vision cameras (or through the in-process fallback)."""

    name = "cameras"

    def __init__(
        self,
        world: World,
        rig: Any,
        fps: float = 20.0,
        pose_source: PoseSource | None = None,
        interface: str = "auto",
        netns: bool | None = None,
        render_options: Any = None,
        markers: list[dict[str, Any]] | None = None,
        serial_prefix: str = "TIPTRACK",
        stall_wait_s: float = 0.15,
        pacing: str = "world",
    ) -> None:
        if not fps > 0:
            raise ValueError(f"fps must be positive, got {fps!r}")
        if interface not in ("auto", "gige", "fake"):
            raise ValueError(f"interface must be 'auto', 'gige' or 'fake', got {interface!r}")
        _check_pacing(pacing)
        if len(rig) < 1:
            raise ValueError("the rig has no cameras")
        self.world = world
        self.rig = rig
        self.fps = float(fps)
        self.period_ns = int(round(1e9 / fps))
        self.pose_source = pose_source
        self.interface = interface
        self.use_netns = netns
        self.serials = [f"{serial_prefix}{i}" for i in range(len(rig))]
        self.stall_wait_s = stall_wait_s
        self._pacing = pacing
        self._options = render_options or _core.RenderOptions(noise_outside_rois=False, subframes=4, exposure_s=0.004)
        self._renderer = _core.FrameRenderer(self._options)
        self._scene = _core.RenderScene(markers=markers) if markers is not None else _core.RenderScene()
        self._T_world_nav = np.linalg.inv(np.asarray(rig.T_nav_world))
        self._feeds: list[Any] = []
        self._servers: list[Any] = []
        self._netns_path: str | None = None
        self._endpoints: dict[str, Any] | None = None
        self._next_ns: list[int] = []  # per camera: its next frame instant
        self._stepped_to_ns: int | None = None  # the end of the last step (where the next one starts)
        self._period_of: list[int] = []  # per camera: the frame period its grid is on
        self._was_acquiring: list[bool] = []
        self._history: OrderedDict[int, tuple[list[np.ndarray], np.ndarray]] = OrderedDict()
        # what a step rendered (camera, instant, image) and the software-triggered cameras to tell to send it,
        # handed to the cameras once the step has ended (``_release``, a world listener)
        self._frames_to_release: list[tuple[int, int, np.ndarray]] = []
        self._triggers_to_release: list[int] = []
        self._burst: tuple[int, set[int]] | None = None  # the last step's triggers: instant, cameras still to come
        self._running = False

    # --- life cycle ---
    def start(self) -> dict[str, Any]:
        """Creates the feeds and cameras, joins the world; returns {"addresses", "netns", "interface",
        "serial_numbers", "fps"}."""
        if self._endpoints is not None:
            return self._endpoints
        count = len(self.rig)
        self._feeds = [
            _core.EmulatedCameraFeed(self.rig.model(i).width, self.rig.model(i).height, queue_depth=8)
            for i in range(count)
        ]
        interface = self.interface
        addresses: list[str] = []
        if interface in ("auto", "gige"):
            try:
                want_netns = self.use_netns if self.use_netns is not None else count > 1
                if want_netns:
                    self._netns_path = _make_netns(f"tiptrack-{os.getpid()}", count)
                addresses = [f"127.0.0.{i + 1}" for i in range(count)]
                for i, (address, feed) in enumerate(zip(addresses, self._feeds)):
                    self._servers.append(
                        _core.EmulatedGigeCamera(address, self.serials[i], feed, self._netns_path or "",
                                                 self.stall_wait_s, self._pacing)
                    )
                interface = "gige"
            except (OSError, _core.CameraError):
                self._stop_servers()
                if self.interface == "gige":
                    raise
                interface = "fake"
        if interface == "fake":
            for serial, feed in zip(self.serials, self._feeds):
                _core.register_in_process_feed(serial, feed)
            addresses = [f"fake:{s}" for s in self.serials]
        with self.world.lock:
            first = -(-self.world.clock.now_ns() // self.period_ns) * self.period_ns  # first instant not in the past
            self._next_ns = [first] * count
            self._period_of = [self.period_ns] * count
            self._was_acquiring = [False] * count
            self._running = True
        self.world.add(self)
        self.world.add_listener(self._release)
        self.world.add_hold(self.backlogged)
        self.world.add_hold(self.sending)
        self._endpoints = {
            "addresses": addresses,
            "netns": self._netns_path,
            "interface": interface,
            "serial_numbers": list(self.serials),
            "fps": self.fps,
        }
        return self._endpoints

    @property
    def endpoints(self) -> dict[str, Any] | None:
        return self._endpoints

    @property
    def pacing(self) -> str:
        """``"world"`` or ``"wall"`` (the module docstring); settable at any time, it applies to the GigE cameras'
        next round."""
        return self._pacing

    @pacing.setter
    def pacing(self, pacing: str) -> None:
        _check_pacing(pacing)
        self._pacing = pacing
        for server in self._servers:
            server.pacing = pacing

    def stream_period_us(self, index: int) -> int | None:
        """The wall period (µs) camera ``index``'s fake camera sends at (its own frame-period register: 1000 under
        world pacing, the host's period under wall pacing); None on the in-process fallback."""
        return int(self._servers[index].stream_period_us) if self._servers else None

    def _stop_servers(self) -> None:
        for feed in self._feeds:
            feed.close()
        for server in self._servers:
            server.stop()
        self._servers = []
        if self._netns_path is not None:
            _delete_netns(self._netns_path)
            self._netns_path = None

    def stop(self) -> None:
        self.world.remove_listener(self._release)
        self.world.remove_hold(self.backlogged)
        self.world.remove_hold(self.sending)
        with self.world.lock:
            self._running = False
        if self._endpoints is not None and self._endpoints["interface"] == "fake":
            for serial in self.serials:
                _core.unregister_in_process_feed(serial)
        self._stop_servers()
        self._endpoints = None

    def __enter__(self) -> EmulatedCameraSet:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # --- physics ---
    def tool_pose_world(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """T_world_tool at t_s and the world velocity (m/s) and angular velocity (rad/s) about the tip
        (central differences over ±1 ms), for motion blur over the exposure."""
        assert self.pose_source is not None
        h = _VELOCITY_STEP_S
        R, p = self.pose_source(np.array([t_s, t_s - h, t_s + h]))
        T = [self._T_world_nav @ _pose_matrix(R[k], p[k]) for k in range(3)]
        velocity = (T[2][:3, 3] - T[1][:3, 3]) / (2 * h)
        omega = _rotation_vector(T[2][:3, :3] @ T[1][:3, :3].T) / (2 * h)
        return T[0], velocity, omega

    def marker_pixels(self, t_s: float) -> np.ndarray:
        """(N cameras, M markers, 2): each marker centre's projection at t_s through the rig's camera models
        (the truth the detectors are compared with)."""
        T_world_tool, _, _ = self.tool_pose_world(t_s)
        centres_tool = np.array([m["centre_tool"] for m in self._scene.markers], dtype=float)
        world = (T_world_tool[:3, :3] @ centres_tool.T).T + T_world_tool[:3, 3]
        return np.stack(
            [self.rig.model(i).project_world(world, self.rig.T_world_cam(i)) for i in range(len(self.rig))]
        )

    def rendered(self, t_ns: int) -> list[np.ndarray] | None:
        """The images rendered for the frame instant t_ns (the last few dozen are kept), or None."""
        with self.world.lock:
            entry = self._history.get(int(t_ns))
        return None if entry is None else entry[0]

    def max_step_ns(self) -> int | None:
        """The fine step while acquiring with a tool to render (frame sets as the frames fall due), and a step
        that ends on the next frame instant where the fine step would pass it (the stage's 4 ms SYNC steps do not
        fall on a 20 fps grid). So a frame instant is always a step's start, and the step that starts on it
        publishes its frames: a host whose clock has passed a set's instant knows that set exposed and on its way
        (the camera driver holds the world for it, AravisCameraSet.read_frame_set)."""
        if not (self._running and self.pose_source is not None):
            return None
        if self._stepped_to_ns is None or not self._next_ns:
            return 0
        to_next = min(self._next_ns) - self._stepped_to_ns
        return to_next if 0 < to_next < self.world.step_ns else 0

    def _host_setting(self, index: int) -> tuple[int, bool, str]:
        """Camera ``index`` as the host has set it: its frame period (the host's AcquisitionFrameRate once it has
        set one, else ``fps``), whether it acquires (AcquisitionStart) and its trigger ("free_run", "software" or
        "other"). For a GigE camera this is the world's read of the step (EmulatedGigeCamera.sync: a new
        acquisition discards what the feed still holds of the one before)."""
        if self._servers:
            rate, acquiring, trigger = self._servers[index].sync()
        elif self._endpoints is not None and self._endpoints["interface"] == "fake":
            serial = self.serials[index]
            rate, acquiring = float(_core.in_process_frame_rate_hz(serial)), bool(_core.in_process_acquiring(serial))
            trigger = str(_core.in_process_trigger(serial))
        else:
            rate, acquiring, trigger = 0.0, False, "free_run"
        return (int(round(1e9 / rate)) if rate > 0 else self.period_ns), bool(acquiring), str(trigger)

    def camera_period_ns(self, index: int) -> int:
        """Camera ``index``'s frame period: the host's AcquisitionFrameRate once it has set one, else ``fps``."""
        return self._host_setting(index)[0]

    def _take_software_trigger(self, index: int) -> bool:
        if self._servers:
            return bool(self._servers[index].take_software_trigger())
        return bool(_core.in_process_take_software_trigger(self.serials[index]))

    def backlogged(self) -> bool:
        """World hold: an acquiring camera has BACKLOG_FRAMES frames waiting to be sent (its emitter, paced in
        wall time at the host's rate, or waiting for a CPU, is behind the world)."""
        return any(acquiring and feed.queued >= BACKLOG_FRAMES
                   for acquiring, feed in zip(self._was_acquiring, self._feeds))

    def sending(self) -> bool:
        """World hold under world pacing: an acquiring GigE camera has a frame published and not yet taken by its
        fake camera (on the wire right after). So the frames a step published reach the host before the world
        steps on, as a serial line's output does (World, "settle"), instead of the world rendering the next ones
        while the fake cameras' threads wait for a CPU, and handing the host sets it has not waited for yet."""
        return self._pacing == "world" and bool(self._servers) and any(
            acquiring and feed.queued > 0 for acquiring, feed in zip(self._was_acquiring, self._feeds))

    def _regrid(self, t_ns: int, periods: list[int]) -> None:
        """A camera whose configured period changed continues on its new grid from the next instant after t_ns
        that is also after the frames it has already rendered."""
        for i, period in enumerate(periods):
            if period != self._period_of[i]:
                last = self._next_ns[i] - self._period_of[i]
                self._next_ns[i] = (max(last, t_ns - period) // period + 1) * period
                self._period_of[i] = period

    def step(self, t_ns: int, dt_ns: int) -> None:
        """Renders and publishes every free-running camera's frame instants up to the current time t_ns, and the
        frame of every software-triggered camera whose trigger has come, at t_ns."""
        self._stepped_to_ns = t_ns + dt_ns
        if not self._running:
            return
        settings = [self._host_setting(i) for i in range(len(self._next_ns))]
        self._regrid(t_ns, [period for period, _, _ in settings])
        if self.pose_source is None:
            # nothing to render: each next frame is the first instant still to come, so that a tool appearing
            # after hours of soak is rendered from then on, not from the hours of frame instants before it
            self._next_ns = [max(n, (t_ns // p + 1) * p) for n, p in zip(self._next_ns, self._period_of)]
            return
        acquiring = [on for _, on, _ in settings]
        for i, now in enumerate(acquiring):
            if self._was_acquiring[i] and not now:
                # a stopped camera sends nothing it exposed before: its unsent frames go, so that a restart
                # begins with new frames on every camera alike (the host stops them one after another)
                self._feeds[i].discard_queued()
            self._was_acquiring[i] = now
        free_running = [on and trigger == "free_run" for on, (_, _, trigger) in zip(acquiring, settings)]
        while min(self._next_ns) <= t_ns:
            instant_ns = min(self._next_ns)
            due = [i for i, n in enumerate(self._next_ns) if n == instant_ns]
            for i in due:
                self._next_ns[i] += self._period_of[i]
            # a camera that is not acquiring exposes nothing it would later send; a triggered one only at its
            # triggers (below)
            publish = [i for i in due if free_running[i]]
            if publish:
                self._publish(instant_ns, publish)
        self._expose_software_triggers(t_ns, [i for i, (_, on, trigger) in enumerate(settings)
                                              if on and trigger == "software"])

    def _expose_software_triggers(self, t_ns: int, software: list[int]) -> None:
        """Renders and publishes the frames of the software-triggered cameras (``software``, acquiring) whose
        trigger has come, and has their cameras send them.

        The instant the world takes a trigger at is the trigger's: the host triggers while it runs, when the world
        stands still, and the world steps again only once it waits. But a host that resumes while the world is
        still in a step (it has just had the set it waited for) may trigger some cameras before this step looks
        and the others after: those come at the next step. They belong to the same burst, so they are exposed at
        its instant (a set's frames are exposed together, within the world's step); a trigger one step later still
        is a new burst."""
        triggered = [i for i in software if self._take_software_trigger(i)]
        burst, self._burst = self._burst, None
        late = [i for i in triggered if burst is not None and i in burst[1]]
        if late and burst is not None:
            self._publish(burst[0], late)
        fresh = [i for i in triggered if i not in late]
        if fresh:
            self._publish(t_ns, fresh)
            missing = set(software) - set(fresh)
            if missing:
                self._burst = (t_ns, missing)
        for i in triggered:
            if self._servers:
                self._triggers_to_release.append(i)

    def _publish(self, instant_ns: int, cameras: list[int]) -> None:
        """Renders the rig's frames exposed at ``instant_ns`` (once per instant) and publishes those of
        ``cameras``."""
        entry = self._history.get(instant_ns)
        if entry is None:
            t_s = instant_ns * 1e-9
            T_world_tool, velocity, omega = self.tool_pose_world(t_s)
            self._scene.set_tool_pose(T_world_tool, velocity=velocity, angular_velocity=omega, t0=t_s)
            # the noise stream of a frame is keyed by its instant (in ms), whatever grid it is on
            images, _ = self._renderer.render_rig(self.rig, self._scene, t_s, instant_ns // 1_000_000)
            entry = (images, T_world_tool)
            self._history[instant_ns] = entry
            while len(self._history) > _HISTORY:
                self._history.popitem(last=False)
        for i in cameras:
            self._frames_to_release.append((i, instant_ns, entry[0][i]))

    def _release(self, now_ns: int) -> None:
        """World listener, after each step has advanced the clock: the step's frames go to their cameras (and a
        software-triggered camera is told to send). Handed over inside the step, a frame could reach the host
        before the step had ended, and the host's read then returned at the step's start on some runs and at its
        end on others (the run's time after it, its next sleep's end with it, depending on the scheduling): a
        step's frames are the host's once the step has ended."""
        frames, self._frames_to_release = self._frames_to_release, []
        triggers, self._triggers_to_release = self._triggers_to_release, []
        for i, instant_ns, image in frames:
            self._feeds[i].publish(instant_ns, image)
        for i in triggers:  # after its frame is in the feed, as the step published them
            self._servers[i].send_triggered_frame()

    # --- backdoor ---
    def inject(self, fault: CameraFault) -> None:
        cameras = range(len(self._feeds)) if fault.camera is None else [fault.camera]
        for i in cameras:
            feed = self._feeds[i]
            if isinstance(fault, DropFrames):
                feed.drop_frames(fault.count)
            elif isinstance(fault, LosePackets):
                if self._endpoints is not None and self._endpoints["interface"] == "fake":
                    raise ValueError("LosePackets needs the GigE transport (the in-process fake has no packets)")
                feed.lose_packets(fault.ratio, fault.frames)
            elif isinstance(fault, ClearCameraFaults):
                feed.clear_faults()
            else:
                raise TypeError(f"not a camera fault: {fault!r}")

    def truth(self) -> dict[str, Any]:
        """Feed counters per camera and the tool pose of the last rendered instant."""
        with self.world.lock:
            last = next(reversed(self._history.items()), None)
        return {
            "feeds": [feed.counters() for feed in self._feeds],
            "last_frame_t_ns": None if last is None else last[0],
            "T_world_tool": None if last is None else last[1][1].tolist(),
        }
