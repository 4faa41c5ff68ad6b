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
2. **Alarm, frame by frame**: the ticks are buffered and, at each frame end (the currents'
   blocks, :data:`CADENCE_S`, laid back to tick 0: :meth:`OnboardDiagnosis.is_frame_end`),
   each monitored residual's detection signal (the trailing means, the bounded pose, the
   heading-anchored position of :mod:`analytic_model.evaluation`), its normalisation in each
   tick's manoeuvre context and its two-sided CUSUM are advanced over the frame's ticks with
   the one-pass form's own array expressions, their state carried across frames
   (:mod:`.frames`: the running sums ``np.cumsum`` forms, added in the same order; Lindley's
   closed form with its sums and minima carried): the one-pass floats on the log so far, bit
   for bit (tests/test_onboard_frames.py), with the same constants, :class:`~analytic_model.
   evaluation.Normalisation` and thresholds (:class:`DetectorSettings`); a channel that stopped
   reporting alarms once its NaN stretch reaches :data:`~analytic_model.evaluation.DROPOUT_S`.
   An alarm's ``first_s`` is the tick it fired at, read from data up to that tick; its event
   is emitted at the frame's end, at most one frame (0.25 s) later. The verdicts below are
   taken at block ends, which are frame ends, on the alarm advanced to that tick: they are
   emitted at the ticks they were before frames. The first tick a residual fires or a dropout
   persists is the one-pass form's first alarm (held equal by tests/test_onboard_stream.py).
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
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from .. import evaluation
from ..detect import detectors as _detectors
from ..detect import motors
from ..evaluation import (CONTEXTS, CUSUM_DRIFT, HELD_CONTEXTS, HELD_KEY, HELD_RESIDUALS,
                          HELD_TAIL_S, INPUT_RESIDUALS, MAX_HELD_S, POSE_RESIDUALS, RESIDUALS,
                          SPIN_SPEED, STILL_V, STOP_SPEED, TARGET_SHIFT, TIGHT_TURN_RATE,
                          TRACTION_KEY, TURN_RATE, VELOCITY_RESIDUALS, VOLTAGE_LIMIT_KEY,
                          WINDOW_S)
from ..adapt import AdaptSettings, Adaptation
from ..params import RoverParams
from ..targets import TargetFilter
from .fdi import OnboardFDI
from .frames import Page, Sums, _kernels, nan0

__all__ = ["DetectorSettings", "OnboardDiagnosis", "CADENCE_S"]

#: How often the verdicts are evaluated after an alarm, s: at every block end of the motor
#: currents' test (:data:`analytic_model.detect.motors.BLOCK_S`), whose verdict moves only
#: there; the residuals' verdicts are emitted at the same ticks, at most this long after their
#: ``decided_s``.
CADENCE_S = motors.BLOCK_S
#: The output residuals' order in ``y`` (:data:`analytic_model.residuals.OUTPUT_NAMES`).
_CHANNELS = ("u", "v", "r", "x", "y", "psi")
_STILL, _STOPPING, _STRAIGHT, _TURNING, _TIGHT, _SPIN = (
    CONTEXTS.index(c) for c in ("still", "stopping", "straight", "turning", "tight turn", "spin"))
_WHEELS = ("fl", "fr", "rl", "rr")
#: What the compiled contexts read (kernel_frames.frame_contexts): the bounds, then the ids.
_CTX_CONSTS = np.array((TURN_RATE, TIGHT_TURN_RATE, SPIN_SPEED, STILL_V, STOP_SPEED))
_CTX_IDS = np.array((_TURNING, _STRAIGHT, _TIGHT, _SPIN, _STOPPING, _STILL), dtype=np.int64)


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
        """The entries of a detector's ``extra`` that are settings, not columns (the traction
        factor: the calibration in use's, :data:`analytic_model.evaluation.TRACTION_KEY`)."""
        from ..calibration import default_params
        return {"noise": self.noise, VOLTAGE_LIMIT_KEY: float(self.voltage_limit_v),
                HELD_KEY: tuple(self.held_residuals),
                TRACTION_KEY: float(default_params().traction_factor)}


class _Rows:
    """A log growing by one row per tick, as one array (capacity doubled when full): the
    one-pass form reads ``view()`` without a copy. Rows wait in a flat list of floats until a
    view is taken (at each frame end, or when the log is read): one array write per frame
    instead of one per tick (a flat list is written about twice as fast as a list of rows).
    Unwritten rows hold ``fill`` (one row, broadcast)."""

    __slots__ = ("a", "n", "w", "fill", "pending")

    def __init__(self, width: int, fill=math.nan):
        self.w = int(width)
        self.fill = np.broadcast_to(np.asarray(fill, dtype=float), (width,)).copy()
        self.a = np.empty((256, width))
        self.a[:] = self.fill
        self.n = 0
        self.pending: list = []

    def append(self, row) -> None:
        """Append one row (``width`` values)."""
        self.pending += row

    def _room(self, need: int) -> None:
        if need > len(self.a):
            b = np.empty((max(2 * len(self.a), need), self.a.shape[1]))
            b[:self.n] = self.a[:self.n]
            b[self.n:] = self.fill
            self.a = b

    def extend(self, block: np.ndarray) -> None:
        """Append the rows of ``block`` (m, width) at once."""
        self.view()
        self._room(self.n + len(block))
        self.a[self.n:self.n + len(block)] = block
        self.n += len(block)

    def view(self, extra: int = 0) -> np.ndarray:
        """The rows so far and ``extra`` unwritten ones after them (``fill``)."""
        p = self.pending
        m = len(p) // self.w if self.w else 0
        self._room(self.n + m + extra)
        if m:
            self.a.reshape(-1)[self.n * self.w:(self.n + m) * self.w] = p
            self.n += m
            self.pending = []
        return self.a[:self.n + extra]


class _Channel:
    """One monitored residual's alarm: its threshold, first firing, and the later fault's
    watch (a CUSUM restarted on the normalised signal kept since the warm-up) while one is on.
    Its smoothing, normalisation and CUSUM are a column of its :class:`_Group`, and so are its
    first firing and its watch's state (the arrays the compiled frame writes,
    :func:`analytic_model.onboard.kernel_frames.frame_advance`): the attributes below read and
    write them."""

    __slots__ = ("name", "threshold", "group", "col")

    def __init__(self, name: str, threshold: float, group: "_Group", col: int):
        self.name, self.threshold, self.group, self.col = name, threshold, group, col

    @property
    def fired_k(self) -> int | None:
        """The row it first fired at (None: not yet)."""
        k = int(self.group.fired[self.col])
        return None if k < 0 else k

    @fired_k.setter
    def fired_k(self, k: int | None) -> None:
        self.group.fired[self.col] = -1 if k is None else k

    @property
    def watch(self) -> Page | None:
        """The later fault's watch (None: none on); a :class:`.Page` set here is adopted, its
        state kept in the group's arrays from then on (:meth:`_Group.set_watch`)."""
        return self.group.watches[self.col]

    @watch.setter
    def watch(self, page: Page | None) -> None:
        self.group.set_watch(self.col, page)

    @property
    def watch_k0(self) -> int:
        """The row the watch starts at."""
        return int(self.group.wk0[self.col])

    @watch_k0.setter
    def watch_k0(self, k: int) -> None:
        self.group.wk0[self.col] = k

    @property
    def watch_fired(self) -> bool:
        """Whether the watch passed the threshold."""
        return bool(self.group.wfired[self.col])

    @watch_fired.setter
    def watch_fired(self, v: bool) -> None:
        self.group.wfired[self.col] = v

    def rows(self) -> tuple[np.ndarray, np.ndarray]:
        """The normalised signal and drift of every row from the warm-up on."""
        z, d = self.group.rows()
        return z[:, self.col], d[:, self.col]


class _Group:
    """The residuals whose rows are known at the same tick (the output residuals', GENISA's
    input residuals' one tick later), side by side: their trailing means (:class:`.Sums`; the
    compiled frame's running sums in ``ring``, the same floats), the per-context centres,
    spreads and drifts, the CUSUMs (:class:`.Page`) carried across frames, each residual's
    first firing (``fired``, -1: none) and later fault's watch (on, first row, the CUSUM's
    sums and minima per side, fired), and the normalised signal and drift of every row from
    the warm-up on (``z``, ``d``)."""

    def __init__(self, names, norm, thresholds, dt: float):
        self.names = tuple(names)
        w = len(self.names)
        sp = [tuple(float(v) for v in norm.spread[n]) for n in self.names]
        # per context (rows) and residual (columns), as the one-pass form forms them
        mean = np.array([[float(v) for v in norm.mean[n]] for n in self.names]).T
        spread = np.array(sp).T
        drift = np.array([[max(CUSUM_DRIFT, TARGET_SHIFT[n] / (2.0 * s)) for s in row]
                          for n, row in zip(self.names, sp)]).T
        windows = [max(1, int(round(WINDOW_S[n] / dt))) for n in self.names]
        self.trailing = Sums(windows, width=w)
        self.ring = np.zeros((max(windows) + 1, w))   # the running sums the window reaches
        # the compiled frame's arrays, packed by kind (kernel_frames.group_rows); the names
        # below are views of them
        self.ia = np.full((4, w), -1, dtype=np.int64)
        self.n, self.fired, self.new, self.wk0 = self.ia     # windows, first firing (-1:
        self.n[:] = windows                                   # none), new in the frame, watch
        self.wk0[:] = 0                                       # from
        self.fa = np.stack((mean, spread, drift))
        self.mean, self.spread, self.drift = self.fa
        self.ba = np.zeros((3, w), dtype=bool)
        #: which of them the sharp turns hold (analytic_model.evaluation.HELD_RESIDUALS); the
        #: watches on, and fired
        self.held_cols, self.won, self.wfired = self.ba
        self.held_cols[:] = [n in HELD_RESIDUALS for n in self.names]
        self.threshold = np.array([float(thresholds[n]) for n in self.names])
        # the CUSUMs' running sums and minima (both sides), the watches' (w, sums 2, minima 2)
        self.sm = np.zeros((2, 2 * w))
        self.sm[1] = math.inf
        self.cusum = Page(width=w)
        self.cusum.s, self.cusum.m = self.sm[0:1], self.sm[1:2]
        self.wsm = np.zeros((w, 4))
        self.wsm[:, 2:] = math.inf
        self.watches: list = [None] * w
        self.z, self.d = _Rows(w), _Rows(w)

    def set_watch(self, col: int, page: Page | None) -> None:
        """Put ``page`` (a one-residual :class:`.Page`, or None) on as column ``col``'s watch:
        its state is copied into the group's arrays and the page reads and writes them (its
        ``s``, ``m`` become views of them; :meth:`.Page.extend` updates them in place)."""
        self.watches[col] = page
        self.won[col] = page is not None
        if page is not None:
            self.wsm[col, :2], self.wsm[col, 2:] = page.s[0], page.m[0]
            page.s, page.m = self.wsm[col:col + 1, :2], self.wsm[col:col + 1, 2:]

    def kernel_args(self) -> tuple:
        """What :func:`analytic_model.onboard.kernel_frames.group_rows` reads and updates of
        the group, in its order (from ``ring``; the arrays change in place only)."""
        return (self.ring, self.ia, self.ba, self.fa, self.sm, self.wsm, self.threshold)

    def rows(self) -> tuple[np.ndarray, np.ndarray]:
        return self.z.view(), self.d.view()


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
                 detector: _detectors.ResidualDetector | None = None,
                 adapt: "AdaptSettings | None" = None):
        if not (dt > 0 and math.isfinite(dt)):
            raise ValueError(f"OnboardDiagnosis: the control period must be positive, got {dt!r}")
        self.params, self.dt, self.settings = params, float(dt), settings
        self.detector = detector if detector is not None else _detectors.combined
        self.fdi = OnboardFDI(params, dt, u_limits=u_limits, target_filter=target_filter)
        # the adaptation to the conditions between the residuals and the detector (opt-in:
        # analytic_model.adapt; its target filter's grade states are the caller's,
        # analytic_model.adapt.grade_filter)
        self.adaptation = (None if adapt is None else
                           Adaptation(params, dt, adapt, min(-float(u_limits[0]),
                                                             float(u_limits[1]))))
        self._u_prev: list[float] | None = None
        self.monitored = tuple(n for n in RESIDUALS if n in self.detector.monitored)
        missing = [n for n in self.monitored if n not in settings.thresholds]
        if missing:
            raise ValueError(f"OnboardDiagnosis: no threshold for {', '.join(missing)}")
        norm = settings.normalisation()
        out_names = [n for n in self.monitored if n.startswith("r_y.")]
        in_names = [n for n in INPUT_RESIDUALS if n in self.monitored]
        self._groups = [(_Group(names, norm, settings.thresholds, self.dt), lag)
                        for names, lag in ((out_names, 0), (in_names, 1)) if names]
        # GENISA's input residuals: their columns of the log
        self._in_cols = [INPUT_RESIDUALS.index(n) for n in in_names]
        self._chan: dict[str, _Channel] = {}
        for g, _ in self._groups:
            for i, n in enumerate(g.names):
                self._chan[n] = _Channel(n, float(settings.thresholds[n]), g, i)
        self._chan = {n: self._chan[n] for n in self.monitored}
        # the order of the residuals within a tick: the output residuals', then GENISA's
        self._row_order = {n: i for i, n in enumerate(out_names + in_names)}
        self.k0 = int(round(evaluation.WARMUP_S / dt))
        h = max(1, int(round(evaluation.POSE_HORIZON_S / dt)))
        w1 = max(1, int(round(1.0 / dt)))
        self._h = h                                   # the pose horizon, ticks
        # the context's 1 s means of y.r, y.u and the open-loop model's yaw rate (yhat_ol.r)
        self._ctx_sums = Sums((w1, w1, w1), width=3)
        n_anchor = max(1, int(round(evaluation.ANCHOR_S / dt)))
        self._fresh = Sums((n_anchor, n_anchor), width=2)
        self._fresh_last = 0.0
        self._anchor = _Rows(1)                       # the heading anchor of every tick
        self._psi_prev = math.nan
        self._ctx_last = CONTEXTS.index("straight")     # the context of the last tick advanced
        # the held contexts (analytic_model.evaluation.held_ticks), carried across frames: the
        # first tick of the current stretch of sharp ticks, whether the last tick advanced was
        # sharp, the last tick held by its own context (capped), whether the last tick was held
        self._held_ids = [CONTEXTS.index(c) for c in HELD_CONTEXTS]
        # which contexts are held, looked up by context index (np.isin's sort costs a frame
        # about 0.1 ms on 25 ticks; the same booleans)
        self._held_lut = np.isin(np.arange(len(CONTEXTS)), self._held_ids)
        self._n_held = int(round(MAX_HELD_S / dt))
        self._n_tail = int(round(HELD_TAIL_S / dt))
        self._sharp_start, self._sharp_prev, self._last_held = 0, False, -1
        self._held_last = False
        self._held_log = _Rows(1)       # per tick advanced: 1.0 where the detection held it
        self._held_flags: list[bool] = []   # the same flags as bools, for held_at
        self._next = 0              # the first tick the alarm has not advanced over
        self._next_row = 0          # the first input-residual row it has not advanced over
        # dropouts (analytic_model.evaluation.dropouts): the channel residuals name the channel;
        # a detector reading only r_u sees a velocity stop as both input residuals NaN
        self._n_drop = max(1, int(round(evaluation.DROPOUT_S / dt)))
        self._drop_names = [n for n in POSE_RESIDUALS + VELOCITY_RESIDUALS if n in self.monitored]
        self._drop_cols = [_CHANNELS.index(n.split(".")[1]) for n in self._drop_names]
        self._drop_inputs = not self._drop_names and all(n in self.monitored
                                                         for n in INPUT_RESIDUALS)
        self._last_ok: dict[str, int] = {}
        self._dropped: dict[str, tuple[int, int]] = {}
        self._frame_state(w1, n_anchor)
        # the current test's alarm in tick form, on its blocks (from ceil(5 s / dt): the one
        # motors.isolate_extra reads; None for a preset without a current sense model)
        self._motors = (motors.AlarmStream(params, dt, settings.noise)
                        if settings.noise in motors.SENSES else None)
        self._block = max(1, int(round(motors.BLOCK_S / dt)))
        self._block0 = int(np.ceil(evaluation.WARMUP_S / dt))
        self._block_end0 = self._block0 + self._block - 1     # the first block's last tick
        # buffers: the log so far
        self._t: list[float] = []
        self._t_np = np.empty(0)        # self._t as an array, up to where t_array() last read
        self._y, self._u = _Rows(6), _Rows(2)
        self._ol_r = _Rows(1)           # the open-loop model's yaw rate (yhat_ol.r)
        self._w: _Rows | None = None
        self._i: _Rows | None = None
        # the residual columns (r_u row k is known at tick k + 1: NaN until then) and GENISA's
        # flags, as OnboardFDI.columns() gives them
        # the input residuals and GENISA's flags of the steps known (row k - 1 at tick k); the
        # log's last row is the unwritten one: NaN, not stuck (0), converged (1)
        self._ry, self._ru = _Rows(6), _Rows(2)
        self._flags = _Rows(2, (0.0, 1.0))      # yaw_stuck, converged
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
        #: What the last :meth:`step` made known of the residuals: ``fdi.latest()`` at that
        #: tick (the same objects, not to be changed; closed-loop FDIR reads them).
        self.latest: tuple = ([], None)

    def _frame_state(self, w1: int, n_anchor: int) -> None:
        """The compiled frame's state (:func:`analytic_model.onboard.kernel_frames.
        frame_advance`): the same quantities as the NumPy form's attributes and
        :class:`.Sums`, in arrays the kernel updates in place (the running sums as rings of the
        last sums each window reaches).
        :attr:`_kf` picks the form, once per object (None: the NumPy form)."""
        self._kf = _kernels()
        self._ctx_ring, self._fresh_ring = np.zeros((w1 + 1, 3)), np.zeros((n_anchor + 1, 2))
        # kernel_frames.IST: the held stretches', the sums' samples, the tick before the
        # frame, the horizon, the warm-up, the windows, the context ids, the groups' samples,
        # the dropouts'
        self._ist = np.array((0, 0, -1, self._n_held, self._n_tail, 0, 0, self._ctx_last, 0,
                              self._h, self.k0, w1, n_anchor, *_CTX_IDS, 0, 0, self._n_drop,
                              int(self._drop_inputs)), dtype=np.int64)
        self._fst = np.array((math.nan, 0.0))       # the heading before the frame, the anchor
        # the anchors' cosines and sines, NumPy's (as the one-pass form takes them), of 0 too
        self._anchor_cos, self._anchor_sin = _Rows(1), _Rows(1)
        self._fconst = np.concatenate((_CTX_CONSTS, np.cos(np.zeros(1)), np.sin(np.zeros(1))))
        self._cs_next = 0                           # the first anchor without them
        self._held_buf = np.empty(0, dtype=bool)    # a frame's held flags, reused
        # the dropouts: the channels' columns, last reporting row, the row it stopped at (-1:
        # not), its stretch's first
        nd = len(self._drop_names) if not self._drop_inputs else 1
        self._drop = np.full((4, nd), -1, dtype=np.int64)
        self._drop[0] = self._drop_cols if not self._drop_inputs else 0
        _, self._drop_last, self._drop_row, self._drop_start = self._drop
        # the output residuals' group, then GENISA's: the columns they read (of the frame's
        # signals in _CHANNELS order, of r_u) and their arrays; a group absent, no columns
        groups = {lag: g for g, lag in self._groups}
        self._kgroups = []
        for lag in (0, 1):
            g = groups.get(lag)
            if g is None:
                self._kgroups.append((None, np.zeros(0, dtype=np.int64), (
                    np.zeros((1, 0)), np.zeros((4, 0), dtype=np.int64),
                    np.zeros((3, 0), dtype=bool), np.zeros((3, len(CONTEXTS), 0)),
                    np.zeros((2, 0)), np.zeros((0, 4)), np.zeros(0))))
                continue
            cols = ([_CHANNELS.index(n.split(".")[1]) for n in g.names] if lag == 0 else
                    self._in_cols)
            self._kgroups.append((g, np.array(cols, dtype=np.int64), g.kernel_args()))
        self._no_rows = np.zeros((1, 0))
        # what frame_advance reads after the logs: arrays changed in place only
        (_, oc, oa), (_, ic, ia) = self._kgroups
        self._kconst = (self._ctx_ring, self._fresh_ring, self._fconst, self._held_lut,
                        self._ist, self._fst, oc, *oa, ic, *ia, self._drop)

    # -- the tick ---------------------------------------------------------------------------
    def step(self, y: Sequence[float], u: Sequence[float], t: float | None = None, *,
             accel: Sequence[float] | None = None, wheel_speed: Sequence[float] | None = None,
             current: Sequence[float] | None = None) -> list[dict]:
        """Take tick ``k``: the measurement ``y_k`` (6; NaN where a channel reported nothing),
        the commanded voltages ``u_k`` (2), its time ``t_k`` (default ``k dt``), and where the
        rover has them the accelerometer ``[f_x, f_y]`` (with a target filter), the encoder
        speeds and the motor currents (``fl fr rl rr``, rad/s and A; both or neither, on every
        tick). Returns the events new at this tick (:meth:`diagnosis` says what they add up to):
        at a frame end (:meth:`is_frame_end`) those of the frame's ticks, else none (the tick is
        buffered; the model's residuals, :attr:`fdi`, are stepped every tick).
        """
        if self._final is not None:
            raise ValueError("OnboardDiagnosis: closed; no tick can follow close()")
        k = self.k + 1
        tk = k * self.dt if t is None else float(t)
        if self._t and not abs(tk - self._t[-1] - self.dt) <= 1e-6 * self.dt:
            raise ValueError(f"OnboardDiagnosis: tick {k} at {tk!r} s, expected "
                             f"{self._t[-1] + self.dt!r} s (one control period after the last)")
        if len(y) != 6 or len(u) != 2 or (accel is not None and len(accel) != 2) or \
                (wheel_speed is not None and len(wheel_speed) != 4) or \
                (current is not None and len(current) != 4):
            for name, v, n in (("y", y, 6), ("u", u, 2), ("accel", accel, 2),
                               ("wheel_speed", wheel_speed, 4), ("current", current, 4)):
                if v is not None and len(v) != n:
                    raise ValueError(f"OnboardDiagnosis: {name} must hold {n} values, "
                                     f"got {len(v)}")
        # the tick's values as lists of floats of their own (_floats, written out: this runs
        # every tick), handed to the residual step and the log uncopied
        uk = u.tolist() if isinstance(u, np.ndarray) and u.dtype == _F64 else list(map(float, u))
        su = sum(uk)        # finite: every value finite (a NaN or an infinity makes it not)
        if not su - su == 0.0 and not all(map(math.isfinite, uk)):
            raise ValueError("OnboardDiagnosis: the commanded voltages must be finite")
        has_w = wheel_speed is not None
        if has_w != (current is not None) or (k > 0 and has_w != (self._w is not None)):
            raise ValueError("OnboardDiagnosis: the encoders and the motor currents come "
                             "together, on every tick or on none")
        yk = y.tolist() if isinstance(y, np.ndarray) and y.dtype == _F64 else list(map(float, y))
        fdi = self.fdi
        fdi.take(yk, uk, accel)
        self.k = k
        self._t.append(tk)
        # _Rows.append, written out: its pending rows are one flat list
        self._y.pending += yk
        self._u.pending += uk
        self._ol_r.pending.append(fdi._yhat_ol[-1][2])
        if has_w:
            if self._w is None:
                self._w, self._i = _Rows(4), _Rows(4)
            self._w.pending += _floats(wheel_speed)
            self._i.pending += _floats(current)
        r_y, step_row = self.latest = fdi.latest()
        if self.adaptation is not None:     # what the adapted model cannot explain
            row = None if step_row is None else (
                step_row[0], step_row[1], bool(step_row[3]) and not fdi._saturated[-1],
                bool(step_row[2]))
            r_y, ru = self.adaptation.step(yk, math.nan if accel is None else float(accel[0]),
                                           self._u_prev, r_y, row)
            if step_row is not None:
                step_row = (ru[0], ru[1], step_row[2], step_row[3])
            self.latest = (r_y, step_row)
            self._u_prev = uk
        self._ry.pending += r_y
        if step_row is not None:
            self._ru.pending += step_row[:2]
            self._flags.pending += (float(step_row[2]), float(step_row[3]))
        if (k + 1 - self._block0) % self._block:        # not a frame end (is_frame_end)
            return []
        events: list[dict] = []
        self._advance(k, events)
        if not self._armed and self.alarm_k is not None:
            self._armed = True
        # a block end (_is_block_end): the alarm is advanced to k
        if k >= self._block_end0:
            if self._currents_block(k) and not self._armed:
                self._armed = True
            if self._armed and self._due(k):
                self._decide(k, events)
        self.events.extend(events)
        return events

    def input_log(self, t0: float) -> tuple[np.ndarray, np.ndarray]:
        """The voltages commanded ``(n, 2)`` and GENISA's estimates of the applied ones
        (``u_hat = r_u + u``) of the steps from ``t0`` on whose input residuals are known and
        that the detection judged (not held: in a sharp turn GENISA's estimate carries the
        turns' mismatch, :data:`analytic_model.evaluation.HELD_RESIDUALS`)."""
        k0 = max(0, int(math.ceil(float(t0) / self.dt - 1e-9)))
        ru, u = self._ru.view(), self._u.view()
        held = self._held_log.view()[:, 0]
        n = min(len(ru), len(held), len(u))
        if k0 >= n:
            return np.empty((0, 2)), np.empty((0, 2))
        keep = held[k0:n] < 0.5
        us = u[k0:n][keep]
        return us, ru[k0:n][keep] + us

    def channel_log(self, ch: int, t0: float) -> tuple[np.ndarray, np.ndarray]:
        """Channel ``ch``'s measurements (of :data:`_CHANNELS`) and the parallel model's
        predictions of them (``y_hat = y - r_y``) at the ticks from ``t0`` on that the detection
        judged (a velocity residual is held in a sharp turn, where the model's prediction
        carries the turns' mismatch: :data:`analytic_model.evaluation.HELD_RESIDUALS`; the
        pose channels' residuals are judged at every tick)."""
        k0 = max(0, int(math.ceil(float(t0) / self.dt - 1e-9)))
        y, ry = self._y.view(), self._ry.view()
        n = min(len(y), len(ry))
        if ch < 3:
            held = self._held_log.view()[:, 0]
            n = min(n, len(held))
        if k0 >= n:
            return np.empty(0), np.empty(0)
        yy, rr = y[k0:n, ch], ry[k0:n, ch]
        if ch < 3:
            keep = held[k0:n] < 0.5
            yy, rr = yy[keep], rr[keep]
        return yy, yy - rr

    def held_at(self, k: int) -> bool | None:
        """Whether the detection held tick ``k`` (its held residuals' statistics kept,
        :func:`analytic_model.evaluation.held_ticks`); None until the frame holding tick ``k``
        is advanced (at most one frame after it). FDIR's checks read the held residuals on
        this clock (:data:`analytic_model.fdir.CHECK_WAIT_S`)."""
        # the flags as a list (FDIR asks about six times a tick: a list index, not a view of
        # the array and a NumPy scalar each time); the same booleans as _held_log's rows
        flags = self._held_flags
        return flags[k] if 0 <= k < len(flags) else None

    @property
    def armed(self) -> bool:
        """The verdicts are being evaluated (an alarm was raised, or the currents' test passed
        its threshold)."""
        return self._armed

    def _is_block_end(self, k: int) -> bool:
        return k >= self._block_end0 and self.is_frame_end(k)

    def is_frame_end(self, k: int) -> bool:
        """Does tick ``k`` end a frame? Frames are the currents' blocks (:data:`CADENCE_S`),
        laid from the warm-up's end back to tick 0 too, so every block end ends a frame."""
        return (k + 1 - self._block0) % self._block == 0

    def _held(self, a: int, b: int, ctx: np.ndarray) -> np.ndarray:
        """Ticks ``a .. b`` held (:func:`analytic_model.evaluation.held_ticks` on the log so far,
        its running maxima carried from the last frame)."""
        kk = np.arange(a, b + 1)
        sharp = self._held_lut[ctx]
        rise = sharp & ~np.concatenate(([self._sharp_prev], sharp[:-1]))
        start = np.maximum.accumulate(np.concatenate(([self._sharp_start],
                                                      np.where(rise, kk, 0))))[1:]
        own = sharp & (kk - start < self._n_held)
        last = np.maximum.accumulate(np.concatenate(([self._last_held],
                                                     np.where(own, kk, -1))))[1:]
        self._sharp_prev, self._sharp_start = bool(sharp[-1]), int(start[-1])
        self._last_held = int(last[-1])
        return (last >= 0) & (kk - last <= self._n_tail)

    def _contexts(self, a: int, b: int, ny, ol, ctx_m, U):
        """The NumPy form of the frame's contexts and held flags (:meth:`_advance`)."""
        ctx = np.where(np.abs(ctx_m[:, 0]) > TURN_RATE, _TURNING, _STRAIGHT)
        # sharp where the gyro turns so (its 1 s mean or the tick) and the open-loop model from
        # the commands turns so too: a tight turn moving, a spin on the spot
        tight = TIGHT_TURN_RATE
        sharp = (((np.abs(ctx_m[:, 0]) >= tight) | (np.abs(ny[:, 2]) >= tight))
                 & ((np.abs(ctx_m[:, 2]) >= tight) | (np.abs(ol) >= tight)))
        ctx = np.where(sharp, np.where(np.abs(ctx_m[:, 1]) >= SPIN_SPEED, _TIGHT, _SPIN), ctx)
        off = (np.abs(U[a:b + 1]) <= STILL_V).all(axis=1)
        ctx = np.where(off, np.where(np.abs(ctx_m[:, 1]) > STOP_SPEED, _STOPPING, _STILL), ctx)
        return ctx, self._held(a, b, ctx)

    def _advance(self, b: int, events: list[dict]) -> None:
        """Advance every residual's detection signal and CUSUM over the ticks not yet advanced
        up to ``b`` (a frame), vectorised: the one-pass form's array expressions on the new
        ticks, their state carried (:mod:`.frames`): the floats of the one-pass form on the log
        so far. The output residuals' rows are the ticks; GENISA's input residuals' rows lag one
        tick (row ``j`` is known at ``j + 1``), each in its own tick's context. Where numba
        compiles :mod:`.kernel_frames`, the whole frame is one compiled call
        (:meth:`_frame_compiled`), else the NumPy form (:meth:`_frame_numpy`): the same floats
        (tests/test_onboard_kernel_frames.py)."""
        a = self._next
        if a > b:
            return
        self._next = b + 1
        if self._kf is not None:
            fired, drops = self._frame_compiled(a, b)
        else:
            fired, drops = self._frame_numpy(a, b)
        if len(fired) > 1:
            order = self._row_order
            fired.sort(key=lambda f: (f[2], order[f[0]]))   # by the tick known, then row order
        if fired or drops:
            self._news = True
        if self.alarm_k is None and (fired or drops):
            first = min([tk for _, _, tk in fired] + [tk for _, _, tk in drops])
            fired = [(n, j) for n, j, tk in fired if tk == first]
            drops = [(n, j) for n, j, tk in drops if tk == first]
            self.alarm_k = min([j for _, j in fired] + [j for _, j in drops])
            if self.alarm_s is not None:     # a drivetrain verdict's, earlier: it stands
                return
            self.alarm_s = self._t[self.alarm_k]
            events.append({"event": "alarm", "t_s": _round(self._t[b]),
                           "first_s": _round(self.alarm_s),
                           "fired": [n for n, _ in fired],
                           "stopped": [n for n, _ in drops], "source": "residuals"})

    def _frame_compiled(self, a: int, b: int) -> tuple[list, list]:
        """The frame ``a .. b`` by :func:`analytic_model.onboard.kernel_frames.frame_advance`
        (in pieces shorter than the pose horizon: a frame is far shorter), writing the held
        flags, the anchors and the normalised rows into the logs. The anchors' cosines and
        sines, NumPy's (the one-pass form's), are read a horizon after the anchor: they are
        taken, on every anchor written since the last time, only when the frame reads one not
        yet taken (once every horizon, about 500 anchors a call instead of 25). Returns what
        fired and what stopped in the frame: ``(residual, row, tick known)`` each."""
        kf, h, k0 = self._kf, self._h, self.k0
        Y, U, RY, RU = self._y.view(), self._u.view(), self._ry.view(), self._ru.view()
        OL = self._ol_r.view()
        hl, an, ac, asn = self._held_log, self._anchor, self._anchor_cos, self._anchor_sin
        if b >= len(hl.a):              # the four grow together
            for r in (hl, an, ac, asn):
                r._room(b + 1)
        go, gi = self._kgroups[0][0], self._kgroups[1][0]
        zo = do = zi = di = self._no_rows
        # the rows each group writes: the ticks to b; GENISA's rows to b - 1
        if go is not None:
            if b + 1 - k0 > len(go.z.a):
                go.z._room(b + 1 - k0)
                go.d._room(b + 1 - k0)
            zo, do = go.z.a, go.d.a
        if gi is not None:
            if b - k0 > len(gi.z.a):
                gi.z._room(b - k0)
                gi.d._room(b - k0)
            zi, di = gi.z.a, gi.d.a
        flags = 0
        for a0 in range(a, b + 1, h):
            b0 = min(a0 + h - 1, b)
            c0 = self._cs_next
            if b0 - h >= c0:            # an anchor read whose cosine is not taken: take them
                np.cos(an.a[c0:a0, 0], out=ac.a[c0:a0, 0])
                np.sin(an.a[c0:a0, 0], out=asn.a[c0:a0, 0])
                self._cs_next = a0
            held = self._held_buf
            if len(held) != b0 + 1 - a0:
                held = self._held_buf = np.empty(b0 + 1 - a0, dtype=bool)
            ja = self._next_row
            flags |= kf.frame_advance(Y, U, RY, RU, OL, a0, b0, ja, held, hl.a, an.a, ac.a, asn.a,
                                      zo, do, zi, di, *self._kconst)
            self._held_flags.extend(held.tolist())
            if b0 > ja:
                self._next_row = b0
        hl.n = an.n = ac.n = asn.n = b + 1
        if go is not None:
            go.z.n = go.d.n = max(b + 1 - k0, 0)
        if gi is not None:
            gi.z.n = gi.d.n = max(self._next_row - k0, 0)
        fired, drops = [], []
        if flags & 1:
            for g, lag in self._groups:
                for i in np.flatnonzero(g.new >= 0).tolist():
                    j = int(g.new[i])
                    fired.append((g.names[i], j, j + lag))
        if flags & 2:           # a later fault's alarm: the verdict can move
            self._news = True
        if flags & 4:
            names = ["r_u.left"] if self._drop_inputs else self._drop_names
            lag = 1 if self._drop_inputs else 0
            out = []
            for i, n in enumerate(names):
                j = int(self._drop_row[i])
                if j >= 0 and n not in self._dropped:
                    self._dropped[n] = (int(self._drop_start[i]), j)
                    out.append((j + lag, i, n, j))
            drops = [(n, j, tk) for tk, _, n, j in sorted(out)]
        return fired, drops

    def _frame_numpy(self, a: int, b: int) -> tuple[list, list]:
        """The frame ``a .. b`` in NumPy (``MUJOCO_ROVER_JIT=0``, or numba missing): the
        one-pass form's array expressions on the frame's ticks. Returns as
        :meth:`_frame_compiled`."""
        Y, U = self._y.view(), self._u.view()
        RY, RU = self._ry.view(), self._ru.view()
        yk, rv = Y[a:b + 1], nan0(RY[a:b + 1])
        ny = nan0(yk)
        # the manoeuvre context of each tick (analytic_model.evaluation.context_index): the 1 s
        # trailing means of the measured yaw rate and speed and of the open-loop model's yaw
        # rate; the commands are finite (step)
        ol = nan0(self._ol_r.view()[a:b + 1, 0])
        ctx_m = self._ctx_sums.means(np.column_stack((ny[:, 2], ny[:, 0], ol)))
        ctx, held = self._contexts(a, b, ny, ol, ctx_m, U)
        self._held_log.extend(held[:, None])
        self._held_flags.extend(held.tolist())
        # the bounded pose (analytic_model.evaluation.bounded_pose) of r.x, r.y, r.psi, y.x, y.y:
        # x_k - x_k-H from the log, x_k before H
        h = self._h
        bnd = np.concatenate((rv[:, 3:6], ny[:, 3:5]), axis=1)
        lo = max(a, h)
        if lo <= b:
            then = nan0(np.concatenate((RY[lo - h:b + 1 - h, 3:6], Y[lo - h:b + 1 - h, 3:5]),
                                       axis=1))
            bnd[lo - a:] -= then
        sig = {"r_y.u": rv[:, 0], "r_y.v": rv[:, 1], "r_y.r": rv[:, 2], "r_y.psi": bnd[:, 2]}
        # the heading-anchored position (analytic_model.evaluation.anchored_position): the
        # heading residual's mean on the fresh headings (running sums of the residual and of
        # the count, side by side: the counts are exact in floats), held where none is fresh
        psi = yk[:, 5]
        fresh = psi != np.concatenate(([self._psi_prev], psi[:-1]))
        if a == 0:
            fresh[0] = True
        self._psi_prev = float(psi[-1])
        cm, _ = self._fresh.extend(np.column_stack((np.where(fresh, rv[:, 5], 0.0), fresh)))
        mean = np.where(cm[:, 1] > 0, cm[:, 0] / np.maximum(cm[:, 1], 1), np.nan)
        idx = np.maximum.accumulate(np.where(np.isfinite(mean), np.arange(len(mean)), -1))
        anchor = np.where(idx >= 0, mean[np.maximum(idx, 0)], self._fresh_last)
        self._fresh_last = float(anchor[-1])
        self._anchor.extend(anchor[:, None])
        delta = np.zeros(len(anchor))
        if lo <= b:                     # the anchor H ago, 0 before
            delta[lo - a:] = self._anchor.view()[lo - h:b + 1 - h, 0]
        dyx, dyy = bnd[:, 3], bnd[:, 4]
        dx, dy = dyx - bnd[:, 0], dyy - bnd[:, 1]
        co, si = np.cos(delta), np.sin(delta)
        sig["r_y.x"] = dyx - (co * dx - si * dy)
        sig["r_y.y"] = dyy - (si * dx + co * dy)
        # per group: its first row, the rows' values and contexts
        frames = []
        ja = self._next_row
        for g, lag in self._groups:
            if lag == 0:
                frames.append((g, lag, a, np.column_stack([sig[n] for n in g.names]), ctx,
                               held))
            elif b > ja:            # GENISA's steps ja .. b - 1, known at ticks ja + 1 .. b
                ctx_in = np.concatenate(([self._ctx_last], ctx))[ja - a + 1:b - a + 1]
                held_in = np.concatenate(([self._held_last], held))[ja - a + 1:b - a + 1]
                frames.append((g, lag, ja, nan0(RU[ja:b][:, self._in_cols]), ctx_in, held_in))
        if b > ja:
            self._next_row = b
        self._ctx_last, self._held_last = int(ctx[-1]), bool(held[-1])
        fired = []                  # (residual, row, tick known)
        chan = self._chan
        for g, lag, j0, x, c, hk in frames:
            m = g.trailing.means(x)
            s0 = max(self.k0 - j0, 0)
            if s0 >= len(m):
                continue
            c = c[s0:]
            z = (m[s0:] - g.mean[c]) / g.spread[c]
            d = g.drift[c]
            hk = hk[s0:]
            if g.held_cols.any() and hk.any():
                # a held tick: z and the drift 0 (the held residuals), every CUSUM side keeps
                # its value, as analytic_model.evaluation.normalised_signals holds them
                mask = hk[:, None] & g.held_cols[None, :]
                z, d = np.where(mask, 0.0, z), np.where(mask, 0.0, d)
            g.z.extend(z)
            g.d.extend(d)
            over = g.cusum.extend(z, d) > g.threshold
            j0 += s0
            for i in np.flatnonzero(over.any(axis=0)).tolist():
                ch = chan[g.names[i]]
                if ch.fired_k is None:
                    ch.fired_k = j0 + int(np.argmax(over[:, i]))
                    fired.append((ch.name, ch.fired_k, ch.fired_k + lag))
            self._watch_frame(g, j0, z, d)
        return fired, self._frame_dropouts(a, b, RY, RU)

    def _watch_frame(self, g: _Group, j0: int, z: np.ndarray, d: np.ndarray) -> None:
        """Advance the later fault's watches of ``g``'s residuals over the frame's rows from
        ``j0`` (normalised ``z``, drifts ``d``)."""
        for i, n in enumerate(g.names):
            ch = self._chan[n]
            if ch.watch is None:
                continue
            w0 = max(ch.watch_k0 - j0, 0)
            if w0 < len(z):
                gw = ch.watch.extend(z[w0:, i], d[w0:, i])
                if not ch.watch_fired and bool((gw > ch.threshold).any()):
                    ch.watch_fired = True      # a later fault's alarm: the verdict can move
                    self._news = True

    def _frame_dropouts(self, a: int, b: int, RY: np.ndarray, RU: np.ndarray) -> list:
        """The channels whose NaN stretch reached the persistence at a tick of ``a .. b``
        (first time): ``(residual, the row it did, the tick that row is known)``, by tick then
        residual (:func:`analytic_model.evaluation.dropouts`)."""
        out = []
        if self._drop_inputs:
            if b < 1:
                return out
            lo = max(a, 1)        # tick k reads the input residuals of row k - 1
            miss = np.isnan(RU[lo - 1:b, 0]) & np.isnan(RU[lo - 1:b, 1])
            items = [("r_u.left", lo - 1, miss)]
        else:
            miss = np.isnan(RY[a:b + 1][:, self._drop_cols])
            if not miss.any():        # nothing missing in the frame (the usual case)
                for n in self._drop_names:
                    self._last_ok[n] = b
                return out
            items = [(n, a, miss[:, i]) for i, n in enumerate(self._drop_names)]
        for order, (n, j0, miss) in enumerate(items):
            if not miss.any():
                self._last_ok[n] = j0 + len(miss) - 1
                continue
            for i, gone in enumerate(miss.tolist()):
                j = j0 + i
                if not gone:
                    self._last_ok[n] = j
                    continue
                last_ok = self._last_ok.get(n, -1)
                if n not in self._dropped and j - last_ok >= self._n_drop and j >= self.k0:
                    self._dropped[n] = (last_ok + 1, j)
                    out.append((order, n, j, j + (1 if self._drop_inputs else 0)))
        out.sort(key=lambda x: (x[3], x[0]))
        return [(n, j, tk) for _, n, j, tk in out]

    # -- the verdicts -----------------------------------------------------------------------
    def log(self) -> tuple[dict, np.ndarray, dict]:
        """The buffered log as the one-pass form reads it: residual columns, times, extra."""
        t = self.t_array()
        Y, U, RY = (b.view() for b in (self._y, self._u, self._ry))
        RU, F = self._ru.view(1), self._flags.view(1)      # with the last row's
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
                k_start = max(self.k0, int(np.searchsorted(self.t_array(),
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
            ch.watch, ch.watch_k0 = Page(), key[1]
            z, d = ch.rows()
            if (ch.watch.extend(z[key[1] - self.k0:], d[key[1] - self.k0:])
                    > ch.threshold).any():
                ch.watch_fired = True
                self._news = True

    def _evaluate(self, currents=None):
        cols, t, extra = self.log()
        if currents is not None:
            extra[motors.VERDICT_KEY] = currents[0]
        self.evaluations += 1
        ev = self.detector.evaluate(cols, t, self.settings.thresholds, extra=extra)
        return ev, cols, t, extra

    def _currents_verdict(self, k: int):
        """The currents' verdict on the log up to tick ``k`` (a block end), from the running
        sums of their tick form (:meth:`analytic_model.detect.motors.AlarmStream.verdict`), as
        ``(verdict,)``: what :func:`analytic_model.detect.motors.isolate_extra` gives on the log
        (``(None,)`` where it gives None: no current reading at all). None where the combined
        detector's hook would not read the stream's model (another detector, no current sense,
        or another calibration in use than the stream's parameters): then it is not used."""
        m = self._motors
        if m is None or self._w is None or not self.detector.wheel_evidence:
            return None
        from ..calibration import default_params
        p = default_params()
        if p is not m.p and p != m.p:
            return None
        I = self._i.view()[:k + 1]
        if not np.isfinite(I).any():
            return (None,)
        return (m.verdict(self.t_array()[:k + 1], self._u.view()[:k + 1],
                          self._w.view()[:k + 1], I),)

    def t_array(self) -> np.ndarray:
        """The ticks' times so far as an array (extended, not rebuilt, as ticks come)."""
        n = len(self._t_np)
        if n < len(self._t):
            self._t_np = np.concatenate((self._t_np, np.array(self._t[n:])))
        return self._t_np

    def _decide(self, k: int, events: list[dict]) -> None:
        """Evaluate the log so far; emit the verdicts decided before this tick.

        Before the residuals' alarm (the tick form's, which is the one pass's first alarm) the
        currents alone can raise one, only with a drivetrain verdict
        (:func:`analytic_model.detect.motors.refine`): where their verdict is none, the one-pass
        evaluation is an evaluation without an alarm, and it is not run."""
        cur = self._currents_verdict(k)
        if cur is not None and self.alarm_k is None and \
                not (cur[0] is not None and cur[0].drivetrain):
            self._last_ev, self._last_ev_s, self._news = evaluation.Evaluation(
                {}, dict(self.settings.thresholds), None, currents=cur[0]), self._t[k], False
            self._watch(self._last_ev, self._t[k])
            return
        ev, *_ = self._evaluate(cur)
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
        self._advance(self.k, events)      # the ticks after the last frame end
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


_F64 = np.dtype(np.float64)


def _floats(v) -> list[float]:
    """A tick's values as a list of floats (a copy: the caller may reuse its buffer)."""
    if isinstance(v, np.ndarray) and v.dtype == np.float64:
        return v.tolist()
    return list(map(float, v))


def _round(v):
    return _detectors.json_time(v)


def _key(f: evaluation.Finding) -> tuple:
    d = f.to_dict()
    return _key_dict(d)


def _key_dict(d: Mapping) -> tuple:
    return (d["location"], d["kind"], d["onset_s"], d["magnitude"], d["decided_s"])
