"""The system on the paper's three scenarios (Fig. 2, 4, 5): completion, faults, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from mujoco_rover import runner, scenario
from mujoco_rover.faults import FaultSpec


def _moving(r: runner.RunResult) -> np.ndarray:
    """Ticks before the last waypoint was reached (after it the motors are off)."""
    return r.t < np.nanmax(r.reached_s)


def _path_distance(path: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Distance from every point of ``path`` (n, 2) to the nearest point of ``ref`` (m, 2)."""
    d = np.empty(len(path))
    for i in range(0, len(path), 500):       # chunks keep the distance matrix small
        blk = path[i:i + 500]
        d[i:i + 500] = np.sqrt(((blk[:, None, :] - ref[None, :, :]) ** 2).sum(-1)).min(1)
    return d


def test_nominal_completes_serpentine(paper_runs):
    r = paper_runs("paper-nominal")
    radius = r.scenario.guidance.acceptance_radius_m
    assert np.isfinite(r.reached_s).all(), f"waypoints not reached: {r.reached_s}"
    # Every waypoint was inside its acceptance circle at the tick it was marked reached.
    for i, ts in enumerate(r.reached_s):
        k = int(round(ts / r.scenario.control_period_s))
        assert np.hypot(*(r.y[k, 3:5] - r.waypoints[i])) <= radius
    assert r.reached_s[-1] < r.scenario.duration_s - 5.0
    # Headroom: a 1 V input fault on top of the nominal voltages stays inside ctrlrange,
    # so the paper's fault is applied in full (no tick was clipped in the nominal run).
    lo, hi = r.ctrl_range
    assert r.u.max() + 1.0 < hi and r.u.min() - 1.0 > lo
    np.testing.assert_array_equal(r.u, r.u_a)
    # Speed and heading both keep changing (the paper's reason for the serpentine).
    mv = _moving(r)
    assert np.ptp(r.x[mv, 0]) > 0.4 and (np.abs(r.x[mv, 2]) > 0.1).mean() > 0.3


def test_input_fault_compensated(paper_runs):
    """Fig. 4: the closed loop follows the path despite -1 V on the left; the commanded left
    voltage rises relative to the nominal run after 30 s."""
    nom, flt = paper_runs("paper-nominal"), paper_runs("paper-input-fault")
    assert np.isfinite(flt.reached_s).all()
    # Path stays close: every point of the faulty true path within 0.25 m of the nominal path
    # (measured 0.20 m, at the fault transient; the acceptance radius is 1 m and the fault
    # displaces an uncompensated rover by metres, so 0.25 m is "the same path").
    d = _path_distance(flt.x[:, 3:5], nom.x[:, 3:5])
    assert d.max() < 0.25, d.max()
    # Commanded left voltage, means over the moving part after the transient (35 s on).
    win = (flt.t >= 35.0) & _moving(flt) & _moving(nom)
    rise_left = (flt.u[win, 0] - nom.u[win, 0]).mean()
    rise_right = (flt.u[win, 1] - nom.u[win, 1]).mean()
    # The controller restores the applied left voltage: the commanded one rises by ~1 V
    # (measured 0.98 V); the right one barely moves (measured 0.01 V).
    assert 0.8 < rise_left < 1.1, rise_left
    assert abs(rise_right) < 0.15, rise_right
    np.testing.assert_allclose(flt.u_a[flt.t >= 30.0, 0], flt.u[flt.t >= 30.0, 0] - 1.0, atol=1e-12)


def test_sensor_fault_displaces_true_path(paper_runs):
    """Fig. 5: the sensed path matches the nominal path; the true one is displaced +1 m in X."""
    nom, flt = paper_runs("paper-nominal"), paper_runs("paper-sensor-fault")
    assert np.isfinite(flt.reached_s).all()
    after = (flt.t >= 45.0) & _moving(flt)      # after the paper's ~15 s transient
    sensed = flt.y[after, 3:5]
    true_shifted = flt.x[after, 3:5] - np.array([1.0, 0.0])
    # Tolerance: measured 0.07 m for both; 0.1 m is a tenth of the fault, so "matches" and
    # "displaced by 1 m" cannot be confused.
    assert _path_distance(sensed, nom.x[:, 3:5]).max() < 0.1
    assert _path_distance(true_shifted, nom.x[:, 3:5]).max() < 0.1
    np.testing.assert_allclose(flt.x[after, 3] - flt.y[after, 3], 1.0, atol=1e-12)


def test_determinism_bitwise():
    """The same scenario and seed give bit-identical signals (noise on, so the seed matters)."""
    s = scenario.bundled("paper-input-fault").replace(duration_s=20.0, noise="default", seed=7,
                                                       faults=(FaultSpec("input.left", -1.0, 5.0),))
    a, b = runner.run(s), runner.run(s)
    for name in ("x", "y", "u", "u_a"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    c = runner.run(s.replace(seed=8))
    assert not np.array_equal(a.y, c.y)


def test_noise_seeded_and_sized():
    s = scenario.bundled("paper-nominal").replace(duration_s=10.0, noise="default", seed=3)
    r = runner.run(s)
    err = r.y - r.x
    from mujoco_rover.sensors import NOISE_PRESETS
    sigma = NOISE_PRESETS["default"]
    # 1000 samples: the sample std is within 10 % of sigma with probability > 0.998.
    np.testing.assert_allclose(err.std(axis=0), sigma, rtol=0.1)


@pytest.mark.parametrize("psi", [-10.0, -3.0, 4.0, 10.0, 20.0])
def test_plant_reports_a_start_heading_beyond_pi_as_given(psi):
    """The heading is continuous (never wrapped) from the start pose on: a start at 10 rad was
    read back as 3.717 rad (one 2 pi short) before the reset put the whole turns into the
    unwrapping offset."""
    from mujoco_rover.plant import MujocoPlant
    plant = MujocoPlant(0.01)
    x0 = plant.reset((1.0, -2.0, psi))
    # atan2 of the quaternion and the offset round to ~1e-15 rad per turn.
    assert x0[5] == pytest.approx(psi, abs=1e-12)
    for _ in range(20):
        x = plant.step(np.array([2.0, 3.0]))          # turning left, slowly
    assert psi < x[5] < psi + 0.2
