"""The pytest plugin of TipTrack's suites (loaded for every suite by pyproject.toml's ``addopts``): they run
against a station, the built-in emulated one by default, or ``--station FILE`` (a bench's station file, or one
written by ``tiptrack emulate --write-station``: labgrid's ``--lg-env`` is the model).

Markers: ``hardware`` (needs a real station; skipped on the emulated one), ``slow`` (long; run with
``--run-slow``) and ``module_cost(seconds)``: about how long a module takes on the emulated station. tools/test
spreads the suite over the cores with pytest-xdist, a file at a time per worker (``--dist loadfile``, so that a
module's fixtures are built once); the modules are then collected longest first, so that a long one does not start
last and leave the other workers idle at the end.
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
    config.addinivalue_line("markers", "module_cost(seconds): the module's rough run time; the longest run first")


def _module_cost(item: pytest.Item) -> float:
    module = item.getparent(pytest.Module)
    marker = module.get_closest_marker("module_cost") if module is not None else None
    return float(marker.args[0]) if marker is not None and marker.args else 0.0


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    emulated = config.getoption("--station") == "emulated"
    run_slow = config.getoption("--run-slow")
    for item in items:
        if emulated and "hardware" in item.keywords:
            item.add_marker(pytest.mark.skip(reason="needs a hardware station (--station FILE)"))
        if not run_slow and "slow" in item.keywords:
            item.add_marker(pytest.mark.skip(reason="slow; run with --run-slow"))
    # longest modules first (a stable sort: the order within a module, and between modules of one cost, is kept;
    # every xdist worker collects the same order, as it must)
    items.sort(key=lambda item: -_module_cost(item))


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
