"""The run log and the wire trace (rig/tiptrack/logs.py): records from several threads and from the drivers'
traces of an emulated bench (turntable, chamber, IMU on their pseudo-terminals) land in the file, one parseable
line each; a second use appends; the handler goes and the levels come back afterwards, on an exception too;
identical polls and an unrequested stream are bounded; with DEBUG off nothing is formatted."""

from __future__ import annotations

import logging
import threading
from collections.abc import Iterator
from datetime import datetime, timedelta, timezone
from pathlib import Path

import pytest

from tiptrack.devices.errors import DeviceLimitError
from tiptrack.devices.esp300 import Esp300Config, Esp300Table
from tiptrack.devices.imu_mip import MipImu, MipImuConfig
from tiptrack.devices.watlow_f4 import WatlowF4Chamber, WatlowF4Config
from tiptrack.emulators.serial_bench import SerialBench, SerialBenchConfig
from tiptrack.logs import (
    LINE,
    ROOT,
    WIRE,
    ByteTrace,
    ExchangeTrace,
    console_logging,
    format_bytes,
    logged,
    run_log,
    trace_bytes,
    wire_logger,
)

pytestmark = pytest.mark.timeout(60)


@pytest.fixture(autouse=True)
def package_logger() -> Iterator[logging.Logger]:
    """The ``tiptrack`` logger as the test found it, back afterwards (its level and handlers)."""
    logger = logging.getLogger(ROOT)
    level, handlers = logger.level, list(logger.handlers)
    yield logger
    for handler in logger.handlers:
        if handler not in handlers:
            logger.removeHandler(handler)
    logger.setLevel(level)


def _records(path: Path) -> list[dict[str, str]]:
    records = []
    for line in path.read_text(encoding="utf-8").splitlines():
        match = LINE.match(line)
        assert match, f"unparseable line {line!r}"
        records.append(match.groupdict())
    return records


def _messages(path: Path, name: str) -> list[str]:
    return [r["message"] for r in _records(path) if r["name"] == name]


# -------------------------------------------------------------------------------------------------- run log
def test_records_from_several_threads_are_whole_lines_that_parse(tmp_path: Path) -> None:
    path = tmp_path / "runs" / "r1" / "run.log"  # the folder does not exist yet
    before = datetime.now(timezone.utc)

    def worker(k: int) -> None:
        log = logging.getLogger(f"tiptrack.test.worker{k}")
        for i in range(200):
            log.debug("record %d of worker %d", i, k)

    with run_log(path) as written:
        assert written == path
        threads = [threading.Thread(target=worker, args=(k,)) for k in range(4)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
        logging.getLogger("tiptrack.test").error("two\nlines")
        try:
            raise RuntimeError("boom")
        except RuntimeError:
            logging.getLogger("tiptrack.test").exception("with a traceback")
    after = datetime.now(timezone.utc)
    records = _records(path)
    assert len(records) == 4 * 200 + 2
    got = {(r["name"], r["message"]) for r in records if r["level"] == "DEBUG"}
    assert got == {(f"tiptrack.test.worker{k}", f"record {i} of worker {k}") for k in range(4) for i in range(200)}
    for record in records:
        stamp = datetime.strptime(record["time"], "%Y-%m-%dT%H:%M:%S.%fZ").replace(tzinfo=timezone.utc)
        assert before - timedelta(milliseconds=1) <= stamp <= after  # UTC wall time, milliseconds
    assert records[-2]["level"] == "ERROR" and records[-2]["message"] == "two\\nlines"
    traceback = records[-1]["message"]
    assert traceback.startswith("with a traceback\\nTraceback") and "RuntimeError: boom" in traceback


def test_a_second_use_appends_and_afterwards_nothing_is_left_behind(tmp_path: Path,
                                                                    package_logger: logging.Logger) -> None:
    path = tmp_path / "run.log"
    package_logger.setLevel(logging.WARNING)
    handlers = list(package_logger.handlers)
    log = logging.getLogger("tiptrack.test")
    with run_log(path):
        assert package_logger.level == logging.DEBUG
        (handler,) = [h for h in package_logger.handlers if h not in handlers]
        log.info("first run")
    assert package_logger.handlers == handlers and package_logger.level == logging.WARNING
    assert handler.stream is None  # type: ignore[attr-defined]  # closed
    log.warning("between the runs")  # no run log: not in the file
    with pytest.raises(RuntimeError):
        with run_log(path, level=logging.INFO):
            log.debug("below the run log's level")
            log.info("resumed run")
            raise RuntimeError("the run fails")
    assert package_logger.handlers == handlers and package_logger.level == logging.WARNING
    assert [r["message"] for r in _records(path)] == ["first run", "resumed run"]


def test_a_more_verbose_logger_is_left_as_it_is(tmp_path: Path, package_logger: logging.Logger) -> None:
    package_logger.setLevel(logging.DEBUG)
    with run_log(tmp_path / "run.log", level=logging.INFO):
        assert package_logger.level == logging.DEBUG
        logging.getLogger("tiptrack.test").debug("not for this file")
    assert package_logger.level == logging.DEBUG
    assert _records(tmp_path / "run.log") == []


def test_console_logging_writes_warnings_compactly_and_installs_once(capsys: pytest.CaptureFixture[str],
                                                                     package_logger: logging.Logger) -> None:
    handler = console_logging()
    assert console_logging() is handler
    logging.getLogger("tiptrack.test").info("quiet")
    logging.getLogger("tiptrack.test").warning("careful")
    assert capsys.readouterr().err == "WARNING tiptrack.test: careful\n"
    console_logging(logging.INFO)
    logging.getLogger("tiptrack.test").info("now shown")
    assert capsys.readouterr().err == "INFO tiptrack.test: now shown\n"


def test_a_logged_error_is_kept_as_text_not_as_the_error(package_logger: logging.Logger) -> None:
    # a handler that keeps records (pytest's capture) must not keep the raised error's traceback and frames alive
    kept: list[logging.LogRecord] = []
    handler = logging.Handler()
    handler.emit = kept.append  # type: ignore[method-assign]
    package_logger.addHandler(handler)
    log = logging.getLogger("tiptrack.test")
    with pytest.raises(DeviceLimitError):
        raise logged(log, DeviceLimitError("turntable /dev/pts/9", "axis 2: target 120 deg outside [-90, 90]"))
    (record,) = kept
    assert record.levelno == logging.WARNING and record.getMessage().startswith("turntable /dev/pts/9: axis 2")
    assert all(isinstance(arg, str) for arg in record.args)  # type: ignore[union-attr]


# ------------------------------------------------------------------------------------------------ the trace
class Unformattable:
    """Data that fails the moment anything looks at it."""

    def _fail(self, *args: object) -> str:
        raise AssertionError("formatted although DEBUG is off")

    __repr__ = __str__ = __format__ = __bytes__ = _fail  # type: ignore[assignment]
    __len__ = __bool__ = __getitem__ = hex = _fail  # type: ignore[assignment]


def test_with_debug_off_the_trace_formats_nothing(package_logger: logging.Logger) -> None:
    package_logger.setLevel(logging.INFO)
    stub = Unformattable()
    logger = wire_logger("turntable /dev/pts/9")
    assert logger.name == f"{WIRE}.turntable"
    trace_bytes(logger, "tx", stub)  # type: ignore[arg-type]
    stream = ByteTrace(logger)
    stream.tx(stub)  # type: ignore[arg-type]
    stream.rx(stub)  # type: ignore[arg-type]
    stream.flush()
    exchanges = ExchangeTrace("turntable")
    exchanges.exchange(stub, stub)  # type: ignore[arg-type]
    exchanges.exchange(stub, stub, poll=True)  # type: ignore[arg-type]
    exchanges.event("%s", stub)
    package_logger.setLevel(logging.DEBUG)  # the stub does notice formatting
    with pytest.raises(AssertionError):
        trace_bytes(logger, "tx", stub)  # type: ignore[arg-type]


def test_hex_is_grouped_in_words_and_cut_with_the_total() -> None:
    assert format_bytes(bytes.fromhex("75650c020206f0f7")) == "7565 0c02 0206 f0f7"
    assert format_bytes(bytes.fromhex("010300640001c5d5"), group=1) == "01 03 00 64 00 01 c5 d5"
    assert format_bytes(bytes(range(100)), limit=4) == "0001 0203 ... (100 B)"


def test_identical_polls_are_one_line_and_a_count_commands_are_all_written(tmp_path: Path) -> None:
    path = tmp_path / "run.log"
    with run_log(path):
        trace = ExchangeTrace("table", quiet_s=3600.0)
        for _ in range(5):
            trace.exchange("1MD?", "0", poll=True)
            trace.exchange("2TP?", "10.0", poll=True)  # another poll in between keeps its own run
        trace.exchange("1MD?", "1", poll=True)
        for _ in range(2):
            trace.exchange("1PA0;TE?", "0")
        trace.exchange("2TP?", "10.0", poll=True)
        trace.exchange("2TP?", "10.0", poll=True)
        trace.flush()
        often = ExchangeTrace("often", quiet_s=0.0)  # a long run of repeats still shows, every quiet_s
        for _ in range(3):
            often.exchange("S?", "7", poll=True)
    assert _messages(path, f"{WIRE}.table") == [
        "1MD? -> 0", "2TP? -> 10.0", "1MD? -> 0 (4 more times)", "1MD? -> 1",
        "2TP? -> 10.0 (4 more times)", "1PA0;TE? -> 0", "1PA0;TE? -> 0",
        "2TP? -> 10.0", "2TP? -> 10.0 (1 more time)",
    ]
    assert _messages(path, f"{WIRE}.often") == ["S? -> 7", "S? -> 7 (1 more time)", "S? -> 7 (1 more time)"]


def test_reads_that_answer_a_write_are_written_a_stream_is_summarised(tmp_path: Path) -> None:
    path = tmp_path / "run.log"
    with run_log(path):
        trace = ByteTrace(wire_logger("imu"), answer_reads=2, summary_s=3600.0)
        trace.tx(b"\x75\x65")
        for data in (b"\x01", b"", b"\x02", b"\x03" * 20, b"\x04" * 10):
            trace.rx(data)
        trace.tx(b"\x75\x66")  # the pending summary first
        trace.rx(b"\x05")
    messages = _messages(path, f"{WIRE}.imu")
    assert messages[:3] == ["tx 7565", "rx 01", "rx 02"]
    assert messages[3].startswith("rx stream: 2 reads, 30 B in ")
    assert messages[3].endswith("; first 0303 0303 0303 0303 0303 0303 0303 0303 ... (20 B)")
    assert messages[4:] == ["tx 7566", "rx 05"]


# ------------------------------------------------------------------------------ the drivers on the bench
def test_the_drivers_trace_their_exchanges_into_the_run_log(tmp_path: Path) -> None:
    path = tmp_path / "run" / "run.log"
    with SerialBench(SerialBenchConfig(speed=20.0, serve_gx1=False)) as bench, run_log(path):
        table = Esp300Table(Esp300Config(bench.endpoints()["turntable"]), bench.clock)
        table.open()
        table.motor_on(1)
        table.move_to(1, 20.0, velocity_dps=20.0)  # a second of polling 'motion done'
        table.wait_done(1, 10.0)
        with pytest.raises(DeviceLimitError):
            table.move_to(2, 120.0)
        table.close()
        chamber = WatlowF4Chamber(WatlowF4Config(bench.endpoints()["chamber"]), bench.clock)
        chamber.open()
        chamber.temperature_c()
        chamber.close()
        imu = MipImu(MipImuConfig(bench.endpoints()["imu"]), bench.clock)
        imu.open()
        imu.start_stream(100.0)
        imu.read(500)
        imu.stop_stream()
        imu.close()
    records = _records(path)

    table_lines = _messages(path, f"{WIRE}.turntable")
    assert table_lines[1].startswith("VE? -> ESP300 Version 3.08")
    assert "1SN7;TE? -> 0" in table_lines and "1MO;TE? -> 0" in table_lines
    assert "1VA20.00000;1PA20.00000;TE? -> 0" in table_lines
    polls = [m for m in table_lines if m.startswith("1MD?")]
    assert polls[0] == "1MD? -> 0" and polls[-1] == "1MD? -> 1" and polls[1].startswith("1MD? -> 0 (")
    assert len(polls) == 3  # some twenty polls: the first, the count, the answer that ended them
    warnings = [r for r in records if r["level"] == "WARNING"]
    assert [r["name"] for r in warnings] == ["tiptrack.devices.esp300"]
    assert "turntable" in warnings[0]["message"] and "outside" in warnings[0]["message"]

    chamber_lines = _messages(path, f"{WIRE}.chamber")
    assert "tx 01 03 00 64 00 01 c5 d5: unit 1 read holding registers (3) PV (100) x1" in chamber_lines
    assert any(m.startswith("rx 01 03 02 ") and ": read holding registers (3) PV (100) -> " in m for m in chamber_lines)

    imu_lines = _messages(path, f"{WIRE}.imu")
    assert imu_lines[0].startswith("open ") and imu_lines[-1].startswith("closed ")
    assert all(m.startswith(("tx 7565 ", "rx 7565 ", "rx stream: ", "open", "closed")) for m in imu_lines)
    assert sum(m.startswith("tx ") for m in imu_lines) >= 5
    assert any(m.startswith("rx stream: ") for m in imu_lines)
