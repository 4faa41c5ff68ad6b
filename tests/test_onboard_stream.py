"""Issue 30, "Causal and streaming": the onboard object fed one tick at a time
(:class:`analytic_model.onboard.OnboardDiagnosis`) gives the one-pass form's verdict
(``mujoco_rover.output.diagnose``, what ``diagnosis.json`` holds).

One parametrised matrix, sensor presets x fault groups (input, velocity sensor, pose sensor,
motor) and a dropout per preset: the same first alarm and the same first firing per residual
(the tick-form CUSUM against the one-pass one), each finding the one-pass form decided before
the log's end emitted while the log was fed, with the same location, kind, onset, size and
``decided_s``, after its ``decided_s`` and within the cadence of it; at the end the same
findings and the same "not isolated" candidates. And what the object has said never changes
when ticks are appended.

The tick form's residuals are :class:`analytic_model.onboard.OnboardFDI`'s, the one-pass
form's :func:`analytic_model.batch.fdi_columns`' (equal to GENISA's tolerance,
tests/test_batch.py, except at the steps GENISA did not converge on, where each solver stopped
elsewhere): the tick-form CUSUM is compared with the one-pass one on the object's own residuals
(every residual's first firing), the verdict with ``diagnosis.json``'s; the findings' sizes as
``diagnosis.json`` writes them (six decimals), which GENISA's tolerance does not reach.

Runs: onset 6 s, 27.5 s long: the 5 s warm-up, the onset, and the 20 s the wheel encoders are
read after it (analytic_model.wheels.WINDOW_S), so that the residuals' verdicts are decided, and
emitted, before the log ends (about 2 s a case: 0.5 s of physics, 2750 ticks of the object).
"""

from __future__ import annotations

import pytest

from analytic_model.detect import combined, motors
from analytic_model.onboard import CADENCE_S
from mujoco_rover import output, runner, scenario
from mujoco_rover.faults import parse_fault_spec

ONSET_S = 6.0
DURATION_S = 27.5
GROUPS = {"input": "input.left=-1", "velocity": "sensor.r=0.1", "pose": "sensor.x=1",
          "motor": "motor.rr:gain=0.5"}
PRESETS = ("none", "default", "field")
CASES = ([(p, f"{GROUPS[g]}@{ONSET_S:g}") for p in PRESETS for g in GROUPS]
         + [(p, f"sensor.psi:dropout@{ONSET_S:g}") for p in PRESETS]
         # a latch decided from the reading: emitted when decided, not at the table's wait
         + [(p, f"sensor.{c}:stuck@{ONSET_S:g}") for p in PRESETS for c in ("psi", "y")])
KEYS = ("location", "kind", "onset_s", "magnitude", "detected_s", "decided_s", "residual")


def _run(noise: str, spec: str) -> runner.RunResult:
    s = scenario.bundled("paper-nominal").replace(
        duration_s=DURATION_S, noise=noise, seed=11, faults=(parse_fault_spec(spec),))
    return runner.run(s)


class _Watch:
    """Holds, tick by tick, that what the object said never changes: the findings are a list
    that only grows, an alarm once raised stays, and its time moves only earlier, once, with
    the currents' drivetrain verdict (``source: currents``)."""

    def __init__(self):
        self.findings: list[dict] = []
        self.alarm_s = None
        self.revised = 0

    def __call__(self, k, od, events):
        d = od.diagnosis()
        assert d["diagnosis"][:len(self.findings)] == self.findings, (k, d["diagnosis"])
        self.findings = list(d["diagnosis"])
        a = d["alarm"]
        if self.alarm_s is not None:
            assert a["raised"]
            if a["first_s"] != self.alarm_s:
                assert a["first_s"] < self.alarm_s
                assert any(e["event"] == "alarm" and e.get("source") == "currents"
                           for e in events), events
                self.revised += 1
        if a["raised"]:
            self.alarm_s = a["first_s"]


@pytest.mark.parametrize("noise,spec", CASES)
def test_tick_form_gives_the_one_pass_verdict(noise, spec):
    r = _run(noise, spec)
    d = output.diagnose(r)
    watch = _Watch()
    od = output.replay_onboard(r, on_tick=watch, close=False)
    live = od.diagnosis()
    t_end = float(r.t[-1])
    assert watch.revised <= 1
    # the alarm and each residual's first firing: the tick-form CUSUM is the one-pass one on
    # the same residuals (the object's log) ...
    own = combined(*od.log()[:2], od.settings.thresholds, extra=od.log()[2])
    for n, v in own["residuals"].items():
        assert live["residuals"][n]["fired_s"] == v["fired_s"], (n, live["residuals"][n], v)
    # the currents' alarm test in tick form is the one-pass one on the same log
    v = motors.isolate_extra(od.log()[2], od.log()[1], od.params)
    assert od.currents_alarm_s == (v.alarm_s if v is not None else None)
    if "motor." in spec:
        assert od.currents_alarm_s is not None
    # ... and the alarm is diagnosis.json's (a residual's later firing may differ there at the
    # steps GENISA did not converge on, where the two residual generators stop apart)
    assert live["alarm"]["raised"] == d["alarm"]["raised"] == own["alarm"]["raised"]
    assert live["alarm"]["first_s"] == d["alarm"]["first_s"], (live["alarm"], d["alarm"])
    # the findings decided before the log's end were emitted as they were decided
    emitted = {e["location"]: e for e in od.events if e["event"] == "finding"}
    for f in d["diagnosis"]:
        if f["decided_s"] < t_end - CADENCE_S:
            e = emitted.get(f["location"])
            assert e is not None, (f, od.events)
            assert {k: e[k] for k in KEYS} == {k: f[k] for k in KEYS}, (e, f)
            # emitted after the tick it read last, within the cadence (float ticks: 1e-9 s)
            assert f["decided_s"] < e["t_s"] <= f["decided_s"] + CADENCE_S + 1e-9, e
    assert not od.withdrawn, od.withdrawn
    # at the end, the one-pass verdict on the whole log
    od.close()
    fin = od.diagnosis()
    assert [{k: x[k] for k in KEYS} for x in fin["diagnosis"]] == \
        [{k: x[k] for k in KEYS} for x in d["diagnosis"]]
    assert fin["isolation"]["candidates"] == d["isolation"]["candidates"]
    assert fin["alarm"]["first_s"] == d["alarm"]["first_s"]
    assert [x for x in od.diagnosis()["diagnosis"][:len(watch.findings)]] == watch.findings
    if "dropout" in spec:
        # no silent failures: the dropout's alarm and finding within 0.5 s of the onset
        assert ONSET_S <= live["alarm"]["first_s"] <= ONSET_S + 0.5
        e = [x for x in od.events if x["event"] == "finding" and x["kind"] == "dropout"]
        assert e and e[0]["location"] == "sensor.psi" and e[0]["t_s"] <= ONSET_S + 0.5, od.events


def test_a_later_fault_is_streamed_as_it_is_decided():
    """Two faults 10 s apart: the later one's finding (from the watch of the residuals the
    first one's row holds at 0, which the object keeps in tick form between evaluations) is
    emitted within the cadence too, and the verdict is diagnosis.json's."""
    s = scenario.bundled("paper-nominal").replace(
        duration_s=40.0, noise="default", seed=11,
        faults=tuple(parse_fault_spec(x) for x in ("input.left=-1@6", "sensor.x=1@16")))
    r = runner.run(s)
    d = output.diagnose(r)
    assert [f["location"] for f in d["diagnosis"]] == ["input.left", "sensor.x"]
    od = output.replay_onboard(r, close=False)
    emitted = [e for e in od.events if e["event"] == "finding"]
    assert [{k: e[k] for k in KEYS} for e in emitted] == \
        [{k: f[k] for k in KEYS} for f in d["diagnosis"]]
    for e in emitted:
        assert e["decided_s"] < e["t_s"] <= e["decided_s"] + CADENCE_S + 1e-9, e
    od.close()
    assert output.stream_mismatch(od, d) is None and not od.withdrawn


def test_a_verdict_never_changes_when_ticks_are_appended():
    """The object fed the log up to a tick says there what the object fed the whole log said
    at that tick: nothing it holds was read from a later tick."""
    r = _run("default", f"motor.fl:open@{ONSET_S:g}")
    snaps = {}
    cut_k = int(round(8.0 / r.scenario.control_period_s))

    def keep(k, od, events):
        if k == cut_k:
            snaps["full"] = (od.diagnosis(), list(od.events))

    full = output.replay_onboard(r, on_tick=keep, close=False)
    part = output.replay_onboard(r, until_s=float(r.t[cut_k]), close=False)
    assert part.diagnosis() == snaps["full"][0]
    assert part.events == snaps["full"][1]
    assert any(e["event"] == "finding" for e in part.events), part.events   # one was decided
    assert full.events[:len(part.events)] == part.events


def test_bad_ticks_fail_with_one_line():
    r = _run("none", f"sensor.u=0.2@{ONSET_S:g}")
    od = output.onboard_diagnosis(r)
    od.step(r.y[0], r.u[0], 0.0)
    with pytest.raises(ValueError, match="expected"):
        od.step(r.y[1], r.u[1], 0.5)          # not one control period after the last
    with pytest.raises(ValueError, match="y must hold 6 values"):
        od.step(r.y[1][:5], r.u[1], float(r.t[1]))
    with pytest.raises(ValueError, match="together"):
        od.step(r.y[1], r.u[1], float(r.t[1]), wheel_speed=r.y_aux[1, 2:])
    od2 = output.onboard_diagnosis(r)
    od2.step(r.y[0], r.u[0], 0.0)
    od2.step(r.y[1], r.u[1], float(r.t[1]))
    od2.close()
    with pytest.raises(ValueError, match="closed"):
        od2.step(r.y[2], r.u[2], float(r.t[2]))


def test_run_onboard_stream_checks_its_verdict(tmp_path, capsys):
    """``mujoco-rover run --onboard-stream``: the object inside the control loop, its events
    printed, its verdict checked against diagnosis.json (and the check can fail)."""
    import json

    from mujoco_rover import cli
    out = tmp_path / "run"
    rc = cli.main(["run", "paper-nominal", "--fault", "motor.fl:open@6", "--duration", "9",
                   "--noise", "default", "--no-plots", "--out", str(out), "--onboard-stream"])
    text = capsys.readouterr().out
    assert rc == 0, text
    assert "onboard stream 6.99 s: finding" in text and '"motor.fl"' in text, text
    assert "its verdict is diagnosis.json's" in text
    d = json.loads((out / "diagnosis.json").read_text())
    assert [f["location"] for f in d["diagnosis"]] == ["motor.fl"]
    r = _run("default", f"motor.fl:open@{ONSET_S:g}")
    od = output.replay_onboard(r)
    right = output.diagnose(r)
    assert output.stream_mismatch(od, right) is None
    wrong = json.loads(json.dumps(right))
    wrong["diagnosis"][0]["onset_s"] += 0.01
    assert "findings" in output.stream_mismatch(od, wrong)
    wrong = json.loads(json.dumps(right))
    wrong["alarm"]["first_s"] += 0.01
    assert "alarm" in output.stream_mismatch(od, wrong)
