"""Issue 30's single-motor target from finished campaign folders: how often a motor fault is
named to its motor, with its kind (``analytic_model/detect/motors.py``; docs/detection.md,
"Motors from the model").

    mujoco-rover campaign benchmarks/specs/motors-held-out.toml --workers 1 --out runs/motors-held-out
    mujoco-rover campaign benchmarks/specs/motors-fault-free.toml --workers 1 --out runs/motors-fault-free
    mujoco-rover campaign benchmarks/specs/drivetrain-others-held-out.toml --workers 1 --out runs/drivetrain-others
    python benchmarks/tools/motor_isolation.py runs/motors-held-out runs/motors-fault-free runs/drivetrain-others
    python benchmarks/tools/motor_isolation.py --cost     # the test's cost per tick, one 100 s run
    python benchmarks/tools/motor_isolation.py --quick    # two 30 s runs in this process

Per folder and noise preset (read from the ledger only; the fault's kind from the spec the
ledger holds): fault-free runs and the ones that alarmed; per motor-fault kind the runs whose
one finding is the injected motor (``named``), of those with the injected kind too, wrongly
located (another motor, a side, a sensor: any other finding), not isolated (with the
candidates), missed and early; each share with its Wilson 95 % interval, and every motor-fault
run that was not named with its kind, one line each. For the other faults of a folder (inputs,
sensors, wheels), per group: the runs named to a motor, the runs isolated right, and for a wheel
radius the runs not isolated with the wheel among the candidates (and of those, with no motor
among them), each finding elsewhere one line.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
from collections import defaultdict
from pathlib import Path

#: ``--quick``'s campaign: a fault-free run and one motor fault, field sensors.
QUICK_SPEC = '''name = "motor-isolation-quick"
scenarios = ["paper-nominal"]
duration_s = 30.0
noise = ["field"]
seeds = [1]
nominal_runs = 1
[[faults]]
location = "motor.rl"
kind = "gain"
magnitudes = [0.5]
onsets_s = [20.0]
'''

Z95 = 1.959963984540054       #: the normal's two-sided 95 % quantile


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson's score interval for ``k`` successes in ``n`` trials (E. B. Wilson, JASA 1927)."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    den = 1.0 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, mid - half), min(1.0, mid + half))


def share(k: int, n: int) -> str:
    lo, hi = wilson(k, n)
    return f"{k}/{n} ({100 * k / n:.1f} %, 95 % CI {100 * lo:.1f}-{100 * hi:.1f} %)" if n else "0/0"


def _kinds(led) -> dict[int, str]:
    """Run index -> the fault's kind, from the spec text the ledger holds."""
    from mujoco_rover.campaign.spec import from_toml_text
    meta = dict(led._con.execute("SELECT key, value FROM meta").fetchall())
    src = Path(meta.get("source", "."))
    c = from_toml_text(meta["spec_text"], source=str(src), base=src.parent if src.suffix else None)
    return {r.run: (dict(r.fault_options).get("kind") or "") for r in c.runs}


def classify(row: dict, d: dict, kind: str) -> str:
    alarm = d.get("alarm") or {}
    if not alarm.get("raised"):
        return "missed"
    if alarm.get("first_s") is not None and alarm["first_s"] < row["onset_s"]:
        return "early"
    locs = [(f["location"], f["kind"]) for f in d.get("diagnosis") or []]
    if not locs:
        return "not isolated"
    if [x[0] for x in locs] != [row["location"]]:
        return "wrong"
    return "named, kind" if locs[0][1] == kind else "named"


def summarise(folder: Path, method: str = "combined") -> list[str]:
    from mujoco_rover.campaign.ledger import Ledger
    out = [f"## {folder}"]
    with Ledger.open_existing(folder) as led:
        kinds = _kinds(led)
        rows = [r for r in led.rows() if r["status"] == "done" and r["score"]]
    by_noise = defaultdict(list)
    for r in rows:
        by_noise[r["noise"]].append(r)
    for noise, rs in sorted(by_noise.items()):
        nominal = [r for r in rs if r["location"] is None]
        if nominal:
            hours = sum(r["duration_s"] for r in nominal) / 3600.0
            alarmed = [r for r in nominal if r["score"]["diagnoses"][method]["alarm"]["raised"]]
            out.append(f"{noise}: fault-free {len(nominal)} runs, {hours:.2f} simulated h, "
                       f"alarmed {len(alarmed)}")
        faulty = [r for r in rs if r["location"] is not None
                  and r["location"].startswith("motor.")]
        groups = defaultdict(list)
        for r in faulty:
            groups[kinds.get(r["run"], "")].append(r)
        tot = defaultdict(int)
        for kind, g in sorted(groups.items()):
            c = defaultdict(int)
            for r in g:
                c[classify(r, r["score"]["diagnoses"][method], kind)] += 1
            n = len(g)
            named = c["named"] + c["named, kind"]
            for k, v in c.items():
                tot[k] += v
            tot["n"] += n
            out.append(f"{noise} motor:{kind}: named {share(named, n)}; with the kind "
                       f"{share(c['named, kind'], n)}; wrong {c['wrong']}, not isolated "
                       f"{c['not isolated']}, missed {c['missed']}, early {c['early']}")
        if faulty:
            n = tot["n"]
            named = tot["named"] + tot["named, kind"]
            out.append(f"{noise} all motor faults: named {share(named, n)}; with the kind "
                       f"{share(tot['named, kind'], n)}; wrong {share(tot['wrong'], n)}; "
                       f"not isolated {tot['not isolated']}, missed {tot['missed']}, "
                       f"early {tot['early']}")
        for r in faulty:
            d = r["score"]["diagnoses"][method]
            kind = kinds.get(r["run"], "")
            k = classify(r, d, kind)
            if k != "named, kind":
                f = (d.get("diagnosis") or [{}])[0]
                out.append(f"    {k}: run {r['run']} {Path(r['scenario']).stem} "
                           f"{r['location']}:{kind} -> {f.get('location', '-')}:"
                           f"{f.get('kind', '-')} {f.get('magnitude')} @ {f.get('onset_s')}; "
                           f"alarm {d['alarm']['first_s']}; candidates "
                           f"{d['isolation']['candidates']}")
        # faults that are not a motor: named to a motor (wrong: the currents' verdict), and for a
        # wheel radius whether its wheel stays among the candidates with no motor beside it
        others = [r for r in rs if r["location"] is not None
                  and not r["location"].startswith("motor.")]
        og = defaultdict(list)
        for r in others:
            og[r["location"].split(".")[0]].append(r)
        for grp, g in sorted(og.items()):
            d_of = [r["score"]["diagnoses"][method] for r in g]
            to_motor = sum(any(f["location"].startswith("motor.") for f in d.get("diagnosis") or [])
                           for d in d_of)
            right = sum([f["location"] for f in d.get("diagnosis") or []] == [r["location"]]
                        for r, d in zip(g, d_of))
            line = (f"{noise} {grp} faults: named to a motor {share(to_motor, len(g))}; "
                    f"isolated right {share(right, len(g))}")
            if grp == "wheel":
                cand = sum(not d.get("diagnosis") and r["location"] in d["isolation"]["candidates"]
                           for r, d in zip(g, d_of))
                clear = sum(not d.get("diagnosis") and r["location"] in d["isolation"]["candidates"]
                            and not any(c.startswith("motor.") for c in d["isolation"]["candidates"])
                            for r, d in zip(g, d_of))
                line += (f"; not isolated with the wheel a candidate {share(cand, len(g))}, of "
                         f"those with no motor a candidate {clear}")
            out.append(line)
            for r, d in zip(g, d_of):
                if any(f["location"] != r["location"] for f in d.get("diagnosis") or []):
                    f = d["diagnosis"][0]
                    out.append(f"    other finding: run {r['run']} {Path(r['scenario']).stem} "
                               f"{r['location']}={r['magnitude']} -> {f['location']}:{f['kind']}; "
                               f"candidates {d['isolation']['candidates']}")
        # the decision's delay after the onset, over the named runs
        delays = sorted(d["diagnosis"][0]["detected_s"] - r["onset_s"] for r in faulty
                        for d in [r["score"]["diagnoses"][method]]
                        if classify(r, d, kinds.get(r["run"], "")).startswith("named"))
        if delays:
            out.append(f"{noise}: decided (detected_s) after the onset: median "
                       f"{delays[len(delays) // 2]:.2f} s, max {delays[-1]:.2f} s")
    return out


def cost(duration_s: float = 100.0, repeats: int = 5) -> str:
    """The currents' test's cost: :func:`analytic_model.detect.motors.isolate` on one simulated
    fault-free serpentine with ``field`` sensors (the plant run once, without the onboard FDI),
    best of ``repeats``, per tick."""
    import time

    from analytic_model.calibration import default_params
    from analytic_model.detect import motors
    from mujoco_rover import runner, scenario
    s = scenario.bundled("paper-nominal").replace(duration_s=duration_s, noise="field", seed=1)
    r = runner.run(s, onboard=False)
    p = default_params()
    W = r.y_aux[:, 2:]
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        motors.isolate(p, r.t, r.u, W, r.y_current, "field")
        best = min(best, time.perf_counter() - t0)
    return (f"motors.isolate, {duration_s:g} s serpentine, field: {1e3 * best:.1f} ms, "
            f"{1e6 * best / len(r.t):.1f} us per tick (best of {repeats})")


def quick_campaign(folder: Path) -> Path:
    """Run :data:`QUICK_SPEC` in this process into a ledger in ``folder``."""
    from mujoco_rover.campaign.execute import run_here
    from mujoco_rover.campaign.spec import from_toml_text
    return run_here(from_toml_text(QUICK_SPEC), folder)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="*", type=Path)
    ap.add_argument("--method", default="combined")
    ap.add_argument("--quick", action="store_true",
                    help="summarise a two-run campaign simulated here instead of FOLDERS")
    ap.add_argument("--cost", action="store_true",
                    help="also time the currents' test on a 100 s run (simulated here)")
    a = ap.parse_args(argv)
    if a.quick == bool(a.folders or a.cost):
        ap.error("give campaign folders (and/or --cost) or --quick")
    if a.quick:
        with tempfile.TemporaryDirectory() as d:
            print("\n".join(summarise(quick_campaign(Path(d)), a.method)))
        print(cost(20.0, 3))
        return 0
    if a.cost:
        print(cost())
    for f in a.folders:
        print("\n".join(summarise(f, a.method)))
        print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
