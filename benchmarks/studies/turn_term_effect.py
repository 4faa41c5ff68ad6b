"""What the turn on the spot's resistance buys on the detector's own design routes (issue 33).

    python benchmarks/studies/turn_term_effect.py --params FILE [--repeats N] [--paper DIR]

The detector's thresholds are designed on the bundled patterns (``docs/detection.md``), so a
model term changes them through the fault-free spreads there. For the serpentine
(``paper-nominal``) and the lawnmower (``lawnmower-nominal``), fault-free, ideal sensors, MuJoCo
plant, it prints for the shipped model and for ``--params`` (a calibration JSON, e.g.
``turn_model.py --only linear-spin``'s): the standard deviation and the largest ``|.|`` of the
1 s trailing mean of ``r_u.left``, ``r_u.right``, ``r_y.v``, ``r_y.r`` after 5 s, GENISA's mean
corrections a step and non-converged steps, and the one-pass FDI's CPU time per 100 s
(``time.process_time``, best of ``--repeats``, the two models interleaved: CPU time, not wall
time, so that the other sessions on a shared machine weigh less).

``--paper DIR``: also ``mujoco-rover paper``'s three runs (``mujoco_rover.paper.reproduce``)
with the onboard model and detector of ``--params`` (the file's ``detector`` section: with
``turn_model.py``'s documents the shipped design), into the new folder ``DIR``, and the
alarm, findings and signature of each (another minute of CPU).

A study: nothing in it is shipped. About a minute of CPU.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from analytic_model import batch, calibration
from analytic_model.signals import trailing_mean
from mujoco_rover import runner, scenario

RESID = ("r_u.left", "r_u.right", "r_y.v", "r_y.r")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--params", required=True, help="calibration JSON of the model to compare")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--paper", help="new folder for the paper's runs with --params's model")
    args = ap.parse_args(argv)
    models = {"shipped": calibration.default_params(),
              args.params: calibration.load_params(args.params)}
    for name in ("paper-nominal", "lawnmower-nominal"):
        r = runner.run(scenario.bundled(name), onboard=False)
        keep = r.t >= 5.0
        print(f"== {name}, {r.t[-1]:.0f} s, ideal sensors")
        best = {m: np.inf for m in models}
        for rep in range(args.repeats):
            for m, p in models.items():
                t0 = time.process_time()
                cols, g = batch.fdi_columns(p, r.scenario.control_period_s, r.y, r.u,
                                            u_limits=tuple(r.ctrl_range))
                best[m] = min(best[m], time.process_time() - t0)
                if rep == 0:
                    cells = []
                    for n in RESID:
                        mean = trailing_mean(np.asarray(cols[n], dtype=float), 100)
                        ok = keep & np.isfinite(mean)
                        cells.append(f"{n} {mean[ok].std():.4f} / {np.abs(mean[ok]).max():.3f}")
                    print(f"  {m}: " + "; ".join(cells) + f" (std / max |1 s mean|); GENISA "
                          f"{g['mean_iterations']:.2f} corrections a step, "
                          f"{g['nonconverged_steps']} of {g['steps']} not converged")
        for m, t in best.items():
            print(f"  {m}: one-pass FDI {100.0 * t / r.t[-1] * 1000:.0f} ms CPU per 100 s "
                  f"({r.t[-1] / t:.0f}x real time, best of {args.repeats})")
    if args.paper:
        paper_with(args.params, args.paper)
    return 0


def paper_with(params_file: str, folder: str) -> None:
    """The paper's runs with another calibration document: every reader of the rover's
    calibration (``mujoco_rover.rovers.calibration_context``) reads ``params_file``."""
    from pathlib import Path

    import mujoco_rover.rovers as rovers
    from mujoco_rover import paper
    out = Path(folder)
    out.mkdir(parents=True)
    keep = rovers.calibration_context
    rovers.calibration_context = lambda name: calibration.using(Path(params_file))
    try:
        diags = paper.reproduce(out)
    finally:
        rovers.calibration_context = keep
    for n, d in diags.items():
        found = "; ".join(f"{f['location']} {f['magnitude']:+.3f} at {f['detected_s']:.2f} s"
                          for f in d["diagnosis"]) or "none"
        print(f"== {n}: alarm {d['alarm']['raised']} (first {d['alarm']['first_s']}); "
              f"findings: {found}; signature {', '.join(d['signature']) or '-'}")
    print(f"report: {out / 'report.md'}")


if __name__ == "__main__":
    raise SystemExit(main())
