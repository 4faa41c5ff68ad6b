"""The online adaptation (analytic_model/adapt.py): its estimators on data whose answer is known,
its bounds, its causality, the nominal model it reduces to, and the runner's and the onboard
object's use of it (``[adapt] enabled``)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from analytic_model import adapt, batch, calibration

P = calibration.default_params()
DT = 0.01


def _log(n=3000, seed=0, gentle=False):
    """A synthetic log: surge speed, yaw rate and heading of a rover weaving at about 1 m/s
    (``gentle``: at half the yaw rate, below the detector's sharp-turn 0.4 rad/s throughout)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * DT
    u = 1.0 + 0.3 * np.sin(0.7 * t)
    r = (0.5 if gentle else 1.0) * (0.5 * np.sin(0.31 * t) + 0.2 * np.sin(1.3 * t))
    psi = np.concatenate(([0.0], np.cumsum(r[:-1]) * DT))
    Y = np.zeros((n, 6))
    Y[:, 0], Y[:, 2], Y[:, 5] = u, r, psi
    return t, Y, rng


def _grade(Y, fx):
    ge = adapt.GradeEstimator(DT, adapt.AdaptSettings())
    out = np.array([ge.step(Y[k], fx[k]) for k in range(len(Y))])
    return out[:, 0], out[:, 1]


def test_rls_recovers_a_linear_law_and_holds_its_bounds():
    rng = np.random.default_rng(1)
    rls = adapt.RLS([100.0, 100.0, 100.0], (-5.0, -0.5, -5.0), (5.0, 0.5, 5.0), 1.0 - 1e-3)
    for _ in range(3000):
        phi = (1.0, rng.normal(), rng.normal())
        rls.update(phi, 2.0 + 3.0 * phi[1] + 0.01 * rng.normal())
    # the second is held at its bound 0.5 (its true value 3.0 is outside); the first, free,
    # stays the intercept (phi[1] has mean 0, so the bound does not bias it beyond noise)
    assert rls.theta[1] == 0.5
    assert rls.theta[0] == pytest.approx(2.0, abs=0.2)
    assert all(rls.P[i][i] <= rls.P0[i] for i in range(3))


def test_rls_without_the_bound_finds_both():
    rng = np.random.default_rng(2)
    rls = adapt.RLS([100.0, 100.0, 100.0], (-5.0, -5.0, -5.0), (5.0, 5.0, 5.0), 1.0 - 1e-3)
    for _ in range(3000):
        phi = (1.0, rng.normal(), rng.normal())
        rls.update(phi, 2.0 + 3.0 * phi[1] - 1.0 * phi[2] + 0.01 * rng.normal())
    # noise 0.01 on ~1000 effective samples: the LS error is ~0.0003; 0.01 is 30 of them
    assert rls.theta == pytest.approx([2.0, 3.0, -1.0], abs=0.01)


def test_grade_estimator_finds_a_uniform_slope_from_the_accelerometer():
    """Specific force = kinematic acceleration + g sin(theta) cos(psi - az) + bias: the
    estimator's along-heading grade converges to it; velocity noise as the default preset."""
    t, Y, rng = _log(6000)
    g_slope = adapt.G * math.sin(math.radians(6.0))
    az = math.radians(40.0)
    true_grade = g_slope * np.cos(Y[:, 5] - az)
    kin = np.r_[0.0, np.diff(Y[:, 0]) / DT]          # row k: mean over step k - 1
    fx = kin + np.r_[0.0, true_grade[:-1]] + 0.05    # the grade at the step's start heading
    Yn = Y.copy()
    Yn[:, 0] += rng.normal(0.0, 0.02, len(t))        # the default preset's speed noise
    grade, bias = _grade(Yn, fx)
    late = slice(3000, None)
    # row k is the estimate over step k - 1 from the ticks before k; 0.05 m/s^2: the noise over
    # the 10 s memory is ~0.003 m/s^2 (AdaptSettings docstring), the rest the heading's change
    # within a step and the forgetting's lag in the turns
    assert np.max(np.abs(grade[late] - true_grade[:-1][late.start - 1:])) < 0.05
    assert np.median(bias[late]) == pytest.approx(0.05, abs=0.02)


def test_grade_estimator_is_bounded():
    t, Y, _ = _log(2000)
    grade, bias = _grade(Y, np.full(len(t), 50.0))   # past any slope
    s = adapt.AdaptSettings()
    assert np.all(np.abs(bias) <= 3 * s.bias_sigma + 1e-12)
    assert np.all(np.abs(grade) <= math.sqrt(2) * s.grade_max + 1e-12)


def _columns(Y, U):
    cols, _ = batch.fdi_columns(P, DT, Y, U)
    return cols


def test_with_zero_residuals_the_adapted_parallel_model_is_the_nominal_one():
    """Fed input residuals of exactly 0 the estimates stay at the nominal model and the adapted
    model's velocities equal the shipped parallel model's (the same RK4 on the same
    body_acceleration: to rounding)."""
    t, Y, _ = _log(1500)
    U = np.column_stack([4.0 + np.sin(t), 4.0 + np.cos(0.5 * t)])
    cols = _columns(Y, U)
    zero = dict(cols)
    zero["r_u.left"] = np.zeros(len(t))
    zero["r_u.right"] = np.zeros(len(t))
    out = adapt.adapt_columns(P, DT, Y, U, None, zero)
    for c in ("u", "v", "r"):
        # 1e-12: RK4 sums the same terms; the adapted model divides by ratios of exactly 1
        assert np.max(np.abs(out[f"yhat.{c}"] - cols[f"yhat.{c}"])) < 1e-12
        assert np.max(np.abs(out[f"r_y.{c}"] - cols[f"r_y.{c}"])) < 1e-12
    assert np.max(np.abs(out["est.dv_left"][:-1])) == 0.0
    assert out["est.mass_ratio"][-2] == 1.0
    assert np.isnan(out["est.mass_ratio"][-1])       # the last row: no input residual yet


def test_a_payload_shows_as_a_mass_ratio():
    """Input residuals that a 40 % heavier rover leaves, r_c = -(rho - 1) a / (2 vs), are read
    back as est.mass_ratio 1.4, and the adapted residual loses them."""
    t, Y, rng = _log(4000)
    U = np.column_stack([4.0 + 0.5 * np.sin(t), 4.0 + 0.5 * np.sin(t)])
    cols = _columns(Y, U)
    a = np.r_[np.diff(Y[:, 0]) / DT, np.nan]       # row k: step k
    vs = P.coefficients.volt_surge
    noise = rng.normal(0, 0.01, len(t))
    rc = -(0.4) * a / (2 * vs) + noise
    cols = dict(cols)
    cols["r_u.left"] = rc.copy()
    cols["r_u.right"] = rc.copy()
    out = adapt.adapt_columns(P, DT, Y, U, None, cols)
    assert out["est.mass_ratio"][-2] == pytest.approx(1.4, abs=0.05)   # 0.01 V noise: 1 %
    late = slice(2000, -1)
    # what the adapted residual keeps of the payload's signal (the noise cannot go): the
    # correction reads 1 s means, so it lags the 0.7 rad/s weave by 0.5 s: a third of it
    left = out["r_u.left"][late] - noise[late]
    assert np.std(left) < 0.5 * np.std(rc[late] - noise[late])


def test_a_step_is_not_learned_past_the_gate():
    """A 1 V step on one input residual (a design-size input fault) stays in the adapted
    residual: the innovation gate keeps it out of the estimates (at least 0.8 V of it over the
    4.5 s after the step; what passes is the prediction spread's division)."""
    t, Y, rng = _log(4000)
    U = np.column_stack([4.0 + 0.5 * np.sin(t), 4.0 + 0.5 * np.sin(t)])
    cols = dict(_columns(Y, U))
    step = np.where(t >= 25.0, 1.0, 0.0)
    cols["r_u.left"] = step + rng.normal(0, 0.02, len(t))
    cols["r_u.right"] = rng.normal(0, 0.02, len(t))
    out = adapt.adapt_columns(P, DT, Y, U, None, cols)
    after = (t >= 25.5) & (t < 29.5)
    assert np.mean(out["r_u.left"][after]) > 0.8
    assert abs(out["est.mass_ratio"][2990] - out["est.mass_ratio"][2450]) < 0.05


@pytest.mark.parametrize("settings", [None, adapt.AdaptSettings(
    output_spread=(0.0076, 0.0092), noise_floor=(0.02, 0.001, 0.001, 0.001))],
    ids=["defaults", "noise-floors"])
def test_the_adaptation_is_causal(settings):
    """Every output row of a log cut at tick k equals the whole log's (the one-pass form is the
    tick form run over the log: the same object, so equal to the bit), the noise level's
    scaling included."""
    t, Y, rng = _log(2000, gentle=settings is not None)
    U = np.column_stack([4.0 + np.sin(t), 4.0 + np.cos(0.5 * t)])
    acc = np.column_stack([np.r_[0.0, np.diff(Y[:, 0]) / DT] + 0.3, np.zeros(len(t))])
    wander = np.repeat(rng.normal(0, 0.3, len(t) // 50 + 1), 50)[:len(t)]

    def run(n):
        cols = _columns(Y[:n], U[:n])
        cols["r_u.left"] = cols["r_u.left"] + 0.2 * np.sin(t[:n]) + wander[:n]
        return adapt.adapt_columns(P, DT, Y[:n], U[:n], acc[:n], cols, settings)
    full = run(2000)
    if settings is not None:      # the scaling is exercised before the later cut
        assert np.nanmax(full["est.noise_r_u"][:1500]) > 1.0
    for n in (300, 1501):
        cut = run(n)
        for c in ("yhat.u", "yhat.r", "r_y.v", "est.mass_ratio", "est.turn_nm",
                  "est.grade_mps2", "est.noise_r_u", "est.noise_r_y_u", "est.noise_r_y_v"):
            assert np.array_equal(cut[c][:n - 1], full[c][:n - 1], equal_nan=True), c
        # the input-residual rows up to n - 2 (row n - 1 needs y_n, NaN in the cut)
        assert np.array_equal(cut["r_u.left"][:n - 1], full["r_u.left"][:n - 1])


@pytest.mark.parametrize("settings", [None, adapt.AdaptSettings(
    output_spread=(0.0076, 0.0092), noise_floor=(0.02, 0.001, 0.001, 0.001))],
    ids=["defaults", "noise-floors"])
def test_the_tick_form_is_the_one_pass(settings):
    """Adaptation.step fed tick by tick (as the onboard object feeds it) gives adapt_columns'
    rows to the bit, with the noise level's scaling too (floors low enough that it scales)."""
    t, Y, rng = _log(1600, seed=6, gentle=settings is not None)
    U = np.column_stack([4.0 + np.sin(t), 4.0 + np.cos(0.5 * t)])
    acc = np.column_stack([rng.normal(0.2, 0.1, len(t)), np.zeros(len(t))])
    cols = _columns(Y, U)
    wander = np.repeat(rng.normal(0, 0.3, len(t) // 50 + 1), 50)[:len(t)]
    cols["r_u.right"] = cols["r_u.right"] + 0.1 * np.cos(t) + wander
    full = adapt.adapt_columns(P, DT, Y, U, acc, cols, settings)
    if settings is not None:      # the scaling is exercised, on the input and the outputs
        assert np.nanmax(full["est.noise_r_u"]) > 1.0
        assert np.nanmax(full["est.noise_r_y_u"]) > 1.0
    ad = adapt.Adaptation(P, DT, settings)
    ok = (cols["genisa.converged"] == 1.0) & (cols["genisa.saturated"] == 0.0)
    stuck = cols["genisa.yaw_stuck"] == 1.0
    for k in range(len(t)):
        ry = [cols[f"r_y.{c}"][k] for c in ("u", "v", "r", "x", "y", "psi")]
        row = None if k == 0 else (cols["r_u.left"][k - 1], cols["r_u.right"][k - 1], ok[k - 1],
                                   stuck[k - 1])
        out, ru = ad.step(Y[k].tolist(), acc[k, 0], None if k == 0 else U[k - 1].tolist(), ry, row)
        assert out[:3] == [full[f"r_y.{c}"][k] for c in ("u", "v", "r")]
        if ru is not None:
            assert ru == (full["r_u.left"][k - 1], full["r_u.right"][k - 1])


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match="memory_s"):
        adapt.AdaptSettings(memory_s=0.0)
    with pytest.raises(ValueError, match="mass_ratio"):
        adapt.AdaptSettings(mass_ratio=(1.2, 2.0))


def test_adapt_never_imports_mujoco():
    import ast
    import inspect
    tree = ast.parse(inspect.getsource(adapt))
    names = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, (ast.Import,))
             for a in n.names}
    names |= {n.module.split(".")[0] for n in ast.walk(tree)
              if isinstance(n, ast.ImportFrom) and n.module}
    assert "mujoco" not in names and "mujoco_rover" not in names


def test_learning_starts_with_the_detectors_warmup():
    from analytic_model import evaluation
    assert adapt.AdaptSettings().learn_after_s == evaluation.WARMUP_S


def test_the_target_filters_grade_states_follow_a_slope_the_bias_state_cannot():
    """A rover weaving on a 6 degree slope: with the gradient states the filter's speed stays
    within the velocity noise of the truth; with the bias state alone it runs off (the failure
    docs/conditions.md measured on slopes)."""
    from analytic_model import targets
    from mujoco_rover import runner
    t, Y, rng = _log(6000, seed=3)
    g_along = adapt.G * math.sin(math.radians(6.0)) * np.cos(Y[:, 5] - math.radians(30.0))
    kin = np.r_[0.0, np.diff(Y[:, 0]) / DT]
    acc = np.column_stack([kin + np.r_[0.0, g_along[:-1]], np.zeros(len(t))])
    truth = Y[:, 0].copy()
    Yn = Y.copy()
    Yn[:, 0] += rng.normal(0.0, 0.02, len(t))
    tf = runner.target_filter("default", DT, adapt=True)
    assert tf.grade_sigma0 > 0 and runner.target_filter("default", DT).grade_sigma0 == 0
    with_grade, _ = targets.estimate(Yn, acc, DT, tf)
    without, _ = targets.estimate(Yn, acc, DT, dataclasses.replace(tf, grade_sigma0=0.0))
    late = slice(1000, None)
    # 0.02 m/s: the velocity sensor's own sigma (the filter's speed is better than one sample)
    assert np.max(np.abs(with_grade[late, 0] - truth[late])) < 0.02
    assert np.max(np.abs(without[late, 0] - truth[late])) > 0.1


def test_the_grade_filter_tick_form_equals_the_log_form():
    from analytic_model import targets
    from mujoco_rover import runner
    t, Y, rng = _log(800, seed=4)
    acc = np.column_stack([rng.normal(0.3, 0.1, len(t)), np.zeros(len(t))])
    tf = runner.target_filter("field", DT, adapt=True)
    NU, TG = targets.estimate(Y, acc, DT, tf)
    est = targets.TargetEstimator(DT, tf)
    for k in range(len(t)):
        est.step(Y[k], acc[k])
        if k:
            assert est.start[0] == NU[k - 1, 0] and est.target[0] == TG[k - 1, 0]


@pytest.mark.parametrize("noise", ["none", "default"])
def test_the_runner_estimates_the_grade_of_the_hill(noise):
    """hill-climb (6 degrees, uphill along +x) with [adapt] enabled: est.grade_mps2 is gravity
    along the heading, g sin 6 deg cos(psi) with psi the true heading, and the detector's 1 s
    means of the adapted residuals are well below those of the same run without the
    adaptation."""
    from analytic_model.signals import trailing_mean
    from mujoco_rover import runner, scenario
    s = scenario.bundled("hill-climb").replace(duration_s=30.0, noise=noise, seed=5)
    r = runner.run(s.replace(adapt=True))
    plain = runner.run(s)
    assert np.array_equal(r.x, plain.x)        # the adaptation is onboard: the run is the same
    assert "est.grade_mps2" not in plain.extra
    truth = adapt.G * math.sin(math.radians(6.0)) * np.cos(r.x[:, 5])
    late = slice(1500, -1)
    err = r.extra["est.grade_mps2"][late] - truth[late]
    # 0.05 m/s^2 (0.3 degree): the default preset's velocity noise over the 10 s memory and the
    # lag in the serpentine's turns
    assert np.max(np.abs(err)) < 0.05 and abs(np.median(err)) < 0.01
    for c in ("r_u.left", "r_u.right", "r_y.u"):
        adapted = np.mean(np.abs(trailing_mean(r.extra[c], 100)[late]))
        unadapted = np.mean(np.abs(trailing_mean(plain.extra[c], 100)[late]))
        assert adapted < 0.5 * unadapted, (c, adapted, unadapted)


def test_the_onboard_object_adapts_as_the_one_pass_does():
    """run --adapt --onboard-stream: the onboard object, fed tick by tick, adapts its residuals
    as the runner's one pass does, and its verdict is diagnosis.json's."""
    from mujoco_rover import output, runner, scenario
    s = scenario.bundled("hill-climb").replace(duration_s=25.0, noise="default", seed=7,
                                              adapt=True)
    r = runner.run(s, onboard_stream=True)
    od = r.onboard_stream
    cols, _, _ = od.log()
    conv = r.extra["genisa.converged"][:-1] == 1.0
    # GENISA's tick and one-pass forms agree within its tolerance where both converged
    # (analytic_model.onboard.fdi), and the adaptation learns from those input residuals, so
    # its estimates, and through them the adapted model, follow them as closely: 1e-6 (V, m/s,
    # rad/s) against a measured 1.4e-11 at most on hill-climb with none, default and field
    for c in ("u", "v", "r"):
        assert np.nanmax(np.abs(cols[f"r_y.{c}"] - r.extra[f"r_y.{c}"])) < 1e-6, c
    for c in ("r_u.left", "r_u.right"):
        d = np.abs(cols[c][:-1] - r.extra[c][:-1])[conv]
        assert np.nanmax(d) < 1e-6, c
    with runner_calibration(s):
        assert output.stream_mismatch(od, output.diagnose(r)) is None


def runner_calibration(s):
    from mujoco_rover.rovers import calibration_context
    return calibration_context(s.rover)


def test_the_adapt_key_and_flag():
    from mujoco_rover import scenario
    s = scenario.from_toml_text("[adapt]\nenabled = true\n", "x")
    assert s.adapt and s.to_dict()["adapt"] == {"enabled": True}
    assert "adapt" not in scenario.from_toml_text("", "x").to_dict()
    with pytest.raises(scenario.ScenarioError, match="adapt.enabled must be true or false"):
        scenario.from_toml_text("[adapt]\nenabled = 1\n", "x")
    with pytest.raises(scenario.ScenarioError, match="adapt"):
        scenario.from_toml_text("[adapt]\non = true\n", "x")
    # the line of the adapt table's own key, not the fdir table's before it
    with pytest.raises(scenario.ScenarioError, match=r"got 2 \(line 4\)"):
        scenario.from_toml_text("[fdir]\nenabled = true\n[adapt]\nenabled = 2\n", "x")


def test_the_estimates_are_the_last_columns_and_the_log_bound_holds():
    """With the adaptation timeseries.csv has every column of the run without it in its place,
    then the fourteen est.* columns, within LOG_COLUMNS; with FDIR it is refused (one line)."""
    from mujoco_rover import runner, scenario
    s = scenario.bundled("paper-nominal").replace(duration_s=1.0, noise="default")
    names_on, table = runner.run(s.replace(adapt=True)).columns()
    names_off, _ = runner.run(s).columns()
    assert names_on == names_off + list(adapt.ESTIMATE_COLUMNS)
    assert len(names_on) <= scenario.LOG_COLUMNS
    assert np.all(np.isfinite(table[5:-5, names_on.index("est.mass_ratio")]))
    with pytest.raises(scenario.ScenarioError, match="not supported"):
        s.replace(adapt=True, fdir=True)


def test_a_dropout_stays_as_long_as_it_is():
    """A channel that reports nothing for a few ticks leaves the adapted residuals NaN on those
    ticks only (and the steps that read them): the estimators read its last valid value."""
    t, Y, rng = _log(3000, seed=10)
    U = np.column_stack([4.0 + np.sin(t), 4.0 + np.cos(0.5 * t)])
    A = np.column_stack([np.r_[0.0, np.diff(Y[:, 0]) / DT], np.zeros(len(t))])
    base = adapt.adapt_columns(P, DT, Y, U, A, _columns(Y, U))
    for ch, name in ((0, "u"), (5, "psi")):
        Yd = Y.copy()
        Yd[1500:1503, ch] = np.nan
        cols = _columns(Yd, U)
        out = adapt.adapt_columns(P, DT, Yd, U, A, cols)
        for c in ("r_y.u", "r_y.v", "r_y.r", "r_u.left"):
            extra = np.isnan(out[c]) & ~np.isnan(cols[c])
            assert not extra.any(), (name, c, int(extra.sum()))
        assert np.isfinite(out["yhat.u"]).all()
        assert np.isfinite(base["r_y.u"][1600:]).all()


def test_an_unlearned_direction_weighs_the_output_residual_down():
    """Before the estimates have learned anything, the adapted model's yaw-rate residual in a
    turn is divided by sqrt(1 + gain^2 var / spread^2) (Adaptation): with the designed spread
    set, r_y.r in the first turn is smaller than without it, and once the turns have told the
    estimates (late in the log) the two agree closely."""
    t, Y, rng = _log(6000, seed=8)
    U = np.column_stack([4.0 + np.sin(t), 4.0 + np.cos(0.5 * t)])
    cols = dict(_columns(Y, U))
    cols["r_u.left"] = rng.normal(0, 0.03, len(t))
    cols["r_u.right"] = rng.normal(0, 0.03, len(t))
    plain = adapt.adapt_columns(P, DT, Y, U, None, cols)
    weighed = adapt.adapt_columns(P, DT, Y, U, None, cols,
                                  adapt.AdaptSettings(output_spread=(0.0076, 0.0092)))
    early = slice(500, 700)       # 5 to 7 s: learning has just started
    late = slice(5000, 5999)
    ratio_early = np.abs(weighed["r_y.r"][early]).mean() / np.abs(plain["r_y.r"][early]).mean()
    ratio_late = np.abs(weighed["r_y.r"][late]).mean() / np.abs(plain["r_y.r"][late]).mean()
    assert ratio_early < 0.5 and ratio_late > ratio_early
    assert np.array_equal(weighed["r_y.v"], plain["r_y.v"])      # sway: not weighed
    assert np.array_equal(weighed["r_u.left"], plain["r_u.left"], equal_nan=True)  # own weight


def test_stuck_steps_hold_the_turning_correction():
    """On steps GENISA found yaw-stuck the residual is stiction's hold of the last turning
    steps' (analytic_model.stiction), so the differential correction there is the mean of those
    steps' corrections, and a stuck step teaches the turning resistance nothing."""
    t, Y, rng = _log(3000, seed=9)
    U = np.column_stack([4.0 + np.sin(t), 4.0 + np.cos(0.5 * t)])
    cols = dict(_columns(Y, U))
    cols["genisa.yaw_stuck"] = np.ones(len(t))
    cols["r_u.left"] = np.full(len(t), 0.3)
    cols["r_u.right"] = np.full(len(t), -0.3)
    out = adapt.adapt_columns(P, DT, Y, U, None, cols)
    assert out["est.turn_nm"][-2] == pytest.approx(P.yaw_friction_nm, abs=1e-12)
    assert np.all(out["est.dv_left"][:-1] == out["est.dv_right"][:-1])   # no differential
    cols["genisa.yaw_stuck"] = np.zeros(len(t))
    moved = adapt.adapt_columns(P, DT, Y, U, None, cols)
    assert abs(moved["est.turn_nm"][-2] - P.yaw_friction_nm) > 0.1
    # turning until 20 s, then stuck: the stuck rows carry the last HOLD_S's mean correction
    from analytic_model.stiction import HOLD_S
    k = 2000
    cols["genisa.yaw_stuck"] = (np.arange(len(t)) >= k).astype(float)
    held = adapt.adapt_columns(P, DT, Y, U, None, cols)
    d = 0.5 * (held["est.dv_right"] - held["est.dv_left"])
    n = int(round(HOLD_S / DT))
    assert d[k + 50] == pytest.approx(np.mean(d[k - n:k]), rel=1e-9)


def test_the_output_spreads_come_from_the_design():
    from analytic_model.evaluation import CONTEXTS
    from mujoco_rover import onboard_inputs, scenario
    s = scenario.bundled("paper-nominal").replace(noise="field")
    _, norm = calibration.detector_design("field")
    i = CONTEXTS.index("straight")
    assert onboard_inputs.adapt_settings(s).output_spread == (norm.spread["r_y.u"][i],
                                                             norm.spread["r_y.r"][i])
    with pytest.raises(ValueError, match="output_spread"):
        adapt.AdaptSettings(output_spread=(-1.0, 0.0))


def test_a_campaign_spec_adapts_every_run():
    """A spec's adapt = true runs every scenario with [adapt] enabled (in the hash); without
    the key the spec and its hash are as they were; a non-boolean is one clear line."""
    from mujoco_rover.campaign import spec
    text = 'name = "a"\nscenarios = ["paper-nominal"]\nduration_s = 5.0\nnoise = ["none"]\nseeds = [1]\n'
    plain = spec.from_toml_text(text)
    on = spec.from_toml_text(text + "adapt = true\n")
    off = spec.from_toml_text(text + "adapt = false\n")
    assert all(s.adapt for _, s in on.scenarios) and not any(s.adapt for _, s in plain.scenarios)
    assert spec.scenario_for(on, on.runs[0]).adapt
    assert on.hash != plain.hash and off.hash == plain.hash
    with pytest.raises(spec.SpecError, match="adapt must be true or false"):
        spec.from_toml_text(text + 'adapt = "yes"\n')


# ----------------------------------------------------------------------------- the noise level

def test_the_noise_level_reads_the_spread_of_independent_means():
    """Fed means that are independent a window apart (white Gaussian values, spread 0.2), the
    level is 0.2: the median of |m_k - m_k-n| is 0.6745 sqrt(2) spreads. Tolerance: with 2500
    changes in the window the sample median's relative standard error is 1 / (2 f(0.674) 0.674
    sqrt(2500)) = 2.3 % (f the half-normal density at its median, 0.636): 10 % is over 4 of
    them."""
    rng = np.random.default_rng(3)
    lv = adapt.NoiseLevel(n=100, window=2500, stride=10)
    for x in rng.normal(0.0, 0.2, 100 + 2500 * 10):
        lv.step(x)
    assert lv.level == pytest.approx(0.2, rel=0.10)
    assert lv.excess(0.1) == pytest.approx((lv.level / 0.1) ** 2)
    assert lv.excess(0.5) == 1.0 and lv.excess(0.0) == 1.0   # below its floor, or no floor
    assert adapt.NoiseLevel(10, 10, 1).excess(0.1) == 1.0    # no level yet
    with pytest.raises(ValueError, match="NoiseLevel"):
        adapt.NoiseLevel(0, 10, 1)


@pytest.mark.parametrize("seed", [1, 2, 3, 4, 5])
def test_a_step_moves_the_noise_level_by_at_most_its_windows_share(seed):
    """A step in the residual changes its 1 s mean's 1 s changes for 2 n - 1 ticks (the mean
    ramps over n ticks, then its lagged copy does), so at most ceil((2 n - 1) / stride) of the
    median's samples: the level with the step never exceeds the clean level's order statistic
    that many ranks above the median (the step itself, 20 spreads, is as large as a
    design-size input fault against the default 0.05 V)."""
    rng = np.random.default_rng(seed)
    n, stride, window = 100, 10, 100
    x = rng.normal(0.0, 0.05, 6000)
    step = np.where(np.arange(6000) >= 3000, 1.0, 0.0)
    mean = lambda v: np.array([v[max(0, k - n + 1):k + 1].mean() for k in range(len(v))])  # noqa: E731
    clean = adapt.NoiseLevel(n, window, stride, min_count=1)
    faulty = adapt.NoiseLevel(n, window, stride, min_count=1)
    m0, m1 = mean(x), mean(x + step)
    shift = -(-(2 * n - 1) // stride)
    for k in range(len(x)):
        a, b = clean.step(m0[k]), faulty.step(m1[k])
        if k >= 3000 and b == b:
            srt = clean._sorted
            bound = srt[min(len(srt) - 1, len(srt) // 2 + shift)] / adapt.NoiseLevel._SCALE
            assert b <= bound * (1 + 1e-12)
    assert faulty.level == pytest.approx(clean.level, rel=1e-12)   # once it has left the window


def test_the_noise_level_scales_rough_residuals_and_leaves_flat_ones():
    """With the floors set, input residuals whose 1 s means wander as on rough ground (a
    random sequence of 0.5 V held for 0.5 s each, ten times the floor of 0.05 V) are divided
    down to about the floor's level (est.noise_r_u about 10, the adapted residual's 1 s mean
    spread within a factor of 2.5 of the floor: the wander is not Gaussian, and its 1 s
    changes read the level as 1 / 0.954 of the means' spread for independent 0.5 s holds
    averaged over 1 s), while residuals at the floor's own level are left as they were
    without the floors, to the bit, and est.noise_* stays 1."""
    t, Y, rng = _log(6000, seed=11, gentle=True)
    U = np.column_stack([4.0 + np.sin(t), 4.0 + np.cos(0.5 * t)])
    cols = dict(_columns(Y, U))
    quiet = dict(cols)
    quiet["r_u.left"] = rng.normal(0, 0.01, len(t))
    quiet["r_u.right"] = rng.normal(0, 0.01, len(t))
    floors = adapt.AdaptSettings(noise_floor=(0.05, 0.0, 0.0, 0.0))
    plain = adapt.adapt_columns(P, DT, Y, U, None, quiet)
    scaled = adapt.adapt_columns(P, DT, Y, U, None, quiet, floors)
    assert np.array_equal(plain["r_u.left"], scaled["r_u.left"], equal_nan=True)
    assert np.all(scaled["est.noise_r_u"][:-1] == 1.0)
    rough = dict(cols)
    hold = np.repeat(rng.normal(0, 0.5, len(t) // 50 + 1), 50)[:len(t)]
    rough["r_u.left"] = hold + rng.normal(0, 0.01, len(t))
    rough["r_u.right"] = hold + rng.normal(0, 0.01, len(t))
    out = adapt.adapt_columns(P, DT, Y, U, None, rough, floors)
    late = slice(2000, -1)
    assert np.median(out["est.noise_r_u"][late]) > 4.0
    m = np.convolve(out["r_u.left"][late], np.ones(100) / 100, mode="valid")
    raw = np.convolve(rough["r_u.left"][late], np.ones(100) / 100, mode="valid")
    assert np.std(m) < 2.5 * 0.05 and np.std(m) < 0.3 * np.std(raw)


def test_the_noise_floors_come_from_the_judged_contexts():
    from analytic_model.evaluation import CONTEXTS, HELD_CONTEXTS
    from mujoco_rover import onboard_inputs, scenario
    assert adapt.JUDGED_CONTEXTS == tuple(c for c in CONTEXTS if c not in HELD_CONTEXTS)
    s = scenario.bundled("paper-nominal").replace(noise="default")
    _, norm = calibration.detector_design("default")
    j = [CONTEXTS.index(c) for c in adapt.JUDGED_CONTEXTS]
    nf = onboard_inputs.adapt_settings(s).noise_floor
    assert nf[0] == max(norm.spread[n][i] for n in ("r_u.left", "r_u.right") for i in j)
    for k, name in ((1, "r_y.u"), (2, "r_y.v"), (3, "r_y.r")):
        assert nf[k] == max(norm.spread[name][i] for i in j), name
    with pytest.raises(ValueError, match="noise_floor"):
        adapt.AdaptSettings(noise_floor=(0.1, -1.0, 0.0, 0.0))


def test_the_rls_covariance_stays_symmetric_and_positive_over_a_long_run():
    """The grade RLS's forgetting (lambda = 0.999) multiplies any antisymmetric part of P by
    1 / lambda per update: kept by construction at 0, P stays symmetric to the bit and positive
    definite over 20 min of 100 Hz updates with weak excitation (a heading that wanders, the
    grade estimator's regressor), and the estimates stay on the law (the bias 0.1 and the
    gradient (0.2, -0.3), 0.01 noise: within 0.02). Unsymmetrised, the rounding's asymmetry grew
    by e^(t / 10 s) and broke P after about 6 min of a run (benchmarks/studies/
    grade_rls_long_run.py)."""
    s = adapt.AdaptSettings()
    ge = adapt.GradeEstimator(DT, s)
    rls = ge.rls
    rng = np.random.default_rng(12)
    psi = np.cumsum(rng.normal(0, 0.01, 120_000))
    for k in range(120_000):
        phi = (1.0, math.cos(psi[k]), math.sin(psi[k]))
        rls.update(phi, 0.1 + 0.2 * phi[1] - 0.3 * phi[2] + rng.normal(0, 0.01))
        if k % 20_000 == 0 or k == 119_999:
            P = np.array(rls.P)
            assert np.array_equal(P, P.T), k
            assert np.linalg.eigvalsh(P).min() > 0.0, k
    assert rls.theta == pytest.approx([0.1, 0.2, -0.3], abs=0.02)


def test_on_the_designed_ground_the_noise_level_scales_nothing():
    """On flat ground with `default` sensors (paper-nominal, the serpentine whose five turns
    peak at 0.63 rad/s) no est.noise_* factor leaves 1: the levels take no change from the
    start from rest nor from the held sharp turns, whose mismatch no floor covers (taken, the
    turns raised r_y.v's to 1.31 and the start's r_u's to 43)."""
    import warnings

    from mujoco_rover import runner, scenario
    s = scenario.bundled("paper-nominal").replace(noise="default", adapt=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        r = runner.run(s)
    for c in ("est.noise_r_u", "est.noise_r_y_u", "est.noise_r_y_v", "est.noise_r_y_r"):
        v = np.asarray(r.extra[c], dtype=float)
        assert np.all(v[np.isfinite(v)] == 1.0), (c, np.nanmax(v))


def test_a_gap_in_the_noise_level_reads_no_change_across_it():
    """After ticks the level does not take (a held turn, a stuck or missing row), its next
    change spans taken ticks only: a jump of the mean across the gap adds no change, and the
    first new change comes a full lag after the gap."""
    lv = adapt.NoiseLevel(n=10, window=5, stride=1, min_count=1)
    for _ in range(30):
        lv.step(0.0)
    assert lv.level == 0.0
    lv.gap()
    for k in range(10):                 # the lag refills: no change is read yet
        lv.step(5.0)
        assert lv._fifo[-1] == 0.0, k
    lv.step(5.0)                        # a change over ticks after the gap: 0 again
    assert list(lv._fifo)[-1] == 0.0 and lv.level == 0.0
