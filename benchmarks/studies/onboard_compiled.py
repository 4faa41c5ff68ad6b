"""Does a compiled kernel (numba) bring the onboard residual generation down, and what does the
dependency cost?

    python benchmarks/studies/onboard_compiled.py [--duration 30] [--noise default]

A study (not maintained, no tests; it needs numba, a dependency). It times the kernels of
:mod:`analytic_model.onboard.kernel` (GENISA's step, RK4 of the rover model) compiled by numba
against the same functions run by CPython (a fresh copy of the module, never compiled), on ``paper-nominal`` (seed 11,
fault-free): it checks them equal on every GENISA step of the run (u_hat, iterations, error,
flags, the state after the step, ``==`` on floats), times both per step by CPU time
(``time.process_time``, the least of three passes; the compiled call with its boxing, as the
onboard object makes it), and in fresh processes the import of numba, the first call with an
empty cache (the compilation) and with the cache filled.

It showed (2-core machine shared with other jobs, load average 8 to 21): GENISA's step 15 to
26 us in CPython, 2 to 3 us compiled (6 to 13x), the open-loop model's RK4 step 2.4 to 3.5
against 0.5 to 0.7 us; equal on every step (2999 of 2999, ``none`` and ``default``); numba's
import about 0.5 s of CPU, the compilation 2 to 4 s of CPU once (then cached beside the
module: the first call loads it in about 0.2 s). Decided: the kernels are compiled by numba, a dependency of the
package, and run by CPython as written with ``MUJOCO_ROVER_JIT=0``: one source, the same
floats (tests/test_onboard_speed.py holds both against the generic integrator and GENISA).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--noise", default="default", choices=("none", "default", "field"))
    ap.add_argument("--first-call", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    t0 = time.process_time()
    from analytic_model.onboard import kernel
    if not kernel.load():
        print("onboard_compiled: numba is not installed, or "
              "MUJOCO_ROVER_JIT=0", file=sys.stderr)
        return 2
    if a.first_call:        # a fresh process: the import, then the kernels' first calls
        imp = time.process_time() - t0
        c = kernel.coefficients(__import__("analytic_model.calibration").calibration
                                .default_params())
        t1 = time.process_time()
        kernel.genisa_step(c, 1.0, 1.0, 5.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.01,
                           -12.0, -12.0, 12.0, 12.0, 1e-10, 20, 1.0, 1e-6, 1e-6, 1e-20, True)
        print(f"{imp:.2f} {time.process_time() - t1:.2f}")
        return 0

    from analytic_model import calibration, dynamics
    from analytic_model.genisa import GenisaOptions
    from analytic_model.onboard.fdi import rover_genisa, rover_rk4_body, rover_rk4_step
    from analytic_model.targets import estimate
    from mujoco_rover import runner, scenario

    s = scenario.bundled("paper-nominal").replace(duration_s=a.duration, noise=a.noise, seed=11)
    r = runner.run(s, onboard=False)
    dt = s.control_period_s
    p = calibration.default_params()
    lo, hi = (float(v) for v in r.ctrl_range)
    tf = runner.target_filter(s.noise, dt)
    NU, TG = estimate(r.y, r.y_aux[:, :2], dt, tf)
    n = len(TG)
    opts = GenisaOptions(u_min=lo, u_max=hi, tol=1e-10)
    g = rover_genisa(p, dt, opts, integrator=rover_rk4_body if tf is not None else rover_rk4_step)
    assert g._fast
    # the interpreted kernels: a fresh copy of the module, never compiled (a compiled kernel's
    # py_func would call the compiled kernels it calls)
    import importlib.util
    spec = importlib.util.spec_from_file_location("kernel_interpreted", kernel.__file__)
    plain = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(plain)
    compiled, interpreted = kernel.genisa_step, plain.genisa_step
    c_nb = g._args[0]
    c_py = tuple(float(v) for v in p.coefficients)
    rest = g._args[1:]
    starts, targets = NU[:-1].tolist(), TG.tolist()
    compiled(c_nb, *rest, *starts[0], 0.0, 0.0, 0.0, *targets[0], *g._tail)   # loaded, warm

    def run(fn, c):
        return [fn(c, *rest, x[0], x[1], x[2], 0.0, 0.0, 0.0, tg[0], tg[1], *g._tail)
                for x, tg in zip(starts, targets)]

    def both_nan_or_equal(u, v):
        return all(a == b or (a != a and b != b) for a, b in zip(u, v))

    same = sum(both_nan_or_equal(u, v) for u, v in zip(run(compiled, c_nb), run(interpreted, c_py)))

    def best(fn) -> float:
        out = float("inf")
        for _ in range(3):
            t = time.process_time()
            fn()
            out = min(out, time.process_time() - t)
        return out / n * 1e6

    U = r.u[:n].tolist()

    def parallel(fn, c):
        def go():
            x = r.y[0].tolist()
            for u in U:
                x = fn(c, *x, u[0], u[1], dt)
        return go

    t_py = best(lambda: run(interpreted, c_py))
    t_nb = best(lambda: run(compiled, c_nb))
    t_pp = best(parallel(plain.full_step, c_py))
    t_np = best(parallel(kernel.full_step, c_nb))
    fresh = []
    for empty in (True, False):     # the first call with an empty cache, then with it filled
        env = dict(os.environ)
        with tempfile.TemporaryDirectory() as d:
            if empty:
                env["NUMBA_CACHE_DIR"] = d
                env["NUMBA_DISABLE_CACHE"] = "0"
            out = subprocess.run([sys.executable, __file__, "--first-call"], check=True, env=env,
                                 capture_output=True, text=True).stdout.split()
        fresh.append(tuple(float(v) for v in out))
    with open("/proc/loadavg") as f:
        load = " ".join(f.read().split()[:3])
    print(f"paper-nominal, {a.noise}, {a.duration:g} s: {n} GENISA steps; load average {load}")
    print(f"compiled GENISA step equal to the interpreted one (every returned value): "
          f"{same} of {n} steps")
    print(f"GENISA step: CPython {t_py:.1f} us, compiled {t_nb:.2f} us per step "
          f"({t_py / t_nb:.0f}x; CPU time, best of 3)")
    print(f"open-loop model step (full_step): CPython {t_pp:.1f} us, compiled {t_np:.2f} us")
    print(f"a fresh process, CPU s: import of the kernels (numba) {fresh[0][0]:.2f}; first call "
          f"with an empty cache (compiles) {fresh[0][1]:.2f}, with the cache {fresh[1][1]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
