"""The detector's figures of issue 21, from finished campaign folders (docs/detection.md).

Run the bundled campaigns first (each on 2 workers; the wall times are on the shared 2-core
machine these figures were measured on):

    mujoco-rover campaign nominal-held-out-default --workers 2 --out runs/held-out-default  # 360 x 100 s
    mujoco-rover campaign nominal-held-out-field --workers 2 --out runs/held-out-field      # 360 x 100 s
    mujoco-rover campaign nominal-held-out-none --workers 2 --out runs/held-out-none        # 30 x 100 s
    mujoco-rover campaign design-faults --workers 2 --out runs/design-faults                # 288 x 60 s
    mujoco-rover campaign small-faults --workers 2 --out runs/small-faults                  # 96 x 60 s
    mujoco-rover campaign min-detectable --workers 2 --out runs/min-detectable              # 288 x 60 s
    mujoco-rover campaign fresh-faults --workers 2 --out runs/fresh-faults                  # 384 x 55 s
    mujoco-rover campaign held-out-faults --workers 2 --out runs/held-out-faults            # 384 x 55 s

then

    python benchmarks/tools/detector_campaigns.py runs/held-out-default runs/held-out-field \
        runs/held-out-none runs/design-faults runs/small-faults runs/min-detectable \
        runs/fresh-faults runs/held-out-faults

(``--method forward`` or ``inverse`` for the other built-ins; ``--quick`` instead of folders:
a campaign of three 40 s runs, :data:`QUICK_SPEC`, simulated in this process into a temporary
folder and summarised, a few seconds). For a campaign with several sizes
per location it also prints the smallest size per location, sign and preset at which every run
was correct (the minimum detectable and isolable fault of that campaign).

For each folder (read from its ledger only: nothing is simulated) it prints, per noise preset:
fault-free runs, simulated hours, runs that alarmed and the residual that fired first; faulty
runs isolated *correctly* in the issue's strict sense (the one finding is the injected location,
its onset within :data:`ONSET_TOL_S` of the injected one, its size within :data:`SIZE_TOL_REL`
of the injected one), isolated at the right location but outside those tolerances, wrongly
located (any other location diagnosed), not isolated (alarm, no finding), missed, and alarmed
before the onset (and, for a campaign with several sizes per location, the same per size class:
each location's largest size, its second largest, ...); then the faulty runs that were not
correct, one line each.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from collections import Counter, defaultdict
from pathlib import Path

ONSET_TOL_S = 1.0       #: issue 21: onset within 1 s
SIZE_TOL_REL = 0.20     #: issue 21: size within 20 %
#: ``--quick``'s campaign: one fault-free run and one location at two sizes (size classes).
QUICK_SPEC = '''name = "detector-campaigns-quick"
scenarios = ["paper-nominal"]
duration_s = 40.0
noise = ["none"]
seeds = [1]
nominal_runs = 1
[[faults]]
location = "input.left"
magnitudes = [-1.0, -0.5]
onsets_s = [20.0]
'''


def classify(row: dict, d: dict) -> str:
    """One faulty run's outcome for one method (module docstring)."""
    alarm = d.get("alarm") or {}
    first = alarm.get("first_s")
    if not alarm.get("raised"):
        return "missed"
    if first is not None and first < row["onset_s"]:
        return "early"
    found = d.get("diagnosis") or []
    locs = [f["location"] for f in found]
    if not locs:
        return "not isolated"
    if locs != [row["location"]]:
        return "wrong"
    f = found[0]
    ok_onset = abs(f["onset_s"] - row["onset_s"]) <= ONSET_TOL_S
    # a kind that takes no value (stuck, dropout, open) has no size to compare: judged on its
    # location and onset alone (a gain's factor is compared as an offset's size would be)
    ok_size = (row["magnitude"] is None or f["magnitude"] is None or
               abs(f["magnitude"] - row["magnitude"]) <= SIZE_TOL_REL * abs(row["magnitude"]))
    return "correct" if ok_onset and ok_size else "located, off tolerance"


def _mag_text(row: dict) -> str:
    """A run's fault value as the spec wrote it; "-" for a kind that takes none (stuck,
    dropout, open: the ledger keeps no kind, only the missing value)."""
    return "-" if row["magnitude"] is None else f"{row['magnitude']:g}"


def family(scenario: str) -> str | None:
    """The route family of a generated route (``routes/validation-zigzag-tight-3101.toml`` ->
    ``zigzag-tight``), None for any other scenario."""
    name = Path(str(scenario)).stem
    for prefix in ("validation-", "design-"):
        if name.startswith(prefix):
            return name[len(prefix):].rsplit("-", 1)[0]
    return None


def _families(rows: list[dict]) -> dict[str, list[dict]]:
    by = defaultdict(list)
    for r in rows:
        f = family(r["scenario"])
        if f is not None:
            by[f].append(r)
    return dict(sorted(by.items()))


def summarise(folder: Path, method: str) -> list[str]:
    from mujoco_rover.campaign.ledger import Ledger
    out = [f"## {folder}"]
    with Ledger.open_existing(folder) as led:
        rows = [r for r in led.rows() if r["status"] == "done" and r["score"]]
        failed = led.counts()["failed"]
    if failed:
        out.append(f"failed runs: {failed}")
    by_noise = defaultdict(list)
    for r in rows:
        by_noise[r["noise"]].append(r)
    for noise, rs in sorted(by_noise.items()):
        nominal = [r for r in rs if r["location"] is None]
        faulty = [r for r in rs if r["location"] is not None]
        if nominal:
            hours = sum(r["duration_s"] for r in nominal) / 3600.0
            alarmed = [r for r in nominal if r["score"]["diagnoses"][method]["alarm"]["raised"]]
            first = Counter()
            for r in alarmed:
                fired = {n: v["fired_s"] for n, v in
                         r["score"]["diagnoses"][method]["residuals"].items()
                         if v["fired_s"] is not None}
                first[min(fired, key=fired.get)] += 1
            out.append(f"{noise}: {len(nominal)} fault-free runs, {hours:.2f} simulated h, "
                       f"{len(alarmed)} alarmed ({len(alarmed) / hours:.3g} per h)"
                       + (f", first residual {dict(first)}" if first else ""))
            # the ROC's fault-free side: runs alarmed with every threshold scaled
            roc = Counter()
            for r in nominal:
                rr = r["score"]["roc"][method]
                for c, a in zip(rr["scales"], rr["first_alarm_s"]):
                    roc[c] += a is not None
            out.append("    alarmed runs at threshold scale " + ", ".join(
                f"x{c:g}: {roc[c]}" for c in (0.5, 0.8, 1.0, 1.2, 1.5, 2.0) if c in roc))
            # where the claim is made: the alarm inside the envelope (diagnosis.json's
            # inside_envelope), and how long the detection held in sharp turns
            where = Counter(r["score"]["diagnoses"][method]["alarm"].get("inside_envelope")
                            for r in alarmed)
            held = [(r["score"].get("envelope") or {}).get("detection_held_s") for r in nominal]
            held = [h for h in held if h is not None]
            out.append(f"    alarms inside the envelope {where[True]}, outside {where[False]}"
                       + (f", not judged {where[None]}" if where[None] else "")
                       + (f"; detection held {sum(held) / 3600.0 / hours:.1%} of the time"
                          if held else ""))
            for fam, fr in _families(nominal).items():
                fa = [r for r in fr if r["score"]["diagnoses"][method]["alarm"]["raised"]]
                fin = sum(r["score"]["diagnoses"][method]["alarm"].get("inside_envelope") is True
                          for r in fa)
                out.append(f"    family {fam}: {len(fa)}/{len(fr)} runs alarmed, {fin} inside")
            for r in alarmed:
                a = r["score"]["diagnoses"][method]["alarm"]
                out.append(f"    false alarm: run {r['run']} {r['scenario']} seed {r['seed']} "
                           f"at {a['first_s']:.2f} s, inside envelope {a.get('inside_envelope')}")
        if faulty:
            roc = Counter()
            for r in faulty:
                rr = r["score"]["roc"][method]
                for sc_, a in zip(rr["scales"], rr["first_alarm_s"]):
                    roc[sc_] += a is not None and a >= r["onset_s"]
            out.append(f"{noise}: faulty runs detected (alarm at or after the onset) at threshold "
                       "scale " + ", ".join(f"x{x:g}: {roc[x]}/{len(faulty)}"
                                            for x in (1.0, 1.5, 2.0, 3.0) if x in roc))
            c = Counter(classify(r, r["score"]["diagnoses"][method]) for r in faulty)
            n = len(faulty)
            out.append(f"{noise}: {n} faulty runs: " + ", ".join(
                f"{k} {c[k]} ({100 * c[k] / n:.1f} %)" for k in
                ("correct", "located, off tolerance", "wrong", "not isolated", "missed", "early")
                if c[k]))
            # a single-fault campaign: a later alarm (after the first finding, on the residuals
            # it leaves quiet) is the detector crying wolf about a second fault
            later = [r for r in faulty if (r["score"]["diagnoses"][method].get("isolation") or {})
                     .get("later")]
            out.append(f"    runs with a later alarm: {len(later)}" + "".join(
                f"; run {r['run']} {r['location']}={_mag_text(r)}: "
                + ", ".join(f"{x['alarm_s']} s {x['signature']}" for x in
                            r["score"]["diagnoses"][method]["isolation"]["later"])
                for r in later))
            for fam, fr in _families(faulty).items():
                cc = Counter(classify(r, r["score"]["diagnoses"][method]) for r in fr)
                located = cc["correct"] + cc["located, off tolerance"]
                out.append(f"    family {fam}: {len(fr)} runs, located {located} "
                           f"({100 * located / len(fr):.1f} %), " + ", ".join(
                               f"{k} {cc[k]}" for k in ("correct", "wrong", "not isolated",
                                                         "missed", "early") if cc[k]))
            per = defaultdict(Counter)
            for r in faulty:
                per[r["location"]][classify(r, r["score"]["diagnoses"][method])] += 1
            out.append("    correct per location: " + ", ".join(
                f"{loc} {cc['correct']}/{sum(cc.values())}" for loc, cc in sorted(per.items())))
            # per size class where a location has several sizes: its k-th largest |magnitude|
            mags = defaultdict(set)
            for r in faulty:
                mags[r["location"]].add(abs(r["magnitude"] or 0.0))
            if any(len(v) > 1 for v in mags.values()):
                cls = defaultdict(Counter)
                for r in faulty:
                    rank = sorted(mags[r["location"]], reverse=True).index(
                        abs(r["magnitude"] or 0.0))
                    cls[rank][classify(r, r["score"]["diagnoses"][method])] += 1
                for rank, cc in sorted(cls.items()):
                    m = sum(cc.values())
                    out.append(f"    size class {rank + 1} (each location's "
                               f"{'largest' if rank == 0 else f'{rank + 1}. largest'} size): "
                               + ", ".join(f"{k} {cc[k]}/{m}" for k in
                                           ("correct", "located, off tolerance", "wrong",
                                            "not isolated", "missed", "early") if cc[k])
                               + f" ({100 * cc['correct'] / m:.1f} % correct)")
            sizes = defaultdict(lambda: defaultdict(list))
            for r in faulty:
                ok = classify(r, r["score"]["diagnoses"][method]) == "correct"
                sizes[(r["location"], (r["magnitude"] or 0.0) > 0)][
                    abs(r["magnitude"] or 0.0)].append(ok)
            if any(len(v) > 1 for v in sizes.values()):
                mdf = []
                for (loc, pos), by in sorted(sizes.items()):
                    # the smallest size from which every larger size was correct in every run
                    good = None
                    for m in sorted(by, reverse=True):
                        if all(by[m]):
                            good = m
                        else:
                            break
                    mdf.append(f"{loc}{'+' if pos else '-'} {good if good is not None else '-'}")
                out.append("    smallest correct size (all runs, every larger size too): "
                           + ", ".join(mdf))
            for r in faulty if len(faulty) <= 400 else ():
                d = r["score"]["diagnoses"][method]
                k = classify(r, d)
                if k != "correct":
                    f = (d.get("diagnosis") or [{}])[0]
                    out.append(f"    {k}: run {r['run']} {r['scenario']} {r['location']}="
                               f"{_mag_text(r)}@{r['onset_s']:g} -> "
                               f"{f.get('location', '-')} {f.get('magnitude', float('nan')):.3g} "
                               f"@ {f.get('onset_s', float('nan')):.2f} s; alarm "
                               f"{d['alarm']['first_s']}; signature {d.get('signature')}; "
                               f"candidates {d['isolation']['candidates']}")
    return out


def quick_campaign(folder: Path) -> Path:
    """Run :data:`QUICK_SPEC` in this process, one run after another as a worker runs each,
    into a ledger in ``folder``."""
    from mujoco_rover.campaign.execute import run_here
    from mujoco_rover.campaign.spec import from_toml_text
    return run_here(from_toml_text(QUICK_SPEC), folder)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="*", type=Path)
    ap.add_argument("--method", default="combined")
    ap.add_argument("--quick", action="store_true",
                    help="summarise a three-run campaign simulated here instead of FOLDERS")
    a = ap.parse_args(argv)
    if a.quick == bool(a.folders):
        ap.error("give campaign folders or --quick")
    if a.quick:
        with tempfile.TemporaryDirectory() as d:
            print("\n".join(summarise(quick_campaign(Path(d)), a.method)))
        return 0
    for f in a.folders:
        print("\n".join(summarise(f, a.method)))
        print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
