"""Data-driven detectors trained on fault-free runs: ``pca`` and ``isolation-forest`` (issue 32).

They read no model: no residual, no calibration; only what the rover measures and commands
(``extra``: the commanded voltages ``u.left u.right``, the measured surge and yaw rate ``y.u
y.r``, the wheel encoders ``y.w_*`` where the run has them, the measured pose ``y.x y.y
y.psi``). The interface is the built-ins' (:class:`~analytic_model.detect.detectors.Detector`)
plus a training step, :meth:`DataDrivenDetector.fit`, on fault-free runs
(:class:`TrainingRun`), which returns the trained detector; an untrained one refuses to score.

Features (:func:`features`), per control tick ``k``, causal (ticks up to ``k`` only), over the
window ``W`` = :data:`WINDOW_S`:

- each signal's trailing mean over ``W`` and its slope (that mean minus the mean of the window
  before, over ``W``), for ``u.left u.right y.u y.r y.w_fl y.w_fr y.w_rl y.w_rr``;
- the pose rates ``(y.x[k] - y.x[k-W]) / W`` and likewise ``y.y``, ``y.psi`` (the heading is
  not wrapped);

standardised with the training runs' mean and standard deviation, per sensor-noise preset
(``extra["noise"]``: a detector trained on ``default`` scores only ``default`` runs; a preset it
was not trained on is a :class:`DataDrivenError`). A non-finite feature (a sensor that drops
out) is set to :data:`NONFINITE_Z` standard deviations, far beyond any limit.

``pca``: principal components of the standardised features, as many as explain
:data:`PCA_VARIANCE` of their variance (the cumulative-percent-variance rule); Hotelling's
``T^2 = sum_i s_i^2 / lambda_i`` over the kept scores and the squared prediction error ``SPE =
|z - P P^T z|^2``. ``isolation-forest``: scikit-learn's ``IsolationForest`` (optional extra
``[data]``) on the same features, statistic ``c / E(h)`` (a tick's mean path length ``E(h)`` in
the trees against the average ``c`` of a sample of their size: ``-1 / log2 s`` of the anomaly
score ``s = -score_samples`` of Liu et al., unbounded, higher is stranger), with the forest's recommended sizes (:data:`IFOREST_TREES`
trees of :data:`IFOREST_SAMPLES` samples) and a fixed seed, so a run's verdict is a pure
function of the run and the training set.

Limits for a false-alarm budget, as the model-based design sets its thresholds
(:mod:`analytic_model.design`): a statistic alarms once it has stayed above its limit for the
built-ins' persistence time (:data:`PERSISTENCE_S`) after their warm-up; the level it stayed
above (the running minimum over the persistence window) is cut into blocks of
:data:`analytic_model.design.BLOCK_S`, and the exponential tail of the block maxima, with its
scale at the design's upper confidence bound, is solved for the budget
(:data:`analytic_model.design.BUDGET_PER_HOUR` false alarms per simulated hour), split equally
over the detector's statistics (a union bound: two for ``pca``, one for the forest). The limit
is never below the largest block maximum seen. The training runs are split in two (alternate
runs, in the order given): the first half fits the standardisation and the model, the second
designs the limits, so that the limits see statistics of runs the model was not fitted to (an
in-sample SPE understates the SPE of new runs).

Isolation (contribution plots): at the first alarm, each feature's contribution to the
statistic that fired, averaged over the persistence window that ended in the alarm, is summed
over the features of each location (:data:`FEATURE_LOCATION`: a side's voltage and wheels are
``input.<side>``, ``y.u`` and ``y.r`` their sensors, a pose rate its pose sensor). ``SPE``
contributions are the squared residuals ``(z - P P^T z)_j^2``; ``T^2`` contributions
``z_j (P Lambda^-1 P^T z)_j`` (they sum to ``T^2``; negative parts count 0); the forest has no
decomposition, so its contributions are the squared standardised features ``z_j^2``. The
location holding more than :data:`ISOLATION_SHARE` of the total is the finding; otherwise the
alarm is not isolated (candidates: the two largest). ``sensor.v`` is never a finding: the
detectors do not see the sway sensor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Iterable, Mapping, NamedTuple

import numpy as np

from .. import design
from ..evaluation import WARMUP_S

#: The feature window, s: the built-ins' persistence time, long enough that the 100 Hz sensor
#: noise averages down by sqrt(50), short enough that a fault's transient is not smoothed away.
WINDOW_S = 0.5
#: A statistic alarms after staying above its limit this long, s (the built-ins' persistence).
PERSISTENCE_S = 0.5
#: Signals whose trailing mean and slope are features (those the run has; the wheels need the
#: encoders).
MEAN_SIGNALS: tuple[str, ...] = ("u.left", "u.right", "y.u", "y.r", "y.w_fl", "y.w_fr",
                                 "y.w_rl", "y.w_rr")
#: Pose signals whose rate over the window is a feature.
RATE_SIGNALS: tuple[str, ...] = ("y.x", "y.y", "y.psi")
#: The location a signal's features speak for (module docstring, "Isolation").
SIGNAL_LOCATION: dict[str, str] = {
    "u.left": "input.left", "y.w_fl": "input.left", "y.w_rl": "input.left",
    "u.right": "input.right", "y.w_fr": "input.right", "y.w_rr": "input.right",
    "y.u": "sensor.u", "y.r": "sensor.r", "y.x": "sensor.x", "y.y": "sensor.y",
    "y.psi": "sensor.psi"}
#: Cumulative share of the standardised features' variance the kept components explain.
PCA_VARIANCE = 0.95
#: A location is the finding when it holds more than this share of the contributions: more
#: than all other locations together.
ISOLATION_SHARE = 0.5
#: Standard deviations a non-finite feature is set to (module docstring).
NONFINITE_Z = 1.0e3
#: The isolation forest's size: 100 trees of 256 samples (Liu, Ting and Zhou 2008, who found
#: path lengths converge there), and its seed.
IFOREST_TREES, IFOREST_SAMPLES, IFOREST_SEED = 100, 256, 0
#: Random far corners the forest's supremum is taken over (a few dozen: the supremum varies
#: little between corners, since every far point follows outermost branches).
IFOREST_CORNERS = 64
#: The install line of the optional extra (scikit-learn).
INSTALL_DATA = 'pip install "mujoco-rover[data]"'


class DataDrivenError(ValueError):
    """A data-driven detector that cannot train or score as asked (one line)."""


class TrainingRun(NamedTuple):
    """One fault-free run to train on: what a detector reads of it (``columns``: the
    residuals, unused here; ``t``; ``extra`` with ``noise``)."""

    columns: Mapping[str, np.ndarray]
    t: np.ndarray
    extra: Mapping


def feature_names(extra: Mapping) -> list[str]:
    """The features a run with ``extra`` gives (the wheels only with the encoders)."""
    names = []
    for s in MEAN_SIGNALS:
        if s in extra:
            names += [f"{s}.mean", f"{s}.slope"]
    return names + [f"{s}.rate" for s in RATE_SIGNALS if s in extra]


def _trailing_mean(x: np.ndarray, w: int) -> np.ndarray:
    """Mean over the last ``w`` ticks (fewer at the start), causal."""
    c = np.concatenate([[0.0], np.cumsum(x)])
    k = np.arange(1, len(x) + 1)
    lo = np.maximum(k - w, 0)
    return (c[k] - c[lo]) / (k - lo)


def _lagged(x: np.ndarray, w: int) -> np.ndarray:
    """``x[k - w]`` (``x[0]`` before the start)."""
    return np.concatenate([np.full(min(w, len(x)), x[0]), x[:-w]]) if len(x) else x


def features(extra: Mapping, t: np.ndarray, names: list[str] | None = None) -> np.ndarray:
    """The (ticks, features) matrix of a run (module docstring); ``names`` defaults to
    :func:`feature_names`."""
    t = np.asarray(t, dtype=float)
    dt = float(t[1] - t[0]) if len(t) > 1 else 0.01
    w = max(1, int(round(WINDOW_S / dt)))
    names = feature_names(extra) if names is None else names
    out = np.empty((len(t), len(names)))
    for j, n in enumerate(names):
        sig, kind = n.rsplit(".", 1)
        if sig not in extra:
            raise DataDrivenError(f"the run lacks {sig!r}, which the detector was trained on")
        x = np.asarray(extra[sig], dtype=float)
        if kind == "rate":
            out[:, j] = (x - _lagged(x, w)) / (w * dt)
        else:
            m = _trailing_mean(x, w)
            out[:, j] = m if kind == "mean" else (m - _lagged(m, w)) / (w * dt)
    return out


def persistent_level(stat: np.ndarray, p: int) -> np.ndarray:
    """The level the statistic has stayed above over the last ``p`` ticks (running minimum;
    -inf before the first full window)."""
    out = np.full(len(stat), -np.inf)
    if len(stat) < p:
        return out
    from numpy.lib.stride_tricks import sliding_window_view
    out[p - 1:] = sliding_window_view(stat, p).min(axis=1)
    return out


def _limit(maxima: np.ndarray, rate_per_hour: float, block_s: float) -> float:
    """The design's tail fit (:func:`analytic_model.design.fit_tail`) without its CUSUM floor:
    the level whose fitted rate of block maxima beyond it is ``rate_per_hour``, at the
    design's confidence, never below the largest maximum seen."""
    m = np.sort(np.asarray(maxima, dtype=float))
    u = float(np.quantile(m, design.TAIL_QUANTILE))
    exc = m[m > u] - u
    p_u = len(exc) / len(m)
    beta = float(exc.mean()) if len(exc) and exc.mean() > 0 else max(abs(u), 1e-12) * 1e-3
    if len(exc):
        k = 2 * len(exc)
        beta = k * beta / design.chi2_quantile(1.0 - design.DESIGN_CONFIDENCE, k)
    p_target = rate_per_hour * block_s / 3600.0
    h = u + beta * math.log(p_u / p_target) if p_u > p_target else u
    return max(h, float(m[-1]))


def _block_maxima(level: np.ndarray, t: np.ndarray, block_s: float) -> list[float]:
    k0 = int(np.searchsorted(t, WARMUP_S))
    n = max(1, int(round(block_s / float(t[1] - t[0]))))
    out = []
    for a in range(k0, len(t) - n + 1, n):
        v = level[a:a + n]
        v = v[np.isfinite(v)]
        if len(v):
            out.append(float(v.max()))
    return out


@dataclass
class Model:
    """One preset's trained model: standardisation, the statistic's parameters, limits."""

    names: list[str]
    mean: np.ndarray
    std: np.ndarray
    limits: dict[str, float] = field(default_factory=dict)
    params: dict = field(default_factory=dict)
    runs: int = 0
    hours: float = 0.0

    def z(self, extra: Mapping, t: np.ndarray) -> np.ndarray:
        z = (features(extra, t, self.names) - self.mean) / self.std
        return np.nan_to_num(z, nan=NONFINITE_Z, posinf=NONFINITE_Z, neginf=-NONFINITE_Z)


@dataclass
class DataDrivenDetector:
    """Base of ``pca`` and ``isolation-forest`` (module docstring). Subclasses give
    :attr:`statistic_names`, :meth:`_fit_model` and :meth:`_statistics`."""

    name: str = "data-driven"
    budget_per_hour: float = design.BUDGET_PER_HOUR
    models: dict[str, Model] = field(default_factory=dict)
    statistic_names: tuple[str, ...] = ()

    # -- training ---------------------------------------------------------------------
    def fit(self, runs: Iterable[TrainingRun]) -> "DataDrivenDetector":
        """The detector trained on fault-free ``runs`` (a new object; this one is unchanged)."""
        by_noise: dict[str, list[TrainingRun]] = {}
        for r in runs:
            r = TrainingRun(*r)
            by_noise.setdefault(str(r.extra.get("noise", "none")), []).append(r)
        if not by_noise:
            raise DataDrivenError(f"{self.name}: no fault-free runs to train on")
        models = {}
        for noise, rs in by_noise.items():
            if len(rs) < 2:
                raise DataDrivenError(f"{self.name}: {len(rs)} fault-free run of noise {noise!r} "
                                      "to train on; it needs two at least (one fits the model, "
                                      "one its limits)")
            fit_runs, limit_runs = rs[0::2], rs[1::2]
            names = feature_names(fit_runs[0].extra)
            blocks = []
            for r in fit_runs:
                k0 = int(np.searchsorted(r.t, WARMUP_S))
                blocks.append(features(r.extra, r.t, names)[k0:])
            x = np.vstack(blocks)
            x = x[np.all(np.isfinite(x), axis=1)]
            mean, std = x.mean(axis=0), x.std(axis=0)
            std[std <= 0] = 1.0
            model = Model(names, mean, std)
            self._fit_model(model, (x - mean) / std)
            maxima: dict[str, list[float]] = {s: [] for s in self.statistic_names}
            scale = {s: self._design_scale(model, s) for s in self.statistic_names}
            for r in limit_runs:
                stats = self._statistics(model, model.z(r.extra, r.t))
                p = self._persist(r.t)
                for s in self.statistic_names:
                    lvl = persistent_level(stats[s], p)
                    maxima[s] += _block_maxima(np.where(np.isfinite(lvl), scale[s][0](lvl), lvl),
                                               r.t, design.BLOCK_S)
            share = self.budget_per_hour / len(self.statistic_names)
            for s in self.statistic_names:
                if not maxima[s]:
                    raise DataDrivenError(f"{self.name}: the training runs of noise {noise!r} "
                                          f"are shorter than the warm-up and one {design.BLOCK_S:g} s block")
                model.limits[s] = scale[s][1](_limit(np.array(maxima[s]), share, design.BLOCK_S))
            model.runs = len(rs)
            model.hours = sum(float(r.t[-1] - r.t[0]) for r in rs) / 3600.0
            models[noise] = model
        return replace(self, models=models)

    def _fit_model(self, model: Model, z: np.ndarray) -> None:
        raise NotImplementedError

    def _statistics(self, model: Model, z: np.ndarray) -> dict[str, np.ndarray]:
        raise NotImplementedError

    def _design_scale(self, model: Model, statistic: str):
        """The scale the limit is designed on and back (default: the statistic's own)."""
        return (lambda x: x), (lambda h: h)

    def _contributions(self, model: Model, z: np.ndarray, statistic: str) -> np.ndarray:
        """Per tick and feature, the contributions to ``statistic`` (default: ``z^2``)."""
        return z ** 2

    @staticmethod
    def _persist(t: np.ndarray) -> int:
        dt = float(t[1] - t[0]) if len(t) > 1 else 0.01
        return max(1, int(round(PERSISTENCE_S / dt)))

    # -- scoring ----------------------------------------------------------------------
    def _model(self, extra: Mapping | None) -> Model:
        if not self.models:
            raise DataDrivenError(f"{self.name} is not trained: call fit() on fault-free runs "
                                  "(a campaign: --train CAMPAIGN_DIR)")
        noise = str((extra or {}).get("noise", "none"))
        if noise not in self.models:
            raise DataDrivenError(f"{self.name} was trained on noise {', '.join(self.models)}, "
                                  f"not {noise!r}")
        return self.models[noise]

    def _envelopes(self, model, z, t):
        stats = self._statistics(model, z)
        p = self._persist(t)
        k0 = int(np.searchsorted(t, WARMUP_S))
        env = {}
        for s, v in stats.items():
            lvl = persistent_level(v, p)
            lvl[:k0] = -np.inf
            env[s] = np.maximum.accumulate(lvl)
        return stats, env

    def first_alarm_s(self, columns, t, thresholds, scales, *, extra=None) -> list[float | None]:
        """First alarm per scale of the limits (the campaign's ROC), from one pass."""
        t = np.asarray(t, dtype=float)
        model = self._model(extra)
        _, env = self._envelopes(model, model.z(extra, t), t)
        out = []
        for c in scales:
            k = min(int(np.searchsorted(env[s], c * model.limits[s], side="right")) for s in env)
            out.append(None if k >= len(t) else round(float(t[k]), 9))
        return out

    def __call__(self, columns, t, thresholds, *, extra=None) -> dict:
        t = np.asarray(t, dtype=float)
        model = self._model(extra)
        z = model.z(extra, t)
        stats, env = self._envelopes(model, z, t)
        fired = {s: int(np.searchsorted(env[s], model.limits[s], side="right")) for s in env}
        k = min(fired.values())
        residuals = {f"{self.name}.{s}": {"threshold": model.limits[s], "window_s": WINDOW_S,
                                          "fired_s": (None if fired[s] >= len(t)
                                                      else round(float(t[fired[s]]), 9))}
                     for s in stats}
        if k >= len(t):
            return {"alarm": {"raised": False, "first_s": None}, "diagnosis": [],
                    "signature": {}, "isolation": {"isolated": True, "candidates": []},
                    "residuals": residuals}
        # the statistic that fired first (the larger excess if two fired on one tick)
        s = max((s for s in fired if fired[s] == k), key=lambda s: stats[s][k] / model.limits[s])
        p = self._persist(t)
        window = slice(max(0, k - p + 1), k + 1)
        c = np.clip(self._contributions(model, z[window], s), 0.0, None).mean(axis=0)
        per_loc: dict[str, float] = {}
        for name, v in zip(model.names, c):
            loc = SIGNAL_LOCATION[name.rsplit(".", 1)[0]]
            per_loc[loc] = per_loc.get(loc, 0.0) + float(v)
        total = sum(per_loc.values())
        ranked = sorted(per_loc, key=per_loc.get, reverse=True)
        share = per_loc[ranked[0]] / total if total > 0 else 0.0
        first_s = round(float(t[k]), 9)
        onset_s = round(float(t[window.start]), 9)
        signature = {loc: round(v / total, 6) if total > 0 else 0.0 for loc, v in per_loc.items()}
        if share > ISOLATION_SHARE:
            diagnosis = [{"location": ranked[0], "magnitude": None, "onset_s": onset_s,
                          "detected_s": first_s, "residual": f"{self.name}.{s}"}]
            isolation = {"isolated": True, "candidates": [ranked[0]]}
        else:
            diagnosis = []
            isolation = {"isolated": False, "candidates": ranked[:2]}
        return {"alarm": {"raised": True, "first_s": first_s}, "diagnosis": diagnosis,
                "signature": signature, "isolation": isolation, "residuals": residuals}


@dataclass
class PCADetector(DataDrivenDetector):
    """Hotelling's T^2 and SPE on the standardised features (module docstring); numpy only."""

    name: str = "pca"
    statistic_names: tuple[str, ...] = ("t2", "spe")

    def _fit_model(self, model: Model, z: np.ndarray) -> None:
        cov = np.cov(z, rowvar=False)
        lam, vec = np.linalg.eigh(cov)
        order = np.argsort(lam)[::-1]
        lam, vec = np.clip(lam[order], 1e-12, None), vec[:, order]
        # a fixed sign per component (eigh's is arbitrary): the largest loading positive
        vec = vec * np.sign(vec[np.abs(vec).argmax(axis=0), np.arange(vec.shape[1])])
        k = int(np.searchsorted(np.cumsum(lam) / lam.sum(), PCA_VARIANCE) + 1)
        k = min(k, len(lam) - 1) if len(lam) > 1 else 1
        model.params = {"P": vec[:, :k], "lam": lam[:k], "components": k}

    def _statistics(self, model: Model, z: np.ndarray) -> dict[str, np.ndarray]:
        P, lam = model.params["P"], model.params["lam"]
        s = z @ P
        e = z - s @ P.T
        return {"t2": (s ** 2 / lam).sum(axis=1), "spe": (e ** 2).sum(axis=1)}

    def _contributions(self, model: Model, z: np.ndarray, statistic: str) -> np.ndarray:
        P, lam = model.params["P"], model.params["lam"]
        if statistic == "spe":
            return (z - (z @ P) @ P.T) ** 2
        return z * ((z @ P) / lam @ P.T)


def _sklearn_forest():
    try:
        from sklearn.ensemble import IsolationForest
    except ImportError:
        raise DataDrivenError(f"isolation-forest needs scikit-learn, in the optional extra: "
                              f"{INSTALL_DATA}") from None
    return IsolationForest


@dataclass
class IsolationForestDetector(DataDrivenDetector):
    """scikit-learn's isolation forest on the standardised features (module docstring)."""

    name: str = "isolation-forest"
    statistic_names: tuple[str, ...] = ("score",)

    def _fit_model(self, model: Model, z: np.ndarray) -> None:
        forest = _sklearn_forest()(n_estimators=IFOREST_TREES, max_samples=IFOREST_SAMPLES,
                                   random_state=IFOREST_SEED)
        forest.fit(z)
        model.params = {"forest": forest}
        # The statistic is bounded: a point beyond the training data in every feature follows
        # the trees' outermost branches, and no point is isolated faster. Its supremum, taken
        # over corners far outside the data (both uniform ones and IFOREST_CORNERS random
        # ones, seeded), is the endpoint of the tail (the limit design's transform).
        rng = np.random.default_rng(IFOREST_SEED)
        corners = np.vstack([np.ones(z.shape[1]), -np.ones(z.shape[1]),
                             rng.choice([-1.0, 1.0], size=(IFOREST_CORNERS, z.shape[1]))])
        model.params["sup"] = float(self._statistics(model, NONFINITE_Z * corners)["score"].max())

    def _design_scale(self, model: Model, statistic: str):
        """The design fits the tail of ``-log(sup - x)``: a statistic bounded by ``sup`` has a
        tail of finite endpoint (a generalised Pareto law of negative shape), and the log of its
        distance to the endpoint has an exponential one, the tail model of the design. Returns
        (to the design scale, back to the statistic's)."""
        sup = model.params["sup"]
        return (lambda x: -np.log(np.maximum(sup - np.asarray(x, dtype=float), 1e-300)),
                lambda h: sup - math.exp(-h))

    def _statistics(self, model: Model, z: np.ndarray) -> dict[str, np.ndarray]:
        # s = -score_samples = 2^(-E(h) / c) lies in (0, 1]; the design's exponential tail
        # needs an unbounded statistic: c / E(h) = -1 / log2(s), about 1 for ordinary ticks,
        # growing without bound as a tick's mean path shrinks to none.
        s = -model.params["forest"].score_samples(z)
        return {"score": -1.0 / np.log2(np.clip(s, 1e-300, 1.0 - 1e-12))}


#: The data-driven detectors by the names a campaign reports them under (untrained).
DATA_DRIVEN: dict[str, type] = {"pca": PCADetector, "isolation-forest": IsolationForestDetector}


def train(names: Iterable[str], runs: list[TrainingRun]) -> dict[str, DataDrivenDetector]:
    """Each named data-driven detector trained on ``runs`` (fault-free)."""
    out = {}
    for n in names:
        if n not in DATA_DRIVEN:
            raise DataDrivenError(f"unknown data-driven detector {n!r}; one of "
                                  f"{', '.join(DATA_DRIVEN)}")
        out[n] = DATA_DRIVEN[n]().fit(runs)
    return out
