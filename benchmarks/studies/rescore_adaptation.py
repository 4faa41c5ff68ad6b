"""Re-run the adaptation on a kept campaign's runs and score them, with variants: how a change
of analytic_model/adapt.py, or of the detector's warm-up, moves a campaign's false alarms
without simulating it again (docs/conditions.md, "Adapting to the conditions").

    python benchmarks/studies/rescore_adaptation.py DIR [--warmup S] [--no-noise-level]

``DIR`` is a campaign folder kept with ``mujoco-rover campaign SPEC --keep-runs --out DIR``.
For each kept run the onboard FDI's raw residuals are formed again from its ``timeseries.csv``
(the measurements, voltages, accelerometer, encoders and currents, 10 significant digits:
:func:`analytic_model.batch.fdi_columns` with the adaptation's target filter; cached beside the
run as ``raw-adapt.pkl``), the adaptation is run over them
(:func:`analytic_model.adapt.adapt_columns`, with :func:`mujoco_rover.onboard_inputs.adapt_settings`,
or without the noise level's floors: ``--no-noise-level``) and the ``combined`` detector scores
them (:func:`mujoco_rover.campaign.score.score_columns`), the detector's warm-up set to
``--warmup`` seconds (default: the shipped :data:`analytic_model.evaluation.WARMUP_S`). It
prints each run's first alarm beside the one the campaign recorded, the first residuals to fire,
and the count of runs that alarmed before their fault's onset (every alarm of a fault-free run).
With the code the campaign ran and no variant, the alarms are the campaign's (checked on
``adaptation-dev``: 12 of 48 either way).

What it showed (``adaptation-dev`` kept, final code): 12 of 48 alarm; 13 without the noise
level's floors; 12 with the detector's warm-up at 10 s (the noise level then known from the
start of detection: the rough-ground runs alarm at 11.6 to 14.8 s instead of 5.7 to 6.7 s).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pickle
import sys
import types
from pathlib import Path

import numpy as np

Y_COLUMNS = ("y.u", "y.v", "y.r", "y.x", "y.y", "y.psi")


def raw_columns(folder: Path) -> dict:
    """The run's log and its raw (unadapted) onboard FDI columns, cached in the folder."""
    cache = folder / "raw-adapt.pkl"
    if cache.is_file():
        with cache.open("rb") as f:
            return pickle.load(f)
    from analytic_model import batch, calibration
    from mujoco_rover.folders import read_run
    from mujoco_rover.onboard_inputs import target_filter
    run = read_run(folder)
    c, s = run.columns, run.summary
    t = c["t"]
    dt = float(t[1] - t[0])
    noise = s["scenario"]["noise"]
    stack = (lambda names: np.column_stack([c[n] for n in names])  # noqa: E731
             if all(n in c for n in names) else None)
    Y, U = stack(Y_COLUMNS), stack(("u.left", "u.right"))
    acc = stack(("y.ax", "y.ay"))
    lim = float(s["rover"]["voltage_limit_v"])
    cols, _ = batch.fdi_columns(calibration.default_params(), dt, Y, U, u_limits=(-lim, lim),
                                accel=acc, target_filter=target_filter(noise, dt, True),
                                wheel_speed=stack(("y.w_fl", "y.w_fr", "y.w_rl", "y.w_rr")),
                                current=stack(("y.i_fl", "y.i_fr", "y.i_rl", "y.i_rr")))
    d = {"cols": cols, "Y": Y, "U": U, "acc": acc, "t": t, "dt": dt, "noise": noise,
         "lim": lim,
         "rover": (s.get("rover") or {}).get("name", "jackal")}
    with cache.open("wb") as f:
        pickle.dump(d, f)
    return d


def score(folder: Path, noise_level: bool = True) -> tuple:
    from analytic_model import adapt, calibration
    from analytic_model.detect import METHODS
    from analytic_model.evaluation import RESIDUALS
    from mujoco_rover.campaign.score import score_columns
    from mujoco_rover.onboard_inputs import adapt_settings, read_run_folder
    from mujoco_rover.rovers import calibration_context
    d = raw_columns(folder)
    # adapt_settings reads the scenario's rover and sensor preset only
    sc = types.SimpleNamespace(rover=d["rover"], noise=d["noise"])
    with calibration_context(d["rover"]):
        st = adapt_settings(sc)
        if not noise_level:
            st = dataclasses.replace(st, noise_floor=(0.0, 0.0, 0.0, 0.0))
        cols = adapt.adapt_columns(calibration.default_params(), d["dt"], d["Y"], d["U"],
                                   d["acc"], d["cols"], st, u_limit=d["lim"])
        # the detector's inputs besides the residuals, and the onsets, as a kept run is scored
        _, t, extra, onsets = read_run_folder(folder)
        out = score_columns({n: cols[n] for n in RESIDUALS}, t, extra=extra, onsets=onsets,
                            detectors={"combined": METHODS["combined"]})
    recorded = json.loads((folder / "diagnosis.json").read_text())["alarm"]["first_s"]
    dg = out["diagnoses"]["combined"]
    fired = sorted(((k, v["fired_s"]) for k, v in dg["residuals"].items()
                    if v.get("fired_s") is not None), key=lambda x: x[1])[:3]
    return dg["alarm"]["first_s"], fired, onsets, recorded


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", type=Path, help="a campaign folder kept with --keep-runs")
    ap.add_argument("--warmup", type=float, default=None, help="the detector's warm-up, s")
    ap.add_argument("--no-noise-level", action="store_true",
                    help="the adaptation without the noise level's floors")
    a = ap.parse_args(argv)
    runs = sorted((a.folder / "runs").glob("run-*"))
    if not runs:
        print(f"rescore_adaptation: no kept runs in {a.folder}/runs", file=sys.stderr)
        return 2
    from analytic_model import evaluation
    if a.warmup is not None:
        evaluation.WARMUP_S = float(a.warmup)
    early = 0
    for f in runs:
        alarm, fired, onsets, recorded = score(f, noise_level=not a.no_noise_level)
        early += alarm is not None and (not onsets or alarm < min(onsets))
        print(f"{f.name}: alarm {alarm} (campaign: {recorded}); first {fired}", flush=True)
    print(f"{early} of {len(runs)} runs alarmed before their onset (or without a fault)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
