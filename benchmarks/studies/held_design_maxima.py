"""Where the detector's design meets the route families: which blocks set each residual's tail.

    mujoco-rover campaign calibration-default --keep-runs --workers 1 --out runs/cal-default
    python benchmarks/studies/held_design_maxima.py runs/cal-default [--residuals r_u.left,r_u.right]
        [--no-hold] [--no-tail]

A study (not maintained, no tests). For the fault-free runs of a calibration campaign (kept run
folders), it learns the normalisation as ``mujoco-rover calibrate`` does, designs the thresholds
(:func:`analytic_model.design.design_thresholds`, on judged time) and prints each residual's
threshold, its largest block maximum over all the runs and over the bundled patterns alone, the
share of time held, and the top block maxima: run, time, the tick's context, whether it was
inside the shipped envelope and how much of the 3 s before was held. ``--no-hold`` holds
nothing; ``--no-tail`` ends the hold with the sharp context. (The first held design read a
sharp turn from the 1 s means alone; the figures for it below were measured with that code.)

It showed (the `default` calibration campaign, 110 runs, the five route families on design
seeds 2001-2002 among them) that the input residuals' thresholds rose about tenfold with the
route families in the design (973 / 1091 spread-ticks with nothing held, against 102 / 138 on
the bundled patterns alone) not because of windows outside the envelope (every top block was
inside it: leaving the outside ticks out of the design changed no threshold) but because of
two transients at the ends of sharp turns: the command reversal that starts a spin or a tight
turn moves ``r_u`` by up to 9 V for a few steps, while the 1 s mean yaw rate that classified
the turn lagged it by up to a second, so the spike fell in ``straight`` or ``turning`` and the
hold then kept the CUSUM it had built (350 spread-ticks at the hold's start on design-spin-2002);
and the second after the turn, whose 1 s trailing means still read the turn (``r_u.right`` at
-1 V for 2 s after a 2.3 rad/s spin). It decided that a sharp turn is held from the tick the
gyro and the open-loop model turn that sharply, and for :data:`analytic_model.evaluation.
HELD_TAIL_S` after (the residuals' 1 s window), and that the design reads judged time only
(:func:`analytic_model.design.judged_ticks`): thresholds 50 / 53 with `default` sensors.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", type=Path, help="a calibration campaign's folder, run with --keep-runs")
    ap.add_argument("--residuals", default="r_u.left,r_u.right,r_y.u,r_y.r")
    ap.add_argument("--no-hold", action="store_true")
    ap.add_argument("--no-tail", action="store_true")
    ap.add_argument("--top", type=int, default=10)
    a = ap.parse_args(argv)
    from analytic_model import calibration, design
    from analytic_model import evaluation as ev
    from analytic_model.envelope import judged_inside
    from analytic_model.evaluation import RESIDUALS
    from mujoco_rover.campaign.ledger import Ledger
    from mujoco_rover.folders import read_timeseries
    from mujoco_rover.onboard_inputs import DETECTOR_EXTRA
    if a.no_hold:
        ev.HELD_CONTEXTS = ()
    if a.no_tail:
        ev.HELD_TAIL_S = 0.0
    with Ledger.open_existing(a.folder) as led:
        rows = [r for r in led.rows() if r["status"] == "done"]
    runs, labels = [], []
    for r in rows:
        p = a.folder / "runs" / f"run-{r['run']:05d}" / "timeseries.csv"
        col = read_timeseries(p, ["t", *RESIDUALS], optional=DETECTOR_EXTRA)
        runs.append(design.NominalRun({n: col[n] for n in RESIDUALS}, col["t"],
                                      {n: col[n] for n in DETECTOR_EXTRA if n in col}))
        labels.append(f"{Path(str(r['scenario'])).stem}/s{r['seed']}")
    bundled = [i for i, lab in enumerate(labels) if "design-" not in lab]
    env = calibration.envelope()
    norm = design.learn_normalisation(runs)
    tails = design.design_thresholds(runs, norm, envelope=env)
    alone = design.design_thresholds([runs[i] for i in bundled], norm, envelope=env)
    held = np.mean([ev.held_ticks(ev.context_index(r.extra, len(r.t), 0.01), 0.01).mean()
                    for r in runs])
    print(f"{len(runs)} runs ({len(bundled)} on the bundled patterns), held {held:.1%} of the time")
    for n in a.residuals.split(","):
        print(f"== {n}: threshold {tails[n].threshold:.1f}, largest block maximum "
              f"{tails[n].max_seen:.1f} (bundled patterns alone {alone[n].max_seen:.1f})")
        top = []
        for lab, r in zip(labels, runs):
            dt = float(r.t[1] - r.t[0])
            k0 = int(round(ev.WARMUP_S / dt))
            nb = int(round(design.BLOCK_S / dt))
            z, d = ev.normalised_signals(r.columns, r.t, norm, r.extra, with_drift=True)
            g = np.maximum(*ev.cusum(z[n], k0, d[n]))
            ctx = ev.context_index(r.extra, len(r.t), dt)
            h = ev.held_ticks(ctx, dt)
            ok = judged_inside(r.extra["y.u"], r.extra["y.r"], dt, env)
            for b in range(k0, len(g), nb):
                j = b + int(g[b:b + nb].argmax())
                top.append((float(g[j]), lab, float(r.t[j]), ev.CONTEXTS[ctx[j]], bool(ok[j]),
                            float(h[max(0, j - int(3 / dt)):j + 1].mean())))
        for x in sorted(top, reverse=True)[:a.top]:
            print("  %8.1f %-28s t=%6.2f %-10s inside %-5s held in the 3 s before %.2f" % x)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
