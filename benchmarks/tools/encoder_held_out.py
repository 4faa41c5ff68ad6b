"""The wheel encoders' sequential tests on routes no detector rule was developed on
(docs/detection.md, "Motors and wheels: the encoders").

    python benchmarks/tools/encoder_held_out.py [--noise none default field] [--workers 2]
    python benchmarks/tools/encoder_held_out.py --quick   # three runs in this process, seconds

The encoders' two tests (Wald's SPRT per side on the front-rear relative speed difference,
:func:`analytic_model.wheels.relative_speed_change`, and on the speed against the encoders'
ground speed, :func:`~analytic_model.wheels.speed_change`) on these groups of faults, on routes
no detector rule was developed on (random-110 to
random-113, fault-free in the nominal-held-out campaigns only; seed 402; onset 30 s; 60 s):
fault-free, input faults (+-1 V), speed and gyro biases (+-0.2 m/s, +-0.1 rad/s), and every
motor and wheel fault the encoders are meant to see (``motor.<w>:gain=0.5``, ``motor.<w>:open``,
``wheel.<w>:radius=0.9``). Per group and preset it prints the largest ``|change|`` (the tests'
estimates) of the front-rear difference and of the speed, the runs with a side decided
"changed", with a side undecided at the cap, the runs whose speed test decided "moved", the
median time the front-rear test took after the onset, and the combined detector's outcomes: wrong
(a finding at a location that is neither the injected one nor, for a motor or wheel fault, its
side with the injected location among the candidates), and for motor and wheel faults how many
the encoders withdrew to "not isolated". About 1.2 s per run and worker. ``--quick``: the first
route, ideal sensors (unless ``--noise`` says otherwise), fault-free, ``motor.fl:gain=0.5`` and
``wheel.fl:radius=0.9``, in this process.
"""

from __future__ import annotations

import argparse
import itertools
from collections import defaultdict
from concurrent.futures import ProcessPoolExecutor
from contextlib import nullcontext
from pathlib import Path

ROUTES = ("routes/random-110.toml", "routes/random-111.toml", "routes/random-112.toml",
          "routes/random-113.toml")
SEED, ONSET_S, DURATION_S = 402, 30.0, 60.0
W = ("fl", "fr", "rl", "rr")
SIDE = {"fl": "left", "rl": "left", "fr": "right", "rr": "right"}
SPECS = ([None] + [f"input.{s}={m}@30" for s in ("left", "right") for m in ("-1", "1")]
         + [f"sensor.u={m}@30" for m in ("-0.2", "0.2")]
         + [f"sensor.r={m}@30" for m in ("-0.1", "0.1")]
         + [f"motor.{w}:gain=0.5@30" for w in W] + [f"motor.{w}:open@30" for w in W]
         + [f"wheel.{w}:radius=0.9@30" for w in W])
QUICK_SPECS = (None, "motor.fl:gain=0.5@30", "wheel.fl:radius=0.9@30")


def group(spec: str | None) -> str:
    if spec is None:
        return "fault-free"
    loc = spec.split("@")[0].split("=")[0]
    if loc.startswith(("input.", "sensor.")):
        return loc.split(".")[0] + (f".{loc.split('.')[1]}" if loc.startswith("sensor.") else "")
    return loc.split(".")[0] + ":" + loc.split(":")[1]


def run_case(case):
    from analytic_model import wheels
    from mujoco_rover import campaigns, output, runner, scenario
    from mujoco_rover.faults import parse_fault_spec
    route, noise, spec = case
    s = scenario.load(Path(campaigns.__file__).parent / route).replace(
        duration_s=DURATION_S, noise=noise, seed=SEED,
        faults=() if spec is None else (parse_fault_spec(spec),))
    from analytic_model.evaluation import TARGET_SHIFT, _delta_shift, _encoder_counts
    r = runner.run(s)
    extra = output.detector_extra(r)
    counts = _encoder_counts(extra)
    ev = wheels.relative_speed_change(extra, r.t, ONSET_S, _delta_shift(extra), counts_per_rev=counts)
    sp = wheels.speed_change(extra, r.t, ONSET_S, TARGET_SHIFT["r_y.u"], counts)
    d = output.diagnose(r)
    change = (None if ev is None or not ev.readable
              else max(abs(v) for v in ev.change.values()))
    took = (None if ev is None or not ev.readable
            else float(r.t[min(ev.k, len(r.t) - 1)]) - ONSET_S)
    return (case, change, None if ev is None else list(ev.changed),
            None if ev is None else list(ev.undecided), took,
            None if sp is None else (sp.estimate, sp.decision),
            [x["location"] for x in d["diagnosis"]], d["isolation"]["candidates"],
            d["alarm"]["raised"])


def wrong(spec, found, cand) -> bool:
    if spec is None:
        return bool(found)
    loc = spec.split("@")[0].split("=")[0].split(":")[0]
    side = f"input.{SIDE[loc[-2:]]}" if loc.startswith(("motor.", "wheel.")) else None
    return any(x != loc and not (x == side and loc in cand) for x in found)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--noise", nargs="+",
                    help="presets (default: none default field; --quick: none)")
    ap.add_argument("--workers", type=int, default=2, help="1: in this process")
    ap.add_argument("--quick", action="store_true", help="three runs in this process")
    a = ap.parse_args(argv)
    from analytic_model import wheels
    if a.quick:
        todo, a.workers = list(itertools.product(ROUTES[:1], (a.noise or ["none"])[:1],
                                                 QUICK_SPECS)), 1
    else:
        todo = list(itertools.product(ROUTES, a.noise or ["none", "default", "field"], SPECS))
    stats = defaultdict(lambda: dict(runs=0, max_change=0.0, changed=0, undecided=0, took=[],
                                     max_speed=0.0, speed_over=0, wrong=0, withdrawn=0,
                                     unreadable=0))
    with ProcessPoolExecutor(a.workers) if a.workers > 1 else nullcontext() as pool:
        for (route, noise, spec), change, changed, undecided, took, sp, found, cand, alarm in (
                (pool.map if pool else map)(run_case, todo)):
            g = stats[(group(spec), noise)]
            g["runs"] += 1
            if change is None:
                g["unreadable"] += 1
            else:
                g["max_change"] = max(g["max_change"], change)
                g["took"].append(took)
            g["changed"] += bool(changed)
            g["undecided"] += bool(undecided)
            if sp is not None and sp[0] == sp[0]:
                g["max_speed"] = max(g["max_speed"], abs(sp[0]))
                g["speed_over"] += sp[1] in (-1, 1)
            g["wrong"] += wrong(spec, found, cand)
            g["withdrawn"] += alarm and not found
            print(f"{route.split('/')[-1][:-5]:11s} {noise:8s} {spec or 'fault-free':24s} "
                  f"change {'-' if change is None else f'{change:.4f}'} sides {changed} "
                  f"undecided {undecided} took {'-' if took is None else f'{took:.2f}'} "
                  f"speed {'-' if sp is None else f'{sp[0]:+.4f} ({sp[1]})'} "
                  f"found {found} cand {cand}", flush=True)
    from analytic_model.calibration import default_params
    from analytic_model.evaluation import TRACTION_KEY, _delta_shift
    shift = _delta_shift({TRACTION_KEY: default_params().traction_factor})
    print(f"\ntests: front-rear shift {shift:.4f} (H1, the traction law), "
          f"wrong rate {wheels.WRONG_RATE}, miss rate {wheels.MISS_RATE}, cap {wheels.WINDOW_S} s")
    print(f"{'group':18s} {'preset':8s} {'runs':>4s} {'max|change|':>11s} {'sides changed':>13s} "
          f"{'undecided':>9s} {'took (median)':>13s} {'max|speed|':>10s} {'speed moved':>11s} "
          f"{'no straight':>11s} {'not isolated':>12s} {'wrong':>5s}")
    for (gname, noise), g in sorted(stats.items()):
        took = f"{sorted(g['took'])[len(g['took']) // 2]:.2f}" if g["took"] else "-"
        print(f"{gname:18s} {noise:8s} {g['runs']:4d} {g['max_change']:11.4f} "
              f"{g['changed']:13d} {g['undecided']:9d} {took:>13s} {g['max_speed']:10.4f} "
              f"{g['speed_over']:11d} {g['unreadable']:11d} {g['withdrawn']:12d} "
              f"{g['wrong']:5d}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
