"""The input estimate while the rover is not turning: the set-valued inverse of Coulomb stiction.

The model's turning resistance ``M_r tanh(r / eps_r)`` (:mod:`analytic_model.dynamics`) is a
smooth stand-in for Coulomb's law ``M_r sign(r)``, which is *set-valued* at ``r = 0``: a rover
that is not turning can carry any yaw moment up to ``M_r``, so over a step on which it does not
turn, every voltage difference ``D = V_R - V_L`` whose drive the turning resistance can hold
explains the measurements equally well. GENISA's smooth solution ``D*`` is one point of that
set: the one the tanh picks, where a measured ``r`` near 0 asks for a friction moment near 0
and so a drive near 0, whatever the rover was actually given. On the paper's serpentine the
MuJoCo rover runs straight for a third of the time with a commanded difference of up to 1 V
that its contacts hold (measured), and there ``D*`` reads that commanded difference as a fault:
the nominal input residuals' 1 s mean reaches 0.45 V.

What this module does, per GENISA step ``k`` (``u_hat_k`` explains ``y_k -> y_k+1``):

1. **Stuck step.** ``|y_r,k| <= band`` and ``|y_r,k+1| <= band``, with ``band`` the model's own
   smoothing width ``eps_r`` by default (inside it the smooth law is the regularised stiction).
2. **The consistent set.** The step-mean yaw equation, with the friction moment free in
   ``[-M_r, M_r]`` instead of fixed at its smooth value ``M_r t`` (``t = tanh(r_mid / eps_r)``,
   ``r_mid`` the mean of the two measured rates), holds for

   ``D in [D* + (f_r / g_r)(-1 - t), D* + (f_r / g_r)(1 - t)]``,

   ``g_r`` the yaw acceleration per volt of ``D`` and ``f_r = M_r / I_r``
   (:class:`~analytic_model.params.ModelCoefficients` ``volt_yaw``, ``yaw_friction``), intersected
   with the voltage limits. The surge equation fixes the sum ``S* = V_L + V_R`` as before.
3. **The point reported.** The set says nothing about where in it the truth is, so the estimate
   keeps what the rover last *saw*: the commanded difference plus the mean yaw residual
   ``D* - D_cmd`` of the last ``hold_s`` seconds of steps that were not stuck (0 until there
   have been that many: a few start-up steps of landing chatter are no basis), projected on the
   set. A fault on one motor that began while the rover was turning (so the residual saw it) is
   carried through the straight stretch instead of fading to "no fault"; in fault-free running
   the held residual is the small turning mismatch. A fault that begins *while* the rover is
   stuck and keeps it stuck moves nothing the sensors see: it shows in the sum (surge) only, as
   ``-f/2`` on both sides, until the rover turns again: the measurements cannot say which side
   it is on, and the detector isolates input faults on the steps that can
   (:func:`analytic_model.evaluation.evaluate`, the ``yaw_stuck`` flags).
4. **What a turning step feeds the hold.** Not the whole residual ``D* - D_cmd``: the same
   Coulomb law on a step that turns fixes the friction moment at ``M_r sign(r)``, and the
   smooth law's ``M_r t`` falls short of it by ``M_r (1 - |t|)``, which is large only near the
   band (the 4WD3's ``eps_r`` is raised to what RK4 integrates, 0.060 rad/s, and its ``width``
   is 3.5 V: 0.79 V between the two readings at 0.062 rad/s; the Jackal's 0.95 V and 0.02
   rad/s leave 0.23 V at one ``eps_r``, nothing measurable from three). A commanded difference
   between the two readings is explained and feeds 0; the part beyond the nearer one is fed
   (:func:`_unexplained`). Fed whole, the turning mismatch of a gentle turn's last second
   (0.25 V on the 4WD3 leaving a turn at -0.06 rad/s, the rover holding more moment than tanh
   gives there) was held through the 10 s straight after it and raised a false alarm
   (docs/detection.md, "The sprint's straight after a gentle turn").

Only ``u_hat`` changes. GENISA's own iterate (and so its warm start, its flags and the pose the
drift-bounded generator dead-reckons from its steps) stays the smooth solution, which moves the
model exactly as the set's other points would (the rover does not turn). Steps GENISA did not
converge on are left as they are (flagged there). Each stuck step is flagged
(``genisa.yaw_stuck`` in ``timeseries.csv``, ``yaw_stuck_steps`` in ``summary.json``).

:class:`YawStiction` is the tick form (:class:`analytic_model.onboard.OnboardFDI`);
:func:`project` the vectorised one (:func:`analytic_model.batch.fdi_columns`). They agree to
rounding (the held mean is summed in a different order).
"""

from __future__ import annotations

import math
from collections import deque
from typing import Callable

import numpy as np

from .evaluation import observed_mean
from .params import RoverParams

__all__ = ["HOLD_S", "YawStiction", "project"]

HOLD_S = 1.0
"""Seconds of non-stuck yaw residual averaged into the held value (the detector's r_u window)."""


def _hold_len(dt: float, hold_s: float) -> int:
    if not (math.isfinite(hold_s) and hold_s > 0.0):
        raise ValueError(f"hold_s must be a positive number of seconds, got {hold_s!r}")
    return max(1, int(round(hold_s / dt)))


def _unexplained(e, width, sign_r, t):
    """The part of a turning step's yaw residual ``e = D* - D_cmd`` that the model's friction
    law cannot explain: 0 where the commanded difference lies between the smooth law's
    reading and Coulomb's, else its distance to the nearer of the two, signed as ``e``.

    On a step that turns, Coulomb's law fixes the friction moment at ``M_r sign(r)``; the model
    uses its smooth stand-in ``M_r tanh(r / eps_r)``, whose width ``eps_r`` is a numerical choice
    (the 4WD3's is raised to what RK4 can integrate at the control step, ``calibrate
    .fit_integrable``), not a property of the contacts. So the model states the moment only
    between the two, and the difference only between ``D*`` (the smooth reading) and
    ``D* + width (sign(r) - t)`` (Coulomb's), ``width = M_r / (I_r volt_yaw)`` and
    ``t = tanh(r_mid / eps_r)``: the same Coulomb stiction as the stuck set, for a rover that
    turns. Floats or arrays (``sign_r`` 0 for ``r_mid = 0``)."""
    c = width * (sign_r - t)                  # Coulomb's reading minus the smooth one [V]
    x = -e                                    # D_cmd - D*
    if isinstance(c, float):
        if not math.isfinite(c):              # a NaN rate: no interval, the residual as it is
            return e
        return min(max(x, min(0.0, c)), max(0.0, c)) - x
    c = np.where(np.isfinite(c), c, 0.0)
    return np.clip(x, np.minimum(0.0, c), np.maximum(0.0, c)) - x


def _band(p: RoverParams, band: float | None) -> float:
    b = p.friction_smoothing_radps if band is None else float(band)
    if not (math.isfinite(b) and b >= 0.0):
        raise ValueError(f"band must be a non-negative yaw rate in rad/s, got {band!r}")
    return b


class YawStiction:
    """Tick-form set-valued yaw estimate (module docstring).

    Parameters
    ----------
    p : RoverParams
    dt : float
        Control period [s].
    u_limits : (float, float)
        Voltage limits [V]; the reported estimate stays within them.
    band : float, optional
        Yaw-rate band of a stuck step [rad/s]; default ``p.friction_smoothing_radps``.
    hold_s : float
        Window of the held yaw residual [s].
    """

    def __init__(self, p: RoverParams, dt: float, u_limits: tuple[float, float],
                 band: float | None = None, hold_s: float = HOLD_S):
        k = p.coefficients
        self.width = k.yaw_friction / k.volt_yaw       # V of D the stiction can hold
        self.ie_r = k.inv_smoothing_radps
        self.band = _band(p, band)
        self.lo, self.hi = float(u_limits[0]), float(u_limits[1])
        self._hist: deque[float] = deque(maxlen=_hold_len(dt, hold_s))
        self._hold: float | None = None    # the held mean, until the next residual is fed

    def estimate(self, u_hat: tuple[float, float], u_cmd: tuple[float, float], r0: float,
                 r1: float, converged: bool,
                 below_limit: Callable[[], tuple[float, float] | None] | None = None,
                 ) -> tuple[tuple[float, float], bool]:
        """The reported ``u_hat`` of one step and whether the step was stuck.

        ``u_hat`` is GENISA's solution, ``u_cmd`` the command held over the step, ``r0``, ``r1``
        the measured yaw rates at its ends. ``below_limit``, called only on a step that would be
        stuck, gives the differences ``D`` that keep both sides below their traction limit over
        the step (:func:`analytic_model.saturation.difference_band`): the set above assumes
        forces linear in the voltages, so it is intersected with them; None where GENISA's
        solution is at the limit at some stage, and the step is then left as it is, neither
        stuck nor held (as ``project``'s ``at_limit``).
        """
        limited, band = below_limit is not None, None
        if limited and converged and abs(r0) <= self.band and abs(r1) <= self.band:
            band = below_limit()        # only on a step that would be stuck
        return self.estimate_banded(u_hat, u_cmd, r0, r1, converged, limited, band)

    def estimate_banded(self, u_hat: tuple[float, float], u_cmd: tuple[float, float], r0: float,
                        r1: float, converged: bool, limited: bool,
                        band: tuple[float, float] | None) -> tuple[tuple[float, float], bool]:
        """:meth:`estimate` with ``below_limit``'s answer known beforehand: ``limited`` (a
        ``below_limit`` given), ``band`` what it returns on a step that would be stuck
        (unread elsewhere). The tick form's usual step, whose band the compiled tick forms
        (:func:`analytic_model.onboard.kernel.fdi_tick`): the same results and history."""
        d_star = u_hat[1] - u_hat[0]
        if not converged:
            return u_hat, False
        if not (abs(r0) <= self.band and abs(r1) <= self.band):   # NaN: not stuck, as project()
            r_mid = 0.5 * (r0 + r1)
            self._hist.append(_unexplained(d_star - (u_cmd[1] - u_cmd[0]), self.width,
                                           math.copysign(1.0, r_mid) if r_mid else 0.0,
                                           math.tanh(r_mid * self.ie_r)))
            self._hold = None
            return u_hat, False
        if not limited:
            band = None
        elif band is None:
            return u_hat, False
        if self._hold is None:         # once per stuck stretch: nothing is fed during one
            full = len(self._hist) == self._hist.maxlen
            self._hold = sum(self._hist) / len(self._hist) if full else 0.0
        hold = self._hold
        s = u_hat[0] + u_hat[1]
        t = math.tanh(0.5 * (r0 + r1) * self.ie_r)
        lo = max(d_star + self.width * (-1.0 - t), s - 2.0 * self.hi, 2.0 * self.lo - s)
        hi = min(d_star + self.width * (1.0 - t), s - 2.0 * self.lo, 2.0 * self.hi - s)
        if band is not None:
            lo, hi = max(lo, band[0]), min(hi, band[1])
        if lo > hi:            # only for a u_hat outside the limits (D* is always in the set)
            return u_hat, True
        d = min(max(u_cmd[1] - u_cmd[0] + hold, lo), hi)
        return (0.5 * (s - d), 0.5 * (s + d)), True


def project(p: RoverParams, dt: float, u_hat: np.ndarray, u_cmd: np.ndarray, r: np.ndarray,
            converged: np.ndarray, u_limits: tuple[float, float], band: float | None = None,
            hold_s: float = HOLD_S, skip: np.ndarray | None = None,
            at_limit: np.ndarray | None = None,
            d_band: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """:class:`YawStiction` over all steps at once.

    ``skip`` (bool, shape (K,)) marks steps the tick form is not called on (a side at its
    traction limit throughout, :mod:`analytic_model.saturation`): left as they are, neither stuck
    nor fed into the held residual. ``at_limit`` (bool, shape (K,)) marks steps with a side at its
    limit at some stage (``touched`` of :func:`analytic_model.saturation.difference_band_steps`): those that would be
    stuck are treated as ``skip``'s, as the tick form's ``below_limit`` returning None.
    ``d_band`` (``(lo, hi)``, shape (K,) each) bounds the difference on the other steps, as the
    tick form's ``below_limit`` (:func:`analytic_model.saturation.difference_band_steps`).

    Parameters
    ----------
    u_hat, u_cmd : ndarray, shape (K, 2)
        GENISA's solutions and the commands of steps ``0 .. K-1`` [V].
    r : ndarray, shape (K + 1,)
        Measured yaw rates ``y_r,0 .. y_r,K`` [rad/s].
    converged : ndarray of bool, shape (K,)

    Returns
    -------
    (u_hat, stuck)
        The reported estimates (a new array) and the stuck flags, shape (K,).
    """
    k = p.coefficients
    width = k.yaw_friction / k.volt_yaw
    b = _band(p, band)
    n_hold = _hold_len(dt, hold_s)
    lo_u, hi_u = float(u_limits[0]), float(u_limits[1])
    out = np.array(u_hat, dtype=float)
    conv = np.asarray(converged, dtype=bool)
    d_star = out[:, 1] - out[:, 0]
    d_cmd = u_cmd[:, 1] - u_cmd[:, 0]
    in_band = np.abs(r) <= b
    stuck = in_band[:-1] & in_band[1:] & conv
    left = np.zeros(len(stuck), dtype=bool)
    if skip is not None:
        left |= np.asarray(skip, dtype=bool)
    if at_limit is not None:
        left |= np.asarray(at_limit, dtype=bool) & stuck
    stuck &= ~left
    conv = conv & ~left
    feed = conv & ~stuck
    # Held value at each step: mean of the last n_hold fed residuals before it, 0 until there
    # are n_hold of them.
    hold = np.zeros(len(feed))
    r_mid = 0.5 * (r[:-1] + r[1:])
    t = np.tanh(r_mid * k.inv_smoothing_radps)
    seen = _unexplained(d_star - d_cmd, width, np.sign(r_mid), t)
    hold[1:] = observed_mean(seen, ~feed, n_hold)[:-1]
    s = out[:, 0] + out[:, 1]
    lo = np.maximum.reduce([d_star + width * (-1.0 - t), s - 2.0 * hi_u, 2.0 * lo_u - s])
    hi = np.minimum.reduce([d_star + width * (1.0 - t), s - 2.0 * lo_u, 2.0 * hi_u - s])
    if d_band is not None:
        lo, hi = np.maximum(lo, d_band[0]), np.minimum(hi, d_band[1])
    move = stuck & (lo <= hi)
    d = np.minimum(np.maximum(d_cmd + hold, lo), hi)
    out[move, 0] = 0.5 * (s[move] - d[move])
    out[move, 1] = 0.5 * (s[move] + d[move])
    return out, stuck
