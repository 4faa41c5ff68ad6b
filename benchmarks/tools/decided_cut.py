"""Is every finding's ``decided_s`` truthful on routes no detector rule was developed on?
(docs/detection.md, "When a verdict is decided").

    python benchmarks/tools/decided_cut.py [--noise none default field] [--workers 2]
    python benchmarks/tools/decided_cut.py --quick   # three runs in this process, seconds

For one fault per kind and location group (input offset, gain, stuck; sensor offset, gain,
stuck, noise, dropout; motor open, gain, resistance; wheel radius) on random-110 and random-111
(held out: fault-free in the nominal-held-out campaigns only; seed 403; onset 30 s; 60 s), it
runs the ``combined`` detector (``diagnosis.json``), then cuts each run at each finding's
``decided_s`` and at its ``detected_s`` (:func:`mujoco_rover.output.cut_result`: the log up to
that tick and the onboard FDI run again on it) and diagnoses the cut. It prints per preset the
findings, how many the cut at ``decided_s`` reproduced (same location, kind, onset, size: the
contract), how many the cut at ``detected_s`` did, the first-alarm dropouts' alarm delay, and
the median and largest ``decided_s - detected_s``. About 3 s per run and worker. ``--quick``:
random-110, ideal sensors (unless ``--noise`` says otherwise), three faults, in this process.
"""

from __future__ import annotations

import argparse
import itertools
from collections import defaultdict
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROUTES = ("routes/random-110.toml", "routes/random-111.toml")
SEED, ONSET_S, DURATION_S = 403, 30.0, 60.0
SPECS = (["input.left=-1@30", "input.right:gain=0.7@30", "input.left:stuck@30"]
         + [f"sensor.{c}{k}@30" for c, k in
            (("u", "=0.2"), ("u", ":gain=0.8"), ("u", ":noise=0.1"), ("v", "=-0.2"),
             ("r", "=0.1"), ("r", ":stuck"), ("x", "=1"), ("y", ":gain=0.8"), ("psi", "=-0.2"),
             ("psi", ":stuck"))]
         + [f"sensor.{c}:dropout@30" for c in ("u", "v", "r", "x", "y", "psi")]
         + ["motor.fl:open@30", "motor.rr:gain=0.5@30", "motor.fr:resistance=2@30",
            "wheel.rl:radius=0.9@30"])
QUICK_SPECS = ("sensor.u=0.2@30", "input.left=-1@30", "sensor.x:dropout@30")
KEYS = ("location", "kind", "onset_s", "magnitude")


def run_case(case):
    from mujoco_rover import campaigns, output, runner, scenario
    from mujoco_rover.faults import parse_fault_spec
    route, noise, spec = case
    s = scenario.load(Path(campaigns.__file__).parent / route).replace(
        duration_s=DURATION_S, noise=noise, seed=SEED, faults=(parse_fault_spec(spec),))
    r = runner.run(s)
    d = output.diagnose(r)
    out = []
    for f in d["diagnosis"]:
        same = {}
        for when in ("decided_s", "detected_s"):
            dc = output.diagnose(output.cut_result(r, f[when]))
            same[when] = any(all(g[k] == f[k] for k in KEYS) for g in dc["diagnosis"])
        out.append((f["location"], f["kind"], f["detected_s"], f["decided_s"], same))
    return case, d["alarm"]["first_s"], out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--noise", nargs="+", default=None, choices=("none", "default", "field"))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args(argv)
    noises = a.noise or (["none"] if a.quick else ["none", "default", "field"])
    routes, specs = (ROUTES[:1], QUICK_SPECS) if a.quick else (ROUTES, SPECS)
    cases = list(itertools.product(routes, noises, specs))
    if a.quick or a.workers <= 1:
        results = [run_case(c) for c in cases]
    else:
        with ProcessPoolExecutor(a.workers) as ex:
            results = list(ex.map(run_case, cases))
    agg = defaultdict(lambda: {"runs": 0, "findings": 0, "decided": 0, "detected": 0,
                               "waits": [], "drop": [], "not": []})
    for (route, noise, spec), first, found in results:
        g = agg[noise]
        g["runs"] += 1
        for loc, kind, det, dec, same in found:
            g["findings"] += 1
            g["decided"] += same["decided_s"]
            g["detected"] += same["detected_s"]
            g["waits"].append(dec - det)
            if not same["decided_s"]:
                g["not"].append(f"{Path(route).stem} {spec}: {loc} {kind}")
        if ":dropout" in spec:
            g["drop"].append(None if first is None else first - ONSET_S)
        print(f"{Path(route).stem:11s} {noise:8s} {spec:26s} "
              + ("; ".join(f"{loc} {kind} detected {det:.2f} decided {dec:.2f} cut at decided "
                           f"{'same' if s['decided_s'] else 'DIFFERENT'}, at detected "
                           f"{'same' if s['detected_s'] else 'different'}"
                           for loc, kind, det, dec, s in found) or "no finding"))
    for noise, g in agg.items():
        w = sorted(g["waits"])
        med = w[len(w) // 2] if w else float("nan")
        drop = [x for x in g["drop"] if x is not None]
        print(f"{noise}: {g['runs']} runs, {g['findings']} findings; reproduced by the cut at "
              f"decided_s {g['decided']}/{g['findings']}, at detected_s "
              f"{g['detected']}/{g['findings']}; decided_s - detected_s median {med:.2f} s, "
              f"max {max(w) if w else float('nan'):.2f} s; dropouts alarmed "
              f"{len(drop)}/{len(g['drop'])}, within {max(drop) if drop else float('nan'):.2f} s")
        for x in g["not"]:
            print(f"  not reproduced: {x}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
