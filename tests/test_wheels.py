"""The wheel encoders' sequential decision (:mod:`analytic_model.wheels`): Wald's SPRT per side on
the front-rear relative speed difference, its H1 from the model's traction law, its error rates,
its stop as soon as the evidence suffices, and its cap.

Pure NumPy on synthetic block values and encoder logs (no simulation).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from analytic_model import wheels

DT = 0.1        # 10 ticks a block: the synthetic logs stay short


def _t(duration_s: float, dt: float = DT) -> np.ndarray:
    return np.round(np.arange(int(round(duration_s / dt)) + 1) * dt, 9)


# --- H1 from the traction law ---------------------------------------------------------------

def test_change_of_interest_limits():
    # no fault: no change
    assert wheels.change_of_interest(0.25, 1.0) == pytest.approx(0.0, abs=1e-12)
    # rigid tyres (gamma -> 1, no slip): the smaller wheel turns 1 / rho as fast as the others
    # at the common ground speed, so delta moves by (1 / rho - 1) / mean(w)
    rho = 0.9
    rigid = (1 / rho - 1) / ((3 + 1 / rho) / 4)
    assert wheels.change_of_interest(1 - 1e-9, rho) == pytest.approx(rigid, rel=1e-6)
    # stiff motors (gamma -> 0): every wheel keeps its motor's no-load speed, nothing moves
    assert wheels.change_of_interest(1e-9, rho) == pytest.approx(0.0, abs=1e-7)
    # in between, monotone in the traction factor and in the radius error
    g = [wheels.change_of_interest(x, rho) for x in (0.1, 0.25, 0.5, 0.9)]
    assert all(a < b for a, b in zip(g, g[1:]))
    assert wheels.change_of_interest(0.25, 0.95) < wheels.change_of_interest(0.25, 0.9)


def test_change_of_interest_rejects_unphysical_input():
    for bad in (0.0, 1.0, -0.1, float("nan")):
        with pytest.raises(ValueError, match="traction factor"):
            wheels.change_of_interest(bad)


def test_wald_limits():
    a, b = wheels.wald_limits(0.01, 0.001)
    assert a == pytest.approx(math.log(0.999 / 0.01))
    assert b == pytest.approx(math.log(0.001 / 0.99))
    with pytest.raises(ValueError, match="error rates"):
        wheels.wald_limits(0.0, 0.1)


# --- the sequential test ----------------------------------------------------------------------

ONSET = 25.0


def _blocks(rng, shift_after: float, sigma: float, duration_s: float = 50.0):
    """iid block values N(0, sigma) (read at each block's last tick), + ``shift_after`` from the
    onset on; every tick straight."""
    t = _t(duration_s)
    x = rng.normal(0.0, sigma, len(t)) + shift_after * (t >= ONSET)
    return t, x, np.ones(len(t), dtype=bool)


@pytest.mark.parametrize("true_shift,bad", [(0.0, "changed"), (1.0, "no change")])
def test_error_rates_hold_by_simulation(true_shift, bad):
    """On Gaussian blocks the SPRT's error rates are within Wald's bounds, here alpha = beta =
    0.05 per sign, with the reference and the spread estimated from the 20 blocks before the
    onset (the reference's error is in the test's likelihood ratio, the spread's in its upper
    confidence bound)."""
    alpha, beta, shift, sigma = 0.05, 0.05, 1.0, 1.0
    rng = np.random.default_rng(7)
    n, errors = 600, 0
    for _ in range(n):
        t, x, ok = _blocks(rng, true_shift, sigma)
        s = wheels.sequential_test(x, ok, t, ONSET, shift, alpha, beta)
        if bad == "changed":
            errors += s.decision in (-1, 1)
        else:
            errors += s.decision == 0
    # Wald's bounds: a change on either sign at most 2 alpha / (1 - beta) (union of the two
    # signs); "no change" on a change of the tested size at most beta / (1 - alpha); allowed on
    # top, three binomial standard errors of n runs at the bound. (With the spread at its
    # estimate instead, 0.116 and 0.062 over 2000 runs: past both bounds.)
    bound = 2 * alpha / (1 - beta) if bad == "changed" else beta / (1 - alpha)
    limit = bound + 3 * math.sqrt(bound * (1 - bound) / n)
    assert errors / n <= limit, (errors, n, limit)


def test_stops_as_soon_as_the_evidence_suffices():
    rng = np.random.default_rng(3)
    t, x, ok = _blocks(rng, 0.2, 0.01)     # a change of 20 spreads
    s = wheels.sequential_test(x, ok, t, ONSET, 0.1, 1e-3, 1e-3)
    assert s.decision == 1 and s.blocks == 1
    # the first block after the settle: (onset + 1 s, onset + 2 s]
    assert t[s.k] == pytest.approx(ONSET + wheels.SETTLE_S + wheels.BLOCK_S)
    assert s.estimate == pytest.approx(0.2, abs=0.05)
    t, x, ok = _blocks(rng, 0.0, 0.01)
    s = wheels.sequential_test(x, ok, t, ONSET, 0.1, 1e-3, 1e-3)
    assert s.decision == 0 and s.blocks == 1


def test_reads_nothing_after_its_decision():
    """The cut contract at its root: the same decision from the log cut at its last tick, and a
    log cut before it waits (``want`` past the log's end)."""
    rng = np.random.default_rng(11)
    t, x, ok = _blocks(rng, 0.06, 0.02)    # three spreads: several blocks to decide
    full = wheels.sequential_test(x, ok, t, ONSET, 0.05, 1e-3, 1e-3)
    assert full.decision is not None and full.blocks >= 2
    k = full.k
    cut = wheels.sequential_test(x[:k + 1], ok[:k + 1], t[:k + 1], ONSET, 0.05, 1e-3, 1e-3)
    assert cut == full
    early = wheels.sequential_test(x[:k], ok[:k], t[:k], ONSET, 0.05, 1e-3, 1e-3)
    assert early.decision is None and early.want > k - 1


def test_undecided_at_the_cap():
    """A change at the indifference point (half the tested shift) drifts neither way: with a
    large spread nothing is decided in 20 blocks, and the test says so at the cap."""
    t = _t(60.0)
    x = np.where(t >= ONSET, 0.5, 0.0) + np.where(np.arange(len(t)) % 20 < 10, 1.0, -1.0)
    x -= np.median(x[(t < ONSET)])
    ok = np.ones(len(t), dtype=bool)
    s = wheels.sequential_test(x, ok, t, ONSET, 1.0, 1e-3, 1e-3)
    assert s.decision is None
    assert t[s.k] == pytest.approx(ONSET + wheels.WINDOW_S) and s.want == s.k


def test_no_reference_without_straight_blocks_before():
    t = _t(50.0)
    x = np.zeros(len(t))
    ok = t >= ONSET - 1.5          # one block before the onset: fewer than MIN_PRE_BLOCKS
    assert wheels.sequential_test(x, ok, t, ONSET, 0.1, 1e-3, 1e-3) is None


def test_blocks_are_runs_of_straight_ticks():
    straight = np.array([1, 1, 1, 0, 1, 1, 1, 1, 1, 1, 1, 0, 1, 1], dtype=bool)
    ends, run = wheels._runs(straight, 0, len(straight) - 1, 3)
    assert ends == [2, 6, 9] and run == 2


def test_quantisation():
    assert wheels.quantisation(None) == 0.0
    assert wheels.quantisation(1280) == pytest.approx(2 * math.pi / 1280 / math.sqrt(6))


# --- the encoders' evidence on a synthetic log ---------------------------------------------

def _encoders(t, step: dict[str, float], w0: float = 8.0):
    """Ideal encoders on a straight at ``w0`` rad/s, each wheel times ``1 + step[w]`` from the
    onset on."""
    extra = {f"y.w_{w}": w0 * (1.0 + step.get(w, 0.0) * (t >= ONSET)) for w in wheels.WHEELS}
    extra["y.u"] = np.full(len(t), w0 * wheels.WHEEL_RADIUS_M)
    extra["y.r"] = np.zeros(len(t))
    return extra


def test_one_side_changes_a_motor_of_that_side_early():
    t = _t(50.0)
    ev = wheels.relative_speed_change(_encoders(t, {"rr": -0.05}), t, ONSET, 0.024)
    assert ev.changed == ("right",) and ev.undecided == ()
    assert wheels.drivetrain(ev) == (None, ["motor.fr", "motor.rr"], "unknown")
    # decided on the first block after the settle (and its trailing mean), not at the cap
    assert t[ev.k] <= ONSET + wheels.SETTLE_S + 2 * wheels.BLOCK_S
    assert ev.want == ev.k


def test_no_change_is_decided_too():
    t = _t(50.0)
    ev = wheels.relative_speed_change(_encoders(t, {}), t, ONSET, 0.024)
    assert ev.changed == () and ev.undecided == () and t[ev.k] < ONSET + 4.0


def test_undecided_side_keeps_its_candidates():
    ev = wheels.WheelEvidence({"left": 0.08, "right": 0.01}, {"left": 1e-3, "right": 1e-2},
                              {w: 0.0 for w in wheels.WHEELS}, ("left",), ("right",))
    loc, cand, kind = wheels.drivetrain(ev)
    assert loc is None and kind == "unknown"
    assert cand == wheels.side_candidates("left") + wheels.side_candidates("right")


def test_speed_change_sees_a_speed_sensor_offset():
    t = _t(50.0)
    extra = _encoders(t, {})
    extra["y.u"] = extra["y.u"] + 0.2 * (t >= ONSET)
    s = wheels.speed_change(extra, t, ONSET, 0.05, counts_per_rev=1280)
    assert s.decision == 1 and s.estimate == pytest.approx(0.2, abs=1e-9)
    s0 = wheels.speed_change(_encoders(t, {}), t, ONSET, 0.05, counts_per_rev=1280)
    assert s0.decision == 0


def test_reference_ends_the_gap_before_the_onset():
    """A late onset estimate: the change began 4 s before the onset the test is given, and most
    straight blocks before that onset carry it. With the reference up to that onset the test
    reads the changed blocks as normal; ending 6 s before it, it sees the change."""
    rng = np.random.default_rng(5)
    t = _t(50.0)
    x = rng.normal(0.0, 1e-3, len(t)) + 0.05 * (t >= ONSET - 4.0)
    ok = ((t > 13.0) & (t <= 16.0)) | (t > ONSET - 4.0)   # 3 clean blocks, then 4 changed ones
    late = wheels.sequential_test(x, ok, t, ONSET, 0.024, 1e-3, 1e-3)
    assert late.decision in (0, None)      # no change found (undecided: the mixed reference spreads)
    gapped = wheels.sequential_test(x, ok, t, ONSET, 0.024, 1e-3, 1e-3, gap_s=6.0)
    assert gapped.decision == 1 and gapped.estimate == pytest.approx(0.05, abs=0.005)


# --- what stands when (analytic_model.evaluation._drivetrain) --------------------------------

def _refine(step: dict[str, float]):
    """An isolated ``input.right`` (onset 25 s) refined by the encoders of a steady straight
    (control rate, 50 s, ideal encoders) whose wheels step at the onset; returns the overrule,
    the candidates and the last tick the refinement read, s."""
    from analytic_model import evaluation
    t = _t(50.0, 0.01)
    from analytic_model.calibration import default_params
    # the onboard model's traction factor, a detector setting (DetectorSettings.constants())
    extra = {**_encoders(t, step),
             evaluation.TRACTION_KEY: default_params().traction_factor}
    ev = evaluation.Evaluation(fired_s={}, thresholds={}, first_alarm_s=ONSET)
    f = evaluation.Finding("input.right", ONSET, -1.0, ONSET + 0.5, "r_u.right")
    h = evaluation.Horizon(len(t))
    out = evaluation._drivetrain(ev, f, extra, t, ONSET, h.see)
    return out, ev.candidates, float(t[h.k])


def test_no_change_stands_where_decided():
    out, cand, k_s = _refine({})
    assert not out and cand == wheels.side_candidates("right")
    assert k_s < ONSET + wheels.SETTLE_S + 3 * wheels.BLOCK_S


def test_a_confirmed_change_withdraws_where_decided():
    # 5 % on one rear wheel: past the tests' shift and the fixed-window rule's CHANGE_MIN
    out, cand, k_s = _refine({"rr": -0.05})
    assert out and cand == ["motor.fr", "motor.rr"]
    assert k_s < ONSET + wheels.SETTLE_S + 3 * wheels.BLOCK_S


def test_an_unconfirmed_change_waits_for_the_cap():
    # 1.6 % (past half the tests' shift, 0.012, under the rule's 0.02): the tests say "changed",
    # the fixed-window rule does not agree on the span read, nor over the whole window at the
    # cap, so the finding stays, decided at the cap
    from analytic_model.calibration import default_params
    b = wheels.change_of_interest(default_params().traction_factor)
    assert 0.5 * b < 0.016 < wheels.CHANGE_MIN
    out, cand, k_s = _refine({"rr": -0.016})
    assert not out and cand == wheels.side_candidates("right")
    assert k_s == pytest.approx(ONSET + wheels.WINDOW_S)
