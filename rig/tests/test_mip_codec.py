"""MIP codec (rig/tiptrack/devices/mip_codec.py): the documented checksum examples, framing, the stream parser's
handling of corrupt and short packets, the emulator's vectorised IMU packet encoder and the driver's bulk
decoder, and the MIP driver against the emulated IMU."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from tiptrack.devices import mip_codec as mip

# the protocol's documented examples (docs/serial-devices.md): header and payload -> Fletcher-16 checksum bytes
DOCUMENTED_EXAMPLES = [
    ("75 65 0C 02 02 06", "F0 F7"),
    ("75 65 01 02 02 03", "E2 C8"),
    ("75 65 0C 05 05 11 01 01 01", "04 1A"),
]


@pytest.mark.parametrize(("body", "checksum"), DOCUMENTED_EXAMPLES)
def test_fletcher_checksum_matches_the_documented_examples(body: str, checksum: str) -> None:
    assert mip.fletcher16(bytes.fromhex(body)) == bytes.fromhex(checksum)


def test_commands_encode_to_the_documented_packets() -> None:
    assert mip.get_imu_base_rate().encode() == bytes.fromhex("75 65 0C 02 02 06 F0 F7")
    assert mip.get_device_info().encode() == bytes.fromhex("75 65 01 02 02 03 E2 C8")
    assert mip.stream_enable(True).encode() == bytes.fromhex("75 65 0C 05 05 11 01 01 01 04 1A")
    # the read form of control data stream: function 2 and the selector, no enable byte
    assert mip.read_stream_enable().encode() == bytes.fromhex("75 65 0C 04 04 11 02 01 02 0F")


def test_decode_frame_round_trip_and_field_layout() -> None:
    packet = mip.message_format([(mip.FIELD_DELTA_THETA, 1), (mip.FIELD_REFERENCE_TIME, 1)])
    frame = packet.encode()
    # 75 65 0C 0B | field 0B 0F: function 01, set 80, 2 entries (07, decimation 1), (D5, 1) | checksum
    assert frame[:4] == bytes((0x75, 0x65, 0x0C, 11))
    assert frame[4:15] == bytes.fromhex("0B 0F 01 80 02 07 00 01 D5 00 01")
    assert frame[15:] == mip.fletcher16(frame[:15]) and len(frame) == 17
    decoded = mip.decode_frame(frame)
    assert decoded == packet
    entries = mip.parse_message_format_entries(decoded.fields[0].data[2:])
    assert entries == [(mip.FIELD_DELTA_THETA, 1), (mip.FIELD_REFERENCE_TIME, 1)]


def test_decode_frame_refuses_bad_checksum_short_and_malformed() -> None:
    frame = bytearray(mip.ping().encode())
    frame[-1] ^= 0x01
    with pytest.raises(mip.MipFrameError) as bad:
        mip.decode_frame(bytes(frame))
    assert bad.value.reason == "checksum"
    with pytest.raises(mip.MipFrameError) as short:
        mip.decode_frame(mip.ping().encode()[:-1])
    assert short.value.reason == "short"
    # a field whose length byte runs past the payload, with a checksum that is right for those bytes
    body = bytes.fromhex("75 65 01 02 05 01")
    with pytest.raises(mip.MipFrameError) as malformed:
        mip.decode_frame(body + mip.fletcher16(body))
    assert malformed.value.reason == "malformed"


def _data_packet(t_ns: int, dtheta: tuple[float, float, float]) -> bytes:
    return mip.encode_packet(
        mip.IMU_DATA_SET,
        [(mip.FIELD_DELTA_THETA, struct.pack(">3f", *dtheta)), (mip.FIELD_REFERENCE_TIME, struct.pack(">Q", t_ns))],
    )


def test_stream_parser_reassembles_packets_fed_byte_by_byte_through_garbage() -> None:
    stream = b"\x00\x75\x13" + _data_packet(10, (1.0, 2.0, 3.0)) + b"\xff\xff" + _data_packet(20, (4.0, 5.0, 6.0))
    parser = mip.MipStreamParser()
    packets = []
    for byte in stream:
        packets += parser.feed(bytes((byte,)))
    records = [mip.decode_imu_data(p) for p in packets]
    assert [r.t_ns for r in records] == [10, 20]
    assert records[1].dtheta == (4.0, 5.0, 6.0)
    assert parser.counters.packets == 2 and parser.counters.rejected == 0
    assert parser.counters.skipped_bytes == 5


def test_corrupt_and_short_packets_are_counted_and_skipped_never_decoded() -> None:
    good_a, good_b, good_c = (_data_packet(t, (0.1 * t, 0.0, 0.0)) for t in (1, 2, 3))
    corrupt = bytearray(good_b)
    corrupt[8] ^= 0x40  # a changed payload byte: the value would decode, the checksum catches it
    short = good_c[:-5]  # lost bytes: the next packet's bytes complete the announced length
    parser = mip.MipStreamParser()
    packets = parser.feed(good_a + bytes(corrupt) + short + good_a)
    times = [mip.decode_imu_data(p).t_ns for p in packets]
    assert times == [1, 1]  # the first and the last; neither the corrupt nor the short one
    assert parser.counters.corrupt == 2
    assert parser.counters.packets == 2


def test_vectorised_encoder_matches_the_packet_encoder() -> None:
    rng = np.random.default_rng(3)
    n = 7
    t_ns = np.arange(1, n + 1, dtype=np.uint64) * 10_000_000
    accel, gyro, dtheta, dvel = (rng.normal(size=(n, 3)) for _ in range(4))
    descriptors = [mip.FIELD_SCALED_ACCEL, mip.FIELD_SCALED_GYRO, mip.FIELD_DELTA_THETA, mip.FIELD_DELTA_VELOCITY,
                   mip.FIELD_REFERENCE_TIME]
    stream = mip.encode_imu_data_packets(descriptors, t_ns, accel, gyro, dtheta, dvel)
    expected = b"".join(
        mip.encode_packet(mip.IMU_DATA_SET, [
            (mip.FIELD_SCALED_ACCEL, struct.pack(">3f", *(accel[i] / mip.STANDARD_GRAVITY))),
            (mip.FIELD_SCALED_GYRO, struct.pack(">3f", *gyro[i])),
            (mip.FIELD_DELTA_THETA, struct.pack(">3f", *dtheta[i])),
            (mip.FIELD_DELTA_VELOCITY, struct.pack(">3f", *(dvel[i] / mip.STANDARD_GRAVITY))),
            (mip.FIELD_REFERENCE_TIME, struct.pack(">Q", int(t_ns[i]))),
        ])
        for i in range(n)
    )
    assert stream == expected
    bulk = mip.MipStreamParser()
    bulk.expect_imu_layout(mip.ImuPacketLayout(tuple(descriptors)))
    (block,) = bulk.feed(stream)  # one run of regular packets, decoded at once
    np.testing.assert_allclose(block.dtheta, dtheta, rtol=1e-6, atol=1e-7)
    assert block.t_ns.tolist() == t_ns.tolist()
    records = [mip.decode_imu_data(p) for p in mip.MipStreamParser().feed(stream)]
    decoded_accel = np.array([r.accel for r in records])
    np.testing.assert_allclose(decoded_accel, accel, rtol=1e-6, atol=1e-6)  # float32 on the wire, g <-> m/s^2
    assert [r.t_ns for r in records] == [int(t) for t in t_ns]


def test_bulk_decoder_stops_at_a_corrupt_packet_and_the_rest_is_checked_one_by_one() -> None:
    layout = mip.ImuPacketLayout((mip.FIELD_DELTA_THETA, mip.FIELD_REFERENCE_TIME))
    packets = [_data_packet(t, (0.01 * t, 0.0, 0.0)) for t in range(1, 9)]
    corrupt = bytearray(packets[3])
    corrupt[10] ^= 0x04
    parser = mip.MipStreamParser()
    parser.expect_imu_layout(layout)
    out = parser.feed(b"".join(packets[:3]) + bytes(corrupt) + b"".join(packets[4:]) + mip.ping().encode())
    times = [t for item in out if isinstance(item, mip.ImuDataBlock) for t in item.t_ns.tolist()]
    assert times == [1, 2, 3, 5, 6, 7, 8]
    assert parser.counters.corrupt == 1
    assert isinstance(out[-1], mip.MipPacket) and out[-1].descriptor_set == mip.BASE_SET  # other packets pass


def test_ack_and_device_info_fields() -> None:
    reply = mip.MipPacket(mip.BASE_SET, (mip.ack_field(mip.CMD_DEVICE_INFO, mip.ACK_OK),
                                          mip.MipDeviceInfo(1108, "A", "B", "C", "D", "E").encode_field()))
    decoded = mip.decode_frame(reply.encode())
    assert decoded.fields[0].encode() == bytes.fromhex("04 F1 03 00")
    assert mip.ack_code(decoded, mip.CMD_DEVICE_INFO) == mip.ACK_OK
    assert mip.ack_code(decoded, mip.CMD_PING) is None
    info = mip.MipDeviceInfo.decode_field(decoded.field(mip.REPLY_DEVICE_INFO).data)
    assert (info.firmware_version, info.model_name, info.options) == (1108, "A", "E")


# Field 0x14, temperature statistics: min 24.5, max 25.5, mean 25.0 degC, three big-endian f32 (all exact in f32:
# 24.5 = 1.53125 * 2^4 -> 41 C4 00 00, 25.5 = 1.59375 * 2^4 -> 41 CC 00 00, 25.0 = 1.5625 * 2^4 -> 41 C8 00 00).
# A packet with that field alone, 75 65 80 0E | 0E 14 41 C4 00 00 41 CC 00 00 41 C8 00 00: the byte sum is 1189,
# the sum of the running sums 12281, so the checksum is 1189 % 256 = 0xA5, 12281 % 256 = 0xF9.
TEMPERATURE_PACKET = "75 65 80 0E 0E 14 41 C4 00 00 41 CC 00 00 41 C8 00 00 A5 F9"
# Poll IMU message for 0x14: 75 65 0C 07 | 07 01, option 00, count 01, descriptor 14, reserved 00 00. Byte sum
# 266 -> 0x0A, sum of the running sums 2580 -> 0x14.
POLL_TEMPERATURE = "75 65 0C 07 07 01 00 01 14 00 00 0A 14"
# Its ACK in set 0x0C, 75 65 0C 04 | 04 F1 01 00: byte sum 480 -> 0xE0, sum of the running sums 2476 -> 0xAC.
POLL_ACK = "75 65 0C 04 04 F1 01 00 E0 AC"


def test_temperature_statistics_field_encodes_and_decodes_to_the_bytes_worked_by_hand() -> None:
    frame = bytes.fromhex(TEMPERATURE_PACKET)
    fields = [(mip.FIELD_TEMPERATURE_STATISTICS, struct.pack(">3f", 24.5, 25.5, 25.0))]
    assert mip.encode_packet(mip.IMU_DATA_SET, fields) == frame
    zero = np.zeros((1, 3))
    stream = mip.encode_imu_data_packets([mip.FIELD_TEMPERATURE_STATISTICS], np.zeros(1, dtype=np.uint64), zero, zero,
                                         zero, zero, np.array([[24.5, 25.5, 25.0]]))
    assert stream == frame
    record = mip.decode_imu_data(mip.decode_frame(frame))
    assert (record.temperature_min_c, record.temperature_max_c, record.temperature_c) == (24.5, 25.5, 25.0)
    assert record.dtheta is None and record.t_ns is None
    layout = mip.ImuPacketLayout((mip.FIELD_TEMPERATURE_STATISTICS,))
    assert layout.size == len(frame) == 20  # 14 bytes like the vector fields
    block = mip.decode_imu_block(layout, np.frombuffer(frame, dtype=np.uint8))
    assert block.temperature_c.tolist() == [25.0] and block.dtheta is None and len(block) == 1
    # one value per packet (N,) is sent as minimum = maximum = mean
    single = mip.encode_imu_data_packets([mip.FIELD_TEMPERATURE_STATISTICS], np.zeros(1, dtype=np.uint64), zero, zero,
                                         zero, zero, np.array([25.0]))
    assert single[4:18] == bytes.fromhex("0E 14 41 C8 00 00 41 C8 00 00 41 C8 00 00")
    with pytest.raises(ValueError, match="0x14"):
        mip.encode_imu_data_packets([mip.FIELD_TEMPERATURE_STATISTICS], np.zeros(1, dtype=np.uint64), zero, zero,
                                    zero, zero)


def test_poll_imu_message_and_its_ack_match_the_bytes_worked_by_hand() -> None:
    assert mip.poll_imu_message([mip.FIELD_TEMPERATURE_STATISTICS]).encode() == bytes.fromhex(POLL_TEMPERATURE)
    ack = mip.MipPacket(mip.THREEDM_SET, (mip.ack_field(mip.CMD_POLL_IMU_MESSAGE, mip.ACK_OK),))
    assert ack.encode() == bytes.fromhex(POLL_ACK)
    assert mip.ack_code(mip.decode_frame(bytes.fromhex(POLL_ACK)), mip.CMD_POLL_IMU_MESSAGE) == mip.ACK_OK
    poll = mip.decode_frame(mip.poll_imu_message([mip.FIELD_DELTA_THETA, mip.FIELD_TEMPERATURE_STATISTICS]).encode())
    data = poll.field(mip.CMD_POLL_IMU_MESSAGE).data
    assert data[0] == mip.POLL_WITH_ACK
    entries = mip.parse_message_format_entries(data[1:])
    assert entries == [(mip.FIELD_DELTA_THETA, 0), (mip.FIELD_TEMPERATURE_STATISTICS, 0)]


def test_vectorised_encoder_with_temperature_matches_the_packet_encoder_and_the_bulk_decoder() -> None:
    rng = np.random.default_rng(5)
    n = 6
    t_ns = np.arange(1, n + 1, dtype=np.uint64) * 10_000_000
    dtheta, dvel = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    statistics = 20.0 + rng.uniform(0.0, 5.0, size=(n, 3))
    descriptors = [mip.FIELD_DELTA_THETA, mip.FIELD_DELTA_VELOCITY, mip.FIELD_TEMPERATURE_STATISTICS,
                   mip.FIELD_REFERENCE_TIME]
    stream = mip.encode_imu_data_packets(descriptors, t_ns, dvel, dtheta, dtheta, dvel, statistics)
    expected = b"".join(
        mip.encode_packet(mip.IMU_DATA_SET, [
            (mip.FIELD_DELTA_THETA, struct.pack(">3f", *dtheta[i])),
            (mip.FIELD_DELTA_VELOCITY, struct.pack(">3f", *(dvel[i] / mip.STANDARD_GRAVITY))),
            (mip.FIELD_TEMPERATURE_STATISTICS, struct.pack(">3f", *statistics[i])),
            (mip.FIELD_REFERENCE_TIME, struct.pack(">Q", int(t_ns[i]))),
        ])
        for i in range(n)
    )
    assert stream == expected
    parser = mip.MipStreamParser()
    parser.expect_imu_layout(mip.ImuPacketLayout(tuple(descriptors)))
    (block,) = parser.feed(stream)
    assert block.temperature_c.tolist() == statistics[:, 2].astype(np.float32).tolist()  # the mean, exact in f32
    records = [mip.decode_imu_data(p) for p in mip.MipStreamParser().feed(stream)]
    assert [r.temperature_min_c for r in records] == statistics[:, 0].astype(np.float32).tolist()
    assert [r.temperature_max_c for r in records] == statistics[:, 1].astype(np.float32).tolist()
    assert block.select(slice(2, 4)).temperature_c.tolist() == block.temperature_c[2:4].tolist()


def test_malformed_temperature_field_is_refused() -> None:
    packet = mip.MipPacket(mip.IMU_DATA_SET, (mip.MipField(mip.FIELD_TEMPERATURE_STATISTICS, b"\x00" * 8),))
    with pytest.raises(mip.MipFrameError) as malformed:
        mip.decode_imu_data(packet)
    assert malformed.value.reason == "malformed"


# ------------------------------------------------------------------------------- driver against the emulator
@pytest.mark.timeout(60)
def test_driver_identity_base_rate_and_a_decimated_stream_with_every_field() -> None:
    from tiptrack.devices.imu_mip import MipImu, MipImuConfig
    from tiptrack.emulators.imu_physics import ImuErrorConfig, ImuPhysicsConfig
    from tiptrack.emulators.serial_bench import SerialBench, SerialBenchConfig

    errors_off = ImuErrorConfig(white_noise=False, bias_drift=False, deterministic=False, thermal=False,
                                quantization=False, saturation=False, bandwidth=False)
    config = SerialBenchConfig(speed=20.0, serve_gx1=False, imu=ImuPhysicsConfig(errors=errors_off))
    with SerialBench(config) as bench:
        fields = (mip.FIELD_SCALED_ACCEL, mip.FIELD_SCALED_GYRO, mip.FIELD_DELTA_THETA, mip.FIELD_DELTA_VELOCITY,
                  mip.FIELD_REFERENCE_TIME)
        imu = MipImu(MipImuConfig(bench.endpoints()["imu"], fields=fields), bench.clock)
        identity = imu.open()
        assert identity.model.startswith("TipTrack-MIP-IMU") and identity.firmware == "1.1.08"
        assert imu.base_rate_hz() == 100
        bench.servers["turntable"].execute_line("1MO;1VA45;1MV+")  # the table's own controller, directly
        bench.clock.sleep(1.0)
        imu.start_stream(25.0)  # decimation 4
        batch = imu.read(50)
        imu.safe()
        assert set(np.diff(batch.t_ns).tolist()) == {40_000_000}
        # an ideal IMU: 45 deg/s about z, each packet covering 4 base samples; float32 on the wire
        np.testing.assert_allclose(batch.dtheta[:, 2], np.radians(45.0) * 0.04, rtol=1e-6)
        np.testing.assert_allclose(batch.gyro[:, 2], np.radians(45.0), rtol=1e-6)
        np.testing.assert_allclose(batch.accel, np.tile([0.0, 0.0, -9.80665], (50, 1)), atol=1e-5)
        np.testing.assert_allclose(batch.dvel, batch.accel * 0.04, atol=1e-7)


@pytest.mark.timeout(60)
def test_driver_reads_a_stream_released_one_packet_per_sample_instant() -> None:
    """The MIP driver on the per-sample release (docs/serial-devices.md, "MIP IMU: when the packets leave"): the
    samples come in order, 10 ms apart, none missing, each packet on the line at its own instant."""
    from tiptrack.devices.imu_mip import MipImu, MipImuConfig
    from tiptrack.emulators.serial_bench import SerialBench, SerialBenchConfig

    with SerialBench(SerialBenchConfig(speed=None, serve_gx1=False, mip_release="sample")) as bench:
        imu = MipImu(MipImuConfig(bench.endpoints()["imu"]), bench.clock)
        imu.open()
        trace = bench.ports["imu"].trace_output()
        imu.start_stream(100.0)
        batch = imu.read(300)
        imu.safe()
        stamps = [t for t, _, _ in trace]
    assert set(np.diff(batch.t_ns).tolist()) == {10_000_000}
    assert (imu.statistics.missing_samples, imu.statistics.out_of_order, imu.statistics.rejected_frames) == (0, 0, 0)
    # the stream's writes are one per sample instant: 300 samples took (at least) 300 distinct instants
    assert len({t for t in stamps if batch.t_ns[0] <= t <= batch.t_ns[-1]}) == 300
