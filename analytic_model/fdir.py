"""Closed-loop FDIR: the rover acts on its onboard diagnosis (issue 31; docs/fdir.md).

The onboard diagnosis (:class:`analytic_model.onboard.OnboardDiagnosis`) emits findings tick by
tick; :class:`FDIR` looks each one up in :data:`RESPONSE_TABLE` (data: finding group x kind ->
response name; anything it does not know gets :data:`DEFAULT_RESPONSE`, ``hold``) and applies
the response to what guidance and control read (:meth:`FDIR.measurement`), to the guidance's
speed (:attr:`FDIR.speed_scale`) and to the commanded voltages (:meth:`FDIR.command`).

Responses (each a small object with ``measurement``/``command`` hooks):

- ``compensate`` (input offset or gain on a side): the estimate's opposite added to the
  command, clipped to the voltage limits, so never larger than the estimate.
- ``correct`` (sensor offset or gain): the channel corrected by the estimate before guidance
  and control read it.
- ``exclude`` (stuck, dropout, noise on a sensor channel): the channel replaced by the onboard
  estimate (pose by dead reckoning, velocities from the onboard model), on an error budget:
  :data:`BOUND_SIGMAS` sigma of the dead reckoning's error since the last good value
  (:func:`dead_reckoning_sigma`, from the preset's data-sheet figures,
  :data:`analytic_model.sensing.NAV_SENSES`) plus its integration's truncation; past
  :data:`ERROR_BUDGET` the rover holds.
- ``reallocate`` (one motor open or weak): that side's voltage raised by the torque it lost,
  within the limits, and the speed lowered by the same factor so the raised side keeps the
  headroom the heading loop had.
- ``hold`` (not isolated, several candidates, unknown, a second lost channel): the command
  ramped to 0 V over :data:`HOLD_RAMP_S` and kept there; the safe stop
  (:attr:`FDIR.safe_stop_s`) is when the rover is also still (every encoder's 1 s mean within
  :data:`analytic_model.evaluation.STOP_SPEED`). Where 0 V commanded does not reach the wheels
  (a stuck input) the hold cuts the motor power (:attr:`FDIR.motor_power`, the plant's
  motor-power relay: the terminals shorted): at once for a stuck input (named, or an
  ``unknown`` input whose compensation was reverted), else when the wheels have not
  decelerated :data:`CUT_WAIT_S` after the ramp's end (a record ``cut``).

Checked: every response but a hold is judged :data:`CHECK_S` after it starts on the
residuals it should bring back (mean over the detector's window); if one is not back, the
response is reverted and the rover holds. What "back" is, per response:

- ``compensate``, ``correct``: the *compensated* residual (the corrected signal minus the
  onboard model's estimate of it) within the detector's target shift. After an input
  compensation the model is fed the command it sent, so ``r_u = u_hat - u_sent`` still
  measures the fault; the compensated residual is ``u_hat - u_ctrl = r_u + (u_sent - u_ctrl)``:
  zero when the compensation cancels the fault.
- ``reallocate``: the four motor-current residuals with the finding's fault in the current law
  (:mod:`analytic_model.current`: the named motor's current ``(V - g Ke N w) / R``, 0 when
  open; the others' the healthy law), each within :func:`current_bound` (the sense's noise and
  bias from its data sheet: the law itself is exact), the weak motor's also within the
  current that :data:`SIZE_TOL_REL` of its gain estimate makes. The current law reads
  only each motor's own voltage and encoder, so these residuals are exact whatever the closed
  loop does (the input residuals are not: the side's model no longer holds once a motor is
  lost).
- ``exclude``: the residuals that do not read the excluded channel (those whose entry is ``0``
  in every row of the channel's fault signature, :func:`independent_residuals`: the velocity
  residuals for a pose channel) within the detector's isolation level
  (:data:`analytic_model.evaluation.ISOLATION_Z` fault-free spreads of their context's
  centre). A velocity channel has no such residual: its exclusion is not checked; nor is a
  dropout's, whose finding is the missing data itself (it ends with a restore).

This module never imports mujoco.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

from . import evaluation, sensing, signatures

#: The response names.
RESPONSES: tuple[str, ...] = ("compensate", "correct", "exclude", "reallocate", "hold")
#: The safe default: for a finding the table does not know, several candidates, or no isolation.
DEFAULT_RESPONSE = "hold"
#: The response table: (finding location's group, kind) -> response. Data, not code.
RESPONSE_TABLE: dict[tuple[str, str], str] = {
    ("input", "offset"): "compensate",
    ("input", "gain"): "compensate",
    # The detector names offset, gain and stuck apart only where their signatures differ
    # (docs/detection.md "Kinds"); otherwise the kind is "unknown" and the size the
    # offset-equivalent one. Compensated (corrected) as an offset of that size; the check
    # (CHECK_S) reverts it if the residual does not come back (a gain or stuck it was).
    ("input", "unknown"): "compensate",
    ("sensor", "unknown"): "correct",
    ("sensor", "offset"): "correct",
    ("sensor", "gain"): "correct",
    ("sensor", "stuck"): "exclude",
    ("sensor", "dropout"): "exclude",
    ("sensor", "noise"): "exclude",
    ("motor", "open"): "reallocate",
    ("motor", "gain"): "reallocate",
}
#: ``fdir.mode`` in timeseries.csv: the code of the mode in force (the highest active).
MODE_CODES: dict[str, int] = {"nominal": 0, "compensate": 1, "correct": 2, "exclude": 3,
                              "reallocate": 4, "hold": 5}

CHANNELS: tuple[str, ...] = ("u", "v", "r", "x", "y", "psi")
#: The velocity channels: a finding of kind ``unknown`` on them is told offset or gain apart
#: (:func:`sensor_kind`); a pose channel's gain is no fault the sensors make.
VELOCITY_CHANNELS: tuple[str, ...] = CHANNELS[:3]
#: The pose channels' locations: dead-reckoned when excluded.
POSE_LOCATIONS: tuple[str, ...] = ("sensor.x", "sensor.y", "sensor.psi")

#: When a response is judged, s after it starts: the detector's trailing window (1 s for the
#: input and velocity residuals; the current residuals are read over the same 1 s) plus its
#: isolation persistence (0.5 s): the time the detector itself needs to see a residual settle.
#: The same for every checked response: each reads residuals of the 1 s window.
CHECK_S = max(evaluation.WINDOW_S.values()) + evaluation.PERSISTENCE_S
#: The longest a check waits past :data:`CHECK_S` for the ticks it judges. A residual the
#: detector holds in sharp manoeuvres (:data:`analytic_model.evaluation.HELD_RESIDUALS`: the
#: input and velocity residuals, whose 1 s means carry the turns' model mismatch) is read by
#: the check on the detector's judged clock, as the detector reads it: a spin at a waypoint
#: inside the check's window (measured: a corrected 0.2 m/s speed bias read -0.13 m/s over a
#: spin and was reverted to a hold) is no evidence either way. One held stretch lasts at most
#: :data:`analytic_model.evaluation.MAX_HELD_S` plus its tail
#: (:data:`analytic_model.evaluation.HELD_TAIL_S`); a check that has not gathered its window of
#: judged ticks by then judges what it has (all of it, if nothing was judged), so a route that
#: turns sharply all the time does not leave a response unchecked.
CHECK_WAIT_S = evaluation.MAX_HELD_S + evaluation.HELD_TAIL_S
_CHECK_WIN = max(evaluation.WINDOW_S.values())      # the window a check's means read, s
#: A finding's size counts as right within this share of it: issue 21's "correct" (size within
#: 20 %; benchmarks/tools/detector_campaigns.py ``SIZE_TOL_REL``). A reallocation's check
#: allows the weak motor's current this error of its gain estimate.
SIZE_TOL_REL = 0.20
#: The responses :meth:`FDIR.check` judges (a hold is final; a restore is no response).
CHECKED: tuple[str, ...] = ("compensate", "correct", "reallocate", "exclude")
#: Hold: the command ramps from its last value to 0 V over this long, s. One control-loop
#: time constant of the speed loop's PI (kp 4 V/(m/s) on a ~1 m/s rover: ~1 s): braking by the
#: motors' back EMF without a step, well inside the issue's 5 s safe-stop bound.
HOLD_RAMP_S = 1.0
#: The hold's deceleration check, s after the ramp ends (the command at 0 V): by then every
#: wheel must be under the stop bound (:data:`analytic_model.evaluation.STOP_SPEED`), its
#: encoders' mean over this long; if one is not, the command does not reach the wheels and
#: the hold cuts the motor power (``motor_power`` off: the terminals shorted, 0 V, whatever
#: the applied voltage). At 0 V the motors brake the rover with a time constant
#: ``m_eq R r^2 / (n K^2 G^2)`` (the Jackal's 20 kg, 0.15 ohm, 0.098 m, 4 motors, 0.0245 V s/rad,
#: 20:1: 0.03 s), so a rover that followed the ramp is at ``tau / HOLD_RAMP_S`` of its speed when
#: the ramp ends and still long before this; the detector's isolation persistence (0.5 s) is the
#: window, as for every other verdict it persists on.
CUT_WAIT_S = evaluation.PERSISTENCE_S
#: How far back an exclusion can re-reckon a pose channel from the fault's onset, s: longer
#: than the detector's slowest decision, the encoders' window (20 s,
#: :data:`analytic_model.wheels.WINDOW_S`) that decides an offset, twice over, plus the
#: isolation window and its wait (3 s + 1.5 s): 44.5 s of ticks held.
HISTORY_S = 2.0 * 20.0 + evaluation.ISOLATION_WINDOW_S + evaluation.ISOLATION_WAIT_S
#: Each channel's unit, for the records.
_UNIT: dict[str, str] = {"u": "m/s", "v": "m/s", "r": "rad/s", "x": "m", "y": "m", "psi": "rad"}
#: The dead reckoning's error bound is this many sigma of its error (
#: :func:`dead_reckoning_sigma`): a Gaussian error is past it with probability 0.27 %; its
#: integration's truncation is added to it as a bound, not a spread.
BOUND_SIGMAS = 3.0
#: The error each estimate may reach before the rover holds: the guidance's circle of
#: acceptance for position (a larger error can make the rover miss a waypoint; the default
#: 1.0 m is passed in from the guidance settings) and the detector's heading target shift
#: (0.05 rad: the smallest heading error it treats as a fault).
ERROR_BUDGET: dict[str, float] = {"x": 1.0, "y": 1.0,
                                  "psi": evaluation.TARGET_SHIFT["r_y.psi"],
                                  "u": math.inf, "v": math.inf, "r": math.inf}


#: The most usual ticks :meth:`FDIR.measurement` and :meth:`FDIR.check` note before they fold
#: them into the dead reckoning's and the context's sums (:meth:`FDIR._fold`,
#: :meth:`FDIR._fold_context`): a few seconds of ticks, so the notes' memory stays small (and
#: young for the cyclic GC) while the per-tick method overhead is paid once per fold.
_FOLD_TICKS = 256

_TURNING, _STRAIGHT, _STOPPING, _STILL = (evaluation.CONTEXTS.index(c) for c in
                                          ("turning", "straight", "stopping", "still"))


def dead_reckoning_sigma(channel: str, elapsed_s: float, nav: sensing.NavigationSense,
                         dt: float, speed_sq_s: float = 0.0, since_start_s: float = 0.0) -> float:
    """One sigma of an excluded channel's onboard estimate ``elapsed_s`` (``T``) after its last
    good value, from the preset's data-sheet figures ``nav``
    (:data:`analytic_model.sensing.NAV_SENSES`); ``dt`` is the control period (a period of
    None in ``nav``: every tick).

    Each pose channel starts from its last good value, whose own error is the channel's
    (``position_sigma``, ``heading_sigma``).

    - ``x``, ``y``: dead-reckoned from the velocity and heading in use. A velocity sample's
      error ``e`` held for its period ``P`` moves the position by ``e P``, independently per
      sample: variance ``sigma_v^2 P T``. A heading sample's error turns the velocity in use by
      it: ``sigma_psi^2 P_psi integral(U^2 dt)``; ``speed_sq_s`` is that integral since the
      last good value (m^2/s).
    - ``psi``: integrated from the gyro: its white error ``sigma_r^2 P_r T``, its bias's random
      walk since the last good value ``q^2 T^3 / 3`` and the bias it had walked to by then from
      the start-up calibration ``since_start_s`` (``t0``) before, which nothing onboard
      estimates: ``q^2 t0 T^2``; and its turn-on bias ``(b T)^2``.
    - ``u``, ``v``, ``r``: from the onboard model driven by the commands, which integrates no
      error: 0 (their budget is not bounded).

    A second excluded channel is the table's hold, so a position's bound reads the measured
    heading and never the gyro's."""
    T = max(0.0, float(elapsed_s))
    if channel in ("x", "y"):
        pv = nav.velocity_period_s or dt
        ph = nav.heading_period_s or dt
        var = (nav.position_sigma ** 2 + nav.velocity_sigma ** 2 * pv * T
               + nav.heading_sigma ** 2 * ph * speed_sq_s)
    elif channel == "psi":
        pr = nav.gyro_period_s or dt
        var = (nav.heading_sigma ** 2 + nav.gyro_sigma ** 2 * pr * T
               + nav.gyro_bias_walk ** 2 * (T ** 3 / 3.0 + max(0.0, since_start_s) * T * T)
               + (nav.gyro_bias_sigma * T) ** 2)
    elif channel in ("u", "v", "r"):
        var = 0.0
    else:
        raise ValueError(f"dead_reckoning_sigma: unknown channel {channel!r}")
    return math.sqrt(var)


def independent_residuals(location: str) -> tuple[str, ...]:
    """The residuals that do not read ``location``'s channel: those whose entry is ``0`` in
    every row of the fault signature table (:data:`analytic_model.signatures.TABLE`, the rows of
    the full detector) for that location. ``sensor.x``, ``sensor.y``, ``sensor.psi``: the
    velocity residuals ``r_y.u``, ``r_y.v``, ``r_y.r``; a velocity channel: none (every
    residual reads a velocity)."""
    rows = [r for r in signatures.TABLE.rows if r.location == location and not r.unless_monitored]
    if not rows:
        return ()
    return tuple(n for n in evaluation.RESIDUALS
                 if all(r.response.get(n, "0") == "0" for r in rows))


def current_bound(params, sense, dt: float, ihat: float) -> float:
    """The motor-current residual a reallocation's check tolerates at one tick, A (its window
    mean, in units of this, must be within 1).

    The current law is exact for the plant's stateless DC motor (:mod:`analytic_model.current`:
    no inductance; ``tests/test_current.py``: 1e-9 A with ideal sensors), so what remains is
    the sense (:data:`analytic_model.detect.motors.SENSES`, from the data sheets): the spread of
    a 1 s mean (:func:`analytic_model.detect.motors.block_sigma`: encoder quantisation, white
    noise, ADC rounding) at the detector's isolation level
    (:data:`analytic_model.evaluation.ISOLATION_Z` spreads), plus the field sense's per-motor
    offset and gain error at :data:`analytic_model.detect.motors.NUISANCE_SIGMAS` of their
    spreads (biases a window does not average away; the gain error on the predicted current).
    """
    from .detect import motors
    n = max(1, int(round(max(evaluation.WINDOW_S.values()) / float(dt))))
    return (evaluation.ISOLATION_Z * motors.block_sigma(params, sense, dt, n)
            + motors.NUISANCE_SIGMAS * (sense.offset_sigma_a + sense.gain_sigma * abs(ihat)))


def response_for(finding: dict | None) -> str:
    """The response the table gives ``finding`` (a ``diagnosis.json`` finding: location, kind);
    :data:`DEFAULT_RESPONSE` for None or anything the table does not know."""
    if not finding:
        return DEFAULT_RESPONSE
    loc, kind = finding.get("location"), finding.get("kind")
    if not isinstance(loc, str) or "." not in loc:
        return DEFAULT_RESPONSE
    group, name = loc.split(".", 1)
    resp = RESPONSE_TABLE.get((group, kind), DEFAULT_RESPONSE)
    if resp in ("compensate", "correct"):
        m = finding.get("magnitude")
        if m is None or not math.isfinite(m) or (kind == "gain" and abs(m) < 0.1):
            return DEFAULT_RESPONSE       # no usable estimate: nothing to compensate with
    if group == "sensor" and name not in CHANNELS:
        return DEFAULT_RESPONSE
    if group == "input" and name not in ("left", "right"):
        return DEFAULT_RESPONSE
    return resp


def input_kind(u_sent, u_hat, min_ticks: int = 1) -> tuple[str, float, dict] | None:
    """Which input fault explains a side's voltages best, by least squares: ``u_hat`` (GENISA's
    estimate of the applied voltage) against ``u_sent`` (the command), over the same ticks.
    Three one-parameter hypotheses: ``offset`` (``u_hat = u_sent + m``), ``gain``
    (``u_hat = g u_sent``), ``stuck`` (``u_hat = s``); with one parameter each and the same
    noise, the least residual sum of squares is the likeliest (the likelihood ratio between
    them under Gaussian errors). Returns ``(kind, its parameter, RMS residual per
    hypothesis)``, or None with fewer than ``min_ticks`` finite ticks (or no voltage sent).
    Where the command barely varied the three predict alike: the response's check decides
    then."""
    return _likeliest(u_sent, u_hat, min_ticks, ("offset", "gain", "stuck"))


def sensor_kind(y, y_hat, min_ticks: int = 1) -> tuple[str, float, dict] | None:
    """Which velocity-sensor fault explains a channel's readings best, by least squares: the
    measurements ``y`` against the parallel model's predictions ``y_hat`` over the same ticks.
    Two one-parameter hypotheses: ``offset`` (``y = y_hat + m``) and ``gain`` (``y = g
    y_hat``); a latched reading is named by the detector itself (kind ``stuck``). With one
    parameter each and the same noise the least residual sum of squares is the likeliest, as
    in :func:`input_kind`. Returns ``(kind, its parameter, RMS residual per hypothesis)``, or
    None with fewer than ``min_ticks`` finite ticks (or a prediction that stayed at 0). Where
    the channel barely varied the two predict alike: the response's check decides then."""
    return _likeliest(y_hat, y, min_ticks, ("offset", "gain"))


def _likeliest(x, obs, min_ticks: int, kinds: tuple[str, ...]) -> tuple[str, float, dict] | None:
    """The one-parameter hypothesis of ``kinds`` that explains ``obs`` from ``x`` with the least
    residual sum of squares: ``offset`` (``obs = x + m``), ``gain`` (``obs = g x``), ``stuck``
    (``obs = c``). ``(kind, its parameter, RMS per hypothesis)``, or None with fewer than
    ``min_ticks`` finite ticks or ``x`` all 0 (:func:`input_kind`, :func:`sensor_kind`)."""
    import numpy as np
    x, obs = np.asarray(x, dtype=float), np.asarray(obs, dtype=float)
    ok = np.isfinite(x) & np.isfinite(obs)
    x, obs = x[ok], obs[ok]
    ss = float(x @ x)
    if len(x) < max(1, min_ticks) or not ss > 0.0:
        return None
    fit = {"offset": float(np.mean(obs - x)), "gain": float(obs @ x) / ss,
           "stuck": float(np.mean(obs))}
    pred = {"offset": x + fit["offset"], "gain": fit["gain"] * x,
            "stuck": np.full_like(x, fit["stuck"])}
    rms = {k: float(np.sqrt(np.mean((obs - pred[k]) ** 2))) for k in kinds}
    kind = min(rms, key=rms.get)
    return kind, fit[kind], rms


def _side(loc: str) -> int:
    """0 (left) or 1 (right) for ``input.left|right`` and ``motor.fl|fr|rl|rr``."""
    name = loc.split(".", 1)[1]
    return 0 if name in ("left", "fl", "rl") else 1


@dataclass
class Response:
    """One active response. ``estimate`` is the finding's magnitude it uses."""

    name: str
    finding: dict
    start_s: float
    estimate: float | None = None
    checked: bool = False
    started: bool = False
    #: The residuals the check reads, per residual name: ([(tick, value), ...],
    #: bound), the last window's before :data:`CHECK_S` (:meth:`FDIR.check`).
    _acc: dict = field(default_factory=dict)

    @property
    def location(self) -> str:
        return self.finding.get("location", "")

    def record(self) -> dict:
        return {"t_s": round(self.start_s, 6), "response": self.name,
                "finding": {k: self.finding.get(k) for k in ("location", "kind", "onset_s",
                                                               "magnitude", "decided_s")},
                "estimate": self.estimate}


class FDIR:
    """The FDIR supervisor of one run: findings in, the active responses applied.

    Parameters
    ----------
    dt : float
        Control period, s.
    u_limits : (float, float)
        The voltage limits, V.
    acceptance_radius_m : float
        The guidance's circle of acceptance (the position estimate's error budget), m.
    cruise_voltage_v : float, optional
        The side voltage the cruise speed takes (the speed feedforward x the guidance's
        ``speed_max_mps``), V; with ``heading_margin_v`` it sets how much a reallocation slows
        down (:attr:`speed_scale`). None: by the reallocation's whole factor.
    heading_margin_v : float
        The differential voltage the heading loop must keep under the limit (its integral
        limit: the authority it holds against a steady yaw disturbance), V.
    params : analytic_model.RoverParams, optional
        The onboard model's parameters: the current law a reallocation is checked on
        (``motor_resistance_ohm``, ``motor_ke_v_s_per_rad``, ``gear_ratio``). None: a
        reallocation is not checked.
    current_sense : analytic_model.detect.motors.CurrentSense, optional
        The motor-current sense's data-sheet figures (the preset's,
        :data:`analytic_model.detect.motors.SENSES`); None: a reallocation is not checked.
    normalisation : analytic_model.evaluation.Normalisation, optional
        The detector's fault-free centre and spread per residual and context, which an
        exclusion's check reads. None: centre 0 and the target shift as the isolation level.
    navigation : analytic_model.sensing.NavigationSense, optional
        The navigation channels' data-sheet figures (the preset's,
        :data:`analytic_model.sensing.NAV_SENSES`), which an exclusion's error bound integrates
        (:func:`dead_reckoning_sigma`). None: the ``default`` preset's.
    """

    def __init__(self, dt: float, u_limits, acceptance_radius_m: float = 1.0,
                 cruise_voltage_v: float | None = None, heading_margin_v: float = 0.0,
                 params=None, normalisation=None, current_sense=None, navigation=None):
        self.params, self.norm, self.sense = params, normalisation, current_sense
        self.nav = sensing.NAV_SENSES["default"] if navigation is None else navigation
        # the manoeuvre context of each tick, as the detector forms it (1 s trailing means of
        # the measured speed and yaw rate, the commanded voltages): what an exclusion's check
        # normalises in
        self._ctx_n = max(1, int(round(1.0 / float(dt))))
        self._ctx_hist: deque = deque()
        self._w_hist: list = []                  # the encoders' last second, in a hold
        self._ctx_sum = [0.0, 0.0]
        self._u_prev = (0.0, 0.0)                # the command held over the last period
        self.cruise_v, self.margin_v = cruise_voltage_v, float(heading_margin_v)
        self.dt = float(dt)
        self.lo, self.hi = (float(v) for v in u_limits)
        self.budget = dict(ERROR_BUDGET, x=float(acceptance_radius_m),
                           y=float(acceptance_radius_m))
        self.active: list[Response] = []
        self.responses: list[dict] = []   #: diagnosis.json ``responses``
        self.hold_s: float | None = None
        #: when the hold's command was at 0 V and the rover stopped (:meth:`check`), s
        self.safe_stop_s: float | None = None
        #: The actuator command ``motor_power``: False once the hold has cut the motor power
        #: (:data:`CUT_WAIT_S`; at once for a stuck input); final, as the hold is. The runner
        #: passes it to the plant's motor-power relay.
        self.motor_power = True
        self.cut_s: float | None = None
        self._cut_hist: deque = deque(maxlen=max(1, int(round(CUT_WAIT_S / float(dt)))))
        self._hold_from = (0.0, 0.0)
        self._excluded: dict[int, float] = {}    # channel -> time of its last good value
        self._est = [0.0] * 6                    # the onboard estimate of the state
        self._good = [0.0] * 6                   # last measurement used (corrected)
        self._psi_dr = 0.0                       # the heading the dead reckoning turns by
        # the dead reckoning's increments summed (x, y, psi), with integral(U^2 dt) and its
        # position truncation's bound summed (what an exclusion's error bound reads)
        self._cum = [0.0, 0.0, 0.0, 0.0, 0.0]
        self._ref: dict[int, tuple] = {}          # excluded channel -> its onset's history row
        self._hist: deque = deque(maxlen=max(1, int(round(HISTORY_S / self.dt))))
        # The usual tick (nothing excluded) only notes its time and the values used; the dead
        # reckoning's sums and history rows are made from them when something reads them
        # (:meth:`_fold`: the same operations in the same order, so the same floats), and at
        # the latest every _FOLD_TICKS ticks.
        self._pending: list = []
        # the manoeuvre context's speed and yaw rate of the ticks since its sums were last
        # brought up to date (:meth:`_context`, which folds them in order)
        self._ctx_pending: list = []
        self._started = False
        self._last_c = (0.0, 0.0)                # u_sent - u_ctrl of the previous tick
        self._c_now = (0.0, 0.0)                 # u_sent - u_ctrl of this tick (command)
        #: Set by :meth:`command` when a compensation starts: the change ``(d_left, d_right)``
        #: the controller's next command should make (its integrators moved by it), so the
        #: voltages sent do not step. The caller applies it and sets it back to None.
        self.bump: tuple[float, float] | None = None
        self._n_win = max(1, int(round(max(evaluation.WINDOW_S.values()) / self.dt)))

    # ------------------------------------------------------------------ state
    @property
    def mode(self) -> str:
        if self.hold_s is not None:
            return "hold"
        if not self.active:
            return "nominal"
        return max((r.name for r in self.active), key=MODE_CODES.__getitem__)

    @property
    def reads_model_velocity(self) -> bool:
        """Does :meth:`measurement` read ``model_velocity`` this tick (a channel excluded)?"""
        return bool(self._excluded)

    @property
    def mode_code(self) -> int:
        if self.hold_s is None and not self.active:
            return 0                     # nominal
        return MODE_CODES[self.mode]

    @property
    def speed_scale(self) -> float:
        """The factor on the guidance's desired speed: with a reallocation by ``f``, the
        largest that keeps the raised side's cruise voltage ``f x cruise`` under the limit by
        the heading margin: ``(V_max - margin) / (f x cruise)``, at most 1 (``1 / f`` without
        the cruise voltage)."""
        s = 1.0
        if not self.active:
            return s
        vmax = min(-self.lo, self.hi)
        for r in self.active:
            if r.name == "reallocate":
                f = self._factor(r)
                s = min(s, 1.0 / f if not self.cruise_v else
                        max(0.0, (vmax - self.margin_v) / (f * self.cruise_v)))
        return s

    def _factor(self, r: Response) -> float:
        """The voltage factor of a reallocation: the side's two motors give ``(1 + g) / 2`` of
        their torque with one at gain ``g`` (0 when open), so the side needs ``2 / (1 + g)``."""
        g = 0.0 if r.finding.get("kind") == "open" else float(r.estimate or 0.0)
        g = min(max(g, 0.0), 1.0)
        return 2.0 / (1.0 + g)

    # ------------------------------------------------------------------ events
    def observe(self, events: list[dict], t: float, inputs=None,
                channels=None) -> list[dict]:
        """React to the onboard diagnosis's events of tick ``t``; returns the new responses'
        records (also appended to :attr:`responses`). ``inputs(t0)``: the voltages sent and
        GENISA's estimates of the applied ones since ``t0`` on the ticks the detection judged
        (:meth:`analytic_model.onboard.OnboardDiagnosis.input_log`), which tell an input
        finding of kind ``unknown`` apart (:func:`input_kind`); ``channels(ch, t0)``: a
        channel's readings and the parallel model's predictions of them likewise
        (:meth:`~analytic_model.onboard.OnboardDiagnosis.channel_log`), which tell a
        velocity-sensor finding of kind ``unknown`` apart (:func:`sensor_kind`). None: it is
        corrected (compensated) as an offset and the check decides."""
        new = []
        if self.hold_s is not None:          # a hold is final: no response follows it
            return new
        for e in events:
            if e.get("event") == "finding":
                name = response_for(e)
            elif e.get("event") == "not_isolated":
                name = DEFAULT_RESPONSE
            else:
                continue
            finding = {k: v for k, v in e.items() if k not in ("event", "t_s")}
            loc = finding.get("location")
            if isinstance(loc, str) and loc.startswith("sensor.") and \
                    loc.split(".", 1)[1] in CHANNELS and \
                    CHANNELS.index(loc.split(".", 1)[1]) in self._excluded:
                continue      # a channel already excluded: nothing reads it, nothing to do
            if e.get("event") == "not_isolated":
                finding = {"location": None, "kind": "not_isolated",
                           "candidates": e.get("candidates")}
            why = None
            lost = [a.location for a in self.active if a.name == "exclude"]
            if name == "exclude" and lost:
                # A second channel lost while one is excluded (two position channels: no fix in
                # either axis): several faults, which the table does not accommodate
                name = DEFAULT_RESPONSE
                why = (f"{finding.get('location')} lost while {', '.join(lost)} is excluded: "
                       "one lost channel is what the table accommodates")
            est = finding.get("magnitude")
            fit, what, unit = None, "", ""
            ch_name = str(loc).split(".", 1)[1] if str(loc).startswith("sensor.") else None
            if name == "compensate" and finding.get("kind") == "unknown" and inputs is not None:
                us, uh = inputs(float(finding.get("onset_s") or t))
                i = _side(str(loc))
                fit, what, unit = input_kind(us[:, i], uh[:, i], self._n_win), "voltages", " V"
            elif name == "correct" and finding.get("kind") == "unknown" and \
                    channels is not None and ch_name in VELOCITY_CHANNELS:
                ys, yh = channels(CHANNELS.index(ch_name), float(finding.get("onset_s") or t))
                fit, what = sensor_kind(ys, yh, self._n_win), "readings"
            if fit is not None:
                kind, value, rms = fit
                why = (f"kind unknown: the {what} since the onset fit {kind} best (RMS " +
                       ", ".join(f"{k} {v:.3g}{unit}" for k, v in rms.items()) + ")")
                if kind == "gain" and value > 0.0:
                    finding = dict(finding, kind="gain", magnitude=round(value, 6))
                    est = finding["magnitude"]
                elif kind != "offset" and name == "compensate":
                    # a stuck input (or a gain that reverses it): the table's hold, the power
                    # cut at once (_enter_hold)
                    name = DEFAULT_RESPONSE
                    finding = dict(finding, kind="stuck")
            r = Response(name, finding, float(t), None if est is None else float(est))
            if name != "hold":          # a hold is entered after its record (below)
                if name == "exclude":
                    self._start_exclusion(r, t)
                self.active.append(r)
            rec = r.record()
            if why is not None:
                rec["why"] = why
            self.responses.append(rec)
            new.append(rec)
            if name == "hold":          # after the hold's record: a stuck input cuts the power
                n0 = len(self.responses)
                self._enter_hold(t, finding=r.finding)
                new.extend(self.responses[n0:])
        return new

    def _start_exclusion(self, r: Response, t: float) -> None:
        """Replace ``r``'s channel by its estimate from the fault's onset on (as the diagnosis
        estimates it: the last good value): a pose channel dead-reckoned again from its value
        at the onset with what the rover used since (:meth:`_reckoned_since`), since a stuck
        or drifting channel was read until the finding, up to ~20 s later."""
        self._fold()
        ch = CHANNELS.index(r.location.split(".", 1)[1])
        onset = float(r.finding.get("onset_s") or t)
        self._excluded[ch] = onset
        row = self._row_before(onset, ch)
        self._ref[ch] = row if row is not None else (float(t), *self._cum, *self._good[3:],
                                                     self._good[2])
        if ch >= 3:
            self._est[ch] = self._reckoned_since(ch, onset)

    def _row_before(self, onset: float, ch: int | None = None) -> tuple | None:
        """The history's last row before ``onset`` (the oldest held if the onset is older than
        :data:`HISTORY_S`); None before the first tick. A row: ``t``, the summed increments
        ``x, y, psi``, ``integral(U^2 dt)`` and the truncation bound, the pose used, the yaw
        rate used. With a pose channel ``ch``: the row its value there was sampled at, the
        first of the rows that repeat it (a held channel's value is as old as its sample: the
        ``field`` preset's 10 Hz GNSS is up to 0.09 s old, 9 cm at 1 m/s)."""
        self._fold()
        h = self._hist
        if not h:
            return None
        i = len(h) - 1
        while i > 0 and h[i][0] >= onset:
            i -= 1
        if ch is not None and ch >= 3:
            j = 6 + ch - 3
            while i > 0 and h[i - 1][j] == h[i][j]:
                i -= 1
        return h[i]

    def _reckoned_since(self, ch: int, onset: float) -> float:
        """Pose channel ``ch``'s dead-reckoned value now, from its last value before ``onset``
        at the tick it was sampled (:meth:`_row_before`) and the increments the dead
        reckoning made since (the velocities and heading used)."""
        k0 = self._row_before(onset, ch)          # (folded)
        if k0 is None:
            return self._est[ch]
        return k0[6 + ch - 3] + (self._hist[-1][1 + ch - 3] - k0[1 + ch - 3])

    def error_bound(self, ch: int, t: float) -> float:
        """Excluded channel ``ch``'s error bound at ``t``: :data:`BOUND_SIGMAS` x
        :func:`dead_reckoning_sigma` since its last good value's sample, plus the bound of the
        integration's truncation since then. The position is reckoned along the heading at the
        start of each tick: the chord of a tick turning by ``r dt`` is off it by at most
        ``U |r| dt^2 / 2``, summed. The heading sums the gyro's samples: off the integral of the rate by
        ``dt / 2`` times the rate's change since the onset (the rectangle rule's error, which
        telescopes)."""
        self._fold()
        ref, cum, name = self._ref[ch], self._cum, CHANNELS[ch]
        T = t - ref[0]
        if ch in (3, 4):
            trunc = cum[4] - ref[5]
            sigma = dead_reckoning_sigma(name, T, self.nav, self.dt, cum[3] - ref[4])
        elif ch == 5:
            trunc = 0.5 * self.dt * abs(self._good[2] - ref[9])
            # the run starts at the gyro's calibration at rest (its bias walks from 0 then)
            sigma = dead_reckoning_sigma(name, T, self.nav, self.dt, since_start_s=ref[0])
        else:
            return 0.0
        return trunc + BOUND_SIGMAS * sigma

    def _enter_hold(self, t: float, why: str | None = None, reverted: Response | None = None,
                    finding: dict | None = None) -> None:
        if self.hold_s is None:
            self.hold_s = float(t)
            self._hold_from = self._last_u
        if why is not None:
            rec = {"t_s": round(float(t), 6), "response": "hold", "finding": None,
                   "estimate": None, "why": why}
            self.responses.append(rec)
        # A stuck input keeps its side's applied voltage whatever is commanded, so the ramp
        # cannot stop it: the power is cut at once. The detector names a stuck input kind
        # ``unknown`` (its offset-equivalent size) where the signatures do not tell it apart
        # (docs/detection.md "Kinds"), and its compensation as an offset is then reverted: a
        # compensation of an ``unknown`` input that did not bring the residual back is the
        # evidence of a stuck input (or a gain) that the hold has.
        f = finding if finding is not None else (reverted.finding if reverted else None)
        if f and str(f.get("location") or "").startswith("input.") and (
                f.get("kind") == "stuck"
                or (reverted is not None and reverted.name == "compensate"
                    and f.get("kind") == "unknown")):
            self._cut(t, f"{f.get('location')} {f.get('kind')}"
                         + (" compensation reverted" if reverted is not None else "")
                         + ": a stuck input is not stopped by the command")

    def mission_complete(self, t: float) -> None:
        """The last waypoint reached (the controller's "motors off", 0 V): with an input
        compensation active, 0 V commanded is only as good as the estimate (within
        :data:`SIZE_TOL_REL` of the fault: 0.2 V of a 1.5 V offset creeps the parked Jackal at
        2 cm/s, its rolling resistance a fraction of a newton), so the motor power is cut: the
        motors off as the relay makes them, whatever is applied. Without an input compensation
        0 V commanded is 0 V applied and nothing is done."""
        comp = [r.location for r in self.active if r.name == "compensate"]
        if comp and self.motor_power:
            self._cut(t, f"mission complete with {', '.join(comp)} compensated: the motors off "
                         "by the motor-power relay, not by a compensated 0 V")

    def _cut(self, t: float, why: str) -> None:
        """Cut the motor power (final): the ``motor_power`` command off, a record ``cut``."""
        if not self.motor_power:
            return
        self.motor_power = False
        self.cut_s = float(t)
        self.responses.append({"t_s": round(float(t), 6), "response": "cut", "finding": None,
                               "estimate": None, "why": why})

    # ------------------------------------------------------------------ the loop
    def _fold(self) -> None:
        """Bring the dead reckoning's sums (:attr:`_cum`), its heading and the history rows up
        to date over the usual ticks noted since (:meth:`measurement`): per tick, in order, the
        operations :meth:`measurement` makes on a tick with a channel excluded, so the same
        floats. (The estimate's own increments are not made: on those ticks it is the
        measurement.)"""
        pend = self._pending
        if not pend:
            return
        cos, sin, sqrt = math.cos, math.sin, math.sqrt
        dt = self.dt
        c0, c1, c2, c3, c4 = self._cum
        (u, v, rr, _, _, g5), psi_dr = self._good, self._psi_dr
        keep = self._hist.append
        # the notes are flat, a tick's time then its six values (floats: no containers held
        # for the cyclic GC to walk)
        for t, y0, y1, y2, y3, y4, y5 in zip(*[iter(pend)] * 7):
            c, s = cos(psi_dr), sin(psi_dr)
            c0 += dt * (u * c - v * s)
            c1 += dt * (u * s + v * c)
            c2 += dt * rr
            U2 = u * u + v * v
            c3 += U2 * dt
            c4 += 0.5 * sqrt(U2) * abs(rr) * dt * dt
            psi_dr = y5 if y5 != g5 else psi_dr + dt * rr
            u, v, rr, g5 = y0, y1, y2, y5
            keep((float(t), c0, c1, c2, c3, c4, y3, y4, y5, y2))
        self._cum[:] = (c0, c1, c2, c3, c4)
        self._good, self._psi_dr = list(pend[-6:]), psi_dr
        pend.clear()

    def measurement(self, y, t: float, model_velocity=None, y_raw=None) -> list[float]:
        """What guidance and control read at ``t``: ``y`` (6, the navigation's held values)
        with each corrected channel corrected and each excluded channel replaced by the
        onboard estimate (pose dead-reckoned, velocities ``model_velocity``: the onboard
        model's ``u, v, r``). ``y_raw`` (NaN where a channel reported nothing): a channel
        excluded for a dropout that reports again is taken back (its value is a good one)."""
        if y_raw is not None and self._excluded:
            for r in list(self.active):
                if r.name == "exclude" and r.finding.get("kind") == "dropout":
                    ch = CHANNELS.index(r.location.split(".", 1)[1])
                    if y_raw[ch] == y_raw[ch]:
                        self.active.remove(r)
                        del self._excluded[ch]
                        self.responses.append({"t_s": round(float(t), 6),
                                               "response": "restore", "finding": r.record()["finding"],
                                               "estimate": None,
                                               "why": f"{r.location} reports again"})
        y = (y.tolist() if getattr(getattr(y, "dtype", None), "kind", "") == "f"
             else [float(v) for v in y])
        if not self._started:
            self._est = list(y)
            self._started = True
        for r in self.active:
            if r.name == "correct":
                ch = CHANNELS.index(r.location.split(".", 1)[1])
                if r.finding.get("kind") == "gain":
                    y[ch] = y[ch] / r.estimate
                else:
                    y[ch] = y[ch] - r.estimate
        e = self._est
        if not self._excluded:
            # nothing replaced (the usual tick): the estimate is y; the dead reckoning's
            # increments from the values used last tick are summed later (_fold)
            e[:] = y
            pend = self._pending
            pend.append(t)
            pend.extend(y)
            if len(pend) >= 7 * _FOLD_TICKS:
                self._fold()
            return y
        self._fold()
        # The dead reckoning, from the values used last tick (as _fold runs it).
        dt = self.dt
        u, v, rr, psi = self._good[0], self._good[1], self._good[2], self._psi_dr
        c, s = math.cos(psi), math.sin(psi)
        d = (dt * (u * c - v * s), dt * (u * s + v * c), dt * rr)
        e[3] += d[0]
        e[4] += d[1]
        e[5] += d[2]
        cum = self._cum
        cum[0] += d[0]
        cum[1] += d[1]
        cum[2] += d[2]
        U2 = u * u + v * v
        cum[3] += U2 * dt
        cum[4] += 0.5 * math.sqrt(U2) * abs(rr) * dt * dt
        if model_velocity is not None:
            e[0], e[1], e[2] = (float(v) for v in model_velocity)
        for ch in range(6):
            if ch in self._excluded:
                y[ch] = e[ch]
                name = CHANNELS[ch]
                if self.budget[name] != math.inf and self.hold_s is None:
                    err = self.error_bound(ch, t)
                    if err > self.budget[name]:
                        self._enter_hold(t, f"sensor.{name} estimate past its error budget "
                                            f"(its bound {err:.3g} {_UNIT[name]} "
                                            f"{t - self._excluded[ch]:.1f} s after the onset "
                                            f"> {self.budget[name]:.3g} {_UNIT[name]})")
            else:
                e[ch] = y[ch]
        # The heading the next increment turns the velocity by: a new heading sample as it is,
        # a held one (the same value as last tick: ``field``'s 10 Hz heading) carried on by the
        # gyro, since a held heading lags the rover turning at r by up to its period (at
        # 0.3 rad/s, 0.03 rad: 30 cm of cross-track in 10 s at 1 m/s). A white channel never
        # repeats, so with ``default`` sensors this is the heading used.
        self._psi_dr = y[5] if y[5] != self._good[5] else self._psi_dr + dt * self._good[2]
        self._good = y
        # the dead reckoning's increments so far and the pose used, per tick: what an exclusion
        # re-reckons from its onset (:meth:`_reckoned_since`)
        self._hist.append((float(t), cum[0], cum[1], cum[2], cum[3], cum[4], y[3], y[4], y[5],
                           y[2]))
        return y

    _last_u = (0.0, 0.0)

    def command(self, u_ctrl, t: float) -> tuple[float, float]:
        """The voltages sent for the controller's ``u_ctrl`` at ``t``."""
        ul, ur = float(u_ctrl[0]), float(u_ctrl[1])
        if not self.active and self.hold_s is None and self.motor_power:
            out = (ul, ur)               # the usual tick: the controller's command as it is
            self._c_now = (ul - ul, ur - ur)
            self._u_prev, self._last_u = self._last_u, out
            return out
        if not self.motor_power:         # nothing reaches the motors: command nothing
            out = (0.0, 0.0)
        elif self.hold_s is not None:
            a = max(0.0, 1.0 - (t - self.hold_s) / HOLD_RAMP_S)
            out = (self._hold_from[0] * a, self._hold_from[1] * a)
        else:
            out = [ul, ur]
            for r in self.active:
                if r.name == "compensate":
                    i = _side(r.location)
                    m = r.estimate
                    if r.finding.get("kind") == "gain":
                        want = out[i] / m            # applied g * u_sent = u_ctrl
                    else:
                        want = out[i] - m            # applied u_sent + m = u_ctrl
                    want = min(max(want, self.lo), self.hi)
                    if not r.started:
                        # The controller's integrators carry the fault until now: hand the
                        # compensation over bumplessly (the caller moves them by ``bump``).
                        r.started = True
                        # This tick sends u_ctrl as before; from the next on the controller's
                        # command c sends c - m (offset) or c / g (gain): moved to the c that
                        # sends u_ctrl (u_ctrl + m, g u_ctrl), the voltage sent has no step
                        b = [0.0, 0.0]
                        b[i] = ((m - 1.0) * out[i] if r.finding.get("kind") == "gain"
                                else -(want - out[i]))
                        self.bump = (b[0], b[1])
                    else:                            # from the next tick on: no step
                        out[i] = want
                elif r.name == "reallocate":
                    i = _side(r.location)
                    out[i] = min(max(out[i] * self._factor(r), self.lo), self.hi)
            out = (out[0], out[1])
        self._c_now = (out[0] - ul, out[1] - ur)
        self._u_prev, self._last_u = self._last_u, out
        return out

    def _context(self) -> int:
        """This tick's manoeuvre context (:data:`analytic_model.evaluation.CONTEXTS`), as the
        onboard diagnosis forms it from the 1 s trailing means of the measured ``u`` and ``r``
        and the voltages commanded. The trailing sums are brought up to date over the ticks
        :meth:`check` noted since they last were (:meth:`_fold_context`)."""
        self._fold_context()
        h, sm = self._ctx_hist, self._ctx_sum
        n = len(h)
        ctx = _TURNING if abs(sm[1] / n) > evaluation.TURN_RATE else _STRAIGHT
        ul, ur = self._last_u
        if abs(ul) <= evaluation.STILL_V and abs(ur) <= evaluation.STILL_V:
            ctx = _STOPPING if abs(sm[0] / n) > evaluation.STOP_SPEED else _STILL
        return ctx

    def _fold_context(self) -> None:
        """The context's trailing sums over the noted ticks' measured ``u`` and ``r`` (NaN read
        as 0), one tick at a time in order: a tick's value added, the one a window before it
        taken off (the same floats as summing them every tick)."""
        pend = self._ctx_pending
        if not pend:
            return
        h, sm, n_max = self._ctx_hist, self._ctx_sum, self._ctx_n
        if len(pend) == 2:          # one tick (a check that reads the context every tick)
            a0, a2 = pend
            pend.clear()
            u0 = float(a0) if a0 == a0 else 0.0
            r0 = float(a2) if a2 == a2 else 0.0
            h.append((u0, r0))
            sm[0] += u0
            sm[1] += r0
            if len(h) > n_max:
                a, b = h.popleft()
                sm[0] -= a
                sm[1] -= b
            return
        s0, s1 = sm
        push, pop = h.append, h.popleft
        for a0, a2 in zip(*[iter(pend)] * 2):
            u0 = float(a0) if a0 == a0 else 0.0
            r0 = float(a2) if a2 == a2 else 0.0
            push((u0, r0))
            s0 += u0
            s1 += r0
            if len(h) > n_max:
                a, b = pop()
                s0 -= a
                s1 -= b
        sm[0], sm[1] = s0, s1
        pend.clear()

    def _decelerating(self, t: float, y, wheel_speed) -> None:
        """The hold's deceleration check (:data:`CUT_WAIT_S`): from the ramp's end on, every
        wheel's encoder mean over the last :data:`CUT_WAIT_S` times the wheel radius must be
        within :data:`analytic_model.evaluation.STOP_SPEED` by ``CUT_WAIT_S`` after it; a
        wheel still turning then (a command that does not reach it) cuts the motor power.
        Without encoders: the measured speed's mean over the same window."""
        t_end = self.hold_s + HOLD_RAMP_S
        if t < t_end - 1e-9:
            return
        h = self._cut_hist
        if wheel_speed is not None and self.params is not None and \
                all(w == w for w in wheel_speed):
            r_w = self.params.wheel_radius_m
            h.append([abs(float(w)) * r_w for w in wheel_speed])
            what = "a wheel"
        else:
            h.append([abs(float(y[0])) if y[0] == y[0] else 0.0])
            what = "the measured speed"
        if t < t_end + CUT_WAIT_S - 1e-9 or len(h) < h.maxlen or \
                len({len(row) for row in h}) != 1:
            return
        n = len(h)
        worst = max(abs(sum(row[j] for row in h)) / n for j in range(len(h[0])))
        if worst > evaluation.STOP_SPEED:
            self._cut(t, f"not decelerating as commanded: {what} at {worst:.3g} m/s "
                         f"{HOLD_RAMP_S + CUT_WAIT_S:g} s into the hold (stop bound "
                         f"{evaluation.STOP_SPEED:g} m/s)")

    def _still(self, wheel_speed, ctx: int) -> bool:
        """Is the rover still? Every wheel's encoder speed, 1 s trailing mean, times the wheel
        radius within :data:`analytic_model.evaluation.STOP_SPEED` (the detector's "stopping"
        bound): the encoders, not the speed sensor, which may be the faulty channel (an offset
        on ``u`` reads as motion on a stopped rover). Without encoders or parameters: the
        detector's "still" context (the measured speed's 1 s mean within the bound)."""
        if wheel_speed is None or self.params is None or \
                any(w != w for w in wheel_speed):
            return ctx == evaluation.CONTEXTS.index("still")
        h = self._w_hist
        h.append([float(w) for w in wheel_speed])
        if len(h) > self._ctx_n:
            h.pop(0)
        if len(h) < self._ctx_n:
            return False
        n = len(h)
        r_w = self.params.wheel_radius_m
        return all(abs(sum(row[j] for row in h) / n) * r_w <= evaluation.STOP_SPEED
                   for j in range(4))

    def _check_values(self, r: Response, t, y, r_y, step_row, c_prev, ctx, current,
                      wheel_speed) -> dict[str, tuple[float, float]] | None:
        """What ``r``'s check reads at this tick: residual name -> (value, the bound its window
        mean must stay within); None where nothing can be read at this tick."""
        if r.name == "compensate":
            if step_row is None:
                return None
            i = _side(r.location)
            n = f"r_u.{('left', 'right')[i]}"
            return {n: (step_row[i] + c_prev[i], evaluation.TARGET_SHIFT[n])}
        if r.name == "correct":
            ch = CHANNELS.index(r.location.split(".", 1)[1])
            if r_y[ch] != r_y[ch]:
                return None
            yhat = float(y[ch]) - r_y[ch]
            yc = (float(y[ch]) / r.estimate if r.finding.get("kind") == "gain"
                  else float(y[ch]) - r.estimate)
            z = yc - yhat
            if ch == 5:                      # a heading difference, wrapped
                z = (z + math.pi) % (2.0 * math.pi) - math.pi
            n = f"r_y.{CHANNELS[ch]}"
            return {n: (z, evaluation.TARGET_SHIFT[n])}
        if r.name == "reallocate":
            if self.params is None or self.sense is None or current is None \
                    or wheel_speed is None:
                return None
            p = self.params
            emf, res = p.motor_ke_v_s_per_rad * p.gear_ratio, p.motor_resistance_ohm
            named = ("fl", "fr", "rl", "rr").index(r.location.split(".", 1)[1])
            open_ = r.finding.get("kind") == "open"
            g = 1.0 if open_ else min(max(float(r.estimate or 0.0), 0.0), 1.0)
            out = {}
            for j, w in enumerate(("fl", "fr", "rl", "rr")):
                if current[j] != current[j] or wheel_speed[j] != wheel_speed[j]:
                    return None
                v = self._u_prev[0 if w in ("fl", "rl") else 1]
                slack = 0.0
                if j == named:
                    ihat = 0.0 if open_ else (v - g * emf * float(wheel_speed[j])) / res
                    # the gain's own error: the finding is right within SIZE_TOL_REL of g, and
                    # g multiplies the back EMF (an estimate 0.1 % off is 0.035 A at 20 rad/s)
                    # (an open motor has no size: its current is 0 A exactly)
                    if not open_:
                        slack = SIZE_TOL_REL * g * emf * abs(float(wheel_speed[j])) / res
                else:
                    ihat = (v - emf * float(wheel_speed[j])) / res
                b = current_bound(p, self.sense, self.dt, ihat) + slack
                # the residual in units of this tick's bound: the window mean within 1
                out[f"r_i.{w}"] = ((float(current[j]) - ihat) / b, 1.0)
            return out
        if r.name == "exclude":
            out = {}
            for n in r._independent:
                ch = CHANNELS.index(n.split(".", 1)[1])
                v = r_y[ch]
                if v != v:
                    continue
                # within the isolation level of the context's centre, or within the target
                # shift (the smallest shift the detector is designed to see, the other checks'
                # bound), whichever is wider: a fast manoeuvre's model mismatch (a turn the
                # response itself starts) can pass a few turning spreads and stay far under a
                # fault
                centre, bound = 0.0, evaluation.TARGET_SHIFT[n]
                if self.norm is not None:
                    centre = self.norm.mean[n][ctx]
                    bound = max(bound, evaluation.ISOLATION_Z * self.norm.spread[n][ctx])
                # the deviation in units of this tick's bound: the window mean within 1
                out[n] = ((float(v) - centre) / bound, 1.0)
            return out
        return None

    def _window(self, n: str, acc: list, held, t: float, r: Response) -> list | None:
        """The ``(tick, value)`` entries of ``acc`` the check of residual ``n``
        judges: the last window's ticks where the detector judges it (:data:`CHECK_WAIT_S`),
        or None while it waits for more of them. ``held(k)``: whether the detector held tick
        ``k`` (None: not known yet); None: nothing is held (every tick judged)."""
        if held is None or n not in evaluation.HELD_RESIDUALS:
            return acc[-self._n_win:]
        # an input residual's row is its step's: the tick before (row k - 1 known at k)
        lag = 1 if n.startswith("r_u.") else 0
        flags = [held(e[0] - lag) for e in acc]
        if any(f is None for f in flags[-self._n_win:]):
            return None                     # the frame holding them is not advanced yet
        judged = [e for e, f in zip(acc, flags) if f is False]
        if len(judged) >= self._n_win:
            return judged[-self._n_win:]
        if t < r.start_s + CHECK_S + CHECK_WAIT_S:
            return None
        return judged or acc[-self._n_win:]

    def check(self, t: float, y, r_y, step_row, current=None, wheel_speed=None,
              held=None) -> None:
        """Judge the active responses on this tick's residuals (``r_y`` of tick ``t``,
        ``step_row`` = the input residuals of the step before it, as
        :meth:`analytic_model.onboard.OnboardFDI.latest` gives them; ``current`` and
        ``wheel_speed`` the tick's motor currents and encoder speeds, ``fl fr rl rr``): revert
        and hold where a residual the response should bring back is not back
        :data:`CHECK_S` after the response (module docstring: what "back" is), the held
        residuals on the detector's judged clock (``held(k)``: whether the detector held tick
        ``k``, None while unknown, :meth:`analytic_model.onboard.OnboardDiagnosis.held_at`;
        omitted: every tick judged; :data:`CHECK_WAIT_S`)."""
        c_prev, self._last_c = self._last_c, self._c_now
        pend = self._ctx_pending
        pend += (y[0], y[2])           # flat: the speed and yaw rate of each tick
        if self.hold_s is None and not self.active:
            # nothing to judge (the usual tick): the context is formed when a check reads it
            if len(pend) >= 2 * _FOLD_TICKS:
                self._fold_context()
            return
        ctx = self._context()
        if self.hold_s is not None:          # a hold is final: nothing left to revert to
            # The safe stop: the command at 0 V and the rover still (:meth:`_still`). A
            # command at 0 V is not a stop by itself: a stuck input keeps driving the rover,
            # until the power is cut (below).
            still = self._still(wheel_speed, ctx)
            if self.motor_power:
                self._decelerating(t, y, wheel_speed)
            if self.safe_stop_s is None and self._last_u == (0.0, 0.0) and still:
                self.safe_stop_s = float(t)
            return
        win = _CHECK_WIN
        for r in list(self.active):
            if r.checked or r.name not in CHECKED:
                continue
            if r.name == "exclude" and not hasattr(r, "_independent"):
                r._independent = independent_residuals(r.location)
            if r.name == "exclude" and (not r._independent
                                        or r.finding.get("kind") == "dropout"):
                # nothing that does not read the channel; or a dropout, whose finding is the
                # missing data itself (no other channel to blame: nothing to check)
                r.checked = True
                continue
            if t > r.start_s + CHECK_S - win:
                vals = self._check_values(r, t, y, r_y, step_row, c_prev, ctx, current,
                                          wheel_speed)
                k = int(round(t / self.dt))
                for n, (z, bound) in (vals or {}).items():
                    if z == z:
                        r._acc.setdefault(n, ([], bound))[0].append((k, z))
            if t >= r.start_s + CHECK_S:
                windows = {n: self._window(n, acc, held, t, r)
                           for n, (acc, _) in r._acc.items()}
                if any(w is None for w in windows.values()):
                    continue                # a held residual waits for its judged ticks
                r.checked = True
                bad = []
                for n, (acc, bound) in r._acc.items():
                    mean = sum(e[1] for e in windows[n]) / len(windows[n])
                    if not abs(mean) <= bound:
                        bad.append((n, mean, bound))
                if not r._acc and r.name in ("compensate", "correct"):
                    bad.append(("the compensated residual", math.nan, math.nan))
                if bad and r.name == "correct" and r.finding.get("kind") == "unknown" and \
                        r.location in POSE_LOCATIONS and \
                        not any(a.name == "exclude" for a in self.active):
                    # The kind was not told (offset, gain or stuck): a correction by a constant
                    # that does not bring the residual back says it was no offset; the finding
                    # still names the channel, so it is excluded instead (checked in its turn)
                    self.active.remove(r)
                    what = "; ".join(f"{n} mean {m:.3g} not within {b:.3g}" for n, m, b in bad)
                    x = Response("exclude", dict(r.finding), float(t))
                    self._start_exclusion(x, t)
                    self.active.append(x)
                    rec = x.record()
                    rec["why"] = (f"correct {r.location} reverted: {what} {t - r.start_s:.3g} s after "
                                  "the response; kind unknown: the channel excluded instead")
                    rec["reverted"] = r.record()
                    self.responses.append(rec)
                    continue
                if bad:
                    self.active.remove(r)
                    if r.name == "exclude":
                        self._excluded.pop(CHANNELS.index(r.location.split(".", 1)[1]), None)
                    what = "; ".join(f"{n} mean {m:.3g} not within {b:.3g}" for n, m, b in bad)
                    if r.name in ("exclude", "reallocate"):   # in units of the bound
                        what = what.replace(" not within 1", " bounds, not within 1")
                    n0 = len(self.responses)
                    self._enter_hold(t, f"{r.name} {r.location} reverted: {what} "
                                        f"{t - r.start_s:.3g} s after the response", reverted=r)
                    self.responses[n0]["reverted"] = r.record()
