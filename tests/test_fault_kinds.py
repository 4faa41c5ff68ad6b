"""Issue 22's detector side: every fault kind at every location it applies to, on the serpentine
and the lawnmower, ideal sensors and ``default`` noise, diagnosed without a wrong location.

What each run must show (``_check``):

- no alarm before the onset;
- detected (an alarm), unless listed in :data:`KNOWN` as not detected;
- no wrong location: every finding is the injected location, or for a motor or wheel fault its
  side ``input.<side>`` with the injected location among the candidates (the issue's "otherwise
  the side with the wheels as candidates"); an alarm without a finding lists the injected
  location among the candidates;
- a kind other than ``"unknown"`` is the injected kind;
- at the injected location: the onset within 1 s (issue 21's "correct") where the fault's
  effect starts at it whatever the signal (``offset``, ``noise``, ``dropout``; a ``gain``
  ``g`` shows as ``(g - 1) x`` only once ``x`` is not 0, a ``stuck`` channel only as the signal
  leaves its held value, so their residual's change point dates that, not the onset), and the
  size within 20 % where it is defined (an ``offset``: the VALUE; ``noise``: the added standard
  deviation).

Where a case fails it is a strict expected failure in :data:`KNOWN` with the measured reason,
so the list cannot go stale. The table and the matcher are tested on synthetic observations
(fast); the runs are ``slow``: 208 runs of 60 s (about 1.6 s each alone).
"""

from __future__ import annotations

import pytest

from analytic_model import signatures, wheels
from mujoco_rover import output, runner, scenario
from mujoco_rover.faults import parse_fault_spec

ONSET = 30.0
DURATION_S = 60.0      # the onset, the 20 s encoder window after it, 10 s to spare
#: Onset tolerance, s: issue 21's "correct" (1 s; the trailing means spread a step over 1 s).
ONSET_TOL_S = 1.0
#: Size tolerance, relative: issue 21's "correct" (20 %).
SIZE_TOL = 0.2

SIDE = {"fl": "left", "rl": "left", "fr": "right", "rr": "right"}
#: The specs per location: every kind the location takes (mujoco_rover.faults.KINDS), at the
#: sizes of the issue's table (offsets at the design point of tests/test_fdi.py).
OFFSET = {"u": 0.2, "v": 0.2, "r": 0.1, "x": 1.0, "y": 1.0, "psi": 0.2}
NOISE = {"u": 0.1, "v": 0.1, "r": 0.1, "x": 0.1, "y": 0.1, "psi": 0.05}
SPECS: list[str] = (
    [f"input.{s}{k}@30" for s in ("left", "right") for k in ("=-1", ":gain=0.7", ":stuck")]
    + [f"sensor.{c}{k}@30" for c in OFFSET
       for k in (f"={OFFSET[c]:g}", ":gain=0.8", ":stuck", ":dropout", f":noise={NOISE[c]:g}")]
    + [f"motor.{w}{k}@30" for w in ("fl", "fr", "rl", "rr")
       for k in (":open", ":gain=0.5", ":resistance=2")]
    + [f"wheel.{w}:radius=0.9@30" for w in ("fl", "fr", "rl", "rr")]
)
PATTERNS = {"serpentine": "paper-nominal", "lawnmower": "lawnmower-nominal"}
COMBOS = [(p, n) for p in PATTERNS for n in ("none", "default")]

_ALL = tuple(COMBOS)
_ZERO_MEAN = ("zero-mean: the smoothed residuals' means stay 0, so no residual fires (the "
              "per-tick noise rule reads a kind only after an alarm); measured not detected")
#: Cases that fail a check today, each measured: spec -> (the combos, the reason).
_KNOWN: dict[str, tuple[tuple[tuple[str, str], ...], str]] = {
    "sensor.v:gain=0.8@30": (_ALL, "the sway is near 0, so (g - 1) v is too: no residual "
                                   "fires; measured not detected"),
    "sensor.v:noise=0.1@30": (_ALL, _ZERO_MEAN),
    "sensor.x:noise=0.1@30": (_ALL, _ZERO_MEAN),
    "sensor.y:noise=0.1@30": (_ALL, _ZERO_MEAN),
    "sensor.u:noise=0.1@30": ((("serpentine", "default"), ("lawnmower", "default")),
                              _ZERO_MEAN + " (on the lawnmower since r_y.u is held in its "
                              "sharp turns, issue 33: a lost detection)"),
    "sensor.psi:noise=0.05@30": ((("serpentine", "default"), ("lawnmower", "default")),
                                 _ZERO_MEAN + " on the serpentine; on the lawnmower r_y.psi "
                                 "fires at 53.3 s on a turn, under the noise ratio (0.05 rad "
                                 "on the preset's heading noise): sensor.psi, onset 23 s late"),
    "sensor.v:stuck@30": ((("serpentine", "default"), ("lawnmower", "none"),
                           ("lawnmower", "default")),
                          "the sway stuck near its true value (near 0): measured not detected "
                          "(on the lawnmower since the thresholds' confidence bound)"),
}
#: (pattern, noise, spec) -> the measured reason (a strict xfail).
KNOWN: dict[tuple[str, str, str], str] = {(p, n, spec): why for spec, (combos, why) in
                                          _KNOWN.items() for p, n in combos}


def _diagnose(pattern: str, noise: str, spec: str) -> dict:
    s = scenario.bundled(PATTERNS[pattern]).replace(
        duration_s=DURATION_S, noise=noise, seed=11 if noise != "none" else 0,
        faults=(parse_fault_spec(spec),))
    return output.diagnose(runner.run(s))


def _check(d: dict, spec: str) -> None:
    f = parse_fault_spec(spec)
    truth, kind = f.location, f.kind or "offset"
    alarm = d["alarm"]
    assert not alarm["raised"] or alarm["first_s"] >= ONSET, alarm
    assert alarm["raised"], "not detected"
    cand = d["isolation"]["candidates"]
    side = f"input.{SIDE[truth[-2:]]}" if truth.split(".")[0] in ("motor", "wheel") else None
    for x in d["diagnosis"]:
        assert x["location"] == truth or (x["location"] == side and truth in cand), (x, cand)
        assert x["kind"] in ("unknown", kind), x
        if x["location"] != truth or kind not in ("offset", "noise", "dropout"):
            continue
        assert abs(x["onset_s"] - ONSET) <= ONSET_TOL_S, x
        if kind in ("offset", "noise"):
            assert abs(x["magnitude"] - f.magnitude) <= SIZE_TOL * abs(f.magnitude), x
    if not d["diagnosis"]:
        assert truth in cand, (d["signature"], cand)


@pytest.mark.slow
@pytest.mark.parametrize("spec", SPECS)
@pytest.mark.parametrize("pattern, noise", COMBOS)
def test_every_kind_diagnosed_without_a_wrong_location(request, pattern, noise, spec):
    reason = KNOWN.get((pattern, noise, spec))
    if reason:
        request.applymarker(pytest.mark.xfail(strict=True, reason=reason))
    _check(_diagnose(pattern, noise, spec), spec)


# --- the table and the matcher on synthetic observations (fast) ------------------------------

def _obs(fired, shape=None, sign=None, rel=None, joined=None, value=None):
    fired = tuple(fired)
    return signatures.Observation(fired, {n: (shape or {}).get(n, "step") for n in fired},
                                  {n: (sign or {}).get(n, 1) for n in fired},
                                  {n: (rel or {}).get(n, 1.0) for n in fired}, joined or {},
                                  value or {})


def test_one_consistent_location_is_isolated():
    m = signatures.match(signatures.COMBINED, _obs(["r_u.left"]))
    assert (m.location, m.rule) == ("input.left", "consistent")
    m = signatures.match(signatures.COMBINED, _obs(["r_y.x"]))
    assert m.location == "sensor.x"


def test_specificity_prefers_the_row_that_predicts_what_fired():
    """Both input residuals and r_y.u: sensor.u predicts all three, an input one."""
    m = signatures.match(signatures.COMBINED, _obs(["r_u.left", "r_u.right", "r_y.u"]))
    assert (m.location, m.rule) == ("sensor.u", "specificity")


def test_largest_relative_breaks_a_tie_between_two_inputs():
    m = signatures.match(signatures.COMBINED, _obs(["r_u.left", "r_u.right"],
                                                rel={"r_u.left": 1.2, "r_u.right": 3.0}))
    assert (m.location, m.rule) == ("input.right", "largest")


def test_a_lone_pose_ramp_is_not_isolated():
    """A growing position residual alone: a small velocity bias or a drifting (stuck) position
    sensor; not isolated, both among the candidates, no input."""
    m = signatures.match(signatures.COMBINED, _obs(["r_y.x"], shape={"r_y.x": "ramp"}))
    assert m.location is None
    assert {"sensor.x", "sensor.u", "sensor.v", "sensor.r"} <= set(m.candidates)
    assert not any(c.startswith("input.") for c in m.candidates)


def test_an_input_residual_after_a_pose_step_is_the_guidance_reacting():
    """A position offset makes the guidance steer: r_u may fire seconds after the pose residual
    (measured: sensor.y=-1@40 on random-101, r_u.left 2.6 s after r_y.y). An input fault leaves
    the pose residuals quiet, so a pose step is never an input; an input residual that fired
    before the pose one is not the guidance's reaction: not isolated."""
    after = _obs(["r_u.left", "r_y.y"], joined={"r_y.y": 4009, "r_u.left": 4266})
    assert signatures.match(signatures.COMBINED, after).location == "sensor.y"
    before = _obs(["r_u.left", "r_y.y"], joined={"r_y.y": 4266, "r_u.left": 4009})
    m = signatures.match(signatures.COMBINED, before)
    assert m.location is None
    assert signatures.match(signatures.COMBINED, _obs(["r_u.left", "r_y.x"],
                                                       joined={"r_y.x": 10, "r_u.left": 10})
                            ).location == "sensor.x"


def test_a_heading_ramp_with_a_position_signal_is_a_gyro_bias():
    """A gyro bias too small for r_y.r ramps the dead-reckoned heading, and the position signals
    follow; a heading ramp alone may be the heading sensor drifting: not isolated."""
    m = signatures.match(signatures.COMBINED, _obs(["r_y.x", "r_y.psi"],
                                                   shape={"r_y.psi": "ramp"}))
    assert m.location == "sensor.r"
    m = signatures.match(signatures.COMBINED, _obs(["r_y.psi"], shape={"r_y.psi": "ramp"}))
    assert m.location is None and set(m.candidates) == {"sensor.r", "sensor.psi"}
    # a heading step with a position signal is not a gyro bias
    m = signatures.match(signatures.COMBINED, _obs(["r_y.x", "r_y.psi"]))
    assert "sensor.r" not in {r.location for r in m.rows}


def test_an_input_fault_leaves_the_other_side_small():
    """One input residual with r_y.u is an input fault only while the other side's input
    residual, read in its sign, stays under half of it; as large and of the same sign it is a
    speed-sensor bias on its way (measured: sensor.u=-0.05@40 on the serpentine, r_u.left at
    0.72 of r_u.right when r_u.right fired): not isolated, both among the candidates."""
    one = _obs(["r_u.right", "r_y.u"], value={"r_u.left": 0.8, "r_u.right": 7.0})
    assert signatures.match(signatures.COMBINED, one).location == "input.right"
    # opposite sign and as large: not a common cause
    opp = _obs(["r_u.right", "r_y.u"], value={"r_u.left": -5.0, "r_u.right": 7.0})
    assert signatures.match(signatures.COMBINED, opp).location == "input.right"
    common = _obs(["r_u.right", "r_y.u"], value={"r_u.left": -3.5, "r_u.right": -4.9})
    m = signatures.match(signatures.COMBINED, common)
    assert m.location is None and {"input.right", "sensor.u"} <= set(m.candidates)


def test_forward_and_inverse_are_the_table_restricted():
    fwd = signatures.TABLE.restrict(("r_y.u", "r_y.v", "r_y.r", "r_y.x", "r_y.y", "r_y.psi"))
    m = signatures.match(fwd, _obs(["r_y.u", "r_y.r"], sign={"r_y.u": 1, "r_y.r": -1}))
    assert m.location == "input.left"
    m = signatures.match(fwd, _obs(["r_y.u", "r_y.r"], sign={"r_y.u": -1, "r_y.r": -1}))
    assert m.location == "input.right"
    inv = signatures.TABLE.restrict(("r_u.left", "r_u.right"))
    assert signatures.match(inv, _obs(["r_u.left", "r_u.right"])).location == "sensor.u"
    m = signatures.match(inv, _obs(["r_u.left", "r_u.right"], sign={"r_u.right": -1}))
    assert m.location == "sensor.r"
    assert set(inv.locations()) == {"input.left", "input.right", "sensor.u", "sensor.r"}


def test_the_table_never_claims_a_kind_it_shares():
    """offset, gain and stuck share a signature: the matcher says "unknown"."""
    assert signatures.match(signatures.COMBINED, _obs(["r_u.left"])).kind == "unknown"


def test_drivetrain_evidence_never_names_one_motor_or_wheel():
    one = wheels.WheelEvidence({"left": 0.08, "right": 0.002}, {"left": 1e-3, "right": 1e-3},
                               {w: 0.0 for w in wheels.WHEELS}, ("left",))
    assert wheels.drivetrain(one) == (None, ["motor.fl", "motor.rl"], "unknown")
    both = wheels.WheelEvidence({"left": -0.1, "right": -0.11}, {"left": 1e-3, "right": 1e-3},
                                {"fl": -0.1, "fr": 0.0, "rl": 0.0, "rr": 0.11},
                                ("left", "right"))
    assert wheels.drivetrain(both) == (None, ["wheel.fl", "wheel.rr"], "radius")


def test_docs_hold_the_table_as_rendered():
    """docs/detection.md shows the signature table the detectors use, not a stale copy."""
    from pathlib import Path
    doc = (Path(__file__).resolve().parents[1] / "docs" / "detection.md").read_text("utf-8")
    assert signatures.render_markdown() in doc
