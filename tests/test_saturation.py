"""The traction limit: the forward model's clip and the set-valued inverse at the limit.

Layer "analytic model against itself": the limited model as the plant, so every number is exact
to rounding or to GENISA's tolerance.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from analytic_model import RoverParams, f, rk4_step, simulate, tau
from analytic_model import batch, saturation
from analytic_model.dynamics import side_forces, step_mean_inverse, unlimited_inverse
from analytic_model.genisa import GenisaOptions
from analytic_model.onboard import OnboardFDI, rover_genisa

from model_params import SKID, SKID_LIMITED  # noqa: E402  (shared with the other model tests)

DT = 0.01
LIM = (-12.0, 12.0)
# The shipped calibration's traction numbers, rounded (gamma about 0.25, F_max about 60 N), on
# the all-terms-nonzero test rover.
LIMITED = SKID_LIMITED


def _demand(p, x, V):
    kv, kd, hb = p.force_per_volt, p.force_per_speed, 0.5 * p.effective_track_m
    return kv * V[0] - kd * (x[0] - hb * x[2]), kv * V[1] - kd * (x[0] + hb * x[2])


def test_the_default_is_unlimited_and_inf_is_the_only_non_finite_value():
    assert RoverParams().traction_limit_n == math.inf
    with pytest.raises(ValueError, match="traction_limit_n"):
        RoverParams(traction_limit_n=-1.0)
    with pytest.raises(ValueError, match="traction_limit_n"):
        RoverParams(traction_limit_n=math.nan)
    with pytest.raises(ValueError, match="traction_factor"):
        RoverParams(traction_factor=math.inf)


def test_below_the_limit_the_limited_model_is_the_unlimited_one_bit_for_bit():
    free = dataclasses.replace(LIMITED, traction_limit_n=math.inf)
    rng = np.random.default_rng(4)
    n_checked = 0
    for _ in range(300):
        x = rng.uniform([-1.5, -0.2, -2, -5, -5, -3], [1.5, 0.2, 2, 5, 5, 3]).tolist()
        V = rng.uniform(-12, 12, size=2).tolist()
        dl, dr = _demand(LIMITED, x, V)
        if max(abs(dl), abs(dr)) < 60.0:
            assert f(x, V, LIMITED) == f(x, V, free)
            n_checked += 1
    assert n_checked > 30


def test_the_side_force_is_the_demand_clipped_at_the_limit():
    rng = np.random.default_rng(5)
    k = LIMITED.coefficients
    n_clipped = 0
    for _ in range(300):
        x = rng.uniform([-1.5, -0.2, -2, 0, 0, 0], [1.5, 0.2, 2, 0, 0, 0]).tolist()
        V = rng.uniform(-12, 12, size=2).tolist()
        dl, dr = _demand(LIMITED, x, V)
        fl, fr = side_forces(x[0], x[2], V[0], V[1], k)
        # the clip is exact (the limit itself); below it the demand is the same sum in another
        # order: rounding of ~200 N terms, a few 1e-14 N
        for got, want in ((fl, dl), (fr, dr)):
            if abs(want) > 60.0 + 1e-9:
                assert got == math.copysign(60.0, want)
            elif abs(want) < 60.0 - 1e-9:
                assert got == pytest.approx(want, abs=1e-12)
        n_clipped += abs(dl) > 60.0 or abs(dr) > 60.0
        # the named piece tau carries the same clip
        hb = 0.5 * LIMITED.effective_track_m
        np.testing.assert_allclose(tau(x[:3], V, LIMITED), [fl + fr, 0.0, hb * (fr - fl)],
                                   rtol=0, atol=1e-12)
    assert n_clipped > 100


def test_past_the_limit_the_voltage_changes_nothing():
    x = [0.2, 0.0, 0.1, 0.0, 0.0, 0.0]
    # both sides demand far more than 60 N at 10 V and at 12 V
    assert f(x, [10.0, 10.0], LIMITED)[:3] == f(x, [12.0, 12.0], LIMITED)[:3]
    assert f(x, [10.0, 10.0], LIMITED)[:3] != f(x, [2.0, 2.0], LIMITED)[:3]


def test_unlimited_inverse_inverts_the_derivative_at_the_midpoint_exactly():
    free = dataclasses.replace(LIMITED, traction_limit_n=math.inf)
    rng = np.random.default_rng(6)
    for _ in range(50):
        su, sv, sr = rng.uniform([-1, -0.1, -1], [1, 0.1, 1])
        tu, tr = rng.uniform([-3, -5], [3, 5])
        vl, vr = unlimited_inverse(su, sv, sr, tu, tr, DT, free.coefficients)
        d = f([su + 0.5 * DT * tu, sv, sr + 0.5 * DT * tr, 0, 0, 0], [vl, vr], free)
        assert abs(d[0] - tu) < 1e-12 and abs(d[2] - tr) < 1e-12


def test_step_mean_inverse_meets_the_step_mean_far_closer_than_the_midpoint():
    """GENISA's first guess (analytic_model.dynamics.step_mean_inverse) against the midpoint
    inverse, on the shipped model without its limit from random states outside the friction's
    smoothing widths: the RK4 step-mean accelerations at the guess's voltages. The midpoint's
    leading error is O(dt^2) (the path's bend and the drift's curvature along it), which the
    step-mean form takes; what it leaves is the friction slopes and the Coriolis coupling it does
    not differentiate: at least ten times smaller at the rover's 10 ms (measured 77 times), and
    at least third order from 20 to 10 ms (error ratio >= 6; measured 8.6 against the
    midpoint's 3.7)."""
    from analytic_model import calibration
    k = dataclasses.replace(calibration.default_params(), traction_limit_n=math.inf).coefficients
    rng = np.random.default_rng(1)
    S = rng.uniform([-1.5, -0.1, -2.0], [1.5, 0.1, 2.0], size=(2000, 3))
    S[:, 0] = np.sign(S[:, 0]) * (0.2 + np.abs(S[:, 0]))
    S[:, 2] = np.sign(S[:, 2]) * (0.3 + np.abs(S[:, 2]))
    T = rng.uniform([-3.0, -20.0], [3.0, 20.0], size=(2000, 2))

    def err(fn, dt):
        vl, vr = fn(S[:, 0], S[:, 1], S[:, 2], T[:, 0], T[:, 1], dt, k, np.tanh)
        y = batch._rk4_body(k, S[:, 0], S[:, 1], S[:, 2], vl, vr, dt).mean_acc
        return float(np.median(np.maximum(np.abs(y[0] - T[:, 0]), np.abs(y[2] - T[:, 1]))))
    assert err(step_mean_inverse, DT) < 0.1 * err(unlimited_inverse, DT)
    assert err(step_mean_inverse, 2 * DT) >= 6.0 * err(step_mean_inverse, DT)


def _one_step(v_applied, v_cmd, su=0.5):
    """The limited model as the plant for one step from (su, 0, 0) with the right side at 1 V;
    GENISA (rover_genisa) inverts it, saturation.estimate reports."""
    x0 = [su, 0.0, 0.0, 0.0, 0.0, 0.0]
    x1 = rk4_step(f, x0, [v_applied, 1.0], DT, LIMITED)
    g = rover_genisa(LIMITED, DT, GenisaOptions(u_min=LIM[0], u_max=LIM[1], tol=1e-12))
    res = g.step(x0, ((x1[0] - x0[0]) / DT, (x1[2] - x0[2]) / DT))
    stages = saturation.step_stages(LIMITED, x0, res.u_hat, DT)
    out, sat = saturation.estimate(LIMITED, res.u_hat, (v_cmd, 1.0), stages, LIM)
    return x0, x1, res, out, sat


def _boundary_at_start(su=0.5):
    kv, kd = LIMITED.force_per_volt, LIMITED.force_per_speed
    return (60.0 + kd * su) / kv      # the +F_max boundary at the start velocities, V


def test_a_side_at_the_limit_for_part_of_the_step_keeps_its_unique_inverse():
    """Saturated at the start, below the limit by the end (accelerating: back-EMF grows): the
    voltage still reaches the chassis, GENISA's solution is the applied voltage and is reported,
    so a 0.4 V gap to the command shows (found by review: a start-only test reported the
    command, r_u = 0)."""
    v_app = _boundary_at_start() + 0.1
    _, _, res, out, sat = _one_step(v_app, v_app + 0.4)
    assert res.converged and abs(res.u_hat[0] - v_app) < 1e-6
    assert not sat and out == res.u_hat


def test_past_the_limit_the_estimate_is_in_the_set_and_nearest_the_command():
    """Saturated at all four stages: any voltage past the stages' boundary gives the same step.
    The command inside it is reported as it is; a command outside it is moved to the boundary,
    and the boundary reproduces the step."""
    v_app = _boundary_at_start() + 3.0
    x0, x1, res, out, sat = _one_step(v_app, v_app - 1.0)
    assert sat and out[0] == v_app - 1.0 and out[1] == res.u_hat[1]
    x0, x1, res, out, sat = _one_step(v_app, _boundary_at_start() - 1.0)
    assert sat and out[0] > _boundary_at_start()      # the boundary over the stages, not the start
    y = rk4_step(f, x0, list(out), DT, LIMITED)
    assert max(abs(a - b) for a, b in zip(y[:3], x1[:3])) < 1e-12
    # just inside that boundary the step changes: it was the least change
    y = rk4_step(f, x0, [out[0] - 1e-3, out[1]], DT, LIMITED)
    assert abs(y[0] - x1[0]) > 1e-9


def test_no_limit_means_never_saturated():
    stages = saturation.step_stages(SKID, [0.5, 0.0, 0.0], (12.0, -12.0), DT)
    out, sat = saturation.estimate(SKID, (12.0, -12.0), (0.0, 0.0), stages, LIM)
    assert not sat and out == (12.0, -12.0)


def test_project_is_the_tick_form():
    rng = np.random.default_rng(8)
    n = 2000
    start = rng.uniform([-1.5, -0.1, -2], [1.5, 0.1, 2], size=(n, 3))
    u_hat = rng.uniform(-12, 12, size=(n, 2))   # GENISA keeps its iterates within the limits
    u_cmd = rng.uniform(-12, 12, size=(n, 2))
    st = [saturation.step_stages(LIMITED, start[i], u_hat[i], DT) for i in range(n)]
    stages = tuple(tuple(np.array([st[i][j][c] for i in range(n)]) for c in range(3))
                   for j in range(4))
    out, sat = saturation.project(LIMITED, u_hat, u_cmd, stages, LIM)
    ref = [saturation.estimate(LIMITED, tuple(u_hat[i]), tuple(u_cmd[i]), st[i], LIM)
           for i in range(n)]
    assert np.array_equal(out, np.array([r[0] for r in ref]))
    assert np.array_equal(sat, np.array([r[1] for r in ref]))
    assert 200 < sat.sum() < n - 200
    assert (out >= LIM[0]).all() and (out <= LIM[1]).all()  # the projection stays within them


@pytest.fixture(scope="module")
def saturating_run():
    """The limited model driven by seeded voltage steps, held 0.2-1 s: each step pushes the sides
    past the limit until the speeds catch up."""
    rng = np.random.default_rng(9)
    U = np.repeat(rng.uniform(-12.0, 12.0, size=(60, 2)), rng.integers(20, 100, size=60), axis=0)
    X = simulate(f, [0.0] * 6, U, DT, LIMITED)
    return X[:-1], U        # y_k and u_k aligned, as a run logs them (the last u_k is unused)


def test_round_trip_is_exact_below_the_limit_and_consistent_at_it(saturating_run):
    """The model as the plant: every reported u_hat explains its step. Below the limit it is the
    applied voltage (GENISA's tolerance); at the limit it is the command, which lies in the set
    (the model was driven by it), so r_u = 0 there too."""
    X, U = saturating_run
    cols, stats = batch.fdi_columns(LIMITED, DT, X, U)
    sat = cols["genisa.saturated"][:-1].astype(bool)
    assert 300 < sat.sum() < len(sat) - 300, sat.sum()
    uh = np.column_stack([cols["uhat.left"], cols["uhat.right"]])[:-1]
    # tol 1e-10 m/s^2 on the accelerations; an acceleration error e maps to e / (volt gain) V
    assert np.abs(uh - U[:-1]).max() < 1e-6
    assert stats["nonconverged_steps"] == 0 and stats["saturated_steps"] == sat.sum()
    # each reported estimate reproduces the step it explains
    for k in np.flatnonzero(sat)[::25]:
        x1 = rk4_step(f, X[k].tolist(), uh[k].tolist(), DT, LIMITED)
        assert np.abs(np.array(x1[:3]) - X[k + 1, :3]).max() < 1e-9


def test_tick_form_matches_the_one_pass_form_through_saturated_steps(saturating_run):
    X, U = saturating_run
    cols, stats = batch.fdi_columns(LIMITED, DT, X, U)
    fdi = OnboardFDI(LIMITED, DT)
    for y, u in zip(X, U):
        fdi.step(y, u)
    ref = fdi.columns()
    assert np.array_equal(ref["genisa.saturated"], cols["genisa.saturated"])
    for name in ("uhat.left", "uhat.right"):
        assert np.nanmax(np.abs(ref[name] - cols[name])) < 1e-6
    assert fdi.genisa_stats()["saturated_steps"] == stats["saturated_steps"]


def _both_forms(p, x0, x1, u_cmd):
    """One step ``x0 -> x1`` under the command ``u_cmd`` through the one-pass and the tick form:
    ``[(columns, stats), (columns, stats)]``."""
    Y = np.array([x0, x1])
    U = np.array([u_cmd] * 2)
    fdi = OnboardFDI(p, DT)
    for y, u in zip(Y, U):
        fdi.step(y, u)
    return [batch.fdi_columns(p, DT, Y, U), (fdi.columns(), fdi.genisa_stats())]


def test_a_step_partly_at_the_limit_gets_no_stiction_choice():
    """Not turning, both sides past the limit at the start and below it by the end (accelerating
    from 0.5 m/s), 0.5 V of commanded difference the model never got. The stiction set
    (analytic_model.stiction) assumes forces linear in the voltages over the step; before the
    fix (found by review) the choice was made here anyway and the reported voltages missed the
    step's surge acceleration by 0.28 m/s^2. Now both forms report GENISA's solution, which
    reproduces the step, and flag the step neither stuck nor saturated."""
    v_app = _boundary_at_start() + 0.05
    x0 = [0.5, 0.0, 0.0, 0.0, 0.0, 0.0]
    x1 = rk4_step(f, x0, [v_app, v_app], DT, LIMITED)
    assert x1[2] == 0.0                                   # symmetric: the rover does not turn
    stages = saturation.step_stages(LIMITED, x0, (v_app, v_app), DT)
    assert saturation.difference_band(LIMITED, (v_app, v_app), stages) is None   # touches the limit
    assert saturation.estimate(LIMITED, (v_app, v_app), (v_app, v_app), stages, LIM)[1] is False
    (cols, stats), (tick, tick_stats) = _both_forms(LIMITED, x0, x1, (v_app - 0.25, v_app + 0.25))
    for c in (cols, tick):
        assert c["genisa.yaw_stuck"][0] == 0 and c["genisa.saturated"][0] == 0
        uh = [c["uhat.left"][0], c["uhat.right"][0]]
        # GENISA's tolerance, 1e-10 m/s^2, over a volt gain of ~1 m/s^2/V
        assert max(abs(v - v_app) for v in uh) < 1e-8
        y = rk4_step(f, x0, uh, DT, LIMITED)
        assert max(abs(a - b) for a, b in zip(y[:3], x1[:3])) < 1e-10
    assert stats["yaw_stuck_steps"] == 0 and tick_stats["yaw_stuck_steps"] == 0


def test_the_first_guess_starts_a_side_near_the_limit_at_its_edge():
    """analytic_model.dynamics.inverse_guess: the unlimited closed form, except a side whose
    midpoint demand comes within NEAR_LIMIT_N of the limit, which gets the voltage that just
    keeps it at the limit at both ends of the velocity path the targets imply. Scalar and array
    forms are the same operations (to the last bit of math.tanh against np.tanh)."""
    from analytic_model.dynamics import NEAR_LIMIT_N, inverse_guess
    k = LIMITED.coefficients
    kv, kd, kdh = k.side_volt, k.side_speed, k.side_speed_arm
    rng = np.random.default_rng(11)
    n = 3000
    S = rng.uniform([-1.5, -0.1, -2.0], [1.5, 0.1, 2.0], size=(n, 3))
    T = rng.uniform([-6.0, -30.0], [6.0, 30.0], size=(n, 2))
    arr = inverse_guess(S[:, 0], S[:, 1], S[:, 2], T[:, 0], T[:, 1], DT, k, np.tanh)
    edge = 0
    for i in range(n):
        su, sv, sr = S[i]
        tu, tr = T[i]
        g = inverse_guess(su, sv, sr, tu, tr, DT, k)
        assert g[0] == pytest.approx(arr[0][i], abs=1e-12)
        assert g[1] == pytest.approx(arr[1][i], abs=1e-12)
        free = step_mean_inverse(su, sv, sr, tu, tr, DT, k)
        um, rm = su + 0.5 * DT * tu, sr + 0.5 * DT * tr
        u1, r1 = su + DT * tu, sr + DT * tr
        for j, sgn in ((0, -1.0), (1, 1.0)):
            d_mid = kv * free[j] - (kd * um + sgn * kdh * rm)
            if abs(d_mid) < 60.0 - NEAR_LIMIT_N:
                assert g[j] == free[j]
                continue
            edge += 1
            ends = [kv * g[j] - (kd * a + sgn * kdh * b) for a, b in ((su, sr), (u1, r1))]
            # at the limit at both ends, on it at one (rounding of ~100 N terms)
            if d_mid > 0:
                assert min(ends) == pytest.approx(60.0, abs=1e-9)
            else:
                assert max(ends) == pytest.approx(-60.0, abs=1e-9)
    assert edge > 300
    # without a limit it is the unlimited inverse
    assert inverse_guess(0.5, 0.0, 0.1, 50.0, 0.0, DT, SKID.coefficients) == \
        step_mean_inverse(0.5, 0.0, 0.1, 50.0, 0.0, DT, SKID.coefficients)


def test_the_stiction_choice_keeps_both_sides_below_the_limit():
    """A stuck step 3 N below the limit (shipped rover, 0.5 m/s, accelerating) with 0.9 V of
    commanded difference: the stiction set alone (up to ~1.9 V wide) reaches past the limit,
    where its linear-force assumption fails. Found by review: both forms reported a point past
    it, missing the step's surge acceleration by 0.095 m/s^2. The set is now intersected with
    saturation.difference_band: the reported point keeps both sides below the limit at every
    stage (to BAND_N) and meets the surge acceleration (measured 9e-9 m/s^2: the sum is
    GENISA's, and below the limit the surge force is linear in it)."""
    from analytic_model import calibration
    p = calibration.default_params()
    k = p.coefficients
    kv, kd, cap = k.side_volt, k.side_speed, k.traction_limit
    v_app = (cap - 3.0 + kd * 0.5) / kv
    x0 = [0.5, 0.0, 0.0, 0.0, 0.0, 0.0]
    x1 = rk4_step(f, x0, [v_app, v_app], DT, p)
    for c, _ in _both_forms(p, x0, x1, (v_app - 0.45, v_app + 0.45)):
        assert c["genisa.yaw_stuck"][0] == 1 and c["genisa.saturated"][0] == 0
        uh = [c["uhat.left"][0], c["uhat.right"][0]]
        assert uh[1] - uh[0] > 0.2                    # the choice was made, towards the command
        stages = saturation.step_stages(p, x0, uh, DT)
        for sv_, sr_ in ((st[0], st[2]) for st in stages):
            assert abs(kv * uh[0] - (kd * sv_ - k.side_speed_arm * sr_)) <= cap + 1e-6
            assert abs(kv * uh[1] - (kd * sv_ + k.side_speed_arm * sr_)) <= cap + 1e-6
        y = rk4_step(f, x0, uh, DT, p)
        assert abs(y[0] - x1[0]) / DT < 1e-6
