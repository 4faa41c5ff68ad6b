"""The analytic model as a stand-in plant (``mujoco-rover run --plant analytic``).

With the model itself as "the system", the parallel model and GENISA see no mismatch at all:
their residuals must vanish to rounding, which tests the residual machinery apart from the
MuJoCo gap (the paper's own setting, where F and F^ are identical but for the faults).
The plant integrates the model with the same RK4 step and control period the onboard model
uses, with the voltages clipped to the same limits as the MJCF's ``ctrlrange``.
"""

from __future__ import annotations

import math

import numpy as np

from analytic_model import calibration, f, rk4_step
from analytic_model.params import RoverParams


class AnalyticPlant:
    """Plant protocol of :mod:`mujoco_rover.runner`, backed by :func:`analytic_model.f`.

    Parameters
    ----------
    control_period_s : float
    params : RoverParams, optional
        Default: the shipped calibration.
    ctrl_range : tuple of float
        Voltage limits, V (the MJCF's ``ctrlrange``).
    """

    def __init__(self, control_period_s: float, params: RoverParams | None = None,
                 ctrl_range: tuple[float, float] = (-12.0, 12.0)):
        self.params = params if params is not None else calibration.default_params()
        self.control_period_s = control_period_s
        self.ctrl_range = np.array(ctrl_range, dtype=float)
        self.reset()

    def reset(self, pose: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> np.ndarray:
        self._x = [0.0, 0.0, 0.0, float(pose[0]), float(pose[1]), float(pose[2])]
        self._sf = (0.0, 0.0)
        self.motor_power = True
        return np.array(self._x)

    def set_motor_power(self, on: bool) -> None:
        """The motor-power relay (:meth:`mujoco_rover.plant.MujocoPlant.set_motor_power`): cut,
        the motors' terminals are shorted (0 V)."""
        self.motor_power = bool(on)

    def terminal_voltages(self, u_applied) -> np.ndarray:
        """``u_applied`` with the power on, 0 V with it cut."""
        return np.asarray(u_applied, dtype=float) if self.motor_power else np.zeros(2)

    def step(self, u_applied: np.ndarray) -> np.ndarray:
        lo, hi = self.ctrl_range
        u = [min(max(float(v), lo), hi) for v in u_applied]
        if not self.motor_power:
            u = [0.0, 0.0]
        x0 = self._x
        self._x = x1 = rk4_step(f, x0, u, self.control_period_s, self.params)
        # Mean specific force over the step (planar, no gravity term): the world-frame velocity
        # change over the step in the body axes of the mid-step heading.
        dt = self.control_period_s
        vx = [math.cos(x[5]) * x[0] - math.sin(x[5]) * x[1] for x in (x0, x1)]
        vy = [math.sin(x[5]) * x[0] + math.cos(x[5]) * x[1] for x in (x0, x1)]
        ax, ay = (vx[1] - vx[0]) / dt, (vy[1] - vy[0]) / dt
        c, s = math.cos(0.5 * (x0[5] + x1[5])), math.sin(0.5 * (x0[5] + x1[5]))
        self._sf = (c * ax + s * ay, -s * ax + c * ay)
        if not all(math.isfinite(v) for v in self._x):
            raise FloatingPointError("the analytic plant's state became non-finite")
        return np.array(self._x)

    def aux_truth(self) -> tuple[np.ndarray, np.ndarray]:
        """The mean specific force over the last step (m/s^2, body axes) and the wheel angles:
        NaN, the model has no wheels (:meth:`mujoco_rover.plant.MujocoPlant.aux_truth`)."""
        return np.array(self._sf), np.full(4, np.nan)
