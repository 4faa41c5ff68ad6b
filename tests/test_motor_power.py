"""The plant's motor-power relay (mujoco_rover/plant.py, "Motor power"): with the power cut the
motors' terminals are shorted (0 V) whatever the drivers apply, so the plant steps exactly as
at 0 V applied; it brakes the rover (back EMF), where an open circuit would let it coast."""

from __future__ import annotations

import numpy as np
import pytest

from mujoco_rover.faults import ModelFaultState
from mujoco_rover.plant import MujocoPlant


def _driven(plant, n=100):
    for _ in range(n):                       # 1 s at 6 V: the rover at speed
        x = plant.step(np.array([6.0, 6.0]))
    return x


def test_cut_power_is_shorted_terminals_bit_for_bit():
    a, b = MujocoPlant(0.01), MujocoPlant(0.01)
    _driven(a), _driven(b)
    a.set_motor_power(False)
    assert np.array_equal(a.terminal_voltages(np.array([12.0, -3.0])), np.zeros(2))
    for _ in range(50):
        xa = a.step(np.array([12.0, 12.0]))      # a latched driver output: does not reach
        xb = b.step(np.array([0.0, 0.0]))
        assert np.array_equal(xa, xb)
        assert np.array_equal(a.motor_currents(), b.motor_currents())
    a.reset()
    assert a.motor_power                             # the relay closes on reset


def test_cut_power_brakes_where_an_open_circuit_coasts():
    """Shorted terminals stop the rover from 6 V cruise within 1 s (the braking time constant
    is 0.03 s, traction-limited); an open circuit (every motor's K = 0, the plant's open
    motor) leaves it rolling: the choice of the brake (plant docstring)."""
    cut, coast = MujocoPlant(0.01), MujocoPlant(0.01)
    v0 = _driven(cut)[0]
    _driven(coast)
    assert v0 > 0.4
    cut.set_motor_power(False)
    coast.set_model_faults(ModelFaultState(torque_constant=(0.0,) * 4))
    for _ in range(100):
        xc = cut.step(np.array([6.0, 6.0]))
        xo = coast.step(np.array([6.0, 6.0]))
    assert abs(xc[0]) < 0.01                      # stopped
    assert xo[0] > 0.5 * v0                       # still rolling after 1 s
    # the braking current flows backwards through the shorted winding: -K gear w / R
    assert (cut.motor_currents() <= 1e-9).all()
