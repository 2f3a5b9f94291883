"""The run's raw streams (tiptrack.records.raw): Arrow IPC streams that pyarrow and polars read without TipTrack's
code, every append back whole after a real kill -9 of the writer, a torn tail reported, a corrupt middle named by
file and offset, the fsync policy, a resumed stream continued as one stream, the older ``.ttraw`` files still read,
and the HDF5 export for MATLAB."""

from __future__ import annotations

import json
import os
import random
import signal
import struct
import subprocess
import sys
import textwrap
import time
import zlib
from pathlib import Path

import h5py
import numpy as np
import polars as pl
import pyarrow as pa
import pytest
from typer.testing import CliRunner

from tiptrack.errors import InputError
from tiptrack.records import raw_arrow
from tiptrack.records.raw import PhaseSink, RawStore, list_streams, read_stream
from tiptrack.records.raw_arrow import CorruptStreamError


def pyarrow_batches(path: Path) -> tuple[list[pa.RecordBatch], Exception | None]:
    """What pyarrow alone reads: the batches up to the first one it cannot, and the error there (if any)."""
    reader = pa.ipc.open_stream(path.read_bytes())
    batches: list[pa.RecordBatch] = []
    while True:
        try:
            batches.append(reader.read_next_batch())
        except StopIteration:
            return batches, None
        except (pa.ArrowInvalid, OSError) as error:
            return batches, error


def write_sizes(store: RawStore, path: Path, batches: int, rows: int = 10) -> list[int]:
    """Append ``batches`` IMU-like batches; the file's size after each (an append is one write)."""
    sizes = []
    for k in range(batches):
        store.append("p/imu", t_ns=np.arange(rows, dtype=np.int64) + rows * k, dtheta=np.full((rows, 3), float(k)))
        sizes.append(path.stat().st_size)
    return sizes


# ------------------------------------------------------------------------------------------ the format
def test_appends_read_back_column_by_column(tmp_path: Path) -> None:
    store = RawStore(tmp_path / "raw")
    for k in range(5):
        store.append("p/imu", t_ns=np.arange(10, dtype=np.int64) + 10 * k, dtheta=np.full((10, 3), float(k)),
                     ok=np.arange(10) % 2 == 0, cov=np.tile(np.eye(3), (10, 1, 1)), label=np.array(["a", "bc"] * 5))
    store.event("p/steps", index=0, target_c=25.0, pv_c=np.float32(24.5), gone=float("nan"))
    store.event("p/steps", index=1, target_c=-20.0, pv_c=-19.75, gone=[1, 2])
    # a step's summary: columns of different lengths make one row
    store.append("p/soak/result", temperature_c=np.array([-19.9]), gyro_bias=np.array([1e-3, 0.0, -1e-3]))
    store.append("p/soak/result", temperature_c=np.array([25.1]), gyro_bias=np.array([2e-3, 0.0, -2e-3]))
    store.append("p/scalar", value=3.5)
    store.close()
    imu = read_stream(tmp_path / "raw" / "p" / "imu.arrows")
    assert len(imu) == 50 and imu.frames == 5 and imu.torn_bytes == 0 and imu.events == []
    assert np.array_equal(imu.columns["t_ns"], np.arange(50)) and imu.columns["t_ns"].dtype == np.int64
    assert imu.columns["dtheta"].shape == (50, 3) and imu.columns["dtheta"][-1, 2] == 4.0
    assert imu.columns["ok"].dtype == bool and imu.columns["ok"].sum() == 25
    assert imu.columns["cov"].shape == (50, 3, 3) and np.array_equal(imu.columns["cov"][7], np.eye(3))
    assert list(imu.columns["label"][:3]) == ["a", "bc", "a"]
    steps = read_stream(tmp_path / "raw" / "p" / "steps.arrows")
    assert steps.events == [{"index": 0, "target_c": 25.0, "pv_c": 24.5, "gone": None},
                            {"index": 1, "target_c": -20.0, "pv_c": -19.75, "gone": [1, 2]}]
    assert len(steps) == 0 and steps.frames == 2
    result = read_stream(tmp_path / "raw" / "p" / "soak" / "result.arrows")
    assert result.columns["temperature_c"].tolist() == [-19.9, 25.1] and result.columns["gyro_bias"].shape == (2, 3)
    assert read_stream(tmp_path / "raw" / "p" / "scalar.arrows").columns["value"].tolist() == [3.5]
    assert set(list_streams(tmp_path / "raw")) == {"p/imu", "p/steps", "p/soak/result", "p/scalar"}


def test_every_append_must_fit_the_stream_s_schema(tmp_path: Path) -> None:
    store = RawStore(tmp_path / "raw")
    store.append("imu", t_ns=np.arange(3, dtype=np.int64), dtheta=np.zeros((3, 3)))
    store.append("imu", dtheta=np.ones((2, 3)), t_ns=np.arange(2, dtype=np.int32))  # reordered, widened: fine
    with pytest.raises(InputError, match="not the stream's"):
        store.append("imu", t_ns=np.arange(2, dtype=np.int64))
    with pytest.raises(InputError, match="column 't_ns'"):
        store.append("imu", t_ns=np.array([0.5, 1.5]), dtheta=np.zeros((2, 3)))
    with pytest.raises(InputError, match="column 'dtheta'"):
        store.append("imu", t_ns=np.arange(2), dtheta=np.zeros((2, 4)))
    with pytest.raises(InputError, match="events"):
        store.event("imu", index=1)
    store.event("steps", index=0)
    with pytest.raises(InputError, match="holds events"):
        store.append("steps", x=np.zeros(1))
    with pytest.raises(InputError, match="object arrays"):
        store.append("other", x=np.array([{}, None], dtype=object))
    with pytest.raises(InputError, match="at least one column"):
        store.append("other")
    store.close()
    imu = read_stream(tmp_path / "raw" / "imu.arrows")
    assert imu.frames == 2 and imu.columns["t_ns"].tolist() == [0, 1, 2, 0, 1] and imu.torn_bytes == 0
    assert "other" not in list_streams(tmp_path / "raw")  # a refused first append leaves no file


# ----------------------------------------------------------- read by pyarrow and polars, not TipTrack's code
def _assert_foreign_readers_agree(path: Path) -> None:
    ours = read_stream(path)
    table = pa.ipc.open_stream(path.read_bytes()).read_all()  # never closed or closed: both read
    frame = pl.read_ipc_stream(path)
    assert table.num_rows == frame.height and table.column_names == frame.columns
    kind = table.schema.metadata[b"tiptrack.kind"].decode()
    if kind == "events":
        assert frame.columns == ["event"] and [json.loads(e) for e in frame["event"]] == ours.events
        assert frame["event"].str.json_decode(infer_schema_length=None).len() == len(ours.events)
        return
    assert table.num_rows == len(ours)
    for name, values in ours.columns.items():
        from_polars = frame[name].to_numpy()
        from_pyarrow = table.column(name).combine_chunks()
        for _ in values.shape[1:]:
            from_pyarrow = from_pyarrow.flatten()
        assert np.array_equal(from_polars.reshape(values.shape), values), (path, name)
        assert np.array_equal(from_pyarrow.to_numpy(zero_copy_only=False).reshape(values.shape), values), (path, name)


def test_pyarrow_and_polars_read_every_raw_stream_of_a_run(tiptrack_command: list[str], tmp_path: Path) -> None:
    result = subprocess.run([*tiptrack_command, "run", "--tool-serial", "TT-000077", "--out", str(tmp_path),
                             "--phases", "self_check,table_check,chamber_steps", "--operator-name", "alice",
                             "--seed", "3"], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr + result.stdout
    raw = tmp_path / "TT-000077" / "raw"
    streams = list_streams(raw)
    assert {"_run/phases", "table_check/imu", "chamber_steps/steps", "chamber_steps/step00/imu"} <= set(streams)
    assert all(path.suffix == ".arrows" for path in streams.values())
    for name, path in streams.items():
        assert pa.ipc.open_stream(path.read_bytes()).schema.metadata[b"tiptrack.stream"].decode() == name
        _assert_foreign_readers_agree(path)
    imu = pl.read_ipc_stream(streams["table_check/imu"])
    assert imu.schema["dtheta"] == pl.Array(pl.Float64, 3) and imu.height == 200
    phases = pl.read_ipc_stream(streams["_run/phases"])["event"].str.json_decode(infer_schema_length=None)
    assert phases.struct.field("phase").to_list()[:2] == ["self_check", "self_check"]


def test_pyarrow_and_polars_read_the_streams_the_production_procedures_write(tmp_path: Path) -> None:
    """Each production procedure's appends, with the shapes and types it writes (tiptrack.procedures)."""
    store = RawStore(tmp_path / "raw")
    rng = np.random.default_rng(3)
    trial = PhaseSink(store, "accuracy_trial", tmp_path / "trial.json")
    for chunk in range(3):
        n = 25
        trial.append("trial/circle/imu", t_ns=np.arange(n, dtype=np.int64) + n * chunk, dtheta=rng.normal(size=(n, 3)),
                     dvel=rng.normal(size=(n, 3)))
    trial.append("trial/circle/stage", sync_t_ns=np.arange(40, dtype=np.int64),
                 **{f"position_{a}": rng.normal(size=40) for a in "xyz"}, **{f"setpoint_{a}": rng.normal(size=40) for a in "xyz"})
    trial.append("trial/circle/vision", t_ns=np.arange(30, dtype=np.int64), tip_n=rng.normal(size=(30, 3)),
                 shaft_n=rng.normal(size=(30, 3)))
    trial.append("trial/circle/fused", t_ns=np.arange(75, dtype=np.int64), tip_n=rng.normal(size=(75, 3)),
                 reference_n=rng.normal(size=(75, 3)), tip_error_m=rng.random(75), attitude_error_deg=rng.random(75),
                 alarm=(rng.random(75) > 0.9).astype(np.int8))
    camreg = PhaseSink(store, "camera_registration", tmp_path / "camreg.json")
    registration = PhaseSink(store, "registration", tmp_path / "registration.json")
    static = PhaseSink(store, "static_accuracy", tmp_path / "static.json")
    for v in range(4):
        camreg.append("camreg/views", view=np.array([v]), carriage_m=rng.normal(size=3)[None], tilt_deg=np.asarray(5.0 * v)[None],
                      found=np.array([[True, v % 2 == 0, True]]))
        registration.append("registration/poses", pose=np.array([v]), tip_n=rng.normal(size=3)[None],
                            axis_n=rng.normal(size=3)[None], force_b=rng.normal(size=3)[None],
                            **{f"q_{a}": np.array([float(v)]) for a in ("x", "y", "z", "roll")})
        static.append("static/visits", key=np.array([v]), tracker_n=rng.normal(size=3)[None],
                      reference_n=rng.normal(size=3)[None])
    soak = PhaseSink(store, "thermal_soak", tmp_path / "soak.json")
    for target in (-20, 25):
        soak(f"soak {target:+g}C/X 0", {"t_ns": np.arange(5), "dtheta": np.zeros((5, 3)), "dvel": np.zeros((5, 3))})
        soak(f"soak {target:+g}C/result", {"temperature_c": np.array([target + 0.1]), "gyro_bias": rng.normal(size=3),
                                           "accel_scale": rng.normal(size=3), "start_s": np.array([10.0])})
    soak.event("steps", index=0, target_c=-20.0, pv_c=-19.9)
    store.close()
    streams = list_streams(tmp_path / "raw")
    assert len(streams) == 12
    for path in streams.values():
        _assert_foreign_readers_agree(path)
    # the file name is made safe, the name as given stays in the schema
    path = streams["thermal_soak/soak_-20C/X_0"]
    assert pa.ipc.open_stream(path.read_bytes()).schema.metadata[b"tiptrack.stream"] == b"thermal_soak/soak -20C/X 0"


# -------------------------------------------------------------------------------------------- kill -9
WRITER = textwrap.dedent("""
    import pathlib, random, sys
    import numpy as np
    from tiptrack.records.raw import RawStore
    store = RawStore(pathlib.Path(sys.argv[1]))
    rng = random.Random(int(sys.argv[2]))
    start = 0
    while True:
        rows = rng.randint(1, 4000)  # up to 224 kB an append: a kill can land inside one
        store.append("imu", t_ns=np.arange(start, start + rows, dtype=np.int64), dtheta=np.random.rand(rows, 3),
                     dvel=np.random.rand(rows, 3))
        start += rows
        print(start, flush=True)  # this append has returned
""")


@pytest.mark.parametrize("round_", range(3))
def test_a_kill_9_mid_append_loses_nothing_that_append_returned_for(tmp_path: Path, round_: int) -> None:
    seed = int.from_bytes(os.urandom(4), "little")
    rng = random.Random(seed)
    writer = subprocess.Popen([sys.executable, "-c", WRITER, str(tmp_path / "raw"), str(seed)],
                              stdout=subprocess.PIPE, text=True)
    assert writer.stdout is not None
    target, acknowledged, appends = rng.randint(5, 120), 0, 0
    while appends < target:
        acknowledged = int(writer.stdout.readline())
        appends += 1
    time.sleep(rng.uniform(0.0, 0.004))  # the kill lands at a random point of a later append
    writer.send_signal(signal.SIGKILL)
    writer.wait(timeout=10)
    path = tmp_path / "raw" / "imu.arrows"
    # pyarrow alone, on a stream that was never closed: every acknowledged row is there, in order
    batches, error = pyarrow_batches(path)
    t_ns = np.concatenate([b.column("t_ns").to_numpy() for b in batches])
    assert t_ns.shape[0] >= acknowledged, (seed, t_ns.shape[0], acknowledged, error)
    assert np.array_equal(t_ns, np.arange(t_ns.shape[0])), seed
    ours = read_stream(path)
    assert ours.frames == len(batches) and len(ours) == t_ns.shape[0], seed
    assert (error is None) == (ours.torn_bytes == 0), (seed, error, ours.torn_bytes)


# ------------------------------------------------------------------------------------------ a torn tail
def test_a_torn_tail_is_reported_and_every_whole_batch_read(tmp_path: Path) -> None:
    store = RawStore(tmp_path / "raw")
    path = tmp_path / "raw" / "p" / "imu.arrows"
    sizes = write_sizes(store, path, 5)
    store.close()  # ends the stream: an end-of-stream marker after the fifth batch
    whole = path.read_bytes()
    assert len(whole) == sizes[-1] + 8 and read_stream(path).torn_bytes == 0
    # cut inside the fifth batch's prefix, its metadata, its body, and just before its end
    for cut in (sizes[3] + 3, sizes[3] + 12, sizes[3] + 200, sizes[4] - 7):
        path.write_bytes(whole[:cut])
        torn = read_stream(path)
        assert torn.frames == 4 and len(torn) == 40 and torn.torn_bytes == cut - sizes[3], cut
        assert np.array_equal(torn.columns["t_ns"], np.arange(40))
        batches, error = pyarrow_batches(path)  # pyarrow reads the whole batches, then fails on the torn one
        assert len(batches) == 4 and error is not None, cut
        with pytest.raises((pa.ArrowInvalid, OSError)):
            pa.ipc.open_stream(path.read_bytes()).read_all()  # and read_all gives nothing
    # a power cut can leave zeros past the last write
    path.write_bytes(whole[:sizes[4]] + bytes(4096))
    assert read_stream(path).frames == 5 and read_stream(path).torn_bytes == 4096
    # a last batch whose bytes are not what was written (a write half on disk): torn, not corrupt
    damaged = bytearray(whole[:sizes[4]])
    damaged[sizes[4] - 20] ^= 0xFF
    path.write_bytes(bytes(damaged))
    torn = read_stream(path)
    assert torn.frames == 4 and torn.torn_bytes == sizes[4] - sizes[3]


def test_a_corrupt_middle_is_an_error_naming_the_file_and_the_offset(tmp_path: Path) -> None:
    store = RawStore(tmp_path / "raw")
    path = tmp_path / "raw" / "p" / "imu.arrows"
    sizes = write_sizes(store, path, 5)
    store.close()
    whole = path.read_bytes()
    # a flipped bit in the third batch's data: its checksum fails
    damaged = bytearray(whole)
    damaged[sizes[2] - 20] ^= 0x01
    path.write_bytes(bytes(damaged))
    with pytest.raises(CorruptStreamError) as caught:
        read_stream(path)
    assert caught.value.offset == sizes[1] and caught.value.path == path
    assert str(path) in str(caught.value) and f"byte {sizes[1]}" in str(caught.value) and "checksum" in str(caught.value)
    # the fourth batch's continuation marker overwritten
    damaged = bytearray(whole)
    damaged[sizes[2]:sizes[2] + 4] = b"\x00\x01\x02\x03"
    path.write_bytes(bytes(damaged))
    with pytest.raises(CorruptStreamError, match=f"byte {sizes[2]}: no continuation marker") as caught:
        read_stream(path)
    assert caught.value.offset == sizes[2]
    # bytes after the end-of-stream marker
    path.write_bytes(whole + b"garbage!")
    with pytest.raises(CorruptStreamError, match="after the end-of-stream marker"):
        read_stream(path)
    # a damaged stream is not appended to: a resumed run stops with the error instead of writing after it
    damaged = bytearray(whole)
    damaged[sizes[2] - 20] ^= 0x01
    path.write_bytes(bytes(damaged))
    with pytest.raises(CorruptStreamError):
        RawStore(tmp_path / "raw").append("p/imu", t_ns=np.arange(1), dtheta=np.zeros((1, 3)))


# ----------------------------------------------------------------------------------- a resumed stream
def test_a_resumed_run_continues_its_streams_as_one_stream(tmp_path: Path) -> None:
    store = RawStore(tmp_path / "raw")
    path = tmp_path / "raw" / "p" / "imu.arrows"
    sizes = write_sizes(store, path, 3)
    store.event("_run/phases", phase="p", event="start")
    store.close()  # end-of-stream markers
    store = RawStore(tmp_path / "raw")
    store.append("p/imu", t_ns=np.arange(30, 35, dtype=np.int64), dtheta=np.zeros((5, 3)))
    fourth_end = path.stat().st_size  # the marker was cut off: the fourth batch is [sizes[2], fourth_end)
    store.event("_run/phases", phase="p", event="end")
    store.close()
    assert pl.read_ipc_stream(path)["t_ns"].to_list() == list(range(35))
    assert [json.loads(e)["event"] for e in pl.read_ipc_stream(tmp_path / "raw" / "_run" / "phases.arrows")["event"]] \
        == ["start", "end"]
    # killed mid-append, then resumed: the torn tail is cut off before the next append
    whole = path.read_bytes()
    path.write_bytes(whole[:fourth_end] + whole[sizes[2]:sizes[2] + 60])  # no end-of-stream marker, a torn batch
    assert read_stream(path).torn_bytes == 60
    store = RawStore(tmp_path / "raw")
    store.append("p/imu", t_ns=np.arange(35, 37, dtype=np.int64), dtheta=np.zeros((2, 3)))
    store.close()
    resumed = read_stream(path)
    assert resumed.torn_bytes == 0 and resumed.frames == 5 and resumed.columns["t_ns"].tolist() == list(range(37))
    assert pa.ipc.open_stream(path.read_bytes()).read_all().num_rows == 37
    # opening a store and closing it without appending leaves the files as they were
    before = path.read_bytes()
    store = RawStore(tmp_path / "raw")
    store.close()
    assert path.read_bytes() == before


# ------------------------------------------------------------------------------------ the fsync policy
def test_fsync_at_least_once_a_second_while_data_arrives_before_a_checkpoint_and_on_close(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    synced: list[str] = []
    real_fsync = os.fsync

    def fsync(fd: int) -> None:
        synced.append(os.readlink(f"/proc/self/fd/{fd}"))
        real_fsync(fd)

    monkeypatch.setattr(raw_arrow.os, "fsync", fsync)
    now = [100.0]
    store = RawStore(tmp_path / "raw", clock=lambda: now[0])
    sink = PhaseSink(store, "p", tmp_path / "p.checkpoint.json")
    path = str(tmp_path / "raw" / "p" / "imu.arrows")

    def append_at(t: float) -> None:
        now[0] = t
        sink.append("imu", t_ns=np.arange(2), dtheta=np.zeros((2, 3)))

    append_at(100.0)
    assert str(tmp_path / "raw") in synced and str(tmp_path / "raw" / "p") in synced  # the new entries
    assert path not in synced
    append_at(100.6)
    assert synced.count(path) == 0  # less than a second since the file was opened
    append_at(101.0)
    assert synced.count(path) == 1
    append_at(101.9)
    assert synced.count(path) == 1
    append_at(102.05)
    assert synced.count(path) == 2
    append_at(102.1)
    sink.checkpoint({"steps": 1})  # the raw data is on disk before the checkpoint that counts on it
    assert synced.count(path) == 3
    store.sync()
    assert synced.count(path) == 3  # nothing new to sync
    append_at(102.2)
    store.close()
    assert synced.count(path) == 4


# --------------------------------------------------------------------------------------- older runs
def _legacy_frame(header: dict, payload: bytes = b"") -> bytes:
    """A ``.ttraw`` frame as TipTrack wrote them before the Arrow streams (tiptrack.records.raw_legacy)."""
    header_bytes = json.dumps(header, separators=(",", ":")).encode()
    crc = zlib.crc32(payload, zlib.crc32(header_bytes))
    return struct.pack("<4sIQI", b"TTRF", len(header_bytes), len(payload), crc) + header_bytes + payload


def test_the_ttraw_files_of_older_runs_still_read(tmp_path: Path) -> None:
    raw = tmp_path / "raw"
    (raw / "p").mkdir(parents=True)
    frames = b""
    for k in range(3):
        t_ns, dtheta = np.arange(4, dtype=np.int64) + 4 * k, np.full((4, 3), float(k))
        frames += _legacy_frame({"kind": "data", "stream": "p/imu", "columns": [["t_ns", "<i8", [4]],
                                                                                 ["dtheta", "<f8", [4, 3]]]},
                                t_ns.tobytes() + dtheta.tobytes())
    (raw / "p" / "imu.ttraw").write_bytes(frames + frames[:30])  # and a torn frame
    (raw / "_run").mkdir()
    (raw / "_run" / "phases.ttraw").write_bytes(_legacy_frame({"kind": "event", "stream": "_run/phases", "phase": "p"}))
    old = read_stream(raw / "p" / "imu.ttraw")
    assert old.frames == 3 and len(old) == 12 and old.torn_bytes == 30 and old.columns["dtheta"][-1, 0] == 2.0
    assert read_stream(raw / "_run" / "phases.ttraw").events == [{"phase": "p"}]
    # a run recorded before and resumed after: both files listed, the new one under the stream's name
    store = RawStore(raw)
    store.event("_run/phases", phase="q")
    store.close()
    streams = list_streams(raw)
    assert streams == {"_run/phases": raw / "_run" / "phases.arrows", "_run/phases.ttraw": raw / "_run" / "phases.ttraw",
                       "p/imu": raw / "p" / "imu.ttraw"}
    with pytest.raises(InputError, match="not a raw stream"):
        read_stream(raw / "p" / "imu.txt")


# -------------------------------------------------------------------------------------------- HDF5
def test_export_raw_writes_a_group_per_phase_and_a_dataset_per_column(tmp_path: Path) -> None:
    from tiptrack.cli import app

    store = RawStore(tmp_path / "TT-000005" / "raw")
    sink = PhaseSink(store, "table_check", tmp_path / "c.json")
    for k in range(2):
        sink.append("imu", t_ns=np.arange(5, dtype=np.int64) + 5 * k, dtheta=np.full((5, 3), float(k)),
                    ok=np.array([True, False, True, True, False]), label=np.array(["x"] * 5))
    sink.event("steps", index=0, target_c=25.0)
    store.event("_run/phases", phase="table_check", event="start")
    sink.append("planar@20fps/stage", sync_t_ns=np.arange(2, dtype=np.int64), position_x=np.zeros(2))
    store.close()
    torn = tmp_path / "TT-000005" / "raw" / "table_check" / "imu.arrows"
    torn.write_bytes(torn.read_bytes()[:-8] + b"\xff\xff\xff\xff\x10")  # a kill after a few bytes of an append
    out = tmp_path / "out" / "run.h5"
    result = CliRunner().invoke(app, ["export-raw", str(tmp_path / "TT-000005"), "--hdf5", str(out)])
    assert result.exit_code == 0, result.output
    assert "4 streams, 12 rows, 2 events" in result.output and "table_check/imu: 5 torn bytes" in result.output
    with h5py.File(out, "r") as h5:
        assert h5.attrs["format"] == "tiptrack-raw-hdf5/1" and h5.attrs["streams"] == 4
        imu = h5["table_check/imu"]
        assert imu.attrs["rows"] == 10 and imu.attrs["frames"] == 2 and imu.attrs["torn_bytes"] == 5
        assert imu["t_ns"][:].tolist() == list(range(10)) and imu["dtheta"].shape == (10, 3)
        assert imu["ok"].dtype == np.uint8 and imu["ok"].attrs["logical"] == 1 and imu["ok"][:3].tolist() == [1, 0, 1]
        assert imu["label"].asstr()[0] == "x"
        assert json.loads(h5["table_check/steps/events"].asstr()[0]) == {"index": 0, "target_c": 25.0}
        assert h5["_run/phases"].attrs["kind"] == "events"
        stage = h5["table_check/planar_20fps/stage"]  # named as its file, the name as recorded an attribute
        assert stage.attrs["stream"] == "table_check/planar@20fps/stage" and stage["position_x"].shape == (2,)
    assert not out.with_name("run.h5.partial").exists()
    result = CliRunner().invoke(app, ["export-raw", str(tmp_path), "--hdf5", str(out)])
    assert result.exit_code != 0 and "no raw/ folder" in str(result.exception)
