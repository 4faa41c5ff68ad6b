"""Does the onboard residual generation get cheaper if it processes a frame of ticks with the
one-pass form's vectorised GENISA (:func:`analytic_model.batch.genisa_steps`) instead of one
scalar step per tick?

    python benchmarks/studies/onboard_frames.py [--duration 30] [--noise default]

A study (not maintained, no tests). On ``paper-nominal`` (seed 11, fault-free), it solves the
run's GENISA steps (the targets and starts of :func:`analytic_model.targets.estimate`) with
``genisa_steps`` in frames of 5 to 100 steps and in one call over the whole log, and with the
onboard object's scalar step (:func:`analytic_model.onboard.fdi.rover_genisa`, the written-out
RK4 and Newton step) one step at a time; CPU time per step (``time.process_time``), the least
of three passes.

It showed (2-core machine shared with a test suite, load average 12, so the absolute times
are inflated; the ratios are the point): ``genisa_steps`` costs 218 us a step in frames of 5,
190 in frames of 10, 85 in frames of 25 (the 0.25 s verdict cadence at 100 Hz), 47 in frames
of 50, 28 in frames of 100 and 3.8 over the whole 30 s log; the scalar step 35 us (its five to
six RK4 integrations of the body velocities). NumPy's call overhead on arrays this short (1 to
3.5 us an operation, about a thousand operations a call, ``timeit``) is what a frame pays. So
at the cadence the vectorised GENISA costs 2.4 times the scalar one, and only frames of a
second or more (past the cadence of the verdicts and near the 0.5 s dropout alarm bar) would
win. The whole residual generation (the one-pass ``batch.fdi_columns`` on frames of 25 ticks,
its last line) measured 96 us a tick against 91 us for the tick form (load 4, the kernels in
CPython), and 97 against 23 us with the kernels compiled (load 17, ``--duration 5``). Decided: the residual generation stays one scalar step per tick (its RK4 and GENISA
step the kernels of :mod:`analytic_model.onboard.kernel`, compiled by numba where installed:
``benchmarks/studies/onboard_compiled.py``); the frames are used where their arrays are
cheap, the detection's recursions (:mod:`analytic_model.onboard.frames`).
"""

from __future__ import annotations

import argparse
import time


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--noise", default="default", choices=("none", "default", "field"))
    a = ap.parse_args(argv)

    from analytic_model import batch, calibration
    from analytic_model.genisa import GenisaOptions
    from analytic_model.onboard.fdi import rover_genisa, rover_rk4_body, rover_rk4_step
    from analytic_model.targets import estimate
    from mujoco_rover import runner, scenario

    s = scenario.bundled("paper-nominal").replace(duration_s=a.duration, noise=a.noise, seed=11)
    r = runner.run(s)
    dt = s.control_period_s
    p = calibration.default_params()
    tf = runner.target_filter(s.noise, dt)
    NU, TG = estimate(r.y, r.y_aux[:, :2], dt, tf)
    start, n = NU[:-1], len(TG)

    def best(fn) -> float:
        out = float("inf")
        for _ in range(3):
            t0 = time.process_time()
            fn()
            out = min(out, time.process_time() - t0)
        return out / n * 1e6

    print(f"paper-nominal, {a.noise}, {a.duration:g} s: {n} GENISA steps")
    for frame in (5, 10, 25, 50, 100, n):
        def frames(frame=frame):
            for k in range(0, n, frame):
                batch.genisa_steps(p, dt, start[k:k + frame], TG[k:k + frame], (-12.0, 12.0))
        label = "whole log" if frame == n else f"frames of {frame}"
        print(f"genisa_steps, {label}: {best(frames):.1f} us per step")
    g = rover_genisa(p, dt, GenisaOptions(u_min=-12.0, u_max=12.0, tol=1e-10),
                     integrator=rover_rk4_body if tf is not None else rover_rk4_step)
    X = [[*row, 0.0, 0.0, 0.0] for row in start.tolist()]
    T = TG.tolist()

    def scalar():
        for x, t in zip(X, T):
            g.step(x, t)
    print(f"scalar step (the onboard object's), one at a time: {best(scalar):.1f} us per step")
    # the whole residual generation: the one-pass form's building blocks (batch.fdi_columns)
    # on frames of 25 ticks (each with the tick before it), against the tick form
    from analytic_model.onboard import OnboardFDI
    lim = tuple(float(v) for v in r.ctrl_range)
    N = len(r.t)

    def one_pass_frames():
        for k in range(0, N - 25, 25):
            batch.fdi_columns(p, dt, r.y[k:k + 26], r.u[k:k + 26], u_limits=lim,
                              accel=r.y_aux[k:k + 26, :2], target_filter=tf)

    def tick_form():
        fdi = OnboardFDI(p, dt, lim, target_filter=tf)
        for k in range(N):
            fdi.step(r.y[k], r.u[k], r.y_aux[k, :2])
    tick_form()          # the kernels' first call (numba's cache) outside the timing
    print(f"the residual generation: batch.fdi_columns on frames of 25 ticks "
          f"{best(one_pass_frames) * n / N:.1f} us per tick, OnboardFDI.step "
          f"{best(tick_form) * n / N:.1f} us per tick")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
