"""GENISA's non-converged steps under noisy sensors: what they are, and which no voltage meets
(issue 33: "GENISA >= 99.5 % converged under default and field").

    python benchmarks/studies/genisa_reach.py [--presets default,field] [--no-search]

On the fault-free runs of ``benchmarks/tools/genisa_noise.py`` (the serpentine and the lawnmower
with seeds 101 and 102, random waypoints 41 and 42 with seeds 103 and 104, 100 s each; routes
and seeds the calibration never used), the one-pass GENISA (``analytic_model.batch``) with the
runner's target filter, and per non-converged step:

1. **What it is**: a side at the traction limit at all four RK4 stages of GENISA's last iterate
   (``saturated``), at it for part of the step, or below it; the stiction set (measured yaw
   rate within ``eps_r`` at both ends); the yaw rate crossing zero inside the step (where the
   turn term's radius factor and the friction's ``tanh`` bend the inverse); stopped at a voltage
   bound or at the iteration cap; the same step with the true accelerations (a diagnosis the
   rover cannot make: not converged there too means the plant, not the noise, asks for it);
   the first step after a 10 Hz GNSS fix (``field``).
2. **Which no voltage meets**: ``analytic_model.reach.beyond_limit``'s certificate, and an
   exhaustive check of it: a branch-and-bound search over the voltage box ``[-12, 12]^2``
   that discards a grid cell of width ``h`` when the error at its centre exceeds what the model's
   voltage gains allow within it (``1.2 volt_surge h`` in surge, ``1.2 volt_yaw h`` in yaw: the
   gains below the limit, which the clip only lowers, with 20 % for the back-EMF and drift along
   the path), refining the others by 4 down to ``h`` = 1e-3 V. A step whose every cell is
   discarded is out of reach whatever the solver; one with cells left at the finest grid is
   reported with its smallest error there.

What it showed (the shipped Jackal fit with its turn term; 63 994 steps per preset): every
non-converged step has a side at the limit at all four stages with the target asking for more
force than the limit gives (650 under ``field``, 278 under ``default``), none is a turn-term or
stiction artefact of the solver, and the search finds no voltage that meets any of them. The
certificate names 531 and 254 of them; the rest are out of reach too (the search says so) but
their margin is within the certificate's bound on the drift. Decided: the converged share is
reported beside the share out of reach, and the solver is left as it is (docs/genisa.md,
"Out of reach"). About 1 minute of CPU with the search.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))

from analytic_model import batch, calibration, reach  # noqa: E402
from analytic_model.targets import estimate  # noqa: E402
from mujoco_rover import runner  # noqa: E402

DT = 0.01


def search(p, start, target, lo=-12.0, hi=12.0, h0=0.25, h_min=1e-3, max_cells=200_000):
    """Branch and bound over the voltage box for one step: (reachable_not_excluded, min_error).

    ``min_error`` is the smallest max-norm error (surge in m/s^2, yaw in rad/s^2, each scaled by
    its Lipschitz margin) among the cells left at the finest level, or 0 if none is left; the
    first value is True when some cell could not be discarded."""
    k = p.coefficients
    g = np.arange(lo + h0 / 2, hi, h0)
    cl, cr = (a.ravel() for a in np.meshgrid(g, g, indexing="ij"))
    h = h0
    while True:
        n = cl.size
        y = batch._rk4_body(k, np.full(n, start[0]), np.full(n, start[1]), np.full(n, start[2]),
                            cl, cr, DT).mean_acc
        su = np.abs(target[0] - y[0]) / (1.2 * k.volt_surge * h)
        sr = np.abs(target[1] - y[2]) / (1.2 * k.volt_yaw * h)
        keep = np.maximum(su, sr) <= 1.0
        if not keep.any():
            return False, 0.0
        if h <= h_min or keep.sum() * 16 > max_cells:
            e = np.maximum(np.abs(target[0] - y[0]), np.abs(target[1] - y[2]))[keep]
            return True, float(e.min())
        off = (np.arange(4) - 1.5) * h / 4
        ol, orr = (a.ravel() for a in np.meshgrid(off, off, indexing="ij"))
        cl = (cl[keep][:, None] + ol[None, :]).ravel()
        cr = (cr[keep][:, None] + orr[None, :]).ravel()
        h /= 4


def main(argv=None) -> int:
    from genisa_noise import routes
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--presets", default="default,field")
    ap.add_argument("--no-search", action="store_true", help="skip the exhaustive check")
    args = ap.parse_args(argv)
    p = calibration.default_params()
    k = p.coefficients
    cap = k.traction_limit
    for noise in args.presets.split(","):
        tf = runner.filter_for(noise, DT)
        c = dict(steps=0, bad=0, sat=0, part=0, below=0, stiction=0, cross=0, bound=0, cap=0,
                 true_too=0, after_fix=0, cert=0, found=0, cpu_cert=0.0)
        left = []
        for s in routes(noise):
            r = runner.run(s, onboard=False)
            NU, TG = estimate(r.y, r.y_aux[:, :2], DT, tf)
            g = batch.genisa_steps(p, DT, NU[:-1], TG, tuple(r.ctrl_range))
            X = r.x
            gt = batch.genisa_steps(p, DT, X[:-1, :3], np.diff(X[:, [0, 2]], axis=0) / DT,
                                    tuple(r.ctrl_range))
            bad = ~g.converged
            t0 = time.process_time()
            cert = reach.beyond_limit(p, DT, NU[:-1], TG, g.u_hat, bad)
            c["cpu_cert"] += time.process_time() - t0
            sat = np.zeros(len(bad), dtype=bool)
            part = np.zeros(len(bad), dtype=bool)
            for j, sign in ((0, 1.0), (1, -1.0)):
                dem = [k.side_volt * g.u_hat[:, j] - k.side_speed * st[0] + sign * k.side_speed_arm * st[2]
                       for st in g.stages]
                at = [np.abs(d) >= cap - 1e-6 for d in dem]
                same = np.logical_and.reduce([np.sign(d) == np.sign(dem[0]) for d in dem])
                full = np.logical_and.reduce(at) & same
                sat |= full
                part |= np.logical_or.reduce(at) & ~full
            eps = p.friction_smoothing_radps
            yr = r.y[:, 2]
            stic = (np.abs(yr[:-1]) <= eps) & (np.abs(yr[1:]) <= eps)
            cross = np.sign(yr[:-1]) != np.sign(yr[1:])
            fresh = np.r_[True, np.diff(r.y[:, 0]) != 0.0][:-1]   # a new velocity sample at t_k
            c["steps"] += len(bad)
            c["bad"] += bad.sum()
            c["sat"] += (bad & sat).sum()
            c["part"] += (bad & part & ~sat).sum()
            c["below"] += (bad & ~part & ~sat).sum()
            c["stiction"] += (bad & stic).sum()
            c["cross"] += (bad & cross).sum()
            c["bound"] += (bad & g.hit_bound).sum()
            c["cap"] += (bad & (g.iterations >= 20)).sum()
            c["true_too"] += (bad & ~gt.converged).sum()
            c["after_fix"] += (bad & fresh).sum()
            c["cert"] += cert.sum()
            if not args.no_search:
                for j in np.flatnonzero(bad):
                    found, e = search(p, NU[j], TG[j])
                    if found:
                        c["found"] += 1
                        left.append((s.name, s.seed, int(j), bool(cert[j]), e, float(g.error[j])))
        n, b = c["steps"], c["bad"]
        print(f"== {noise}: {b} of {n} steps not converged ({100 * (1 - b / n):.2f} % converged)")
        print(f"  a side at the limit at all four stages {c['sat']}, for part of the step "
              f"{c['part']}, below it {c['below']}")
        print(f"  in the stiction set {c['stiction']}; yaw rate crossing zero {c['cross']}; "
              f"stopped at a voltage bound {c['bound']}, at the cap {c['cap']}")
        print(f"  not converged with the true accelerations too {c['true_too']}; first step after "
              f"a fresh velocity sample {c['after_fix']}")
        print(f"  certified out of reach (analytic_model.reach) {c['cert']} "
              f"({1e3 * c['cpu_cert']:.1f} ms CPU over the {len(routes(noise))} runs): converged or "
              f"certified {100 * (1 - (b - c['cert']) / n):.2f} %")
        if not args.no_search:
            print(f"  exhaustive search: a cell not excluded at 1e-3 V on {c['found']} of {b} steps")
            for row in left[:10]:
                print("    ", row)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
