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
  :data:`DRIFT_RATE` x time since the last good value; past :data:`ERROR_BUDGET` the rover holds.
- ``reallocate`` (one motor open or weak): that side's voltage raised by the torque it lost,
  within the limits, and the speed lowered by the same factor so the raised side keeps the
  headroom the heading loop had.
- ``hold`` (not isolated, several candidates, unknown): the command ramped to 0 V over
  :data:`HOLD_RAMP_S` and kept there: a safe stop.

Checked: ``compensate`` and ``correct`` are judged :data:`CHECK_S` after they start on the
*compensated* residual (the corrected signal minus the onboard model's estimate of it, mean
over the detector's window); if it is not back within the detector's target shift, the
response is reverted and the rover holds. After an input compensation the model is fed the
command it sent, so ``r_u = u_hat - u_sent`` still measures the fault; the compensated residual
is ``u_hat - u_ctrl = r_u + (u_sent - u_ctrl)``: zero when the compensation cancels the fault.

This module never imports mujoco.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from . import evaluation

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

#: When a compensation or correction is judged, s after it starts: the detector's trailing
#: window (1 s for the input and velocity residuals) plus its isolation persistence (0.5 s):
#: the time the detector itself needs to see a residual settle.
CHECK_S = max(evaluation.WINDOW_S.values()) + evaluation.PERSISTENCE_S
#: Hold: the command ramps from its last value to 0 V over this long, s. One control-loop
#: time constant of the speed loop's PI (kp 4 V/(m/s) on a ~1 m/s rover: ~1 s): braking by the
#: motors' back EMF without a step, well inside the issue's 5 s safe-stop bound.
HOLD_RAMP_S = 1.0
#: Drift rate of each channel's onboard estimate while excluded (unit/s), from the sensors'
#: data sheets (mujoco_rover/sensors.py "datasheet figures"): position dead-reckoned from the
#: fused velocity, whose accuracy is 0.05 m/s (u-blox ZED-F9R), taken as a worst-case bias:
#: 0.05 m/s of position error a second; heading integrated from the gyro, whose bias stability
#: is 2 deg/h (Bosch BMI088) = 9.7e-6 rad/s. The velocities come from the onboard model, which
#: integrates no error (its velocity states are stable): no drift, no budget.
DRIFT_RATE: dict[str, float] = {"x": 0.05, "y": 0.05, "psi": math.radians(2.0) / 3600.0,
                                "u": 0.0, "v": 0.0, "r": 0.0}
#: The error each estimate may reach before the rover holds: the guidance's circle of
#: acceptance for position (a larger error can make the rover miss a waypoint; the default
#: 1.0 m is passed in from the guidance settings) and the detector's heading target shift
#: (0.05 rad: the smallest heading error it treats as a fault).
ERROR_BUDGET: dict[str, float] = {"x": 1.0, "y": 1.0,
                                  "psi": evaluation.TARGET_SHIFT["r_y.psi"],
                                  "u": math.inf, "v": math.inf, "r": math.inf}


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
    #: The trailing compensated residual the check reads (sum and count over the window).
    _acc: list = field(default_factory=list)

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
    """

    def __init__(self, dt: float, u_limits, acceptance_radius_m: float = 1.0,
                 cruise_voltage_v: float | None = None, heading_margin_v: float = 0.0):
        self.cruise_v, self.margin_v = cruise_voltage_v, float(heading_margin_v)
        self.dt = float(dt)
        self.lo, self.hi = (float(v) for v in u_limits)
        self.budget = dict(ERROR_BUDGET, x=float(acceptance_radius_m),
                           y=float(acceptance_radius_m))
        self.active: list[Response] = []
        self.responses: list[dict] = []   #: diagnosis.json ``responses``
        self.hold_s: float | None = None
        self.safe_stop_s: float | None = None   #: when the hold's command reached 0 V
        self._hold_from = (0.0, 0.0)
        self._excluded: dict[int, float] = {}    # channel -> time of its last good value
        self._est = [0.0] * 6                    # the onboard estimate of the state
        self._good = [0.0] * 6                   # last measurement used (corrected)
        self._started = False
        self._last_c = (0.0, 0.0)                # u_sent - u_ctrl of the previous tick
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
    def mode_code(self) -> int:
        return MODE_CODES[self.mode]

    @property
    def speed_scale(self) -> float:
        """The factor on the guidance's desired speed: with a reallocation by ``f``, the
        largest that keeps the raised side's cruise voltage ``f x cruise`` under the limit by
        the heading margin: ``(V_max - margin) / (f x cruise)``, at most 1 (``1 / f`` without
        the cruise voltage)."""
        s = 1.0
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
    def observe(self, events: list[dict], t: float) -> list[dict]:
        """React to the onboard diagnosis's events of tick ``t``; returns the new responses'
        records (also appended to :attr:`responses`)."""
        new = []
        for e in events:
            if e.get("event") == "finding":
                name = response_for(e)
            elif e.get("event") == "not_isolated":
                name = DEFAULT_RESPONSE
            else:
                continue
            finding = {k: v for k, v in e.items() if k not in ("event", "t_s")}
            if e.get("event") == "not_isolated":
                finding = {"location": None, "kind": "not_isolated",
                           "candidates": e.get("candidates")}
            est = finding.get("magnitude")
            r = Response(name, finding, float(t), None if est is None else float(est))
            if name == "hold":
                self._enter_hold(t)
            else:
                if name == "exclude":
                    ch = CHANNELS.index(r.location.split(".", 1)[1])
                    # the last good value: the fault's onset as the diagnosis estimates it
                    self._excluded[ch] = float(finding.get("onset_s") or t)
                self.active.append(r)
            rec = r.record()
            self.responses.append(rec)
            new.append(rec)
        return new

    def _enter_hold(self, t: float, why: str | None = None) -> None:
        if self.hold_s is None:
            self.hold_s = float(t)
            self._hold_from = self._last_u
        if why is not None:
            rec = {"t_s": round(float(t), 6), "response": "hold", "finding": None,
                   "estimate": None, "why": why}
            self.responses.append(rec)

    # ------------------------------------------------------------------ the loop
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
        y = [float(v) for v in y]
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
        # The dead reckoning runs always (cheap), from the values used last tick.
        e, dt = self._est, self.dt
        u, v, rr, psi = self._good[0], self._good[1], self._good[2], self._good[5]
        c, s = math.cos(psi), math.sin(psi)
        e[3] += dt * (u * c - v * s)
        e[4] += dt * (u * s + v * c)
        e[5] += dt * rr
        if model_velocity is not None:
            e[0], e[1], e[2] = (float(v) for v in model_velocity)
        for ch in range(6):
            if ch in self._excluded:
                y[ch] = e[ch]
                err = DRIFT_RATE[CHANNELS[ch]] * (t - self._excluded[ch])
                if err > self.budget[CHANNELS[ch]] and self.hold_s is None:
                    self._enter_hold(t, f"sensor.{CHANNELS[ch]} estimate past its error "
                                        f"budget ({err:.3g} > {self.budget[CHANNELS[ch]]:.3g})")
            else:
                e[ch] = y[ch]
        self._good = y
        return y

    _last_u = (0.0, 0.0)

    def command(self, u_ctrl, t: float) -> tuple[float, float]:
        """The voltages sent for the controller's ``u_ctrl`` at ``t``."""
        ul, ur = float(u_ctrl[0]), float(u_ctrl[1])
        if self.hold_s is not None:
            a = max(0.0, 1.0 - (t - self.hold_s) / HOLD_RAMP_S)
            if a == 0.0 and self.safe_stop_s is None:
                self.safe_stop_s = float(t)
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
                        b = [0.0, 0.0]
                        b[i] = -(want - out[i])
                        self.bump = (b[0], b[1])
                    else:                            # from the next tick on: no step
                        out[i] = want
                elif r.name == "reallocate":
                    i = _side(r.location)
                    out[i] = min(max(out[i] * self._factor(r), self.lo), self.hi)
            out = (out[0], out[1])
        self._c_now = (out[0] - ul, out[1] - ur)
        self._last_u = out
        return out

    def check(self, t: float, y, r_y, step_row) -> None:
        """Judge the compensations and corrections on this tick's residuals (``r_y`` of tick
        ``t``, ``step_row`` = the input residuals of the step before it, as
        :meth:`analytic_model.onboard.OnboardFDI.latest` gives them); revert and hold where
        the compensated residual is not back within the target shift :data:`CHECK_S` after
        the response."""
        c_prev, self._last_c = self._last_c, getattr(self, "_c_now", (0.0, 0.0))
        for r in list(self.active):
            if r.checked or r.name not in ("compensate", "correct"):
                continue
            if r.name == "compensate":
                if step_row is None:
                    continue
                i = _side(r.location)
                z = step_row[i] + c_prev[i]       # u_hat - u_ctrl of the step before
                shift = evaluation.TARGET_SHIFT[f"r_u.{('left', 'right')[i]}"]
            else:
                ch = CHANNELS.index(r.location.split(".", 1)[1])
                if r_y[ch] != r_y[ch]:
                    continue
                yhat = float(y[ch]) - r_y[ch]
                yc = (float(y[ch]) / r.estimate if r.finding.get("kind") == "gain"
                      else float(y[ch]) - r.estimate)
                z = yc - yhat
                if ch == 5:                      # a heading difference, wrapped
                    z = (z + math.pi) % (2.0 * math.pi) - math.pi
                shift = evaluation.TARGET_SHIFT[f"r_y.{CHANNELS[ch]}"]
            if z == z and t > r.start_s + CHECK_S - max(evaluation.WINDOW_S.values()):
                r._acc.append(z)
                if len(r._acc) > self._n_win:
                    r._acc.pop(0)
            if t >= r.start_s + CHECK_S:
                mean = sum(r._acc) / len(r._acc) if r._acc else math.nan
                r.checked = True
                if not abs(mean) <= shift:
                    self.active.remove(r)
                    self._enter_hold(t, f"{r.name} {r.location} reverted: the compensated "
                                        f"residual's mean {mean:.3g} is not within {shift:g} "
                                        f"{CHECK_S:g} s after the response")
                    self.responses[-1]["reverted"] = r.record()
