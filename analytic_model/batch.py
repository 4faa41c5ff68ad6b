"""The onboard FDI over a recorded run in one pass, vectorised over time.

:class:`analytic_model.onboard.OnboardFDI` is the form a rover runs: one call per control tick.
This module computes the same residual columns from the whole log of measurements ``Y`` and
commanded voltages ``U`` at once (:func:`fdi_columns`), which is what the testbed does after the
physics loop: nothing in the loop depends on the residuals, and every quantity below is what the
rover would have computed tick by tick from the same data (row ``k`` of ``y_hat`` uses
``y_0 .. y_k`` and ``u_0 .. u_{k-1}``; ``u_hat_k`` needs ``y_k+1`` and is known one tick later,
as in :mod:`analytic_model.onboard`). It is about 13 times cheaper (README "Performance"), but
it needs the whole log: a rover running live uses :class:`OnboardFDI`.

Why it can be vectorised (the model's structure, :mod:`analytic_model.dynamics`):

- **GENISA steps are independent.** Each step starts from given velocities and targets given
  step-mean accelerations (:mod:`analytic_model.targets`: the measured velocities and their
  differences with ideal sensors; the accelerometer-aided filter's surge speed and the
  accelerometer's mean specific force with noisy ones, computed first, in one pass over the
  log); the body accelerations do not depend on the pose (``g(eta) = 0``). So all ``N - 1`` Newton
  problems are solved together, element-wise on arrays (:func:`genisa_steps`), each with its own
  iteration count, convergence flag and bound flag.
- **Poses are sums.** Given the velocities at the four RK4 stages of every step, the heading is a
  running sum of per-step increments, and the position one too once the stage headings are known.
  ``np.add.accumulate`` adds in sequence, so with the same stage velocities these sums are the
  tick-by-tick ones (to the last bit where NumPy's cos/sin round as libm's: measured here)
  (:func:`dead_reckon`).
- **The open-loop parallel model is a true recurrence** (its next velocity depends on its last),
  so its velocities are a Python loop (:func:`parallel_velocities`), 3 states instead of 6, with
  the pose done afterwards by :func:`dead_reckon`. It gives the same numbers as
  :class:`analytic_model.residuals.ParallelModel` to the last bit (tested).

GENISA here is the streaming algorithm of :mod:`analytic_model.genisa` (MeanAcceleration targets,
RK4, forward-difference Jacobian, tolerance, cap, input bounds, the same flags) with choices that
suit arrays and differ from the streaming default:
the first guess is the closed-form inverse of the model's step-mean derivative along the path
the targets imply (the exact input gain ``Bv`` below the traction limit,
:func:`analytic_model.dynamics.step_mean_inverse`, with a side near the limit started at its
edge, :func:`analytic_model.dynamics.inverse_guess`; no previous step needed; the tick form uses
the same guess), and the Jacobian is computed by
forward differences once per step at that guess and then refreshed by Broyden's secant update
(``jacobian="fd-once"``; ``"fd"`` recomputes it at every iterate), with no contraction-triggered
refresh (a step that stops contracting runs to the cap and is flagged). At converged steps the
inputs agree with the streaming ones within the tolerance (tested). At a step flagged not
converged (a contact or noise spike in the target accelerations that no voltage explains
within the traction limit and the voltage limits) the inputs are wherever each solver stopped,
so the two forms differ there; both dead-reckon such a step along the start velocities
(:func:`analytic_model.residuals.sensor_pose_step`), so the poses agree over the whole run
(tested, with sensor noise).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from . import current as motor_current
from .dynamics import array_clip, body_acceleration, inverse_guess
from .genisa import GenisaOptions
from .missing import hold_last_valid, input_steps_missing
from .params import RoverParams
from .onboard import residual_columns
from .reach import beyond_limit
from .saturation import project as saturation_project
from .saturation import difference_band_steps as saturation_band
from .stiction import project as stiction_project
from .targets import TargetFilter
from .targets import estimate as estimate_targets

__all__ = ["BatchGenisa", "genisa_steps", "parallel_velocities", "dead_reckon", "fdi_columns",
           "array_tanh"]

def array_tanh(x: np.ndarray) -> np.ndarray:
    """``tanh`` of an array, ``sign(x) (1 - e) / (1 + e)`` with ``e = exp(-2 min(|x|, 20))``.

    About 3 times faster than ``np.tanh`` on this NumPy build (its exp is vectorised, its tanh
    is not). ``e`` lies in [4e-18, 1], so nothing overflows and nothing underflows (an exp that
    underflows takes a slow path: 4 times slower, measured); ``tanh(20)`` rounds to 1 as
    ``math.tanh`` does. The absolute error is a few 1e-16 (the relative error grows for
    ``|x| < 1e-8``, where ``tanh`` itself is below 1e-8): times the friction amplitudes (tens of N
    at most) that is far below GENISA's tolerance.
    """
    e = np.exp(-2.0 * np.minimum(np.abs(x), 20.0))
    return np.copysign((1.0 - e) / (1.0 + e), x)


class _Stages(NamedTuple):
    """Body velocities at the four RK4 stages of each step, and the step-mean accelerations."""

    nu: tuple[tuple[np.ndarray, np.ndarray, np.ndarray], ...]  # 4 stages x (u, v, r)
    mean_acc: tuple[np.ndarray, np.ndarray, np.ndarray]


def _rk4_body(k, su, sv, sr, v_l, v_r, dt: float) -> _Stages:
    """One RK4 step of the body velocities (the pose does not enter), arrays of steps.

    The arithmetic is that of :func:`analytic_model.integrate.rk4_step` with
    :func:`analytic_model.dynamics.f` on the first three states.
    """
    h2 = 0.5 * dt
    a = body_acceleration(su, sv, sr, v_l, v_r, k, array_tanh, array_clip)
    s2 = (su + h2 * a[0], sv + h2 * a[1], sr + h2 * a[2])
    b = body_acceleration(*s2, v_l, v_r, k, array_tanh, array_clip)
    s3 = (su + h2 * b[0], sv + h2 * b[1], sr + h2 * b[2])
    c = body_acceleration(*s3, v_l, v_r, k, array_tanh, array_clip)
    s4 = (su + dt * c[0], sv + dt * c[1], sr + dt * c[2])
    d = body_acceleration(*s4, v_l, v_r, k, array_tanh, array_clip)
    h6 = dt / 6.0
    # (nu_next - nu) / dt with nu_next = nu + h6 (a + 2 (b + c) + d), as rk4_step forms it.
    mean = tuple(((x + h6 * (ai + 2.0 * (bi + ci) + di)) - x) / dt
                 for x, ai, bi, ci, di in zip((su, sv, sr), a, b, c, d))
    return _Stages(((su, sv, sr), s2, s3, s4), mean)


def _check_options(dt, u_limits, tol, max_iter, fd_step) -> GenisaOptions:
    """Refuse bad settings with :class:`Genisa`'s checks (``dt``, bounds) and
    :class:`GenisaOptions`' own (``tol``, ``max_iter``, ``fd_step``)."""
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be finite and > 0, got {dt!r}")
    lo, hi = (float(v) for v in u_limits)
    if not lo <= hi:
        raise ValueError(f"u_limits must be (low, high) with low <= high, got {u_limits!r}")
    return GenisaOptions(tol=tol, max_iter=max_iter, fd_step=fd_step, u_min=lo, u_max=hi)


class BatchGenisa(NamedTuple):
    """GENISA over ``N`` independent steps (:func:`genisa_steps`); arrays of length ``N``."""

    u_hat: np.ndarray          # (N, 2) [V]
    iterations: np.ndarray     # (N,) int, Newton corrections after the first guess
    error: np.ndarray          # (N,) final max |target - output| [m/s^2, rad/s^2]
    converged: np.ndarray      # (N,) bool
    hit_bound: np.ndarray      # (N,) bool: the last correction was clipped to u_min/u_max
    stages: tuple              # 4 stages x (u, v, r) of the accepted steps


def genisa_steps(p: RoverParams, dt: float, start: np.ndarray, targets: np.ndarray,
                 u_limits: tuple[float, float] = (-12.0, 12.0), tol: float = 1e-10,
                 max_iter: int = 20, fd_step: float = 1e-6, jacobian: str = "fd-once") -> BatchGenisa:
    """Invert the model over ``N`` independent steps at once.

    Parameters
    ----------
    p : RoverParams
    dt : float
        Step length [s].
    start : ndarray, shape (N, 3)
        Body velocities ``[u, v, r]`` each step starts from [m/s, m/s, rad/s].
    targets : ndarray, shape (N, 2)
        Step-mean surge and yaw accelerations to meet [m/s^2, rad/s^2].
    u_limits : (float, float)
        Input bounds [V]; an estimate clipped there is flagged (``hit_bound``).
    tol, max_iter, fd_step :
        As :class:`analytic_model.genisa.GenisaOptions` (whose ``fd_step`` default is 1e-4; here
        1e-6: the map is nearly affine in the voltages, so the smaller step loses nothing).
    jacobian : {"fd-once", "fd"}
        ``"fd-once"`` (default): forward differences once per step, at the first guess, then
        Broyden's secant update after every correction (no extra integration). ``"fd"``: forward
        differences at every iterate (Newton proper: fewer corrections, each three times the
        cost). Measured on paper-input-fault: 1.43 corrections per step and 18 ms of CPU per
        100 s with ``"fd-once"``, 1.43 and 24 ms with ``"fd"``; on white random +-12 V inputs to
        the shipped model without its limit 2.14 and 1.87 (``benchmarks/tools/genisa_options.py``,
        ``tests/test_batch.py``).

    Raises
    ------
    ValueError
        On non-finite starts or targets, or bad shapes.
    """
    start = np.asarray(start, dtype=float)
    targets = np.asarray(targets, dtype=float)
    if start.ndim != 2 or start.shape[1] != 3 or targets.shape != (start.shape[0], 2):
        raise ValueError(f"genisa_steps: start must be (N, 3) and targets (N, 2), got "
                         f"{start.shape}, {targets.shape}")
    if not (np.isfinite(start).all() and np.isfinite(targets).all()):
        raise ValueError("genisa_steps: start states and targets must be finite")
    if jacobian not in ("fd-once", "fd"):
        raise ValueError(f"genisa_steps: jacobian must be 'fd-once' or 'fd', got {jacobian!r}")
    max_iter = _check_options(dt, u_limits, tol, max_iter, fd_step).max_iter  # int from 20.0
    lo, hi = (float(v) for v in u_limits)
    k = p.coefficients
    su, sv, sr = (np.ascontiguousarray(start[:, i]) for i in range(3))
    tu, tr = np.ascontiguousarray(targets[:, 0]), np.ascontiguousarray(targets[:, 1])
    n = len(su)

    # First guess: below the traction limit nu_dot = A0(nu) + Bv V is affine in V with a constant
    # gain, so the derivative at the midpoint state the targets imply is inverted in closed form;
    # a side near the limit starts at its edge (inverse_guess).
    g_l, g_r = inverse_guess(su, sv, sr, tu, tr, dt, k, array_tanh)
    v_l = np.clip(g_l, lo, hi)
    v_r = np.clip(g_r, lo, hi)
    # As Genisa.step: a step "hit a bound" when its last correction was clipped (a clipped first
    # guess that the corrections then leave is not flagged).
    hit = np.zeros(n, dtype=bool)

    first = _rk4_body(k, su, sv, sr, v_l, v_r, dt)
    # The stages of each step's latest integration: the accepted step's once it stops correcting,
    # so no closing integration of every step is needed (2 ms of the 27 per 100 s, measured).
    nu = [[np.array(x) for x in stage] for stage in first.nu]
    y = first.mean_acc
    y_u, y_r = y[0], y[2]
    e_u, e_r = tu - y_u, tr - y_r
    j00, j01, j10, j11 = (np.empty(n) for _ in range(4))

    def fd_jacobian(idx):
        """Forward-difference Jacobian of the steps ``idx`` at their current inputs."""
        a, b, c = su[idx], sv[idx], sr[idx]
        left = _rk4_body(k, a, b, c, v_l[idx] + fd_step, v_r[idx], dt).mean_acc
        right = _rk4_body(k, a, b, c, v_l[idx], v_r[idx] + fd_step, dt).mean_acc
        j00[idx], j10[idx] = (left[0] - y_u[idx]) / fd_step, (left[2] - y_r[idx]) / fd_step
        j01[idx], j11[idx] = (right[0] - y_u[idx]) / fd_step, (right[2] - y_r[idx]) / fd_step

    # Past the traction limit a side's column of the Jacobian vanishes and Newton cannot move that
    # input (Genisa's jacobian_floor, analytic_model.genisa): a column whose squared norm is
    # below 1e-6 of the unlimited model's is replaced by it, a chord step back towards the limit.
    f_u, f_r = k.volt_surge, k.volt_yaw
    floor_sq = 1e-6 * (f_u * f_u + f_r * f_r)

    def floor_columns(idx):
        flat = j00[idx] ** 2 + j10[idx] ** 2 < floor_sq
        if flat.any():
            j00[idx] = np.where(flat, f_u, j00[idx])
            j10[idx] = np.where(flat, -f_r, j10[idx])
        flat = j01[idx] ** 2 + j11[idx] ** 2 < floor_sq
        if flat.any():
            j01[idx] = np.where(flat, f_u, j01[idx])
            j11[idx] = np.where(flat, f_r, j11[idx])

    fd_jacobian(slice(None))
    floor_columns(slice(None))
    det = j00 * j11 - j01 * j10

    iterations = np.zeros(n, dtype=np.int64)
    error = np.maximum(np.abs(e_u), np.abs(e_r))
    # Steps still correcting; a step leaves when it converges, when its Jacobian is singular (no
    # correction possible) or when a correction leaves it pinned where it was at a bound (the
    # target is out of reach): the last two stay flagged not converged.
    active = np.flatnonzero((error > tol) & np.isfinite(error))
    for _ in range(max_iter):
        if active.size == 0:
            break
        active = active[np.isfinite(det[active]) & (det[active] != 0.0)]
        ea, er, dta = e_u[active], e_r[active], det[active]
        old_l, old_r = v_l[active], v_r[active]
        nl = np.clip(old_l + (j11[active] * ea - j01[active] * er) / dta, lo, hi)
        nr = np.clip(old_r + (j00[active] * er - j10[active] * ea) / dta, lo, hi)
        clipped = ((nl == lo) | (nl == hi) | (nr == lo) | (nr == hi))
        hit[active] = clipped
        stuck = clipped & (nl == old_l) & (nr == old_r)
        go = active[~stuck]
        v_l[go], v_r[go] = nl[~stuck], nr[~stuck]
        step = _rk4_body(k, su[go], sv[go], sr[go], v_l[go], v_r[go], dt)
        for kept, latest in zip(nu, step.nu):
            for arr, x in zip(kept, latest):
                arr[go] = x
        yy = step.mean_acc
        if jacobian == "fd":
            y_u[go], y_r[go] = yy[0], yy[2]
            fd_jacobian(go)
            floor_columns(go)
            det[go] = j00[go] * j11[go] - j01[go] * j10[go]
        else:
            # Broyden's rank-one secant update of each step's Jacobian from the correction just
            # taken (no extra integration): J += (dy - J du) du^T / |du|^2.
            du_l, du_r = nl[~stuck] - old_l[~stuck], nr[~stuck] - old_r[~stuck]
            dy_u = (tu[go] - yy[0]) - e_u[go]
            dy_r = (tr[go] - yy[2]) - e_r[go]
            q = du_l * du_l + du_r * du_r
            q = np.where(q > 0.0, q, np.inf)
            a00, a01, a10, a11 = j00[go], j01[go], j10[go], j11[go]
            ru = (-dy_u - (a00 * du_l + a01 * du_r)) / q
            rr = (-dy_r - (a10 * du_l + a11 * du_r)) / q
            j00[go], j01[go] = a00 + ru * du_l, a01 + ru * du_r
            j10[go], j11[go] = a10 + rr * du_l, a11 + rr * du_r
            floor_columns(go)
            det[go] = j00[go] * j11[go] - j01[go] * j10[go]
        e_u[go], e_r[go] = tu[go] - yy[0], tr[go] - yy[2]
        iterations[go] += 1
        error[go] = np.maximum(np.abs(e_u[go]), np.abs(e_r[go]))
        # Still above tolerance and finite (a non-finite error cannot be corrected: flagged).
        active = go[(error[go] > tol) & np.isfinite(error[go])]
    converged = error <= tol
    return BatchGenisa(np.column_stack([v_l, v_r]), iterations, error, converged, hit,
                       tuple(tuple(stage) for stage in nu))


def parallel_velocities(p: RoverParams, dt: float, nu0, U: np.ndarray):
    """The open-loop parallel model's body velocities, a recurrence over ``U`` (N, 2).

    Returns ``(stages, nu_end)``: the velocities at the four RK4 stages of every step,
    ``4 x (u, v, r)`` arrays of length ``N`` (the first stage of step ``k`` is the state after
    step ``k - 1``), for :func:`dead_reckon`, and the state after the last step.

    This is the one serial part of :func:`fdi_columns`, so it is written out: RK4 of
    :func:`analytic_model.integrate.rk4_step` with :func:`analytic_model.dynamics.body_acceleration`
    inlined at each stage (same operations in the same order; tested bit for bit against
    :class:`analytic_model.residuals.ParallelModel`, so the copy cannot drift from the model),
    the voltage part of each side's demand computed for all steps beforehand; the turn on the
    spot's resistance (``yaw_friction_spin_nm``) only when it is on, so the model without it
    runs the operations it ran before the term existed. 3 states instead of
    6: about 5 us a step
    instead of 11 (measured), which is most of the FDI's cost.
    """
    (kv, kd, _, kdh, cap, im, arm, d_u, d_r, _, _, _, c_v, _, x_u, f_u, f_v, f_r, ie_v,
     ie_r, f_s, ir0, e2) = p.coefficients
    tanh = math.tanh
    ncap = -cap     # negated once for the clips below (the same numbers)
    h2, h6 = 0.5 * dt, dt / 6.0
    su, sv, sr = (float(v) for v in nu0)
    U = np.asarray(U, dtype=float)
    # The voltage part of each side's demand, for all steps beforehand.
    DL, DR = (kv * U[:, 0]).tolist(), (kv * U[:, 1]).tolist()
    rows: list[float] = []
    keep = rows.extend     # one flat list: converts to an array in half the time of tuples
    for q_l, q_r in zip(DL, DR):
        back, turn = kd * su, kdh * sr
        fl = q_l - back + turn
        fl = cap if fl > cap else (ncap if fl < ncap else fl)
        fr = q_r - back - turn
        fr = cap if fr > cap else (ncap if fr < ncap else fr)
        a0 = im * (fl + fr) - d_u * su + x_u * sv * sr - f_u * tanh(su * ie_v)
        a1 = -su * sr - c_v * sv - f_v * tanh(sv * ie_v)
        yr = f_r + f_s * (sr * sr) / (sr * sr + (su * ir0) * (su * ir0) + e2) if f_s else f_r
        a2 = arm * (fr - fl) - d_r * sr - yr * tanh(sr * ie_r)
        u2, v2, r2 = su + h2 * a0, sv + h2 * a1, sr + h2 * a2
        back, turn = kd * u2, kdh * r2
        fl = q_l - back + turn
        fl = cap if fl > cap else (ncap if fl < ncap else fl)
        fr = q_r - back - turn
        fr = cap if fr > cap else (ncap if fr < ncap else fr)
        b0 = im * (fl + fr) - d_u * u2 + x_u * v2 * r2 - f_u * tanh(u2 * ie_v)
        b1 = -u2 * r2 - c_v * v2 - f_v * tanh(v2 * ie_v)
        yr = f_r + f_s * (r2 * r2) / (r2 * r2 + (u2 * ir0) * (u2 * ir0) + e2) if f_s else f_r
        b2 = arm * (fr - fl) - d_r * r2 - yr * tanh(r2 * ie_r)
        u3, v3, r3 = su + h2 * b0, sv + h2 * b1, sr + h2 * b2
        back, turn = kd * u3, kdh * r3
        fl = q_l - back + turn
        fl = cap if fl > cap else (ncap if fl < ncap else fl)
        fr = q_r - back - turn
        fr = cap if fr > cap else (ncap if fr < ncap else fr)
        c0 = im * (fl + fr) - d_u * u3 + x_u * v3 * r3 - f_u * tanh(u3 * ie_v)
        c1 = -u3 * r3 - c_v * v3 - f_v * tanh(v3 * ie_v)
        yr = f_r + f_s * (r3 * r3) / (r3 * r3 + (u3 * ir0) * (u3 * ir0) + e2) if f_s else f_r
        c2 = arm * (fr - fl) - d_r * r3 - yr * tanh(r3 * ie_r)
        u4, v4, r4 = su + dt * c0, sv + dt * c1, sr + dt * c2
        back, turn = kd * u4, kdh * r4
        fl = q_l - back + turn
        fl = cap if fl > cap else (ncap if fl < ncap else fl)
        fr = q_r - back - turn
        fr = cap if fr > cap else (ncap if fr < ncap else fr)
        d0 = im * (fl + fr) - d_u * u4 + x_u * v4 * r4 - f_u * tanh(u4 * ie_v)
        d1 = -u4 * r4 - c_v * v4 - f_v * tanh(v4 * ie_v)
        yr = f_r + f_s * (r4 * r4) / (r4 * r4 + (u4 * ir0) * (u4 * ir0) + e2) if f_s else f_r
        d2 = arm * (fr - fl) - d_r * r4 - yr * tanh(r4 * ie_r)
        keep((su, sv, sr, u2, v2, r2, u3, v3, r3, u4, v4, r4))
        su = su + h6 * (a0 + 2.0 * (b0 + c0) + d0)
        sv = sv + h6 * (a1 + 2.0 * (b1 + c1) + d1)
        sr = sr + h6 * (a2 + 2.0 * (b2 + c2) + d2)
    S = np.array(rows, dtype=float).reshape(-1, 12)
    stages = tuple((S[:, 3 * i], S[:, 3 * i + 1], S[:, 3 * i + 2]) for i in range(4))
    return stages, (su, sv, sr)


def dead_reckon(pose0, stages, dt: float) -> np.ndarray:
    """Poses ``(N + 1, 3)`` ``[x, y, psi]`` from the stage velocities of ``N`` RK4 steps.

    The kinematic rows of :func:`analytic_model.dynamics.f` (``eta_dot = J(psi) nu``) at the
    stages, summed as :func:`analytic_model.integrate.rk4_step` sums them; ``np.add.accumulate``
    adds in sequence, so with the tick-by-tick stage velocities this is the tick-by-tick pose.
    """
    h2, h6 = 0.5 * dt, dt / 6.0
    (u1, v1, r1), (u2, v2, r2), (u3, v3, r3), (u4, v4, r4) = stages
    x0, y0, psi0 = (float(v) for v in pose0)
    # Accumulate with the initial value in front (a cumsum from 0 plus psi0 adds in another order).
    psi = np.add.accumulate(np.concatenate(([psi0], h6 * (r1 + 2.0 * (r2 + r3) + r4))))
    p0 = psi[:-1]
    headings = (p0, p0 + h2 * r1, p0 + h2 * r2, p0 + dt * r3)
    cs = [(np.cos(h), np.sin(h)) for h in headings]
    vel = ((u1, v1), (u2, v2), (u3, v3), (u4, v4))
    xd = [c * u - s * v for (c, s), (u, v) in zip(cs, vel)]
    yd = [s * u + c * v for (c, s), (u, v) in zip(cs, vel)]
    X = np.add.accumulate(np.concatenate(([x0], h6 * (xd[0] + 2.0 * (xd[1] + xd[2]) + xd[3]))))
    Yp = np.add.accumulate(np.concatenate(([y0], h6 * (yd[0] + 2.0 * (yd[1] + yd[2]) + yd[3]))))
    return np.column_stack([X, Yp, psi])


def _open_loop(p: RoverParams, dt: float, Y: np.ndarray, U: np.ndarray) -> np.ndarray:
    """The open-loop parallel model's predictions ``(N, 6)`` over the held ``Y`` and ``U``:
    ``x_hat_0 = y_0``, then ``u_0 .. u_{N-2}`` (:func:`parallel_velocities`,
    :func:`dead_reckon`)."""
    n = Y.shape[0]
    stages, end = parallel_velocities(p, dt, Y[0, :3], U[:-1])
    YO = np.empty((n, 6))
    YO[0] = Y[0]
    if n > 1:
        # The velocities after step k start step k + 1; the last ones end the loop.
        for i in range(3):
            YO[1:-1, i] = stages[0][i][1:]
            YO[-1, i] = end[i]
        YO[:, 3:] = dead_reckon(Y[0, 3:], stages, dt)
    return YO


def fdi_columns(p: RoverParams, dt: float, Y: np.ndarray, U: np.ndarray,
                u_limits: tuple[float, float] = (-12.0, 12.0), tol: float = 1e-10,
                max_iter: int = 20, fd_step: float = 1e-6, accel: np.ndarray | None = None,
                target_filter: TargetFilter | None = None, wheel_speed: np.ndarray | None = None,
                current: np.ndarray | None = None,
                open_loop: np.ndarray | None = None) -> tuple[dict[str, np.ndarray], dict]:
    """The residual columns and GENISA statistics of a run, as :class:`OnboardFDI` gives them.

    Parameters
    ----------
    p : RoverParams
    dt : float
        Control period [s].
    Y : ndarray, shape (N, 6)
        Measurements ``y_k`` (``u v r x y psi``); NaN where a sensor reported nothing (the
        first row must be complete): the model holds the last valid value and the residuals of
        the missing channel are NaN (:mod:`analytic_model.missing`), as in the tick form.
    U : ndarray, shape (N, 2)
        Commanded voltages ``u_k`` [V].
    accel : ndarray, shape (N, 2), optional
        Accelerometer ``[f_x, f_y]`` (row ``k``: the mean specific force over step ``k - 1``)
        [m/s^2]; used with ``target_filter``.
    target_filter : TargetFilter, optional
        Where GENISA's start velocities and targets come from (:mod:`analytic_model.targets`):
        None, the measured velocities and their differences (the paper's form).
    wheel_speed, current : ndarray, shape (N, 4), optional
        Encoder speeds (rad/s) and measured motor currents (A), wheels ``fl fr rl rr``, row
        ``k`` the means over step ``k - 1``. With both, the columns end with the motor-current
        prediction and residuals (:func:`analytic_model.current.columns`, vectorised: two array
        expressions).
    open_loop : ndarray, shape (N, 6), optional
        The open-loop parallel model's predictions ``yhat_ol`` of this run as an
        :class:`OnboardFDI` stepped over the same ``Y`` and ``U`` made them
        (:meth:`OnboardFDI.open_loop`): taken as they are instead of running the recurrence
        (:func:`parallel_velocities`, most of this function's cost) again. The two are the
        same floats (module docstring; tests/test_runner_stream_columns.py holds them equal
        on runs with FDIR): a run that stepped the tick form in its loop (closed-loop FDIR,
        ``--onboard-stream``) passes its rows. The drift-bounded model's velocities
        ``yhat.u, v, r`` are these rows too, as without it.

    Returns
    -------
    (columns, genisa_stats)
        The same keys and row alignment as :meth:`OnboardFDI.columns` and
        :meth:`OnboardFDI.genisa_stats` (then the current columns, if asked for).
    """
    Y = np.asarray(Y, dtype=float)
    U = np.asarray(U, dtype=float)
    n = Y.shape[0] if Y.ndim == 2 else 0
    if Y.shape != (n, 6) or U.shape != (n, 2) or n < 1:
        raise ValueError(f"fdi_columns: Y must be (N, 6) and U (N, 2), got {Y.shape}, {U.shape}")
    if not np.isfinite(U).all():
        raise ValueError("fdi_columns: commands must be finite")
    try:
        Y_raw, (Y, valid) = Y, hold_last_valid(Y)
    except ValueError as e:
        raise ValueError(f"fdi_columns: {e}") from None
    _check_options(dt, u_limits, tol, max_iter, fd_step)

    # Open-loop parallel model: x_hat_0 = y_0, then u_0 .. u_{N-2}.
    if open_loop is not None:
        YO = np.asarray(open_loop, dtype=float)
        if YO.shape != (n, 6):
            raise ValueError(f"fdi_columns: open_loop must be (N, 6) = ({n}, 6), got "
                             f"{YO.shape}")
    else:
        YO = _open_loop(p, dt, Y, U)
    # GENISA over steps 0 .. N-2, each from the measured velocities; pose dead-reckoned from its
    # accepted steps (DriftBoundedGenerator).
    YH = np.empty((n, 6))
    YH[0] = Y[0]
    UH = np.full((n, 2), np.nan)
    it = np.zeros(n)
    conv = np.ones(n)
    stuck = np.zeros(n)
    sat = np.zeros(n)
    stats = {"steps": 0, "mean_iterations": math.nan, "max_iterations": 0,
             "nonconverged_steps": 0, "bound_steps": 0, "yaw_stuck_steps": 0,
             "saturated_steps": 0, "out_of_reach_steps": 0, "tol": tol}
    if n > 1:
        NU, targets = estimate_targets(Y, accel, dt, target_filter)
        g = genisa_steps(p, dt, NU[:-1], targets, u_limits, tol, max_iter, fd_step)
        YH[1:, :3] = YO[1:, :3]
        # Without a filter, steps GENISA did not converge on are dead-reckoned along the
        # measured velocities (analytic_model.residuals.sensor_pose_step), the others through
        # GENISA's step; with a filter, every step along the measured velocities
        # (DriftBoundedGenerator.step_from).
        if target_filter is None:
            bad = ~g.converged
            y0, y1 = NU[:-1], NU[1:]
        else:
            bad = np.ones(n - 1, dtype=bool)
            y0, y1 = Y[:-1, :3], Y[1:, :3]
        mid = 0.5 * (y0 + y1)
        stages = tuple(tuple(np.where(bad, m[:, i], st[i]) for i in range(3))
                       for st, m in zip(g.stages, (y0, mid, mid, y1)))
        YH[:, 3:] = dead_reckon(Y[0, 3:], stages, dt)
        lim, sa = saturation_project(p, g.u_hat, U[:-1], g.stages, u_limits)
        # The stiction set is decided on the measured yaw rates (the start's yaw rate is the
        # measured one with and without a filter).
        d_lo, d_hi, touched = saturation_band(p, g.u_hat, g.stages)
        yaw, st = stiction_project(p, dt, g.u_hat, U[:-1], Y[:, 2], g.converged, u_limits,
                                   skip=sa, at_limit=touched, d_band=(d_lo, d_hi))
        UH[:-1] = np.where(sa[:, None], lim, yaw)
        it[:-1] = g.iterations
        conv[:-1] = g.converged
        stuck[:-1] = st
        sat[:-1] = sa
        stats = {"steps": n - 1, "mean_iterations": float(g.iterations.mean()),
                 "max_iterations": int(g.iterations.max()),
                 "nonconverged_steps": int((~g.converged).sum()),
                 "bound_steps": int(g.hit_bound.sum()), "yaw_stuck_steps": int(st.sum()),
                 "saturated_steps": int(sa.sum()),
                 # Non-converged steps whose targets no voltage meets (a side past the traction
                 # limit, analytic_model.reach): counted apart, still flagged not converged.
                 "out_of_reach_steps": int(beyond_limit(p, dt, NU[:-1], targets, g.u_hat,
                                                        ~g.converged).sum()),
                 "tol": tol}

    if not valid.all():
        UH[input_steps_missing(valid)] = np.nan
    cols = residual_columns(Y_raw, U, YH, YO, UH, it, conv, stuck, sat)
    if wheel_speed is not None and current is not None:
        cols.update(motor_current.columns(p, U, wheel_speed, current))
    return cols, stats
