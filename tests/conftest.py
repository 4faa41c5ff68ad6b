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
