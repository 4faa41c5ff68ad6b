"""CPU time of the onboard residual step and of the onboard diagnosis' tick, replayed alone.

    python benchmarks/studies/onboard_glue.py [--scenario paper-input-fault] [--duration 100]
        [--noise none] [--repeat 5]

A study (not maintained, no tests). It runs the scenario once (the bench's by default), then
replays its log tick by tick through a fresh :class:`analytic_model.onboard.OnboardFDI`
(``fdi.step``) and a fresh :class:`analytic_model.onboard.OnboardDiagnosis` (``od.step``, its
``close`` not timed), and through ``held_at`` at the rate FDIR calls it, and prints the CPU
time a tick of each (``time.process_time``, best of ``--repeat``), with the load average.

It showed (docs/performance.md, "Where a tick of the pipeline with FDIR goes", interleaved
with the same study on the code before, load 3.1 to 3.2): ``OnboardFDI.step`` 6.3 to 7.3 us a
tick with its usual tick one compiled call (``kernel.fdi_tick``) against 11.7 to 12.6 us
with three kernel calls and the Python glue around them; ``OnboardDiagnosis.step`` 24 to 26 us
against 30 to 34 us; six ``held_at`` calls under 1 us against 3.1 to 3.5 us. Decided: keep
the rare branches (a side at its traction limit at the step's start, an unconverged step's
reach test) in Python; what is left of the residual step is about 3 us of compiled work and
its boundary, and about 3 to 4 us of Python statements (the target filter, the log's
appends, GENISA's bookkeeping, the stiction call), which only a step whose state and log
live in compiled buffers would remove.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))
from fdir_cost import _cpu  # noqa: E402  (the best-of-N CPU timer the tools share)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper-input-fault")
    ap.add_argument("--duration", type=float, default=100.0)
    ap.add_argument("--noise", help="the sensor preset (default: the scenario's)")
    ap.add_argument("--repeat", type=int, default=5)
    a = ap.parse_args(argv)
    from analytic_model import calibration
    from analytic_model.onboard import OnboardFDI
    from mujoco_rover import runner
    from mujoco_rover.output import onboard_diagnosis
    from mujoco_rover.rovers import calibration_context
    from mujoco_rover.scenario import bundled
    s = bundled(a.scenario).replace(duration_s=a.duration)
    if a.noise:
        s = s.replace(noise=a.noise)
    load0 = os.getloadavg()[0]
    with calibration_context(s.rover):
        r = runner.run(s)
        dt = s.control_period_s
        p = calibration.default_params()
        tf = runner.target_filter(s.noise, dt)
        lim = tuple(float(v) for v in r.ctrl_range)
        n = len(r.t)
        Y, U, A, I = r.y, r.u, r.y_aux, r.y_current

        def fdi():
            f = OnboardFDI(p, dt, lim, target_filter=tf)
            step = f.step
            for k in range(n):
                step(Y[k], U[k], A[k, :2])

        def diag(held: bool):
            od = onboard_diagnosis(r)
            step, held_at = od.step, od.held_at
            T = r.t.tolist()
            for k in range(n):
                step(Y[k], U[k], T[k], accel=A[k, :2], wheel_speed=A[k, 2:], current=I[k])
                if held:        # FDIR's checks: about six held_at calls a tick, lag 0 to 25
                    for j in (k, k - 1, k - 5, k - 12, k - 25, k - 30):
                        held_at(j)

        fdi()
        t_fdi = _cpu(fdi, a.repeat)
        t_od = _cpu(lambda: diag(False), a.repeat)
        t_held = _cpu(lambda: diag(True), a.repeat) - t_od
    us = lambda c: 1e6 * c / n      # noqa: E731
    print(f"{a.scenario}, {a.duration:g} s, noise {s.noise}: {n} ticks; load average "
          f"{load0:.1f} at the start, {os.getloadavg()[0]:.1f} at the end")
    print(f"CPU per tick, best of {a.repeat}: OnboardFDI.step {us(t_fdi):.2f} us, "
          f"OnboardDiagnosis.step {us(t_od):.2f} us, six held_at calls {us(t_held):.2f} us")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
