"""3DM-GX1 protocol (rig/tiptrack/devices/gx1_codec.py) byte sequences worked by hand, and the driver (imu_gx1.py)
against the emulated unit: EEPROM gain scales, temperature, continuous mode."""

from __future__ import annotations

import numpy as np
import pytest

from tiptrack.devices import gx1_codec as gx1
from tiptrack.devices.imu_gx1 import Gx1Imu, Gx1ImuConfig
from tiptrack.emulators.imu_physics import ImuErrorConfig, ImuPhysicsConfig
from tiptrack.emulators.serial_bench import SerialBench, SerialBenchConfig

pytestmark = pytest.mark.timeout(60)


def test_temperature_reply_checksum_worked_by_hand() -> None:
    # header 0x07 + words 0x2666 (temperature) + 0x1234 (ticks) = 0x38A1
    frame = gx1.encode_reply(gx1.CMD_TEMPERATURE, [0x2666, 0x1234])
    assert frame == bytes.fromhex("07 26 66 12 34 38 A1")
    assert gx1.decode_reply(frame, gx1.CMD_TEMPERATURE) == [0x2666, 0x1234]
    # (9830 * 5 / 65536 - 0.5) * 100 = 24.9969 degC
    assert gx1.temperature_c_from_raw(0x2666) == pytest.approx(24.99695, abs=1e-5)
    assert gx1.temperature_raw_from_c(25.0) == 9830


def test_vectors_reply_checksum_wraps_modulo_65536() -> None:
    words = [0xFFFF, 0x8000, 0x7FFF, 1, 2, 3, 0xFFFE, 0x0100, 0x0010, 0xABCD]
    frame = gx1.encode_reply(gx1.CMD_INSTANT_VECTORS, words)
    assert len(frame) == 23 and frame[0] == 0x03
    # 3 + 65535 + 32768 + 32767 + 6 + 65534 + 256 + 16 + 43981 = 240866 = 3 * 65536 + 44258 (0xACE2)
    assert frame[-2:] == bytes.fromhex("AC E2")
    gains = gx1.GainScales(gyro=6000, accel=6554, mag=2000)
    vectors = gx1.decode_instant_vectors(frame, gains)
    assert vectors.mag[0] == pytest.approx(-1 / (32768000 / 2000))  # 0xFFFF is -1 count
    assert vectors.rate[0] == pytest.approx(-2 / (32768000 / 6000))  # 0xFFFE is -2 counts
    assert vectors.ticks == 0xABCD
    corrupt = bytearray(frame)
    corrupt[5] ^= 0x01
    with pytest.raises(gx1.Gx1FrameError) as error:
        gx1.decode_reply(bytes(corrupt), gx1.CMD_INSTANT_VECTORS)
    assert error.value.reason == "checksum"


def test_command_bytes() -> None:
    assert gx1.continuous_mode(gx1.CMD_INSTANT_VECTORS) == bytes.fromhex("10 00 03")
    assert gx1.continuous_mode(0) == bytes.fromhex("10 00 00")
    assert gx1.read_eeprom(gx1.EEPROM_GYRO_GAIN_SCALE) == bytes.fromhex("28 00 82")
    assert gx1.read_eeprom(gx1.EEPROM_ACCEL_GAIN_SCALE) == bytes.fromhex("28 00 E6")
    assert gx1.read_eeprom(gx1.EEPROM_MAG_GAIN_SCALE) == bytes.fromhex("28 00 E8")
    assert gx1.command(gx1.CMD_TEMPERATURE) == b"\x07"


def test_ticks_wrap_after_429_5_seconds() -> None:
    assert gx1.ticks_at(6_553_600 * 65535) == 65535
    assert gx1.ticks_at(6_553_600 * 65536) == 0  # 65536 * 6.5536 ms = 429.4967 s


def test_stream_parser_resynchronises_after_garbage_and_lost_bytes() -> None:
    gains = gx1.GainScales(gyro=6000, accel=6554, mag=2000)
    frames = [gx1.encode_instant_vectors((0.1, 0.2, 0.3), (0.0, 0.0, -1.0), (0.5, 0.0, 0.01 * i), i, gains)
              for i in range(6)]
    stream = b"\x99\x03" + frames[0] + frames[1][:-3] + frames[2] + frames[3] + frames[4] + frames[5]
    parser = gx1.Gx1StreamParser(gx1.CMD_INSTANT_VECTORS)
    found = [gx1.decode_instant_vectors(f, gains).ticks for f in parser.feed(stream)]
    assert found[0] == 0 and found[-3:] == [3, 4, 5]
    assert 1 not in found  # the truncated frame is never decoded
    assert parser.counters.corrupt >= 1


@pytest.fixture
def bench():
    config = SerialBenchConfig(speed=25.0, imu=ImuPhysicsConfig(seed=11, errors=ImuErrorConfig(bias_drift=False)))
    with SerialBench(config) as running:
        yield running


def test_driver_reads_gain_scales_temperature_and_streams(bench: SerialBench) -> None:
    imu = Gx1Imu(Gx1ImuConfig(bench.endpoints()["imu_gx1"]), bench.clock)
    identity = imu.open()
    assert identity.model == "3DM-GX1" and identity.serial_number == "4242"
    assert (imu.gains.gyro, imu.gains.accel, imu.gains.mag) == (6000, 6554, 2000)
    truth = bench.backdoor.truth()["imu"]["sensor_temperature_c"]
    # the temperature word resolves 5/65536 * 100 = 0.0076 degC
    assert imu.temperature_c() == pytest.approx(truth, abs=0.02)
    imu.start_stream(100.0)
    batch = imu.read(300)
    assert imu.statistics.missing_samples == 0 and imu.statistics.rejected_frames == 0
    # static and level: gravity on -z (NED specific force), within the 5 mg turn-on bias and 0.5 % scale factor
    np.testing.assert_allclose(batch.accel.mean(axis=0), [0.0, 0.0, -9.80665], atol=0.15)
    steps = np.diff(batch.t_ns)
    assert steps.min() >= 6_553_600 and steps.max() <= 2 * 6_553_600  # one or two 6.5536 ms ticks per sample
    imu.safe()
    imu.close()
