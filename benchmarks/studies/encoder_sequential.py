"""The combined detector's isolation before and after the encoders' sequential tests, per preset
and fault size, from two campaign folders of one spec.

    mujoco-rover campaign held-out-faults --workers 1 --out runs/hof-after
    (the same with the checkout before the tests, --out runs/hof-before)
    python benchmarks/studies/encoder_sequential.py runs/hof-before runs/hof-after

A study (not maintained, no tests). Per folder, preset and size class (design size: |magnitude|
at least the issue-21 design size of its location; small: below it; drivetrain faults, whose
sizes have no such class, in one group), from ``runs.csv``: the runs whose combined finding names
the injected location ("right", location only: the campaign's report also checks the onset and
size tolerances), name another ("wrong"), or none ("none": not isolated, a motor or wheel among
the candidates is not told here), and the median and 95th percentile of
``combined.isolation_delay_s`` over the runs named right.

It showed (docs/detection.md, "Motors and wheels: the encoders") that the sequential tests cut
the combined detector's isolation delay from the 20 s encoder window to the residuals' own size
window (about 9 s) with ideal and ``default`` sensors, while with ``field`` sensors most tests
stay undecided to the 20 s cap (the blocks' spread before the onset is several times the ideal
one's), so the delay there stays about 20 s.
"""

from __future__ import annotations

import csv
import statistics
import sys
from collections import defaultdict
from pathlib import Path

#: Design sizes (issue 21) per location: |magnitude| at or above is "design".
DESIGN = {"input.left": 1.0, "input.right": 1.0, "sensor.u": 0.2, "sensor.v": 0.2,
          "sensor.r": 0.1, "sensor.x": 1.0, "sensor.y": 1.0, "sensor.psi": 0.2}


def size_class(loc: str, mag: str) -> str:
    if loc in DESIGN:
        return "design" if abs(float(mag)) >= DESIGN[loc] - 1e-9 else "small"
    return "drivetrain" if loc else "fault-free"


def summarise(folder: Path) -> dict:
    out = defaultdict(lambda: {"runs": 0, "right": 0, "wrong": 0, "none": 0, "delay": []})
    with open(folder / "runs.csv", newline="") as fh:
        for row in csv.DictReader(fh):
            if row["status"] != "done" or not row["location"]:
                continue
            g = out[(row["noise"], size_class(row["location"], row["magnitude"]))]
            g["runs"] += 1
            found = row["combined.diagnosed"]
            if not found:
                g["none"] += 1
            elif found == row["location"]:
                g["right"] += 1
                if row["combined.isolation_delay_s"]:
                    g["delay"].append(float(row["combined.isolation_delay_s"]))
            else:
                g["wrong"] += 1
    return out


def p95(x: list[float]) -> float:
    x = sorted(x)
    return x[min(len(x) - 1, int(round(0.95 * (len(x) - 1))))]


def main(argv=None) -> int:
    folders = [Path(a) for a in (argv if argv is not None else sys.argv[1:])]
    if not folders:
        print("usage: encoder_sequential.py CAMPAIGN_DIR [CAMPAIGN_DIR ...]", file=sys.stderr)
        return 2
    for f in folders:
        if not (f / "runs.csv").is_file():
            print(f"no runs.csv in {f}", file=sys.stderr)
            return 2
    print(f"{'folder':32s} {'preset':8s} {'sizes':10s} {'runs':>4s} {'right':>5s} {'wrong':>5s} "
          f"{'none':>4s} {'delay median':>12s} {'delay p95':>9s}")
    for f in folders:
        for (noise, cls), g in sorted(summarise(f).items()):
            d = g["delay"]
            med = f"{statistics.median(d):.2f}" if d else "-"
            q = f"{p95(d):.2f}" if d else "-"
            print(f"{f.name[:32]:32s} {noise:8s} {cls:10s} {g['runs']:4d} {g['right']:5d} "
                  f"{g['wrong']:5d} {g['none']:4d} {med:>12s} {q:>9s}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
