"""A campaign's metrics (``metrics.json``) and ``runs.csv``, from the ledger's rows alone.

Nothing here simulates: every number comes from the rows the ledger holds (contract item 3:
the run's parameters, its status, and the dict :func:`mujoco_rover.campaign.score.score`
returned), so ``mujoco-rover campaign-report DIR`` rebuilds them exactly.

The run-level classification (detected, early, correct, ...) is :mod:`.outcome`'s; the files
are written whole by :mod:`.files`. Run-level definitions, in the NASA DXC style
(``docs/detectors.md`` gives them in full). A run
counts if it finished (``status`` ``done``); failed runs are counted in ``runs`` only. For one
method and one run, the *alarm* is the detector's first alarm (``alarm.first_s``); the
*diagnosis* is the list of locations in its ``diagnosis``.

- ``faulty_runs``, ``nominal_runs``: finished runs with and without an injected fault.
- ``detection_rate``: faulty runs whose alarm comes at or after the onset; ``early_alarm_rate``:
  faulty runs alarmed before the onset; ``missed_rate``: faulty runs with no alarm. The three
  partition the faulty runs (a detector raises one first alarm).
- ``false_alarm_rate``: fault-free runs with an alarm; ``false_alarms_per_hour``: alarms in
  fault-free runs per fault-free simulated hour, counting a run's alarms as the number of
  distinct alarms its diagnosis reports: the length of an ``alarms`` list if the detector gives
  one (times, s), else 1 if ``alarm.raised`` (the built-ins raise one alarm at most).
- ``isolation_accuracy``: faulty runs diagnosed exactly as injected (one finding, that
  location); ``wrong_isolation_rate``: faulty runs with any diagnosed location that was not
  injected; ``not_isolated_rate``: faulty runs with an alarm and no finding.
- ``detection_delay_s``: alarm minus onset over the detected runs; ``isolation_delay_s``: the
  finding's ``decided_s`` (the last tick its verdict read; ``detected_s`` for a detector that
  gives none) minus the onset over the correctly isolated runs whose finding was decided at or
  after the onset; both ``{mean, median, p95}``.
- ``onset_error_s``: ``|onset_s - onset|`` and ``size_error_rel``: ``|magnitude - m| / |m|``,
  over the correctly isolated runs, both ``{median, p95}``.
- Statistics are null where there are no samples (rates too: a rate over no runs is null);
  percentiles interpolate linearly between order statistics (``numpy.percentile``'s default).
- ``confusion``: injected location (``"none"`` for fault-free runs) -> outcome -> count; the
  outcome is the diagnosed location (several joined by ``;``), ``"not isolated"`` for an alarm
  without a finding, ``"none"`` for no alarm.
- ``min_detectable``: per location and sign (``"negative"``, ``"positive"``, those the campaign
  holds), the smallest magnitude (by size) at which every run, or at least 95 % where there are
  20 runs or more, was detected and isolated correctly; null if none was.
- ``per_location`` holds the same statistics over one location's faulty runs, and inside it
  ``per_magnitude`` over one magnitude's (magnitudes of different locations are in different
  units, V, m, m/s, rad, so they are grouped inside their location).
- ``per_location.<loc>.observable``: whether the method can isolate the location at all (the
  fault signature table restricted to the residuals it reads has a row for it; :func:`observable`);
  null for a user's detector.
- ``runs``: ``total`` (the ledger's rows), ``done``, ``failed``, ``planned`` (the runs the spec
  expands to) and ``not_run`` (planned runs without a row: an interrupted campaign).
- ``mission`` (issue 31): per ``fdir`` value, the mission outcome over all runs, the fault-free
  runs and each location's faulty runs, FDIR's response count, the responses wrong findings
  triggered and the mission of the runs that had them (``wrong_findings``), and the runs' wall
  time per simulated second (:func:`mission_metrics`; docs/campaigns.md, "Mission outcome"); ``recovered_s`` is resolved against each faulty run's fault-free twin in the same
  ledger (:func:`.outcome.missions`).
- ``roc``: per method and threshold scale (:data:`mujoco_rover.campaign.score.ROC_SCALES`), the
  detection rate (first alarm at that scale at or after the onset, over faulty runs), the false
  alarm rate (any alarm at that scale in a fault-free run) and the early alarm rate.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Iterable, Mapping

import numpy as np

from .files import atomic
from .outcome import alarm_s as _alarm_s
from .outcome import correct as _correct
from .outcome import detected as _detected
from .outcome import isolation_delay_s as _isolation_delay_s
from .outcome import locations as _locations
from .outcome import n_alarms as _n_alarms
from .outcome import fdir as _fdir
from .outcome import missions as _missions
from .outcome import outcome

SCHEMA = "mujoco-rover.campaign/1"
#: runs.csv's leading columns (issue 20, item 4); then ``<method>.alarm_s``, ``<method>.diagnosed``.
RUNS_CSV_COLUMNS: tuple[str, ...] = ("run", "scenario", "noise", "seed", "location", "magnitude",
                                     "onset_s", "status", "wall_s")
#: runs.csv's last columns, after the methods' (added later: the columns before keep their
#: places): ``error``, the failed run's ``Type: first line of the message`` (empty if done);
#: ``conditions``, the run's condition set (empty without the spec's ``conditions`` axis);
#: ``rover``, the rover that ran (``jackal`` for a row of a ledger from before the axis).
RUNS_CSV_TRAILING: tuple[str, ...] = ("error", "conditions", "rover")
#: Then, per method, ``<method>.isolation_delay_s``: the first finding's ``decided_s`` minus the
#: onset (:func:`.outcome.isolation_delay_s`; empty for a fault-free run or without a finding),
#: beside the first alarm's ``<method>.alarm_s``.
RUNS_CSV_PER_METHOD_TRAILING: tuple[str, ...] = ("isolation_delay_s",)
#: runs.csv's mission columns (issue 31), after every other (the columns before keep their
#: places): ``fdir`` (``true``/``false``), then the run's mission outcome
#: (:func:`.outcome.missions`; empty for a failed run or a row without the mission record).
RUNS_CSV_MISSION: tuple[str, ...] = ("fdir", "mission.completed",
                                     "mission.cross_track_rms_after_fault_m",
                                     "mission.recovered_s", "mission.safe_stop_s")
#: The built-in methods come first, in this order; a user's follow in the order first seen.
METHOD_ORDER: tuple[str, ...] = ("forward", "inverse", "combined")
#: ``min_detectable``: every run below this many runs at a magnitude, else this share.
MIN_DETECTABLE_RUNS, MIN_DETECTABLE_SHARE = 20, 0.95


def methods_of(rows: Iterable[Mapping]) -> list[str]:
    """The methods scored in ``rows``: the built-ins first, then the others as first seen."""
    seen: list[str] = []
    for r in rows:
        if r.get("score"):
            for m in r["score"].get("diagnoses", {}):
                if m not in seen:
                    seen.append(m)
    return [m for m in METHOD_ORDER if m in seen] + [m for m in seen if m not in METHOD_ORDER]


def _scored(rows: Iterable[Mapping]) -> list[Mapping]:
    return [r for r in rows if r.get("status") == "done" and r.get("score")]


def _rate(k: int, n: int) -> float | None:
    return k / n if n else None


def _stats(x: list[float], keys=("mean", "median", "p95")) -> dict:
    if not x:
        return {k: None for k in keys}
    a = np.asarray(x, dtype=float)
    f = {"mean": lambda: float(a.mean()), "median": lambda: float(np.median(a)),
         "p95": lambda: float(np.percentile(a, 95))}
    return {k: f[k]() for k in keys}


def group_metrics(rows: list[Mapping], method: str) -> dict:
    """The statistics of one method over finished, scored ``rows`` (module docstring)."""
    rows = [r for r in rows if method in r["score"]["diagnoses"]]
    faulty = [r for r in rows if r.get("location") is not None]
    nominal = [r for r in rows if r.get("location") is None]
    nf, nn = len(faulty), len(nominal)
    det = lambda r: r["score"]["diagnoses"][method]          # noqa: E731
    detected = [r for r in faulty if _detected(r, det(r))]
    early = [r for r in faulty if _alarm_s(det(r)) is not None and not _detected(r, det(r))]
    missed = [r for r in faulty if _alarm_s(det(r)) is None]
    correct = [r for r in faulty if _correct(r, det(r))]
    wrong = [r for r in faulty if any(loc != r["location"] for loc in _locations(det(r)))]
    not_isolated = [r for r in faulty if outcome(det(r)) == "not isolated"]
    nominal_hours = sum(float(r["duration_s"]) for r in nominal) / 3600.0
    iso_delays = []
    for r in correct:
        dt = _isolation_delay_s(r, det(r))
        if dt is not None and dt >= 0:
            iso_delays.append(dt)
    sizes = [abs(det(r)["diagnosis"][0]["magnitude"] - r["magnitude"]) / abs(r["magnitude"])
             for r in correct if r["magnitude"]
             and det(r)["diagnosis"][0].get("magnitude") is not None]   # pca & co. give no size
    return {
        "faulty_runs": nf,
        "nominal_runs": nn,
        "detection_rate": _rate(len(detected), nf),
        "missed_rate": _rate(len(missed), nf),
        "early_alarm_rate": _rate(len(early), nf),
        "false_alarm_rate": _rate(sum(1 for r in nominal if _alarm_s(det(r)) is not None), nn),
        "false_alarms_per_hour": (sum(_n_alarms(det(r)) for r in nominal) / nominal_hours
                                  if nominal_hours > 0 else None),
        "isolation_accuracy": _rate(len(correct), nf),
        "wrong_isolation_rate": _rate(len(wrong), nf),
        "not_isolated_rate": _rate(len(not_isolated), nf),
        "detection_delay_s": _stats([_alarm_s(det(r)) - r["onset_s"] for r in detected]),
        "isolation_delay_s": _stats(iso_delays),
        "onset_error_s": _stats([abs(det(r)["diagnosis"][0]["onset_s"] - r["onset_s"])
                                 for r in correct], ("median", "p95")),
        "size_error_rel": _stats(sizes, ("median", "p95")),
    }


def _mag_key(m: float) -> str:
    return repr(float(m))


def _by_location(rows: list[Mapping]) -> dict[str, list[Mapping]]:
    out: dict[str, list[Mapping]] = {}
    for r in rows:
        if r.get("location") is not None:
            out.setdefault(r["location"], []).append(r)
    return dict(sorted(out.items()))


def _by_magnitude(rows: list[Mapping]) -> dict[float, list[Mapping]]:
    out: dict[float, list[Mapping]] = {}
    for r in rows:
        if r["magnitude"] is None:      # a kind that takes no value (stuck, dropout, open)
            continue
        out.setdefault(float(r["magnitude"]), []).append(r)
    return dict(sorted(out.items()))


def confusion(rows: list[Mapping], method: str) -> dict[str, dict[str, int]]:
    """Injected location (or ``"none"``) -> outcome -> count, over finished, scored rows."""
    out: dict[str, dict[str, int]] = {}
    for r in rows:
        d = r["score"]["diagnoses"].get(method)
        if d is None:
            continue
        row = out.setdefault(r["location"] if r.get("location") is not None else "none", {})
        o = outcome(d)
        row[o] = row.get(o, 0) + 1
    return {k: dict(sorted(v.items())) for k, v in sorted(out.items())}


def min_detectable(rows: list[Mapping], method: str) -> dict[str, dict[str, float | None]]:
    """Per location and sign, the smallest magnitude detected and isolated correctly in every
    run (at least 95 % of them with 20 runs or more), or None."""
    out: dict[str, dict[str, float | None]] = {}
    for loc, runs in _by_location(rows).items():
        runs = [r for r in runs if method in r["score"]["diagnoses"] and r["magnitude"]]
        signs: dict[str, float | None] = {}
        for sign, keep in (("negative", lambda m: m < 0), ("positive", lambda m: m > 0)):
            mags = {m: g for m, g in _by_magnitude(runs).items() if keep(m)}
            if not mags:
                continue
            signs[sign] = None
            for m in sorted(mags, key=abs):
                g = mags[m]
                ok = sum(1 for r in g if _detected(r, r["score"]["diagnoses"][method])
                         and _correct(r, r["score"]["diagnoses"][method]))
                need = len(g) if len(g) < MIN_DETECTABLE_RUNS else MIN_DETECTABLE_SHARE * len(g)
                if ok >= need:
                    signs[sign] = m
                    break
        out[loc] = signs
    return out


def roc(rows: list[Mapping], method: str) -> dict:
    """Detection, false-alarm and early-alarm rates per threshold scale (module docstring)."""
    rows = [r for r in rows if method in r["score"].get("roc", {})]
    if not rows:
        return {"scales": [], "detection_rate": [], "false_alarm_rate": [], "early_alarm_rate": []}
    scales = rows[0]["score"]["roc"][method]["scales"]
    faulty = [r for r in rows if r.get("location") is not None]
    nominal = [r for r in rows if r.get("location") is None]
    det, fa, early = [], [], []
    for i in range(len(scales)):
        first = lambda r: r["score"]["roc"][method]["first_alarm_s"][i]      # noqa: E731
        det.append(_rate(sum(1 for r in faulty if first(r) is not None
                             and first(r) >= r["onset_s"]), len(faulty)))
        early.append(_rate(sum(1 for r in faulty if first(r) is not None
                               and first(r) < r["onset_s"]), len(faulty)))
        fa.append(_rate(sum(1 for r in nominal if first(r) is not None), len(nominal)))
    return {"scales": list(scales), "detection_rate": det, "false_alarm_rate": fa,
            "early_alarm_rate": early}


def observable(method: str, location: str) -> bool | None:
    """Whether a built-in ``method`` can isolate a fault at ``location`` at all: the fault
    signature table restricted to the residuals it reads (``analytic_model.signatures``) holds
    a row of that location. False for ``inverse`` on ``sensor.v``, ``sensor.x``, ``sensor.y``,
    ``sensor.psi`` (GENISA's input residuals do not see them; docs/detectors.md); None for a
    user's detector or a location the table does not hold (not known)."""
    from analytic_model import signatures
    from analytic_model.detect.detectors import METHODS, ResidualDetector
    det = METHODS.get(method)
    if not isinstance(det, ResidualDetector) or location not in signatures.TABLE.locations():
        return None
    return location in signatures.TABLE.restrict(det.monitored).locations()


def compute_metrics(rows: Iterable[dict], *, wall_s: float | None = None,
                    planned: int | None = None) -> dict:
    """The content of ``metrics.json`` (module docstring), from the ledger's rows.

    Parameters
    ----------
    rows : iterable of dict
        Ledger rows (contract item 3), in any order.
    wall_s : float, optional
        The campaign's wall time, s (recorded as given; null if not known).
    planned : int, optional
        The number of runs the campaign's spec expands to: ``runs.planned``, and
        ``runs.not_run`` the runs without a row (an interrupted campaign); null if not given.
    """
    rows = list(rows)
    scored = _scored(rows)
    methods = methods_of(scored)
    per_method = {}
    for m in methods:
        per_location = {}
        for loc, g in _by_location(scored).items():
            entry = group_metrics(g, m)
            entry["observable"] = observable(m, loc)
            entry["per_magnitude"] = {_mag_key(mag): group_metrics(gm, m)
                                      for mag, gm in _by_magnitude(g).items()}
            per_location[loc] = entry
        per_method[m] = {"all": group_metrics(scored, m), "per_location": per_location,
                         "confusion": confusion(scored, m),
                         "min_detectable": min_detectable(scored, m)}
    result = {
        "schema": SCHEMA,
        "runs": {"total": len(rows), "done": sum(1 for r in rows if r.get("status") == "done"),
                 "failed": sum(1 for r in rows if r.get("status") == "failed"),
                 "planned": planned,
                 "not_run": None if planned is None else planned - len({r["run"] for r in rows})},
        "wall_s": None if wall_s is None else float(wall_s),
        "simulated_s": float(sum(float(r["duration_s"]) for r in rows
                                 if r.get("status") == "done")),
        "methods": methods,
        "metrics": per_method,
        "roc": {m: roc(scored, m) for m in methods},
        # Per rover (issue 29): each method's metrics over that rover's runs alone.
        "per_rover": {rv: {m: {"all": group_metrics(g, m), "confusion": confusion(g, m),
                               "min_detectable": min_detectable(g, m)} for m in methods}
                      for rv, g in _by_rover(scored).items()},
        # Issue 31: the mission's outcome per fdir value (mission_metrics)
        "mission": mission_metrics(rows),
    }
    # The conditions axis (issue 29): every method's statistics per condition set; with more
    # than one rover, per rover and set ("4wd3/slope-4"), since each rover has its own model
    # and detector and pooling them would mix two designs.
    several = len(result["per_rover"]) > 1

    def cell(r):
        return f"{r.get('rover') or 'jackal'}/{r['conditions']}" if several else r["conditions"]
    cells = list(dict.fromkeys(cell(r) for r in rows if r.get("conditions") is not None))
    if cells:
        result["per_conditions"] = {
            c: {m: group_metrics([r for r in scored if r.get("conditions") is not None
                                  and cell(r) == c], m)
                for m in methods} for c in cells}
    return result


def with_conditions(rows: list[dict], spec: Mapping | None) -> list[dict]:
    """``rows`` with each run's condition set (``spec["run_conditions"]``, the canonical
    spec's list by run index; None without the axis)."""
    names = (spec or {}).get("run_conditions")
    if not names:
        return rows
    return [{**r, "conditions": names[r["run"]] if r["run"] < len(names) else None} for r in rows]


def _by_rover(rows: list[Mapping]) -> dict[str, list[Mapping]]:
    """Rows grouped by rover (a row without one is the Jackal's), in first-seen order."""
    out: dict[str, list[Mapping]] = {}
    for r in rows:
        out.setdefault(r.get("rover") or "jackal", []).append(r)
    return out


def _csv_value(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ""
    return str(v)


def _bool(v) -> str:
    """A runs.csv boolean as TOML writes it (``true``/``false``), empty for None."""
    return "" if v is None else ("true" if v else "false")


def _mission_group(rows: list[Mapping], mission: Mapping[int, dict | None]) -> dict:
    """The mission statistics of ``rows`` (docs/campaigns.md, "Mission outcome")."""
    rows = [r for r in rows if mission.get(r["run"]) is not None]
    faulty = [r for r in rows if r.get("location") is not None]
    m = lambda r: mission[r["run"]]            # noqa: E731
    after = [m(r)["cross_track_rms_after_fault_m"] for r in faulty
             if m(r)["cross_track_rms_after_fault_m"] is not None]
    judged = [r for r in faulty if m(r)["recovery_reference_m"] is not None]
    recovered = [r for r in judged if m(r)["recovered_s"] is not None]
    nominal_rms = [m(r)["cross_track_rms_m"] for r in rows if r.get("location") is None
                   and m(r)["cross_track_rms_m"] is not None]
    # FDIR's response records (score ``fdir_responses``; None without FDIR): on fault-free
    # runs every one is a response to a false finding.
    responses = [r["score"].get("fdir_responses") for r in rows]
    responses = [n for n in responses if n is not None]
    # The responses wrong findings triggered (score ``fdir_wrong_responses``: a location or
    # kind the run's fault does not have, or decided before its onset; None without FDIR or
    # from a ledger older than the count), and what they did to those runs' missions
    counted = [r for r in rows if r["score"].get("fdir_wrong_responses") is not None]
    hit = [r for r in counted if r["score"]["fdir_wrong_responses"] > 0]
    hit_after = [m(r)["cross_track_rms_after_fault_m"] for r in hit
                 if m(r)["cross_track_rms_after_fault_m"] is not None]
    wrong = None if not counted else {
        "runs_counted": len(counted),
        "responses": int(sum(r["score"]["fdir_wrong_responses"] for r in counted)),
        "runs": len(hit),
        "completion_rate": _rate(sum(1 for r in hit if m(r)["completed"]), len(hit)),
        "cross_track_rms_after_fault_m": _stats(hit_after, ("median",)),
        "cross_track_rms_m": _stats([m(r)["cross_track_rms_m"] for r in hit
                                     if m(r)["cross_track_rms_m"] is not None], ("median",)),
        "safe_stop_rate": _rate(sum(1 for r in hit if m(r)["safe_stop_s"] is not None),
                                len(hit)),
    }
    return {
        "runs": len(rows),
        "faulty_runs": len(faulty),
        "completion_rate": _rate(sum(1 for r in rows if m(r)["completed"]), len(rows)),
        "cross_track_rms_after_fault_m": _stats(after, ("median", "p95")),
        "recovery_judged_runs": len(judged),
        "recovered_rate": _rate(len(recovered), len(judged)),
        "time_to_recover_s": _stats([m(r)["recovered_s"] - float(r["onset_s"])
                                     for r in recovered], ("median",)),
        "safe_stop_rate": _rate(sum(1 for r in rows if m(r)["safe_stop_s"] is not None),
                                len(rows)),
        "fault_free_cross_track_rms_m": _stats(nominal_rms, ("median",)),
        "responses": int(sum(responses)) if responses else None,
        "runs_with_responses": sum(1 for n in responses if n > 0) if responses else None,
        "wrong_findings": wrong,
    }


def _per_sim_s(rows: list[Mapping]) -> float | None:
    """The finished runs' wall time per simulated second (None without one)."""
    done = [r for r in rows if r.get("status") == "done" and r.get("wall_s") is not None]
    sim = sum(float(r["duration_s"]) for r in done)
    return float(sum(float(r["wall_s"]) for r in done)) / sim if sim > 0 else None


def mission_metrics(rows: Iterable[Mapping]) -> dict:
    """``metrics.json``'s ``mission``: per ``fdir`` value (``"false"``, ``"true"``), over all
    its runs (``all``), its fault-free runs (``fault_free``) and each location's faulty runs
    (``per_location``), the statistics of :func:`_mission_group`, and the runs' throughput
    ``wall_s_per_simulated_s`` (their ``wall_s`` summed over their simulated time: FDIR's cost
    in a campaign, issue 31)."""
    rows = list(rows)
    mission = _missions(rows)
    out = {}
    for value in sorted({_fdir(r) for r in rows}):
        g = [r for r in rows if _fdir(r) == value]
        out[_bool(value)] = {
            "all": _mission_group(g, mission),
            "fault_free": _mission_group([r for r in g if r.get("location") is None], mission),
            "per_location": {loc: _mission_group(lg, mission)
                             for loc, lg in _by_location(g).items()},
            "wall_s_per_simulated_s": _per_sim_s(g)}
    return out


def runs_csv_columns(methods: Iterable[str]) -> list[str]:
    """The runs.csv header: :data:`RUNS_CSV_COLUMNS`, then per method its two columns, then
    :data:`RUNS_CSV_TRAILING`, then per method :data:`RUNS_CSV_PER_METHOD_TRAILING`, then
    :data:`RUNS_CSV_MISSION`."""
    methods = list(methods)
    cols = list(RUNS_CSV_COLUMNS)
    for m in methods:
        cols += [f"{m}.alarm_s", f"{m}.diagnosed"]
    return (cols + list(RUNS_CSV_TRAILING)
            + [f"{m}.{c}" for m in methods for c in RUNS_CSV_PER_METHOD_TRAILING]
            + list(RUNS_CSV_MISSION))


def runs_records(rows: Iterable[dict], methods: Iterable[str] | None = None) -> list[dict]:
    """runs.csv's rows as values (None for an empty cell), in spec order (``run``), keyed by
    :func:`runs_csv_columns`: what ``runs.csv`` writes as text and ``campaign-export``'s
    ``runs.parquet`` as typed columns.

    ``location``, ``magnitude`` and ``onset_s`` are None for a fault-free run; a method's
    ``alarm_s`` is None without an alarm, its ``diagnosed`` (the diagnosed locations joined by
    ``;``) None without a finding; both None for a failed run; ``error`` is the failed run's
    one-line error, None for a finished run.
    """
    rows = sorted(rows, key=lambda r: r["run"])
    methods = methods_of(rows) if methods is None else list(methods)
    mission = _missions(rows)
    out = []
    for r in rows:
        rec = {c: r.get(c) for c in RUNS_CSV_COLUMNS}
        diagnoses = (r.get("score") or {}).get("diagnoses", {})
        for m in methods:
            d = diagnoses.get(m)
            rec[f"{m}.alarm_s"] = None if d is None else _alarm_s(d)
            rec[f"{m}.diagnosed"] = None if d is None else ";".join(_locations(d)) or None
        for c in RUNS_CSV_TRAILING:
            rec[c] = r.get(c) or ("jackal" if c == "rover" else None)
        for m in methods:
            d = diagnoses.get(m)
            rec[f"{m}.isolation_delay_s"] = None if d is None else _isolation_delay_s(r, d)
        ms = mission.get(r["run"]) or {}
        rec.update({"fdir": _fdir(r), "mission.completed": ms.get("completed"),
                    "mission.cross_track_rms_after_fault_m":
                        ms.get("cross_track_rms_after_fault_m"),
                    "mission.recovered_s": ms.get("recovered_s"),
                    "mission.safe_stop_s": ms.get("safe_stop_s")})
        out.append(rec)
    return out


#: runs.csv's boolean columns, written as TOML writes them (``true``/``false``).
RUNS_CSV_BOOLEANS: tuple[str, ...] = ("fdir", "mission.completed")


def write_runs_csv(rows: Iterable[dict], path: Path, methods: Iterable[str] | None = None) -> None:
    """``runs.csv``: :func:`runs_records` as text, an empty cell for None."""
    rows = list(rows)
    methods = methods_of(rows) if methods is None else list(methods)
    cols = runs_csv_columns(methods)
    with atomic(Path(path), newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(cols)
        for rec in runs_records(rows, methods):
            w.writerow([_bool(rec[c]) if c in RUNS_CSV_BOOLEANS
                        else "" if c == "wall_s" and rec[c] is None
                        else f"{float(rec[c]):.3f}" if c == "wall_s"
                        else _csv_value(rec[c]) for c in cols])


def write_metrics(metrics: dict, path: Path) -> None:
    """``metrics.json`` (indented, no NaN)."""
    with atomic(Path(path)) as fh:
        json.dump(metrics, fh, indent=2, allow_nan=False)
        fh.write("\n")


def write_outputs(rows: list[dict], out_dir: Path, *, spec: dict,
                  wall_s: float | None) -> dict:
    """Write ``metrics.json``, ``runs.csv``, ``report.md`` and the figures into ``out_dir``;
    return the metrics. Each file is written whole or not at all."""
    from .report import write_report
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    planned = len(spec["runs"]) if spec and isinstance(spec.get("runs"), list) else None
    rows = with_conditions(rows, spec)
    metrics = compute_metrics(rows, wall_s=wall_s, planned=planned)
    write_metrics(metrics, out_dir / "metrics.json")
    write_runs_csv(rows, out_dir / "runs.csv", metrics["methods"])
    write_report(metrics, rows, out_dir, spec=spec)
    return metrics
