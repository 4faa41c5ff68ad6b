"""What the onboard adaptation (analytic_model/adapt.py, ``run --adapt``) costs per control tick.

    python benchmarks/studies/adaptation_cost.py [--repeat 3] [--no-noise-level]

Runs ``paper-nominal`` with ``default`` sensors for 60 s with the adaptation, then times
``analytic_model.adapt.adapt_columns`` (the one pass: the tick form's object run over the log,
so the same per-tick work the onboard object does) on that log, CPU time, best of ``--repeat``.

What it showed: 28.3 to 31.1 us per tick with the noise level and 26.1 to 27.4 us without it
(``--repeat 5``, runs alternated on the final code; runs read 44 to 47 us either way while the
shared host was busy), pure Python floats: the noise level costs about 2 us, and the
adaptation alone is more than issue 30's 20 us for the whole onboard chain. It decided nothing
yet; the adaptation stays opt-in, and compiling its step (as the residual step is compiled) is
the way down.
"""

from __future__ import annotations

import argparse
import time
import warnings


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-noise-level", action="store_true",
                    help="without the noise level's floors (what the noise level costs)")
    a = ap.parse_args(argv)
    from analytic_model import adapt, calibration
    from mujoco_rover import onboard_inputs, runner, scenario
    s = scenario.bundled("paper-nominal").replace(noise="default", duration_s=60.0, adapt=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        r = runner.run(s)
    p = calibration.default_params()
    st = onboard_inputs.adapt_settings(s)
    if a.no_noise_level:
        import dataclasses
        st = dataclasses.replace(st, noise_floor=(0.0, 0.0, 0.0, 0.0))
    best = float("inf")
    for _ in range(max(1, a.repeat)):
        t0 = time.process_time()
        adapt.adapt_columns(p, s.control_period_s, r.y, r.u, r.y_aux[:, :2], r.extra, st)
        best = min(best, time.process_time() - t0)
    print(f"adaptation: {1e6 * best / len(r.t):.1f} us per tick, CPU time, best of "
          f"{max(1, a.repeat)} ({len(r.t)} ticks)")


if __name__ == "__main__":
    main()
