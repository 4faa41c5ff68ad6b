"""The input estimate at the traction limit: the set-valued inverse of a saturated side.

The model passes at most ``F_max`` of traction force per side
(:attr:`~analytic_model.params.RoverParams.traction_limit_n`, :mod:`analytic_model.dynamics`):
``F_s = clip(D_s, -F_max, F_max)`` with the motors' demand ``D_s = gamma (k_v V_s - k_d u_s)``.
Past the limit the voltage no longer reaches the chassis. On a step where a side stays at its
limit at all four RK4 stages, the step's velocities do not depend on that side's voltage, so
every voltage that keeps it there explains the measurements equally well: the inverse is a
half-line of voltages, not a point. (A side at the limit for only part of the step still passes
some of its voltage, and GENISA's solution there is unique: it is left alone, and the stiction
choice is not made on it either, :func:`difference_band`. Where the measured
acceleration asks for more than ``F_max``, no voltage meets it: GENISA stops with the step
flagged not converged.) This is the surge counterpart of the yaw stiction of
:mod:`analytic_model.stiction`, and it is treated the same way: GENISA's own iterate (its flags,
its warm start, the drift-bounded generator's pose) is left alone, and only the *reported*
``u_hat`` is chosen in the set.

Per step ``k`` and side ``s``, at the velocities of the four RK4 stages of GENISA's accepted step
(``u_s,i = u_i -/+ (B_eff/2) r_i``, demand ``D_s,i = gamma (k_v V - k_d u_s,i)``):

1. **Saturated side.** GENISA's solution has ``D_s,i >= F_max`` at every stage, or
   ``<= -F_max`` at every stage (within :data:`BAND_N`).
2. **The consistent set.** The voltages that keep every stage there: ``V >= V_b`` with
   ``V_b = max_i (F_max / gamma + k_d u_s,i) / k_v``, or ``V <= V_b`` with the minimum of
   ``(-F_max / gamma + k_d u_s,i) / k_v``, intersected with the voltage limits. (Those stage
   velocities are the same for every voltage in the set.)
3. **The point reported.** The command projected on the set: the command itself when it keeps
   the side at its limit (``r_u = 0``: nothing the sensors see contradicts it), else the boundary
   (the least change to the command that explains the step). An input fault that moves the
   command's side out of saturation shows; one that keeps it saturated cannot be seen.

:func:`estimate` is the tick form (:class:`analytic_model.onboard.OnboardFDI`); :func:`project`
the vectorised one (:func:`analytic_model.batch.fdi_columns`). They give the same numbers (the
same operations). Each step with a saturated side is flagged (``genisa.saturated`` in
``timeseries.csv``, ``saturated_steps`` in ``summary.json``).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from .dynamics import body_acceleration
from .params import RoverParams

__all__ = ["BAND_N", "difference_band", "difference_band_steps", "estimate", "estimate_step",
           "project", "step_stages"]

BAND_N = 1e-6
"""A side within this of its limit counts as at it [N]. GENISA meets the accelerations to 1e-10
m/s^2, about 2e-9 N on this rover, so a solution *at* the limit (the model as its own plant,
driven past it) lands on either side of it by rounding; 1e-6 N (5e-8 m/s^2, far below any
sensor's resolution) takes those as saturated, and the two forms of the FDI, whose solutions
differ within the tolerance, flag the same steps."""


def _side(kv: float, cap: float, v_star: float, v_cmd: float, lost: tuple[float, ...],
          lo: float, hi: float) -> tuple[float, bool]:
    """One side: ``lost`` holds the back-EMF part of its demand at the four RK4 stages, so the
    demand at stage ``i`` is ``kv V - lost[i]``."""
    d = [kv * v_star - q for q in lost]
    if all(x >= cap - BAND_N for x in d):
        v_b = max((cap + q) / kv for q in lost)      # V >= v_b keeps every stage at +F_max
        v = v_cmd if v_cmd >= v_b else v_b
    elif all(x <= -cap + BAND_N for x in d):
        v_b = min((-cap + q) / kv for q in lost)     # V <= v_b keeps every stage at -F_max
        v = v_cmd if v_cmd <= v_b else v_b
    else:                                            # NaN too: not saturated, as project()
        return v_star, False
    return min(max(v, lo), hi), True


def step_stages(p: RoverParams, start: Sequence[float], u: Sequence[float], dt: float):
    """Body velocities ``(u, v, r)`` at the four RK4 stages of the model step from ``start``
    under ``u`` (the arithmetic of :func:`analytic_model.integrate.rk4_step`)."""
    k = p.coefficients
    h2 = 0.5 * dt
    s1 = (float(start[0]), float(start[1]), float(start[2]))
    a = body_acceleration(*s1, u[0], u[1], k)
    s2 = (s1[0] + h2 * a[0], s1[1] + h2 * a[1], s1[2] + h2 * a[2])
    b = body_acceleration(*s2, u[0], u[1], k)
    s3 = (s1[0] + h2 * b[0], s1[1] + h2 * b[1], s1[2] + h2 * b[2])
    c = body_acceleration(*s3, u[0], u[1], k)
    s4 = (s1[0] + dt * c[0], s1[1] + dt * c[1], s1[2] + dt * c[2])
    return (s1, s2, s3, s4)


def _lost(k, stages):
    """Back-EMF parts of the left and right demands at each stage (as body_acceleration forms
    them: ``back - turn`` and ``back + turn``)."""
    left, right = [], []
    for su, _, sr in stages:
        back, turn = k.side_speed * su, k.side_speed_arm * sr
        left.append(back - turn)
        right.append(back + turn)
    return left, right


def _touches(kv: float, cap: float, u_hat, lost_l, lost_r) -> bool:
    """Whether either side is at its limit (``cap``, within :data:`BAND_N`) at *some* stage. A
    side there for only part of the step is not saturated (its inverse is a point), but the
    forces are no longer linear in the voltages over the step, which the stiction set
    (:mod:`analytic_model.stiction`) assumes: :func:`difference_band` returns None there."""
    return (any(abs(kv * u_hat[0] - q) >= cap for q in lost_l)
            or any(abs(kv * u_hat[1] - q) >= cap for q in lost_r))


def _touches_steps(kv: float, cap: float, u_hat: np.ndarray, lost_l, lost_r) -> np.ndarray:
    """:func:`_touches` over all steps at once; bool, shape (K,)."""
    out = np.zeros(len(u_hat), dtype=bool)
    for j, lost in ((0, lost_l), (1, lost_r)):
        for q in lost:
            out |= np.abs(kv * u_hat[:, j] - q) >= cap
    return out


def _band_bounds(kv: float, cap: float, s, lost_l, lost_r):
    """Lower and upper bounds on ``D = V_R - V_L`` at the sum ``s = V_L + V_R`` that keep every
    stage's demand within ``+-cap``: left ``|kv (s - D) / 2 - q| <= cap``, right
    ``|kv (s + D) / 2 - q| <= cap``. Floats or arrays (the same operations)."""
    lows = [s - 2.0 * (q + cap) / kv for q in lost_l] + [2.0 * (q - cap) / kv - s for q in lost_r]
    highs = [s - 2.0 * (q - cap) / kv for q in lost_l] + [2.0 * (q + cap) / kv - s for q in lost_r]
    return lows, highs


def difference_band(p: RoverParams, u_hat: tuple[float, float], stages) -> tuple[float, float] | None:
    """The voltage differences that keep both sides below the limit over the step, for the stiction
    choice (:mod:`analytic_model.stiction`), or None where GENISA's solution already touches it
    (at some stage; the choice is not made there).

    The stiction set moves ``D = V_R - V_L`` at the sum GENISA found, with the step's motion
    unchanged; it assumes forces linear in the voltages, so it holds only where both sides stay
    below the limit at every stage (within :data:`BAND_N`) at the stages' velocities ``stages``
    (GENISA's accepted step). Returns ``(lo, hi)`` with ``lo <= D* <= hi``; ``(-inf, inf)``
    without a limit.
    """
    k = p.coefficients
    cap = k.traction_limit - BAND_N
    if cap == math.inf:
        return -math.inf, math.inf
    lost_l, lost_r = _lost(k, stages)
    kv = k.side_volt
    if _touches(kv, cap, u_hat, lost_l, lost_r):
        return None
    lows, highs = _band_bounds(kv, cap, u_hat[0] + u_hat[1], lost_l, lost_r)
    return max(lows), min(highs)


def difference_band_steps(p: RoverParams, u_hat: np.ndarray, stages):
    """:func:`difference_band` over all steps at once: ``(lo, hi, touched)``, arrays of shape (K,),
    ``touched`` where the scalar form returns None (``lo``, ``hi`` are then meaningless)."""
    u_hat = np.asarray(u_hat, dtype=float)
    k = p.coefficients
    cap = k.traction_limit - BAND_N
    n = len(u_hat)
    if cap == math.inf:
        return np.full(n, -np.inf), np.full(n, np.inf), np.zeros(n, dtype=bool)
    lost_l, lost_r = _lost(k, stages)
    kv = k.side_volt
    lows, highs = _band_bounds(kv, cap, u_hat[:, 0] + u_hat[:, 1], lost_l, lost_r)
    return (np.maximum.reduce(lows), np.minimum.reduce(highs),
            _touches_steps(kv, cap, u_hat, lost_l, lost_r))


def estimate(p: RoverParams, u_hat: tuple[float, float], u_cmd: tuple[float, float],
             stages, u_limits: tuple[float, float]) -> tuple[tuple[float, float], bool]:
    """The reported ``u_hat`` of one step and whether a side was at its traction limit.

    ``u_hat`` is GENISA's solution, ``u_cmd`` the command held over the step, ``stages`` the
    body velocities at the four RK4 stages of GENISA's accepted step (:func:`step_stages`;
    past the limit they do not depend on the saturated side's voltage).
    """
    k = p.coefficients
    cap = k.traction_limit
    if cap == math.inf:
        return u_hat, False
    kv = k.side_volt
    lo, hi = float(u_limits[0]), float(u_limits[1])
    lost_l, lost_r = _lost(k, stages)
    v_l, sat_l = _side(kv, cap, u_hat[0], u_cmd[0], tuple(lost_l), lo, hi)
    v_r, sat_r = _side(kv, cap, u_hat[1], u_cmd[1], tuple(lost_r), lo, hi)
    return (v_l, v_r), sat_l or sat_r


def estimate_step(p: RoverParams, u_hat: tuple[float, float], u_cmd: tuple[float, float],
                  start: Sequence[float], dt: float,
                  u_limits: tuple[float, float]) -> tuple[tuple[float, float], bool]:
    """:func:`estimate` from the step's start velocities, integrating the stages only when a side
    is at its limit at the first one (a side below it there is not saturated at every stage)."""
    k = p.coefficients
    cap = k.traction_limit
    lost_l, lost_r = _lost(k, ((start[0], start[1], start[2]),))
    if (abs(k.side_volt * u_hat[0] - lost_l[0]) < cap - BAND_N
            and abs(k.side_volt * u_hat[1] - lost_r[0]) < cap - BAND_N):
        return u_hat, False
    return estimate(p, u_hat, u_cmd, step_stages(p, start, u_hat, dt), u_limits)


def project(p: RoverParams, u_hat: np.ndarray, u_cmd: np.ndarray, stages,
            u_limits: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """:func:`estimate` over all steps at once.

    Parameters
    ----------
    u_hat, u_cmd : ndarray, shape (K, 2)
        GENISA's solutions and the commands of steps ``0 .. K-1`` [V].
    stages : 4 x (u, v, r) arrays of shape (K,)
        Body velocities at the RK4 stages of GENISA's accepted steps
        (:attr:`analytic_model.batch.BatchGenisa.stages`).

    Returns
    -------
    (u_hat, saturated)
        The reported estimates (a new array) and the flags of the steps with a side at its
        limit, shape (K,).
    """
    out = np.array(u_hat, dtype=float)
    k = p.coefficients
    cap = k.traction_limit
    sat_any = np.zeros(len(out), dtype=bool)
    if cap == math.inf:
        return out, sat_any
    kv = k.side_volt
    lo, hi = float(u_limits[0]), float(u_limits[1])
    lost_l, lost_r = _lost(k, stages)
    for j, lost in ((0, lost_l), (1, lost_r)):
        d = [kv * out[:, j] - q for q in lost]
        pos = np.logical_and.reduce([x >= cap - BAND_N for x in d])
        neg = np.logical_and.reduce([x <= -cap + BAND_N for x in d])
        vb_pos = np.maximum.reduce([(cap + q) / kv for q in lost])
        vb_neg = np.minimum.reduce([(-cap + q) / kv for q in lost])
        c = u_cmd[:, j]
        v = np.where(pos, np.where(c >= vb_pos, c, vb_pos), np.where(c <= vb_neg, c, vb_neg))
        v = np.minimum(np.maximum(v, lo), hi)
        sat = pos | neg
        out[sat, j] = v[sat]
        sat_any |= sat
    return out, sat_any
