"""Seeded emulation is deterministic through the camera phases: two emulated stations of one seed, each running
the same small registration (four poses after long stage moves, 12 frame sets a pose), give the same figures to
the last bit (docs/cameras.md, "The host's reads on simulated time"). The driver's part is proved fast in
rig/tests/test_camera_reads_on_simulated_time.py; this is the end to end check, two station start-ups and about
25 s of run time (40 s of wall on a quiet machine, 190 s on a loaded one), so it is marked slow. On the code before
the fixes it failed (20 of 27 figures differed, one try). The full registration's pair is measured in
docs/benchmarks.md.

The second test runs the two at once, in two processes beside a busy loop, so that they share the cores as the
browser's run and ``tiptrack run`` did: a frame set late by more than the camera driver's read slice used to be
counted lost there, and the world stepped once more in one of the runs (docs/cameras.md, "Two runs that share the
cores"). It takes the whole registration, about 150 s of wall; on the old driver it failed (21 of 27 figures
differed, one try), on the fixed one it passed.
"""

from __future__ import annotations

import multiprocessing
import subprocess
import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace

import pytest

from tiptrack.procedures.imu_calibration_model import ImuCalibration
from tiptrack.procedures.registration import RegistrationConfig, run_registration
from tiptrack.station.factory import open_station

pytestmark = [pytest.mark.timeout(900), pytest.mark.slow]

SEED = 3
# corners far apart, so that every pose follows a long move and finds the receive buffers full
SMALL = RegistrationConfig(carriage_points_m=((0.09, 0.09, 0.10), (0.21, 0.21, 0.20), (0.09, 0.21, 0.10),
                                              (0.21, 0.09, 0.20)),
                           poses_per_point=1, pilot_frames=12, min_frames=12, max_frames=12)


def _figures(base: RegistrationConfig = SMALL) -> dict[str, object]:
    with open_station("emulated", seed=SEED) as st:
        config = replace(base, imu_calibration=ImuCalibration.from_core(st.emulator.bench.imu.parameters))
        result = run_registration(st, config, lambda fraction, message: None)
        figures = {m["name"]: m["value"] for m in result.to_record() if not m["name"].endswith("wall_time")}
        figures["run_time_ns"] = st.clock.now_ns()
    return figures


def test_two_runs_of_one_seed_give_the_same_registration_to_the_last_bit() -> None:
    first, second = _figures(), _figures()
    differ = sorted(name for name in first if first[name] != second.get(name))
    assert not differ, f"{len(differ)} of {len(first)} figures differ: " + ", ".join(
        f"{name} {first[name]!r} / {second[name]!r}" for name in differ[:6])


def test_two_runs_of_one_seed_at_once_sharing_the_cores_give_the_same_registration() -> None:
    busy = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")) as pool:
            # the whole registration (18 poses, about 55 frame sets each): the small one gave no late set on the
            # old driver in two tries, the whole one parted in 4 of 5 runs beside another
            futures = [pool.submit(_figures, RegistrationConfig()) for _ in range(2)]
            first, second = (future.result() for future in futures)
    finally:
        busy.kill()
        busy.wait()
    differ = sorted(name for name in first if first[name] != second.get(name))
    assert not differ, f"{len(differ)} of {len(first)} figures differ between the two runs at once: {differ}"
