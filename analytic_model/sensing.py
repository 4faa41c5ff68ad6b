"""What the onboard side knows of its current sense and encoders, from their data sheets
(``docs/rover.md``, "Sensors", has the sources): per sensor preset, :class:`CurrentSense`.

A module of numbers only, importing nothing of the detector, so that the motor-current test
(:mod:`analytic_model.detect.motors`) and the evaluation's encoder evidence
(:mod:`analytic_model.evaluation`) both read it without importing each other. Never imports
mujoco.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["CurrentSense", "SENSES"]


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
