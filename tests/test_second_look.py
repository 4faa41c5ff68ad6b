"""Two isolation rules of the one machinery (analytic_model.evaluation._evaluate), each on the
held-out run that showed the need for it (the regression is the point: these runs are no
longer held out for these rules, docs/model.md says so).

- The second look in judged time: a position residual alarms first on a turning route while
  the velocity residuals are held in its window; the first look isolates nothing, the second
  counts the window in judged time and names the speed sensor
  (``fdir-held-out-faults``: ``sensor.u:gain=0.8`` on the spin route, which FDIR had held).
- The table without ``r_u``: an input fault that starts on a straight where the rover stops
  turning, every GENISA step from the alarm on with its yaw held by the turning resistance, so
  ``r_u`` says nothing of a side; read as the forward detector reads it, the side is named
  and sized from the sum (``turns-fresh-faults``: ``input.left=+1@40`` on the mixed route).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from mujoco_rover import output, runner, scenario
from mujoco_rover.faults import parse_fault_spec

ROUTES = Path(__file__).resolve().parents[1] / "benchmarks" / "specs" / "routes"


def _diagnose(route: str, seed: int, fault: str, duration_s: float) -> dict:
    s = scenario.load(ROUTES / f"{route}.toml").replace(
        duration_s=duration_s, noise="default", seed=seed, faults=(parse_fault_spec(fault),))
    return output.diagnose(runner.run(s))


@pytest.mark.slow
def test_speed_gain_on_a_turning_route_is_named_by_the_second_look():
    d = _diagnose("validation-spin-3301", 3311, "sensor.u:gain=0.8@15", 60.0)
    assert d["alarm"]["raised"] and d["alarm"]["first_s"] >= 15.0
    # the first alarm is a pose residual's (the velocity residuals held in the spins)
    fired = {n: r["fired_s"] for n, r in d["residuals"].items() if r["fired_s"] is not None}
    assert min(fired, key=fired.get) in ("r_y.x", "r_y.y", "r_y.psi"), fired
    # the speed residual joined only after the plain window (3 s) and its wait (1.5 s) had
    # passed: the first look could not have named it
    assert fired["r_y.u"] > d["alarm"]["first_s"] + 4.5
    (f,) = d["diagnosis"]
    assert f["location"] == "sensor.u"
    assert "r_y.u" in d["signature"]


@pytest.mark.slow
def test_input_fault_with_the_yaw_held_is_read_without_r_u():
    d = _diagnose("validation-mixed-3201", 3121, "input.left=1@40", 60.0)
    assert d["alarm"]["raised"] and d["alarm"]["first_s"] >= 40.0
    (f,) = d["diagnosis"]
    assert f["location"] == "input.left"
    # the signature was read without the input residuals (the forward rows)
    assert not any(n.startswith("r_u.") for n in d["signature"]), d["signature"]
    assert {"r_y.u", "r_y.r"} <= set(d["signature"])
    # issue 21's "correct": onset within 1 s, size within 20 % (the sum carries the side's fault)
    assert abs(f["onset_s"] - 40.0) <= 1.0
    assert abs(f["magnitude"] - 1.0) <= 0.2
