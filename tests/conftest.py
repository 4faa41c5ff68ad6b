"""Shared fixtures: the paper's three runs are simulated once per test session."""

from __future__ import annotations

import pytest

from mujoco_rover import runner, scenario


@pytest.fixture(scope="session")
def paper_runs():
    """RunResults of the bundled paper scenarios, keyed by scenario name."""
    cache: dict[str, runner.RunResult] = {}

    def get(name: str) -> runner.RunResult:
        if name not in cache:
            cache[name] = runner.run(scenario.bundled(name))
        return cache[name]

    return get


#: The longest tests, started first: under pytest-xdist each test process works through its
#: share in order and steals from the other's tail, so a long test collected late would run
#: alone at the end while the other core idles (measured: a fresh clone's suite used 1560 CPU-s
#: in 948 s on 2 cores).
LONGEST = ("test_calibration.py::test_calibration_regenerates_the_shipped_parameters",
           "test_calibration.py::test_detector_design_regenerates_to_the_shipped_file",
           "test_cli.py::test_paper_writes_its_folder_and_replaces_it")


def pytest_collection_modifyitems(config, items):
    items.sort(key=lambda it: next((i for i, name in enumerate(LONGEST) if name in it.nodeid),
                                   len(LONGEST)))
