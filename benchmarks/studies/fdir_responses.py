"""Each FDIR response against no FDIR, one fault per accommodated kind (docs/fdir.md).

    python benchmarks/studies/fdir_responses.py [--seed 5] [--duration 60]

A route the response design never used (start (0, 0, 0); waypoints (10, 0), (10, 10), (0, 10),
(0, 20), (10, 20): 50 m of legs and four 90 degree turns), ``default`` sensors, one fault per
row at 8 s (10 s for the dropout, which ends at 30 s: a GNSS outage). Each fault is run with and
without ``[fdir] enabled``; printed per row: the responses (time, name), the waypoints reached,
the safe stop, and the cross-track error from the true pose (RMS from the first response on;
the distance to the nearest leg of the route) with and without FDIR.

What it showed (seed 5, 60 s; docs/fdir.md holds the table): each response fires on its fault
and none on the fault-free run; corrections, the exclusion and the reallocations lower the
after-fault cross-track; an input gain compensated as an offset is reverted by the check and
the rover holds; the stuck heading is a hold. It decided: the responses ship as they are, the speed of the
diagnosis (offsets are decided about 20 s after the onset: the encoders' window) is what limits
the after-fault cross-track, not the response.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

WAYPOINTS = ((10.0, 0.0), (10.0, 10.0), (0.0, 10.0), (0.0, 20.0), (10.0, 20.0))
FAULTS = (None, "input.left=-1.5@8", "input.right:gain=0.7@8", "sensor.x=0.5@8",
          "sensor.psi=0.1@8", "sensor.r=0.05@8", "sensor.x:dropout@10,until=30",
          "sensor.psi:stuck@8", "motor.fl:open@8", "motor.rr:gain=0.5@8")


def cross_track(result) -> np.ndarray:
    """Distance of the true position to the nearest leg of the route, m, per tick."""
    from mujoco_rover.mission import nearest_leg_distance
    return nearest_leg_distance(result.x[:, 3:5], result.waypoints, result.scenario.start)


def scenario(fault: str | None, seed: int, duration: float, fdir: bool):
    from mujoco_rover.faults import parse_fault_spec
    from mujoco_rover.scenario import Scenario
    return Scenario(name="fdir-study", duration_s=duration, seed=seed, noise="default",
                    waypoints=WAYPOINTS, fdir=fdir,
                    faults=() if fault is None else (parse_fault_spec(fault),))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--duration", type=float, default=60.0)
    a = ap.parse_args(argv)
    from mujoco_rover.pipeline import run_scenario
    print("| fault | responses | waypoints (FDIR / none) | safe stop s | cross-track RMS after "
          "the response, m (FDIR / none) |")
    print("| --- | --- | --- | --- | --- |")
    for f in FAULTS:
        on, _ = run_scenario(scenario(f, a.seed, a.duration, True))
        off, _ = run_scenario(scenario(f, a.seed, a.duration, False))
        resp = on.fdir.responses
        t0 = resp[0]["t_s"] if resp else 0.0
        m = on.t >= t0
        ct_on, ct_off = cross_track(on), cross_track(off)
        rms = lambda c: math.sqrt(float(np.mean(c[m] ** 2)))   # noqa: E731
        n_on = int((on.reached_s == on.reached_s).sum())
        n_off = int((off.reached_s == off.reached_s).sum())
        names = ", ".join(f"{r['t_s']:.1f} {r['response']}" for r in resp) or "none"
        stop = "-" if on.fdir.safe_stop_s is None else f"{on.fdir.safe_stop_s:.1f}"
        print(f"| {f or 'fault-free'} | {names} | {n_on} / {n_off} of {len(on.waypoints)} | "
              f"{stop} | {rms(ct_on):.3f} / {rms(ct_off):.3f} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
