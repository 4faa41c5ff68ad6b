"""forward, inverse, combined, pca and isolation-forest on the same held-out runs (issue 32).

Runs three campaigns with ``mujoco-rover campaign`` (``--workers`` local workers; default 1) in
OUT (default ``runs/datadriven-comparison``), each resumable (the training one with
``--keep-runs``, so that both scored campaigns read its runs instead of simulating them
again), then prints one Markdown table
per scored campaign (docs/dataset.md):

``train``
    The training set of the data-driven detectors: fault-free runs only, flat ground, nominal
    payload, ``default`` sensors, on the detector-design routes of ``calibration-default``
    (``paper-nominal``, ``lawnmower-nominal``, ``random-31`` ... ``random-40``), seeds 1 and 2,
    100 s. Disjoint from the scored runs (other routes, other seeds); the campaign refuses an
    overlap anyway.
``flat``
    Held out, flat ground, nominal payload: ``held-out-faults``' first two routes
    (``random-114``, ``random-115``), 55 s, ``default`` sensors, seed 501, its 32 faults per
    route (eight locations, two sizes, both signs, onset 33 s) and six fault-free runs per route
    (for the false alarms).
``conditions``
    Held-out conditions: ``conditions-held-out``'s first route (``random-118``), 60 s,
    ``default`` sensors, seed 602, its eight condition sets (payload 15 and 40 %, friction 0.45
    and 0.75, slopes of 3 and 6 degrees, rough ground, a 92 % battery), per set three fault-free
    runs and its eight locations at the positive size (onset 40 s).

    python benchmarks/tools/datadriven_comparison.py --out runs/datadriven-comparison --workers 1

Each table row: detection rate, false alarms per fault-free hour (with the count), isolation
accuracy (the one finding is the injected location), median detection and isolation delays.
Rates carry 95 % Wilson intervals (:func:`wilson`), the false-alarm rate a 95 % Poisson
interval on the count (:func:`poisson_interval`): these campaigns are small.

``--quick``: a training campaign of two 20 s fault-free runs and a scored one of one fault-free
and two faulty 20 s runs, in a temporary folder; prints the same table (a few tens of seconds).
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
from pathlib import Path

ROUTES = Path(__file__).resolve().parents[2] / "mujoco_rover" / "campaigns" / "routes"
METHODS = ("forward", "inverse", "combined", "pca", "isolation-forest")


def _routes(*names: str) -> str:
    return json.dumps([str(ROUTES / f"{n}.toml") if n.startswith("random") else n for n in names])


TRAIN_SPEC = f"""
name = "datadriven-train"
scenarios = {_routes("paper-nominal", "lawnmower-nominal", *[f"random-{i}" for i in range(31, 41)])}
duration_s = 100.0
noise = ["default"]
seeds = [1, 2]
nominal_runs = 1
"""

_FAULTS = {"input.left": (1.0, 0.35), "input.right": (1.0, 0.35), "sensor.u": (0.2, 0.05),
           "sensor.v": (0.2, 0.05), "sensor.r": (0.1, 0.03), "sensor.x": (1.0, 0.3),
           "sensor.y": (1.0, 0.3), "sensor.psi": (0.2, 0.05)}
_COND_FAULTS = {"input.left": 1.0, "input.right": 1.0, "sensor.u": 0.2, "sensor.v": 0.2,
                "sensor.r": 0.1, "sensor.x": 1.0, "sensor.y": 1.0, "sensor.psi": 0.2}

FLAT_SPEC = f"""
name = "datadriven-flat"
scenarios = {_routes("random-114", "random-115")}
duration_s = 55.0
noise = ["default"]
seeds = [501]
nominal_runs = 6
""" + "".join(f"""
[[faults]]
location = "{loc}"
magnitudes = [{-a}, {a}, {-b}, {b}]
onsets_s = [33.0]
""" for loc, (a, b) in _FAULTS.items())

CONDITIONS_SPEC = f"""
name = "datadriven-conditions"
scenarios = {_routes("random-118")}
duration_s = 60.0
noise = ["default"]
seeds = [602]
nominal_runs = 3
conditions = [
  {{ name = "payload-15", payload_kg = 2.48, payload_offset_m = [0.04, 0.02, 0.07] }},
  {{ name = "payload-40", payload_kg = 6.61, payload_offset_m = [0.04, 0.02, 0.07] }},
  {{ name = "friction-0.45", friction = 0.45 }},
  {{ name = "friction-0.75", friction = 0.75 }},
  {{ name = "slope-3", slope_deg = 3.0, slope_azimuth_deg = 45.0 }},
  {{ name = "slope-6", slope_deg = 6.0, slope_azimuth_deg = 200.0 }},
  {{ name = "rough-2cm", terrain = "rough", roughness_m = 0.02, terrain_wavelength_m = 2.0, terrain_seed = 5 }},
  {{ name = "battery-92", battery_v = 11.0, battery_internal_ohm = 0.015 }},
]
""" + "".join(f"""
[[faults]]
location = "{loc}"
magnitudes = [{a}]
onsets_s = [40.0]
""" for loc, a in _COND_FAULTS.items())

QUICK_TRAIN = f"""
name = "quick-train"
scenarios = {_routes("random-31")}
duration_s = 20.0
noise = ["default"]
seeds = [1, 2]
nominal_runs = 1
"""
QUICK_SCORED = f"""
name = "quick-scored"
scenarios = {_routes("random-114")}
duration_s = 20.0
noise = ["default"]
seeds = [501]
nominal_runs = 1
[[faults]]
location = "sensor.x"
magnitudes = [1.0]
onsets_s = [12.0]
[[faults]]
location = "input.left"
magnitudes = [1.0]
onsets_s = [12.0]
"""


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """The Wilson score interval of ``k`` successes in ``n`` (95 % by default)."""
    if n == 0:
        return (math.nan, math.nan)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, c - h), min(1.0, c + h))


def poisson_interval(k: int, conf: float = 0.95) -> tuple[float, float]:
    """The exact (Garwood) interval of a Poisson count ``k``, from the chi-squared quantiles
    (:func:`analytic_model.design.chi2_quantile`, Wilson-Hilferty)."""
    from analytic_model.design import chi2_quantile
    a = 1 - conf
    lo = 0.0 if k == 0 else chi2_quantile(a / 2, 2 * k) / 2
    return lo, chi2_quantile(1 - a / 2, 2 * k + 2) / 2


def _campaign(spec: Path, out: Path, workers: int, train: Path | None = None,
              keep: bool = False) -> None:
    argv = [sys.executable, "-m", "mujoco_rover", "campaign", str(spec), "--out", str(out),
            "--workers", str(workers)] + (["--keep-runs"] if keep else [])
    if train is not None:
        argv += ["--train", str(train)]
    p = subprocess.run(argv, capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"{' '.join(argv)} failed ({p.returncode}): {p.stderr.strip()}")
    print(p.stdout.strip().splitlines()[-2] if p.stdout.strip() else "", file=sys.stderr)


def _pct(x: float) -> str:
    return f"{100 * x:.0f}"


def table(folder: Path, title: str) -> list[str]:
    """The comparison table of one scored campaign folder (from its ledger: nothing simulated)."""
    from mujoco_rover.campaign.ledger import Ledger
    from mujoco_rover.campaign.metrics import group_metrics
    from mujoco_rover.campaign.outcome import correct, detected, n_alarms
    with Ledger.open_existing(folder) as led:
        rows = [r for r in led.rows() if r["status"] == "done" and r["score"]]
    faulty = [r for r in rows if r["location"] is not None]
    nominal = [r for r in rows if r["location"] is None]
    hours = sum(float(r["duration_s"]) for r in nominal) / 3600.0
    lines = [f"{title}: {len(faulty)} faulty runs, {len(nominal)} fault-free runs "
             f"({hours:.2f} h)", "",
             "| method | detection rate % [95 % CI] | false alarms / h [95 % CI] (alarms) | "
             "isolation accuracy % [95 % CI] | detection delay s (median) | "
             "isolation delay s (median) |",
             "| --- | --- | --- | --- | --- | --- |"]
    for m in METHODS:
        if not rows or m not in rows[0]["score"]["diagnoses"]:
            continue
        g = group_metrics(rows, m)
        d = lambda r: r["score"]["diagnoses"][m]        # noqa: E731
        kd = sum(detected(r, d(r)) for r in faulty)
        kc = sum(correct(r, d(r)) for r in faulty)
        fa = sum(n_alarms(d(r)) for r in nominal)
        lo, hi = poisson_interval(fa)
        dl, dh = wilson(kd, len(faulty))
        il, ih = wilson(kc, len(faulty))
        med = lambda v: "-" if v is None else f"{v:.2f}"   # noqa: E731
        lines.append(f"| {m} | {_pct(kd / len(faulty)) if faulty else '-'} [{_pct(dl)}, {_pct(dh)}] | "
                     f"{fa / hours if hours else math.nan:.1f} [{lo / hours if hours else math.nan:.1f}, "
                     f"{hi / hours if hours else math.nan:.1f}] ({fa}) | "
                     f"{_pct(kc / len(faulty)) if faulty else '-'} [{_pct(il)}, {_pct(ih)}] | "
                     f"{med(g['detection_delay_s']['median'])} | "
                     f"{med(g['isolation_delay_s']['median'])} |")
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("runs/datadriven-comparison"))
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--only", choices=("flat", "conditions"),
                    help="score one of the two held-out campaigns only")
    a = ap.parse_args(argv)
    if a.quick:
        with tempfile.TemporaryDirectory() as tmp:
            tmp = Path(tmp)
            (tmp / "train.toml").write_text(QUICK_TRAIN)
            (tmp / "scored.toml").write_text(QUICK_SCORED)
            _campaign(tmp / "train.toml", tmp / "train", 1)
            _campaign(tmp / "scored.toml", tmp / "scored", 1, tmp / "train")
            print("\n".join(table(tmp / "scored", "quick")))
        return 0
    out = a.out
    (out / "specs").mkdir(parents=True, exist_ok=True)
    specs = {"train": TRAIN_SPEC, "flat": FLAT_SPEC, "conditions": CONDITIONS_SPEC}
    for name, text in specs.items():
        (out / "specs" / f"{name}.toml").write_text(text.lstrip())
    # kept: both scored campaigns train on it, from its folders (else simulated again twice)
    _campaign(out / "specs" / "train.toml", out / "train", a.workers, keep=True)
    for name, title in (("flat", "flat ground, nominal payload (held-out routes)"),
                        ("conditions", "held-out conditions")):
        if a.only and a.only != name:
            continue
        _campaign(out / "specs" / f"{name}.toml", out / name, a.workers, out / "train")
        print("\n".join(table(out / name, title)) + "\n", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
