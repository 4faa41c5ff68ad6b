"""The detector's design from nominal runs: normalisation and CUSUM thresholds for a budget.

:func:`learn_normalisation` takes the fault-free centre (mean) and spread (standard deviation)
of every detection signal (:func:`analytic_model.evaluation.detection_signals`) after the
warm-up, per manoeuvre context (:func:`analytic_model.evaluation.context_index`), pooled over
the calibration runs of one noise preset. A context with less than :data:`MIN_CONTEXT_S` of
data takes the pooled figures.

:func:`design_thresholds` sets each residual's CUSUM threshold ``h`` for a false-alarm budget.
The normalised residuals are smoothed and autocorrelated (contact chatter, turns), so the
closed-form average run length of an i.i.d. CUSUM does not hold; the design is empirical:

1. every calibration run's CUSUM statistic (:func:`analytic_model.evaluation.cusum`) is cut
   into blocks of :data:`BLOCK_S` after the warm-up, and the block maxima ``M`` are taken (the
   statistic runs on across blocks, as it does in a run);
2. the tail of their distribution is fitted by an exponential above the
   :data:`TAIL_QUANTILE` quantile ``u`` (peaks over threshold: ``P(M > h) = p_u exp(-(h - u) /
   beta)`` with ``p_u`` the share of maxima above ``u`` and ``beta`` the mean excess, the
   maximum-likelihood estimate; the Gumbel law of a block maximum has this tail);
3. the budget (false alarms per simulated hour for the whole detector) is split equally over
   the monitored residuals (a union bound: the detector alarms when any residual fires), and
   ``h`` solves ``P(M > h) / BLOCK_S = budget / n_residuals``; ``h`` is never below the largest
   block maximum seen (the fit extrapolates, it does not undercut the data) nor below
   :data:`MIN_THRESHOLD`;
4. the scale ``beta`` is taken at its upper :data:`DESIGN_CONFIDENCE` confidence bound, not at
   its estimate: the threshold extrapolates the tail by a factor of hundreds (the budget is one
   false alarm per hundreds of simulated hours, the fit campaign about two hours), and the
   estimate's error is multiplied by ``log(p_u / p)``. With ``n`` exceedances of an exponential
   law, ``2 n beta_hat / beta`` is chi-squared with ``2 n`` degrees of freedom, so
   ``beta_U = 2 n beta_hat / chi2_{1 - c}(2 n)`` (:func:`chi2_quantile`) exceeds the true
   scale with probability ``c``, and the designed rate then stays within the budget with
   probability ``c`` (under the tail model; tested by simulation). Measured on the shipped
   campaigns (``calibration-report.json``, ``tails``): about 60 exceedances per residual, so
   ``beta_U`` is about 1.25 ``beta_hat``.

Validation is on a second nominal campaign (:func:`false_alarms`): runs, alarms, simulated hours.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from . import evaluation
from .evaluation import CONTEXTS, RESIDUALS, WARMUP_S, Normalisation

BLOCK_S = 10.0          #: block length of the maxima the tail is fitted to, s
#: The exponential tail is fitted above this quantile of the block maxima: the top tenth, where
#: the rare regimes (turn onsets, stops) that set the extremes live (with the top fifth, 0.8, the
#: fitted tail was the bulk's and the threshold of r_u.right fell to the largest maximum seen).
TAIL_QUANTILE = 0.9
MIN_CONTEXT_S = 20.0    #: a context with less data than this (s, over all runs) takes the pooled figures
#: The least threshold, spread-ticks: an alarm needs at least the evidence of half a second at one
#: spread beyond the drift (a residual whose statistic never left 0 on the fit campaign gets it).
MIN_THRESHOLD = 50.0
#: Default budget: false alarms per simulated hour, for the whole detector and per preset. One
#: per 100 simulated hours, a tenth of issue 21's ceiling (one per 10 h): a 10 h held-out
#: campaign then expects 0.1 false alarms (none with probability 0.90) instead of 1 (none with
#: probability 0.37); the thresholds grow by 2.3 mean excesses, a few ticks of delay at the
#: design faults.
BUDGET_PER_HOUR = 0.01
#: Confidence with which the designed thresholds keep the budget under the tail model (step 4
#: of the module docstring): the tail's scale at its upper one-sided bound of this level.
DESIGN_CONFIDENCE = 0.95


def chi2_quantile(p: float, k: int) -> float:
    """The ``p`` quantile of the chi-squared law with ``k`` degrees of freedom (Wilson-Hilferty:
    ``k (1 - 2/(9k) + z_p sqrt(2/(9k)))^3``, ``z_p`` the normal quantile; relative error under
    1 % from ``k = 10`` for ``0.01 <= p <= 0.99``, the design's ``k`` is about 120)."""
    if not 0.0 < p < 1.0 or k < 1:
        raise ValueError(f"chi2_quantile: need 0 < p < 1 and k >= 1, got p={p}, k={k}")
    from statistics import NormalDist
    z = NormalDist().inv_cdf(p)
    a = 2.0 / (9.0 * k)
    return k * max(1.0 - a + z * math.sqrt(a), 0.0) ** 3


@dataclass(frozen=True)
class NominalRun:
    """What the design reads of one fault-free run: residual columns, tick times, extra."""

    columns: Mapping[str, np.ndarray]
    t: np.ndarray
    extra: Mapping[str, np.ndarray]

    @property
    def hours(self) -> float:
        return float(len(self.t) * (self.t[1] - self.t[0])) / 3600.0


def learn_normalisation(runs: Sequence[NominalRun]) -> Normalisation:
    """Fault-free mean and standard deviation per residual and context (module docstring)."""
    sums = {n: np.zeros((len(CONTEXTS), 3)) for n in RESIDUALS}   # count, sum, sum of squares
    for r in runs:
        dt = float(r.t[1] - r.t[0])
        k0 = int(round(WARMUP_S / dt))
        sig = evaluation.detection_signals(r.columns, dt, extra=r.extra)
        ctx = evaluation.context_index(r.extra, len(r.t), dt)[k0:]
        for n in RESIDUALS:
            x = sig[n][k0:]
            for c in range(len(CONTEXTS)):
                v = x[ctx == c]
                sums[n][c] += (len(v), v.sum(), (v * v).sum())
    dt = float(runs[0].t[1] - runs[0].t[0])
    mean, spread = {}, {}
    for n in RESIDUALS:
        tot = sums[n].sum(axis=0)
        m_all = tot[1] / tot[0]
        s_all = math.sqrt(max(tot[2] / tot[0] - m_all * m_all, 0.0))
        ms, ss = [], []
        for c in range(len(CONTEXTS)):
            cnt, sm, sq = sums[n][c]
            if cnt * dt < MIN_CONTEXT_S:
                ms.append(m_all)
                ss.append(s_all)
                continue
            m = sm / cnt
            ms.append(m)
            ss.append(math.sqrt(max(sq / cnt - m * m, 0.0)))
        floor = max(1e-12, 1e-6 * s_all)
        mean[n] = tuple(ms)
        spread[n] = tuple(max(v, floor) for v in ss)
    return Normalisation(mean, spread)


def judged_ticks(run: NominalRun, envelope=None, held: bool = True) -> np.ndarray:
    """Per tick of ``run``, whether it is judged time the design counts: not held
    (:func:`analytic_model.evaluation.held_ticks`: there the statistic only keeps its value, an
    alarm cannot be raised, and a block of such ticks would put a 0 among the maxima and widen
    the fitted tail), and, with an ``envelope``, inside it by the measured features
    (:func:`analytic_model.envelope.judged_inside`: the false-alarm claim is made inside)."""
    dt = float(run.t[1] - run.t[0])
    ok = np.ones(len(run.t), dtype=bool)
    if held:     # (the residuals of evaluation.HELD_RESIDUALS; the others are judged there)
        ok = ~evaluation.held_ticks(evaluation.context_index(run.extra, len(run.t), dt), dt)
    if envelope is not None and "y.u" in run.extra and "y.r" in run.extra:
        from .envelope import judged_inside
        ok &= judged_inside(run.extra["y.u"], run.extra["y.r"], dt, envelope)
    return ok


def block_maxima(runs: Sequence[NominalRun], normalisation: Normalisation,
                 block_s: float = BLOCK_S, envelope=None) -> dict[str, np.ndarray]:
    """Per residual, the maxima of its CUSUM statistic over blocks of ``block_s`` of judged
    time (:func:`judged_ticks`) after the warm-up, over every run (a last partial block shorter
    than half a block is dropped). The statistic runs on every tick, as in a run; only the
    ticks it is read at are the judged ones."""
    out = {n: [] for n in RESIDUALS}
    for r in runs:
        dt = float(r.t[1] - r.t[0])
        k0 = int(round(WARMUP_S / dt))
        nb = int(round(block_s / dt))
        z, d = evaluation.normalised_signals(r.columns, r.t, normalisation, r.extra,
                                             with_drift=True)
        judged = judged_ticks(r, envelope)[k0:]
        inside = judged_ticks(r, envelope, held=False)[k0:]
        for n in RESIDUALS:
            g = np.maximum(*evaluation.cusum(z[n], k0, d[n]))[k0:]
            g = g[judged if n in evaluation.HELD_RESIDUALS else inside]
            for b in range(0, len(g), nb):
                blk = g[b:b + nb]
                if len(blk) >= nb // 2:
                    out[n].append(float(blk.max()))
    return {n: np.asarray(v) for n, v in out.items()}


@dataclass(frozen=True)
class TailFit:
    """The exponential tail of a residual's block maxima and the threshold it gives."""

    u: float             #: the tail's start (the TAIL_QUANTILE quantile), spread-ticks
    p_u: float           #: share of block maxima above u
    beta: float          #: the exponential's scale the threshold uses (at its confidence bound)
    max_seen: float      #: the largest block maximum
    blocks: int
    threshold: float     #: h for the residual's share of the budget
    beta_hat: float = math.nan   #: mean excess over u (the scale's estimate), spread-ticks
    confidence: float | None = None   #: the level of the bound ``beta`` is taken at (None: beta_hat)

    def exceedance(self, h: float) -> float:
        """Fitted probability that a block's maximum exceeds ``h``."""
        if h <= self.u:
            return self.p_u
        return self.p_u * math.exp(-(h - self.u) / self.beta)

    def to_dict(self) -> dict:
        return {"u": self.u, "p_u": self.p_u, "beta": self.beta, "beta_hat": self.beta_hat,
                "confidence": self.confidence, "exceedances": self.exceedances,
                "max_seen": self.max_seen, "blocks": self.blocks, "threshold": self.threshold}

    @property
    def exceedances(self) -> int:
        """Block maxima above ``u`` (the tail's sample size)."""
        return int(round(self.p_u * self.blocks))


def fit_tail(maxima: np.ndarray, rate_per_hour: float, block_s: float = BLOCK_S,
             confidence: float | None = DESIGN_CONFIDENCE) -> TailFit:
    """Exponential tail above the :data:`TAIL_QUANTILE` quantile and the threshold at which the
    fitted rate of blocks exceeding it is ``rate_per_hour`` (module docstring), with the tail's
    scale at its upper ``confidence`` bound (None: at its estimate)."""
    m = np.sort(np.asarray(maxima, dtype=float))
    u = float(np.quantile(m, TAIL_QUANTILE))
    exc = m[m > u] - u
    p_u = len(exc) / len(m)
    # mean excess; a tail of identical maxima (e.g. all zero) has no spread: one spread-tick
    beta_hat = float(exc.mean()) if len(exc) and exc.mean() > 0 else 1.0
    beta = beta_hat
    if confidence is not None and len(exc):
        k = 2 * len(exc)
        beta = k * beta_hat / chi2_quantile(1.0 - confidence, k)
    p_target = rate_per_hour * block_s / 3600.0
    h = u + beta * math.log(p_u / p_target) if p_u > p_target else u
    return TailFit(u, p_u, beta, float(m[-1]), len(m), max(h, float(m[-1]), MIN_THRESHOLD),
                   beta_hat, confidence)


def design_thresholds(runs: Sequence[NominalRun], normalisation: Normalisation,
                      budget_per_hour: float = BUDGET_PER_HOUR,
                      residuals: Sequence[str] = RESIDUALS, envelope=None) -> dict[str, TailFit]:
    """CUSUM thresholds for ``budget_per_hour`` false alarms over the whole detector, split
    equally over ``residuals`` (module docstring), per hour of judged time (:func:`judged_ticks`,
    inside ``envelope`` where one is given)."""
    maxima = block_maxima(runs, normalisation, envelope=envelope)
    share = budget_per_hour / len(residuals)
    return {n: fit_tail(maxima[n], share) for n in residuals}


def false_alarms(runs: Sequence[NominalRun], normalisation: Normalisation,
                 thresholds: Mapping[str, float]) -> dict:
    """Fault-free runs that alarmed (any residual's CUSUM beyond its threshold), per residual."""
    alarmed, first = 0, {n: 0 for n in RESIDUALS}
    hours = 0.0
    for r in runs:
        env = evaluation.cusum_envelopes(r.columns, r.t, normalisation, r.extra)
        hours += r.hours
        ks = {n: int(np.searchsorted(env[n], thresholds[n], side="right")) for n in RESIDUALS}
        k = min(ks.values())
        if k < len(r.t):
            alarmed += 1
            first[min(ks, key=ks.get)] += 1
    return {"runs": len(runs), "alarmed_runs": alarmed, "simulated_hours": hours,
            "false_alarms_per_hour": alarmed / hours if hours else math.nan,
            "first_residual": {n: c for n, c in first.items() if c}}
