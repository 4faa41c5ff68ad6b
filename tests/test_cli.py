"""The command line: outputs of a run, and one clear line with exit code 2 for bad input."""

from __future__ import annotations

import csv
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from mujoco_rover.cli import main
from mujoco_rover.runner import CORE_COLUMNS


def _bad(capsys, tmp_path, *argv, expect: str):
    out = tmp_path / "out"
    code = main(["run", *argv, "--out", str(out), "--no-plots"])
    err = capsys.readouterr().err
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("mujoco-rover: error: ")
    assert expect in lines[0], lines[0]
    assert not out.exists()
    assert list(tmp_path.iterdir()) == [], "something was left behind"
    return lines[0]


@pytest.mark.parametrize("spec, expect", [
    ("input.lft=-1@30", "unknown fault location 'input.lft'"),
    ("sensor.x=nan@30", "magnitude 'nan'"),
    ("sensor.x=inf@30", "magnitude 'inf'"),
    ("sensor.x=1e999@30", "finite"),
    ("sensor.x=abc@30", "magnitude 'abc'"),
    ("sensor.x=-1", "malformed fault"),
    ("sensor.x-1@30", "malformed fault"),
    ("sensor.x=-1@200", "onset outside the run"),
    ("sensor.x=-1@-1", "onset outside the run"),
    ("sensor.x=-1@x", "onset 'x'"),
])
def test_bad_fault(capsys, tmp_path, spec, expect):
    _bad(capsys, tmp_path, "paper-nominal", "--fault", spec, expect=expect)


def test_unknown_scenario(capsys, tmp_path):
    _bad(capsys, tmp_path, "paper-nominl", expect="unknown scenario 'paper-nominl'")


def test_missing_toml(capsys, tmp_path):
    _bad(capsys, tmp_path, str(tmp_path / "nope.toml"), expect="not found")


@pytest.mark.parametrize("text, where", [
    ("duration_s = 10\nseed = = 3\nnoise = 'none'\n", "line 2"),
    ("duration_s = 10\nwaypoints = [[1, 2], [3\n", "line 2"),     # unclosed at the end
])
def test_malformed_toml_names_line(capsys, tmp_path, text, where):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    line = _bad_file(capsys, tmp_path, f, expect="malformed TOML")
    assert where in line


def test_unknown_toml_key_names_line(capsys, tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text("waypoints = [[5, 0]]\n[guidance]\nlookahed_m = 2.0\n")
    line = _bad_file(capsys, tmp_path, f)
    assert "unknown key guidance.'lookahed_m' (line 3)" in line


def test_bad_toml_values(capsys, tmp_path):
    for text, expect in [
        ("duration_s = -5\n", "duration_s must be > 0"),
        ('noise = "loud"\n', "noise must be one of"),
        ("waypoints = [[1, 2, 3]]\n", "waypoints[0] must be [x, y]"),
        ('[[faults]]\nlocation = "input.left"\nmagnitude = -1.0\n', "lacks onset_s"),
        ('[[faults]]\nlocation = "input.lft"\nmagnitude = -1.0\nonset_s = 3\n', "unknown fault location"),
    ]:
        f = tmp_path / "bad.toml"
        f.write_text(text)
        _bad_file(capsys, tmp_path, f, expect=expect)


def _bad_file(capsys, tmp_path, f: Path, expect: str = ""):
    out = tmp_path / "out"
    code = main(["run", str(f), "--out", str(out), "--no-plots"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    assert err[0].startswith("mujoco-rover: error: ") and expect in err[0], err[0]
    assert [p.name for p in tmp_path.iterdir()] == [f.name], "something was left behind"
    return err[0]


@pytest.mark.parametrize("argv, expect", [
    (["--seed", "-1"], "--seed must be a non-negative integer"),
    (["--seed", "x"], "--seed must be a non-negative integer"),
    (["--duration", "0"], "--duration must be a finite time > 0"),
    (["--duration", "nan"], "--duration must be a finite time > 0"),
    (["--noise", "loud"], "invalid choice: 'loud'"),
    (["--bogus"], "unrecognized arguments: --bogus"),
])
def test_bad_flags(capsys, tmp_path, argv, expect):
    _bad(capsys, tmp_path, "paper-nominal", *argv, expect=expect)


def test_waypoints_only_file_and_overrides(tmp_path):
    """A file holding only waypoints is a scenario; flags override the file."""
    f = tmp_path / "mine.toml"
    f.write_text("waypoints = [[4, 0], [4, 4]]\n")
    out = tmp_path / "run"
    assert main(["run", str(f), "--duration", "12", "--seed", "5", "--noise", "default",
                 "--fault", "sensor.y=0.5@6", "--out", str(out), "--no-plots"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    sc = summary["scenario"]
    assert sc["name"] == "mine" and sc["duration_s"] == 12 and sc["seed"] == 5 and sc["noise"] == "default"
    assert sc["waypoints"] == [[4.0, 0.0], [4.0, 4.0]]
    # resolved, every option explicit (issue 22); null where it does not apply
    assert sc["faults"] == [{"location": "sensor.y", "kind": "offset", "magnitude": 0.5,
                             "onset_s": 6.0, "shape": "step", "ramp_s": None, "until_s": None, "period_s": None,
                             "duty": None}]
    assert summary["waypoints"]["all_reached"] is True
    with open(out / "timeseries.csv") as fh:
        rows = list(csv.reader(fh))
    assert tuple(rows[0][:len(CORE_COLUMNS)]) == CORE_COLUMNS
    assert len(rows) == 1 + 1200
    assert sorted(p.name for p in out.iterdir()) == ["diagnosis.json", "summary.json", "timeseries.csv"]


def test_plots_written_and_rerun_replaces(tmp_path):
    out = tmp_path / "run"
    argv = ["run", "paper-sensor-fault", "--duration", "35", "--out", str(out)]
    assert main(argv) == 0
    assert {"trajectory.png", "voltages.png"} <= {p.name for p in out.iterdir()}
    first = (out / "timeseries.csv").read_bytes()
    assert main(argv) == 0        # an earlier run folder is replaced, bit-identically
    assert (out / "timeseries.csv").read_bytes() == first
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


def test_refuses_foreign_folder(capsys, tmp_path):
    out = tmp_path / "precious"
    out.mkdir()
    (out / "thesis.tex").write_text("do not delete")
    assert main(["run", "--duration", "1", "--out", str(out), "--no-plots"]) == 2
    assert "not an earlier output folder" in capsys.readouterr().err
    assert (out / "thesis.tex").read_text() == "do not delete"


def _one_error(capsys, code: int, expect: str) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    assert err[0].startswith("mujoco-rover: error: ") and expect in err[0], err[0]
    return err[0]


def test_only_folders_it_wrote_and_nothing_else_are_replaced(capsys, tmp_path, monkeypatch):
    """A folder that merely holds a file of a run's name is not a run folder, and a run folder
    that a user added to is no longer one: both are refused, untouched. (A user's project
    folder with a report.md was deleted, subfolders and all, before this check.)"""
    proj = tmp_path / "proj"
    (proj / "src").mkdir(parents=True)
    (proj / "report.md").write_text("my notes")
    (proj / "src" / "thesis.tex").write_text("precious")
    argv = ["run", "--duration", "1", "--no-plots", "--out"]
    _one_error(capsys, main(argv + [str(proj)]), "its report.md is not a mujoco-rover paper report")
    (proj / "summary.json").write_text('{"schema": "somebody-else/1"}')
    _one_error(capsys, main(argv + [str(proj)]), "its summary.json is not a mujoco-rover summary")
    assert (proj / "src" / "thesis.tex").read_text() == "precious"
    run = tmp_path / "run"
    assert main(argv + [str(run)]) == 0
    capsys.readouterr()                 # its output (and GENISA's start-up warning)
    (run / "mine.txt").write_text("added by the user")
    _one_error(capsys, main(argv + [str(run)]), "it holds 'mine.txt', not one of the files")
    assert (run / "mine.txt").exists()
    (run / "mine.txt").unlink()
    (run / "my_figure.png").write_bytes(b"")      # a figure, but not one a run draws
    _one_error(capsys, main(argv + [str(run)]), "it holds 'my_figure.png', not one of the files")
    (run / "my_figure.png").unlink()
    (run / "timeseries.csv").rename(tmp_path / "elsewhere.csv")
    (run / "timeseries.csv").symlink_to(tmp_path / "elsewhere.csv")
    _one_error(capsys, main(argv + [str(run)]), "it holds the link 'timeseries.csv'")
    assert (tmp_path / "elsewhere.csv").is_file()
    (run / "timeseries.csv").unlink()
    (tmp_path / "elsewhere.csv").rename(run / "timeseries.csv")
    # a paper folder (its report, figures, run folders) is replaced whole
    paper = tmp_path / "paper"
    paper.mkdir()
    (paper / "report.md").write_text(
        "# The paper reproduced across the MuJoCo model-mismatch gap\n\nold\n")
    (paper / "fig2a_trajectory.png").write_bytes(b"")
    run.rename(paper / "paper-nominal")
    (paper / "paper-nominal" / "notes.txt").write_text("mine")
    _one_error(capsys, main(argv + [str(paper)]), "its run folder 'paper-nominal' is not one any "
               "more: it holds 'notes.txt'")
    (paper / "paper-nominal" / "notes.txt").unlink()
    assert main(argv + [str(paper)]) == 0
    capsys.readouterr()
    assert not (paper / "report.md").exists() and (paper / "summary.json").is_file()
    # the current folder, and a folder holding it, are never replaced
    monkeypatch.chdir(paper)
    _one_error(capsys, main(argv + ["."]), "is the current folder or holds it")
    _one_error(capsys, main(argv + [str(tmp_path)]), "is the current folder or holds it")
    assert (paper / "summary.json").is_file()


def test_a_folder_changed_during_the_run_is_left_alone(tmp_path):
    """The check before the run is repeated at the end, on the old folder moved aside: a file
    added meanwhile survives, and so do the run's results."""
    from mujoco_rover import output
    out = tmp_path / "run"
    with output.staged_folder(out) as tmp:
        (tmp / "summary.json").write_text('{"schema": "%s"}' % output.SUMMARY_SCHEMA)
    with pytest.raises(output.OutputError, match="changed during the run .*'thesis.tex'"):
        with output.staged_folder(out) as tmp:
            (tmp / "summary.json").write_text('{"schema": "%s"}' % output.SUMMARY_SCHEMA)
            (out / "thesis.tex").write_text("written while the run ran")
    assert (out / "thesis.tex").read_text() == "written while the run ran"
    assert (tmp / "summary.json").is_file()        # the results, where the error said
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([out.name, tmp.name])


def test_a_failed_replacement_or_an_interrupt_leaves_the_old_folder(tmp_path, monkeypatch):
    """Past the run, a filesystem error (a mount point, say) or Ctrl-C while the old folder is
    moved aside puts it back and removes the results: one OutputError, or the interrupt."""
    import os
    from mujoco_rover import folders, output
    out = tmp_path / "run"

    def stage(extra: str) -> None:
        with output.staged_folder(out) as tmp:
            (tmp / "summary.json").write_text('{"schema": "%s"}' % output.SUMMARY_SCHEMA)
            (tmp / "timeseries.csv").write_text(extra)

    stage("old")
    with monkeypatch.context() as m:
        m.setattr(os, "replace", lambda a, b: (_ for _ in ()).throw(OSError(16, "Device busy")))
        with pytest.raises(output.OutputError, match="Device busy; it was left as it is"):
            stage("new")
    with monkeypatch.context() as m:
        m.setattr(folders, "_changed",
                  lambda folder, foreign: (_ for _ in ()).throw(KeyboardInterrupt))
        with pytest.raises(KeyboardInterrupt):
            stage("new")
    assert (out / "timeseries.csv").read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


@pytest.mark.slow
def test_paper_writes_its_folder_and_replaces_it(capsys, tmp_path, monkeypatch):
    """The main job (README's first command) on its defaults, twice into one folder: the files
    are exactly the ones a paper folder may hold, and the second run replaces the first. It
    prints no warning; its progress bar is drawn on a terminal only."""
    from mujoco_rover import output, paper
    out = tmp_path / "paper"
    assert main(["paper", "--out", str(out)]) == 0
    names = {p.name for p in out.iterdir()}
    assert names == {"report.md", *paper.PAPER_FIGURES, *paper.SCENARIOS}
    for n in paper.SCENARIOS:
        assert {p.name for p in (out / n).iterdir()} <= output.RUN_FILES
    cap = capsys.readouterr()
    assert "paper-sensor-fault: alarm at 30.10 s; diagnosed sensor.x -1.00 @ 30.00 s" in cap.out
    assert not [line for line in cap.out.splitlines() if "warning" in line.lower()], cap.out
    assert _not_the_version_warning(cap.err.splitlines()) == [], cap.err   # and no bar
    report = (out / "report.md").read_text()
    term = _Terminal()
    monkeypatch.setattr(sys, "stderr", term)
    assert main(["paper", "--out", str(out)]) == 0
    assert (out / "report.md").read_text() == report      # a pure function of the scenarios
    assert "paper" in term.buf.getvalue() and "4/4" in term.buf.getvalue(), term.buf.getvalue()


@pytest.mark.parametrize("text, expect", [
    ("control_rate_hz = 33\n", "control_rate_hz 33: control period 0.030303 s is not an integer multiple"),
    ("control_rate_hz = 2000\n", "control_rate_hz 2000: control period 0.0005 s"),
    ("control_rate_hz = 1e-9\n", "is 0 control tick(s); a run needs at least 2"),
    ("duration_s = 0.01\n", "duration_s 0.01 s at control_rate_hz 100 is 1 control tick(s)"),
    ("[pattern]\nlegs = 2.5\n", "pattern.legs must be an integer, got 2.5 (line 2)"),
    ("[pattern]\nkind = 'lawnmower'\nrows = 1e6\n", "pattern.rows must be an integer"),
    ("[pattern]\nwidth = 3\n", "unknown key pattern.'width' (line 2); allowed: amplitude_m"),
    ("seed = 1\nduration_s = -3\n", "duration_s must be > 0, got -3 (line 2)"),
    ("[control.speed]\nkp = 1\n[control.heading]\nkp = -1\n", "control.heading.kp must be >= 0, got -1 (line 4)"),
])
def test_bad_scenario_values_name_the_key_and_line(capsys, tmp_path, text, expect):
    """Values that are wrong for the run itself, not only for their type: each is one line,
    nothing simulated, nothing left behind."""
    f = tmp_path / "bad.toml"
    f.write_text(text)
    _bad_file(capsys, tmp_path, f, expect=expect)


def test_too_short_a_run_is_a_usage_error(capsys, tmp_path):
    _bad(capsys, tmp_path, "paper-nominal", "--duration", "0.001", expect="a run needs at least 2")


def test_video_flags_need_video(capsys, tmp_path):
    _bad(capsys, tmp_path, "paper-nominal", "--fps", "10", expect="--fps without --video")


def test_run_prints_the_verdict(capsys, tmp_path):
    assert main(["run", "paper-sensor-fault", "--duration", "35", "--no-plots",
                 "--out", str(tmp_path / "r")]) == 0
    assert "paper-sensor-fault: alarm at 30.10 s; diagnosed sensor.x -1.00 @ 30.00 s" in \
        capsys.readouterr().out


def _cli(tmp_path, *argv, env=None, shell=None):
    import os
    e = {**os.environ, **(env or {})}
    if shell is not None:
        return subprocess.run(shell, shell=True, capture_output=True, text=True, cwd=tmp_path, env=e)
    return subprocess.run([sys.executable, "-m", "mujoco_rover", *argv], capture_output=True,
                          text=True, cwd=tmp_path, env=e)


def test_a_mujoco_gl_that_mujoco_cannot_load_is_one_line(tmp_path):
    """mujoco loads the backend MUJOCO_GL names at import, wherever that happens; an unknown
    value raised a traceback from deep inside the run before."""
    p = _cli(tmp_path, "run", "--duration", "1", "--no-plots", "--out", "r", env={"MUJOCO_GL": "bogus"})
    assert p.returncode == 2, p.stderr
    assert p.stderr.strip().splitlines() == [
        "mujoco-rover: error: MUJOCO_GL=bogus: mujoco cannot load this OpenGL backend (invalid "
        "value for environment variable MUJOCO_GL: bogus); use MUJOCO_GL=egl, or osmesa where "
        "libOSMesa is installed, or unset it"]
    assert list(tmp_path.iterdir()) == []


def test_a_closed_pipe_is_not_an_error(tmp_path):
    p = _cli(tmp_path, shell=f"{sys.executable} -m mujoco_rover scenarios | head -n 1")
    assert p.returncode == 0 and p.stderr == "", p.stderr
    from mujoco_rover.scenario import bundled_names
    assert p.stdout.split()[0] == bundled_names()[0]      # the first line, whole


def test_calibrate_checks_its_output_path_before_fitting(capsys, tmp_path):
    """The fit takes minutes: a path it could not write is refused at once, not after."""
    (tmp_path / "afile").write_text("")
    _one_error(capsys, main(["calibrate", "--out", str(tmp_path / "afile" / "cal.json")]),
               "cannot make its folder")
    _one_error(capsys, main(["calibrate", "--out", str(tmp_path / "cal.txt")]),
               "must be a .json file path")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]


def test_calibrate_envelope_only_needs_a_calibration_file(capsys, tmp_path):
    _one_error(capsys, main(["calibrate", "--envelope-only", "--out", str(tmp_path / "cal.json")]),
               "no calibration file")
    assert list(tmp_path.iterdir()) == []


def test_calibrate_detector_only_needs_a_calibration_file(capsys, tmp_path):
    _one_error(capsys, main(["calibrate", "--detector-only", "--out", str(tmp_path / "cal.json")]),
               "no calibration file")
    _one_error(capsys, main(["calibrate", "--detector-only", "--envelope-only"]),
               "exclude each other")
    assert list(tmp_path.iterdir()) == []


def test_calibrate_envelope_only_rewrites_the_envelope_alone(capsys, tmp_path):
    """The fit and the detector design stay as they were, to the byte of their JSON."""
    import json
    from mujoco_rover.rovers import resolve
    src = json.loads(resolve("jackal").calibration.read_text())
    src.pop("envelope")
    out = tmp_path / "cal.json"
    out.write_text(json.dumps(src))
    assert main(["calibrate", "--envelope-only", "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert {k: v for k, v in doc.items() if k != "envelope"} == src
    shipped = json.loads(resolve("jackal").calibration.read_text())["envelope"]
    assert doc["envelope"] == shipped        # deterministic: the shipped block, regenerated


def test_module_entry_point(tmp_path):
    """``python -m mujoco_rover`` is the same command (and its errors are one line)."""
    p = subprocess.run([sys.executable, "-m", "mujoco_rover", "run", "--fault", "input.lft=-1@30"],
                       capture_output=True, text=True, cwd=tmp_path)
    assert p.returncode == 2
    assert p.stderr.strip().splitlines() == [
        p.stderr.strip().splitlines()[0]] and "input.lft" in p.stderr
    assert not (tmp_path / "runs").exists()


def test_run_video_and_render_take_the_video_flags(capsys, tmp_path):
    """``run --video`` and ``render`` with the video flags given (and defaulted for the rest)."""
    out = tmp_path / "r"
    assert main(["run", "--duration", "1", "--no-plots", "--video", "--size", "160x90",
                 "--fps", "2", "--out", str(out)]) == 0
    assert "video: 2 frames" in capsys.readouterr().out
    first = (out / "video.mp4").stat().st_size
    assert first > 0
    assert main(["render", str(out), "--size", "160x90", "--speedup", "0.5"]) == 0
    assert "rendered 60 frames" in capsys.readouterr().out   # 1 s at 30 frames/s, half speed
    assert (out / "video.mp4").stat().st_size != first


def test_mujoco_version_named_and_a_mismatch_warns_once(capsys, tmp_path, monkeypatch):
    """summary.json names the running MuJoCo and the calibration's; on another release than the
    calibration's, the command says so in one line, once, and the run goes on."""
    import mujoco

    from analytic_model import calibration
    from mujoco_rover import runner
    out = tmp_path / "run"
    argv = ["run", "--duration", "2", "--out", str(out), "--no-plots"]
    monkeypatch.setattr(runner, "_version_checked", False)
    assert main(argv) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["mujoco_version"] == mujoco.__version__
    assert summary["calibration_mujoco_version"] == calibration.load_document()["mujoco_version"]
    matching = summary["mujoco_version"] == summary["calibration_mujoco_version"]
    assert ("calibration was fitted on MuJoCo" in capsys.readouterr().err) != matching

    doc = dict(calibration.load_document(), mujoco_version="0.0.0")
    monkeypatch.setattr(calibration, "load_document", lambda path=None: doc)
    monkeypatch.setattr(runner, "_version_checked", False)
    assert main(argv) == 0 and main(argv) == 0      # two runs in one process: one warning
    err = capsys.readouterr().err.strip().splitlines()
    warned = [line for line in err if "fitted on MuJoCo" in line]
    assert len(warned) == 1, err
    assert warned[0].startswith("mujoco-rover: warning: MuJoCo ") and "fitted on MuJoCo 0.0.0" in warned[0]
    assert json.loads((out / "summary.json").read_text())["calibration_mujoco_version"] == "0.0.0"


# ------------------------------------------------------------------- what the command line says

def _fault_free_bundled() -> list[str]:
    from mujoco_rover.scenario import bundled, bundled_names
    return [n for n in bundled_names() if not bundled(n).faults]


def _not_the_version_warning(lines: list[str]) -> list[str]:
    """``lines`` without the one real warning a fault-free run may print: the running MuJoCo
    is not the calibration's (README, "MuJoCo version")."""
    from mujoco_rover.runner import calibration_version_mismatch
    mismatch = calibration_version_mismatch()
    return [line for line in lines if mismatch is None or mismatch not in line]


@pytest.mark.parametrize("scenario", [None, *_fault_free_bundled()])
def test_a_fault_free_bundled_run_prints_no_warning(capsys, tmp_path, scenario):
    """`run` (on its default, and on each bundled fault-free scenario) prints no "warning" and
    no GENISA note: its share of limited steps is ordinary. 20 s covers the start and the first
    turns, where those steps are (so some are counted: the note's test is not vacuous); that
    --duration cuts the route short is a note, not a warning."""
    from mujoco_rover.cli import GENISA_NOTE_SHARE
    argv = ["run"] + ([scenario] if scenario else []) + ["--duration", "20", "--out",
                                                          str(tmp_path / "r")]
    assert main(argv) == 0
    cap = capsys.readouterr()
    printed = _not_the_version_warning((cap.out + cap.err).splitlines())
    assert not [line for line in printed if "warning" in line.lower()], printed
    assert "note: GENISA" not in cap.err, cap.err
    g = json.loads((tmp_path / "r" / "summary.json").read_text())["genisa"]
    assert 0 < g["nonconverged_steps"] <= GENISA_NOTE_SHARE * g["steps"], g


def test_an_unusual_genisa_share_is_a_note_and_quiet_drops_notes(capsys, tmp_path):
    """A noisy surge sensor leaves GENISA unconverged on about half the steps after it starts
    (no voltage explains the measured accelerations): far above the share of a fault-free run,
    so one note says so with the counts. --quiet drops the notes and the run line, and prints
    the verdict and the folder in one line."""
    from mujoco_rover.cli import GENISA_NOTE_SHARE
    argv = ["run", "--fault", "sensor.u:noise=0.1@2", "--duration", "8", "--no-plots"]
    assert main(argv + ["--out", str(tmp_path / "r")]) == 0
    cap = capsys.readouterr()
    g = json.loads((tmp_path / "r" / "summary.json").read_text())["genisa"]
    assert g["nonconverged_steps"] > GENISA_NOTE_SHARE * g["steps"], g
    notes = [line for line in cap.err.splitlines() if line.startswith("mujoco-rover: note: GENISA")]
    assert len(notes) == 1, cap.err
    assert f"on {g['nonconverged_steps']} of {g['steps']} steps " \
           f"({100 * g['nonconverged_steps'] / g['steps']:.2f} %" in notes[0]
    assert "more voltage than the motors have, or more than traction allows" in notes[0]

    assert main(argv + ["--out", str(tmp_path / "q"), "--quiet"]) == 0
    cap = capsys.readouterr()
    assert cap.err == "", cap.err          # neither the GENISA note nor the --duration one
    (line,) = cap.out.splitlines()
    assert line.startswith("paper-nominal: alarm at ") and line.endswith(f"; wrote {tmp_path / 'q'}")


def test_version(capsys):
    import mujoco

    import mujoco_rover
    assert main(["--version"]) == 0
    assert capsys.readouterr().out == f"mujoco-rover {mujoco_rover.__version__} " \
                                      f"(MuJoCo {mujoco.__version__})\n"


def test_no_bundled_scenario_is_too_short_for_its_route():
    """The route check is conservative: every bundled scenario's duration leaves room (the
    bound is about half the time the rover takes, scenario.shortest_route_time_s)."""
    from mujoco_rover.scenario import bundled, bundled_names, shortest_route_time_s
    for n in bundled_names():
        s = bundled(n)
        assert shortest_route_time_s(s) < s.duration_s, n


def test_a_route_too_long_for_the_run_is_one_warning_before_it(capsys, tmp_path):
    f = tmp_path / "far.toml"
    f.write_text("duration_s = 2\nwaypoints = [[1e6, 0], [1e6, 1e6]]\n")
    assert main(["run", str(f), "--no-plots", "--out", str(tmp_path / "far")]) == 0
    err = capsys.readouterr().err.splitlines()
    warned = [line for line in err if "warning" in line]
    assert warned == ["mujoco-rover: warning: the route is 2e+06 m long from the start along the "
                      "waypoints, about 2e+06 s at the cruise speed of 1 m/s "
                      "(guidance.speed_max_mps), but the run lasts 2 s: it will end before the "
                      "last waypoint; raise duration_s or bring the waypoints closer"], err
    # --duration cutting the route short is the user's choice: said, but not as a warning
    assert main(["run", str(f), "--duration", "3", "--no-plots", "--out",
                 str(tmp_path / "far")]) == 0
    err = capsys.readouterr().err.splitlines()
    assert not [line for line in err if "warning" in line], err
    assert "mujoco-rover: note: --duration 3 ends the run before the last waypoint: the route " \
           "is 2e+06 m long" in "\n".join(err)


def test_a_route_that_fits_its_duration_is_not_warned_about(capsys, tmp_path):
    """4 m then 4 m at 1 m/s in 12 s (the rover reaches both: test_waypoints_only_file_...);
    the bound is (3 + 2) m / 1.25 m/s = 4 s."""
    f = tmp_path / "near.toml"
    f.write_text("duration_s = 12\nwaypoints = [[4, 0], [4, 4]]\n")
    assert main(["run", str(f), "--no-plots", "--out", str(tmp_path / "near")]) == 0
    err = capsys.readouterr().err
    assert "route" not in err and "warning" not in err, err


def test_the_overrides_are_recorded_printed_and_name_the_folder(capsys, tmp_path, monkeypatch):
    """--fault and --duration replaced the scenario's faults and duration: summary.json lists
    exactly those flags, the run line prints them, the default folder says so."""
    monkeypatch.chdir(tmp_path)
    assert main(["run", "paper-input-fault", "--duration", "6", "--fault", "input.left=-1@4",
                 "--fault", "sensor.y=0.5@5", "--no-plots"]) == 0
    out = capsys.readouterr().out.splitlines()
    (folder,) = (tmp_path / "runs").iterdir()
    assert folder.name.startswith("paper-input-fault+fault+duration-")
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["overrides"] == {
        "faults": [{"location": "input.left", "kind": "offset", "magnitude": -1.0, "onset_s": 4.0,
                    "shape": "step", "ramp_s": None, "until_s": None, "period_s": None, "duty": None},
                   {"location": "sensor.y", "kind": "offset", "magnitude": 0.5, "onset_s": 5.0,
                    "shape": "step", "ramp_s": None, "until_s": None, "period_s": None, "duty": None}],
        "duration_s": 6.0}
    assert summary["scenario"]["faults"] == summary["overrides"]["faults"]
    assert out[0].startswith("paper-input-fault (--fault input.left=-1@4 --fault sensor.y=0.5@5 "
                             "--duration 6): 6 s simulated in "), out
    assert out[0].endswith(f"wrote {Path('runs') / folder.name}")

    assert main(["run", "paper-nominal", "--seed", "3", "--noise", "default",
                 "--duration", "2", "--no-plots", "--out", "s"]) == 0
    assert json.loads((tmp_path / "s" / "summary.json").read_text())["overrides"] == {
        "duration_s": 2.0, "seed": 3, "noise": "default"}
    assert "paper-nominal (--duration 2 --seed 3 --noise default): " in capsys.readouterr().out


def test_a_run_as_given_records_no_overrides(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    f = tmp_path / "mine.toml"
    f.write_text("duration_s = 2\nwaypoints = [[4, 0]]\n")
    assert main(["run", str(f), "--no-plots"]) == 0
    (folder,) = (tmp_path / "runs").iterdir()
    assert re.fullmatch(r"mine-\d{8}-\d{6}", folder.name), folder.name
    assert json.loads((folder / "summary.json").read_text())["overrides"] == {}
    assert capsys.readouterr().out.startswith("mine: 2 s simulated in ")


def test_scenarios_lists_route_duration_faults_and_description(capsys):
    """One line per bundled scenario, its name first (what `run NAME` takes), then '; '-separated
    its route, duration, faults as --fault specs and description."""
    from mujoco_rover.scenario import bundled, bundled_names
    assert main(["scenarios"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == bundled_names()
    for line, name in zip(lines, bundled_names()):
        s = bundled(name)
        route, duration, faults, description = line[len(name):].strip().split("; ", 3)
        assert route == f"{s.pattern.kind}, {len(s.resolved_waypoints())} waypoints"
        assert duration == f"{s.duration_s:g} s"
        assert faults == (", ".join(str(f) for f in s.faults) or "no faults")
        assert description == s.description and len(description) > 20
    assert "paper-input-fault   serpentine, 9 waypoints; 100 s; input.left=-1@30; The paper's " \
           "input fault" in lines[bundled_names().index("paper-input-fault")]


def test_a_scenario_description_is_optional_one_line_text(capsys, tmp_path):
    from mujoco_rover.cli import scenario_line
    from mujoco_rover.scenario import from_toml_text
    s = from_toml_text('description = "two legs"\nwaypoints = [[4, 0], [4, 4]]\n', "mine.toml")
    assert s.description == "two legs" and s.to_dict()["description"] == "two legs"
    assert scenario_line("mine", s) == "mine  2 waypoints; 100 s; no faults; two legs"
    assert from_toml_text("waypoints = [[4, 0]]\n", "mine.toml").description == ""
    f = tmp_path / "bad.toml"
    f.write_text("seed = 1\ndescription = 3\n")
    _bad_file(capsys, tmp_path, f, expect="description must be one line of text, got 3 (line 2)")
    f.write_text('description = """two\nlines"""\n')
    _bad_file(capsys, tmp_path, f, expect="description must be one line of text")


class _Terminal:
    """A stderr that says it is a terminal and keeps what is written."""

    def __init__(self):
        import io
        self.buf = io.StringIO()

    def isatty(self) -> bool:
        return True

    def write(self, s: str) -> int:
        return self.buf.write(s)

    def flush(self) -> None:
        pass


def test_render_shows_a_bar_on_a_terminal_only(capsys, tmp_path, monkeypatch):
    out = tmp_path / "r"
    assert main(["run", "--duration", "1", "--no-plots", "--out", str(out)]) == 0
    capsys.readouterr()
    argv = ["render", str(out), "--size", "160x90", "--fps", "4"]
    assert main(argv) == 0
    cap = capsys.readouterr()
    assert cap.err == "" and cap.out.startswith("rendered 4 frames in ")
    term = _Terminal()
    monkeypatch.setattr(sys, "stderr", term)
    assert main(argv) == 0
    assert "video" in term.buf.getvalue() and "/4" in term.buf.getvalue(), term.buf.getvalue()


# ------------------------------------------------------------------ issue 22: fault kinds

#: The issue's table, onsets and times scaled into short runs (tests/test_faults.py checks each
#: one's effect); two runs, the faults of each on distinct locations.
_KIND_RUNS = (
    ("sensor.psi=0.2@4,ramp=4", "input.right=-1@4,period=4,duty=0.5", "sensor.y=1@5,until=8",
     "sensor.x:stuck@6", "sensor.r:gain=0.8@4", "sensor.u:noise=0.1@4"),
    ("sensor.y:dropout@5", "input.left:gain=0.7@4", "motor.rl:open@4", "motor.fr:gain=0.5@5",
     "motor.fl:resistance=2@6", "wheel.fl:radius=0.9@4"),
)


@pytest.mark.parametrize("specs", _KIND_RUNS)
def test_every_fault_kind_runs_and_is_recorded_resolved(tmp_path, capsys, specs):
    from mujoco_rover.faults import parse_fault_spec
    out = tmp_path / "run"
    argv = ["run", "paper-nominal", "--duration", "12", "--out", str(out)]
    for s in specs:
        argv += ["--fault", s]
    assert main(argv) == 0
    line = capsys.readouterr().out.splitlines()[0]
    assert "--fault " + " --fault ".join(specs) in line, line
    summary = json.loads((out / "summary.json").read_text())
    keys = ["location", "kind", "magnitude", "onset_s", "shape", "ramp_s", "until_s", "period_s", "duty"]
    got = summary["scenario"]["faults"]
    assert got == summary["overrides"]["faults"]
    assert [list(f) for f in got] == [keys] * len(specs)
    assert got == [parse_fault_spec(s).to_dict() for s in specs]
    diagnosis = json.loads((out / "diagnosis.json").read_text())
    assert diagnosis["faults_injected"] == got
    stopped = [{"channel": "y", "since_s": 5.0, "resumed_s": None, "missing_ticks": 700}]
    assert diagnosis["sensors_stopped"] == (stopped if "sensor.y:dropout@5" in specs else [])
    assert {"trajectory.png", "voltages.png", "detector.png"} <= {p.name for p in out.iterdir()}


def test_a_ramp_given_in_toml_is_recorded_resolved(tmp_path):
    f = tmp_path / "mine.toml"
    f.write_text('duration_s = 8\nwaypoints = [[4, 0]]\n[[faults]]\nlocation = "motor.rr"\n'
                 'kind = "gain"\nmagnitude = 0.5\nonset_s = 2\nramp_s = 3\nuntil_s = 7\n')
    assert main(["run", str(f), "--no-plots", "--out", str(tmp_path / "run")]) == 0
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["scenario"]["faults"] == [
        {"location": "motor.rr", "kind": "gain", "magnitude": 0.5, "onset_s": 2.0,
         "shape": "ramp", "ramp_s": 3.0,
         "until_s": 7.0, "period_s": None, "duty": None}]
    assert summary["overrides"] == {}


@pytest.mark.parametrize("specs, expect", [
    (["sensor.x:stuck=1@40"], "takes no value"),
    (["sensor.r:gain=0@30"], "must not be 0"),
    (["sensor.r:gain=nan@30"], "magnitude 'nan'"),
    (["motor.fr:gain=0@30"], "must be > 0"),
    (["input.right=-1@30,period=4,duty=0"], "duty must lie in (0, 1]"),
    (["input.right=-1@30,period=4,duty=1.2"], "duty must lie in (0, 1]"),
    (["sensor.y=1@40,until=35"], "must be after the onset"),
    (["sensor.x:stuck@40,ramp=3"], "ramp does not fit the kind stuck"),
    (["sensor.x:frozen@40"], "unknown fault kind 'frozen'"),
    (["motor.fm:open@30"], "unknown fault location 'motor.fm'"),
    (["wheel.fl=0.9@30"], "needs a kind"),
    (["sensor.x=1@30,delay=2"], "unknown fault option"),
    (["sensor.y:dropout@0"], "must start after 0 s"),
    (["sensor.x=1@30", "sensor.x:gain=2@50"], "at the same time"),
    (["motor.rl:open@30,until=60", "motor.rl:gain=0.5@40"], "at the same time"),
])
def test_bad_fault_kinds(capsys, tmp_path, specs, expect):
    argv = [a for s in specs for a in ("--fault", s)]
    _bad(capsys, tmp_path, "paper-nominal", *argv, expect=expect)


def test_model_faults_need_the_mujoco_plant(capsys, tmp_path):
    _bad(capsys, tmp_path, "paper-nominal", "--fault", "motor.rl:open@30", "--plant", "analytic",
         expect="need --plant mujoco")


def test_bad_fault_kinds_in_toml(capsys, tmp_path):
    for body, expect in [
        ('location = "sensor.x"\nkind = "stuck"\nmagnitude = 1.0\nonset_s = 3\n', "takes no value"),
        ('location = "motor.fl"\nkind = "resistance"\nonset_s = 3\n', "needs a value"),
        ('location = "input.left"\nmagnitude = -1.0\nonset_s = 3\nperiod_s = 2\n', "needs both"),
        ('location = "input.left"\nmagnitude = -1.0\nonset_s = 3\nrampp_s = 2\n', "unknown key"),
    ]:
        f = tmp_path / "bad.toml"
        f.write_text(f"waypoints = [[5, 0]]\n[[faults]]\n{body}")
        _bad_file(capsys, tmp_path, f, expect=expect)
        f.unlink()


# ------------------------------------------------------------------ issue 28: run and render

def _one_line(err: str, start: str = "mujoco-rover: error: ") -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(start), err
    return lines[0]


def test_render_out_never_replaces_what_it_did_not_write(capsys, tmp_path):
    """render --out follows run --out: the run's own data, a file of the user's and a name
    whose extension is not the container written (MP4) are refused, one line, untouched;
    the video.mp4 of a run folder is replaced."""
    run = tmp_path / "r"
    assert main(["run", "--duration", "1", "--no-plots", "--out", str(run)]) == 0
    mine = tmp_path / "mine.mp4"
    mine.write_bytes(b"\x00\x00\x00\x18ftypisom not a video of ours")
    before = {p: p.read_bytes() for p in [*run.iterdir(), mine]}
    capsys.readouterr()
    video = ["--size", "160x90", "--fps", "2"]
    for out, expect in ((run / "timeseries.csv", "ending in .mp4"),
                        (run / "summary.json", "ending in .mp4"),
                        (tmp_path / "x.avi", "ending in .mp4"),
                        (mine, "is not a video mujoco-rover wrote")):
        assert main(["render", str(run), "--out", str(out), *video]) == 2
        assert expect in _one_line(capsys.readouterr().err)
    assert {p: p.read_bytes() for p in [*run.iterdir(), mine]} == before
    assert not (tmp_path / "x.avi").exists()
    assert main(["render", str(run), *video]) == 0           # the run folder's own video
    first = (run / "video.mp4").read_bytes()
    assert first[4:8] == b"ftyp"
    assert main(["render", str(run), *video, "--speedup", "0.5"]) == 0   # ours: replaced
    assert (run / "video.mp4").read_bytes() != first
    capsys.readouterr()


def test_a_run_too_long_to_store_is_refused_up_front(capsys, tmp_path):
    """--duration 1e12 once ran out of memory (a traceback); the bound is the log's size
    (scenario.MAX_LOG_BYTES), refused before anything runs, naming the longest run allowed."""
    from mujoco_rover import scenario
    line = _bad(capsys, tmp_path, "paper-nominal", "--duration", "1e12",
                expect="more than the")
    rate = scenario.bundled("paper-nominal").control_rate_hz
    longest = scenario.max_duration_s(rate)
    assert longest * rate * scenario.LOG_COLUMNS * 8 <= scenario.MAX_LOG_BYTES
    assert f"at most {longest:g} s" in line
    _bad(capsys, tmp_path, "paper-nominal", "--duration", repr(longest * 1.01),
         expect=f"at most {longest:g} s")
    scenario.check_size(longest, rate)                   # the bound itself is allowed
    with pytest.raises(scenario.ScenarioError, match="a run's log may hold"):
        scenario.check_size(1e308, 1e308)               # the product overflows to inf
    f = tmp_path / "long.toml"
    f.write_text("duration_s = 1e300\nwaypoints = [[4, 0]]\n")
    assert main(["run", str(f), "--out", str(tmp_path / "o")]) == 2
    assert "a run's log may hold" in _one_line(capsys.readouterr().err)
    f.unlink()


def test_the_log_bound_counts_every_column():
    """scenario.LOG_COLUMNS bounds the columns a run logs (timeseries.csv's): the memory bound
    holds for the widest run, an FDIR run's (the onboard FDI's, FDIR's navigation pose, the
    motor-power command and the mode)."""
    from mujoco_rover import runner, scenario
    from mujoco_rover.rovers import calibration_context
    s = scenario.bundled("paper-nominal").replace(duration_s=0.05)
    with calibration_context(s.rover):
        fdir_run = runner.run(s.replace(fdir=True))
    for result in (runner.run(s), fdir_run):
        names, table = result.columns()
        assert len(names) <= scenario.LOG_COLUMNS
        assert table.dtype.itemsize == 8
    assert len(fdir_run.columns()[0]) == len(runner.run(s).columns()[0]) + 5


def test_a_physics_error_names_mujocos_time_and_leaves_nothing(tmp_path):
    """A motor whose torque constant is multiplied by 1e9 blows the physics up at its onset:
    exit 3 with one line naming the time MuJoCo gives (within the control tick of the onset,
    0.01 s: the fault is written at the tick's start), and nothing in the working folder: no
    runs/, no MUJOCO_LOG.TXT (with --out below a new folder, nor that folder)."""
    onset = 1.5
    for extra in ([], ["--out", "runs/deep/mine"]):
        r = _cli(tmp_path, "run", "paper-nominal", "--fault", f"motor.fl:gain=1e9@{onset}",
                 "--duration", "3", "--no-plots", *extra)
        assert r.returncode == 3, r.stderr
        errors = [x for x in r.stderr.splitlines() if not x.startswith("mujoco-rover: note: ")]
        line = _one_line("\n".join(errors), "mujoco-rover: physics error: ")
        assert "mjWARN_BADQACC" in line
        t = float(re.search(r" at t=([0-9.]+) s", line).group(1))
        assert onset <= t <= onset + 0.01, line
        assert list(tmp_path.iterdir()) == [], list(tmp_path.iterdir())


def test_two_runs_started_in_the_same_second_keep_both_results(capsys, tmp_path, monkeypatch):
    """A second run starts (same stamp) while the first is still simulating: each claims its
    own default folder, and neither result replaces the other."""
    from mujoco_rover import cli_common, pipeline
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(cli_common, "_stamp", lambda: "20260101-120000")
    real = pipeline.run_scenario
    nested = []

    def run_scenario(*a, **kw):
        if not nested:
            nested.append(None)          # the second run runs the real one
            nested[0] = main(["run", "--duration", "2", "--no-plots", "--seed", "2"])
        return real(*a, **kw)

    monkeypatch.setattr(pipeline, "run_scenario", run_scenario)
    assert main(["run", "--duration", "2", "--no-plots", "--seed", "1"]) == 0
    assert nested == [0]
    wrote = [line.rsplit("wrote ", 1)[1] for line in capsys.readouterr().out.splitlines()
             if "wrote " in line]
    assert len(wrote) == 2 and wrote[0] != wrote[1], wrote
    seeds = {json.loads((tmp_path / w / "summary.json").read_text())["scenario"]["seed"]
             for w in wrote}
    assert seeds == {1, 2}
    assert sorted(p.name for p in (tmp_path / "runs").iterdir()) == sorted(Path(w).name for w in wrote)
