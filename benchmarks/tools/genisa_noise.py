"""GENISA's convergence, the fault-free spread of ``r_u`` and the one-pass FDI's speed under each
sensor preset, on routes and seeds the calibration never used (docs/genisa.md, issue 21).

    python benchmarks/tools/genisa_noise.py [--quick]

For each preset (``none``, ``default``, ``field``) it runs, fault-free for 100 s: the serpentine
(``paper-nominal``) and the lawnmower (``lawnmower-nominal``) with seeds 101 and 102, and random
waypoint drives with waypoint seeds 41 and 42 (seeds 103, 104); the calibration's runs are seeds
0-3 and random waypoints 21-22. It prints, per preset: GENISA's non-converged steps with the
accelerometer-aided target filter (:mod:`analytic_model.targets`, ``runner.filter_for``; the
runner uses it for the presets in ``runner.FILTERED_PRESETS``), with the paper's differenced
velocities on the same logs, and (a diagnosis the rover cannot make) with the true
accelerations, and how many of the filter's are certified out of the model's reach
(``out_of_reach_steps``, :mod:`analytic_model.reach`); the fault-free spread of ``r_u`` for both
targets (standard deviation per tick, and of the detector's 1 s trailing mean, after 5 s); the step of ``r_u.left`` for
``input.left=-1@30`` on the serpentine (mean from 31 to 40 s against fault-free; the first ticks
after the onset against the fault-free run, which draws the same noise; when its 1 s trailing
mean first passes -0.5 V); the one-pass FDI's CPU time per 100 s with either target
(interleaved, best of 5). About 5 minutes with other work on both cores.

``--params FILE``: the onboard model's parameters from a calibration JSON
(``analytic_model.calibration.load_params``) instead of the shipped one; ``--presets P,P``: only
these presets.

``--quick``: the ``default`` preset only, the serpentine with seed 101 alone, every run cut to
45 s, one timing each: a few seconds.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from analytic_model import batch, calibration
from analytic_model.evaluation import trailing_mean
from mujoco_rover import runner, scenario
from mujoco_rover.scenario import Pattern, Scenario
from mujoco_rover.sensors import PRESETS

DT = 0.01
WINDOW = 100  # the detector's 1 s trailing mean
QUICK_DURATION_S = 45.0


def routes(noise: str) -> list[Scenario]:
    out = []
    for name in ("paper-nominal", "lawnmower-nominal"):
        for seed in (101, 102):
            out.append(scenario.bundled(name).replace(noise=noise, seed=seed))
    for wp, seed in ((41, 103), (42, 104)):
        out.append(Scenario(name=f"random-{wp}", duration_s=100.0, noise=noise, seed=seed,
                            pattern=Pattern("random", (("seed", float(wp)),))))
    return out


def fdi(p, r, noise, filtered=True):
    """The one-pass FDI on a run's log: with the preset's target filter (runner.filter_for,
    whether or not the runner uses it for this preset) or with the paper's differenced
    velocities."""
    tf = runner.filter_for(noise, DT) if filtered else None
    return batch.fdi_columns(p, DT, r.y, r.u, u_limits=tuple(r.ctrl_range),
                             accel=r.y_aux[:, :2], target_filter=tf)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true",
                    help="default preset, one 45 s route, one timing each")
    ap.add_argument("--params", help="calibration JSON with the onboard model's parameters")
    ap.add_argument("--presets", help="comma-separated sensor presets (default: all)")
    args = ap.parse_args(argv)
    p = calibration.load_params(args.params) if args.params else calibration.default_params()
    presets = PRESETS
    if args.presets:
        presets = [n for n in args.presets.split(",") if n]
        bad = [n for n in presets if n not in PRESETS]
        if bad:
            ap.error(f"unknown preset {bad[0]!r}; known: {', '.join(PRESETS)}")
    for noise in ("default",) if args.quick else presets:
        steps = bad = bad_paper = bad_true = reach = 0
        sd, sd_mean = {"left": [], "right": []}, {"left": [], "right": []}
        sd0, sd0_mean = {"left": [], "right": []}, {"left": [], "right": []}
        used = "the filter" if runner.target_filter(noise, DT) else "differenced velocities"
        print(f"== {noise} (the runner uses {used})")
        for s in ([routes(noise)[0].replace(duration_s=QUICK_DURATION_S)] if args.quick
                  else routes(noise)):
            r = runner.run(s, onboard=False)
            c1, g = fdi(p, r, noise, filtered=True)
            c0, g0 = fdi(p, r, noise, filtered=False)
            # For diagnosis only (the rover never sees it): the true step-mean accelerations from
            # the true velocities, so what is left is the plant, not the targets.
            X = r.x
            true = batch.genisa_steps(p, DT, X[:-1, :3], np.diff(X[:, [0, 2]], axis=0) / DT,
                                      tuple(r.ctrl_range))
            n_true = int((~true.converged).sum())
            steps += g["steps"]
            bad += g["nonconverged_steps"]
            reach += g["out_of_reach_steps"]
            bad_paper += g0["nonconverged_steps"]
            bad_true += n_true
            keep = r.t[:-1] >= 5.0
            for side in ("left", "right"):
                for cols, a, b in ((c1, sd, sd_mean), (c0, sd0, sd0_mean)):
                    ru = cols[f"r_u.{side}"][:-1]
                    a[side].append(ru[keep].std())
                    b[side].append(trailing_mean(ru, WINDOW)[keep].std())
            print(f"  {s.name} seed {s.seed}: {g['nonconverged_steps']} of {g['steps']} not "
                  f"converged ({g0['nonconverged_steps']} with differenced velocities, {n_true} "
                  f"with the true accelerations)")
        print(f"  GENISA with the filter converged on {100 * (1 - bad / steps):.2f} % of {steps} steps "
              f"({bad} not); with the paper's differenced velocities {100 * (1 - bad_paper / steps):.2f} % "
              f"({bad_paper} not); with the true accelerations {100 * (1 - bad_true / steps):.2f} % "
              f"({bad_true} not)")
        print(f"  of the {bad} not converged with the filter, {reach} are certified out of reach (a side "
              f"past the traction limit, analytic_model.reach): converged or out of reach on "
              f"{100 * (1 - (bad - reach) / steps):.2f} % ({bad - reach} neither)")
        for side in ("left", "right"):
            print(f"  fault-free r_u.{side}: std per tick {np.mean(sd[side]):.3f} V, "
                  f"std of the 1 s mean {np.mean(sd_mean[side]):.3f} V (mean over the runs); "
                  f"with differenced velocities {np.mean(sd0[side]):.3f} V and "
                  f"{np.mean(sd0_mean[side]):.3f} V")

        base = scenario.bundled("paper-nominal").replace(noise=noise, seed=101)
        if args.quick:
            base = base.replace(duration_s=QUICK_DURATION_S)
        nom = runner.run(base)
        flt = runner.run(base.replace(faults=scenario.bundled("paper-input-fault").faults))
        for label, filtered in (("target filter", True), ("differenced velocities", False)):
            cn, _ = fdi(p, nom, noise, filtered)
            cf, _ = fdi(p, flt, noise, filtered)
            t = nom.t[:-1]
            w = (t >= 31.0) & (t < 40.0)
            step = cf["r_u.left"][:-1][w].mean() - cn["r_u.left"][:-1][w].mean()
            # The two runs draw the same noise, so before their paths part the difference of
            # their r_u is the fault's own response: its first ticks after the onset.
            k0 = int(np.searchsorted(t, 30.0 - 1e-9))
            first = (cf["r_u.left"] - cn["r_u.left"])[k0:k0 + 5]
            past = np.flatnonzero(first < -0.5)
            tm = trailing_mean(cf["r_u.left"][:-1], WINDOW)
            after = np.flatnonzero((t >= 30.0) & (tm < -0.5))
            delay = t[after[0]] - 30.0 if after.size else float("nan")
            print(f"  input.left=-1@30 ({label}): step of r_u.left {step:+.3f} V; against the "
                  f"fault-free run, ticks 0-4 after the onset {np.array2string(first, precision=2)} V "
                  f"(first past -0.5 V: tick {past[0] if past.size else 'none'}); the 1 s mean "
                  f"passes -0.5 V {delay:.2f} s after the onset")

        # CPU time (process_time: the machine's other load counts least), interleaved, best of 5
        # each: what load remains (shared caches) hits both alike. With
        # --params, the shipped model is timed beside it on the same log.
        models = {"": p}
        if args.params:
            models["shipped model, "] = calibration.default_params()
        walls = {(m, f): [] for m in models for f in (True, False)}
        for _ in range(1 if args.quick else 5):
            for m, pm in models.items():
                for filtered in (True, False):
                    t0 = time.process_time()
                    fdi(pm, nom, noise, filtered)
                    walls[m, filtered].append(time.process_time() - t0)
        for m in models:
            for label, filtered in (("target filter", True), ("differenced velocities", False)):
                w = min(walls[m, filtered])
                print(f"  one-pass FDI ({m}{label}): {1000 * w:.0f} ms per {base.duration_s:g} s "
                      f"({base.duration_s / w:.0f}x real time, CPU time, best of "
                      f"{1 if args.quick else 5})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
