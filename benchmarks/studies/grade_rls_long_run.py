"""The grade estimator's covariance over a long fault-free run with the adaptation
(docs/conditions.md, "Slow faults (ramps)", the known gap).

    python benchmarks/studies/grade_rls_long_run.py [--duration 400] [--seed 611]

The 680 s fault-free run of ``benchmarks/studies/adaptation_ramps.py`` (route
``benchmarks/specs/routes/random-131.toml``, ``default`` sensors, nominal conditions) alarms at
401 s with the adaptation and not without it. This runs the same scenario with the adaptation
and watches the grade RLS (:class:`analytic_model.adapt.GradeEstimator`'s ``rls``) without
changing it: each update is wrapped to record, before it, the largest difference of ``P[i][j]``
and ``P[j][i]``, the least eigenvalue of ``P``'s symmetric part and the update's denominator
``lambda + phi' P phi``, and prints them per time window beside the largest grade estimate.
About 10 s CPU for 400 s.

What it showed, before ``RLS.update`` kept ``P`` symmetric by construction: the asymmetry grew
from 2e-13 to 1e-4 by 300 s and 0.03 by 356 s (the forgetting multiplies an antisymmetric part
by ``1 / lambda`` per update, nothing contracts it); the least eigenvalue was negative from
between 300 and 356 s, -3.2 by 358 s; the denominator crossed zero at 357 s, where the grade
estimate (within 0.1 m/s^2 of zero so far) jumped to -3.0 m/s^2 in a tick. With the update
symmetric (``python benchmarks/studies/grade_rls_long_run.py --duration 420``): asymmetry 0 in
every window, least eigenvalue 2.8e-4 or more, the least denominator 1, the grade within
0.094 m/s^2 of zero throughout.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

ROUTE = Path(__file__).resolve().parents[2] / "benchmarks" / "specs" / "routes" / "random-131.toml"
WINDOWS = (0.0, 100.0, 300.0, 356.0, 358.0, 400.0, 680.0)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=400.0)
    ap.add_argument("--seed", type=int, default=611)
    a = ap.parse_args(argv)
    from analytic_model import adapt
    from mujoco_rover import runner, scenario

    grade_rls, log = set(), []
    init, update = adapt.GradeEstimator.__init__, adapt.RLS.update

    def watched_init(self, *args, **kw):
        init(self, *args, **kw)
        grade_rls.add(id(self.rls))

    def watched_update(self, phi, y, noise=1.0):
        if id(self) in grade_rls:
            P = np.array(self.P)
            x = np.asarray(phi, dtype=float)
            log.append((np.abs(P - P.T).max(), np.linalg.eigvalsh(0.5 * (P + P.T)).min(),
                        self.lam + x @ P @ x))
        return update(self, phi, y, noise)

    adapt.GradeEstimator.__init__, adapt.RLS.update = watched_init, watched_update
    try:
        s = scenario.load(ROUTE).replace(noise="default", seed=a.seed, adapt=True,
                                         duration_s=a.duration)
        r = runner.run(s)
    finally:
        adapt.GradeEstimator.__init__, adapt.RLS.update = init, update
    arr = np.array(log)
    t_up = np.arange(len(arr)) * s.control_period_s      # one update per tick from the start
    g = np.asarray(r.extra["est.grade_mps2"], dtype=float)
    t = np.asarray(r.t, dtype=float)[-len(g):]
    print(f"{s.name}, seed {a.seed}, {a.duration:g} s with the adaptation; {len(arr)} grade RLS "
          "updates")
    print("| window, s | max asymmetry of P | least eigenvalue of P | least denominator | "
          "max abs grade estimate, m/s^2 |")
    print("| --- | --- | --- | --- | --- |")
    for lo, hi in zip(WINDOWS[:-1], WINDOWS[1:]):
        m, mg = (t_up >= lo) & (t_up < hi), (t >= max(lo, 5.0)) & (t < hi)
        if not m.any():
            continue
        gmax = np.nanmax(np.abs(g[mg])) if mg.any() else float("nan")
        print(f"| {lo:g} to {hi:g} | {arr[m, 0].max():.2g} | {arr[m, 1].min():.3g} | "
              f"{arr[m, 2].min():.4g} | {gmax:.3g} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
