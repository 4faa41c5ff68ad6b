"""The three detectors side by side on every fault location (docs/detectors.md, "The three methods").

    python benchmarks/method_comparison.py

The serpentine (paper-nominal) and the lawnmower (lawnmower-nominal), ideal sensors, 60 s, one
fault at 30 s per run: every location at minus and plus its design size (``tests/test_fdi.py``'s
``DESIGN``). Each run is scored once (``campaign.score.score``) and each method's verdict
printed: the isolated location with its size and onset, "not isolated" with the candidates, or
"none" (no alarm). 32 runs, about a minute on one core.
"""

from __future__ import annotations

from mujoco_rover import runner, scenario
from mujoco_rover.campaign.score import score
from mujoco_rover.faults import LOCATIONS, FaultSpec

DESIGN = {"input.left": 1.0, "input.right": 1.0, "sensor.u": 0.2, "sensor.v": 0.2,
          "sensor.r": 0.1, "sensor.x": 1.0, "sensor.y": 1.0, "sensor.psi": 0.2}
ONSET, DURATION = 30.0, 60.0


def verdict(d: dict) -> str:
    if d["diagnosis"]:
        return "; ".join(f"{f['location']} {f['magnitude']:+.3f} @ {f['onset_s']:.2f} s"
                         for f in d["diagnosis"])
    if d["alarm"]["raised"]:
        return "not isolated (" + ", ".join(d["isolation"]["candidates"]) + ")"
    return "none"


def main() -> None:
    for pattern in ("paper-nominal", "lawnmower-nominal"):
        base = scenario.bundled(pattern).replace(duration_s=DURATION)
        for loc in LOCATIONS:
            for sign in (-1.0, 1.0):
                mag = sign * DESIGN[loc]
                sc = score(runner.run(base.replace(faults=(FaultSpec(loc, mag, ONSET),))))
                cells = " | ".join(f"{m}: {verdict(d)}" for m, d in sc["diagnoses"].items())
                print(f"{pattern:18s} {loc:11s} {mag:+5.2f} | {cells}", flush=True)


if __name__ == "__main__":
    main()
