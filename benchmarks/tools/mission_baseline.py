"""Issue 31's "today" figure: what a fault costs the mission when nothing responds to it.

    python benchmarks/tools/mission_baseline.py [--set validation|random] [--routes N]
        [--quick] [--twin-cost]

A small campaign (spec :func:`spec_text`) on held-out routes (``--set validation``, the
default: ``routes/validation-*``, three per family by default, validation seeds 3101-3103, which
no calibration, design or rule drives, 90 s runs; ``--set random``: ``routes/random-110`` to
``-119``, the detector's held-out random walks, 100 s runs), ``default`` sensors, noise seed
3131 (used by no other campaign), onset 40 s: per
route one fault-free run and the ten fault kinds of :data:`FAULTS` at their design sizes (one
location each), every run simulated and scored as a campaign worker does it
(:func:`mujoco_rover.pipeline.run_scenario`, :func:`mujoco_rover.campaign.score.score`) and
recorded in a campaign ledger, whose ``metrics.json``, ``runs.csv`` and ``report.md`` are
written into ``--out`` (a temporary folder by default).

Printed: per kind, the runs, the completion rate (and the fault-free runs' on the same routes),
the median after-fault cross-track RMS, and the median over routes of the ratio of it to the
same route's fault-free run over the same window (from the onset to the last waypoint: the
fault-free run evaluated as if the fault had come at 40 s), the share recovered and the median
time to recover; then the median of the per-kind ratios (the issue's "about 1.8x"), and the same
ratio against the fault-free run's whole-run RMS (what ``metrics.json`` alone gives).

Measured (``--set validation``: 18 routes, 198 runs, 4.7 CPU-min; ``--set random``: 10 routes,
110 runs): docs/campaigns.md, "Mission outcome".

``--twin-cost``: the CPU time of ``mujoco-rover run``'s fault-free twin
(:func:`mujoco_rover.pipeline.twin_reference`) against the faulty run's own simulation and
onboard FDI, on three routes; then ``mujoco-rover run paper-input-fault --no-plots`` (the
command ``mujoco-rover bench``'s shell row times) in this process with and without the twin. ``--quick``: one route, two kinds, 30 s runs, onset 15 s
(seconds).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROUTES = Path(__file__).resolve().parents[2] / "mujoco_rover" / "campaigns" / "routes"
FAMILIES = ("zigzag-tight", "uturn", "slalom", "spin", "sprint", "mixed")
SEED = 3131
ONSET_S, DURATION_S = 40.0, 90.0
#: The ten kinds, one location each, at the sizes of the issue's tables (docs/faults.md; the
#: offsets at the design size of docs/detection.md): (label, TOML fault table).
FAULTS: tuple[tuple[str, str], ...] = (
    ("input offset", 'location = "input.left"\nmagnitudes = [-1.0]'),
    ("input gain", 'location = "input.right"\nkind = "gain"\nmagnitudes = [0.7]'),
    ("input stuck", 'location = "input.left"\nkind = "stuck"'),
    ("sensor offset", 'location = "sensor.psi"\nmagnitudes = [0.2]'),
    ("sensor gain", 'location = "sensor.u"\nkind = "gain"\nmagnitudes = [0.8]'),
    ("sensor stuck", 'location = "sensor.psi"\nkind = "stuck"'),
    ("sensor dropout", 'location = "sensor.x"\nkind = "dropout"'),
    ("sensor noise", 'location = "sensor.r"\nkind = "noise"\nmagnitudes = [0.1]'),
    ("motor open", 'location = "motor.fl"\nkind = "open"'),
    ("motor weak", 'location = "motor.rr"\nkind = "gain"\nmagnitudes = [0.5]'),
)


#: ``--set random``'s routes (held out of the detector's calibration) and their run length, s.
RANDOM_ROUTES, RANDOM_DURATION_S = tuple(range(110, 120)), 100.0


def routes(per_family: int) -> list[str]:
    """``per_family`` held-out routes of each family (validation seeds 3101, 3102, ...)."""
    return [str(ROUTES / f"validation-{f}-{3101 + i}.toml")
            for i in range(per_family) for f in FAMILIES]


def random_routes() -> list[str]:
    return [str(ROUTES / f"random-{k}.toml") for k in RANDOM_ROUTES]


def spec_text(scenarios: list[str], faults=FAULTS, duration_s: float = DURATION_S,
              onset_s: float = ONSET_S) -> str:
    head = (f'name = "mission-baseline"\nscenarios = {scenarios!r}\nduration_s = {duration_s}\n'
            f'noise = ["default"]\nseeds = [{SEED}]\nnominal_runs = 1\n').replace("'", '"')
    return head + "".join(f"\n[[faults]]\n{body}\nonsets_s = [{onset_s}]\n" for _, body in faults)


def _kind(row: dict, faults) -> str | None:
    """The label of the row's fault (None fault-free): by location, then by order."""
    if row["location"] is None:
        return None
    opts = dict(row.get("fault_options") or ())
    for label, body in faults:
        lines = dict(ln.split(" = ", 1) for ln in body.splitlines())
        if lines["location"].strip('"') == row["location"] and \
                lines.get("kind", '"offset"').strip('"') == opts.get("kind", "offset"):
            return label
    return None


def run_campaign(text: str, folder: Path):
    """Every run of the spec, in this process, into a ledger in ``folder``; per run its mission
    record and, for a fault-free run, its after-onset RMS (the same window as its twins')."""
    import mujoco

    from mujoco_rover import mission
    from mujoco_rover.campaign.ledger import Ledger
    from mujoco_rover.campaign.score import score
    from mujoco_rover.campaign.spec import from_toml_text, scenario_for
    from mujoco_rover.pipeline import run_scenario
    from mujoco_rover.rovers import calibration_context
    campaign = from_toml_text(text, source="mission_baseline", base=ROUTES.parent)
    window = {}
    with Ledger.open_for(folder, campaign, mujoco_version=mujoco.__version__,
                         detectors=[]) as led:
        for r in campaign.runs:
            t0 = time.perf_counter()
            s = scenario_for(campaign, r)
            result, _ = run_scenario(s)
            with calibration_context(s.rover):
                sc = score(result)
            led.record(r, status="done", error=None, wall_s=time.perf_counter() - t0, score=sc)
            if r.location is None:     # the fault-free run over its twins' window
                onset = min(float(x.onset_s) for x in campaign.runs if x.onset_s is not None)
                block, _ = mission.evaluate(result.t, result.x[:, 3:5], result.waypoints,
                                            s.start, result.active_wp, result.reached_s,
                                            [onset])
                window[r.scenario] = block["cross_track_rms_after_fault_m"]
        rows = list(led.rows())
        from mujoco_rover.campaign.metrics import write_outputs
        metrics = write_outputs(rows, folder, spec=led.spec(), wall_s=None)
    opts = {r.run: r.fault_options for r in campaign.runs}
    for row in rows:
        row["fault_options"] = opts[row["run"]]
    return campaign, rows, window, metrics


def summarise(rows, window, faults=FAULTS) -> None:
    from mujoco_rover.campaign.outcome import missions
    ms = missions(rows)
    nominal = {r["scenario"]: ms[r["run"]] for r in rows if r["location"] is None}
    print(f"fault-free: {len(nominal)} runs, completed "
          f"{sum(m['completed'] for m in nominal.values())}/{len(nominal)}, cross-track RMS "
          f"median {statistics.median(m['cross_track_rms_m'] for m in nominal.values()):.3f} m")
    print(f"{'kind':15} runs  completed (fault-free)  after-fault RMS m  "
          f"x same window  x whole run  recovered  recover s")
    ratios, whole = [], []
    for label, _ in faults:
        g = [r for r in rows if _kind(r, faults) == label]
        if not g:
            continue
        after = [ms[r["run"]]["cross_track_rms_after_fault_m"] for r in g]
        rs = [a / window[r["scenario"]] for a, r in zip(after, g) if a is not None]
        rw = [a / nominal[r["scenario"]]["cross_track_rms_m"] for a, r in zip(after, g)
              if a is not None]
        done = sum(ms[r["run"]]["completed"] for r in g)
        twins = sum(nominal[r["scenario"]]["completed"] for r in g)
        rec = [ms[r["run"]]["recovered_s"] for r in g]
        times = [v - r["onset_s"] for v, r in zip(rec, g) if v is not None]
        med = lambda x: statistics.median(x) if x else float("nan")     # noqa: E731
        ratios.append(med(rs))
        whole.append(med(rw))
        print(f"{label:15} {len(g):4}  {done:4}/{len(g):<4} ({twins:3})        "
              f"{med([a for a in after if a is not None]):8.3f}         {med(rs):6.2f}x     "
              f"{med(rw):6.2f}x    {sum(v is not None for v in rec):3}/{len(g):<3}  "
              f"{med(times):7.2f}")
    print(f"median over {len(ratios)} kinds: after-fault RMS / fault-free same window "
          f"{float(np.median(ratios)):.2f}x (whole-run fault-free RMS: "
          f"{float(np.median(whole)):.2f}x)")


def twin_cost(scenarios: list[str]) -> None:
    from mujoco_rover import scenario as sc_mod
    from mujoco_rover.faults import parse_fault_spec
    from mujoco_rover.pipeline import run_scenario, twin_reference
    for path in scenarios:
        s = sc_mod.load(path).replace(noise="default", seed=SEED,
                                      faults=(parse_fault_spec(f"input.left=-1@{ONSET_S:g}"),))
        t0 = time.process_time()
        run_scenario(s)
        t1 = time.process_time()
        twin_reference(s)
        t2 = time.process_time()
        print(f"{Path(path).stem}: faulty run (physics + onboard FDI) {t1 - t0:.2f} s CPU, "
              f"fault-free twin {t2 - t1:.2f} s CPU ({(t2 - t1) / (t1 - t0):.2f}x)")
    # what `mujoco-rover bench`'s shell row runs, in this process, with and without the twin
    from mujoco_rover import pipeline
    from mujoco_rover.cli import main as cli_main
    real = pipeline.twin_reference
    cpu = {True: [], False: []}
    with tempfile.TemporaryDirectory() as tmp:
        argv = ["run", "paper-input-fault", "--no-plots", "--quiet", "--out", f"{tmp}/run"]
        import contextlib
        import io
        with contextlib.redirect_stdout(io.StringIO()):  # the run's own line, four times
            cli_main(argv)                               # warm: imports, model, calibration
            try:
                for _ in range(1 if len(scenarios) == 1 else 3):
                    for twin in (True, False):
                        pipeline.twin_reference = real if twin else (lambda *a, **k: None)
                        t0 = time.process_time()
                        cli_main(argv)
                        cpu[twin].append(time.process_time() - t0)
            finally:
                pipeline.twin_reference = real
    w, wo = statistics.median(cpu[True]), statistics.median(cpu[False])
    print(f"mujoco-rover run paper-input-fault --no-plots: {w:.2f} s CPU with the twin, "
          f"{wo:.2f} s without ({w / wo:.2f}x; median of {len(cpu[True])})")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--set", choices=("validation", "random"), default="validation",
                    help="the held-out routes: validation-* (default) or random-110 to -119")
    ap.add_argument("--routes", type=int, default=3, metavar="N",
                    help="validation routes per family, 1-5 (default 3: 18 routes, 198 runs)")
    ap.add_argument("--out", type=Path, help="the campaign folder (default: a temporary one)")
    ap.add_argument("--quick", action="store_true", help="one route, two kinds, 30 s runs")
    ap.add_argument("--twin-cost", action="store_true",
                    help="time mujoco-rover run's fault-free twin on three routes instead")
    a = ap.parse_args(argv)
    if not 1 <= a.routes <= 5:
        ap.error(f"--routes must be 1-5 (validation seeds 3101-3105), got {a.routes}")
    if a.twin_cost:
        twin_cost(routes(1)[:1 if a.quick else 3])
        return 0
    scen = routes(a.routes) if a.set == "validation" else random_routes()
    faults, onset = FAULTS, ONSET_S
    dur = DURATION_S if a.set == "validation" else RANDOM_DURATION_S
    if a.quick:
        scen, faults, dur, onset = scen[2:3], FAULTS[:1] + FAULTS[6:7], 30.0, 15.0
    text = spec_text(scen, faults, dur, onset)
    print(f"routes: {len(scen)} held-out ({', '.join(Path(s).stem for s in scen[:3])}"
          f"{', ...' if len(scen) > 3 else ''}), default noise, seed {SEED}, {dur:g} s runs, "
          f"onset {onset:g} s, {len(faults)} kinds")
    with tempfile.TemporaryDirectory() as tmp:
        folder = a.out if a.out is not None else Path(tmp) / "campaign"
        folder.mkdir(parents=True, exist_ok=True)
        t0 = time.process_time()
        _, rows, window, _ = run_campaign(text, folder)
        print(f"{len(rows)} runs in {time.process_time() - t0:.0f} s CPU; campaign folder "
              f"{folder if a.out is not None else '(temporary)'}")
        summarise(rows, window, faults)
    return 0


if __name__ == "__main__":
    sys.exit(main())
