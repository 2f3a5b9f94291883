"""The run's sentinel: a small process that outlives a killed run and closes its record.

The runner starts ``python -m tiptrack.run.sentinel RECORD PID`` with a pipe on its standard input and keeps
the pipe's write end open for its whole life. When the run process dies in any way (kill -9 included) the pipe
reaches end-of-file; if the record still says RUNNING for that process, the sentinel marks the run and its
running phase ABORTED with the reason. A run that ends normally closes its record first, so the sentinel leaves
it alone. It runs in its own session, so a Ctrl-C on the terminal does not reach it.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path


def start_sentinel(record_path: Path, pid: int) -> subprocess.Popen[bytes] | None:
    try:
        return subprocess.Popen([sys.executable, "-m", "tiptrack.run.sentinel", str(record_path), str(pid)],
                                stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                start_new_session=True, close_fds=True)
    except OSError:
        return None


def stop_sentinel(sentinel: subprocess.Popen[bytes] | None) -> None:
    if sentinel is None:
        return
    try:
        assert sentinel.stdin is not None
        sentinel.stdin.close()
        sentinel.wait(timeout=10)
    except (OSError, subprocess.TimeoutExpired):
        pass


def main(arguments: list[str]) -> int:
    record_path, pid = Path(arguments[0]), int(arguments[1])
    sys.stdin.buffer.read()  # returns at end-of-file: the run process has closed the pipe or died
    from tiptrack.records.record import close_stale, load_record

    try:
        record = load_record(record_path)
    except Exception:  # noqa: BLE001 - nothing to fix if the record cannot be read
        return 1
    if record.outcome != "RUNNING" or not any(a.pid == pid and a.outcome == "RUNNING" for a in record.attempts):
        return 0
    if close_stale(record, f"the run process (pid {pid}) ended without closing its record "
                           "(killed with SIGKILL, or crashed); the devices were not put safe by the run"):
        record.save(record_path)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
