"""An IMU endpoint that does not stream is not woken by every world step (a thread hand-over per step for nothing,
serial_bench's listener and the servers' ``wants_step_ticks``), and still answers a host for the clock's time."""

from __future__ import annotations

import numpy as np
import pytest

from tiptrack.devices.imu_gx1 import Gx1Imu, Gx1ImuConfig
from tiptrack.emulators.imu_physics import ImuErrorConfig, ImuPhysicsConfig
from tiptrack.emulators.serial_bench import SerialBench, SerialBenchConfig


@pytest.fixture
def bench():
    config = SerialBenchConfig(speed=25.0, imu=ImuPhysicsConfig(seed=11, errors=ImuErrorConfig(bias_drift=False)))
    with SerialBench(config) as running:
        yield running


def _wakes(bench: SerialBench, name: str) -> int:
    return bench.ports[name]._wakes_asked  # noqa: SLF001 - what the world asked of the endpoint thread


def test_idle_imu_endpoints_are_not_woken_by_the_world_steps_and_a_streaming_one_is(bench: SerialBench) -> None:
    before = {name: _wakes(bench, name) for name in ("imu", "imu_gx1")}
    start = bench.clock.now_ns()
    bench.clock.sleep(1.0)  # 20 fine steps of the paced world
    assert bench.clock.now_ns() - start >= 1_000_000_000
    assert {name: _wakes(bench, name) - before[name] for name in before} == {"imu": 0, "imu_gx1": 0}
    imu = Gx1Imu(Gx1ImuConfig(bench.endpoints()["imu_gx1"]), bench.clock)
    imu.open()
    try:
        # the answer is for now, though no tick took the samples since the stream's start (on_bytes takes them)
        truth = bench.backdoor.truth()["imu"]["sensor_temperature_c"]
        assert imu.temperature_c() == pytest.approx(truth, abs=0.02)
        streaming_from = _wakes(bench, "imu_gx1")
        imu.start_stream(100.0)
        batch = imu.read(50)
        assert _wakes(bench, "imu_gx1") - streaming_from >= 5  # a wake per step while it streams
        assert imu.statistics.missing_samples == 0
        np.testing.assert_allclose(batch.accel.mean(axis=0), [0.0, 0.0, -9.80665], atol=0.15)
    finally:
        imu.safe()
        imu.close()
