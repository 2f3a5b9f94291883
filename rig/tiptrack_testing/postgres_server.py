"""A throw-away PostgreSQL server for tests: ``initdb`` in a temporary folder, ``pg_ctl`` to start and stop it,
listening on a Unix socket only (no TCP port), trust authentication for the user ``tiptrack``.

PostgreSQL refuses to run as root: as root, the server runs as an unprivileged user (``nobody``) through
``runuser``, or ``setpriv`` where there is no ``runuser``, and its folder belongs to that user.
"""

from __future__ import annotations

import glob
import os
import pwd
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

USER = "tiptrack"
DATABASE = "tiptrack"


def server_bin() -> Path | None:
    """The newest ``/usr/lib/postgresql/VERSION/bin`` with initdb, pg_ctl and postgres, or None."""
    found = []
    for folder in glob.glob("/usr/lib/postgresql/*/bin"):
        version = Path(folder).parent.name
        if all((Path(folder) / tool).is_file() for tool in ("initdb", "pg_ctl", "postgres")) and version.isdigit():
            found.append((int(version), Path(folder)))
    return max(found)[1] if found else None


def run_as_prefix(account: str = "nobody") -> list[str] | None:
    """What to put before a command so it runs unprivileged: [] when not root, runuser or setpriv as root;
    None when there is no way."""
    if os.geteuid() != 0:
        return []
    try:
        entry = pwd.getpwnam(account)
    except KeyError:
        return None
    if shutil.which("runuser"):
        return ["runuser", "-u", account, "--"]
    if shutil.which("setpriv"):
        return ["setpriv", f"--reuid={entry.pw_uid}", f"--regid={entry.pw_gid}", "--clear-groups"]
    return None


def unavailable_reason() -> str | None:
    """Why a test server cannot be had here, or None."""
    if server_bin() is None:
        return ("no PostgreSQL server binaries under /usr/lib/postgresql/*/bin (tools/bootstrap installs Debian's "
                "postgresql)")
    if run_as_prefix() is None:
        return "running as root with neither runuser nor setpriv, or no user 'nobody', to run PostgreSQL unprivileged"
    return None


@dataclass
class PostgresServer:
    folder: Path
    bin: Path
    prefix: list[str]
    port: int = 5432  # names the socket file only: the server listens on no TCP port

    @property
    def socket_dir(self) -> Path:
        return self.folder / "socket"

    @property
    def data(self) -> Path:
        return self.folder / "data"

    def url(self, database: str = DATABASE) -> str:
        return f"postgresql+psycopg://{USER}@/{database}?host={self.socket_dir}&port={self.port}"

    def _run(self, *command: str, timeout: float = 60) -> None:
        result = subprocess.run([*self.prefix, *command], cwd=self.folder, capture_output=True, text=True,
                                timeout=timeout)
        if result.returncode != 0:
            log = (self.folder / "server.log")
            tail = log.read_text()[-2000:] if log.is_file() else ""
            raise RuntimeError(f"{' '.join(command)} failed ({result.returncode}): {result.stdout}{result.stderr}"
                               f"{tail}")

    def start(self) -> None:
        options = f"-c listen_addresses='' -k {self.socket_dir} -p {self.port} -c fsync=off"
        self._run(str(self.bin / "pg_ctl"), "-D", str(self.data), "-l", str(self.folder / "server.log"),
                  "-o", options, "-w", "-t", "30", "start")

    def stop(self) -> None:
        self._run(str(self.bin / "pg_ctl"), "-D", str(self.data), "-m", "fast", "-w", "-t", "30", "stop")

    def running(self) -> bool:
        return (self.data / "postmaster.pid").exists()

    def close(self) -> None:
        try:
            if self.running():
                self.stop()
        finally:
            shutil.rmtree(self.folder, ignore_errors=True)


def start_server() -> PostgresServer:
    """initdb, start, and create the ``tiptrack`` database. RuntimeError if unavailable (see
    :func:`unavailable_reason`)."""
    reason = unavailable_reason()
    if reason is not None:
        raise RuntimeError(reason)
    binaries, prefix = server_bin(), run_as_prefix()
    assert binaries is not None and prefix is not None
    folder = Path(tempfile.mkdtemp(prefix="tiptrack-pg-"))
    server = PostgresServer(folder=folder, bin=binaries, prefix=prefix)
    try:
        server.socket_dir.mkdir()
        if os.geteuid() == 0:
            entry = pwd.getpwnam("nobody")
            for path in (folder, server.socket_dir):
                os.chown(path, entry.pw_uid, entry.pw_gid)
        server._run(str(binaries / "initdb"), "-D", str(server.data), "-U", USER, "--auth=trust", "-E", "UTF8",
                    "--no-sync", "--no-instructions")
        server.start()
        import psycopg

        with psycopg.connect(host=str(server.socket_dir), port=server.port, user=USER, dbname="postgres",
                             autocommit=True) as connection:
            connection.execute(f"CREATE DATABASE {DATABASE}")
    except BaseException:
        server.close()
        raise
    return server
