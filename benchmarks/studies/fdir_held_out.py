"""FDIR on held-out routes: responses on fault-free runs, and each accommodated fault kind with
and without FDIR (docs/fdir.md "Held out").

    python benchmarks/studies/fdir_held_out.py [--free 30] [--seeds 4] [--faults SPEC ...]

Routes: the ``mixed`` family (validation only: neither the model fit nor the detector design
drove it), validation seeds from 3500 on (``mujoco_rover.routes.SEED_ROLES``), 4 segments;
``default`` sensors; each run lasts 2.5x the route's shortest time plus 20 s (the family's turns on the spot
and hairpins are slow: 1.5x + 10 s left most routes unfinished without any fault). The fault-free
part runs ``--free`` routes with FDIR and counts the responses per simulated hour. The fault
part runs ``--seeds`` routes per fault (onset 10 s; the dropout ends 15 s later) with and
without FDIR and prints per fault: completion (the last waypoint reached), the after-fault
cross-track RMS from the true pose (median; from the onset to the run's end, nearest leg)
against the same route's fault-free run, the same as the mission block measures it (the active
leg, from the onset to the last waypoint: a parked rover's ticks left out), and the safe
stops.

What it showed and decided: see docs/fdir.md "Held out" (the numbers are its output).
"""

from __future__ import annotations

import argparse
import math
import statistics

import numpy as np

FAULTS = ("input.left=-1@10", "sensor.x=0.5@10", "sensor.psi=0.1@10",
          "sensor.x:dropout@10,until=25", "motor.fl:open@10", "motor.rr:gain=0.5@10")


def cross_track(result) -> np.ndarray:
    """Distance of the true position to the nearest leg of the route, m, per tick."""
    from mujoco_rover.mission import nearest_leg_distance
    return nearest_leg_distance(result.x[:, 3:5], result.waypoints, result.scenario.start)


def mission_rms_after(result, onset: float) -> float:
    """The mission block's after-fault cross-track RMS (``summary.json``
    ``mission.cross_track_rms_after_fault_m``): against the active leg, over the ticks from
    ``onset`` to the last waypoint (all of them if it is never reached), so a parked rover's
    ticks are not in it; also for a fault-free run, from the same time."""
    from mujoco_rover.mission import cross_track as active_leg
    e = active_leg(result.x[:, 3:5], result.waypoints, result.scenario.start, result.active_wp)
    end = float(result.reached_s[-1]) if np.isfinite(result.reached_s[-1]) else math.inf
    m = (result.t >= onset) & (result.t < end)
    return math.sqrt(float(np.mean(e[m] ** 2)))


def scenario(seed: int, fault: str | None, fdir: bool):
    from mujoco_rover.faults import parse_fault_spec
    from mujoco_rover.scenario import Pattern, Scenario, shortest_route_time_s
    s = Scenario(name=f"fdir-held-out-{seed}", seed=seed, noise="default",
                 pattern=Pattern("mixed", (("seed", seed), ("segments", 4))))
    dur = math.ceil(2.5 * shortest_route_time_s(s)) + 20.0
    return s.replace(duration_s=dur, fdir=fdir,
                     faults=() if fault is None else (parse_fault_spec(fault),))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--free", type=int, default=30)
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--faults", nargs="+", default=list(FAULTS),
                    help="the fault rows to run (default: all of FAULTS)")
    a = ap.parse_args(argv)
    from mujoco_rover.pipeline import run_scenario
    from mujoco_rover import output
    from mujoco_rover.rovers import calibration_context
    hours, n_resp, n_runs, n_alarm, n_done, kinds = 0.0, 0, 0, 0, 0, {}
    for seed in range(3600, 3600 + a.free):
        s = scenario(seed, None, True)
        r, _ = run_scenario(s)
        with calibration_context(s.rover):
            d = output.diagnose(r)          # the diagnosis alone: its false alarms
        hours += r.scenario.duration_s / 3600.0
        n_resp += len(r.fdir.responses)
        n_runs += bool(r.fdir.responses)
        n_alarm += d["alarm"]["first_s"] is not None
        n_done += bool(np.isfinite(r.reached_s).all())
        for x in r.fdir.responses:
            kinds[x["response"]] = kinds.get(x["response"], 0) + 1
    print(f"fault-free with FDIR: {a.free} runs, {hours:.2f} simulated hours, {n_done} completed; "
          f"{n_resp} responses in {n_runs} runs ({kinds}); the diagnosis alone alarmed in "
          f"{n_alarm} runs", flush=True)
    if a.seeds <= 0:         # the fault-free part alone
        return 0
    print("| fault | completed FDIR / none | after-fault cross-track RMS, median: FDIR / none / "
          "fault-free, m | ratio to fault-free FDIR / none | the mission block's (to the last "
          "waypoint): FDIR / none / fault-free, m (ratios) | safe stops | responses |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    free = {}
    for f in a.faults:
        done, rms, stops, names = {True: 0, False: 0}, {True: [], False: [], None: []}, 0, []
        mis = {True: [], False: [], None: []}
        for seed in range(3500, 3500 + a.seeds):
            if seed not in free:
                free[seed] = run_scenario(scenario(seed, None, False))[0]
            fr = free[seed]
            m = fr.t >= 10.0
            rms[None].append(math.sqrt(float(np.mean(cross_track(fr)[m] ** 2))))
            mis[None].append(mission_rms_after(fr, 10.0))
            for on in (True, False):
                r, _ = run_scenario(scenario(seed, f, on))
                done[on] += bool(np.isfinite(r.reached_s).all())
                rms[on].append(math.sqrt(float(np.mean(cross_track(r)[m] ** 2))))
                mis[on].append(mission_rms_after(r, 10.0))
                if on:
                    stops += r.fdir.safe_stop_s is not None
                    names.append("+".join(x["response"] for x in r.fdir.responses) or "none")
        med = {k: statistics.median(v) for k, v in rms.items()}
        mm = {k: statistics.median(v) for k, v in mis.items()}
        print(f"| {f} | {done[True]}/{a.seeds} / {done[False]}/{a.seeds} | {med[True]:.3f} / "
              f"{med[False]:.3f} / {med[None]:.3f} | {med[True] / med[None]:.2f} / "
              f"{med[False] / med[None]:.2f} | {mm[True]:.3f} / {mm[False]:.3f} / "
              f"{mm[None]:.3f} ({mm[True] / mm[None]:.2f} / {mm[False] / mm[None]:.2f}) | "
              f"{stops} | {', '.join(names)} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
