"""Output and input residuals: exact with the model as the plant; fault signatures on MuJoCo."""

from __future__ import annotations

import numpy as np
import pytest

from analytic_model.residuals import OUTPUT_NAMES
from mujoco_rover import runner, scenario


@pytest.fixture(scope="module")
def analytic_nominal():
    return runner.run(scenario.bundled("paper-nominal"), plant_factory=runner.analytic_plant)


def test_self_consistency_output_residuals(analytic_nominal):
    """With the analytic model as the plant the parallel model is the plant: the same RK4 on
    the same inputs from the same start, so both generators' residuals vanish (1e-9 asked;
    they are exactly zero)."""
    ex = analytic_nominal.extra
    for name in OUTPUT_NAMES:
        assert np.abs(ex[f"r_y.{name}"]).max() <= 1e-9, name
        assert np.abs(ex[f"r_y_ol.{name}"]).max() <= 1e-9, name


def test_self_consistency_input_residuals(analytic_nominal):
    """GENISA inverts the plant's own accelerations: r_u is at the Newton tolerance
    (1e-8 m/s^2 on the accelerations, a few 1e-9 V), every step converged."""
    ex = analytic_nominal.extra
    for side in ("left", "right"):
        r = ex[f"r_u.{side}"][:-1]          # the last tick has no next measurement yet
        assert np.abs(r).max() < 1e-6
        assert np.isnan(ex[f"r_u.{side}"][-1])
    assert analytic_nominal.genisa["nonconverged_steps"] == 0
