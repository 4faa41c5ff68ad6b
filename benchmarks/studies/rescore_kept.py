"""Score a campaign kept with ``--keep-runs`` again, with the calibration shipped now.

    python benchmarks/studies/rescore_kept.py SRC DST [--part I/N]
    python benchmarks/studies/rescore_kept.py SRC --check
    python benchmarks/studies/rescore_kept.py --run SPEC SRC [--reverse]

``--run SPEC SRC``: run the campaign ``SPEC`` one run after another in this process into
``SRC`` (resuming a ledger there), keeping each run's folder without its figures (the campaign
engine's ``keep_plots=False``; ``mujoco-rover campaign --keep-runs`` draws every figure, which
on a loaded machine took longer than the run itself).

A run's residual columns depend on the onboard model's fit, not on the detector's design
(thresholds, normalisation): so a campaign simulated while a rover's detector was being
redesigned on the same fit can be judged with the new design without simulating it again.
``SRC`` is the campaign folder (``campaign.sqlite`` and ``runs/run-NNNNN/``); ``DST`` gets a copy
of its ledger (runs added to SRC since a first call are copied in) in which each run's
``score``, unless it was scored with the design shipped now already (its thresholds), holds what
:func:`mujoco_rover.campaign.score.score_run_folder` gives for the kept folder (the run's rover's
shipped calibration: thresholds, normalisation, envelope), the other keys of the score kept.
Then ``python benchmarks/tools/detector_campaigns.py DST`` reads it like any campaign.

``--check``: before anything is written, score the first kept run and require that it equals
the ledger's own score (run it while the calibration the campaign ran with is still the shipped
one: it tests that scoring the folder is scoring the run, as ``tests/test_detect.py`` does).

Used for the 4WD3's held-out campaigns (docs/model.md, "The 4WD3's fit"): they were simulated
beside the 4WD3's detector redesign on a loaded machine, and scored with the design once it was
written. ``mujoco-rover campaign SPEC`` with the design shipped gives the same ledger scores.
"""

from __future__ import annotations

import argparse
import json
import sqlite3
import sys
from pathlib import Path

from mujoco_rover.campaign.ledger import LEDGER_NAME, Ledger
from analytic_model import calibration
from mujoco_rover.campaign.score import run_folder_rover, score_run_folder
from mujoco_rover.rovers import calibration_context


def run_kept(spec: Path, folder: Path, reverse: bool = False) -> int:
    """Every run of the campaign ``spec`` not yet in ``folder``'s ledger, in this process, each
    kept in ``folder/runs/run-NNNNN/`` without its figures. Each run is claimed first by an
    exclusive file in ``folder/claims/`` and skipped if another process claimed it, so several
    processes (``reverse``: from the last run) can share one campaign."""
    import os
    import time

    import mujoco

    from analytic_model.detect import METHODS
    from mujoco_rover.campaign.execute import RUNS_FOLDER, Task, run_task
    from mujoco_rover.campaign.spec import load as load_spec, scenario_for
    campaign = load_spec(spec)
    (folder / "claims").mkdir(parents=True, exist_ok=True)
    keep = str((folder / RUNS_FOLDER).absolute())
    t0 = time.process_time()
    with Ledger.open_for(folder, campaign, mujoco_version=mujoco.__version__,
                         detectors=list(METHODS)) as led:     # as `mujoco-rover campaign`'s
        for r in (campaign.runs[::-1] if reverse else campaign.runs):
            if r.run in led.finished():
                continue
            try:
                os.close(os.open(folder / "claims" / f"run-{r.run}", os.O_CREAT | os.O_EXCL))
            except FileExistsError:
                continue
            o = run_task(Task(r, scenario_for(campaign, r), keep_dir=keep, keep_plots=False))
            led.record(r, status=o["status"], error=o["error"], wall_s=o["wall_s"],
                       score=o["score"])
            print(f"run {r.run} {o['status']} ({o['wall_s']:.0f} s wall, "
                  f"{time.process_time() - t0:.0f} s CPU in all)", flush=True)
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("src", type=Path)
    ap.add_argument("dst", type=Path, nargs="?")
    ap.add_argument("--run", metavar="SPEC", help="run the campaign SPEC into SRC first (kept "
                    "folders without figures), then stop")
    ap.add_argument("--reverse", action="store_true",
                    help="with --run: from the last run (a second process on the same campaign)")
    ap.add_argument("--part", type=lambda v: tuple(int(x) for x in v.split("/")), default=(0, 1),
                    metavar="I/N", help="rescore only the runs whose index is I modulo N (for "
                    "several processes on one DST)")
    ap.add_argument("--check", action="store_true",
                    help="only check that the first kept run's folder score equals the ledger's")
    a = ap.parse_args(argv)
    if a.run:
        return run_kept(Path(a.run), a.src, a.reverse)
    if not (a.src / LEDGER_NAME).is_file():
        print(f"rescore_kept: no {LEDGER_NAME} in {a.src}", file=sys.stderr)
        return 2
    with Ledger.open_existing(a.src) as led:
        rows = [r for r in led.rows() if r["status"] == "done"]
    if not rows:
        print(f"rescore_kept: no finished run in {a.src}", file=sys.stderr)
        return 2
    if a.check:
        r = rows[0]
        got = score_run_folder(a.src / "runs" / f"run-{r['run']:05d}")
        got = json.loads(json.dumps(got))
        # the verdicts exactly; the CUSUM peaks to the CSV's 10 significant digits
        same = all(got[k] == r["score"][k] for k in got if k != "peaks") and all(
            abs(v - r["score"]["peaks"][n][q]) <= 1e-8 * max(1.0, abs(v))
            for n, e in got["peaks"].items() for q, v in e.items() if v is not None)
        print(f"run {r['run']}: folder score {'equals' if same else 'DIFFERS FROM'} the ledger's")
        return 0 if same else 1
    if a.dst is None:
        ap.error("give DST (or --check)")
    a.dst.mkdir(parents=True, exist_ok=True)
    part, nparts = a.part
    if not (a.dst / LEDGER_NAME).is_file():
        src = sqlite3.connect(str(a.src / LEDGER_NAME))
        dst = sqlite3.connect(str(a.dst / LEDGER_NAME))
        src.backup(dst)                 # a consistent copy (the source is in WAL mode)
        src.close()
    else:                               # runs finished in SRC since: copied as they are
        dst = sqlite3.connect(str(a.dst / LEDGER_NAME), timeout=60.0)
        dst.execute("ATTACH DATABASE ? AS s", (str(a.src / LEDGER_NAME),))
        dst.execute("INSERT OR IGNORE INTO runs SELECT * FROM s.runs")
        dst.commit()
        dst.execute("DETACH DATABASE s")
    with Ledger.open_existing(a.dst) as led:
        rows = [r for r in led.rows() if r["status"] == "done" and r["run"] % nparts == part]
    n = 0
    for r in rows:
        score = dict(r["score"] or {})
        folder = a.src / "runs" / f"run-{r['run']:05d}"
        with calibration_context(run_folder_rover(folder)):
            design, _ = calibration.detector_design(r["noise"])
        if score.get("thresholds") == {k: float(v) for k, v in design.items()}:
            continue                    # already scored with the design shipped now
        score.update(json.loads(json.dumps(score_run_folder(folder), allow_nan=False)))
        dst.execute("UPDATE runs SET score = ? WHERE run = ?",
                    (json.dumps(score, allow_nan=False, sort_keys=True), r["run"]))
        dst.commit()
        n += 1
    dst.close()
    print(f"rescored {n} of {len(rows)} runs of {a.src} (part {part}/{nparts}) into "
          f"{a.dst / LEDGER_NAME}; the others were scored with the shipped design already")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
