"""Fault detection and isolation across the MuJoCo gap: the paper's claims, every location with
both signs on two waypoint patterns, with ideal and noisy sensors, and no false alarms."""

from __future__ import annotations

import numpy as np
import pytest

from mujoco_rover import output, runner, scenario
from mujoco_rover.faults import LOCATIONS, FaultSpec
from mujoco_rover.scenario import Pattern, Scenario

#: The detector's design point per location: the fault size it is built to isolate (README
#: "Fault detection and isolation" lists the smallest sizes measured to be detected).
DESIGN = {"input.left": 1.0, "input.right": 1.0, "sensor.u": 0.2, "sensor.v": 0.2,
          "sensor.r": 0.1, "sensor.x": 1.0, "sensor.y": 1.0, "sensor.psi": 0.2}
ONSET = 30.0

#: Design-point cases the detector does not isolate today: (location, sign, pattern, noise).
#: Each is a strict xfail, so the suite fails when one starts passing and the list cannot go
#: stale; test_design_point_misses_are_safe checks what the detector answers instead. Empty since
#: the CUSUM design (issue 21): the -0.1 rad/s gyro bias on the serpentine, missed with the
#: 1.5 x peak thresholds (r_y.r's threshold equalled the fault), is isolated, timed from the
#: heading residual's CUSUM reset.
KNOWN_MISSES: set[tuple[str, float, str, str]] = set()


def _known_miss(request, location: str, sign: float, pattern: str, noise: str) -> None:
    if (location, sign, pattern, noise) in KNOWN_MISSES:
        request.applymarker(pytest.mark.xfail(strict=True, reason=(
            "a known miss at the design point (KNOWN_MISSES)")))


def _diagnose(s: Scenario) -> dict:
    return output.diagnose(runner.run(s))


def _check_isolated(d: dict, location: str, magnitude: float, onset: float = ONSET) -> None:
    assert d["alarm"]["raised"], d
    assert len(d["diagnosis"]) == 1, d["diagnosis"]          # no second, wrong diagnosis
    f = d["diagnosis"][0]
    assert f["location"] == location, (f, d["signature"])
    assert abs(f["onset_s"] - onset) <= 0.5, f                # the 0.5 s
    assert abs(f["magnitude"] - magnitude) <= 0.1 * abs(magnitude), f   # the 10 %
    assert f["detected_s"] >= onset and d["alarm"]["first_s"] >= onset


@pytest.mark.parametrize("name, location", [("paper-input-fault", "input.left"),
                                            ("paper-sensor-fault", "sensor.x")])
def test_paper_faults_diagnosed(paper_runs, name, location):
    d = output.diagnose(paper_runs(name))
    _check_isolated(d, location, -1.0)


def test_paper_nominal_no_alarm(paper_runs):
    d = output.diagnose(paper_runs("paper-nominal"))
    assert not d["alarm"]["raised"] and d["diagnosis"] == [], d


def _patterns():
    return {"serpentine": scenario.bundled("paper-nominal"),
            "lawnmower": scenario.bundled("lawnmower-nominal")}


@pytest.mark.slow
@pytest.mark.parametrize("pattern", ["serpentine", "lawnmower"])
@pytest.mark.parametrize("sign", [-1.0, 1.0])
@pytest.mark.parametrize("location", LOCATIONS)
def test_every_location_isolated(request, pattern, sign, location):
    _known_miss(request, location, sign, pattern, "none")
    base = _patterns()[pattern]
    mag = sign * DESIGN[location]
    _check_isolated(_diagnose(base.replace(faults=(FaultSpec(location, mag, ONSET),))), location, mag)


@pytest.mark.slow
@pytest.mark.parametrize("sign", [-1.0, 1.0])
@pytest.mark.parametrize("location", LOCATIONS)
def test_every_location_isolated_with_noise(request, sign, location):
    _known_miss(request, location, sign, "serpentine", "default")
    base = scenario.bundled("paper-nominal").replace(noise="default", seed=11)
    mag = sign * DESIGN[location]
    _check_isolated(_diagnose(base.replace(faults=(FaultSpec(location, mag, ONSET),))), location, mag)


@pytest.mark.slow
@pytest.mark.parametrize("location, sign, pattern, noise", sorted(KNOWN_MISSES))
def test_design_point_misses_are_safe(location, sign, pattern, noise):
    """Where the detector misses its design point it still raises the alarm after the onset and
    names no wrong location: nothing isolated, the injected location among the candidates."""
    base = _patterns()[pattern].replace(noise=noise, seed=11 if noise != "none" else 0)
    d = _diagnose(base.replace(faults=(FaultSpec(location, sign * DESIGN[location], ONSET),)))
    assert d["alarm"]["raised"] and d["alarm"]["first_s"] >= ONSET, d["alarm"]
    assert d["diagnosis"] == [] and not d["isolation"]["isolated"], d["diagnosis"]
    assert location in d["isolation"]["candidates"], d["isolation"]


#: Fault-free runs outside the detector's nominal campaigns (mujoco_rover/campaigns/
#: calibration-*.toml: the bundled patterns with seeds 1-5 and 11-13, random walks 31-46):
#: other seeds, other random waypoints, noise on and off.
FAULT_FREE = [
    scenario.bundled("paper-nominal").replace(noise="default", seed=21),
    scenario.bundled("lawnmower-nominal").replace(noise="default", seed=22),
    Scenario(name="random-61", duration_s=100.0, pattern=Pattern("random", (("seed", 61.0),))),
    Scenario(name="random-62", duration_s=100.0, noise="default", seed=7,
             pattern=Pattern("random", (("seed", 62.0),))),
    Scenario(name="serpentine-wide", duration_s=100.0,
             pattern=Pattern("serpentine", (("amplitude_m", 4.0), ("leg_length_m", 8.0), ("legs", 7)))),
]


@pytest.mark.slow
@pytest.mark.parametrize("s", FAULT_FREE, ids=lambda s: f"{s.name}-{s.noise}-{s.seed}")
def test_no_false_alarm(s):
    d = _diagnose(s)
    assert not d["alarm"]["raised"], (d["alarm"], d["signature"])


@pytest.mark.slow
@pytest.mark.parametrize("location, magnitude", [("input.left", -0.07), ("sensor.x", -0.05)])
def test_too_small_fault_not_guessed(location, magnitude):
    """A fault well under the detector's CUSUM drift is reported as not detected: with ideal
    sensors the input residual's drift is 0.35 / 2 = 0.175 V (analytic_model.evaluation
    TARGET_SHIFT), the position residual's 0.15 m; 0.07 V and 0.05 m are under half of them,
    so the statistic does not grow on average."""
    d = _diagnose(scenario.bundled("paper-nominal").replace(
        faults=(FaultSpec(location, magnitude, ONSET),)))
    assert not d["alarm"]["raised"] and d["diagnosis"] == [], d


@pytest.mark.slow
def test_a_fault_near_the_drift_is_missed_or_located_right():
    """input.left=-0.15@30 (under the 0.175 V drift, so the CUSUM grows only with the fault-free
    wander's help): not detected, or detected after the onset and located at input.left (or not
    isolated with it among the candidates), never elsewhere (measured: input.left -0.14 V, alarm
    38.26 s)."""
    d = _diagnose(scenario.bundled("paper-nominal").replace(
        faults=(FaultSpec("input.left", -0.15, ONSET),)))
    if d["alarm"]["raised"]:
        assert d["alarm"]["first_s"] >= ONSET
        assert all(f["location"] == "input.left" for f in d["diagnosis"]), d["diagnosis"]
        if not d["diagnosis"]:
            assert "input.left" in d["isolation"]["candidates"]


@pytest.mark.slow
def test_gyro_bias_below_the_design_size_is_not_blamed_on_the_motor():
    """sensor.r=-0.05@30, half the design size: the heading ramps; sensor.r, or not isolated
    with sensor.r among the candidates, never an input. (With the 1.5 x peak thresholds it was
    not isolated; with the CUSUM design it may be isolated: both are right, a motor is wrong.
    With the thresholds before the traction limit the bias also fired r_u.right, the case the
    ramp rule exists for: now it does not, so that rule is tested on its own below.)"""
    d = _diagnose(scenario.bundled("paper-nominal").replace(
        faults=(FaultSpec("sensor.r", -0.05, ONSET),)))
    assert d["alarm"]["raised"] and d["alarm"]["first_s"] >= ONSET
    assert "r_y.psi" in d["signature"]
    assert [f["location"] for f in d["diagnosis"]] in ([], ["sensor.r"]), d["diagnosis"]
    if not d["diagnosis"]:
        assert "sensor.r" in d["isolation"]["candidates"]


def test_input_residual_beside_a_ramping_heading_is_not_blamed_on_the_motor():
    """The ramp rule on synthetic residuals: r_u.right steps past its threshold at 30 s while
    r_y.psi ramps from 0 (a lying gyro: its bias moves the yaw rate GENISA starts from, and the
    dead-reckoned heading ramps). An input fault leaves the pose residuals quiet, so the detector
    must not say input.right: not isolated, sensor.r among the candidates."""
    from analytic_model import evaluation
    t = np.arange(6000) * 0.01
    # no normalisation (spread 1, centre 0: CUSUM drift 2), the shipped pose floor threshold
    th = {n: 50.0 for n in evaluation.RESIDUALS}
    cols = {n: np.zeros_like(t) for n in evaluation.RESIDUALS}
    cols["r_u.right"] = np.where(t >= 30.0, 10.0, 0.0)
    # passes the drift 0.4 s in, fires about a second in, still growing at the isolation time
    cols["r_y.psi"] = np.maximum(t - 30.0, 0.0) * 5.0
    ev = evaluation.evaluate(cols, t, th)
    assert {"r_u.right", "r_y.psi"} <= set(ev.signature), ev.signature
    assert ev.findings == []
    assert "sensor.r" in ev.candidates


@pytest.mark.slow
@pytest.mark.parametrize("location, magnitude, onset", [
    ("input.left", -1.0, 26.95), ("input.left", -1.0, 68.4),
    ("input.right", 1.0, 26.95), ("input.right", 1.0, 68.4)])
def test_input_fault_starting_on_a_straight_stretch_is_isolated(location, magnitude, onset):
    """A motor fault that begins while the rover is not turning shows in r_u as half its size
    on each side (the measurements carry only the voltage sum there, analytic_model.stiction).
    Read naively, both input residuals and r_y.u fire: 'sensor.u' (measured before the
    observable-steps rule, for the two left faults; the right ones were dated 1.6 s late). The
    detector isolates on the steps that carry the difference and times and sizes the fault
    from the sum: the right location, onset within 0.5 s, size within 10 %."""
    r = runner.run(scenario.bundled("paper-nominal").replace(
        faults=(FaultSpec(location, magnitude, onset),)))
    k = int(round(onset / r.scenario.control_period_s))
    # the fault does start on a straight: every step of the next 0.5 s after the onset tick is
    # stuck (at the onset tick itself the last turn is still dying out: |r| = 0.033 rad/s at
    # 26.95 s, just outside this calibration's stuck band of 0.02 rad/s)
    assert r.extra["genisa.yaw_stuck"][k + 1:k + 50].all()
    _check_isolated(output.diagnose(r), location, magnitude, onset)


@pytest.mark.slow
def test_input_fault_on_a_long_straight_leg_is_not_blamed_on_the_speed_sensor():
    """lawnmower, input.left=-1@10, on the first 15 s leg: the rover does not turn within the
    isolation window, so r_u shows half the fault on each side, which alone reads as sensor.u
    (measured before the joint rule, with the start-up chatter latched into the observable
    mean). Not isolated is right; a location other than input.left is wrong."""
    d = _diagnose(scenario.bundled("lawnmower-nominal").replace(
        faults=(FaultSpec("input.left", -1.0, 10.0),)))
    assert d["alarm"]["raised"]
    assert all(f["location"] == "input.left" for f in d["diagnosis"]), d["diagnosis"]
    if not d["diagnosis"]:
        assert "input.left" in d["isolation"]["candidates"]


@pytest.mark.slow
def test_a_signature_completed_after_the_window_is_isolated():
    """sensor.r=0.1@40 on the serpentine with default noise (seed 201): the heading residual
    raises the alarm at 40.63 s, in a turn, and the yaw-rate residual fires 3.04 s later, just
    past the 3 s window (measured); with nothing consistent at 3 s the isolation waits up to
    1.5 s more, and isolates sensor.r then."""
    s = scenario.bundled("paper-nominal").replace(
        noise="default", seed=201, duration_s=60.0, faults=(FaultSpec("sensor.r", 0.1, 40.0),))
    d = _diagnose(s)
    assert [f["location"] for f in d["diagnosis"]] == ["sensor.r"], (d["signature"], d["isolation"])
    assert abs(d["diagnosis"][0]["onset_s"] - 40.0) <= 1.0
    assert d["diagnosis"][0]["magnitude"] == pytest.approx(0.1, rel=0.2)
