"""Isolation of the drivetrain faults from the model: each hypothesis predicts the current
residuals, a generalised likelihood ratio picks one (issue 30, "isolation from the model").

The residuals read are the four motor-current residuals ``r_i.<w> = y.i_<w> - ihat.<w>``
(:mod:`analytic_model.current`: ``ihat = (V - Ke N w) / R`` from the commanded voltage held over
the tick and that wheel's encoder). Each hypothesis is a fault injected into that law, the
DC motor of :mod:`mujoco_rover.plant`'s stateless ``<dcmotor>`` as the model knows it
(``R``, ``Ke = Kt = K``, ``N`` from :class:`analytic_model.params.RoverParams`); with ``w`` the
measured wheel speed and ``V`` the commanded voltage, the faulty motor's current and so its
residual are, exactly (no linearisation: the law is linear in ``w`` and ``V``):

================================  ===============================  ==========================
hypothesis                        current of the faulty motor(s)   ``r_i = theta * phi`` with
================================  ===============================  ==========================
``motor.<w>:gain=g`` (K -> g K)   ``(V - g K N w) / R``            ``phi = K N w / R``,
                                                                   ``theta = 1 - g``
``motor.<w>:resistance=s``        ``(V - K N w) / (s R)``          ``phi = ihat``,
                                                                   ``theta = 1 / s - 1``
``motor.<w>:open``                ``0``                            ``phi = ihat``,
                                                                   ``theta = -1`` (fixed)
``input.<side>:offset=f``         ``(V + f - K N w) / R``          ``phi = 1 / R`` on both
                                                                   motors of the side,
                                                                   ``theta = f``
``input.<side>:gain=c``           ``(c V - K N w) / R``            ``phi = V / R`` on both,
                                                                   ``theta = c - 1``
``wheel.<w>:radius``, sensors     the healthy law                  ``0`` on every motor
================================  ===============================  ==========================

and ``0`` on every other motor: the current law reads only that motor's own voltage and
encoder, so a fault elsewhere never moves a healthy motor's residual, whatever the closed loop
does with the wheels. The torque follows from the same law (``tau = N g K i``: ``g^2`` of the
healthy stall torque for a gain, ``1/s`` for a resistance, 0 open), which is what moves
``r_u`` and ``r_y`` (the side's lost torque reads as a voltage offset of
``(tau_f - tau) R / (2 K N)`` on the side's input residual); those residuals also move under
input and chassis-sensor faults, so the decision here reads the currents, where the hypotheses
differ, and leaves ``r_u`` and ``r_y`` to the detector's table. A radius fault predicts no
current residual: it is told from the motors by the currents staying at 0 while the encoders
change (:mod:`analytic_model.wheels`).

**Decision** (Basseville & Nikiforov, ch. 2 and 7: the GLR for a change of unknown time and
size in a linear regression). The ticks are grouped into blocks of :data:`BLOCK_S`; per block
and motor the mean residual, the mean regressor and the noise spread :func:`block_sigma`
derived from the sensor data sheets. For each hypothesis ``h`` and every window of 1 to
:data:`WINDOW_S` of whole blocks ending at the latest block, the weighted least-squares size
``theta`` and the log-likelihood ratio against "no fault" are differences of cumulative sums.
The field current sense's gain error and offset (drawn once per motor) are biases, not noise:
they are bounded by :data:`NUISANCE_SIGMAS` of their data-sheet spread, and the size must
exceed what such a bias could produce before it counts (:func:`_stats`). The encoder
quantisation enters the regressors and the residual with opposite signs; its known variance is
taken off the sums where the wheel's count moved and added to the information (errors in
variables; the comment in :func:`isolate` has the derivation). The alarm is the first block
where some hypothesis's GLR passes :func:`alarm_threshold` (the false-alarm budget by a union
bound). From then on, at each block, every hypothesis is fitted on one common window, from the
block after the best window's first block (the onset's block is only partly faulty) to the
latest, and the best is decided once every rival's GLR is at least :data:`SEPARATION` below it
(``open`` and ``resistance`` of one motor are nested: :func:`_nested`); when that window
reaches :data:`WINDOW_S` undecided, "not isolated" with the rivals' locations as candidates.
The verdict at block ``k`` reads only the ticks up to ``k``'s end: ``decided_s``.

This module is pure NumPy; it never imports mujoco.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Mapping

import numpy as np

from .. import current
from .. import wheels as _wheels
from ..params import RoverParams
from ..sensing import SENSES, CurrentSense

__all__ = ["AlarmStream", "CurrentSense", "SENSES", "Hypothesis", "HYPOTHESES", "Verdict", "block_sigma",
           "alarm_threshold", "isolate", "isolate_extra", "refine", "BLOCK_S", "WINDOW_S",
           "SEPARATION", "NUISANCE_SIGMAS"]

WHEELS = current.WHEELS
SIDES = ("left", "right")


# The onboard side's sensing data sheets (CurrentSense, SENSES) live in analytic_model.sensing,
# which imports nothing of the detector: the evaluation reads the encoders' counts from it too.

#: Block of the decision, s. A block mean of ``r_i`` carries the encoder quantisation as the
#: count error at its two ends only (the count never loses position): spread
#: ``(K N / R) q / (T_block sqrt 6)`` with ``q = 2 pi / 1280`` rad, 0.65 A / n for n ticks at
#: 100 Hz; at 25 ticks it is 0.026 A, about one ADC step (0.020 A), so a shorter block would be
#: dominated by the quantisation and a longer one decide less often than four times a second.
BLOCK_S = 0.25
#: Longest window searched back from each block, s, and so the longest wait for a decision:
#: the window the detector's encoders read after an onset (:data:`analytic_model.wheels.WINDOW_S`).
WINDOW_S = 20.0
#: Shortest window, s: the detector's persistence (:data:`analytic_model.evaluation.PERSISTENCE_S`).
MIN_WINDOW_S = 0.5
#: The field sense's per-motor offset and gain error are bounded at this many of their spreads:
#: a run has eight such draws, and the chance that any exceeds 4 sigma is 8 x 6.3e-5 = 5e-4.
NUISANCE_SIGMAS = 4.0
#: A hypothesis is decided once every rival's log-likelihood ratio is at least this far below
#: its own: posterior odds of 1000 : 1 against each rival with equal priors (ln 1000).
SEPARATION = math.log(1000.0)
#: The ideal preset's spread floor, A: the law is exact there (``tests/test_current.py``: 1e-9 A,
#: float rounding of currents of tens of amperes); the floor is a thousand times that and a
#: twenty-thousandth of one ADC step, so the statistic stays finite.
IDEAL_FLOOR_A = 1e-6
#: The share of the detector's false-alarm budget this test takes: one residual's share of the
#: eight the design splits the budget over (:func:`analytic_model.design.design_thresholds`).
BUDGET_SHARE = 1.0 / 8.0


@dataclass(frozen=True)
class Hypothesis:
    """One fault hypothesis: its location and kind, the motors whose residual it moves (indices
    into :data:`WHEELS`), its regressor (``"emf"``: ``K N w / R``; ``"ihat"``; ``"one"``:
    ``1 / R``; ``"volt"``: ``V / R``), the feasible range of ``theta`` (from the fault's
    definition: a factor is positive) and a fixed ``theta`` (``open``) or None."""

    location: str
    kind: str
    motors: tuple[int, ...]
    regressor: str
    theta_range: tuple[float, float] = (-math.inf, math.inf)
    fixed: float | None = None

    @property
    def name(self) -> str:
        return f"{self.location}:{self.kind}"

    def size(self, theta: float) -> float | None:
        """The fault's size in its own unit from ``theta`` (None for ``open``)."""
        if self.fixed is not None:
            return None
        if self.kind == "gain" and self.location.startswith("motor."):
            return 1.0 - theta
        if self.kind == "resistance":
            return 1.0 / (1.0 + theta) if theta > -1.0 else math.inf
        if self.kind == "gain":
            return 1.0 + theta
        return theta            # input offset, V


def _hypotheses() -> tuple[Hypothesis, ...]:
    out: list[Hypothesis] = []
    for i, w in enumerate(WHEELS):
        # a gain g > 0 (g = 0 is open): theta = 1 - g < 1; a resistance s > 0: theta > -1
        out.append(Hypothesis(f"motor.{w}", "gain", (i,), "emf", (-math.inf, 1.0)))
        out.append(Hypothesis(f"motor.{w}", "resistance", (i,), "ihat", (-1.0, math.inf)))
        out.append(Hypothesis(f"motor.{w}", "open", (i,), "ihat", fixed=-1.0))
    for s, side in enumerate(SIDES):
        ms = tuple(i for i, x in enumerate(current.SIDE_INDEX) if x == s)
        out.append(Hypothesis(f"input.{side}", "offset", ms, "one"))
        out.append(Hypothesis(f"input.{side}", "gain", ms, "volt", (-1.0, math.inf)))
    return tuple(out)


#: Every hypothesis the currents test (``docs/detection.md``, "Motors from the model": adding a
#: location is a hypothesis here plus its injection into the model's law).
HYPOTHESES: tuple[Hypothesis, ...] = _hypotheses()


@lru_cache(maxsize=64)      # a pure function of three numbers: 200 bisection steps each call
def alarm_threshold(budget_per_hour: float, dt: float, n_hypotheses: int = len(HYPOTHESES)) -> float:
    """The GLR threshold for ``budget_per_hour`` false alarms (this test's share), by a union
    bound over every test made: per block, every window length and every hypothesis. Under no
    fault and Gaussian block noise, ``2 GLR`` of a one-parameter hypothesis is chi-squared with
    one degree of freedom, and the bounded-bias and fixed-size forms never exceed it; so the
    threshold is ``z^2 / 2`` with ``P(|Z| > z)`` the budget over the tests per hour. The block
    noise is lighter-tailed than Gaussian (the quantisation is bounded) and the tests are
    strongly dependent, so the bound is conservative."""
    n_blocks = max(1, int(round(BLOCK_S / dt)))
    blocks_per_h = 3600.0 / (n_blocks * dt)
    windows = int(round(WINDOW_S / (n_blocks * dt)))      # 1 to WINDOW_S blocks
    alpha = budget_per_hour / (blocks_per_h * windows * n_hypotheses)
    lo, hi = 0.0, 40.0          # erfc(z / sqrt 2) = alpha by bisection
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if math.erfc(mid / math.sqrt(2.0)) > alpha:
            lo = mid
        else:
            hi = mid
    return 0.5 * hi * hi


def block_sigma(p: RoverParams, sense: CurrentSense, dt: float, n_ticks: int) -> float:
    """Spread of one block mean of ``r_i`` without a fault, A: the encoder quantisation (the
    count error at the block's two ends, each uniform over one count: ``(K N / R) q / (n dt
    sqrt 6)``), the sense's white noise and ADC rounding over ``n`` ticks, and the ideal floor."""
    var = IDEAL_FLOOR_A ** 2 + (sense.white_a ** 2 + sense.lsb_a ** 2 / 12.0) / n_ticks
    return math.sqrt(var + _quant_sigma(p, sense, dt, n_ticks) ** 2)


def _quant_sigma(p: RoverParams, sense: CurrentSense, dt: float, n_ticks: int) -> float:
    if not sense.counts_per_rev:
        return 0.0
    q = 2.0 * math.pi / sense.counts_per_rev
    return p.motor_ke_v_s_per_rad * p.gear_ratio / p.motor_resistance_ohm * q / (
        n_ticks * dt * math.sqrt(6.0))


@dataclass
class Verdict:
    """What the currents say. ``alarm_s``: the first block end where a hypothesis passed the
    threshold (None: no evidence, the other fields empty). ``location``, ``kind``: the decided
    hypothesis (None where not isolated); ``onset_s``, ``size`` (the fault's own unit; None for
    ``open``), ``decided_s``: the last tick the verdict read; ``candidates``: the rivals'
    locations when not isolated (and their ``kinds``); ``glr``: each hypothesis's statistic at
    the decision."""

    alarm_s: float | None = None
    location: str | None = None
    kind: str | None = None
    onset_s: float | None = None
    size: float | None = None
    decided_s: float | None = None
    residual: str | None = None
    #: the decided hypothesis's ``theta`` and its standard error ``1 / sqrt(C)`` (Gaussian
    #: block noise; the bias bound ``beta`` not included)
    theta: float | None = None
    theta_sigma: float | None = None
    theta_bias: float | None = None
    candidates: list[str] = field(default_factory=list)
    kinds: list[str] = field(default_factory=list)
    glr: dict[str, float] = field(default_factory=dict)

    @property
    def drivetrain(self) -> bool:
        """The verdict is (or its candidates are all) a motor."""
        locs = [self.location] if self.location else self.candidates
        return bool(locs) and all(x.startswith("motor.") for x in locs)


def _block_means(x: np.ndarray, n: int) -> np.ndarray:
    m = (len(x) // n) * n
    return x[:m].reshape(-1, n, *x.shape[1:]).mean(axis=1)


def _stats(A, C, D, lo, hi, fixed):
    """The GLR of one hypothesis for windows with sums ``A = sum w phi r``, ``C = sum w phi^2``,
    ``D = sum w |phi| b`` (``b`` the bias bound per block): the weighted least-squares ``theta =
    A / C``, clipped to its feasible range; the bias a bounded nuisance could give it, ``beta = D /
    C``; the GLR ``(|theta| - beta)+^2 C / 2`` where theta is free (at the clipped ``theta``: ``theta
    A - theta^2 C / 2`` shrunk by the bias the same way), and for a fixed ``theta`` that value
    less the free fit's distance to it, so a fixed hypothesis is never above the free one."""
    live = C > 0
    C = np.where(live, C, 1.0)
    A = np.where(live, A, 0.0)
    th = A / C
    beta = D / C
    thc = np.clip(th, lo, hi)
    # the log-likelihood ratio at thc, the least-squares fit projected into its range
    g_free = thc * A - 0.5 * thc * thc * C
    ex = np.maximum(np.abs(thc) - beta, 0.0)
    scale = np.where(np.abs(thc) > 0, ex / np.maximum(np.abs(thc), 1e-300), 0.0)
    g = g_free * scale * scale
    if fixed is not None:
        dist = np.maximum(np.abs(th - fixed) - beta, 0.0)
        g = 0.5 * th * th * C * (np.maximum(np.abs(th) - beta, 0.0) / np.maximum(np.abs(th), 1e-300)) ** 2 \
            - 0.5 * dist * dist * C
        thc = np.full_like(th, fixed)
    return np.where(live, g, -np.inf), thc


def isolate(p: RoverParams, t: np.ndarray, U: np.ndarray, W: np.ndarray, I: np.ndarray,
            noise: str = "none", start_s: float = 5.0,
            budget_per_hour: float | None = None) -> Verdict:
    """The currents' verdict (:class:`Verdict`) over one run.

    Parameters
    ----------
    p : RoverParams
        The model: ``motor_resistance_ohm``, ``motor_ke_v_s_per_rad``, ``gear_ratio``.
    t : ndarray (N,)
        Tick times, s (uniform).
    U : ndarray (N, 2)
        Commanded voltages, row ``k`` held over ``[t_k, t_k+1)``.
    W, I : ndarray (N, 4)
        Encoder speeds (rad/s) and measured currents (A), ``fl fr rl rr``.
    noise : str
        The sensor preset (:data:`SENSES`); an unknown preset raises ``ValueError``.
    start_s : float
        Blocks before this are not read (the detector's warm-up).
    budget_per_hour : float, optional
        The detector's false-alarm budget (default :data:`analytic_model.design.BUDGET_PER_HOUR`);
        this test takes :data:`BUDGET_SHARE` of it.
    """
    if noise not in SENSES:
        raise ValueError(f"motors.isolate: unknown sensor preset {noise!r}")
    if budget_per_hour is None:
        from ..design import BUDGET_PER_HOUR
        budget_per_hour = BUDGET_PER_HOUR
    sense = SENSES[noise]
    t = np.asarray(t, dtype=float)
    U = np.asarray(U, dtype=float)
    W = np.asarray(W, dtype=float)
    I = np.asarray(I, dtype=float)
    if len(t) < 2:
        return Verdict()
    dt = float(t[1] - t[0])
    R = p.motor_resistance_ohm
    emf = p.motor_ke_v_s_per_rad * p.gear_ratio
    n = max(1, int(round(BLOCK_S / dt)))
    k0 = int(np.ceil(start_s / dt))
    b = _blocks(p, sense, n, U, W, I, k0)
    if b is None or b.nb < 2:
        return Verdict()
    # per hypothesis the cumulative sums of its block terms; the GLR of window [j, k] is a
    # difference of them
    sums = [tuple(np.concatenate([[0.0], np.cumsum(x)]) for x in acd)
            for acd in _terms(p, sense, dt, n, b)]
    return _verdict(t, k0, n, b.nb, sums, alarm_threshold(budget_per_hour * BUDGET_SHARE, dt),
                    R, lambda a, e: (b.r[a:e], b.ihat[a:e], emf * W[a:e] / R, b.V[a:e] / R,
                                     b.valid[a:e]))


def _verdict(t: np.ndarray, k0: int, n: int, nb: int, sums, lam: float, R: float, ticks,
             ka: int | None = None, onset_block: np.ndarray | None = None) -> Verdict:
    """:func:`isolate`'s decision on the running sums of its block terms: ``sums[h]`` the
    ``(a, c, d)`` sums of hypothesis ``h`` over the ``nb`` blocks from tick ``k0`` (blocks of
    ``n`` ticks), from 0; ``lam`` the alarm threshold; ``ticks(a, e)`` the per-tick ``(r, ihat,
    K N w / R, V / R, valid)`` of ticks ``a .. e - 1`` (the onset's least squares reads two
    blocks of them). ``ka``: the first block past the threshold where the caller knows it (the
    tick form, :class:`AlarmStream`, tests each block as it ends), else found here; with it,
    ``onset_block`` where the caller has it: per block from ``ka`` on, the first block of the
    window that gave its largest GLR (:func:`_detect`'s second array; each block's reads the
    sums up to it only)."""
    dt = float(t[1] - t[0])
    sums = np.asarray(sums, dtype=float)          # (hypotheses, 3, nb + 1)
    t_end = t[k0 + n - 1: k0 + nb * n: n]
    t_start = t[k0: k0 + nb * n: n]
    jmin = max(1, int(round(MIN_WINDOW_S / (n * dt))))
    jmax = max(jmin, int(round(WINDOW_S / (n * dt))))

    # detection: for each block k the largest GLR over the windows of 1 to jmax blocks ending
    # at k (a fault from the window's first block on) and over the hypotheses; each block's
    # reads the sums up to it only, so from a known first alarm on the later blocks suffice
    if ka is None:
        best, onset_block = _detect(sums, np.arange(nb), jmax)
        over = np.flatnonzero(best > lam)
        if not len(over):
            return Verdict()
        ka = int(over[0])
    elif onset_block is None:
        _, onset_block = _detect(sums, np.arange(ka, nb), jmax)
        onset_block = np.concatenate((np.zeros(ka, dtype=onset_block.dtype), onset_block))
    out = Verdict(alarm_s=float(t_end[ka]))
    # isolation: every hypothesis on the same window, from the block after the onset's (the
    # onset's own block is only partly faulty) to k, once it holds jmin blocks; the first block
    # that decides ends it. The windows of a chunk of blocks at once (element-wise: the floats
    # of one window at a time), chunks from the alarm on, doubling.
    lo, size = ka, 16
    while lo < nb:
        hi = min(nb, lo + size)
        done = _decide_blocks(out, t, k0, n, nb, sums, R, ticks, onset_block, jmin, jmax,
                              t_end, t_start, lo, hi)
        if done:
            return out
        lo, size = hi, 2 * size
    return out


def _decide_blocks(out: Verdict, t, k0, n, nb, sums, R, ticks, onset_block, jmin, jmax,
                   t_end, t_start, lo: int, hi: int) -> bool:
    """:func:`_verdict`'s isolation over the blocks ``lo .. hi - 1``: fills ``out`` and returns
    True at the first that decides."""
    H = len(HYPOTHESES)
    ks = np.arange(lo, hi)
    js = np.minimum(onset_block[lo:hi] + 1, ks)      # an empty window is skipped below
    G, TH, CW, DW = _glr_all(sums, js, ks)      # (H, blocks) each
    # the blocks that can decide: a window long enough (or the longest) and, where it is not
    # the longest, at most one rival (none, or the one _nested may set aside); the others are
    # passed over by the test below as they would be one by one
    cols = np.arange(len(ks))
    lead = np.argmax(G, axis=0)
    rival = G[lead, cols][None, :] - G < SEPARATION
    rival[lead, cols] = False
    size = ks - (onset_block[lo:hi] + 1) + 1
    longest_all = (size >= jmax) | (ks == nb - 1)
    can = ((size >= jmin) | longest_all) & (size >= 1) & \
        (longest_all | (rival.sum(axis=0) <= 1))
    for i in np.flatnonzero(can).tolist():
        k = int(ks[i])
        j = int(onset_block[k]) + 1
        longest = k - j + 1 >= jmax or k == nb - 1
        if k - j + 1 < jmin and not longest:
            continue
        if k - j + 1 < 1:
            continue
        g, th = G[:, i], TH[:, i]
        h = int(np.argmax(g))
        rivals = [x for x in range(H) if x != h and g[h] - g[x] < SEPARATION]
        h, rivals = _nested(h, rivals)
        if rivals and not longest:
            continue
        hyp = HYPOTHESES[h]
        out.decided_s = float(t_end[k])
        out.glr = {HYPOTHESES[x].name: float(g[x]) for x in range(H)}
        locs = list(dict.fromkeys([hyp.location] + [HYPOTHESES[x].location for x in rivals]))
        if len(locs) > 1:
            out.candidates = locs
            out.kinds = list(dict.fromkeys([hyp.kind] + [HYPOTHESES[x].kind for x in rivals]))
            return True
        out.location = hyp.location
        out.kind = hyp.kind if not rivals else "unknown"
        out.residual = f"r_i.{WHEELS[hyp.motors[0]]}"
        out.size = hyp.size(float(th[h]))
        if hyp.fixed is None:
            c_h, d_h = float(CW[h, i]), float(DW[h, i])
            out.theta, out.theta_sigma, out.theta_bias = float(th[h]), c_h ** -0.5, d_h / c_h
        out.onset_s = _onset(t, k0, n, j - 1, hyp, float(th[h]), R, ticks,
                             float(t_start[j - 1]))
        return True
    return False


@dataclass
class _Blocks:
    """The per-tick and per-block quantities of :func:`isolate` (blocks from tick ``k0``)."""

    ihat: np.ndarray
    r: np.ndarray
    V: np.ndarray
    valid: np.ndarray
    nb: int
    rb: np.ndarray
    ok: np.ndarray
    ib: np.ndarray
    eb: np.ndarray
    vb: np.ndarray
    yb: np.ndarray
    moving: np.ndarray


def _blocks(p: RoverParams, sense: CurrentSense, n: int, U, W, I, k0: int) -> _Blocks | None:
    """The block means :func:`isolate` decides on, from tick ``k0`` (None: fewer than 2)."""
    R = p.motor_resistance_ohm
    emf = p.motor_ke_v_s_per_rad * p.gear_ratio
    ihat = current.predict(p, U, W)
    r = I - ihat
    V = np.zeros_like(ihat)
    V[1:] = U[:-1][:, current.SIDE_INDEX]
    # start on a block boundary after the warm-up; a block with a NaN or a saturated reading
    # (the sense no longer reports the current) carries no weight for that motor
    sl = slice(k0, None)
    valid = np.isfinite(r) & (np.abs(I) < sense.full_scale_a - 0.5 * sense.lsb_a)
    rb = _block_means(np.where(valid, r, 0.0)[sl], n)
    if len(rb) < 1:
        return None
    ok = _block_means(valid[sl].astype(float), n) > 1.0 - 1e-9
    ib = _block_means(np.where(valid, ihat, 0.0)[sl], n)
    eb = _block_means(np.where(valid, emf * W / R, 0.0)[sl], n)
    vb = _block_means(np.where(valid, V / R, 0.0)[sl], n)
    yb = _block_means(np.where(valid, I, 0.0)[sl], n)
    moving = _block_means((np.nan_to_num(W) != 0.0)[sl].astype(float), n) > 0.0
    return _Blocks(ihat, r, V, valid, len(rb), rb, ok, ib, eb, vb, yb, moving)


def _terms(p: RoverParams, sense: CurrentSense, dt: float, n: int, b: _Blocks) -> list:
    """Per hypothesis, the block terms ``(a, c, d)`` whose window sums are the GLR's
    (:func:`_stats`): ``a = sum w phi r``, ``c = sum w phi^2``, ``d = sum w |phi| bound``."""
    R = p.motor_resistance_ohm
    sig = block_sigma(p, sense, dt, n)
    sq = _quant_sigma(p, sense, dt, n)
    wgt = np.where(b.ok, 1.0 / sig ** 2, 0.0)                       # (B, 4)
    bound = NUISANCE_SIGMAS * (sense.gain_sigma * np.abs(b.yb) + sense.offset_sigma_a)
    reg = {"emf": b.eb, "ihat": b.ib, "one": np.where(b.ok, 1.0 / R, 0.0), "volt": b.vb}
    # errors in variables: the block's quantisation error n enters ihat with the sign opposite
    # to its entry in r (E[ihat r] = -sq^2) and K N w / R with the same (E = +sq^2): taken off
    # the sum, on the blocks where that wheel's count moved (a wheel at rest reads exactly 0: no
    # quantisation error). Without a fault the corrected term's variance is at most
    # w (phi_true^2 + 1.4 sq^2) per block (phi r = -(phi_true + n) n; the fourth moment of the
    # two-ends count error, a triangular law, is 2.4 sq^4), and w phi^2 estimates
    # w (phi_true^2 + sq^2), so the information is w (phi^2 + sq^2): then 2 GLR stays under a
    # chi-squared where phi is near 0 (a wheel creeping or reversing), where subtracting sq^2
    # would divide by a vanishing sum. The size is shrunk by phi^2 / (phi^2 + sq^2): 1e-3 for a
    # current of 1 A.
    eiv = {"emf": sq ** 2, "ihat": -sq ** 2, "one": 0.0, "volt": 0.0}
    out = []
    for hyp in HYPOTHESES:
        ms = list(hyp.motors)
        phi, w = reg[hyp.regressor][:, ms], wgt[:, ms]
        e = eiv[hyp.regressor] * b.moving[:, ms]
        a = (w * (phi * b.rb[:, ms] - e)).sum(axis=1)
        c = (w * (phi * phi + np.abs(e))).sum(axis=1)
        d = (w * np.abs(phi) * bound[:, ms]).sum(axis=1)
        out.append((a, c, d))
    return out


_REGRESSORS = ("emf", "ihat", "one", "volt")


def _terms_all(p: RoverParams, sense: CurrentSense, dt: float, n: int, b: _Blocks,
               reg_index: np.ndarray, motor_mask: np.ndarray) -> np.ndarray:
    """:func:`_terms` of every hypothesis at once: ``(blocks, hypotheses, 3)``, the terms
    ``(a, c, d)`` side by side. Each hypothesis's products are formed on all four motors and the
    motors it does not move are set to 0 before the sum over motors: ``x + 0`` is ``x``, so the
    sums are :func:`_terms`' (the same floats, tests/test_onboard_speed.py). ``reg_index``
    (hypotheses,) the regressor of each (:data:`_REGRESSORS`), ``motor_mask`` (hypotheses, 4)
    the motors it moves."""
    R = p.motor_resistance_ohm
    sig = block_sigma(p, sense, dt, n)
    sq = _quant_sigma(p, sense, dt, n)
    wgt = np.where(b.ok, 1.0 / sig ** 2, 0.0)                       # (B, 4)
    bound = NUISANCE_SIGMAS * (sense.gain_sigma * np.abs(b.yb) + sense.offset_sigma_a)
    reg = np.stack((b.eb, b.ib, np.where(b.ok, 1.0 / R, 0.0), b.vb))   # (4 regressors, B, 4)
    eiv = np.array((sq ** 2, -sq ** 2, 0.0, 0.0))                      # as _terms' eiv
    phi = reg[reg_index].transpose(1, 0, 2)                            # (B, H, 4)
    e = eiv[reg_index][None, :, None] * b.moving[:, None, :]
    w = wgt[:, None, :]
    keep = motor_mask[None, :, :]
    a = np.where(keep, w * (phi * b.rb[:, None, :] - e), 0.0).sum(axis=2)
    c = np.where(keep, w * (phi * phi + np.abs(e)), 0.0).sum(axis=2)
    d = np.where(keep, w * np.abs(phi) * bound[:, None, :], 0.0).sum(axis=2)
    return np.stack((a, c, d), axis=2)


def _glr(sums, h: int, j, k):
    """The GLR of hypothesis ``h`` over the windows of blocks ``[j, k]`` (arrays), its size,
    and the window's ``C`` and ``D`` sums."""
    cA, cC, cD = sums[h]
    A, Cc, Dd = cA[k + 1] - cA[j], cC[k + 1] - cC[j], cD[k + 1] - cD[j]
    g, th = _stats(A, Cc, Dd, *HYPOTHESES[h].theta_range, HYPOTHESES[h].fixed)
    return np.where(Cc > 0, g, -np.inf), th, Cc, Dd


def _glr_all(cs: np.ndarray, j: np.ndarray, k: np.ndarray):
    """:func:`_glr` of every hypothesis at once, on the windows ``[j, k]`` (arrays of one
    length): ``(g, theta, C, D)``, each (hypotheses, windows). ``cs`` (hypotheses, 3, blocks +
    1) the running sums. :func:`_stats`' expressions with each hypothesis's range and fixed
    size as a column, element-wise, so the same floats as one hypothesis and one window at a
    time (tests/test_motor_isolation.py)."""
    lo, hi, fixed, is_fixed = (x[:, None] for x in _HYP_COLUMNS)
    A = cs[:, 0, k + 1] - cs[:, 0, j]
    Cc = cs[:, 1, k + 1] - cs[:, 1, j]
    D = cs[:, 2, k + 1] - cs[:, 2, j]
    live = Cc > 0
    C = np.where(live, Cc, 1.0)
    A = np.where(live, A, 0.0)
    th = A / C
    beta = D / C
    thc = np.clip(th, lo, hi)
    g_free = thc * A - 0.5 * thc * thc * C
    ex = np.maximum(np.abs(thc) - beta, 0.0)
    scale = np.where(np.abs(thc) > 0, ex / np.maximum(np.abs(thc), 1e-300), 0.0)
    g = g_free * scale * scale
    dist = np.maximum(np.abs(th - fixed) - beta, 0.0)
    gf = 0.5 * th * th * C * (np.maximum(np.abs(th) - beta, 0.0) / np.maximum(np.abs(th), 1e-300)) ** 2 \
        - 0.5 * dist * dist * C
    g = np.where(is_fixed, gf, g)
    thc = np.where(is_fixed, fixed, thc)
    return np.where(live, g, -np.inf), thc, Cc, D


def _detect(sums, ks: np.ndarray, jmax: int) -> tuple[np.ndarray, np.ndarray]:
    """For each block of ``ks``: the largest GLR over the windows of 1 to ``jmax`` blocks ending
    there and over the hypotheses, and the first block of the window that gave it."""
    # compiled (analytic_model.onboard.kernel_frames: the same floats) where the onboard
    # object has loaded the kernels; the one-pass form alone does not import numba for it (its
    # import and the cache's load, about 0.5 s of CPU, are a hundred such calls)
    kf = _kernels(load=False)
    if kf is not None:
        ks = np.asarray(ks, dtype=np.int64).reshape(-1)
        best = np.empty(len(ks))
        onset_block = np.empty(len(ks), dtype=int)
        kf.detect(np.array(sums, dtype=float), ks, int(jmax), *_HYP_COLUMNS, best, onset_block)
        return best, onset_block
    K = np.asarray(ks)[:, None]
    J = K - np.arange(jmax)[None, :]                  # window [J, K], 1 to jmax blocks
    inside = J >= 0
    Jc = np.where(inside, J, 0)
    nk = len(ks)
    best = np.full(nk, -np.inf)
    onset_block = np.zeros(nk, dtype=int)
    for h in range(len(HYPOTHESES)):
        g = np.where(inside, _glr(sums, h, Jc, K)[0], -np.inf)
        li = np.argmax(g, axis=1)
        gk = g[np.arange(nk), li]
        upd = gk > best
        best[upd] = gk[upd]
        onset_block[upd] = (np.asarray(ks) - li)[upd]
    return best, onset_block


#: The hypotheses' ranges and fixed sizes, per hypothesis, as the compiled kernels take them.
_HYP_COLUMNS = (np.array([h.theta_range[0] for h in HYPOTHESES], dtype=float),
                np.array([h.theta_range[1] for h in HYPOTHESES], dtype=float),
                np.array([0.0 if h.fixed is None else h.fixed for h in HYPOTHESES], dtype=float),
                np.array([h.fixed is not None for h in HYPOTHESES]))
_KF = None


def _kernels(load: bool = True):
    """:mod:`analytic_model.onboard.kernel_frames` where numba compiles it, else None (the
    NumPy forms here run: ``MUJOCO_ROVER_JIT=0``, or numba missing). ``load=False``: only if
    something has loaded it already in this process (None otherwise)."""
    global _KF
    if _KF is None and not load:
        from ..onboard import kernel_frames
        return kernel_frames if kernel_frames._LOADED and kernel_frames.COMPILED else None
    if _KF is None:
        from ..onboard import kernel_frames
        _KF = kernel_frames if kernel_frames.load() else False
    return _KF or None


class AlarmStream:
    """:func:`isolate`'s alarm in tick form, for a rover: fed each block of the current test as
    it ends (:meth:`block`), it keeps the hypotheses' running sums of block terms (the ones
    :func:`isolate` forms with ``np.cumsum``, added in the same order) and tests the windows
    ending at the new block; ``alarm_s`` is then the first block end past the threshold, as
    :func:`isolate` gives it on the log so far."""

    def __init__(self, p: RoverParams, dt: float, noise: str, start_s: float = 5.0,
                 budget_per_hour: float | None = None):
        if noise not in SENSES:
            raise ValueError(f"motors.AlarmStream: unknown sensor preset {noise!r}")
        if budget_per_hour is None:
            from ..design import BUDGET_PER_HOUR
            budget_per_hour = BUDGET_PER_HOUR
        self.p, self.dt, self.sense = p, float(dt), SENSES[noise]
        self.n = max(1, int(round(BLOCK_S / dt)))
        self.k0 = int(np.ceil(start_s / dt))
        jmin = max(1, int(round(MIN_WINDOW_S / (self.n * dt))))
        self.jmax = max(jmin, int(round(WINDOW_S / (self.n * dt))))
        self.lam = alarm_threshold(budget_per_hour * BUDGET_SHARE, dt)
        # the hypotheses' running sums of (a, c, d), one row per block end (row 0: zeros),
        # side by side: (rows, hypotheses, 3); capacity doubled when full
        self._sums = np.zeros((64, len(HYPOTHESES), 3))
        # the hypotheses' ranges and fixed sizes as columns, for all of them at once
        self._lo = np.array([[h.theta_range[0]] for h in HYPOTHESES])
        self._hi = np.array([[h.theta_range[1]] for h in HYPOTHESES])
        self._is_fixed = np.array([[h.fixed is not None] for h in HYPOTHESES])
        self._fixed = np.array([[0.0 if h.fixed is None else h.fixed] for h in HYPOTHESES])
        self._back = np.arange(self.jmax)
        self._reg = np.array([_REGRESSORS.index(h.regressor) for h in HYPOTHESES])
        self._mask = np.array([[i in h.motors for i in range(len(WHEELS))] for h in HYPOTHESES])
        self.blocks = 0
        self.alarm_s: float | None = None
        #: the block whose end raised ``alarm_s`` (from 0, the first block from ``k0``)
        self.alarm_block: int | None = None
        # verdict(): per block the first block of its window of largest GLR, formed from block
        # _onset_from up to _onset_done
        self._onset_blocks = np.zeros(64, dtype=np.int64)
        self._onset_from, self._onset_done = -1, 0
        # the compiled form of block and best_last (analytic_model.onboard.kernel_frames: the
        # same floats; None where numba does not compile, MUJOCO_ROVER_JIT=0: the NumPy form)
        self._kf = _kernels()
        if self._kf is not None:
            sig = block_sigma(p, self.sense, self.dt, self.n)
            sq = _quant_sigma(p, self.sense, self.dt, self.n)
            R = p.motor_resistance_ohm
            self._kargs = (np.array(current.SIDE_INDEX, dtype=np.int64), self.n, R,
                           p.motor_ke_v_s_per_rad * p.gear_ratio,
                           self.sense.full_scale_a - 0.5 * self.sense.lsb_a, 1.0 / sig ** 2,
                           1.0 / R, np.array((sq ** 2, -sq ** 2, 0.0, 0.0))[self._reg],
                           self._reg.astype(np.int64), self._mask.copy(), NUISANCE_SIGMAS,
                           self.sense.gain_sigma, self.sense.offset_sigma_a)
            self._glr_args = (self.jmax, *_HYP_COLUMNS)

    def is_block_end(self, k: int) -> bool:
        """Does tick ``k`` end a block (blocks from tick ``ceil(start_s / dt)``)?"""
        return k >= self.k0 + self.n - 1 and (k + 1 - self.k0) % self.n == 0

    def block(self, t_end: float, U, W, I) -> bool:
        """Take the block ending at ``t_end``: ``U`` (n + 1, 2) the commands from the tick
        before the block to its last, ``W``, ``I`` (n + 1, 4) the encoders and currents over the
        same ticks. Returns whether the alarm is raised (at this block or before)."""
        U, W, I = (np.asarray(x, dtype=float) for x in (U, W, I))
        if self._kf is not None and U.shape == (self.n + 1, 2) and \
                W.shape == I.shape == (self.n + 1, 4):     # the compiled form reads n + 1 rows
            S = self._sums
            if self.blocks + 2 > len(S):
                S = self._sums = np.concatenate((S, np.zeros_like(S)))
            self._kf.currents_block(U, W, I, *self._kargs, S, self.blocks)
            self.blocks += 1
            if self.alarm_s is None and self.blocks >= 2 and self.best_last() > self.lam:
                self.alarm_s, self.alarm_block = float(t_end), self.blocks - 1
            return self.alarm_s is not None
        b = _blocks(self.p, self.sense, self.n, np.asarray(U, dtype=float),
                    np.asarray(W, dtype=float), np.asarray(I, dtype=float), 1)
        x = _terms_all(self.p, self.sense, self.dt, self.n, b, self._reg, self._mask)[0]
        S = self._sums
        if self.blocks + 2 > len(S):
            S = self._sums = np.concatenate((S, np.zeros_like(S)))
        S[self.blocks + 1] = S[self.blocks] + x      # the running sums, as np.cumsum adds them
        self.blocks += 1
        if self.alarm_s is None and self.blocks >= 2 and self.best_last() > self.lam:
            self.alarm_s, self.alarm_block = float(t_end), self.blocks - 1
        return self.alarm_s is not None

    def verdict(self, t, U, W, I) -> Verdict:
        """:func:`isolate`'s verdict on the log so far, decided on the running sums kept here
        rather than formed again from the whole log: ``t`` (N,), ``U`` (N, 2), ``W``, ``I``
        (N, 4) the log from tick 0 to the last block end fed (``N = k0 + blocks n``). The sums
        are :func:`isolate`'s floats (each block's terms added in its order), the later blocks'
        windows and the onset's two blocks of ticks are formed as it forms them, so the
        verdict is the same object field for field (tests/test_motor_isolation.py), at a cost
        that grows with the blocks after the alarm only."""
        t = np.asarray(t, dtype=float)
        nb = self.blocks
        if len(t) != self.k0 + nb * self.n:
            raise ValueError(f"motors.AlarmStream.verdict: a log of {len(t)} ticks, the blocks "
                             f"fed end at tick {self.k0 + nb * self.n - 1}")
        if nb < 2:
            return Verdict()
        cs = np.ascontiguousarray(self._sums[:nb + 1].transpose(1, 2, 0))   # (H, 3, nb + 1)
        # the tick form tests from the second block on; the one pass also the first block's
        # one-block window
        best0, _ = _detect(cs, np.array([0]), self.jmax)
        ka = 0 if best0[0] > self.lam else self.alarm_block
        if ka is None:
            return Verdict()
        # each block's window of largest GLR reads the sums up to it only: kept, and formed for
        # the blocks new since the last verdict
        ob = self._onset_blocks
        if len(ob) < nb:
            ob = self._onset_blocks = np.concatenate((ob, np.zeros(max(nb, 2 * len(ob)) - len(ob),
                                                                  dtype=ob.dtype)))
        a = max(ka, self._onset_done) if self._onset_from == ka else ka
        if a < nb:
            _, ob[a:nb] = _detect(cs, np.arange(a, nb), self.jmax)
        self._onset_from, self._onset_done = ka, nb
        p, sense = self.p, self.sense
        R = p.motor_resistance_ohm
        emf = p.motor_ke_v_s_per_rad * p.gear_ratio
        full = sense.full_scale_a - 0.5 * sense.lsb_a

        def ticks(a: int, e: int):
            # as _blocks forms them on the whole log: row k's voltage is the command of k - 1
            lo = max(a - 1, 0)
            Ua, Wa, Ia = (np.asarray(x[lo:e], dtype=float) for x in (U, W, I))
            ihat = current.predict(p, Ua, Wa)[a - lo:]
            Ws, Is = Wa[a - lo:], Ia[a - lo:]
            r = Is - ihat
            V = np.zeros_like(ihat)        # tick 0's: 0, as current.predict has it
            V[1 if a == 0 else 0:] = Ua[:-1][:, current.SIDE_INDEX]
            valid = np.isfinite(r) & (np.abs(Is) < full)
            return r, ihat, emf * Ws / R, V / R, valid

        return _verdict(t, self.k0, self.n, nb, cs, self.lam, R, ticks, ka=ka,
                        onset_block=ob[:nb])

    def best_last(self) -> float:
        """The largest GLR over the windows of 1 to ``jmax`` blocks ending at the last block and
        over the hypotheses: what :func:`_detect` gives for that block, all hypotheses and
        windows in one array (``(hypotheses, jmax)``; the same element-wise floats as
        :func:`_glr` and :func:`_stats` per hypothesis, tests/test_onboard_speed.py). It reads
        the last ``jmax + 1`` running sums only, so its cost does not grow with the run."""
        k = self.blocks - 1
        if self._kf is not None:
            return float(self._kf.best_last(self._sums, k, *self._glr_args))
        J = k - self._back                       # the windows' first blocks
        inside = J >= 0
        S = self._sums
        now, then = S[k + 1], S[np.where(inside, J, 0)]          # (H, 3), (jmax, H, 3)
        A, C, D = ((now[:, i][None, :] - then[:, :, i]).T for i in range(3))   # (H, jmax)
        live = C > 0
        Cl = np.where(live, C, 1.0)
        Al = np.where(live, A, 0.0)
        th = Al / Cl
        beta = D / Cl
        thc = np.clip(th, self._lo, self._hi)
        g_free = thc * Al - 0.5 * thc * thc * Cl
        ex = np.maximum(np.abs(thc) - beta, 0.0)
        scale = np.where(np.abs(thc) > 0, ex / np.maximum(np.abs(thc), 1e-300), 0.0)
        g = g_free * scale * scale
        if self._is_fixed.any():
            dist = np.maximum(np.abs(th - self._fixed) - beta, 0.0)
            gf = 0.5 * th * th * Cl * (np.maximum(np.abs(th) - beta, 0.0)
                                       / np.maximum(np.abs(th), 1e-300)) ** 2 \
                - 0.5 * dist * dist * Cl
            g = np.where(self._is_fixed, gf, g)
        g = np.where(live & inside[None, :], g, -np.inf)
        return float(g.max())


def _nested(h: int, rivals: list[int]) -> tuple[int, list[int]]:
    """``open`` is ``resistance`` at its bound (``s`` to infinity, ``theta = -1``): where the two
    of one motor are rivals, the one without a free size stands (the free one adds a parameter
    the data did not need: its GLR is within :data:`SEPARATION` of the fixed one's)."""
    hyp = HYPOTHESES[h]
    if hyp.kind not in ("open", "resistance"):
        return h, rivals
    other = next((x for x in rivals if HYPOTHESES[x].location == hyp.location
                  and HYPOTHESES[x].kind in ("open", "resistance")), None)
    if other is None:
        return h, rivals
    o, rs = (h, other) if hyp.kind == "open" else (other, h)
    return o, [x for x in rivals + [h] if x not in (o, rs)]


def _reg_tick(hyp: Hypothesis, ihat, emfw, vr, R):
    """The hypothesis's regressor per tick (N, 4)."""
    return {"emf": emfw, "ihat": ihat, "one": np.full_like(ihat, 1.0 / R), "volt": vr}[hyp.regressor]


def _onset(t, k0, n, j, hyp, theta, R, ticks, fallback):
    """The onset tick: the least-squares step from 0 to ``theta phi`` on the hypothesis's motors,
    over the block before the window's first and that first block (the window starts on a block
    boundary; the change lies within a block of it). ``ticks(a, e)``: the per-tick ``(r, ihat,
    K N w / R, V / R, valid)`` of ticks ``a .. e - 1`` (:func:`_verdict`)."""
    a = max(k0, k0 + (j - 1) * n)
    b = min(len(t), k0 + (j + 1) * n)
    if b - a < 2:
        return fallback
    r, ihat, emfw, vr, valid = ticks(a, b)
    phi = _reg_tick(hyp, ihat, emfw, vr, R)
    ms = list(hyp.motors)
    rr = np.where(valid[:, ms], r[:, ms], 0.0)
    pp = np.where(valid[:, ms], theta * phi[:, ms], 0.0)
    before = np.concatenate([[0.0], np.cumsum((rr ** 2).sum(axis=1))])
    after = np.concatenate([[0.0], np.cumsum(((rr - pp) ** 2).sum(axis=1))])
    cost = before + (after[-1] - after)
    return float(t[a + int(np.argmin(cost[:-1]))])


#: The key of a detector's ``extra`` under which a caller that has the currents' verdict on the
#: same log already (the onboard object, :meth:`AlarmStream.verdict`) hands it to the
#: ``combined`` detector (a :class:`Verdict`, or None: no current reading), which then uses it
#: instead of :func:`isolate_extra`'s (:func:`verdict_of`).
VERDICT_KEY = "currents.verdict"
#: What :func:`isolate_extra` reads of a detector's ``extra``.
EXTRA_COLUMNS: tuple[str, ...] = (("u.left", "u.right") + tuple(f"y.w_{w}" for w in WHEELS)
                                  + current.MEASURED)


def isolate_extra(extra: Mapping | None, t: np.ndarray, p: RoverParams | None = None,
                  start_s: float = 5.0) -> Verdict | None:
    """:func:`isolate` on a detector's ``extra`` (None without the currents, the encoders or the
    voltages, or with an unknown preset, or where the currents are NaN: no current sense)."""
    if extra is None or any(c not in extra for c in EXTRA_COLUMNS):
        return None
    noise = str(extra.get("noise", "none"))
    if noise not in SENSES:
        return None
    I = np.column_stack([np.asarray(extra[c], dtype=float) for c in current.MEASURED])
    if not np.isfinite(I).any():
        return None
    if p is None:
        from ..calibration import default_params
        p = default_params()
    U = np.column_stack([np.asarray(extra["u.left"], dtype=float),
                         np.asarray(extra["u.right"], dtype=float)])
    W = np.column_stack([np.asarray(extra[f"y.w_{w}"], dtype=float) for w in WHEELS])
    return isolate(p, t, U, W, I, noise, start_s)


def verdict_of(extra: Mapping | None, t: np.ndarray, p: RoverParams | None = None):
    """:func:`isolate_extra`'s verdict on ``extra`` and ``t``, or the one a caller that had it
    already on the same log handed in under :data:`VERDICT_KEY` (the onboard object, from its
    tick form's running sums: :meth:`AlarmStream.verdict`)."""
    if extra is not None and VERDICT_KEY in extra:
        return extra[VERDICT_KEY]
    return isolate_extra(extra, t, p)


_UNSET = object()


def refine(ev, extra: Mapping | None, t: np.ndarray, p: RoverParams | None = None,
           verdict=_UNSET):
    """The hook of the ``combined`` detector (:class:`analytic_model.detect.detectors.
    ResidualDetector`): where the currents decide a motor, that is the finding, whatever the
    boundary residuals said (single fault: the currents of a healthy motor cannot move, so a
    motor verdict excludes the input and sensor locations); where they cannot tell motors apart,
    not isolated with those motors as candidates. A motor verdict before the residuals' alarm
    (or without one) raises the alarm at the currents' alarm. Where the currents show nothing,
    the motors and input sides leave the candidates of an alarm without a finding: a radius
    fault or a sensor fault moves no current residual, a motor or input fault of the sizes the
    currents detect would. An input verdict names the side where the table could not
    (:func:`_side_from_currents`); else it leaves ``ev`` as it is. Returns ``ev`` (changed in
    place). ``verdict``: :func:`isolate_extra`'s answer on the same ``extra``, ``t``, ``p``
    where the caller has it already (None included); else it is computed here."""
    from ..evaluation import Finding
    v = verdict_of(extra, t, p) if verdict is _UNSET else verdict
    if v is None:
        return ev
    ev.currents = v
    if v.alarm_s is None:
        # no current moved: every motor and input hypothesis was tested and none passed, so
        # their locations leave the candidates of an alarm the table could not isolate (a
        # radius fault, which predicts no current residual, or a sensor), if any remain
        kept = [c for c in ev.candidates if not c.startswith(("motor.", "input."))]
        if not ev.findings and kept:
            ev.candidates = kept
        return ev
    if not v.drivetrain:
        return _side_from_currents(ev, v)
    if ev.first_alarm_s is None or v.alarm_s < ev.first_alarm_s:
        ev.first_alarm_s = v.alarm_s
    ev.later = []
    ev.pairs = []
    ev.isolated_s = v.decided_s
    ev.decided_s = v.decided_s      # the current law's verdict is the last thing read
    ev.waits_s = None               # the residuals' windows no longer matter
    if v.location is not None:
        ev.findings = [Finding(v.location, float(v.onset_s), None if v.size is None
                               else float(v.size), float(v.decided_s), str(v.residual),
                               str(v.kind), decided_s=float(v.decided_s))]
        ev.candidates = []
    else:
        ev.findings = []
        ev.candidates = list(v.candidates)
    return ev


def _side_from_currents(ev, v: Verdict):
    """An input verdict of the currents names the side where the residuals' table left it open
    or named the other side; it raises no alarm of its own (a supply that clips reads as an
    input side on the currents, so an input verdict alone is no fault: docs/detection.md).

    The residuals must have alarmed and their verdict be final (``waits_s`` None), and the
    currents' onset lie where the table itself would date that alarm's fault: within
    :data:`analytic_model.evaluation.ONSET_LOOKBACK_S` before the alarm (the span its onset is
    searched over) or :data:`~analytic_model.evaluation.ISOLATION_WINDOW_S` after it (the
    firings it calls one fault). Then, with the table's verdict "not isolated" and the
    verdict's side (or only that side's motors and wheels) its candidates, or with the
    table's finding on the other input side, the currents' finding replaces it (single fault:
    the current law of both motors of a side moves by the voltage the side lost, as
    ``phi = 1 / R`` or ``V / R`` predicts; a sensor or the other side moves neither), and the
    later findings built on the table's reading go, as a motor verdict's do. A channel's dropout is its own finding (the missing data) and
    stays. Where the table's finding is that side already, it stands (its size from ``r_u``,
    as the paper reads it). The finding's ``decided_s`` is the later of the two verdicts'."""
    from ..evaluation import ISOLATION_WINDOW_S, ONSET_LOOKBACK_S, Finding
    loc = v.location
    if (loc is None or not loc.startswith("input.") or ev.first_alarm_s is None
            or ev.waits_s is not None or v.onset_s is None or v.decided_s is None
            or not (ev.first_alarm_s - ONSET_LOOKBACK_S <= float(v.onset_s)
                    <= ev.first_alarm_s + ISOLATION_WINDOW_S)):
        return ev
    dropouts = [f for f in ev.findings if f.kind == "dropout"]
    own = [f for f in ev.findings if f.kind != "dropout"]
    if own:
        first = own[0]
        if not (first.location.startswith("input.") and first.location != loc):
            return ev
        decided = first.decided_s
    elif loc in ev.candidates or (ev.candidates and set(ev.candidates)
                                  <= set(_wheels.side_candidates(loc.split(".", 1)[1]))):
        # the side among the candidates, or the candidates that side's motors and wheels (the
        # encoders' front-rear difference moved on it): the currents' test rejected each motor
        # and a wheel's radius moves no current, so that side's voltage is what is left
        decided = ev.decided_s
    else:
        return ev
    decided = float(v.decided_s) if decided is None else max(float(decided), float(v.decided_s))
    ev.later = []
    ev.pairs = []
    ev.findings = [Finding(loc, float(v.onset_s), None if v.size is None else float(v.size),
                           decided, str(v.residual), str(v.kind), decided_s=decided)] + dropouts
    ev.candidates = []
    ev.decided_s = decided
    return ev
