"""forward, inverse, combined, pca and isolation-forest on the same held-out runs (issue 32).

Runs four campaigns with ``mujoco-rover campaign`` (``--workers`` local workers; default 1) in
OUT (default ``runs/datadriven-comparison``), each resumable (the training one with
``--keep-runs``, so that the scored campaigns read its runs instead of simulating them again),
then prints one Markdown table per held-out setting (docs/dataset.md). The scored campaigns are
the bundled held-out campaigns' runs with ``default`` sensors (:func:`default_part`: the
data-driven detectors are trained per sensor preset, on ``default`` only):

``train``
    The training set of the data-driven detectors: fault-free runs only, flat ground, nominal
    payload, ``default`` sensors, on the detector-design routes of ``calibration-default``
    (``paper-nominal``, ``lawnmower-nominal``, ``random-31`` ... ``random-40``), seeds 1 and 2,
    100 s. Disjoint from the scored runs (other seeds; other routes but for the two bundled
    patterns); the campaign refuses an overlap anyway.
``flat`` (``flat-faults`` and ``flat-nominal`` pooled)
    Held out, flat ground, nominal payload: ``held-out-faults`` (routes ``random-114`` to
    ``random-117``, 55 s, seed 501, eight locations at the design and the small size of both
    signs, onset 33 s: 128 runs) for the faults, ``nominal-held-out-default`` (30 routes, seeds
    101-112, 100 s: 360 fault-free runs, 10 h) for the false alarms.
``conditions``
    Held-out conditions: ``conditions-held-out`` (routes ``random-118`` to ``random-120``, 60 s,
    seed 602, eight condition sets: payload 15 and 40 %, friction 0.45 and 0.75, slopes of 3
    and 6 degrees, rough ground, a 92 % battery; per set and route two fault-free runs and the
    eight locations at the design size of both signs, onset 40 s: 432 runs).

    python benchmarks/tools/datadriven_comparison.py --out runs/datadriven-comparison --workers 2

Each table row: detection rate, false alarms per fault-free hour (with the count), isolation
accuracy (the one finding is the injected location), median detection and isolation delays.
Rates carry 95 % Wilson intervals (:func:`wilson`), the false-alarm rate a 95 % Poisson
interval on the count (:func:`poisson_interval`).

``--quick``: a training campaign of two 20 s fault-free runs and a scored one of one fault-free
and two faulty 20 s runs, in a temporary folder; prints the same table (a few tens of seconds).
"""

from __future__ import annotations

import argparse
import json
import math
import re
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Sequence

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

CAMPAIGNS = ROUTES.parent


def default_part(campaign: str, name: str) -> str:
    """The bundled campaign ``campaign``'s runs with ``default`` sensors, as a spec of its own
    named ``name``: its text with the noise axis cut to ``default`` and its routes' paths made
    absolute (the spec is written to OUT/specs/)."""
    text = (CAMPAIGNS / f"{campaign}.toml").read_text()
    text, n = re.subn(r'(?m)^noise = \[.*\]$', 'noise = ["default"]', text)
    if n != 1 or '"default"' not in (CAMPAIGNS / f"{campaign}.toml").read_text():
        raise SystemExit(f"{campaign}.toml: no noise axis holding default")
    text = re.sub(r'(?m)^name = ".*"$', f'name = "{name}"', text)
    return text.replace('"routes/', f'"{ROUTES}/')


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


def table(folders: Path | Sequence[Path], title: str) -> list[str]:
    """The comparison table of scored campaign folders, pooled (from their ledgers: nothing
    simulated)."""
    from mujoco_rover.campaign.ledger import Ledger
    from mujoco_rover.campaign.metrics import group_metrics
    from mujoco_rover.campaign.outcome import correct, detected, n_alarms
    rows = []
    for folder in [folders] if isinstance(folders, Path) else folders:
        with Ledger.open_existing(folder) as led:
            rows += [r for r in led.rows() if r["status"] == "done" and r["score"]]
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
    specs = {"train": TRAIN_SPEC,
             "flat-faults": default_part("held-out-faults", "datadriven-flat-faults"),
             "flat-nominal": default_part("nominal-held-out-default", "datadriven-flat-nominal"),
             "conditions": default_part("conditions-held-out", "datadriven-conditions")}
    for name, text in specs.items():
        (out / "specs" / f"{name}.toml").write_text(text.lstrip())
    # kept: every scored campaign trains on it, from its folders (else simulated again each time)
    _campaign(out / "specs" / "train.toml", out / "train", a.workers, keep=True)
    for name, parts, title in (
            ("flat", ("flat-faults", "flat-nominal"),
             "flat ground, nominal payload (held-out routes and seeds)"),
            ("conditions", ("conditions",), "held-out conditions")):
        if a.only and a.only != name:
            continue
        for part in parts:
            _campaign(out / "specs" / f"{part}.toml", out / part, a.workers, out / "train")
        print("\n".join(table([out / p for p in parts], title)) + "\n", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
