"""The detector interface (issue 20, item 5): ``combined`` is today's diagnosis.json, ``forward``
reads the output residuals only, ``inverse`` the input residuals only, a user's detector loads
from ``module:attr``, and the ROC alarms equal the detectors' own alarms at scaled thresholds."""

from __future__ import annotations

import json
import sys
import textwrap

import numpy as np
import pytest

from analytic_model import calibration
from analytic_model.detect import (DETECTOR_KEYS, METHODS, DetectorError, first_alarm_curve,
                                   load_detector)
from analytic_model.evaluation import INPUT_RESIDUALS, LOCATION_RESIDUAL, POSE_RESIDUALS, VELOCITY_RESIDUALS
from mujoco_rover import output, runner, scenario
from mujoco_rover.campaign.score import ROC_SCALES, score, score_run_folder
from mujoco_rover.cli import main
from mujoco_rover.faults import FaultSpec

def _thresholds(noise: str = "none") -> dict:
    """The shipped CUSUM thresholds of a noise preset (the design is per preset)."""
    return calibration.detector_design(noise)[0]


THRESHOLDS = _thresholds("none")


def _scenario(location: str | None, magnitude: float = 0.0, onset: float = 30.0,
              duration: float = 45.0, noise: str = "none", seed: int = 0):
    faults = (FaultSpec(location, magnitude, onset),) if location else ()
    return scenario.bundled("paper-nominal").replace(duration_s=duration, noise=noise, seed=seed,
                                                     faults=faults)


_RUNS: dict = {}


def _run(*args, **kw) -> runner.RunResult:
    key = (args, tuple(sorted(kw.items())))
    if key not in _RUNS:
        _RUNS[key] = runner.run(_scenario(*args, **kw))
    return _RUNS[key]


def _inputs(r: runner.RunResult):
    return output.detector_columns(r), output.detector_extra(r)


def test_combined_is_the_run_commands_diagnosis(tmp_path):
    """``mujoco-rover run``'s diagnosis.json holds, key for key, what score() keeps as
    ``combined`` for the same scenario (a fault with noise: isolation, onset and size)."""
    out = tmp_path / "run"
    assert main(["run", "paper-input-fault", "--duration", "45", "--noise", "default",
                 "--seed", "3", "--no-plots", "--out", str(out)]) == 0
    on_disk = json.loads((out / "diagnosis.json").read_text(encoding="utf-8"))
    r = runner.run(scenario.bundled("paper-input-fault").replace(duration_s=45.0,
                                                                  noise="default", seed=3))
    sc = score(r)
    assert sc["diagnoses"]["combined"] == {k: on_disk[k] for k in DETECTOR_KEYS}
    assert on_disk["diagnosis"] and on_disk["diagnosis"][0]["location"] == "input.left"
    # diagnosis.json is the combined detector framed (with the channels that stopped reporting,
    # which the detector does not decide): nothing else moved
    assert list(on_disk) == ["schema", "faults_injected", "sensors_stopped", *DETECTOR_KEYS,
                             "genisa", "evaluation", "envelope"]
    assert sc["envelope"] == on_disk["envelope"]     # the same claim, judged the same way
    json.dumps(sc, allow_nan=False)       # the ledger stores it as JSON
    # and from the run folder alone (how a user's detector scores a kept campaign): the CSV's
    # 10 significant digits do not move this run's verdicts
    stored = score_run_folder(out)
    assert stored["diagnoses"] == sc["diagnoses"] and stored["roc"] == sc["roc"]


def test_score_run_folder_judges_with_the_folders_rover(tmp_path):
    # A kept 4WD3 run scored from its folder is judged as its campaign judged it: with the
    # 4WD3's calibration (thresholds, envelope) and its 7 V voltage limit, read from
    # summary.json, not the Jackal's (which the folder would otherwise be scored under).
    out = tmp_path / "run4"
    assert main(["run", "paper-input-fault", "--rover", "4wd3", "--duration", "40", "--noise",
                 "default", "--seed", "5", "--no-plots", "--out", str(out)]) == 0
    on_disk = json.loads((out / "diagnosis.json").read_text(encoding="utf-8"))
    stored = score_run_folder(out)
    assert stored["diagnoses"]["combined"] == {k: on_disk[k] for k in DETECTOR_KEYS}
    from mujoco_rover.rovers import calibration_context
    with calibration_context("4wd3"):
        design, _ = calibration.detector_design("default")
    assert stored["thresholds"] == {n: float(v) for n, v in design.items()}
    assert stored["envelope"] == on_disk["envelope"]


def test_score_run_folder_errors(tmp_path):
    with pytest.raises(ValueError, match="diagnosis.json' is missing"):
        score_run_folder(tmp_path)              # an empty folder: the first required file
    (tmp_path / "diagnosis.json").write_text("{}")
    with pytest.raises(ValueError, match="timeseries.csv' is missing"):
        score_run_folder(tmp_path)
    (tmp_path / "timeseries.csv").write_text("t,r_u.left\n0,0\n")
    with pytest.raises(ValueError, match="lacks the column"):
        score_run_folder(tmp_path)


def _perturbed(columns: dict, names, rng) -> dict:
    """Columns with ``names`` replaced by large steps and noise: anything reading them changes."""
    out = dict(columns)
    n = len(next(iter(columns.values())))
    for name in names:
        scale = 20 * THRESHOLDS[name]
        out[name] = scale * (np.arange(n) > n // 2) + scale * rng.standard_normal(n)
    return out


@pytest.mark.parametrize("method, ignored", [
    ("forward", INPUT_RESIDUALS),
    ("inverse", VELOCITY_RESIDUALS + POSE_RESIDUALS)])
@pytest.mark.parametrize("location, magnitude", [("input.left", -1.0), ("sensor.u", 0.2)])
def test_a_method_ignores_the_residuals_it_does_not_read(method, ignored, location, magnitude):
    r = _run(location, magnitude)
    cols, extra = _inputs(r)
    det = METHODS[method]
    before = det(cols, r.t, THRESHOLDS, extra=extra)
    rng = np.random.default_rng(0)
    bad = _perturbed(cols, ignored, rng)
    # the GENISA flags qualify the input residuals only: forward must not read them either
    # (the context columns, commanded voltages and measured yaw rate, and the noise preset are
    # every method's: the normalisation reads them)
    bad_extra = {k: rng.integers(0, 2, len(v)).astype(float) if k.startswith("genisa.") else v
                 for k, v in extra.items()} if method == "forward" else extra
    assert det(bad, r.t, THRESHOLDS, extra=bad_extra) == before
    assert det.first_alarm_s(bad, r.t, THRESHOLDS, ROC_SCALES, extra=bad_extra) == \
        det.first_alarm_s(cols, r.t, THRESHOLDS, ROC_SCALES, extra=extra)
    # the perturbation is not idle: the combined detector, which reads everything, changes
    assert METHODS["combined"](bad, r.t, THRESHOLDS, extra=bad_extra) != \
        METHODS["combined"](cols, r.t, THRESHOLDS, extra=extra)
    assert set(before["residuals"]) == set(det.monitored)




@pytest.mark.parametrize("location, magnitude, forward_finds, inverse_finds", [
    # forward: the side of an input fault from the signs of r_y.u and r_y.r
    ("input.left", -1.0, "input.left", "input.left"),
    ("input.right", 1.0, "input.right", "input.right"),
    # inverse: a speed-sensor bias moves both input residuals alike (common mode)
    ("sensor.u", 0.2, "sensor.u", "sensor.u"),
    # GENISA is driven by accelerations: a position sensor fault is invisible to it
    ("sensor.x", -1.0, "sensor.x", None),
])
def test_what_each_method_isolates(location, magnitude, forward_finds, inverse_finds):
    r = _run(location, magnitude)
    cols, extra = _inputs(r)
    for method, expect in (("forward", forward_finds), ("inverse", inverse_finds)):
        d = METHODS[method](cols, r.t, THRESHOLDS, extra=extra)
        if expect is None:
            assert not d["alarm"]["raised"] and d["diagnosis"] == [], (method, d)
            continue
        assert [f["location"] for f in d["diagnosis"]] == [expect], (method, d)
        f = d["diagnosis"][0]
        assert abs(f["onset_s"] - 30.0) <= 0.5, (method, f)     # the issue 3's 0.5 s
        if f["residual"] == LOCATION_RESIDUAL[expect]:
            # sized from the fault's own residual: the 10 % of tests/test_fdi.py
            assert abs(f["magnitude"] - magnitude) <= 0.1 * abs(magnitude), (method, f)
        else:
            # sized across domains through the calibrated model's linear steady-state gain
            # (module docstring of detectors.py); measured: -1.022 V, 0.958 V, 0.192 m/s
            assert abs(f["magnitude"] - magnitude) <= 0.2 * abs(magnitude), (method, f)


def test_roc_alarms_are_the_detectors_own_at_scaled_thresholds():
    """The one-pass ROC alarm equals calling each detector with every threshold scaled (a noisy
    fault-free run, whose alarms come and go with the scale, and a faulty one)."""
    lowest = {}
    for r in (_run(None, noise="default", seed=5, duration=60.0), _run("input.left", -0.6)):
        cols, extra = _inputs(r)
        for name, det in METHODS.items():
            th = _thresholds(r.scenario.noise)
            fast = first_alarm_curve(det, cols, r.t, th, ROC_SCALES, extra=extra)
            slow = first_alarm_curve(lambda c, t, th, *, extra=None: det(c, t, th, extra=extra),
                                     cols, r.t, th, ROC_SCALES, extra=extra)
            assert fast == slow, name
            alarms = [a for a in fast if a is not None]
            assert alarms == sorted(alarms)    # a lower threshold never alarms later
            if r.scenario.faults:
                lowest[name] = fast
    # not a comparison of constants: a CUSUM takes longer to reach a higher threshold, so the
    # faulty run's alarm moves with the scale (the noisy fault-free run stays quiet down to half
    # the designed thresholds: measured, the design has margin)
    assert len(set(lowest["combined"])) > 1, lowest["combined"]


@pytest.mark.parametrize("method", list(METHODS))
def test_statistics_are_what_each_detector_decided_on(method):
    """Issue 30: ``statistics()`` returns, per residual a built-in reads, the statistic it
    tested and its threshold: it fires (first tick beyond the line) at the result's
    ``fired_s``, the first watch alarms at the first of them, and its running maximum is the
    campaign's one-pass alarm envelope (``alarm_envelopes``), so the figures, the ROC and the
    verdict read one series. A noisy input fault (an alarm) and a noisy fault-free run."""
    from analytic_model.detect.detectors import alarm_envelopes, json_time
    det = METHODS[method]
    for r in (_run("input.left", -0.6, noise="default", seed=2),
              _run(None, noise="default", seed=5, duration=60.0)):
        cols, extra = _inputs(r)
        th = _thresholds(r.scenario.noise)
        res = det(cols, r.t, th, extra=extra)
        stages = det.statistics(cols, r.t, th, extra=extra)
        first = stages[0]
        assert set(first.statistics) == set(res["residuals"]) == set(det.monitored)
        env = alarm_envelopes(cols, r.t, det.monitored, extra=extra)
        for n, st in first.statistics.items():
            assert st.kind == "cusum" and st.threshold == th[n] and (st.value >= 0).all()
            np.testing.assert_array_equal(st.value, np.maximum(st.upper, st.lower))
            over = np.flatnonzero(st.over())
            assert json_time(r.t[over[0]] if len(over) else None) == res["residuals"][n]["fired_s"]
            assert json_time(st.fired_s) == res["residuals"][n]["fired_s"], (method, n)
            np.testing.assert_array_equal(np.maximum.accumulate(st.value), env[n])
            assert not st.value[:st.start_k].any()      # nothing tested in the warm-up
        fired = [s.fired_s for s in first.statistics.values() if s.fired_s is not None]
        assert json_time(first.alarm_s) == res["alarm"]["first_s"]
        assert first.alarm_s == (min(fired) if fired else None)
        assert len(stages) == 1 + len(res["isolation"]["later"])
        if r.scenario.faults:
            assert fired, method                         # the checks above are not empty


def thresholds_r_y_x_is_50() -> bool:
    """The tiny detector's 0.10 m needs the shipped r_y.x threshold at its floor (50)."""
    from analytic_model.design import MIN_THRESHOLD
    return THRESHOLDS["r_y.x"] == MIN_THRESHOLD


def test_user_detector_loads_and_scores(tmp_path, monkeypatch):
    (tmp_path / "tiny_threshold_detector.py").write_text(textwrap.dedent('''
        import numpy as np
        def detect(columns, t, thresholds, *, extra=None):
            """Alarm when |r_y.x| first exceeds 2 mm per unit of its CUSUM threshold (the
            shipped 50 spread-ticks: 0.10 m; no smoothing, no isolation)."""
            over = np.flatnonzero(np.abs(columns["r_y.x"]) > 0.002 * thresholds["r_y.x"])
            first = float(t[over[0]]) if len(over) else None
            return {"alarm": {"raised": first is not None, "first_s": first},
                    "diagnosis": [], "signature": ["r_y.x"] if first is not None else [],
                    "isolation": {"isolated": first is None, "candidates": []},
                    "residuals": {}}
        '''), encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    mine = load_detector("tiny_threshold_detector:detect")
    r = _run("sensor.x", -1.0)
    sc = score(r, {**METHODS, "mine": mine})
    assert set(sc["diagnoses"]) == {"forward", "inverse", "combined", "mine"}
    first = sc["diagnoses"]["mine"]["alarm"]["first_s"]
    assert thresholds_r_y_x_is_50() and 30.0 <= first < 30.1   # a 1 m step against 0.10 m
    # its ROC comes from calling it per scale: a higher threshold never alarms earlier
    roc = sc["roc"]["mine"]["first_alarm_s"]
    assert roc[ROC_SCALES.index(1.0)] == first and roc == sorted(roc)
    assert load_detector("analytic_model.detect:forward") is METHODS["forward"]
    assert load_detector("analytic_model.detect.detectors:METHODS.get") is not None


@pytest.mark.parametrize("target, expect", [
    ("nocolon", "expected MODULE:ATTR"),
    (":attr", "expected MODULE:ATTR"),
    ("mod:", "expected MODULE:ATTR"),
    ("no_such_module_xyz:det", "cannot import 'no_such_module_xyz' (ModuleNotFoundError"),
    ("analytic_model.detect:nothing_here", "has no attribute 'nothing_here'"),
    ("analytic_model.detect:DETECTOR_KEYS", "is not callable"),
    ("broken_user_module:det", "cannot import 'broken_user_module' (ZeroDivisionError"),
])
def test_load_detector_errors_are_one_line(target, expect, tmp_path, monkeypatch):
    (tmp_path / "broken_user_module.py").write_text("x = 1 / 0\n", encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(DetectorError) as e:
        load_detector(target)
    msg = str(e.value)
    assert expect in msg and "\n" not in msg, msg


def test_score_peaks_give_the_roc():
    """For the built-ins the residual peaks alone classify a run at any threshold scale ``c``:
    an alarm before the onset iff some residual's persistent level before it exceeds
    ``c x threshold``, a detection iff none does and some whole-run level does. Checked on a
    noisy run, a clean one, and the clean one scored as if its fault began 10 s after it did
    (the CUSUM design leaves no noisy run alarming early even at half its thresholds, so the
    early case is made by the declared onset: its alarms all come before it)."""
    from mujoco_rover.campaign.score import score_columns
    seen = set()
    clean = _run("input.left", -1.0)
    late_onset = score_columns(output.detector_columns(clean), clean.t,
                               extra=output.detector_extra(clean), onsets=[40.0])
    for r, onset, sc in ((_run("sensor.y", 0.5, onset=40.0, duration=60.0, noise="default",
                                seed=5), 40.0, None), (clean, 30.0, None),
                         (clean, 40.0, late_onset)):
        sc = score(r) if sc is None else sc
        pk = sc["peaks"]
        th = _thresholds(r.scenario.noise)
        for name, det in METHODS.items():
            for c, first in zip(ROC_SCALES, sc["roc"][name]["first_alarm_s"]):
                early = any(pk[n]["before_onset"] is not None
                            and pk[n]["before_onset"] > c * th[n] for n in det.monitored)
                late = any(pk[n]["whole_run"] is not None
                           and pk[n]["whole_run"] > c * th[n] for n in det.monitored)
                assert (first is not None and first < onset) == early, (name, c, first)
                assert (first is not None and first >= onset) == (late and not early), \
                    (name, c, first)
                seen.add("early" if early else "detected" if late else "quiet")
    assert seen == {"early", "detected", "quiet"}       # every case occurred


def test_the_documented_user_detector(tmp_path, monkeypatch):
    """docs/detectors.md's example detector, copied from the page, loads and scores a run."""
    import re
    from pathlib import Path
    doc = (Path(__file__).resolve().parent.parent / "docs" / "detectors.md").read_text(
        encoding="utf-8")
    code = re.search(r"<!-- example: my_detector.py -->\n```python\n(.*?)```", doc, re.S).group(1)
    (tmp_path / "my_detector.py").write_text(code, encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "my_detector", raising=False)   # this page's, not a cached one
    mine = load_detector("my_detector:detect")
    r = _run("sensor.x", -1.0)
    sc = score(r, {**METHODS, "detect": mine})
    json.dumps(sc, allow_nan=False)
    d = sc["diagnoses"]["detect"]
    assert [f["location"] for f in d["diagnosis"]] == ["sensor.x"], d
    # the 2 s mean of a -1 m step passes the 0.10 m threshold a tenth of a window (0.2 s) after it
    assert 30.0 <= d["alarm"]["first_s"] <= 30.0 + 2.0
    assert sc["roc"]["detect"]["first_alarm_s"][ROC_SCALES.index(1.0)] == d["alarm"]["first_s"]
