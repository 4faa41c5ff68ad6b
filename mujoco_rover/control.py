"""Control: velocity and heading controllers mixing into the side voltages ``u = [V_L, V_R]``.

The paper's Fig. 1: a velocity controller sets the common voltage, a heading controller the
differential one, and slip-steering mixes them::

    V_c   = k_ff * v_d + PI(v_d - u_meas)                      (velocity, V)
    dV    = PID(wrap(psi_d - psi_meas)), derivative on -r_meas (heading, V)
    V_L   = V_c - dV,   V_R = V_c + dV                         (both clipped to +-V_max)

``k_ff`` is the no-load voltage per unit speed of the drive (N Ke / r_w): a feedforward that
leaves the PI only the load. Both integrators use conditional integration (anti-windup): the
integral does not grow while the voltage it feeds is saturated in the direction it pushes.
The derivative acts on the measured yaw rate, not on the error, so waypoint switches (steps in
``psi_d``) do not kick the voltages.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .guidance import wrap_angle


@dataclass(frozen=True)
class PIDGains:
    """Gains of one loop (units: V per unit of the loop's error).

    Parameters
    ----------
    kp : float
        Proportional gain.
    ki : float
        Integral gain, per second.
    kd : float
        Derivative gain, seconds (acts on the measured rate).
    integral_limit : float
        Clamp on the integral term's contribution, V.
    """

    kp: float
    ki: float = 0.0
    kd: float = 0.0
    integral_limit: float = 6.0


@dataclass(frozen=True)
class ControlSettings:
    """Controller settings (not in the paper: tuned on the MJCF rover, README "Control").

    Parameters
    ----------
    speed : PIDGains
        Velocity loop, V per m/s (``kd`` unused).
    heading : PIDGains
        Heading loop, V per rad; ``kd`` in V per rad/s on the measured yaw rate.
    speed_feedforward_v_per_mps : float
        Feedforward ``k_ff``, V per m/s.
    """

    speed: PIDGains = PIDGains(kp=4.0, ki=20.0, integral_limit=6.0)
    heading: PIDGains = PIDGains(kp=3.0, ki=1.0, kd=0.3, integral_limit=4.0)
    speed_feedforward_v_per_mps: float = 5.0


class Controller:
    """Velocity and heading controllers with voltage saturation.

    Parameters
    ----------
    settings : ControlSettings
    dt : float
        Control period, s.
    voltage_limit : float
        Symmetric saturation ``V_max`` of each side voltage, V.
    """

    def __init__(self, settings: ControlSettings, dt: float, voltage_limit: float):
        self.s = settings
        self.dt = dt
        self.vmax = voltage_limit
        self._i_speed = 0.0
        self._i_heading = 0.0

    def update(self, speed_d: float, heading_d: float, u_meas: float, r_meas: float,
               psi_meas: float) -> np.ndarray:
        """Commanded voltages ``u = [V_L, V_R]``, V."""
        sp, hd, dt, vmax = self.s.speed, self.s.heading, self.dt, self.vmax
        e_v = speed_d - u_meas
        e_psi = wrap_angle(heading_d - psi_meas)
        v_c = self.s.speed_feedforward_v_per_mps * speed_d + sp.kp * e_v + self._i_speed
        dv = hd.kp * e_psi - hd.kd * r_meas + self._i_heading
        v_l, v_r = v_c - dv, v_c + dv
        # Conditional integration: integrate only when it does not push a saturated side further.
        sat_hi = v_l >= vmax or v_r >= vmax
        sat_lo = v_l <= -vmax or v_r <= -vmax
        if not ((sat_hi and e_v > 0) or (sat_lo and e_v < 0)):
            self._i_speed = _clamp(self._i_speed + sp.ki * e_v * dt, sp.integral_limit)
        if not ((v_r >= vmax or v_l <= -vmax) and e_psi > 0 or (v_l >= vmax or v_r <= -vmax) and e_psi < 0):
            self._i_heading = _clamp(self._i_heading + hd.ki * e_psi * dt, hd.integral_limit)
        return np.array([_clamp(v_l, vmax), _clamp(v_r, vmax)])

    def shift(self, d_left: float, d_right: float) -> None:
        """Move the integrators so that the next command changes by ``(d_left, d_right)`` V
        (within the integral limits): a bumpless hand-over when closed-loop FDIR starts adding
        a compensation the integrators had been carrying (``V_L = V_c - dV``, ``V_R = V_c + dV``:
        ``V_c`` by the mean, ``dV`` by half the difference)."""
        sp, hd = self.s.speed, self.s.heading
        self._i_speed = _clamp(self._i_speed + 0.5 * (d_left + d_right), sp.integral_limit)
        self._i_heading = _clamp(self._i_heading + 0.5 * (d_right - d_left), hd.integral_limit)

    def stop(self) -> np.ndarray:
        """Mission complete: motors off (zero volts) and integrators cleared."""
        self._i_speed = self._i_heading = 0.0
        return np.zeros(2)


def _clamp(a: float, lim: float) -> float:
    return lim if a > lim else -lim if a < -lim else a
