"""CameraSet conformance (tiptrack.devices.interfaces.CameraSet): every camera-set driver, on the emulated
cameras' own transport, keeps the protocol's promises: one identity per camera, frame sets of one Mono8 frame per
camera within the skew bound, stamped in simulated time, counted in the statistics; a software trigger gives a
set; ``safe`` stops acquisition (twice); no frames within the deadline raise DeviceTimeout. The protocol has no
limits to refuse, so nothing here checks DeviceLimitError. The truth is the emulated feeds' counters
(``st.truth()["cameras"]["feeds"]``) and the served cameras' serial numbers.

The cameras render the tool only while it is in their view: the module puts it in the divot (the backdoor's
operator op, as a test may) before the first test. The software-trigger test comes last: after a software-trigger
acquisition on the emulated cameras, a later free run was seen to hand out first a set stamped before its start
(in two of three sequences tried, at no fixed point), which would make the free-run checks depend on the order.

Implementations: the Aravis driver as the emulated station opens it (``st.cameras``, AravisCameraSet: GigE
Vision on loopback in the station's network namespace).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest

from tiptrack.devices.errors import DeviceTimeout
from tiptrack.devices.interfaces import CameraSet, CameraStatistics, DeviceIdentity, FrameSet
from tiptrack.emulators.gige_cameras import ClearCameraFaults, DropFrames
from tiptrack.station.factory import Station as FactoryStation

pytestmark = pytest.mark.timeout(120)

FPS = 20.0


@dataclass(frozen=True)
class CamerasUnderTest:
    cameras: CameraSet
    station: FactoryStation
    serial_numbers: tuple[str, ...]  # the cameras served, in order
    max_skew_ns: int  # the set's configured skew bound


@contextmanager
def _aravis(station: FactoryStation) -> Iterator[CamerasUnderTest]:
    if station.cameras is None:
        pytest.skip("the emulated station serves no cameras here (no camera core, or no network namespace)")
    assert station.config.cameras is not None
    served = station.endpoints()["cameras"]
    yield CamerasUnderTest(station.cameras, station, tuple(served["serial_numbers"]),
                           int(round(station.config.cameras.max_skew_s * 1e9)))


IMPLEMENTATIONS = [pytest.param(_aravis, id="AravisCameraSet")]

# What each implementation is known not to meet, by test: the parameter is marked xfail (strict) in that test only.
DEVIATIONS: dict[str, dict[str, str]] = {
}


def _implementations(test: str) -> list[Any]:
    """IMPLEMENTATIONS, each marked xfail (strict, with its reason) where DEVIATIONS lists it for ``test``."""
    known = DEVIATIONS.get(test, {})
    marked = []
    for p in IMPLEMENTATIONS:
        xfail = [pytest.mark.xfail(strict=True, reason=known[p.id])] if p.id in known else []
        marked.append(pytest.param(*p.values, id=p.id, marks=[*p.marks, *xfail]))
    return marked


@pytest.fixture(scope="module", params=IMPLEMENTATIONS)
def opened(request: pytest.FixtureRequest, emulated_station: FactoryStation) -> Iterator[CamerasUnderTest]:
    factory: Callable[[FactoryStation], Any] = request.param
    reply = emulated_station.emulator.backdoor.operator("move_tool", {"place": "pivot"})  # type: ignore[union-attr]
    assert reply["answer"] == "done"
    with factory(emulated_station) as under_test:
        yield under_test


@pytest.fixture
def cameras(opened: CamerasUnderTest) -> Iterator[CamerasUnderTest]:
    """The implementation; afterwards the feeds are healthy again and acquisition stopped."""
    yield opened
    opened.station.inject("cameras", ClearCameraFaults())  # type: ignore[arg-type]
    opened.cameras.safe()


def _read_or_error(cameras: CameraSet, timeout_s: float) -> tuple[FrameSet | None, str]:
    """The next frame set, or None and the DeviceTimeout's text. The error is not raised on: its traceback would
    keep the driver's camera set alive until the interpreter exits (pytest keeps the last failure's), and
    releasing it after the emulated cameras are gone costs the core's GigE timeouts (14 s were measured)."""
    try:
        return cameras.read_frame_set(timeout_s=timeout_s), ""
    except DeviceTimeout as error:
        return None, str(error)


def _feeds(under_test: CamerasUnderTest) -> list[dict[str, Any]]:
    return list(under_test.station.truth()["cameras"]["feeds"])


# ------------------------------------------------------------------------------------------------ the tests
def test_is_a_camera_set_with_one_camera_identity_per_camera(cameras: CamerasUnderTest) -> None:
    assert isinstance(cameras.cameras, CameraSet)
    identities = cameras.cameras.identities()
    assert isinstance(identities, tuple) and len(identities) == len(cameras.serial_numbers)
    for identity in identities:
        assert isinstance(identity, DeviceIdentity)
        assert identity.kind == "camera" and identity.model
    assert tuple(i.serial_number for i in identities) == cameras.serial_numbers


def test_free_run_frame_sets_are_mono8_one_frame_per_camera_within_the_skew_bound(cameras: CamerasUnderTest) -> None:
    """Five sets at 20 fps: stamped in simulated time (none before acquisition started, none later than the
    station's clock), increasing by whole frame periods."""
    n = len(cameras.serial_numbers)
    started_ns = cameras.station.clock.now_ns()
    cameras.cameras.start(fps=FPS)
    sets = [cameras.cameras.read_frame_set(timeout_s=2.0) for _ in range(5)]
    now_ns = cameras.station.clock.now_ns()
    for frames in sets:
        assert isinstance(frames, FrameSet) and len(frames) == n
        assert frames.images.ndim == 3 and frames.images.shape[0] == n and frames.images.dtype == np.uint8
        assert frames.t_ns.shape == (n,) and frames.t_ns.dtype == np.int64
        assert frames.frame_id.shape == (n,)
        assert isinstance(frames.skew_ns, int)
        assert frames.skew_ns == int(frames.t_ns.max() - frames.t_ns.min()) <= cameras.max_skew_ns
        assert started_ns <= int(frames.t_ns.min()) and int(frames.t_ns.max()) <= now_ns
    starts = np.array([int(frames.t_ns.min()) for frames in sets])
    period_ns = 1e9 / FPS
    steps = np.diff(starts) / period_ns
    assert np.all(steps >= 1.0 - 1e-3) and np.allclose(steps, np.round(steps), atol=1e-3)


def test_statistics_count_the_frame_sets_and_each_cameras_frames(cameras: CamerasUnderTest) -> None:
    n = len(cameras.serial_numbers)
    cameras.cameras.start(fps=FPS)
    cameras.cameras.read_frame_set(timeout_s=2.0)
    before = cameras.cameras.statistics
    for _ in range(3):
        cameras.cameras.read_frame_set(timeout_s=2.0)
    after = cameras.cameras.statistics
    assert isinstance(after, CameraStatistics)
    for counters in (after.frames, after.dropped, after.incomplete, after.underruns):
        assert isinstance(counters, tuple) and len(counters) == n
    assert after.frame_sets - before.frame_sets == 3
    assert all(a - b >= 3 for a, b in zip(after.frames, before.frames))


def test_safe_stops_acquisition_and_can_be_called_twice(cameras: CamerasUnderTest) -> None:
    """Stopped: no camera sends a frame over a second of run time."""
    cameras.cameras.start(fps=FPS)
    cameras.cameras.read_frame_set(timeout_s=2.0)
    for _ in range(2):
        cameras.cameras.safe()
        cameras.station.clock.sleep(0.2)
        emitted = [feed["emitted"] for feed in _feeds(cameras)]
        cameras.station.clock.sleep(1.0)
        assert [feed["emitted"] for feed in _feeds(cameras)] == emitted


def test_no_frames_within_the_deadline_raise_device_timeout(cameras: CamerasUnderTest) -> None:
    cameras.cameras.start(fps=FPS)
    cameras.cameras.read_frame_set(timeout_s=2.0)
    cameras.station.inject("cameras", DropFrames(count=10**6))  # type: ignore[arg-type]
    with pytest.raises(DeviceTimeout):
        cameras.cameras.read_frame_set(timeout_s=0.5)


@pytest.mark.parametrize("opened", _implementations("test_a_software_trigger_gives_a_frame_set_exposed_at_the_trigger"),
                         indirect=True)
def test_a_software_trigger_gives_a_frame_set_exposed_at_the_trigger(cameras: CamerasUnderTest) -> None:
    """Two triggers, the first 0.1 s of run time after the start, the second at once after the first set: each
    gives one set, stamped no earlier than its trigger. (Run time is kept short while the emulated cameras wait
    for a trigger: the world then steps slowly, about 40 s of wall time for 1 s of run time was measured.)"""
    cameras.cameras.start(trigger="software")
    cameras.station.clock.sleep(0.1)
    stamps = []
    for _ in range(2):
        triggered_ns = cameras.station.clock.now_ns()
        cameras.cameras.software_trigger()
        frames, error = _read_or_error(cameras.cameras, timeout_s=0.3)  # one 5 ms exposure, sent at once
        assert frames is not None, f"no frame set after a software trigger: {error}"
        assert len(frames) == len(cameras.serial_numbers) and frames.skew_ns <= cameras.max_skew_ns
        assert int(frames.t_ns.min()) >= triggered_ns
        stamps.append(int(frames.t_ns.min()))
    assert stamps[1] > stamps[0]
