"""The fit of the turn on the spot's resistance (``calibrate.fit_turn_resistance``, issue 33):
it recovers the term from driving the model itself produced, and adds nothing where there is
nothing to explain."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from analytic_model import calibration
from analytic_model.dynamics import f
from analytic_model.integrate import rk4_step
from mujoco_rover.calibrate import TURN_RADII_M, fit_turn_resistance

DT = 0.01
# The shipped model without its traction limit (the fit's closed-form inverse has none) and
# without the term, as the open-loop fit leaves it before the term is fitted.
BASE = dataclasses.replace(calibration.default_params(), traction_limit_n=math.inf,
                           yaw_friction_spin_nm=0.0)


def drive(p, seed: int, seconds: float = 60.0):
    """The model driven by held random voltages (turns on the spot, arcs, straights)."""
    rng = np.random.default_rng(seed)
    n, hold = int(seconds / DT), 150
    levels = rng.uniform([-6.0, -6.0], [12.0, 12.0], size=(n // hold + 1, 2))
    U = np.repeat(levels, hold, axis=0)[:n]
    X = np.empty((n + 1, 6))
    X[0] = 0.0
    for i in range(n):
        X[i + 1] = rk4_step(f, X[i], U[i], DT, p)
    return X, U, DT


def test_it_recovers_the_term_the_data_came_from():
    truth = dataclasses.replace(BASE, yaw_friction_spin_nm=0.6, turn_radius_scale_m=1.5)
    recs = [drive(truth, s) for s in (1, 2)]
    fit, rms = fit_turn_resistance(BASE, recs)
    assert fit.turn_radius_scale_m == 1.5 and 1.5 in TURN_RADII_M
    # The closed-form inverse is exact at the step's midpoint state and the term is evaluated
    # at the step's start: an O(dt) offset of the basis, 0.13 % of M_s here (measured: 0.5992).
    assert fit.yaw_friction_spin_nm == pytest.approx(0.6, rel=0.01)
    assert rms < 0.01    # V (measured 0.0031): what is left is that offset, not a missing term
    others = {k: v for k, v in fit.to_dict().items()
              if k not in ("yaw_friction_spin_nm", "turn_radius_scale_m")}
    assert others == {k: v for k, v in BASE.to_dict().items() if k in others}


def test_nothing_to_explain_gives_no_term():
    recs = [drive(BASE, 3)]
    fit, rms = fit_turn_resistance(BASE, recs)
    # the data are the model's own: M_s is the O(dt) offset's least-squares share, clipped at
    # 0 (measured: 0.0), against the 0.6 N m the test above recovers
    assert fit.yaw_friction_spin_nm < 0.01
    assert rms < 0.01    # V (measured 0.0021)


def test_no_recordings_is_an_error():
    with pytest.raises(ValueError, match="no recordings"):
        fit_turn_resistance(BASE, [])
