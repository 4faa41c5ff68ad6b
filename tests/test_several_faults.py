"""Issue 22's several faults: after a first isolation the detector watches the residuals the
first fault leaves quiet and reports a later fault there, in order of onset; faults within the
isolation window of each other fall under the single-fault rule, and ``diagnosis.json`` says so.

The watched residuals are those every row of the first location holds at ``0`` in the fault
signature table (:meth:`analytic_model.signatures.Table.insensitive`); the runs check the pairs
whose signatures do not overlap on both patterns and both presets (``slow``: 16 runs of 75 s).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from analytic_model import evaluation, signatures
from analytic_model.detect import combined, detectors
from mujoco_rover import output, runner, scenario
from mujoco_rover.faults import parse_fault_spec

#: issue 21's "correct" (as tests/test_fault_kinds.py): onset within 1 s, size within 20 %
ONSET_TOL_S, SIZE_TOL = 1.0, 0.2
PATTERNS = {"serpentine": "paper-nominal", "lawnmower": "lawnmower-nominal"}


def _diagnose(pattern: str, noise: str, specs: tuple[str, ...], duration_s: float = 75.0) -> dict:
    s = scenario.bundled(PATTERNS[pattern]).replace(
        duration_s=duration_s, noise=noise, seed=11 if noise != "none" else 0,
        faults=tuple(parse_fault_spec(x) for x in specs))
    return output.diagnose(runner.run(s))


def test_an_input_fault_leaves_the_pose_residuals_to_watch():
    t = signatures.COMBINED
    assert t.insensitive("input.left") == ("r_y.x", "r_y.y", "r_y.psi")
    assert t.insensitive("sensor.x") == ("r_y.u", "r_y.v", "r_y.r")
    assert t.insensitive("sensor.psi") == ("r_y.u", "r_y.v", "r_y.r")
    # a velocity-sensor bias reaches every residual (GENISA and the dead reckoning read it)
    assert t.insensitive("sensor.u") == () and t.insensitive("sensor.r") == ()
    assert t.insensitive("motor.fl") == ()          # not a row: nothing to watch


# --- the detector's loop on synthetic residuals (fast) -----------------------------------------

T = np.round(np.arange(0.0, 80.0, 0.01), 10)


def _columns(noise: float = 0.0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(0)
    return {n: noise * rng.standard_normal(len(T)) for n in evaluation.RESIDUALS}


def _combined(cols, noise: str, **extra) -> dict:
    d = combined(cols, T, output.run_thresholds(None, noise), extra={"noise": noise, **extra})
    json.dumps(d, allow_nan=False)             # diagnosis.json's content: strict JSON
    return d


def test_a_pose_step_after_an_input_step_is_a_second_finding():
    cols = _columns()
    cols["r_u.left"][T >= 30] = -1.0
    cols["r_y.x"][T >= 50] = 1.0
    d = _combined(cols, "none")
    assert [(x["location"], x["onset_s"], x["magnitude"]) for x in d["diagnosis"]] == \
        [("input.left", 30.0, -1.0), ("sensor.x", 50.0, 1.0)]
    (later,) = d["isolation"]["later"]
    assert later["watched"] == ["r_y.x", "r_y.y", "r_y.psi"] and later["signature"] == ["r_y.x"]
    assert later["alarm_s"] >= 50.0 and d["isolation"]["single_fault_within_s"] == 3.0


def test_an_input_fault_after_a_pose_step_is_read_from_the_velocity_residuals():
    """Without r_u in the watch, an input fault is the forward detector's: r_y.u and r_y.r of
    opposite signs is the left side, sized through the model's surge gain (m/s per V)."""
    cols = _columns()
    cols["r_y.x"][T >= 30] = 1.0
    cols["r_y.u"][T >= 50] = -0.1
    cols["r_y.r"][T >= 50] = 0.1
    d = _combined(cols, "none")
    assert [x["location"] for x in d["diagnosis"]] == ["sensor.x", "input.left"]
    f = d["diagnosis"][1]
    gain = detectors._forward_gains()["input.left"]
    assert f["residual"] == "r_y.u" and abs(f["onset_s"] - 50.0) <= 0.1
    assert f["magnitude"] == pytest.approx(-0.1 / gain, rel=1e-3)
    assert d["isolation"]["later"][0]["watched"] == ["r_y.u", "r_y.v", "r_y.r"]


def test_no_watch_after_a_stuck_sensor():
    """A stuck heading (the measurement repeats, the residual's noise vanishes) leaves the rover
    steering blind: a velocity step 20 s later is not reported as a second fault."""
    cols = _columns(0.002)
    y_psi = 0.01 * np.random.default_rng(1).standard_normal(len(T))
    cols["r_y.psi"][T >= 30] = 0.1
    y_psi[T >= 30] = y_psi[np.searchsorted(T, 30.0)]
    cols["r_y.u"][T >= 50] += -0.1
    cols["r_y.r"][T >= 50] += 0.1
    d = _combined(cols, "default", **{"y.psi": y_psi})
    assert [(x["location"], x["kind"]) for x in d["diagnosis"]] == [("sensor.psi", "stuck")]
    assert d["isolation"]["later"] == []


def test_two_faults_in_one_window_are_not_read_as_a_gyro_bias():
    """An input fault and a position offset 1 s apart fire r_u.left, r_y.u, r_y.r and r_y.y in
    one window (measured: input.left=-1@30 with sensor.y=-1@31 on the serpentine). No single
    fault explains that: a gyro bias would ramp the heading residual (the gyro is the dead-
    reckoned heading's only source), an input fault leaves r_y.y quiet, a position offset
    r_y.u and r_y.r. Not isolated: the candidates are the single locations whose rows, needs
    aside, explain what fired (the two injected are not among them), the pairs the two-fault
    explanations."""
    fired = ("r_u.left", "r_y.u", "r_y.r", "r_y.y")
    obs = signatures.Observation(fired, {n: "step" for n in fired}, {n: 1 for n in fired},
                                 {n: 2.0 for n in fired}, {}, {"r_u.left": 5.0,
                                                               "r_u.right": 0.5})
    m = signatures.match(signatures.COMBINED, obs)
    assert m.location is None, m
    assert not {"input.left", "sensor.y"} & set(m.candidates), m.candidates
    # the pairs of locations that together explain it: the injected one and a speed bias
    # with the position offset (its row allows r_u, r_y.u, r_y.r; sensor.y's the step on r_y.y)
    assert m.pairs == (("input.left", "sensor.y"), ("sensor.u", "sensor.y")), m.pairs
    # a gyro bias's own signature still is one
    fired = ("r_y.r", "r_y.psi")
    gyro = signatures.Observation(fired, {"r_y.r": "step", "r_y.psi": "ramp"},
                                  {n: 1 for n in fired}, {n: 2.0 for n in fired}, {}, {})
    assert signatures.match(signatures.COMBINED, gyro).location == "sensor.r"


PAIRS = [
    ("input.left=-1@30", "sensor.x=1@50"),
    ("input.right=1@30", "sensor.r=0.1@50"),
    ("sensor.y=1@30", "input.right=1@50"),
    ("sensor.psi=0.2@30", "input.left=-1@50"),
]




@pytest.mark.slow
@pytest.mark.parametrize("pair", PAIRS, ids=lambda p: "+".join(p))
@pytest.mark.parametrize("pattern", PATTERNS)
@pytest.mark.parametrize("noise", ("none", "default"))
def test_a_later_fault_is_reported_after_the_first(pattern, noise, pair):
    d = _diagnose(pattern, noise, pair)
    want = [parse_fault_spec(x) for x in pair]
    assert d["alarm"]["first_s"] >= want[0].onset_s
    assert [x["location"] for x in d["diagnosis"]] == [f.location for f in want], \
        (d["diagnosis"], d["isolation"])
    for x, f in zip(d["diagnosis"], want):
        assert abs(x["onset_s"] - f.onset_s) <= ONSET_TOL_S, x
        assert abs(x["magnitude"] - f.magnitude) <= SIZE_TOL * abs(f.magnitude), x
    later = d["isolation"]["later"]
    assert len(later) == 1 and later[0]["isolated"], later
    assert later[0]["alarm_s"] >= want[1].onset_s
    # what the first location leaves quiet: the pose residuals after an input fault, the
    # velocity residuals after a pose-sensor fault
    assert later[0]["watched"] == (["r_y.x", "r_y.y", "r_y.psi"] if want[0].location
                                   .startswith("input.") else ["r_y.u", "r_y.v", "r_y.r"])
    assert d["isolation"]["single_fault_within_s"] == evaluation.ISOLATION_WINDOW_S


@pytest.mark.slow
def test_the_detector_figure_marks_the_later_alarm():
    from mujoco_rover import plots
    s = scenario.bundled("paper-nominal").replace(
        duration_s=60.0, faults=(parse_fault_spec("input.left=-1@30"),
                                 parse_fault_spec("sensor.x=1@45")))
    r = runner.run(s)
    d = output.diagnose(r)
    (later,) = d["isolation"]["later"]
    axes = plots.plot_detector(r, d, None)
    assert {a.later_lines for a in axes.values()} == {(later["alarm_s"],)}
    assert {a.alarm_line for a in axes.values()} == {d["alarm"]["first_s"]}


@pytest.mark.slow
@pytest.mark.parametrize("pattern", PATTERNS)
def test_two_faults_in_one_window_list_their_pair(pattern):
    """Inside the isolation window the single-fault rule isolates nothing; the injected pair is
    among the pairs that explain the signature, and no finding is a guess."""
    d = _diagnose(pattern, "none", ("input.left=-1@30", "sensor.y=1@31"), duration_s=45.0)
    assert d["diagnosis"] == [] and not d["isolation"]["isolated"], d["diagnosis"]
    assert ["input.left", "sensor.y"] in d["isolation"]["pairs"], d["isolation"]


@pytest.mark.slow
@pytest.mark.parametrize("spec", ["input.right=-1@30,period=4,duty=0.5",
                                  "sensor.y=1@30,until=45"])
def test_an_intermittent_or_transient_fault_is_one_diagnosis(spec):
    """The bursts and the end of a fault move the residuals the first finding already explains:
    one diagnosis, no later alarm."""
    d = _diagnose("serpentine", "none", (spec,), duration_s=60.0)
    f = parse_fault_spec(spec)
    assert [x["location"] for x in d["diagnosis"]] == [f.location], d["diagnosis"]
    assert d["isolation"]["later"] == []
