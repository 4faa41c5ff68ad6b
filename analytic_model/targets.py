"""GENISA's targets and start states from the measurements: differenced velocities, or a Kalman
filter that fuses the accelerometer with the velocity sensor.

GENISA inverts one control step at a time: from the body velocities at ``t_k`` it finds the
voltages whose model step has the given step-mean surge and yaw accelerations. This module says
where those two things come from. It sees the measured channels only (``y.*``), never the truth.

``filter=None`` (the paper's form, and the ideal sensors')
    Start at the measured velocities ``y_k``; targets the differenced measured velocities
    ``(y_k+1 - y_k) / dt``. Velocity noise enters the targets amplified by ``sqrt(2) / dt``: with
    the ``default`` 0.02 m/s, 2.8 m/s^2 of surge acceleration noise, past the traction limit on
    one step in nine.

:class:`TargetFilter` (noisy sensors)
    **Surge**: a Kalman filter with state ``[u, b]``, the surge speed and the accelerometer's
    bias. The accelerometer's sample at ``t_k+1`` is the mean specific force over step ``k``
    (:mod:`mujoco_rover.sensors`), ``f_x = u_dot - v r`` in body axes on level ground, so the
    step-mean surge acceleration is, without differencing anything::

        a_u,k = f_x,k+1 - b_k + v_k r_mid,k

    (``v_k`` the measured sway speed, ``r_mid`` the mean of the two gyro readings: the coupling
    at mid-step; ``b_k`` the bias estimate at ``t_k``). The filter predicts
    ``u_k+1 = u_k + dt a_u,k``, ``b_k+1 = b_k`` (a random walk of ``bias_rw`` per sqrt(s)), and
    corrects with the measured surge speed at each fresh velocity sample (every tick, or every
    ``velocity_period`` ticks for a 10 Hz GNSS held between fixes: a held value is not a new
    measurement). GENISA's step ``k`` starts at the filter's ``u_k`` (posterior) and targets
    ``a_u,k``. The gains follow the covariance recursion from the prior ``P_0`` and do not depend
    on the data (:func:`kalman_gains`).
    **Sway** is not a target; its start stays the measured ``v``. (Filtering it with ``f_y``
    too was tried: the roll of the rocking chassis enters ``f_y`` as ``g sin(phi)`` and the
    filter's ``v`` took it as a bias, which made the dead-reckoned pose drift more: peak
    ``r_y.y`` 0.214 m against 0.199 m on paper-nominal with ``default``, seed 1.)
    **Yaw**: no sensor measures the yaw acceleration, and the gyro is good: its differenced noise
    (``sqrt(2) 0.002 / 0.01 = 0.28 rad/s^2``) does not take steps past the traction limit
    (measured: true surge targets with the noisy gyro differenced converge on as many steps as
    true targets of both, 52 of 9999 not converged on paper-nominal with ``default``). So the yaw
    target stays the differenced gyro and the start the measured yaw rate.

Timing and lag. The surge target of step ``k`` is the accelerometer's mean over that very step,
bias-corrected: it has no filter lag; only the bias estimate lags, and the bias is constant or
slow. Like the differenced velocities it is known at ``t_k+1`` (one tick after the step starts),
so ``u_hat_k`` is compared with ``u_k``, the voltage held over that step, in row ``k``: no shift of
the residual's timing is needed, and none is made. (A filter that estimated the acceleration
from velocities alone, e.g. a constant-acceleration Kalman filter, would lag by its time constant
and would need the comparison with ``u_k-d``; the accelerometer is what avoids it.) The start
speed is the filter's posterior at ``t_k``, whose error is what the velocity noise leaves after
the fusion (:func:`steady_state_variance`).

An input fault changes the true acceleration, which the accelerometer and the velocity sensor see
alike: nothing for the bias state to absorb, and ``r_u`` steps at once. A velocity-sensor step
looks to the filter like an accelerometer bias, so it leaks into ``r_u`` as a transient of the
bias loop's time constant (seconds), besides its step in ``r_y.u``.

Both forms use this module: :class:`TargetEstimator` tick by tick (:mod:`analytic_model.onboard`),
:func:`estimate` over a log (:mod:`analytic_model.batch`), the latter by running the former's
arithmetic over lists, so the two give the same numbers to the bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Sequence

import numpy as np

__all__ = ["TargetFilter", "TargetEstimator", "estimate", "kalman_gains", "steady_state_variance"]


@dataclass(frozen=True)
class TargetFilter:
    """Tuning of the surge Kalman filter, from the sensors' datasheets (all 1 sigma).

    Parameters
    ----------
    accel_sigma : float
        White noise of one accelerometer sample (the mean over a control period), m/s^2.
    velocity_sigma : float
        White noise of one velocity sample, m/s.
    velocity_period : int
        Control ticks between fresh velocity samples (1: every tick; 10: a 10 Hz GNSS at a 100 Hz
        control rate). Samples at ticks ``k % velocity_period == 0``.
    bias_sigma0 : float
        Prior sigma of the accelerometer bias (its turn-on offset), m/s^2.
    bias_rw : float
        Random walk of the bias, m/s^2/sqrt(s) (a small value keeps the filter adapting).
    grade_sigma0 : float
        Prior sigma of each world-frame component of the ground's gradient times ``g``, m/s^2;
        0 (the default): no grade states. With it the filter's state is ``[u, b, G_e, G_n]``
        and the accelerometer reads ``f_x = u_dot - v r + b + G_e cos(psi) + G_n sin(psi)``
        (gravity along the heading on a slope, uphill positive; :mod:`analytic_model.adapt`):
        a uniform slope is constant in the world frame and its along-heading part turns with
        the heading, which a bias state cannot follow (measured: the filter's speed ran to
        2.85 m/s against 0.95 on an 8 degree slope, and GENISA pinned at 12 V).
    grade_rw : float
        Random walk of the gradient components, m/s^2/sqrt(s) (the terrain's slope changing
        under the rover).
    """

    accel_sigma: float
    velocity_sigma: float
    velocity_period: int = 1
    bias_sigma0: float = 0.2
    bias_rw: float = 1e-4
    grade_sigma0: float = 0.0
    grade_rw: float = 0.0

    def __post_init__(self) -> None:
        for name in ("accel_sigma", "velocity_sigma", "bias_sigma0", "bias_rw", "grade_sigma0",
                     "grade_rw"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"TargetFilter.{name} must be a finite number >= 0, got {v!r}")
        if self.velocity_sigma <= 0:
            raise ValueError("TargetFilter.velocity_sigma must be > 0")
        if not (isinstance(self.velocity_period, int) and self.velocity_period >= 1):
            raise ValueError(f"TargetFilter.velocity_period must be an int >= 1, "
                             f"got {self.velocity_period!r}")


def _predict(p00, p01, p11, dt, qa, qb):
    """Covariance prediction with ``F = [[1, -dt], [0, 1]]`` (the bias enters the speed with a
    minus sign), ``Q = diag(dt^2 sigma_a^2, dt bias_rw^2)``."""
    n00 = p00 - 2.0 * dt * p01 + dt * dt * p11 + qa
    n01 = p01 - dt * p11
    return n00, n01, p11 + qb


def _covariance_step(p, dt, qa, qb, r, fresh):
    """One tick of the covariance recursion; returns (posterior, gain (k0, k1) or None)."""
    p00, p01, p11 = _predict(*p, dt, qa, qb)
    if not fresh:
        return (p00, p01, p11), None
    s = p00 + r
    k0, k1 = p00 / s, p01 / s
    return (p00 - k0 * p00, p01 - k0 * p01, p11 - k1 * p01), (k0, k1)


def _noise(tf: TargetFilter, dt: float) -> tuple[float, float, float]:
    """``(q_speed, q_bias, r)``: the process noise the accelerometer puts on the speed per tick,
    the bias random walk's per tick, the velocity sample's variance."""
    return (dt * tf.accel_sigma) ** 2, dt * tf.bias_rw ** 2, tf.velocity_sigma ** 2


#: The gains are frozen once a whole velocity period changes them by less than this (relative):
#: from then on the filter is the periodic steady-state one (tick 7814 for ``default``, 13620 for
#: ``field``, measured); the difference is far below the data's rounding effects.
FREEZE_RTOL = 1e-9


@lru_cache(maxsize=32)
def _gain_schedule(tf: TargetFilter, dt: float) -> tuple[tuple, tuple]:
    """``(prefix, period)``: the gains of ticks ``0 .. len(prefix)-1``, then ``period`` repeated."""
    qa, qb, r = _noise(tf, dt)
    p = (r, 0.0, tf.bias_sigma0 ** 2)
    m = tf.velocity_period
    out: list = [None]
    k = 0
    for k in range(1, 10_000_000):
        p, g = _covariance_step(p, dt, qa, qb, r, k % m == 0)
        out.append(g)
        if g is not None and k >= 2 * m:
            h = out[k - m]
            if (abs(g[0] - h[0]) <= FREEZE_RTOL * abs(g[0])
                    and abs(g[1] - h[1]) <= FREEZE_RTOL * abs(g[1])):
                break
    # the last full period (ticks k-m+1 .. k) repeats from tick k+1 on
    return tuple(out), tuple(out[k - m + 1:k + 1])


def kalman_gains(tf: TargetFilter, dt: float, n: int) -> list:
    """The gains ``(k_speed, k_bias)`` of ticks ``0 .. n-1`` (None where no fresh sample, and at
    tick 0, where the first sample sets the speed and the bias prior is ``bias_sigma0``): they do
    not depend on the data, and are frozen at their periodic steady state once it is reached
    (:data:`FREEZE_RTOL`). Cached per filter; the same gains as :class:`TargetEstimator`'s."""
    prefix, period = _gain_schedule(tf, float(dt))
    if n <= len(prefix):
        return list(prefix[:n])
    rest = n - len(prefix)
    m = len(period)
    return list(prefix) + list(period) * (rest // m) + list(period[:rest % m])


def steady_state_variance(tf: TargetFilter, dt: float, ticks: int = 200_000) -> float:
    """The speed estimate's posterior error variance after ``ticks`` ticks of the covariance
    recursion (its steady state for ``velocity_period = 1``), m^2/s^2."""
    qa, qb, r = _noise(tf, dt)
    p = (r, 0.0, tf.bias_sigma0 ** 2)
    for k in range(1, ticks):
        p, _ = _covariance_step(p, dt, qa, qb, r, k % tf.velocity_period == 0)
    return p[0]


class _GradeFilter:
    """The surge filter with the grade states (``TargetFilter.grade_sigma0 > 0``): state
    ``[u, b, G_e, G_n]``, covariance 4 x 4 (Python floats). Its gains depend on the heading, so
    they are computed tick by tick; :class:`TargetEstimator` and :func:`estimate` both run
    :meth:`step`, so the two forms agree to the bit."""

    def __init__(self, tf: TargetFilter, dt: float, u0: float):
        self.dt = dt
        self.qa, self.qb, self.r = _noise(tf, dt)
        self.qg = dt * tf.grade_rw ** 2
        self.period = tf.velocity_period
        self.x = [u0, 0.0, 0.0, 0.0]
        g2 = tf.grade_sigma0 ** 2
        self.P = [[self.r, 0.0, 0.0, 0.0], [0.0, tf.bias_sigma0 ** 2, 0.0, 0.0],
                  [0.0, 0.0, g2, 0.0], [0.0, 0.0, 0.0, g2]]

    def step(self, k: int, fx: float, v0: float, r0: float, r1: float, psi0: float,
             u_meas: float) -> tuple[float, float]:
        """Tick ``k``: the step's surge target and the posterior speed."""
        dt, x, P = self.dt, self.x, self.P
        c, s = math.cos(psi0), math.sin(psi0)
        a_u = fx - x[1] - x[2] * c - x[3] * s + v0 * (0.5 * (r0 + r1))
        x[0] += dt * a_u
        # P <- F P F' + Q, F = I with row 0 = [1, -dt, -dt c, -dt s]
        f = (1.0, -dt, -dt * c, -dt * s)
        row = [sum(f[j] * P[j][i] for j in range(4)) for i in range(4)]   # (F P)[0, :]
        p00 = sum(row[j] * f[j] for j in range(4))
        for i in range(1, 4):
            v = sum(P[i][j] * f[j] for j in range(4))                      # (P F')[i, 0]
            P[i][0] = P[0][i] = v
        P[0][0] = p00 + self.qa
        P[1][1] += self.qb
        P[2][2] += self.qg
        P[3][3] += self.qg
        if k % self.period == 0:
            S = P[0][0] + self.r
            K = [P[i][0] / S for i in range(4)]
            e = u_meas - x[0]
            for i in range(4):
                x[i] += K[i] * e
            p0 = list(P[0])
            for i in range(4):
                for j in range(4):
                    P[i][j] -= K[i] * p0[j]
        return a_u, x[0]


class TargetEstimator:
    """GENISA's start velocities and targets, tick by tick (module docstring).

    Parameters
    ----------
    dt : float
        Control period, s.
    tf : TargetFilter or None
        None: the measured velocities and their differences (the paper's form).

    After :meth:`step` with tick ``k``'s data (``k >= 1``), :attr:`start` holds the velocities
    ``[u, v, r]`` GENISA's step ``k - 1`` starts from, :attr:`target` its step-mean surge and yaw
    accelerations, and :attr:`nu` the estimate at ``t_k`` (the start of the next step).
    """

    def __init__(self, dt: float, tf: TargetFilter | None = None):
        self.dt, self.tf = dt, tf
        self.nu: list[float] | None = None
        self.start: list[float] | None = None
        self.target: tuple[float, float] | None = None
        self._k = 0
        self._bx = 0.0
        if tf is not None:
            self._prefix, self._period = _gain_schedule(tf, float(dt))

    def _gain(self, k: int):
        if k < len(self._prefix):
            return self._prefix[k]
        return self._period[(k - len(self._prefix)) % len(self._period)]

    def step(self, y: Sequence[float], acc: Sequence[float] | None = None) -> None:
        """Take tick ``k``: ``y_k`` (6,) and the accelerometer's ``[f_x, f_y]`` (its mean over
        step ``k - 1``; unused without a filter)."""
        dt = self.dt
        k = self._k
        self._k += 1
        v, r = float(y[1]), float(y[2])
        if self.tf is None:
            nu = [float(y[0]), v, r]
            if k:
                prev = self.nu
                self.start = prev
                self.target = ((nu[0] - prev[0]) / dt, (nu[2] - prev[2]) / dt)
            self.nu = nu
            return
        if k == 0:
            self.nu = [float(y[0]), v, r]
            if self.tf.grade_sigma0 > 0:
                self._grade = _GradeFilter(self.tf, float(dt), float(y[0]))
                self._psi = float(y[5])
            return
        u0, v0, r0 = self.nu
        if self.tf.grade_sigma0 > 0:
            a_u, u1 = self._grade.step(k, float(acc[0]), v0, r0, r, self._psi, float(y[0]))
            self._psi = float(y[5])
            self.start = [u0, v0, r0]
            self.target = (a_u, (r - r0) / dt)
            self.nu = [u1, v, r]
            return
        a_u = float(acc[0]) - self._bx + v0 * (0.5 * (r0 + r))
        u1 = u0 + dt * a_u
        g = self._gain(k)
        if g is not None:
            e = float(y[0]) - u1
            u1 += g[0] * e
            self._bx += g[1] * e
        self.start = [u0, v0, r0]
        self.target = (a_u, (r - r0) / dt)
        self.nu = [u1, v, r]


def estimate(Y: np.ndarray, A: np.ndarray | None, dt: float,
             tf: TargetFilter | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Start velocities ``(N, 3)`` (row ``k``: the estimate at ``t_k``) and targets ``(N - 1, 2)``
    (row ``k``: step ``k``'s step-mean surge and yaw accelerations) of a log, as
    :class:`TargetEstimator` gives them tick by tick.

    Parameters
    ----------
    Y : ndarray (N, 6)
        Measurements.
    A : ndarray (N, 2) or None
        Accelerometer ``[f_x, f_y]`` (row ``k``: the mean over step ``k - 1``); needed with ``tf``.
    """
    Y = np.asarray(Y, dtype=float)
    n = Y.shape[0]
    if tf is None:
        # The same float operations as TargetEstimator without a filter.
        targets = np.column_stack([(Y[1:, 0] - Y[:-1, 0]) / dt, (Y[1:, 2] - Y[:-1, 2]) / dt])
        return Y[:, :3], targets
    if A is None or np.shape(A) != (n, 2):
        raise ValueError(f"the target filter needs the accelerometer, shape ({n}, 2), got "
                         f"{None if A is None else np.shape(A)}")
    if not np.isfinite(A).all():
        raise ValueError("the accelerometer samples must be finite")
    YU, YV, YR = (Y[:, i].tolist() for i in range(3))
    FX = A[:, 0].tolist()
    if tf.grade_sigma0 > 0:      # the grade states: the tick form's own step over the log
        gf = _GradeFilter(tf, float(dt), YU[0])
        YP = Y[:, 5].tolist()
        su, au = [YU[0]], []
        for k in range(1, n):
            a_u, u1 = gf.step(k, FX[k], YV[k - 1], YR[k - 1], YR[k], YP[k - 1], YU[k])
            su.append(u1)
            au.append(a_u)
        NU = np.column_stack([su, Y[:, 1], Y[:, 2]])
        TG = np.column_stack([np.array(au, dtype=float).reshape(-1),
                              (Y[1:, 2] - Y[:-1, 2]) / dt])
        return NU, TG
    # TargetEstimator.step's arithmetic, written out over lists (the same operations in the same
    # order: the two forms agree to the bit, tested); the gains are data-independent.
    gains = kalman_gains(tf, dt, n)
    u0 = YU[0]
    bx = 0.0
    su, au = [u0], []
    keep_u, keep_a = su.append, au.append
    for k in range(1, n):
        r0 = YR[k - 1]
        a_u = FX[k] - bx + YV[k - 1] * (0.5 * (r0 + YR[k]))
        u1 = u0 + dt * a_u
        g = gains[k]
        if g is not None:
            e = YU[k] - u1
            u1 += g[0] * e
            bx += g[1] * e
        keep_u(u1)
        keep_a(a_u)
        u0 = u1
    NU = np.column_stack([su, Y[:, 1], Y[:, 2]])
    TG = np.column_stack([np.array(au, dtype=float).reshape(-1), (Y[1:, 2] - Y[:-1, 2]) / dt])
    return NU, TG
