"""GENISA across the MuJoCo gap: input residuals on the paper's three runs (Fig. 9)."""

from __future__ import annotations

import numpy as np

from mujoco_rover.plots import moving_mean
from versions import calibrated_mujoco

WINDOW = 100          # 1 s trailing mean at 100 Hz (the filter)


def _after(r, t0):
    return r.t >= t0


def test_nominal_input_residuals_unbiased(paper_runs):
    """Fault-free: the mean of r_u after the first 5 s is within 0.05 V of zero, and GENISA
    converged on all but under 1 % of the steps (47 of 9999 flagged, measured)."""
    r = paper_runs("paper-nominal")
    for side in ("left", "right"):
        raw = r.extra[f"r_u.{side}"][:-1]
        sel = _after(r, 5.0)[:-1]
        assert abs(raw[sel].mean()) < 0.05, (side, raw[sel].mean())
    g = r.genisa
    assert g["nonconverged_steps"] < 0.01 * g["steps"]
    assert g["saturated_steps"] > 0


@calibrated_mujoco
def test_nominal_nonconverged_steps_are_out_of_reach(paper_runs):
    """Every step GENISA flags on the fault-free serpentine is one out of reach: MuJoCo's contact
    transients (the landing, the first ticks after each waypoint switch, the final stop) ask for
    more acceleration than the traction limit gives, Newton runs an input to 12 V and the step
    is flagged (47 of 9999, all at a bound, measured). Which steps are out of reach is decided by
    the last digits of the contact physics: with a calibration fitted on another MuJoCo release
    one flagged step in 47 ended short of the bound, so the equality is checked on the
    calibration's release only."""
    g = paper_runs("paper-nominal").genisa
    assert g["nonconverged_steps"] == g["bound_steps"] > 0


def test_nominal_input_residuals_peak_below_0_3_V(paper_runs):
    """Fault-free: the 1 s filtered |r_u| stays under 0.3 V after the first 5 s (measured 0.21 V
    left, 0.24 V right at the final stop; 0.26/0.36 V with the calibration before the traction
    limit and its set-valued inverse)."""
    r = paper_runs("paper-nominal")
    for side in ("left", "right"):
        filt = moving_mean(r.extra[f"r_u.{side}"][:-1], WINDOW)
        sel = _after(r, 5.0)[:-1]
        assert np.abs(filt[sel]).max() < 0.3, (side, np.abs(filt[sel]).max())


def test_nominal_input_residuals_peak_below_0_3_V_up_to_the_final_stop(paper_runs):
    """Fault-free, from 5 s to the last waypoint: the 1 s filtered |r_u| stays under 0.3 V.
    Without the set-valued yaw inverse it reached 0.42/0.43 V here, on the straight stretch at
    the end of each leg (measured)."""
    r = paper_runs("paper-nominal")
    t_stop = r.reached_s[-1]
    assert np.isfinite(t_stop) and t_stop > 80.0
    sel = (_after(r, 5.0) & (r.t < t_stop))[:-1]
    for side in ("left", "right"):
        filt = moving_mean(r.extra[f"r_u.{side}"][:-1], WINDOW)
        assert np.abs(filt[sel]).max() < 0.3, (side, np.abs(filt[sel]).max())
    assert r.genisa["yaw_stuck_steps"] > 0.2 * r.genisa["steps"]  # the straight stretches


def test_input_fault_isolated_by_input_residuals(paper_runs):
    """input.left=-1@30: the left residual's mean over 35 s to the end is -1 V within 0.1 V,
    the right one's within 0.1 V of zero (Fig. 9a)."""
    r = paper_runs("paper-input-fault")
    sel = _after(r, 35.0)[:-1]
    left = r.extra["r_u.left"][:-1][sel].mean()
    right = r.extra["r_u.right"][:-1][sel].mean()
    assert abs(left + 1.0) < 0.1, left
    assert abs(right) < 0.1, right


def test_sensor_fault_leaves_input_residuals(paper_runs):
    """sensor.x=-1@30: the input residuals' means over 35 s to the end move by less than
    0.1 V from the nominal run (Fig. 9b): GENISA is driven by accelerations, not positions."""
    nom, flt = paper_runs("paper-nominal"), paper_runs("paper-sensor-fault")
    for side in ("left", "right"):
        a = nom.extra[f"r_u.{side}"][:-1][_after(nom, 35.0)[:-1]].mean()
        b = flt.extra[f"r_u.{side}"][:-1][_after(flt, 35.0)[:-1]].mean()
        assert abs(b - a) < 0.1, (side, a, b)
