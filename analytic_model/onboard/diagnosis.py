"""The onboard diagnosis, tick by tick: what the rover runs, and what FDIR will act on.

:class:`OnboardDiagnosis` is fed one control tick at a time, ``step(y_k, u_k, t_k, ...)``, and
returns the events new at that tick: the alarm, and each verdict (a finding: location, kind,
onset, size, ``decided_s``; or "not isolated" with its candidates) once it is decided.
:meth:`OnboardDiagnosis.diagnosis` is the detector's part of ``diagnosis.json`` so far. It reads
nothing after ``t_k``: everything it holds is built from the ticks fed.

How (docs/detection.md, "The onboard object, tick by tick"):

1. **Residuals**: :class:`analytic_model.onboard.OnboardFDI`, one step per tick (the output
   residuals of tick ``k`` are known at ``k``; GENISA's input residuals of row ``k`` at
   ``k + 1``).
2. **Alarm, in tick form**: each monitored residual's detection signal (the trailing means,
   the bounded pose, the heading-anchored position of :mod:`analytic_model.evaluation`), its
   normalisation in the tick's manoeuvre context and its two-sided CUSUM are advanced by one
   tick with ring buffers (:class:`_Trailing`, :class:`_Lag`): the same running sums the
   one-pass form differences (``np.cumsum`` adds in sequence), the same Lindley recursion its
   closed form solves, the same constants and the same :class:`~analytic_model.evaluation.
   Normalisation` and thresholds (:class:`DetectorSettings`); a channel that stopped reporting
   alarms once its NaN stretch reaches :data:`~analytic_model.evaluation.DROPOUT_S`. O(1) per
   tick. The first tick a residual fires or a dropout persists is the one-pass form's first
   alarm (held equal by tests/test_onboard_stream.py).
3. **Verdicts, on the buffered prefix**: from the alarm on (or from the first block at which
   the motor currents' test passes its threshold, in tick form too:
   :class:`analytic_model.detect.motors.AlarmStream`), the detector's one-pass evaluation
   (:meth:`analytic_model.detect.detectors.ResidualDetector.evaluate`) runs on the log so far
   at the block ends of the current test (:data:`CADENCE_S`) where it can decide something the
   last one did not (:meth:`OnboardDiagnosis._due`: not while the last verdict waits for
   ticks still to come, :attr:`analytic_model.evaluation.Evaluation.waits_s`, and nothing new
   fired, stopped or alarmed in the currents). A verdict whose ``decided_s`` is
   before the tick evaluated read nothing it could still change (every window it reads is
   recorded, clipped at the log's end, :class:`analytic_model.evaluation.Horizon`; the current
   test's last block is decided when the log ends there, so such a verdict is ``decided_s`` at
   the tick evaluated and waits for the next block), and it is emitted then: by the cut
   contract (tests/test_causality.py) it is the finding the one-pass form gives on the whole
   log, emitted within :data:`CADENCE_S` after its ``decided_s``.

The one-pass form stays the campaigns' (it is one evaluation per run); this object shares its
settings, its constants and its isolation functions, and holds no rule of its own.

At the end of the log, :meth:`OnboardDiagnosis.close` takes the verdict on the whole log (what
the one-pass form writes, a verdict decided at the last tick included).

This module never imports mujoco.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

from .. import evaluation
from ..detect import detectors as _detectors
from ..detect import motors
from ..evaluation import (CONTEXTS, CUSUM_DRIFT, HELD_CONTEXTS, HELD_KEY, HELD_RESIDUALS,
                          INPUT_RESIDUALS,
                          HELD_TAIL_S, MAX_HELD_S, POSE_RESIDUALS, RESIDUALS, SPIN_SPEED, STILL_V, STOP_SPEED,
                          TARGET_SHIFT, TIGHT_TURN_RATE, TURN_RATE, VELOCITY_RESIDUALS,
                          VOLTAGE_LIMIT_KEY, WINDOW_S)
from ..params import RoverParams
from ..targets import TargetFilter
from .fdi import OnboardFDI

__all__ = ["DetectorSettings", "OnboardDiagnosis", "CADENCE_S"]

#: How often the verdicts are evaluated after an alarm, s: at every block end of the motor
#: currents' test (:data:`analytic_model.detect.motors.BLOCK_S`), whose verdict moves only
#: there; the residuals' verdicts are emitted at the same ticks, at most this long after their
#: ``decided_s``.
CADENCE_S = motors.BLOCK_S
#: The output residuals' order in ``y`` (:data:`analytic_model.residuals.OUTPUT_NAMES`).
_CHANNELS = ("u", "v", "r", "x", "y", "psi")
_WHEELS = ("fl", "fr", "rl", "rr")


@dataclass(frozen=True)
class DetectorSettings:
    """What the detector is set to, one object for the one-pass form and the tick form.

    Attributes
    ----------
    noise : str
        The sensor preset the rover carries: its normalisation and thresholds
        (:func:`analytic_model.calibration.detector_design`), its current sense
        (:data:`analytic_model.detect.motors.SENSES`).
    thresholds : mapping of residual -> float
        CUSUM thresholds, spread-ticks.
    voltage_limit_v : float
        The motors' voltage limit, V (:data:`analytic_model.evaluation.VOLTAGE_LIMIT_KEY`).
    held_residuals : tuple of str
        The channel residuals whose sensor is sampled slower than the control rate
        (:data:`analytic_model.evaluation.HELD_KEY`).
    """

    noise: str
    thresholds: Mapping[str, float]
    voltage_limit_v: float = 12.0
    held_residuals: tuple[str, ...] = ()

    @classmethod
    def shipped(cls, noise: str, voltage_limit_v: float = 12.0,
                held_residuals: Sequence[str] = ()) -> "DetectorSettings":
        """The shipped calibration's thresholds for ``noise`` (``ValueError`` if it holds none)."""
        from ..calibration import detector_design
        thresholds, _ = detector_design(noise)
        return cls(noise, dict(thresholds), float(voltage_limit_v), tuple(held_residuals))

    def normalisation(self) -> evaluation.Normalisation:
        from ..calibration import detector_design
        return detector_design(self.noise)[1]

    def constants(self) -> dict:
        """The entries of a detector's ``extra`` that are settings, not columns."""
        return {"noise": self.noise, VOLTAGE_LIMIT_KEY: float(self.voltage_limit_v),
                HELD_KEY: tuple(self.held_residuals)}


class _Trailing:
    """:func:`analytic_model.signals.trailing_mean` tick by tick: the running sum (the one
    ``np.cumsum`` forms, in the same order) differenced over the last ``n`` ticks."""

    __slots__ = ("c", "hist")

    def __init__(self, n: int):
        self.c = 0.0
        self.hist: deque = deque([0.0], maxlen=n + 1)

    def push(self, x: float) -> float:
        self.c += x
        self.hist.append(self.c)
        return (self.c - self.hist[0]) / (len(self.hist) - 1)


class _Lag:
    """The value ``n`` ticks ago (None before there is one)."""

    __slots__ = ("n", "hist")

    def __init__(self, n: int):
        self.n = n
        self.hist: deque = deque(maxlen=n + 1)

    def push(self, x):
        self.hist.append(x)
        return self.hist[0] if len(self.hist) == self.n + 1 else None


def _bounded(lag: _Lag, x: float) -> float:
    """:func:`analytic_model.evaluation.bounded_pose` of the tick: ``x_k - x_k-H``, ``x_k`` before."""
    old = lag.push(x)
    return x if old is None else x - old


def _nan0(v: float) -> float:
    return 0.0 if v != v else v


class _FreshMean:
    """:func:`analytic_model.evaluation.fresh_mean` tick by tick."""

    __slots__ = ("c", "m", "hist", "last")

    def __init__(self, n: int):
        self.c, self.m, self.last = 0.0, 0, 0.0
        self.hist: deque = deque([(0.0, 0)], maxlen=n + 1)

    def push(self, x: float, fresh: bool) -> float:
        self.c += x if fresh else 0.0
        self.m += 1 if fresh else 0
        self.hist.append((self.c, self.m))
        c0, m0 = self.hist[0]
        if self.m - m0 > 0:
            self.last = (self.c - c0) / (self.m - m0)
        return self.last


class _Cusum:
    """:func:`analytic_model.evaluation.cusum` tick by tick (Lindley's recursion in the form
    its closed form computes: ``g = S - min(min_j S_j, 0)``), both sides."""

    __slots__ = ("sp", "sm", "mp", "mm")

    def __init__(self):
        self.sp = self.sm = 0.0
        self.mp = self.mm = math.inf

    def push(self, z: float, d: float) -> float:
        self.sp += z - d
        self.sm += -z - d
        self.mp = min(self.mp, self.sp)
        self.mm = min(self.mm, self.sm)
        return max(self.sp - min(self.mp, 0.0), self.sm - min(self.mm, 0.0))


@dataclass
class _Rows:
    """A log growing by one row per tick, as one array (capacity doubled when full): the
    one-pass form reads ``view()`` without a copy of the Python lists."""

    __slots__ = ("a", "n")

    def __init__(self, width: int, fill: float = math.nan):
        self.a = np.full((256, width), fill)
        self.n = 0

    def append(self, row) -> None:
        if self.n == len(self.a):
            b = np.full((2 * len(self.a), self.a.shape[1]), math.nan)
            b[:self.n] = self.a
            self.a = b
        self.a[self.n] = row
        self.n += 1

    def set_last(self, j: int, row) -> None:
        self.a[j] = row

    def view(self) -> np.ndarray:
        return self.a[:self.n]


@dataclass
class _Channel:
    """One monitored residual's tick-form alarm: its smoothing, normalisation and CUSUM; the
    normalised signal and drift of every row from the warm-up on (a later fault's watch
    restarts a CUSUM on them), and that watch's CUSUM while one is on."""

    name: str
    mean: tuple
    spread: tuple
    drift: tuple
    threshold: float
    trailing: _Trailing
    cusum: _Cusum = field(default_factory=_Cusum)
    fired_k: int | None = None
    zd: list = field(default_factory=list)
    watch: _Cusum | None = None
    watch_k0: int = 0
    watch_fired: bool = False


class OnboardDiagnosis:
    """The onboard diagnosis fed one tick at a time (module docstring).

    Parameters
    ----------
    params : RoverParams
        The onboard model.
    dt : float
        Control period, s.
    settings : DetectorSettings
    u_limits : (float, float)
        The voltage limits, V (GENISA's bounds).
    target_filter : TargetFilter, optional
        As :class:`OnboardFDI` (then :meth:`step` needs the accelerometer).
    detector : ResidualDetector, optional
        Default: ``combined``, the detector ``diagnosis.json`` holds.
    """

    def __init__(self, params: RoverParams, dt: float, settings: DetectorSettings,
                 u_limits: tuple[float, float] = (-12.0, 12.0),
                 target_filter: TargetFilter | None = None,
                 detector: _detectors.ResidualDetector | None = None):
        if not (dt > 0 and math.isfinite(dt)):
            raise ValueError(f"OnboardDiagnosis: the control period must be positive, got {dt!r}")
        self.params, self.dt, self.settings = params, float(dt), settings
        self.detector = detector if detector is not None else _detectors.combined
        self.fdi = OnboardFDI(params, dt, u_limits=u_limits, target_filter=target_filter)
        self.monitored = tuple(n for n in RESIDUALS if n in self.detector.monitored)
        missing = [n for n in self.monitored if n not in settings.thresholds]
        if missing:
            raise ValueError(f"OnboardDiagnosis: no threshold for {', '.join(missing)}")
        norm = settings.normalisation()
        self._chan: dict[str, _Channel] = {}
        for n in self.monitored:
            sp = tuple(float(v) for v in norm.spread[n])
            self._chan[n] = _Channel(
                n, tuple(float(v) for v in norm.mean[n]), sp,
                tuple(max(CUSUM_DRIFT, TARGET_SHIFT[n] / (2.0 * s)) for s in sp),
                float(settings.thresholds[n]),
                _Trailing(max(1, int(round(WINDOW_S[n] / dt)))))
        self.k0 = int(round(evaluation.WARMUP_S / dt))
        h = max(1, int(round(evaluation.POSE_HORIZON_S / dt)))
        w1 = max(1, int(round(1.0 / dt)))
        self._ctx_r, self._ctx_u = _Trailing(w1), _Trailing(w1)
        self._ctx_ol = _Trailing(w1)      # the open-loop model's yaw rate (yhat_ol.r)
        # the held contexts (analytic_model.evaluation.held_ticks): the first tick of the
        # current stretch of sharp ticks, and whether the previous tick was held
        self._held_ids = tuple(CONTEXTS.index(c) for c in HELD_CONTEXTS)
        self._n_held = int(round(MAX_HELD_S / dt))
        self._sharp_start = 0
        self._sharp_prev = False
        self._n_tail = int(round(HELD_TAIL_S / dt))
        self._last_held = -1            # the last tick held by its own context (capped)
        self._held_prev = False
        self._lags = {c: _Lag(h) for c in ("r.x", "r.y", "r.psi", "y.x", "y.y")}
        self._delta = _Lag(h)
        self._fresh = _FreshMean(max(1, int(round(evaluation.ANCHOR_S / dt))))
        self._psi_prev: float | None = None
        self._ctx_prev = CONTEXTS.index("straight")
        # dropouts (analytic_model.evaluation.dropouts): the channel residuals name the channel;
        # a detector reading only r_u sees a velocity stop as both input residuals NaN
        self._n_drop = max(1, int(round(evaluation.DROPOUT_S / dt)))
        self._drop_names = [n for n in POSE_RESIDUALS + VELOCITY_RESIDUALS if n in self.monitored]
        self._drop_inputs = not self._drop_names and all(n in self.monitored
                                                         for n in INPUT_RESIDUALS)
        self._last_ok: dict[str, int] = {}
        self._dropped: dict[str, tuple[int, int]] = {}
        # the current test's alarm in tick form, on its blocks (from ceil(5 s / dt): the one
        # motors.isolate_extra reads; None for a preset without a current sense model)
        self._motors = (motors.AlarmStream(params, dt, settings.noise)
                        if settings.noise in motors.SENSES else None)
        self._block = max(1, int(round(motors.BLOCK_S / dt)))
        self._block0 = int(np.ceil(evaluation.WARMUP_S / dt))
        # buffers: the log so far
        self._t: list[float] = []
        self._y, self._u = _Rows(6), _Rows(2)
        self._ol_r = _Rows(1)           # the open-loop model's yaw rate (yhat_ol.r)
        self._w: _Rows | None = None
        self._i: _Rows | None = None
        # the residual columns (r_u row k is known at tick k + 1: NaN until then) and GENISA's
        # flags, as OnboardFDI.columns() gives them
        self._ry, self._ru = _Rows(6), _Rows(2)
        self._flags = _Rows(2)          # yaw_stuck (0 on the last row), converged (1)
        self.k = -1
        self.alarm_k: int | None = None          # the tick-form alarm's row
        self.alarm_s: float | None = None        # the alarm as diagnosis.json has it
        self._armed = False
        self.evaluations = 0
        self._last_ev = None                 # the last evaluation and the tick it was made at
        self._last_ev_s = -math.inf
        self._news = False                   # a residual fired or a channel stopped since it
        self._watch_key = None               # the later fault's watch: (residuals, from tick)
        self.events: list[dict] = []
        self._emitted: list[dict] = []           # the findings emitted, in order
        self._emitted_keys: set = set()
        self._not_isolated: dict | None = None
        #: emitted findings a later evaluation no longer held (the cut contract broken: empty)
        self.withdrawn: list[dict] = []
        self._final: dict | None = None

    # -- the tick ---------------------------------------------------------------------------
    def step(self, y: Sequence[float], u: Sequence[float], t: float | None = None, *,
             accel: Sequence[float] | None = None, wheel_speed: Sequence[float] | None = None,
             current: Sequence[float] | None = None) -> list[dict]:
        """Take tick ``k``: the measurement ``y_k`` (6; NaN where a channel reported nothing),
        the commanded voltages ``u_k`` (2), its time ``t_k`` (default ``k dt``), and where the
        rover has them the accelerometer ``[f_x, f_y]`` (with a target filter), the encoder
        speeds and the motor currents (``fl fr rl rr``, rad/s and A; both or neither, on every
        tick). Returns the events new at this tick (:meth:`diagnosis` says what they add up to).
        """
        if self._final is not None:
            raise ValueError("OnboardDiagnosis: closed; no tick can follow close()")
        k = self.k + 1
        tk = k * self.dt if t is None else float(t)
        if self._t and not abs(tk - self._t[-1] - self.dt) <= 1e-6 * self.dt:
            raise ValueError(f"OnboardDiagnosis: tick {k} at {tk!r} s, expected "
                             f"{self._t[-1] + self.dt!r} s (one control period after the last)")
        for name, v, n in (("y", y, 6), ("u", u, 2), ("accel", accel, 2),
                           ("wheel_speed", wheel_speed, 4), ("current", current, 4)):
            if v is not None and len(v) != n:
                raise ValueError(f"OnboardDiagnosis: {name} must hold {n} values, got {len(v)}")
        if not all(math.isfinite(float(v)) for v in u):
            raise ValueError("OnboardDiagnosis: the commanded voltages must be finite")
        has = (wheel_speed is not None, current is not None)
        if has[0] != has[1] or (k > 0 and has[0] != (self._w is not None)):
            raise ValueError("OnboardDiagnosis: the encoders and the motor currents come "
                             "together, on every tick or on none")
        self.fdi.step(y, u, accel)
        self.k = k
        yk = [float(v) for v in y]
        uk = [float(v) for v in u]
        self._t.append(tk)
        self._y.append(yk)
        self._u.append(uk)
        self._ol_r.append((self.fdi.yhat_ol_last[2],))
        if has[0]:
            if self._w is None:
                self._w, self._i = _Rows(4), _Rows(4)
            self._w.append(wheel_speed)
            self._i.append(current)
        events: list[dict] = []
        r_y, step_row = self.fdi.latest()
        self._ry.append(r_y)
        self._ru.append((math.nan, math.nan))
        self._flags.append((0.0, 1.0))
        if step_row is not None:
            self._ru.set_last(k - 1, step_row[:2])
            self._flags.set_last(k - 1, (float(step_row[2]), float(step_row[3])))
        self._tick_alarm(k, yk, uk, r_y, step_row, events)
        if not self._armed and self.alarm_k is not None:
            self._armed = True
        if self._is_block_end(k):
            if self._currents_block(k) and not self._armed:
                self._armed = True
            if self._armed and self._due(k):
                self._decide(k, events)
        self.events.extend(events)
        return events

    @property
    def armed(self) -> bool:
        """The verdicts are being evaluated (an alarm was raised, or the currents' test passed
        its threshold)."""
        return self._armed

    def _is_block_end(self, k: int) -> bool:
        return k >= self._block0 + self._block - 1 and (k + 1 - self._block0) % self._block == 0

    def _tick_alarm(self, k, yk, uk, r_y, step_row, events) -> None:
        """Advance every residual's detection signal and CUSUM by one tick."""
        chan = self._chan
        # the manoeuvre context of tick k (analytic_model.evaluation.context_index)
        r_m = self._ctx_r.push(_nan0(yk[2]))
        u_m = self._ctx_u.push(_nan0(yk[0]))
        ol_k = _nan0(self.fdi.yhat_ol_last[2])      # as np.nan_to_num
        ol_m = self._ctx_ol.push(ol_k)
        ctx = CONTEXTS.index("turning") if abs(r_m) > TURN_RATE else CONTEXTS.index("straight")
        if max(abs(r_m), abs(_nan0(yk[2]))) >= TIGHT_TURN_RATE and \
                max(abs(ol_m), abs(ol_k)) >= TIGHT_TURN_RATE:
            ctx = CONTEXTS.index("tight turn" if abs(u_m) >= SPIN_SPEED else "spin")
        if abs(_nan0(uk[0])) <= STILL_V and abs(_nan0(uk[1])) <= STILL_V:
            ctx = CONTEXTS.index("stopping" if abs(u_m) > STOP_SPEED else "still")
        sharp = ctx in self._held_ids
        if sharp and not self._sharp_prev:
            self._sharp_start = k
        self._sharp_prev = sharp
        if sharp and k - self._sharp_start < self._n_held:
            self._last_held = k
        held = self._last_held >= 0 and k - self._last_held <= self._n_tail
        rv = dict(zip(_CHANNELS, r_y))
        sig: dict[str, float] = {}
        for c in ("u", "v", "r"):
            sig["r_y." + c] = _nan0(rv[c])
        sig["r_y.psi"] = _bounded(self._lags["r.psi"], _nan0(rv["psi"]))
        # the heading-anchored position (analytic_model.evaluation.anchored_position)
        psi = yk[5]
        fresh = self._psi_prev is None or psi != self._psi_prev
        self._psi_prev = psi
        old = self._delta.push(self._fresh.push(_nan0(rv["psi"]), fresh))
        delta = 0.0 if old is None else old
        dyx = _bounded(self._lags["y.x"], _nan0(yk[3]))
        dyy = _bounded(self._lags["y.y"], _nan0(yk[4]))
        dx = dyx - _bounded(self._lags["r.x"], _nan0(rv["x"]))
        dy = dyy - _bounded(self._lags["r.y"], _nan0(rv["y"]))
        co, si = math.cos(delta), math.sin(delta)
        sig["r_y.x"] = dyx - (co * dx - si * dy)
        sig["r_y.y"] = dyy - (si * dx + co * dy)
        rows = [(k, n, sig[n], ctx, held and n in HELD_RESIDUALS)
                for n in chan if n.startswith("r_y.")]
        if step_row is not None:     # GENISA's step k - 1, known now, in tick k - 1's context
            for n, v in zip(INPUT_RESIDUALS, step_row[:2]):
                if n in chan:
                    rows.append((k - 1, n, _nan0(v), self._ctx_prev,
                                 self._held_prev and n in HELD_RESIDUALS))
        self._ctx_prev, self._held_prev = ctx, held
        fired = []
        for j, n, x, c, h in rows:
            ch = chan[n]
            m = ch.trailing.push(x)
            if j < self.k0:
                continue
            # a held tick: z and the drift 0, every CUSUM side keeps its value
            z = 0.0 if h else (m - ch.mean[c]) / ch.spread[c]
            d = 0.0 if h else ch.drift[c]
            ch.zd.append((z, d))
            g = ch.cusum.push(z, d)
            if ch.fired_k is None and g > ch.threshold:
                ch.fired_k = j
                fired.append((j, n))
            if ch.watch is not None and j >= ch.watch_k0 and \
                    ch.watch.push(z, d) > ch.threshold and not ch.watch_fired:
                ch.watch_fired = True      # a later fault's alarm: the verdict can move
                self._news = True
        drops = self._tick_dropouts(k, rv, step_row)
        if fired or drops:
            self._news = True
        if self.alarm_k is None and (fired or drops):
            self.alarm_k = min([j for j, _ in fired] + [kd for _, _, kd in drops])
            if self.alarm_s is not None:     # a drivetrain verdict's, earlier: it stands
                return
            self.alarm_s = self._t[self.alarm_k]
            events.append({"event": "alarm", "t_s": _round(self._t[k]),
                           "first_s": _round(self.alarm_s),
                           "fired": [n for _, n in fired],
                           "stopped": [n for n, _, _ in drops], "source": "residuals"})

    def _tick_dropouts(self, k, rv, step_row) -> list[tuple[str, int, int]]:
        """The channels whose NaN stretch reached the persistence at this tick (first time)."""
        out = []
        if self._drop_inputs:
            if step_row is None:
                return out
            items = [("r_u.left", k - 1, step_row[0] != step_row[0]
                      and step_row[1] != step_row[1])]
        else:
            items = [(n, k, rv[n.split(".")[1]] != rv[n.split(".")[1]]) for n in self._drop_names]
        for n, j, miss in items:
            if not miss:
                self._last_ok[n] = j
                continue
            last_ok = self._last_ok.get(n, -1)
            if n not in self._dropped and j - last_ok >= self._n_drop and j >= self.k0:
                self._dropped[n] = (last_ok + 1, j)
                out.append((n, last_ok + 1, j))
        return out

    # -- the verdicts -----------------------------------------------------------------------
    def log(self) -> tuple[dict, np.ndarray, dict]:
        """The buffered log as the one-pass form reads it: residual columns, times, extra."""
        t = np.array(self._t)
        Y, U, RY, RU, F = (b.view() for b in (self._y, self._u, self._ry, self._ru, self._flags))
        cols = {f"r_y.{c}": RY[:, i] for i, c in enumerate(_CHANNELS)}
        cols.update({n: RU[:, i] for i, n in enumerate(INPUT_RESIDUALS)})
        extra = {"genisa.yaw_stuck": F[:, 0], "genisa.converged": F[:, 1],
                 "u.left": U[:, 0], "u.right": U[:, 1], "yhat_ol.r": self._ol_r.view()[:, 0]}
        extra.update({f"y.{c}": Y[:, i] for i, c in enumerate(_CHANNELS) if c != "v"})
        if self._w is not None:
            W, current = self._w.view(), self._i.view()
            extra.update({f"y.w_{w}": W[:, i] for i, w in enumerate(_WHEELS)})
            extra.update({f"y.i_{w}": current[:, i] for i, w in enumerate(_WHEELS)})
        extra.update(self.settings.constants())
        return {n: cols[n] for n in RESIDUALS}, t, extra

    def _currents_block(self, k: int) -> bool:
        """Feed the current test the block ending at tick ``k``; has it passed its threshold?"""
        if self._motors is None or self._w is None:
            return False
        a = k - self._block        # the tick before the block: the voltage held over its first
        return self._motors.block(self._t[k], self._u.view()[a:k + 1], self._w.view()[a:k + 1],
                                  self._i.view()[a:k + 1])

    @property
    def currents_alarm_s(self) -> float | None:
        """When the motor currents' test passed its threshold (its tick form,
        :class:`analytic_model.detect.motors.AlarmStream`), s; None: not (yet)."""
        return None if self._motors is None else self._motors.alarm_s

    def _due(self, k: int) -> bool:
        """Can an evaluation at tick ``k`` decide anything the last one did not?

        Yes after anything new in tick form since it (a residual fired, in the alarm's CUSUMs
        or in the later fault's watch, :meth:`_watch`; a channel stopped), while the currents'
        verdict is still open after their alarm (a drivetrain verdict replaces the residuals'
        at the block it is decided, :func:`analytic_model.detect.motors.refine`), and while a
        verdict it held was not decided before it. Not while its verdicts wait for ticks still
        to come (:attr:`analytic_model.evaluation.Evaluation.waits_s`, the earliest of them,
        one tick of margin); nor, once every verdict is decided, until something new comes."""
        ev = self._last_ev
        if ev is None or self._news or not ev.alarm:
            return True
        if self._motors is not None and self._motors.alarm_s is not None:
            v = ev.currents
            if v is None or v.alarm_s is None or v.decided_s is None or \
                    not v.decided_s < self._last_ev_s - 1e-9 * self.dt:
                return True
        chain = [ev] + list(ev.later)
        waits = [e.waits_s for e in chain if e.waits_s is not None]
        if waits:
            return self._t[k] >= min(waits) - self.dt * (1 + 1e-9)
        last = self._last_ev_s - 1e-9 * self.dt
        open_ = any(f.decided_s is None or not f.decided_s < last for f in ev.findings) or \
            (not ev.findings and (ev.decided_s is None or not ev.decided_s < last))
        return open_

    def _watch(self, ev, t_end: float) -> None:
        """The later fault's watch after the evaluation ``ev`` in tick form: the CUSUMs of the
        residuals :func:`analytic_model.detect.detectors.next_watch` names, restarted where it
        starts (on the rows kept since the warm-up), advanced each tick from now on. None after
        a verdict of the currents (the one-pass form watches before it refines)."""
        key = None
        if not (ev.currents is not None and ev.findings
                and ev.findings[-1].residual.startswith("r_i.")):
            w = _detectors.next_watch(([ev] + list(ev.later))[-1], t_end)
            if w is not None:
                k_start = max(self.k0, int(np.searchsorted(np.array(self._t),
                                                           w[1] - 1e-9 * self.dt)))
                key = (tuple(n for n in w[0] if n in self._chan), k_start)
        if key == self._watch_key:
            return
        self._watch_key = key
        for ch in self._chan.values():
            ch.watch, ch.watch_fired = None, False
        if key is None:
            return
        for n in key[0]:
            ch = self._chan[n]
            ch.watch, ch.watch_k0 = _Cusum(), key[1]
            for z, d in ch.zd[key[1] - self.k0:]:
                if ch.watch.push(z, d) > ch.threshold and not ch.watch_fired:
                    ch.watch_fired = True
                    self._news = True

    def _evaluate(self):
        cols, t, extra = self.log()
        self.evaluations += 1
        ev = self.detector.evaluate(cols, t, self.settings.thresholds, extra=extra)
        return ev, cols, t, extra

    def _decide(self, k: int, events: list[dict]) -> None:
        """Evaluate the log so far; emit the verdicts decided before this tick."""
        ev, *_ = self._evaluate()
        tk = self._t[k]
        self._last_ev, self._last_ev_s, self._news = ev, tk, False
        self._watch(ev, tk)
        eps = 1e-9 * self.dt
        self._emit(ev, tk, lambda s: s is not None and s < tk - eps, events)

    def _emit(self, ev, tk: float, settled, events: list[dict]) -> None:
        if not ev.alarm:
            return
        now = {_key(f): f for f in ev.findings}
        for key, f in now.items():
            if key in self._emitted_keys or not settled(f.decided_s):
                continue
            if not self._raise_alarm(ev, tk, events):
                continue
            self._emitted_keys.add(key)
            d = f.to_dict()
            self._emitted.append(d)
            events.append({"event": "finding", "t_s": _round(tk), **d})
        for d in self._emitted:
            if _key_dict(d) not in {_key(f) for f in ev.findings} and d not in self.withdrawn:
                self.withdrawn.append(d)
        if not ev.findings and settled(ev.decided_s):
            verdict = {"decided_s": _round(ev.decided_s), "candidates": list(ev.candidates),
                       "pairs": [list(p) for p in ev.pairs]}
            if verdict != (None if self._not_isolated is None else
                           {k: self._not_isolated[k] for k in verdict}) and \
                    self._raise_alarm(ev, tk, events):
                self._not_isolated = {**verdict, "signature": list(ev.signature)}
                events.append({"event": "not_isolated", "t_s": _round(tk), **verdict})

    def _raise_alarm(self, ev, tk: float, events: list[dict]) -> bool:
        """The alarm a settled verdict carries: the currents' test counts as the alarm only with
        a drivetrain verdict (:func:`analytic_model.detect.motors.refine`), so its alarm time is
        known with that verdict and may be earlier than the residuals' (moved once, then)."""
        a = ev.first_alarm_s
        if a is None:
            return False
        if self.alarm_s is None or a < self.alarm_s - 1e-9 * self.dt:
            events.append({"event": "alarm", "t_s": _round(tk), "first_s": _round(a), "fired": [],
                           "stopped": [], "source": "currents"})
            self.alarm_s = a
        return True

    def close(self) -> list[dict]:
        """The log has ended: the verdict on the whole of it (the one-pass form's, a verdict
        decided at the last tick included). Returns the events it adds."""
        if self._final is not None:
            return []
        if self.k < 1:
            raise ValueError("OnboardDiagnosis: close() needs at least two ticks")
        events: list[dict] = []
        ev, cols, t, extra = self._evaluate()
        self._emit(ev, self._t[-1], lambda s: s is not None, events)
        self._final = self.detector.document(ev, self.settings.thresholds, extra)
        self.events.extend(events)
        return events

    def diagnosis(self) -> dict:
        """The detector's part of ``diagnosis.json`` so far (``alarm``, ``diagnosis``,
        ``isolation``, ``residuals``); after :meth:`close`, the whole log's, as the one-pass
        form writes it. Before it, only what has been decided: the alarm, the findings emitted,
        a "not isolated" verdict and each residual's first firing."""
        if self._final is not None:
            return self._final
        ni = self._not_isolated
        return {
            "alarm": {"raised": self.alarm_s is not None, "first_s": _round(self.alarm_s)},
            "diagnosis": list(self._emitted),
            "isolation": {"isolated": bool(self._emitted) or self.alarm_s is None,
                          "decided_s": ni["decided_s"] if ni and not self._emitted else
                          (self._emitted[0]["decided_s"] if self._emitted else None),
                          "candidates": list(ni["candidates"]) if ni and not self._emitted else []},
            "residuals": {n: {"threshold": ch.threshold,
                              "fired_s": None if ch.fired_k is None else
                              _round(self._t[ch.fired_k])}
                          for n, ch in self._chan.items()},
        }

    def fired_s(self) -> dict[str, float | None]:
        """Each residual's first firing in tick form (s, None: not yet)."""
        return {n: None if ch.fired_k is None else self._t[ch.fired_k]
                for n, ch in self._chan.items()}


def _round(v):
    return _detectors.json_time(v)


def _key(f: evaluation.Finding) -> tuple:
    d = f.to_dict()
    return _key_dict(d)


def _key_dict(d: Mapping) -> tuple:
    return (d["location"], d["kind"], d["onset_s"], d["magnitude"], d["decided_s"])
