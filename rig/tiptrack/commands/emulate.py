"""``tiptrack emulate``: serve the emulated station for any client, until stopped."""

from __future__ import annotations

import json
import os
import signal
import sys
import tempfile
import threading
from pathlib import Path
from typing import Any, Optional

import typer

from tiptrack.errors import InputError


def serve(station: str, seed: int, speed: Optional[float], backdoor: Optional[Path],
          ready: Any = None, stop: threading.Event | None = None) -> int:
    """Start the emulated world of ``station``, print its endpoints as one JSON line on stdout, serve until
    ``stop`` is set (SIGINT/SIGTERM from the command), then stop everything. Returns the exit code."""
    from tiptrack.emulators.emulated_station import EmulatedStation
    from tiptrack.station.config import load_station
    from tiptrack.station.factory import emulator_spec

    config = load_station(station)
    if not config.emulated:
        raise InputError("is a hardware station; `tiptrack emulate` serves emulated stations only",
                         where=str(config.source), value=config.name)
    if speed is not None and not speed > 0:
        raise InputError("must be positive (omit it, or 0, for as fast as possible)", where="--speed", value=speed)
    stop = stop or threading.Event()
    own_dir = None
    if backdoor is None:
        own_dir = tempfile.mkdtemp(prefix="tiptrack-emulate-")
        backdoor = Path(own_dir) / "backdoor.sock"
    emulator = EmulatedStation(emulator_spec(config, seed=seed, speed=speed))
    try:
        emulator.start()
        emulator.serve_backdoor(str(backdoor))
        print(json.dumps(emulator.endpoints()), flush=True)
        if ready is not None:
            ready(emulator)
        while not stop.wait(0.2):
            if emulator.world.error is not None:
                print(f"error: the emulated world stopped: {emulator.world.error!r}", file=sys.stderr, flush=True)
                return 1
        return 0
    finally:
        emulator.stop()
        if own_dir is not None:
            try:
                os.rmdir(own_dir)
            except OSError:
                pass


def register(app: typer.Typer) -> None:
    """Add this command to the CLI."""

    @app.command("emulate")
    def emulate(
        station: str = typer.Option("emulated", "--station", help="emulated station: built-in name or YAML file"),
        seed: int = typer.Option(1, "--seed", help="seeds the IMU's true errors (bias, scale factor, noise)"),
        speed: float = typer.Option(1.0, "--speed",
                                    help="simulated seconds per wall second; 0 = as fast as possible"),
        backdoor: Optional[Path] = typer.Option(None, "--backdoor",
                                                help="Unix socket path for the backdoor (default: a temp dir)"),
    ) -> None:
        """Serve the emulated station on its real transports until stopped.

        Prints ONE JSON object on stdout, then runs until SIGINT or SIGTERM. Keys:

        \b
        imu, imu_gx1   IMU pty paths (MIP; 3DM-GX1 binary)
        turntable      ESP300 ASCII pty path
        chamber        Watlow F4 Modbus RTU pty path
        stage          {"port", "interface": "slcan", "bitrate",
                        "nodes": {"x": 1, ...}, "counts_per_m"}
        cameras        {"addresses": [...], "netns": path or null}
        backdoor       {"unix_socket": path}, JSON lines:
                       {"op": "truth"}, {"op": "inject", ...}

        Any client works: pyserial or a terminal on the ptys, minimalmodbus on
        the chamber, python-can with canopen (interface slcan) on the stage.
        At --speed 1 (the default) the world runs in wall time, as third-party
        tools with wall-clock timeouts expect. See docs/serial-devices.md.
        """
        stop = threading.Event()
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, lambda *_: stop.set())
        code = serve(station, seed, None if speed == 0 else speed, backdoor, stop=stop)
        raise typer.Exit(code)
