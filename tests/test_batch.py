"""The one-pass FDI (analytic_model.batch) against the tick-by-tick onboard form and closed forms."""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import pytest

from analytic_model import batch, calibration, f, rk4_step, simulate
from analytic_model.onboard import OnboardFDI
from analytic_model.params import OPTIONAL_FIELDS, RoverParams
from analytic_model.residuals import OUTPUT_NAMES, ParallelModel

DT = 0.01
P = calibration.default_params()
P_FREE = dataclasses.replace(P, traction_limit_n=math.inf)   # the shipped model without its limit
#: ... and without its turn term (the shipped Jackal fit carries the turn on the spot's
#: resistance, issue 33; the optional terms at their defaults: the model without them)
P_FREE_NO_TURN = dataclasses.replace(P_FREE, **{
    n: RoverParams.__dataclass_fields__[n].default for n in OPTIONAL_FIELDS})


def _tick_by_tick(Y, U):
    fdi = OnboardFDI(P, DT)
    for y, u in zip(Y, U):
        fdi.step(y, u)
    return fdi


def _log(name: str, **changes):
    from mujoco_rover import runner, scenario
    r = runner.run(scenario.bundled(name).replace(duration_s=40.0, **changes), onboard=False)
    return r.y, r.u


@pytest.fixture(scope="module")
def ideal_log():
    """40 s of paper-nominal, ideal sensors: no GENISA step is pinned at a bound."""
    return _log("paper-nominal")


@pytest.fixture(scope="module")
def mujoco_log():
    """40 s of paper-input-fault with the default sensor noise: y and commanded u."""
    return _log("paper-input-fault", noise="default", seed=5)


def test_array_tanh_matches_math_tanh():
    x = np.concatenate([np.linspace(-30, 30, 20001), [0.0, -0.0, 1e-300, -1e-12, 700.0, -1e308]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no overflow or underflow warnings
        t = batch.array_tanh(x)
    ref = np.array([math.tanh(v) for v in x])
    # exp-based form: a few ulp of 1 in absolute terms (module docstring).
    assert np.abs(t - ref).max() <= 4.5e-16
    assert np.array_equal(np.signbit(t), np.signbit(ref))


def test_parallel_model_is_the_tick_by_tick_one_bit_for_bit():
    rng = np.random.default_rng(3)
    U = rng.uniform(-12, 12, size=(3000, 2))
    y0 = [0.3, -0.01, 0.2, 1.0, -2.0, 0.5]
    pm = ParallelModel(P, DT, y0)
    X = np.array([y0] + [pm.step(u) for u in U])
    stages, end = batch.parallel_velocities(P, DT, y0[:3], U)
    # Velocities: the same float operations in the same order (the inlined copy of the model).
    assert np.array_equal(stages[0][0], X[:-1, 0]) and np.array_equal(stages[0][2], X[:-1, 2])
    assert end == tuple(X[-1, :3])
    pose = batch.dead_reckon(y0[3:], stages, DT)
    # Poses: NumPy's cos/sin against math's; equal here to the bit (measured), allowed an ulp
    # of drift per step elsewhere: 3000 steps x 1e-15 m.
    assert np.abs(pose - X[:, 3:]).max() <= 1e-11


@pytest.mark.parametrize("fit", ["shipped", "without-turn-term"])
@pytest.mark.parametrize("jacobian, max_mean", [
    # At the onboard tolerance 1e-10 m/s^2 (the criterion, at most 2, is GENISA's at its
    # default 1e-8: tests/test_genisa.py). Measured here on this adversarial input with the
    # step-mean first guess (analytic_model.dynamics.step_mean_inverse): 1.87 with "fd" and
    # 2.14 with "fd-once" on the shipped fit without its limit (the turn term's radius factor
    # bends the inverse most), 1.62 and 1.83 without the turn term: "fd" holds issue 4's 2,
    # "fd-once" (one Jacobian a step) about 0.1 of margin.
    ("fd", 2.0),
    ("fd-once", 2.25),
])
def test_genisa_steps_round_trip_on_the_model(jacobian, max_mean, fit):
    """Simulate the model without its traction limit with seeded white random voltages within
    the limits (the yaw rate crosses zero inside most steps), invert its own step-mean
    accelerations. (Past the limit the voltage is not identifiable: tests/test_saturation.py.)"""
    rng = np.random.default_rng(7)
    U = rng.uniform(-12, 12, size=(2000, 2))
    p = P_FREE if fit == "shipped" else P_FREE_NO_TURN
    X = simulate(f, [0.0] * 6, U, DT, p)
    targets = (X[1:, [0, 2]] - X[:-1, [0, 2]]) / DT
    g = batch.genisa_steps(p, DT, X[:-1, :3], targets, jacobian=jacobian)
    assert g.converged.all() and not g.hit_bound.any()   # as the streaming round trip
    assert np.abs(g.u_hat - U).max() < 1e-6               # the bound; 9e-11 V measured
    assert g.iterations.mean() <= max_mean, g.iterations.mean()


@pytest.mark.parametrize("jacobian", ["fd-once", "fd"])
def test_genisa_steps_stages_are_those_of_the_accepted_inputs(jacobian):
    """The returned stages (kept from each step's latest integration, not integrated again at
    the end) are bit for bit one RK4 step from the start at the returned inputs: on converged
    steps, on steps at the traction limit, and on steps left at a bound or not converged."""
    rng = np.random.default_rng(11)
    U = rng.uniform(-12, 12, size=(600, 2))
    X = simulate(f, [0.0] * 6, U, DT, P)                       # limited: many steps saturate
    targets = (X[1:, [0, 2]] - X[:-1, [0, 2]]) / DT
    targets[::50] = [40.0, -30.0]                              # out of reach: bound, not converged
    g = batch.genisa_steps(P, DT, X[:-1, :3], targets, jacobian=jacobian)
    assert (~g.converged).sum() >= 12 and g.hit_bound.any() and g.converged.sum() > 500
    start = [np.ascontiguousarray(X[:-1, i]) for i in range(3)]
    again = batch._rk4_body(P.coefficients, *start, g.u_hat[:, 0].copy(), g.u_hat[:, 1].copy(), DT)
    for kept, fresh in zip(g.stages, again.nu):
        for a, b in zip(kept, fresh):
            assert np.array_equal(a, b)


def test_genisa_steps_flags_an_unreachable_target():
    start = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.1]])
    targets = np.array([[50.0, 0.0], [0.0, 0.0]])  # 50 m/s^2 surge needs far more than 12 V
    g = batch.genisa_steps(P, DT, start, targets)
    assert not g.converged[0] and g.hit_bound[0]
    assert g.u_hat[0, 0] == 12.0 and g.u_hat[0, 1] == 12.0
    assert g.converged[1] and not g.hit_bound[1]


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_genisa_steps_rejects_non_finite_input(bad):
    with pytest.raises(ValueError, match="finite"):
        batch.genisa_steps(P, DT, np.array([[0.0, 0.0, bad]]), np.array([[0.0, 0.0]]))
    with pytest.raises(ValueError, match="shape|must be"):
        batch.genisa_steps(P, DT, np.zeros((3, 2)), np.zeros((3, 2)))
    with pytest.raises(ValueError, match="finite"):
        batch.fdi_columns(P, DT, np.full((4, 6), bad), np.zeros((4, 2)))
    with pytest.raises(ValueError, match="jacobian"):
        batch.genisa_steps(P, DT, np.zeros((1, 3)), np.zeros((1, 2)), jacobian="exact")


def test_one_pass_fdi_matches_the_tick_by_tick_onboard_form(mujoco_log):
    Y, U = mujoco_log
    fdi = _tick_by_tick(Y, U)
    ref, ref_stats = fdi.columns(), fdi.genisa_stats()
    cols, stats = batch.fdi_columns(P, DT, Y, U)
    assert cols.keys() == ref.keys()
    # Open-loop model and the detector's velocity predictions: identical arithmetic.
    for name in OUTPUT_NAMES:
        assert np.array_equal(cols[f"yhat_ol.{name}"], ref[f"yhat_ol.{name}"]), name
    for name in ("u", "v", "r"):
        assert np.array_equal(cols[f"yhat.{name}"], ref[f"yhat.{name}"]), name
    # GENISA: both converge to within tol = 1e-10 m/s^2 of the same targets, from different
    # first guesses and Jacobians; the input gain is about 0.7 m/s^2/V, so the estimates agree
    # to a few 1e-10 V (bound 1e-8).
    conv = ref["genisa.converged"].astype(bool) & cols["genisa.converged"].astype(bool)
    # With sensor noise the differenced velocities ask for more than the traction limit allows
    # on about one step in nine (0.885 converged, measured): those are flagged in both forms.
    assert conv[:-1].mean() > 0.85
    for side in ("left", "right"):
        d = np.abs(cols[f"uhat.{side}"] - ref[f"uhat.{side}"])[conv]
        assert np.nanmax(d) < 1e-8, (side, np.nanmax(d))
    assert np.isnan(cols["uhat.left"][-1]) and np.isnan(ref["uhat.left"][-1])
    # The same steps fail to converge (noise and contact spikes in the measured accelerations
    # past the traction limit or past 12 V), in both. There GENISA's iterates are wherever each
    # solver stopped.
    flagged = ~ref["genisa.converged"].astype(bool)
    assert np.array_equal(flagged, ~cols["genisa.converged"].astype(bool))
    assert stats["nonconverged_steps"] == ref_stats["nonconverged_steps"] == flagged.sum() > 0
    # Whether an out-of-reach step ends with an input at 12 V depends on each solver's path (the
    # chord steps past the traction limit): the counts agree to within 1 % of those steps
    # (measured: 428 and 427 of 460).
    assert abs(stats["bound_steps"] - ref_stats["bound_steps"]) <= 0.01 * flagged.sum()
    # The certificate (analytic_model.reach) reads where each solver stopped, so its counts agree
    # to the same 1 % (measured: 441 and 441 of 478); most of these steps are certified.
    assert abs(stats["out_of_reach_steps"] - ref_stats["out_of_reach_steps"]) <= 0.01 * flagged.sum()
    assert stats["out_of_reach_steps"] > 0.5 * flagged.sum()
    assert stats["steps"] == ref_stats["steps"] == len(Y) - 1
    # The stuck flags depend on the measured yaw rates and the convergence flags only: equal.
    assert np.array_equal(cols["genisa.yaw_stuck"], ref["genisa.yaw_stuck"])
    assert stats["yaw_stuck_steps"] == ref_stats["yaw_stuck_steps"] == ref["genisa.yaw_stuck"].sum() > 0
    # Flagged steps are dead-reckoned along the measured velocities in both forms (the same
    # formula), so the poses agree over the whole run to the summed tolerance (1e-7 m, 1e-8 rad
    # over 4000 steps), pinned steps and all.
    for name, bound in (("x", 1e-7), ("y", 1e-7), ("psi", 1e-8)):
        d = np.abs(cols[f"yhat.{name}"] - ref[f"yhat.{name}"]).max()
        assert d < bound, (name, d)


def test_whole_run_pose_matches_with_ideal_sensors(ideal_log):
    """Ideal sensors: the dead-reckoned pose of the two forms agrees over the whole run, each
    converged step within tol = 1e-10 m/s^2, summed over 4000 steps (bound 1e-7 m, 1e-8 rad;
    measured a few 1e-9). The steps out of reach (MuJoCo's contact transients at landing and at
    the waypoint switches ask for more than the traction limit: 29 of 4000) are flagged in both
    and dead-reckoned along the measured velocities in both."""
    Y, U = ideal_log
    ref = _tick_by_tick(Y, U).columns()
    cols, stats = batch.fdi_columns(P, DT, Y, U)
    flagged = ~ref["genisa.converged"].astype(bool)
    assert np.array_equal(flagged, ~cols["genisa.converged"].astype(bool))
    assert stats["nonconverged_steps"] == flagged.sum() < 0.02 * len(Y)
    for name, bound in (("x", 1e-7), ("y", 1e-7), ("psi", 1e-8)):
        d = np.abs(cols[f"yhat.{name}"] - ref[f"yhat.{name}"]).max()
        assert d < bound, (name, d)


def test_bad_options_are_refused():
    start, tgt = np.zeros((2, 3)), np.zeros((2, 2))
    for kwargs, match in [({"dt": 0.0}, "dt"), ({"dt": -0.01}, "dt"),
                          ({"u_limits": (12.0, -12.0)}, "u_limits"), ({"tol": 0.0}, "tol"),
                          ({"max_iter": 0}, "max_iter"), ({"fd_step": 0.0}, "fd_step")]:
        args = {"dt": DT, **kwargs}
        dt = args.pop("dt")
        with pytest.raises(ValueError, match=match):
            batch.genisa_steps(P, dt, start, tgt, **args)
    with pytest.raises(ValueError, match="must be"):
        batch.fdi_columns(P, DT, np.float64(1.0), np.zeros(2))


def test_runner_uses_the_one_pass_fdi():
    from mujoco_rover import runner, scenario
    s = scenario.bundled("paper-nominal").replace(duration_s=3.0)
    r = runner.run(s)
    cols, stats = batch.fdi_columns(P, DT, r.y, r.u, u_limits=tuple(r.ctrl_range))
    for k, v in cols.items():
        assert np.array_equal(r.extra[k], v, equal_nan=True), k
    assert r.genisa == stats


def test_one_pass_fdi_matches_the_tick_form_with_the_target_filter():
    """The field sensors (10 Hz held GNSS velocity) and the accelerometer-aided target filter
    (analytic_model.targets): the two forms get the same starts and targets to the bit, so the
    same steps converge, the inputs agree within GENISA's tolerance there (bound 1e-8 V as
    above) and the poses to the summed tolerance over the run (1e-7 m, 1e-8 rad)."""
    from mujoco_rover import runner, scenario
    s = scenario.bundled("paper-input-fault").replace(duration_s=35.0, noise="field", seed=8)
    r = runner.run(s, onboard=False)
    tf = runner.target_filter("field", DT)
    A = r.y_aux[:, :2]
    fdi = OnboardFDI(P, DT, target_filter=tf)
    for y, u, a in zip(r.y, r.u, A):
        fdi.step(y, u, a)
    ref, ref_stats = fdi.columns(), fdi.genisa_stats()
    cols, stats = batch.fdi_columns(P, DT, r.y, r.u, accel=A, target_filter=tf)
    assert np.array_equal(cols["genisa.converged"], ref["genisa.converged"])
    assert stats["nonconverged_steps"] == ref_stats["nonconverged_steps"] < 0.02 * len(r.y)
    assert np.array_equal(cols["genisa.yaw_stuck"], ref["genisa.yaw_stuck"])
    conv = ref["genisa.converged"].astype(bool)
    for side in ("left", "right"):
        d = np.abs(cols[f"uhat.{side}"] - ref[f"uhat.{side}"])[conv]
        assert np.nanmax(d) < 1e-8, (side, np.nanmax(d))
    for name, bound in (("x", 1e-7), ("y", 1e-7), ("psi", 1e-8)):
        d = np.abs(cols[f"yhat.{name}"] - ref[f"yhat.{name}"]).max()
        assert d < bound, (name, d)
    # the runner's columns are the one-pass ones with this filter
    with_fdi = runner.run(s)
    assert np.array_equal(with_fdi.extra["r_u.left"], cols["r_u.left"], equal_nan=True)
