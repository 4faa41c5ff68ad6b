"""The drivetrain's isolation from the model's current law (analytic_model.detect.motors):
each hypothesis named to the right motor and kind on synthetic logs and on short plant runs,
no alarm without a fault, the verdict reproduced by the log cut at its ``decided_s``, and the
``combined`` detector's diagnosis."""

from __future__ import annotations

import math

import numpy as np
import pytest

from analytic_model import calibration
from analytic_model.detect import motors
from mujoco_rover import output, runner, scenario
from mujoco_rover.faults import parse_fault_spec

P = calibration.default_params()
R, EMF = P.motor_resistance_ohm, P.motor_ke_v_s_per_rad * P.gear_ratio
DT = 0.01
SIDE = (0, 1, 0, 1)


def _log(fault: tuple[str, int, float | None] | None = None, onset_s: float = 30.0,
         duration_s: float = 50.0, noise: str = "field", seed: int = 0,
         creep_s: float | None = None):
    """A synthetic log: wheel speeds and side voltages that vary like driving (a slow speed
    wave, load currents that swing with turns), the true currents from the DC motor law with
    ``fault = (kind, motor or side, size)`` from ``onset_s``, and the sensors of ``noise``
    (1280-count encoders; the current sense's white noise, ADC step, offset and gain error).
    ``creep_s``: from then on the wheels creep at a count every one to two seconds with no load,
    and for the last quarter they stand still (a route's end: voltages cut)."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration_s, DT)
    n = len(t)
    w_true = np.column_stack([8.0 + 3.0 * np.sin(0.21 * t + ph) + 1.5 * np.sin(0.9 * t + 2 * ph)
                              for ph in (0.0, 1.3, 0.4, 2.1)])
    i_load = np.column_stack([3.0 * np.sin(0.37 * t + s) + 1.0 for s in (0.0, 1.0)])
    if creep_s is not None:
        slow = t >= creep_s
        w_true[slow] = np.array([0.003, -0.004, 0.0025, 0.0045])
        w_true[t >= duration_s * 0.75] = 0.0
        i_load[slow] = 0.0
    U = np.column_stack([EMF * w_true[:, s] + R * i_load[:, s] for s in (0, 1)])
    V = np.zeros((n, 4))
    V[1:] = U[:-1][:, SIDE]
    k_fac, r_fac, v_add, v_mul = np.ones(4), np.ones(4), np.zeros(4), np.ones(4)
    on = t >= onset_s
    if fault is not None:
        kind, where, size = fault
        if kind == "gain":
            k_fac[where] = size
        elif kind == "resistance":
            r_fac[where] = size
        elif kind == "open":
            k_fac[where] = 0.0
        elif kind == "offset":
            v_add[[i for i in range(4) if SIDE[i] == where]] = size
        elif kind == "input_gain":
            v_mul[[i for i in range(4) if SIDE[i] == where]] = size
    Vf = np.where(on[:, None], V * v_mul + v_add, V)
    kf = np.where(on[:, None], k_fac, 1.0)
    rf = np.where(on[:, None], r_fac, 1.0)
    I = np.where(kf > 0, (Vf - kf * EMF * w_true) / (rf * R), 0.0)
    W = w_true.copy()
    sense = motors.SENSES[noise]
    if sense.counts_per_rev:
        q = 2 * math.pi / sense.counts_per_rev
        theta = np.cumsum(w_true, axis=0) * DT + rng.uniform(0, q, 4)
        counts = np.floor(theta / q)
        W = np.vstack([np.zeros((1, 4)), np.diff(counts, axis=0)]) * q / DT
    if sense.white_a:
        gain = 1.0 + sense.gain_sigma * rng.standard_normal(4)
        off = sense.offset_sigma_a * rng.standard_normal(4)
        I = I * gain + off + sense.white_a * rng.standard_normal(I.shape)
        if sense.lsb_a:
            I = np.round(I / sense.lsb_a) * sense.lsb_a
    return t, U, W, I


CASES = [(("gain", 0, 0.5), "motor.fl", "gain", 0.5),
         (("gain", 3, 0.8), "motor.rr", "gain", 0.8),
         (("resistance", 1, 2.0), "motor.fr", "resistance", 2.0),
         (("resistance", 2, 1.5), "motor.rl", "resistance", 1.5),
         (("open", 2, None), "motor.rl", "open", None),
         (("offset", 0, -1.0), "input.left", "offset", -1.0),
         (("input_gain", 1, 0.8), "input.right", "gain", 0.8)]


@pytest.mark.parametrize("noise", ["none", "default", "field"])
@pytest.mark.parametrize("fault, location, kind, size", CASES)
def test_each_hypothesis_is_named_on_a_synthetic_log(fault, location, kind, size, noise):
    """The fault injected into the law is the verdict: location and kind, the onset within the
    block before 30 s (the change lies within a block of the window's start: 0.25 s and a tick),
    the size's ``theta`` within 4 of its standard errors plus the bias bound of the field
    sense's gain error and offset (4 sigma each) of the truth."""
    t, U, W, I = _log(fault, noise=noise)
    v = motors.isolate(P, t, U, W, I, noise)
    assert v.location == location and v.kind == kind, (v.location, v.kind, v.candidates)
    assert 30.0 <= v.alarm_s <= 31.0
    assert v.decided_s >= v.alarm_s
    assert abs(v.onset_s - 30.0) <= 0.26
    if size is None:
        assert v.size is None
    else:
        theta = {"gain": 1.0 - size, "resistance": 1.0 / size - 1.0, "offset": size}.get(
            kind if location.startswith("motor.") or kind == "offset" else "", size - 1.0)
        assert abs(v.theta - theta) <= 4.0 * v.theta_sigma + v.theta_bias, (v.theta, theta)
        assert v.size == pytest.approx(size, rel=0.25)      # and the size is near it


@pytest.mark.parametrize("noise", ["none", "default", "field"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_no_alarm_without_a_fault(noise, seed):
    t, U, W, I = _log(None, noise=noise, seed=seed, duration_s=120.0)
    assert motors.isolate(P, t, U, W, I, noise).alarm_s is None


@pytest.mark.parametrize("noise", ["default", "field"])
def test_no_alarm_while_the_wheels_creep_or_stand_still(noise):
    """A wheel creeping a count at a time carries the quantisation in both the residual and the
    regressors (errors in variables), one at rest none: neither may look like a fault."""
    t, U, W, I = _log(None, noise=noise, duration_s=120.0, creep_s=40.0)
    assert np.any(W[t > 40.0] != 0) and np.all(W[t > 90.5] == 0)
    assert motors.isolate(P, t, U, W, I, noise).alarm_s is None


@pytest.mark.parametrize("fault", [c[0] for c in CASES])
def test_the_verdict_is_reproduced_by_the_log_cut_at_its_decision(fault):
    """Causal: the verdict reads nothing after ``decided_s``; the log cut just after it gives
    the same verdict (location, kind, onset, size, decision time)."""
    t, U, W, I = _log(fault)
    v = motors.isolate(P, t, U, W, I, "field")
    k = int(round(v.decided_s / DT)) + 1
    c = motors.isolate(P, t[:k], U[:k], W[:k], I[:k], "field")
    assert (c.location, c.kind, c.onset_s, c.size, c.decided_s) == \
        (v.location, v.kind, v.onset_s, v.size, v.decided_s)


def test_the_alarm_threshold_follows_the_budget():
    """The union bound: a smaller budget, a higher threshold; for the design budget's share
    (0.01 / 8 per hour) with 0.25 s blocks (14400 an hour), 80 window lengths and 16
    hypotheses, 2 GLR is a normal's square at two-sided 6.8e-11 per test (z = 6.52)."""
    lam = motors.alarm_threshold(0.01 / 8, DT)
    alpha = 0.01 / 8 / (14400 * 80 * 16)
    assert math.erfc(math.sqrt(2 * lam) / math.sqrt(2)) == pytest.approx(alpha, rel=1e-3)
    assert 6.5 < math.sqrt(2 * lam) < 6.55
    assert motors.alarm_threshold(0.001 / 8, DT) > lam


def test_an_unknown_preset_is_refused():
    t, U, W, I = _log(None, duration_s=10.0)
    with pytest.raises(ValueError, match="unknown sensor preset"):
        motors.isolate(P, t, U, W, I, "fieldish")


def _run(spec: str | None, noise: str, duration: float = 40.0):
    s = scenario.bundled("paper-nominal").replace(
        duration_s=duration, noise=noise, faults=(parse_fault_spec(spec),) if spec else ())
    r = runner.run(s)
    from analytic_model.detect import combined
    cols = output.detector_columns(r)
    thresholds = output.run_thresholds(None, noise)
    return combined(cols, r.t, thresholds, extra=output.detector_extra(r))


@pytest.mark.parametrize("spec, kind", [("motor.rl:gain=0.5@30", "gain"),
                                        ("motor.fr:resistance=2@30", "resistance"),
                                        ("motor.fl:open@30", "open")])
def test_the_combined_detector_names_the_motor_with_field_sensors(spec, kind):
    """On the plant (the serpentine, field sensors): one finding, the motor and its kind, the
    onset within 0.5 s, decided within 2 s of it."""
    d = _run(spec, "field")
    loc = spec.split(":")[0]
    assert [(f["location"], f["kind"]) for f in d["diagnosis"]] == [(loc, kind)]
    f = d["diagnosis"][0]
    assert abs(f["onset_s"] - 30.0) < 0.5 and f["detected_s"] < 32.0
    assert d["alarm"]["raised"] and d["alarm"]["first_s"] >= 30.0


def test_the_combined_detector_stays_quiet_without_a_fault():
    d = _run(None, "field", duration=60.0)
    assert not d["alarm"]["raised"] and d["diagnosis"] == []


def test_a_campaign_spec_takes_motor_faults_with_their_kinds():
    """A ``[[faults]]`` grid names a motor fault's kind (``kind = "open"`` takes no
    magnitudes); the benchmark spec of the held-out measurement expands to its 208 runs, and a
    motor location without a kind is one line naming it."""
    from pathlib import Path

    from mujoco_rover.campaign import spec as spec_mod
    c = spec_mod.load(Path(__file__).parent.parent / "benchmarks/specs/motors-held-out.toml")
    assert len(c.runs) == 208
    kinds = {(r.location, dict(r.fault_options).get("kind"), r.magnitude) for r in c.runs
             if r.location}
    assert kinds == {(f"motor.{w}", k, m) for w in ("fl", "fr", "rl", "rr")
                     for k, m in (("open", None), ("gain", 0.5), ("resistance", 2.0))}
    bad = ('name = "x"\nscenarios = ["paper-nominal"]\nnoise = ["none"]\nseeds = [1]\n'
           '[[faults]]\nlocation = "motor.fl"\nmagnitudes = [0.5]\nonsets_s = [20.0]\n')
    with pytest.raises(spec_mod.SpecError, match="motor.fl needs a kind"):
        spec_mod.from_toml_text(bad)


def _extra(t, U, W, I, noise):
    out = {"u.left": U[:, 0], "u.right": U[:, 1], "noise": noise}
    out.update({f"y.w_{w}": W[:, i] for i, w in enumerate(motors.WHEELS)})
    out.update({f"y.i_{w}": I[:, i] for i, w in enumerate(motors.WHEELS)})
    return out


def _evaluation(findings=(), candidates=(), alarm=31.0):
    from analytic_model.evaluation import Evaluation
    return Evaluation(fired_s={}, thresholds={}, first_alarm_s=alarm, findings=list(findings),
                      candidates=list(candidates))


def test_the_hook_replaces_a_boundary_reading_with_the_motor():
    """A motor verdict is the finding, whatever the table said (here ``input.left``), the alarm
    moves to the currents' where it is earlier, and later findings built on the wrong reading
    go."""
    from analytic_model.evaluation import Finding
    t, U, W, I = _log(("resistance", 2, 2.0))
    ev = _evaluation([Finding("input.left", 49.6, -0.23, 51.85, "r_u.left"),
                      Finding("sensor.x", 60.0, 1.0, 61.0, "r_y.x")],
                     ["motor.fl", "motor.rl"], alarm=51.85)
    motors.refine(ev, _extra(t, U, W, I, "field"), t, P)
    assert [(f.location, f.kind, f.residual) for f in ev.findings] == \
        [("motor.rl", "resistance", "r_i.rl")]
    assert ev.first_alarm_s < 31.0 and ev.candidates == []


def test_silent_currents_clear_the_motors_and_inputs_of_an_unisolated_alarm():
    """No current moved: the motor and input hypotheses leave the candidates (a radius or a
    sensor fault remains); a finding, and a candidate list of motors alone, stay as they are."""
    from analytic_model.evaluation import Finding
    t, U, W, I = _log(None)
    x = _extra(t, U, W, I, "field")
    cand = ["input.left", "sensor.u", "motor.fl", "motor.rl", "wheel.fl", "wheel.rr"]
    ev = motors.refine(_evaluation((), cand), x, t, P)
    assert ev.candidates == ["sensor.u", "wheel.fl", "wheel.rr"] and not ev.findings
    ev = motors.refine(_evaluation((), ["motor.fl", "motor.rl"]), x, t, P)
    assert ev.candidates == ["motor.fl", "motor.rl"]
    f = Finding("input.left", 30.0, -1.0, 30.5, "r_u.left")
    ev = motors.refine(_evaluation([f], ["motor.fl", "motor.rl", "wheel.fl"]), x, t, P)
    assert ev.findings == [f] and ev.candidates == ["motor.fl", "motor.rl", "wheel.fl"]


def test_an_input_verdict_names_the_side_the_table_left_open_or_named_wrong():
    """The currents' input verdict (a -1 V offset on the left from 30 s) names the side where
    the residuals' final verdict is "not isolated" with the side a candidate, or names the
    other side, decided at the later of the two verdicts, a channel's dropout kept beside it;
    where the table names the side already, or its verdict still waits, or the currents' onset
    is outside the span the table dates its alarm's fault in (the onset look-back before it,
    the isolation window after it), or it named a sensor, the table's verdict stands."""
    from analytic_model.evaluation import ISOLATION_WINDOW_S, ONSET_LOOKBACK_S, Finding
    t, U, W, I = _log(("offset", 0, -1.0))
    x = _extra(t, U, W, I, "field")
    v = motors.isolate_extra(x, t, P)
    assert (v.location, v.kind) == ("input.left", "offset") and not v.drivetrain
    cand = ["input.left", "input.right", "sensor.u", "motor.fl"]

    ev = _evaluation((), cand, alarm=30.6)
    ev.decided_s = 50.0 - DT
    motors.refine(ev, x, t, P)
    (f,) = ev.findings
    assert (f.location, f.kind, f.residual[:4]) == ("input.left", "offset", "r_i.")
    assert f.magnitude == pytest.approx(v.size) and f.onset_s == v.onset_s
    assert f.decided_s == ev.decided_s == max(50.0 - DT, v.decided_s) and ev.candidates == []

    wrong = Finding("input.right", 30.1, 0.3, 33.0, "r_u.right", "offset", decided_s=33.6)
    later = Finding("sensor.x", 40.0, 1.0, 41.0, "r_y.x", "offset", decided_s=41.0)
    drop = Finding("sensor.y", 45.0, None, 45.2, "r_y.y", "dropout", decided_s=45.2)
    ev = motors.refine(_evaluation([wrong, later, drop], [], alarm=30.6), x, t, P)
    assert [(g.location, g.decided_s) for g in ev.findings] == \
        [("input.left", max(33.6, v.decided_s)), ("sensor.y", 45.2)]
    ev = _evaluation((), ["motor.fl", "motor.rl", "wheel.fl", "wheel.rl"], alarm=30.6)
    ev.decided_s = 40.0                              # the encoders pointed at the left side
    motors.refine(ev, x, t, P)
    assert [g.location for g in ev.findings] == ["input.left"]
    ev = _evaluation((), ["motor.fr", "motor.rr", "wheel.fr", "wheel.rr"], alarm=30.6)
    ev.decided_s = 40.0                              # ... at the right side: it stands
    motors.refine(ev, x, t, P)
    assert ev.findings == [] and ev.candidates == ["motor.fr", "motor.rr", "wheel.fr", "wheel.rr"]
    ev = _evaluation([drop], cand, alarm=30.6)       # the first alarm not isolated, a dropout
    ev.decided_s = 40.0
    motors.refine(ev, x, t, P)
    assert [g.location for g in ev.findings] == ["input.left", "sensor.y"]

    for finding, alarm, waits in (
            (Finding("input.left", 30.0, -1.05, 33.0, "r_u.left", "offset", decided_s=33.6),
             30.6, None),                                        # the table's side stands
            (Finding("sensor.u", 30.0, 0.2, 33.0, "r_y.u", "offset", decided_s=33.6),
             30.6, None),                                        # a sensor finding stands
            (None, 30.6, 52.0),                                  # the table still waits
            (None, v.onset_s + ONSET_LOOKBACK_S + 0.5, None),    # a later event's alarm
            (None, v.onset_s - ISOLATION_WINDOW_S - 0.5, None)):  # an earlier event's
        ev = _evaluation([] if finding is None else [finding], cand, alarm=alarm)
        ev.waits_s, ev.decided_s = waits, 50.0 - DT
        motors.refine(ev, x, t, P)
        assert ev.findings == ([] if finding is None else [finding])
        assert ev.candidates == cand


@pytest.mark.parametrize("spec, side", [("input.left=-1@10", "input.left"),
                                        ("input.right=1@10", "input.right")])
def test_an_input_fault_on_a_straight_is_named_from_the_currents(spec, side):
    """On a straight the heading loop's differential voltage is inside the turning resistance,
    the yaw is held and ``r_u`` says nothing of a side: the table's verdict is "not isolated",
    and the currents name the side, sized within 1 % (the model's current law is the plant's
    stateless DC motor law with the calibrated resistance and motor constant, so what is left
    is the sense's noise and the encoders' quantisation over the window: measured -1.0002 V and
    +0.9991 V, 0.1 %; 1 % is ten times that), dated within a block (0.25 s) of the onset. The
    onboard stream emits the same finding (and no "not isolated" before it), and the log cut
    at its ``decided_s`` gives it (the causality contract)."""
    from test_causality import check_cut
    s = scenario.Scenario(name="straight", duration_s=40.0, seed=4, noise="default",
                          waypoints=((0.0, 0.0), (40.0, 0.0)), faults=(parse_fault_spec(spec),))
    r = runner.run(s, onboard_stream=True)
    d = check_cut(r)
    (f,) = d["diagnosis"]
    assert (f["location"], f["kind"], f["residual"][:4]) == (side, "offset", "r_i.")
    size = -1.0 if side == "input.left" else 1.0
    assert f["magnitude"] == pytest.approx(size, rel=0.01)
    assert abs(f["onset_s"] - 10.0) <= motors.BLOCK_S
    stream = [e for e in r.onboard_stream.events if e["event"] in ("finding", "not_isolated")]
    assert [(e["event"], e.get("location"), e.get("onset_s"), e.get("magnitude"))
            for e in stream] == [("finding", f["location"], f["onset_s"], f["magnitude"])]
    assert r.onboard_stream.withdrawn == []


@pytest.mark.parametrize("noise", ["default", "field"])
@pytest.mark.parametrize("fault, onset_s", [(None, 30.0)] + [(c[0], 30.0) for c in CASES]
                         + [(("open", 2, None), 5.1), (("offset", 1, 1.0), 5.1)])
def test_the_tick_forms_verdict_is_the_one_pass_verdict(fault, onset_s, noise):
    """The currents' verdict the onboard object takes from its tick form's running sums
    (:meth:`analytic_model.detect.motors.AlarmStream.verdict`) is :func:`~analytic_model.detect.
    motors.isolate`'s on the log so far, every field to the bit (the GLRs, the onset, the
    size), at block ends before, at and after the alarm and the decision, past the windows'
    span, with a fault from the first block on too (the one pass tests the first block's
    one-block window, the tick form from the second block)."""
    t, U, W, I = _log(fault, noise=noise, onset_s=onset_s, duration_s=60.0)
    st = motors.AlarmStream(P, DT, noise)
    seen = 0
    for k in range(len(t)):
        if not st.is_block_end(k):
            continue
        a = k - st.n
        st.block(float(t[k]), U[a:k + 1], W[a:k + 1], I[a:k + 1])
        if st.blocks % 5 and k + st.n < len(t):
            continue
        v = st.verdict(t[:k + 1], U[:k + 1], W[:k + 1], I[:k + 1])
        assert v == motors.isolate(P, t[:k + 1], U[:k + 1], W[:k + 1], I[:k + 1], noise), k
        seen += v.alarm_s is not None
    assert seen == 0 if fault is None else seen > 10      # verdicts with an alarm compared
    with pytest.raises(ValueError, match="blocks fed"):
        st.verdict(t[:-1], U[:-1], W[:-1], I[:-1])


def test_every_hypothesis_at_once_is_one_at_a_time_to_the_bit():
    """:func:`analytic_model.detect.motors._glr_all` (every hypothesis on many windows in one
    array, the isolation's form) gives :func:`~analytic_model.detect.motors._glr`'s floats for
    each hypothesis and window, on running sums with empty windows, zero and negative terms."""
    rng = np.random.default_rng(5)
    H, nb = len(motors.HYPOTHESES), 60
    terms = rng.normal(0.0, 1.0, (H, 3, nb))
    terms[:, 1] = np.abs(terms[:, 1]) * (rng.uniform(size=(H, nb)) > 0.2)   # C >= 0, some 0
    terms[:, 2] = np.abs(terms[:, 2]) * 0.3
    cs = np.concatenate((np.zeros((H, 3, 1)), np.cumsum(terms, axis=2)), axis=2)
    k = rng.integers(0, nb, 200)
    j = np.minimum(k, rng.integers(0, nb, 200))
    g, th, c, d = motors._glr_all(cs, j, k)
    for h in range(H):
        ref = motors._glr(cs, h, j, k)
        for got, want in zip((g[h], th[h], c[h], d[h]), ref):
            assert np.array_equal(got, want), h
