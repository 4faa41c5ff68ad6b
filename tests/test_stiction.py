"""The set-valued yaw inverse (analytic_model.stiction): its set, its choice, its two forms."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from analytic_model import calibration, rk4_step
from analytic_model.genisa import GenisaOptions
from analytic_model.dynamics import f
from analytic_model.onboard import rover_genisa
from analytic_model.stiction import YawStiction, project

DT = 0.01
P = calibration.default_params()
K = P.coefficients
LIM = (-12.0, 12.0)
BAND = P.friction_smoothing_radps
WIDTH = K.yaw_friction / K.volt_yaw  # V of D the turning resistance holds


def _genisa_step(x0, target):
    g = rover_genisa(P, DT, GenisaOptions(u_min=LIM[0], u_max=LIM[1], tol=1e-12))
    return g.step(x0, target)


def test_a_step_outside_the_band_is_left_alone():
    st = YawStiction(P, DT, LIM)
    u_hat = (3.1, 4.7)
    out, stuck = st.estimate(u_hat, (3.0, 4.0), 2 * BAND, 0.5 * BAND, True)
    assert out == u_hat and not stuck
    out, stuck = st.estimate(u_hat, (3.0, 4.0), 0.5 * BAND, -2 * BAND, True)
    assert out == u_hat and not stuck


def test_a_nonconverged_step_is_left_alone_and_not_held():
    st = YawStiction(P, DT, LIM)
    out, stuck = st.estimate((3.0, 9.0), (3.0, 4.0), 0.5, 0.5, False)  # not fed to the hold
    assert out == (3.0, 9.0) and not stuck
    out, stuck = st.estimate((3.0, 3.0), (3.0, 3.4), 0.0, 0.0, True)
    assert stuck and out == pytest.approx((2.8, 3.2), abs=1e-15)  # held residual 0: D = D_cmd


def test_the_reported_difference_is_consistent_with_coulomb_stiction():
    """At a stuck step the reported D satisfies the step-mean yaw equation of GENISA's solution
    with the friction moment anywhere in [-M_r, M_r], and the surge equation is untouched."""
    rng = np.random.default_rng(11)
    for _ in range(200):
        r0, r1 = rng.uniform(-BAND, BAND, 2)
        x0 = (rng.uniform(0.2, 1.0), rng.uniform(-0.02, 0.02), r0, 0.0, 0.0, 0.0)
        target = (rng.uniform(-0.5, 0.5), (r1 - r0) / DT)
        res = _genisa_step(x0, target)
        assert res.converged
        u_cmd = tuple(rng.uniform(-2.0, 8.0, 2))
        (vl, vr), stuck = YawStiction(P, DT, LIM).estimate(res.u_hat, u_cmd, r0, r1, True)
        assert stuck
        d_star = res.u_hat[1] - res.u_hat[0]
        # friction used by the smooth solution, and the one the reported D needs
        t = np.tanh(0.5 * (r0 + r1) * K.inv_smoothing_radps)
        s = t + K.volt_yaw * ((vr - vl) - d_star) / K.yaw_friction
        assert -1.0 - 1e-12 <= s <= 1.0 + 1e-12
        assert vl + vr == pytest.approx(res.u_hat[0] + res.u_hat[1], abs=1e-12)
        # and, inside the set, the point nearest the command (no residual held yet)
        d_cmd = u_cmd[1] - u_cmd[0]
        lo, hi = d_star + WIDTH * (-1 - t), d_star + WIDTH * (1 - t)
        assert vr - vl == pytest.approx(min(max(d_cmd, lo), hi), abs=1e-12)


def test_the_yaw_residual_seen_while_turning_is_held_through_a_stuck_stretch():
    """A -1 V fault on the left motor seen while turning (D* = D_cmd + 1) is still reported on
    the straight stretch that follows, where the smooth solution reads D* = 0."""
    st = YawStiction(P, DT, LIM, hold_s=0.5)
    for _ in range(100):  # turning: residual +1 V on D, 50 of them held
        st.estimate((2.0, 5.0), (3.0, 5.0), 0.3, 0.3, True)
    # Straight: commanded D -0.4, so the faulty rover gets D 0.6 (inside the +-WIDTH its
    # stiction holds, WIDTH ~ 1 V) and a sum 1 V short; GENISA's smooth solution reads D* = 0.
    assert WIDTH > 0.6
    out, stuck = st.estimate((3.0, 3.0), (3.7, 3.3), 0.0, 0.0, True)
    assert stuck
    assert out == pytest.approx((2.7, 3.3), abs=1e-12)  # r_u = (-1, 0): the fault, isolated


def test_the_estimate_stays_within_the_voltage_limits():
    st = YawStiction(P, DT, LIM)
    (vl, vr), stuck = st.estimate((11.9, 11.95), (11.0, 12.0), 0.0, 0.0, True)
    assert stuck and LIM[0] <= vl <= LIM[1] and LIM[0] <= vr <= LIM[1]


def test_project_is_the_tick_form():
    """Random runs with stuck stretches, non-converged steps and limits: the vectorised form gives
    the tick form's estimates to rounding (the held mean is summed in another order)."""
    rng = np.random.default_rng(5)
    n = 4000
    r = np.where(rng.random(n + 1) < 0.5, rng.normal(0, 0.5 * BAND, n + 1),
                 rng.normal(0, 0.5, n + 1))
    u_hat = rng.uniform(-13, 13, (n, 2)).clip(*LIM)
    u_cmd = rng.uniform(-12, 12, (n, 2))
    conv = rng.random(n) > 0.05
    st = YawStiction(P, DT, LIM)
    ref = np.array([st.estimate(tuple(u_hat[i]), tuple(u_cmd[i]), r[i], r[i + 1], bool(conv[i]))[0]
                    for i in range(n)])
    ref_stuck = (np.abs(r[:-1]) <= BAND) & (np.abs(r[1:]) <= BAND) & conv
    out, stuck = project(P, DT, u_hat, u_cmd, r, conv, LIM)
    assert np.array_equal(stuck, ref_stuck) and stuck.sum() > 500
    # held means of up to 100 residuals of up to 25 V: rounding of a few 1e-14 V
    assert np.abs(out - ref).max() < 1e-12
    assert (out[~stuck] == u_hat[~stuck]).all()


def test_round_trip_on_the_model_stays_exact_through_stuck_steps():
    """The model as the plant, driven straight (D small, r inside the band): the reported
    estimate is still the applied voltage (the held residual is GENISA's ~1e-10 V)."""
    rng = np.random.default_rng(2)
    x = [0.5, 0.0, 0.0, 0.0, 0.0, 0.0]
    g = rover_genisa(P, DT, GenisaOptions(u_min=LIM[0], u_max=LIM[1], tol=1e-10))
    st = YawStiction(P, DT, LIM)
    n_stuck = 0
    for k in range(1000):
        s = 4.0 + 0.5 * np.sin(0.01 * k)
        d = 0.6 * np.sin(0.003 * k) + 0.05 * rng.standard_normal()
        u = (0.5 * (s - d), 0.5 * (s + d))
        x1 = list(rk4_step(f, x, u, DT, P))
        res = g.step(x, ((x1[0] - x[0]) / DT, (x1[2] - x[2]) / DT))
        out, stuck = st.estimate(res.u_hat, u, x[2], x1[2], res.converged)
        n_stuck += stuck
        assert res.converged
        assert np.allclose(out, u, atol=1e-6), (k, out, u)
        x = x1
    assert n_stuck > 100  # the round trip did go through stuck steps


@pytest.mark.parametrize("kw", [{"band": -1.0}, {"band": float("nan")}, {"hold_s": 0.0},
                                {"hold_s": float("inf")}])
def test_bad_options_are_refused(kw):
    with pytest.raises(ValueError):
        YawStiction(P, DT, LIM, **kw)


def test_no_residual_is_held_from_fewer_steps_than_the_window():
    """A few turning steps (start-up chatter: D* swinging by volts) are no basis for a hold:
    until hold_s of them have been seen, a stuck step reports the commanded difference."""
    st = YawStiction(P, DT, LIM, hold_s=0.5)          # 50 steps
    for _ in range(49):
        st.estimate((0.0, 5.0), (1.0, 1.0), 0.3, 0.3, True)   # residual +5 V on D
    out, stuck = st.estimate((3.0, 3.0), (3.1, 2.9), 0.0, 0.0, True)
    assert stuck and out == pytest.approx((3.1, 2.9), abs=1e-12)
    st.estimate((0.0, 0.5), (0.0, 0.0), 0.3, 0.3, True)        # the 50th: +0.5 V
    out, _ = st.estimate((3.0, 3.0), (3.1, 2.9), 0.0, 0.0, True)
    d = min(max(-0.2 + (49 * 5.0 + 0.5) / 50, -WIDTH), WIDTH)
    assert out == pytest.approx((0.5 * (6.0 - d), 0.5 * (6.0 + d)), abs=1e-12)


def test_observed_mean_skips_stuck_and_warm_up_samples_and_waits_for_a_full_window():
    from analytic_model.evaluation import observed_mean
    x = np.array([9.0, 9.0, 1.0, 2.0, 5.0, 3.0, 4.0, 7.0])
    stuck = np.array([0, 0, 0, 0, 1, 0, 1, 1], dtype=bool)
    out = observed_mean(x, stuck, n=2, k0=2)  # the 9s are before the warm-up
    assert out.tolist() == [0.0, 0.0, 0.0, 1.5, 1.5, 2.5, 2.5, 2.5]


def test_project_is_the_tick_form_with_skipped_and_banded_steps():
    """As above, with the traction limit's inputs (analytic_model.saturation): steps skipped
    (saturated), steps that would be stuck but touch the limit (the tick form's below_limit
    returns None; project's at_limit) and a band on the difference elsewhere. Skipped and
    touching steps are neither stuck nor fed into the held mean in both forms (the hold after
    them is what it was), and the band bounds the chosen difference."""
    rng = np.random.default_rng(6)
    n = 4000
    r = np.where(rng.random(n + 1) < 0.6, rng.normal(0, 0.5 * BAND, n + 1),
                 rng.normal(0, 0.5, n + 1))
    u_hat = rng.uniform(-12, 12, (n, 2))
    u_cmd = rng.uniform(-12, 12, (n, 2))
    conv = rng.random(n) > 0.05
    skip = rng.random(n) < 0.05
    touched = skip | (rng.random(n) < 0.05)
    d_star = u_hat[:, 1] - u_hat[:, 0]
    d_lo = d_star - rng.uniform(0.0, 1.5, n)         # bands around D*, as difference_band gives
    d_hi = d_star + rng.uniform(0.0, 1.5, n)
    st = YawStiction(P, DT, LIM)
    ref, ref_stuck = [], []
    for i in range(n):
        if skip[i]:              # the tick form is not called on a saturated step
            ref.append(tuple(u_hat[i]))
            ref_stuck.append(False)
            continue
        band = None if touched[i] else (d_lo[i], d_hi[i])
        est, s = st.estimate(tuple(u_hat[i]), tuple(u_cmd[i]), r[i], r[i + 1], bool(conv[i]),
                             lambda band=band: band)
        ref.append(est)
        ref_stuck.append(s)
    ref, ref_stuck = np.array(ref), np.array(ref_stuck)
    out, stuck = project(P, DT, u_hat, u_cmd, r, conv, LIM, skip=skip, at_limit=touched,
                         d_band=(d_lo, d_hi))
    assert np.array_equal(stuck, ref_stuck) and stuck.sum() > 500
    would_be = (np.abs(r[:-1]) <= BAND) & (np.abs(r[1:]) <= BAND) & conv
    assert (would_be & touched & ~skip).sum() > 50 and not stuck[touched].any()
    assert np.abs(out - ref).max() < 1e-12          # as above: the held means' rounding
    d = out[:, 1] - out[:, 0]
    # the chosen difference stays in the band (rounding of 0.5 (s -+ d): a few 1e-15 V)
    assert (d[stuck] >= d_lo[stuck] - 1e-12).all() and (d[stuck] <= d_hi[stuck] + 1e-12).all()
    assert (out[~stuck] == u_hat[~stuck]).all()


# --- the held residual of a turn near the band (issue 30: the 4WD3's false alarm) -------------

P4 = calibration.load_params(Path(calibration.__file__).with_name("calibration-4wd3.json"))
K4 = P4.coefficients
BAND4 = P4.friction_smoothing_radps
WIDTH4 = K4.yaw_friction / K4.volt_yaw


def _turn_then_straight(p, d_star_minus_cmd, r):
    """100 turning steps at the yaw rate ``r`` (both ends) whose smooth solution D* lies
    ``d_star_minus_cmd`` V from the command, then one stuck step commanded D = -1 V with
    D* = 0: the reported difference minus the command (what the stuck step holds)."""
    st = YawStiction(p, DT, LIM)
    for _ in range(100):
        _, stuck = st.estimate((2.0, 2.0 + d_star_minus_cmd - 0.5), (2.0, 1.5), r, r, True)
        assert not stuck                                                  # D_cmd -0.5
    (vl, vr), stuck = st.estimate((3.0, 3.0), (3.5, 2.5), 0.0, 0.0, True)
    assert stuck
    return (vr - vl) - (-1.0)


def test_a_turn_near_the_band_holds_only_what_coulomb_friction_cannot_explain():
    """Just outside the band the smooth law's friction M_r tanh(r / eps_r) falls short of
    Coulomb's M_r sign(r) (the smoothing is RK4's, not the contacts'); a commanded difference
    between the two readings is explained and holds nothing, the part beyond Coulomb's reading
    is held. Far outside the band (tanh = 1) the residual is held whole, as before."""
    r = -1.2 * BAND4                                  # a gentle right-hand turn, t = -0.83
    t = np.tanh(r / BAND4)
    gap = WIDTH4 * (-1.0 - t)                         # Coulomb's D minus the smooth one [V]
    assert gap < -0.5                                 # the 4WD3: 0.58 V (3.52 V x 0.17)
    # the rover held more friction than the smooth law: D_cmd below D* within the gap
    assert _turn_then_straight(P4, 0.3, r) == pytest.approx(0.0, abs=1e-12)
    # beyond Coulomb's reading: the excess only (0.2 V), not the whole 0.2 - gap
    assert _turn_then_straight(P4, -gap + 0.2, r) == pytest.approx(0.2, abs=1e-9)
    # less friction than the smooth law: nothing explains it, held whole
    assert _turn_then_straight(P4, -0.3, r) == pytest.approx(-0.3, abs=1e-9)
    # a turn far outside the band: the two readings agree, the residual is held whole
    assert _turn_then_straight(P4, 0.3, -20 * BAND4) == pytest.approx(0.3, abs=1e-9)


def test_the_4wd3_sprint_straight_holds_no_turning_mismatch():
    """The numbers of the 4WD3's false alarm (docs/detection.md): the 63 steps out of the band
    in the last 3 s of the gentle turn before the 10 s straight had measured yaw rates of
    -0.051 to -0.082 rad/s (median -0.062; eps_r 0.060 rad/s) and GENISA's smooth solution read
    D* 0.25 V above the command at the median, 0.62 V at the 90th percentile (the rover held
    more turning moment than tanh gives there). Held whole through the straight, that was
    -0.13 / +0.13 V on the sides and the CUSUM fired. At -0.062 rad/s Coulomb's reading lies
    0.79 V from the smooth one, so nothing is held."""
    r = -0.062
    assert WIDTH4 * (1.0 + np.tanh(r / BAND4)) == pytest.approx(0.79, abs=0.01)
    for e in (0.25, 0.62):
        assert _turn_then_straight(P4, e, r) == pytest.approx(0.0, abs=1e-12), e
