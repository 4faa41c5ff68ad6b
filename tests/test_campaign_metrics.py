"""metrics.json and runs.csv (issue 20, item 4): recomputed here independently, by plain loops,
from rows of real short runs scored by score() and from hand-built rows for the edge cases
(failed runs, a campaign without faulty runs, a run with two findings, early alarms, the 95 %
rule of min_detectable)."""

from __future__ import annotations

import csv
import math

import pytest

from mujoco_rover import runner, scenario
from mujoco_rover.campaign.metrics import (RUNS_CSV_COLUMNS, SCHEMA, compute_metrics,
                                           write_runs_csv)
from mujoco_rover.campaign.score import ROC_SCALES, score
from mujoco_rover.faults import FaultSpec

# ------------------------------------------------------------------------------ the rows


def _real_rows() -> list[dict]:
    """Short runs of the serpentine, scored: fault-free with and without noise, faults the
    detectors isolate, and a fault too small to be seen."""
    base = scenario.bundled("paper-nominal").replace(duration_s=40.0)
    cases = [(None, None, None, "none", 0), (None, None, None, "default", 2),
             ("input.left", -1.0, 25.0, "none", 0), ("input.left", -0.3, 25.0, "none", 0),
             ("sensor.x", 1.0, 25.0, "default", 1), ("sensor.u", 0.2, 22.0, "none", 0)]
    rows = []
    for i, (loc, mag, onset, noise, seed) in enumerate(cases):
        faults = (FaultSpec(loc, mag, onset),) if loc else ()
        s = base.replace(noise=noise, seed=seed, faults=faults)
        rows.append({"run": i, "scenario": s.name, "noise": noise, "seed": seed,
                     "location": loc, "magnitude": mag, "onset_s": onset,
                     "duration_s": s.duration_s, "status": "done", "error": None,
                     "wall_s": 1.0 + i, "score": score(runner.run(s))})
    return rows


def _det(alarm: float | None, findings=(), alarms=None) -> dict:
    """A detector dict: an alarm time (or None) and (location, magnitude, onset, detected)."""
    d = {"alarm": {"raised": alarm is not None, "first_s": alarm},
         "diagnosis": [{"location": loc, "magnitude": m, "onset_s": on, "detected_s": dt,
                        "residual": "r_y.x"} for loc, m, on, dt in findings],
         "signature": [], "isolation": {"isolated": bool(findings) or alarm is None,
                                        "candidates": []},
         "residuals": {}}
    if alarms is not None:
        d["alarms"] = alarms
    return d


def _row(i, loc, mag, onset, dets: dict, *, status="done", duration=60.0, roc_alarms=None):
    sc = None
    if status == "done":
        roc = {m: {"scales": list(ROC_SCALES),
                   "first_alarm_s": (roc_alarms or {}).get(
                       m, [d["alarm"]["first_s"]] * len(ROC_SCALES))}
               for m, d in dets.items()}
        sc = {"diagnoses": dets, "roc": roc, "peaks": {}}
    return {"run": i, "scenario": "hand", "noise": "none", "seed": i, "location": loc,
            "magnitude": mag, "onset_s": onset, "duration_s": duration, "status": status,
            "error": None if status == "done" else "PhysicsError: boom", "wall_s": 0.5,
            "score": sc}


def _hand_rows() -> list[dict]:
    rows = [
        # two findings, one of them right: not isolated exactly, and a wrong isolation
        _row(0, "sensor.x", -1.0, 30.0, {"combined": _det(30.5, [("sensor.x", -0.9, 30.1, 30.5),
                                                                   ("sensor.y", 0.3, 30.2, 31.0)])}),
        # an early alarm, isolated correctly (still not a detection)
        _row(1, "sensor.x", -1.0, 30.0, {"combined": _det(12.0, [("sensor.x", -1.1, 11.0, 12.0)])}),
        # alarm, not isolated
        _row(2, "sensor.x", -0.5, 30.0, {"combined": _det(33.0)}),
        # missed
        _row(3, "sensor.x", 0.5, 30.0, {"combined": _det(None)}),
        # detected, isolated right, size and onset errors
        _row(4, "sensor.x", 0.5, 30.0, {"combined": _det(30.3, [("sensor.x", 0.55, 30.02, 30.3)])}),
        # finding reported before the onset although the alarm came after (no isolation delay)
        _row(5, "sensor.x", 0.5, 30.0, {"combined": _det(30.2, [("sensor.x", 0.5, 29.0, 29.9)])}),
        # failed runs: counted, never scored
        _row(6, "sensor.x", 0.5, 30.0, {}, status="failed"),
        _row(7, None, None, None, {}, status="failed"),
        # fault-free: one with two reported alarms, one quiet, one wrong finding
        _row(8, None, None, None, {"combined": _det(40.0, alarms=[40.0, 70.0])}, duration=100.0),
        _row(9, None, None, None, {"combined": _det(None)}, duration=80.0),
        _row(10, None, None, None, {"combined": _det(50.0, [("input.left", -0.7, 49.0, 50.0)])}),
    ]
    # a magnitude with 20 runs, 19 right: passes the 95 % rule; one with 20 runs, 18 right: fails
    i = 11
    for mag, good in ((-0.2, 19), (-0.1, 18)):
        for k in range(20):
            ok = k < good
            rows.append(_row(i, "input.left", mag, 20.0,
                             {"combined": _det(21.0, [("input.left" if ok else "sensor.u",
                                                       mag, 20.0, 21.0)])}))
            i += 1
    # a ROC with varying alarms: alarm early at low scales, late at high scales, none at the top
    early_late = [10.0] * 5 + [31.0] * 15 + [None] * 6
    rows.append(_row(i, "sensor.y", 1.0, 30.0, {"combined": _det(31.0, [("sensor.y", 1.0, 30.0, 31.0)])},
                     roc_alarms={"combined": early_late}))
    return rows


# ------------------------------------------------------------------ the independent recompute


def _pct(x, q):
    x = sorted(x)
    pos = q / 100 * (len(x) - 1)
    lo = math.floor(pos)
    hi = min(lo + 1, len(x) - 1)
    return x[lo] + (pos - lo) * (x[hi] - x[lo])


def _summ(x, keys):
    if not x:
        return {k: None for k in keys}
    out = {"mean": sum(x) / len(x), "median": _pct(x, 50), "p95": _pct(x, 95)}
    return {k: out[k] for k in keys}


def _expected_group(rows, method):
    n_f = n_n = 0
    det = early = missed = correct = wrong = notiso = fa = alarms = 0
    hours = 0.0
    dd, idl, oe, se = [], [], [], []
    for r in rows:
        if r["status"] != "done" or r["score"] is None or method not in r["score"]["diagnoses"]:
            continue
        d = r["score"]["diagnoses"][method]
        raised = d["alarm"]["raised"]
        first = d["alarm"]["first_s"]
        locs = [f["location"] for f in d["diagnosis"]]
        if r["location"] is None:
            n_n += 1
            hours += r["duration_s"] / 3600
            if raised:
                fa += 1
                alarms += len(d["alarms"]) if "alarms" in d else 1
            continue
        n_f += 1
        if not raised:
            missed += 1
        elif first >= r["onset_s"]:
            det += 1
            dd.append(first - r["onset_s"])
        else:
            early += 1
        if locs == [r["location"]]:
            correct += 1
            f = d["diagnosis"][0]
            decided = f["decided_s"] if f.get("decided_s") is not None else f["detected_s"]
            if decided >= r["onset_s"]:
                idl.append(decided - r["onset_s"])
            oe.append(abs(f["onset_s"] - r["onset_s"]))
            se.append(abs(f["magnitude"] - r["magnitude"]) / abs(r["magnitude"]))
        if any(loc != r["location"] for loc in locs):
            wrong += 1
        if raised and not locs:
            notiso += 1
    rate = lambda k, n: k / n if n else None       # noqa: E731
    return {"faulty_runs": n_f, "nominal_runs": n_n, "detection_rate": rate(det, n_f),
            "missed_rate": rate(missed, n_f), "early_alarm_rate": rate(early, n_f),
            "false_alarm_rate": rate(fa, n_n),
            "false_alarms_per_hour": alarms / hours if hours else None,
            "isolation_accuracy": rate(correct, n_f), "wrong_isolation_rate": rate(wrong, n_f),
            "not_isolated_rate": rate(notiso, n_f),
            "detection_delay_s": _summ(dd, ("mean", "median", "p95")),
            "isolation_delay_s": _summ(idl, ("mean", "median", "p95")),
            "onset_error_s": _summ(oe, ("median", "p95")),
            "size_error_rel": _summ(se, ("median", "p95"))}


def _expected_confusion(rows, method):
    out = {}
    for r in rows:
        if r["status"] != "done" or method not in r["score"]["diagnoses"]:
            continue
        d = r["score"]["diagnoses"][method]
        locs = [f["location"] for f in d["diagnosis"]]
        col = ";".join(locs) if locs else ("not isolated" if d["alarm"]["raised"] else "none")
        key = r["location"] or "none"
        out.setdefault(key, {}).setdefault(col, 0)
        out[key][col] += 1
    return out


def _expected_min_detectable(rows, method):
    out = {}
    for r in rows:
        if r["status"] == "done" and r["location"] is not None:
            sign = "negative" if r["magnitude"] < 0 else "positive"
            out.setdefault(r["location"], {}).setdefault(sign, {}).setdefault(r["magnitude"], [])
            d = r["score"]["diagnoses"][method]
            ok = (d["alarm"]["raised"] and d["alarm"]["first_s"] >= r["onset_s"]
                  and [f["location"] for f in d["diagnosis"]] == [r["location"]])
            out[r["location"]][sign][r["magnitude"]].append(ok)
    res = {}
    for loc, signs in out.items():
        res[loc] = {}
        for sign, mags in signs.items():
            res[loc][sign] = None
            for m in sorted(mags, key=abs):
                oks = mags[m]
                if (all(oks) if len(oks) < 20 else sum(oks) >= 0.95 * len(oks)):
                    res[loc][sign] = m
                    break
    return res


def _expected_roc(rows, method):
    done = [r for r in rows if r["status"] == "done"]
    fa, det, early = [], [], []
    for i in range(len(ROC_SCALES)):
        nf = nn = a = b = c = 0
        for r in done:
            first = r["score"]["roc"][method]["first_alarm_s"][i]
            if r["location"] is None:
                nn += 1
                a += first is not None
            else:
                nf += 1
                b += first is not None and first >= r["onset_s"]
                c += first is not None and first < r["onset_s"]
        fa.append(a / nn if nn else None)
        det.append(b / nf if nf else None)
        early.append(c / nf if nf else None)
    return {"scales": list(ROC_SCALES), "detection_rate": det, "false_alarm_rate": fa,
            "early_alarm_rate": early}


def _same(a, b) -> bool:
    """Equal, floats to 1e-12 relative (the same numbers summed in another order differ in the
    last bits, nothing more)."""
    if isinstance(a, dict) and isinstance(b, dict):
        return list(a) == list(b) and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, float) or isinstance(b, float):
        return a is not None and b is not None and math.isclose(a, b, rel_tol=1e-12, abs_tol=1e-12)
    return a == b


def _check(metrics, rows):
    done = [r for r in rows if r["status"] == "done"]
    assert metrics["schema"] == SCHEMA
    runs = dict(metrics["runs"])
    planned, not_run = runs.pop("planned"), runs.pop("not_run")
    assert runs == {"total": len(rows), "done": len(done),
                    "failed": sum(r["status"] == "failed" for r in rows)}
    assert (planned is None and not_run is None) or not_run == planned - len(rows)
    assert metrics["simulated_s"] == pytest.approx(sum(r["duration_s"] for r in done))
    for m in metrics["methods"]:
        got = metrics["metrics"][m]
        assert _same(got["all"], _expected_group(rows, m))
        locs = sorted({r["location"] for r in done if r["location"] is not None})
        assert list(got["per_location"]) == locs
        for loc in locs:
            g = [r for r in rows if r["location"] == loc]
            entry = dict(got["per_location"][loc])
            per_mag = entry.pop("per_magnitude")
            assert entry.pop("observable") in (True, False, None)
            assert _same(entry, _expected_group(g, m))
            mags = sorted({r["magnitude"] for r in g if r["status"] == "done"})
            assert list(per_mag) == [repr(x) for x in mags]
            for x in mags:
                assert _same(per_mag[repr(x)], 
                    _expected_group([r for r in g if r["magnitude"] == x], m))
        assert got["confusion"] == _expected_confusion(rows, m)
        assert got["min_detectable"] == _expected_min_detectable(rows, m)
        assert _same(metrics["roc"][m], _expected_roc(rows, m))


# ------------------------------------------------------------------------------- the tests


@pytest.fixture(scope="module")
def real_rows():
    return _real_rows()


def test_metrics_of_real_runs_recomputed(real_rows):
    metrics = compute_metrics(real_rows, wall_s=12.5)
    assert metrics["methods"] == ["forward", "inverse", "combined"]
    assert metrics["wall_s"] == 12.5
    _check(metrics, real_rows)
    # the runs are what they were chosen to be: not a recomputation of zeros
    c = metrics["metrics"]["combined"]
    assert c["per_location"]["input.left"]["per_magnitude"]["-1.0"]["isolation_accuracy"] == 1.0
    assert c["per_location"]["sensor.x"]["isolation_accuracy"] == 1.0
    assert metrics["metrics"]["inverse"]["per_location"]["sensor.x"]["missed_rate"] == 1.0
    assert c["confusion"]["none"] == {"none": 2}
    # inverse cannot isolate a position fault at all (its table has no sensor.x row: GENISA's
    # input residuals do not see positions), the others can
    obs = {m: metrics["metrics"][m]["per_location"]["sensor.x"]["observable"]
           for m in metrics["methods"]}
    assert obs == {"forward": True, "inverse": False, "combined": True}
    assert metrics["metrics"]["inverse"]["per_location"]["input.left"]["observable"] is True


def test_metrics_edge_cases_recomputed():
    rows = _hand_rows()
    metrics = compute_metrics(rows)
    _check(metrics, rows)
    c = metrics["metrics"]["combined"]
    # spot checks against the rows as written above
    assert metrics["runs"] == {"total": len(rows), "done": len(rows) - 2, "failed": 2,
                               "planned": None, "not_run": None}
    assert metrics["wall_s"] is None
    assert c["confusion"]["sensor.x"] == {"not isolated": 1, "none": 1, "sensor.x": 3,
                                          "sensor.x;sensor.y": 1}
    assert c["all"]["nominal_runs"] == 3 and c["all"]["false_alarm_rate"] == pytest.approx(2 / 3)
    # three alarms (two reported by run 8, one by run 10) over 100 + 80 + 60 s
    assert c["all"]["false_alarms_per_hour"] == pytest.approx(3 / (240 / 3600))
    assert c["min_detectable"]["input.left"] == {"negative": -0.2}
    # -1.0: two findings, an early alarm; -0.5: not isolated; 0.5: one of three missed
    assert c["min_detectable"]["sensor.x"] == {"negative": None, "positive": None}
    assert c["min_detectable"]["sensor.y"] == {"positive": 1.0}
    roc = metrics["roc"]["combined"]
    assert roc["scales"][0] == 0.5 and roc["scales"][-1] == 3.0


def test_no_faulty_runs():
    rows = [_row(0, None, None, None, {"combined": _det(None)}),
            _row(1, None, None, None, {"combined": _det(15.0)}, duration=3600.0)]
    metrics = compute_metrics(rows)
    _check(metrics, rows)
    a = metrics["metrics"]["combined"]["all"]
    assert a["faulty_runs"] == 0 and a["detection_rate"] is None
    assert a["detection_delay_s"] == {"mean": None, "median": None, "p95": None}
    assert a["false_alarms_per_hour"] == pytest.approx(1 / (3660 / 3600))
    assert metrics["metrics"]["combined"]["per_location"] == {}
    assert metrics["metrics"]["combined"]["min_detectable"] == {}


def test_only_failed_runs():
    rows = [_row(0, "sensor.x", 1.0, 30.0, {}, status="failed")]
    metrics = compute_metrics(rows)
    assert metrics["runs"] == {"total": 1, "done": 0, "failed": 1, "planned": None,
                               "not_run": None}
    assert metrics["methods"] == [] and metrics["metrics"] == {} and metrics["simulated_s"] == 0


def test_runs_csv(tmp_path, real_rows):
    rows = list(reversed(real_rows + _hand_rows()[6:8]))      # any order in, spec order out
    rows = [dict(r, run=r["run"] + (100 if r["scenario"] == "hand" else 0)) for r in rows]
    path = tmp_path / "runs.csv"
    write_runs_csv(rows, path)
    with open(path, newline="", encoding="utf-8") as fh:
        table = list(csv.reader(fh))
    header, body = table[0], table[1:]
    assert header == [*RUNS_CSV_COLUMNS, "forward.alarm_s", "forward.diagnosed",
                      "inverse.alarm_s", "inverse.diagnosed", "combined.alarm_s",
                      "combined.diagnosed", "error", "conditions", "rover",
                      "forward.isolation_delay_s", "inverse.isolation_delay_s",
                      "combined.isolation_delay_s", "fdir", "mission.completed",
                      "mission.cross_track_rms_after_fault_m", "mission.recovered_s",
                      "mission.safe_stop_s"]
    assert [int(b[0]) for b in body] == sorted(r["run"] for r in rows)
    by_run = {r["run"]: r for r in rows}
    for b in body:
        r = by_run[int(b[0])]
        rec = dict(zip(header, b))
        assert rec["status"] == r["status"] and rec["scenario"] == r["scenario"]
        assert rec["location"] == (r["location"] or "")
        assert rec["magnitude"] == ("" if r["magnitude"] is None else repr(r["magnitude"]))
        assert rec["onset_s"] == ("" if r["onset_s"] is None else repr(r["onset_s"]))
        assert float(rec["wall_s"]) == pytest.approx(r["wall_s"], abs=5e-4)   # %.3f
        assert rec["error"] == (r["error"] or "")
        for m in ("forward", "inverse", "combined"):
            d = (r["score"] or {}).get("diagnoses", {}).get(m)
            if d is None or not d["alarm"]["raised"]:
                assert rec[f"{m}.alarm_s"] == ""
            else:
                assert float(rec[f"{m}.alarm_s"]) == d["alarm"]["first_s"]
            want = ";".join(f["location"] for f in d["diagnosis"]) if d else ""
            assert rec[f"{m}.diagnosed"] == want
            # the first finding's decided_s (detected_s where a detector gives none) - onset
            if d is None or not d["diagnosis"] or r["location"] is None:
                assert rec[f"{m}.isolation_delay_s"] == ""
            else:
                f = d["diagnosis"][0]
                decided = f["decided_s"] if f.get("decided_s") is not None else f["detected_s"]
                assert float(rec[f"{m}.isolation_delay_s"]) == pytest.approx(
                    decided - r["onset_s"], abs=1e-12)


# ----------------------------------------------------------------------------- the report


def _md_table(text: str, heading: str, nth: int = 0) -> list[dict]:
    """The ``nth`` markdown table after ``heading``, as a list of {header: cell}."""
    lines = text.splitlines()
    i = lines.index(heading)
    for _ in range(nth + 1):
        while not lines[i].startswith("|"):
            i += 1
        start = i
        while i < len(lines) and lines[i].startswith("|"):
            i += 1
    header = [c.strip() for c in lines[start].strip("|").split("|")]
    return [dict(zip(header, (c.strip() for c in line.strip("|").split("|"))))
            for line in lines[start + 2:i]]


def _cell(group, key):
    for part in key.split("."):
        group = group[part]
    return group


def test_write_outputs_report_tables_and_figures(tmp_path, real_rows):
    from mujoco_rover.campaign.metrics import write_outputs
    from mujoco_rover.campaign.report import NOT_OBSERVABLE, TABLE_COLUMNS, figure_names, fmt
    # a user method with a name that is no file name, on the hand-built rows
    rows = real_rows + [dict(r, run=r["run"] + 100) for r in _hand_rows()]
    for r in rows:
        if r["score"] and "combined" in r["score"]["diagnoses"]:
            r["score"] = {**r["score"],
                          "diagnoses": {**r["score"]["diagnoses"],
                                        "my/det": r["score"]["diagnoses"]["combined"]},
                          "roc": {**r["score"]["roc"], "my/det": r["score"]["roc"]["combined"]}}
    metrics = write_outputs(rows, tmp_path, spec={"name": "unit"}, wall_s=9.0)
    import json
    assert json.loads((tmp_path / "metrics.json").read_text()) == metrics
    assert (tmp_path / "runs.csv").read_text().startswith("run,scenario,noise,seed,")
    text = (tmp_path / "report.md").read_text(encoding="utf-8")
    assert text.startswith("# Fault campaign: unit\n")
    methods = metrics["methods"]
    assert methods == ["forward", "inverse", "combined", "my/det"]
    for nth, columns in enumerate(TABLE_COLUMNS.values()):      # detection, then isolation
        table = _md_table(text, "## Metrics per method", nth)
        assert [t["method"] for t in table] == methods
        for t, m in zip(table, methods):
            for head, key, kind in columns:
                assert t[head] == fmt(_cell(metrics["metrics"][m]["all"], key), kind), (m, head)
        for m in methods:
            per = _md_table(text, f"### {m}", nth)
            # a location the method cannot observe says so in its cell (report.NOT_OBSERVABLE)
            for t in per:
                g = metrics["metrics"][m]["per_location"][t["location"].split(" (")[0]]
                assert t["location"].endswith(f"({NOT_OBSERVABLE})") == \
                    (g["observable"] is False), (m, t["location"])
                t["location"] = t["location"].split(" (")[0]
            assert [t["location"] for t in per] == list(metrics["metrics"][m]["per_location"])
            for t in per:
                g = metrics["metrics"][m]["per_location"][t["location"]]
                for head, key, kind in columns:
                    assert t[head] == fmt(_cell(g, key), kind), (m, t["location"], head)
    roc = _md_table(text, "## ROC")
    assert [t["scale"] for t in roc] == ["0.5", "1", "1.5", "2", "2.5", "3"]
    for t in roc:
        i = ROC_SCALES.index(float(t["scale"]))
        for m in methods:
            assert t[f"{m}: detected"] == fmt(metrics["roc"][m]["detection_rate"][i], "pct")
            assert t[f"{m}: false alarm"] == fmt(metrics["roc"][m]["false_alarm_rate"][i], "pct")
    md = _md_table(text, "## Minimum detectable fault")
    want = {(loc, s): v for loc, signs in metrics["metrics"]["combined"]["min_detectable"].items()
            for s, v in signs.items()}
    assert {(t["location"], t["sign"]): t["combined"] for t in md} == \
        {k: "-" if v is None else f"{v:g}" for k, v in want.items()}
    # every figure, the user's too (its name made safe for a file), as a PNG
    names = figure_names(methods)
    assert "confusion-my_det.png" in names
    for name in names:
        data = (tmp_path / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000, name
        assert f"]({name})" in text, name
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        ["metrics.json", "runs.csv", "report.md", *names])      # nothing else, no temporaries
