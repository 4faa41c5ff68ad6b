"""A data-driven detector of your own, trained on one campaign's fault-free runs, scored on another.

    python examples/own_datadriven.py TRAIN_SPEC SCORED_SPEC

(each a campaign TOML or a bundled campaign name; keep them small: every run is simulated here,
in this process). The detector below, ``ZMax``, learns each measured signal's fault-free spread
and alarms when one has stayed beyond 1.5 times the largest level seen in training for half a second; its
finding is the signal's location. It follows the interface every campaign detector has
(``detect(columns, t, thresholds, *, extra) -> dict``, docs/detectors.md) plus ``fit(runs)``,
the training step of the data-driven detectors (docs/dataset.md). The same object can be given
to ``mujoco_rover.campaign.score.score_run_folder`` for runs kept with ``--keep-runs``.
"""

from __future__ import annotations

import sys

import numpy as np

from analytic_model.detect.datadriven import (SIGNAL_LOCATION, TrainingRun, feature_names,
                                              features, persistent_level)
from mujoco_rover import output
from mujoco_rover.campaign.metrics import compute_metrics
from mujoco_rover.campaign.score import score
from mujoco_rover.campaign.spec import resolve, scenario_for
from mujoco_rover.pipeline import run_scenario

PERSIST = 50        # ticks: 0.5 s at 100 Hz
WARMUP = 500        # ticks: the built-ins' 5 s warm-up
#: The limit: this many times the largest level seen in training (two short training runs do
#: not show the tail a new run reaches: with a margin of 1, a fault-free run of another seed
#: alarmed at 3.26 against a limit of 3.22). A choice of this example, not a design: the
#: shipped pca and isolation-forest set their limits for a false-alarm budget instead.
MARGIN = 1.5


class ZMax:
    """Largest standardised feature, against the largest level seen on fault-free runs."""

    def __init__(self):
        self.names = self.mean = self.std = None
        self.limit = None

    def fit(self, runs):
        x = [features(r.extra, r.t)[WARMUP:] for r in runs]
        self.names = feature_names(runs[0].extra)
        allx = np.vstack(x)
        self.mean, self.std = allx.mean(axis=0), allx.std(axis=0) + 1e-12
        self.limit = MARGIN * max(persistent_level(np.abs((f - self.mean) / self.std).max(axis=1),
                                          PERSIST)[PERSIST:].max() for f in x)
        return self

    def __call__(self, columns, t, thresholds, *, extra=None):
        z = np.abs((features(extra, t, self.names) - self.mean) / self.std)
        level = persistent_level(np.nan_to_num(z, nan=np.inf).max(axis=1), PERSIST)
        level[:WARMUP] = -np.inf
        k = int(np.argmax(level > self.limit)) if (level > self.limit).any() else None
        if k is None:
            return {"alarm": {"raised": False, "first_s": None}, "diagnosis": [],
                    "signature": {}, "isolation": {"isolated": True, "candidates": []},
                    "residuals": {}}
        j = int(np.nan_to_num(z[k], nan=np.inf).argmax())
        loc = SIGNAL_LOCATION[self.names[j].rsplit(".", 1)[0]]
        first = round(float(t[k]), 9)
        return {"alarm": {"raised": True, "first_s": first},
                "diagnosis": [{"location": loc, "magnitude": None, "onset_s": first,
                               "detected_s": first, "residual": self.names[j]}],
                "signature": {}, "isolation": {"isolated": True, "candidates": [loc]},
                "residuals": {}}


def simulate(campaign, run):
    result, _ = run_scenario(scenario_for(campaign, run))
    return result


def main(argv):
    if len(argv) != 2:
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        return 2
    train, scored = resolve(argv[0]), resolve(argv[1])
    runs = []
    for r in train.runs:
        if r.location is None:                 # fault-free runs only: the training set
            res = simulate(train, r)
            runs.append(TrainingRun(output.detector_columns(res), res.t,
                                    output.detector_extra(res)))
    det = ZMax().fit(runs)
    print(f"trained zmax on {len(runs)} fault-free runs of {train.name}: limit {det.limit:.2f} "
          f"standard deviations")
    rows = []
    for r in scored.runs:
        res = simulate(scored, r)
        sc = score(res, detectors={"zmax": det})
        d = sc["diagnoses"]["zmax"]
        print(f"run {r.run}: injected {r.location or 'none'}; zmax alarm "
              f"{d['alarm']['first_s']}, diagnosed {[f['location'] for f in d['diagnosis']]}")
        rows.append({**r.params(), "status": "done", "score": sc, "error": None, "wall_s": 0.0})
    m = compute_metrics(rows)["metrics"]["zmax"]["all"]
    print(f"zmax on {scored.name}: detection rate {m['detection_rate']}, isolation accuracy "
          f"{m['isolation_accuracy']}, false-alarm rate {m['false_alarm_rate']}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
