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

    - velocities ``u, v, r``: the open-loop model's velocities (they listen to no sensor and do
      not drift);
    - pose ``x, y, psi``: one model step per tick from the state ``[y_u, y_v, y_r, x_hat,
      y_hat, psi_hat]``, i.e. the *measured velocities* and the generator's *own* pose. The
      pose is dead-reckoned through the model from the velocity sensors; a position or heading
      sensor fault is never fed back, so it is never forgotten.

    Trade-off (README "Output residuals"): the pose no longer drifts with the model mismatch,
    only with the velocity sensors' errors (white noise gives a slow random walk; with the
    ``default`` noise preset about 2 cm after 100 s). In exchange a velocity-sensor fault also
    leaks into the pose residuals as a ramp (``sensor.u`` ramps ``x, y``; ``sensor.r`` ramps
    ``psi`` and then ``x, y``), and an input fault does not show in the pose residuals, only in
    the velocity residuals and in the input residuals of GENISA. Both are entries of the fault
    signature table, not blind spots.

Row convention: at tick ``k`` the generators hold the prediction ``y_hat_k`` of the measurement
``y_k``, made at tick ``k-1`` from ``y_{k-1}`` and ``u_{k-1}``; ``y_hat_0 = y_0``.
"""

from __future__ import annotations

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


class DriftBoundedGenerator:
    """Output predictions whose pose does not drift with the model mismatch (module docstring).

    Parameters
    ----------
    params : RoverParams
    dt : float
        Control period, s.
    y0 : sequence of float, shape (6,)
        First measurement.
    f, integrator : callable, optional
    """

    def __init__(self, params: RoverParams, dt: float, y0: Sequence[float],
                 f: Callable = rover_f, integrator: Callable = rk4_step):
        self.params, self.dt, self.f, self.integrator = params, dt, f, integrator
        #: the open-loop parallel model whose velocities this generator uses; its full state is
        #: the paper's prediction (``yhat_ol``), computed once for both generators
        self.parallel = ParallelModel(params, dt, y0, f, integrator)
        self.y_hat = [float(v) for v in y0]

    def step(self, y: Sequence[float], u: Sequence[float]) -> list[float]:
        """Predict the next measurement from ``y_k`` and ``u_k``; returns ``y_hat_{k+1}``."""
        nu_hat = self.parallel.step(u)
        start = (float(y[0]), float(y[1]), float(y[2]), self.y_hat[3], self.y_hat[4], self.y_hat[5])
        pose = self.integrator(self.f, start, u, self.dt, self.params)
        self.y_hat = [nu_hat[0], nu_hat[1], nu_hat[2], pose[3], pose[4], pose[5]]
        return self.y_hat
