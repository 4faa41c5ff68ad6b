"""campaign-export (issue 32): the smoke campaign as a dataset, labelled tick by tick.

The labels are checked against the injected faults themselves, not against the code that
wrote them: where ``label.fault`` is 1 the fault's signal is in the data (a sensor offset in
``y - x`` with noise-free sensors, an input offset in ``u_a - u`` where no voltage is clipped),
and where it is 0 it is not.
"""

from __future__ import annotations

import json
import shutil
import sqlite3
import sys

import numpy as np
import pytest

from mujoco_rover.cli import main

pq = pytest.importorskip("pyarrow.parquet")

#: The ticks' values pass through ``%.10g`` (docs/dataset.md): a difference of two values of
#: size up to |x| ~ 30 m (the smoke route) carries up to 2 x 30 x 5e-10 = 3e-8 of rounding.
ROUNDING = 5e-8


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    """The smoke campaign (not kept) and its export."""
    root = tmp_path_factory.mktemp("export")
    assert main(["campaign", "smoke", "--out", str(root / "c"), "--workers", "1"]) == 0
    assert main(["campaign-export", str(root / "c"), "--out", str(root / "ds"),
                 "--workers", "1"]) == 0
    return root


def test_dataset_files_and_one_line_pandas_load(smoke):
    ds = smoke / "ds"
    assert sorted(p.name for p in ds.iterdir()) == ["README.md", "runs.parquet", "ticks.parquet"]
    pd = pytest.importorskip("pandas")
    ticks = pd.read_parquet(ds / "ticks.parquet")           # the one line docs/dataset.md gives
    assert len(ticks) == 10 * 1500                          # 10 runs of 15 s at 100 Hz
    assert list(ticks.columns[:2]) == ["run", "t"]
    assert list(ticks.columns[-3:]) == ["label.fault", "label.location", "label.kind"]
    header = (smoke / "c" / "runs.csv").read_text().splitlines()[0].split(",")
    runs = pd.read_parquet(ds / "runs.parquet")
    assert all(c in runs.columns for c in header)
    assert list(runs["run"]) == list(range(10))
    assert set(runs["ticks_source"]) == {"simulated"} and set(runs["campaign"]) == {"smoke"}
    readme = (ds / "README.md").read_text()
    assert "pd.read_parquet" in readme and "pl.read_parquet" in readme and "Licence" in readme
    assert 'name = "smoke"' in readme                        # the spec it was made from


def test_runs_parquet_holds_every_runs_csv_column_with_its_values(smoke):
    """runs.parquet begins with runs.csv's header, in its order, and holds the same values
    (the isolation delays and the mission columns included): one source, metrics.runs_records."""
    import csv
    with open(smoke / "c" / "runs.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], rows[1:]
    table = pq.read_table(smoke / "ds" / "runs.parquet")
    assert table.column_names[:len(header)] == header
    assert "combined.isolation_delay_s" in header and "mission.completed" in header
    got = table.to_pylist()
    assert len(got) == len(body)
    for line, rec in zip(body, got):
        for col, text in zip(header, line):
            v = rec[col]
            if v is None:
                assert text == "", (col, text)
            elif isinstance(v, bool):
                assert text == ("true" if v else "false"), col
            elif isinstance(v, float):
                # wall_s is written to the millisecond; every other float in full (repr)
                assert float(text) == pytest.approx(v, abs=5e-4 if col == "wall_s" else 0), col
            else:
                assert text == str(v), col


def test_labels_match_the_injected_faults_tick_by_tick(smoke):
    ticks = pq.read_table(smoke / "ds" / "ticks.parquet").to_pydict()
    runs = pq.read_table(smoke / "ds" / "runs.parquet").to_pylist()
    run_col = np.array(ticks["run"])
    checked = 0
    for r in runs:
        k = run_col == r["run"]
        t = np.array(ticks["t"])[k]
        lab = np.array(ticks["label.fault"])[k]
        loc = np.array(ticks["label.location"], dtype=object)[k]
        kind = np.array(ticks["label.kind"], dtype=object)[k]
        faults = json.loads(r["faults"])
        if r["location"] is None:
            assert faults == [] and not lab.any() and all(v is None for v in loc)
            continue
        assert faults[0]["location"] == r["location"] and faults[0]["onset_s"] == r["onset_s"]
        on = lab == 1
        # a step: on from the onset's tick to the end (ticks are whole 10 ms; 8.0 s is one)
        assert np.array_equal(on, t >= r["onset_s"] - 1e-9)
        assert set(loc[on]) == {r["location"]} and set(kind[on]) == {"offset"}
        assert all(v is None for v in loc[~on]) and all(v is None for v in kind[~on])
        ch = r["location"].split(".")[1]
        if r["location"].startswith("sensor") and r["noise"] == "none":
            d = np.array(ticks[f"y.{ch}"])[k] - np.array(ticks[f"x.{ch}"])[k]
            np.testing.assert_allclose(d[on], r["magnitude"], atol=ROUNDING)
            np.testing.assert_allclose(d[~on], 0.0, atol=ROUNDING)
            checked += 1
        if r["location"].startswith("input"):
            ua = np.array(ticks[f"u_a.{ch}"])[k]
            u = np.array(ticks[f"u.{ch}"])[k]
            free = np.abs(ua) < np.abs(ua).max() - 1e-6      # the ticks not held at the limit
            assert free[on].sum() > 100 and free[~on].sum() > 100
            np.testing.assert_allclose((ua - u)[on & free], r["magnitude"], atol=ROUNDING)
            np.testing.assert_allclose((ua - u)[~on & free], 0.0, atol=ROUNDING)
            checked += 1
    assert checked == 6          # 2 sensor.x runs without noise, 4 input.left runs


def test_a_kept_run_exports_as_its_simulation(smoke, tmp_path):
    """A run read from its kept folder gives the same ticks as the same run simulated again."""
    from mujoco_rover.campaign.spec import resolve
    c = shutil.copytree(smoke / "c", tmp_path / "c")
    run = resolve("smoke").runs[3]
    assert main(["run", *run.argv(), "--out", str(c / "runs" / "run-00003"), "--no-plots"]) == 0
    assert main(["campaign-export", str(c), "--out", str(tmp_path / "ds"), "--workers", "1"]) == 0
    a = pq.read_table(smoke / "ds" / "ticks.parquet")     # pyarrow alone: the [data] extra
    b = pq.read_table(tmp_path / "ds" / "ticks.parquet")
    assert a.schema.equals(b.schema) and a.num_rows == b.num_rows
    for name in a.column_names:        # NaN equals NaN here (r_u's last tick), as in the CSV
        np.testing.assert_array_equal(a[name].to_numpy(zero_copy_only=False),
                                      b[name].to_numpy(zero_copy_only=False), err_msg=name)
    src = pq.read_table(tmp_path / "ds" / "runs.parquet").column("ticks_source").to_pylist()
    assert src[3] == "kept" and src.count("simulated") == 9


TINY = '''name = "tiny"
scenarios = ["paper-nominal"]
duration_s = 6.0
noise = ["none"]
seeds = [1, 2]
'''


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    root = tmp_path_factory.mktemp("tiny")
    (root / "tiny.toml").write_text(TINY)
    assert main(["campaign", str(root / "tiny.toml"), "--out", str(root / "c"),
                 "--workers", "1"]) == 0
    return root


def test_a_run_that_differs_from_the_ledger_stops_the_export(tiny, tmp_path, capsys):
    c = shutil.copytree(tiny / "c", tmp_path / "c")
    con = sqlite3.connect(c / "campaign.sqlite")
    score = json.loads(con.execute("SELECT score FROM runs WHERE run = 1").fetchone()[0])
    score["peaks"]["r_y.x"]["whole_run"] = 123.0          # what a run that changed would show
    con.execute("UPDATE runs SET score = ? WHERE run = 1", (json.dumps(score),))
    con.commit()
    con.close()
    capsys.readouterr()
    assert main(["campaign-export", str(c), "--out", str(tmp_path / "ds"), "--workers", "1"]) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "run 1 simulated again differs from the ledger" in err[0]
    assert "r_y.x" in err[0] and not (tmp_path / "ds").exists()


@pytest.mark.parametrize("argv, message", [
    (["NOTHING", "--out", "{tmp}/ds"], "is not a folder"),
    (["{tmp}", "--out", "{tmp}/ds"], "holds no campaign.sqlite"),
    (["{tiny}", "--out", "{tmp}/ds", "--format", "csv"], "--format must be one of parquet"),
])
def test_export_bad_input_is_one_line(tiny, tmp_path, capsys, argv, message):
    argv = [a.format(tmp=tmp_path, tiny=tiny / "c") for a in argv]
    capsys.readouterr()
    assert main(["campaign-export", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not (tmp_path / "ds").exists()


def test_export_without_pyarrow_names_the_extra(tiny, tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "pyarrow", None)      # import pyarrow -> ImportError
    monkeypatch.setitem(sys.modules, "pyarrow.parquet", None)
    capsys.readouterr()
    assert main(["campaign-export", str(tiny / "c"), "--out", str(tmp_path / "ds")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'pip install "mujoco-rover[data]"' in err[0]


def test_labels_follow_until_and_intermittent_shapes_as_the_schedule_applies_them():
    """Labels of transient, intermittent and ramped faults, against what the fault schedule
    adds to the signals at each tick (what the plant and sensors receive)."""
    from mujoco_rover.campaign.export import labels
    from mujoco_rover.faults import FaultSchedule, parse_fault_spec
    faults = [parse_fault_spec("sensor.x=0.5@2,until=4"),
              parse_fault_spec("input.right=-1@3,period=1,duty=0.3"),
              parse_fault_spec("sensor.psi=0.1@6.5,ramp=2")]
    t = np.arange(1000) * 0.01
    fault, loc, kind = labels(faults, t)
    sched = FaultSchedule(faults)
    sensor = np.array([sched.sensor_offset(x) for x in t])
    inputs = np.array([sched.input_offset(x) for x in t])
    x_on, right_on = sensor[:, 3] != 0, inputs[:, 1] != 0
    psi_on = t >= 6.5                 # a ramp starts at 0 on its onset tick, yet is active
    assert np.array_equal(fault == 1, x_on | right_on | psi_on)
    for k in range(len(t)):
        want = [f.location for f, on in zip(faults, (x_on[k], right_on[k], psi_on[k])) if on]
        assert loc[k] == ("+".join(want) or None) and (kind[k] is None) == (not want)
    assert loc[250] == "sensor.x" and loc[310] == "sensor.x+input.right"
    assert loc[340] == "sensor.x" and loc[450] is None and loc[700] == "input.right+sensor.psi"
