"""CPU time of closed-loop FDIR's own per-tick calls, replayed alone.

    python benchmarks/studies/fdir_tick.py [--scenario paper-input-fault] [--duration 100]
        [--fault-free] [--noise none] [--fault sensor.x:stuck@20] [--repeat 5]

A study (not maintained, no tests). It runs the scenario once with ``[fdir] enabled``,
recording every call the runner makes on its :class:`analytic_model.fdir.FDIR` (the
arguments of ``measurement``, ``command``, ``check``, ``observe``, ``mission_complete``, and
what the onboard diagnosis' callbacks ``held_at``, ``input_log`` and ``channel_log`` answered
at the time), then replays the calls, tick by tick in the runner's order (with
``speed_scale`` and ``mode_code``, which the runner reads each tick), through a fresh FDIR
built with the same arguments; prints the CPU time a tick (``time.process_time``, best of
``--repeat``) with the load average, and checks that the replay made the run's responses.
The physics and the onboard diagnosis are not in it: the replay times FDIR alone, which the
shared machine's load disturbs less than a whole run (docs/fdir.md "Cost").

It showed (docs/fdir.md "Cost", docs/performance.md "Where a tick of the pipeline with FDIR
goes"; best of 5, three rounds interleaved with the same replay of the supervisor that
summed every tick eagerly, load 2.1 to 4.4): on ``paper-input-fault`` 3.9 to 4.2 us a tick
of CPU fault-free (the usual tick throughout, its notes folded when read) against 6.2 to 6.6;
6.1 to 6.7 us with its input fault (a compensation and its check) against 7.3 to 7.5; 7.9 to
8.4 us with an excluded position (one round 12.9) against 8.8 to 10.3. Decided: FDIR stays in
Python; its few microseconds are not what stops issue 31's 1.6x (the in-loop diagnosis is).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))
from fdir_cost import _cpu  # noqa: E402  (the best-of-N CPU timer the tools share)


def record(scenario):
    """Run ``scenario`` (FDIR enabled), recording FDIR's constructor and its calls."""
    import numpy as np
    from analytic_model import fdir as fdir_mod
    from mujoco_rover import runner
    calls: list = []
    made: dict = {}
    cls = fdir_mod.FDIR

    def answers(fn, log):
        def f(*a):
            r = fn(*a)
            log.append(r)
            return r
        return f

    class Recording(cls):
        def __init__(self, *a, **k):
            made["args"] = (a, k)
            super().__init__(*a, **k)

        def measurement(self, y, t, model_velocity=None, y_raw=None):
            calls.append(("measurement", np.array(y, dtype=float), t,
                          None if model_velocity is None else list(model_velocity),
                          None if y_raw is None else np.array(y_raw)))
            return super().measurement(y, t, model_velocity, y_raw)

        def command(self, u_ctrl, t):
            calls.append(("command", tuple(float(v) for v in u_ctrl), t))
            return super().command(u_ctrl, t)

        def mission_complete(self, t):
            calls.append(("mission_complete", t))
            return super().mission_complete(t)

        def check(self, t, y, r_y, step_row, current=None, wheel_speed=None, held=None):
            log: list = []
            calls.append(("check", t, np.array(y), list(r_y), step_row,
                          None if current is None else np.array(current),
                          None if wheel_speed is None else np.array(wheel_speed), log))
            return super().check(t, y, r_y, step_row, current, wheel_speed,
                                 None if held is None else answers(held, log))

        def observe(self, events, t, inputs=None, channels=None):
            li, lc = [], []
            calls.append(("observe", [dict(e) for e in events], t, li, lc))
            return super().observe(events, t, None if inputs is None else answers(inputs, li),
                                   None if channels is None else answers(channels, lc))

    fdir_mod.FDIR = Recording
    try:
        result = runner.run(scenario)
    finally:
        fdir_mod.FDIR = cls
    return made["args"], calls, result.fdir.responses


def replay(args, calls):
    """A fresh FDIR through the recorded calls, with the runner's per-tick reads."""
    from analytic_model.fdir import FDIR
    a, k = args
    f = FDIR(*a, **k)
    for c in calls:
        what = c[0]
        if what == "measurement":
            f.measurement(c[1], c[2], c[3], c[4])
            f.speed_scale
        elif what == "command":
            f.command(c[1], c[2])
            f.bump = None
        elif what == "mission_complete":
            f.mission_complete(c[1])
        elif what == "check":
            it = iter(c[7])
            f.check(c[1], c[2], c[3], c[4], current=c[5], wheel_speed=c[6],
                    held=lambda _k, it=it: next(it))
            f.mode_code
        elif what == "observe":
            ii, ic = iter(c[3]), iter(c[4])
            f.observe(c[1], c[2], inputs=lambda _t, ii=ii: next(ii),
                      channels=lambda _c, _t, ic=ic: next(ic))
    return f


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper-input-fault")
    ap.add_argument("--duration", type=float, default=100.0)
    ap.add_argument("--fault-free", action="store_true")
    ap.add_argument("--noise", help="the sensor preset (default: the scenario's)")
    ap.add_argument("--fault", help="a fault spec in place of the scenario's faults")
    ap.add_argument("--repeat", type=int, default=5)
    a = ap.parse_args(argv)
    from mujoco_rover.rovers import calibration_context
    from mujoco_rover.scenario import bundled
    s = bundled(a.scenario).replace(duration_s=a.duration, fdir=True)
    if a.fault_free:
        s = s.replace(faults=())
    if a.noise:
        s = s.replace(noise=a.noise)
    if a.fault:
        from mujoco_rover.faults import parse_fault_spec
        s = s.replace(faults=(parse_fault_spec(a.fault),))
    load0 = os.getloadavg()[0]
    with calibration_context(s.rover):
        args, calls, responses = record(s)
    again = replay(args, calls).responses
    cpu = _cpu(lambda: replay(args, calls), a.repeat)
    n = s.n_ticks
    print(f"{a.scenario}{' fault-free' if a.fault_free else ''}, {a.duration:g} s, noise "
          f"{s.noise}: {n} ticks, load average {load0:.1f} at the start, "
          f"{os.getloadavg()[0]:.1f} at the end")
    print(f"FDIR's calls replayed alone: {1e6 * cpu / n:.2f} us a tick of CPU (best of "
          f"{a.repeat}); responses: "
          + (", ".join(f"{r['t_s']:.2f} s {r['response']}" for r in responses) or "none")
          + f"; the replay made the same: {'yes' if again == responses else 'NO'}")
    return 0 if again == responses else 1


if __name__ == "__main__":
    raise SystemExit(main())
