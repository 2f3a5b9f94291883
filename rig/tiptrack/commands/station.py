"""``tiptrack station serve`` (the operator's station: a web interface for the line, docs/station-interface.md)
and ``tiptrack station hash-password`` (a password's hash for the users file)."""

from __future__ import annotations

import getpass
import logging
import sys
from pathlib import Path
from typing import Optional

import typer

from tiptrack.commands.run import operator_default
from tiptrack.errors import InputError

logger = logging.getLogger(__name__)


def register(app: typer.Typer) -> None:
    station = typer.Typer(help="The operator's station: a web interface for the line (docs/station-interface.md).",
                          no_args_is_help=True)
    app.add_typer(station, name="station")

    @station.command("serve")
    def serve(
        station_file: str = typer.Option("emulated", "--station", help="station: 'emulated' (built in) or a station "
                                                                      "YAML file"),
        out: Path = typer.Option(Path("out/station"), "--out", help="output folder of the runs (DIR/SERIAL/, "
                                                                    "DIR/results.sqlite)"),
        bind: str = typer.Option("127.0.0.1", "--bind", help="address to listen on; any but loopback needs --users"),
        port: int = typer.Option(8080, "--port", help="TCP port (0: any free one, printed)"),
        users: Optional[Path] = typer.Option(None, "--users", help="users file (YAML: name, role, scrypt password "
                                                                   "hash); required off loopback"),
        operator: str = typer.Option("web", "--operator", help="who answers the prompts: 'web' (a person in the "
                                                               "browser, the default), 'emulated' or "
                                                               "'emulated:SOCKET'"),
        operator_name: str = typer.Option(operator_default(), "--operator-name",
                                          help="who acts on loopback without --users (default: $USER)"),
        phases: Optional[str] = typer.Option(None, "--phases", help="comma-separated phases of every run (default: "
                                                                    "the production sequence); an engineer can "
                                                                    "change them in the interface"),
        limits: Optional[Path] = typer.Option(None, "--limits", help="the product limits file (default: the "
                                                                     "shipped one)"),
        seed: Optional[int] = typer.Option(None, "--seed", help="emulated station: seed (default 1)"),
        speed: Optional[float] = typer.Option(None, "--speed", help="emulated station: simulated seconds per wall "
                                                                    "second (default: as fast as possible)"),
        db: Optional[str] = typer.Option(None, "--db", help="the line's central results database URL"),
        state_dir: Optional[Path] = typer.Option(None, "--state-dir", help="where the station's broken latch lives"),
    ) -> None:
        """Serve the station interface: start runs by scanning the serial, follow them live, answer the operator's
        prompts, abort, see the verdict and the report, and the recent runs with today's yield. The runs are
        `tiptrack run`'s, through the same runner. Loopback without credentials by default; any other --bind
        needs --users (HTTP Basic, roles operator < technician < engineer)."""
        import uvicorn

        from tiptrack.commands.run import station_opener
        from tiptrack.operators import parse_operator
        from tiptrack.run.runner import RunSettings
        from tiptrack.station.config import load_station
        from tiptrack.web.app import create_app
        from tiptrack.web.auth import Authenticator, is_loopback, load_users
        from tiptrack.web.service import StationService, StationSettings

        if not 0 <= port <= 65535:
            raise InputError("is a TCP port, 0 to 65535", where="--port", value=port)
        if not is_loopback(bind) and users is None:
            raise InputError("the station interface listens off loopback only with authentication: give --users "
                             "FILE (tiptrack station hash-password makes its hashes), or bind 127.0.0.1",
                             where="--bind", value=bind)
        parse_operator(operator)
        config = load_station(station_file)
        chosen = tuple(p.strip() for p in phases.split(",") if p.strip()) if phases else None
        base = RunSettings(tool_serial="", out=out.expanduser(), station=station_file, seed=seed, speed=speed,
                           phases=chosen, operator=operator, db_url=db, state_dir=state_dir, limits=limits)
        service = StationService(StationSettings(base, users), station_opener())
        service.change_sequence(",".join(chosen or ()), str(limits or ""), operator_name)  # checked now
        auth = Authenticator(load_users(users) if users is not None else None, operator_name)
        application = create_app(service, auth, config.name)
        server = uvicorn.Server(uvicorn.Config(application, host=bind, port=port, log_level="warning",
                                               timeout_graceful_shutdown=2, access_log=False))
        original_startup = server.startup

        async def startup(sockets: object = None) -> None:
            await original_startup(sockets=sockets)  # type: ignore[arg-type]
            for s in server.servers:
                for sock in s.sockets:
                    host, bound_port = sock.getsockname()[:2]
                    typer.echo(f"station interface on http://{host}:{bound_port}/ (station {config.name}, "
                               f"runs in {out})", err=False)
                    sys.stdout.flush()

        server.startup = startup  # type: ignore[method-assign]
        server.run()

    @station.command("hash-password")
    def hash_password_command(
        password_stdin: bool = typer.Option(False, "--stdin", help="read the password from standard input"),
    ) -> None:
        """Print a password's scrypt hash for the users file's ``password`` field."""
        from tiptrack.web.auth import hash_password

        password = sys.stdin.readline().rstrip("\n") if password_stdin else getpass.getpass("password: ")
        typer.echo(hash_password(password))
