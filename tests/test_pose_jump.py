"""The pose jump test of a position or heading finding (analytic_model.evaluation._jumped,
docs/detection.md "A pose jump needs no encoders"): a step past what the rover's envelope can
move the pose in one sample is the channel's; where that bound is under the residual's target
shift, a finding that rose without one is not an offset the detector is designed to see."""

from __future__ import annotations

import numpy as np
import pytest

from analytic_model import evaluation
from analytic_model.evaluation import HELD_KEY, _jumped

DT = 0.01
T = np.arange(0.0, 20.0, DT)
#: The Jackal's envelope at its 12 V limit (analytic_model.detect.detectors._envelope), m/s, rad/s
ENVELOPE = {"u_max": 2.4, "r_max": 3.9}
K_STEP = 1000                                   # the fault at 10 s


def _extra(x, held=()):
    return {"y.x": x, "y.y": np.zeros_like(x), "y.psi": np.zeros_like(x), HELD_KEY: tuple(held)}


def _drive(v=1.0):
    """The true position of a rover at ``v`` m/s, with 0.01 m of white GNSS noise."""
    return v * T + 0.01 * np.random.default_rng(1).standard_normal(len(T))


def test_an_offset_step_jumps_and_is_resolved():
    x = _drive()
    x[K_STEP:] += 1.0                                     # a 1 m offset
    assert _jumped("sensor.x", _extra(x), T, ENVELOPE, 900, 1400, 1400) == (True, True, K_STEP)
    x = _drive()
    x[K_STEP:] += 0.3                                     # the target shift: still a jump
    assert _jumped("sensor.x", _extra(x), T, ENVELOPE, 900, 1400, 1400)[0]


def test_a_ramp_does_not_jump():
    """A position residual that ramps (a velocity bias dead-reckoned, a drifting channel) at
    what the rover can drive: no jump; the bound (0.15 m a tick) is under the 0.3 m target
    shift, so the test resolves every offset of the design's size."""
    x = _drive()
    x[K_STEP:] += 0.2 * (T[K_STEP:] - 10.0)               # 0.2 m/s of drift
    assert _jumped("sensor.x", _extra(x), T, ENVELOPE, 900, 1400, 1400)[:2] == (False, True)
    # the rover itself, even at 0.9 of ENVELOPE_MARGIN times its top speed, is no jump
    assert _jumped("sensor.x", _extra(_drive(2.0 * ENVELOPE["u_max"] * 0.9)), T, ENVELOPE,
                   900, 1400, 1400)[:2] == (False, True)


def test_a_slow_channel_is_read_at_the_slowest_period():
    """A position sampled at 10 Hz (held between samples: the `field` GNSS) moves by up to
    the envelope over 0.1 s between samples: the bound (0.58 m) is over the target shift, so
    the test does not resolve it, and a 0.5 m step is no jump there."""
    x = _drive()
    x[K_STEP:] += 0.5
    jumped, resolved, _ = _jumped("sensor.x", _extra(x, held=("r_y.x",)), T, ENVELOPE, 900,
                                  1400, 1400)
    assert not jumped and not resolved
    # without the key the onboard side's rates are unknown: the slowest period too
    e = _extra(x)
    del e[HELD_KEY]
    assert _jumped("sensor.x", e, T, ENVELOPE, 900, 1400, 1400)[:2] == (False, False)


def test_the_heading_bound_is_over_its_target_shift():
    """The heading's bound with every-tick sampling (0.13 rad) is over its 0.05 rad target
    shift: a heading finding without a jump is left to the other checks."""
    psi = np.zeros_like(T)
    psi[K_STEP:] += 0.2
    e = {"y.x": _drive(), "y.y": np.zeros_like(T), "y.psi": psi, HELD_KEY: ()}
    assert _jumped("sensor.psi", e, T, ENVELOPE, 900, 1400, 1400)[:2] == (True, False)
    bound = evaluation.ENVELOPE_MARGIN * ENVELOPE["r_max"] * DT + evaluation.JUMP_NOISE["y.psi"]
    assert bound > evaluation.TARGET_SHIFT["r_y.psi"]


@pytest.mark.parametrize("loc", ["input.left", "sensor.u", "sensor.r"])
def test_only_pose_findings(loc):
    assert _jumped(loc, _extra(_drive()), T, ENVELOPE, 900, 1400, 1400) is None
