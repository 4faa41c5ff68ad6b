"""The 4WD3 held straight by its turning resistance after a gentle turn (issue 30's 4WD3 row).

``mujoco-rover run mujoco_rover/campaigns/routes/validation-sprint-3102.toml --rover 4wd3
--seed 3131 --noise default --duration 150`` was the one false alarm of the 4WD3's held-out
fault-free campaign (``benchmarks/specs/4wd3-turns-held-out.toml``): leaving a gentle turn at
28 s the rover runs straight for 10 s with 1.6-3.3 V of commanded difference its contacts hold,
GENISA's yaw-stiction set chose the estimate on most of those steps, and the held yaw residual
(the last second of the turn's mismatch, 0.25 V of difference) fed the CUSUM until ``r_u.right``
fired at 37.12 s. A turning step now feeds the hold only what Coulomb friction cannot explain
(:func:`analytic_model.stiction._unexplained`); with the residual fed whole the first 40 s of
this run alarm at 36.72 s with the shipped design (measured by swapping the old
``stiction.project`` into :mod:`analytic_model.batch`), so this test fails on that code.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from mujoco_rover import output, runner, scenario
from mujoco_rover.rovers import calibration_context

ROUTE = Path(scenario.__file__).parent / "campaigns" / "routes" / "validation-sprint-3102.toml"


@pytest.mark.slow
def test_the_sprint_straight_after_a_gentle_turn_raises_no_alarm():
    s = scenario.load(ROUTE).with_rover("4wd3").replace(seed=3131, noise="default",
                                                         duration_s=40.0)
    with calibration_context("4wd3"):
        r = runner.run(s)
        d = output.diagnose(r)
    # the run goes through the stuck stretch: most steps are the stiction set's
    assert r.genisa["yaw_stuck_steps"] > 0.8 * r.genisa["steps"]
    assert not d["alarm"]["raised"], d["alarm"]
