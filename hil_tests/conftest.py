"""pytest plugin for suites that run against a station: emulated by default, ``--station FILE`` for hardware.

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
