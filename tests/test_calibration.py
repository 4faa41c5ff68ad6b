"""The analytic model against the MJCF: shared parameters agree; the shipped calibration is
reproducible and fits held-out manoeuvres."""

from __future__ import annotations

import json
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
        "models/jackal.xml changed since the calibration: run `mujoco-rover calibrate`"


def test_held_out_fit_reported():
    """The shipped report holds every held-out manoeuvre with both NRMSE kinds."""
    doc = calibration.load_document()
    held = {k: v for k, v in doc["report"].items() if v["role"] == "held-out"}
    assert {"paper-nominal", "lawnmower-nominal"} <= set(held)
    for v in held.values():
        for kind in ("open_loop_10s", "one_step", "open_loop_10s_by_range"):
            assert all(math.isfinite(v[kind][s]) for s in ("u", "r"))
        # the range is wider than the spread, so the range-normalised figure is the smaller
        assert all(v["open_loop_10s_by_range"][s] < v["open_loop_10s"][s] for s in ("u", "r"))


def test_shipped_detector_design_and_its_check():
    """Every preset of the calibrate's campaigns has a design: a positive threshold and a
    positive spread per residual and context; the report carries the check campaigns' false
    alarms with their counts and simulated hours, on campaigns the fit did not use."""
    from analytic_model.evaluation import CONTEXTS, RESIDUALS
    doc = calibration.load_document()
    det = doc["detector"]
    assert set(det["presets"]) == set(calibrate.DETECTOR_CAMPAIGNS)
    report = json.loads(calibration.default_calibration_path().with_name(
        "calibration-report.json").read_text(encoding="utf-8"))
    for preset, d in det["presets"].items():
        th, norm = calibration.detector_design(preset)
        assert set(th) == set(RESIDUALS) and all(v > 0 for v in th.values())
        assert all(len(norm.spread[n]) == len(CONTEXTS) and min(norm.spread[n]) > 0
                   for n in RESIDUALS)
        fit_spec, check_spec = calibrate.DETECTOR_CAMPAIGNS[preset]
        assert d["fit"]["campaign"] == fit_spec and d["check"]["campaign"] == check_spec
        chk = report["detector"]["presets"][preset]["check"]
        assert chk["runs"] > 0 and chk["simulated_hours"] > 0
        assert chk["false_alarms_per_hour"] == chk["alarmed_runs"] / chk["simulated_hours"]
    with pytest.raises(ValueError, match="no detector design for noise preset 'nope'"):
        calibration.detector_design("nope")


@pytest.mark.calibration        # python -m pytest -m calibration: see _FULL below
@pytest.mark.slow
@calibrated_mujoco
def test_calibration_regenerates_the_shipped_parameters(tmp_path, monkeypatch):
    """`mujoco-rover calibrate` run afresh reproduces the shipped parameters and writes its
    files; the detector design it then runs (:func:`calibrate.design_detector`) is checked per
    preset by the test below, on the shipped parameters, so that the three presets' campaigns
    run beside the rest of the suite: here it returns the shipped section.

    The whole chain is deterministic (seeded manoeuvres, deterministic MuJoCo, a deterministic
    solver), so on one machine and one MuJoCo release the result is identical; 1e-6 relative
    leaves room only for floating-point differences between BLAS builds, far below anything that
    moves a residual (a 1e-6 change of a parameter moves the input residual by micro-volts).
    Another MuJoCo release moves the fit by more: 4.0.1 -> 4.2.0 moved the sway damping by
    4e-6 relative (measured), so this test runs only on the calibration's release."""
    shipped = calibration.load_document()
    seen = {}

    def shipped_design(params, workers, workdir, budget=None, progress=None):
        seen["params"] = params
        return shipped["detector"]

    monkeypatch.setattr(calibrate, "design_detector", shipped_design)
    doc = calibrate.calibrate(tmp_path / "calibration.json")
    for key, value in shipped["params"].items():
        assert doc["params"][key] == pytest.approx(value, rel=1e-6, abs=1e-12), key
    # the design is run on the fitted parameters, not on the shipped ones
    assert seen["params"].to_dict() == doc["params"]
    assert doc["report"].keys() == shipped["report"].keys()
    assert (tmp_path / "calibration-report.json").is_file()
    assert (tmp_path / "calibration-fit.png").stat().st_size > 10_000


#: The regeneration of the shipped calibration: the model fit above (about 4 CPU-minutes under
#: the suite's load) and the three presets' detector designs (216 nominal runs of 100 s, about
#: 12 CPU-minutes), together most of the suite's CPU time. They run with
#: ``python -m pytest -m calibration`` (over 12 minutes on 2 cores), which a change to the
#: plant, the sensors, the residuals or the design must pass before it ships (and
#: ``mujoco-rover calibrate`` rewrites the file); ``python -m pytest`` leaves them out to keep
#: the suite within CI's 20 minutes.
_FULL = pytest.mark.calibration


@pytest.mark.slow
@calibrated_mujoco
@_FULL
@pytest.mark.parametrize("preset", sorted(calibrate.DETECTOR_CAMPAIGNS))
def test_detector_design_regenerates_to_the_shipped_file(preset, tmp_path):
    """Each preset's detector design, run afresh from its bundled nominal campaigns on the
    shipped parameters (which the fit reproduces to 1e-6, test above), reproduces the shipped
    thresholds and the check campaign's false alarms (1e-6 relative: the same reasoning), and
    design_detector assembles the presets and the design's description as shipped."""
    shipped = calibration.load_document()["detector"]
    design = calibrate.design_preset(preset, calibration.default_params(), 1, tmp_path,
                                     shipped["budget_per_hour"])
    want = shipped["presets"][preset]
    for key, value in want["thresholds"].items():
        assert design["thresholds"][key] == pytest.approx(value, rel=1e-6), key
    assert design["check"] == want["check"]
    assert design["fit"]["campaign"] == want["fit"]["campaign"]


def test_design_detector_assembles_every_preset(monkeypatch, tmp_path):
    """design_detector is design_preset per preset of DETECTOR_CAMPAIGNS, with the shipped
    description around it (the presets themselves: the test above)."""
    shipped = calibration.load_document()["detector"]
    calls = []

    env = calibration.envelope()

    def one(preset, params, workers, workdir, budget, progress=None, envelope=None):
        calls.append((preset, workers, budget, envelope))
        return shipped["presets"][preset]

    monkeypatch.setattr(calibrate, "design_preset", one)
    # the design reads judged time inside the calibration's envelope, which it is handed
    doc = calibrate.design_detector(calibration.default_params(), 2, tmp_path, envelope=env)
    assert doc == shipped
    assert calls == [(p, 2, shipped["budget_per_hour"], env) for p in calibrate.DETECTOR_CAMPAIGNS]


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


def test_detector_campaigns_do_not_share_runs_with_the_held_out_ones():
    """The design is fitted on calibration-<preset>, checked on calibration-check-<preset>, and
    judged on nominal-held-out-<preset> and the fault campaigns: no (route, seed) pair of the fit
    campaign is in any other, and the random-walk routes of the three are disjoint."""
    from mujoco_rover.campaign.spec import resolve
    pairs = lambda c: {(r.scenario, r.noise, r.seed) for r in c.runs}
    routes = lambda c: {r.scenario for r in c.runs if "random" in r.scenario}
    for preset, (fit_spec, check_spec) in calibrate.DETECTOR_CAMPAIGNS.items():
        fit = resolve(fit_spec)
        others = [resolve(check_spec), resolve(f"nominal-held-out-{preset}"),
                  resolve("design-faults"), resolve("min-detectable"), resolve("fresh-faults"),
                  resolve("held-out-faults")]
        if preset == "none":
            others.append(resolve("small-faults"))
        for o in others:
            assert not pairs(fit) & pairs(o), (fit_spec, o.name)
            assert not routes(fit) & routes(o), (fit_spec, o.name)
        assert not routes(others[0]) & routes(others[1])
