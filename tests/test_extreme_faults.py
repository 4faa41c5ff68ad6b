"""Issue 30, "No silent failures": extreme faults are never named to a wrong location.

A gain of 1e6 or an offset ten times the design size (``tests/test_fault_kinds.py``'s sizes)
drives the rover outside what the model explains: the verdict is then the injected location,
or "not isolated" with it among the candidates (:func:`analytic_model.evaluation._unexplained`:
a measurement beyond the rover's envelope, a mean of the input residuals that points at another
location's model direction). Short runs (onset 10 s, 25 s); each combination of route and noise
where the unguarded detector named a wrong location (measured before the guard: sensor.u for
``input.left:gain=1e6``, sensor.r for ``sensor.x=10`` and ``sensor.psi=2``, sensor.u for
``sensor.r:gain=1e6``, sensor.y for ``sensor.r=-1``, a later input.left after ``sensor.x:gain=1e6``).
"""

from __future__ import annotations

import pytest

from mujoco_rover import output, runner, scenario
from mujoco_rover.faults import parse_fault_spec

ONSET = 10
SPECS = ["input.left:gain=1e6", "input.right:gain=-1e6", "input.right=10", "sensor.u=2",
         "sensor.r=-1", "sensor.x=10", "sensor.y=-10", "sensor.psi=2", "sensor.u:gain=1e6",
         "sensor.r:gain=1e6", "sensor.x:gain=1e6"]
COMBOS = [("paper-nominal", "none"), ("lawnmower-nominal", "default")]


#: Known failures, kept visible (lost detections, issue 33): a fault that keeps the rover
#: turning sharply while its commands turn it sharply too (the guidance fighting a side pinned at
#: its limit) is held as sharp turns, and each break of a tick restarts the 7.9 s cap
#: (evaluation.held_ticks), so in 15 s after the onset nothing fires. Counting the cap over the
#: breaks raised false alarms on the spin family's turns in a row; the hold must end where the
#: rover leaves the envelope (a yaw rate past its bound) instead.
KNOWN = {("input.right:gain=-1e6", "paper-nominal", "none")}


@pytest.mark.parametrize("base, noise", COMBOS)
@pytest.mark.parametrize("spec", SPECS)
def test_extreme_fault_never_wrongly_located(spec, base, noise, request):
    if (spec, base, noise) in KNOWN:
        request.applymarker(pytest.mark.xfail(strict=True, reason="held as sharp turns, "
                                              "no alarm (KNOWN)"))
    f = parse_fault_spec(f"{spec}@{ONSET}")
    s = scenario.bundled(base).replace(duration_s=25.0, noise=noise,
                                       seed=0 if noise == "none" else 11, faults=(f,))
    d = output.diagnose(runner.run(s))
    assert d["alarm"]["raised"] and d["alarm"]["first_s"] >= ONSET, d["alarm"]
    assert all(x["location"] == f.location for x in d["diagnosis"]), d["diagnosis"]
    if not d["diagnosis"]:
        assert f.location in d["isolation"]["candidates"], d["isolation"]
