"""GENISA's cost per option on the recorded paper-input-fault run (README "Input residuals").

    python benchmarks/tools/genisa_options.py [--quick]

Records the run once (MuJoCo, no onboard FDI), then inverts its 9999 measured steps with the
one-pass batch solver (analytic_model.batch.genisa_steps, what the runner uses) and with the
streaming solver (analytic_model.genisa.Genisa, the tick form; its first row the onboard kernel,
analytic_model.onboard.kernel.genisa_step, which OnboardFDI runs: the generic rows give the
same floats in CPython's generic step), best CPU time of several repeats. The
streaming rows include a plain Genisa without the rover's first guess and Jacobian floor
(analytic_model.onboard.rover_genisa): past the traction limit its Jacobian column vanishes and
it stalls (the "not converged" count shows it). ``--quick``: the run cut to 35 s, one repeat.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from analytic_model import batch, calibration, f
from analytic_model.genisa import Genisa, GenisaOptions, MeanAcceleration
from analytic_model.onboard import rover_genisa
from analytic_model.onboard.fdi import rover_rk4_step
from mujoco_rover import runner, scenario

DT = 0.01


def best(fn, repeats: int):
    """Best CPU time (``time.process_time``: the machine's other load does not count) of
    ``repeats`` calls, and the last call's result."""
    times, out = [], None
    for _ in range(repeats):
        t0 = time.process_time()
        out = fn()
        times.append(time.process_time() - t0)
    return min(times), out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the run cut to 35 s, one repeat")
    a = ap.parse_args(argv)
    repeats = (1, 1) if a.quick else (5, 3)
    p = calibration.default_params()
    sc = scenario.bundled("paper-input-fault")
    run = runner.run(sc.replace(duration_s=35.0) if a.quick else sc, onboard=False)
    Y = run.y
    T = np.column_stack([(Y[1:, 0] - Y[:-1, 0]) / DT, (Y[1:, 2] - Y[:-1, 2]) / DT])
    sim_s = len(T) * DT
    y_list, t_list = Y[:-1].tolist(), T.tolist()
    print(f"{len(T)} steps ({sim_s:g} s simulated)")
    for jac in ("fd-once", "fd"):
        t, g = best(lambda: batch.genisa_steps(p, DT, Y[:-1, :3], T, jacobian=jac), repeats[0])
        print(f"batch, jacobian={jac}: {t * 1e3 / sim_s:.3f} ms per simulated s, "
              f"{t / len(T) * 1e6:.2f} us/step, corrections mean {g.iterations.mean():.2f} "
              f"max {g.iterations.max()}")

    def stream(make) -> tuple[np.ndarray, int]:
        gen = make()
        its, bad = [], 0
        for (u, v, r, *_), tgt in zip(y_list, t_list):  # Python floats, as onboard
            res = gen.step([u, v, r, 0.0, 0.0, 0.0], tgt)
            its.append(res.iterations)
            bad += not res.converged
        return np.array(its), bad

    def plain(opts):
        return lambda: Genisa(f, p, DT, output=MeanAcceleration(indices=(0, 2)), options=opts)

    def onboard(opts):
        return lambda: rover_genisa(p, DT, opts)

    def kernel(opts):
        # with the rover's RK4 as its integrator, rover_genisa's step is the onboard kernel's
        # (analytic_model.onboard.kernel.genisa_step, compiled by numba where installed): what
        # OnboardFDI runs; the same floats as the rows above
        return lambda: rover_genisa(p, DT, opts, f, rover_rk4_step)

    for name, make in [
        ("onboard kernel (rover_genisa with the rover RK4: kernel.genisa_step, what "
         "OnboardFDI runs)", kernel(GenisaOptions(u_min=-12.0, u_max=12.0, tol=1e-10))),
        ("generic (rover_genisa with the generic rk4_step: Genisa.step; inverse_guess first "
         "guess, Jacobian floor; fd-once + Broyden per step)", onboard(GenisaOptions(u_min=-12.0, u_max=12.0, tol=1e-10))),
        ("same, tol 1e-8", onboard(GenisaOptions(u_min=-12.0, u_max=12.0, tol=1e-8))),
        ("same, fresh FD Jacobian at every iterate",
         onboard(GenisaOptions(u_min=-12.0, u_max=12.0, tol=1e-10, jacobian="fd"))),
        ("plain Genisa, previous input, fd-once reused across steps",
         plain(GenisaOptions(u_min=-12.0, u_max=12.0, tol=1e-10))),
        ("plain Genisa, fresh FD Jacobian, derivative warm start (its step mean)",
         plain(GenisaOptions(u_min=-12.0, u_max=12.0, tol=1e-10, warm_start="derivative",
                             jacobian="fd"))),
    ]:
        t, (its, bad) = best(lambda: stream(make), repeats[1])
        print(f"streaming, {name}: {t * 1e3 / sim_s:.2f} ms per simulated s, "
              f"{t / len(T) * 1e6:.1f} us/step, corrections mean {its.mean():.2f} max {its.max()}, "
              f"not converged {bad}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
