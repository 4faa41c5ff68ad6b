"""The residual figures show the detector's decision (issue 19, item 2): ``plots.plot_detector``
draws, for every monitored residual, the detector's smoothed trace, the +-threshold, the
injected onset, the alarm instant, and marks the residuals that fired. Checked from the artists
the figure-building code drew (``DetectorAxis``), not by comparing images.

The runs are short (12 s, the paper's input fault moved to 4 s), about 2 s each.
"""

from __future__ import annotations

import numpy as np
import pytest

from analytic_model import calibration, evaluation
from mujoco_rover import output, paper, plots, runner, scenario
from mujoco_rover.faults import FaultSpec

ONSET_S = 4.0


def _run(faults) -> runner.RunResult:
    sc = scenario.bundled("paper-input-fault").replace(duration_s=12.0, faults=tuple(faults))
    return runner.run(sc)


@pytest.fixture(scope="module")
def input_fault():
    r = _run([FaultSpec("input.left", -1.0, ONSET_S)])
    return r, output.diagnose(r)


@pytest.fixture(scope="module")
def fault_free():
    r = _run([])
    return r, output.diagnose(r)


def test_every_residual_is_drawn_with_its_threshold_onset_alarm_and_firing(input_fault, tmp_path):
    r, diag = input_fault
    path = tmp_path / "detector.png"
    drawn = plots.plot_detector(r, diag, path)
    assert path.stat().st_size > 10_000          # a real PNG (measured ~150 kB)
    # Every monitored residual has its axes, so the one that raised the alarm is always there.
    assert set(drawn) == set(evaluation.RESIDUALS)
    alarm = diag["alarm"]["first_s"]
    assert diag["alarm"]["raised"] and ONSET_S < alarm < ONSET_S + 3.0, alarm
    # This run's alarm comes from a velocity residual, which the paper's Fig. 7 (x, y) lacks.
    raised = [n for n, v in diag["residuals"].items() if v["fired_s"] == alarm]
    assert raised and all(n not in ("r_y.x", "r_y.y") for n in raised), raised
    smooth = evaluation.smoothed({n: r.extra[n] for n in evaluation.RESIDUALS}, r.scenario.control_period_s)
    dt = r.scenario.control_period_s
    for n, ax in drawn.items():
        th = diag["residuals"][n]["level"]   # the band in the residual's unit (CUSUM: spread-ticks)
        # the trace is the detector's own smoothed one, the band its threshold
        np.testing.assert_array_equal(ax.smoothed, smooth[n])
        assert ax.threshold_lines == (-th, th)
        assert ax.onset_lines == (ONSET_S,)
        assert ax.alarm_line == alarm
        fired = diag["residuals"][n]["fired_s"]
        assert ax.fired_s == fired, n
        if fired is not None:
            # the marker sits on the smoothed trace; a CUSUM grows only while the normalised
            # residual is beyond its drift, so where it fired the trace is beyond the drift
            # (the pose residuals are drawn as recorded, the detector reads them bounded)
            k = int(round(fired / dt))
            assert ax.fired_value == smooth[n][k], (n, ax)
            if n not in evaluation.POSE_RESIDUALS:
                th_, norm = calibration.detector_design(r.scenario.noise)
                ctx = evaluation.context_index(output.detector_extra(r), len(r.t), dt)
                z = norm.normalise(n, smooth[n], ctx)
                assert abs(z[k]) > norm.drift(n, ctx)[k], (n, z[k])
    for n in raised:
        assert drawn[n].fired_s == alarm
    # The run fires several residuals (input, velocity): each is marked, the others are not.
    assert sum(ax.fired_s is not None for ax in drawn.values()) >= 2


def test_fault_free_run_draws_no_alarm_and_no_firing(fault_free):
    r, diag = fault_free
    assert not diag["alarm"]["raised"]
    drawn = plots.plot_detector(r, diag, None)
    assert set(drawn) == set(evaluation.RESIDUALS)
    for n, ax in drawn.items():
        assert ax.alarm_line is None and ax.fired_s is None and ax.onset_lines == ()
        th = diag["residuals"][n]["level"]   # the band in the residual's unit (CUSUM: spread-ticks)
        assert ax.threshold_lines == (-th, th)


def test_run_and_paper_folders_list_the_detector_figure(input_fault, tmp_path):
    r, diag = input_fault
    names = plots.write_figures(r, tmp_path, diag)
    assert "detector.png" in names
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(names)
    # output's replace-safety list allows every figure a run writes ...
    assert set(names) <= output.RUN_FILES
    # ... and a paper folder's list holds one detector figure per run, next to the paper's
    assert set(paper.DETECTOR_FIGURES) == set(paper.SCENARIOS)
    assert set(paper.DETECTOR_FIGURES.values()) <= set(paper.PAPER_FIGURES)
    assert len(set(paper.PAPER_FIGURES)) == len(paper.PAPER_FIGURES)


@pytest.mark.slow
def test_paper_input_fault_alarm_residual_is_in_its_detector_figure(paper_runs):
    """The paper's input fault raises the alarm from a residual its Fig. 7 (x, y) lacks; the
    detector's figure beside it draws and marks it."""
    r = paper_runs("paper-input-fault")
    diag = output.diagnose(r)
    alarm = diag["alarm"]["first_s"]
    raised = [n for n, v in diag["residuals"].items() if v["fired_s"] == alarm]
    assert raised and not set(raised) & {"r_y.x", "r_y.y"}, raised
    drawn = plots.plot_detector(r, diag, None)
    for n in raised:
        assert drawn[n].fired_s == alarm and drawn[n].alarm_line == alarm


@pytest.mark.parametrize("which", ["output", "input"])
def test_paper_residual_figures_carry_the_detector_view(input_fault, tmp_path, which):
    """The run's (and the paper's Fig. 7/9) residual figures keep their own panels and show,
    beside each, the detector's view: the smoothed trace, +-threshold, onset, alarm, fired
    marker; the residual that raised the alarm is always there, even where the figure's own
    channels (Fig. 7: x and y) lack it, and so are the others of the figure's family that fired."""
    r, diag = input_fault
    path = tmp_path / f"{which}.png"
    if which == "output":
        drawn = plots.plot_output_residuals(r, path, channels=("x", "y"), diagnosis=diag)
        own, family = {"r_y.x", "r_y.y"}, "r_y."
    else:
        drawn = plots.plot_input_residuals(r, path, ylim=(-2.5, 2.5), diagnosis=diag)
        own, family = {"r_u.left", "r_u.right"}, "r_u."
    assert path.stat().st_size > 10_000
    alarm = diag["alarm"]["first_s"]
    raised = {n for n, v in diag["residuals"].items() if v["fired_s"] == alarm}
    fired_here = {n for n, v in diag["residuals"].items()
                  if v["fired_s"] is not None and n.startswith(family)}
    assert set(drawn) == own | raised | fired_here, set(drawn)
    # with the CUSUM design the input fault alarms first on r_u.left, an input panel: only the
    # output figure (x, y) has to add the alarm residual to its own panels
    if which == "output":
        assert raised - own, "this run's alarm residual is not among the figure's own panels"
    assert raised <= set(drawn)
    smooth = evaluation.smoothed({n: r.extra[n] for n in evaluation.RESIDUALS},
                                 r.scenario.control_period_s)
    for n, ax in drawn.items():
        th = diag["residuals"][n]["level"]   # the band in the residual's unit (CUSUM: spread-ticks)
        np.testing.assert_array_equal(ax.smoothed, smooth[n])
        assert ax.threshold_lines == (-th, th) and ax.onset_lines == (ONSET_S,)
        assert ax.alarm_line == alarm and ax.fired_s == diag["residuals"][n]["fired_s"], n


def test_residual_figures_without_a_diagnosis_draw_the_paper_panels_only(input_fault, tmp_path):
    r, _ = input_fault
    assert plots.plot_output_residuals(r, tmp_path / "o.png") == {}
    assert plots.plot_input_residuals(r, tmp_path / "i.png") == {}
    assert (tmp_path / "o.png").stat().st_size > 10_000
