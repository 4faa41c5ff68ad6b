"""Terms of the model in turns (issue 33), each defaulting to the model without it: the extra
turning resistance of a turn on the spot, falling with the turn radius, and a kinematic track
apart from the moment arm. One formula for scalar and array callers, and the default unchanged."""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest

from analytic_model import batch, calibration
from analytic_model.dynamics import array_clip, body_acceleration
from analytic_model.params import OPTIONAL_FIELDS, RoverParams
from analytic_model.residuals import ParallelModel

#: The optional terms' defaults: the model without them.
DEFAULTS = {f: RoverParams.__dataclass_fields__[f].default for f in OPTIONAL_FIELDS}
#: The shipped Jackal fit without its turn terms (the shipped calibration carries the turn on
#: the spot's resistance, fitted by calibrate on the designed manoeuvre set): the base each
#: term is measured against.
P = dataclasses.replace(calibration.default_params(), **DEFAULTS)
SPIN = dataclasses.replace(P, yaw_friction_spin_nm=0.8, turn_radius_scale_m=1.5)


def test_the_default_is_the_model_without_the_term_and_documents_do_not_change():
    assert DEFAULTS["yaw_friction_spin_nm"] == 0.0
    d = P.to_dict()
    assert not set(OPTIONAL_FIELDS) & set(d)   # a document without the terms: as they were
    assert RoverParams.from_dict(d) == P
    shipped = calibration.default_params()     # the shipped fit carries the term, and keeps it
    assert shipped.yaw_friction_spin_nm > 0.0
    assert RoverParams.from_dict(shipped.to_dict()) == shipped
    d = SPIN.to_dict()
    assert d["yaw_friction_spin_nm"] == 0.8 and RoverParams.from_dict(d) == SPIN


@pytest.mark.parametrize("field, value, words", [
    ("yaw_friction_spin_nm", -0.1, "must be >= 0"),
    ("turn_radius_scale_m", 0.0, "must be > 0"),
    ("turn_radius_scale_m", math.nan, "must be finite"),
])
def test_bad_turn_term_is_refused(field, value, words):
    with pytest.raises(ValueError, match=re.escape(words)):
        dataclasses.replace(P, **{field: value})


def test_the_turning_resistance_falls_with_the_turn_radius():
    k0, k1 = P.coefficients, SPIN.coefficients
    extra = 0.8 / SPIN.yaw_inertia_eff_kgm2           # M_s / I_r [rad/s^2]
    e2 = SPIN.friction_smoothing_radps ** 2

    def added(u, r):       # how much more the yaw decelerates with the term, at 0 V
        return body_acceleration(u, 0.0, r, 0.0, 0.0, k0)[2] - \
            body_acceleration(u, 0.0, r, 0.0, 0.0, k1)[2]

    # a turn on the spot (radius 0): nearly all of M_s; at radius R_0 half of it; at 10 R_0 1 %
    t = math.tanh(1.5 / SPIN.friction_smoothing_radps)
    assert added(0.0, 1.5) == pytest.approx(extra * t * 2.25 / (2.25 + e2), rel=1e-12)
    assert added(1.5 * 1.5, 1.5) == pytest.approx(extra * t * 2.25 / (4.5 + e2), rel=1e-12)
    assert added(10 * 1.5 * 0.2, 0.2) == pytest.approx(
        extra * math.tanh(0.2 / SPIN.friction_smoothing_radps) * 0.04 / (0.04 * 101 + e2),
        rel=1e-12)
    # straight (r = 0): nothing, so the breakaway moment and the stiction set are M_r's alone
    assert added(1.0, 0.0) == 0.0
    # odd in r, even in u
    assert added(0.7, -0.9) == pytest.approx(-added(0.7, 0.9), rel=1e-14)
    assert added(-0.7, 0.9) == pytest.approx(added(0.7, 0.9), rel=1e-14)


def test_one_formula_for_scalar_and_array_callers():
    rng = np.random.default_rng(1)
    S = rng.uniform([-1.5, -0.2, -3, -12, -12], [1.5, 0.2, 3, 12, 12], size=(500, 5))
    k = SPIN.coefficients
    arr = body_acceleration(*S.T, k, np.tanh, array_clip)
    ref = np.array([body_acceleration(*row, k) for row in S.tolist()])
    # np.tanh against math.tanh: a few ulp; 1e-12 m/s^2 catches any term that differs
    np.testing.assert_allclose(np.column_stack(arr), ref, rtol=0, atol=1e-12)


def test_parallel_model_with_the_term_is_the_tick_by_tick_one():
    rng = np.random.default_rng(3)
    U = rng.uniform(-12, 12, size=(1500, 2))
    y0 = [0.3, -0.01, 0.2, 1.0, -2.0, 0.5]
    pm = ParallelModel(SPIN, 0.01, y0)
    X = np.array([y0] + [pm.step(u) for u in U])
    stages, end = batch.parallel_velocities(SPIN, 0.01, y0[:3], U)
    # the general path runs the same formula in the same order as rk4_step: bit for bit
    assert np.array_equal(stages[0][0], X[:-1, 0]) and np.array_equal(stages[0][2], X[:-1, 2])
    assert end == tuple(X[-1, :3])
    # and the term changes the model's yaw under these inputs (the test can fail)
    plain, _ = batch.parallel_velocities(P, 0.01, y0[:3], U)
    assert np.abs(plain[0][2] - stages[0][2]).max() > 1e-3


def test_kinematic_track_sets_the_back_emf_arm_only():
    base = dataclasses.replace(P, traction_limit_n=math.inf, yaw_friction_nm=0.0,
                               yaw_damping_nms_per_rad=0.0)
    k1 = dataclasses.replace(base, kinematic_track_ratio=1.0).coefficients
    assert k1 == base.coefficients                    # ratio 1 is the model as it was, exactly
    k2 = dataclasses.replace(base, kinematic_track_ratio=2.0).coefficients
    assert k2.volt_yaw == k1.volt_yaw and k2.yaw_arm == k1.yaw_arm   # the moment arm stays
    assert k2.side_speed_arm == pytest.approx(2.0 * k1.side_speed_arm, rel=1e-15)
    # spinning down with the motors at 0 V: the back-EMF's yaw damping is the closed-form
    # yaw_drag (2 k_d (B_eff/2) (B_kin/2) / I_r), doubled with the kinematic track
    for k in (k1, k2):
        assert body_acceleration(0.0, 0.0, 0.8, 0.0, 0.0, k)[2] == pytest.approx(
            -k.yaw_drag * 0.8, rel=1e-12)
    assert k2.yaw_drag == pytest.approx(2.0 * k1.yaw_drag, rel=1e-12)
