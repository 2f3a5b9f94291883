"""The IMU's sensor temperature through its own protocol, on its one port: the MIP driver
(rig/tiptrack/devices/imu_mip.py) against the emulated MIP unit (rig/tiptrack/emulators/imu_mip_server.py) on its
pseudo-terminal, field 0x14 in the stream and Poll IMU Message when idle; and the 3DM-GX1 driver, which cannot
tell the temperature while it streams.

The truth is the emulated unit's own per-sample sensor temperature (``ImuSampleBatch.temperature_c``, taken from
a subscription to the world's IMU physics) and ``backdoor.truth()["imu"]["sensor_temperature_c"]``. The wire
carries f32, so the driver's value is the truth rounded to f32: equal to ``float32(truth)``, or for a decimated
packet's mean within one f32 spacing of it. The chamber here is a fast one (a 20 s air loop and a 10 s case
lag) so that its set point reaches the sensor (the spec's 120 s die lag) within a minute of simulated time.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from tiptrack.devices import mip_codec as mip
from tiptrack.devices.errors import DeviceRejected
from tiptrack.devices.imu_gx1 import Gx1Imu, Gx1ImuConfig
from tiptrack.devices.imu_mip import DEFAULT_FIELDS, MipImu, MipImuConfig
from tiptrack.devices.watlow_f4 import WatlowF4Chamber, WatlowF4Config
from tiptrack.emulators.chamber_physics import ChamberSpec
from tiptrack.emulators.imu_mip_server import MipImuServer
from tiptrack.emulators.imu_physics import ImuPhysicsConfig, ImuSampleBatch, SampleQueue
from tiptrack.emulators.serial_bench import SerialBench, SerialBenchConfig

pytestmark = pytest.mark.timeout(120)

FAST_CHAMBER = ChamberSpec(natural_period_s=20.0, case_time_constant_s=10.0, max_heating_c_per_min=60.0)
AMBIENT_C = FAST_CHAMBER.ambient_c
WARM_C = AMBIENT_C + 5.0


@pytest.fixture
def bench() -> Iterator[SerialBench]:
    """The serial bench as fast as the machine goes, the test's thread gated (the world holds while it runs
    outside a device wait, so the truth read right after a call is the truth of that call's instant)."""
    config = SerialBenchConfig(speed=None, step_ns=250_000_000, chamber=FAST_CHAMBER, imu=ImuPhysicsConfig(seed=3))
    running = SerialBench(config)
    running.clock.gate()
    running.start()
    try:
        yield running
    finally:
        running.stop()
        running.clock.ungate()


def _mip(bench: SerialBench, **config: object) -> MipImu:
    imu = MipImu(MipImuConfig(bench.endpoints()["imu"], **config), bench.clock)  # type: ignore[arg-type]
    imu.open()
    return imu


def _warm_chamber(bench: SerialBench) -> WatlowF4Chamber:
    chamber = WatlowF4Chamber(WatlowF4Config(bench.endpoints()["chamber"]), bench.clock)
    chamber.open()
    chamber.set_setpoint_c(WARM_C)
    return chamber


def _truth_c(bench: SerialBench) -> float:
    """The unit's sensor temperature now. Before its first sample (the world has not stepped yet) that is the
    model's initial value, the spec's reference temperature, not the chamber's."""
    return float(bench.backdoor.truth()["imu"]["sensor_temperature_c"])


def _per_sample_truth(queue: SampleQueue) -> tuple[np.ndarray, np.ndarray]:
    """Every sample the unit made since the subscription: stamps (ns) and sensor temperatures (degC)."""
    batches = queue.take_until(np.iinfo(np.int64).max)
    return np.concatenate([b.t_ns for b in batches]), np.concatenate([b.temperature_c for b in batches])


def test_the_streamed_temperature_is_the_units_sensor_temperature_of_each_sample(bench: SerialBench) -> None:
    chamber = _warm_chamber(bench)
    bench.clock.sleep(30.0)  # the sensor on its way up: every sample has its own temperature
    truth_queue = bench.imu.subscribe()
    imu = _mip(bench)
    assert imu.config.fields == DEFAULT_FIELDS and mip.FIELD_TEMPERATURE_STATISTICS in DEFAULT_FIELDS
    imu.start_stream(100.0)
    batch = imu.read(500)
    streamed = imu.temperature_c()  # streaming: the last temperature the stream carried
    imu.safe()
    chamber.safe()
    bench.imu.unsubscribe(truth_queue)
    stamps, temperatures = _per_sample_truth(truth_queue)

    index = np.searchsorted(stamps, batch.t_ns)
    assert np.array_equal(stamps[index], batch.t_ns)
    expected = temperatures[index]
    assert np.ptp(expected) > 0.05  # the temperature moved during the read
    # decimation 1: min = max = mean = the sample's temperature, rounded to f32 on the wire
    assert np.array_equal(batch.temperature_c, expected.astype(np.float32).astype(np.float64))
    later = temperatures[stamps >= batch.t_ns[-1]].astype(np.float32)
    assert streamed in later.astype(np.float64)
    assert imu.statistics.missing_samples == 0 and imu.statistics.rejected_frames == 0


def test_the_stream_follows_the_chamber(bench: SerialBench) -> None:
    chamber = WatlowF4Chamber(WatlowF4Config(bench.endpoints()["chamber"]), bench.clock)
    chamber.open()
    truth_queue = bench.imu.subscribe()
    imu = _mip(bench)
    imu.start_stream(10.0)  # decimation 10: each packet's statistics over its 10 samples
    before = imu.read(10)
    chamber.set_setpoint_c(WARM_C)
    batch = imu.read(600)  # one minute
    imu.safe()
    chamber.safe()
    bench.imu.unsubscribe(truth_queue)
    stamps, temperatures = _per_sample_truth(truth_queue)

    assert np.all(np.abs(before.temperature_c - AMBIENT_C) < 0.01)
    rise = batch.temperature_c[-1] - before.temperature_c[-1]
    assert rise > 1.0, rise  # a few degrees of set point reach the sensor through the case and die lags
    assert np.all(np.diff(batch.temperature_c[-300:]) > 0.0)  # still warming, packet by packet
    # each packet's mean is the mean of the unit's temperature over the 10 samples the packet covers
    last = np.searchsorted(stamps, batch.t_ns)
    assert np.array_equal(stamps[last], batch.t_ns)
    expected = np.array([temperatures[i - 9 : i + 1].mean() for i in last])
    spacing = np.spacing(expected.astype(np.float32)).astype(np.float64)
    assert np.all(np.abs(batch.temperature_c - expected) <= spacing)


def test_the_poll_while_idle_returns_the_current_temperature_and_is_not_a_stream_sample(bench: SerialBench) -> None:
    chamber = _warm_chamber(bench)
    imu = _mip(bench)
    bench.clock.sleep(60.0)
    polled = imu.temperature_c()  # idle: Poll IMU Message with 0x14
    truth = _truth_c(bench)
    assert truth > AMBIENT_C + 0.5  # the sensor is warming: the value is the present one, not a stale one
    assert polled == float(np.float32(truth))
    bench.clock.sleep(5.0)
    assert imu.temperature_c() > polled  # asked for again, the new present value
    record = imu.poll([mip.FIELD_DELTA_THETA, mip.FIELD_TEMPERATURE_STATISTICS, mip.FIELD_REFERENCE_TIME])
    assert record.t_ns is not None and 0 <= bench.clock.now_ns() - record.t_ns < 10_000_000  # the latest sample
    assert record.temperature_min_c == record.temperature_max_c == record.temperature_c
    # the polled packets were returned, not stored: the stream's first samples are the stream's
    imu.start_stream(100.0)
    batch = imu.read(5)
    imu.safe()
    chamber.safe()
    assert batch.dtheta is not None and batch.temperature_c is not None
    assert np.all(np.diff(batch.t_ns) == 10_000_000) and batch.t_ns[0] > record.t_ns
    assert imu.statistics.out_of_order == 0


def test_a_poll_of_a_field_the_unit_does_not_know_draws_its_nack(bench: SerialBench) -> None:
    imu = _mip(bench)
    with pytest.raises(DeviceRejected, match="bad parameter") as refused:
        imu.poll([0x09])  # a field of the MIP sensor set the emulated unit does not have
    assert refused.value.code == mip.NACK_BAD_PARAMETER
    assert imu.temperature_c() == float(np.float32(_truth_c(bench)))  # the driver is fine after it
    imu.close()


def test_streaming_without_the_temperature_field_refuses_temperature(bench: SerialBench) -> None:
    imu = _mip(bench, fields=(mip.FIELD_DELTA_THETA, mip.FIELD_REFERENCE_TIME))
    imu.start_stream(100.0)
    batch = imu.read(10)
    assert batch.temperature_c is None
    with pytest.raises(DeviceRejected, match="0x14"):
        imu.temperature_c()
    imu.stop_stream()
    assert imu.temperature_c() == float(np.float32(_truth_c(bench)))  # idle again: polled
    imu.close()


def test_gx1_temperature_while_streaming_is_refused(bench: SerialBench) -> None:
    imu = Gx1Imu(Gx1ImuConfig(bench.endpoints()["imu_gx1"]), bench.clock)
    imu.open()
    assert imu.temperature_c(timeout_s=1.0) == pytest.approx(_truth_c(bench), abs=0.02)  # 0.0076 degC per count
    imu.start_stream(100.0)
    assert imu.read(10).temperature_c is None
    with pytest.raises(DeviceRejected, match="continuous mode"):
        imu.temperature_c()
    imu.stop_stream()
    assert imu.temperature_c() == pytest.approx(_truth_c(bench), abs=0.02)
    imu.close()


# ------------------------------------------------------------------------- the emulated unit, without a line
class _Clock:
    def __init__(self) -> None:
        self.now = 0

    def now_ns(self) -> int:
        return self.now


class _Endpoint:
    def __init__(self) -> None:
        self.clock = _Clock()
        self.sent = bytearray()

    def send(self, data: bytes) -> None:
        self.sent += data

    def packets(self) -> list[mip.MipPacket]:
        out = mip.MipStreamParser().feed(bytes(self.sent))
        self.sent.clear()
        return out  # type: ignore[return-value]


class _Model:
    sensor_temperature_c = 24.0


class _Physics:
    """What the server takes from ImuPhysics: a subscription, the rate, the model's temperature."""

    rate_hz = 100.0
    model = _Model()

    def __init__(self) -> None:
        self.queue = SampleQueue()

    def subscribe(self) -> SampleQueue:
        return self.queue


def _batch(first: int, temperatures: list[float]) -> ImuSampleBatch:
    n = len(temperatures)
    zero = np.zeros((n, 3))
    return ImuSampleBatch(t_ns=(np.arange(n) + first) * 10_000_000, dt_s=0.01, dtheta=zero + 1e-4, dvel=zero,
                          temperature_c=np.asarray(temperatures), mag_b=zero, true_dtheta=zero, true_dvel=zero,
                          true_gyro_bias=np.zeros(3), true_accel_bias=np.zeros(3))


def test_the_emulated_unit_reports_the_statistics_over_each_packets_own_samples() -> None:
    physics = _Physics()
    server = MipImuServer(physics)  # type: ignore[arg-type]
    endpoint = _Endpoint()
    # before the first sample: the temperature is the model's, increments there are none (NACK 4)
    server.on_bytes(mip.poll_imu_message([mip.FIELD_DELTA_THETA]).encode(), endpoint)  # type: ignore[arg-type]
    (nack,) = endpoint.packets()
    assert mip.ack_code(nack, mip.CMD_POLL_IMU_MESSAGE) == mip.NACK_FAILED
    poll = mip.poll_imu_message([mip.FIELD_TEMPERATURE_STATISTICS]).encode()
    server.on_bytes(poll, endpoint)  # type: ignore[arg-type]
    ack, data = endpoint.packets()
    assert mip.ack_code(ack, mip.CMD_POLL_IMU_MESSAGE) == mip.ACK_OK
    assert mip.decode_imu_data(data).temperature_c == 24.0

    entries = [(mip.FIELD_TEMPERATURE_STATISTICS, 4), (mip.FIELD_REFERENCE_TIME, 4)]
    for command in (mip.message_format(entries), mip.stream_enable(True)):
        server.on_bytes(command.encode(), endpoint)  # type: ignore[arg-type]
    endpoint.packets()
    temperatures = [20.0, 20.5, 20.25, 21.0, 22.0, 21.5, 21.75, 23.0, 30.0]  # the ninth waits for its packet
    physics.queue.put(_batch(1, temperatures))
    endpoint.clock.now = 90_000_000
    server.on_tick(endpoint)  # type: ignore[arg-type]
    records = [mip.decode_imu_data(p) for p in endpoint.packets()]
    assert [r.t_ns for r in records] == [40_000_000, 80_000_000]
    assert [(r.temperature_min_c, r.temperature_max_c, r.temperature_c) for r in records] == [
        (20.0, 21.0, 20.4375), (21.5, 23.0, 22.0625)]  # all exact in f32
    # the poll answers for now: the latest sample (the ninth), its own temperature three times
    server.on_bytes(mip.poll_imu_message([mip.FIELD_REFERENCE_TIME, mip.FIELD_TEMPERATURE_STATISTICS]).encode(),
                    endpoint)  # type: ignore[arg-type]
    ack, data = endpoint.packets()
    polled = mip.decode_imu_data(data)
    assert [f.descriptor for f in data.fields] == [mip.FIELD_REFERENCE_TIME, mip.FIELD_TEMPERATURE_STATISTICS]
    assert (polled.t_ns, polled.temperature_min_c, polled.temperature_max_c, polled.temperature_c) == (
        90_000_000, 30.0, 30.0, 30.0)
    # a descriptor twice, none, or another option: NACK 3 (bad parameter)
    for bad in (mip.poll_imu_message([0x14, 0x14]), mip.poll_imu_message([]), mip.poll_imu_message([0x14], option=1)):
        server.on_bytes(bad.encode(), endpoint)  # type: ignore[arg-type]
        (nack,) = endpoint.packets()
        assert mip.ack_code(nack, mip.CMD_POLL_IMU_MESSAGE) == mip.NACK_BAD_PARAMETER
