"""The slowest ramp the adapted detector still finds, per location (issue 30; docs/conditions.md
"Adapting to the conditions", "Slow faults (ramps)").

    python benchmarks/studies/adaptation_ramps.py --out DIR [--ramps 0 10 20 40 80 160 320 640]
        [--locations LOC ...] [--workers 1]

The online adaptation (``--adapt``, ``analytic_model/adapt.py``) learns slowly varying
disturbances of the input residuals as conditions: a fault that grows more slowly than it
follows can be absorbed. This measures where that starts. Each location of ``design-faults``
at its design size, one sign (:data:`FAULTS`: the paper's -1 V on the inputs, + on the
sensors), reached after a linear ramp of ``ramp_s`` from an onset at 20 s (0: a step), on a
route and seed no design step read (``benchmarks/specs/routes/random-131.toml``, 100 legs of
pattern seed 131; seed 611; nominal conditions; ``default`` sensors), with the adaptation on and
off. Each run lasts onset + ramp + 20 s, so a campaign holds one rung: the script writes one
spec per (rung, adapt) into ``DIR/specs/``, runs each with the product's own
``mujoco-rover campaign SPEC --out DIR/ramp-R-on|off --workers N`` (each with its fault-free
run of the same route, seed and duration, which must stay quiet for the rung to mean
anything), reads its ``runs.csv`` (and the ledger for the diagnosed size and the first
residual) and scores, for the ``combined`` detector: detected (the first alarm at or after the
onset: so none before), isolated right (the one finding is the injected location), the
detection delay after the onset, the fault's size at detection as a fraction of the design size
(``min(1, delay / ramp_s)``), the diagnosed size over the design size and the residual that
fired first. A fault run counts only where its rung's fault-free run stayed quiet or alarmed
later than it. The slowest ramp still found per location is the largest ``ramp_s`` whose run is
detected and isolated right, and beside it, where a faster rung was not, the largest with every
faster rung found too.

Writes ``DIR/adaptation_ramps.md`` (the tables, also printed) and ``DIR/adaptation_ramps.json``
(every row). A second call resumes: each campaign folder resumes from its ledger. The default
ladder is 144 runs, 28,620 s simulated: 12 to 13 min wall on one worker of the shared 2-core
machine (two runs; the 0 to 160 s rungs alone, 9,900 s simulated: 3.5 min).

What it showed: docs/conditions.md "Slow faults (ramps)" (the tables are its output).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
ROUTE = REPO / "benchmarks" / "specs" / "routes" / "random-131.toml"
#: The locations of ``design-faults`` at their design size, one sign each.
FAULTS = {"input.left": -1.0, "input.right": -1.0, "sensor.u": 0.2, "sensor.v": 0.2,
          "sensor.r": 0.1, "sensor.x": 1.0, "sensor.y": 1.0, "sensor.psi": 0.2}
RAMPS = (0.0, 10.0, 20.0, 40.0, 80.0, 160.0, 320.0, 640.0)
ONSET_S = 20.0
TAIL_S = 20.0           #: the run goes on this long after the ramp reached the design size
SEED = 611
NOISE = "default"
METHOD = "combined"


def spec_text(ramp: float, adapt: bool, locations: list[str], route: Path, seed: int) -> str:
    """One rung's campaign: every location at ``ramp`` s, the adaptation on or off, one
    fault-free run."""
    dur = ONSET_S + ramp + TAIL_S
    lines = [f"# adaptation_ramps.py: ramp {ramp:g} s, adapt {str(adapt).lower()}",
             f'name = "adaptation-ramps-{ramp:g}-{"on" if adapt else "off"}"',
             f"scenarios = [{json.dumps(str(route))}]", f"duration_s = {dur:.1f}",
             f'noise = ["{NOISE}"]', f"seeds = [{seed}]", "nominal_runs = 1",
             f"adapt = {str(adapt).lower()}"]
    for loc in locations:
        lines += ["", "[[faults]]", f'location = "{loc}"', f"magnitudes = [{FAULTS[loc]!r}]",
                  f"onsets_s = [{ONSET_S!r}]"]
        if ramp > 0:
            lines.append(f"ramp_s = {ramp!r}")
    return "\n".join(lines) + "\n"


def run_campaign(spec: Path, out: Path, workers: int) -> float:
    """``mujoco-rover campaign SPEC --out OUT --workers N`` in a child process; its wall time."""
    t0 = time.monotonic()
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO), env.get("PYTHONPATH")) if p)
    subprocess.run([sys.executable, "-m", "mujoco_rover", "campaign", str(spec), "--out",
                    str(out), "--workers", str(workers)], check=True, env=env)
    return time.monotonic() - t0


def _float(s: str) -> float | None:
    return None if s in ("", None) else float(s)


def ledger_extras(folder: Path) -> dict[int, dict]:
    """Per run id, from the ledger's score: the first finding's size (None without one) and
    the residual that fired first (None without an alarm)."""
    from mujoco_rover.campaign.ledger import Ledger
    out = {}
    with Ledger.open_existing(folder) as led:
        for r in led.rows():
            if r["status"] != "done" or not r["score"]:
                continue
            d = r["score"]["diagnoses"][METHOD]
            found = d.get("diagnosis") or []
            fired = {n: v["fired_s"] for n, v in d["residuals"].items() if v["fired_s"] is not None}
            out[r["run"]] = {"size": found[0].get("magnitude") if found else None,
                             "first_residual": min(fired, key=fired.get) if fired else None}
    return out


def read_rung(folder: Path, ramp: float, adapt: bool) -> list[dict]:
    """The rung's rows: the fault-free run (location None) and each fault run, scored."""
    extras = ledger_extras(folder)
    rows = []
    with open(folder / "runs.csv", newline="", encoding="utf-8") as fh:
        for r in csv.DictReader(fh):
            loc = r["location"] or None
            alarm = _float(r[f"{METHOD}.alarm_s"])
            diag = r[f"{METHOD}.diagnosed"] or None
            ex = extras.get(int(r["run"]), {})
            row = {"ramp_s": ramp, "adapt": adapt, "location": loc, "status": r["status"],
                   "alarm_s": alarm, "diagnosed": diag,
                   "first_residual": ex.get("first_residual")}
            if loc is not None:
                onset, mag = float(r["onset_s"]), float(r["magnitude"])
                delay = None if alarm is None else alarm - onset
                detected = alarm is not None and alarm >= onset
                iso = _float(r[f"{METHOD}.isolation_delay_s"])
                size = ex.get("size")
                row.update(
                    magnitude=mag, onset_s=onset, early=alarm is not None and alarm < onset,
                    detected=detected, isolated_right=detected and diag == loc,
                    delay_s=delay if detected else None,
                    size_at_detection=(None if not detected else
                                       1.0 if ramp == 0 else min(1.0, delay / ramp)),
                    isolation_delay_s=iso,
                    diagnosed_size=None if size is None else size / mag)
            rows.append(row)
    # a fault run counts only where the rung's fault-free run stayed quiet, or up to its alarm
    free = [x["alarm_s"] for x in rows if x["location"] is None]
    free_alarm = free[0] if free else None
    for x in rows:
        if x["location"] is not None:
            x["valid"] = free_alarm is None or (x["alarm_s"] is not None
                                                and x["alarm_s"] < free_alarm)
            x["isolated_right"] = x["isolated_right"] and x["valid"]
    return rows


def slowest(rows: list[dict], loc: str, adapt: bool, ramps: list[float]) -> dict:
    """The largest ramp found (detected and isolated right), and whether every faster rung
    was found too."""
    ok = {r["ramp_s"]: r["isolated_right"] for r in rows
          if r["location"] == loc and r["adapt"] == adapt}
    found = [x for x in ramps if ok.get(x)]
    top = max(found) if found else None
    every = None                      # the largest rung with every faster rung found too
    for x in ramps:
        if not ok.get(x):
            break
        every = x
    return {"slowest_found_s": top, "slowest_with_every_faster_s": every,
            "all_faster_found": top is not None and top == every}


def _g(x) -> str:
    return "none" if x is None else f"{x:g}"


def short(r: dict) -> str:
    """A cell of the compact table: F found (detected, isolated right), n.i. detected but not
    isolated, W wrong location, M missed, E alarm before the onset, FF the fault-free run
    alarmed first; with the detection delay, s."""
    if r is None or r.get("status") != "done":
        return "-"
    if r["early"]:
        return "E"
    if not r["valid"]:
        return "FF"
    if not r["detected"]:
        return "M"
    tag = "F" if r["isolated_right"] else (
        "n.i." if r["diagnosed"] in (None, "not isolated") else "W")
    return f"{tag} {r['delay_s']:.1f}"


def cell(r: dict) -> str:
    if r is None:
        return "-"
    if r.get("status") != "done":
        return r.get("status", "?")
    if r["early"]:
        return f"alarm before the onset ({r['alarm_s']:.1f} s)"
    if not r["valid"]:
        return f"alarm at {r['alarm_s']:.0f} s, the fault-free run's too"
    if not r["detected"]:
        return "missed"
    where = "found" if r["isolated_right"] else (
        f"wrong: {r['diagnosed']}" if r["diagnosed"] not in (None, "not isolated")
        else "not isolated")
    return f"{where} {r['delay_s']:.1f} s ({100 * r['size_at_detection']:.0f} %)"


def tables(rows: list[dict], ramps: list[float], locations: list[str]) -> list[str]:
    by = {(r["location"], r["ramp_s"], r["adapt"]): r for r in rows}
    out = ["Fault-free runs (same route, seed and duration as each rung's fault runs), first "
           f"alarm of `{METHOD}`:", "",
           "| ramp_s | duration, s | with adaptation | without |", "| --- | --- | --- | --- |"]
    for x in ramps:
        f = [by.get((None, x, a)) for a in (True, False)]
        txt = ["-" if r is None else
               "quiet" if r["alarm_s"] is None else f"alarm {r['alarm_s']:.2f} s" for r in f]
        out.append(f"| {x:g} | {ONSET_S + x + TAIL_S:g} | {txt[0]} | {txt[1]} |")
    def with_without(title, head, fmt):
        """A location x ramp table of ``fmt(run)`` with / without the adaptation."""
        rows_ = ["", title, "", "| location | " + " | ".join(head(x) for x in ramps) + " |",
                 "| --- |" + " --- |" * len(ramps)]
        for loc in locations:
            rows_.append(f"| `{loc}={FAULTS[loc]:g}` | " + " | ".join(
                f"{fmt(by.get((loc, x, True)))} / {fmt(by.get((loc, x, False)))}"
                for x in ramps) + " |")
        return rows_

    out += with_without("Fault runs: with / without the adaptation; the detection delay after "
                        "the onset and, in brackets, the share of the design size the ramp had "
                        "reached then:", lambda x: f"ramp {x:g} s", cell)
    out += with_without("Compact (with / without; F found, n.i. detected but not isolated, W "
                        "wrong location, M missed, E alarm before the onset, FF the fault-free "
                        "run alarmed first; the detection delay, s):", lambda x: f"{x:g} s", short)
    out += ["", "The residual that fired first (with / without):", "",
            "| location | " + " | ".join(f"{x:g} s" for x in ramps) + " |",
            "| --- |" + " --- |" * len(ramps)]
    for loc in locations:
        out.append(f"| `{loc}` | " + " | ".join(
            " / ".join(str((by.get((loc, x, a)) or {}).get("first_residual") or "-")
                       for a in (True, False)) for x in ramps) + " |")
    out += ["", "Slowest ramp still found (detected and isolated right), s; diagnosed size over "
            "the design size at that rung:", "",
            "| location | with adaptation | without |", "| --- | --- | --- |"]
    for loc in locations:
        txt = []
        for a in (True, False):
            s = slowest(rows, loc, a, ramps)
            if s["slowest_found_s"] is None:
                txt.append("none")
                continue
            r = by[(loc, s["slowest_found_s"], a)]
            ds = r["diagnosed_size"]
            every = _g(s["slowest_with_every_faster_s"])
            txt.append(f"{s['slowest_found_s']:g}"
                       + ("" if s["all_faster_found"] else f" (every rung to {every})")
                       + ("" if ds is None else f"; size {ds:.2f}"))
        out.append(f"| `{loc}` | {txt[0]} | {txt[1]} |")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, type=Path, help="the study's folder")
    ap.add_argument("--ramps", nargs="+", type=float, default=list(RAMPS),
                    help="ramp durations, s (0: a step)")
    ap.add_argument("--locations", nargs="+", default=list(FAULTS), choices=list(FAULTS))
    ap.add_argument("--route", type=Path, default=ROUTE)
    ap.add_argument("--seed", type=int, default=SEED)
    ap.add_argument("--workers", type=int, default=1)
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "specs").mkdir(exist_ok=True)
    ramps = sorted(a.ramps)
    rows, walls = [], {}
    t0 = time.process_time()
    for x in ramps:
        for adapt in (True, False):
            tag = f"ramp-{x:g}-{'on' if adapt else 'off'}"
            spec = a.out / "specs" / f"{tag}.toml"
            spec.write_text(spec_text(x, adapt, a.locations, a.route.resolve(), a.seed),
                            encoding="utf-8")
            walls[tag] = run_campaign(spec, a.out / tag, a.workers)
            print(f"{tag}: {walls[tag]:.0f} s wall", flush=True)
            rows += read_rung(a.out / tag, x, adapt)
    text = tables(rows, ramps, a.locations)
    print("\n".join(text))
    (a.out / "adaptation_ramps.md").write_text("\n".join(text) + "\n", encoding="utf-8")
    summary = {loc: {("with" if ad else "without"): slowest(rows, loc, ad, ramps)
                     for ad in (True, False)} for loc in a.locations}
    (a.out / "adaptation_ramps.json").write_text(json.dumps(
        {"route": str(a.route), "seed": a.seed, "noise": NOISE, "onset_s": ONSET_S,
         "tail_s": TAIL_S, "ramps_s": ramps, "faults": {k: FAULTS[k] for k in a.locations},
         "method": METHOD, "rows": rows, "slowest": summary, "wall_s": walls,
         "driver_cpu_s": time.process_time() - t0}, indent=1), encoding="utf-8")
    print(f"wall {sum(walls.values()):.0f} s over {len(walls)} campaigns", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
