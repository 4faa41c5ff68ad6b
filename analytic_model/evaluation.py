"""Residual evaluation and fault isolation: from residuals to a diagnosis (the onboard side).

Residual evaluation
-------------------
Each monitored residual is smoothed by a causal trailing mean (:data:`WINDOW_S`: 1 s for the
input and velocity residuals, whose per-tick values carry the contact chatter and the turn
spikes; 0.5 s for the pose residuals). The pose residuals are first taken over a bounded horizon
(:func:`bounded_pose`, :data:`POSE_HORIZON_S`): ``r(t) - r(t - H)``, the measured pose against
the pose ``H`` ago plus the displacement dead-reckoned since, so their fault-free spread is that
of ``H`` seconds of integrated velocity noise instead of a random walk over the run.

Each smoothed residual is then centred and divided by its fault-free spread
(:class:`Normalisation`), per noise preset and per manoeuvre context the onboard side sees
(:func:`context_index`: standing still, straight, turning), and a two-sided CUSUM (Page;
Basseville & Nikiforov ch. 2) with a drift per residual (:meth:`Normalisation.drift`) accumulates
it (:func:`cusum`). A residual *fires* when its statistic passes its threshold; nothing is
evaluated in the first :data:`WARMUP_S`. The normalisation and the thresholds are designed per
preset by ``mujoco-rover calibrate`` from nominal campaigns for a stated false-alarm budget
(:mod:`analytic_model.design`) and ship in the calibration file.

Signatures over the bounded horizon: a position or heading offset ``f`` shows whole in its pose
residual for ``H`` seconds and then leaves it (the sizing reads the recorded residual, which
keeps it); a velocity-sensor bias ``b`` ramps the pose residual it dead-reckons for ``H``
seconds, to ``b H``, and holds it there ("still growing" below means within those ``H`` s).

Isolation (the fault signature table, :mod:`analytic_model.signatures`)
-----------------------------------------------------------------------
The residuals that fire within :data:`ISOLATION_WINDOW_S` of the first alarm form the
signature; how each fired (step or ramp, sign, size relative to its threshold) is matched
against the fault signature table :data:`analytic_model.signatures.TABLE` (one row per fault:
the expected response of each residual), restricted to the monitored residuals, by one matcher
(:func:`analytic_model.signatures.match`: consistency, then specificity, priority and the
largest relative size as documented rules; several locations left: not isolated, with them as
candidates). ``docs/detection.md`` renders the table. The ``combined`` detector then reads the
wheel encoders (:mod:`analytic_model.wheels`, :func:`_drivetrain`) and, for the kinds ``noise``
and ``stuck``, the channel residuals' per-tick noise (:func:`_noise_kind`).

Onset and size: the onset is the change point of the isolating residual (per-tick values) in
the window from :data:`ONSET_LOOKBACK_S` before the alarm (and at most 1 s before its CUSUM's
last reset) to the alarm, the split that best separates two constant means (least squares, the
Gaussian GLR for a step of unknown size and time), or the last reset of the first alarm's CUSUM
where that is earlier; the magnitude is the mean of that residual from the onset to :data:`MAGNITUDE_WINDOW_S`
after that residual fired; a pose offset's size is the mean of the bounded residual over ``H``
from the onset, where it shows whole (the recorded residual's whole-run dead reckoning drifts
with noisy sensors). A gyro bias with the heading residual in its signature is timed and
sized from the heading residual's ramp instead (:func:`hinge`: it ramps at ``-b`` from the onset
for ``H`` s, while ``r_y.r`` carries ``b`` plus the turns' model mismatch). When the ``genisa.yaw_stuck`` flags are given (and some step is
stuck): an input residual joins the signature once its trailing mean and its mean over the
last non-stuck steps after the warm-up (:func:`observed_mean`) have both been beyond the
threshold together for the persistence time (on a straight stretch each side shows half of a
new motor fault; which side shows when the rover turns); an input fault's onset is the change
point of the sum ``r_u.left + r_u.right`` (it steps by a single input fault whole, stuck or
not), and its size the faulty side's mean from its first non-stuck step after the onset. No
local pre-fault baseline is subtracted: the residuals are unbiased in
fault-free runs (means within 0.03 V and 0.01 m, README), while the seconds before a fault may
hold a turn artefact (+0.10 V before the paper's input fault), which a local baseline would
carry into the estimate.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field, replace
from typing import Callable, Mapping, Sequence

import numpy as np

from . import signatures, wheels
from .envelope import THRESHOLDS as ENVELOPE_CLASSES
from .sensing import SENSES
from .signals import (INPUT_LOCATIONS, INPUT_RESIDUALS, LOCATION_RESIDUAL,  # noqa: F401
                      POSE_LOCATIONS, POSE_RESIDUALS, RESIDUALS, VELOCITY_RESIDUALS,
                      trailing_mean)

#: Trailing-mean window per residual, s.
WINDOW_S: dict[str, float] = {**{n: 1.0 for n in INPUT_RESIDUALS + VELOCITY_RESIDUALS},
                              **{n: 0.5 for n in POSE_RESIDUALS}}
PERSISTENCE_S = 0.5          #: isolation: an input residual's two views agree this long, s
WARMUP_S = 5.0               #: start-up transient ignored by the design and the detection, s
ISOLATION_WAIT_S = 1.5     #: isolation: how much longer an unisolated signature may wait, s
ISOLATION_WINDOW_S = 3.0     #: residuals firing this soon after the first alarm form the signature
ONSET_LOOKBACK_S = 6.0       #: change-point search reaches this far back from the alarm, s
MAGNITUDE_WINDOW_S = 8.0     #: magnitude averaged up to this long after the alarm, s (turn artefacts
                             #: average out over about one serpentine leg)
#: Horizon of the bounded pose residuals, s: the pose dead-reckoned from the velocity sensors over
#: the last H seconds only, from the measured pose H seconds ago (:func:`bounded_pose`).
POSE_HORIZON_S = 5.0
#: The least CUSUM drift kappa, in fault-free spreads: the statistic grows only while the
#: normalised residual stays beyond kappa (:func:`cusum`).
CUSUM_DRIFT = 2.0
#: The shift each residual's CUSUM is tuned to, in the residual's unit: the small faults of
#: issue 21 (0.35 V; 0.05 m/s; 0.03 rad/s; 0.3 m; 0.05 rad). Page's CUSUM is optimal for a
#: shift nu with drift nu / 2, so the drift per context is ``max(CUSUM_DRIFT, nu / (2 spread))``
#: spreads: a pose residual, whose spread is centimetres, ignores slow centimetre wander and
#: still takes a 0.3 m offset in a few ticks.
TARGET_SHIFT: dict[str, float] = {"r_u.left": 0.35, "r_u.right": 0.35, "r_y.u": 0.05,
                                  "r_y.v": 0.05, "r_y.r": 0.03, "r_y.x": 0.3, "r_y.y": 0.3,
                                  "r_y.psi": 0.05}
#: Normalised level the isolation tests read (the "beyond its threshold" of the signature table
#: and of :func:`analytic_model.signatures.shape`), in fault-free spreads.
ISOLATION_Z = 2.0 * CUSUM_DRIFT
#: Manoeuvre contexts of the normalisation (:func:`context_index`), in index order.
CONTEXTS: tuple[str, ...] = ("still", "stopping", "straight", "turning", "tight turn", "spin")
#: The contexts of a design made before tight turns and spins were told apart
#: (:meth:`Normalisation.from_dict` reads it).
_BEFORE_SHARP: tuple[str, ...] = CONTEXTS[:4]
STILL_V = 0.05               #: both commanded voltages within this of 0 V: stopped or stopping, V
STOP_SPEED = 0.05            #: |measured speed| (1 s trailing mean) above this with 0 V: stopping, m/s
TURN_RATE = 0.15             #: |measured yaw rate| (1 s trailing mean) above this: turning, rad/s
#: Tight turns and turns on the spot, as the manoeuvre classes of the envelope draw them
#: (:data:`analytic_model.envelope.THRESHOLDS`: the 1 s mean yaw rate past 0.4 rad/s, with the
#: mean speed at or past 0.2 m/s, or below it): the model's mismatch there is transient and
#: several times the gentle turns' (docs/model.md, per manoeuvre class), so their spreads are
#: learned apart rather than widening every turn's.
TIGHT_TURN_RATE = ENVELOPE_CLASSES["turn_radps"]
SPIN_SPEED = ENVELOPE_CLASSES["moving_mps"]
#: Contexts in which the detection holds its statistics (each CUSUM neither grows nor drains,
#: and the isolation reads no evidence there): the model's fault-free mismatch in tight turns and
#: turns on the spot is transient and correlated over seconds, several times a design-size
#: fault's signature (docs/model.md: the 1 s mean of ``r_u`` spreads 0.2-0.4 V there against
#: 0.06 V on straights), so a threshold set for those seconds would blind the detector
#: everywhere else. A fault that starts in one is found once the turn ends; ``diagnosis.json``
#: says how long detection was held (``envelope.detection_held_s``).
HELD_CONTEXTS: tuple[str, ...] = ("tight turn", "spin")
#: The longest stretch a held context is held, s: the guidance turns towards the next waypoint,
#: at most 180 degrees per manoeuvre, and at the slowest sharp rate (:data:`TIGHT_TURN_RATE`)
#: half a turn takes ``pi / 0.4`` = 7.9 s. A measured yaw rate that says the rover turns sharply
#: for longer is no manoeuvre of the guidance (a yaw-rate sensor fault, or a fault that spins the
#: rover): from then on the detection judges it instead of holding blind.
MAX_HELD_S = math.pi / TIGHT_TURN_RATE
#: The hold lasts this long after the sharp context ends, s: the detection signals of the
#: velocity and input residuals are 1 s trailing means (:data:`WINDOW_S`), so for that second
#: they still read the turn's mismatch (measured on the design spins: ``r_u.right`` at -1 V for
#: 2 s after a 2.3 rad/s spin, which alone set its threshold at 217 spread-ticks where the
#: bundled patterns' largest block maximum was 13). A judged tick's trailing mean then reads
#: no held tick. (The pose residuals' 5 s horizon is longer; their thresholds sit at
#: :data:`analytic_model.design.MIN_THRESHOLD` with the turns in the design.)
HELD_TAIL_S = max(WINDOW_S[n] for n in INPUT_RESIDUALS + VELOCITY_RESIDUALS)
#: The residuals a held context holds: the input and velocity residuals, whose 1 s means carry
#: the turns' mismatch. The pose residuals are judged in every turn: over their bounded horizon
#: the turns' mismatch stays within their CUSUM drift (designed with nothing held on the
#: `default` calibration campaign, route families and all, their statistics never left 0), and
#: a pose offset shows whole only for the horizon, so a hold could hide it whole (measured: a
#: 1 m ``sensor.x`` offset on a held-out tight zigzag missed, a 0.2 rad heading offset named
#: ``sensor.y``, with the pose residuals held too).
HELD_RESIDUALS: tuple[str, ...] = INPUT_RESIDUALS + VELOCITY_RESIDUALS
#: What the normalisation reads of ``extra`` (commanded voltages, measured speed and yaw rate).
CONTEXT_COLUMNS: tuple[str, ...] = ("u.left", "u.right", "y.u", "y.r")

def bounded_pose(x: np.ndarray, dt: float, horizon_s: float = POSE_HORIZON_S) -> np.ndarray:
    """The pose residual over a bounded horizon: ``r(t) - r(t - H)`` (``r(t)`` before ``H``).

    ``r_y.x = y_x - x_hat`` with ``x_hat`` dead-reckoned from the velocity sensors since the start
    (:class:`analytic_model.residuals.DriftBoundedGenerator`), so ``r(t) - r(t - H)`` is the
    measured position against the measured position ``H`` ago plus the dead-reckoned displacement
    over ``(t - H, t]``: its fault-free spread is that of ``H`` seconds of integrated velocity
    noise, bounded, not a random walk over the whole run. A position offset ``f`` at ``t0`` shows
    whole over ``[t0, t0 + H)`` and then leaves; a velocity bias ``b`` ramps it to ``b H`` and
    holds there. (The displacement is the whole-run dead reckoning's, so its heading is the
    dead-reckoned one: a gyro bias rotates it slowly, as before.)
    """
    x = np.nan_to_num(np.asarray(x, dtype=float))
    n = max(1, int(round(horizon_s / dt)))
    out = x.copy()
    out[n:] -= x[:-n]
    return out


#: The key of ``extra`` that lists the channel residuals whose measurement is held between
#: samples slower than the control rate (``r_y.u`` ... with the ``field`` GNSS at 10 Hz): the
#: onboard side knows its sensors' rates, as its target filter does (:func:`_noise_kind`).
HELD_KEY = "held_residuals"
#: The key of ``extra`` that holds the rover's motor voltage limit, V (its actuators' range,
#: which the onboard side knows as it knows its sensors' rates): the model's envelope at full
#: voltage (:func:`_implausible`) is taken there; 12 V (the Jackal's) where absent.
VOLTAGE_LIMIT_KEY = "voltage_limit_v"
#: What the heading-anchored position signals read of ``extra`` (:func:`anchored_position`).
POSITION_COLUMNS: tuple[str, ...] = ("y.x", "y.y", "y.psi")
#: The heading anchor of :func:`anchored_position` is the heading residual's mean over this long
#: before the window, s, on the ticks with a fresh heading: ten 10 Hz GNSS headings (the
#: ``field`` preset's 0.005 rad each: 0.0016 rad, 8 mm over a 5 m window, against 25 mm from one
#: sample).
ANCHOR_S = 1.0


def fresh_mean(x: np.ndarray, fresh: np.ndarray, n: int) -> np.ndarray:
    """Causal mean of ``x`` over the ticks of the last ``n`` where ``fresh`` is true; where none
    is, the last such mean (0 before the first)."""
    x = np.nan_to_num(np.asarray(x, dtype=float))
    f = np.asarray(fresh, dtype=bool)
    c = np.concatenate(([0.0], np.cumsum(np.where(f, x, 0.0))))
    m = np.concatenate(([0], np.cumsum(f)))
    k = np.arange(1, len(x) + 1)
    lo = np.maximum(k - n, 0)
    cnt = m[k] - m[lo]
    out = np.where(cnt > 0, (c[k] - c[lo]) / np.maximum(cnt, 1), np.nan)
    # hold the last defined mean across stretches without a fresh sample
    idx = np.where(np.isfinite(out), np.arange(len(out)), -1)
    idx = np.maximum.accumulate(idx)
    return np.where(idx >= 0, out[np.maximum(idx, 0)], 0.0)


def anchored_position(columns: Mapping[str, np.ndarray], extra: Mapping[str, np.ndarray],
                      dt: float, horizon_s: float = POSE_HORIZON_S) -> tuple[np.ndarray, np.ndarray]:
    """The position residuals over the bounded horizon, with the dead-reckoned displacement
    turned to the measured heading at the window's start.

    :func:`bounded_pose` compares the measured displacement over ``(t - H, t]`` with the
    dead-reckoned one, ``D = dx_hat``, whose heading is the whole run's dead reckoning: its error
    ``e_psi`` (the first heading measurement's noise, then the gyro's integrated noise and bias)
    has no bound, and it turns ``D`` by ``e_psi``: ``|D| e_psi`` of position error, 5 m x 0.01
    rad = 5 cm at 1 m/s after 90 s of the ``field`` gyro (measured), and growing with the run.
    Here ``D`` is turned by ``delta``, the heading residual ``r_y.psi = psi_meas - psi_hat``
    averaged over :data:`ANCHOR_S` before ``t - H`` on the ticks whose heading is a fresh sample
    (``y.psi`` changed: a heading held between 10 Hz fixes lags by up to 0.1 s, 0.07 rad in a
    0.7 rad/s turn, which over a 5 m window is 0.35 m; measured, averaging held values raised
    the fault-free peak on the lawnmower from 0.13 m to 0.19 m): the displacement is then dead-reckoned from
    the measured heading ``H`` ago with the gyro since, and its heading error is bounded like
    the rest (``D = dy - dr`` from the recorded columns, ``x_hat = y - r``)::

        r_H(t) = dy(t) - R(delta) (dy(t) - dr(t)),   d.(t) = .(t) - .(t - H)

    ``delta = 0`` gives :func:`bounded_pose`. A heading-sensor offset ``f`` at ``t0`` enters
    ``delta`` from ``t0 + H``: it then shows in the position signals as ``|D| f`` (the
    displacement turned by the offset), after the heading residual has fired and the signature
    has formed (:data:`ISOLATION_WINDOW_S` < ``H``).

    Returns
    -------
    r_x, r_y : ndarray (N,)
        Before ``H`` (and ``ANCHOR_S``), as :func:`bounded_pose` (relative to the start).
    """
    rx = np.nan_to_num(np.asarray(columns["r_y.x"], dtype=float))
    ry = np.nan_to_num(np.asarray(columns["r_y.y"], dtype=float))
    yx = np.nan_to_num(np.asarray(extra["y.x"], dtype=float))
    yy = np.nan_to_num(np.asarray(extra["y.y"], dtype=float))
    n = max(1, int(round(horizon_s / dt)))
    dyx, dyy = bounded_pose(yx, dt, horizon_s), bounded_pose(yy, dt, horizon_s)
    dx, dy = dyx - bounded_pose(rx, dt, horizon_s), dyy - bounded_pose(ry, dt, horizon_s)
    ypsi = np.asarray(extra["y.psi"], dtype=float)
    fresh = np.concatenate(([True], ypsi[1:] != ypsi[:-1]))
    psi = fresh_mean(columns["r_y.psi"], fresh, max(1, int(round(ANCHOR_S / dt))))
    delta = np.zeros(len(rx))
    delta[n:] = psi[:-n]
    c, s = np.cos(delta), np.sin(delta)
    return dyx - (c * dx - s * dy), dyy - (s * dx + c * dy)


def detection_signals(columns: Mapping[str, np.ndarray], dt: float,
                      names: Sequence[str] = RESIDUALS,
                      extra: Mapping[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
    """What the detector tests, per residual: the trailing mean (:data:`WINDOW_S`) of the
    residual, the pose residuals over the bounded horizon (:func:`bounded_pose`), the position
    ones turned to the measured heading (:func:`anchored_position`) where ``extra`` holds the
    measured position (:data:`POSITION_COLUMNS`)."""
    out = {}
    anchored = None
    if extra is not None and all(c in extra for c in POSITION_COLUMNS) and \
            any(n in names for n in ("r_y.x", "r_y.y")):
        anchored = dict(zip(("r_y.x", "r_y.y"), anchored_position(columns, extra, dt)))
    for n in names:
        if anchored is not None and n in anchored:
            x = anchored[n]
        else:
            x = bounded_pose(columns[n], dt) if n in POSE_RESIDUALS else columns[n]
        out[n] = trailing_mean(x, max(1, int(round(WINDOW_S[n] / dt))))
    return out


def smoothed(columns: Mapping[str, np.ndarray], dt: float) -> dict[str, np.ndarray]:
    """Trailing means of every monitored residual (see :data:`WINDOW_S`), as recorded."""
    return {n: trailing_mean(columns[n], max(1, int(round(WINDOW_S[n] / dt)))) for n in RESIDUALS}


def context_index(extra: Mapping[str, np.ndarray] | None, n_ticks: int, dt: float) -> np.ndarray:
    """Per tick, the index into :data:`CONTEXTS` of the manoeuvre (what the onboard side sees).

    ``still``: both commanded voltages within :data:`STILL_V` of zero and the 1 s trailing mean
    of the measured speed within :data:`STOP_SPEED` (after the last waypoint); ``stopping``: the
    voltages cut but the rover still rolling (the second after the last waypoint, whose
    deceleration transient moves the input residuals more than anything else fault-free:
    measured, it raised the one false alarm of a first held-out campaign); ``turning``: the 1 s
    trailing mean of the measured yaw rate beyond :data:`TURN_RATE`, and ``tight turn`` where
    that mean or the tick's own yaw rate is at :data:`TIGHT_TURN_RATE` or more, with the 1 s
    mean speed at least :data:`SPIN_SPEED`,
    ``spin`` below it (turning on the spot), where the open-loop parallel model's yaw rate
    (``yhat_ol.r``, from the commanded voltages alone, when ``extra`` has it) turns that sharply
    too, so a yaw-rate sensor's fault cannot put the detection on hold; ``straight`` otherwise,
    and everywhere when ``extra`` lacks :data:`CONTEXT_COLUMNS`.
    """
    idx = np.full(n_ticks, CONTEXTS.index("straight"), dtype=np.int64)
    if extra is None or any(c not in extra for c in CONTEXT_COLUMNS):
        return idx
    w = max(1, int(round(1.0 / dt)))
    r = trailing_mean(extra["y.r"], w)
    idx[np.abs(r) > TURN_RATE] = CONTEXTS.index("turning")
    # Sharp from the tick the yaw rate itself is (not only its 1 s mean, which lags a command
    # step by up to a second: the input residuals' spike at a sharp turn's onset, 9 V in the
    # first step of a spin's command reversal, fell in "straight" and "turning" before the
    # mean caught up; measured on the design spins, it set the input residuals' thresholds).
    sharp = ((np.abs(r) >= TIGHT_TURN_RATE)
             | (np.abs(np.nan_to_num(extra["y.r"])) >= TIGHT_TURN_RATE))
    if "yhat_ol.r" in extra:    # the commands turn the rover too: the open-loop model says so
        # (either way: at a command reversal the model turns the new way while the rover still
        # turns the old one, the very ticks whose spike the hold is for)
        ol = np.nan_to_num(extra["yhat_ol.r"])
        sharp &= ((np.abs(trailing_mean(ol, w)) >= TIGHT_TURN_RATE)
                  | (np.abs(ol) >= TIGHT_TURN_RATE))
    moving = np.abs(trailing_mean(extra["y.u"], w)) >= SPIN_SPEED
    idx[sharp & moving] = CONTEXTS.index("tight turn")
    idx[sharp & ~moving] = CONTEXTS.index("spin")
    off = ((np.abs(np.nan_to_num(extra["u.left"])) <= STILL_V)
           & (np.abs(np.nan_to_num(extra["u.right"])) <= STILL_V))
    rolling = np.abs(trailing_mean(extra["y.u"], w)) > STOP_SPEED
    idx[off & rolling] = CONTEXTS.index("stopping")
    idx[off & ~rolling] = CONTEXTS.index("still")
    return idx


@dataclass(frozen=True)
class Normalisation:
    """Fault-free centre and spread of each detection signal per context, for one noise preset.

    Attributes
    ----------
    mean, spread : mapping of residual -> tuple of float
        Per context of :data:`CONTEXTS`, in the residual's unit (spread > 0).
    """

    mean: Mapping[str, tuple[float, ...]]
    spread: Mapping[str, tuple[float, ...]]

    def normalise(self, n: str, x: np.ndarray, ctx: np.ndarray) -> np.ndarray:
        """``(x - mean[ctx]) / spread[ctx]``, per tick."""
        m = np.asarray(self.mean[n], dtype=float)
        s = np.asarray(self.spread[n], dtype=float)
        return (x - m[ctx]) / s[ctx]

    def drift(self, n: str, ctx: np.ndarray) -> np.ndarray:
        """The CUSUM drift per tick, in spreads: ``max(CUSUM_DRIFT, TARGET_SHIFT / (2 spread))``."""
        s = np.asarray(self.spread[n], dtype=float)
        return np.maximum(CUSUM_DRIFT, TARGET_SHIFT[n] / (2.0 * s))[ctx]

    def to_dict(self) -> dict:
        return {"contexts": list(CONTEXTS),
                "mean": {n: [float(v) for v in self.mean[n]] for n in RESIDUALS if n in self.mean},
                "spread": {n: [float(v) for v in self.spread[n]] for n in RESIDUALS
                           if n in self.spread}}

    @classmethod
    def from_dict(cls, d: Mapping) -> "Normalisation":
        """From :meth:`to_dict`. A design made before the sharp contexts (``contexts`` the
        first four of :data:`CONTEXTS`: its ``turning`` learned every turn, sharp ones too)
        gives ``tight turn`` and ``spin`` its ``turning`` figures: every tick is then
        normalised as that design was, but for the held ones (z 0 there whatever the
        figures), so its thresholds keep what they were designed for. Any other list is a
        :class:`ValueError`."""
        names = list(d.get("contexts", CONTEXTS))
        if names == list(CONTEXTS):
            return cls({n: tuple(float(v) for v in d["mean"][n]) for n in d["mean"]},
                       {n: tuple(float(v) for v in d["spread"][n]) for n in d["spread"]})
        if names != list(_BEFORE_SHARP):
            raise ValueError(f"normalisation contexts {d.get('contexts')!r}, expected {list(CONTEXTS)}")
        j = names.index("turning")

        def pad(v):
            v = [float(x) for x in v]
            return tuple(v + [v[j]] * (len(CONTEXTS) - len(v)))
        return cls({n: pad(d["mean"][n]) for n in d["mean"]},
                   {n: pad(d["spread"][n]) for n in d["spread"]})


#: No normalisation: centre 0, spread 1 everywhere (the statistic is in the residual's units).
IDENTITY = Normalisation({n: (0.0,) * len(CONTEXTS) for n in RESIDUALS},
                         {n: (1.0,) * len(CONTEXTS) for n in RESIDUALS})


def normalised_signals(columns: Mapping[str, np.ndarray], t: np.ndarray,
                       normalisation: Normalisation | None,
                       extra: Mapping[str, np.ndarray] | None = None,
                       names: Sequence[str] = RESIDUALS, with_drift: bool = False):
    """``z_n``: each detection signal (:func:`detection_signals`) centred and divided by its
    fault-free spread in the tick's context (:func:`context_index`), 0 where the context is held
    (:data:`HELD_CONTEXTS`; the residuals of :data:`HELD_RESIDUALS`). With ``with_drift``, ``(z, drift)``: also each residual's CUSUM
    drift per tick (:meth:`Normalisation.drift`; 0 where held)."""
    dt = float(t[1] - t[0])
    norm = normalisation or IDENTITY
    sig = detection_signals(columns, dt, names, extra)
    ctx = context_index(extra, len(t), dt)
    held = held_ticks(ctx, dt)
    none = np.zeros_like(held)
    hold = {n: held if n in HELD_RESIDUALS else none for n in names}
    z = {n: np.where(hold[n], 0.0, norm.normalise(n, sig[n], ctx)) for n in names}
    if not with_drift:
        return z
    return z, {n: np.where(hold[n], 0.0, norm.drift(n, ctx)) for n in names}


def held_ticks(ctx: np.ndarray, dt: float) -> np.ndarray:
    """Per tick, whether the detection holds there (bool): its context is one of
    :data:`HELD_CONTEXTS` and the unbroken stretch of such ticks it belongs to began at most
    :data:`MAX_HELD_S` before, or such a held tick was at most :data:`HELD_TAIL_S` before
    (causal: a tick's answer reads no later tick). A stretch broken by one tick of another
    context starts its count again: sharp turns in a row (the spin family's) are held each
    (counted over the tails instead, the check campaign's spins raised 3 false alarms in
    1.08 h), and so is a fault that keeps the rover turning sharply with such breaks (a
    side pinned at its limit: tests/test_extreme_faults.py, KNOWN). There ``z`` and the drift
    are 0, so every CUSUM side holds its value."""
    sharp = np.isin(ctx, [CONTEXTS.index(c) for c in HELD_CONTEXTS])
    k = np.arange(len(sharp))
    start = np.where(sharp & ~np.concatenate([[False], sharp[:-1]]), k, 0)
    np.maximum.accumulate(start, out=start)          # the first tick of each tick's stretch
    held = sharp & (k - start < int(round(MAX_HELD_S / dt)))
    # and HELD_TAIL_S after: the last held tick within that many ticks before (inclusive)
    last = np.where(held, k, -1)
    np.maximum.accumulate(last, out=last)
    return (last >= 0) & (k - last <= int(round(HELD_TAIL_S / dt)))


def judged_end(held: np.ndarray, k: int, n: int) -> int:
    """The tick ``n`` judged (not held, :func:`held_ticks`) ticks after tick ``k``: ``k + n``
    where nothing is held; past the log's end (a verdict that waits for ticks to come) where
    the log ends first. Causal: it reads ``held`` up to the tick it returns."""
    after = np.flatnonzero(~held[k + 1:])
    if len(after) >= n:
        return k + 1 + int(after[n - 1])
    return len(held) - 1 + (n - len(after))


def judged_start(held: np.ndarray, k: int, n: int) -> int:
    """The tick ``n`` judged (not held, :func:`held_ticks`) ticks before tick ``k``: ``k - n``
    where nothing is held, earlier by the held ticks between; 0 where the log starts first.
    Causal: it reads ``held`` up to ``k`` only."""
    before = np.flatnonzero(~held[:max(k, 0)])
    return int(before[-n]) if 0 < n <= len(before) else 0


def observe_judged(held: np.ndarray, sig, rel, s, k: int, dt: float, level, joined=None):
    """:func:`analytic_model.signatures.observe` on the judged ticks only: the held ticks
    (where every ``z`` is 0) are taken out of ``s`` before the shapes are read, so a step whose
    window straddles a sharp turn is not cut into a late "excursion" that reads as a ramp, nor
    a ramp into a step. The same call where nothing up to ``k`` is held."""
    kk = min(k, len(held) - 1)
    if not held[:kk + 1].any():
        return signatures.observe(sig, rel, s, k, dt, level, joined)
    # the held residuals' shapes on their judged ticks; the others (judged on every tick) on all
    keep = np.flatnonzero(~held[:kk + 1])
    s_j = {n: (np.asarray(v)[keep] if n in HELD_RESIDUALS else np.asarray(v)) for n, v in s.items()}
    h_sig = [n for n in sig if n in HELD_RESIDUALS]
    o_sig = [n for n in sig if n not in HELD_RESIDUALS]
    a = signatures.observe(h_sig, rel, {n: v for n, v in s_j.items() if n in HELD_RESIDUALS},
                           len(keep) - 1, dt, level, joined)
    b = signatures.observe(o_sig, rel, {n: v for n, v in s_j.items() if n not in HELD_RESIDUALS},
                           k, dt, level, joined)
    return dataclasses.replace(
        a, fired=tuple(sig), shape={**a.shape, **b.shape}, sign={**a.sign, **b.sign},
        rel={**a.rel, **b.rel}, joined={**a.joined, **b.joined}, value={**a.value, **b.value})


def cusum(z: np.ndarray, k0: int, drift=CUSUM_DRIFT) -> tuple[np.ndarray, np.ndarray]:
    """Two-sided CUSUM (Page) of the normalised residual ``z`` from tick ``k0`` on.

    ``drift`` is a number or one per tick (spreads).
    ``g+_k = max(0, g+_{k-1} + z_k - drift)`` and ``g-_k = max(0, g-_{k-1} - z_k - drift)``,
    both 0 up to ``k0``; computed in closed form (Lindley): ``g_k = S_k - min_{j <= k} S_j`` with
    ``S`` the running sum of the increments and ``S_{k0 - 1} = 0``.

    Returns
    -------
    g_plus, g_minus : ndarray (N,)
        The two sides, in spread-ticks; the statistic is their maximum. :func:`last_reset`
        finds where a side last left 0.
    """
    z = np.asarray(z, dtype=float)
    n = len(z)
    out = [np.zeros(n), np.zeros(n)]
    if n <= k0:
        return out[0], out[1]
    d = np.broadcast_to(np.asarray(drift, dtype=float), z.shape)[k0:]
    for g, inc in zip(out, (z[k0:] - d, -z[k0:] - d)):
        S = np.cumsum(inc)
        g[k0:] = S - np.minimum(np.minimum.accumulate(S), 0.0)
    return out[0], out[1]


def last_reset(side: np.ndarray, k: int, k0: int = 0) -> int:
    """The last tick at or before ``k`` at which a CUSUM side was 0 (``k0 - 1`` if none since
    ``k0``): a CUSUM stopping at ``k`` estimates the change there."""
    zero = np.flatnonzero(side[k0:k + 1] <= 0.0)
    return int(k0 + zero[-1]) if len(zero) else k0 - 1


@dataclass(frozen=True)
class Statistic:
    """What the detector tested for one residual: the series it compared with its threshold,
    exactly as the decision read it (:func:`statistics`, which :func:`evaluate` itself calls).

    Attributes
    ----------
    residual : str
    kind : str
        ``"cusum"``: ``value`` is the two-sided CUSUM of the normalised detection signal
        (:func:`cusum`), in spread-ticks, and the residual fires at the first tick where it is
        greater than ``threshold``. ``"dropout"``: ``value`` is how long the residual has been
        missing (NaN) up to each tick, s, and the channel is declared stopped at the first tick
        (from the warm-up) where it has been missing for ``threshold`` = the persistence
        :data:`DROPOUT_S` (rounded to ticks), inclusive.
    value : ndarray (N,)
        The statistic per tick, in ``unit``.
    threshold : float
        The line it is tested against, in ``unit``.
    unit : str
        ``"spread-ticks"`` (cusum) or ``"s"`` (dropout).
    fired_s : float or None
        The first tick it fired (None: never), s.
    start_s : float
        The first tick the test is evaluated at (the warm-up, or a later evaluation's start), s.
    signal : ndarray (N,) or None
        cusum: the detection signal the CUSUM normalises, in the residual's own unit
        (:func:`detection_signals`: the trailing mean; the pose residuals over the bounded
        horizon, the position ones anchored to the measured heading).
    upper, lower : ndarray (N,) or None
        cusum: the two sides, ``value`` being their maximum.
    side : str or None
        cusum: ``"upper"`` or ``"lower"``, the side that fired.
    z : ndarray (N,) or None
        cusum: the normalised signal (spreads), what the isolation reads.
    """

    residual: str
    kind: str
    value: np.ndarray
    threshold: float
    unit: str
    fired_s: float | None
    start_s: float
    signal: np.ndarray | None = None
    upper: np.ndarray | None = None
    lower: np.ndarray | None = None
    side: str | None = None
    z: np.ndarray | None = None
    #: the ticks of ``start_s`` and ``fired_s`` (None: never fired)
    start_k: int = 0
    fired_k: int | None = None

    def over(self) -> np.ndarray:
        """Per tick, whether the statistic is beyond its line by the test's own rule (from
        ``start_s``): the residual fires at the first such tick."""
        out = (self.value >= self.threshold) if self.kind == "dropout" else \
            (self.value > self.threshold)
        out[:self.start_k] = False
        return out


def statistics(columns: Mapping[str, np.ndarray], t: np.ndarray,
               thresholds: Mapping[str, float], *, monitored: Sequence[str] = RESIDUALS,
               normalisation: Normalisation | None = None,
               extra: Mapping[str, np.ndarray] | None = None,
               start_s: float | None = None) -> dict[str, Statistic]:
    """Per monitored residual, the CUSUM statistic the detector tests against its threshold
    (:class:`Statistic`, kind ``"cusum"``): the detection signal (:func:`detection_signals`),
    normalised per context (:func:`normalised_signals`, 0 where held), accumulated from the warm-up (or
    ``start_s``, if later) by :func:`cusum` with the residual's drift. :func:`evaluate` decides
    on these very arrays, so a figure that draws them draws the decision."""
    dt = float(t[1] - t[0])
    k0 = int(round(WARMUP_S / dt))
    if start_s is not None:
        k0 = max(k0, int(np.searchsorted(t, start_s - 1e-9 * dt)))
    monitored = tuple(n for n in RESIDUALS if n in monitored)
    norm = normalisation or IDENTITY
    sig = detection_signals(columns, dt, monitored, extra)
    ctx = context_index(extra, len(t), dt)
    held_all = held_ticks(ctx, dt)
    none = np.zeros_like(held_all)
    out = {}
    for n in monitored:
        # as normalised_signals: z and the drift 0 where held (every CUSUM side keeps its value)
        held = held_all if n in HELD_RESIDUALS else none
        z = np.where(held, 0.0, norm.normalise(n, sig[n], ctx))
        gp, gm = cusum(z, k0, np.where(held, 0.0, norm.drift(n, ctx)))
        g = np.maximum(gp, gm)
        th = float(thresholds[n])
        over = np.flatnonzero(g > th)
        k = int(over[0]) if len(over) else None
        out[n] = Statistic(n, "cusum", g, th, "spread-ticks",
                           None if k is None else float(t[k]), float(t[min(k0, len(t) - 1)]),
                           signal=sig[n], upper=gp, lower=gm,
                           side=None if k is None else ("upper" if gp[k] >= gm[k] else "lower"),
                           z=z, start_k=min(k0, len(t) - 1), fired_k=k)
    return out


def cusum_envelopes(columns: Mapping[str, np.ndarray], t: np.ndarray,
                    normalisation: Normalisation | None,
                    extra: Mapping[str, np.ndarray] | None = None,
                    names: Sequence[str] = RESIDUALS) -> dict[str, np.ndarray]:
    """Per residual, the running maximum of its CUSUM statistic: it fires at threshold ``h`` at
    the first tick where the envelope exceeds ``h`` (one array answers every threshold)."""
    # the statistics the detector tests (:func:`statistics`), with no threshold to pass
    st = statistics(columns, t, {n: math.inf for n in names}, monitored=names,
                    normalisation=normalisation, extra=extra)
    return {n: np.maximum.accumulate(st[n].value) for n in names}


@dataclass(frozen=True)
class Finding:
    """One isolated fault (the ``diagnosis`` entries of ``diagnosis.json``)."""

    location: str
    onset_s: float
    magnitude: float | None       #: None where the kind has no size (``dropout``)
    detected_s: float
    residual: str
    #: what went wrong, where the signature tells it (:mod:`analytic_model.signatures`), else
    #: ``"unknown"``
    kind: str = "unknown"
    #: the last tick the verdict (location, kind, onset, size) read, s: the evaluation of the
    #: log cut there gives this finding (:func:`evaluate`, "When a verdict is decided"); None
    #: only for a finding made outside :func:`evaluate`
    decided_s: float | None = None

    def to_dict(self) -> dict:
        return {"location": self.location, "kind": self.kind, "onset_s": round(self.onset_s, 4),
                "magnitude": None if self.magnitude is None else round(self.magnitude, 6),
                "detected_s": round(self.detected_s, 4),
                "decided_s": None if self.decided_s is None else round(self.decided_s, 4),
                "residual": self.residual}


@dataclass
class Evaluation:
    """Result of evaluating one run's residuals."""

    fired_s: dict[str, float | None]           #: first firing time per residual (None: never)
    thresholds: dict[str, float]
    first_alarm_s: float | None
    signature: list[str] = field(default_factory=list)
    findings: list[Finding] = field(default_factory=list)
    #: locations the signature cannot tell apart when it isolates nothing; with an isolated
    #: ``input.<side>``, the side's motors and wheels the encoders cannot clear (empty otherwise)
    candidates: list[str] = field(default_factory=list)
    #: the wheel encoders' evidence where it overruled the residuals (:mod:`analytic_model.wheels`)
    drivetrain: object = None
    #: when the isolation decided (the end of the signature's window), s; None without an alarm
    isolated_s: float | None = None
    #: the end of that window on the pose residuals' clock, s: they are judged in every turn,
    #: so their window is as many ticks after the alarm as the held residuals' judged ticks
    #: (``isolated_s`` itself where nothing was held); None without an alarm
    pose_window_s: float | None = None
    #: the residuals this evaluation read (a later fault's: those the earlier findings' rows
    #: hold at 0; :mod:`analytic_model.detect`)
    watched: tuple[str, ...] = ()
    #: the evaluations of later alarms, in order (:mod:`analytic_model.detect` fills it)
    later: list["Evaluation"] = field(default_factory=list)
    #: not isolated and no single location consistent: the pairs of locations that together
    #: explain the signature (two faults within the window; :func:`analytic_model.signatures.pairs`)
    pairs: list[tuple[str, str]] = field(default_factory=list)
    #: the last tick this evaluation's verdict (findings, or "not isolated" and its candidates)
    #: read, s (:func:`evaluate`); None without an alarm
    decided_s: float | None = None
    #: the verdict leaves the rover blind in a channel (a measurement no motion explains:
    #: :func:`_implausible`): no later fault is looked for (:mod:`analytic_model.detect`)
    blind: bool = False
    #: per residual it watched, the statistic it tested and its threshold (:func:`statistics`):
    #: what a figure draws as the decision
    statistics: dict[str, "Statistic"] = field(default_factory=dict)
    #: per residual that went missing (NaN) after the start, how long it had been missing
    #: against :data:`DROPOUT_S` (:func:`dropout_statistics`)
    missing: dict[str, "Statistic"] = field(default_factory=dict)
    #: where the verdict asked for ticks past the log's end (it is cut short there, its
    #: ``decided_s`` the last tick): the time of the last one, s; None where it read none. A
    #: longer log is not decided before it by the same path (the onboard object,
    #: :class:`analytic_model.onboard.OnboardDiagnosis`, need not evaluate it earlier).
    waits_s: float | None = None
    #: the motor currents' verdict (:class:`analytic_model.detect.motors.Verdict`), where the
    #: ``combined`` detector read the currents (:func:`analytic_model.detect.motors.refine`)
    currents: object = None

    @property
    def alarm(self) -> bool:
        return self.first_alarm_s is not None


def _first_persistent(over: np.ndarray, n_persist: int, k0: int) -> int | None:
    """Index at which ``over`` has been True for ``n_persist`` consecutive samples (from k0)."""
    run = 0
    idx = np.flatnonzero(over[k0:])
    if len(idx) == 0:
        return None
    # consecutive runs in the True indices
    breaks = np.flatnonzero(np.diff(idx) != 1)
    starts = np.concatenate(([0], breaks + 1))
    ends = np.concatenate((breaks, [len(idx) - 1]))
    for s, e in zip(starts, ends):
        run = e - s + 1
        if run >= n_persist:
            return int(k0 + idx[s] + n_persist - 1)
    return None


def change_point(x: np.ndarray) -> int:
    """Index splitting ``x`` into two segments of constant mean with the least squared error."""
    n = len(x)
    if n < 4:
        return n // 2
    c = np.cumsum(x)
    k = np.arange(1, n)
    left = c[:-1]
    right = c[-1] - left
    # Between-segment sum of squares for a split after k samples: maximise it.
    gain = left**2 / k + right**2 / (n - k) - c[-1] ** 2 / n
    return int(np.argmax(gain[1:-1]) + 2)


def hinge(x: np.ndarray) -> tuple[int, float]:
    """The ramp start ``k`` and slope ``a`` (per sample) of ``x ~ a max(0, i - k)`` with the
    least squared error: the Gaussian GLR for a ramp of unknown slope and start (a gyro bias
    ``b`` makes the heading residual ``r_y.psi`` ramp at ``-b`` from its onset for ``H`` s)."""
    n = len(x)
    if n < 4:
        return 0, 0.0
    i = np.arange(n, dtype=float)
    # For a start k: sum_{i>=k} x_i (i - k) and sum_{i>=k} (i - k)^2, from reverse cumsums.
    sx = np.cumsum(x[::-1])[::-1]
    six = np.cumsum((i * x)[::-1])[::-1]
    m = n - i                                    # samples from k on
    sxt = six - i * sx
    stt = (m - 1) * m * (2 * m - 1) / 6.0        # sum of 0^2 .. (m-1)^2
    ok = stt > 0
    gain = np.where(ok, sxt**2 / np.where(ok, stt, 1.0), -np.inf)
    k = int(np.argmax(gain[: n - 2]))
    return k, float(sxt[k] / stt[k])


def observed_mean(x: np.ndarray, stuck: np.ndarray, n: int, k0: int = 0) -> np.ndarray:
    """Causal mean of the last ``n`` samples of ``x`` taken where ``stuck`` is false, from tick
    ``k0`` on.

    Constant across a stuck stretch (it holds what the last observable samples said); 0 until
    ``n`` observable samples have been seen from ``k0`` (the start-up chatter before the warm-up
    must not be held through a long first leg). NaN counts as 0, as in :func:`trailing_mean`.
    """
    x = np.nan_to_num(np.asarray(x, dtype=float))
    ok = ~np.asarray(stuck, dtype=bool)
    ok[:k0] = False
    c = np.concatenate(([0.0], np.cumsum(x[ok])))
    m = np.cumsum(ok)                       # observable samples up to and including each tick
    out = np.zeros(len(x))
    full = m >= n
    out[full] = (c[m[full]] - c[m[full] - n]) / n
    return out


def evaluate(columns: Mapping[str, np.ndarray], t: np.ndarray,
             thresholds: Mapping[str, float], yaw_stuck: np.ndarray | None = None, *,
             monitored: Sequence[str] = RESIDUALS, isolate: Callable | None = None,
             location_residual: Mapping[str, str] = LOCATION_RESIDUAL,
             size_gain: Mapping[str, float] | None = None,
             normalisation: Normalisation | None = None,
             extra: Mapping[str, np.ndarray] | None = None,
             wheel_evidence: bool = False, sensor_noise: str | None = None,
             start_s: float | None = None,
             envelope: Mapping[str, float] | None = None,
             inputs_cleared_s: float | None = None) -> Evaluation:
    """Detect, isolate and size faults in one run's residual columns.

    Parameters
    ----------
    columns : mapping of residual name -> ndarray (N,)
        Per-tick residuals (``r_u.*`` may end with NaN: the last tick has no estimate yet).
    t : ndarray (N,)
        Tick times, s.
    thresholds : mapping of residual name -> float
        CUSUM thresholds ``h`` per residual, in spread-ticks (:func:`cusum`): a residual fires
        at the first tick its CUSUM statistic exceeds ``h``.
    yaw_stuck : ndarray (N,), optional
        The ``genisa.yaw_stuck`` flags (:mod:`analytic_model.stiction`). On those steps ``r_u``
        carries the voltage sum only (each side shows half of a new fault), so an input residual
        joins the signature once it and its mean over the other steps (:func:`observed_mean`)
        have been beyond :data:`ISOLATION_Z` together, and an input fault is timed from the sum
        ``r_u.left + r_u.right`` and sized from its side's observed steps (module docstring).
        Detection is unchanged.
    monitored : sequence of str, optional
        The residuals this evaluation reads (default: all of :data:`RESIDUALS`). The others are
        ignored: they neither fire nor enter the signature, and ``fired_s`` holds the monitored
        ones only (:mod:`analytic_model.detect` builds the output-only and input-only detectors
        this way).
    isolate : callable, optional
        ``isolate(sig, rel, s, k, dt, thresholds, columns) -> (location | None, candidates)``
        (or ``(location, candidates, kind)``): the isolation (default: the fault signature
        table :data:`analytic_model.signatures.TABLE` restricted to ``monitored``, its matcher
        :func:`analytic_model.signatures.match`); ``s`` holds the normalised signals and
        ``thresholds`` :data:`ISOLATION_Z` per residual.
    location_residual : mapping, optional
        The residual each isolated location is timed and sized from (default
        :data:`LOCATION_RESIDUAL`); where it is not monitored (a later fault's evaluation), a
        gyro bias is timed from ``r_y.psi`` and any other location from the first residual
        fired.
    size_gain : mapping of location -> float, optional
        Residual units per unit of fault, for a location sized from a residual of another
        domain (an input fault from a velocity residual); 1 where absent.
    normalisation : Normalisation, optional
        The preset's fault-free centres and spreads (default: :data:`IDENTITY`).
    extra : mapping, optional
        The context columns (:data:`CONTEXT_COLUMNS`) the normalisation reads, and the wheel
        encoders ``y.w_*`` (rad/s) ``wheel_evidence`` reads.
    wheel_evidence : bool, optional
        Refine the isolation with the wheel encoders (:func:`_drivetrain`,
        :mod:`analytic_model.wheels`): a motor or wheel fault is not isolated with the
        drivetrain candidates instead of a boundary location, and an isolated input side lists
        its motors and wheels. Off by default; the ``combined`` detector turns it on.
    sensor_noise : str, optional
        The sensor preset (``none``, ``default``, ...): read the kinds ``noise`` and ``stuck``
        from the channel residuals' per-tick noise (:func:`_noise_kind`); None (default): not.
        The ``combined`` detector passes ``extra["noise"]``.
    start_s : float, optional
        Read the residuals from this time on only (their CUSUMs start there; default: the end
        of the warm-up): a later fault's evaluation starts where the earlier one isolated.
    envelope : mapping, optional
        ``{"u_max": m/s, "r_max": rad/s}``: the onboard model's top speed and yaw rate at the
        voltage limit. With it (and ``extra``), a finding the model cannot explain is withdrawn
        (:func:`_unexplained`): "not isolated", never a wrong location.
    inputs_cleared_s : float, optional
        The motor currents' alarm (:func:`analytic_model.detect.motors.isolate_extra`; ``inf``
        where they never alarmed): until then their test has cleared both input sides, which
        :func:`_unexplained`'s direction test then no longer weighs against a velocity-sensor
        finding decided before it. None (default): no currents, nothing cleared.

    When a verdict is decided
    -------------------------
    Every step of the verdict reads the signals up to a known tick (the signals themselves
    are causal: trailing means, the bounded pose, the CUSUM, the context), and each window it
    reads is recorded (:class:`Horizon`): the signature's window and its wait, the firing of the
    residual it is timed and sized from, the change-point window, the size window
    (:data:`MAGNITUDE_WINDOW_S` after that residual fired; a pose offset over
    :data:`POSE_HORIZON_S` from the onset; a gyro bias's ramp), the noise kinds'
    :data:`~analytic_model.signatures.NOISE_POST_S` after the alarm, the encoders' sequential
    tests up to the block each decided at (at most :data:`~analytic_model.wheels.WINDOW_S` after
    the onset; the next block, past the log, while they wait). The last of them is the verdict's
    ``decided_s`` (the findings' and :attr:`Evaluation.decided_s`), one tick later where it
    read an input residual: row ``k`` of ``r_u`` is GENISA's step from ``y_k`` to ``y_k+1``, so
    the onboard side knows it at tick ``k + 1``. The evaluation of the log cut at
    ``decided_s`` gives the same verdict (tests/test_causality.py).
    """
    horizon = Horizon(len(t))
    ev = _evaluate(columns, t, thresholds, yaw_stuck, horizon, monitored=monitored,
                   isolate=isolate, location_residual=location_residual, size_gain=size_gain,
                   normalisation=normalisation, extra=extra, wheel_evidence=wheel_evidence,
                   sensor_noise=sensor_noise, start_s=start_s, envelope=envelope)
    if not ev.alarm:
        return ev
    lag = 1 if any(n in INPUT_RESIDUALS for n in ev.watched) else 0
    k_dec = min(len(t) - 1, horizon.k + lag)
    ev.decided_s = float(t[k_dec])
    if horizon.want + lag > len(t) - 1:
        ev.waits_s = float(t[-1]) + (horizon.want + lag - (len(t) - 1)) * float(t[1] - t[0])
    if horizon.soon is not None:
        soon = float(t[-1]) + (horizon.soon + lag - (len(t) - 1)) * float(t[1] - t[0])
        ev.waits_s = soon if ev.waits_s is None else min(ev.waits_s, soon)
    ev.findings = [f if f.decided_s is not None else replace(f, decided_s=ev.decided_s)
                   for f in ev.findings]
    if envelope is not None and extra is not None and not ev.blind:
        _unexplained(ev, columns, t, extra, yaw_stuck, envelope, k_dec, inputs_cleared_s)
    return ev


#: Margin on the model's envelope (:func:`_implausible`). The model's steady state at full
#: voltage leaves out Coulomb friction and the traction limit, which only lower the real top
#: speed, so it bounds the rover's already; the factor 2 is room for a mismatch of the steady
#: gains themselves. Measured with one side driven at its limit (``input.left:gain=1e6`` on
#: the serpentine): per-tick peaks of 1.39 m/s and 2.2 rad/s against 2 x 2.4 m/s and 2 x 3.9
#: rad/s for the Jackal.
ENVELOPE_MARGIN = 2.0
#: The slowest sensor's sample period, s (the ``field`` GNSS, 10 Hz: :data:`DROPOUT_S`): a
#: position or heading moves between two of its samples by at most the envelope times this.
SLOWEST_PERIOD_S = 0.1
#: Ten of the largest white sigma of the presets' position (0.01 m, ``default``) and heading
#: (0.005 rad) channels (``mujoco_rover.sensors.PRESETS``): the noise's share of a jump.
JUMP_NOISE = {"y.x": 0.1, "y.y": 0.1, "y.psi": 0.05}


def _implausible(extra: Mapping[str, np.ndarray], t: np.ndarray, k0: int, k_dec: int,
                 envelope: Mapping[str, float],
                 k_pose: int | None = None,
                 period_s: float = SLOWEST_PERIOD_S) -> dict[str, tuple[int, int]]:
    """The measured channels no motion of the rover explains, from ``k0`` to ``k_dec``: channel
    -> (the first tick it did, on how many ticks it did). A speed or yaw rate (1 s trailing mean)
    beyond :data:`ENVELOPE_MARGIN` times the model's top one at the voltage limit, or a position
    or heading that jumps, from one tick to the next, by more than that speed over
    :data:`SLOWEST_PERIOD_S` plus :data:`JUMP_NOISE` (a heading jump taken modulo 2 pi). The
    pose channels are read up to ``k_pose`` where given (their residuals' window end,
    :attr:`Evaluation.pose_window_s`), the speeds up to ``k_dec``; ``period_s``: the pose
    channels' sample period (default the slowest sensor's)."""
    dt = float(t[1] - t[0])
    w = max(1, int(round(1.0 / dt)))
    out: dict[str, tuple[int, int]] = {}
    hi = k_dec + 1
    for c, lim in (("y.u", envelope["u_max"]), ("y.r", envelope["r_max"])):
        if c in extra:
            m = np.abs(trailing_mean(np.asarray(extra[c], dtype=float)[:hi], w))
            k = np.flatnonzero(m[k0:] > ENVELOPE_MARGIN * lim)
            if len(k):
                out[c] = (k0 + int(k[0]), len(k))
    for c, rate in (("y.x", envelope["u_max"]), ("y.y", envelope["u_max"]),
                    ("y.psi", envelope["r_max"])):
        if c in extra:
            y = np.asarray(extra[c], dtype=float)[:hi if k_pose is None else k_pose + 1]
            d = np.diff(y)
            if c == "y.psi":
                d = (d + np.pi) % (2 * np.pi) - np.pi
            lim = ENVELOPE_MARGIN * rate * period_s + JUMP_NOISE[c]
            k = np.flatnonzero(np.nan_to_num(np.abs(d[max(k0 - 1, 0):])) > lim)
            if len(k):
                out[c] = (max(k0 - 1, 0) + int(k[0]) + 1, len(k))
    return out


#: What each location moves the input residuals by, as a direction of ``(r_u.left,
#: r_u.right)`` (the model's fault sensitivity: an input fault its own side whole; a speed-sensor
#: bias both alike, a yaw-rate bias both opposite, :mod:`analytic_model.detect` "inverse").
INPUT_DIRECTIONS: dict[str, tuple[float, float]] = {
    "input.left": (1.0, 0.0), "input.right": (0.0, 1.0),
    "sensor.u": (math.sqrt(0.5), math.sqrt(0.5)), "sensor.r": (math.sqrt(0.5), -math.sqrt(0.5))}


def _unexplained(ev: Evaluation, columns: Mapping[str, np.ndarray], t: np.ndarray,
                 extra: Mapping[str, np.ndarray], yaw_stuck, envelope: Mapping[str, float],
                 k_dec: int, inputs_cleared_s: float | None = None) -> None:
    """Withdraw the first finding where the model cannot explain what was measured; reads
    nothing after ``k_dec`` (the verdict's ``decided_s`` stays).

    - A measured channel beyond the rover's envelope (:func:`_implausible`), from the alarm's
      look-back to the end of its isolation window (later is a later event), is that sensor,
      whatever the residuals' table said: one such channel other than the finding's makes the
      finding that sensor (kind ``unknown``, sized by its channel residual's mean from the
      jump to ``k_dec``), several make it "not isolated" with them as candidates; a verdict
      already "not isolated" gains them as candidates. A speed
      beyond the envelope or a pose that keeps jumping is a measurement the rover steers on
      blind: no later fault is looked for (a single jump is an offset: the watch goes on).
    - A velocity-sensor finding (``sensor.u``, ``sensor.r``) with an input residual in its
      signature must be the hypothesis whose model direction (:data:`INPUT_DIRECTIONS`) best
      explains ``(r_u.left, r_u.right)`` from the onset to ``k_dec``: with an unknown size and
      equal white noise on both residuals, the likelihood's choice, each step entering with
      what it shows (an observable step the direction, a stuck one the sum only); the noise
      level is common to all, so no constant is read off a run. Another location: "not
      isolated", the two as candidates. Only the steps whose ``r_u`` is the model's inverse
      count (GENISA converged there, ``genisa.converged``), and the input sides the motor
      currents cleared up to ``k_dec`` (``inputs_cleared_s``) are not weighed. Where no
      converged step observed the yaw, ``r_u`` showed the sum of its two sides only, which an
      input side and a speed bias move alike: a speed bias stands only where both input sides
      are cleared; else (and for any other finding) "not isolated" with the rivals that move
      the sum. A finding of kind ``noise`` (zero mean:
      it moves no residual's mean the way a bias does) on any sensor is held to the same test
      when an input residual fired: its mean shift must not point at another location.
    """
    dt = float(t[1] - t[0])
    k0 = int(round(WARMUP_S / dt))
    f = ev.findings[0] if ev.findings else None
    # over the window the alarm's signature formed in (its look-back to the isolation): what
    # turns implausible later is a later event, for the watch to find
    k_a = int(np.searchsorted(t, ev.first_alarm_s - 1e-9 * dt))
    k_i = int(np.searchsorted(t, (ev.isolated_s if ev.isolated_s is not None
                                  else ev.first_alarm_s) - 1e-9 * dt))
    # the pose channels on the pose residuals' clock, as the signature read them
    k_p = int(np.searchsorted(t, (ev.pose_window_s if ev.pose_window_s is not None
                                  else ev.first_alarm_s) - 1e-9 * dt))
    bad = _implausible(extra, t, max(k0, k_a - int(round(ONSET_LOOKBACK_S / dt))),
                       min(k_i, k_dec), envelope, k_pose=min(k_p, k_dec))
    if bad:
        locs = sorted({"sensor." + c.split(".")[1] for c in bad})
        # A speed beyond the envelope, or a pose that keeps jumping, is a measurement the rover
        # steers on blind (no later fault is looked for); a single jump is an offset, after
        # which the channel is plausible again and the watch goes on as after any pose offset.
        ev.blind = any(c in ("y.u", "y.r") or n > 1 for c, (_, n) in bad.items())
        if f is not None and locs == [f.location]:
            return
        if f is None:
            # not isolated already (two faults in one window may be behind it: their pairs
            # stand): the implausible channels join the candidates
            ev.candidates = list(dict.fromkeys(locs + list(ev.candidates)))
            return
        if len(locs) == 1:
            c = next(iter(bad))
            res = "r_y." + c.split(".")[1]
            k_on = bad[c][0]
            x = np.nan_to_num(np.asarray(columns[res], dtype=float)[k_on:k_dec + 1]) \
                if res in columns else np.zeros(0)
            ev.findings = [Finding(locs[0], float(t[k_on]),
                                   float(x.mean()) if len(x) else None, ev.first_alarm_s, res,
                                   "unknown", ev.decided_s)]
            ev.candidates = []
        else:
            ev.findings, ev.candidates = [], locs
        return
    if f is None or not (f.location in ("sensor.u", "sensor.r") or
            (f.kind == "noise" and f.location.startswith("sensor."))) or \
            not any(n in ev.signature for n in INPUT_RESIDUALS) or \
            not all(n in columns for n in INPUT_RESIDUALS):
        return
    k_on = int(np.searchsorted(t, f.onset_s - 1e-9 * dt))
    sl = slice(k_on, k_dec + 1)
    left = np.asarray(columns["r_u.left"], dtype=float)[sl]
    right = np.asarray(columns["r_u.right"], dtype=float)[sl]
    ok = np.isfinite(left) & np.isfinite(right)
    # only the steps whose r_u is the model's inverse: on a step GENISA did not converge on,
    # the stiction projection is not applied (analytic_model.stiction) and the difference of
    # its two residuals is whatever the last iterate left, not what a hypothesis predicts
    conv = extra.get("genisa.converged")
    if conv is not None and len(conv) == len(t):
        ok &= np.asarray(conv, dtype=float)[sl] > 0.5
    held = np.zeros(len(ok), dtype=bool) if yaw_stuck is None else \
        np.asarray(yaw_stuck, dtype=float)[sl] > 0.5
    seen, summed = ok & ~held, ok & held
    # the input sides the motor currents have cleared up to k_dec (their test ran without an
    # alarm: an input fault moves its side's current law, a sensor bias moves none)
    cleared = inputs_cleared_s is not None and inputs_cleared_s > float(t[k_dec]) + 1e-9 * dt
    rivals = [h for h in INPUT_DIRECTIONS if h != f.location
              and not (cleared and h.startswith("input."))]
    if seen.any():
        # The likelihood of each direction d (unit) with an unknown size a, equal white noise
        # on both residuals: an observable step shows a d, a stuck one the sum a (d1 + d2)
        # only (its difference is the held one), with twice the variance. The size's least
        # squares leave the score num^2 / den, num = sum d.y + sum (d1 + d2) s / 2, den =
        # n_seen + n_stuck (d1 + d2)^2 / 2; the largest is the likelihood's choice. The noise
        # level is common to all, so no constant enters.
        y = np.column_stack([left[seen], right[seen]]).sum(axis=0)
        s_sum, n_sum = float((left[summed] + right[summed]).sum()), int(summed.sum())

        def score(h: str) -> float:
            d = np.asarray(INPUT_DIRECTIONS[h])
            a = float(d.sum())
            return (float(d @ y) + a * s_sum / 2) ** 2 / (int(seen.sum()) + n_sum * a * a / 2)

        weighed = rivals + ([f.location] if f.location in INPUT_DIRECTIONS else [])
        best = max(weighed, key=score)
        if best != f.location:
            ev.findings = []
            ev.candidates = [f.location, best]
        return
    # No step showed the difference: on the stuck steps r_u carries the sum only (each side
    # half of it, analytic_model.stiction), which an input side and a speed bias move alike
    # up to their unknown sizes (the scores above tie), and a yaw-rate bias not at all. So
    # r_u cannot tell the finding from any rival that moves the sum: a speed bias stands only
    # where the currents cleared both input sides; anything else is "not isolated" with
    # those rivals.
    summing = [h for h in rivals if abs(sum(INPUT_DIRECTIONS[h])) > 1e-9]   # exact: 0 or not
    if f.location == "sensor.u" and not summing:
        return
    ev.findings = []
    ev.candidates = [f.location] + (summing or rivals)


class Horizon:
    """The last tick a verdict has read (:func:`evaluate`, "When a verdict is decided")."""

    def __init__(self, n: int) -> None:
        self.n = n
        self.k = -1
        #: the last tick the verdict asked for, past the log's end where it is cut short there
        #: (:attr:`Evaluation.waits_s`)
        self.want = -1
        #: an earlier tick past the log's end at which the verdict may change (None: none)
        self.soon: int | None = None

    def see(self, k: int) -> None:
        """The verdict read the signals up to tick ``k`` (clipped to the log)."""
        self.k = max(self.k, min(int(k), self.n - 1))
        self.want = max(self.want, int(k))

    def recheck(self, k: int | None) -> None:
        """The verdict may change once tick ``k`` is in the log (None: nothing)."""
        if k is not None and k > self.n - 1:
            self.soon = int(k) if self.soon is None else min(self.soon, int(k))


def _evaluate(columns: Mapping[str, np.ndarray], t: np.ndarray,
              thresholds: Mapping[str, float], yaw_stuck: np.ndarray | None,
              horizon: Horizon, *, monitored: Sequence[str], isolate: Callable | None,
              location_residual: Mapping[str, str], size_gain: Mapping[str, float] | None,
              normalisation: Normalisation | None, extra: Mapping[str, np.ndarray] | None,
              wheel_evidence: bool, sensor_noise: str | None,
              start_s: float | None, envelope: Mapping[str, float] | None = None,
              judged_window: bool = False) -> Evaluation:
    """:func:`evaluate`, recording in ``horizon`` each window its verdict reads.
    ``judged_window``: the signature's window counts judged time whatever residual alarmed
    first (the second look of a pose ramp: the position finding without a jump, below)."""
    args = dict(columns=columns, t=t, thresholds=thresholds, yaw_stuck=yaw_stuck,
                horizon=horizon, monitored=monitored, isolate=isolate,
                location_residual=location_residual, size_gain=size_gain,
                normalisation=normalisation, extra=extra, wheel_evidence=wheel_evidence,
                sensor_noise=sensor_noise, start_s=start_s, envelope=envelope)
    see = horizon.see
    dt = float(t[1] - t[0])
    k0 = int(round(WARMUP_S / dt))
    if start_s is not None:
        k0 = max(k0, int(np.searchsorted(t, start_s - 1e-9 * dt)))
    n_persist = max(1, int(round(PERSISTENCE_S / dt)))
    monitored = tuple(n for n in RESIDUALS if n in monitored)
    stats = statistics(columns, t, thresholds, monitored=monitored, normalisation=normalisation,
                       extra=extra, start_s=start_s)
    z = {n: s.z for n, s in stats.items()}
    fired: dict[str, float | None] = {}
    fired_k: dict[str, int] = {}
    reset_k: dict[str, int] = {}
    for n, st in stats.items():
        k = st.fired_k
        fired[n] = st.fired_s
        if k is not None:
            fired_k[n] = k
            reset_k[n] = last_reset(st.upper if st.side == "upper" else st.lower, k, k0)
    ev = Evaluation(fired_s=fired, thresholds=dict(thresholds), first_alarm_s=None,
                    watched=monitored, statistics=stats)
    drops = dropouts(columns, monitored, k0, dt)
    ev.missing = dropout_statistics(columns, monitored, t, start_s=start_s)
    if drops and (not fired_k or drops[0][1] <= min(fired_k.values())):
        # A channel stopped before any residual fired (or the residuals fire because the rover
        # drives on blind in it): the verdict is the dropout, decided once the persistence has
        # passed (module docstring of analytic_model.missing; DROPOUT_S).
        n, k_stop, k_drop = drops[0]
        k_alarm = min([k_drop] + [k for k in fired_k.values() if k <= k_drop])
        ev.first_alarm_s = float(t[k_alarm])
        see(k_drop)
        ev.signature = [x for x in monitored if x in fired_k and fired_k[x] <= k_drop]
        ev.isolated_s = float(t[k_drop])
        ev.blind = True
        if n in INPUT_RESIDUALS:
            # GENISA alone cannot say which velocity stopped
            ev.candidates = ["sensor.u", "sensor.v", "sensor.r"]
        else:
            ev.findings.append(Finding("sensor." + n.split(".")[1], float(t[k_stop]), None,
                                       float(t[k_alarm]), n, "dropout"))
        return ev
    if not fired_k:
        return ev
    k_alarm = min(fired_k.values())
    latched, pending = _latches(extra, monitored, fired_k, t, k_alarm, k0,
                                k_alarm + int(round(ISOLATION_WINDOW_S / dt)))
    froze = _first_decided(latched)
    # a fired channel whose reading repeats at the log's end, short of the persistence: the
    # verdict taken below may be replaced by a latch then, so it is taken again
    horizon.recheck(pending)
    if froze:
        # A channel whose residual fired while its reading repeated (_frozen): the sensor
        # latched, whatever the other residuals say (they fire too, as the rover steers on the
        # latched value); decided at the first tick the repeat has persisted, and blind in it.
        k_f = froze[0][2]
        ev.first_alarm_s = float(t[k_alarm])
        see(k_f)
        ev.signature = [n for n in monitored if n in fired_k and fired_k[n] <= k_f]
        ev.isolated_s = ev.pose_window_s = float(t[k_f])
        ev.blind = True
        ev.findings.extend(Finding("sensor." + n.split(".")[1], float(t[k_on]), None,
                                   float(t[k_d]), n, "stuck") for n, k_on, k_d in froze)
        return ev
    zt = {n: ISOLATION_Z for n in monitored}
    # The isolation view: an input residual belongs to the signature once it and its mean over
    # the steps whose yaw channel was observable are beyond the level together (on a straight
    # stretch a new motor fault shows on both sides; the side shows when it turns).
    s_iso, iso_k = dict(z), dict(fired_k)
    stuck = None if yaw_stuck is None else np.asarray(yaw_stuck) > 0.5
    # stuck steps seen by the first alarm (causal: not whether some come later in the log)
    has_stuck = stuck is not None and bool(stuck[:k_alarm + 1].any())
    if has_stuck:
        norm = normalisation or IDENTITY
        ctx = context_index(extra, len(t), dt)
        for n in (n for n in INPUT_RESIDUALS if n in monitored):
            obs = observed_mean(columns[n], stuck, max(1, int(round(WINDOW_S[n] / dt))), k0)
            s_iso[n] = norm.normalise(n, obs, ctx)
            both = (np.abs(s_iso[n]) > ISOLATION_Z) & (np.abs(z[n]) > ISOLATION_Z)
            k = _first_persistent(both, n_persist, k0)
            iso_k.pop(n, None)
            if k is not None and n in fired_k:      # it joins the signature once it has fired
                iso_k[n] = max(k, fired_k[n])
    ev.first_alarm_s = float(t[k_alarm])
    see(k_alarm)
    # The signature's window counts judged time only: a held stretch (held_ticks) neither
    # shortens it nor shows in it (the statistics hold there and z is 0), so an alarm just
    # before a sharp turn is isolated on the seconds after it, and one just after it reads its
    # shapes on the judged seconds before and after (observe_judged).
    # (Counted so where the first alarm is a held residual's: a pose residual's alarm, judged in
    # every turn, keeps the plain window, or a heading offset at a turn's start gains the
    # heading-anchored position residuals that fire after the anchor's horizon: sensor.x.)
    held_all = held = held_ticks(context_index(extra, len(t), dt), dt)
    if min(fired_k, key=fired_k.get) not in HELD_RESIDUALS and not judged_window:
        held = np.zeros_like(held)
    n_iso = int(round(ISOLATION_WINDOW_S / dt))
    k_iso = judged_end(held, k_alarm, n_iso)
    see(k_iso)

    def joined(n: str, k_end: int, n_win: int) -> bool:
        # Each residual's window counts its own judged time: a held residual's the n_win
        # judged ticks up to k_end, a pose residual's (judged in every turn) the plain n_win
        # ticks after the alarm. A pose residual that fires while the others are held is that
        # much later on its own clock: a second fault's (tests/test_figures.py "two"), not
        # the first one's.
        if n not in iso_k:
            return False
        return iso_k[n] <= (k_end if n in HELD_RESIDUALS else min(k_end, k_alarm + n_win))

    # GENISA's difference of the sides is not observed on a step whose yaw is held by the
    # turning resistance (analytic_model.stiction: the yaw channel carries nothing of it, and
    # the step reports the difference held from the last observable ones). Where every step
    # from the alarm to the window's end was such a step, the input residuals say nothing of
    # a side: the isolation reads the table without them, as the forward detector does (its
    # rows of an input fault are read from r_y.u and r_y.r).
    read = monitored
    if has_stuck and isolate is None and bool(stuck[k_alarm:k_iso + 1].all()) and \
            any(n in monitored for n in VELOCITY_RESIDUALS):
        read = tuple(n for n in monitored if n not in INPUT_RESIDUALS)
    sig = [n for n in read if joined(n, k_iso, n_iso)]
    n_pose = n_iso
    ev.signature = sig
    rel = {n: float(np.abs(s_iso[n][min(k_iso, len(t) - 1)]) / ISOLATION_Z) for n in sig}
    kind = "unknown"
    if isolate is None:
        table = signatures.TABLE.restrict(read)
        m = signatures.match(table, observe_judged(held, sig, rel, s_iso, k_iso, dt, zt, iso_k))
        # Not isolated at the window's end: wait, up to ISOLATION_WAIT_S more (judged time), for
        # the residuals still on their way (a gyro bias in a turn: r_y.r's CUSUM takes 3.0-3.7 s,
        # measured), and isolate at the first later window whose signature one row explains.
        step = int(round(0.5 / dt))
        for extra_n in range(step, int(round(ISOLATION_WAIT_S / dt)) + 1, step):
            if m.location is not None:
                break
            k_try = judged_end(held, k_alarm, n_iso + extra_n)
            see(k_try)
            if k_try >= len(t):
                # the log ends within the wait: the verdict waits for it (decided at the log's
                # last tick, not before: a longer log may isolate)
                break
            sig_t = [n for n in read if joined(n, k_try, n_iso + extra_n)]
            rel_t = {n: float(np.abs(s_iso[n][k_try]) / ISOLATION_Z) for n in sig_t}
            m_t = signatures.match(table, observe_judged(held, sig_t, rel_t, s_iso, k_try, dt, zt,
                                                         iso_k))
            if m_t.location is not None:
                m, k_iso, sig, rel = m_t, k_try, sig_t, rel_t
                n_pose = n_iso + extra_n
                ev.signature = sig
        location, candidates, kind = m.location, list(m.candidates), m.kind
        ev.pairs = list(m.pairs)
    else:
        out = isolate(sig, rel, s_iso, k_iso, dt, zt, columns)
        location, candidates = out[0], out[1]
        if len(out) > 2:
            kind = out[2]
    ev.isolated_s = float(t[min(k_iso, len(t) - 1)])
    ev.pose_window_s = float(t[min(k_iso, k_alarm + n_pose, len(t) - 1)])
    first = min(fired_k, key=fired_k.get)
    if location is None and not judged_window and first not in HELD_RESIDUALS and \
            held_all[k_alarm:k_iso + 1].any():
        # A pose residual's alarm not isolated in its plain window, with the velocity and input
        # residuals held in it: a second look counts the window in judged time (below, the
        # position finding without a jump)
        return _evaluate(**args, judged_window=True)
    if location is None:
        if not sig and wheel_evidence:
            # An alarm whose residuals did not join the signature (input residuals on a long
            # straight): the locations that explain every residual that fired at all.
            table = signatures.TABLE.restrict(read)
            # (those fired by the window's end, each on its own clock as the signature: a later
            # firing is not known yet, and a pose residual's after its 3 s is a later fault's)
            fired_all = sorted((n for n in fired_k if n in read and fired_k[n] <= (
                k_iso if n in HELD_RESIDUALS else min(k_iso, k_alarm + n_pose))),
                key=RESIDUALS.index)
            candidates = list(signatures.explaining(table, observe_judged(
                held, fired_all, {n: 0.0 for n in fired_all}, s_iso, k_iso, dt, zt)))
        ev.candidates = candidates
        if wheel_evidence:
            k_on = max(reset_k.get(first, k_alarm), k0)
            _drivetrain(ev, None, extra, t, float(t[k_on]), see)
        return ev
    res = location_residual[location]
    if res not in monitored:
        # a later fault's evaluation that does not read the location's own residual: a gyro
        # bias after an input fault is the heading ramp (its size and onset come from it,
        # below), otherwise the first residual fired
        res = "r_y.psi" if location == "sensor.r" and "r_y.psi" in monitored else first
    x = np.nan_to_num(np.asarray(columns[res], dtype=float))
    if res in read:
        k_det = iso_k.get(res, k_alarm)
    else:
        # a residual the isolation did not read (r_u in the turning resistance's hold above)
        # is dated from its own firing within the window, not from a later join once the
        # sides were observed again, nor from a firing after the window
        k_det = fired_k[res] if fired_k.get(res, k_iso + 1) <= k_iso else k_alarm
    # when (and whether) the residual fired and joined the signature is read up to then
    see(k_det)
    if res in fired_k and (res in read or fired_k[res] <= k_iso):
        see(fired_k[res])
    # The look-back counts judged time, as the signature's window does: a held turn between the
    # onset and the residual's firing (an input fault on a straight shows its side only once
    # the rover turns, and that turn is held) neither shortens it nor moves the change point
    # to the held stretch's start.
    n_look = int(round(ONSET_LOOKBACK_S / dt))
    lo = judged_start(held, k_det, n_look)
    def blind(n: str) -> bool:
        """Was ``n``'s last reset a held tick (its CUSUM kept at 0 there, whatever the data)?"""
        return n in HELD_RESIDUALS and n in reset_k and reset_k[n] >= 0 and \
            bool(held_all[reset_k[n]])
    if res in reset_k:
        # the CUSUM's last reset before it fired bounds the change from below (1 s of slack:
        # the trailing mean spreads a step over its window); a reset on a held tick says only
        # that the statistic was held, so the bound is the start of that held stretch (a
        # velocity-sensor fault that begins inside a held turn is dated from its data there)
        k_r = reset_k[res]
        if blind(res):
            k_r = int(np.flatnonzero(~held_all[:k_r])[-1]) + 1 if (~held_all[:k_r]).any() else 0
        lo = max(lo, k_r - int(round(1.0 / dt)))
    jump = (_jumped(location, extra, t, envelope,
                    max(k0, k_alarm - int(round(ONSET_LOOKBACK_S / dt))), k_iso,
                    min(k_iso, k_alarm + n_pose))
            if wheel_evidence and res == location_residual.get(location) else None)
    # the size window runs from the residual's own firing (isolation may come later)
    hi_want = min(k_det, fired_k.get(res, k_det)) + int(round(MAGNITUDE_WINDOW_S / dt))
    hi = min(len(x), hi_want)
    if jump is not None and jump[0]:
        # A pose channel that jumped once, as no motion of the rover can (_jumped): the
        # offset is that step, dated at it and sized by the residual's mean over the
        # isolation persistence after it less its mean over as long before (the residual
        # subtracts the dead reckoning, so the rover's own motion is not in the step): no
        # size window to wait for
        k_on = int(jump[2])
        n_s = max(1, int(round(PERSISTENCE_S / dt)))
        see(k_on + n_s - 1)
        before = x[max(k0, k_on - n_s):k_on]
        magnitude = float(x[k_on:k_on + n_s].mean() - (before.mean() if len(before) else 0.0))
        if location == "sensor.psi":
            magnitude = (magnitude + math.pi) % (2.0 * math.pi) - math.pi
    elif location.startswith("input.") and has_stuck and res in INPUT_RESIDUALS:
        see(hi_want - 1)
        # Onset from the sum, which steps by the whole fault at its onset, stuck or not; size
        # from the faulty side once the difference has been seen (from the first non-stuck step
        # after the onset: before it the side shows half the fault, after it the stiction
        # estimate holds what was seen). The sum also carries the other side's mismatch.
        total = sum(np.nan_to_num(np.asarray(columns[n], dtype=float)) for n in INPUT_RESIDUALS)
        k_on = lo + change_point(total[lo:k_det + 1])
        # On a straight the side shows half the fault, so its CUSUM can leave 0 for good seconds
        # after the onset (measured: input.left=-0.35@40 on random-103, last reset at 44.2 s):
        # the change point over the whole look-back is taken where the sum between it and the
        # bounded one already carries the fault (same sign, at least half of the sum after).
        lo_sum = max(k0, judged_start(held, k_det, n_look))
        k_b = lo_sum + change_point(total[lo_sum:k_det + 1])
        if k_b < k_on:
            after = float(total[k_on:k_det + 1].mean())
            if float(total[k_b:k_on].mean()) * np.sign(after) >= 0.5 * abs(after):
                k_on = k_b
        seen = np.flatnonzero(~stuck[k_on:hi])
        k_m = k_on + int(seen[0]) if len(seen) else hi
        if hi > k_m:
            magnitude = x[k_m:hi].mean()
        else:
            # the difference not observed in the size window: the sum carries the whole fault
            # of the side the isolation named
            magnitude = total[k_on:hi].mean() if hi > k_on else total[min(k_on, len(x) - 1)]
    else:
        see(hi_want - 1)
        k_on = lo + change_point(x[lo:k_det + 1])
        if first in reset_k and reset_k[first] < k_on and not blind(first):
            # The first alarm's CUSUM left 0 for good at its last reset: before a fault the
            # statistic sits at 0, so the reset is rarely before the onset, while the change
            # point of a velocity residual can be pulled late by a turn artefact (a gyro bias
            # on the serpentine: r_y.psi's ramp resets at 30.49 s, r_y.r's change point 31.94 s).
            k_on = reset_k[first]
        magnitude = x[k_on:hi].mean() if hi > k_on else x[k_on]
        if location in POSE_LOCATIONS:
            # A pose offset shows whole in the bounded residual over [t0, t0 + H): sized there,
            # not from the recorded residual, whose whole-run dead reckoning drifts with noisy
            # sensors (measured: sensor.y=+-1@35 on random-107 with default noise read as
            # 1.27 and -0.73 m from the recorded residual, 0.27 m of drift by the onset).
            if location == "sensor.psi":
                b = bounded_pose(columns["r_y.psi"], dt)
            else:
                b = anchored_position(columns, extra, dt)[0 if location == "sensor.x" else 1] \
                    if extra is not None and all(c in extra for c in POSITION_COLUMNS) \
                    else bounded_pose(columns[res], dt)
            k_h = min(len(b), k_on + int(round(POSE_HORIZON_S / dt)))
            if k_h > k_on:
                see(k_on + int(round(POSE_HORIZON_S / dt)) - 1)
                magnitude = float(b[k_on:k_h].mean())
        if location == "sensor.r" and "r_y.psi" in sig:
            # A gyro bias b ramps the dead-reckoned heading's residual at -b for H seconds
            # from its onset, whatever the route; r_y.r carries b plus the turns' model
            # mismatch (0.044 rad/s mean for b = 0.03 on the serpentine, measured). Onset and
            # size from the ramp, where the heading residual is in the signature: the hinge
            # fit from the look-back to the signature's window end, then again over at most H
            # from the ramp's start.
            psi = np.nan_to_num(np.asarray(columns["r_y.psi"], dtype=float))
            lo_p = max(k0, k_alarm - int(round(ONSET_LOOKBACK_S / dt)))
            hi_p = min(len(psi), k_alarm + int(round(ISOLATION_WINDOW_S / dt)) + 1)
            see(k_alarm + int(round(ISOLATION_WINDOW_S / dt)))
            k_h, _ = hinge(psi[lo_p:hi_p])
            hi_p = min(hi_p, lo_p + k_h + int(round(POSE_HORIZON_S / dt)))
            k_h, slope = hinge(psi[lo_p:hi_p])
            k_on, magnitude = lo_p + k_h, -slope / dt
    if size_gain is not None and location in size_gain:
        magnitude = magnitude / size_gain[location]
    finding = Finding(location, float(t[k_on]), float(magnitude), float(t[k_det]), res, kind)
    if sensor_noise is not None:
        held = tuple((extra or {}).get(HELD_KEY, ()))
        # the monitored channels only: a later fault's evaluation must not find the earlier
        # fault's noisy channel again
        noise = _noise_kind(finding, {n: columns[n] for n in monitored if n in columns}, t,
                            k_alarm, k0, ideal=sensor_noise == "none", held=held, extra=extra)
        # both kinds read the channels' tick-to-tick change over NOISE_POST_S from the alarm
        see(k_alarm + int(round(signatures.NOISE_POST_S / dt)))
        if noise is not None:
            if noise.kind == "noise":
                ev.findings.append(noise)
                return ev
            finding = noise
    if jump is not None and jump[0]:
        # no motion of the rover, hence no motor or wheel fault, moves a pose so: the
        # encoders have nothing to add to this finding (nor their window to wait)
        ev.findings.append(finding)
        return ev
    if jump is not None and jump[1] and finding.kind in ("offset", "unknown"):
        # An offset of the size the detector is designed to see jumps by more than the bound
        # the test resolves; a pose residual that rose without a jump is a ramp, which a
        # velocity or heading sensor's fault integrated into the dead reckoning makes as well
        # (measured, held out: a speed sensor's gain of 0.8 on a spin route, whose velocity
        # residuals are held in the spins, was named sensor.y). Where the pose residual alarmed
        # while the velocity residuals were held, they had no judged time to show the fault
        # in: a second look counts the window in judged time, as for a held residual's alarm
        # (a velocity sensor's row then explains the ramp and the velocity residual together);
        # if it names the pose again, or nothing was held: not isolated, with them
        ramp = [finding.location] + list(POSE_RAMP_CANDIDATES)
        if not judged_window and held_all[k_alarm:k_iso + 1].any():
            second = _evaluate(**args, judged_window=True)
            if not second.findings:
                second.candidates = list(dict.fromkeys(ramp + list(second.candidates)))
            return second
        ev.candidates = list(dict.fromkeys(ramp))
        return ev
    if not wheel_evidence or not _drivetrain(ev, finding, extra, t, finding.onset_s, see):
        ev.findings.append(finding)
    return ev


#: The locations whose fault ramps a position residual as the rover drives (the dead
#: reckoning integrates the velocity sensors along the heading): what a position finding
#: without a jump cannot be told from (:func:`_evaluate`).
POSE_RAMP_CANDIDATES: tuple[str, ...] = ("sensor.u", "sensor.v", "sensor.r", "sensor.psi")


def _jumped(location: str, extra: Mapping[str, np.ndarray] | None, t: np.ndarray,
            envelope: Mapping[str, float] | None, k_lo: int, k_hi: int,
            k_pose: int) -> tuple[bool, bool, int | None] | None:
    """``(jumped, resolved, the jump's tick)`` for a finding at the pose location ``location``
    (None for another location, or without the envelope or the channel): whether its channel
    jumped once, from ``k_lo`` to its residual's window end ``k_pose``, as no motion of the rover can (:func:`_implausible`: more than the model's
    envelope speed times :data:`ENVELOPE_MARGIN` over the channel's sample period, plus
    :data:`JUMP_NOISE`): a motor or wheel fault moves the rover, and so its pose, within that
    envelope, so the finding is the channel's whatever the wheel encoders say. One jump: an
    offset's step (a channel that keeps jumping is another matter, :func:`_unexplained`). The
    period: one tick for a channel sampled every tick (not in ``extra``'s :data:`HELD_KEY`,
    which the onboard side knows from its sensors' rates), else :data:`SLOWEST_PERIOD_S`: with
    ``default`` sensors 0.15 m and 0.13 rad a tick (the noise's share most of it), with the
    ``field`` GNSS's 10 Hz 0.58 m and 0.83 rad. ``resolved``: that bound is under the
    residual's target shift (:data:`TARGET_SHIFT`), so any offset the detector is designed to
    see jumps past it (position with ``none`` and ``default`` sensors; not the heading, nor
    the ``field`` GNSS)."""
    if envelope is None or extra is None or location not in POSE_LOCATIONS:
        return None
    ch = location.split(".")[1]
    c = "y." + ch
    if c not in extra:
        return None
    period = SLOWEST_PERIOD_S
    if HELD_KEY in extra and f"r_y.{ch}" not in tuple(extra[HELD_KEY]):
        period = float(t[1] - t[0])
    bad = _implausible({c: extra[c]}, t, k_lo, k_hi, envelope, k_pose=k_pose, period_s=period)
    rate = envelope["r_max"] if ch == "psi" else envelope["u_max"]
    bound = ENVELOPE_MARGIN * rate * period + JUMP_NOISE[c]
    jumped = c in bad and bad[c][1] == 1
    return jumped, bound < TARGET_SHIFT[f"r_y.{ch}"], bad[c][0] if jumped else None


def _frozen(extra: Mapping[str, np.ndarray] | None, monitored: Sequence[str],
            fired_k: Mapping[str, int], t: np.ndarray, k_alarm: int, k0: int,
            k_end: int) -> list[tuple[str, int, int]]:
    """The channels that latched a reading, decided at the first tick any did:
    ``(residual, onset tick, decision tick)`` in the order of :data:`RESIDUALS`, all with the
    same decision tick (the earliest; nothing after it is read). A channel residual
    ``r_y.<c>`` in ``monitored`` whose measurement ``y.<c>`` is in ``extra`` is latched at tick
    ``k`` (from the alarm ``k_alarm`` to ``k_end``, its isolation window) where it has fired
    by ``k`` and its reading has not changed over the last :data:`DROPOUT_S` of ticks (each
    compared with the reading one sample period before: one tick, or
    :data:`SLOWEST_PERIOD_S` for a channel in ``extra``'s :data:`HELD_KEY`, which holds its
    samples between ticks). The onset is the sample the reading holds.

    No constant comes from a campaign. Every sensor of the noisy presets adds continuous white
    noise to each sample (``mujoco_rover.sensors``: a float drawn anew), so two equal samples
    have probability 0 unless the sensor latched; with ideal sensors a reading is the true
    state, and its residual having fired says the model moved away from a reading that stood
    still bit for bit, which no motion of a driving rover does. The persistence is the
    dropout's: two samples of the slowest sensor (a latched sensor is a stopped one that still
    reports). A repeat still short of it at the log's end asks for the verdict to be taken
    again once it would be long enough (:meth:`Horizon.recheck`): the stream has no other
    trigger for it."""
    return _first_decided(_latches(extra, monitored, fired_k, t, k_alarm, k0, k_end)[0])


def _first_decided(found: list[tuple[str, int, int]]) -> list[tuple[str, int, int]]:
    """The latches of :func:`_latches` decided at the earliest decision tick."""
    if not found:
        return []
    k1 = min(k for _, _, k in found)
    return [f for f in found if f[2] == k1]


def _latches(extra: Mapping[str, np.ndarray] | None, monitored: Sequence[str],
             fired_k: Mapping[str, int], t: np.ndarray, k_alarm: int, k0: int,
             k_end: int) -> tuple[list[tuple[str, int, int]], int | None]:
    """:func:`_frozen`'s test per channel: every channel's first latched tick
    ``(residual, onset tick, decision tick)``, and, where none is found and the log ends
    inside the window with a fired channel's reading repeating, the tick its repeat would
    reach the persistence (None otherwise): a verdict taken now must be taken again then."""
    if extra is None:
        return [], None
    dt = float(t[1] - t[0])
    n_rep = max(1, int(round(DROPOUT_S / dt)))
    held = tuple(extra.get(HELD_KEY, ()))
    found, pending = [], None
    for n in signatures.CHANNEL_RESIDUALS:
        c = "y." + n.split(".")[1]
        if n not in monitored or n not in fired_k or c not in extra:
            continue
        lag = max(1, int(round(SLOWEST_PERIOD_S / dt))) if n in held else 1
        y = np.asarray(extra[c], dtype=float)[:k_end + 1]
        k_lo = max(k_alarm, fired_k[n], k0)
        if len(y) <= max(k_lo, lag):
            continue
        same = np.zeros(len(y), dtype=bool)
        same[lag:] = (y[lag:] == y[:-lag]) & np.isfinite(y[lag:])
        idx = np.arange(len(y))
        start = np.maximum.accumulate(np.where(~same, idx + 1, 0))     # the repeat's first tick
        on = np.maximum(start - lag, 0)              # the sample the repeated reading holds
        hit = np.flatnonzero((idx + 1 - start >= n_rep)[k_lo:])
        if len(hit):
            k = k_lo + int(hit[0])
            found.append((n, int(on[k]), k))
        elif same[-1] and len(y) - 1 < k_end:
            k = int(start[-1]) + n_rep - 1
            pending = k if pending is None else min(pending, k)
    return found, (None if found else pending)


#: A channel has stopped reporting once it has been missing (NaN) this long, s. Its sensor
#: reports every sample period (held between samples, never NaN, when it samples slower than
#: the control rate); the slowest of the presets is the ``field`` GNSS at 10 Hz
#: (``mujoco_rover.sensors``). One missing sample may be a late one; the second in a row is a
#: sensor that stopped: two periods of the slowest sensor, 0.2 s, inside the 0.5 s the
#: onboard side must alarm within (issue 30). A faster channel could be declared earlier; one
#: figure for all keeps the rule independent of the preset.
DROPOUT_S = 2 * 0.1


def dropouts(columns: Mapping[str, np.ndarray], monitored: Sequence[str], k0: int,
             dt: float) -> list[tuple[str, int, int]]:
    """The channels that stopped reporting: ``(residual, k_stop, k_alarm)`` in the order of
    ``k_alarm``, where ``k_alarm >= k0`` is the first tick at which the residual has been NaN
    for :data:`DROPOUT_S` (the ticks up to it, inclusive) and ``k_stop`` the first tick of that
    stretch.

    The onboard FDI reports NaN for the residuals of a channel that stopped
    (:mod:`analytic_model.missing`) and holds its last value for the models. The channel
    residuals ``r_y.<c>`` name the channel; a detector reading only ``r_u`` sees a velocity
    stop as both input residuals NaN (GENISA's step misses a velocity; its last row, whose step
    has not been taken yet, is NaN in every run and is never a stretch this long), reported
    under ``r_u.left``. Causal: the verdict at tick ``k`` reads the residuals up to ``k``.
    """
    n_drop = max(1, int(round(DROPOUT_S / dt)))
    out = []
    for n, (run, last_ok) in _missing_runs(columns, monitored).items():
        hit = np.flatnonzero((run >= n_drop) & (np.arange(len(run)) >= k0))
        if len(hit):
            k = int(hit[0])
            out.append((n, int(last_ok[k]) + 1, k))
    return sorted(out, key=lambda x: x[2])


def _missing_runs(columns: Mapping[str, np.ndarray],
                  monitored: Sequence[str]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per residual a stop is read on (:func:`dropouts`), the run length of NaN ending at each
    tick (ticks) and the last tick before it that was not NaN (-1: none)."""
    names = [n for n in POSE_RESIDUALS + VELOCITY_RESIDUALS if n in monitored]
    masks = {n: np.isnan(np.asarray(columns[n], dtype=float)) for n in names}
    if not names and all(n in monitored for n in INPUT_RESIDUALS):
        masks = {"r_u.left": np.isnan(np.asarray(columns["r_u.left"], dtype=float))
                 & np.isnan(np.asarray(columns["r_u.right"], dtype=float))}
    out = {}
    for n, miss in masks.items():
        idx = np.arange(len(miss))
        last_ok = np.maximum.accumulate(np.where(~miss, idx, -1))
        out[n] = (idx - last_ok, last_ok)
    return out


def dropout_statistics(columns: Mapping[str, np.ndarray], monitored: Sequence[str],
                       t: np.ndarray, start_s: float | None = None) -> dict[str, Statistic]:
    """Per residual a stop is read on that is missing (NaN) for at least :data:`DROPOUT_S`
    somewhere from the warm-up (or ``start_s``) on, the :class:`Statistic` of kind ``"dropout"``
    that :func:`dropouts` tests: how long it has been missing at each tick, s, against the
    persistence (rounded to ticks)."""
    dt = float(t[1] - t[0])
    k0 = int(round(WARMUP_S / dt))
    if start_s is not None:
        k0 = max(k0, int(np.searchsorted(t, start_s - 1e-9 * dt)))
    n_drop = max(1, int(round(DROPOUT_S / dt)))
    out = {}
    for n, (run, _) in _missing_runs(columns, monitored).items():
        hit = np.flatnonzero((run >= n_drop) & (np.arange(len(run)) >= k0))
        if not len(hit):
            continue
        k = int(hit[0])
        out[n] = Statistic(n, "dropout", run * dt, n_drop * dt, "s", float(t[k]),
                           float(t[min(k0, len(t) - 1)]), start_k=min(k0, len(t) - 1), fired_k=k)
    return out


#: Kind ``stuck`` where the detector reads the measurement itself (``extra["y.<c>"]``): at
#: least this fraction of its tick-to-tick changes after the alarm are exactly 0 (a stuck sensor
#: repeats its latched value; noise alone never repeats a float).
STUCK_REPEAT = 0.9


def _noise_kind(finding: Finding, columns: Mapping[str, np.ndarray], t: np.ndarray,
                k_alarm: int, k0: int, ideal: bool, held: Sequence[str] = (),
                extra: Mapping[str, np.ndarray] | None = None) -> Finding | None:
    """The kinds the per-tick noise of the channel residuals tells
    (:func:`analytic_model.signatures.noisy_channels`), or None.

    One channel residual whose noise rose (past :data:`~analytic_model.signatures.NOISE_RATIO`
    of its own before the alarm; with ideal sensors past
    :data:`~analytic_model.signatures.IDEAL_NOISE_LEVEL`) is that sensor, kind ``noise``, whatever the rest of the signature said (nothing else adds
    white noise to one measurement; the smoothed residuals of the others can fire with it:
    GENISA differentiates a noisy velocity): onset at the change point of the tick-to-tick
    change's magnitude from the warm-up to the alarm, size the added standard deviation ``sqrt((s_after^2 - s_before^2) / 2)``
    (a difference of white noise has twice its variance). A sensor finding whose own channel's
    noise vanished (under :data:`~analytic_model.signatures.STUCK_RATIO`) is kind ``stuck``.
    ``held``: the channel residuals whose measurement is held between samples taken less often
    than every tick (:data:`HELD_KEY`); their tick-to-tick change is the model's between two
    samples, not the sensor's noise, so neither kind is read on them. Where ``extra`` holds the
    measurement ``y.<c>``, ``stuck`` also needs it to repeat (:data:`STUCK_REPEAT`).
    """
    dt = float(t[1] - t[0])
    noisy = signatures.noisy_channels(columns, k_alarm, k0, dt, ideal, held)
    if len(noisy) == 1:
        n = noisy[0]
        d = np.abs(np.diff(np.nan_to_num(np.asarray(columns[n], dtype=float))))
        # from the warm-up: a noise fault's smoothed residuals may fire long after it began
        # (their mean stays 0), so the change-point look-back of a step would miss it
        k_on = k0 + change_point(d[k0:k_alarm + 1])
        hi = k_alarm - int(round(signatures.NOISE_PRE_GAP_S / dt))
        post = np.diff(np.asarray(columns[n], dtype=float))[k_on:k_alarm
                                                             + int(round(signatures.NOISE_POST_S / dt))]
        before = (0.0 if ideal or hi - k0 < 2 else
                  signatures._mad(np.diff(np.asarray(columns[n], dtype=float))[k0:hi]))
        size = math.sqrt(max(signatures._mad(post) ** 2 - before ** 2, 0.0) / 2.0)
        return Finding("sensor." + n.split(".")[1], float(t[k_on]), size, float(t[k_alarm]), n,
                       "noise")
    if not ideal and finding.location.startswith("sensor."):
        own = signatures.noise_ratios(columns, k_alarm, k0, dt, held).get(finding.residual,
                                                                          float("nan"))
        y = (extra or {}).get("y." + finding.location.split(".")[1])
        if y is not None:
            # A stuck sensor repeats one value: where the detector reads the measurement, it
            # must stand still, not merely the residual's noise drop (a 0.1 rad/s gyro bias on
            # random-103 with default noise: r_y.r's tick-to-tick spread fell to 0.2 of the
            # turns' before it, and the bias was read as stuck).
            post = np.diff(np.asarray(y, dtype=float))[
                k_alarm:k_alarm + int(round(signatures.NOISE_POST_S / dt))]
            if len(post) and np.mean(post == 0.0) < STUCK_REPEAT:
                own = float("nan")
        if np.isfinite(own) and own < signatures.STUCK_RATIO:
            return Finding(finding.location, finding.onset_s, finding.magnitude,
                           finding.detected_s, finding.residual, "stuck")
    return None


#: The key of ``extra`` that holds the onboard model's traction factor (the calibration's,
#: :class:`analytic_model.params.RoverParams`), from which the encoders' H1 is derived; a
#: setting of the detector (:meth:`analytic_model.onboard.DetectorSettings.constants`).
TRACTION_KEY = "traction_factor"


def _delta_shift(extra: Mapping) -> float:
    """The encoders' H1 (:func:`analytic_model.wheels.change_of_interest`) from the onboard
    model's traction factor (``extra[TRACTION_KEY]``)."""
    if TRACTION_KEY not in extra:
        raise ValueError(f"evaluation: the encoders' test needs extra[{TRACTION_KEY!r}], the "
                         "onboard model's traction factor (DetectorSettings.constants())")
    return wheels.change_of_interest(float(extra[TRACTION_KEY]))


def _encoder_counts(extra: Mapping) -> int | None:
    """The encoders' counts per wheel revolution the onboard side knows for the sensor preset
    in ``extra["noise"]`` (:data:`analytic_model.detect.motors.SENSES`; None: ideal or
    unknown)."""
    sense = SENSES.get(str(extra.get("noise", "none")))
    return None if sense is None else sense.counts_per_rev


def _see_window(t: np.ndarray, onset_s: float, see: Callable[[int], None]) -> None:
    """The fixed-window rule reads the encoders up to :data:`analytic_model.wheels.WINDOW_S`
    after the onset (past the log's end: the tick it asks for)."""
    see(int(np.searchsorted(t, onset_s + wheels.WINDOW_S, side="right")) - 1)
    past = onset_s + wheels.WINDOW_S - float(t[-1])
    if past > 0:
        see(len(t) - 1 + max(1, int(math.ceil(past / float(t[1] - t[0]) - 1e-6))))


def _drivetrain(ev: Evaluation, finding: Finding | None, extra: Mapping | None, t: np.ndarray,
                onset_s: float, see: Callable[[int], None] = lambda k: None) -> bool:
    """Refine with the wheel encoders (:mod:`analytic_model.wheels`); True if they overrule
    ``finding``.

    Where a side's front-rear wheel-speed difference changed after the onset, the fault is in
    a motor or a wheel: a boundary fault leaves it (an input fault drives both motors of a side
    with the same voltage; a chassis sensor does not touch the wheels). The finding is then
    withdrawn, not isolated, with the drivetrain candidates (:func:`analytic_model.wheels.
    drivetrain`) and the finding's location if it was a sensor (a lying gyro picks the wrong
    stretches as straight: it moved the difference by half the threshold, measured). Where
    nothing changed and the finding is ``input.<side>``, the side's motors and wheels become
    its candidates: an open motor or a larger winding resistance leaves no trace on the
    encoders' straights (measured), so the encoders cannot clear them. A ``sensor.u`` finding
    is withdrawn (candidates: it, the inputs, every motor and wheel) where the measured speed
    did not move against the encoders' ground speed.

    When: the sequential tests (:func:`analytic_model.wheels.relative_speed_change`,
    :func:`~analytic_model.wheels.speed_change`) decide at the first block whose evidence
    suffices. Their "no change" (and a speed sensor's "moved") stands there; their "changed"
    (and "not moved"), which would withdraw the finding, stands where the fixed-window rule
    (:func:`~analytic_model.wheels.window_change`, ``window_speed_change``) on the span read so
    far agrees. Otherwise, and where the tests are undecided at the cap, the fixed-window rule
    over :data:`analytic_model.wheels.WINDOW_S` after the onset decides. ``see`` records the
    last tick each read.
    """
    if extra is None or not all(c in extra for c in wheels.COLUMNS):
        return False
    counts = _encoder_counts(extra)
    # The tests' reference ends ONSET_LOOKBACK_S before the onset: the onset is the change point
    # searched over that span before the alarm, and a residual that rises slowly puts it late
    # (measured: wheel.fl:radius=0.9@30 on random-110, ideal sensors, estimated 32.21 s; a
    # reference up to the estimate read the changed wheels as the rover's normal).
    gap = ONSET_LOOKBACK_S
    if finding is not None and finding.location == "sensor.u":
        # The encoders measure the ground speed too: a speed-sensor fault moves the measured
        # speed against them, a motor fault that reads as one (both input residuals and r_y.u:
        # an open motor, measured) does not.
        seq = wheels.speed_change(extra, t, onset_s, TARGET_SHIFT["r_y.u"], counts, gap)
        moved = None
        if seq is not None and seq.decision in (-1, 1):
            see(seq.want)
            moved = True
        elif seq is not None and seq.decision == 0:
            w = wheels.window_speed_change(extra, t, onset_s, end_s=float(t[seq.k]))
            if w is not None and abs(w) < wheels.SPEED_MIN:
                see(seq.want)
                moved = False
        if moved is None:
            _see_window(t, onset_s, see)
            w = wheels.window_speed_change(extra, t, onset_s)
            moved = None if w is None else abs(w) >= wheels.SPEED_MIN
        if moved is False:
            ev.candidates = (["sensor.u"] + list(INPUT_LOCATIONS)
                             + [f"{g}.{w}" for g in ("motor", "wheel") for w in wheels.WHEELS])
            return True
    shift = _delta_shift(extra)

    def judge(bias: float):
        seq = wheels.relative_speed_change(extra, t, onset_s, shift, yaw_bias=bias,
                                           counts_per_rev=counts, gap_s=gap)
        if seq is not None and seq.readable and not seq.undecided:
            if not seq.changed:
                see(seq.want)
                return seq
            conf = wheels.window_change(extra, t, onset_s, end_s=float(t[seq.k]),
                                        yaw_bias=bias)
            if conf is not None and conf.changed:
                see(seq.want)
                return conf
        _see_window(t, onset_s, see)
        return wheels.window_change(extra, t, onset_s, yaw_bias=bias)

    # A gyro-bias finding is checked on the straights of the gyro it claims, corrected by its
    # size (uncorrected, the biased gyro picks turns as straights: measured, a 0.1 rad/s bias
    # on random-102 and random-103 with default noise moved the front-rear difference past the
    # threshold and was withdrawn).
    bias = (finding.magnitude if finding is not None and finding.location == "sensor.r"
            and finding.magnitude is not None and np.isfinite(finding.magnitude) else 0.0)
    evidence = judge(bias)
    if bias and evidence is not None and not evidence.readable:
        # No straight stretch once the claimed bias is taken off: the claim and the measured
        # yaw rate disagree on whether the rover drove straight after the onset. The encoders
        # are then read on the measured one; where that withdraws the finding, sensor.r stays
        # among the candidates, so a real gyro bias on a route that kept turning becomes "not
        # isolated", never another location (found held out: wheel.fr and wheel.rr:radius=0.9
        # on random-111 with default sensors read as sensor.r 0.057, no straight stretch in the
        # corrected view; benchmarks/tools/encoder_held_out.py).
        evidence = judge(0.0)
    if evidence is None:
        return False
    if not evidence.changed:
        if finding is not None and finding.location.startswith("input."):
            ev.candidates = wheels.side_candidates(finding.location.split(".")[1])
        elif finding is None:
            # the encoders cannot clear the motors and wheels of a candidate input side
            ev.candidates = list(dict.fromkeys(
                ev.candidates + [c for loc in ev.candidates if loc.startswith("input.")
                                 for c in wheels.side_candidates(loc.split(".")[1])]))
        return False
    _, cand, _ = wheels.drivetrain(evidence)
    keep = [c for c in ([finding.location] if finding is not None else ev.candidates)
            if c.startswith("sensor.")]
    ev.candidates = list(dict.fromkeys(cand + keep))
    ev.drivetrain = evidence
    return True
