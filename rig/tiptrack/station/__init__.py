"""Stations: a YAML file naming each device's driver, port and settings (config.py), and the factory that opens
them on the emulated world or on the bench (factory.py).

    from tiptrack.station import load_station, open_station
    with open_station(load_station("emulated"), seed=1) as st:
        st.table.spin(1, 30.0)
"""

from tiptrack.station.config import StationConfig, load_station, parse_station
from tiptrack.station.factory import EmulatedOnly, EmulatorOverrides, Station, StationCheckFailed, open_station
from tiptrack.station.report import DeviceCheck, SafeReport, SafeResult, SelfCheckReport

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
