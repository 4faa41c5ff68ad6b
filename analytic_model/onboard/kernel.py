"""The onboard model's per-tick arithmetic on plain floats: one RK4 step of the rover model,
GENISA's step and the pose step along the measured velocities, compiled by numba (a dependency of
the package; ``MUJOCO_ROVER_JIT=0`` or numba missing: run by CPython as written).

:class:`analytic_model.onboard.OnboardFDI` integrates the model five to six times a tick (the
open-loop model's step; GENISA's first guess, its two finite differences and its corrections),
which was most of the onboard chain's cost in CPython (docs/performance.md, "The onboard
diagnosis in the loop"). Frames of NumPy arrays do not pay at the 0.25 s cadence (NumPy's
per-call overhead on 25-element arrays: ``benchmarks/studies/onboard_frames.py``); a compiled
scalar step does (``benchmarks/studies/onboard_compiled.py``: GENISA's step 12 times cheaper).

One source for both: each function below is plain Python on floats and tuples, which numba
compiles without fast-math (so LLVM contracts no multiply-add: the same IEEE operations in the
same order, and ``math.tanh``, ``math.cos``, ``math.sin`` are the C library's in both). The
floats are those of the generic :func:`analytic_model.integrate.rk4_step` with
:func:`analytic_model.dynamics.f` and of :meth:`analytic_model.genisa.Genisa.step` as
:func:`analytic_model.onboard.fdi.rover_genisa` sets it up (and of
:func:`analytic_model.residuals.sensor_pose_step`), bit for bit, compiled or not
(tests/test_onboard_speed.py, tests/test_onboard_tick.py); :func:`out_of_reach` flags the steps
:func:`analytic_model.reach.beyond_limit` flags (tests/test_reach.py). ``MUJOCO_ROVER_JIT=0`` in the environment runs them in CPython
even where numba is installed; :data:`COMPILED` says which. The kernels are compiled when first
needed (:func:`load`, from :func:`coefficients`): about 5 s of CPU once (with
:func:`fdi_tick`; ``NUMBA_CACHE_DIR=$(mktemp -d) python benchmarks/tools/onboard_stream.py
--quick``), then loaded from numba's cache in about 0.2 s per process, and numba's import
about 0.5 s (``benchmarks/studies/onboard_compiled.py``).

:func:`fdi_tick` is the onboard FDI's usual tick in one call (GENISA's step, the pose, the
traction limit's first-stage test, the stiction's band, the parallel model's step): one
boundary crossing instead of three, and the band's RK4 stages compiled instead of integrated
by the generic :func:`analytic_model.saturation.step_stages` in CPython.

:func:`accel` and :func:`guess` restate :func:`analytic_model.dynamics.body_acceleration` and
:func:`analytic_model.dynamics.inverse_guess` on floats: those take their ``tanh`` and clip as
arguments (to run on arrays too), which numba does not compile; the tests hold the kernels to
the generic integrator and GENISA, so a change of the model that is not carried here fails
them.

``c`` is :attr:`analytic_model.params.RoverParams.coefficients` (a tuple of 23 floats), in
the order :func:`analytic_model.dynamics.body_acceleration` unpacks it. Numbers only: this
module never imports mujoco.
"""

from __future__ import annotations

import math
import os

__all__ = ["COMPILED", "load", "coefficients", "accel", "body_step", "full_step", "guess",
           "genisa_step", "out_of_reach", "pose_step", "fdi_tick", "tick_constants"]


#: Whether the kernels are compiled (known after :func:`load`, which :func:`coefficients` calls).
COMPILED = False
_LOADED = False
#: The kernels, in the order they call each other (a compiled one calls compiled ones).
_KERNELS = ("accel", "_stages", "body_step", "full_step", "_drift", "guess", "_maxabs",
            "genisa_step", "_ranges", "out_of_reach", "pose_step", "_band_of", "fdi_tick")


def load() -> bool:
    """Compile the kernels with numba where it is installed (once; numba is imported only
    here, so a run that never steps the onboard object never imports it); returns
    :data:`COMPILED`. ``MUJOCO_ROVER_JIT=0``: leave them to CPython."""
    global COMPILED, _LOADED
    if _LOADED:
        return COMPILED
    _LOADED = True
    COMPILED = compile_in(globals(), _KERNELS)
    return COMPILED


def compile_in(g: dict, names) -> bool:
    """Compile the functions ``names`` of the module namespace ``g`` with numba, in place
    (this module's and :mod:`.kernel_frames`'); False, leaving them to CPython, under
    ``MUJOCO_ROVER_JIT=0`` or without numba (a trimmed install: the same code runs)."""
    if os.environ.get("MUJOCO_ROVER_JIT", "1") == "0":
        return False
    try:
        import numba
    except ImportError:
        return False
    for name in names:          # compiled at the first call, then cached beside the module
        try:
            g[name] = numba.njit(cache=True)(g[name])
        except RuntimeError:    # no writable cache (a read-only install): compiled per process
            g[name] = numba.njit(g[name])
    return True


_COEFFICIENTS: dict = {}


def coefficients(p):
    """``p.coefficients`` as the kernels take them: a float64 array where they are compiled
    (numba unboxes an array fastest), a tuple of floats where CPython runs them (it unpacks a
    tuple fastest); one per parameter set, kept."""
    got = _COEFFICIENTS.get(id(p))
    if got is None or got[0] is not p:
        load()
        vals = tuple(float(v) for v in p.coefficients)
        if COMPILED:
            import numpy as np
            vals = np.array(vals)
        if len(_COEFFICIENTS) > 64:     # a campaign's many parameter sets: keep a few
            _COEFFICIENTS.clear()
        got = _COEFFICIENTS[id(p)] = (p, vals)
    return got[1]


def accel(c, su, sv, sr, v_l, v_r):
    """``nu_dot`` of the rover model: :func:`analytic_model.dynamics.body_acceleration` with its
    scalar clip and ``math.tanh``, the same operations."""
    (kv, kd, _a, kdh, cap, im, arm, d_u, d_r, _b, _c, _d, c_v, _e, x_u, f_u, f_v, f_r, ie_v,
     ie_r, f_s, ir0, e2) = c
    back, turn = kd * su, kdh * sr
    fl = kv * v_l - back + turn
    fl = cap if fl > cap else (-cap if fl < -cap else fl)
    fr = kv * v_r - back - turn
    fr = cap if fr > cap else (-cap if fr < -cap else fr)
    if f_s:
        r2, w = sr * sr, su * ir0
        yaw = (f_r + f_s * r2 / (r2 + w * w + e2)) * math.tanh(sr * ie_r)
    else:
        yaw = f_r * math.tanh(sr * ie_r)
    return (im * (fl + fr) - d_u * su + x_u * sv * sr - f_u * math.tanh(su * ie_v),
            -su * sr - c_v * sv - f_v * math.tanh(sv * ie_v),
            arm * (fr - fl) - d_r * sr - yaw)


def _stages(c, x0, x1, x2, v_l, v_r, dt):
    """The body velocities at RK4's four stages and the accelerations there, as
    :func:`analytic_model.integrate.rk4_step` forms them."""
    h2 = 0.5 * dt
    a0, a1, a2 = accel(c, x0, x1, x2, v_l, v_r)
    u2, v2, r2 = x0 + h2 * a0, x1 + h2 * a1, x2 + h2 * a2
    b0, b1, b2 = accel(c, u2, v2, r2, v_l, v_r)
    u3, v3, r3 = x0 + h2 * b0, x1 + h2 * b1, x2 + h2 * b2
    c0, c1, c2 = accel(c, u3, v3, r3, v_l, v_r)
    u4, v4, r4 = x0 + dt * c0, x1 + dt * c1, x2 + dt * c2
    d0, d1, d2 = accel(c, u4, v4, r4, v_l, v_r)
    return (a0, a1, a2, u2, v2, r2, b0, b1, b2, u3, v3, r3, c0, c1, c2, u4, v4, r4, d0, d1, d2)


def body_step(c, x0, x1, x2, v_l, v_r, dt):
    """The body velocities ``(u, v, r)`` after one RK4 step (the pose does not enter them)."""
    (a0, a1, a2, _u2, _v2, _r2, b0, b1, b2, _u3, _v3, _r3, c0, c1, c2, _u4, _v4, _r4, d0, d1,
     d2) = _stages(c, x0, x1, x2, v_l, v_r, dt)
    h6 = dt / 6.0
    return (x0 + h6 * (a0 + 2.0 * (b0 + c0) + d0), x1 + h6 * (a1 + 2.0 * (b1 + c1) + d1),
            x2 + h6 * (a2 + 2.0 * (b2 + c2) + d2))


def full_step(c, x0, x1, x2, x3, x4, x5, v_l, v_r, dt):
    """The six states after one RK4 step: the body rows and the kinematic ones
    (``eta_dot = J(psi) nu`` at each stage)."""
    (a0, a1, a2, u2, v2, r2, b0, b1, b2, u3, v3, r3, c0, c1, c2, u4, v4, r4, d0, d1,
     d2) = _stages(c, x0, x1, x2, v_l, v_r, dt)
    h2, h6 = 0.5 * dt, dt / 6.0
    co, si = math.cos(x5), math.sin(x5)
    a3, a4 = co * x0 - si * x1, si * x0 + co * x1
    p2 = x5 + h2 * x2
    co, si = math.cos(p2), math.sin(p2)
    b3, b4 = co * u2 - si * v2, si * u2 + co * v2
    p3 = x5 + h2 * r2
    co, si = math.cos(p3), math.sin(p3)
    c3, c4 = co * u3 - si * v3, si * u3 + co * v3
    p4 = x5 + dt * r3
    co, si = math.cos(p4), math.sin(p4)
    d3, d4 = co * u4 - si * v4, si * u4 + co * v4
    return (x0 + h6 * (a0 + 2.0 * (b0 + c0) + d0), x1 + h6 * (a1 + 2.0 * (b1 + c1) + d1),
            x2 + h6 * (a2 + 2.0 * (b2 + c2) + d2), x3 + h6 * (a3 + 2.0 * (b3 + c3) + d3),
            x4 + h6 * (a4 + 2.0 * (b4 + c4) + d4), x5 + h6 * (x2 + 2.0 * (r2 + r3) + r4))


#: The 2-point Gauss nodes' offset from the step's middle, as a fraction of the step:
#: :data:`analytic_model.dynamics._GAUSS`, the same float (``math.sqrt`` is correctly rounded).
_GAUSS = 0.5 / math.sqrt(3.0)


def _drift(c, su, sv, sr, z):
    """The surge and yaw rows of :func:`accel` at the voltages ``z`` without the traction
    limit's clip: :func:`analytic_model.dynamics.body_acceleration` with its ``_no_clip``, as
    :func:`analytic_model.dynamics.step_mean_inverse` calls it (``z`` its ``0.0 * su``), the
    same operations."""
    (kv, kd, _a, kdh, _cap, im, arm, d_u, d_r, _b, _c, _d, _c_v, _e, x_u, f_u, _f_v, f_r, ie_v,
     ie_r, f_s, ir0, e2) = c
    back, turn = kd * su, kdh * sr
    f_left = kv * z - back + turn
    f_right = kv * z - back - turn
    if f_s:
        r2, w = sr * sr, su * ir0
        yaw = (f_r + f_s * r2 / (r2 + w * w + e2)) * math.tanh(sr * ie_r)
    else:
        yaw = f_r * math.tanh(sr * ie_r)
    return (im * (f_left + f_right) - d_u * su + x_u * sv * sr - f_u * math.tanh(su * ie_v),
            arm * (f_right - f_left) - d_r * sr - yaw)


def guess(c, vs, vy, near_n, su, sv, sr, t_u, t_r, dt):
    """GENISA's first guess for the rover, :func:`analytic_model.dynamics.inverse_guess`: the
    step-mean inverse (:func:`analytic_model.dynamics.step_mean_inverse`: the drift, without
    the clip and at 0 V, averaged over the 2-point Gauss nodes about the step's mean state along
    the path the targets imply, the sway at its own rate), then a side near the limit started
    at its edge. ``vs``, ``vy``: ``volt_surge``, ``volt_yaw``; ``near_n``:
    :data:`analytic_model.dynamics.NEAR_LIMIT_N`."""
    (kv, kd, _a, kdh, cap, _im, _arm, _d_u, _d_r, _b, _c, s_drag, c_v, y_drag, _x_u, _f_u, f_v,
     _f_r, ie_v, _ie_r, _f_s, _ir0, _e2) = c
    cc = dt * dt / 12.0
    mu = su + 0.5 * dt * t_u + cc * s_drag * t_u
    mr = sr + 0.5 * dt * t_r + cc * y_drag * t_r
    t_v = -su * sr - c_v * sv - f_v * math.tanh(sv * ie_v)
    mv = sv + 0.5 * dt * t_v
    g = _GAUSS * dt
    z = 0.0 * su
    a0, a2 = _drift(c, mu - g * t_u, mv - g * t_v, mr - g * t_r, z)
    b0, b2 = _drift(c, mu + g * t_u, mv + g * t_v, mr + g * t_r, z)
    common = (t_u - 0.5 * (a0 + b0)) / vs
    differential = (t_r - 0.5 * (a2 + b2)) / vy
    v_l, v_r = 0.5 * (common - differential), 0.5 * (common + differential)
    if cap == math.inf:
        return v_l, v_r
    near = cap - near_n
    if near <= 0.0:
        return v_l, v_r
    u1, r1 = su + dt * t_u, sr + dt * t_r
    um, rm = su + 0.5 * dt * t_u, sr + 0.5 * dt * t_r
    q0, qm, q1 = kd * su - kdh * sr, kd * um - kdh * rm, kd * u1 - kdh * r1
    d = kv * v_l - qm
    if d >= near:
        v_l = max(cap + q0, cap + q1) / kv
    elif d <= -near:
        v_l = min(q0 - cap, q1 - cap) / kv
    q0, qm, q1 = kd * su + kdh * sr, kd * um + kdh * rm, kd * u1 + kdh * r1
    d = kv * v_r - qm
    if d >= near:
        v_r = max(cap + q0, cap + q1) / kv
    elif d <= -near:
        v_r = min(q0 - cap, q1 - cap) / kv
    return v_l, v_r


def _maxabs(e0, e1):
    """``max(|e0|, |e1|)``, NaN if ``e0`` is NaN (Genisa's ``_maxabs_2``)."""
    a, b = abs(e0), abs(e1)
    return a if (a > b or a != a) else b


def genisa_step(c, vs, vy, near_n, x0, x1, x2, x3, x4, x5, t0, t1, dt, lo0, lo1, hi0, hi1, tol,
                max_iter, damping, h, fmin, min_sq, full):
    """One GENISA step as :meth:`analytic_model.genisa.Genisa.step` runs it for
    :func:`analytic_model.onboard.fdi.rover_genisa`'s set-up: the first guess (:func:`guess`,
    clipped to the bounds, unflagged), a fresh forward-difference Jacobian, Newton corrections
    clipped to the bounds with Broyden's secant update after each (skipped for a correction
    shorter than ``sqrt(min_sq)``) and the Jacobian floor (a column whose squared norm is below
    ``fmin`` replaced by the unlimited model's ``(vs, -vy)``, ``(vs, vy)``); targets the
    step-mean surge and yaw accelerations ``t0``, ``t1``.

    Returns ``(u_l, u_r, iterations, error, converged, hit_bound, jacobian_evaluations, has_jac,
    j00, j01, j10, j11, x_next...)``: the six states after the accepted step (``full``: its pose
    integrated too; else the pose passed through, as
    :func:`analytic_model.onboard.fdi.rover_rk4_body` does)."""
    a0, a1 = guess(c, vs, vy, near_n, x0, x1, x2, t0, t1, dt)
    u0 = lo0 if a0 < lo0 else (hi0 if a0 > hi0 else a0)
    u1 = lo1 if a1 < lo1 else (hi1 if a1 > hi1 else a1)
    n0, n1, n2 = body_step(c, x0, x1, x2, u0, u1, dt)
    y0, y1 = (n0 - x0) / dt, (n2 - x2) / dt
    e0, e1 = t0 - y0, t1 - y1
    err = _maxabs(e0, e1)
    iterations = 0
    evals = 0
    converged = False
    hit = False
    have = False
    ja = jb = jc = jd = 0.0
    while True:
        if err <= tol:
            converged = True
            break
        if iterations >= max_iter or not math.isfinite(err):
            break
        if not have:                 # one forward difference per input
            p0, _p1, p2 = body_step(c, x0, x1, x2, u0 + h, u1, dt)
            ja, jc = ((p0 - x0) / dt - y0) / h, ((p2 - x2) / dt - y1) / h
            p0, _p1, p2 = body_step(c, x0, x1, x2, u0, u1 + h, dt)
            jb, jd = ((p0 - x0) / dt - y0) / h, ((p2 - x2) / dt - y1) / h
            evals += 1
            have = True
            if ja ** 2 + jc ** 2 < fmin:
                ja, jc = vs, -vy
            if jb ** 2 + jd ** 2 < fmin:
                jb, jd = vs, vy
        det = ja * jd - jb * jc
        if det == 0.0 or not math.isfinite(det):
            have = False             # singular or non-finite: no correction possible
            break
        d0, d1 = (jd * e0 - jb * e1) / det, (ja * e1 - jc * e0) / det
        m0, m1 = u0 + damping * d0, u1 + damping * d1
        hit = False
        if m0 < lo0:
            m0, hit = lo0, True
        elif m0 > hi0:
            m0, hit = hi0, True
        if m1 < lo1:
            m1, hit = lo1, True
        elif m1 > hi1:
            m1, hit = hi1, True
        if hit and m0 == u0 and m1 == u1:
            break                    # pinned at a bound: the target is unreachable
        n0, n1, n2 = body_step(c, x0, x1, x2, m0, m1, dt)
        z0, z1 = (n0 - x0) / dt, (n2 - x2) / dt
        e0, e1 = t0 - z0, t1 - z1
        err_new = _maxabs(e0, e1)
        iterations += 1
        s0, s1 = m0 - u0, m1 - u1
        ss = s0 * s0 + s1 * s1
        if ss >= min_sq:
            q0, q1 = z0 - y0, z1 - y1
            r = (q0 - ja * s0 - jb * s1) / ss
            ja += r * s0
            jb += r * s1
            r = (q1 - jc * s0 - jd * s1) / ss
            jc += r * s0
            jd += r * s1
        if ja ** 2 + jc ** 2 < fmin:
            ja, jc = vs, -vy
        if jb ** 2 + jd ** 2 < fmin:
            jb, jd = vs, vy
        u0, u1, y0, y1, err = m0, m1, z0, z1, err_new
    if full:        # the pose of the accepted step: the last integration's, with it
        n0, n1, n2, x3, x4, x5 = full_step(c, x0, x1, x2, x3, x4, x5, u0, u1, dt)
    return (u0, u1, iterations, err, converged, hit, evals, have, ja, jb, jc, jd,
            n0, n1, n2, x3, x4, x5)


def _ranges(c, ulo, uhi, vlo, vhi, rlo, rhi):
    """:func:`analytic_model.reach._ranges` on floats: the sums over the drift's terms of each
    term's range on the box (surge, yaw), the same operations."""
    (_kv, _kd, _a, _kdh, _cap, _im, _arm, d_u, d_r, _b, _c, _d, _c_v, _e, x_u, f_u, _f_v, f_r,
     ie_v, ie_r, f_s, ir0, e2) = c
    s = d_u * (uhi - ulo) + f_u * (math.tanh(uhi * ie_v) - math.tanh(ulo * ie_v))
    k0, k1, k2, k3 = vlo * rlo, vlo * rhi, vhi * rlo, vhi * rhi
    s = s + abs(x_u) * (max(max(k0, k1), max(k2, k3)) - min(min(k0, k1), min(k2, k3)))
    y = d_r * (rhi - rlo)
    if f_s:
        hi = -math.inf
        lo = math.inf
        for j in range(3):
            uu = ulo if j == 0 else (uhi if j == 1 else (0.0 if (ulo < 0 and uhi > 0) else ulo))
            w = uu * ir0
            for rr in (rlo, rhi):
                r2 = rr * rr
                val = (f_r + f_s * r2 / (r2 + w * w + e2)) * math.tanh(rr * ie_r)
                hi = val if val > hi else hi
                lo = val if val < lo else lo
        y = y + (hi - lo)
    else:
        y = y + f_r * (math.tanh(rhi * ie_r) - math.tanh(rlo * ie_r))
    return s, y


def out_of_reach(c, band, spread_factor, su, sv, sr, t_u, t_r, v_l, v_r, dt):
    """Whether one GENISA step stopped at ``(v_l, v_r)`` from ``(su, sv, sr)`` asks for more
    than the traction limit gives: :func:`analytic_model.reach.beyond_limit` for one candidate
    step on floats (its certificate, the same operations; ``band``
    :data:`analytic_model.saturation.BAND_N`, ``spread_factor``
    :data:`analytic_model.reach.SPREAD_FACTOR`; the argument is in :mod:`analytic_model.reach`).
    The tick form certifies its non-converged steps with it, one at a time: the array function
    costs about 0.5 ms a call on one step, this one about 4 us."""
    (kv, kd, _a, kdh, cap, im, arm, _d_u, _d_r, _b, _c, _d, c_v, _e, _x_u, _f_u, f_v, _f_r,
     _ie_v, _ie_r, _f_s, _ir0, _e2) = c
    if cap == math.inf:
        return False
    (a0, a1, a2, u2, v2, r2, b0, b1, b2, u3, v3, r3, c0, c1, c2, u4, v4, r4, d0, d1,
     d2) = _stages(c, su, sv, sr, v_l, v_r, dt)
    w0, w1 = 1.0 / 6.0, 2.0 / 6.0                  # reach._W, the RK4 weights
    m0 = 0.0 + w0 * a0 + w1 * b0 + w1 * c0 + w0 * d0
    m2 = 0.0 + w0 * a2 + w1 * b2 + w1 * c2 + w0 * d2
    e_u, e_r = t_u - m0, t_r - m2
    sp0 = spread_factor * max(max(abs(a0 - m0), abs(b0 - m0)), max(abs(c0 - m0), abs(d0 - m0)))
    sp2 = spread_factor * max(max(abs(a2 - m2), abs(b2 - m2)), max(abs(c2 - m2), abs(d2 - m2)))
    excess = -math.inf
    for side in range(2):
        v = v_l if side == 0 else v_r
        sign_turn = 1.0 if side == 0 else -1.0
        w_u = 0.5 / im
        w_r = -0.5 / arm if side == 0 else 0.5 / arm
        q0 = kv * v - kd * su + sign_turn * kdh * sr
        q1 = kv * v - kd * u2 + sign_turn * kdh * r2
        q2 = kv * v - kd * u3 + sign_turn * kdh * r3
        q3 = kv * v - kd * u4 + sign_turn * kdh * r4
        top, bottom = cap - band, -cap + band
        if q0 >= top and q1 >= top and q2 >= top and q3 >= top:
            need = 1.0 * (w_u * e_u + w_r * e_r)
        elif q0 <= bottom and q1 <= bottom and q2 <= bottom and q3 <= bottom:
            need = -1.0 * (w_u * e_u + w_r * e_r)
        else:
            continue
        if math.isfinite(need) and need > excess:
            excess = need
    if not math.isfinite(excess):
        return False
    a_v = ((abs(su) + dt * (abs(t_u) + sp0)) * (abs(sr) + dt * (abs(t_r) + sp2))
           + c_v * (abs(sv) + 0.1) + f_v)
    bound = 0.0
    for i in range(1, 4):
        cf = 0.5 if i < 3 else 1.0                 # reach._C
        wi = w1 if i < 3 else w0
        s0 = u2 if i == 1 else (u3 if i == 2 else u4)
        s2 = r2 if i == 1 else (r3 if i == 2 else r4)
        u_t, r_t = su + cf * dt * t_u, sr + cf * dt * t_r
        ulo = min(s0, u_t) - cf * dt * sp0
        uhi = max(s0, u_t) + cf * dt * sp0
        rlo = min(s2, r_t) - cf * dt * sp2
        rhi = max(s2, r_t) + cf * dt * sp2
        vlo, vhi = sv - cf * dt * a_v, sv + cf * dt * a_v
        ru, ry = _ranges(c, ulo, uhi, vlo, vhi, rlo, rhi)
        bound += wi * (0.5 / im * ru + 0.5 / arm * ry)
    return excess > bound


def pose_step(x0, y0, p0, u1, v1, r1, u4, v4, r4, dt):
    """The pose ``(x, y, psi)`` advanced over one step along the measured velocities
    ``(u1, v1, r1)`` at its start and ``(u4, v4, r4)`` at its end, the midpoint twice between:
    :func:`analytic_model.residuals.sensor_pose_step`, the same operations."""
    u2, v2, r2 = 0.5 * (u1 + u4), 0.5 * (v1 + v4), 0.5 * (r1 + r4)
    h2, h6 = 0.5 * dt, dt / 6.0
    h_a, h_b, h_c, h_d = p0, p0 + h2 * r1, p0 + h2 * r2, p0 + dt * r2
    xa, ya = math.cos(h_a) * u1 - math.sin(h_a) * v1, math.sin(h_a) * u1 + math.cos(h_a) * v1
    xb, yb = math.cos(h_b) * u2 - math.sin(h_b) * v2, math.sin(h_b) * u2 + math.cos(h_b) * v2
    xc, yc = math.cos(h_c) * u2 - math.sin(h_c) * v2, math.sin(h_c) * u2 + math.cos(h_c) * v2
    xd, yd = math.cos(h_d) * u4 - math.sin(h_d) * v4, math.sin(h_d) * u4 + math.cos(h_d) * v4
    return (x0 + h6 * (xa + 2.0 * (xb + xc) + xd), y0 + h6 * (ya + 2.0 * (yb + yc) + yd),
            p0 + h6 * (r1 + 2.0 * (r2 + r2) + r4))


def _band_of(c, band_n, su, sv, sr, u0, u1, dt):
    """:func:`analytic_model.saturation.difference_band` on floats, the stages those of
    :func:`analytic_model.saturation.step_stages` (:func:`_stages`'s, the same operations):
    ``(touched, lo, hi)``, ``touched`` where the generic one returns None (``lo``, ``hi`` then
    NaN). ``band_n``: :data:`analytic_model.saturation.BAND_N`. Python's ``max``/``min`` of
    the bounds' list kept as they compare (a later item replaces the kept one only where it
    is greater / smaller), so a NaN bound lands where it would there."""
    kv, kd, kdh = c[0], c[1], c[3]
    cap = c[4] - band_n
    (_a0, _a1, _a2, u2, _v2, r2, _b0, _b1, _b2, u3, _v3, r3, _c0, _c1, _c2, u4, _v4, r4, _d0,
     _d1, _d2) = _stages(c, su, sv, sr, u0, u1, dt)
    l0, l1, l2, l3 = (kd * su - kdh * sr, kd * u2 - kdh * r2, kd * u3 - kdh * r3,
                      kd * u4 - kdh * r4)
    q0, q1, q2, q3 = (kd * su + kdh * sr, kd * u2 + kdh * r2, kd * u3 + kdh * r3,
                      kd * u4 + kdh * r4)
    if (abs(kv * u0 - l0) >= cap or abs(kv * u0 - l1) >= cap or abs(kv * u0 - l2) >= cap
            or abs(kv * u0 - l3) >= cap or abs(kv * u1 - q0) >= cap or abs(kv * u1 - q1) >= cap
            or abs(kv * u1 - q2) >= cap or abs(kv * u1 - q3) >= cap):
        return True, math.nan, math.nan
    s = u0 + u1
    lo = s - 2.0 * (l0 + cap) / kv
    hi = s - 2.0 * (l0 - cap) / kv
    for x in (s - 2.0 * (l1 + cap) / kv, s - 2.0 * (l2 + cap) / kv, s - 2.0 * (l3 + cap) / kv,
              2.0 * (q0 - cap) / kv - s, 2.0 * (q1 - cap) / kv - s, 2.0 * (q2 - cap) / kv - s,
              2.0 * (q3 - cap) / kv - s):
        if x > lo:
            lo = x
    for x in (s - 2.0 * (l1 - cap) / kv, s - 2.0 * (l2 - cap) / kv, s - 2.0 * (l3 - cap) / kv,
              2.0 * (q0 + cap) / kv - s, 2.0 * (q1 + cap) / kv - s, 2.0 * (q2 + cap) / kv - s,
              2.0 * (q3 + cap) / kv - s):
        if x < hi:
            hi = x
    return False, lo, hi


def fdi_tick(c, k, s0, s1, s2, p0, p1, p2, t0, t1, a0, a1, a2, b0, b1, b2, r0, r1, x0, x1, x2,
             x3, x4, x5, v_l, v_r):
    """One usual tick of :class:`analytic_model.onboard.OnboardFDI` after its targets: the
    arithmetic of :meth:`analytic_model.residuals.DriftBoundedGenerator.step_from` (GENISA's
    step, :func:`genisa_step`, from the start ``s`` and the pose ``p`` to the targets ``t``;
    the pose after it: along the velocities ``a`` to ``b`` by :func:`pose_step` where
    ``measured`` or GENISA did not converge, else GENISA's accepted step's), the first-stage
    test of :func:`analytic_model.saturation.estimate_step` (``limited``: the model has a
    traction limit and the RK4 stages are the saturation's), the stiction's difference band
    (:func:`_band_of`) on a step that test and the yaw rates ``r0``, ``r1`` (both within
    ``yaw_band``) leave to the stiction choice, and the open-loop parallel model's step from
    ``x`` under the command ``v`` (:func:`full_step`). The same operations in the same order as
    those functions, in one call.

    ``k`` holds the tick's constants (one argument: numba unboxes one array faster than 19
    floats): GENISA's ``vs, vy, near_n``, then its ``dt, lo0, lo1, hi0, hi1, tol, max_iter,
    damping, h, fmin, min_sq, full`` (:func:`genisa_step`'s), then ``measured, limited,
    band_n, yaw_band`` (the flags as 0.0 or 1.0; :func:`tick_constants` makes it).

    Returns :func:`genisa_step`'s 18 values, then the new pose (3), ``edge`` (a side at its
    limit at the first stage: the saturation's estimate is needed, and the band is not
    formed), ``band`` (0: not formed, 1: touched, ``difference_band`` None; 2: formed), its
    ``lo``, ``hi``, and the parallel model's new state (6): 31 values."""
    vs, vy, near_n, dt, lo0, lo1, hi0, hi1 = k[0], k[1], k[2], k[3], k[4], k[5], k[6], k[7]
    tol, max_iter, damping, h, fmin, min_sq = k[8], int(k[9]), k[10], k[11], k[12], k[13]
    full, measured, limited = k[14] != 0.0, k[15] != 0.0, k[16] != 0.0
    band_n, yaw_band = k[17], k[18]
    (u0, u1, it, err, conv, hit, evals, has_jac, j00, j01, j10, j11, n0, n1, n2, n3, n4,
     n5) = genisa_step(c, vs, vy, near_n, s0, s1, s2, p0, p1, p2, t0, t1, dt, lo0, lo1, hi0,
                       hi1, tol, max_iter, damping, h, fmin, min_sq, full)
    if measured or not conv:
        q0, q1, q2 = pose_step(p0, p1, p2, a0, a1, a2, b0, b1, b2, dt)
    else:
        q0, q1, q2 = n3, n4, n5
    edge = False
    band = 0
    blo = bhi = math.nan
    if limited:
        cap = c[4]
        back, turn = c[1] * s0, c[3] * s2
        edge = not (abs(c[0] * u0 - (back - turn)) < cap - band_n
                    and abs(c[0] * u1 - (back + turn)) < cap - band_n)
        if not edge and conv and abs(r0) <= yaw_band and abs(r1) <= yaw_band:
            touched, blo, bhi = _band_of(c, band_n, s0, s1, s2, u0, u1, dt)
            band = 1 if touched else 2
    y0, y1, y2, y3, y4, y5 = full_step(c, x0, x1, x2, x3, x4, x5, v_l, v_r, dt)
    return (u0, u1, it, err, conv, hit, evals, has_jac, j00, j01, j10, j11, n0, n1, n2, n3, n4,
            n5, q0, q1, q2, edge, band, blo, bhi, y0, y1, y2, y3, y4, y5)


def tick_constants(vs, vy, near_n, dt, lo0, lo1, hi0, hi1, tol, max_iter, damping, h, fmin,
                   min_sq, full, measured, limited, band_n, yaw_band):
    """:func:`fdi_tick`'s ``k``: a float64 array where the kernels are compiled, a tuple of
    floats where CPython runs them (as :func:`coefficients`). ``max_iter`` an integer and the
    flags booleans, stored as floats (exactly)."""
    vals = tuple(float(v) for v in (vs, vy, near_n, dt, lo0, lo1, hi0, hi1, tol, max_iter,
                                    damping, h, fmin, min_sq, full, measured, limited, band_n,
                                    yaw_band))
    if float(int(max_iter)) != vals[9]:
        raise ValueError(f"tick_constants: max_iter must be an integer, got {max_iter!r}")
    if load():
        import numpy as np
        return np.array(vals)
    return vals
