"""Stations: a YAML file naming each device's driver, port and settings (config.py), the protocol procedures and
the runner see (protocol.py), and the factory that opens a station on the emulated world or on the bench
(factory.py: the one module of the package that knows both).

    from tiptrack.station import load_station, open_station
    with open_station(load_station("emulated"), seed=1) as st:
        st.table.spin(1, 30.0)

The factory's names are loaded when first used, so that importing the station's configuration or protocol does
not load the emulated world.
"""

from __future__ import annotations

from typing import Any

from tiptrack.station.config import StationConfig, load_station, parse_station
from tiptrack.station.report import DeviceCheck, SafeReport, SafeResult, SelfCheckReport

_FACTORY = ("EmulatedOnly", "EmulatorOverrides", "Station", "StationCheckFailed", "open_station")


def __getattr__(name: str) -> Any:
    if name in _FACTORY:
        from tiptrack.station import factory

        return getattr(factory, name)
    raise AttributeError(f"module 'tiptrack.station' has no attribute {name!r}")


__all__ = [
    "DeviceCheck",
    "EmulatedOnly",
    "EmulatorOverrides",
    "SafeReport",
    "SafeResult",
    "SelfCheckReport",
    "Station",
    "StationCheckFailed",
    "StationConfig",
    "load_station",
    "open_station",
    "parse_station",
]
