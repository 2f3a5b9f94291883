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
          ready: Any = None, stop: threading.Event | None = None, write_station: Optional[Path] = None,
          tool_serial: str = "", unit: Optional[str] = None) -> int:
    """Start the emulated world of ``station``, print its endpoints as one JSON line on stdout (and, with
    ``write_station``, write a hardware-style station file for it), serve until ``stop`` is set (SIGINT/SIGTERM
    from the command), then stop everything. ``unit``: the emulated unit's profile (a shipped name or a file;
    None: as drawn). Returns the exit code."""
    from tiptrack.station.config import load_station
    from tiptrack.station.factory import remote_station_document, start_emulator
    from tiptrack.station.unit_profile import load_unit_profile

    config = load_station(station)
    if not config.emulated:
        raise InputError("is a hardware station; `tiptrack emulate` serves emulated stations only",
                         where=str(config.source), value=config.name)
    if speed is not None and not speed > 0:
        raise InputError("must be positive (omit it, or 0, for as fast as possible)", where="--speed", value=speed)
    profile = load_unit_profile(unit) if unit is not None else None
    stop = stop or threading.Event()
    own_dir = None
    if backdoor is None:
        own_dir = tempfile.mkdtemp(prefix="tiptrack-emulate-")
        backdoor = Path(own_dir) / "backdoor.sock"
    emulator = start_emulator(config, seed=seed, speed=speed, tool_serial=tool_serial,
                              await_host=write_station is not None, unit=profile)
    try:
        emulator.serve_backdoor(str(backdoor))
        if write_station is not None:
            _write_station(write_station, remote_station_document(config, emulator, str(backdoor)), seed,
                           profile.name if profile is not None else None)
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


def _write_station(path: Path, document: dict[str, Any], seed: int, unit: str | None = None) -> None:
    import yaml

    header = ("# A station file for an emulated world served by `tiptrack emulate` (seed %d): every device on the\n"
              "# emulator's real transport, the cameras in its network namespace, and the station's clock from\n"
              "# the emulator (its backdoor socket). Valid while that emulator runs; point any station tool at it\n"
              "# (`tiptrack run --station FILE`, `pytest hil_tests --station FILE`).\n" % seed)
    if unit is not None:
        header += f"# The emulated unit: unit profile {unit}.\n"
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(header + yaml.safe_dump(document, sort_keys=False))
    except OSError as error:
        raise InputError(f"cannot write the station file ({error.strerror})", where="--write-station",
                         value=str(path)) from None


def register(app: typer.Typer) -> None:
    """Add this command to the CLI."""

    @app.command("emulate")
    def emulate(
        station: str = typer.Option("emulated", "--station", help="emulated station: built-in name or YAML file"),
        seed: int = typer.Option(1, "--seed", help="seeds the IMU's true errors (bias, scale factor, noise)"),
        speed: Optional[float] = typer.Option(
            None, "--speed", help="simulated seconds per wall second; 0 = as fast as possible. Default 1 (wall time, "
                                  "as third-party tools with wall-clock timeouts expect); with --write-station, 0: "
                                  "the station file's clock is the emulator's, so its clients run on simulated time"),
        backdoor: Optional[Path] = typer.Option(None, "--backdoor",
                                                help="Unix socket path for the backdoor (default: a temp dir)"),
        write_station: Optional[Path] = typer.Option(
            None, "--write-station", help="write a hardware-style station file for this emulator (its ports, its "
                                          "cameras' network namespace, its clock) for `tiptrack run --station FILE`"),
        tool_serial: str = typer.Option("", "--tool-serial", help="the label on the emulated tool, what its operator "
                                                                 "scans (default TT- and the seed in six digits)"),
        unit: Optional[str] = typer.Option(None, "--unit", help="the emulated unit's profile, a limit sample with "
                                                                "known faults (a shipped name, e.g. golden or "
                                                                "noisy-gyro-x, or a YAML file; default: as drawn)"),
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
                       {"op": "truth"}, {"op": "inject", ...},
                       {"op": "operator", "action": ...},
                       {"op": "clock", "call": ...}

        Any client works: pyserial or a terminal on the ptys, minimalmodbus on
        the chamber, python-can with canopen (interface slcan) on the stage.
        At --speed 1 (the default) the world runs in wall time, as third-party
        tools with wall-clock timeouts expect. See docs/serial-devices.md.

        With --write-station FILE it also writes a station file whose ports
        are these endpoints and whose clock is this world's, so that
        `tiptrack run --station FILE --operator emulated:SOCKET` runs the
        production sequence against it from another process, on the same
        simulated time as in process (docs/architecture.md).
        """
        stop = threading.Event()
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, lambda *_: stop.set())
        if speed is None:
            speed = 0.0 if write_station is not None else 1.0
        code = serve(station, seed, None if speed == 0 else speed, backdoor, stop=stop, write_station=write_station,
                     tool_serial=tool_serial, unit=unit)
        raise typer.Exit(code)
