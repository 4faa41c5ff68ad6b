"""Issue 30, "It reads the future": every finding's ``decided_s`` is truthful.

The contract (``docs/detection.md``, "When a verdict is decided"): the onboard side's evaluation
of the log cut at a finding's ``decided_s`` gives the same finding (location, kind, onset,
size). The cut log is what the rover had at that tick: the measurements and commands up to it,
and the onboard FDI run again on them (:func:`analytic_model.batch.fdi_columns`), so the test
also holds the residual generation causal (no smoother, no whole-log statistic: the re-run
residuals equal the full run's up to the cut, GENISA's last step excepted, which has not been
taken yet at the cut).

One short run per fault kind and location group (onset 10 s, 32 s long: the warm-up, the
onset, and the 20 s the wheel encoders are read after it; ``default`` noise, whose kinds read
the channels' tick-to-tick noise too).
"""

from __future__ import annotations

import numpy as np
import pytest

from mujoco_rover import output, runner, scenario
from mujoco_rover.faults import parse_fault_spec

ONSET = 10
DURATION_S = 32.0
SPECS = (
    [f"input.left=-1@{ONSET}", f"input.right:gain=0.7@{ONSET}", f"input.left:stuck@{ONSET}"]
    + [f"sensor.{c}{k}@{ONSET}" for c, k in
       (("u", "=0.2"), ("u", ":gain=0.8"), ("u", ":stuck"), ("u", ":noise=0.1"),
        ("v", "=0.2"), ("v", ":stuck"),
        ("r", "=0.1"), ("r", ":gain=0.8"), ("r", ":stuck"), ("r", ":noise=0.1"),
        ("x", "=1"), ("x", ":gain=0.8"), ("x", ":stuck"),
        ("y", "=-1"), ("y", ":gain=0.8"), ("y", ":stuck"),
        ("psi", "=0.2"), ("psi", ":gain=0.8"), ("psi", ":stuck"), ("psi", ":noise=0.05"))]
    + [f"sensor.{c}:dropout@{ONSET}" for c in ("u", "v", "r", "x", "y", "psi")]
    + [f"motor.fl:open@{ONSET}", f"motor.rr:gain=0.5@{ONSET}", f"motor.fr:resistance=2@{ONSET}",
       f"wheel.rl:radius=0.9@{ONSET}"]
)


def _run(spec: str, noise: str = "default") -> runner.RunResult:
    s = scenario.bundled("paper-nominal").replace(
        duration_s=DURATION_S, noise=noise, seed=11, faults=(parse_fault_spec(spec),))
    return runner.run(s)


def cut(result: runner.RunResult, t_cut: float) -> runner.RunResult:
    """What the onboard side had at tick ``t_cut`` (:func:`mujoco_rover.output.cut_result`)."""
    return output.cut_result(result, t_cut)


def _same(a: dict, b: dict) -> bool:
    return all(a[k] == b[k] for k in ("location", "kind", "onset_s", "magnitude"))


def check_cut(result: runner.RunResult) -> dict:
    """The contract on one run; returns the full run's diagnosis."""
    d = output.diagnose(result)
    for f in d["diagnosis"]:
        assert f["decided_s"] is not None and f["decided_s"] >= f["detected_s"], f
        c = cut(result, f["decided_s"])
        # the residual generation is causal: the cut's residuals are the run's up to the cut
        n = len(c.t)
        for name in ("r_y.u", "r_y.r", "r_y.x", "r_y.psi"):
            np.testing.assert_array_equal(c.extra[name], result.extra[name][:n])
        for name in ("r_u.left", "r_u.right"):
            np.testing.assert_array_equal(c.extra[name][:-1], result.extra[name][:n - 1])
        dc = output.diagnose(c)
        assert dc["alarm"] == d["alarm"]
        assert any(_same(f, g) for g in dc["diagnosis"]), (f, dc["diagnosis"])
    if d["alarm"]["raised"] and not d["diagnosis"]:
        # "not isolated" is a verdict too: the same candidates at its decided_s
        dc = output.diagnose(cut(result, d["isolation"]["decided_s"]))
        assert dc["alarm"] == d["alarm"]
        assert not dc["diagnosis"] and dc["isolation"]["candidates"] == \
            d["isolation"]["candidates"], (d["isolation"], dc["isolation"], dc["diagnosis"])
    return d


@pytest.mark.parametrize("spec", SPECS)
def test_the_log_cut_at_decided_s_gives_the_same_finding(spec):
    d = check_cut(_run(spec))
    if spec.split(":")[-1].startswith("dropout"):
        # no silent failures: a finding of kind dropout, alarmed within 0.5 s (issue 30)
        loc = spec.split(":")[0]
        f = [x for x in d["diagnosis"] if x["kind"] == "dropout"]
        assert [x["location"] for x in f] == [loc], d["diagnosis"]
        assert d["alarm"]["raised"] and ONSET <= d["alarm"]["first_s"] <= ONSET + 0.5, d["alarm"]
        assert f[0]["onset_s"] == ONSET and f[0]["decided_s"] <= ONSET + 0.5, f


def test_cut_is_what_the_onboard_side_had():
    """The helper itself: a cut at the end of the run changes nothing, a cut earlier keeps
    the run's residuals up to it."""
    r = _run(f"sensor.u=0.2@{ONSET}", noise="none")
    c = cut(r, float(r.t[-1]))
    for name in ("r_y.u", "r_y.x", "r_u.left"):
        np.testing.assert_array_equal(c.extra[name], r.extra[name])
    assert output.diagnose(c)["diagnosis"] == output.diagnose(r)["diagnosis"]
