"""What the onboard side knows of its sensors, from their data sheets (``docs/rover.md``,
"Sensors", has the sources), per sensor preset: the current sense and encoders
(:class:`CurrentSense`) and the navigation channels that FDIR's dead reckoning reads
(:class:`NavigationSense`).

A module of numbers only, importing nothing of the detector, so that the motor-current test
(:mod:`analytic_model.detect.motors`) and the evaluation's encoder evidence
(:mod:`analytic_model.evaluation`) both read it without importing each other. Never imports
mujoco.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["CurrentSense", "SENSES", "NavigationSense", "NAV_SENSES"]


@dataclass(frozen=True)
class CurrentSense:
    """What the onboard side knows of its current sense and encoders (their data sheets;
    ``docs/rover.md``, "Sensors", has the sources): white noise and ADC step (A), the offset's
    and gain error's spreads (drawn once per motor), the full scale (A) and the encoders'
    counts per wheel revolution (None: ideal encoders)."""

    white_a: float = 0.0
    lsb_a: float = 0.0
    offset_sigma_a: float = 0.0
    gain_sigma: float = 0.0
    full_scale_a: float = math.inf
    counts_per_rev: int | None = None


#: One ADC step of the current sense: a 12-bit ADC over 3.3 V behind 40 mV/A (2 mOhm shunt,
#: TI INA240A1 at 20 V/V), A.
_LSB_A = 3.3 / 2 ** 12 / 0.04
#: Per sensor preset (the plant's ``mujoco_rover.sensors`` presets, as their data sheets give
#: them; the onboard side does not import the plant's noise models): ``none`` ideal; ``default``
#: one LSB of white noise and 1280-count encoders (64 counts per motor revolution x 20:1);
#: ``field`` adds the ADC's rounding, the offset (8.6 mA: 5 uV / 2 mOhm and the 0.02 %
#: reference divider, root-sum-square), the shunt's 1 % gain tolerance and the +-41.25 A range.
SENSES: dict[str, CurrentSense] = {
    "none": CurrentSense(),
    "default": CurrentSense(white_a=_LSB_A, counts_per_rev=1280),
    "field": CurrentSense(white_a=_LSB_A, lsb_a=_LSB_A, offset_sigma_a=0.0086, gain_sigma=0.01,
                          full_scale_a=1.65 / 0.04, counts_per_rev=1280),
}


@dataclass(frozen=True)
class NavigationSense:
    """What the onboard side knows of the navigation channels a dead reckoning integrates
    (their data sheets, as the plant's preset reads them; ``docs/rover.md``, "Sensors"), each
    1 sigma: the position's error (m, per axis: its white part and its correlated part's
    stationary spread, root-sum-square; the error of the last good value a dead reckoning
    starts from), the velocity's white error per sample (m/s, ``u`` and ``v``) and its sample period
    (s; None: every control tick), the heading's (rad) and its period, the gyro's white error
    per sample (rad/s) and period, and the gyro's bias: a random walk (rad/s/sqrt(s), from 0
    after the start-up calibration) and a turn-on constant (rad/s).
    :func:`analytic_model.fdir.dead_reckoning_sigma` integrates them."""

    position_sigma: float = 0.0
    velocity_sigma: float = 0.0
    velocity_period_s: float | None = None
    heading_sigma: float = 0.0
    heading_period_s: float | None = None
    gyro_sigma: float = 0.0
    gyro_period_s: float | None = None
    gyro_bias_walk: float = 0.0
    gyro_bias_sigma: float = 0.0


#: Per sensor preset (the plant's ``mujoco_rover.sensors`` presets; the onboard side does not
#: import the plant's noise models, ``tests/test_fdir.py`` holds the two equal): ``none`` ideal;
#: ``default`` white noise every tick, the position 0.01 m (u-blox ZED-F9P RTK), the velocity
#: 0.02 m/s (u-blox ZED-F9R fused), the heading
#: 0.005 rad (ZED-F9P moving base, 0.3 deg), the gyro 0.002 rad/s (Bosch BMI088, 0.014
#: deg/s/sqrt(Hz) over 50 Hz); ``field`` the GNSS velocity 0.05 m/s and the heading at 10 Hz,
#: held, the position's 0.003 m white and 0.01 m Gauss-Markov parts, and the gyro's 2 deg/h
#: bias stability as a random walk of 2e-5 rad/s/sqrt(s).
NAV_SENSES: dict[str, NavigationSense] = {
    "none": NavigationSense(),
    "default": NavigationSense(position_sigma=0.01, velocity_sigma=0.02, heading_sigma=0.005,
                               gyro_sigma=0.002),
    "field": NavigationSense(position_sigma=math.hypot(0.003, 0.01), velocity_sigma=0.05,
                             velocity_period_s=0.1, heading_sigma=0.005, heading_period_s=0.1,
                             gyro_sigma=0.002, gyro_bias_walk=2e-5),
}
