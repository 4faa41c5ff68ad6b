"""The input residuals' direction test (:func:`analytic_model.evaluation._unexplained`) reads
only the steps whose ``r_u`` is the model's inverse: GENISA converged and the yaw channel was
observable.

A speed-sensor bias moves both input residuals alike in the model (below the traction limit the
yaw row of :func:`analytic_model.dynamics.body_acceleration` does not read the surge speed
without the turn term, which the 4WD3 does not carry), an input fault its own side only. On a
step GENISA did not converge on, the stiction projection (:mod:`analytic_model.stiction`) is
not applied, and a rover held straight by its turning resistance reads its whole commanded
difference as a one-sided residual: on the 4WD3 that withdrew design-size ``sensor.u`` offsets
("not isolated", ``benchmarks/specs/4wd3-held-out-faults-default-design.toml``). A stuck step
shows the sum of the two residuals only, and the input sides the motor currents cleared before
the verdict are not weighed (docs/detection.md, "No silent failures").
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from analytic_model import evaluation
from analytic_model.evaluation import Evaluation, Finding
from mujoco_rover.rovers import calibration_context

DT = 0.01
N = 4000                     # 40 s
ONSET_K = 2000               # 20 s
K_DEC = 2800                 # the verdict reads up to 28 s
ENVELOPE = {"u_max": 1.3, "r_max": 4.0}


def _case(converged_sides: tuple[float, float], seed: int = 3):
    """Input residuals after an onset at 20 s: on the steps GENISA converged on and the yaw was
    observable (every tenth), ``converged_sides`` V plus noise; on the steps it did not
    converge on (every seventh), the commanded difference of a rover held straight, one-sided
    (+2 V left, -1 V right); on the stuck steps, half their sum on each side."""
    rng = np.random.default_rng(seed)
    t = np.arange(N) * DT
    k = np.arange(N)
    stuck = np.ones(N)
    conv = np.ones(N)
    free = (k % 10 == 0)
    bad = (k % 7 == 0) & ~free
    stuck[free | bad] = 0.0
    conv[bad] = 0.0
    left = 0.05 * rng.standard_normal(N)
    right = 0.05 * rng.standard_normal(N)
    after = k >= ONSET_K
    left[after & free] += converged_sides[0]
    right[after & free] += converged_sides[1]
    left[after & bad] += 2.0
    right[after & bad] -= 1.0
    # a stuck step shows the sum only, half on each side (its difference is the held one)
    left[after & (stuck > 0.5)] += 0.5 * sum(converged_sides)
    right[after & (stuck > 0.5)] += 0.5 * sum(converged_sides)
    cols = {"r_u.left": left, "r_u.right": right}
    extra = {"genisa.yaw_stuck": stuck, "genisa.converged": conv}
    return t, cols, extra


def _speed_finding(t) -> Evaluation:
    f = Finding("sensor.u", float(t[ONSET_K]), 0.2, float(t[ONSET_K + 25]), "r_y.u",
                decided_s=float(t[K_DEC]))
    return Evaluation(fired_s={}, thresholds={}, first_alarm_s=float(t[ONSET_K + 25]),
                      signature=["r_u.left", "r_u.right", "r_y.u"], findings=[f],
                      isolated_s=float(t[ONSET_K + 325]), decided_s=float(t[K_DEC]))


def _judge(converged_sides, *, observable: bool = True, cleared_s: float | None = None):
    t, cols, extra = _case(converged_sides)
    if not observable:      # the yaw held on every converged step after the onset
        extra["genisa.yaw_stuck"][ONSET_K:][extra["genisa.converged"][ONSET_K:] > 0.5] = 1.0
    ev = _speed_finding(t)
    evaluation._unexplained(ev, cols, t, extra, extra["genisa.yaw_stuck"], ENVELOPE, K_DEC,
                            cleared_s)
    return ev


def test_a_speed_bias_is_not_withdrawn_by_the_steps_genisa_did_not_converge_on():
    """Both sides alike on the converged, observable steps: the sensor.u finding stands,
    whatever the non-converged steps read (the test as it was, over every step not flagged
    stuck, withdrew it: their one-sided difference won)."""
    ev = _judge((1.0, 1.2))
    assert [f.location for f in ev.findings] == ["sensor.u"], (ev.findings, ev.candidates)


@pytest.mark.parametrize("sides, other", [((1.5, 0.1), "input.left"), ((-0.1, -1.5), "input.right"),
                                          ((1.2, -1.1), "sensor.r")])
def test_an_input_fault_is_not_turned_into_a_speed_bias(sides, other):
    """One side (or opposite sides) on the converged, observable steps: the sensor.u finding is
    withdrawn, "not isolated" with both, whatever the stuck steps' common mode said."""
    ev = _judge(sides)
    assert ev.findings == [] and ev.candidates == ["sensor.u", other], (ev.findings,
                                                                       ev.candidates)


def test_the_currents_clear_the_input_sides_until_their_alarm():
    """A one-sided mean on the observable steps points at an input side; where the motor
    currents have tested both sides up to the verdict without an alarm, they are not weighed,
    and the speed bias stands against the yaw-rate bias (a common-mode mean). An alarm of the
    currents at or before the verdict's last tick clears nothing."""
    t = np.arange(N) * DT
    ev = _judge((1.5, 0.4), cleared_s=math.inf)
    assert [f.location for f in ev.findings] == ["sensor.u"], (ev.findings, ev.candidates)
    ev = _judge((1.5, 0.4), cleared_s=float(t[K_DEC + 1]))
    assert [f.location for f in ev.findings] == ["sensor.u"]
    for alarm in (float(t[K_DEC]), float(t[ONSET_K + 10])):
        ev = _judge((1.5, 0.4), cleared_s=alarm)
        assert ev.findings == [] and ev.candidates == ["sensor.u", "input.left"], alarm
    # cleared inputs leave the yaw-rate bias: opposite sides still withdraw the finding
    ev = _judge((1.2, -1.1), cleared_s=math.inf)
    assert ev.findings == [] and ev.candidates == ["sensor.u", "sensor.r"]


def test_with_the_yaw_held_throughout_only_the_currents_tell_a_speed_bias_from_an_input():
    """No observable converged step after the onset: r_u shows its sum only, which an input
    side and a speed bias move alike. The speed bias stands where the currents cleared both
    sides; without them it is "not isolated" with both sides (never the input's finding
    turned into sensor.u)."""
    ev = _judge((1.0, 1.0), observable=False, cleared_s=math.inf)
    assert [f.location for f in ev.findings] == ["sensor.u"], (ev.findings, ev.candidates)
    ev = _judge((1.0, 1.0), observable=False)
    assert ev.findings == [] and ev.candidates == ["sensor.u", "input.left", "input.right"]
    t, cols, extra = _case((1.0, 1.0))
    extra["genisa.yaw_stuck"][ONSET_K:][extra["genisa.converged"][ONSET_K:] > 0.5] = 1.0
    ev = _speed_finding(t)
    ev.findings = [dataclasses.replace(ev.findings[0], location="sensor.r")]
    evaluation._unexplained(ev, cols, t, extra, extra["genisa.yaw_stuck"], ENVELOPE, K_DEC,
                            math.inf)
    assert ev.findings == [] and ev.candidates == ["sensor.r", "sensor.u"]


@pytest.mark.parametrize("rover, rates", [("jackal", (0.0,)), ("4wd3", (0.0, 0.5, -1.5))])
def test_the_speed_direction_is_the_models(rover, rates):
    """sensor.u's direction (sqrt(.5), sqrt(.5)) is what the model predicts: a surge-speed bias
    in GENISA's start state changes the unlimited inverse's two voltages alike, since only the
    surge row of the model reads u, on a straight for both rovers and in turns too for the
    4WD3 (no turn term; the Jackal's reads u through the turn radius). Central differences of
    :func:`analytic_model.dynamics.unlimited_inverse` with a 1e-6 m/s step: their rounding is
    about 1e-16 x 10 V / 1e-6 = 1e-9 V per m/s, so the sides must agree to 1e-6 of their size."""
    from analytic_model.calibration import default_params
    from analytic_model.dynamics import unlimited_inverse
    with calibration_context(rover):
        k = default_params().coefficients
    h = 1e-6
    for su in (0.3, 0.8, -0.5):
        for sr in rates:
            a = unlimited_inverse(su - h, 0.0, sr, 0.1, 0.2, DT, k)
            b = unlimited_inverse(su + h, 0.0, sr, 0.1, 0.2, DT, k)
            d = np.subtract(b, a) / (2 * h)
            assert abs(d[0]) > 0.1, d           # the bias moves the inverse at all
            assert abs(d[0] - d[1]) <= 1e-6 * abs(d[0]), (su, sr, d)
            assert math.isclose(float(np.dot(d, evaluation.INPUT_DIRECTIONS["sensor.u"]))
                                / float(np.linalg.norm(d)), 1.0, abs_tol=1e-9)


def _run_4wd3(spec: str):
    """random-34 (a route of the calibration campaigns, which the 4WD3's design drove too), the
    4WD3 with ``default`` sensors, seed 501, 55 s."""
    from mujoco_rover import runner, scenario
    from mujoco_rover.faults import parse_fault_spec
    from mujoco_rover.rovers import calibration_context
    s = scenario.load(ROUTE).with_rover("4wd3").replace(
        duration_s=55.0, noise="default", seed=501, faults=(parse_fault_spec(spec),))
    with calibration_context("4wd3"):
        return runner.run(s)


ROUTE = __import__("pathlib").Path(__file__).resolve().parents[1] / \
    "mujoco_rover/campaigns/routes/random-34.toml"


@pytest.mark.parametrize("spec, size", [("sensor.u=0.2@33", 0.2), ("sensor.u=-0.2@33", -0.2),
                                        ("input.left=1@33", 1.0)])
def test_the_4wd3s_design_size_faults_are_isolated(spec, size):
    """The 4WD3 holds its yaw on most straight steps; a design-size speed bias was "not
    isolated" there (its non-converged steps read one-sided), and an input fault stays an
    input fault. The cut at the finding's decided_s gives it too (tests/test_causality.py).
    "Correct" as the campaigns score it (benchmarks/tools/detector_campaigns.py, issue 21's
    tolerances): onset within 1 s, size within 20 %; no alarm before the onset."""
    from test_causality import check_cut
    from mujoco_rover.rovers import calibration_context
    result = _run_4wd3(spec)
    with calibration_context("4wd3"):
        d = check_cut(result)
    loc = spec.split("=")[0]
    assert [f["location"] for f in d["diagnosis"]] == [loc], (d["diagnosis"], d["isolation"])
    f = d["diagnosis"][0]
    assert abs(f["onset_s"] - 33.0) <= 1.0 and d["alarm"]["first_s"] >= 33.0, (f, d["alarm"])
    assert abs(f["magnitude"] - size) <= 0.2 * abs(size), f
