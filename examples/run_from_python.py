"""Build a scenario in Python, run it, write its folder and read the diagnosis back.

    python examples/run_from_python.py [OUT_DIR]      (default: runs/example-python)

A square route with a +0.5 m fault on the Y-position sensor at 25 s, default sensor noise.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from mujoco_rover import output, runner
from mujoco_rover.faults import FaultSpec
from mujoco_rover.scenario import Scenario


def main(out: Path) -> dict:
    scenario = Scenario(
        name="example-python",
        duration_s=50.0,
        noise="default",
        seed=7,
        waypoints=((10.0, 0.0), (10.0, 10.0), (0.0, 10.0), (0.0, 0.0)),
        faults=(FaultSpec("sensor.y", 0.5, 25.0),),
    )
    result = runner.run(scenario)                  # MuJoCo plant + onboard FDI
    with output.staged_folder(out) as tmp:         # written whole, or not at all
        output.write_run(result, tmp, plots=False)
    diagnosis = json.loads((out / "diagnosis.json").read_text())
    alarm = diagnosis["alarm"]
    print(f"alarm: {alarm['first_s']} s" if alarm["raised"] else "alarm: none")
    for f in diagnosis["diagnosis"]:
        print(f"diagnosed {f['location']} {f['magnitude']:+.3f} from {f['onset_s']:.2f} s "
              f"(residual {f['residual']})")
    if alarm["raised"] and not diagnosis["diagnosis"]:
        print("not isolated; candidates:", ", ".join(diagnosis["isolation"]["candidates"]))
    return diagnosis


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("runs/example-python"))
