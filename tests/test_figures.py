"""The residual figures show the detector's decision (issue 19, item 2; issue 30): ``plots.
plot_detector`` draws, for every monitored residual, the residual in its unit (the detector's
input signal) above the statistic the detector tests, in its unit, against its threshold line,
the injected onset, the alarm instant, and marks where each residual fired. Checked from the
artists the figure-building code drew (``DetectorAxis``), not by comparing images.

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
    dt = r.scenario.control_period_s
    extra = output.detector_extra(r)
    signal = evaluation.detection_signals(output.detector_columns(r), dt, extra=extra)
    _, norm = calibration.detector_design(r.scenario.noise)
    ctx = evaluation.context_index(extra, len(r.t), dt)
    for n, ax in drawn.items():
        th = diag["residuals"][n]["threshold"]      # the CUSUM's, in spread-ticks
        # above, the detector's input signal in the residual's unit; below, one line: the
        # threshold of the statistic (the larger of the CUSUM's sides, never negative)
        np.testing.assert_array_equal(ax.smoothed, signal[n])
        assert ax.unit == "spread-ticks" and ax.threshold_lines == (th,)
        assert ax.statistic.min() >= 0.0
        assert ax.onset_lines == (ONSET_S,)
        assert ax.alarm_line == alarm
        fired = diag["residuals"][n]["fired_s"]
        assert ax.fired_s == fired, n
        if fired is not None:
            # the marker sits on the statistic, beyond the line; a CUSUM grows only while the
            # normalised signal is beyond its drift, so where it fired the signal drawn above
            # is beyond the drift
            k = int(round(fired / dt))
            assert ax.fired_value == ax.statistic[k] > th, (n, ax.fired_value)
            # the solid trace ends where it fired, the faint rest goes on from there
            assert len(ax.statistic) == k + 1 and ax.after is not None
            assert ax.after[0] == ax.statistic[-1] and len(ax.after) == len(r.t) - k
            z = norm.normalise(n, signal[n], ctx)
            assert abs(z[k]) > norm.drift(n, ctx)[k], (n, z[k])
        else:
            assert len(ax.statistic) == len(r.t) and ax.after is None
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
        assert ax.threshold_lines == (diag["residuals"][n]["threshold"],)
        assert (ax.statistic <= diag["residuals"][n]["threshold"]).all()


def _first_crossing(ax: plots.DetectorAxis) -> float | None:
    """Where the drawn statistic first passes the drawn threshold line (the CUSUM fires where
    it is greater), s, read from the artists' data alone."""
    (th,) = ax.threshold_lines
    over = np.flatnonzero(ax.statistic > th)
    return None if not len(over) else round(float(ax.statistic_t[over[0]]), 9)


#: Issue 30's cases, with the default sensors: an input fault, a sensor fault, a fault-free run,
#: a later fault after a first finding (the later watch's statistic), a sensor that stops.
DEFAULT_CASES = {"input": ["input.left=-1@4"], "sensor": ["sensor.x=-1@6"], "free": [],
                 "two": ["input.left=-1@4", "sensor.x=-1@11"], "dropout": ["sensor.y:dropout@7"]}


@pytest.fixture(scope="module")
def default_runs():
    from mujoco_rover.faults import parse_fault_spec
    cache = {}

    def get(case):
        if case not in cache:
            sc = scenario.bundled("paper-input-fault").replace(
                duration_s=16.0, noise="default",
                faults=tuple(parse_fault_spec(x) for x in DEFAULT_CASES[case]))
            r = runner.run(sc)
            cache[case] = (r, output.diagnose(r))
        return cache[case]
    return get




@pytest.mark.parametrize("case", list(DEFAULT_CASES))
def test_drawn_statistic_crosses_its_line_first_where_the_residual_fired(default_runs, case):
    """What a reader sees: in every detector panel the statistic drawn crosses its threshold
    line first exactly at the residual's ``fired_s`` in diagnosis.json, and nowhere before; a
    panel of a residual that never fired stays under it. A later watch's statistic (after a
    finding) first crosses at that later alarm; a channel that stopped reaches its dropout
    line where the alarm was raised."""
    r, diag = default_runs(case)
    drawn = plots.plot_detector(r, diag, None)
    assert set(drawn) == set(evaluation.RESIDUALS)
    for n, ax in drawn.items():
        fired = diag["residuals"][n]["fired_s"]
        assert _first_crossing(ax) == fired, (case, n, _first_crossing(ax), fired)
        if fired is not None:
            assert ax.fired_s == fired
    fired_any = [v["fired_s"] for v in diag["residuals"].values() if v["fired_s"] is not None]
    if case == "free":
        assert not diag["alarm"]["raised"] and not fired_any
    later = diag["isolation"]["later"]
    if case == "two":
        # the later watch: its statistics start after the first finding, and the first of
        # them to cross its line does so at the later alarm
        assert later and later[0]["alarm_s"] is not None
        th = {n: diag["residuals"][n]["threshold"] for n in later[0]["watched"]}
        firsts = []
        for n in later[0]["watched"]:
            ((x, y),) = drawn[n].later
            over = np.flatnonzero(y > th[n])
            if len(over):
                firsts.append(round(float(x[over[0]]), 9))
        assert min(firsts) == later[0]["alarm_s"], (firsts, later)
    else:
        assert all(not ax.later for ax in drawn.values()) == (not later)
    if case == "dropout":
        (f,) = [f for f in diag["diagnosis"] if f["kind"] == "dropout"]
        ax = drawn[f["residual"]]
        x, y, line, dropped = ax.missing
        k = int(np.flatnonzero(y >= line)[0])
        assert round(float(x[k]), 9) == dropped == f["detected_s"] == diag["alarm"]["first_s"]
    else:
        assert all(ax.missing is None for ax in drawn.values())
    if case in ("input", "sensor"):
        assert diag["alarm"]["raised"] and fired_any     # the check above is not empty


def test_a_diagnosis_of_another_run_is_refused(default_runs):
    """A figure never draws a decision other than the one recorded: a diagnosis.json whose
    firing times the run's statistics do not reproduce is one clear error."""
    r, _ = default_runs("free")
    _, diag = default_runs("input")
    with pytest.raises(plots.DiagnosisMismatch, match="fired at .* not this run's"):
        plots.plot_detector(r, diag, None)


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
    signal = evaluation.detection_signals(output.detector_columns(r), r.scenario.control_period_s,
                                          extra=output.detector_extra(r))
    for n, ax in drawn.items():
        th = diag["residuals"][n]["threshold"]      # the CUSUM's, in spread-ticks
        np.testing.assert_array_equal(ax.smoothed, signal[n])
        assert ax.threshold_lines == (th,) and ax.onset_lines == (ONSET_S,)
        assert ax.alarm_line == alarm and ax.fired_s == diag["residuals"][n]["fired_s"], n
        assert _first_crossing(ax) == ax.fired_s, n


def test_residual_figures_without_a_diagnosis_draw_the_paper_panels_only(input_fault, tmp_path):
    r, _ = input_fault
    assert plots.plot_output_residuals(r, tmp_path / "o.png") == {}
    assert plots.plot_input_residuals(r, tmp_path / "i.png") == {}
    assert (tmp_path / "o.png").stat().st_size > 10_000


# ----------------------------------------------------------------------------------------------
# Issue 28: the figures' structure, read back from the matplotlib objects they saved.

@pytest.fixture
def saved(monkeypatch):
    """Every matplotlib Figure saved while the test runs (the plot functions close theirs)."""
    from matplotlib.figure import Figure
    figs, save = [], Figure.savefig

    def savefig(self, *args, **kwargs):
        figs.append(self)
        return save(self, *args, **kwargs)
    monkeypatch.setattr(Figure, "savefig", savefig)
    return figs


def _texts(fig):
    """The visible texts of ``fig`` but the tick labels (matplotlib keeps some beyond the view)."""
    from matplotlib.text import Text
    ticks = {id(t) for ax in fig.axes for t in ax.get_xticklabels() + ax.get_yticklabels()}
    return [a for a in fig.findobj(Text) if a.get_visible() and a.get_text().strip()
            and id(a) not in ticks]


def _lines(fig, gid):
    return [a for ax in fig.axes for a in ax.lines if a.get_gid() == gid]


def test_voltage_figures_key_the_actuator_range(input_fault, fault_free, tmp_path, saved):
    (r, _), (nom, _) = input_fault, fault_free
    plots.plot_voltages(nom, tmp_path / "v.png")
    plots.plot_voltages(r, tmp_path / "v4.png", reference=nom)     # Fig. 2b, then 4b
    lo, hi = r.ctrl_range
    for fig in saved:
        (ax,) = fig.axes
        limits = sorted(float(np.asarray(a.get_ydata())[0]) for a in _lines(fig, "actuator_range"))
        assert limits == [lo, hi]
        labels = [t.get_text() for t in ax.get_legend().get_texts()]
        assert [s for s in labels if "actuator range" in s and f"{hi:g} V" in s], labels


def test_trajectory_draws_the_fault_free_path_above_the_fault_highlight(input_fault, fault_free,
                                                                       tmp_path, saved):
    (r, _), (nom, _) = input_fault, fault_free
    plots.plot_trajectory(r, tmp_path / "t.png", reference=nom)    # Fig. 4a
    (fig,) = saved
    (ref,) = _lines(fig, "reference_path")
    np.testing.assert_array_equal(ref.get_xdata(), nom.x[:, 3])
    highlight, (true,) = _lines(fig, "fault_path"), _lines(fig, "true_path")
    assert highlight
    # drawn above the fault's highlight and the true path, which it runs along
    assert ref.get_zorder() > max(h.get_zorder() for h in highlight)
    assert ref.get_zorder() > true.get_zorder()


def test_detector_panels_draw_the_onset_above_the_alarm(input_fault):
    r, diag = input_fault
    from matplotlib.figure import Figure
    shown = []
    orig = Figure.tight_layout
    Figure.tight_layout = lambda self, *a, **k: (shown.append(self), orig(self, *a, **k))[1]
    try:
        plots.plot_detector(r, diag, None)
    finally:
        Figure.tight_layout = orig
    (fig,) = shown
    panels = [ax for ax in fig.axes if any(a.get_gid() == "alarm" for a in ax.lines)]
    assert len(panels) == 2 * len(evaluation.RESIDUALS)     # the residual's and its statistic's
    for ax in panels:
        z = {a.get_gid(): a.get_zorder() for a in ax.lines if a.get_gid() in ("onset", "alarm")}
        assert z["onset"] > z["alarm"], z


@pytest.mark.parametrize("which", ["output", "input"])
def test_residual_figures_have_no_empty_cells_and_say_what_they_show(input_fault, tmp_path,
                                                                    saved, which):
    """No cell is an empty axes holding a sentence; every text fits in the image; the title
    names every residual drawn from outside the figure's family (Fig. 7a, "output residuals",
    draws r_u.left, which raised the alarm)."""
    r, diag = input_fault
    if which == "output":
        drawn = plots.plot_output_residuals(r, tmp_path / "o.png", channels=("x", "y"),
                                            diagnosis=diag)
        family = "r_y."
    else:
        drawn = plots.plot_input_residuals(r, tmp_path / "i.png", ylim=(-2.5, 2.5),
                                           diagnosis=diag)
        family = "r_u."
    (fig,) = saved
    for ax in fig.axes:
        if ax.get_visible() and not ax.axison:      # only the detector's key is frameless
            assert ax.get_legend() is not None and not ax.lines and not ax.texts, ax
    assert sum(ax.get_visible() and not ax.axison for ax in fig.axes) == 1
    # every residual drawn has its panel with its data (no cell without one)
    panels = [ax for ax in fig.axes if ax.axison]
    # the figure's own two, then per detector panel the residual's axes and its statistic's
    assert len(panels) == 2 * len(drawn) + 2
    assert all(ax.lines for ax in panels)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    canvas = FigureCanvasAgg(fig)                   # closed by the plot function: draw it again
    canvas.draw()
    renderer = canvas.get_renderer()
    box = fig.bbox
    for t in _texts(fig):
        e = t.get_window_extent(renderer)
        assert (e.x0 >= box.x0 - 1 and e.x1 <= box.x1 + 1 and e.y0 >= box.y0 - 1
                and e.y1 <= box.y1 + 1), (t.get_text(), e, box)
    title = fig.get_suptitle()
    others = [n for n in drawn if not n.startswith(family)]
    for n in others:
        assert n in title, (n, title)
    if which == "output":
        assert others, "this run's alarm residual (r_u.left) is not an output residual"


def _example():
    import importlib.util
    from pathlib import Path
    path = Path(__file__).resolve().parent.parent / "examples" / "plot_residuals.py"
    spec = importlib.util.spec_from_file_location("plot_residuals_example", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_example_draws_volts_and_the_detector_statistic_on_their_own_axes(input_fault, tmp_path):
    """examples/plot_residuals.py: on the volt axes only volts (no threshold: the CUSUM's is in
    spread-ticks, 130 on a +-2 V axis hid a -1 V fault inside its band, and a volt level is not
    what the detector tests); the statistic against its threshold on an axes of its own,
    passing it first where it fired."""
    r, diag = input_fault
    output.write_run(r, tmp_path, plots=False)
    fig = _example().draw(tmp_path)
    volts = [ax for ax in fig.axes if ax.get_ylabel().endswith("(V)")]
    stats = [ax for ax in fig.axes if "spread-ticks" in ax.get_ylabel()]
    assert len(volts) == 2 and len(stats) == 2
    signal = evaluation.detection_signals(output.detector_columns(r), r.scenario.control_period_s,
                                          extra=output.detector_extra(r))
    for ax, st in zip(volts, stats):
        name = ax.get_ylabel().split()[0]
        res = diag["residuals"][name]
        # no horizontal mark on the volt axes; the signal drawn is the detector's input (the
        # CSV keeps 10 significant digits: 1e-9 V)
        flat = [a for a in ax.lines if len(set(np.asarray(a.get_ydata(), float))) == 1
                and len(a.get_xdata()) == 2 and np.asarray(a.get_xdata()).tolist() == [0, 1]]
        assert not flat
        (sig,) = [a for a in ax.lines if a.get_gid() == "signal"]
        np.testing.assert_allclose(np.asarray(sig.get_ydata()), signal[name], atol=1e-9)
        assert res["threshold"] > ax.get_ylim()[1]
        # the statistic's axes: its threshold, and the statistic passes it first where it fired
        (th,) = [a for a in st.lines if a.get_gid() == "threshold"]
        assert float(th.get_ydata()[0]) == res["threshold"]
        (s,) = [a for a in st.lines if a.get_gid() == "statistic"]
        over = np.flatnonzero(np.asarray(s.get_ydata()) > res["threshold"])
        fired = None if not len(over) else round(float(np.asarray(s.get_xdata())[over[0]]), 9)
        assert fired == res["fired_s"], (name, fired, res["fired_s"])
    assert diag["residuals"]["r_u.left"]["fired_s"] is not None   # the check above is not empty


@pytest.mark.parametrize("case", ["input", "sensor", "free"])
def test_example_statistic_crosses_where_it_fired_with_default_sensors(default_runs, case,
                                                                     tmp_path):
    """examples/plot_residuals.py on issue 30's cases with the default sensors: the statistic
    it draws first passes its threshold line at the residual's fired_s (never, where it did
    not fire)."""
    r, diag = default_runs(case)
    output.write_run(r, tmp_path, plots=False)
    fig = _example().draw(tmp_path)
    stats = [ax for ax in fig.axes if "spread-ticks" in ax.get_ylabel()]
    names = [ax.get_ylabel().split()[0] for ax in fig.axes if ax.get_ylabel().endswith("(V)")]
    assert names == ["r_u.left", "r_u.right"] and len(stats) == 2
    for name, st in zip(names, stats):
        (th,) = [a for a in st.lines if a.get_gid() == "threshold"]
        (s,) = [a for a in st.lines if a.get_gid() == "statistic"]
        over = np.flatnonzero(np.asarray(s.get_ydata()) > float(th.get_ydata()[0]))
        fired = None if not len(over) else round(float(np.asarray(s.get_xdata())[over[0]]), 9)
        assert fired == diag["residuals"][name]["fired_s"], (case, name, fired)


def test_example_reads_the_statistics_under_the_rovers_own_calibration(tmp_path):
    """A run folder of another rover (the 4WD3, default sensors): the example's statistics are
    the ones its diagnosis was decided on, under that rover's calibration (under the Jackal's,
    r_y.r fires 4.7 s earlier and r_y.v fires at all: measured), and cross their lines there."""
    from mujoco_rover.faults import parse_fault_spec
    sc = scenario.bundled("paper-input-fault").replace(
        duration_s=12.0, noise="default", rover="4wd3",
        faults=(parse_fault_spec("input.left=-1@4"),))
    diag = output.write_run(runner.run(sc), tmp_path, plots=False)
    stats = _example().statistics(tmp_path)
    for n, st in stats.items():
        over = np.flatnonzero(st.over())
        first = None if not len(over) else round(float(over[0] * sc.control_period_s), 9)
        assert first == diag["residuals"][n]["fired_s"], (n, first)
    assert stats["r_u.left"].fired_s is not None              # the check above is not empty
    fig = _example().draw(tmp_path)                 # and it draws them
    assert len([ax for ax in fig.axes if "spread-ticks" in ax.get_ylabel()]) == 2
