"""The wheel encoders' evidence: is the fault in a motor or a wheel rather than at a boundary?

The four encoders (``y.w_fl, y.w_fr, y.w_rl, y.w_rr``, rad/s) read the real wheels. Neither a
chassis-sensor fault nor an input fault (both motors of a side get the same voltage) changes how
fast a side's front wheel turns against its rear wheel; a motor or a wheel fault does. The
evidence, per side, is the front-rear difference relative to the mean wheel speed,
``delta = (w_front - w_rear) / mean(w)``, in non-overlapping 1 s blocks of straight driving
(where skid steering does not slip the wheels against each other). A sequential test per side
(:func:`sequential_test`: Wald's SPRT on the blocks after the onset against their median before
it) decides "changed" or "no change" as soon as the blocks suffice, for a change of the smallest
drivetrain fault of interest (:func:`change_of_interest`, from the model's traction law) with the
error rates :data:`WRONG_RATE` and :data:`MISS_RATE`, and says "undecided" at the cap,
:data:`WINDOW_S` after the onset (:func:`relative_speed_change`). :func:`speed_change` is the same
test on the measured speed against the encoders' ground speed. The fixed-window rule
(:func:`window_change`, :func:`window_speed_change`: medians over the whole window against
thresholds read off runs) confirms a withdrawal and decides at the cap
(:func:`analytic_model.evaluation._drivetrain`; docs/detection.md has why: with ``field``
sensors the tests alone withdrew right findings).

What the faults do to ``delta`` (``python benchmarks/studies/encoder_signatures.py``: the 176
cached runs of ``benchmarks/studies/isolation_compare.py``, the serpentine and the lawnmower,
ideal and ``default`` sensors, measured with the 20 s medians this module used before its tests):

- fault-free, input and sensor faults: ``|change|`` at most 0.012 (0.0068 for the inputs);
- ``motor.<w>:gain=0.5``: the side of ``w`` by 0.038 to 0.17, the other by under 0.005 (16/16);
- ``motor.<w>:open``: nothing above 0.008 on 7 of 8 runs; ``motor.fr:open`` on the serpentine
  (ideal) -0.076, the opposite sign of ``motor.fr:gain``;
- ``motor.<w>:resistance=2``: nothing above 0.001 (a doubled resistance halves stall torque and
  back-EMF braking alike, so the wheels stay matched on a straight);
- ``wheel.<w>:radius=0.9``: both sides by 0.028 to 0.12 with the same sign (16/16): the smaller
  wheel unloads its diagonal partner on the rigid chassis, so the wheels of the diagonal move,
  and ``wheel.fl`` looks like ``wheel.rr`` (``wheel.fr`` like ``wheel.rl``); the sign changes
  with the route.

So the encoders tell *that* the fault is in the drivetrain, the side of a motor fault, and the
diagonal of a wheel fault, but on these runs never one motor or one wheel: :func:`drivetrain`
names candidates, never a location.

This module never imports mujoco.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Mapping

import numpy as np

from .signals import trailing_mean

WHEELS: tuple[str, ...] = ("fl", "fr", "rl", "rr")
COLUMNS: tuple[str, ...] = tuple(f"y.w_{w}" for w in WHEELS)
SIDE = {"fl": "left", "rl": "left", "fr": "right", "rr": "right"}

#: Straight stretch: the 1 s mean of the |measured yaw rate| under this, rad/s (a third of the
#: normalisation's turn threshold, :data:`analytic_model.evaluation.TURN_RATE`, keeps the wheels'
#: skid out: the measured fault-free spread of the front-rear difference on such stretches is
#: 0.001 to 0.01 of the wheel speed, against 0.12 over the whole run). (Read from the encoders
#: instead, a radius fault, which changes one wheel's speed by 10 %, would leave no stretch
#: straight.)
STRAIGHT_RATE = 0.05
#: ... and the measured speed (1 s mean) over this, m/s (a stopped rover's ratios are 0/0).
STRAIGHT_SPEED = 0.2
#: The sequential tests read non-overlapping blocks of this length, s: the 1 s trailing mean at a
#: block's last tick is the block's mean, which carries the encoder quantisation only as the
#: count error at the block's two ends (docs/detection.md, "Motor current").
BLOCK_S = 1.0
#: The longest the tests wait after the onset, s (the cap: still undecided then, the verdict is
#: "undecided"); the first :data:`SETTLE_S` after the onset is skipped (the onset's own block is
#: only partly faulty, and the estimated onset may be late by a fraction of it). Before the onset
#: the reference reads the same span back, ending the caller's ``gap_s`` before it.
WINDOW_S = 20.0
SETTLE_S = 1.0
#: Straight blocks needed before the onset for a reference: two, the fewest with a spread (of
#: two, the median is their mean and the MAD half their difference); the spread's error from so
#: few is carried by its upper confidence bound (:data:`SPREAD_Z`: 2.36 times the estimate at
#: two blocks, 1.43 at twenty). Without a reference the encoders do not judge.
MIN_PRE_BLOCKS = 2

#: The fixed-window rule (:func:`window_change`, :func:`window_speed_change`): a withdrawal by the
#: sequential tests is confirmed by it on the same blocks' span, and a test still undecided at
#: the cap is decided by it over the whole :data:`WINDOW_S` (docs/detection.md: held out, the
#: sequential tests alone withdrew half the design-size findings with ``field`` sensors).
#: Straight ticks needed on each side of the onset (1 s: a median over 100 ticks).
MIN_TICKS_S = 1.0
#: A side's front-rear difference has changed when its median moved by more than this many of
#: its spreads before the onset (robust: 1.4826 MAD) ...
CHANGE_Z = 5.0
#: ... and by more than this fraction of the mean wheel speed. Measured
#: (benchmarks/studies/encoder_signatures.py, 176 runs): the input and sensor faults move it by
#: 0.012 at most (``sensor.u:noise=0.1`` with ``default`` noise; a 0.1 rad/s gyro bias 0.011: the
#: measured yaw rate that picks the straight stretches lies), the fault-free runs by under 0.001;
#: the drivetrain faults that move it at all by 0.028 or more (``motor.<w>:gain=0.5``,
#: ``wheel.<w>:radius=0.9``, one ``motor.fr:open``). 0.02 sits between, 1.6 times the first and
#: 1.4 times under the second. Held out (benchmarks/tools/encoder_held_out.py, random-110 to
#: 113): input and speed-sensor faults 0.0025 at most with ideal and default sensors, but 0.0212 with
#: field ones (held back by CHANGE_Z alone), fault-free 0.013 (field). A rule read off runs (issue
#: 30 wants it derived); kept because the derived test does not hold with ``field`` sensors.
CHANGE_MIN = 0.02
#: One side's change against the other's that separates a motor (one side) from a wheel radius
#: (both sides, the diagonal; measured ratios: motors under 0.05, wheels 0.85 to 1.0).
OTHER_SIDE_RATIO = 0.5
#: The spread is taken at its upper one-sided 95 % bound, the confidence of the threshold design
#: (:data:`analytic_model.design.DESIGN_CONFIDENCE`): ``z`` of the normal quantile 0.95 ...
SPREAD_Z = 1.6449
#: ... with the normalised MAD's asymptotic relative standard error for Gaussian data,
#: ``sqrt(1 / (2 e))`` with ``e`` = 0.3675 its efficiency against the standard deviation
#: (Huber & Ronchetti, Robust Statistics, 2nd ed.): 1.166 / sqrt(n).
MAD_REL_SE = 1.1664
#: The tests' error rates, from the isolation's targets (issue 30: design-size faults >= 95 %
#: isolated and none wrong). A wrong "no change" on a drivetrain fault keeps a boundary finding,
#: a wrong location: :data:`WRONG_RATE` per test, so that a campaign of a hundred drivetrain
#: faults (``motors-held-out`` has 96) expects 0.1 wrong ones, the expectation the false-alarm
#: budget gives its 10 h acceptance campaign (:data:`analytic_model.design.BUDGET_PER_HOUR`). A
#: wrong "changed" on a boundary fault withdraws a right finding (not isolated, never wrong):
#: :data:`MISS_RATE` for the whole check, a tenth of the 5 % of findings the bar may miss, split
#: over its one-sided tests by a union bound (two signs per side, two sides).
WRONG_RATE = 1e-3
MISS_RATE = 0.005
#: The smallest drivetrain fault of interest: a wheel whose rolling radius is 0.9 of nominal (the
#: design size of ``wheel.<w>:radius``; the design ``motor.<w>:gain=0.5`` moves the model's
#: front-rear difference 17 times as much, :func:`change_of_interest`).
RADIUS_OF_INTEREST = 0.9


def _balance(solve_for, v: float) -> float:
    """Bisection for the chassis speed at which the four wheels' traction forces balance."""
    lo, hi = 0.0, 4.0 * v
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if solve_for(mid) > 0.0:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


@lru_cache(maxsize=16)
def change_of_interest(traction_factor: float, radius_ratio: float = RADIUS_OF_INTEREST) -> float:
    """The change of ``delta`` on the faulty side that one wheel of ``radius_ratio`` times the
    nominal radius makes on a steady straight, from the model's traction law: the H1 of the
    sequential test (the smallest drivetrain change of interest).

    Per wheel, the motor's force at the rim ``k (r w0 - r w)`` (``w0`` its no-load speed, ``k``
    its back-EMF damping) passes through a longitudinal slip damping ``c (rho r w - v)`` to the
    chassis; the calibration's traction factor is ``gamma = c / (c + k)``
    (:attr:`analytic_model.params.RoverParams.traction_factor`). A wheel of radius ``rho r``
    gets the force ``k r (w0 - w) / rho`` from its motor, so ``w = (k w0 / rho + c v / r) /
    (k / rho + c rho)``; the chassis speed ``v`` balances the four forces (a steady straight:
    the rolling resistance is a fraction of a newton against tens). With the shipped
    ``gamma`` = 0.247 and ``rho`` = 0.9 this is 0.024 (measured on the serpentine and the
    lawnmower: 0.028 to 0.12, ``benchmarks/studies/encoder_signatures.py``; the model leaves out
    the load the smaller wheel moves to its diagonal).
    """
    g = float(traction_factor)
    if not 0.0 < g < 1.0 or not 0.0 < radius_ratio:
        raise ValueError(f"traction factor {g} outside (0, 1) or radius ratio {radius_ratio} <= 0")
    k, c, r, w0 = 1.0, g / (1.0 - g), 1.0, 1.0
    rho = (radius_ratio, 1.0, 1.0, 1.0)         # fl faulty; fl, fr, rl, rr

    def w_of(v: float, p: float) -> float:
        return (k * w0 / p + c * v / r) / (k / p + c * p)

    def net(v: float) -> float:
        return sum(c * (p * r * w_of(v, p) - v) for p in rho)

    v = _balance(net, r * w0)
    w = [w_of(v, p) for p in rho]
    mean = sum(w) / 4.0
    return abs((w[0] - w[2]) / mean)


@dataclass(frozen=True)
class Sequential:
    """One sequential decision (:func:`sequential_test`) on block values after an onset.

    Attributes
    ----------
    decision : int or None
        +1 / -1: a change of at least the tested shift up / down (H1); 0: no change (H0 on both
        signs); None: undecided (the cap, or the log's end, came first).
    k : int
        The last tick the decision read: the deciding block's last tick (undecided: the last
        block read, or the onset's tick if none was).
    want : int
        The tick it asks for: ``k`` once decided or capped; the next block's last tick, past the
        log, where the log ended first.
    estimate : float
        The mean shift over the blocks read (NaN without one).
    spread : float
        The noise scale of one block the test used: the robust spread (1.4826 MAD) of the
        blocks before at its upper confidence bound (:data:`SPREAD_Z`), or ``floor``.
    blocks : int
        Straight blocks read after the onset.
    """

    decision: int | None
    k: int
    want: int
    estimate: float
    spread: float
    blocks: int


def wald_limits(alpha: float, beta: float) -> tuple[float, float]:
    """Wald's thresholds ``(A, B)`` on the log likelihood ratio: accept H1 at ``>= A =
    ln((1 - beta) / alpha)``, H0 at ``<= B = ln(beta / (1 - alpha))`` (then the error rates are
    at most ``alpha / (1 - beta)`` and ``beta / (1 - alpha)``, Wald 1945)."""
    if not (0.0 < alpha < 1.0 and 0.0 < beta < 1.0 and alpha + beta < 1.0):
        raise ValueError(f"error rates alpha={alpha}, beta={beta} outside (0, 1)")
    return math.log((1.0 - beta) / alpha), math.log(beta / (1.0 - alpha))


def _runs(straight: np.ndarray, lo: int, hi: int, n: int) -> tuple[list[int], int]:
    """The last ticks of the non-overlapping blocks of ``n`` consecutive straight ticks in
    ``[lo, hi]``, taken in order as they complete (causal: a block is known at its last tick),
    and the straight ticks already counted toward the next one at ``hi``."""
    ends, run = [], 0
    for k in range(max(lo, 0), hi + 1):
        run = run + 1 if straight[k] else 0
        if run == n:
            ends.append(k)
            run = 0
    return ends, run


def _blocks(straight: np.ndarray, t: np.ndarray, onset_s: float, gap_s: float = 0.0):
    """``(k_on, pre, post, k_cap, k_next)``: the onset's tick; the last ticks of the straight
    blocks before it (over :data:`WINDOW_S` ending ``gap_s`` before it, none before 5 s), of
    those after it (from
    :data:`SETTLE_S` on, up to the cap, :data:`WINDOW_S`, or the log's end); the cap's tick
    (past the log where it ends first) and the earliest tick the next block could end where the
    log ends before the cap (else None)."""
    dt = float(t[1] - t[0])
    n = max(1, int(round(BLOCK_S / dt)))
    k_on = int(np.searchsorted(t, onset_s - 1e-9 * dt))
    w = int(round(WINDOW_S / dt))
    k5 = int(np.searchsorted(t, 5.0 - 1e-9 * dt))
    k_ref = k_on - int(round(gap_s / dt))
    pre, _ = _runs(straight, max(k5, k_ref - w + 1), min(k_ref, len(t) - 1), n)
    k_cap = k_on + w
    post, run = _runs(straight, k_on + int(round(SETTLE_S / dt)) + 1, min(k_cap, len(t) - 1), n)
    k_next = None
    if k_cap > len(t) - 1:
        k_next = min(k_cap, len(t) - 1 + n - run)
    return k_on, pre, post, k_cap, k_next


def quantisation(counts_per_rev: int | None) -> float:
    """The spread of one block's mean wheel speed from the encoders' count alone, rad/s: the
    count never loses position, so a block mean errs by the rounding at its two ends, each
    uniform over one count ``q = 2 pi / counts``: ``q / (T sqrt 6)`` (0 for ideal encoders,
    ``counts_per_rev`` None)."""
    if counts_per_rev is None:
        return 0.0
    return 2.0 * math.pi / counts_per_rev / (BLOCK_S * math.sqrt(6.0))


def sequential_test(x: np.ndarray, straight: np.ndarray, t: np.ndarray, onset_s: float,
                    shift: float, alpha: float, beta: float,
                    floor: float = 0.0, gap_s: float = 0.0) -> Sequential | None:
    """Wald's SPRT, per sign, of "no change" against "a change of ``shift``" in the block means
    of ``x`` on straight blocks after ``onset_s``, against their median before it.

    ``x[k]`` is the trailing mean over one block (:data:`BLOCK_S`) ending at tick ``k``;
    ``straight[k]`` whether tick ``k`` is usable. The blocks are non-overlapping runs of
    straight ticks (:func:`_runs`). Each block after the onset adds ``(shift / s^2) (+-y -
    shift / 2)`` to the log likelihood ratio of its sign (``y`` the block's value minus the
    median before, ``s`` the blocks' robust spread before: Gaussian blocks, the mean-shift SPRT
    of Basseville & Nikiforov ch. 2). A sign whose ratio reaches ``A`` accepts its change
    (``decision`` +-1, at that block); the test says "no change" (0) once both signs' ratios
    fell to ``B`` (at the later). Blocks stop at :data:`WINDOW_S` after the onset (the cap):
    undecided then, ``decision`` None. ``alpha`` is each sign's chance of a change on an unchanged signal, ``beta`` its
    chance of "no change" on a change of ``shift`` (:func:`wald_limits`). None without
    :data:`MIN_PRE_BLOCKS` straight blocks before the onset (no reference). ``floor``: the
    least spread of one block (the encoders' quantisation, :func:`quantisation`), taken where
    the blocks before spread less (quantised blocks can repeat one value). ``gap_s``: the
    reference ends this long before ``onset_s`` (an estimated onset may be late).
    """
    k_on, pre, post, k_cap, k_next = _blocks(straight, t, onset_s, gap_s)
    if len(pre) < MIN_PRE_BLOCKS:
        return None
    ref = np.asarray(x, dtype=float)[pre]
    mu = float(np.median(ref))
    # the spread at its upper confidence bound (the MAD's relative standard error is
    # MAD_REL_SE / sqrt(n) for Gaussian blocks): taken at its estimate, an estimate from a few
    # blocks that came out low would make every block count for more than it is worth
    s = max(float(1.4826 * np.median(np.abs(ref - mu)))
            * (1.0 + SPREAD_Z * MAD_REL_SE / math.sqrt(len(ref))), floor)
    # A spread of 0 (identical blocks: ideal sensors on one steady straight) is the noise-free
    # limit of the test: each block decides on its side of shift / 2.
    s2 = max(s * s, 1e-12 * shift * shift)
    a_lim, b_lim = wald_limits(alpha, beta)
    done: set[int] = set()
    ys: list[float] = []
    for k in post:
        ys.append(float(x[k]) - mu)
        m = len(ys)
        d = float(np.median(ys))
        # The shift's estimate after m blocks, the median after minus the median before (robust
        # on both sides: a block that caught the skid of a turn's start or end is an outlier,
        # not a shift), is Gaussian with variance (pi / 2) s^2 (1 / m + 1 / n) (the median's
        # asymptotic variance): its likelihood ratio, the reference's error integrated out.
        v = 0.5 * math.pi * s2 * (1.0 / m + 1.0 / len(ref))
        for sg in (+1, -1):
            if sg in done:
                continue
            llr = shift / v * (sg * d - 0.5 * shift)
            if llr >= a_lim:
                return Sequential(sg, k, k, d, s, m)
            if llr <= b_lim:
                done.add(sg)
        if len(done) == 2:
            return Sequential(0, k, k, d, s, m)
    # Not decided by the cap (or, so far, by the log's end): undecided.
    d = float(np.median(ys)) if ys else float("nan")
    if k_next is not None:          # the log ended before the cap: waiting for the next block
        return Sequential(None, len(t) - 1, k_next, d, s, len(ys))
    return Sequential(None, k_cap, k_cap, d, s, len(ys))


@dataclass(frozen=True)
class WheelEvidence:
    """Per side, the sequential decision on the front-rear relative speed difference after the
    onset (:func:`relative_speed_change`).

    Attributes
    ----------
    change : mapping of side -> float
        ``delta = (w_front - w_rear) / mean(w)``: its mean over the straight blocks read after
        the onset minus its median before (a fraction of the mean wheel speed); NaN where there
        is no reference.
    spread : mapping of side -> float
        Robust spread (1.4826 MAD) of the blocks' ``delta`` before the onset.
    wheel_change : mapping of wheel -> float
        Each wheel's relative speed ``w / mean(w) - 1``: mean over the blocks read minus the
        median before.
    changed : tuple of str
        The sides whose test accepted a change (H1).
    undecided : tuple of str
        The sides whose test decided nothing by the cap (or the log's end).
    k : int
        The last tick the decision read (the later side's deciding block).
    want : int
        The tick it asks for (past the log's end where the log ended undecided before the cap).
    """

    change: Mapping[str, float]
    spread: Mapping[str, float]
    wheel_change: Mapping[str, float]
    changed: tuple[str, ...]
    undecided: tuple[str, ...] = ()
    k: int = -1
    want: int = -1

    @property
    def readable(self) -> bool:
        return all(np.isfinite(v) for v in self.change.values())


def _means(extra: Mapping[str, np.ndarray], t: np.ndarray, yaw_bias: float, onset_s: float):
    dt = float(t[1] - t[0])
    n = max(1, int(round(BLOCK_S / dt)))
    w = {x: trailing_mean(np.asarray(extra[f"y.w_{x}"], dtype=float), n) for x in WHEELS}
    mean = sum(w.values()) / 4.0
    yu = trailing_mean(np.asarray(extra["y.u"], dtype=float), n)
    # the mean of |yaw rate|, not |mean|: a turn that reverses within the second (a zigzag's
    # switch) has a small mean yaw rate but skids the wheels as much as any turn
    yr = trailing_mean(np.abs(np.asarray(extra["y.r"], dtype=float) - yaw_bias * (t >= onset_s)),
                       n)
    return n, w, mean, yu, yr


def relative_speed_change(extra: Mapping[str, np.ndarray] | None, t: np.ndarray, onset_s: float,
                          shift: float, yaw_bias: float = 0.0,
                          counts_per_rev: int | None = None,
                          gap_s: float = 0.0) -> WheelEvidence | None:
    """The :class:`WheelEvidence` after ``onset_s`` (None without the encoder columns).

    Per side, :func:`sequential_test` on the block means of ``delta`` on straight blocks, for a
    change of ``shift`` (:func:`change_of_interest`): each sign's "changed" may be wrong with
    chance :data:`MISS_RATE` / 4, its "no change" on a change of ``shift`` with
    :data:`WRONG_RATE`. The evidence is decided once both sides are (or at the cap).
    ``yaw_bias``: a gyro bias (rad/s) from ``onset_s`` on, taken off the measured yaw rate that
    picks the straight stretches (the hypothesis being checked is a lying gyro: uncorrected, it
    picks the rover's turns as straights, where skid steering slips the wheels against each
    other). ``counts_per_rev``: the encoders' resolution (None: ideal), whose quantisation
    bounds a block's spread from below: ``delta``'s is ``sqrt 2`` wheels' over the mean wheel
    speed before the onset. ``gap_s``: the reference ends this long before the onset.
    """
    if extra is None or any(c not in extra for c in COLUMNS + ("y.u", "y.r")):
        return None
    n, w, mean, yu, yr = _means(extra, t, yaw_bias, onset_s)
    straight = (np.abs(yr) < STRAIGHT_RATE) & (yu > STRAIGHT_SPEED) & (np.abs(mean) > 1e-6)
    m = np.where(straight, mean, 1.0)
    k_on, pre, post, _, _ = _blocks(straight, t, onset_s, gap_s)
    floor = (math.sqrt(2.0) * quantisation(counts_per_rev) / float(np.median(np.abs(m[pre])))
             if pre else 0.0)
    change, spread, tests = {}, {}, {}
    for side, (f, r) in (("left", ("fl", "rl")), ("right", ("fr", "rr"))):
        tests[side] = sequential_test((w[f] - w[r]) / m, straight, t, onset_s, shift,
                                      MISS_RATE / 4.0, WRONG_RATE, floor, gap_s)
    if any(v is None for v in tests.values()):
        nan = float("nan")
        return WheelEvidence({sd: nan for sd in tests}, {sd: nan for sd in tests},
                             {x: nan for x in WHEELS}, (), (), k_on, k_on)
    k_dec = max(v.k for v in tests.values())
    want = max(v.want for v in tests.values())
    for sd, v in tests.items():
        change[sd], spread[sd] = v.estimate, v.spread
    # each wheel's share, over the blocks read up to the decision
    read = [k for k in post if k <= k_dec]
    wheel_change = {}
    for x in WHEELS:
        q = w[x] / m - 1.0
        wheel_change[x] = (float(np.mean(q[read]) - np.median(q[pre])) if read
                           else float("nan"))
    changed = tuple(sd for sd, v in tests.items() if v.decision in (-1, 1))
    undecided = tuple(sd for sd, v in tests.items() if v.decision is None)
    return WheelEvidence(change, spread, wheel_change, changed, undecided, k_dec, want)


def side_candidates(side: str) -> list[str]:
    """The motors and wheels of a side (``left``, ``right``)."""
    ws = [x for x in WHEELS if SIDE[x] == side]
    return [f"motor.{x}" for x in ws] + [f"wheel.{x}" for x in ws]


def drivetrain(ev: WheelEvidence) -> tuple[str | None, list[str], str]:
    """What the decided sides say (``ev.changed`` not empty): ``(location, candidates, kind)``.

    - One side changed, the other decided "no change" and moved under :data:`OTHER_SIDE_RATIO`
      of it: a motor of that side, not isolated, both motors the candidates. The sign does not tell which: a halved torque constant makes its
      wheel turn faster than its partner (``delta`` up for the front motor, down for the rear
      one on all 16 ``motor.<w>:gain=0.5`` runs), an open motor slower (``motor.fr:open`` on
      the serpentine, the one open motor that moved it), so the sign names the wheel only if
      the kind is known. Kind ``"unknown"``.
    - Both sides changed with the same sign: a wheel radius on the diagonal whose two wheels
      moved most (a smaller wheel unloads its diagonal partner on the rigid chassis; measured,
      the pattern of ``wheel.fl`` is that of ``wheel.rr``): not isolated, the two wheels the
      candidates, kind ``radius``.
    - Anything else (opposite signs; a side undecided): not isolated, every motor and wheel of
      the changed and the undecided sides.
    """
    sides = ev.changed
    if len(sides) == 1 and not ev.undecided:
        other = "right" if sides[0] == "left" else "left"
        if abs(ev.change[other]) < OTHER_SIDE_RATIO * abs(ev.change[sides[0]]):
            return None, [f"motor.{x}" for x in WHEELS if SIDE[x] == sides[0]], "unknown"
    if len(sides) == 2 and ev.change["left"] * ev.change["right"] > 0:
        wc = ev.wheel_change
        pair = (("fl", "rr") if abs(wc["fl"]) + abs(wc["rr"]) >= abs(wc["fr"]) + abs(wc["rl"])
                else ("fr", "rl"))
        return None, [f"wheel.{x}" for x in pair], "radius"
    out: list[str] = []
    for sd in ("left", "right"):
        if sd in sides or sd in ev.undecided:
            out += side_candidates(sd)
    return None, out, "unknown"


#: Nominal rolling radius of the wheels, m (``models/jackal.xml``; the onboard model's
#: :attr:`analytic_model.params.RoverParams.wheel_radius_m`).
WHEEL_RADIUS_M = 0.098


def speed_change(extra: Mapping[str, np.ndarray] | None, t: np.ndarray, onset_s: float,
                 shift: float, counts_per_rev: int | None = None,
                 gap_s: float = 0.0) -> Sequential | None:
    """After the onset, has the measured speed moved against the encoders' ground speed
    (``WHEEL_RADIUS_M mean(w)``)? :func:`sequential_test` on the block means of ``y.u -
    WHEEL_RADIUS_M mean(w)`` (m/s) on straight blocks, for a change of ``shift`` (the caller's
    smallest speed-sensor fault of interest). The roles of the errors are those of a speed-sensor
    finding: "moved" keeps it, so a wrong "moved" (each sign's ``alpha``) keeps a wrong location,
    :data:`WRONG_RATE` over both signs; a wrong "not moved" withdraws a right one,
    :data:`MISS_RATE`. None without encoders or a reference before the onset. The least block
    spread is the ground speed's quantisation (four wheels' mean: half one wheel's, times the
    radius)."""
    if extra is None or any(c not in extra for c in COLUMNS + ("y.u", "y.r")):
        return None
    n, w, mean, yu, yr = _means(extra, t, 0.0, onset_s)
    v = mean * WHEEL_RADIUS_M
    straight = (np.abs(yr) < STRAIGHT_RATE) & (v > STRAIGHT_SPEED)
    return sequential_test(yu - v, straight, t, onset_s, shift, WRONG_RATE / 2.0, MISS_RATE,
                           WHEEL_RADIUS_M * quantisation(counts_per_rev) / 2.0, gap_s)


def window_change(extra: Mapping[str, np.ndarray] | None, t: np.ndarray, onset_s: float,
                  end_s: float | None = None, yaw_bias: float = 0.0) -> WheelEvidence | None:
    """The fixed-window rule: per side, the median of ``delta`` (1 s means, on the straight ticks
    of the 1 s mean yaw rate) from :data:`SETTLE_S` after the onset to ``end_s`` (at most
    :data:`WINDOW_S` after it) against its median over the :data:`WINDOW_S` before, changed
    past both :data:`CHANGE_MIN` and :data:`CHANGE_Z` spreads (None without the encoders)."""
    if extra is None or any(c not in extra for c in COLUMNS + ("y.u", "y.r")):
        return None
    dt = float(t[1] - t[0])
    n = max(1, int(round(1.0 / dt)))
    w = {x: trailing_mean(extra[f"y.w_{x}"], n) for x in WHEELS}
    mean = sum(w.values()) / 4.0
    yu = trailing_mean(extra["y.u"], n)
    yr = trailing_mean(np.asarray(extra["y.r"], dtype=float) - yaw_bias * (t >= onset_s), n)
    straight = (np.abs(yr) < STRAIGHT_RATE) & (yu > STRAIGHT_SPEED) & (np.abs(mean) > 1e-6)
    m = np.where(straight, mean, 1.0)
    end = onset_s + WINDOW_S if end_s is None else min(end_s, onset_s + WINDOW_S)
    pre = straight & (t >= onset_s - WINDOW_S) & (t < onset_s) & (t >= 5.0)
    post = straight & (t >= onset_s + SETTLE_S) & (t <= end)
    ok = pre.sum() >= MIN_TICKS_S / dt and post.sum() >= MIN_TICKS_S / dt

    def moved(x: np.ndarray) -> tuple[float, float]:
        if not ok:
            return float("nan"), float("nan")
        a = float(np.median(x[pre]))
        return float(np.median(x[post])) - a, float(1.4826 * np.median(np.abs(x[pre] - a)))

    change, spread = {}, {}
    for side, (f, r) in (("left", ("fl", "rl")), ("right", ("fr", "rr"))):
        change[side], spread[side] = moved((w[f] - w[r]) / m)
    wheel_change = {x: moved(w[x] / m - 1.0)[0] for x in WHEELS}
    changed = tuple(sd for sd in change if np.isfinite(change[sd])
                    and abs(change[sd]) > max(CHANGE_MIN, CHANGE_Z * spread[sd]))
    return WheelEvidence(change, spread, wheel_change, changed)


#: A speed sensor agrees with the encoders unless the median of ``y.u / (r mean(w)) - 1`` on
#: the straights moved by more than this across the onset (the fixed-window rule). Measured
#: (benchmarks/studies/encoder_signatures.py): every ``sensor.u`` fault of the cached runs (offset
#: +-0.05 and +-0.2 m/s, gain 0.8, stuck) moves it by 0.05 or more; every other fault by 0.028 at
#: most (``motor.rr:gain=0.5``: the slip of the wheels changes; radius faults 0.006). 0.035 sits
#: between, 1.25 times the second and 1.4 times under the first. Held out
#: (benchmarks/tools/encoder_held_out.py, random-110 to 113): a halved or open motor moved it by
#: up to 0.044, so this margin does not hold out of sample (docs/detection.md).
SPEED_MIN = 0.035


def window_speed_change(extra: Mapping[str, np.ndarray] | None, t: np.ndarray, onset_s: float,
                        end_s: float | None = None) -> float | None:
    """The fixed-window rule's speed check: median of ``y.u / (WHEEL_RADIUS_M mean(w)) - 1`` on
    the straight ticks from :data:`SETTLE_S` after the onset to ``end_s`` (at most
    :data:`WINDOW_S`) minus the :data:`WINDOW_S` before (None without encoders or straights)."""
    if extra is None or any(c not in extra for c in COLUMNS + ("y.u", "y.r")):
        return None
    dt = float(t[1] - t[0])
    n = max(1, int(round(1.0 / dt)))
    v = sum(trailing_mean(extra[c], n) for c in COLUMNS) / 4.0 * WHEEL_RADIUS_M
    yu = trailing_mean(extra["y.u"], n)
    yr = trailing_mean(extra["y.r"], n)
    straight = (np.abs(yr) < STRAIGHT_RATE) & (v > STRAIGHT_SPEED)
    end = onset_s + WINDOW_S if end_s is None else min(end_s, onset_s + WINDOW_S)
    pre = straight & (t >= max(onset_s - WINDOW_S, 5.0)) & (t < onset_s)
    post = straight & (t >= onset_s + SETTLE_S) & (t <= end)
    if pre.sum() < MIN_TICKS_S / dt or post.sum() < MIN_TICKS_S / dt:
        return None
    q = yu / np.where(straight, v, 1.0) - 1.0
    return float(np.median(q[post]) - np.median(q[pre]))
