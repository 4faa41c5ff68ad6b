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
    **Surge and sway** (one filter per axis, state ``[s, b]``: the speed and the accelerometer's
    bias). The accelerometer's sample at ``t_k+1`` is the mean specific force over step ``k``
    (:mod:`mujoco_rover.sensors`), ``f_x = u_dot - v r`` and ``f_y = v_dot + u r`` in body axes on
    level ground, so the step-mean accelerations are, without differencing anything::

        a_u,k = f_x,k+1 - b_x,k + v_k r_mid,k        a_v,k = f_y,k+1 - b_y,k - u_k r_mid,k

    (``r_mid`` the mean of the two gyro readings, the coupling at mid-step; ``u_k, v_k`` and the
    biases the filter's estimates at ``t_k``). The filter predicts ``s_k+1 = s_k + dt a_k``,
    ``b_k+1 = b_k`` (a random walk of ``bias_rw`` per sqrt(s)), and corrects with the measured
    speed at each fresh velocity sample (every tick, or every ``velocity_period`` ticks for a
    10 Hz GNSS held between fixes: a held value is not a new measurement). GENISA's step ``k``
    starts at the filter's ``s_k`` (posterior) and targets ``a_u,k``. The gains follow the
    covariance recursion from the prior ``P_0`` and do not depend on the data
    (:func:`kalman_gains`).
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
from typing import Sequence

import numpy as np

__all__ = ["TargetFilter", "TargetEstimator", "estimate", "kalman_gains", "steady_state_variance"]


@dataclass(frozen=True)
class TargetFilter:
    """Tuning of the surge/sway Kalman filter, from the sensors' datasheets (all 1 sigma).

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
    """

    accel_sigma: float
    velocity_sigma: float
    velocity_period: int = 1
    bias_sigma0: float = 0.2
    bias_rw: float = 1e-4

    def __post_init__(self) -> None:
        for name in ("accel_sigma", "velocity_sigma", "bias_sigma0", "bias_rw"):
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


def kalman_gains(tf: TargetFilter, dt: float, n: int) -> list:
    """The gains ``(k_speed, k_bias)`` of ticks ``0 .. n-1`` (None where no fresh sample, and at
    tick 0, where the first sample sets the speed and the bias prior is ``bias_sigma0``): they do
    not depend on the data. The same arithmetic as :class:`TargetEstimator`."""
    qa, qb, r = _noise(tf, dt)
    p = (r, 0.0, tf.bias_sigma0 ** 2)
    out = [None]
    for k in range(1, n):
        p, g = _covariance_step(p, dt, qa, qb, r, k % tf.velocity_period == 0)
        out.append(g)
    return out


def steady_state_variance(tf: TargetFilter, dt: float, ticks: int = 200_000) -> float:
    """The speed estimate's posterior error variance after ``ticks`` ticks of the covariance
    recursion (its steady state for ``velocity_period = 1``), m^2/s^2."""
    qa, qb, r = _noise(tf, dt)
    p = (r, 0.0, tf.bias_sigma0 ** 2)
    for k in range(1, ticks):
        p, _ = _covariance_step(p, dt, qa, qb, r, k % tf.velocity_period == 0)
    return p[0]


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
        self._bx = self._by = 0.0
        if tf is not None:
            self._q = _noise(tf, dt)
            self._p = (self._q[2], 0.0, tf.bias_sigma0 ** 2)

    def step(self, y: Sequence[float], acc: Sequence[float] | None = None) -> None:
        """Take tick ``k``: ``y_k`` (6,) and the accelerometer's ``[f_x, f_y]`` (its mean over
        step ``k - 1``; unused without a filter)."""
        dt = self.dt
        k = self._k
        self._k += 1
        if self.tf is None:
            nu = [float(y[0]), float(y[1]), float(y[2])]
            if k:
                prev = self.nu
                self.start = prev
                self.target = ((nu[0] - prev[0]) / dt, (nu[2] - prev[2]) / dt)
            self.nu = nu
            return
        r = float(y[2])
        if k == 0:
            self.nu = [float(y[0]), float(y[1]), r]
            return
        u0, v0, r0 = self.nu
        fx, fy = float(acc[0]), float(acc[1])
        rm = 0.5 * (r0 + r)
        a_u = fx - self._bx + v0 * rm
        a_v = fy - self._by - u0 * rm
        u1, v1 = u0 + dt * a_u, v0 + dt * a_v
        qa, qb, rv = self._q
        self._p, g = _covariance_step(self._p, dt, qa, qb, rv, k % self.tf.velocity_period == 0)
        if g is not None:
            k0, k1 = g
            e_u, e_v = float(y[0]) - u1, float(y[1]) - v1
            u1 += k0 * e_u
            v1 += k0 * e_v
            self._bx += k1 * e_u
            self._by += k1 * e_v
        self.start = [u0, v0, r0]
        self.target = (a_u, (r - r0) / dt)
        self.nu = [u1, v1, r]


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
    est = TargetEstimator(dt, tf)
    NU = np.empty((n, 3))
    TG = np.empty((max(n - 1, 0), 2))
    step = est.step
    for k, (y, a) in enumerate(zip(Y[:, :3].tolist(), A.tolist())):
        step(y, a)
        NU[k] = est.nu
        if k:
            TG[k - 1] = est.target
    return NU, TG
