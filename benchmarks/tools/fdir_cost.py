"""What closed-loop FDIR costs per tick: the run with FDIR in the loop against the same run
with the onboard diagnosis in the loop only (``--onboard-stream``) and against the bare run
(docs/fdir.md "Cost").

    python benchmarks/tools/fdir_cost.py [--duration 60] [--repeat 3]
    python benchmarks/tools/fdir_cost.py --quick     # 15 s, one repeat, seconds

Simulates ``paper-nominal`` with ``default`` sensors and ``input.left=-1.5@8`` (seed 11) three
ways: bare (:func:`mujoco_rover.runner.run`, the onboard FDI after the loop), with the onboard
diagnosis stepped in the loop, and with ``fdir`` (the diagnosis and the supervisor). Each is
timed by CPU time (``time.process_time``: the shared machine's load does not enter), the least
of ``--repeat`` runs; prints microseconds per tick and the ratios.
"""

from __future__ import annotations

import argparse
import time


def _cpu(fn, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.process_time()
        fn()
        best = min(best, time.process_time() - t0)
    return best


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="15 s, one repeat")
    a = ap.parse_args(argv)
    if a.quick:
        a.duration, a.repeat = 15.0, 1
    from mujoco_rover.faults import parse_fault_spec
    from mujoco_rover.rovers import calibration_context
    from mujoco_rover.runner import run
    from mujoco_rover.scenario import bundled
    s = bundled("paper-nominal").replace(duration_s=a.duration, noise="default", seed=11,
                                         faults=(parse_fault_spec("input.left=-1.5@8"),))
    n = s.n_ticks
    with calibration_context(s.rover):
        run(s.replace(duration_s=2.0, faults=()))      # imports and caches out of the timing
        bare = _cpu(lambda: run(s), a.repeat)
        stream = _cpu(lambda: run(s, onboard_stream=True), a.repeat)
        on = s.replace(fdir=True)
        fd = _cpu(lambda: run(on), a.repeat)
        responses = run(on).fdir.responses
    us = lambda c: 1e6 * c / n      # noqa: E731
    print(f"paper-nominal, {a.duration:g} s, default sensors, input.left=-1.5@8: {n} ticks, "
          f"best of {a.repeat}")
    print(f"bare run: {us(bare):.0f} us per tick")
    print(f"onboard stream in the loop: {us(stream):.0f} us per tick ({stream / bare:.2f}x bare)")
    print(f"fdir in the loop: {us(fd):.0f} us per tick ({fd / bare:.2f}x bare, "
          f"{fd / stream:.2f}x the stream alone); responses: "
          + (", ".join(f"{r['t_s']:.2f} s {r['response']}" for r in responses) or "none"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
