"""The onboard FDI's compiled tick (:func:`analytic_model.onboard.kernel.fdi_tick`, taken by
:meth:`analytic_model.onboard.OnboardFDI.step` after the first tick where every part is the
kernels'): the floats of the parts it folds (GENISA's step, the drift-bounded pose, the
saturation's first-stage test, :func:`analytic_model.saturation.difference_band`, the parallel
model's RK4 step), bit for bit, compiled or not; and the whole residual generator with it is the
one without it on measurements that take every branch (saturated, stuck, unconverged, missing)."""

from __future__ import annotations

import dataclasses
import importlib.util
import math
import random

import numpy as np
import pytest

from analytic_model import calibration, saturation
from analytic_model.onboard import OnboardFDI, kernel
from analytic_model.onboard.fdi import _pose_step
from analytic_model.residuals import sensor_pose_step
from analytic_model.targets import TargetFilter

DT = 0.01


def _params():
    p = calibration.default_params()
    yield "shipped", p
    # a low traction limit: the band touched and the first stage at the limit on many steps
    yield "low-limit", dataclasses.replace(p, traction_limit_n=0.3 * p.traction_limit_n)
    yield "spin", dataclasses.replace(p, yaw_friction_spin_nm=0.7 * p.yaw_friction_nm)


@pytest.mark.parametrize("name,p", list(_params()), ids=lambda v: v if isinstance(v, str) else "")
def test_the_band_kernel_is_difference_band_to_the_bit(name, p):
    """:func:`kernel._band_of` against :func:`analytic_model.saturation.difference_band` on the
    stages of :func:`~analytic_model.saturation.step_stages`: None where it is touched, else
    the same two floats, on random starts and voltages (inside and past the limit)."""
    c = kernel.coefficients(p)
    rng = random.Random(17)
    seen = set()
    for _ in range(3000):
        start = [rng.uniform(-2, 2), rng.uniform(-0.3, 0.3), rng.uniform(-3, 3)]
        u = (rng.uniform(-12, 12), rng.uniform(-12, 12))
        want = saturation.difference_band(p, u, saturation.step_stages(p, start, u, DT))
        touched, lo, hi = kernel._band_of(c, saturation.BAND_N, *start, *u, DT)
        assert touched == (want is None), (start, u, want)
        if want is not None:
            assert (lo, hi) == want, (start, u, want, lo, hi)
        seen.add(touched)
    assert seen == {True, False}


def _measurements(seed: int, n: int, p) -> tuple[list, list, list]:
    """A random drive: velocities as random walks with jumps (steps past the traction limit:
    saturated and unconverged ones), stretches of a still yaw rate (stuck steps), the pose
    integrated from them, a few dropouts (NaN), the commands random walks too."""
    rng = random.Random(seed)
    su, sv, sr, x, y, psi = 0.3, 0.0, 0.0, 0.0, 0.0, 0.0
    vl, vr = 2.0, 2.0
    Y, U, A = [], [], []
    for k in range(n):
        if k % 400 < 120:               # a straight stretch: the gyro within the stiction band
            sr = rng.uniform(-1, 1) * 0.5 * p.friction_smoothing_radps
        else:
            sr += rng.gauss(0, 0.02)
        su += rng.gauss(0, 0.01) + (rng.choice((-1, 1)) * 0.2 if rng.random() < 0.01 else 0.0)
        sv = 0.9 * sv + rng.gauss(0, 0.002)
        psi += DT * sr
        x += DT * (math.cos(psi) * su - math.sin(psi) * sv)
        y += DT * (math.sin(psi) * su + math.cos(psi) * sv)
        row = [su, sv, sr, x, y, psi]
        if 0 < k and rng.random() < 0.003:
            row[rng.randrange(6)] = math.nan
        vl = min(max(vl + rng.gauss(0, 0.1), -12.0), 12.0)
        vr = min(max(vr + rng.gauss(0, 0.1), -12.0), 12.0)
        Y.append(np.array(row))
        U.append(np.array([vl, vr]))
        A.append(np.array([rng.gauss(0, 0.5), rng.gauss(0, 0.1)]))
    return Y, U, A


@pytest.mark.parametrize("name,p", list(_params()), ids=lambda v: v if isinstance(v, str) else "")
@pytest.mark.parametrize("filtered", [False, True], ids=["differenced", "target-filter"])
def test_the_compiled_tick_is_the_parts_tick_to_the_bit(name, p, filtered):
    """:class:`OnboardFDI` with its compiled tick against the same object taking the parts one
    call at a time (its pose step swapped for the generic one before the first tick: the
    compiled tick is not taken): the same columns, statistics, GENISA counters and state, on
    measurements that saturate, stick, leave steps unconverged and drop channels."""
    tf = TargetFilter(accel_sigma=0.05, velocity_sigma=0.02) if filtered else None
    fast = OnboardFDI(p, DT, (-12.0, 12.0), target_filter=tf)
    slow = OnboardFDI(p, DT, (-12.0, 12.0), target_filter=tf)
    slow._pose_step = sensor_pose_step
    Y, U, A = _measurements(5, 2400, p)
    for yk, uk, ak in zip(Y, U, A):
        fast.step(yk, uk, ak)
        slow.step(yk, uk, ak)
        (ra, sa), (rb, sb) = fast.latest(), slow.latest()
        assert np.array_equal(ra, rb, equal_nan=True)
        assert (sa is None) == (sb is None) and (sa is None or np.array_equal(
            np.array(sa, dtype=float), np.array(sb, dtype=float), equal_nan=True))
    assert fast._fused is not None and slow._fused is None
    a, b = fast.columns(), slow.columns()
    assert a.keys() == b.keys()
    for key in a:
        assert np.array_equal(a[key], b[key], equal_nan=True), key
    st = fast.genisa_stats()
    assert st == slow.genisa_stats()
    for attr in ("steps", "nonconverged_steps", "bound_steps", "jacobian_evaluations", "x_next",
                 "u_prev", "_u_prev2", "_jac"):
        assert getattr(fast.genisa, attr) == getattr(slow.genisa, attr), attr
    assert fast._gen.pose == slow._gen.pose and fast._parallel.x_hat == slow._parallel.x_hat
    assert list(fast.stiction._hist) == list(slow.stiction._hist)
    # every branch was taken: stuck, saturated (a side at the limit at the first stage) and
    # unconverged steps, missing channels
    assert st["yaw_stuck_steps"] > 0 and st["saturated_steps"] > 0 and \
        st["nonconverged_steps"] > 0 and fast._missing, st


def test_the_compiled_tick_is_the_interpreted_one_to_the_bit():
    """Where numba compiles the kernels, :func:`kernel.fdi_tick` gives the floats CPython gives
    running the same source (a fresh copy of the module, never compiled), on random starts,
    poses, targets (reachable and not), yaw rates in and out of the stiction band, both pose
    forms and a traction limit low enough to reach it; and its band kernel alone."""
    p = dataclasses.replace(calibration.default_params(),
                            traction_limit_n=0.5 * calibration.default_params().traction_limit_n)
    c = kernel.coefficients(p)
    if not kernel.COMPILED:
        pytest.skip("numba is not installed (or MUJOCO_ROVER_JIT=0): the kernels run in CPython")
    spec = importlib.util.spec_from_file_location("kernel_interpreted_tick", kernel.__file__)
    plain = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(plain)          # load() never called: plain Python functions
    c_py = tuple(float(v) for v in p.coefficients)
    k = p.coefficients
    fmin = 1e-6 * (k.volt_surge ** 2 + k.volt_yaw ** 2)
    rng = random.Random(23)
    bands = set()
    for i in range(2000):
        s = [rng.uniform(-2, 2), rng.uniform(-0.3, 0.3), rng.uniform(-3, 3)]
        pose = [rng.uniform(-50, 50), rng.uniform(-50, 50), rng.uniform(-20, 20)]
        tg = [rng.uniform(-1, 1) * rng.choice((1.0, 10.0, 200.0)),
              rng.uniform(-1, 1) * rng.choice((1.0, 10.0, 200.0))]
        ab = [rng.uniform(-2, 2) for _ in range(6)]
        r0, r1 = (rng.uniform(-0.03, 0.03) for _ in range(2))
        x = [*s, *pose]
        v = [rng.uniform(-15, 15), rng.uniform(-15, 15)]
        consts = kernel.tick_constants(k.volt_surge, k.volt_yaw, 5.5, DT, -12.0, -12.0, 12.0,
                                       12.0, 1e-10, 20, 1.0, 1e-6, fmin, 1e-20, bool(i % 2),
                                       bool(i % 3 == 0), True, saturation.BAND_N, 0.02)
        args = (*s, *pose, *tg, *ab, r0, r1, *x, *v)
        a = kernel.fdi_tick(c, consts, *args)
        b = plain.fdi_tick(c_py, tuple(consts.tolist()), *args)
        assert len(a) == len(b) == 31
        assert all(p_ == q or (p_ != p_ and q != q) for p_, q in zip(a, b)), (args, a, b)
        bands.add(a[22])
    assert bands >= {0, 2}, bands          # the band formed, and not (a touched band is rare
    touched = set()                         # here: the band kernel alone, both outcomes)
    for _ in range(2000):
        s = [rng.uniform(-2, 2), rng.uniform(-0.3, 0.3), rng.uniform(-3, 3)]
        u = (rng.uniform(-12, 12), rng.uniform(-12, 12))
        a = kernel._band_of(c, saturation.BAND_N, *s, *u, DT)
        b = plain._band_of(c_py, saturation.BAND_N, *s, *u, DT)
        assert a[0] == b[0] and (a[0] or a[1:] == b[1:]), (s, u, a, b)
        touched.add(a[0])
    assert touched == {True, False}
    assert not plain.COMPILED and type(plain.fdi_tick).__name__ == "function"
    # the pose kernel the tick calls is the one OnboardFDI's pose step uses
    assert _pose_step([1.0, 2.0, 0.3], [0.5, 0.0, 0.1], [0.6, 0.0, 0.2], DT) == \
        list(plain.pose_step(1.0, 2.0, 0.3, 0.5, 0.0, 0.1, 0.6, 0.0, 0.2, DT))


def test_held_at_reads_the_detections_held_flags_as_they_are_advanced():
    """:meth:`analytic_model.onboard.OnboardDiagnosis.held_at` (FDIR's clock on the held
    residuals) is the held log's row at every tick of a run with sharp turns, None before the
    frame holding it is advanced and outside the log, at every tick as it is fed."""
    from mujoco_rover import output, runner, scenario
    s = scenario.bundled("paper-nominal").replace(duration_s=12.0, noise="default", seed=2)
    r = runner.run(s)
    seen = set()

    def check(k, od, _events):
        v = od._held_log.view()[:, 0]
        for j in (-1, 0, k - 30, k - 1, k, k + 1, len(v) - 1, len(v)):
            want = bool(v[j]) if 0 <= j < len(v) else None
            assert od.held_at(j) is want, (k, j)
            seen.add(want)

    output.replay_onboard(r, on_tick=check, close=False)
    assert seen == {None, True, False}
