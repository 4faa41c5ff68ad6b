"""Output residuals ``r_y = y - y_hat`` from a model running beside the rover (paper Fig. 6a).

Two residual generators, both driven by the *commanded* voltages ``u`` (the model does not know
the applied ones, which is what makes an input fault visible) and both stepping once per control
tick with the same model ``f`` and integrator that GENISA inverts:

:class:`ParallelModel`
    The paper's open-loop parallel model: ``x_hat`` starts from the first measurement and is
    integrated with ``u`` ever after, listening to no sensor. Its velocity predictions stay
    bounded (the velocity dynamics are stable, so an error is forgotten within a few time
    constants), but its pose is the integral of the velocity mismatch and drifts without bound:
    metres after a minute across the MuJoCo gap. This is the model that "veers" in the paper's
    Fig. 4a, and it is kept for the paper's figures.

:class:`DriftBoundedGenerator`
    Our generator for the detector. Each channel is predicted by something that does *not*
    listen to that channel, so a persistent sensor fault stays in its residual as a step of the
    fault's size for as long as it lasts:

    - velocities ``u, v, r``: the open-loop parallel model's velocities (they listen to no
      sensor, and they do not drift: the velocity dynamics are stable);
    - pose ``x, y, psi``: the generator's own pose, advanced every tick by the model step that
      GENISA accepted when it inverted that tick's *measured accelerations* (the step starts
      from the measured velocities and the generator's own pose; the pose does not enter the
      accelerations, ``g(eta) = 0``). The model's velocity path over the step then starts at
      the measured velocities and ends at the next measured ones, so the pose is dead-reckoned
      from the velocity sensors through the model, at no extra cost (GENISA integrates that
      step anyway). A position or heading sensor fault is never fed back, so it is never
      forgotten; with the model as the plant the prediction is exact (GENISA recovers the
      plant's input, so its step *is* the plant's step). On a step GENISA did not converge on
      (a measured acceleration past what the traction limit allows, usually sensor noise, or an
      input pinned at a bound) its step does not end at the next measurement, so the pose is
      advanced along the straight line between the two measured velocities instead
      (:func:`sensor_pose_step`): still the sensors, never the failed step. With a target
      filter (noisy sensors, :mod:`analytic_model.targets`) GENISA starts from the filter's
      speed, so the pose is advanced along the measured velocities on every step
      (:meth:`DriftBoundedGenerator.step_from`). (Measured before
      this fallback, with the default sensor noise: about 1 100 of 10 000 steps of the paper run
      are not converged, and the pose residuals drifted to 0.3 m.)

    An earlier version advanced the pose by a free model step from the measured velocities; the
    model then pulled the velocities towards its own steady state within every step, and the
    heading drifted by 0.3 rad over the paper run (measured). Anchoring both ends of the
    velocity path on the measurements removed that drift.

    Trade-off (README "Output residuals"): the pose no longer drifts with the model mismatch,
    only with the velocity sensors' errors (white noise gives a slow random walk). In exchange
    a velocity-sensor fault leaks into the pose residuals as a ramp (``sensor.u`` ramps
    ``x, y``; ``sensor.r`` ramps ``psi`` and then ``x, y``), and an input fault barely shows in
    the pose residuals, only in the velocity residuals and in the input residuals of GENISA.
    Both are entries of the fault signature table, not blind spots.

Row convention: ``y_hat_k`` is the prediction of the measurement ``y_k`` from what was known
before it (the parallel model: ``u_0 .. u_{k-1}``; the pose: velocities up to ``y_k``, poses of
its own); ``y_hat_0 = y_0``.
"""

from __future__ import annotations

import math
from typing import Callable, Sequence

from .dynamics import f as rover_f
from .integrate import rk4_step
from .params import RoverParams

#: Output names, in the order of the state ``x = [u, v, r, x, y, psi]``.
OUTPUT_NAMES: tuple[str, ...] = ("u", "v", "r", "x", "y", "psi")


class ParallelModel:
    """The paper's open-loop parallel model ``x_hat_{k+1} = Phi(x_hat_k, u_k)``.

    Parameters
    ----------
    params : RoverParams
    dt : float
        Control period, s.
    y0 : sequence of float, shape (6,)
        First measurement: the model starts where the sensors say the rover is.
    f, integrator : callable, optional
        Model and one-step integrator (default: the rover model and RK4).
    """

    def __init__(self, params: RoverParams, dt: float, y0: Sequence[float],
                 f: Callable = rover_f, integrator: Callable = rk4_step):
        self.params, self.dt, self.f, self.integrator = params, dt, f, integrator
        self.x_hat = [float(v) for v in y0]

    def step(self, u: Sequence[float]) -> list[float]:
        """Advance one tick with the commanded voltages; returns the new ``x_hat``."""
        self.x_hat = self.integrator(self.f, self.x_hat, u, self.dt, self.params)
        return self.x_hat


def measured_stages(y0: Sequence[float], y1: Sequence[float]):
    """RK4 stage velocities of a step along the straight line between two measured ``(u, v, r)``:
    ``y0``, the midpoint twice, ``y1``."""
    mid = tuple(0.5 * (a + b) for a, b in zip(y0[:3], y1[:3]))
    return (tuple(y0[:3]), mid, mid, tuple(y1[:3]))


def sensor_pose_step(pose: Sequence[float], y0: Sequence[float], y1: Sequence[float],
                     dt: float) -> list[float]:
    """The pose advanced over one step with the measured velocities (:func:`measured_stages`),
    the kinematic rows of RK4 (the arithmetic of :func:`analytic_model.batch.dead_reckon`)."""
    (u1, v1, r1), (u2, v2, r2), (u3, v3, r3), (u4, v4, r4) = measured_stages(y0, y1)
    h2, h6 = 0.5 * dt, dt / 6.0
    x0, y0_, p0 = pose
    heads = (p0, p0 + h2 * r1, p0 + h2 * r2, p0 + dt * r3)
    vel = ((u1, v1), (u2, v2), (u3, v3), (u4, v4))
    xd = [math.cos(h) * u - math.sin(h) * v for h, (u, v) in zip(heads, vel)]
    yd = [math.sin(h) * u + math.cos(h) * v for h, (u, v) in zip(heads, vel)]
    return [x0 + h6 * (xd[0] + 2.0 * (xd[1] + xd[2]) + xd[3]),
            y0_ + h6 * (yd[0] + 2.0 * (yd[1] + yd[2]) + yd[3]),
            p0 + h6 * (r1 + 2.0 * (r2 + r3) + r4)]


class DriftBoundedGenerator:
    """Output predictions whose pose does not drift with the model mismatch (module docstring).

    Parameters
    ----------
    parallel : ParallelModel
        The open-loop parallel model (its velocities are this generator's); the caller steps it.
    genisa : analytic_model.genisa.Genisa
        The inverse simulation targeting surge and yaw accelerations; this generator runs its
        steps, so ``r_u`` and the pose come from one integration.
    y0 : sequence of float, shape (6,)
        First measurement.
    """

    #: The pose step along the measured velocities (:func:`sensor_pose_step`; the onboard
    #: object sets the compiled kernel's, :mod:`analytic_model.onboard.kernel`: the same floats).
    pose_step = staticmethod(sensor_pose_step)

    def __init__(self, parallel: ParallelModel, genisa, y0: Sequence[float]):
        self.parallel = parallel
        self.genisa = genisa
        self.dt = parallel.dt
        self.pose = [float(y0[3]), float(y0[4]), float(y0[5])]

    def step(self, y_prev: Sequence[float], y: Sequence[float]):
        """Take the new measurement ``y_k``; returns ``(y_hat_k, genisa_result_{k-1})``.

        ``y_hat_k`` holds the parallel model's velocities for tick ``k`` (the caller has stepped
        it with ``u_{k-1}``) and the pose dead-reckoned over step ``k-1``, whose GENISA step
        starts at the measured velocities ``y_prev`` and targets their differences.
        """
        dt = self.dt
        target = ((y[0] - y_prev[0]) / dt, (y[2] - y_prev[2]) / dt)
        return self.step_from(y_prev, target, y)

    def step_from(self, start: Sequence[float], target: Sequence[float], end: Sequence[float],
                  measured: tuple[Sequence[float], Sequence[float]] | None = None):
        """As :meth:`step`, with GENISA's start velocities ``[u, v, r]`` and targets given
        (:mod:`analytic_model.targets`); ``end`` is the velocity estimate at the end of the
        step, along which (from ``start``) a step GENISA did not converge on is dead-reckoned.

        ``measured``: the measured velocities at the two ends of the step, given when the start
        and targets come from a filter. The pose is then dead-reckoned along them
        (:func:`sensor_pose_step`) on every step, not through GENISA's step: the filter's speed
        is the better estimate tick by tick, but the pose integrates its error over seconds;
        the measured velocities' error is white (or held at the GNSS rate) and averages out over
        the bounded horizon (measured: ``benchmarks/studies/pose_residual_noise.py``, docs/residuals.md)."""
        dt = self.dt
        x0 = (start[0], start[1], start[2], self.pose[0], self.pose[1], self.pose[2])
        res = self.genisa.step(x0, target)
        if measured is not None:
            self.pose = self.pose_step(self.pose, measured[0], measured[1], dt)
        elif res.converged:
            x1 = self.genisa.x_next
            self.pose = [x1[3], x1[4], x1[5]]
        else:
            self.pose = self.pose_step(self.pose, start, end, dt)
        nu = self.parallel.x_hat
        return [nu[0], nu[1], nu[2], self.pose[0], self.pose[1], self.pose[2]], res
