"""Faults the FDIR response table does not accommodate: is there a safe stop within 5 s of the
finding, in every run (issue 31)?

    python benchmarks/tools/fdir_safe_stop.py [--spec benchmarks/specs/fdir-unaccommodated.toml]
    python benchmarks/tools/fdir_safe_stop.py --quick      # two runs of 15 s: seconds

The runs: every run of the spec (single faults the table holds on: an input stuck, a motor's
resistance, a wheel's radius; routes and seeds the response design never used, ``default``
sensors, FDIR on), and on the same routes, seeds, onset and duration the two-fault cases a
campaign run cannot hold (:data:`PAIRS`: both motors of a side open, both position channels
lost). Each is simulated as ``mujoco-rover run --fdir`` does it
(:func:`mujoco_rover.pipeline.run_scenario`).

Printed per run: the fault, the finding the stop answers (the first response's finding, its
``decided_s``: the last tick it read), the responses in order, ``safe_stop_s`` (summary.json
``mission.safe_stop_s``: the hold's command at 0 V and every encoder's 1 s mean under the
stopping bound, as the rover knows it), the gap ``safe_stop_s - decided_s`` (the issue's
bound: 5 s), and the deceleration profile from the truth side: the true speed when the hold
starts, and ``stopped_s``, the first tick after the hold from which the true speed stays under
the detector's stopping bound (:data:`analytic_model.evaluation.STOP_SPEED`, 0.05 m/s) to the
end, and its gap from the finding; between them the true speed 0.5, 1.0 and 1.5 s into the
hold (the ramp to 0 V takes 1 s). Then the count of runs within 5 s on each.

Measured: docs/fdir.md, "Faults the table does not accommodate".
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
SPEC = ROOT / "benchmarks" / "specs" / "fdir-unaccommodated.toml"
#: The two-fault cases (label, fault specs): what a campaign run, one fault each, cannot hold.
PAIRS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("motor.fl+rl:open", ("motor.fl:open@{t}", "motor.rl:open@{t}")),
    ("sensor.x+y:dropout", ("sensor.x:dropout@{t}", "sensor.y:dropout@{t}")),
)
#: The issue's bound on the safe stop, s after the finding.
BOUND_S = 5.0


def _stopped_s(result, t0: float, bound: float) -> float | None:
    """The first tick at or after ``t0`` from which the true speed (``hypot(u, v)``) stays
    under ``bound`` to the end of the run; None if it never does."""
    speed = np.hypot(result.x[:, 0], result.x[:, 1])
    above = np.nonzero((speed >= bound) & (result.t >= t0))[0]
    k = int(np.searchsorted(result.t, t0)) if len(above) == 0 else int(above[-1]) + 1
    return None if k >= len(result.t) else float(result.t[k])


def cases(spec_path: Path, quick: bool):
    """(label, scenario) of every run: the spec's, then :data:`PAIRS` on its routes and seeds."""
    from mujoco_rover.campaign import spec as cspec
    from mujoco_rover.faults import parse_fault_spec
    c = cspec.load(spec_path)
    runs = list(c.runs)
    out = []
    if quick:     # the first route and seed: the fault found soonest, one pair; 15 s
        runs = [min((r for r in runs if (r.scenario, r.seed) == (runs[0].scenario, runs[0].seed)),
                    key=lambda r: r.location != "motor.rl")]
    cells = []
    for r in runs:
        s = cspec.scenario_for(c, r)
        if quick:
            s = s.replace(duration_s=15.0)
        out.append((f"{r.location}:{dict(r.fault_options).get('kind', '')}"
                    + (f"={r.magnitude:g}" if r.magnitude is not None else ""), s))
        if (r.scenario, r.seed) not in [x[0] for x in cells]:
            cells.append(((r.scenario, r.seed), s, r.onset_s))
    for (_, s, onset) in cells:
        for label, specs in (PAIRS[1:] if quick else PAIRS):
            faults = tuple(parse_fault_spec(f.format(t=f"{onset:g}")) for f in specs)
            out.append((label, s.replace(faults=faults)))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--spec", type=Path, default=SPEC)
    ap.add_argument("--quick", action="store_true", help="two runs of 15 s")
    a = ap.parse_args(argv)
    from analytic_model import evaluation
    from mujoco_rover.pipeline import run_scenario
    stop_mps = evaluation.STOP_SPEED
    rows, t0 = [], time.process_time()
    print(f"{'fault':<22} {'route':<11} {'seed':>5} {'decided_s':>9} {'safe_stop_s':>11} "
          f"{'gap s':>6} {'v at hold':>9} {'+0.5/+1.0/+1.5 s':>16} {'stopped_s':>9} "
          f"{'gap s':>6}  responses")
    for label, s in cases(a.spec, a.quick):
        res = run_scenario(s)[0]
        f = res.fdir
        first = next((r for r in f.responses if r.get("finding")), None)
        decided = None
        if first is not None:
            decided = first["finding"].get("decided_s") or first["t_s"]
        stop = f.safe_stop_s
        gap = None if stop is None or decided is None else stop - decided
        v_hold = stopped = gap2 = None
        profile = "-"
        if f.hold_s is not None:
            k = int(np.searchsorted(res.t, f.hold_s))
            v_hold = float(np.hypot(*res.x[k, :2]))
            ks = [min(len(res.t) - 1, int(np.searchsorted(res.t, f.hold_s + d)))
                  for d in (0.5, 1.0, 1.5)]
            profile = "/".join(f"{np.hypot(*res.x[j, :2]):.2f}" for j in ks)
            stopped = _stopped_s(res, f.hold_s, stop_mps)
            gap2 = None if stopped is None or decided is None else stopped - decided
        rows.append((label, gap, gap2))
        resp = ", ".join(f"{r['t_s']:.2f} {r['response']}" for r in f.responses) or "none"

        def fmt(v, w, d=2):
            return f"{'-':>{w}}" if v is None else f"{v:>{w}.{d}f}"
        print(f"{label:<22} {s.name:<11} {s.seed:>5} {fmt(decided, 9)} {fmt(stop, 11)} "
              f"{fmt(gap, 6)} {fmt(v_hold, 9)} {profile:>16} {fmt(stopped, 9)} {fmt(gap2, 6)}"
              f"  {resp}")
    ok = sum(g is not None and g <= BOUND_S for _, g, _ in rows)
    ok2 = sum(g is not None and g <= BOUND_S for _, _, g in rows)
    gaps = [g for _, g, _ in rows if g is not None]
    gaps2 = [g for _, _, g in rows if g is not None]
    print(f"{len(rows)} runs in {time.process_time() - t0:.0f} s CPU: safe stop within "
          f"{BOUND_S:g} s of the finding in {ok}/{len(rows)}"
          + (f" (gap {min(gaps):.2f} to {max(gaps):.2f} s)" if gaps else "")
          + f"; stopped (true speed < {stop_mps:g} m/s) within {BOUND_S:g} s in {ok2}/{len(rows)}"
          + (f" (gap {min(gaps2):.2f} to {max(gaps2):.2f} s)" if gaps2 else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
