"""The scripts in examples/ run as a user runs them, and do what they say."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def _run(*argv, cwd):
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    p = subprocess.run([sys.executable, *map(str, argv)], cwd=cwd, env=env,
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    return p.stdout


def test_examples_run_from_python_then_plot(tmp_path):
    run_dir = tmp_path / "run"
    out = _run(EXAMPLES / "run_from_python.py", run_dir, cwd=tmp_path)
    diagnosis = json.loads((run_dir / "diagnosis.json").read_text())
    # The script's own fault (+0.5 m on the Y sensor at 25 s) is what it reports back.
    assert diagnosis["faults_injected"] == [{"location": "sensor.y", "kind": "offset",
                                             "magnitude": 0.5, "onset_s": 25.0, "shape": "step",
                                             "ramp_s": None,
                                             "until_s": None, "period_s": None, "duty": None}]
    assert [f["location"] for f in diagnosis["diagnosis"]] == ["sensor.y"]
    assert "diagnosed sensor.y" in out

    out = _run(EXAMPLES / "plot_residuals.py", run_dir, cwd=tmp_path)
    png = tmp_path / "run-r_u.png"                       # its documented default name
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
    assert f"wrote {png.name}" in out
    assert sorted(p.name for p in run_dir.iterdir()) == ["diagnosis.json", "summary.json",
                                                         "timeseries.csv"]


def test_examples_own_datadriven_detector_trained_and_scored(tmp_path):
    # the same route, other sensor-noise seeds: a training set disjoint from the scored runs
    (tmp_path / "train.toml").write_text('name = "train"\nscenarios = ["paper-nominal"]\n'
                                         'duration_s = 20.0\nnoise = ["default"]\nseeds = [2, 3]\n')
    (tmp_path / "scored.toml").write_text(
        'name = "scored"\nscenarios = ["paper-nominal"]\nduration_s = 20.0\nnoise = ["default"]\n'
        'seeds = [1]\n[[faults]]\nlocation = "sensor.x"\nmagnitudes = [2.0]\nonsets_s = [12.0]\n')
    out = _run(EXAMPLES / "own_datadriven.py", tmp_path / "train.toml", tmp_path / "scored.toml",
               cwd=tmp_path)
    assert "trained zmax on 2 fault-free runs of train" in out
    lines = [ln for ln in out.splitlines() if ln.startswith("run ")]
    assert len(lines) == 2 and "injected none" in lines[0] and "injected sensor.x" in lines[1]
    # a 2 m jump of the X sensor: an X rate of 4 m/s over the half-second window, against a
    # fault-free spread of a few tenths (the serpentine at about 0.9 m/s); the fault-free run
    # of a third seed stays under 1.5 times the training's largest level
    assert "alarm None" in lines[0] and "diagnosed ['sensor.x']" in lines[1]
    assert "zmax on scored: detection rate 1.0, isolation accuracy 1.0" in out
