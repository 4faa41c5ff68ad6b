"""Tests of GENISA (analytic_model.genisa): round trip, closed form, the position-targeting
sampling-zero chatter, and that non-convergence is flagged and counted."""

from __future__ import annotations

import dataclasses

import time

import numpy as np
import pytest

from analytic_model import (
    DerivativeAtStep,
    Genisa,
    GenisaOptions,
    MeanAcceleration,
    RoverParams,
    StateAtStepEnd,
    f,
    invert,
    nu_dot_drift,
    nu_dot_input_jacobian,
    simulate,
)

DT = 0.01  # 100 Hz control period [s]
from model_params import SKID  # noqa: E402  (shared with the other model tests)
BV = nu_dot_input_jacobian(SKID)[[0, 2]]  # exact d(u_dot, r_dot)/dV, constant
# Smallest singular value of BV [(m/s^2)/V]: an output error e maps to at most e / SV_MIN volts.
SV_MIN = float(np.linalg.svd(BV, compute_uv=False).min())


@pytest.fixture(scope="module")
def random_run():
    """Seeded random voltages within +-12 V, held per 10 ms step, 1000 steps, and the response."""
    rng = np.random.default_rng(20220517)
    U = rng.uniform(-12.0, 12.0, size=(1000, 2))
    X = simulate(f, np.zeros(6), U, DT, SKID)
    return U, X


def smooth_voltages(n: int) -> np.ndarray:
    """Controller-like voltages: 5 V forward drive with a +-1 V differential, (n, 2)."""
    t = np.arange(n) * DT
    return np.c_[5 + np.sin(2 * np.pi * 0.5 * t), 5 + np.sin(2 * np.pi * 0.5 * t + 2.0)]


# ---------------------------------------------------------------------- round trip
@pytest.mark.parametrize(
    "output, jacobian, max_mean_iterations",
    [
        # f(x_k, V) is exactly affine in V: the first finite-difference Jacobian is exact up to
        # rounding, so every step takes exactly one correction.
        (DerivativeAtStep(), "fd-once", 1.0),
        # The step-mean acceleration of the integrated step is only nearly affine: with these
        # random +-12 V steps the yaw rate and surge cross zero inside most steps, where the smooth
        # Coulomb terms (tanh over 3-5 cm/s) bend the step map, and a warm start 8 V away needs
        # two to four quadratic Newton corrections (2.65 mean, 4 max measured).
        (MeanAcceleration(), "fd", 3.0),
    ],
    ids=["derivative-at-step", "mean-acceleration"],
)
def test_round_trip_recovers_inputs(random_run, output, jacobian, max_mean_iterations):
    U, X = random_run
    if isinstance(output, MeanAcceleration):
        targets = output.targets_from_states(X, DT)
    else:
        targets = np.array([f(x, u, SKID) for x, u in zip(X[:-1], U)])[:, [0, 2]]
    res = invert(f, SKID, targets, DT, output=output, x0=X[0], options=GenisaOptions(jacobian=jacobian))
    assert res.u_hat.shape == (1000, 2) and res.iterations.shape == (1000,)
    assert res.nonconverged_steps == 0 and res.converged.all() and not res.hit_bound.any()
    # Per step the input error is <= tol / SV_MIN (~5e-9 V); model mode adds the drift of the
    # model velocity (<= tol * dt per step) through the back-EMF: far below 1e-6 V.
    assert np.max(np.abs(res.u_hat - U)) < 1e-6
    assert res.mean_iterations <= max_mean_iterations
    # Model mode: each step starts where the previous accepted one ended (paper's Fig. 8).
    assert np.array_equal(res.x_start[1:], res.x_end[:-1])
    np.testing.assert_allclose(res.x_end, X[1:], rtol=0, atol=1e-8)  # tracks the true states


def test_round_trip_smooth_inputs_reused_jacobian():
    """Controller-like inputs with the default reused (fd-once + Broyden) Jacobian."""
    U = smooth_voltages(1000)
    X = simulate(f, np.zeros(6), U, DT, SKID)
    out = MeanAcceleration()
    T = out.targets_from_states(X, DT)
    runs = {
        ws: invert(f, SKID, T, DT, output=out, x0=X[0], u0=U[0], options=GenisaOptions(warm_start=ws))
        for ws in ("previous", "extrapolate")
    }
    for res in runs.values():
        assert res.converged.all()
        assert np.max(np.abs(res.u_hat - U)) < 1e-6  # as in the random round trip
        # One finite-difference Jacobian serves the whole run: the secant updates keep it valid
        # (a recompute would be triggered by a correction shrinking the error less than 2x).
        assert res.jacobian_evaluations <= 2
        # The reused Jacobian is off by ~1e-3 (the state moves the friction slopes), so from a
        # warm start ~0.5 m/s^2 off, 2-3 corrections reach 1e-8 (2.5 measured).
        assert res.mean_iterations <= 3.0
    # Extrapolating the smooth inputs starts closer and saves corrections (1.9 vs 2.5 measured).
    assert runs["extrapolate"].mean_iterations < runs["previous"].mean_iterations - 0.3


def test_supplied_states_mode(random_run):
    """Starting every step from the supplied (true) state, as onboard with measured states."""
    U, X = random_run
    out = MeanAcceleration()
    res = invert(f, SKID, out.targets_from_states(X, DT), DT, output=out, states=X[:-1],
                 options=GenisaOptions(jacobian="fd"))
    assert res.converged.all()
    assert np.array_equal(res.x_start, X[:-1])
    # Steps are independent here, so the error is the per-step bound tol / SV_MIN (< 1e-8 V).
    assert np.max(np.abs(res.u_hat - U)) < 1e-8


def test_streaming_equals_batch(random_run):
    U, X = random_run
    out = MeanAcceleration()
    T = out.targets_from_states(X, DT)[:200]
    batch = invert(f, SKID, T, DT, output=out, x0=X[0])
    g = Genisa(f, SKID, DT, output=out, x0=X[0])
    for k in range(200):
        u_hat, iters, err, conv, hit = g.step(None, T[k])
        assert u_hat == tuple(batch.u_hat[k]) and iters == batch.iterations[k]  # bitwise
        assert err == batch.error[k] and conv == batch.converged[k] and hit == batch.hit_bound[k]
        assert g.x_next == batch.x_end[k].tolist()
    assert g.steps == 200 and g.nonconverged_steps == batch.nonconverged_steps


# ---------------------------------------------------------------------- closed form
@pytest.mark.parametrize("jacobian", ["fd-once", "exact"])
def test_against_algebraic_inverse(jacobian):
    """Acceleration at the step is A0(x) + Bv V: GENISA equals V = Bv^-1 (target - A0(x_k))."""
    n = 400
    t = np.arange(n) * DT
    # Targets not produced by any input sequence of the model: a smooth acceleration profile.
    targets = np.c_[0.8 * np.sin(2 * np.pi * 0.4 * t), 1.5 * np.cos(2 * np.pi * 0.7 * t)]
    tol = 1e-10
    jac = BV if jacobian == "exact" else "fd-once"
    res = invert(f, SKID, targets, DT, output=DerivativeAtStep(), x0=np.zeros(6),
                 options=GenisaOptions(jacobian=jac, tol=tol))
    assert res.converged.all()
    closed = np.array([np.linalg.solve(BV, tk - nu_dot_drift(xk, SKID)[[0, 2]])
                       for tk, xk in zip(targets, res.x_start)])
    # Agreement to the solver tolerance expressed in volts, plus rounding of the solve.
    assert np.max(np.abs(res.u_hat - closed)) <= tol / SV_MIN + 1e-12
    # Exact (or exactly-affine finite-difference) Jacobian: one correction per step, always.
    assert res.max_iterations == 1
    assert res.jacobian_evaluations == (0 if jacobian == "exact" else 1)


# ---------------------------------------------------------------------- position targets chatter
def lag_autocorrelation(e: np.ndarray, lag: int) -> np.ndarray:
    """Sample autocorrelation at ``lag`` of each column of ``e`` (N, m)."""
    e = e - e.mean(axis=0)
    return np.sum(e[lag:] * e[:-lag], axis=0) / np.sum(e * e, axis=0)


def test_position_targets_chatter_acceleration_targets_do_not():
    """Sampling zero near -1: inverting position per step makes the inputs alternate in sign.

    Same trajectory, same white noise sequence for both. The noise is scaled so that a static
    (relative-degree-0) inverse would see the same input error in both cases: a position error
    sigma_p is what an acceleration error 2 sigma_p / dt^2 makes in one step.
    """
    n = 500
    U = smooth_voltages(n)
    X = simulate(f, np.zeros(6), U, DT, SKID)
    assert np.all(np.abs(X[:, 5]) < 0.5)  # heading stays near 0: X position ~ forward motion
    rng = np.random.default_rng(7)
    w = rng.standard_normal((n, 2))
    sigma_p = 1e-6  # 1 micrometre (and microradian) of measurement noise: far below any sensor
    pos, acc = StateAtStepEnd((3, 5)), MeanAcceleration((0, 2))
    res_pos = invert(f, SKID, pos.targets_from_states(X, DT) + sigma_p * w, DT, output=pos,
                     x0=X[0], u0=U[0], options=GenisaOptions(jacobian="fd", tol=1e-13))
    res_acc = invert(f, SKID, acc.targets_from_states(X, DT) + 2 * sigma_p / DT**2 * w, DT,
                     output=acc, x0=X[0], u0=U[0], options=GenisaOptions(jacobian="fd"))
    assert res_pos.converged.all() and res_acc.converged.all()  # the inversions did succeed
    e_pos, e_acc = res_pos.u_hat - U, res_acc.u_hat - U

    # Position targets: the inverse has a pole at the sampling zero (about -0.94 here), so the
    # input error is dominated by a +-1 alternation: lag-1 autocorrelation near -1 (-0.98
    # measured), lag 2 near +1 (+0.92), and the sign flips at nearly every step (91-93 %).
    # (Without noise the solver's own 1e-10 V residue alternates the same way: -0.97.)
    ac1_pos = lag_autocorrelation(e_pos, 1)
    assert np.all(ac1_pos < -0.8)
    assert np.all(lag_autocorrelation(e_pos, 2) > 0.6)
    assert np.all(np.mean(np.sign(e_pos[1:]) != np.sign(e_pos[:-1]), axis=0) > 0.85)
    # ... and it is large: 1 um of noise gives tens of millivolts of chatter (62 mV rms measured).
    assert np.all(np.sqrt(np.mean(e_pos**2, axis=0)) > 0.01)

    # Acceleration targets: relative degree 0, a static inverse: white noise stays uncorrelated
    # (|r| < 0.1 for N = 500) and the model-mode velocity drift only adds positive correlation
    # (+0.73 and +0.81 measured; sign flips 16 % and 1 %).
    ac1_acc = lag_autocorrelation(e_acc, 1)
    assert np.all(ac1_acc > -0.2)
    assert np.all(np.mean(np.sign(e_acc[1:]) != np.sign(e_acc[:-1]), axis=0) < 0.5)


# ---------------------------------------------------------------------- non-convergence flagged
def test_unreachable_target_hits_bound_and_is_flagged():
    """A surge acceleration beyond +-12 V is clipped, flagged, counted and warned about."""
    x0 = np.zeros(6)
    reachable = BV @ [4.0, 4.0]
    unreachable = BV @ [20.0, 20.0]  # needs 20 V per side
    targets = np.array([reachable, unreachable, unreachable, reachable])
    opts = GenisaOptions(u_min=-12.0, u_max=12.0, jacobian="fd")
    with pytest.warns(RuntimeWarning, match="2 of 4 steps did not converge"):
        res = invert(f, SKID, targets, DT, output=DerivativeAtStep(), x0=x0, options=opts)
    assert res.converged.tolist() == [True, False, False, True]
    assert res.hit_bound.tolist() == [False, True, True, False]
    assert res.nonconverged_steps == 2 and res.bound_steps == 2
    assert np.all(res.u_hat[1:3] == 12.0)  # pinned exactly at the bound
    assert np.all(res.error[1:3] > 1.0)  # the remaining error is reported, not hidden
    # Pinned at the bound, the Newton loop stops at once instead of spinning to the cap.
    assert res.iterations[1] <= 2 and res.max_iterations < opts.max_iter


def test_iteration_cap_is_flagged(random_run):
    """max_iter = 1 with a tight tolerance on the nonlinear step map: flagged, never silent."""
    U, X = random_run
    out = MeanAcceleration()
    opts = GenisaOptions(jacobian="fd", max_iter=1, tol=1e-12)
    with pytest.warns(RuntimeWarning, match="did not converge"):
        res = invert(f, SKID, out.targets_from_states(X, DT), DT, output=out, x0=X[0], options=opts)
    assert res.max_iterations == 1
    # One correction from a warm start ~8 V away leaves 3e-5 to 4 m/s^2 (5th-95th percentile
    # measured; the step map's curvature): nearly every step must be flagged, and the flags must
    # agree with the reported errors.
    assert res.nonconverged_steps > 900
    assert res.nonconverged_steps == np.count_nonzero(res.error > opts.tol)
    assert not res.hit_bound.any()


def test_stepper_counts_and_model_state_required():
    g = Genisa(f, SKID, DT, output=DerivativeAtStep(), options=GenisaOptions(max_iter=1, tol=1e-300))
    with pytest.raises(ValueError, match="no model state"):
        g.step(None, [0.0, 0.0])
    r = g.step(np.zeros(6), [1.0, 2.0])  # supplied state; tol below rounding: cannot converge
    assert not r.converged and g.nonconverged_steps == 1 and g.steps == 1
    with pytest.raises(ValueError, match="finite"):
        g.step(np.zeros(6), [np.nan, 0.0])


@pytest.mark.parametrize(
    "kwargs",
    [{"tol": 0.0}, {"max_iter": 0}, {"damping": 1.5}, {"jacobian": "broyden"},
     {"jacobian": [[1.0, np.nan], [0.0, 1.0]]}, {"warm_start": "zero"}, {"contraction": 1.0}],
)
def test_options_validation(kwargs):
    with pytest.raises(ValueError):
        GenisaOptions(**kwargs)


def test_invert_requires_exactly_one_start():
    T = np.zeros((3, 2))
    with pytest.raises(ValueError, match="exactly one"):
        invert(f, SKID, T, DT)
    with pytest.raises(ValueError, match="exactly one"):
        invert(f, SKID, T, DT, x0=np.zeros(6), states=np.zeros((3, 6)))


# ---------------------------------------------------------------------- timing (reported, not asserted)
def test_report_timing(capsys):
    n = 1000
    U = smooth_voltages(n)
    X = simulate(f, np.zeros(6), U, DT, SKID)
    acc_mean = MeanAcceleration().targets_from_states(X, DT).tolist()
    acc_step = np.array([f(x, u, SKID) for x, u in zip(X[:-1], U)])[:, [0, 2]].tolist()
    cases = [
        ("DerivativeAtStep, exact Jacobian", DerivativeAtStep(), GenisaOptions(jacobian=BV), acc_step),
        ("DerivativeAtStep, fd-once", DerivativeAtStep(), GenisaOptions(), acc_step),
        ("MeanAcceleration, fd-once", MeanAcceleration(), GenisaOptions(), acc_mean),
        ("MeanAcceleration, fd-once, extrapolate", MeanAcceleration(),
         GenisaOptions(warm_start="extrapolate"), acc_mean),
        ("MeanAcceleration, fd", MeanAcceleration(), GenisaOptions(jacobian="fd"), acc_mean),
    ]
    lines = []
    for name, out, opts, T in cases:
        best = np.inf
        for _ in range(3):
            g = Genisa(f, SKID, DT, output=out, options=opts, x0=X[0], u0=U[0])
            iters = 0
            t0 = time.perf_counter()
            for tk in T:
                iters += g.step(None, tk).iterations
            best = min(best, (time.perf_counter() - t0) / n)
        lines.append(f"[timing] GENISA {name}: {best * 1e6:.1f} us/step, "
                     f"{iters / n:.2f} corrections/step, {g.jacobian_evaluations} Jacobians")
    with capsys.disabled():
        print("\n" + "\n".join(lines))


#: The shipped Jackal fit carries the turn on the spot's resistance (issue 33, fitted by
#: calibrate on the designed manoeuvre set). On these adversarial white +-12 V inputs, whose
#: yaw rate crosses zero inside most steps where the term's radius factor turns fastest, the
#: midpoint first guesses took a little more than issue 4's 2 corrections a step; the
#: step-mean guesses (the derivative's mean along the path the targets imply:
#: analytic_model.dynamics.step_mean_inverse and Genisa's "derivative" warm start) bring both
#: fits under it (measured 1.56 with the term and 1.46 without below, seeds 0-3 1.55-1.60).
def _fits():
    from analytic_model import calibration
    from analytic_model.params import OPTIONAL_FIELDS
    shipped = calibration.default_params()
    without = dataclasses.replace(shipped, **{n: RoverParams.__dataclass_fields__[n].default
                                              for n in OPTIONAL_FIELDS})
    return {"shipped": shipped, "without-turn-term": without}


FITS = ["shipped", "without-turn-term"]


@pytest.mark.parametrize("fit", FITS)
def test_round_trip_two_corrections_with_midpoint_warm_start(fit):
    """Issue 4's round trip on the shipped (calibrated) model without its traction limit: seeded
    white random voltages within +-12 V, inverted from the model's own step-mean accelerations.
    With the derivative warm start (its mean along the path the targets imply, Genisa's
    "derivative" with MeanAcceleration) and a fresh Jacobian per correction, u_hat matches to
    1e-6 V, every step converges and the mean is at most 2 corrections. Past the limit no
    inverse can return the voltage (every voltage that keeps a side there gives the same
    accelerations): test_round_trip_through_the_traction_limit_on_the_shipped_model is that
    case, through the onboard FDI's set-valued choice."""
    import math
    p = dataclasses.replace(_fits()[fit], traction_limit_n=math.inf)
    rng = np.random.default_rng(0)
    U = rng.uniform(-12.0, 12.0, (1000, 2))
    X = simulate(f, np.zeros(6), U, 0.01, p)
    targets = MeanAcceleration().targets_from_states(X, 0.01)
    res = invert(f, p, targets, 0.01, states=X[:-1], warn=False,
                 options=GenisaOptions(warm_start="derivative", jacobian="fd", u_min=-12.0, u_max=12.0))
    assert res.nonconverged_steps == 0
    assert np.abs(res.u_hat - U).max() < 1e-6
    assert res.mean_iterations <= 2.0


@pytest.mark.parametrize("fit", FITS)
def test_round_trip_through_the_traction_limit_on_the_shipped_model(fit):
    """The same white +-12 V inputs on the shipped model with its traction limit: most steps put
    a side past it. The onboard FDI (predictor first guess, Jacobian floor, set-valued choice,
    analytic_model.saturation) reports the applied voltage on every step, to GENISA's tolerance:
    below the limit it is the unique inverse, at it the command lies in the set (the model was
    driven by it). Every step converges (none is out of reach: the model made them), in at most
    2 corrections a step on average, in both forms: the first guess starts a side near the limit
    at its edge (analytic_model.dynamics.inverse_guess; 3.86 corrections from the unlimited
    inverse alone, which leaves such a side on the clip's kink)."""
    from analytic_model.onboard import OnboardFDI
    p = _fits()[fit]
    rng = np.random.default_rng(0)
    U = rng.uniform(-12.0, 12.0, (1000, 2))
    X = simulate(f, np.zeros(6), U, 0.01, p)
    fdi = OnboardFDI(p, 0.01)
    for y, u in zip(X[:-1], U):
        fdi.step(y, u)
    cols, stats = fdi.columns(), fdi.genisa_stats()
    uh = np.column_stack([cols["uhat.left"], cols["uhat.right"]])[:-1]
    assert stats["saturated_steps"] > 500                      # the limit is crossed (877 measured)
    assert stats["nonconverged_steps"] == 0 and stats["bound_steps"] == 0
    assert np.abs(uh - U[:-1]).max() < 1e-6                    # 2.7e-10 V measured
    assert stats["mean_iterations"] <= 2.0                     # 1.78 measured
    from analytic_model import batch
    cols, stats = batch.fdi_columns(p, 0.01, X[:-1], U)        # the one-pass form
    uh = np.column_stack([cols["uhat.left"], cols["uhat.right"]])[:-1]
    assert stats["nonconverged_steps"] == 0 and stats["bound_steps"] == 0
    assert np.abs(uh - U[:-1]).max() < 1e-6                    # 1.1e-10 V measured
    assert stats["mean_iterations"] <= 2.0                     # 1.80 measured
