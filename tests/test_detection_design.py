"""The detector's pieces (issue 21): the bounded pose residual, the CUSUM, the context, the
normalisation and the tail fit that sets the thresholds for a budget."""

from __future__ import annotations

import math

import numpy as np
import pytest

from analytic_model import design, evaluation
from analytic_model.evaluation import CONTEXTS, RESIDUALS

DT = 0.01


def test_bounded_pose_shows_an_offset_for_the_horizon_and_a_bias_as_b_times_h():
    t = np.arange(3000) * DT
    h = evaluation.POSE_HORIZON_S
    step = evaluation.bounded_pose(np.where(t >= 10.0, 1.0, 0.0), DT)
    assert np.all(step[(t >= 10.0) & (t < 10.0 + h - DT / 2)] == 1.0)    # whole, for H
    assert np.all(step[t >= 10.0 + h] == 0.0)                            # then it leaves
    b = 0.2
    ramp = evaluation.bounded_pose(b * np.maximum(t - 10.0, 0.0), DT)
    late = t >= 10.0 + h
    assert ramp[late] == pytest.approx(b * h, rel=1e-9)                  # b H, held


def _page(z, k0, drift):
    """Page's recursion, one tick at a time (what cusum computes in closed form)."""
    gp = gm = 0.0
    out = np.zeros(len(z))
    for k in range(k0, len(z)):
        gp = max(0.0, gp + z[k] - drift[k])
        gm = max(0.0, gm - z[k] - drift[k])
        out[k] = max(gp, gm)
    return out


def test_cusum_closed_form_is_pages_recursion():
    rng = np.random.default_rng(3)
    z = rng.standard_normal(4000) * 2.0 + np.where(np.arange(4000) > 2500, 3.0, 0.0)
    drift = rng.uniform(1.0, 3.0, 4000)
    gp, gm = evaluation.cusum(z, 500, drift)
    g = np.maximum(gp, gm)
    # the closed form sums in another order than the recursion: rounding of a few ulps per tick
    assert g == pytest.approx(_page(z, 500, drift), abs=1e-9)
    k = int(np.flatnonzero(g > 200)[0])
    # the upward side fired: it sat at 0 at its last reset and stayed above 0 from there to k,
    # which lies after the shift at 2500
    j = evaluation.last_reset(gp, k, 500)
    assert gp[k] > 200 and gp[j] == 0.0 and np.all(gp[j + 1:k + 1] > 0)
    assert 2500 <= j < k


def test_context_reads_the_commanded_voltages_and_the_measured_speed_and_yaw_rate():
    n = 1200
    extra = {"u.left": np.full(n, 3.0), "u.right": np.full(n, 3.0), "y.r": np.zeros(n),
             "y.u": np.full(n, 1.0)}
    # a gentle turn (the sharp ones, 0.4 rad/s on, are tight turns and spins: the next test)
    extra["y.r"][300:600] = 0.3
    extra["u.left"][800:] = extra["u.right"][800:] = 0.0
    extra["y.u"][850:] = 0.0                        # voltages cut at 8 s, at rest from 8.5 s
    ctx = [CONTEXTS[i] for i in evaluation.context_index(extra, n, DT)]
    assert ctx[100] == "straight" and ctx[500] == "turning"
    assert ctx[820] == "stopping"                   # 0 V, the 1 s mean speed still above 0.05
    assert ctx[1100] == "still"
    # without the context columns, every tick is straight
    assert set(evaluation.context_index({}, n, DT)) == {CONTEXTS.index("straight")}


def test_sharp_turns_are_held_from_their_first_tick_for_at_most_half_a_turn_and_a_second():
    n = 3000
    extra = {"u.left": np.full(n, 3.0), "u.right": np.full(n, 3.0), "y.r": np.zeros(n),
             "y.u": np.full(n, 1.0), "yhat_ol.r": np.zeros(n)}
    extra["y.r"][300:600] = extra["yhat_ol.r"][300:600] = 0.6      # a 3 s sharp turn
    extra["y.r"][1000:2500] = extra["yhat_ol.r"][1000:2500] = -0.6  # a 15 s one, on the spot
    extra["y.u"][1000:2500] = 0.0
    ctx = [CONTEXTS[i] for i in evaluation.context_index(extra, n, DT)]
    # from the first sharp tick (not when the 1 s mean catches up, at 367)
    assert ctx[299] == "straight" and ctx[300] == "tight turn" and ctx[599] == "tight turn"
    assert ctx[1100] == "spin"                       # the 1 s mean speed below 0.2 m/s
    held = evaluation.held_ticks(evaluation.context_index(extra, n, DT), DT)
    tail = int(round(evaluation.HELD_TAIL_S / DT))
    # the 1 s mean yaw rate stays at 0.4 rad/s or more to tick 632 (two thirds of its window
    # still in the turn); the hold lasts HELD_TAIL_S more
    assert not held[299] and held[300:633 + tail].all() and not held[633 + tail]
    # at most MAX_HELD_S of an unbroken sharp stretch (7.9 s: half a turn at 0.4 rad/s), then
    # its tail
    cap = int(round(evaluation.MAX_HELD_S / DT))
    assert held[1000:1000 + cap + tail].all() and not held[1000 + cap + tail:2500].any()
    # a gyro that says sharp while the commands do not (a yaw-rate sensor fault) is not held
    extra["yhat_ol.r"][:] = 0.0
    assert not evaluation.held_ticks(evaluation.context_index(extra, n, DT), DT).any()


def _run(rng, sd_straight, sd_turn, n=6000, rate=0.3):
    t = np.arange(n) * DT
    turning = (t % 20.0) > 12.0
    extra = {"u.left": np.full(n, 3.0), "u.right": np.full(n, 3.0), "y.u": np.full(n, 1.0),
             "y.r": np.where(turning, rate, 0.0)}    # gentle turns by default (sharp: held)
    cols = {}
    for name in RESIDUALS:
        # independent levels held 4 s: the 1 s trailing mean keeps their spread but for the
        # second after each change (variance x 2/3 there: sd x 0.96 overall)
        sec = rng.standard_normal(n // 400 + 1).repeat(400)[:n]
        cols[name] = 0.1 + sec * np.where(turning, sd_turn, sd_straight)
    return design.NominalRun(cols, t, extra)


def test_normalisation_learns_centre_and_spread_per_context():
    rng = np.random.default_rng(0)
    runs = [_run(rng, 0.01, 0.05) for _ in range(20)]
    norm = design.learn_normalisation(runs)
    straight, turning = CONTEXTS.index("straight"), CONTEXTS.index("turning")
    for name in ("r_u.left", "r_y.u"):
        # 20 runs x ~55 s straight / ~38 s turning of 4 s levels: ~270 / ~190 independent levels,
        # a sample spread within 5 % (1 standard error), x 0.96 by the smoothing, and the
        # first second of each turn carrying straight-stretch levels (the 1 s trailing means of
        # residual and yaw rate): 20 % holds
        assert norm.spread[name][straight] == pytest.approx(0.01, rel=0.2)
        assert norm.spread[name][turning] == pytest.approx(0.05, rel=0.2)
        assert norm.mean[name][straight] == pytest.approx(0.1, abs=0.01)
    # no still or stopping ticks: those contexts take the pooled figures
    still = CONTEXTS.index("still")
    assert 0.01 < norm.spread["r_y.u"][still] < 0.05


def test_tail_fit_recovers_an_exponential_quantile():
    """Block maxima drawn from an exponential law of scale 10 above 0: the fitted threshold for a
    rate of r per hour is the law's quantile 10 log(1 / p), p = r * block / 3600."""
    rng = np.random.default_rng(1)
    m = rng.exponential(10.0, 20000)
    rate = 0.001      # p = 2.8e-6, beyond the largest of the 20 000 draws (the fit extrapolates)
    f = design.fit_tail(m, rate, confidence=None)
    p = rate * design.BLOCK_S / 3600.0
    # the 10 % tail holds 2 000 draws: the mean excess (the scale) is known to 2.2 % (1 standard
    # error), so the extrapolated threshold to about 2 % (its part above u is 80 % of it)
    assert f.threshold == pytest.approx(10.0 * math.log(1.0 / p), rel=0.05)
    assert f.exceedance(f.threshold) == pytest.approx(p, rel=1e-9)
    assert f.beta == f.beta_hat


def test_chi2_quantile_against_known_values():
    """Wilson-Hilferty against tabulated chi-squared quantiles (to 4 figures: 0.05 and 0.95 at
    k = 10: 3.940, 18.307; at k = 120: 95.70, 146.57); the approximation is good to 1 % there."""
    for p, k, q in ((0.05, 10, 3.940), (0.95, 10, 18.307), (0.05, 120, 95.70), (0.95, 120, 146.57)):
        assert design.chi2_quantile(p, k) == pytest.approx(q, rel=0.01), (p, k)
    with pytest.raises(ValueError):
        design.chi2_quantile(1.0, 10)


def test_tail_fit_keeps_the_budget_with_its_stated_confidence():
    """The design's promise, by simulation: with 600 block maxima (the size of one preset's fit
    campaign) from an exponential law of scale 10, the threshold for a rate of 1e-3 per hour is
    at or above the law's true quantile in about 95 % of draws; at the estimate, in about half.
    400 trials: the share's standard error is 1.1 % at 0.95 and 2.5 % at 0.5, so the bands below
    are more than 3 standard errors wide."""
    rng = np.random.default_rng(7)
    rate = 1e-3
    true_h = 10.0 * math.log(3600.0 / (rate * design.BLOCK_S))
    bound = [design.fit_tail(rng.exponential(10.0, 600), rate).threshold >= true_h
             for _ in range(400)]
    point = [design.fit_tail(rng.exponential(10.0, 600), rate, confidence=None).threshold
             >= true_h for _ in range(400)]
    assert 0.91 <= np.mean(bound) <= 0.99
    assert 0.35 <= np.mean(point) <= 0.65


def test_tail_fit_never_undercuts_the_data_nor_the_floor():
    m = np.r_[np.zeros(500), 1000.0]       # one outlier: the fit is below it
    f = design.fit_tail(m, 1.0)
    assert f.threshold == 1000.0
    assert design.fit_tail(np.zeros(100), 1.0).threshold == design.MIN_THRESHOLD


def test_design_meets_its_budget_on_its_own_runs_and_detects_a_shift():
    rng = np.random.default_rng(2)
    # Sharp turns (0.6 rad/s, held): with gentle ones the first half second of each turn, before
    # the 1 s mean yaw rate passes TURN_RATE, carries the turn's spread in the straight context
    # (a fifth of it), and the design rightly sets the threshold for that artefact of the
    # fixture (3300 spread-ticks, measured), which a 0.2 shift takes more than 2 s to reach.
    runs = [_run(rng, 0.01, 0.05, rate=0.6) for _ in range(10)]
    norm = design.learn_normalisation(runs)
    tails = design.design_thresholds(runs, norm, budget_per_hour=0.1)
    th = {n: f.threshold for n, f in tails.items()}
    assert design.false_alarms(runs, norm, th)["alarmed_runs"] == 0
    faulty = _run(rng, 0.01, 0.05, rate=0.6)
    cols = dict(faulty.columns)
    cols["r_y.u"] = cols["r_y.u"] + np.where(faulty.t >= 30.0, 0.2, 0.0)
    ev = evaluation.evaluate(cols, faulty.t, th, normalisation=norm, extra=faulty.extra)
    assert ev.fired_s["r_y.u"] is not None and 30.0 <= ev.fired_s["r_y.u"] < 32.0


def _straight_drive(dt=0.01, T=60.0, speed=1.0, heading=0.3):
    t = np.arange(0.0, T, dt)
    x, y = speed * t * math.cos(heading), speed * t * math.sin(heading)
    return t, x, y


def test_anchored_position_removes_a_dead_reckoned_heading_error():
    """A dead reckoning whose heading is off by e (0.02 rad, the first heading sample's error)
    turns a 5 m displacement by e: the bounded residual shows |D| e = 0.1 m (to first order in
    e), the heading-anchored one nothing (to rounding: the turn is undone exactly)."""
    dt, e = 0.01, 0.02
    t, x, y = _straight_drive(dt)
    h = 0.3 + e
    xh, yh = t * math.cos(h), t * math.sin(h)        # dead-reckoned with the heading error
    cols = {"r_y.x": x - xh, "r_y.y": y - yh, "r_y.psi": np.full(len(t), -e)}
    extra = {"y.x": x, "y.y": y, "y.psi": np.full(len(t), 0.3)}
    k = int(30.0 / dt)
    plain = math.hypot(evaluation.bounded_pose(cols["r_y.x"], dt)[k],
                       evaluation.bounded_pose(cols["r_y.y"], dt)[k])
    assert plain == pytest.approx(5.0 * e, rel=1e-3)
    ax, ay = evaluation.anchored_position(cols, extra, dt)
    assert max(abs(ax[k]), abs(ay[k])) < 1e-9


def test_anchored_position_shows_a_heading_offset_after_the_horizon_only():
    """A heading-sensor offset f = 0.2 rad at 30 s: the position signals stay at 0 for the
    horizon (the signature forms on r_y.psi alone), then show the displacement turned by f,
    2 |D| sin(f / 2) = 0.998 m for 5 m."""
    dt, f, H = 0.01, 0.2, evaluation.POSE_HORIZON_S
    t, x, y = _straight_drive(dt)
    psi_meas = np.where(t >= 30.0, 0.3 + f, 0.3)
    cols = {"r_y.x": np.zeros(len(t)), "r_y.y": np.zeros(len(t)),
            "r_y.psi": psi_meas - 0.3}
    extra = {"y.x": x, "y.y": y, "y.psi": psi_meas}
    ax, ay = evaluation.anchored_position(cols, extra, dt)
    before = (t >= 30.0) & (t < 30.0 + H)
    assert np.abs(ax[before]).max() < 1e-9 and np.abs(ay[before]).max() < 1e-9
    k = int((30.0 + H + evaluation.ANCHOR_S + 1.0) / dt)
    assert math.hypot(ax[k], ay[k]) == pytest.approx(2 * 5.0 * math.sin(f / 2), rel=1e-6)


def test_fresh_mean_reads_fresh_samples_only_and_holds_between():
    x = np.array([1.0, 9.0, 9.0, 3.0, 9.0, 9.0, 9.0, 9.0])
    fresh = np.array([True, False, False, True, False, False, False, False])
    m = evaluation.fresh_mean(x, fresh, 4)
    # ticks 0-3 see the fresh 1 (and 3 from tick 3); the window of 4 loses tick 0 at tick 4,
    # keeps 3 to tick 6, then holds it
    assert list(m) == [1.0, 1.0, 1.0, 2.0, 3.0, 3.0, 3.0, 3.0]


def test_a_design_before_the_sharp_contexts_reads_them_as_its_turning():
    """A calibration designed on the four contexts before tight turns and spins (the 4WD3's)
    normalises a sharp tick as it did, with its turning figures; any other list is refused."""
    old = {"contexts": ["still", "stopping", "straight", "turning"],
           "mean": {"r_u.left": [0.0, 0.1, 0.2, 0.3]}, "spread": {"r_u.left": [1.0, 2.0, 3.0, 4.0]}}
    norm = evaluation.Normalisation.from_dict(old)
    assert norm.mean["r_u.left"] == (0.0, 0.1, 0.2, 0.3, 0.3, 0.3)
    assert norm.spread["r_u.left"] == (1.0, 2.0, 3.0, 4.0, 4.0, 4.0)
    with pytest.raises(ValueError, match="contexts"):
        evaluation.Normalisation.from_dict({**old, "contexts": ["still", "turning"]})
