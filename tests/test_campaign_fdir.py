"""The campaign's ``fdir`` axis (issue 31): expansion, hash, bad values, runs.csv and
metrics.json per fdir value recomputed by hand from the rows, report.md's side-by-side table,
the fault-free twin of the same fdir value, and a resume (docs/campaigns.md)."""

from __future__ import annotations

import csv
import json
import sqlite3
from pathlib import Path

import numpy as np
import pytest

from mujoco_rover.campaign import ledger as ledger_mod
from mujoco_rover.campaign import spec as spec_mod
from mujoco_rover.campaign.outcome import missions
from mujoco_rover.cli import main

ROUTE = 'name = "zigzag"\nwaypoints = [[4.0, 3.0], [8.0, -3.0], [12.0, 3.0], [16.0, -3.0]]\n'
# 20 s runs: a motor open at 5 s is reallocated within about a second (docs/fdir.md), a
# sensor offset's correction takes about 20 s to be decided, so it is no response here.
SPEC = '''name = "fdir-axis"
scenarios = ["routes/zigzag.toml"]
duration_s = 20.0
noise = ["default"]
seeds = [7]
fdir = [false, true]
nominal_runs = 1

[[faults]]
location = "motor.fl"
kind = "open"
onsets_s = [5.0]

[[faults]]
location = "sensor.x"
magnitudes = [0.5]
onsets_s = [5.0]
'''


def write(folder: Path, text: str = SPEC) -> Path:
    (folder / "routes").mkdir(parents=True, exist_ok=True)
    (folder / "routes" / "zigzag.toml").write_text(ROUTE)
    path = folder / "spec.toml"
    path.write_text(text)
    return path


# ----------------------------------------------------------------------------- the spec

def test_the_axis_expands_per_cell_and_sets_the_runs_flags(tmp_path):
    c = spec_mod.load(write(tmp_path))
    assert [(r.fdir, r.location) for r in c.runs] == [
        (False, None), (False, "motor.fl"), (False, "sensor.x"),
        (True, None), (True, "motor.fl"), (True, "sensor.x")]
    for r in c.runs:
        assert "fdir" not in r.flags().overrides()     # as `run --fdir`'s summary.json
        assert ("--fdir" in r.argv()) is r.fdir
        assert spec_mod.scenario_for(c, r).fdir is r.fdir        # the run's scenario has it
    assert c.canonical()["run_fdir"] == [False] * 3 + [True] * 3
    assert c.grid == (1, 1, 1, 3)


def test_the_bundled_fdir_campaign_has_every_accommodated_kind_off_and_on():
    c = spec_mod.resolve("fdir")
    assert len(c.runs) == 2 * 2 * (1 + 6) == 28
    kinds = {(r.location, dict(r.fault_options).get("kind")) for r in c.runs if r.location}
    assert kinds == {("input.left", None), ("sensor.x", None), ("sensor.psi", None),
                     ("sensor.x", "dropout"), ("sensor.psi", "stuck"), ("motor.fl", "open")}
    assert {r.noise for r in c.runs} == {"default"}
    # the same runs with and without FDIR, in the same order within each cell
    on = [r.key()[:-1] for r in c.runs if r.fdir]
    assert on == [r.key() for r in c.runs if not r.fdir] and all(
        r.key()[-1] == "fdir" for r in c.runs if r.fdir)


def test_a_spec_without_the_key_hashes_as_before_and_fdir_false_is_that_spec(tmp_path):
    without = SPEC.replace("fdir = [false, true]\n", "")
    a = spec_mod.load(write(tmp_path / "a", without))
    b = spec_mod.load(write(tmp_path / "b", without.replace('seeds = [7]', 'seeds = [7]\nfdir = [false]')))
    both = spec_mod.load(write(tmp_path / "c"))
    # no trace of the axis in what the hash covers: the canonical form of before the axis
    canon = a.canonical()
    assert "run_fdir" not in canon and not any("fdir" in k for k in canon["runs"])
    assert a.hash == b.hash and a.canonical() == b.canonical()
    assert both.hash != a.hash
    # the fdir=false half of the axis is the spec without it, run for run
    assert [r.key() for r in both.runs if not r.fdir] == [r.key() for r in a.runs]


@pytest.mark.parametrize("value, expect", [
    ("[1]", "fdir must hold true and/or false, got 1"),
    ('["true"]', "fdir must hold true and/or false, got 'true'"),
    ("true", "fdir must be a list, got True"),
    ("[]", "fdir must not be empty"),
    ("[true, true]", "fdir holds True twice"),
])
def test_bad_fdir_values_are_one_line_exit_2_and_write_nothing(tmp_path, capsys, value, expect):
    path = write(tmp_path, SPEC.replace("fdir = [false, true]", f"fdir = {value}"))
    before = sorted(p.name for p in tmp_path.iterdir())
    assert main(["campaign", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("mujoco-rover: error: ") and expect in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_a_faulty_runs_recovery_reference_is_its_own_fdir_values_fault_free_run():
    # two cells that differ only in fdir, fault-free p95 0.2 (off) and 0.4 (on); a faulty run's
    # recovery curve (threshold, time from which the error stays under it) resolves against
    # the twin of its own fdir value
    def row(run, fdir, loc, p95=None):
        m = {"completed": True, "cross_track_rms_m": 0.1, "cross_track_p95_m": p95,
             "cross_track_rms_after_fault_m": None if loc is None else 0.3,
             "safe_stop_s": None, "completed_s": 19.0, "cross_track_max_m": 0.5,
             "recovery": None if loc is None else {"t_s": [5.0, 6.0], "max_m": [0.3, 0.25]}}
        return {"run": run, "scenario": "s", "noise": "default", "seed": 7, "duration_s": 20.0,
                "rover": "jackal", "fdir": fdir, "status": "done", "location": loc,
                "onset_s": None if loc is None else 5.0, "score": {"mission": m}}
    rows = [row(0, False, None, 0.2), row(1, False, "motor.fl"),
            row(2, True, None, 0.4), row(3, True, "motor.fl")]
    got = missions(rows)
    # window maxima 0.3 m at 5 s, 0.25 m at 6 s: under 0.4 m from 5 s on, never under 0.2 m
    assert got[1]["recovered_s"] is None and got[3]["recovered_s"] == 5.0
    assert got[1]["recovery_reference_m"] == 0.2 and got[3]["recovery_reference_m"] == 0.4
    from mujoco_rover.mission import recovered_from_profile
    assert got[1]["recovered_s"] == recovered_from_profile(rows[1]["score"]["mission"]["recovery"], 0.2)
    assert got[3]["recovered_s"] == recovered_from_profile(rows[3]["score"]["mission"]["recovery"], 0.4)
    # without a fault-free run of its own fdir value there is no reference, not the other's
    assert missions(rows[:2] + rows[3:])[3]["recovery_reference_m"] is None


# ----------------------------------------------------------------------------- a campaign

@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    base = tmp_path_factory.mktemp("fdir")
    path = write(base)
    out = base / "out"
    assert main(["campaign", str(path), "--out", str(out), "--workers", "1"]) == 0
    return path, out


def _csv(out: Path) -> list[dict]:
    with open(out / "runs.csv", newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def _f(v: str):
    return None if v == "" else float(v)


def test_runs_csv_and_metrics_per_fdir_value_recomputed_from_the_rows(campaign):
    path, out = campaign
    c = spec_mod.load(path)
    rows = _csv(out)
    assert [r["fdir"] for r in rows] == ["true" if r.fdir else "false" for r in c.runs]
    with ledger_mod.Ledger.open_existing(out) as led:
        led_rows = {r["run"]: r for r in led.rows()}
    assert all(r["status"] == "done" for r in led_rows.values())
    # the score carries FDIR's response count: None without FDIR, the run's records with it
    for r in c.runs:
        n = led_rows[r.run]["score"]["fdir_responses"]
        assert (n is None) is (not r.fdir), (r.run, n)
    # the motor open is reallocated with FDIR (a response in that run)
    assert led_rows[4]["score"]["fdir_responses"] >= 1
    mission = json.loads((out / "metrics.json").read_text())["mission"]
    assert set(mission) == {"false", "true"}
    for value in ("false", "true"):
        g = [r for r in rows if r["fdir"] == value]
        faulty = [r for r in g if r["location"]]

        def check(got, grp):
            fl = [r for r in grp if r["location"]]
            assert got["runs"] == len(grp) and got["faulty_runs"] == len(fl)
            assert got["completion_rate"] == pytest.approx(
                sum(r["mission.completed"] == "true" for r in grp) / len(grp))
            assert got["safe_stop_rate"] == pytest.approx(
                sum(r["mission.safe_stop_s"] != "" for r in grp) / len(grp))
            after = [_f(r["mission.cross_track_rms_after_fault_m"]) for r in fl]
            after = [a for a in after if a is not None]
            if after:
                assert got["cross_track_rms_after_fault_m"]["median"] == pytest.approx(np.median(after))
                assert got["cross_track_rms_after_fault_m"]["p95"] == pytest.approx(np.percentile(after, 95))
            else:
                assert got["cross_track_rms_after_fault_m"]["median"] is None
            rec = [_f(r["mission.recovered_s"]) - _f(r["onset_s"]) for r in fl
                   if r["mission.recovered_s"] != ""]
            assert got["time_to_recover_s"]["median"] == (pytest.approx(np.median(rec)) if rec else None)
            n = [led_rows[int(r["run"])]["score"]["fdir_responses"] for r in grp]
            assert got["responses"] == (None if value == "false" else sum(n))
            assert got["runs_with_responses"] == (None if value == "false"
                                                  else sum(1 for k in n if k > 0))
            # the responses wrong findings triggered: counted with FDIR only
            nw = [led_rows[int(r["run"])]["score"]["fdir_wrong_responses"] for r in grp]
            if value == "false":
                assert got["wrong_findings"] is None and nw == [None] * len(grp)
            else:
                w = got["wrong_findings"]
                assert w["runs_counted"] == len(grp) and w["responses"] == sum(nw)
                assert w["runs"] == sum(1 for k in nw if k > 0)
        check(mission[value]["all"], g)
        check(mission[value]["fault_free"], [r for r in g if not r["location"]])
        for loc in {r["location"] for r in faulty}:
            check(mission[value]["per_location"][loc], [r for r in faulty if r["location"] == loc])
        wall = sum(float(led_rows[int(r["run"])]["wall_s"]) for r in g)
        sim = sum(float(led_rows[int(r["run"])]["duration_s"]) for r in g)
        assert mission[value]["wall_s_per_simulated_s"] == pytest.approx(wall / sim)


def test_report_shows_fdir_against_no_fdir_side_by_side(campaign):
    _, out = campaign
    mission = json.loads((out / "metrics.json").read_text())["mission"]
    text = (out / "report.md").read_text()
    table = text[text.index("FDIR against no FDIR"):].split("\n\n")[1].splitlines()
    assert [line.split(" | ")[0] for line in table[2:]] == ["| all", "| fault-free", "| motor.fl",
                                                          "| sensor.x"]
    row = next(line for line in table if line.startswith("| motor.fl | "))
    off, on = (mission[v]["per_location"]["motor.fl"] for v in ("false", "true"))
    pct = lambda v: "-" if v is None else f"{100 * v:.1f} %"      # noqa: E731
    assert row.split(" | ")[1] == f"{pct(off['completion_rate'])} / {pct(on['completion_rate'])}"
    assert row.rstrip(" |").split(" | ")[-1] == str(on["responses"])


def test_a_resume_runs_only_the_missing_fdir_runs_and_gives_the_same_results(campaign, tmp_path):
    path, out = campaign
    copy = tmp_path / "resumed"
    copy.mkdir()
    con = sqlite3.connect(out / "campaign.sqlite")
    con.execute(f"VACUUM INTO '{copy / 'campaign.sqlite'}'")
    con.close()
    c = spec_mod.load(path)
    lost = [r.run for r in c.runs if r.fdir][1:]          # as if killed during the FDIR half
    con = sqlite3.connect(copy / "campaign.sqlite")
    con.execute(f"DELETE FROM runs WHERE run IN ({','.join(map(str, lost))})")
    con.commit()
    con.close()
    assert main(["campaign", str(path), "--out", str(copy), "--workers", "1"]) == 0

    def strip(rows):      # everything but the wall time, which differs between executions
        return [{k: v for k, v in r.items() if k != "wall_s"} for r in rows]
    assert strip(_csv(copy)) == strip(_csv(out))
    m0 = json.loads((out / "metrics.json").read_text())["mission"]
    m1 = json.loads((copy / "metrics.json").read_text())["mission"]
    for m in (m0, m1):
        for v in m.values():
            v.pop("wall_s_per_simulated_s")
    assert m1 == m0


def test_an_fdir_run_of_the_campaign_equals_mujoco_rover_run_fdir(campaign, tmp_path):
    path, out = campaign
    c = spec_mod.load(path)
    r = c.runs[4]                        # the motor open, FDIR on
    assert (r.fdir, r.location) == (True, "motor.fl") and r.argv()[-1] == "--fdir"
    argv = r.argv()
    argv[0] = str(path.parent / argv[0])
    single = tmp_path / "single"
    assert main(["run", *argv, "--out", str(single), "--no-plots"]) == 0
    diag = json.loads((single / "diagnosis.json").read_text())
    summary = json.loads((single / "summary.json").read_text())
    with ledger_mod.Ledger.open_existing(out) as led:
        score = [row for row in led.rows() if row["run"] == 4][0]["score"]
    assert score["fdir_responses"] == len(diag["responses"]) >= 1
    assert diag["responses"][0]["response"] == "reallocate"
    combined = score["diagnoses"]["combined"]
    assert combined == {k: diag[k] for k in combined}
    kept = {k: v for k, v in score["mission"].items() if k != "recovery"}
    assert kept == {k: summary["mission"][k] for k in kept}


# ----------------------------------------------------------------------------- wrong findings

def test_a_wrong_finding_is_a_location_or_kind_the_runs_fault_does_not_have():
    from mujoco_rover.campaign.score import wrong_finding, wrong_finding_responses
    from mujoco_rover.faults import parse_fault_spec
    faults = (parse_fault_spec("motor.fl:open@6"),)

    def f(loc, kind, decided=8.0):
        return {"location": loc, "kind": kind, "onset_s": 6.0, "magnitude": None,
                "decided_s": decided}
    assert not wrong_finding(f("motor.fl", "open"), faults)
    assert not wrong_finding(f("motor.fl", "unknown"), faults)      # claims no kind
    assert wrong_finding(f("motor.fl", "gain"), faults)             # the kind wrong
    assert wrong_finding(f("motor.rl", "open"), faults)             # the location wrong
    assert wrong_finding(f("motor.fl", "open", decided=5.0), faults)   # before the onset
    assert not wrong_finding({"location": None, "kind": "not_isolated"}, faults)
    assert wrong_finding(f("sensor.x", "stuck"), ())                # fault-free: every one
    recs = [{"response": "reallocate", "finding": f("motor.rl", "open")},
            {"response": "hold", "finding": None, "why": "reverted"},   # FDIR's own
            {"response": "cut", "finding": None},
            {"response": "reallocate", "finding": f("motor.fl", "open")}]
    assert wrong_finding_responses(recs, faults) == recs[:1]


class _Injected:
    """The onboard diagnosis with one wrong finding added at ``event["t_s"]`` (as
    tests/test_fdir.py's revert tests do)."""

    def __init__(self, obj, event):
        self._obj, self._event = obj, event

    def __getattr__(self, name):
        return getattr(self._obj, name)

    def step(self, y, u, t, **kw):
        events = self._obj.step(y, u, t, **kw)
        return events + [dict(self._event)] if abs(t - self._event["t_s"]) < 1e-6 else events


def test_wrong_findings_counted_per_fdir_value_and_in_the_report(monkeypatch):
    """A run whose FDIR acted on a wrong finding (injected: "motor.fl open" on a healthy rover
    at 8 s, which the check reverts to a hold) and a run with the right one (a real
    motor.fl:open, reallocated), scored as a campaign scores them: metrics.json's mission block
    counts the wrong finding's response and the mission of its run, report.md shows them."""
    import mujoco_rover.onboard_inputs as oi
    from mujoco_rover.campaign import report
    from mujoco_rover.campaign.metrics import mission_metrics
    from mujoco_rover.campaign.score import score
    from mujoco_rover.faults import parse_fault_spec
    from mujoco_rover.pipeline import run_scenario
    from mujoco_rover.scenario import Scenario
    route = ((10.0, 0.0), (10.0, 10.0), (0.0, 10.0))

    def scored(run, fault, inject):
        s = Scenario(name="wrong", duration_s=16.0, seed=3, noise="default", waypoints=route,
                     fdir=True, faults=() if fault is None else (parse_fault_spec(fault),))
        monkeypatch.undo()
        if inject:
            real = oi.onboard_diagnosis_for
            ev = {"event": "finding", "t_s": 8.0, "location": "motor.fl", "kind": "open",
                  "onset_s": 7.0, "magnitude": None, "decided_s": 8.0}
            monkeypatch.setattr(oi, "onboard_diagnosis_for",
                                lambda *a, **k: _Injected(real(*a, **k), ev))
        res = run_scenario(s)[0]
        sc = score(res)
        return res, {"run": run, "scenario": "wrong", "noise": "default", "seed": 3,
                     "duration_s": 16.0, "rover": "jackal", "fdir": True, "status": "done",
                     "location": None if fault is None else "motor.fl",
                     "onset_s": None if fault is None else 6.0, "magnitude": None,
                     "wall_s": 1.0, "score": sc}
    free, r0 = scored(0, None, False)
    wrong, r1 = scored(1, None, True)          # a second fault-free run: the wrong finding
    right, r2 = scored(2, "motor.fl:open@6", False)
    monkeypatch.undo()
    assert [r["response"] for r in wrong.fdir.responses][:2] == ["reallocate", "hold"]
    assert r0["score"]["fdir_wrong_responses"] == 0 and r0["score"]["fdir_responses"] == 0
    assert r1["score"]["fdir_wrong_responses"] == 1           # the reallocation; not the hold
    assert [r["response"] for r in right.fdir.responses] == ["reallocate"]
    assert r2["score"]["fdir_wrong_responses"] == 0
    m = mission_metrics([r0, r1, r2])["true"]
    w = m["all"]["wrong_findings"]
    assert w["runs_counted"] == 3 and w["responses"] == 1 and w["runs"] == 1
    # what it did to that run's mission: stopped (the hold), not completed
    assert w["completion_rate"] == 0.0 and w["safe_stop_rate"] == 1.0
    assert w["cross_track_rms_m"]["median"] == pytest.approx(
        r1["score"]["mission"]["cross_track_rms_m"])
    assert w["cross_track_rms_after_fault_m"]["median"] is None      # a fault-free run
    assert m["fault_free"]["wrong_findings"]["responses"] == 1
    assert m["per_location"]["motor.fl"]["wrong_findings"]["responses"] == 0
    lines = report.mission_section({"true": m})
    header = next(line for line in lines if line.startswith("| group |"))
    cells = [c.strip() for c in header.strip("|").split("|")]
    row = next(line for line in lines if line.startswith("| FDIR: all |"))
    vals = [c.strip() for c in row.strip("|").split("|")]
    assert vals[cells.index("to wrong findings")] == "1"
    assert vals[cells.index("their completion")] == "0.0 %"
