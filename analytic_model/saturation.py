"""The input estimate at the traction limit: the set-valued inverse of a saturated side.

The model passes at most ``F_max`` of traction force per side
(:attr:`~analytic_model.params.RoverParams.traction_limit_n`, :mod:`analytic_model.dynamics`):
``F_s = clip(D_s, -F_max, F_max)`` with the motors' demand ``D_s = gamma (k_v V_s - k_d u_s)``.
Past the limit the voltage no longer reaches the chassis, so on a step where a side is at its
limit every voltage that keeps it there explains the measurements equally well: the inverse is a
half-line of voltages, not a point. (Where the measured acceleration asks for more than
``F_max``, no voltage meets it: GENISA stops with the step flagged not converged, its iterate
somewhere past the limit.) This is the surge counterpart of the yaw stiction of
:mod:`analytic_model.stiction`, and it is treated the same way: GENISA's own iterate (its flags,
its warm start, the drift-bounded generator's pose) is left alone, and only the *reported*
``u_hat`` is chosen in the set.

Per step ``k``, side ``s``, at the measured start velocities (``u_s = u -/+ (B_eff/2) r``):

1. **Saturated side.** GENISA's solution asks for ``|D_s*| >= F_max`` (within
   :data:`BAND_N`), with sign ``sigma``.
2. **The consistent set.** ``{V : sigma D_s(V) >= F_max}``: ``V >= V_b`` for ``sigma = +1``,
   ``V <= V_b`` for ``sigma = -1``, with the boundary ``V_b = (sigma F_max / gamma + k_d u_s) / k_v``,
   intersected with the voltage limits.
3. **The point reported.** The command projected on the set: the command itself when it keeps
   the side at its limit (``r_u = 0``: nothing the sensors see contradicts it), else the boundary
   (the least change to the command that explains the step). An input fault that moves the
   command's side out of saturation shows; one that keeps it saturated cannot be seen and is not
   claimed.

:func:`estimate` is the tick form (:class:`analytic_model.onboard.OnboardFDI`); :func:`project`
the vectorised one (:func:`analytic_model.batch.fdi_columns`). They give the same numbers (the
same operations). Each step with a saturated side is flagged (``genisa.saturated`` in
``timeseries.csv``, ``saturated_steps`` in ``summary.json``).
"""

from __future__ import annotations

import math

import numpy as np

from .params import RoverParams

__all__ = ["BAND_N", "estimate", "project"]

BAND_N = 1e-6
"""A side within this of its limit counts as at it [N]. GENISA meets the accelerations to 1e-10
m/s^2, about 2e-9 N on this rover, so a solution *at* the limit (the model as its own plant,
driven past it) lands on either side of it by rounding; 1e-6 N (5e-8 m/s^2, far below any
sensor's resolution) takes those as saturated, and the two forms of the FDI, whose solutions
differ within the tolerance, flag the same steps."""


def _side(kv: float, kd: float, cap: float, lo: float, hi: float, v_star: float, v_cmd: float,
          u_side: float) -> tuple[float, bool]:
    d_star = kv * v_star - kd * u_side
    if not abs(d_star) >= cap - BAND_N:          # NaN: not saturated, as project()
        return v_star, False
    sigma = 1.0 if d_star > 0.0 else -1.0
    v_b = (sigma * cap + kd * u_side) / kv
    if sigma * (kv * v_cmd - kd * u_side) >= cap:
        v = v_cmd
    else:
        v = v_b
    return min(max(v, lo), hi), True


def estimate(p: RoverParams, u_hat: tuple[float, float], u_cmd: tuple[float, float], su: float,
             sr: float, u_limits: tuple[float, float]) -> tuple[tuple[float, float], bool]:
    """The reported ``u_hat`` of one step and whether a side was at its traction limit.

    ``u_hat`` is GENISA's solution, ``u_cmd`` the command held over the step, ``su``, ``sr`` the
    measured surge speed and yaw rate at its start.
    """
    k = p.coefficients
    cap = k.traction_limit
    if cap == math.inf:
        return u_hat, False
    kv, kd, hb = k.side_volt, k.side_speed, k.half_track
    lo, hi = float(u_limits[0]), float(u_limits[1])
    v_l, sat_l = _side(kv, kd, cap, lo, hi, u_hat[0], u_cmd[0], su - hb * sr)
    v_r, sat_r = _side(kv, kd, cap, lo, hi, u_hat[1], u_cmd[1], su + hb * sr)
    return (v_l, v_r), sat_l or sat_r


def project(p: RoverParams, u_hat: np.ndarray, u_cmd: np.ndarray, start: np.ndarray,
            u_limits: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """:func:`estimate` over all steps at once.

    Parameters
    ----------
    u_hat, u_cmd : ndarray, shape (K, 2)
        GENISA's solutions and the commands of steps ``0 .. K-1`` [V].
    start : ndarray, shape (K, 3)
        Measured body velocities ``[u, v, r]`` at the start of each step.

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
    kv, kd, hb = k.side_volt, k.side_speed, k.half_track
    lo, hi = float(u_limits[0]), float(u_limits[1])
    su, sr = start[:, 0], start[:, 2]
    for j, u_side in ((0, su - hb * sr), (1, su + hb * sr)):
        d_star = kv * out[:, j] - kd * u_side
        sat = np.abs(d_star) >= cap - BAND_N
        sigma = np.where(d_star > 0.0, 1.0, -1.0)
        v_b = (sigma * cap + kd * u_side) / kv
        keep = sigma * (kv * u_cmd[:, j] - kd * u_side) >= cap
        v = np.minimum(np.maximum(np.where(keep, u_cmd[:, j], v_b), lo), hi)
        out[sat, j] = v[sat]
        sat_any |= sat
    return out, sat_any
