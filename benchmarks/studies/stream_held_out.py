"""Does the onboard object tick by tick give diagnosis.json's verdict on a route no detector
rule was developed on, for every fault kind?

    python benchmarks/studies/stream_held_out.py [--noise default field] [--route random-110]

A study (not maintained, no tests). For the faults of ``benchmarks/tools/decided_cut.py`` (input
offset, gain, stuck; sensor offset, gain, stuck, noise, dropout on each channel; motor open,
gain, resistance; wheel radius; onset 30 s, 60 s, seed 403) on a held-out route (random-110:
fault-free in the nominal-held-out campaigns only), it replays each run through
:class:`analytic_model.onboard.OnboardDiagnosis` (:func:`mujoco_rover.output.replay_onboard`)
and compares with ``diagnosis.json`` (:func:`mujoco_rover.output.diagnose`): the first alarm,
the findings (location, kind, onset, size, ``decided_s``) and candidates at the end, whether
each finding decided before the end was emitted while the log was fed and how long after its
``decided_s`` (the cadence is 0.25 s), and emitted findings a later evaluation no longer held.

It showed, with ``default`` and with ``field`` sensors: 23 of 23 verdicts equal to
``diagnosis.json``'s; 20 findings decided before the end, all emitted while the log was fed,
0.23 s after their ``decided_s`` by the median, 0.25 s at most (the cadence); none withdrawn;
1 to 11 evaluations of the verdict per run (median 6) once the later faults' watch ran in tick
form (before it, a block-by-block watch: about 45, and 121 after a dropout or a motor finding).
It decided nothing: the matrix of tests/test_onboard_stream.py stays the test.
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

import sys

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))
# the fault matrix, seed and timing the cut contract is measured on (benchmarks/tools/decided_cut.py)
from decided_cut import DURATION_S, SEED, SPECS  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--noise", nargs="+", default=["default", "field"])
    ap.add_argument("--route", default="random-110")
    a = ap.parse_args(argv)
    from analytic_model.onboard import CADENCE_S
    from mujoco_rover import campaigns, output, runner, scenario
    from mujoco_rover.faults import parse_fault_spec
    route = Path(campaigns.__file__).parent / "routes" / f"{a.route}.toml"
    for noise in a.noise:
        same = late = withdrawn = streamed = 0
        lags = []
        for spec in SPECS:
            s = scenario.load(route).replace(duration_s=DURATION_S, noise=noise, seed=SEED,
                                             faults=(parse_fault_spec(spec),))
            r = runner.run(s)
            d = output.diagnose(r)
            od = output.replay_onboard(r, close=False)
            emitted = {e["location"]: e for e in od.events if e["event"] == "finding"}
            t_end = float(r.t[-1])
            for f in d["diagnosis"]:
                if f["decided_s"] < t_end - CADENCE_S:
                    e = emitted.get(f["location"])
                    if e is None or e["decided_s"] != f["decided_s"]:
                        late += 1
                    else:
                        streamed += 1
                        lags.append(e["t_s"] - f["decided_s"])
            od.close()
            bad = output.stream_mismatch(od, d)
            same += bad is None
            withdrawn += len(od.withdrawn)
            print(f"{a.route} {noise:8s} {spec:26s} "
                  f"{'same' if bad is None else 'DIFFERS: ' + bad}; evaluations {od.evaluations}")
        print(f"{noise}: {same}/{len(SPECS)} verdicts equal; findings emitted while fed "
              f"{streamed}, not emitted by the end of their cadence {late}, withdrawn "
              f"{withdrawn}; emitted after decided_s by median "
              f"{statistics.median(lags) if lags else float('nan'):.2f} s, at most "
              f"{max(lags) if lags else float('nan'):.2f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
