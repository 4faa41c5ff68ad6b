"""Campaigns (issue 20): the spec, the ledger, resume after SIGKILL, workers and a Dask cluster.

Every campaign here is short (the bundled ``smoke``: 10 runs of 15 s, or smaller) so the file
runs in about two minutes on two cores; the per-run results compared across executions are the
ledger's scores (every method's diagnosis, ROC alarms and residual peaks), which are a pure
function of the run's scenario and seed: they must agree exactly, not within a tolerance.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mujoco_rover.campaign import ledger as ledger_mod
from mujoco_rover.campaign import spec as spec_mod
from mujoco_rover.cli import main

BIN = Path(sys.executable).parent
EXAMPLE = '''name = "example"
scenarios = ["paper-nominal", "routes/zigzag.toml"]  # bundled names or TOML paths, relative to this file
duration_s = 80.0          # optional; overrides each scenario's
noise = ["none", "default"]
seeds = [1, 2]             # sensor-noise seeds
nominal_runs = 1           # fault-free runs per (scenario, noise, seed)

[[faults]]                 # expands over magnitudes x onsets, for each (scenario, noise, seed)
location = "input.left"
magnitudes = [-1.0, 1.0]
onsets_s = [25.0, 40.0]
'''
ZIGZAG = 'name = "zigzag"\nwaypoints = [[4.0, 3.0], [8.0, -3.0], [12.0, 3.0], [16.0, -3.0]]\n'


def write_example(folder: Path, text: str = EXAMPLE) -> Path:
    (folder / "routes").mkdir(parents=True, exist_ok=True)
    (folder / "routes" / "zigzag.toml").write_text(ZIGZAG)
    path = folder / "example.toml"
    path.write_text(text)
    return path


def results(folder: Path) -> dict[int, tuple]:
    """Per-run results from a ledger: everything but the wall time, keyed by run index."""
    with ledger_mod.Ledger.open_existing(folder) as led:
        return {r["run"]: (r["scenario"], r["noise"], r["seed"], r["location"], r["magnitude"],
                           r["onset_s"], r["duration_s"], r["status"], r["error"],
                           json.dumps(r["score"], sort_keys=True))
                for r in led.rows()}


def metrics(folder: Path) -> dict:
    """metrics.json without the wall times (which differ between executions)."""
    m = json.loads((folder / "metrics.json").read_text())
    m.pop("wall_s", None)
    for v in m.get("mission", {}).values():     # the runs' wall time per simulated second
        v.pop("wall_s_per_simulated_s", None)
    return m


def ledger_count(folder: Path) -> int:
    try:
        con = sqlite3.connect(f"file:{folder / 'campaign.sqlite'}?mode=ro", uri=True, timeout=1)
        try:
            return con.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
        finally:
            con.close()
    except sqlite3.Error:          # not created yet, or its tables not yet
        return 0


# ----------------------------------------------------------------------------- the spec

def test_the_issue_spec_parses_as_written_and_expands_in_spec_order(tmp_path):
    c = spec_mod.load(write_example(tmp_path))
    # 2 scenarios x 2 noise x 2 seeds x (1 fault-free + 2 magnitudes x 2 onsets)
    assert len(c.runs) == 2 * 2 * 2 * (1 + 2 * 2) == 40
    assert [r.run for r in c.runs] == list(range(40))
    first = [(r.scenario, r.noise, r.seed, r.location, r.magnitude, r.onset_s) for r in c.runs[:6]]
    assert first == [("paper-nominal", "none", 1, None, None, None),
                     ("paper-nominal", "none", 1, "input.left", -1.0, 25.0),
                     ("paper-nominal", "none", 1, "input.left", -1.0, 40.0),
                     ("paper-nominal", "none", 1, "input.left", 1.0, 25.0),
                     ("paper-nominal", "none", 1, "input.left", 1.0, 40.0),
                     ("paper-nominal", "none", 2, None, None, None)]
    assert c.runs[20].scenario == "routes/zigzag.toml" and c.runs[20].location is None
    assert {r.duration_s for r in c.runs} == {80.0}
    assert c.scenario("routes/zigzag.toml").resolved_waypoints().tolist()[0] == [4.0, 3.0]
    # The hash is of the expanded spec: comments and layout do not change it, a value does.
    same = spec_mod.from_toml_text("# a comment\n" + EXAMPLE.replace(" = ", "="),
                                   base=tmp_path, default_name="example")
    assert same.hash == c.hash
    other = spec_mod.from_toml_text(EXAMPLE.replace("[1, 2]", "[1, 3]"), base=tmp_path)
    assert other.hash != c.hash


def test_dry_run_prints_the_count_and_writes_nothing(tmp_path, capsys, monkeypatch):
    path = write_example(tmp_path)
    monkeypatch.chdir(tmp_path)
    before = sorted(p.name for p in tmp_path.iterdir())
    assert main(["campaign", str(path), "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("example: 40 runs (2 scenario(s) x 2 noise x 2 seed(s) x 5)")
    assert "paper-nominal  none   1     input.left  -1" in out
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_dry_run_names_the_fault_kind(tmp_path, capsys):
    # a valueless kind (stuck, open) would otherwise print as its location with magnitude "-",
    # the same row as a fault-free one's size
    path = tmp_path / "kinds.toml"
    path.write_text('''scenarios = ["paper-nominal"]
noise = ["none"]
seeds = [1]
duration_s = 30.0
nominal_runs = 0
[[faults]]
location = "sensor.psi"
kind = "stuck"
onsets_s = [10.0]
[[faults]]
location = "input.left"
magnitudes = [-1.0]
onsets_s = [10.0]
''', encoding="utf-8")
    assert main(["campaign", str(path), "--dry-run"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[1].split()[-1] == "kind"
    assert lines[2].split()[-1] == "stuck" and lines[2].split()[4] == "sensor.psi"
    assert lines[3].split()[-1] == "-"        # the location's default kind (an offset)


def test_random_draws_are_a_pure_function_of_the_spec(tmp_path):
    text = '''scenarios = ["paper-nominal"]
noise = ["default"]
seeds = [3]
nominal_runs = 0
[random]
seed = 7
runs = 5
locations = ["input.right", "sensor.y"]
magnitude_range = [0.2, 1.5]
onset_s = 0
onset_range_s = [20.0, 60.0]
'''
    with pytest.raises(spec_mod.SpecError, match=r"random\.onset_s is not a campaign key"):
        spec_mod.from_toml_text(text)
    text = text.replace("onset_s = 0\n", "")
    a, b = spec_mod.from_toml_text(text), spec_mod.from_toml_text(text)
    assert a.runs == b.runs and len(a.runs) == 5
    for r in a.runs:
        assert r.location in ("input.right", "sensor.y")
        assert 0.2 <= abs(r.magnitude) <= 1.5 and 20.0 <= r.onset_s <= 60.0
    assert spec_mod.from_toml_text(text.replace("seed = 7", "seed = 8")).runs != a.runs


BAD_SPECS = [
    # (change to the issue's spec, what the one line must name)
    (lambda t: t + "colour = 3\n", "colour is not a campaign key"),
    (lambda t: t.replace("seeds = [1, 2]", "seeds = []"), "seeds must not be empty"),
    (lambda t: t.replace("seeds = [1, 2]", "seeds = [1, 1]"), "seeds holds 1 twice"),
    (lambda t: t.replace("onsets_s = [25.0, 40.0]", "onsets_s = [25.0, 80.0]"),
     "faults[0].onsets_s holds 80 s, outside the 80 s run"),
    (lambda t: t.replace('"input.left"', '"input.middle"'),
     "faults[0].location: unknown fault location 'input.middle'"),
    (lambda t: t.replace("magnitudes = [-1.0, 1.0]", "magnitudes = [-1.0, 0.0]"),
     "faults[0].magnitudes holds 0"),
    (lambda t: t.replace('noise = ["none", "default"]', 'noise = ["loud"]'), "noise must hold presets"),
    (lambda t: t.replace("nominal_runs = 1 ", "nominal_runs = -1 "), "nominal_runs must be an integer >= 0"),
    (lambda t: t.replace('"routes/zigzag.toml"', '"routes/none.toml"'), "scenarios[1] 'routes/none.toml'"),
    (lambda t: t + "[[faults]]\nlocation = \"input.left\"\nmagnitudes = [1.0]\nonsets_s = [40.0]\n",
     "faults[1] repeats runs of faults[0]"),
    (lambda t: t.replace("duration_s = 80.0", "duration_s = [80.0]"), "duration_s must be a finite time"),
    (lambda t: t.replace("seeds = [1, 2]", "seeds = [1, 2"), "malformed TOML"),
]


@pytest.mark.parametrize("change, expect", BAD_SPECS)
def test_bad_specs_are_one_line_exit_2_and_write_nothing(tmp_path, capsys, monkeypatch, change, expect):
    path = write_example(tmp_path, change(EXAMPLE))
    monkeypatch.chdir(tmp_path)
    before = sorted(p.name for p in tmp_path.iterdir())
    assert main(["campaign", str(path), "--out", str(tmp_path / "out")]) == 2
    assert main(["campaign", str(path)]) == 2          # the default folder under runs/ neither
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert len(lines) == 2 and lines[0] == lines[1], err
    assert lines[0].startswith("mujoco-rover: error: ") and expect in lines[0], lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_bad_flags_and_unknown_campaigns_are_one_line(tmp_path, capsys):
    for argv, expect in [(["campaign", "nosuch"], "unknown campaign 'nosuch'; bundled: calibration-check-default, "
                  "calibration-check-field, calibration-check-none, calibration-default, "
                  "calibration-field, calibration-none, conditions, conditions-4wd3, "
                  "conditions-held-out, conditions-held-out-4wd3, "
                  "design-faults, envelope-calibration, fdir, fresh-faults, full, "
                  "held-out-faults, min-detectable, "
                  "nominal-held-out-default, nominal-held-out-field, nominal-held-out-none, paper, "
                  "small-faults, smoke"),
                         (["campaign", "smoke", "--workers", "0"], "--workers must be an integer >= 1"),
                         (["campaign", "smoke", "--scheduler", "localhost"], "--scheduler must be tcp://HOST:PORT"),
                         (["campaign", "smoke", "--scheduler", "tcp://127.0.0.1:1", "--workers", "2"],
                          "--workers with --scheduler"),
                         (["campaign", "smoke", "--detector", "no_such_module:f"], "--detector no_such_module:f"),
                         (["campaign-report", str(tmp_path)], "holds no campaign.sqlite")]:
        assert main(argv + ["--out", str(tmp_path / "o")] if argv[0] == "campaign" else argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and expect in err, err
    assert list(tmp_path.iterdir()) == []


def test_bundled_campaigns_expand_to_their_documented_sizes():
    assert len(spec_mod.resolve("smoke").runs) == 10
    assert len(spec_mod.resolve("paper").runs) == 2 * 3 * (1 + 2 * 8 * 3) == 294
    full = spec_mod.resolve("full")
    assert len(full.runs) == 2 * 2 * 2 * (2 + 8 * 6 * 2) == 784
    from mujoco_rover.faults import LOCATIONS
    assert {r.location for r in full.runs} - {None} == set(LOCATIONS)


# ----------------------------------------------------------------------------- the ledger

def test_the_ledger_keeps_each_run_once_in_spec_order(tmp_path):
    c = spec_mod.resolve("smoke")
    with ledger_mod.Ledger.open_for(tmp_path, c, mujoco_version="x", detectors=["combined"]) as led:
        assert led.record(c.runs[4], status="done", error=None, wall_s=1.0, score={"a": 1})
        assert not led.record(c.runs[4], status="failed", error="E: later", wall_s=2.0, score=None)
        assert led.record(c.runs[1], status="failed", error="E: x", wall_s=0.5, score=None)
        rows = list(led.rows())
    assert [r["run"] for r in rows] == [1, 4]
    assert rows[1] == {**c.runs[4].params(), "status": "done", "error": None, "wall_s": 1.0,
                       "score": {"a": 1}}
    with sqlite3.connect(tmp_path / "campaign.sqlite") as con:
        assert con.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    with pytest.raises(ledger_mod.LedgerError, match="another spec"):
        ledger_mod.Ledger.open_for(tmp_path, spec_mod.resolve("paper"), mujoco_version="x",
                                   detectors=["combined"])
    with pytest.raises(ledger_mod.LedgerError, match="MuJoCo"):
        ledger_mod.Ledger.open_for(tmp_path, c, mujoco_version="y", detectors=["combined"])


# ----------------------------------------------------------------------------- running

@pytest.fixture(scope="module")
def smoke_reference(tmp_path_factory):
    """The smoke campaign, uninterrupted, on one local worker."""
    out = tmp_path_factory.mktemp("smoke") / "one"
    assert main(["campaign", "smoke", "--out", str(out), "--workers", "1"]) == 0
    return out


def test_smoke_campaign_records_every_run_and_the_outputs(smoke_reference):
    res = results(smoke_reference)
    assert sorted(res) == list(range(10))
    assert all(v[7] == "done" for v in res.values())
    lines = (smoke_reference / "runs.csv").read_text().splitlines()
    assert lines[0].startswith("run,scenario,noise,seed,location,magnitude,onset_s,status,wall_s,")
    for m in ("forward", "inverse", "combined"):
        assert f"{m}.alarm_s,{m}.diagnosed" in lines[0]
    assert [ln.split(",")[0] for ln in lines[1:]] == [str(i) for i in range(10)]
    # The paper's faults at 1 V and 1 m are found and isolated by the combined detector on the
    # smoke route; the fault-free runs raise no alarm (as on the paper's own runs).
    with ledger_mod.Ledger.open_existing(smoke_reference) as led:
        for r in led.rows():
            d = r["score"]["diagnoses"]["combined"]
            if r["location"] is None:
                assert not d["alarm"]["raised"], r["run"]
            else:
                assert [f["location"] for f in d["diagnosis"]] == [r["location"]], r["run"]


def test_smoke_metrics_agree_with_a_recomputation_from_the_per_run_diagnoses(smoke_reference):
    """metrics.json of the smoke campaign, recomputed independently from the ledger's per-run
    diagnoses (tests/test_campaign_metrics.py's plain loops, written apart from metrics.py)."""
    from test_campaign_metrics import _check
    with ledger_mod.Ledger.open_existing(smoke_reference) as led:
        rows = list(led.rows())
    got = json.loads((smoke_reference / "metrics.json").read_text())
    _check(got, rows)
    assert got["runs"]["done"] == 10 and got["metrics"]["combined"]["all"]["faulty_runs"] > 0


def test_two_workers_give_the_same_results(smoke_reference, tmp_path):
    out = tmp_path / "two"
    assert main(["campaign", "smoke", "--out", str(out), "--workers", "2"]) == 0
    assert results(out) == results(smoke_reference)
    assert metrics(out) == metrics(smoke_reference)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_dask_cluster_gives_the_same_results(smoke_reference, tmp_path):
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    procs = []
    try:
        # Everything on 127.0.0.1, the HTTP servers (health, metrics) too: nothing public.
        procs.append(subprocess.Popen([str(BIN / "dask"), "scheduler", "--host", "127.0.0.1",
                                       "--port", str(port), "--no-dashboard",
                                       "--dashboard-address", "127.0.0.1:0"], env=env,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        procs.append(subprocess.Popen([str(BIN / "dask"), "worker", address, "--nworkers", "1",
                                       "--nthreads", "1", "--host", "127.0.0.1",
                                       "--no-dashboard", "--dashboard-address", "127.0.0.1:0"],
                                      env=env,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        out = tmp_path / "cluster"
        assert main(["campaign", "smoke", "--out", str(out), "--scheduler", address]) == 0
        assert results(out) == results(smoke_reference)
        assert metrics(out) == metrics(smoke_reference)
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in reversed(procs):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def test_resume_after_sigkill_of_the_driver_and_after_ctrl_c(smoke_reference, tmp_path):
    out = tmp_path / "killed"
    argv = [str(BIN / "mujoco-rover"), "campaign", "smoke", "--out", str(out), "--workers", "1"]
    # Its own session, so that its orphaned workers can be ended too once the driver is dead.
    driver = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while ledger_count(out) < 3 and driver.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert driver.poll() is None, "the driver finished before it could be killed"
        os.kill(driver.pid, signal.SIGKILL)
        driver.wait()
    finally:
        try:
            os.killpg(driver.pid, signal.SIGKILL)    # the workers it left behind
        except ProcessLookupError:
            pass
    done_before = ledger_count(out)
    assert 3 <= done_before < 10
    assert not (out / "runs.csv").exists()           # written only when the campaign ends
    # Then Ctrl-C, as a terminal sends it: SIGINT to the driver and its workers together.
    driver = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                              start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while ledger_count(out) < done_before + 1 and driver.poll() is None \
                and time.monotonic() < deadline:
            time.sleep(0.05)
        os.killpg(driver.pid, signal.SIGINT)
        _, err = driver.communicate(timeout=60)
    finally:
        try:
            os.killpg(driver.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    interrupted = ledger_count(out)
    if driver.returncode == 0:     # it finished the last run before the signal came
        assert interrupted == 10
    else:
        assert driver.returncode == 130, err
        assert err.strip().splitlines()[-1] == (
            f"mujoco-rover: interrupted: {interrupted} of 10 runs are in "
            f"{out / 'campaign.sqlite'}; run the same command again to resume"), err
        assert "Traceback" not in err, err
    r = subprocess.run(argv, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert f"smoke: 10 runs, {interrupted} already in the ledger" in r.stdout
    with sqlite3.connect(out / "campaign.sqlite") as con:
        assert [i for (i,) in con.execute("SELECT run FROM runs ORDER BY run")] == list(range(10))
    assert results(out) == results(smoke_reference)
    assert metrics(out) == metrics(smoke_reference)


SMALL = '''name = "small"
scenarios = ["paper-nominal"]
duration_s = 6.0
noise = ["none"]
seeds = [1]
nominal_runs = 1

[[faults]]
location = "sensor.u"
magnitudes = [1e308]   # the run diverges: GENISA refuses a non-finite measurement
onsets_s = [3.0]
'''


def test_a_failing_run_is_recorded_and_the_others_finish(tmp_path, capsys):
    path = tmp_path / "small.toml"
    path.write_text(SMALL)
    out = tmp_path / "out"
    assert main(["campaign", str(path), "--out", str(out), "--workers", "1", "--keep-runs"]) == 0
    cap = capsys.readouterr()
    assert "1 run(s) failed" in cap.err
    with ledger_mod.Ledger.open_existing(out) as led:
        rows = list(led.rows())
    assert [(r["run"], r["status"]) for r in rows] == [(0, "done"), (1, "failed")]
    assert rows[1]["error"].startswith("ValueError: ") and "\n" not in rows[1]["error"]
    assert rows[1]["score"] is None
    assert (tmp_path / "out" / "runs.csv").read_text().splitlines()[2].split(",")[7] == "failed"
    # --keep-runs: the done run's folder is the one `mujoco-rover run` writes, same diagnosis.
    kept = out / "runs" / "run-00000"
    assert sorted(p.name for p in (out / "runs").iterdir()) == ["run-00000"]
    single = tmp_path / "single"
    assert main(["run", "paper-nominal", "--noise", "none", "--seed", "1", "--duration", "6",
                 "--out", str(single), "--no-plots"]) == 0
    assert (kept / "diagnosis.json").read_text() == (single / "diagnosis.json").read_text()
    # and the same summary.json but for the overrides, which say what the campaign replaced:
    # a fault-free campaign run drops the scenario's faults (there is no `run` flag for that)
    kept_summary = json.loads((kept / "summary.json").read_text())
    single_summary = json.loads((single / "summary.json").read_text())
    assert kept_summary.pop("overrides") == {"faults": [], "duration_s": 6.0, "seed": 1,
                                             "noise": "none"}
    assert single_summary.pop("overrides") == {"duration_s": 6.0, "seed": 1, "noise": "none"}
    assert kept_summary == single_summary
    combined = rows[0]["score"]["diagnoses"]["combined"]
    diag = json.loads((single / "diagnosis.json").read_text())
    assert combined == {k: diag[k] for k in combined}


def test_another_spec_in_the_same_folder_is_refused_and_a_comment_is_not(tmp_path, capsys):
    path = tmp_path / "small.toml"
    path.write_text(SMALL.replace("duration_s = 6.0", "duration_s = 4.0"))
    out = tmp_path / "out"
    assert main(["campaign", str(path), "--out", str(out), "--workers", "1"]) == 0
    ledger_bytes = (out / "campaign.sqlite").read_bytes()
    path.write_text(SMALL.replace("duration_s = 6.0", "duration_s = 4.0").replace("[1]", "[2]"))
    capsys.readouterr()
    assert main(["campaign", str(path), "--out", str(out), "--workers", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "holds campaign 'small' with another spec" in err
    assert (out / "campaign.sqlite").read_bytes() == ledger_bytes
    # The same grid with a new comment is the same campaign: nothing left to run.
    path.write_text("# resumed\n" + SMALL.replace("duration_s = 6.0", "duration_s = 4.0"))
    assert main(["campaign", str(path), "--out", str(out), "--workers", "1"]) == 0
    assert "2 already in the ledger" in capsys.readouterr().out


def test_the_issue_example_runs_and_a_run_equals_mujoco_rover_run(tmp_path, capsys):
    # The issue's spec with shorter runs (8 s; onsets inside them): the literal one is checked
    # to parse and expand to its 40 runs above.
    text = EXAMPLE.replace("duration_s = 80.0", "duration_s = 8.0").replace(
        "onsets_s = [25.0, 40.0]", "onsets_s = [5.5, 7.0]")
    path = write_example(tmp_path, text)
    out = tmp_path / "out"
    assert main(["campaign", str(path), "--out", str(out), "--workers", "2"]) == 0
    res = results(out)
    assert sorted(res) == list(range(40)) and all(v[7] == "done" for v in res.values())
    # Run 32: routes/zigzag.toml, noise default, seed 1, input.left -1 V at 7 s.
    c = spec_mod.load(path)
    r = c.runs[32]
    assert (r.scenario, r.noise, r.seed, r.location, r.magnitude, r.onset_s) == \
        ("routes/zigzag.toml", "default", 1, "input.left", -1.0, 7.0)
    single = tmp_path / "single"
    argv = r.argv()
    argv[0] = str(tmp_path / argv[0])
    assert main(["run", *argv, "--out", str(single), "--no-plots"]) == 0
    diag = json.loads((single / "diagnosis.json").read_text())
    with ledger_mod.Ledger.open_existing(out) as led:
        combined = [row for row in led.rows() if row["run"] == 32][0]["score"]["diagnoses"]["combined"]
    assert combined == {k: diag[k] for k in combined}
    # campaign-report rebuilds the same outputs from the ledger alone.
    names = ("metrics.json", "runs.csv", "report.md")
    before = {n: (out / n).read_text() for n in names}
    for n in names:
        (out / n).unlink()
    assert main(["campaign-report", str(out)]) == 0
    assert {n: (out / n).read_text() for n in names} == before
    assert json.loads(before["metrics.json"])["runs"] == {"total": 40, "done": 40, "failed": 0,
                                                          "planned": 40, "not_run": 0}


DETECTOR = """from analytic_model.detect import METHODS


def echo(columns, t, thresholds, *, extra=None):
    return METHODS["combined"](columns, t, thresholds, extra=extra)
"""


def test_a_user_detector_is_scored_beside_the_three(tmp_path, capsys, monkeypatch):
    (tmp_path / "my_detector.py").write_text(DETECTOR)
    monkeypatch.syspath_prepend(str(tmp_path))     # spawned workers inherit sys.path
    # this file's module, not one another test imported under the same name in this process
    monkeypatch.delitem(sys.modules, "my_detector", raising=False)
    path = tmp_path / "small.toml"
    path.write_text(SMALL.replace("sensor.u", "input.right").replace("1e308", "-1.0"))
    out = tmp_path / "out"
    assert main(["campaign", str(path), "--out", str(out), "--workers", "1",
                 "--detector", "my_detector:echo"]) == 0
    with ledger_mod.Ledger.open_existing(out) as led:
        rows = list(led.rows())
    assert len(rows) == 2
    for r in rows:
        d = r["score"]["diagnoses"]
        assert sorted(d) == ["combined", "echo", "forward", "inverse"]
        assert d["echo"] == d["combined"]
    assert "echo.alarm_s,echo.diagnosed" in (out / "runs.csv").read_text().splitlines()[0]
    # Its scores are part of the campaign: resuming without it is refused.
    capsys.readouterr()
    assert main(["campaign", str(path), "--out", str(out), "--workers", "1"]) == 2
    assert "was scored with the detectors" in capsys.readouterr().err


def test_an_unreachable_scheduler_is_one_line_and_writes_nothing(tmp_path, capsys, monkeypatch):
    from mujoco_rover.campaign import execute
    monkeypatch.setattr(execute, "CONNECT_TIMEOUT_S", 1.0)
    assert main(["campaign", "smoke", "--out", str(tmp_path / "o"),
                 "--scheduler", f"tcp://127.0.0.1:{_free_port()}"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no Dask scheduler answers there" in err, err
    assert list(tmp_path.iterdir()) == []


def test_a_worker_killed_part_way_loses_and_duplicates_nothing(smoke_reference, tmp_path):
    import psutil

    from mujoco_rover.campaign.execute import execute
    c = spec_mod.resolve("smoke")
    killed = []

    def kill_a_worker(run, res):
        if killed:
            return
        workers = [p for p in psutil.Process().children()
                   if "spawn_main" in " ".join(p.cmdline()) and "resource_tracker" not in " ".join(p.cmdline())]
        assert len(workers) == 2
        os.kill(workers[0].pid, signal.SIGKILL)     # with a run in flight on it
        killed.append(workers[0].pid)

    out = tmp_path / "worker-killed"
    out.mkdir()
    with ledger_mod.Ledger.open_for(out, c, mujoco_version="x", detectors=["combined"]) as led:
        o = execute(c, led, workers=2, progress=False, on_result=kill_a_worker)
    assert killed and o.done == 10 and not o.lost, o
    assert results(out) == results(smoke_reference)
