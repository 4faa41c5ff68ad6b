"""Where a tick of the pipeline with in-loop FDIR goes (issue 31's speed bar: ``pipeline_fdir``
at most 1.6x ``bare_physics_replay_fdir``).

    python benchmarks/studies/fdir_budget.py [--scenario paper-input-fault] [--duration 100]
        [--fault-free] [--noise default] [--fault sensor.x=1@10] [--repeat 2]

A study (not maintained, no tests). It runs ``runner.run`` with ``[fdir] enabled`` on the
scenario (the bench's, ``paper-input-fault``, 100 s, by default; ``--fault-free`` drops its
faults) and prints:

- the whole run by CPU time (``time.process_time``, best of ``--repeat``), against the same
  scenario without FDIR (the onboard FDI after the loop only) and with ``onboard=False``;
- the cyclic GC's CPU time in one more FDIR run (``gc.callbacks``);
- a per-tick budget by component (and its share of the wrapped run: the wrapped run's
  absolute times vary with the machine's load more than the unwrapped CPU times do, so the
  shares are what to read): each of the parts below wrapped in a timer
  (``time.perf_counter_ns``, inclusive; a wrapper costs about 0.2 us a call, which lands in its
  caller's remainder), in one more run. The parts nest: ``stream.step`` holds
  ``fdi.take`` (the residual step, :meth:`OnboardFDI.step` less its copies), ``_advance``
  (the alarm's frames), ``_currents_block`` (the currents' block test) and ``_decide`` (the
  verdict's evaluations after the alarm); ``plant.step`` holds ``mj_step``.

It showed (the table in docs/performance.md, "Where a tick of the pipeline with FDIR goes"):
on the bench's run, the physics half of the tick, the onboard object a quarter (its residual
step 10 %, the alarm's frames 6 to 8 %, the currents' block test 5 %, the verdict's
evaluations after the alarm 6 %, in NumPy calls on short arrays where not compiled), FDIR's
own work 5 %, the one-pass FDI after the loop 2 %. Decided: the frame-end arithmetic (the
block test, the frames' recursions, contexts and CUSUMs, and the one-pass currents'
detection that half of each evaluation was) compiled as loops on floats
(:mod:`analytic_model.onboard.kernel_frames`), the tick's residuals read once; what is left
(the residual step's CPython parts, the frame's NumPy glue, O(N) evaluations, the physics'
colder caches) is what stops issue 31's 1.6x.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import defaultdict
from pathlib import Path


sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))
from fdir_cost import _cpu  # noqa: E402  (the best-of-N CPU timer the tools share)


PARTS = (
    # (label, owner, attribute)
    ("plant.step (physics, state, motor readings)", "mujoco_rover.plant:MujocoPlant", "step"),
    ("  mj_step", "mujoco_rover.plant:mujoco", "mj_step"),
    ("sensors.measure", "mujoco_rover.sensors:Sensors", "measure"),
    ("sensors.measure_aux", "mujoco_rover.sensors:Sensors", "measure_aux"),
    ("sensors.measure_current", "mujoco_rover.sensors:Sensors", "measure_current"),
    ("faults.apply_sensor", "mujoco_rover.faults:FaultSchedule", "apply_sensor"),
    ("faults.apply_input", "mujoco_rover.faults:FaultSchedule", "apply_input"),
    ("guidance.update", "mujoco_rover.guidance:LOSGuidance", "update"),
    ("controller.update", "mujoco_rover.control:Controller", "update"),
    ("stream.step (OnboardDiagnosis.step)", "analytic_model.onboard.diagnosis:OnboardDiagnosis",
     "step"),
    ("  fdi.take (OnboardFDI.take: residuals)", "analytic_model.onboard.fdi:OnboardFDI", "take"),
    ("  _advance (the alarm's frames)", "analytic_model.onboard.diagnosis:OnboardDiagnosis",
     "_advance"),
    ("  _currents_block (the currents' test)",
     "analytic_model.onboard.diagnosis:OnboardDiagnosis", "_currents_block"),
    ("  _decide (verdict evaluations)", "analytic_model.onboard.diagnosis:OnboardDiagnosis",
     "_decide"),
    ("fdi.model_velocity", "analytic_model.onboard.fdi:OnboardFDI", "model_velocity"),
    ("fdi.latest", "analytic_model.onboard.fdi:OnboardFDI", "latest"),
    ("fdir.measurement", "analytic_model.fdir:FDIR", "measurement"),
    ("fdir.command", "analytic_model.fdir:FDIR", "command"),
    ("fdir.check", "analytic_model.fdir:FDIR", "check"),
    ("fdir.observe", "analytic_model.fdir:FDIR", "observe"),
    ("batch.fdi_columns (one pass after the loop)", "analytic_model.batch:", "fdi_columns"),
)


CPU_KEY = "the run's CPU time"


def _resolve(owner: str):
    import importlib
    mod, _, cls = owner.partition(":")
    m = importlib.import_module(mod)
    return getattr(m, cls) if cls else m


def budget(scenario, n_ticks: int) -> tuple[dict, float]:
    """One run with every part wrapped: part -> ns, and the run's ns."""
    from mujoco_rover import runner
    acc: dict = defaultdict(int)
    calls: dict = defaultdict(int)
    saved = []
    for label, owner, attr in PARTS:
        obj = _resolve(owner)
        orig = getattr(obj, attr)

        def wrap(orig=orig, label=label):
            clock = time.perf_counter_ns

            def w(*a, **k):
                t0 = clock()
                try:
                    return orig(*a, **k)
                finally:
                    acc[label] += clock() - t0
                    calls[label] += 1
            return w
        saved.append((obj, attr, orig))
        setattr(obj, attr, wrap())
    try:
        t0, c0 = time.perf_counter_ns(), time.process_time()
        runner.run(scenario)
        total = time.perf_counter_ns() - t0
        acc[CPU_KEY] = int(1e9 * (time.process_time() - c0))
    finally:
        for obj, attr, orig in reversed(saved):
            setattr(obj, attr, orig)
    return {k: (acc[k], calls[k]) for k in acc}, total


def gc_cost(fn) -> tuple[float, list[int]]:
    """The CPU seconds the cyclic GC took inside ``fn()`` (``gc.callbacks``), and its
    collections per generation."""
    import gc
    spent, n, t0 = [0.0], [0, 0, 0], [0.0]

    def cb(phase, info):
        if phase == "start":
            t0[0] = time.process_time()
        else:
            spent[0] += time.process_time() - t0[0]
            n[info["generation"]] += 1
    gc.callbacks.append(cb)
    try:
        fn()
    finally:
        gc.callbacks.remove(cb)
    return spent[0], n


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper-input-fault")
    ap.add_argument("--duration", type=float, default=100.0)
    ap.add_argument("--fault-free", action="store_true")
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--noise", help="the sensor preset (default: the scenario's)")
    ap.add_argument("--fault", help="a fault spec in place of the scenario's faults")
    a = ap.parse_args(argv)
    import os
    from mujoco_rover import runner
    from mujoco_rover.rovers import calibration_context
    from mujoco_rover.scenario import bundled
    s = bundled(a.scenario).replace(duration_s=a.duration)
    if a.fault_free:
        s = s.replace(faults=())
    if a.noise:
        s = s.replace(noise=a.noise)
    if a.fault:
        from mujoco_rover.faults import parse_fault_spec
        s = s.replace(faults=(parse_fault_spec(a.fault),))
    on = s.replace(fdir=True)
    n = s.n_ticks
    load0 = os.getloadavg()[0]
    with calibration_context(s.rover):
        runner.run(s.replace(duration_s=2.0, faults=(), fdir=True))   # imports, kernels' cache
        bare = _cpu(lambda: runner.run(s, onboard=False), a.repeat)
        plain = _cpu(lambda: runner.run(s), a.repeat)
        fd = _cpu(lambda: runner.run(on), a.repeat)
        parts, total = min((budget(on, n) for _ in range(a.repeat)), key=lambda pt: pt[1])
        gc_s, gc_n = gc_cost(lambda: runner.run(on))
    us = lambda c: 1e6 * c / n      # noqa: E731
    print(f"{a.scenario}{' fault-free' if a.fault_free else ''}, {a.duration:g} s, noise "
          f"{s.noise}: {n} ticks; load average {load0:.1f} at the start, "
          f"{os.getloadavg()[0]:.1f} at the end")
    print(f"CPU per tick, best of {a.repeat}: onboard=False {us(bare):.1f} us, the onboard FDI "
          f"after the loop {us(plain):.1f} us, with FDIR {us(fd):.1f} us")
    print(f"the cyclic GC in one FDIR run (gc.callbacks): {us(gc_s):.2f} us a tick "
          f"(collections per generation {gc_n})")
    print(f"budget of one FDIR run (perf_counter, inclusive, wrapped): {total / 1e3 / n:.1f} us "
          "a tick in all")
    cpu_ns = parts.pop(CPU_KEY)[0]
    print(f"  (its CPU time: {cpu_ns / 1e3 / n:.1f} us a tick)")
    for label, _, _ in PARTS:
        if label in parts:
            ns, c = parts[label]
            print(f"  {label:48s} {ns / 1e3 / n:7.2f} us/tick {100 * ns / total:5.1f} %  "
                  f"({c} calls, {ns / 1e3 / max(c, 1):.1f} us a call)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
