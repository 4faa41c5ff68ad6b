"""What GENISA's step-mean first guess moves in the fault-free input residuals, against the
midpoint guess it replaced (issue 33): one fault-free run per sensor preset, both rovers.

    python benchmarks/studies/step_mean_guess_effect.py [--presets default,field] [--rovers jackal,4wd3]

Per rover and preset: the random-waypoint drive of ``benchmarks/tools/genisa_noise.py`` (waypoint
seed 41, run seed 103, 100 s; a route no calibration or design step drove), fault-free, through
the one-pass FDI (``analytic_model.batch.fdi_columns`` with the runner's target filter, the
rover's own calibration) twice: with the shipped first guess
(:func:`analytic_model.dynamics.step_mean_inverse` inside ``inverse_guess``) and with the
midpoint inverse (:func:`analytic_model.dynamics.unlimited_inverse`) put in its place for the
comparison. Prints the steps converged with each, the largest ``u_hat`` difference at the steps
both converged on, the ticks whose ``r_u`` moved by more than 1e-6 V (and whether all of them are
steps one of the two left unconverged), the largest move of ``r_u`` there, and of the
detector's 1 s trailing mean of ``r_u`` after the 5 s warm-up, with the standard deviation of
that mean under each guess. Deterministic (a run is a function of its scenario and seed).

What it showed (see docs/genisa.md, "The first guess", for the numbers): the guess changes
nothing where Newton converges (the answers agree to the solver's tolerance), and at the steps
out of reach, where Newton stops wherever its iterates leave it, it moves the 1 s mean of
``r_u`` by hundredths of a volt at most, against thresholds of tenths: the detector designs
(``analytic_model/calibration*.json``) are left as they are. About 1 minute of CPU per rover
and preset (the physics).
"""

from __future__ import annotations

import argparse
import contextlib

import numpy as np

from analytic_model import batch, calibration, dynamics
from analytic_model.evaluation import trailing_mean
from mujoco_rover import rovers, runner
from mujoco_rover.scenario import Pattern, Scenario
from mujoco_rover.sensors import PRESETS

ROVERS = ("jackal", "4wd3")

DT = 0.01
WINDOW = 100        # the detector's 1 s trailing mean
WARMUP_S = 5.0


@contextlib.contextmanager
def midpoint_guess():
    """``inverse_guess`` with the midpoint inverse as its closed form (what it was)."""
    keep = dynamics.step_mean_inverse
    dynamics.step_mean_inverse = dynamics.unlimited_inverse
    try:
        yield
    finally:
        dynamics.step_mean_inverse = keep


def one(rover: str, noise: str) -> None:
    s = Scenario(name="random-41", duration_s=100.0, noise=noise, seed=103,
                 pattern=Pattern("random", (("seed", 41.0),)))
    if rover != "jackal":
        s = s.with_rover(rover)
    with rovers.calibration_context(rover):
        r = runner.run(s, onboard=False)
        p = calibration.default_params()
        tf = runner.filter_for(noise, DT)

        def fdi():
            return batch.fdi_columns(p, DT, r.y, r.u, u_limits=tuple(r.ctrl_range),
                                     accel=r.y_aux[:, :2], target_filter=tf)
        new, g_new = fdi()
        with midpoint_guess():
            old, g_old = fdi()
    keep = r.t[:-1] >= WARMUP_S
    conv = (new["genisa.converged"][:-1] > 0) & (old["genisa.converged"][:-1] > 0)
    print(f"{rover}, {noise}: {g_new['steps']} steps; not converged {g_new['nonconverged_steps']}"
          f" (out of reach {g_new['out_of_reach_steps']}) with the step-mean guess, "
          f"{g_old['nonconverged_steps']} (out of reach {g_old['out_of_reach_steps']}) with the "
          f"midpoint; mean corrections {g_new['mean_iterations']:.2f} against "
          f"{g_old['mean_iterations']:.2f}")
    worst_conv = 0.0
    moved_any = np.zeros(len(keep), dtype=bool)
    for side in ("left", "right"):
        a, b = new[f"uhat.{side}"][:-1], old[f"uhat.{side}"][:-1]
        worst_conv = max(worst_conv, float(np.nanmax(np.abs(a - b)[conv])))
        ra, rb = new[f"r_u.{side}"][:-1], old[f"r_u.{side}"][:-1]
        d = np.abs(ra - rb)
        moved = d > 1e-6
        moved_any |= moved
        ma = trailing_mean(new[f"r_u.{side}"], WINDOW)[:-1]
        mb = trailing_mean(old[f"r_u.{side}"], WINDOW)[:-1]
        dm = np.abs(ma - mb)[keep]
        print(f"  r_u.{side}: {int(moved.sum())} ticks moved by > 1e-6 V (largest "
              f"{float(d.max()) if moved.any() else 0.0:.3f} V), all at steps one guess left "
              f"unconverged: {'yes' if not (moved & conv).any() else 'no'}; its 1 s mean after "
              f"{WARMUP_S:g} s moved by at most {float(np.nanmax(dm)):.4f} V; std of the 1 s "
              f"mean {float(np.nanstd(ma[keep])):.4f} V (midpoint {float(np.nanstd(mb[keep])):.4f})")
    print(f"  u_hat at the steps both converged on: largest difference {worst_conv:.1e} V")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--presets", default="default,field")
    ap.add_argument("--rovers", default="jackal,4wd3")
    a = ap.parse_args(argv)
    presets = [x for x in a.presets.split(",") if x]
    names = [x for x in a.rovers.split(",") if x]
    for bad, known in ((set(presets) - set(PRESETS), PRESETS), (set(names) - set(ROVERS), ROVERS)):
        if bad:
            ap.error(f"unknown {sorted(bad)[0]!r}; known: {', '.join(known)}")
    for rover in names:
        for noise in presets:
            one(rover, noise)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
