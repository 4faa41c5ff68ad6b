"""The onboard alarm advanced frame by frame (:mod:`analytic_model.onboard.frames`,
:meth:`analytic_model.onboard.OnboardDiagnosis._advance`): the one-pass form's floats, bit for
bit, whatever the frames; an alarm emitted at the end of the frame it fell in.

The recursions carry their state across frames, so cutting a log into frames anywhere must give
the one-pass arrays exactly (random cuts below); and the object's normalised signals, drifts and
first firings are the one-pass form's (:func:`analytic_model.evaluation.normalised_signals`,
:func:`analytic_model.evaluation.cusum`) on the log it holds.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from analytic_model import evaluation
from analytic_model.onboard import CADENCE_S
from analytic_model.onboard.frames import Page, Sums
from analytic_model.signals import trailing_mean
import mujoco_rover
from mujoco_rover import output, runner, scenario
from mujoco_rover.faults import parse_fault_spec


def _cuts(rng, n):
    """Random frame lengths (1 to 60 samples) covering ``n`` samples."""
    cuts, k = [0], 0
    while k < n:
        k = min(n, k + int(rng.integers(1, 61)))
        cuts.append(k)
    return cuts


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_recursions_over_frames_are_the_one_pass_arrays(seed):
    rng = np.random.default_rng(seed)
    n = 2000
    x = np.cumsum(rng.normal(size=n)) * 1e-3 + rng.normal(size=n)   # a drift and noise
    cuts = _cuts(rng, n)
    for w in (1, 7, 100, 2500):
        s = Sums(w)
        got = np.concatenate([s.means(x[a:b]) for a, b in zip(cuts, cuts[1:])])
        assert np.array_equal(got, trailing_mean(x, w)), w
    two = np.column_stack((x, x[::-1]))        # side by side, each with its own window
    s2 = Sums((3, 250), width=2)
    got = np.concatenate([s2.means(two[a:b]) for a, b in zip(cuts, cuts[1:])])
    assert np.array_equal(got[:, 0], trailing_mean(two[:, 0], 3))
    assert np.array_equal(got[:, 1], trailing_mean(two[:, 1], 250))
    k0 = 137
    drift = np.abs(rng.normal(size=n)) * 0.3
    gp, gm = evaluation.cusum(x, k0, drift)
    pg = Page()
    got = np.concatenate([pg.extend(x[max(a, k0):b], drift[max(a, k0):b])
                          for a, b in zip(cuts, cuts[1:]) if b > k0])
    assert np.array_equal(got, np.maximum(gp, gm)[k0:])
    gp2, gm2 = evaluation.cusum(x[::-1], k0, drift)
    pg2 = Page(width=2)
    d2 = np.column_stack((drift, drift))
    got = np.concatenate([pg2.extend(two[max(a, k0):b], d2[max(a, k0):b])
                          for a, b in zip(cuts, cuts[1:]) if b > k0])
    assert np.array_equal(got[:, 0], np.maximum(gp, gm)[k0:])
    assert np.array_equal(got[:, 1], np.maximum(gp2, gm2)[k0:])


CASES = [("none", "input.left=-1@6"), ("default", "sensor.psi:dropout@6"),
         ("field", "sensor.x=1@6"), ("default", "sensor.r:dropout@6")]


@pytest.mark.parametrize("noise,spec", CASES)
def test_the_object_tests_the_one_pass_statistic(noise, spec):
    s = scenario.bundled("paper-nominal").replace(duration_s=10.0, noise=noise, seed=5,
                                                  faults=(parse_fault_spec(spec),))
    r = runner.run(s)
    od = output.replay_onboard(r, close=False)
    cols, t, extra = od.log()
    z, d = evaluation.normalised_signals(cols, t, od.settings.normalisation(), extra,
                                         od.monitored, with_drift=True)
    k0 = od.k0
    last = od._next - 1            # the last tick the alarm was advanced over (a frame end)
    assert od.is_frame_end(last) and len(t) - 1 - last < round(CADENCE_S / od.dt)
    for n, ch in od._chan.items():
        zz, dd = ch.rows()
        # output residuals' rows up to the last frame end, GENISA's one row less
        assert len(zz) == last - k0 + (0 if n.startswith("r_y.") else -1) + 1, n
        assert np.array_equal(zz, z[n][k0:k0 + len(zz)]), n
        assert np.array_equal(dd, d[n][k0:k0 + len(dd)]), n
        gp, gm = evaluation.cusum(z[n][:k0 + len(zz)], k0, d[n][:k0 + len(zz)])
        over = np.flatnonzero(np.maximum(gp, gm)[k0:] > ch.threshold)
        assert ch.fired_k == (k0 + int(over[0]) if over.size else None), n
    alarms = [e for e in od.events if e["event"] == "alarm" and e["source"] == "residuals"]
    assert len(alarms) == 1, od.events
    # emitted at the end of its frame: at most one frame after the tick it fired at
    e = alarms[0]
    assert e["first_s"] <= e["t_s"] <= e["first_s"] + CADENCE_S + 1e-9, e
    if "dropout" in spec:      # no silent failures: the dropout's alarm within 0.5 s, emitted too
        assert e["stopped"] and 6.0 <= e["first_s"] and e["t_s"] <= 6.5, e


@pytest.mark.parametrize("noise,spec", [("default", None), ("field", "input.right=1@12")])
def test_the_held_turns_carried_across_frames(noise, spec):
    # A spin route holds the detection in its sharp turns (analytic_model.evaluation.held_ticks):
    # the frames carry the hold's running maxima, so the object's held rows are the one-pass
    # form's, bit for bit, on routes where stretches of held ticks cross frame ends.
    route = scenario.load(Path(mujoco_rover.__file__).parent / "campaigns" / "routes"
                          / "design-spin-2001.toml")
    s = route.replace(duration_s=30.0, noise=noise, seed=7,
                      faults=() if spec is None else (parse_fault_spec(spec),))
    r = runner.run(s)
    od = output.replay_onboard(r, close=False)
    cols, t, extra = od.log()
    held = evaluation.held_ticks(evaluation.context_index(extra, len(t), od.dt), od.dt)
    k0, last = od.k0, od._next - 1
    # held stretches that a frame end cuts: the case the carried state is for
    cut = [k for k in range(k0, last) if od.is_frame_end(k) and held[k] and held[k + 1]]
    assert cut, "the route holds no stretch across a frame end"
    z, d = evaluation.normalised_signals(cols, t, od.settings.normalisation(), extra,
                                         od.monitored, with_drift=True)
    for n, ch in od._chan.items():
        zz, dd = ch.rows()
        assert np.array_equal(zz, z[n][k0:k0 + len(zz)]), n
        assert np.array_equal(dd, d[n][k0:k0 + len(dd)]), n
    # (The verdicts are not compared here: on this route GENISA's steps that do not converge
    # differ between the tick form and the one-pass batch by up to volts, docs/detection.md
    # "The onboard object, tick by tick"; tests/test_onboard_stream.py holds the verdicts.)
