"""Sensors: measurements ``y`` of the true state ``x = [u, v, r, x, y, psi]``.

Ideal by default, as in the paper (``y = x``). With the ``"default"`` noise preset, zero-mean
white Gaussian noise is added per channel in our code (MJCF ``noise`` attributes are metadata
only since MuJoCo 3.1.4), drawn from a ``numpy.random.Generator`` seeded by the scenario.

The ``"default"`` preset stands for the sensors a small field rover carries, one standard
deviation per sample at the 100 Hz control rate:

======= ================================================================== ==============
channel stands for                                                          sigma
======= ================================================================== ==============
u, v    GNSS/INS velocity (u-blox ZED-F9R class: 0.05 m/s velocity          0.02 m/s
        accuracy at 1 sigma for the fused solution, better with RTK)
r       MEMS gyro z (Bosch BMI088: 0.014 deg/s/sqrt(Hz) noise density;       0.002 rad/s
        over a 50 Hz bandwidth 0.1 deg/s)
x, y    RTK GNSS position (u-blox ZED-F9P: 0.01 m + 1 ppm CEP horizontal)    0.01 m
psi     dual-antenna GNSS / INS heading (ZED-F9P moving base at 1 m          0.005 rad
        baseline: 0.3 deg)
======= ================================================================== ==============

Sensor faults are added after the noise, at the boundary where ``y`` leaves the sensors
(:mod:`mujoco_rover.faults`).

This module is part of "the system" and never imports ``analytic_model``.
"""

from __future__ import annotations

import numpy as np

NOISE_PRESETS: dict[str, np.ndarray] = {
    "none": np.zeros(6),
    "default": np.array([0.02, 0.02, 0.002, 0.01, 0.01, 0.005]),
}


class Sensors:
    """Measure the true state, with optional seeded white noise.

    Parameters
    ----------
    noise : str
        A key of :data:`NOISE_PRESETS`.
    rng : numpy.random.Generator
        Source of the noise (used only when the preset is not all zeros).
    """

    def __init__(self, noise: str, rng: np.random.Generator):
        if noise not in NOISE_PRESETS:
            raise ValueError(f"unknown noise preset {noise!r}; expected one of {', '.join(NOISE_PRESETS)}")
        self.noise = noise
        self.sigma = NOISE_PRESETS[noise]
        self._noisy = bool(self.sigma.any())
        self._rng = rng

    def measure(self, x: np.ndarray) -> np.ndarray:
        """``y = x + n``, shape (6,) (a new array)."""
        if not self._noisy:
            return x.copy()
        return x + self.sigma * self._rng.standard_normal(6)
