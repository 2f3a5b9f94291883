"""Camera sets through the C++ acquisition layer (``tiptrack._core.CameraSet``): Aravis (GigE Vision, USB3
Vision, the in-process fake) and V4L2.

The driver opens N cameras by address or id (for GigE cameras in a private network namespace, with the
namespace's path: the C++ side creates the camera's sockets and threads inside it), checks their identity,
configures Mono8, the exposure and either the free-run frame rate or a trigger (software, or the hardware
trigger line where the camera has one), and reads frame sets whose timestamps lie within ``max_skew_s`` of
each other (a set beyond the bound is refused, counted, and the cameras realigned).

Deadlines: every call has one in run time from the station's clock (``timeout_s``, default from the settings;
tiptrack.devices.deadline). The C++ reads wait in wall time, in slices, until the deadline expires.
Errors: the core's CameraError kinds map to DeviceDisconnected (not found, disconnected), DeviceTimeout,
DeviceProtocolError and DeviceRejected; no frame set within the deadline raises DeviceTimeout, or
DeviceProtocolError when incomplete buffers (lost GigE packets) arrived meanwhile and nothing complete.
Dropped frames (frame-counter gaps) are counted, not raised: the next complete set is returned.

Simulated time (docs/cameras.md, "The host's reads on simulated time"): a set that has already arrived is taken
outside ``Clock.waiting()``, so that reading it costs no run time (on the emulated station the world stands still
meanwhile, as for any host that runs). Only when none is there does the read wait, and in free run it tells the
clock when that wait is about to end (``ready``): once the run's time has passed the instant of the next frame
set (the last set's instant plus a frame period), that set has been exposed and is on its way, and the world
holds until it is read; a wait that then ends empty (frames lost) moves that instant to the present. So the run's
time at which a read returns is the world step that delivered its set, whatever the host's scheduling.

Wire trace (DEBUG on ``tiptrack.wire.cameras``): open, start (rate, trigger, exposure) and stop, and one line per
frame set (``frame set ids 41 41 at 12.345678901 s, skew 0.012 ms``). Errors are logged at WARNING where they are
raised.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from tiptrack import _core
from tiptrack.clock import Clock, WallClock
from tiptrack.devices.deadline import Deadline
from tiptrack.devices.errors import (
    DeviceDisconnected,
    DeviceError,
    DeviceProtocolError,
    DeviceRejected,
    DeviceTimeout,
)
from tiptrack.devices.interfaces import CameraStatistics, DeviceIdentity, FrameSet
from tiptrack.logs import logged, wire_logger

logger = logging.getLogger(__name__)

_TRIGGERS = ("free_run", "software", "hardware")
_READ_SLICE_S = 0.05
# wall time the read takes what has already arrived, outside Clock.waiting(): a frame set in the receive buffers
# comes out at once; the bound only matters when there is none (then the read waits, inside Clock.waiting())
_TAKE_S = 0.002
# wall time a frame set that is due (exposed, on its way: the read's ``ready``) may take to arrive before the read
# counts it lost and lets the world step on. Its GVSP packets cross loopback and Aravis' stream thread, which on a
# loaded machine (two runs and other work on two cores) waits for a CPU for longer than one read slice: with the
# slice (50 ms) as the bound, a late set was counted lost, the world stepped, and the run's time at the read's
# return (so every later exchange) depended on the host's load. A set the host knows to be lost (a camera's frame
# came incomplete, or the set was refused for skew) does not wait; after a set lost by this bound, the next ones in
# the same read wait one slice (a camera that has stopped sending costs this bound once per read, not per frame).
_DUE_SET_WAIT_S = 1.0


@dataclass(frozen=True)
class CameraSettings:
    fps: float = 20.0
    exposure_us: float = 5000.0
    max_skew_s: float = 0.001
    trigger_line: str = "Line0"
    # receive buffers per camera: the frames a camera holds while the host does something else (the tip
    # calibration reads the cameras only between its 0.5 s IMU chunks, a registration pose during its 1 s IMU
    # read). 48 is 2.4 s of frames at 20 fps, the highest rate the procedures acquire at: twice the longest such
    # wait. 8 lost 61 to 122 of the tip calibration's 1241 frame sets, and which ones depended on the host's
    # timing; 24 held 24 sets against the 20 a registration pose exposes during its IMU read, a margin of four
    buffer_count: int = 48
    timeout_s: float = 1.0  # default deadline of a call, run time
    start_timeout_s: float = 5.0  # configuring N cameras: ~0.25 s each on loopback (stream set-up)


def _known_losses(cameras: _core.CameraSet) -> tuple[int, ...]:
    """What tells the host a frame set will not come: each camera's incomplete and dropped frames and the frames
    that found no free receive buffer (underruns), the sets refused for skew and the frames discarded unmatched."""
    counters = cameras.counters()
    return (*(int(c["incomplete"]) + int(c["dropped"]) + int(c["underruns"]) for c in counters["cameras"]),
            int(counters["refused_for_skew"]), int(counters["discarded_frames"]))


def _mapped(error: Exception, device: str) -> DeviceError:
    """The typed error for a core CameraError (args: kind, device, message, code)."""
    if isinstance(error, _core.CameraError) and len(error.args) == 4:
        kind, where, message, code = error.args
        cls = {
            "not_found": DeviceDisconnected,
            "disconnected": DeviceDisconnected,
            "timeout": DeviceTimeout,
            "protocol": DeviceProtocolError,
        }.get(kind, DeviceRejected)
        return logged(logger, cls(f"camera {where}", str(message), code or None))
    return logged(logger, DeviceRejected(device, str(error)))


class AravisCameraSet:
    """A CameraSet (tiptrack.devices.interfaces) of Aravis cameras: ``ids`` are IP addresses, Aravis device ids,
    or ``fake:<serial>`` for the in-process fake device; ``netns`` is a network namespace path (the emulated
    station's, `nsenter --net=` style) or None."""

    def __init__(
        self,
        ids: Sequence[str],
        netns: str | None = None,
        settings: CameraSettings | None = None,
        clock: Clock | None = None,
        backend: str = "aravis",
    ) -> None:
        if not ids:
            raise ValueError("a camera set needs at least one camera id")
        if backend not in ("aravis", "v4l2"):
            raise ValueError(f"backend must be 'aravis' or 'v4l2', got {backend!r}")
        self.ids = tuple(ids)
        self.netns = netns
        self.settings = settings or CameraSettings()
        self.clock = clock or WallClock()
        self.backend = backend
        self._set: _core.CameraSet | None = None
        self._identities: tuple[DeviceIdentity, ...] = ()
        self._name = f"cameras {', '.join(self.ids)}"
        self.wire = wire_logger("cameras")
        self._period_ns: int | None = None  # the free-run frame period the cameras were started at (None: triggered)
        self._due_ns: int | None = None  # the instant of the next frame set in free run, once a set has come
        self._given_up_ns: int | None = None  # the instant of a set counted lost by the wall bound, until the next set

    # --- life cycle ---
    def open(self) -> AravisCameraSet:
        skew_ns = int(round(self.settings.max_skew_s * 1e9))
        try:
            if self.backend == "v4l2":
                self._set = _core.CameraSet.v4l2(list(self.ids), max_skew_ns=skew_ns)
            else:
                self._set = _core.CameraSet.aravis(list(self.ids), netns=self.netns or "", max_skew_ns=skew_ns)
        except _core.CameraError as error:
            raise _mapped(error, self._name) from error
        self.wire.debug("open %s (%s%s)", ", ".join(self.ids), self.backend,
                        f", netns {self.netns}" if self.netns else "")
        self._identities = tuple(
            DeviceIdentity(
                kind="camera",
                model=f"{d['vendor']} {d['model']}".strip(),
                firmware=d["firmware"],
                serial_number=d["serial_number"],
                port=d["id"] if not self.netns else f"{d['id']} (netns {self.netns})",
            )
            for d in self._set.identities()
        )
        return self

    def close(self) -> None:
        if self._set is not None:
            self._set.stop()
            self._set = None
            self.wire.debug("closed")

    def __enter__(self) -> AravisCameraSet:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        try:
            self.safe()
        finally:
            self.close()

    def _camera_set(self) -> _core.CameraSet:
        if self._set is None:
            raise logged(logger, DeviceDisconnected(self._name, "not open"))
        return self._set

    # --- the CameraSet interface ---
    def identities(self) -> tuple[DeviceIdentity, ...]:
        self._camera_set()
        return self._identities

    def image_size(self) -> tuple[int, int]:
        """(width, height) of camera 0."""
        d = self._camera_set().identities()[0]
        return int(d["width"]), int(d["height"])

    def has_trigger_line(self, camera: int, line: str | None = None) -> bool:
        return bool(self._camera_set().has_trigger_line(camera, line or self.settings.trigger_line))

    def start(self, fps: float | None = None, trigger: str = "free_run", timeout_s: float | None = None) -> None:
        if trigger not in _TRIGGERS:
            raise ValueError(f"trigger must be one of {_TRIGGERS}, got {trigger!r}")
        cameras = self._camera_set()
        deadline = Deadline(self.clock, timeout_s or self.settings.start_timeout_s)
        self.wire.debug("start %g fps, trigger %s, exposure %g us", float(fps or self.settings.fps), trigger,
                        self.settings.exposure_us)
        try:
            cameras.start(
                frame_rate_hz=float(fps or self.settings.fps),
                exposure_us=self.settings.exposure_us,
                trigger=trigger,
                trigger_line=self.settings.trigger_line,
                buffer_count=self.settings.buffer_count,
            )
        except _core.CameraError as error:
            raise _mapped(error, self._name) from error
        self._period_ns = int(round(1e9 / float(fps or self.settings.fps))) if trigger == "free_run" else None
        self._due_ns = self._given_up_ns = None
        if deadline.expired:  # the configuration itself is bounded by Aravis' GVCP timeouts
            cameras.stop()
            raise logged(logger, DeviceTimeout(self._name, f"start took longer than its {deadline.seconds} s deadline"))

    def software_trigger(self, timeout_s: float | None = None) -> None:
        self.wire.debug("software trigger")
        try:
            self._camera_set().software_trigger()
        except _core.CameraError as error:
            raise _mapped(error, self._name) from error

    def read_frame_set(self, timeout_s: float | None = None) -> FrameSet:
        cameras = self._camera_set()
        deadline = Deadline(self.clock, timeout_s or self.settings.timeout_s)
        incomplete_before = sum(c["incomplete"] for c in cameras.counters()["cameras"])
        try:
            got = cameras.read_frame_set(timeout_s=_TAKE_S)  # what is there already: no run time passes
        except _core.CameraError as error:
            raise _mapped(error, self._name) from error
        period = self._period_ns
        if got is None and period is not None and self._due_ns is None:
            self._due_ns = self.clock.now_ns()  # the first set after the start: exposed from now on
        due_since: float | None = None  # wall time the awaited set has been due since (None: not yet due)
        lost_by_wait = False
        while got is None:
            wait = min(_READ_SLICE_S, deadline.remaining())
            due = self._due_ns
            ready = None if period is None or due is None else (lambda: self.clock.now_ns() > due)
            held = ready is not None and ready()  # the world holds: the set is due, and is read in this slice
            if held and due_since is None:
                due_since, losses_before = time.monotonic(), _known_losses(cameras)
            try:
                with deadline.waiting(ready):
                    got = cameras.read_frame_set(timeout_s=wait)
            except _core.CameraError as error:
                raise _mapped(error, self._name) from error
            if got is None and held and due_since is not None:
                waited = time.monotonic() - due_since
                if lost_by_wait or waited >= _DUE_SET_WAIT_S or _known_losses(cameras) != losses_before:
                    if waited >= _DUE_SET_WAIT_S and not lost_by_wait:
                        lost_by_wait = True
                        # after a long stage move, the sets that found the buffers full: lost for good (a set only
                        # late, which comes after all, is the one to warn about, below)
                        logger.info("%s: the frame set due at %.3f s of run time did not come within %.1f s of wall "
                                    "time; counted lost, the read goes on with the next one", self._name,
                                    (due or 0) * 1e-9, _DUE_SET_WAIT_S)
                        self._given_up_ns = due
                    self._due_ns = self.clock.now_ns()  # it did not come (lost): the next one is still to be exposed
                    due_since = None
            if got is None and deadline.expired:
                break
        if got is not None:
            frames = FrameSet(
                images=got["images"], t_ns=got["t_ns"], frame_id=got["frame_id"], skew_ns=int(got["skew_ns"])
            )
            if period is not None:
                instant = int(np.median(np.asarray(frames.t_ns)))
                if self._given_up_ns is not None and instant <= self._given_up_ns:
                    # it was late, not lost: the run's time went on without it, which a host with more CPU
                    # would not have done (a same-seed run may differ from here)
                    logger.warning("%s: the frame set exposed at %.3f s of run time came after the read had counted "
                                   "it lost (over %.1f s of wall late); the run's time had gone on without it",
                                   self._name, instant * 1e-9, _DUE_SET_WAIT_S)
                self._given_up_ns = None
                self._due_ns = instant + period
            if self.wire.isEnabledFor(logging.DEBUG):
                first_ns = int(min(frames.t_ns))
                self.wire.debug("frame set ids %s at %d.%09d s, skew %.3f ms",
                                " ".join(str(i) for i in frames.frame_id), first_ns // 10**9, first_ns % 10**9,
                                frames.skew_ns * 1e-6)
            return frames
        incomplete = sum(c["incomplete"] for c in cameras.counters()["cameras"]) - incomplete_before
        if incomplete > 0:
            raise logged(logger, DeviceProtocolError(
                self._name, f"only incomplete frames within {deadline.seconds} s ({incomplete} buffers with lost packets)"
            ))
        raise logged(logger, DeviceTimeout(self._name, f"no complete frame set within {deadline.seconds} s"))

    @property
    def statistics(self) -> CameraStatistics:
        c = self._camera_set().counters()
        cams = c["cameras"]
        return CameraStatistics(
            frames=tuple(int(x["frames"]) for x in cams),
            dropped=tuple(int(x["dropped"]) for x in cams),
            incomplete=tuple(int(x["incomplete"]) for x in cams),
            underruns=tuple(int(x["underruns"]) for x in cams),
            frame_sets=int(c["frame_sets"]),
            refused_for_skew=int(c["refused_for_skew"]),
            discarded_frames=int(c["discarded_frames"]),
        )

    def stop(self) -> None:
        if self._set is not None:
            self._set.stop()
            self.wire.debug("stop")

    def safe(self) -> None:
        """Stop acquisition (the cameras' safe state)."""
        self.stop()
