"""How far the detector design regenerated with the code as it is lies from the shipped one.

    python benchmarks/studies/design_regeneration.py [--presets none,default,field] [--workers 1]

Per sensor preset, the Jackal's detector design run afresh from its bundled nominal campaigns on
the shipped parameters (:func:`mujoco_rover.calibrate.design_preset`, what ``python -m pytest -m
calibration``'s regeneration test calls) into a temporary folder, and each threshold beside the
shipped one in ``analytic_model/calibration.json`` (relative difference; the test allows 1e-6),
and whether the check campaign's false alarms are the shipped ones. Nothing is written to the
shipped file. About 2 (``none``) to 8 (``default``, ``field``) minutes of wall time a preset on
the shared 2-core machine with one worker.

What it showed (issue 33's step-mean first guess, docs/genisa.md "The first guess"): with the
step-mean guess the ``none`` design's ``r_u.left`` threshold is 2.1 % lower than shipped
(52.118 against 53.224), ``default``'s ``r_u.right`` 2.4e-6 higher, and ``field``'s
``r_u.left`` / ``r_u.right`` 0.49 % lower / 0.05 % higher, its ``r_y.x`` and ``r_y.psi``
11.5 % and 14 % higher; every other threshold and every check campaign's false alarms are the
shipped ones. The same regeneration with the midpoint guess (the code before the step-mean
guess) reproduced ``none`` and ``default`` exactly and ``field`` with the same ``r_y.x`` and
``r_y.psi`` and ``r_u.left`` 0.39 % lower: ``field``'s shipped design was already not what the
code regenerates, for reasons other than GENISA's guess. Decided: the designs are not rewritten
here (a redesign is its own change); the difference is reported.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path


def main(argv=None) -> int:
    from analytic_model import calibration
    from mujoco_rover import calibrate
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--presets", default="none,default,field")
    ap.add_argument("--workers", type=int, default=1)
    a = ap.parse_args(argv)
    presets = [x for x in a.presets.split(",") if x]
    unknown = [x for x in presets if x not in calibrate.DETECTOR_CAMPAIGNS]
    if unknown:
        ap.error(f"unknown preset {unknown[0]!r}; known: "
                 f"{', '.join(sorted(calibrate.DETECTOR_CAMPAIGNS))}")
    if a.workers < 1:
        ap.error("--workers must be at least 1")
    shipped = calibration.load_document()["detector"]
    for preset in presets:
        with tempfile.TemporaryDirectory() as d:
            design = calibrate.design_preset(preset, calibration.default_params(), a.workers,
                                             Path(d), shipped["budget_per_hour"])
        want = shipped["presets"][preset]
        print(f"== {preset}")
        for key, value in want["thresholds"].items():
            got = design["thresholds"][key]
            print(f"  {key}: {got:.6f} (shipped {value:.6f}, {(got - value) / value:+.2e})")
        same = design["check"] == want["check"]
        print(f"  check campaign {want['check']['campaign']}: "
              f"{design['check'].get('alarmed_runs')} of {design['check'].get('runs')} runs "
              f"alarmed ({'as shipped' if same else 'shipped: ' + str(want['check'])})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
