"""The onboard FDI's rover RK4 (:func:`analytic_model.onboard.fdi.rover_rk4_step`,
:func:`~analytic_model.onboard.fdi.rover_rk4_body`) and GENISA step, the kernels of
:mod:`analytic_model.onboard.kernel` (compiled by numba where it is installed, run by CPython
with ``MUJOCO_ROVER_JIT=0`` or without numba), give the floats of the generic
:func:`analytic_model.integrate.rk4_step` and :meth:`analytic_model.genisa.Genisa.step` on the
rover model, bit for bit, so the residuals of :class:`analytic_model.onboard.OnboardFDI` are
the ones the generic integrator gives (docs/performance.md, "The onboard diagnosis in the
loop"); and the currents' tick-form test with all hypotheses in one array is the
one-at-a-time form to the bit."""

from __future__ import annotations

import dataclasses
import math
import random

import numpy as np
import pytest

from analytic_model import calibration
from analytic_model.dynamics import f as rover_f
from analytic_model.genisa import Genisa, MeanAcceleration
from analytic_model.integrate import rk4_step
from analytic_model.onboard import OnboardFDI
from analytic_model.onboard.fdi import _RoverGenisa, _pose_step, rover_rk4_body, rover_rk4_step
from analytic_model.residuals import sensor_pose_step
from mujoco_rover import runner, scenario
from mujoco_rover.faults import parse_fault_spec


def _variants():
    p = calibration.default_params()
    yield "shipped", p
    # the model without the traction limit, and with a turn on the spot's resistance (the two
    # branches of body_acceleration the shipped calibration does not take)
    yield "no-limit", dataclasses.replace(p, traction_limit_n=math.inf)
    yield "spin", dataclasses.replace(p, yaw_friction_spin_nm=0.7 * p.yaw_friction_nm)
    # the shipped fit carries the turn term: the branch without it
    yield "no-turn-term", dataclasses.replace(p, yaw_friction_spin_nm=0.0)


@pytest.mark.parametrize("name,p", list(_variants()), ids=lambda v: v if isinstance(v, str) else "")
def test_written_out_rk4_is_rk4_step_to_the_bit(name, p):
    rng = random.Random(7)
    for _ in range(3000):
        # speeds to 2 m/s, yaw rates to 3 rad/s, voltages beyond the limits (the traction limit
        # and the clip are exercised), headings over several turns
        x = [rng.uniform(-2, 2), rng.uniform(-0.3, 0.3), rng.uniform(-3, 3),
             rng.uniform(-50, 50), rng.uniform(-50, 50), rng.uniform(-20, 20)]
        u = [rng.uniform(-15, 15), rng.uniform(-15, 15)]
        want = rk4_step(rover_f, x, u, 0.01, p)
        assert rover_rk4_step(rover_f, x, u, 0.01, p) == want
        body = rover_rk4_body(rover_f, np.array(x), u, 0.01, p)
        assert body[:3] == want[:3] and body[3:] == x[3:]


def test_another_model_goes_to_rk4_step():
    p = calibration.default_params()

    def g(x, u, _p):
        return [-v for v in x]

    x = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    assert rover_rk4_step(g, x, [0.0, 0.0], 0.01, p) == rk4_step(g, x, [0.0, 0.0], 0.01, p)
    assert rover_rk4_body(g, x, [0.0, 0.0], 0.01, p) == rk4_step(g, x, [0.0, 0.0], 0.01, p)


@pytest.mark.parametrize("noise,spec", [("none", "input.left=-1@3"),
                                        ("default", "sensor.psi:dropout@3"),
                                        ("field", "motor.rr:gain=0.5@3")])
def test_onboard_fdi_columns_equal_the_generic_integrators(noise, spec):
    """The whole residual generator, fast path (the written-out RK4 and GENISA step) against
    the generic :class:`Genisa` and ``rk4_step`` everywhere (the open-loop model and every
    GENISA integration): the same columns and statistics to the bit."""
    s = scenario.bundled("paper-nominal").replace(duration_s=8.0, noise=noise, seed=3,
                                                  faults=(parse_fault_spec(spec),))
    r = runner.run(s)
    dt = s.control_period_s
    p = calibration.default_params()
    tf = runner.target_filter(noise, dt)
    fast = OnboardFDI(p, dt, tuple(float(v) for v in r.ctrl_range), target_filter=tf)
    slow = OnboardFDI(p, dt, tuple(float(v) for v in r.ctrl_range), target_filter=tf)
    assert fast._step is rover_rk4_step
    assert fast.genisa.integrator is (rover_rk4_step if tf is None else rover_rk4_body)
    assert type(fast.genisa) is _RoverGenisa and fast.genisa._fast
    slow._step = rk4_step
    assert fast._pose_step is not sensor_pose_step
    slow._pose_step = sensor_pose_step          # the pose along the measured velocities
    # the generic GENISA object, set up as rover_genisa sets it up, with the generic RK4
    g = fast.genisa
    slow.genisa = Genisa(g.f, g.params, g.dt, output=MeanAcceleration(indices=(0, 2)),
                         options=g.options, integrator=rk4_step, first_guess=g._predictor,
                         jacobian_floor=[[c[0] for c, _ in g._floor], [c[1] for c, _ in g._floor]])
    for k in range(len(r.t)):
        fast.step(r.y[k], r.u[k], r.y_aux[k, :2])
        slow.step(r.y[k], r.u[k], r.y_aux[k, :2])
    a, b = fast.columns(), slow.columns()
    assert a.keys() == b.keys()
    for key in a:
        assert np.array_equal(a[key], b[key], equal_nan=True), key
    assert fast.genisa_stats() == slow.genisa_stats()


def test_the_currents_alarm_reads_only_its_windows():
    """The currents' tick-form test (:class:`analytic_model.detect.motors.AlarmStream`) reads
    the last ``jmax + 1`` running sums at each block, not the whole log's: past ``jmax`` blocks
    (20 s) its alarm is still the one-pass one on the same log."""
    from analytic_model.detect import motors
    from mujoco_rover import output
    fault = parse_fault_spec("motor.rr:gain=0.5@28")
    s = scenario.bundled("paper-nominal").replace(duration_s=32.0, noise="default", seed=11,
                                                  faults=(fault,))
    r = runner.run(s)
    od = output.replay_onboard(r, close=False)
    stream = od._motors
    v = motors.isolate_extra(od.log()[2], od.log()[1], od.params)
    assert v is not None and v.alarm_s is not None
    assert od.currents_alarm_s == v.alarm_s
    # the alarm came after more blocks than the windows span: the shifted indices were used
    assert (od.currents_alarm_s - 5.0) / motors.BLOCK_S > stream.jmax + 1


@pytest.mark.parametrize("noise,spec", [("default", "input.right=1@9"), ("field", "motor.rl:open@9")])
def test_the_currents_test_of_all_hypotheses_at_once_is_detect_to_the_bit(noise, spec):
    """The currents' tick form with every hypothesis in one array
    (:class:`analytic_model.detect.motors.AlarmStream`: its block terms ``_terms_all``, its
    running sums, :meth:`~analytic_model.detect.motors.AlarmStream.best_last`) is the
    one-hypothesis-at-a-time form to the bit: the running sums of :func:`~analytic_model.detect.
    motors._terms`' terms added as floats, and :func:`~analytic_model.detect.motors._detect`'s
    largest GLR on them at that block, at every block of a run, before
    and after a fault, past the windows' span (the fault at 9 s, the run 30 s: 100 blocks, jmax
    80), with two sense presets (the fixed hypothesis of an open motor among them)."""
    from analytic_model.detect import motors
    s = scenario.bundled("paper-nominal").replace(duration_s=30.0, noise=noise, seed=11,
                                                  faults=(parse_fault_spec(spec),))
    r = runner.run(s, onboard=False)
    p = calibration.default_params()
    st = motors.AlarmStream(p, s.control_period_s, noise)
    U, W, I = r.u, r.y_aux[:, 2:], r.y_current
    H = len(motors.HYPOTHESES)
    ref_sums = [[[0.0], [0.0], [0.0]] for _ in range(H)]     # _terms' sums, added as floats
    seen = 0
    for k in range(len(r.t)):
        if not st.is_block_end(k):
            continue
        a = k - st.n
        st.block(float(r.t[k]), U[a:k + 1], W[a:k + 1], I[a:k + 1])
        b = motors._blocks(p, st.sense, st.n, U[a:k + 1], W[a:k + 1], I[a:k + 1], 1)
        for sh, acd in zip(ref_sums, motors._terms(p, st.sense, st.dt, st.n, b)):
            for cs, x in zip(sh, acd):
                cs.append(cs[-1] + float(x[0]))
        assert st._sums[:st.blocks + 1].tolist() == \
            [[[sh[i][j] for i in range(3)] for sh in ref_sums] for j in range(st.blocks + 1)], k
        if st.blocks < 2:
            continue
        sums = [tuple(st._sums[:st.blocks + 1, h, i].tolist() for i in range(3))
                for h in range(len(motors.HYPOTHESES))]
        lo = max(0, st.blocks - st.jmax)
        ref, _ = motors._detect([tuple(np.array(x[lo:]) for x in sh) for sh in sums],
                                np.array([st.blocks - 1 - lo]), st.jmax)
        assert st.best_last() == ref[0], (k, st.best_last(), ref[0])
        seen += 1
    assert seen > st.jmax + 10 and st.alarm_s is not None


@pytest.mark.parametrize("name,p", list(_variants()), ids=lambda v: v if isinstance(v, str) else "")
def test_written_out_genisa_step_is_genisa_step_to_the_bit(name, p):
    """Random starts and targets, reachable and not (pinned at the voltage bounds, at the
    traction limit, non-converged): every result, end state and counter equal."""
    from analytic_model.genisa import GenisaOptions
    from analytic_model.onboard.fdi import rover_genisa
    opts = GenisaOptions(u_min=-12.0, u_max=12.0, tol=1e-10)
    for integ in (rover_rk4_step, rover_rk4_body):
        fast = rover_genisa(p, 0.01, opts, rover_f, integ)
        assert fast._fast
        slow = Genisa(rover_f, p, 0.01, output=MeanAcceleration(indices=(0, 2)), options=opts,
                      integrator=rk4_step, first_guess=fast._predictor,
                      jacobian_floor=[[c[0] for c, _ in fast._floor],
                                      [c[1] for c, _ in fast._floor]])
        rng = random.Random(11)
        flags = set()
        for _ in range(1500):
            x = [rng.uniform(-2, 2), rng.uniform(-0.3, 0.3), rng.uniform(-3, 3),
                 rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-4, 4)]
            tgt = [rng.uniform(-1, 1) * rng.choice((1.0, 10.0, 200.0)),
                   rng.uniform(-1, 1) * rng.choice((1.0, 10.0, 200.0))]
            a, b = fast.step(x, tgt), slow.step(x, tgt)
            assert a == b, (x, tgt, a, b)
            assert fast.x_next[:3] == slow.x_next[:3]
            if integ is rover_rk4_step:
                assert fast.x_next == slow.x_next
            flags.add((a.converged, a.hit_bound))
        assert (fast.steps, fast.nonconverged_steps, fast.bound_steps,
                fast.jacobian_evaluations) == (slow.steps, slow.nonconverged_steps,
                                               slow.bound_steps, slow.jacobian_evaluations)
        # both outcomes were met: converged steps and steps pinned or stopped at a bound
        assert (True, False) in flags and any(not c for c, _ in flags), flags
    with pytest.raises(ValueError, match="2 finite numbers"):
        fast.step([0.0] * 6, [math.nan, 0.0])


@pytest.mark.parametrize("name,p", list(_variants()), ids=lambda v: v if isinstance(v, str) else "")
def test_the_kernels_first_guess_is_inverse_guess_to_the_bit(name, p):
    """The kernel's first guess (:func:`analytic_model.onboard.kernel.guess`) is
    :func:`analytic_model.dynamics.inverse_guess` (the step-mean inverse,
    :func:`~analytic_model.dynamics.step_mean_inverse`, then the edge start near the limit) on
    random starts and targets, small and past the traction limit, both signs of zero included:
    the same floats, compiled or not."""
    from analytic_model.dynamics import NEAR_LIMIT_N, inverse_guess
    from analytic_model.onboard import kernel
    k = p.coefficients
    c = kernel.coefficients(p)
    rng = random.Random(13)
    edge = 0
    for i in range(4000):
        su, sv, sr = rng.uniform(-2, 2), rng.uniform(-0.3, 0.3), rng.uniform(-3, 3)
        if i % 50 == 0:
            su, sr = (-0.0, 0.0) if i % 100 else (0.0, -0.0)
        t_u = rng.uniform(-1, 1) * rng.choice((1.0, 10.0, 200.0))
        t_r = rng.uniform(-1, 1) * rng.choice((1.0, 10.0, 200.0))
        want = inverse_guess(su, sv, sr, t_u, t_r, 0.01, k)
        got = kernel.guess(c, k.volt_surge, k.volt_yaw, NEAR_LIMIT_N, su, sv, sr, t_u, t_r, 0.01)
        assert tuple(got) == tuple(want), (su, sv, sr, t_u, t_r, got, want)
        free = kernel.guess(c, k.volt_surge, k.volt_yaw, math.inf, su, sv, sr, t_u, t_r, 0.01)
        edge += tuple(free) != tuple(got)
    # the edge start was taken on some steps exactly where the model has a limit
    assert (edge > 100) == (k.traction_limit != math.inf), edge


def test_the_compiled_kernels_are_the_interpreted_ones_to_the_bit():
    """Where numba compiles the kernels (a dependency), the compiled GENISA step and RK4
    give the floats CPython gives running the same source (``py_func``), on random states,
    targets and voltages (reachable and not, past the traction limit, pinned at the bounds).
    The interpreted ones are a fresh copy of the module, never compiled (a compiled kernel's
    ``py_func`` would call the compiled ones it calls)."""
    import importlib.util
    from analytic_model.onboard import kernel
    p = calibration.default_params()
    c = kernel.coefficients(p)
    if not kernel.COMPILED:
        pytest.skip("numba is not installed (or MUJOCO_ROVER_JIT=0): the kernels run in CPython")
    spec = importlib.util.spec_from_file_location("kernel_interpreted", kernel.__file__)
    plain = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(plain)          # load() never called: plain Python functions
    c_py = tuple(float(v) for v in p.coefficients)
    k = p.coefficients
    fmin = 1e-6 * (k.volt_surge ** 2 + k.volt_yaw ** 2)
    rng = random.Random(5)
    for i in range(2000):
        x = [rng.uniform(-2, 2), rng.uniform(-0.3, 0.3), rng.uniform(-3, 3),
             rng.uniform(-50, 50), rng.uniform(-50, 50), rng.uniform(-20, 20)]
        u = [rng.uniform(-15, 15), rng.uniform(-15, 15)]
        assert kernel.full_step(c, *x, *u, 0.01) == plain.full_step(c_py, *x, *u, 0.01)
        tg = [rng.uniform(-1, 1) * rng.choice((1.0, 10.0, 200.0)),
              rng.uniform(-1, 1) * rng.choice((1.0, 10.0, 200.0))]
        args = (k.volt_surge, k.volt_yaw, 5.5, *x, *tg, 0.01, -12.0, -12.0, 12.0, 12.0, 1e-10,
                20, 1.0, 1e-6, fmin, 1e-20, bool(i % 2))
        a, b = kernel.genisa_step(c, *args), plain.genisa_step(c_py, *args)
        assert all(p_ == q or (p_ != p_ and q != q) for p_, q in zip(a, b)), (x, tg, a, b)
    assert not plain.COMPILED and type(plain.genisa_step).__name__ == "function"


def test_the_pose_kernel_is_sensor_pose_step_to_the_bit():
    """The pose along the measured velocities by the kernel (compiled where numba is
    installed) is :func:`analytic_model.residuals.sensor_pose_step`, on random poses over
    several turns and velocities."""
    rng = random.Random(3)
    for _ in range(3000):
        pose = [rng.uniform(-50, 50), rng.uniform(-50, 50), rng.uniform(-20, 20)]
        y0 = [rng.uniform(-2, 2), rng.uniform(-0.3, 0.3), rng.uniform(-3, 3)]
        y1 = [rng.uniform(-2, 2), rng.uniform(-0.3, 0.3), rng.uniform(-3, 3)]
        assert _pose_step(pose, y0, y1, 0.01) == sensor_pose_step(pose, y0, y1, 0.01)
