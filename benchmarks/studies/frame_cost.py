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

It showed (``--repeat 3``, the 2 cores shared with a test suite and two other sessions, load
average 11, so the absolute times are well above an idle machine's): replayed, a frame costs
25 us (median; mean 34 us, 1.35 us a tick) compiled against 184 us (mean 214 us) in the NumPy
form; in the FDIR loop 89 us (median; mean 93 us, 3.7 us a tick, 2.2 % of the run) against
404 us (mean 409 us). In the loop the frame's data and code are evicted between frames by
the physics (touching 2 MB between ticks of the replay took a frame from about 45 to 140 us
in an earlier version), so what counts there is how much a frame touches, not how many
operations it runs: numba's dispatch checks each argument's type (the 72 arguments of a first
version cost 19 us cold, packed into 40 they cost 7 us), every NumPy call is a cold path (the
anchor's ``np.cos`` and ``np.sin`` are taken once a pose horizon, 500 anchors at a time,
instead of twice a frame), and the log's views write the frame's pending rows, Python floats
allocated across 25 ticks (about a third of a frame in the loop). The largest frames are the
ones where a log's array doubles (ticks 1024, 2048, ... and the normalised rows' 500 later).
Decided: the frame stays one compiled call on packed state arrays, with NumPy's cosine and
sine taken when a frame first needs them; the log's rows stay Python lists until the frame
end (a row written into its array each tick, ``a[k] = row``, cost 2.7 us by ``timeit`` at
load 10: five logs of 25 ticks cost more than the frame end's cold write).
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
