"""What one frame of the onboard alarm costs (``OnboardDiagnosis._advance``, every 0.25 s):
compiled in one call (``kernel_frames.frame_advance``) against its NumPy form.

    python benchmarks/studies/frame_cost.py [--scenario paper-input-fault] [--duration 100]
        [--repeat 3]

A study (not maintained, no tests). It runs the scenario once (the bench's, 100 s, by
default) and times each ``_advance`` call (``time.process_time_ns``, CPU) two ways, per form,
the compiled frame and the NumPy form (``_kf = None``: what ``MUJOCO_ROVER_JIT=0`` runs; its
recursions' own small kernels still compiled here), interleaved, ``--repeat`` passes each:
its log replayed through a fresh :class:`analytic_model.onboard.OnboardDiagnosis`
(``mujoco_rover.output.replay_onboard``, the verdicts not closed: the object alone, its caches
warm), and the scenario run with ``[fdir] enabled`` (``runner.run``: the object in the control
loop, between physics steps that evict its data and code from the caches). Per way and form,
of the pass with the least total: the mean, the median, the 90th percentile and the largest
frame, and the frames' share of the pass. A short FDIR run before the timed ones loads
numba's cache.

It showed (2 cores shared with a test suite and another session, load average 5 to 8, so the
absolute times are above an idle machine's): the numbers in docs/performance.md, "The onboard
diagnosis in the loop". The frame's arithmetic compiled costs about 6 us of the 10 us call (the
rest is numba's unboxing of its 72 arguments); what is left around it is the log's views
(their pending rows written, about 10 us a frame), the two NumPy ufuncs and the Python
statements. The largest frames are the ones where a log's array doubles (ticks 1024, 2048, ...
and the normalised rows' 500 later), amortised into the mean. Decided: the frame stays one
compiled call with NumPy's cosine and sine taken when an anchor is written.
"""

from __future__ import annotations

import argparse
import os
import time


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper-input-fault")
    ap.add_argument("--duration", type=float, default=100.0)
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args(argv)

    import numpy as np

    from analytic_model.onboard import diagnosis
    from mujoco_rover import output, runner, scenario
    from mujoco_rover.rovers import calibration_context

    load0 = os.getloadavg()[0]
    s = scenario.bundled(a.scenario).replace(duration_s=a.duration)
    r = runner.run(s)
    orig_advance = diagnosis.OnboardDiagnosis._advance
    orig_state = diagnosis.OnboardDiagnosis._frame_state
    times: list[int] = []
    form = {"numpy": False}

    def advance(self, b, events):
        t0 = time.process_time_ns()
        orig_advance(self, b, events)
        times.append(time.process_time_ns() - t0)

    def state(self, *args):
        orig_state(self, *args)
        if form["numpy"]:
            self._kf = None

    diagnosis.OnboardDiagnosis._advance = advance
    diagnosis.OnboardDiagnosis._frame_state = state
    on = s.replace(fdir=True)
    with calibration_context(s.rover):
        runner.run(s.replace(duration_s=2.0, faults=(), fdir=True))   # numba's cache loaded
        passes = {"replayed": lambda: output.replay_onboard(r, close=False),
                  "in the FDIR loop": lambda: runner.run(on)}
        best: dict[tuple, tuple] = {}
        for _ in range(a.repeat):
            for where, fn in passes.items():
                for name in ("compiled", "numpy"):
                    form["numpy"] = name == "numpy"
                    times.clear()
                    t0 = time.process_time()
                    fn()
                    total = time.process_time() - t0
                    v = np.array(times) / 1e3
                    if (where, name) not in best or v.sum() < best[where, name][0].sum():
                        best[where, name] = (v, total)
    print(f"{a.scenario}, {a.duration:g} s, noise {s.noise}: {len(r.t)} ticks; load average "
          f"{load0:.1f} at the start, {os.getloadavg()[0]:.1f} at the end; CPU, the pass of "
          f"{a.repeat} with the least")
    for (where, name), (v, total) in best.items():
        print(f"{where:16s} {name:8s} {len(v)} frames: mean {v.mean():.1f} us, median "
              f"{np.median(v):.1f} us, p90 {np.percentile(v, 90):.1f} us, max {v.max():.0f} us;"
              f" {v.sum() / len(r.t):.2f} us a tick, {100 * v.sum() / 1e6 / total:.1f} % of the "
              f"pass ({total / len(r.t) * 1e6:.1f} us a tick)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
