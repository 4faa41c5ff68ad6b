"""What the onboard object costs per tick (:class:`analytic_model.onboard.OnboardDiagnosis`,
docs/detection.md "The onboard object, tick by tick"), before and after an alarm.

    python benchmarks/tools/onboard_stream.py [--noise default] [--duration 60] [--onset 30]
    python benchmarks/tools/onboard_stream.py --quick     # 15 s, onset 8 s, seconds

Simulates ``paper-nominal`` with ``sensor.u=0.2`` at the onset (seed 11), then replays its log
through the object tick by tick (:func:`mujoco_rover.output.replay_onboard`), timing every
``step`` by its CPU time (``time.process_time``: the shared machine's load does not enter),
and the same log through the residual generator alone
(:class:`analytic_model.onboard.OnboardFDI`). Prints, in microseconds per tick:

- which kernels ran (:mod:`analytic_model.onboard.kernel`: compiled by numba, or CPython;
  ``MUJOCO_ROVER_JIT=0`` forces the latter) and their first call's CPU time (numba's
  compilation or the load of its cache), which a warm-up object takes before the timings, and
  so does a warm-up diagnosis over the first :data:`WARM_S` for the frame-end kernels
  (:mod:`analytic_model.onboard.kernel_frames`);
- ``residuals``: ``OnboardFDI.step`` alone;
- ``before the alarm``: the object's ``step`` (mean, 99th percentile; the step less its own
  residual step, timed inside it: on the ticks inside a frame, which are only buffered, and on
  the frame ends, where the alarm is advanced over the frame,
  :meth:`analytic_model.onboard.OnboardDiagnosis.is_frame_end`), of the frame ends the block
  ends of the currents' test apart (their alarm test runs there too), and with 80 block ends
  or more before the alarm the median of the first 40 and of the last 40 (a cost growing
  with the log shows there);
- ``after the alarm``: the object's ``step`` (mean), with the number of evaluations of the
  verdict on the log so far and the median milliseconds of one (it grows with the log);
- the currents' block test alone (median per block);
- whether the object's verdict at the end is ``diagnosis.json``'s (same findings);
- with ``--profile N``: the N functions of the replay with the most cumulative time
  (cProfile).
"""

from __future__ import annotations

import argparse
import statistics
import time


def _pct(xs, q):
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(q * len(xs)))] if xs else float("nan")


#: The warm-up diagnosis's span, s: past the detector's 5 s warm-up by a second (4 blocks).
WARM_S = 6.0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--noise", default="default", choices=("none", "default", "field"))
    ap.add_argument("--duration", type=float, default=60.0, help="s (default 60)")
    ap.add_argument("--onset", type=float, default=30.0, help="s (default 30)")
    ap.add_argument("--quick", action="store_true", help="15 s, onset 8 s")
    ap.add_argument("--profile", type=int, default=0, metavar="N",
                    help="also print the N functions of the object's replay with the most "
                         "cumulative time (cProfile)")
    a = ap.parse_args(argv)
    if a.quick:
        a.duration, a.onset = 15.0, 8.0
    if not 5.0 < a.onset < a.duration:
        ap.error("--onset must lie after the 5 s warm-up and before the end")

    from analytic_model import calibration
    from analytic_model.onboard import OnboardFDI
    from mujoco_rover import output, runner, scenario
    from mujoco_rover.faults import parse_fault_spec

    spec = f"sensor.u=0.2@{a.onset:g}"
    s = scenario.bundled("paper-nominal").replace(duration_s=a.duration, noise=a.noise, seed=11,
                                                  faults=(parse_fault_spec(spec),))
    r = runner.run(s)
    dt = s.control_period_s
    n = len(r.t)

    from analytic_model.onboard import kernel
    # the kernels' first call (numba: the compilation, or the load of its cache) is timed
    # apart: a warm-up object over the first ticks, then the timed ones
    t0 = time.process_time()
    warm = OnboardFDI(calibration.default_params(), dt, tuple(float(v) for v in r.ctrl_range),
                      target_filter=runner.target_filter(s.noise, dt))
    for k in range(3):
        warm.step(r.y[k], r.u[k], r.y_aux[k, :2])
    first_call = time.process_time() - t0
    # and the frame-end kernels (analytic_model.onboard.kernel_frames: the alarm's frames and
    # the currents' block test, compiled or loaded at their first call): a warm-up diagnosis
    # over the first WARM_S, past the 5 s warm-up so that every kernel has run
    t0 = time.process_time()
    warm_od = output.onboard_diagnosis(r)
    for k in range(min(n, int(round(WARM_S / dt)))):
        warm_od.step(r.y[k], r.u[k], float(r.t[k]), accel=r.y_aux[k, :2],
                     wheel_speed=r.y_aux[k, 2:], current=r.y_current[k])
    first_frames = time.process_time() - t0
    fdi = OnboardFDI(calibration.default_params(), dt, tuple(float(v) for v in r.ctrl_range),
                     target_filter=runner.target_filter(s.noise, dt))
    res = []
    for k in range(n):
        t0 = time.process_time()
        fdi.step(r.y[k], r.u[k], r.y_aux[k, :2])
        res.append(time.process_time() - t0)

    od = output.onboard_diagnosis(r)
    inner = []                      # the object's own residual step, timed inside its step
    fdi_take = od.fdi.take          # (OnboardFDI.step less its copies: what the object calls)

    def timed_step(*args, **kw):
        t0 = time.process_time()
        fdi_take(*args, **kw)
        inner.append(time.process_time() - t0)

    od.fdi.take = timed_step
    cur = []                        # the currents' block test alone, timed inside its step
    if od._motors is not None:
        block = od._motors.block

        def timed_block(*args, **kw):
            t0 = time.process_time()
            out = block(*args, **kw)
            cur.append(time.process_time() - t0)
            return out

        od._motors.block = timed_block
    prof = None
    if a.profile:
        import cProfile
        prof = cProfile.Profile()
        prof.enable()
    before, before_block, after = [], [], []
    det_before, det_frame = [], []
    evals, eval_s = 0, []
    for k in range(n):
        armed = od.armed
        e0 = od.evaluations
        t0 = time.process_time()
        od.step(r.y[k], r.u[k], float(r.t[k]), accel=r.y_aux[k, :2],
                wheel_speed=r.y_aux[k, 2:], current=r.y_current[k])
        el = time.process_time() - t0
        if od.evaluations > e0:
            eval_s.append(el)
        if armed:
            after.append(el)
        elif od._is_block_end(k):
            before_block.append(el)
        else:
            before.append(el)
            (det_frame if od.is_frame_end(k) else det_before).append(el - inner[-1])
    evals = od.evaluations
    if prof is not None:
        prof.disable()
    od.close()
    d = output.diagnose(r)
    keys = ("location", "kind", "onset_s", "magnitude", "decided_s")
    same = [{k: f[k] for k in keys} for f in od.diagnosis()["diagnosis"]] == \
        [{k: f[k] for k in keys} for f in d["diagnosis"]]

    us = 1e6
    r_mean = statistics.fmean(res) * us
    print(f"paper-nominal {spec}, {a.noise}, {a.duration:g} s: {n} ticks of {dt * 1e3:g} ms; "
          f"alarm at {od.diagnosis()['alarm']['first_s']} s")
    print(f"kernels {'compiled (numba)' if kernel.COMPILED else 'run by CPython'}; their first "
          f"call {first_call * 1e3:.0f} ms of CPU; a warm-up diagnosis over the first "
          f"{WARM_S:g} s (the frame kernels' first calls, and its ticks) {first_frames * 1e3:.0f} "
          "ms (neither in the times below)")
    print(f"residuals (OnboardFDI.step): {r_mean:.0f} us per tick")
    b_all = before + before_block
    if b_all:
        print(f"before the alarm: {statistics.fmean(b_all) * us:.0f} us per tick "
              f"(p99 {_pct(b_all, 0.99) * us:.0f}); the object less its residuals "
              f"{statistics.fmean(det_before) * us:.0f} us inside a frame, "
              f"{statistics.fmean(det_frame) * us if det_frame else float('nan'):.0f} us at a "
              f"frame end before the warm-up's; at a block end "
              f"{statistics.fmean(before_block) * us if before_block else float('nan'):.0f} us")
        if cur:
            print(f"of a block end, the currents' block test (motors.AlarmStream.block) "
                  f"{statistics.median(cur) * us:.0f} us (median of {len(cur)})")
        if len(before_block) >= 80:     # does a block end cost more as the log grows?
            print(f"a block end before the alarm: first 40 "
                  f"{statistics.median(before_block[:40]) * us:.0f} us, last 40 "
                  f"{statistics.median(before_block[-40:]) * us:.0f} us (medians)")
    if after:
        print(f"after the alarm: {statistics.fmean(after) * us:.0f} us per tick over "
              f"{len(after)} ticks; {evals} evaluations of the verdict, "
              f"{statistics.median(eval_s) * 1e3:.1f} ms each (median, log of "
              f"{len(r.t) * dt:g} s at most)")
    print(f"verdict at the end equals diagnosis.json: {'yes' if same else 'NO'}; "
          f"findings emitted while fed: "
          f"{sum(e['event'] == 'finding' and e['t_s'] < r.t[-1] for e in od.events)}")
    if prof is not None:
        import pstats
        print(f"cProfile of the object's replay (its times inflated by the profiler), the "
              f"{a.profile} largest by cumulative time:")
        pstats.Stats(prof).sort_stats("cumulative").print_stats(a.profile)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
