"""Issue 31's mission outcome (mujoco_rover.mission): the cross-track error against the active
leg, completed / completed_s, recovered_s with and without a fault-free twin, and the campaign's
runs.csv columns and metrics.json block recomputed here from the rows by plain loops."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from mujoco_rover import mission, output, runner, scenario
from mujoco_rover.campaign.metrics import (RUNS_CSV_MISSION, compute_metrics, runs_csv_columns,
                                           write_runs_csv)
from mujoco_rover.campaign.outcome import missions
from mujoco_rover.cli import main
from mujoco_rover.faults import FaultSpec

# ------------------------------------------------------------------------ cross-track


def test_cross_track_of_a_straight_line_path():
    """One leg along +x from the start (0, 0) to (10, 0): the error is |y|, whichever side,
    before, on and beyond the leg's ends (the leg's line, as guidance's e)."""
    xy = np.array([[0.0, 0.0], [3.0, 0.5], [5.0, -2.0], [-1.0, 1.5], [12.0, -0.25]])
    e = mission.cross_track(xy, [[10.0, 0.0]], (0.0, 0.0, 0.0), np.zeros(5, dtype=int))
    assert e.tolist() == [0.0, 0.5, 2.0, 1.5, 0.25]


def test_cross_track_follows_the_active_leg_and_keeps_the_last_one():
    """Legs start -> (4, 0) -> (4, 4) -> (0, 4) (a start off the origin): the error is against
    the leg of the active waypoint, the last leg once the route is finished (active == n); a
    diagonal leg's error is the perpendicular distance (3-4-5 triangle)."""
    wps = [[4.0, 0.0], [4.0, 4.0], [0.0, 4.0]]
    xy = np.array([[2.0, 1.0], [2.0, 1.0], [2.0, 1.0], [2.0, 1.0]])
    e = mission.cross_track(xy, wps, (0.0, 0.0), np.array([0, 1, 2, 3]))
    assert e.tolist() == [1.0, 2.0, 3.0, 3.0]
    # leg (0, 0) -> (3, 4): the point (4, -3) is 5 m from the origin, perpendicular to it
    assert mission.cross_track([[4.0, -3.0]], [[3.0, 4.0]], (0.0, 0.0), [0])[0] == pytest.approx(5.0)
    # a waypoint on top of the previous one: the distance to it
    assert mission.cross_track([[3.0, 4.0]], [[0.0, 0.0]], (0.0, 0.0), [0])[0] == pytest.approx(5.0)


def test_nearest_leg_distance_takes_the_closest_segment_whichever_is_active():
    """An L-shaped route (0,0) -> (10,0) -> (10,10): a point is as far off the route as the
    nearest point of either leg, clipped at the legs' ends (Euclidean geometry, exact)."""
    wp, start = np.array([[10.0, 0.0], [10.0, 10.0]]), (0.0, 0.0, 0.0)
    xy = np.array([[5.0, 2.0],     # above leg 1: 2 m
                   [12.0, 5.0],    # right of leg 2: 2 m
                   [9.0, 1.0],     # inside the corner: 1 m from both
                   [-3.0, 4.0],    # before the start: 5 m from (0, 0)
                   [10.0, 13.0]])  # past the end: 3 m from (10, 10)
    np.testing.assert_allclose(mission.nearest_leg_distance(xy, wp, start),
                               [2.0, 2.0, 1.0, 5.0, 3.0], atol=1e-12)
    # the active-leg measure differs where the rover is nearer another leg than its own
    assert mission.cross_track(xy[:1], wp, start, np.array([1]))[0] == pytest.approx(5.0)


def test_cross_track_is_the_error_guidance_steers():
    """On a real run the per-tick error is |guidance's cross| recomputed from its own leg
    bookkeeping (ideal sensors: the measured pose is the true one)."""
    s = scenario.bundled("paper-nominal").replace(duration_s=20.0)
    r = runner.run(s, plant_factory=runner.analytic_plant, onboard=False)
    e = mission.cross_track(r.x[:, 3:5], r.waypoints, s.start, r.active_wp)
    wp = r.waypoints
    for k in range(0, len(r.t), 97):
        a = int(r.active_wp[k])
        p0 = np.asarray(s.start[:2]) if a == 0 else wp[a - 1]
        d = wp[a] - p0
        rel = r.x[k, 3:5] - p0
        assert e[k] == pytest.approx(abs(d[0] * rel[1] - d[1] * rel[0]) / math.hypot(*d),
                                     rel=1e-12, abs=1e-12)
    assert 0.0 < e.max() < 1.0     # a serpentine followed by LOS: centimetres to decimetres


# ------------------------------------------------------------------- completed / completed_s

def _short(duration_s: float, faults=()):
    return scenario.Scenario(name="short", duration_s=duration_s, waypoints=((4.0, 0.0), (4.0, 4.0)),
                             faults=tuple(faults))


def test_completed_on_a_short_run_and_not_when_cut_short():
    full = runner.run(_short(14.0), onboard=False)
    m = output.summarise(full)["mission"]
    assert m["completed"] is True
    k = int(np.flatnonzero(full.active_wp == 2)[0])       # the tick the last circle was entered
    assert m["completed_s"] == pytest.approx(full.t[k], abs=1e-9)
    assert m["completed_s"] == pytest.approx(full.reached_s[-1], abs=1e-9)
    e = mission.cross_track(full.x[:, 3:5], full.waypoints, (0, 0), full.active_wp)[:k]
    assert m["cross_track_rms_m"] == pytest.approx(float(np.sqrt(np.mean(e ** 2))), rel=1e-12)
    assert m["cross_track_max_m"] == pytest.approx(float(e.max()), rel=1e-12)
    assert m["cross_track_rms_after_fault_m"] is None and m["recovered_s"] is None
    assert m["safe_stop_s"] is None
    cut = output.summarise(runner.run(_short(m["completed_s"] - 1.0), onboard=False))["mission"]
    assert cut["completed"] is False and cut["completed_s"] is None


# ------------------------------------------------------------------------------ recovery

def _straight(offsets: np.ndarray, dt: float = 0.01):
    """A rover on the x axis at 1 m/s with the given lateral offsets: its error is |offset|."""
    t = np.arange(len(offsets)) * dt
    xy = np.column_stack([t, offsets])
    return t, xy


def test_recovered_s_set_when_the_error_comes_back_and_null_when_it_does_not():
    t, xy = _straight(np.r_[np.zeros(1000), np.full(300, 0.8), np.full(1700, 0.02)])
    args = ([[1000.0, 0.0]], (0.0, 0.0), np.zeros(len(t), dtype=int), np.array([np.nan]))
    m, profile = mission.evaluate(t, xy, *args, [10.0], reference_p95_m=0.05)
    assert m["recovered_s"] == pytest.approx(13.0)      # the first tick back under 5 cm
    assert m["recovery_reference_m"] == 0.05
    assert m["cross_track_rms_after_fault_m"] == pytest.approx(
        math.sqrt((300 * 0.64 + 1700 * 0.0004) / 2000), rel=1e-12)
    # the same run against a tighter reference than it ever gets under: never recovered
    assert mission.evaluate(t, xy, *args, [10.0], reference_p95_m=0.01)[0]["recovered_s"] is None
    # without a twin there is no reference: null, whatever the run did
    assert mission.evaluate(t, xy, *args, [10.0])[0]["recovered_s"] is None
    # an error back under the reference for less than 5 s before the run ends: not recovered
    t2, xy2 = _straight(np.r_[np.zeros(1000), np.full(1600, 0.8), np.full(400, 0.02)])
    assert mission.evaluate(t2, xy2, *args, [10.0], 0.05)[0]["recovered_s"] is None
    # fault-free: no after-fault figures at all
    m0, p0 = mission.evaluate(t, xy, *args, [], 0.05)
    assert m0["recovered_s"] is None and m0["cross_track_rms_after_fault_m"] is None and p0 is None


def test_the_recovery_curve_gives_the_brute_force_recovered_s_at_any_reference():
    """A campaign stores the curve and learns the reference later: the curve's answer is the
    definition's, computed tick by tick, at every reference (at the millimetre)."""
    rng = np.random.default_rng(5)
    e = np.abs(np.cumsum(rng.normal(0, 0.004, 3000))) + 0.01
    t, xy = _straight(e)
    onset = 7.5
    profile = mission.recovery_profile(t, e, onset)
    assert len(profile["t_s"]) <= math.ceil(e.max() / mission.RESOLUTION_M) + 1
    span = 500
    for ref in np.r_[rng.uniform(0.0, e.max() + 0.01, 40), 0.0]:
        want = None
        for j in range(750, len(e) - span):
            if math.ceil(round(e[j:j + span + 1].max() / 1e-3, 6)) * 1e-3 < ref:
                want = t[j]
                break
        got = mission.recovered_from_profile(profile, float(ref))
        assert (got is None and want is None) or got == pytest.approx(want, abs=1e-9), ref


def test_run_simulates_the_fault_free_twin_for_recovered_s(tmp_path):
    """`mujoco-rover run --twin` with a fault: the reference is the twin's p95 (the same
    scenario fault-free), and recovered_s is what the definition gives against it;
    deterministic. Without --twin there is no reference and recovered_s is null."""
    argv = ["run", "paper-nominal", "--duration", "25", "--noise", "default", "--seed", "3",
            "--fault", "input.left=-1@10", "--no-plots", "--quiet", "--twin"]
    assert main(argv + ["--out", str(tmp_path / "a")]) == 0
    m = json.loads((tmp_path / "a" / "summary.json").read_text())["mission"]
    twin = runner.run(scenario.bundled("paper-nominal").replace(duration_s=25.0, noise="default",
                                                                seed=3), onboard=False)
    ref = mission.reference_p95(twin)
    assert m["recovery_reference_m"] == ref and ref > 0
    faulty = runner.run(twin.scenario.replace(faults=(FaultSpec("input.left", -1.0, 10.0),)),
                        onboard=False)
    assert m == mission.of_result(faulty, ref)[0]
    assert m["cross_track_rms_after_fault_m"] > 0 and m["safe_stop_s"] is None
    assert main(argv + ["--out", str(tmp_path / "b")]) == 0
    assert (tmp_path / "a" / "summary.json").read_text() == (tmp_path / "b" / "summary.json").read_text()
    assert main(argv[:-1] + ["--out", str(tmp_path / "c")]) == 0
    plain = json.loads((tmp_path / "c" / "summary.json").read_text())["mission"]
    assert plain["recovered_s"] is None and plain["recovery_reference_m"] is None
    assert plain["cross_track_rms_after_fault_m"] == m["cross_track_rms_after_fault_m"]


# ------------------------------------------------------------- runs.csv and metrics.json

def _row(run, loc, onset, mission_record, *, scenario_="r1", seed=1, status="done", fdir=None):
    score = None if status != "done" else {"diagnoses": {}, "roc": {}, "peaks": {}}
    if score is not None and mission_record is not None:
        score["mission"] = mission_record
    row = {"run": run, "scenario": scenario_, "noise": "default", "seed": seed, "location": loc,
           "magnitude": None if loc is None else 1.0, "onset_s": onset, "duration_s": 60.0,
           "status": status, "error": None, "wall_s": 1.0, "score": score, "rover": "jackal"}
    if fdir is not None:
        row["fdir"] = fdir
    return row


def _record(completed, rms, p95, after=None, curve=None):
    return {"completed": completed, "completed_s": 50.0 if completed else None,
            "cross_track_rms_m": rms, "cross_track_max_m": 2 * rms, "cross_track_p95_m": p95,
            "cross_track_rms_after_fault_m": after, "safe_stop_s": None,
            "recovery": None if curve is None else {"t_s": [c[0] for c in curve],
                                                     "max_m": [c[1] for c in curve]}}


def _rows():
    return [
        _row(0, None, None, _record(True, 0.05, 0.10)),                       # twin of 1, 2
        _row(1, "sensor.x", 30.0, _record(True, 0.05, 0.2, 0.30, [(30.0, 0.4), (34.5, 0.09)])),
        _row(2, "input.left", 30.0, _record(False, 0.5, 0.9, 0.70, [(30.0, 1.2), (40.0, 0.5)])),
        _row(3, "sensor.x", 30.0, _record(False, 0.5, 0.9, 1.10, [(30.0, 0.01)]), scenario_="r2"),
        _row(4, "sensor.x", 30.0, None),          # a row of a ledger from before the record
        _row(5, "sensor.x", 30.0, None, status="failed"),
        _row(6, None, None, _record(True, 0.07, 0.12), scenario_="r3", seed=9),
        _row(7, "input.left", 30.0, _record(True, 0.1, 0.2, 0.15, [(30.0, 0.3), (31.0, 0.11)]),
             scenario_="r3", seed=9),
    ]


def test_runs_csv_has_the_mission_columns_last_and_consistent(tmp_path):
    rows = _rows()
    path = tmp_path / "runs.csv"
    write_runs_csv(rows, path)
    with open(path, newline="", encoding="utf-8") as fh:
        table = list(csv.reader(fh))
    header, body = table[0], table[1:]
    assert header == runs_csv_columns([]) and tuple(header[-5:]) == RUNS_CSV_MISSION
    assert RUNS_CSV_MISSION == ("fdir", "mission.completed", "mission.cross_track_rms_after_fault_m",
                                "mission.recovered_s", "mission.safe_stop_s")
    rec = {int(b[0]): dict(zip(header, b)) for b in body}
    assert all(r["fdir"] == "false" for r in rec.values())
    assert [rec[i]["mission.completed"] for i in range(8)] == ["true", "true", "false", "false",
                                                              "", "", "true", "true"]
    assert rec[1]["mission.cross_track_rms_after_fault_m"] == "0.3"
    assert rec[1]["mission.recovered_s"] == "34.5"      # under the twin's 0.10 from 34.5 s
    assert rec[2]["mission.recovered_s"] == ""          # never under 0.10
    assert rec[3]["mission.recovered_s"] == ""          # no fault-free run of route r2
    assert rec[7]["mission.recovered_s"] == "31.0"      # its own twin (r3, seed 9): 0.12
    assert rec[0]["mission.recovered_s"] == "" and rec[0]["mission.cross_track_rms_after_fault_m"] == ""
    assert all(r["mission.safe_stop_s"] == "" for r in rec.values())


def test_metrics_mission_block_recomputed():
    rows = _rows()
    ms = missions(rows)
    assert ms[4] is None and ms[5] is None
    assert ms[3]["recovery_reference_m"] is None and ms[1]["recovery_reference_m"] == 0.10
    block = compute_metrics(rows)["mission"]
    assert list(block) == ["false"]
    a = block["false"]["all"]
    assert a["runs"] == 6 and a["faulty_runs"] == 4            # rows 4, 5 have no record
    assert a["completion_rate"] == pytest.approx(4 / 6)
    after = sorted([0.30, 0.70, 1.10, 0.15])
    assert a["cross_track_rms_after_fault_m"]["median"] == pytest.approx(np.median(after))
    assert a["cross_track_rms_after_fault_m"]["p95"] == pytest.approx(np.percentile(after, 95))
    assert a["recovery_judged_runs"] == 3 and a["recovered_rate"] == pytest.approx(2 / 3)
    assert a["time_to_recover_s"]["median"] == pytest.approx(np.median([4.5, 1.0]))
    assert a["safe_stop_rate"] == 0.0
    assert a["fault_free_cross_track_rms_m"]["median"] == pytest.approx(0.06)
    ff = block["false"]["fault_free"]
    assert ff["runs"] == 2 and ff["completion_rate"] == 1.0 and ff["faulty_runs"] == 0
    per = block["false"]["per_location"]
    assert sorted(per) == ["input.left", "sensor.x"]
    assert per["sensor.x"]["runs"] == 2 and per["sensor.x"]["completion_rate"] == 0.5
    assert per["sensor.x"]["recovered_rate"] == 1.0 and per["sensor.x"]["recovery_judged_runs"] == 1
    assert per["input.left"]["time_to_recover_s"]["median"] == pytest.approx(1.0)
    # an fdir axis (when the response exists): each value is its own block, with its own twins
    on = [dict(r, fdir=True, run=r["run"] + 100) for r in rows]
    both = compute_metrics(rows + on)["mission"]
    assert list(both) == ["false", "true"] and both["true"] == block["false"]
    # no record anywhere (an old ledger): zero runs, null rates, and no report section
    old_block = compute_metrics([_row(0, "sensor.x", 30.0, None)])["mission"]
    old = old_block["false"]["all"]
    assert old["runs"] == 0 and old["completion_rate"] is None
    from mujoco_rover.campaign.report import mission_section
    assert mission_section(old_block) == []
    text = "\n".join(mission_section(both))
    assert "## Mission outcome" in text
    # p95 of 0.30 and 1.10: 0.30 + 0.95 x 0.80 = 1.06
    assert "| no FDIR: sensor.x | 2 | 50.0 % | 0.700 | 1.060 | 100.0 % | 4.50 | 0.0 % |" in text
    assert "| FDIR: all | 6 |" in text


def test_a_scored_run_carries_its_mission_record():
    """campaign.score.score keeps the summary's block, less what needs the twin, plus the
    recovery curve the campaign resolves it from."""
    from mujoco_rover.campaign.score import score
    s = scenario.bundled("paper-nominal").replace(duration_s=20.0,
                                                  faults=(FaultSpec("sensor.x", 1.0, 10.0),))
    r = runner.run(s)
    rec = score(r)["mission"]
    block, profile = mission.of_result(r)
    assert rec["recovery"] == profile and profile["t_s"][0] == pytest.approx(10.0)
    assert {k: v for k, v in rec.items() if k != "recovery"} == {
        k: v for k, v in block.items() if k not in ("recovered_s", "recovery_reference_m")}
    json.dumps(rec, allow_nan=False)       # what the ledger stores


def test_a_ledger_from_before_the_mission_record_resumes_and_reports(tmp_path):
    """Rows written without ``mission`` (an older ledger) stay readable: the campaign resumes on
    the same folder, the new rows carry the record, runs.csv leaves the old rows' mission cells
    empty and the mission statistics count the new rows only."""
    import mujoco

    from mujoco_rover.campaign.ledger import Ledger
    from mujoco_rover.campaign.metrics import write_outputs
    from mujoco_rover.campaign.spec import from_toml_text
    c = from_toml_text('name = "old"\nscenarios = ["paper-nominal"]\nduration_s = 20.0\n'
                       'noise = ["none"]\nseeds = [1]\n[[faults]]\nlocation = "sensor.x"\n'
                       'magnitudes = [1.0]\nonsets_s = [10.0]\n')
    fault_free, faulty = c.runs
    with Ledger.open_for(tmp_path, c, mujoco_version=mujoco.__version__, detectors=[]) as led:
        led.record(fault_free, status="done", error=None, wall_s=1.0,
                   score={"diagnoses": {}, "roc": {}, "peaks": {}})        # no mission
    with Ledger.open_for(tmp_path, c, mujoco_version=mujoco.__version__, detectors=[]) as led:
        assert led.finished() == {0}                                       # resumed
        led.record(faulty, status="done", error=None, wall_s=1.0,
                   score={"diagnoses": {}, "roc": {}, "peaks": {},
                          "mission": _record(True, 0.1, 0.2, 0.3, [(10.0, 0.05)])})
        rows = list(led.rows())
        metrics = write_outputs(rows, tmp_path, spec=led.spec(), wall_s=1.0)
    with open(tmp_path / "runs.csv", newline="", encoding="utf-8") as fh:
        rec = list(csv.DictReader(fh))
    assert rec[0]["mission.completed"] == "" and rec[1]["mission.completed"] == "true"
    assert rec[1]["mission.recovered_s"] == ""        # its twin has no record: no reference
    a = metrics["mission"]["false"]["all"]
    assert a["runs"] == 1 and a["recovery_judged_runs"] == 0 and a["recovered_rate"] is None
