"""The data-driven detectors pca and isolation-forest (issue 32), and campaign --train.

The detector tests use synthetic runs (no simulation): a rover-like set of signals whose
correlations the detectors must learn (surge follows the summed voltages, the pose integrates
the velocities), with white measurement noise; faults are added to one signal.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from analytic_model.detect.datadriven import (DataDrivenError, IsolationForestDetector,
                                              PCADetector, TrainingRun, features)

DT = 0.01


def synthetic(seed: int, duration_s: float = 120.0, noise: str = "default", fault=None):
    """A fault-free (or, with ``fault=(signal, size, onset_s)``, faulty) synthetic run."""
    rng = np.random.default_rng(seed)
    n = int(duration_s / DT)
    t = np.arange(n) * DT
    # voltages: a slow random walk around 4 V, plus turns of a few seconds
    base = 4.0 + np.cumsum(rng.normal(0, 0.01, n))
    turn = np.convolve(rng.normal(0, 0.3, n), np.ones(300) / 300, mode="same")
    ul, ur = base - turn, base + turn
    speed = np.zeros(n)
    yaw = np.zeros(n)
    for k in range(1, n):      # first-order responses (0.3 s)
        speed[k] = speed[k - 1] + DT / 0.3 * (0.12 * (ul[k] + ur[k]) / 2 - speed[k - 1])
        yaw[k] = yaw[k - 1] + DT / 0.3 * (0.5 * (ur[k] - ul[k]) - yaw[k - 1])
    psi = np.cumsum(yaw) * DT
    x, y = np.cumsum(speed * np.cos(psi)) * DT, np.cumsum(speed * np.sin(psi)) * DT
    meas = {"u.left": ul, "u.right": ur, "y.u": speed + rng.normal(0, 0.02, n),
            "y.r": yaw + rng.normal(0, 0.01, n), "y.x": x + rng.normal(0, 0.01, n),
            "y.y": y + rng.normal(0, 0.01, n), "y.psi": psi + rng.normal(0, 0.005, n)}
    if fault is not None:
        sig, size, onset = fault
        meas[sig] = meas[sig] + np.where(t >= onset, size, 0.0)
    return TrainingRun({}, t, {**meas, "noise": noise})


@pytest.fixture(scope="module")
def training():
    return [synthetic(s) for s in range(1, 9)]


@pytest.fixture(scope="module")
def pca(training):
    return PCADetector().fit(training)


def test_untrained_and_unknown_preset_are_one_line_errors(pca):
    run = synthetic(50)
    with pytest.raises(DataDrivenError, match="not trained"):
        PCADetector()(run.columns, run.t, {}, extra=run.extra)
    other = synthetic(50, noise="field")
    with pytest.raises(DataDrivenError, match="trained on noise default, not 'field'"):
        pca(other.columns, other.t, {}, extra=other.extra)
    with pytest.raises(DataDrivenError, match="two at least"):
        PCADetector().fit([synthetic(1)])


def test_pca_is_quiet_on_fault_free_runs_it_never_saw(pca):
    # 8 held-out runs of 120 s: 0.27 h; the budget (0.01 per hour) expects 0.003 alarms
    alarms = [pca(r.columns, r.t, {}, extra=r.extra)["alarm"]["raised"]
              for r in (synthetic(s) for s in range(100, 108))]
    assert not any(alarms)


@pytest.mark.parametrize("signal, size, location", [
    ("y.x", 1.0, "sensor.x"),      # a pose jump: 2 m/s of x-rate for one window
    ("y.u", 0.3, "sensor.u"),      # a surge bias: speed no longer what the voltages give
])
def test_pca_detects_and_isolates_by_contributions(pca, signal, size, location):
    r = synthetic(200, fault=(signal, size, 60.0))
    d = pca(r.columns, r.t, {}, extra=r.extra)
    assert d["alarm"]["raised"] and 60.0 <= d["alarm"]["first_s"] < 62.0
    assert [f["location"] for f in d["diagnosis"]] == [location]
    assert d["signature"][location] > 0.5
    assert set(d["residuals"]) == {"pca.t2", "pca.spe"}


def test_verdicts_are_causal(pca):
    """The first alarm at t is the same whatever the run holds after t."""
    r = synthetic(201, fault=("y.u", 0.3, 60.0))
    a = pca(r.columns, r.t, {}, extra=r.extra)["alarm"]["first_s"]
    k = int(round(a / DT)) + 1
    cut = TrainingRun({}, r.t[:k], {n: (v[:k] if isinstance(v, np.ndarray) else v)
                                    for n, v in r.extra.items()})
    assert pca(cut.columns, cut.t, {}, extra=cut.extra)["alarm"]["first_s"] == a
    late = TrainingRun({}, r.t, {n: (np.concatenate([v[:k], v[k:] * 0.0 + 99.0])
                                     if isinstance(v, np.ndarray) else v)
                                 for n, v in r.extra.items()})
    assert pca(late.columns, late.t, {}, extra=late.extra)["alarm"]["first_s"] == a
    f = features(r.extra, r.t)
    g = features(cut.extra, cut.t)
    assert np.array_equal(f[:k], g)


def test_first_alarm_curve_matches_the_verdict_and_grows_with_the_scale(pca):
    r = synthetic(202, fault=("y.u", 0.15, 60.0))
    d = pca(r.columns, r.t, {}, extra=r.extra)
    curve = pca.first_alarm_s(r.columns, r.t, {}, [0.5, 1.0, 3.0, 1e6], extra=r.extra)
    assert curve[1] == d["alarm"]["first_s"]
    assert curve[-1] is None
    finite = [c for c in curve if c is not None]
    assert finite == sorted(finite)


def test_isolation_forest_is_deterministic_quiet_and_alarms_far_outside_its_data(training):
    pytest.importorskip("sklearn")
    a = IsolationForestDetector().fit(training)
    b = IsolationForestDetector().fit(training)
    assert a.models["default"].limits == b.models["default"].limits
    model = a.models["default"]
    assert model.limits["score"] < model.params["sup"]       # reachable: the design's endpoint
    quiet = [a(r.columns, r.t, {}, extra=r.extra)["alarm"]["raised"]
             for r in (synthetic(s) for s in range(100, 104))]
    assert not any(quiet)
    # A surge bias moves the statistic up (its median beyond nine tenths of the fault-free
    # ticks'; measured 0.95 of them: one feature of 14 moved, the forest's known weakness) ...
    r = synthetic(203, fault=("y.u", 1.0, 60.0))
    stat = a._statistics(model, model.z(r.extra, r.t))["score"]
    k = int(60.0 / DT)
    assert np.median(stat[k + 100:]) > np.percentile(stat[:k], 90)
    # ... and every sensor lost (non-finite features in every column) is an alarm.
    lost = {n: (np.where(r.t >= 60.0, np.nan, v) if n.startswith("y.") else v)
            for n, v in r.extra.items()}
    lost["u.left"] = np.where(r.t >= 60.0, np.nan, lost["u.left"])
    lost["u.right"] = np.where(r.t >= 60.0, np.nan, lost["u.right"])
    d = a(r.columns, r.t, {}, extra=lost)
    assert d["alarm"]["raised"] and 60.0 <= d["alarm"]["first_s"] <= 60.6


TRAIN = '''name = "train-tiny"
scenarios = ["lawnmower-nominal"]
duration_s = 20.0
noise = ["default"]
seeds = [3, 4]
'''
SCORED = '''name = "scored-tiny"
scenarios = ["paper-nominal"]
duration_s = 20.0
noise = ["default"]
seeds = [1]
[[faults]]
location = "sensor.x"
magnitudes = [1.0]
onsets_s = [12.0]
'''


def test_campaign_train_scores_pca_and_isolation_forest(tmp_path, capsys):
    pytest.importorskip("sklearn")
    from mujoco_rover.campaign.ledger import Ledger
    from mujoco_rover.cli import main
    (tmp_path / "train.toml").write_text(TRAIN)
    (tmp_path / "scored.toml").write_text(SCORED)
    assert main(["campaign", str(tmp_path / "train.toml"), "--out", str(tmp_path / "t"),
                 "--workers", "1"]) == 0
    # the training set is never scored: a campaign holding its runs is refused, before running
    capsys.readouterr()
    assert main(["campaign", str(tmp_path / "train.toml"), "--out", str(tmp_path / "x"),
                 "--workers", "1", "--train", str(tmp_path / "t")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "never scored" in err[0] and not (tmp_path / "x").exists()
    assert main(["campaign", str(tmp_path / "scored.toml"), "--out", str(tmp_path / "s"),
                 "--workers", "1", "--train", str(tmp_path / "t")]) == 0
    with Ledger.open_existing(tmp_path / "s") as led:
        meta, rows = led.meta(), list(led.rows())
    assert json.loads(meta["detectors"])[-2:] == ["pca", "isolation-forest"]
    info = json.loads(meta["training"])
    assert info["campaign"] == "train-tiny" and info["runs"] == [0, 1]
    for r in rows:
        for m in ("pca", "isolation-forest"):
            d = r["score"]["diagnoses"][m]
            assert set(d) >= {"alarm", "diagnosis", "isolation", "residuals"}
            assert len(r["score"]["roc"][m]["first_alarm_s"]) == 26
    header = (tmp_path / "s" / "runs.csv").read_text().splitlines()[0]
    assert "pca.alarm_s" in header and "isolation-forest.diagnosed" in header
    metrics = json.loads((tmp_path / "s" / "metrics.json").read_text())
    assert {"pca", "isolation-forest"} <= set(metrics["methods"])
