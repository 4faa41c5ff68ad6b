"""The rover registry, the 4WD3's MJCF against its physical numbers, the MJCF contract, the
per-rover defaults, and the paper's three runs on the 4WD3 (issue 29)."""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from analytic_model import calibration
from mujoco_rover import rovers
from mujoco_rover.calibrate import mjcf_params
from mujoco_rover.cli import main
from mujoco_rover.control import ControlSettings
from mujoco_rover.guidance import GuidanceSettings
from mujoco_rover.scenario import ScenarioError, bundled, from_toml_text, load

FOURWD3 = rovers.ROVERS["4wd3"]

#: The group's numbers (domain notes 5b; skuntforg/FYP_MATLAB Rover_Rigid_Body_System_v1.m and
#: Rover_Motor_Model_v1.m).
MASS, JX, JY, JZ = 2.148, 0.0140, 0.0252, 0.0334
RADIUS, HALF_TRACK = 0.0635, 0.1245
R_OHM, KT = 4.0, 0.35
VMAX = 7.0

needs_4wd3_calibration = pytest.mark.skipif(
    not FOURWD3.calibration.is_file(), reason="analytic_model/calibration-4wd3.json not shipped")


def _whole_vehicle(model):
    """Mass, centre of mass and inertia tensor about it of every body under the chassis."""
    d = mujoco.MjData(model)
    mujoco.mj_forward(model, d)
    chassis = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "chassis")
    bodies = [b for b in range(model.nbody) if model.body_rootid[b] == chassis]
    m = sum(model.body_mass[b] for b in bodies)
    com = sum(model.body_mass[b] * d.xipos[b] for b in bodies) / m
    inertia = np.zeros((3, 3))
    for b in bodies:
        R = d.ximat[b].reshape(3, 3)
        dx = d.xipos[b] - com
        inertia += R @ np.diag(model.body_inertia[b]) @ R.T
        inertia += model.body_mass[b] * (dx @ dx * np.eye(3) - np.outer(dx, dx))
    return m, com, inertia, d


def test_4wd3_compiles_to_the_groups_numbers():
    """Mass, inertia about the centre of mass, wheel radius, half-track, motor R and K, gear and
    voltage limit read back from mjModel. Tolerance 1e-9: the MJCF writes the chassis' share to
    8 decimals, exact for these sums up to float rounding (1e-17); a wrong digit in the file is
    1e-8 or more."""
    model = rovers.load_model(FOURWD3)
    m, com, inertia, d = _whole_vehicle(model)
    assert m == pytest.approx(MASS, abs=1e-9)
    assert np.allclose(com[:2], d.xpos[1][:2], atol=1e-12)      # centre of mass on the origin
    assert np.diag(inertia) == pytest.approx([JX, JY, JZ], abs=1e-9)
    assert np.abs(inertia - np.diag(np.diag(inertia))).max() < 1e-12   # principal axes = body axes
    for w in rovers.CONTRACT_GEOMS:
        g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, w)
        assert model.geom_size[g, 0] == RADIUS
        b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, w)
        assert abs(model.body_pos[b, 1]) == HALF_TRACK
    for a in rovers.CONTRACT_ACTUATORS:
        i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, a)
        assert list(model.actuator_gainprm[i, :2]) == [R_OHM, KT]
        assert model.actuator_gear[i, 0] == 1.0
        assert list(model.actuator_ctrlrange[i]) == [-VMAX, VMAX]
    # the compiled law, as the analytic model reads it: stall torque K V / R at 7 V, and the
    # back-EMF term K^2 / R per rad/s (to float rounding)
    d.ctrl[:] = VMAX
    mujoco.mj_forward(model, d)
    assert d.actuator_force == pytest.approx([KT * VMAX / R_OHM] * 4, rel=1e-12)
    p = mjcf_params(model)
    assert p["mass_kg"] == pytest.approx(MASS, abs=1e-12)
    assert p["yaw_inertia_kgm2"] == pytest.approx(JZ, abs=1e-12)
    assert p["track_m"] == pytest.approx(2 * HALF_TRACK, abs=1e-15)
    assert (p["motor_resistance_ohm"], p["motor_kt_nm_per_a"], p["gear_ratio"]) == (R_OHM, KT, 1.0)


def test_4wd3_wheelbase_is_the_groups_box_less_a_wheel():
    """The wheelbase (not in their code) is their inertia's uniform box length less one wheel
    diameter; the same box reproduces their frontal and side areas (0.0316, 0.0448 m^2) to 1 %,
    and its width is their 2 x 0.1245 m to 0.1 %."""
    h2 = (JX + JY - JZ) * 6 / MASS
    length = math.sqrt((JZ - JX) * 12 / MASS + h2)
    width = math.sqrt((JZ - JY) * 12 / MASS + h2)
    assert width == pytest.approx(2 * HALF_TRACK, rel=1e-3)
    assert width * math.sqrt(h2) == pytest.approx(0.0316, rel=1e-2)
    assert length * math.sqrt(h2) == pytest.approx(0.0448, rel=1e-2)
    p = mjcf_params(rovers.load_model(FOURWD3))
    assert p["wheelbase_m"] == pytest.approx(length - 2 * RADIUS, abs=1e-3)


def test_registry_resolves_names_and_paths(tmp_path):
    assert rovers.resolve("jackal").mjcf.name == "jackal.xml"
    assert rovers.resolve("jackal").calibration == calibration.default_calibration_path()
    assert rovers.resolve("4wd3") is FOURWD3
    assert FOURWD3.mjcf.is_file() and FOURWD3.voltage_limit_v == VMAX and FOURWD3.supply_v == 7.4
    with pytest.raises(rovers.RoverError, match="unknown rover 'husky'; known: jackal, 4wd3"):
        rovers.resolve("husky")
    mine = tmp_path / "mine.xml"
    mine.write_bytes(FOURWD3.mjcf.read_bytes())
    r = rovers.resolve(str(mine))
    assert r.name == "mine" and r.mjcf == mine.resolve()
    assert r.calibration == mine.with_suffix(".calibration.json").resolve()
    # a user's MJCF gets the defaults derived from it: the 4WD3's, for a copy of the 4WD3
    assert (r.control, r.guidance, r.voltage_limit_v) == (FOURWD3.control, FOURWD3.guidance, VMAX)


def test_defaults_are_derived_from_the_mjcfs():
    """The registry's 4WD3 gains and speeds are derive_defaults of its MJCF (rovers docstring),
    and the derivation gives the Jackal back its own (hand-tuned) gains and speeds."""
    control, guidance = rovers.derive_defaults(rovers.load_model(FOURWD3))
    assert (control, guidance) == (FOURWD3.control, FOURWD3.guidance)
    control, guidance = rovers.derive_defaults(rovers.load_model(rovers.ROVERS["jackal"]))
    assert (control, guidance) == (ControlSettings(), GuidanceSettings())
    # the feedforward is the no-load volts per m/s, N Ke / r_w
    assert FOURWD3.control.speed_feedforward_v_per_mps == pytest.approx(KT / RADIUS, rel=5e-3)
    assert FOURWD3.time_scale == pytest.approx(1.0 / 0.529)


def _broken(tmp_path) -> Path:
    text = FOURWD3.mjcf.read_text()
    text = text.replace('name="motor_rr"', 'name="motor_x"').replace('<geom name="wheel_fl" ',
                                                                     '<geom name="tyre_fl" ')
    p = tmp_path / "bad.xml"
    p.write_text(text)
    return p


def test_a_bad_mjcf_gets_one_error_naming_what_is_missing(tmp_path, capsys):
    bad = _broken(tmp_path)
    with pytest.raises(rovers.RoverError) as e:
        rovers.resolve(str(bad))
    msg = str(e.value)
    assert "\n" not in msg and "actuator motor_rr" in msg and "geom wheel_fl" in msg
    assert main(["run", "paper-nominal", "--rover", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "actuator motor_rr, geom wheel_fl" in err[0]
    assert not (tmp_path / "o").exists()
    assert main(["run", "paper-nominal", "--rover", "husky"]) == 2
    assert capsys.readouterr().err.strip() == ("mujoco-rover: error: unknown rover 'husky'; "
                                               "known: jackal, 4wd3 (or a path to an MJCF file)")
    assert main(["calibrate", "--rover", str(bad)]) == 2
    assert "actuator motor_rr" in capsys.readouterr().err


def test_scenario_rover_key_takes_the_rovers_defaults_for_unset_keys(tmp_path):
    s = from_toml_text('name = "t"\nrover = "4wd3"\nwaypoints = [[5, 0]]\n[control.speed]\nkp = 5.0\n')
    assert s.rover == "4wd3"
    assert s.control.speed.kp == 5.0 and s.control.speed.ki == FOURWD3.control.speed.ki
    assert s.control.heading == FOURWD3.control.heading and s.guidance == FOURWD3.guidance
    assert s.to_dict()["rover"] == "4wd3" and "rover" not in bundled("paper-nominal").to_dict()
    # back on the Jackal the key set stays, the others are the Jackal's
    j = s.with_rover("jackal")
    assert j.control.speed.kp == 5.0 and j.control.speed.ki == ControlSettings().speed.ki
    assert j.guidance == GuidanceSettings()
    # a path is relative to the scenario file
    (tmp_path / "m").mkdir()
    (tmp_path / "m" / "r.xml").write_bytes(FOURWD3.mjcf.read_bytes())
    f = tmp_path / "s.toml"
    f.write_text('rover = "m/r.xml"\nwaypoints = [[5, 0]]\n')
    assert load(f).rover == str((tmp_path / "m" / "r.xml").resolve())
    f.write_text('rover = "nope"\nwaypoints = [[5, 0]]\n')
    with pytest.raises(ScenarioError, match=r"unknown rover 'nope'.*\(line 1\)"):
        load(f)


def test_4wd3_drives_the_paper_route_with_its_defaults():
    """The derived gains follow the serpentine: every waypoint in the paper's duration times the
    time scale (100 / 0.529 = 189.04, rounded up: 190 s), at no more than the cruise speed plus 10 % overshoot."""
    from mujoco_rover.paper import paper_scenario
    from mujoco_rover.runner import run
    s = paper_scenario("paper-nominal", "4wd3")
    assert s.duration_s == math.ceil(100.0 * FOURWD3.time_scale) == 190.0 and s.control == FOURWD3.control
    r = run(s, onboard=False)
    assert np.isfinite(r.reached_s).all()
    assert r.x[:, 0].max() < 1.1 * FOURWD3.guidance.speed_max_mps
    assert np.abs(r.u).max() <= VMAX


@needs_4wd3_calibration
def test_4wd3_is_designed_as_the_jackal_is_and_keeps_calibrates_turn_term_rule():
    """The 4WD3's detector is the held design on the Jackal's nominal campaigns (issue 33: each
    rover calibrated this way), not a design from before the held contexts, which would read a
    tight turn or a spin with the `turning` context's figures; and its fit carries the turn term
    exactly when calibrate's rule says it was identified (docs/model.md, "The 4WD3's fit")."""
    from analytic_model import evaluation
    doc = calibration.load_document(FOURWD3.calibration)
    jackal = calibration.load_document(rovers.ROVERS["jackal"].calibration)
    assert doc["detector"]["contexts"] == jackal["detector"]["contexts"]
    assert doc["detector"]["judged_time"] == jackal["detector"]["judged_time"]
    for preset, design in doc["detector"]["presets"].items():
        assert design["normalisation"]["contexts"] == list(evaluation.CONTEXTS), preset
        for part in ("fit", "check"):     # the same campaigns, driven by the 4WD3
            want = jackal["detector"]["presets"][preset][part]
            got = design[part]
            assert (got["campaign"], got["simulated_hours"]) == (
                want["campaign"], pytest.approx(want["simulated_hours"])), (preset, part)
    turn = doc["turn_fit"]
    assert turn["identified"] == (turn["radii_m"][0] < turn["best_radius_m"] < turn["radii_m"][-1])
    carries = calibration.load_params(FOURWD3.calibration).yaw_friction_spin_nm > 0.0
    assert carries == turn["identified"]


@needs_4wd3_calibration
def test_4wd3_calibration_loads_and_matches_its_mjcf():
    doc = calibration.load_document(FOURWD3.calibration)
    assert doc["rover"] == "4wd3"
    assert doc["mjcf_sha256"] == hashlib.sha256(FOURWD3.mjcf.read_bytes()).hexdigest()
    params = calibration.load_params(FOURWD3.calibration).to_dict()
    physical = mjcf_params(rovers.load_model(FOURWD3))
    assert sorted(physical) == doc["from_mjcf"]
    for k, v in physical.items():       # copied, not fitted: equal to the bit
        assert params[k] == v, k
    for preset in ("none", "default", "field"):
        assert set(doc["detector"]["presets"][preset]["thresholds"])
    report = json.loads(FOURWD3.calibration.with_name("calibration-4wd3-report.json").read_text())
    assert set(report["nrmse"]) == set(doc["report"])
    # the Jackal's file is untouched and still the default
    assert "rover" not in calibration.load_document()


def _paper_run(name: str, duration: float):
    from mujoco_rover.output import diagnose
    from mujoco_rover.paper import paper_scenario
    from mujoco_rover.rovers import calibration_context
    from mujoco_rover.runner import run
    s = paper_scenario(name, "4wd3").replace(duration_s=duration)
    with calibration_context("4wd3"):
        r = run(s)
        return r, diagnose(r)


@needs_4wd3_calibration
@pytest.mark.slow
def test_4wd3_paper_signatures():
    """The paper's three runs on the 4WD3, cut to 60 s (the fault at 30 s, the report's windows
    end at 60 s): no alarm without a fault; the input fault's r_u.left near -1 V with r_u.right
    near 0, isolated as input.left; the sensor fault isolated as sensor.x at about -1 m. The
    bands are those the paper's figures show (the residual "steps to -1 V"): 0.25 V and 0.25 m
    around the injected size, 0.25 V of drift on the healthy side."""
    nom, dn = _paper_run("paper-nominal", 60.0)
    assert not dn["alarm"]["raised"]
    inp, di = _paper_run("paper-input-fault", 60.0)
    after = inp.t >= 35.0
    assert np.nanmean(inp.extra["r_u.left"][after]) == pytest.approx(-1.0, abs=0.25)
    assert abs(np.nanmean(inp.extra["r_u.right"][after])) < 0.25
    assert [f["location"] for f in di["diagnosis"]][:1] == ["input.left"]
    assert di["diagnosis"][0]["magnitude"] == pytest.approx(-1.0, abs=0.25)
    assert di["alarm"]["first_s"] >= 30.0
    sen, ds = _paper_run("paper-sensor-fault", 60.0)
    assert [f["location"] for f in ds["diagnosis"]][:1] == ["sensor.x"]
    assert ds["diagnosis"][0]["magnitude"] == pytest.approx(-1.0, abs=0.25)
    assert ds["alarm"]["first_s"] >= 30.0


@needs_4wd3_calibration
def test_run_records_the_rover(tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["run", "paper-nominal", "--rover", "4wd3", "--duration", "3", "--no-plots",
                 "--out", str(out)]) == 0
    line = capsys.readouterr().out
    assert "paper-nominal (--duration 3 --rover 4wd3)" in line
    s = json.loads((out / "summary.json").read_text())
    assert s["overrides"] == {"duration_s": 3.0, "rover": "4wd3"}
    assert s["rover"]["name"] == "4wd3" and s["rover"]["mjcf"] == "4wd3.xml"
    assert s["rover"]["mjcf_sha256"] == hashlib.sha256(FOURWD3.mjcf.read_bytes()).hexdigest()
    assert s["rover"]["calibration"]["file"] == "calibration-4wd3.json"
    assert s["rover"]["calibration"]["matches_mjcf"]
    assert s["scenario"]["rover"] == "4wd3"
    assert s["scenario"]["guidance"]["speed_max_mps"] == FOURWD3.guidance.speed_max_mps
    from mujoco_rover.cli import _run_label
    assert _run_label("paper-nominal", {"rover": "4wd3"}) == "paper-nominal+rover"


# ----------------------------------------------------------------------------- campaigns

_SPEC = """name = "two-rovers"
scenarios = ["paper-nominal"]
duration_s = 40.0
noise = ["none"]
seeds = [0, 1]
nominal_runs = 1
{rovers}
[[faults]]
location = "input.left"
magnitudes = [-1.0]
onsets_s = [30.0]
"""


def test_campaign_rovers_axis_expands_and_keeps_the_jackal_identity(tmp_path):
    from mujoco_rover.campaign import spec as spec_mod
    from mujoco_rover.campaign.ledger import Ledger
    plain = spec_mod.from_toml_text(_SPEC.format(rovers=""), source="t.toml", base=tmp_path)
    only_j = spec_mod.from_toml_text(_SPEC.format(rovers='rovers = ["jackal"]'), source="t.toml",
                                     base=tmp_path)
    both = spec_mod.from_toml_text(_SPEC.format(rovers='rovers = ["jackal", "4wd3"]'),
                                   source="t.toml", base=tmp_path)
    # naming the Jackal alone is the campaign without the key: same runs, same identity
    assert only_j.hash == plain.hash and len(plain.runs) == 4
    assert len(both.runs) == 8 and both.grid == (1, 1, 2, 2)
    assert [r.rover for r in both.runs] == ["jackal"] * 4 + ["4wd3"] * 4
    r = both.runs[5]
    assert r.argv()[-2:] == ["--rover", "4wd3"] and r.params()["rover"] == "4wd3"
    s = spec_mod.scenario_for(both, r)
    assert s.rover == "4wd3" and s.control == FOURWD3.control and s.guidance == FOURWD3.guidance
    assert spec_mod.scenario_for(both, both.runs[1]) == spec_mod.scenario_for(plain, plain.runs[1])
    with pytest.raises(spec_mod.SpecError, match="rovers: unknown rover 'husky'"):
        spec_mod.from_toml_text(_SPEC.format(rovers='rovers = ["husky"]'), source="t.toml",
                                base=tmp_path)
    with Ledger.open_for(tmp_path, both, mujoco_version="x", detectors=["combined"]) as led:
        led.record(both.runs[5], status="done", error=None, wall_s=1.0, score=None)
        assert [row["rover"] for row in led.rows()] == ["4wd3"]


def test_metrics_and_report_break_down_per_rover(tmp_path):
    from mujoco_rover.campaign.metrics import write_outputs

    def row(i, rover, alarm):
        from mujoco_rover.campaign.score import ROC_SCALES
        d = {"alarm": {"raised": alarm is not None, "first_s": alarm},
             "diagnosis": [] if alarm is None else [{"location": "input.left", "magnitude": -1.0,
                                                     "onset_s": 30.0, "detected_s": alarm,
                                                     "residual": "r_u.left"}],
             "signature": [], "isolation": {"isolated": True, "candidates": []}, "residuals": {}}
        roc = {"combined": {"scales": list(ROC_SCALES), "first_alarm_s": [alarm] * len(ROC_SCALES)}}
        return {"run": i, "scenario": "p", "noise": "none", "seed": i, "location": "input.left",
                "magnitude": -1.0, "onset_s": 30.0, "duration_s": 40.0, "status": "done",
                "error": None, "wall_s": 0.5, "rover": rover,
                "score": {"diagnoses": {"combined": d}, "roc": roc, "peaks": {}}}
    rows = [row(0, "jackal", 30.5), row(1, "jackal", 30.6), row(2, "4wd3", 30.4), row(3, "4wd3", None)]
    m = write_outputs(rows, tmp_path, spec={"name": "two"}, wall_s=1.0)
    per = m["per_rover"]
    assert set(per) == {"jackal", "4wd3"}
    assert per["jackal"]["combined"]["all"]["detection_rate"] == 1.0
    assert per["4wd3"]["combined"]["all"]["detection_rate"] == 0.5
    csv_rows = (tmp_path / "runs.csv").read_text().splitlines()
    header = csv_rows[0].split(",")
    # rover stays where it was; the isolation delays are appended after it, then the mission
    # columns (issue 31): no column moves
    from mujoco_rover.campaign.metrics import RUNS_CSV_MISSION
    k = header.index("rover")
    tail = header[k + 1:]
    assert tuple(tail[-len(RUNS_CSV_MISSION):]) == RUNS_CSV_MISSION
    assert tail[:-len(RUNS_CSV_MISSION)] and all(h.endswith(".isolation_delay_s")
                                                 for h in tail[:-len(RUNS_CSV_MISSION)])
    assert csv_rows[3].split(",")[k] == "4wd3"
    text = (tmp_path / "report.md").read_text()
    assert "## Metrics per rover" in text and "| 4wd3 |" in text
    # With a conditions axis too, the sets are broken down per rover: each rover has its own
    # model and detector, so a set's statistics must not pool the two designs.
    for r, c in zip(rows, ("light", "light", "light", "light")):
        r["conditions"] = c
    m = write_outputs(rows, tmp_path, spec={"name": "two"}, wall_s=1.0)
    per = m["per_conditions"]
    assert set(per) == {"jackal/light", "4wd3/light"}
    assert per["jackal/light"]["combined"]["detection_rate"] == 1.0
    assert per["4wd3/light"]["combined"]["detection_rate"] == 0.5
    one = write_outputs(rows[:2], tmp_path, spec={"name": "one"}, wall_s=1.0)   # one rover:
    assert set(one["per_conditions"]) == {"light"}                              # the set's name


def test_dry_run_names_every_axis_of_its_count(tmp_path, capsys):
    """The --dry-run shape multiplies to the run count, with the condition sets and rovers."""
    from mujoco_rover.cli import main
    spec = tmp_path / "s.toml"
    spec.write_text('name = "ax"\nscenarios = ["paper-nominal"]\nduration_s = 20.0\n'
                    'noise = ["none"]\nseeds = [1, 2]\nrovers = ["jackal", "4wd3"]\n'
                    'conditions = [{ name = "light" }, { name = "slope", slope_deg = 4.0 }]\n')
    assert main(["campaign", str(spec), "--dry-run"]) == 0
    out = capsys.readouterr().out
    first = out.splitlines()[0]
    assert first.startswith("ax: 8 runs (1 scenario(s) x 2 condition set(s) x 2 rover(s) x "
                            "1 noise x 2 seed(s) x 1)"), first
    header = out.splitlines()[1].split()
    assert header[-2:] == ["conditions", "rover"]


def test_calibrate_rover_writes_the_rovers_own_file(tmp_path, monkeypatch, capsys):
    """calibrate --rover: the 4WD3's goes to calibration-4wd3.json, a user's MJCF's beside it,
    the Jackal's stays calibration.json (the fit itself is the calibration's own tests')."""
    from mujoco_rover import calibrate as cal
    seen = []

    def fake(out, max_iter, bar, workers, workdir, budget, rover=None):
        seen.append((Path(out), rover))
        raise cal.CalibrationError("stopped by the test")

    monkeypatch.setattr(cal, "_calibrate", fake)
    mine = tmp_path / "mine.xml"
    mine.write_bytes(FOURWD3.mjcf.read_bytes())
    for argv in (["--rover", "4wd3"], ["--rover", str(mine)], []):
        assert main(["calibrate", *argv]) == 3      # the fake's rejection, after resolving
    assert [s[0] for s in seen] == [FOURWD3.calibration, mine.with_suffix(".calibration.json").resolve(),
                                    calibration.default_calibration_path()]
    assert [s[1].name for s in seen] == ["4wd3", "mine", "jackal"]
    assert "stopped by the test" in capsys.readouterr().err


@needs_4wd3_calibration
def test_a_campaign_run_on_the_4wd3_is_scored_with_its_calibration(tmp_path):
    """A campaign worker's score of a 4WD3 run is the diagnosis `mujoco-rover run --rover 4wd3`
    writes (the 4WD3's thresholds, not the Jackal's: those differ, so a mix-up shows)."""
    from mujoco_rover.campaign import spec as spec_mod
    from mujoco_rover.campaign.execute import Task, run_task
    c = spec_mod.from_toml_text(_SPEC.format(rovers='rovers = ["4wd3"]'), source="t.toml",
                                base=tmp_path)
    r = c.runs[1]                       # input.left -1 V at 30 s, 40 s
    assert r.location == "input.left" and r.rover == "4wd3"
    out = run_task(Task(r, spec_mod.scenario_for(c, r), (), None, False, None, True))
    assert out["status"] == "done", out["error"]
    got = out["score"]["diagnoses"]["combined"]
    assert main(["run", *r.argv(), "--no-plots", "--out", str(tmp_path / "single")]) == 0
    want = json.loads((tmp_path / "single" / "diagnosis.json").read_text())
    assert got["alarm"] == want["alarm"]
    assert got["residuals"] == want["residuals"]
    j = calibration.load_document()["detector"]["presets"]["none"]["thresholds"]
    assert {k: v["threshold"] for k, v in want["residuals"].items()} != j


def test_the_detector_design_drives_the_rover_being_calibrated():
    """Every run of the nominal campaigns calibrate --rover 4wd3 designs on is the 4WD3's, with its
    gains (the first 4WD3 design ran them on the Jackal: each Run named its own rover)."""
    from mujoco_rover.calibrate import DETECTOR_CAMPAIGNS, nominal_campaign
    from mujoco_rover.campaign.spec import resolve, scenario_for
    for specs in DETECTOR_CAMPAIGNS.values():
        for spec in specs:
            c = nominal_campaign(spec, "4wd3")
            assert len(c.runs) == len(resolve(spec).runs)
            for r in c.runs:
                s = scenario_for(c, r)
                assert (s.rover, s.control, s.guidance) == ("4wd3", FOURWD3.control, FOURWD3.guidance)
            assert nominal_campaign(spec) == resolve(spec)


@needs_4wd3_calibration
@pytest.mark.slow
@pytest.mark.calibration
def test_4wd3_calibration_regenerates_the_shipped_file(tmp_path):
    """`mujoco-rover calibrate --rover 4wd3` afresh (about 28 minutes on the shared 2-core
    machine: run with -m calibration) reproduces the shipped fit and design. Deterministic like
    the Jackal's (tests/test_calibration.py): 1e-6 relative is room for BLAS differences only."""
    if mujoco.__version__ != calibration.load_document(FOURWD3.calibration)["mujoco_version"]:
        pytest.skip("the 4WD3's calibration was fitted on another MuJoCo release")
    from mujoco_rover.calibrate import calibrate
    shipped = calibration.load_document(FOURWD3.calibration)
    doc = calibrate(tmp_path / "calibration-4wd3.json", rover="4wd3", workers=2)
    for key, value in shipped["params"].items():
        assert doc["params"][key] == pytest.approx(value, rel=1e-6, abs=1e-12), key
    for preset, want in shipped["detector"]["presets"].items():
        got = doc["detector"]["presets"][preset]
        for key, value in want["thresholds"].items():
            assert got["thresholds"][key] == pytest.approx(value, rel=1e-6), (preset, key)
        assert got["check"] == want["check"]
