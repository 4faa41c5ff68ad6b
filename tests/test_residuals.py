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
    the same inputs from the same start, so both generators' residuals vanish (1e-9 asked).
    The open-loop model and the velocities are exactly zero; the dead-reckoned pose sums 10^4
    GENISA steps converged to 1e-10 m/s^2 (measured 5e-12 m)."""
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


def _window(r, lo, hi):
    return (r.t >= lo) & (r.t <= hi)


def test_nominal_drift_bounded_position_residuals(paper_runs):
    """Across the MuJoCo gap the detector's position residuals stay small next to the paper's
    1 m fault (README "Output residuals" states the measured peaks)."""
    ex = paper_runs("paper-nominal").extra
    assert np.abs(ex["r_y.x"]).max() < 0.25
    assert np.abs(ex["r_y.y"]).max() < 0.25


def test_sensor_fault_is_a_step_in_its_own_residual(paper_runs):
    """sensor.x=-1@30: r_y.x shifts by -1 m within 5 % (means over 35-60 s against the nominal
    run); r_y.y shifts by under 0.05 m (Fig. 7b)."""
    nom, flt = paper_runs("paper-nominal"), paper_runs("paper-sensor-fault")
    w = _window(nom, 35.0, 60.0)
    shift_x = flt.extra["r_y.x"][w].mean() - nom.extra["r_y.x"][w].mean()
    shift_y = flt.extra["r_y.y"][w].mean() - nom.extra["r_y.y"][w].mean()
    assert shift_x == pytest.approx(-1.0, abs=0.05)
    assert abs(shift_y) < 0.05
    # ... and it lasts: the step is still there at the end of the run.
    late = _window(flt, 85.0, 100.0)
    assert flt.extra["r_y.x"][late].mean() - nom.extra["r_y.x"][late].mean() == pytest.approx(-1.0, abs=0.05)


def test_input_fault_excites_several_output_residuals(paper_runs):
    """input.left=-1@30 excites several output residuals (Fig. 7a): the open-loop model's X
    and Y (it veers), and the detector's surge-speed residual. "Excited" = the mean over
    35-60 s moves by more than 3 standard deviations of the nominal run's residual there."""
    nom, flt = paper_runs("paper-nominal"), paper_runs("paper-input-fault")
    w = _window(nom, 35.0, 60.0)
    excited = []
    for name in ("r_y_ol.x", "r_y_ol.y", "r_y.u", "r_y.r", "r_y.x", "r_y.y", "r_y.psi"):
        shift = flt.extra[name][w].mean() - nom.extra[name][w].mean()
        if abs(shift) > 3 * nom.extra[name][w].std():
            excited.append(name)
    assert {"r_y_ol.x", "r_y_ol.y", "r_y.u"} <= set(excited), excited
