"""Which of GENISA's non-converged steps ask for more than the model's traction limit can give.

A GENISA step that ends above its tolerance is either one Newton did not solve or one no
voltage solves: the target accelerations lie outside what the model can do from that start
(MuJoCo's contact transients ask for more than the traction limit ``F_max`` allows,
docs/genisa.md). This module tells the second kind by a certificate, not by a threshold on
the error, so a step it names is out of the model's reach whatever solver ran.

**The certificate** (a duality bound on the side's mean force). Over a step from a given start,
under any held voltages ``V``, the model's step-mean accelerations are
``y(V) = B_f Fbar(V) + Dbar(V)``: ``Fbar`` the RK4-weighted mean of the two sides' traction
forces over the step's four stages, ``B_f`` the constant force-to-acceleration matrix
(surge ``inv_surge_mass (F_L + F_R)``, yaw ``yaw_arm (F_R - F_L)``) and ``Dbar`` the RK4 mean of
every other term of :func:`analytic_model.dynamics.body_acceleration` (damping, Coriolis,
friction) along the step's path. Row ``s`` of ``B_f^-1``, ``w_s``, picks the mean force of side
``s`` out of any accelerations: ``w_s . y(V) = Fbar_s(V) + w_s . Dbar(V)`` with
``|Fbar_s| <= F_max`` for *every* voltage. So if GENISA stops with side ``s`` at ``+F_max`` at all
four stages (``sigma_s = +1``; ``-1`` at ``-F_max``) and error ``e = t - y(V*)``, the target ``t``
asks for ``sigma_s w_s . e`` newtons more of side ``s`` than the limit (the *excess*), and no
voltage meets it when the excess exceeds ``sup_V sigma_s w_s . (Dbar(V) - Dbar(V*))``, the most
the rest of the dynamics can move between two paths from the same start.

**Bounding the rest.** Stage 1 is the start for every path, so it contributes nothing. A path
that met the target has its stage ``i`` (``c_i`` = 1/2, 1/2, 1 of the step) at
``start + c_i dt a_i-1`` with stage derivatives whose RK4 mean is ``t``; their spread about
the mean comes from the back-EMF and the drift over one step, the same rates that spread
``V*``'s own stage derivatives about theirs. Each stage's velocities therefore lie in the box
spanned by ``V*``'s stage and ``start + c_i dt t``, widened by ``c_i dt`` times twice ``V*``'s own
spread (per component). Every term of the drift is monotone in each velocity separately on
such a box (linear terms, ``tanh``, ``v r``; the turning resistance ``(M_r + M_s q) tanh(r/eps_r)``
is odd and increasing in ``r`` and even in ``u``, so ``u = 0`` is added where the box spans it), so
each term's range over the box is its range over the corners; the sum of the terms' ranges
bounds the variation of ``w_s . D`` there (``|w_s|`` per component: ``1 / (2 inv_surge_mass)`` and
``1 / (2 yaw_arm)``). The sway is not targeted: its stage values lie within ``c_i dt A_v`` of the
start, ``A_v`` a bound on ``|v_dot|`` that holds on the box (the sway equation has no voltage).

The widening (twice ``V*``'s spread) is the one assumption; ``tests/test_reach.py`` checks the
certificate against an exhaustive search over a voltage grid on the model (no certified step is
reachable) and ``benchmarks/studies/genisa_reach.py`` on MuJoCo's runs. A step where the spread
is large (a yaw rate crossing zero through the friction's ``tanh``, where the rest of the
dynamics can move by tens of newtons) is not certified: it stays plainly not converged.
"""

from __future__ import annotations

import math

import numpy as np

from .dynamics import array_clip, body_acceleration
from .params import RoverParams
from .saturation import BAND_N

__all__ = ["beyond_limit", "SPREAD_FACTOR"]

SPREAD_FACTOR = 2.0
"""How much wider than GENISA's last path's own spread of stage derivatives a path that meets
the target may spread (module docstring): the two paths share the start and the step, and the
spread comes from the same back-EMF and drift rates, so a factor 2 covers a path whose forces
differ by up to the whole traction range. Checked, not tuned: ``tests/test_reach.py``."""

_W = np.array([1.0, 2.0, 2.0, 1.0]) / 6.0   # RK4 weights of the stage derivatives
_C = (0.0, 0.5, 0.5, 1.0)                    # where in the step each stage's state lies


def _tanh(x):
    return np.tanh(x)


def _ranges(k, ulo, uhi, vlo, vhi, rlo, rhi):
    """Sums over the drift's terms of each term's range on the box (surge, yaw) [m/s^2, rad/s^2]."""
    ie_v, ie_r = k.inv_smoothing_mps, k.inv_smoothing_radps
    # surge: -d_u u + x_u v r - f_u tanh(u / eps_v)
    s = k.surge_damp * (uhi - ulo) + k.surge_friction * (_tanh(uhi * ie_v) - _tanh(ulo * ie_v))
    corners = np.stack([vlo * rlo, vlo * rhi, vhi * rlo, vhi * rhi])
    s = s + abs(k.surge_coriolis) * (corners.max(0) - corners.min(0))
    # yaw: -d_r r - (f_r + f_s q(u, r)) tanh(r / eps_r), q = r^2 / (r^2 + (u / R0)^2 + eps_r^2)
    y = k.yaw_damp * (rhi - rlo)
    if k.yaw_friction_spin:
        us = [ulo, uhi, np.where((ulo < 0) & (uhi > 0), 0.0, ulo)]
        vals = []
        for uu in us:
            w = uu * k.inv_turn_radius
            for rr in (rlo, rhi):
                r2 = rr * rr
                vals.append((k.yaw_friction + k.yaw_friction_spin * r2 / (r2 + w * w
                             + k.smoothing_radps_sq)) * _tanh(rr * ie_r))
        vals = np.stack(vals)
        y = y + vals.max(0) - vals.min(0)
    else:
        y = y + k.yaw_friction * (_tanh(rhi * ie_r) - _tanh(rlo * ie_r))
    return s, y


def beyond_limit(p: RoverParams, dt: float, start: np.ndarray, targets: np.ndarray,
                 u_hat: np.ndarray, candidates: np.ndarray) -> np.ndarray:
    """Flags of the steps whose targets no voltage meets: a side past the traction limit.

    Parameters
    ----------
    p : RoverParams
    dt : float
        Step length [s].
    start : ndarray (N, 3)
        Body velocities each step starts from.
    targets : ndarray (N, 2)
        Step-mean surge and yaw accelerations GENISA targeted.
    u_hat : ndarray (N, 2)
        Where GENISA stopped [V].
    candidates : ndarray (N,) bool
        The steps to examine (GENISA's non-converged ones); the others are returned False.

    Returns
    -------
    ndarray (N,) bool
        True where the module's certificate shows the target out of the model's reach.
    """
    n = len(start)
    out = np.zeros(n, dtype=bool)
    k = p.coefficients
    cap = k.traction_limit
    idx = np.flatnonzero(np.asarray(candidates, dtype=bool))
    if idx.size == 0 or cap == math.inf:
        return out
    su, sv, sr = (np.asarray(start[idx, i], dtype=float) for i in range(3))
    tu, tr = targets[idx, 0], targets[idx, 1]
    vl, vr = u_hat[idx, 0], u_hat[idx, 1]
    # V*'s RK4 stages and derivatives (analytic_model.integrate.rk4_step's arithmetic)
    st, der = [(su, sv, sr)], []
    for i in range(4):
        a = body_acceleration(*st[-1], vl, vr, k, np.tanh, array_clip)
        der.append(a)
        if i < 3:
            c = 1.0 if i == 2 else 0.5
            st.append(tuple(x + c * dt * ai for x, ai in zip(st[0], a)))
    mean = [sum(w * d[j] for w, d in zip(_W, der)) for j in range(3)]
    e_u, e_r = tu - mean[0], tr - mean[2]
    spread = [SPREAD_FACTOR * np.max([np.abs(d[j] - mean[j]) for d in der], axis=0)
              for j in range(3)]
    # A side at its limit at every stage, and the force it would need beyond it [N]
    kv, kd, kdh = k.side_volt, k.side_speed, k.side_speed_arm
    excess = np.full(idx.size, -np.inf)
    for v, sign_turn, w_u, w_r in ((vl, 1.0, 0.5 / k.inv_surge_mass, -0.5 / k.yaw_arm),
                                   (vr, -1.0, 0.5 / k.inv_surge_mass, 0.5 / k.yaw_arm)):
        dem = [kv * v - kd * s[0] + sign_turn * kdh * s[2] for s in st]
        pos = np.logical_and.reduce([d >= cap - BAND_N for d in dem])
        neg = np.logical_and.reduce([d <= -cap + BAND_N for d in dem])
        sigma = np.where(pos, 1.0, np.where(neg, -1.0, np.nan))
        need = sigma * (w_u * e_u + w_r * e_r)
        excess = np.where(np.isfinite(need) & (need > excess), need, excess)
    # The most the rest of the dynamics can move, paths from the same start (module docstring)
    a_v = ((np.abs(su) + dt * (np.abs(tu) + spread[0])) * (np.abs(sr) + dt * (np.abs(tr) + spread[2]))
           + k.sway_drag * (np.abs(sv) + 0.1) + k.sway_friction)
    bound = np.zeros(idx.size)
    for i in range(1, 4):
        c = _C[i]
        s = st[i]
        u_t, r_t = su + c * dt * tu, sr + c * dt * tr
        ulo = np.minimum(s[0], u_t) - c * dt * spread[0]
        uhi = np.maximum(s[0], u_t) + c * dt * spread[0]
        rlo = np.minimum(s[2], r_t) - c * dt * spread[2]
        rhi = np.maximum(s[2], r_t) + c * dt * spread[2]
        vlo, vhi = sv - c * dt * a_v, sv + c * dt * a_v
        ru, ry = _ranges(k, ulo, uhi, vlo, vhi, rlo, rhi)
        bound += _W[i] * (0.5 / k.inv_surge_mass * ru + 0.5 / k.yaw_arm * ry)
    out[idx] = np.isfinite(excess) & (excess > bound)
    return out
