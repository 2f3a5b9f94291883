"""The pytest plugin of TipTrack's suites (loaded for every suite by pyproject.toml's ``addopts``): they run
against a station, the built-in emulated one by default, or ``--station FILE`` (a bench's station file, or one
written by ``tiptrack emulate --write-station``: labgrid's ``--lg-env`` is the model).

Markers: ``hardware`` (needs a real station; skipped on the emulated one) and ``slow`` (long; run with
``--run-slow``).
"""

from __future__ import annotations

import pytest


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("tiptrack")
    group.addoption("--station", default="emulated", help="station file (default: the built-in emulated station)")
    group.addoption("--run-slow", action="store_true", default=False, help="also run tests marked slow")


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "hardware: needs a real station (skipped on the emulated one)")
    config.addinivalue_line("markers", "slow: long-running; only with --run-slow")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    emulated = config.getoption("--station") == "emulated"
    run_slow = config.getoption("--run-slow")
    for item in items:
        if emulated and "hardware" in item.keywords:
            item.add_marker(pytest.mark.skip(reason="needs a hardware station (--station FILE)"))
        if not run_slow and "slow" in item.keywords:
            item.add_marker(pytest.mark.skip(reason="slow; run with --run-slow"))


@pytest.fixture(scope="session")
def station_name(request: pytest.FixtureRequest) -> str:
    return str(request.config.getoption("--station"))


@pytest.fixture
def station(station_name: str):
    """The station, open and self-checked (emulated: a fresh world with seed 1, as fast as possible), closed
    safe afterwards (``st.safe()`` in reverse order of set-up, then the drivers and the world)."""
    from tiptrack.station import load_station, open_station

    with open_station(load_station(station_name), seed=1) as st:
        yield st


@pytest.fixture(scope="session")
def tiptrack_command() -> list[str]:
    """How to start the CLI in a subprocess: this interpreter with ``-m tiptrack.cli``, so that the subprocess
    runs the same ``tiptrack`` package as the tests (installed, or the one PYTHONPATH points at)."""
    import sys

    return [sys.executable, "-m", "tiptrack.cli"]
