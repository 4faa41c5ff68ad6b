"""The analytic model against the MJCF: shared parameters agree; the shipped calibration is
reproducible and fits held-out manoeuvres."""

from __future__ import annotations

import math

import numpy as np
import pytest

from analytic_model import calibration
from mujoco_rover import calibrate
from mujoco_rover.plant import load_model

from versions import calibrated_mujoco


def test_shared_parameters_match_compiled_mjcf():
    """Masses, inertia, geometry and motor constants of the shipped model are the MJCF's."""
    shipped = calibration.default_params()
    mjcf = calibrate.mjcf_params(load_model())
    for key, value in mjcf.items():
        # Both are float64 copies of the same compiled numbers: equal to rounding.
        assert getattr(shipped, key) == pytest.approx(value, rel=1e-12), key
    # And against first principles, so a wrong extraction cannot hide behind itself.
    assert shipped.mass_kg == pytest.approx(16.523 + 4 * 0.477, rel=1e-12)
    assert shipped.track_m == pytest.approx(0.376) and shipped.wheelbase_m == pytest.approx(0.262)
    assert shipped.wheel_radius_m == pytest.approx(0.098)
    # Yaw inertia: chassis Izz + 4 wheel spheres (2/5 m r^2) at (+-0.131, +-0.188).
    izz = 0.4485 + 4 * (0.4 * 0.477 * 0.098**2 + 0.477 * (0.131**2 + 0.188**2))
    assert shipped.yaw_inertia_kgm2 == pytest.approx(izz, rel=1e-9)
    assert shipped.wheel_spin_inertia_kgm2 == pytest.approx(0.4 * 0.477 * 0.098**2 + 0.002, rel=1e-9)
    assert (shipped.motor_resistance_ohm, shipped.gear_ratio) == (0.15, 20.0)
    assert shipped.motor_kt_nm_per_a == pytest.approx(0.0245) == shipped.motor_ke_v_s_per_rad


def test_shipped_file_matches_mjcf_hash():
    import hashlib
    from mujoco_rover.plant import default_model_path
    doc = calibration.load_document()
    assert doc["mjcf_sha256"] == hashlib.sha256(default_model_path().read_bytes()).hexdigest(), \
        "models/rover.xml changed since the calibration: run `mujoco-rover calibrate`"


def test_held_out_fit_reported():
    """The shipped report holds every held-out manoeuvre with both NRMSE kinds."""
    doc = calibration.load_document()
    held = {k: v for k, v in doc["report"].items() if v["role"] == "held-out"}
    assert {"paper-nominal", "lawnmower-nominal"} <= set(held)
    for v in held.values():
        for kind in ("open_loop_10s", "one_step"):
            assert all(math.isfinite(v[kind][s]) for s in ("u", "r"))


@pytest.mark.slow
@calibrated_mujoco
def test_calibration_regenerates_to_the_shipped_file(tmp_path):
    """`mujoco-rover calibrate` run afresh reproduces the shipped parameters and thresholds.

    The whole chain is deterministic (seeded manoeuvres, deterministic MuJoCo, a deterministic
    solver), so on one machine and one MuJoCo release the result is identical; 1e-6 relative
    leaves room only for floating-point differences between BLAS builds, far below anything that
    moves a residual (a 1e-6 change of a parameter moves the input residual by micro-volts).
    Another MuJoCo release moves the fit by more: 4.0.1 -> 4.2.0 moved the sway damping by
    4e-6 relative (measured), so this test runs only on the calibration's release."""
    doc = calibrate.calibrate(tmp_path / "calibration.json")
    shipped = calibration.load_document()
    for key, value in shipped["params"].items():
        assert doc["params"][key] == pytest.approx(value, rel=1e-6, abs=1e-12), key
    for key, value in shipped["thresholds"].items():
        assert doc["thresholds"][key] == pytest.approx(value, rel=1e-6), key
    assert (tmp_path / "calibration-report.json").is_file()
    assert (tmp_path / "calibration-fit.png").stat().st_size > 10_000


def test_shipped_model_is_integrable_by_rk4_at_the_control_rate():
    """Every velocity's fastest relaxation rate times the 10 ms step lies inside RK4's real
    stability interval (analytic_model.dynamics.decay_rates), so the integrated model follows
    the model instead of chattering around zero speed."""
    from analytic_model.dynamics import RK4_REAL_STABILITY, decay_rates
    p = calibration.default_params()
    for rate in decay_rates(p):
        assert 0.0 < rate * calibrate.CONTROL_DT < RK4_REAL_STABILITY


def test_an_unintegrable_fit_is_rejected():
    """A lateral Coulomb slope of 5.5 per step (the shipped fit before the smoothing bounds)."""
    import dataclasses
    p = dataclasses.replace(calibration.default_params(), lateral_friction_n=10.2,
                            friction_smoothing_mps=1e-3)
    with pytest.raises(calibrate.CalibrationError, match="sway .*RK4"):
        calibrate.check_integrable(p, calibrate.CONTROL_DT)


def test_fitted_values_are_clamped_to_their_bounds():
    """mujoco.minimize can step a rounding error past a bound (a suspended-rover fit stopped on
    surge_friction_n = -1.7e-18, which RoverParams refuses): _params clamps to FITTED's bounds
    and is the identity inside them."""
    import numpy as np
    from mujoco_rover.calibrate import FITTED, _params, mjcf_params
    from mujoco_rover.plant import load_model
    base = mjcf_params(load_model())
    theta = np.array([v[0] for v in FITTED.values()])
    names = list(FITTED)
    theta[names.index("surge_friction_n")] = -1.7e-18
    theta[names.index("traction_factor")] = FITTED["traction_factor"][2] + 1e-15
    p = _params(base, theta).to_dict()
    assert p["surge_friction_n"] == 0.0
    assert p["traction_factor"] == FITTED["traction_factor"][2]
    assert p["yaw_friction_nm"] == FITTED["yaw_friction_nm"][0]
