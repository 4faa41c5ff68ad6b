"""Why is the input offset's after-fault cross-track with FDIR no better than without it?
(issue 31; docs/fdir.md "The input offset").

    python benchmarks/studies/fdir_input_offset.py [--seeds 3] [--families slalom zigzag-tight]

Design routes only (the ``slalom`` and ``zigzag-tight`` families at design seeds from 2900 on,
``mujoco_rover.routes.SEED_ROLES``; 4 segments, ``default`` sensors, onset 10 s; the held-out
study's duration rule, 2.5x the route's shortest time plus 20 s). Per route: the fault-free run,
``input.left=-1@10`` without FDIR and with it. Printed per run: the compensation's time and
estimate (the finding's ``decided_s`` and magnitude), and the cross-track RMS (true pose,
nearest leg, as the held-out study measures it) over three windows: the whole after-fault
stretch (from the onset), from the onset to the compensation, and from the compensation on;
then the 5 s after the compensation (the hand-over's transient). The ratio to the fault-free
run is taken per window, so a window where the faulty run is no worse reads 1.00.

What it showed and decided: docs/fdir.md "The input offset" (the numbers are its output).
"""

from __future__ import annotations

import argparse
import math

import numpy as np


def cross_track(result) -> np.ndarray:
    from mujoco_rover.mission import nearest_leg_distance
    return nearest_leg_distance(result.x[:, 3:5], result.waypoints, result.scenario.start)


def scenario(family: str, seed: int, fault: str | None, fdir: bool):
    from mujoco_rover.faults import parse_fault_spec
    from mujoco_rover.scenario import Pattern, Scenario, shortest_route_time_s
    s = Scenario(name=f"{family}-{seed}", seed=seed, noise="default",
                 pattern=Pattern(family, (("seed", seed),)))
    dur = math.ceil(2.5 * shortest_route_time_s(s)) + 20.0
    return s.replace(duration_s=dur, fdir=fdir,
                     faults=() if fault is None else (parse_fault_spec(fault),))


def _rms(e, m) -> float:
    return math.sqrt(float(np.mean(e[m] ** 2))) if m.any() else math.nan


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--families", nargs="+", default=["slalom", "zigzag-tight"])
    ap.add_argument("--fault", default="input.left=-1@10")
    a = ap.parse_args(argv)
    from mujoco_rover.pipeline import run_scenario
    onset = 10.0
    print("| route | compensation s (estimate V) | after-fault RMS m: fault-free / none / FDIR "
          "| onset..compensation: none / FDIR (ratio to fault-free) | compensation..last "
          "waypoint: none / FDIR (ratio) | parked after it: none / FDIR (ratio) |")
    print("| --- | --- | --- | --- | --- | --- |")
    for fam in a.families:
        for seed in range(2900, 2900 + a.seeds):
            free = run_scenario(scenario(fam, seed, None, False))[0]
            none = run_scenario(scenario(fam, seed, a.fault, False))[0]
            on = run_scenario(scenario(fam, seed, a.fault, True))[0]
            comp = next((r for r in on.fdir.responses if r["response"] == "compensate"), None)
            t_c = comp["t_s"] if comp else math.inf
            # the last waypoint: the later of the runs' (the parked window is parked for all)
            t_end = max(float(r.reached_s[-1]) if np.isfinite(r.reached_s[-1]) else math.inf
                        for r in (free, none, on))
            e = {k: cross_track(r) for k, r in (("free", free), ("none", none), ("on", on))}
            t = free.t
            w_all = t >= onset
            windows = ((t >= onset) & (t < min(t_c, t_end)), (t >= t_c) & (t < t_end),
                       t >= t_end)
            cells = []
            for w in windows:
                f0 = _rms(e["free"], w)
                cells.append("-" if not w.any() else
                             f"{_rms(e['none'], w):.3f} / {_rms(e['on'], w):.3f} "
                             f"({_rms(e['none'], w) / f0:.2f} / {_rms(e['on'], w) / f0:.2f})")
            resp = "none" if comp is None else f"{t_c:.2f} ({comp['estimate']:.3f})"
            later = [r["response"] for r in on.fdir.responses if r is not comp]
            if later:
                resp += "; then " + ", ".join(later)
            print(f"| {fam}-{seed} | {resp} | {_rms(e['free'], w_all):.3f} / "
                  f"{_rms(e['none'], w_all):.3f} / {_rms(e['on'], w_all):.3f} | "
                  + " | ".join(cells) + " |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
