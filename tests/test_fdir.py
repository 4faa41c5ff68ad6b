"""Closed-loop FDIR (analytic_model/fdir.py, docs/fdir.md): the response table, each response
on a scenario built for it, the default hold, the revert, determinism, bad [fdir] input."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from analytic_model import evaluation, fdir, sensing
from analytic_model.detect import motors
from mujoco_rover.faults import parse_fault_spec
from mujoco_rover.scenario import Scenario, ScenarioError, from_toml_text

#: A short route (30 m, three legs, two 90 degree turns) the response design never used:
#: fault-free with `default` sensors it ends at 32.5 s (seed 3), inside the 40 s runs.
ROUTE = ((10.0, 0.0), (10.0, 10.0), (0.0, 10.0))


def _run(fault, on, seed=3, duration=40.0):
    from mujoco_rover.pipeline import run_scenario
    s = Scenario(name="fdir-test", duration_s=duration, seed=seed, noise="default",
                 waypoints=ROUTE, fdir=on, faults=() if fault is None else (parse_fault_spec(fault),))
    return run_scenario(s)[0]


class _Injected:
    """The onboard diagnosis with one wrong finding added at ``event["t_s"]``: a scenario built
    for a revert (the detector itself names these faults right on the test routes)."""

    def __init__(self, obj, event, alone=False):
        self._obj, self._event, self._alone = obj, event, alone

    def __getattr__(self, name):
        return getattr(self._obj, name)

    def step(self, y, u, t, **kw):
        events = self._obj.step(y, u, t, **kw)
        if self._alone:                  # the verdict, once: none of the diagnosis's own
            events = [e for e in events if e["event"] not in ("finding", "not_isolated")]
        if abs(t - self._event["t_s"]) < 1e-6:
            events = events + [dict(self._event)]
        return events


def _run_injected(monkeypatch, fault, location, kind, t_s, magnitude=None, seed=3,
                  alone=False, duration=40.0):
    """``_run(fault, True)`` with the finding ``location kind`` decided at ``t_s`` (onset 1 s
    before); ``alone``: it is the diagnosis's only verdict, none of its own is passed on."""
    import mujoco_rover.onboard_inputs as oi
    monkeypatch.undo()                   # a second injection in one test wraps the real one
    real = oi.onboard_diagnosis_for
    event = {"event": "finding", "t_s": t_s, "location": location, "kind": kind,
             "onset_s": t_s - 1.0, "magnitude": magnitude, "decided_s": t_s}
    monkeypatch.setattr(oi, "onboard_diagnosis_for",
                        lambda *a, **k: _Injected(real(*a, **k), event, alone))
    return _run(fault, True, seed=seed, duration=duration)


def _assert_reverted_and_stopped(on, name, t_find, residual):
    names = [r["response"] for r in on.fdir.responses]
    assert names[:2] == [name, "hold"], on.fdir.responses
    rev = on.fdir.responses[1]
    assert rev["reverted"]["response"] == name and residual in rev["why"]
    # judged CHECK_S after the response; a residual the detector holds in sharp turns is
    # read on its judged clock, whose flags are known at the end of the frame holding the
    # window's last tick: at most one frame (motors.BLOCK_S) later where no tick was held
    late = motors.BLOCK_S if residual in evaluation.HELD_RESIDUALS else 0.0
    assert t_find + fdir.CHECK_S - 0.011 <= rev["t_s"] <= t_find + fdir.CHECK_S + late + 0.011
    assert on.fdir.safe_stop_s - t_find <= 5.0
    k = int(np.searchsorted(on.t, on.fdir.safe_stop_s))
    assert (on.u[k:] == 0.0).all()
    assert (on.extra["fdir.mode"][k:] == fdir.MODE_CODES["hold"]).all()


def _cross_track(result) -> np.ndarray:
    from mujoco_rover.mission import nearest_leg_distance
    return nearest_leg_distance(result.x[:, 3:5], result.waypoints, result.scenario.start)


def _rms_after(result, t0):
    c = _cross_track(result)[result.t >= t0]
    return math.sqrt(float(np.mean(c ** 2)))


def _completed(result) -> bool:
    return bool(np.isfinite(result.reached_s).all())


# ------------------------------------------------------------------ the table and the objects
def test_table_is_data_with_hold_default():
    assert set(fdir.RESPONSE_TABLE.values()) <= set(fdir.RESPONSES)
    assert fdir.response_for({"location": "input.left", "kind": "offset", "magnitude": -1.0}) \
        == "compensate"
    assert fdir.response_for({"location": "sensor.psi", "kind": "dropout",
                              "magnitude": None}) == "exclude"
    assert fdir.response_for({"location": "motor.fr", "kind": "open"}) == "reallocate"
    # anything the table does not know, or no usable estimate: hold
    for f in (None, {}, {"location": "wheel.fl", "kind": "radius", "magnitude": 0.9},
              {"location": "input.left", "kind": "stuck", "magnitude": None},
              {"location": "input.left", "kind": "offset", "magnitude": None},
              {"location": "sensor.q", "kind": "offset", "magnitude": 1.0}):
        assert fdir.response_for(f) == "hold"


def test_compensation_bounded_by_estimate_and_limits():
    f = fdir.FDIR(0.01, (-12.0, 12.0))
    f.observe([{"event": "finding", "t_s": 10.0, "location": "input.left", "kind": "offset",
                "onset_s": 8.0, "magnitude": -1.5, "decided_s": 10.0}], 10.0)
    assert f.mode == "compensate" and f.mode_code == 1
    # the first tick hands over bumplessly: the command unchanged, the integrators to move
    assert f.command([5.0, 5.0], 10.01) == (5.0, 5.0) and f.bump == (-1.5, 0.0)
    assert f.command([5.0, 5.0], 10.02) == (6.5, 5.0)          # the estimate's opposite
    assert f.command([11.0, 5.0], 10.02) == (12.0, 5.0)        # clipped to the limit
    for u in np.linspace(-12, 12, 25):
        c = f.command([u, u], 10.03)[0] - u
        assert abs(c) <= 1.5 + 1e-12                            # never larger than the estimate


def test_unknown_finding_holds_and_stops():
    f = fdir.FDIR(0.01, (-12.0, 12.0))
    f.command([6.0, 4.0], 9.99)
    f.observe([{"event": "finding", "t_s": 10.0, "location": "wheel.fl", "kind": "radius",
                "onset_s": 8.0, "magnitude": 0.9, "decided_s": 10.0}], 10.0)
    assert f.mode == "hold" and f.responses[0]["response"] == "hold"
    assert f.command([6.0, 4.0], 10.5) == pytest.approx((3.0, 2.0))   # ramping down ...
    assert f.command([6.0, 4.0], 10.0 + fdir.HOLD_RAMP_S) == (0.0, 0.0)  # ... to 0 V
    assert f.command([6.0, 4.0], 20.0) == (0.0, 0.0)
    g = fdir.FDIR(0.01, (-12.0, 12.0))
    g.observe([{"event": "not_isolated", "t_s": 5.0, "candidates": ["sensor.u", "sensor.r"]}], 5.0)
    assert g.mode == "hold"


def test_second_lost_channel_holds():
    """Both position channels lost (or any second channel while one is excluded): several
    faults, not one the table accommodates: hold, with the reason."""
    f = fdir.FDIR(0.01, (-12.0, 12.0))
    ev = [{"event": "finding", "t_s": 10.0, "location": f"sensor.{c}", "kind": "dropout",
           "onset_s": 9.8, "magnitude": None, "decided_s": 10.0} for c in ("x", "y")]
    f.observe(ev[:1], 10.0)
    assert f.mode == "exclude"
    f.observe(ev[1:], 10.2)
    assert f.mode == "hold" and f.responses[-1]["response"] == "hold"
    assert "sensor.y lost while sensor.x is excluded" in f.responses[-1]["why"]
    assert f.responses[-1]["finding"]["location"] == "sensor.y"


@pytest.mark.parametrize("keeps_driving", [False, True])
def test_safe_stop_is_a_stopped_rover(keeps_driving):
    """The safe stop: the hold's command at 0 V *and* the measured speed's 1 s mean within the
    detector's stopping bound. A rover that keeps driving (a stuck input: 0 V commanded is
    not 0 V applied) has no safe stop."""
    dt = 0.01
    f = fdir.FDIR(dt, (-12.0, 12.0))
    for k in range(1000, 1400):              # 10 s to 14 s: the hold at 10.5 s
        t = k * dt
        if k == 1050:
            f.observe([{"event": "not_isolated", "t_s": t, "candidates": ["a", "b"]}], t)
        u = f.command([5.0, 5.0], t)
        speed = 1.0 if keeps_driving else min(1.0, max(0.0, u[0] / 5.0))  # follows the command
        f.check(t, [speed, 0.0, 0.0, 0.0, 0.0, 0.0], [0.0] * 6, None)
    if keeps_driving:
        # not decelerating as commanded (no encoders here: the "still" context): the hold cuts
        # the motor power CUT_WAIT_S after the ramp's end; this synthetic rover keeps its speed
        # whatever (no plant behind it), so still no stop is claimed
        assert f.safe_stop_s is None and f.mode == "hold"
        assert not f.motor_power and f.responses[-1]["response"] == "cut"
        assert f.cut_s == pytest.approx(10.5 + fdir.HOLD_RAMP_S + fdir.CUT_WAIT_S, abs=2 * dt)
    else:
        # 0 V at 11.5 s; the speed's 1 s mean at T > 11.5 s is the ramp's tail,
        # (12.5 - T)^2 / 2 (1 s window, ramp 1 s): under STOP_SPEED from 12.5 - sqrt(2 x 0.05)
        assert fdir.HOLD_RAMP_S == 1.0
        t_still = 12.5 - math.sqrt(2.0 * evaluation.STOP_SPEED)
        assert f.safe_stop_s == pytest.approx(t_still, abs=2 * dt)
        assert f.motor_power and f.cut_s is None          # decelerated: no cut


@pytest.mark.parametrize("wheel_speed, cut", [(20.0, True), (0.3, False)])
def test_hold_cuts_power_when_the_wheels_do_not_decelerate(wheel_speed, cut):
    """The hold's deceleration check on the encoders: a wheel still turning at 20 rad/s (2 m/s
    at the Jackal's 0.098 m) CUT_WAIT_S after the ramp's end cuts the power; one at 0.3 rad/s
    (0.029 m/s, under the 0.05 m/s stop bound) does not."""
    from analytic_model import calibration
    dt = 0.01
    f = fdir.FDIR(dt, (-12.0, 12.0), params=calibration.default_params())
    for k in range(1000, 1400):              # the hold at 10.0 s
        t = k * dt
        if k == 1000:
            f.observe([{"event": "not_isolated", "t_s": t, "candidates": ["a", "b"]}], t)
        f.command([5.0, 5.0], t)
        w = [wheel_speed, 0.0, 0.0, 0.0] if t >= 10.0 + fdir.HOLD_RAMP_S else [10.0] * 4
        f.check(t, [0.0] * 6, [0.0] * 6, None, wheel_speed=w)
    assert (not f.motor_power) is cut
    if cut:
        assert f.cut_s == pytest.approx(10.0 + fdir.HOLD_RAMP_S + fdir.CUT_WAIT_S, abs=2 * dt)
        assert "not decelerating" in f.responses[-1]["why"]
        assert f.command([5.0, 5.0], 14.0) == (0.0, 0.0)
    else:
        assert f.responses[-1]["response"] == "hold"


def test_stuck_input_finding_cuts_power_at_once():
    """A finding that names a stuck input: the hold (the table's default for it) cuts the power
    at the same tick: the ramp cannot stop a side whose applied voltage is latched."""
    f = fdir.FDIR(0.01, (-12.0, 12.0))
    f.command([6.0, 4.0], 9.99)
    new = f.observe([{"event": "finding", "t_s": 10.0, "location": "input.right",
                      "kind": "stuck", "onset_s": 8.0, "magnitude": None, "decided_s": 10.0}],
                    10.0)
    assert [r["response"] for r in new] == ["hold", "cut"]
    assert not f.motor_power and f.cut_s == 10.0
    assert f.command([6.0, 4.0], 10.01) == (0.0, 0.0)


@pytest.mark.parametrize("residual_stays, reverted", [(True, False), (False, True)])
def test_revert_when_the_compensated_residual_does_not_come_back(residual_stays, reverted):
    """After a -1.5 V compensation the model is fed the command sent, so r_u keeps reading the
    fault (-1.5 V) when the compensation was right: the compensated residual r_u + c is 0.
    Had the finding been wrong (r_u back to 0 by itself), r_u + c = +1.5 V: revert, hold."""
    dt = 0.01
    f = fdir.FDIR(dt, (-12.0, 12.0))
    f.observe([{"event": "finding", "t_s": 10.0, "location": "input.left", "kind": "offset",
                "onset_s": 8.0, "magnitude": -1.5, "decided_s": 10.0}], 10.0)
    t = 10.0
    while t < 10.0 + fdir.CHECK_S + 2 * dt:
        t += dt
        f.command([5.0, 5.0], t)
        f.check(t, [0.0] * 6, [0.0] * 6, (-1.5 if residual_stays else 0.0, 0.0, False, True))
    assert (f.mode == "hold") is reverted
    assert any("reverted" in r for r in f.responses) is reverted
    if reverted:
        assert f.hold_s == pytest.approx(10.0 + fdir.CHECK_S, abs=2 * dt)
    # the check's time: the detector's window plus its persistence
    assert fdir.CHECK_S == max(evaluation.WINDOW_S.values()) + evaluation.PERSISTENCE_S


def test_exclusion_budget_holds_past_it():
    """The hold comes where the bound (3 sigma of the dead reckoning's error, the truncation 0
    on a straight) reaches the 1 m budget: a velocity of 1 m/s white per tick (a sense made
    for it) gives 3 sqrt(sigma^2 dt T) = 1 m at T = 1 / (9 sigma^2 dt) = 11.1 s after the
    last good value (the position read at 0 s: every later one repeats 123 m)."""
    dt = 0.01
    nav = sensing.NavigationSense(velocity_sigma=1.0)
    f = fdir.FDIR(dt, (-12.0, 12.0), acceptance_radius_m=1.0, navigation=nav)
    y = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    f.measurement(y, 0.0)
    f.observe([{"event": "finding", "t_s": 0.5, "location": "sensor.x", "kind": "dropout",
                "onset_s": 0.3, "magnitude": None, "decided_s": 0.5}], 0.5)
    t, out = 0.5, None
    budget_s = 1.0 / (fdir.BOUND_SIGMAS ** 2 * nav.velocity_sigma ** 2 * dt)
    while t < budget_s - 2 * dt:
        t += dt
        out = f.measurement([1.0, 0.0, 0.0, 123.0, 0.0, 0.0], t)
        assert f.mode == "exclude"
    # dead-reckoned at 1 m/s from the last value used (0 m, one tick per call from 0.5 s)
    assert out[3] == pytest.approx(t - 0.5, abs=1e-9)
    while t < budget_s + 2 * dt:
        t += dt
        f.measurement([1.0, 0.0, 0.0, 123.0, 0.0, 0.0], t)
    assert f.mode == "hold" and "budget" in f.responses[-1]["why"]
    # with the default preset's figures the same straight is far inside the budget
    g = fdir.FDIR(dt, (-12.0, 12.0), acceptance_radius_m=1.0)
    g.measurement(y, 0.0)
    g.observe([{"event": "finding", "t_s": 0.5, "location": "sensor.x", "kind": "dropout",
                "onset_s": 0.3, "magnitude": None, "decided_s": 0.5}], 0.5)
    assert g.error_bound(3, budget_s) < 0.05


def test_navigation_senses_are_the_plant_presets():
    """The onboard side's navigation figures (analytic_model.sensing, which does not import the
    plant) are the plant's presets: the same white sigmas and sample periods of the velocity,
    heading and gyro, the same gyro bias, and no bias the dead reckoning's bound leaves out."""
    from mujoco_rover import sensors
    assert set(sensing.NAV_SENSES) == set(sensors.PRESETS)
    dt = 0.01
    for name, p in sensors.PRESETS.items():
        nav = sensing.NAV_SENSES[name]
        for ch in (p.u, p.v):
            assert ch.sigma == nav.velocity_sigma and ch.bias == "none" and ch.gain_sigma == 0
            assert ch.period_ticks(dt) * dt == pytest.approx(nav.velocity_period_s or dt)
        assert p.x.bias in ("none", "gauss_markov", "constant") and p.y == p.x
        assert math.hypot(p.x.sigma, p.x.bias_sigma) == pytest.approx(nav.position_sigma)
        assert p.psi.sigma == nav.heading_sigma and p.psi.bias == "none"
        assert p.psi.period_ticks(dt) * dt == pytest.approx(nav.heading_period_s or dt)
        assert p.r.sigma == nav.gyro_sigma and p.r.gain_sigma == 0
        assert p.r.period_ticks(dt) * dt == pytest.approx(nav.gyro_period_s or dt)
        walk = p.r.bias_sigma if p.r.bias == "random_walk" else 0.0
        const = p.r.bias_sigma if p.r.bias == "constant" else 0.0
        assert p.r.bias in ("none", "random_walk", "constant")
        assert (nav.gyro_bias_walk, nav.gyro_bias_sigma) == (walk, const)


@pytest.mark.parametrize("noise", ["default", "field"])
@pytest.mark.parametrize("channel", ["x", "psi"])
def test_dead_reckoning_sigma_is_the_plant_sensors_spread(noise, channel):
    """The bound's sigma against the plant's own sensors: N rovers on a 1 m/s, 0.3 rad/s arc
    (the true pose in closed form), the channel excluded 30 s into the run and reckoned for
    20 s. Compared are the reckoning's increments (the estimate's error less its last good
    value's, which dead_reckoning_sigma adds as the channel's own sigma): for ``psi`` under
    ``field`` the bias the gyro walked to in the first 30 s is most of it, for ``x`` the
    velocity's error. The spread over the paths is the formula's within its sampling error
    (N = 120: a standard deviation's relative standard error is 1 / sqrt(2 N) = 6.5 %; 3 of
    them: 20 %), and the mean within the truncation's bound plus 3 standard errors of a mean.
    The sensors are stepped alone until 1 s before the exclusion (FDIR reads from then)."""
    from mujoco_rover import sensors
    dt, U, r, t_on, T, N = 0.01, 1.0, 0.3, 30.0, 20.0, 120
    ch = fdir.CHANNELS.index(channel)
    nav = sensing.NAV_SENSES[noise]
    k_on, k_end, k_fed = (int(round(v / dt)) for v in (t_on, t_on + T, t_on - 1.0))

    def truth(k):
        psi = r * k * dt
        return np.array([U, 0.0, r, U / r * math.sin(psi), U / r * (1 - math.cos(psi)), psi])

    incs, bound, ref = [], None, None
    for seed in range(N):
        sen = sensors.Sensors(noise, np.random.default_rng(seed), dt,
                              aux=sensors.aux_rng(seed))
        f = fdir.FDIR(dt, (-12.0, 12.0), navigation=nav)
        for k in range(k_end + 1):
            y = sen.measure(truth(k))
            if k < k_fed:
                continue
            out = f.measurement(y, k * dt)
            if k == k_on:
                f.observe([{"event": "finding", "t_s": k * dt, "location": f"sensor.{channel}",
                            "kind": "dropout", "onset_s": k * dt, "magnitude": None,
                            "decided_s": k * dt}], k * dt)
        ref = f._ref[ch]                     # the last good value's row: its time and value
        k_ref = int(round(ref[0] / dt))
        start_err = ref[6 + ch - 3] - truth(k_ref)[ch]
        incs.append(out[ch] - truth(k_end)[ch] - start_err)
        bound = f.error_bound(ch, k_end * dt)
    incs = np.array(incs)
    elapsed = k_end * dt - ref[0]
    sigma = fdir.dead_reckoning_sigma(channel, elapsed, nav, dt, U * U * elapsed,
                                      since_start_s=ref[0])
    own = nav.position_sigma if channel == "x" else nav.heading_sigma
    assert np.std(incs, ddof=1) == pytest.approx(math.sqrt(sigma ** 2 - own ** 2),
                                                 rel=3 / math.sqrt(2 * N))
    trunc = bound - fdir.BOUND_SIGMAS * sigma
    assert abs(incs.mean()) <= trunc + 3 * np.std(incs, ddof=1) / math.sqrt(N)


# ------------------------------------------------------------------ each response in a run
def test_compensate_input_offset_run():
    on, free = _run("input.left=-1.5@6", True), _run(None, False)
    rec, cut = on.fdir.responses          # the compensation; the cut at the last waypoint
    assert cut["response"] == "cut" and cut["t_s"] == pytest.approx(on.reached_s[-1], abs=0.011)
    assert rec["response"] == "compensate" and rec["finding"]["location"] == "input.left"
    assert rec["estimate"] == rec["finding"]["magnitude"] < 0      # the diagnosis's size, used
    k = int(np.searchsorted(on.t, rec["t_s"]))
    mode = on.extra["fdir.mode"]
    assert (mode[:k] == 0).all() and (mode[k + 1:] == fdir.MODE_CODES["compensate"]).all()
    assert on.fdir.hold_s is None                  # the check found the residual back
    assert _completed(on)
    # the bar: after-fault cross-track at most 1.25x the fault-free run's
    assert _rms_after(on, 6.0) <= 1.25 * _rms_after(free, 6.0)


def test_parked_rover_with_a_compensated_input_has_its_motor_power_cut():
    """Mission complete, motors off: with an input offset 0 V commanded is the offset applied,
    which drives the parked rover off (without FDIR, metres); a compensated 0 V leaves the
    estimate's error (here 0.2 V of 1.5 V, within the 20 % size tolerance), which still creeps
    the Jackal at 2 cm/s; so FDIR cuts the motor power at the last waypoint and the rover stays
    where it arrived (docs/fdir.md "The input offset")."""
    on, off = _run("input.left=-1.5@6", True, duration=45.0), _run("input.left=-1.5@6", False,
                                                                   duration=45.0)
    names = [r["response"] for r in on.fdir.responses]
    assert names == ["compensate", "cut"] and "mission complete" in on.fdir.responses[1]["why"]
    for r in (on, off):
        assert np.isfinite(r.reached_s[-1]) and r.reached_s[-1] < 40.0
    k = [int(np.searchsorted(r.t, r.reached_s[-1])) + 2 for r in (on, off)]
    assert on.fdir.cut_s == pytest.approx(on.reached_s[-1], abs=0.011)
    assert on.fdir.hold_s is None and on.fdir.safe_stop_s is None   # no hold: the mission done
    assert (on.u_a[k[0]:] == 0.0).all() and (on.extra["u.motor_power"][k[0]:] == 0.0).all()
    assert (off.u_a[k[1]:, 0] == -1.5).all()
    free = _run(None, False, duration=45.0)
    j = int(np.searchsorted(free.t, free.reached_s[-1])) + 2
    moved = [float(np.hypot(*(r.x[-1, 3:5] - r.x[j, 3:5])))
             for r, j in ((on, k[0]), (off, k[1]), (free, j))]
    # the shorted motors brake the arrival as 0 V does on the healthy rover (1.9 cm from about
    # 0.4 m/s), within a millimetre; without FDIR the -1.5 V drives it 1.7 m in the same 12.6 s
    assert moved[0] <= moved[2] + 1e-3 and moved[1] > 1.0, moved


def test_correct_heading_offset_run():
    on, free = _run("sensor.psi=0.1@6", True), _run(None, False)
    (rec,) = on.fdir.responses
    assert rec["response"] == "correct" and rec["estimate"] == rec["finding"]["magnitude"]
    assert rec["estimate"] == pytest.approx(0.1, abs=0.02)
    assert on.fdir.hold_s is None and _completed(on)
    assert _rms_after(on, 6.0) <= 1.25 * _rms_after(free, 6.0)


def test_exclude_position_dropout_run():
    fault = "sensor.x:dropout@8,until=20"
    on, off = _run(fault, True), _run(fault, False)
    names = [r["response"] for r in on.fdir.responses]
    assert names == ["exclude", "restore"]
    assert on.fdir.responses[0]["t_s"] < 9.0 and on.fdir.responses[1]["t_s"] == pytest.approx(20.0)
    assert _completed(on)
    assert _rms_after(on, 8.0) < _rms_after(off, 8.0)


def test_reallocate_open_motor_run():
    on, off = _run("motor.fl:open@6", True), _run("motor.fl:open@6", False)
    (rec,) = on.fdir.responses
    assert rec["response"] == "reallocate" and rec["finding"]["location"] == "motor.fl"
    assert _completed(on)
    assert _rms_after(on, rec["t_s"]) < _rms_after(off, rec["t_s"])
    assert (np.abs(on.u) <= 12.0 + 1e-9).all()


def test_wrong_compensation_reverted_in_a_run(monkeypatch):
    """A wrong finding, "input.left offset -1.5 V" on a healthy rover: compensating it makes the
    compensated residual +1.5 V, so the check reverts it and holds: the rover stops within
    5 s of the finding and stays stopped."""
    on = _run_injected(monkeypatch, None, "input.left", "offset", 8.0, magnitude=-1.5)
    _assert_reverted_and_stopped(on, "compensate", 8.0, "r_u.left")
    k = int(np.searchsorted(on.t, on.fdir.safe_stop_s))
    assert (np.hypot(on.x[k:, 0], on.x[k:, 1]) < evaluation.STOP_SPEED).all()   # true speed
    # summary.json's mission block carries the stop (mujoco_rover.mission)
    from mujoco_rover import mission
    assert mission.of_result(on)[0]["safe_stop_s"] == pytest.approx(on.fdir.safe_stop_s)
    assert mission.of_result(_run(None, False))[0]["safe_stop_s"] is None


def test_stuck_input_cut_and_stopped():
    """A stuck input (named "unknown" by the detector) is told apart by the voltages since the
    onset (:func:`analytic_model.fdir.input_kind`: GENISA's estimate stays put whatever is
    sent) and held at once: 0 V commanded is not 0 V applied, so the hold cuts the motor
    power; with the terminals shorted the rover brakes to a stop: a safe stop within 5 s of
    the finding (docs/fdir.md, "Faults the table does not accommodate")."""
    on = _run("input.left:stuck@6", True)
    names = [r["response"] for r in on.fdir.responses]
    assert names == ["hold", "cut"], on.fdir.responses
    first = on.fdir.responses[0]
    assert first["finding"]["kind"] == "stuck" and "fit stuck best" in first["why"]
    assert on.fdir.cut_s == on.fdir.hold_s
    decided = on.fdir.responses[0]["finding"]["decided_s"]
    assert on.fdir.safe_stop_s is not None and on.fdir.safe_stop_s - decided <= 5.0
    k = int(np.searchsorted(on.t, on.fdir.cut_s)) + 1       # the relay opens at the next tick
    power = on.extra["u.motor_power"]
    assert (power[:k] == 1.0).all() and (power[k:] == 0.0).all()
    assert (on.u_a[k:] == 0.0).all() and (on.u[k:] == 0.0).all()   # nothing reaches the motors
    j = int(np.searchsorted(on.t, on.fdir.safe_stop_s))
    assert (np.hypot(on.x[j:, 0], on.x[j:, 1]) < evaluation.STOP_SPEED).all()   # true speed
    again = _run("input.left:stuck@6", True)         # deterministic, the cut included
    assert again.fdir.responses == on.fdir.responses
    for k in ("x", "y", "u", "u_a"):
        assert np.array_equal(getattr(again, k), getattr(on, k))


def test_hold_cuts_power_for_a_stuck_input_it_did_not_name(monkeypatch):
    """A hold for another finding (injected: "wheel.fl radius 0.9", which the table holds on)
    while an input is stuck: the wheels do not decelerate as commanded, so the power is cut
    CUT_WAIT_S after the ramp's end, and the rover stops within 5 s of the finding."""
    on = _run_injected(monkeypatch, "input.left:stuck@6", "wheel.fl", "radius", 8.0,
                       magnitude=0.9, duration=16.0)
    names = [r["response"] for r in on.fdir.responses]
    assert names == ["hold", "cut"] and "not decelerating" in on.fdir.responses[1]["why"]
    assert on.fdir.cut_s == pytest.approx(8.0 + fdir.HOLD_RAMP_S + fdir.CUT_WAIT_S, abs=0.011)
    assert on.fdir.safe_stop_s is not None and on.fdir.safe_stop_s - 8.0 <= 5.0


def test_wrong_reallocation_reverted_in_a_run(monkeypatch):
    """A reallocation is judged on the four motor-current residuals with the finding's fault in
    the current law: "motor.fl open" on a healthy rover leaves fl's current at the healthy
    law's, tens of bounds from the 0 A the finding predicts: reverted 1.5 s later, a stop."""
    on = _run_injected(monkeypatch, None, "motor.fl", "open", 8.0)
    _assert_reverted_and_stopped(on, "reallocate", 8.0, "r_i.fl")
    # the right finding on another motor than the one at fault: its motor's residual
    on = _run_injected(monkeypatch, "motor.fr:open@6", "motor.rl", "gain", 8.0, magnitude=0.5)
    assert [r["response"] for r in on.fdir.responses][0] == "reallocate"   # the real finding
    rev = [r for r in on.fdir.responses if r.get("reverted")]
    assert len(rev) == 1 and rev[0]["reverted"]["finding"]["location"] == "motor.rl"
    assert "r_i.fr" in rev[0]["why"] and "r_i.rl" in rev[0]["why"]


@pytest.mark.parametrize("waypoints, seed, duration", [
    (ROUTE, 3, 40.0),
    # the fault in a turn, the weak wheel at 20 rad/s: a gain estimate 0.1 % off moves its
    # current by 1.3 of the sense's bound, which the size tolerance must cover
    (((10.0, 0.0), (10.0, 10.0), (0.0, 10.0)), 5, 20.0)])
def test_right_reallocation_passes_its_check(waypoints, seed, duration):
    """The current law under the right finding: each residual within its bound over the
    check's 1 s window, the reallocation kept."""
    from mujoco_rover.pipeline import run_scenario
    s = Scenario(name="fdir-test", duration_s=duration, seed=seed, noise="default",
                 waypoints=waypoints, fdir=True,
                 faults=(parse_fault_spec("motor.rr:gain=0.5@8" if seed == 5 else
                                          "motor.rr:gain=0.5@6"),))
    on = run_scenario(s)[0]
    (r,) = on.fdir.active
    assert r.name == "reallocate" and r.checked and set(r._acc) == {f"r_i.{w}" for w in
                                                                    ("fl", "fr", "rl", "rr")}
    assert on.fdir.hold_s is None
    for acc, bound in r._acc.values():     # each within its bound: what the check requires
        zs = [e[1] for e in acc]           # (tick, value): currents are not held
        assert len(zs) == round(1.0 / 0.01) and abs(sum(zs) / len(zs)) <= bound


def test_wrong_exclusion_reverted_in_a_run(monkeypatch):
    """An exclusion is judged on the residuals that do not read the excluded channel: the
    velocity residuals for a position channel. The fault is a speed-sensor offset, the finding
    says the x position is stuck: r_y.u stays off, so the exclusion is reverted (the channel
    read again) and the rover holds."""
    assert fdir.independent_residuals("sensor.x") == ("r_y.u", "r_y.v", "r_y.r")
    assert fdir.independent_residuals("sensor.psi") == ("r_y.u", "r_y.v", "r_y.r")
    assert fdir.independent_residuals("sensor.u") == ()       # every residual reads a velocity
    # a dropout's exclusion is not checked: its finding is the missing data itself
    f = fdir.FDIR(0.01, (-12.0, 12.0))
    f.measurement([1.0, 0, 0, 0, 0, 0], 7.99)
    f.observe([{"event": "finding", "t_s": 8.0, "location": "sensor.x", "kind": "dropout",
                "onset_s": 7.8, "magnitude": None, "decided_s": 8.0}], 8.0)
    for k in range(801, 1000):
        f.check(k * 0.01, [1.0, 0, 0, 0, 0, 0], [9.0, 9.0, 9.0, math.nan, 0, 0], None)
    assert f.mode == "exclude" and f.active[0].checked and f.active[0]._acc == {}
    on = _run_injected(monkeypatch, "sensor.u=0.3@6", "sensor.x", "stuck", 8.0)
    _assert_reverted_and_stopped(on, "exclude", 8.0, "r_y.u")
    assert on.fdir._excluded == {}
    # the same finding on a healthy rover passes the check (the fault is not elsewhere): the
    # exclusion stays, bounded by its error budget
    on = _run_injected(monkeypatch, None, "sensor.x", "stuck", 8.0)
    assert [r["response"] for r in on.fdir.responses][0] == "exclude"
    assert not any(r.get("reverted") for r in on.fdir.responses)


def test_stuck_heading_excluded_and_dead_reckoned_run(monkeypatch):
    """A finding that names the stuck heading: the heading is excluded and dead-reckoned from
    the gyro from the fault's onset (not from the finding: the stuck value was read until
    then); the exclusion passes its check and the mission completes, the after-fault
    cross-track within 1.25x the fault-free run's and better than without FDIR."""
    fault = "sensor.psi:stuck@12"
    on = _run_injected(monkeypatch, fault, "sensor.psi", "stuck", 13.0, alone=True)
    off, free = _run(fault, False), _run(None, False)
    assert [r["response"] for r in on.fdir.responses] == ["exclude"]
    (r,) = on.fdir.active
    assert r.name == "exclude" and r.checked and on.fdir.hold_s is None
    assert _completed(on) and not _completed(off)
    assert _rms_after(on, 12.0) <= 1.25 * _rms_after(free, 12.0)
    assert _rms_after(on, 12.0) < _rms_after(off, 12.0)


def test_uncorrected_heading_of_unknown_kind_is_excluded(monkeypatch):
    """A finding that names a stuck heading with kind "unknown" (offset-equivalent: what the
    detector says where it cannot see the reading latch) is corrected as an offset; the
    corrected residual does not come back, and since the finding names the channel it is
    excluded instead of a hold (docs/fdir.md)."""
    on = _run_injected(monkeypatch, "sensor.psi:stuck@12", "sensor.psi", "unknown", 13.0,
                       magnitude=0.1, alone=True, duration=36.0)
    recs = on.fdir.responses
    assert [r["response"] for r in recs][:2] == ["correct", "exclude"]
    assert recs[1]["reverted"]["response"] == "correct" and "excluded instead" in recs[1]["why"]
    assert recs[1]["t_s"] == pytest.approx(recs[0]["t_s"] + fdir.CHECK_S, abs=0.011)
    assert on.fdir.mode in ("exclude", "hold")


def test_latched_heading_named_stuck_and_excluded_at_once():
    """The real diagnosis on a stuck heading: its reading repeats while its residual fires
    (analytic_model.evaluation._frozen), so the finding is ``sensor.psi`` kind ``stuck``,
    decided within a second of the onset, and the one response is the exclusion; the mission
    completes on the gyro's dead reckoning."""
    on = _run("sensor.psi:stuck@12", True, duration=60.0)
    recs = on.fdir.responses
    assert [r["response"] for r in recs] == ["exclude"], recs
    f = recs[0]["finding"]
    assert (f["location"], f["kind"]) == ("sensor.psi", "stuck")
    # dated at the latched sample, the onset's tick; decided within the isolation window of
    # the alarm the latch raises (its residual fires once the model has turned away from it)
    assert f["onset_s"] == pytest.approx(12.0, abs=1e-9)
    from mujoco_rover import output
    alarm = output.diagnose(on)["alarm"]["first_s"]
    assert 12.0 <= alarm <= f["decided_s"] <= alarm + evaluation.ISOLATION_WINDOW_S
    assert _completed(on) and on.fdir.hold_s is None


def test_latched_position_named_stuck_and_dead_reckoned_to_the_end():
    """The real diagnosis on a stuck position: named ``sensor.y`` kind ``stuck`` from its
    repeating reading, excluded, and dead-reckoned to the last waypoint inside its error
    budget (with ``default`` sensors the bound is 3 sigma of the integrated 0.02 m/s white
    velocity error: about 0.05 m after 40 s); the after-fault cross-track within issue 31's
    1.25x of the fault-free run's, where without FDIR the rover steers by the latched value."""
    fault = "sensor.y:stuck@12"
    on, off = _run(fault, True, duration=60.0), _run(fault, False, duration=60.0)
    free = _run(None, False, duration=60.0)
    recs = on.fdir.responses
    assert [r["response"] for r in recs] == ["exclude"], recs
    f = recs[0]["finding"]
    assert (f["location"], f["kind"]) == ("sensor.y", "stuck")
    assert _completed(on) and on.fdir.hold_s is None
    ch = fdir.CHANNELS.index("y")
    assert on.fdir.error_bound(ch, on.t[-1]) < 0.1
    assert _rms_after(on, 12.0) <= 1.25 * _rms_after(free, 12.0) < _rms_after(off, 12.0)


def test_exclusion_reckons_from_the_onset():
    """The estimate of an excluded pose channel starts from its value before the onset and
    adds the dead reckoning's increments since (here the gyro's 0.1 rad/s over 2 s), not from
    the value read at the finding (a stuck channel's)."""
    dt = 0.01
    f = fdir.FDIR(dt, (-12.0, 12.0))
    psi = 0.0
    for k in range(0, 400):               # 0 .. 4 s at r = 0.1 rad/s; stuck at 0.2 from 2 s
        t = k * dt
        y = [1.0, 0.0, 0.1, 0.0, 0.0, psi if t < 2.0 else 0.2]
        f.measurement(y, t)
        psi += 0.1 * dt
    f.observe([{"event": "finding", "t_s": 4.0, "location": "sensor.psi", "kind": "stuck",
                "onset_s": 2.0, "magnitude": None, "decided_s": 4.0}], 3.99)
    out = f.measurement([1.0, 0.0, 0.1, 0.0, 0.0, 0.2], 4.0)
    assert out[5] == pytest.approx(0.1 * 4.0, abs=2 * 0.1 * dt)


# ------------------------------------------------------------------ contract
def test_fdir_run_deterministic_and_written(tmp_path):
    outs = []
    for i in range(2):
        out = tmp_path / f"r{i}"
        p = subprocess.run([sys.executable, "-m", "mujoco_rover", "run", "paper-nominal",
                            "--duration", "20", "--noise", "default", "--fault",
                            "motor.fl:open@6", "--fdir", "--no-plots", "--out", str(out)],
                           capture_output=True, text=True)
        assert p.returncode == 0, p.stderr
        assert sum(line.startswith("fdir ") for line in p.stdout.splitlines()) == 1
        outs.append(out)
    for name in ("timeseries.csv", "diagnosis.json"):
        assert (outs[0] / name).read_bytes() == (outs[1] / name).read_bytes()
    header = (outs[0] / "timeseries.csv").read_text().splitlines()[0].split(",")
    assert header[-1] == "fdir.mode"
    d = json.loads((outs[0] / "diagnosis.json").read_text())
    assert [r["response"] for r in d["responses"]] == ["reallocate"]


def test_without_fdir_nothing_changes():
    """FDIR off: the in-loop object changes nothing the rover does (the same run with the
    onboard stream only, bit for bit), no fdir column, no responses; the scenario's dict (the
    campaigns' hash) has no fdir key."""
    from mujoco_rover.runner import run
    s = Scenario(name="t", duration_s=12, seed=3, noise="default", waypoints=ROUTE,
                 faults=(parse_fault_spec("input.left=-1@6"),))
    a, b = run(s), run(s, onboard_stream=True)
    assert a.fdir is None and "fdir.mode" not in a.extra
    for k in ("x", "y", "u", "u_a"):
        assert np.array_equal(getattr(a, k), getattr(b, k))
    assert "fdir" not in s.to_dict() and s.replace(fdir=True).to_dict()["fdir"] == {"enabled": True}
    # FDIR on but no finding yet (the fault's onset at 6 s is decided about 20 s later): the
    # rover does what it does without FDIR, to the bit
    c = run(s.replace(fdir=True))
    assert c.fdir.responses == [] and (c.extra["fdir.mode"] == 0).all()
    for k in ("x", "y", "u", "u_a"):
        assert np.array_equal(getattr(a, k), getattr(c, k))


@pytest.mark.parametrize("text, words", [
    ("[fdir]\nenable = true\n", ["fdir.", "enable", "line 2"]),
    ("[fdir]\nenabled = \"yes\"\n", ["fdir.enabled", "true or false", "line 2"]),
    ("fdir = 1\n", ["fdir must be a table"]),
])
def test_bad_fdir_keys(text, words, tmp_path):
    with pytest.raises(ScenarioError) as e:
        from_toml_text(text, "s.toml")
    for w in words:
        assert w in str(e.value)
    assert from_toml_text("[fdir]\nenabled = true\n", "ok.toml").fdir is True
    p = tmp_path / "s.toml"
    p.write_text(text)
    r = subprocess.run([sys.executable, "-m", "mujoco_rover", "run", str(p), "--out",
                        str(tmp_path / "o")], capture_output=True, text=True)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "Traceback" not in r.stderr and not (tmp_path / "o").exists()


def test_input_kind_by_least_squares():
    """An input finding of kind "unknown" is told apart by the voltages since its onset:
    GENISA's estimate ``u_hat`` against the command ``u_sent``, offset (``+m``), gain
    (``g x``) or stuck (constant), the least squares the likeliest."""
    rng = np.random.default_rng(0)
    us = 3.0 + 2.0 * np.sin(np.linspace(0.0, 6.0, 500))       # a command that varies
    noise = 0.3 * rng.standard_normal(500)                       # GENISA's scatter, V
    kind, v, rms = fdir.input_kind(us, us - 1.0 + noise)
    assert kind == "offset" and v == pytest.approx(-1.0, abs=0.05) and min(rms, key=rms.get) == kind
    kind, v, _ = fdir.input_kind(us, 0.8 * us + noise)
    assert kind == "gain" and v == pytest.approx(0.8, abs=0.02)
    kind, v, _ = fdir.input_kind(us, 6.5 + noise)
    assert kind == "stuck" and v == pytest.approx(6.5, abs=0.05)
    assert fdir.input_kind(us[:5], us[:5], min_ticks=100) is None   # too few ticks to tell
    assert fdir.input_kind(np.zeros(500), noise) is None            # nothing sent: no gain


def test_sensor_kind_by_least_squares():
    """A velocity-sensor finding of kind "unknown" is told apart by the readings since its
    onset against the parallel model's predictions: offset (``+m``) or gain (``g x``)."""
    rng = np.random.default_rng(1)
    yh = 0.6 + 0.4 * np.sin(np.linspace(0.0, 9.0, 800))        # a speed that varies, m/s
    noise = 0.02 * rng.standard_normal(800)                      # the sensor's, m/s
    kind, v, rms = fdir.sensor_kind(yh + 0.2 + noise, yh)
    # the fits' standard errors: 0.02 / sqrt(800) = 0.0007 m/s for the offset, about 0.0012 for
    # the gain (0.02 / |y_hat|, |y_hat| about 0.65 m/s, over sqrt(800)): the bounds are 7-8 of them
    assert kind == "offset" and v == pytest.approx(0.2, abs=0.005)
    assert rms["offset"] < rms["gain"]
    kind, v, _ = fdir.sensor_kind(0.8 * yh + noise, yh)
    assert kind == "gain" and v == pytest.approx(0.8, abs=0.01)
    assert fdir.sensor_kind(yh[:5], yh[:5], min_ticks=100) is None  # too few ticks to tell
    assert fdir.sensor_kind(noise, np.zeros(800)) is None            # no motion: no gain


def test_speed_gain_corrected_as_a_gain():
    """A speed sensor's gain the detector names "unknown" is corrected as the gain its readings
    since the onset fit (``y / g`` used), within issue 21's size tolerance, and kept: its check
    passes (an offset's correction would not hold as the speed changes) and the mission
    completes."""
    on = _run("sensor.u:gain=0.8@12", True, duration=60.0)
    (first,) = on.fdir.responses
    assert first["response"] == "correct" and first["finding"]["kind"] == "gain", first
    assert abs(first["estimate"] - 0.8) <= fdir.SIZE_TOL_REL * 0.8
    assert "fit gain best" in first["why"]
    assert on.fdir.hold_s is None and _completed(on)


@pytest.mark.parametrize("fault, g", [("input.right:gain=0.7@6", 0.7)])
def test_input_gain_compensated_as_a_gain(fault, g):
    """An input gain the detector names "unknown" is compensated as the gain the voltages since
    the onset fit (``u_ctrl / g`` sent), within issue 21's size tolerance, and kept: its check
    passes and the mission completes."""
    on = _run(fault, True)
    first = on.fdir.responses[0]
    assert first["response"] == "compensate" and first["finding"]["kind"] == "gain", first
    assert abs(first["estimate"] - g) <= fdir.SIZE_TOL_REL * g
    assert on.fdir.hold_s is None and np.isfinite(on.reached_s).all()


def test_check_reads_held_residuals_on_the_judged_clock():
    """A residual the detector holds in sharp turns (the input and velocity residuals) is
    judged on the ticks the detector judges: the check waits while the window is held, judges
    the window of judged ticks, and after :data:`analytic_model.fdir.CHECK_WAIT_S` judges what
    it has; a pose residual is judged on the wall clock."""
    f = fdir.FDIR(0.01, (-12.0, 12.0))
    r = fdir.Response("correct", {"location": "sensor.u", "kind": "offset"}, 0.0, 0.2)
    n_win = round(1.0 / 0.01)
    # gathered from the window before CHECK_S on (ticks 50 to 149), 1.0 from tick 100 on
    acc = [(k, 0.0 if k < 100 else 1.0) for k in range(50, 150)]
    t = fdir.CHECK_S
    # nothing held: the last window, wall clock
    assert f._window("r_y.u", acc, None, t, r) == acc
    # the last 50 ticks held: the judged ones are too few; the check waits
    held = lambda k: k >= 100                                        # noqa: E731
    assert f._window("r_y.u", acc, held, t, r) is None
    # a frame not advanced yet (flags unknown): it waits too
    assert f._window("r_y.u", acc, lambda k: None if k > 140 else False, t, r) is None
    # more judged ticks later: the window is the last n_win judged ones
    acc2 = acc + [(k, 0.0) for k in range(150, 250)]
    w = f._window("r_y.u", acc2, lambda k: 100 <= k < 150, t + 1.0, r)
    assert len(w) == n_win and all(e[1] == 0.0 for e in w) and w[-1][0] == 249
    # after the longest held stretch: what it has
    late = t + fdir.CHECK_WAIT_S
    assert [e[0] for e in f._window("r_y.u", acc, held, late, r)] == list(range(50, 100))
    assert f._window("r_y.u", acc, lambda k: True, late, r) == acc    # none judged: all
    # a pose residual is not held
    assert f._window("r_y.x", acc, held, t, r) == acc
