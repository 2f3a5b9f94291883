"""The worlds the conformance suite runs its implementations on (rig/tests/conformance/).

Each module of the suite checks one protocol of tiptrack.devices.interfaces (or tiptrack.station.protocol) as its
docstrings state it, parametrized over every implementation of that protocol: a new driver or stand-in is added
by adding one parameter to the module's ``IMPLEMENTATIONS``. The implementations run on the emulator's real
transports (pseudo-terminals, the slcan adapter, GigE Vision on loopback in a network namespace), never on mocks;
the tests read the emulator's truth to see that a promised effect happened (procedures never do).

The worlds are module-scoped: every module that asks for one opens its own and closes it when the module ends
(opening the full emulated station takes about a second, the serial bench a fraction of one).
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from tiptrack.station import open_station
from tiptrack.station.factory import Station as FactoryStation
from tiptrack_testing.emulated_bench import EmulatedBench


@pytest.fixture(scope="module")
def emulated_station() -> Iterator[FactoryStation]:
    """The built-in emulated station (every driver on its emulated endpoint, the emulated operator, seed 1, as
    fast as the machine goes), self-checked; closed safe when the module ends."""
    with open_station("emulated", seed=1) as station:
        yield station


@pytest.fixture(scope="module")
def serial_bench() -> Iterator[EmulatedBench]:
    """The test support's serial bench (rate table, chamber, IMU; no stage, cameras or tool), seed 1."""
    with EmulatedBench(seed=1) as bench:
        yield bench
