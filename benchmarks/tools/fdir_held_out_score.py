"""Issue 31's bars on a finished FDIR campaign with an ``fdir = [false, true]`` axis and one
fault-free run per route (docs/fdir.md, "Held out: every accommodated kind").

    mujoco-rover campaign benchmarks/specs/fdir-held-out-faults.toml --workers 1 --out runs/fdir-held-out
    python benchmarks/tools/fdir_held_out_score.py benchmarks/specs/fdir-held-out-faults.toml runs/fdir-held-out

(``--quick``: a two-route, two-fault campaign of 40 s runs, simulated in this process into a
temporary folder and scored, about a minute.)

Per fault (location and kind) it prints, with FDIR and without: the runs that completed the
mission (the last waypoint reached within the run), the median over routes of the after-fault
cross-track RMS (``mission.cross_track_rms_after_fault_m``: the active leg, from the onset to
the last waypoint) divided by the same route and seed's fault-free run over the same ticks, the
safe stops and the responses wrong findings triggered; then whether the issue's bars hold:

- at least :data:`COMPLETION_BAR` of the runs complete the mission, per fault kind;
- the median ratio to fault-free at most :data:`RATIO_BAR`;
- with FDIR better than without for every fault location (median after-fault RMS of the
  location's runs, every kind).

The fault-free reference is not in the ledger (a fault-free run has no onset there): the
tool simulates each route's fault-free run again, with the campaign's own scenario (a run is
a pure function of its scenario and seed, so it is the campaign's run), and evaluates its
mission block from the faulty runs' onset. Nothing else is simulated.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
from collections import defaultdict
from pathlib import Path

COMPLETION_BAR = 0.95   #: issue 31: >= 95 % of runs complete the mission
RATIO_BAR = 1.25        #: issue 31: after-fault cross-track RMS at most 1.25x fault-free (median)

QUICK_SPEC = '''name = "fdir-held-out-score-quick"
scenarios = ["paper-nominal", "lawnmower-nominal"]
duration_s = 40.0
noise = ["default"]
seeds = [3311]
fdir = [false, true]
nominal_runs = 1
[[faults]]
location = "sensor.x"
magnitudes = [1.0]
onsets_s = [10.0]
[[faults]]
location = "motor.fl"
kind = "open"
onsets_s = [10.0]
'''


def fault_label(run) -> str:
    kind = dict(run.fault_options).get("kind") or run.fault.kind
    return f"{run.location}:{kind}"


def reference_rms(campaign, run, onset_s: float) -> float | None:
    """The fault-free ``run``'s after-fault cross-track RMS from ``onset_s`` (the mission
    block's measure: the active leg, to the last waypoint)."""
    from mujoco_rover import mission
    from mujoco_rover.campaign.spec import scenario_for
    from mujoco_rover.pipeline import run_scenario
    r, _ = run_scenario(scenario_for(campaign, run))
    s = r.scenario
    block, _ = mission.evaluate(r.t, r.x[:, 3:5], r.waypoints, s.start, r.active_wp,
                                r.reached_s, [onset_s])
    return block["cross_track_rms_after_fault_m"]


def score(campaign, folder, out=sys.stdout) -> dict:
    """Print the table and the bars of ``campaign`` (a :class:`~mujoco_rover.campaign.spec.
    Campaign`) run into ``folder``; return them as data."""
    from mujoco_rover.campaign.ledger import Ledger
    runs = {r.run: r for r in campaign.runs}
    with Ledger.open_existing(Path(folder)) as led:
        rows = [r for r in led.rows() if r["status"] == "done"]
    faulty = [r for r in rows if r["location"] is not None]
    onsets = {float(r["onset_s"]) for r in faulty}
    if len(onsets) != 1:
        raise SystemExit(f"error: the tool needs one onset for every faulty run, got {sorted(onsets)}")
    onset = onsets.pop()
    ref = {}
    for r in rows:
        if r["location"] is None:
            ref[(r["scenario"], r["seed"], r["fdir"])] = reference_rms(campaign, runs[r["run"]], onset)
    cells: dict[str, dict] = defaultdict(lambda: {v: {"n": 0, "done": 0, "ratio": [], "rms": [],
                                                      "stops": 0, "wrong": 0}
                                                  for v in (False, True)})
    pairs: dict[tuple, dict] = defaultdict(dict)      # the same run with FDIR and without
    for r in faulty:
        label = fault_label(runs[r["run"]])
        c = cells[label][r["fdir"]]
        m = r["score"]["mission"]
        pairs[(label, r["scenario"], r["seed"], r["magnitude"])][r["fdir"]] = m
        c["n"] += 1
        c["done"] += bool(m["completed"])
        c["stops"] += m["safe_stop_s"] is not None
        c["wrong"] += r["score"].get("fdir_wrong_responses") or 0
        a = m["cross_track_rms_after_fault_m"]
        base = ref.get((r["scenario"], r["seed"], r["fdir"]))
        if a is not None and base:
            c["rms"].append(a)
            c["ratio"].append(a / base)
    med = lambda x: statistics.median(x) if x else float("nan")   # noqa: E731
    print("| fault | completed FDIR / none | after-fault RMS / fault-free, median: FDIR / none | "
          "after-fault RMS median, m: FDIR / none | safe stops FDIR | wrong-finding responses FDIR |",
          file=out)
    print("| --- | --- | --- | --- | --- | --- |", file=out)
    bars = {"completion": [], "ratio": [], "better": []}
    for label in sorted(cells):
        on, off = cells[label][True], cells[label][False]
        print(f"| {label} | {on['done']}/{on['n']} / {off['done']}/{off['n']} | "
              f"{med(on['ratio']):.2f} / {med(off['ratio']):.2f} | {med(on['rms']):.3f} / "
              f"{med(off['rms']):.3f} | {on['stops']} | {on['wrong']} |", file=out)
        if on["n"]:
            bars["completion"].append((label, on["done"] / on["n"]))
            bars["ratio"].append((label, med(on["ratio"])))
    # the "better than without FDIR for every fault location": per location, all its
    # kinds' runs together (median after-fault RMS)
    by_loc: dict[str, dict] = defaultdict(lambda: {False: [], True: []})
    for label, c in cells.items():
        for v in (False, True):
            by_loc[label.split(":")[0]][v] += c[v]["rms"]
    print("\n| location | after-fault RMS median, m: FDIR / none | better with FDIR |", file=out)
    print("| --- | --- | --- |", file=out)
    for loc in sorted(by_loc):
        on, off = med(by_loc[loc][True]), med(by_loc[loc][False])
        bars["better"].append((loc, on < off))
        print(f"| {loc} | {on:.3f} / {off:.3f} | {'yes' if on < off else 'no'} |", file=out)
    # the same runs paired (route, seed, fault, size: FDIR and without), per location: how
    # often FDIR's after-fault RMS is lower, the same to the 0.5 mm the tables print, or
    # higher; how the fault without FDIR compared with fault-free (did it degrade the mission
    # at all?); and FDIR's mission time against the run without (a speed-sensor bias that
    # reads fast slows the rover without FDIR, and a slower rover tracks closer)
    paired: dict[str, dict] = defaultdict(lambda: {"d": [], "dt": []})
    for (label, *_), v in pairs.items():
        if True in v and False in v:
            a, b = v[True], v[False]
            if a["cross_track_rms_after_fault_m"] is not None and \
                    b["cross_track_rms_after_fault_m"] is not None:
                paired[label.split(":")[0]]["d"].append(
                    a["cross_track_rms_after_fault_m"] - b["cross_track_rms_after_fault_m"])
            if a.get("completed_s") is not None and b.get("completed_s") is not None:
                paired[label.split(":")[0]]["dt"].append(a["completed_s"] - b["completed_s"])
    none_ratio = defaultdict(list)
    for label, c in cells.items():
        none_ratio[label.split(":")[0]] += c[False]["ratio"]
    print("\n| location | pairs: FDIR lower / same (0.5 mm) / higher | paired RMS difference "
          "FDIR - none, median, m | none / fault-free, median | mission time FDIR - none, "
          "median, s |", file=out)
    print("| --- | --- | --- | --- | --- |", file=out)
    for loc in sorted(paired):
        d = paired[loc]["d"]
        lower = sum(x < -5e-4 for x in d)
        same = sum(abs(x) <= 5e-4 for x in d)
        print(f"| {loc} | {lower} / {same} / {len(d) - lower - same} | {med(d):+.4f} | "
              f"{med(none_ratio[loc]):.2f} | {med(paired[loc]['dt']):+.2f} |", file=out)
    free = [r for r in rows if r["location"] is None and r["fdir"]]
    responses = sum(r["score"].get("fdir_responses") or 0 for r in free)
    done_on = sum(c[True]["done"] for c in cells.values())
    n_on = sum(c[True]["n"] for c in cells.values())
    print(f"\nFDIR: {done_on}/{n_on} faulty runs completed ({done_on / max(n_on, 1):.1%}); "
          f"{len(free)} fault-free runs with FDIR, {responses} responses", file=out)
    for v in (True, False):      # every faulty run pooled (README's table)
        ratios = sorted(x for c in cells.values() for x in c[v]["ratio"])
        done = sum(c[v]["done"] for c in cells.values())
        n = sum(c[v]["n"] for c in cells.values())
        if ratios:
            p95 = ratios[min(len(ratios) - 1, int(0.95 * len(ratios)))]
            print(f"pooled {'FDIR' if v else 'none'}: {done}/{n} completed "
                  f"({done / max(n, 1):.1%}); after-fault RMS / fault-free median "
                  f"{med(ratios):.2f}x, p95 {p95:.1f}x", file=out)
    low = [f"{k} {v:.0%}" for k, v in bars["completion"] if v < COMPLETION_BAR]
    high = [f"{k} {v:.2f}" for k, v in bars["ratio"] if not v <= RATIO_BAR]
    worse = [k for k, v in bars["better"] if not v]
    print(f"completion >= {COMPLETION_BAR:.0%} per fault: "
          f"{'met' if not low else 'not met: ' + ', '.join(low)}", file=out)
    print(f"after-fault RMS <= {RATIO_BAR}x fault-free (median) per fault: "
          f"{'met' if not high else 'not met: ' + ', '.join(high)}", file=out)
    print(f"better than without FDIR for every fault location: "
          f"{'met' if not worse else 'not met: ' + ', '.join(worse)}", file=out)
    return {"cells": {k: dict(v) for k, v in cells.items()}, "low": low, "high": high,
            "worse": worse, "responses_fault_free": responses}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("spec", nargs="?", help="the campaign's spec (TOML path or bundled name)")
    ap.add_argument("folder", nargs="?", help="the finished campaign's folder")
    ap.add_argument("--quick", action="store_true", help="simulate and score a tiny campaign")
    a = ap.parse_args(argv)
    if a.quick == bool(a.spec or a.folder):
        ap.error("give SPEC and FOLDER, or --quick")
    from mujoco_rover.campaign.spec import SpecError, from_toml_text, resolve
    if a.quick:
        from mujoco_rover.campaign.execute import run_here
        campaign = from_toml_text(QUICK_SPEC)
        with tempfile.TemporaryDirectory() as d:
            score(campaign, run_here(campaign, Path(d)))
        return 0
    if not a.folder:
        ap.error("give SPEC and FOLDER")
    try:
        campaign = resolve(a.spec)
    except (SpecError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if not (Path(a.folder) / "campaign.sqlite").is_file():
        print(f"error: {a.folder}: no campaign ledger (campaign.sqlite) there", file=sys.stderr)
        return 2
    score(campaign, a.folder)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
