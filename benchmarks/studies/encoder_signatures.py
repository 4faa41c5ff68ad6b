"""What the wheel encoders show of each fault: every wheel's relative-speed change across the onset.

    python benchmarks/studies/encoder_signatures.py [--set today|kinds|all] [--cache DIR]

A study (not maintained, no tests). It showed that across the onset every input and sensor
fault, and no fault, moves the front-rear relative wheel-speed difference by at most 0.012,
while a halved motor moves it by 0.038 to 0.17 on its side and a 10 % smaller wheel by 0.028 to
0.12 on both sides with one sign; an open motor and a doubled winding resistance barely move it.
It decided the former ``wheels.CHANGE_MIN`` (0.02) and
``CHANGE_Z``, and that the encoders name a side's or a diagonal's
candidates, never one motor or wheel (docs/detection.md, "Motors and wheels: the encoders").
``benchmarks/tools/encoder_held_out.py`` checks those thresholds on routes they were not set on.
Both thresholds have since been replaced by a sequential test (Wald's SPRT per side,
:func:`analytic_model.wheels.sequential_test`); run now, the study prints that test's estimates
(median of the blocks read until it decided, minus the median before) and decisions.

For the cases of ``benchmarks/studies/isolation_compare.py`` (cached runs), prints per run and side the
change of the front-rear wheel-speed difference (relative to the mean wheel speed) on straight
stretches across the injected onset (:func:`analytic_model.wheels.relative_speed_change`: median
after minus median before, and in spreads before), the sides that pass the thresholds and what
:func:`analytic_model.wheels.drivetrain` makes of them, and per group of faults (fault-free,
input, sensor, motor, wheel) the largest change: the numbers behind
the former ``CHANGE_MIN`` and ``CHANGE_Z``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from isolation_compare import kind_cases, today_cases  # noqa: E402
from run_cache import load  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--set", choices=("today", "kinds", "all"), default="all")
    ap.add_argument("--cache", type=Path, default=Path("runs/cache-isolation"))
    a = ap.parse_args(argv)
    from analytic_model import wheels
    cases = ((today_cases() if a.set != "kinds" else [])
             + (kind_cases() if a.set != "today" else []))
    worst: dict[str, tuple[float, float, str]] = {}
    for c in cases:
        run = load(c, a.cache)
        onset = run["faults"][0]["onset_s"] if run["faults"] else 30.0
        from analytic_model.calibration import default_params
        from analytic_model.evaluation import TRACTION_KEY, _delta_shift, _encoder_counts
        shift = _delta_shift({TRACTION_KEY: default_params().traction_factor})
        ev = wheels.relative_speed_change(run["extra"], run["t"], onset, shift,
                                          counts_per_rev=_encoder_counts(run["extra"]))
        group = c.faults[0].split(".")[0] if c.faults else "fault-free"
        if ev is None or not ev.readable:
            print(f"{c.label:50s} no straight stretch on one side of the onset")
            continue
        z = {sd: ev.change[sd] / max(ev.spread[sd], 1e-12) for sd in ev.change}
        verdict = wheels.drivetrain(ev) if ev.changed else "-"
        print(f"{c.label:50s} " + " ".join(f"{sd} {ev.change[sd]:+.4f} ({z[sd]:+.1f})"
                                           for sd in ev.change)
              + f"  changed {list(ev.changed)} {verdict}")
        big = max(ev.change, key=lambda sd: abs(ev.change[sd]))
        if group not in worst or abs(ev.change[big]) > worst[group][0]:
            worst[group] = (abs(ev.change[big]), abs(z[big]), c.label)
    for g, (v, zz, label) in worst.items():
        print(f"largest |change| for {g}: {v:.4f} ({zz:.1f} spreads), {label}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
