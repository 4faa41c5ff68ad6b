"""The command line: outputs of a run, and one clear line with exit code 2 for bad input."""

from __future__ import annotations

import csv
import json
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
    assert not out.exists()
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
    assert sc["faults"] == [{"location": "sensor.y", "magnitude": 0.5, "onset_s": 6.0, "shape": "step"}]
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
    assert "not an earlier run folder" in capsys.readouterr().err
    assert (out / "thesis.tex").read_text() == "do not delete"


def test_module_entry_point(tmp_path):
    """``python -m mujoco_rover`` is the same command (and its errors are one line)."""
    p = subprocess.run([sys.executable, "-m", "mujoco_rover", "run", "--fault", "input.lft=-1@30"],
                       capture_output=True, text=True, cwd=tmp_path)
    assert p.returncode == 2
    assert p.stderr.strip().splitlines() == [
        p.stderr.strip().splitlines()[0]] and "input.lft" in p.stderr
    assert not (tmp_path / "runs").exists()
