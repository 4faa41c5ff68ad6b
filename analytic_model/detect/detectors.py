"""The detector interface and the three built-in detectors: ``forward``, ``inverse``, ``combined``.

The interface
-------------
A detector is any callable::

    detect(columns, t, thresholds, *, extra=None) -> dict

``columns`` maps the residual names ``r_u.left, r_u.right, r_y.u, r_y.v, r_y.r, r_y.x, r_y.y,
r_y.psi`` to per-tick arrays (``r_u.*`` may end with NaN: the last tick has no estimate yet),
``t`` holds the tick times (s), ``thresholds`` maps residual names to thresholds (the shipped
calibration's unless the caller says otherwise), ``extra`` may hold the GENISA flags
``genisa.yaw_stuck`` and ``genisa.converged`` (per tick, 1/0). It returns the detector part of
``diagnosis.json`` (:data:`DETECTOR_KEYS`): ``alarm`` ({raised, first_s}), ``diagnosis`` (a list
of {location, magnitude, onset_s, detected_s, residual}), ``signature``, ``isolation``
({isolated, candidates}; the built-ins add ``pairs``, ``single_fault_within_s`` and
``later``: "Several faults" below) and ``residuals`` (per residual it reads: {threshold,
window_s, fired_s}). A detector reads nothing else, so a campaign can score it from stored
residuals without re-simulating the plant.

A detector may have a training step, ``fit(runs) -> detector`` on fault-free runs
(:class:`analytic_model.detect.datadriven.TrainingRun`); the data-driven ``pca`` and
``isolation-forest`` (:mod:`analytic_model.detect.datadriven`) have one, and ``campaign
--train CAMPAIGN_DIR`` trains them on another campaign's fault-free runs.

The built-ins share the evaluation of :mod:`analytic_model.evaluation` (trailing means, 0.5 s
persistence, 5 s warm-up, the 3 s isolation window, change-point onset and mean size) and differ
in the residuals they read and in the signature table:

``combined`` (all eight residuals)
    Today's detector, :func:`analytic_model.evaluation.evaluate` unchanged; ``mujoco-rover run``
    writes its verdict into ``diagnosis.json``.

``forward`` (the output residuals ``r_y`` only: the paper's parallel-model method)
    Sensor faults isolate as in ``combined``: a velocity residual with a pose residual is the
    velocity sensor (its dead-reckoned pose ramps), a settled pose residual alone is that pose
    sensor. An input fault is seen through the velocities only (the drift-bounded pose listens
    to the velocity sensors, which see the real motion, so the pose residuals stay quiet), and
    the velocity residuals carry its side: the model and the rover get the same commanded
    voltages, so ``r_y`` is the response of the velocities to the fault alone, and a fault
    ``f`` on one side moves the surge by ``+f`` (``u_dot = volt_surge (V_L + V_R) - ...``) and
    the yaw rate by ``-f`` on the left, ``+f`` on the right (``r_dot = volt_yaw (V_R - V_L) -
    ...``). So ``r_y.u`` and ``r_y.r`` together, no pose residual: ``input.left`` if their
    signs differ, ``input.right`` if they agree, sized from ``r_y.u`` through the calibrated
    model's steady surge gain ``volt_surge / surge_drag`` (m/s per V; it ignores Coulomb
    friction and the traction limit, so the size is approximate). A velocity sensor fault moves
    its own velocity residual only (measured: ``sensor.u`` fires ``r_y.u`` and ``r_y.x``,
    ``sensor.r`` fires ``r_y.r`` and ``r_y.psi``; ``input.*=+-1`` fires ``r_y.u`` and ``r_y.r``,
    never a pose residual, on the serpentine at 30 and 47 s). One velocity residual alone is not
    isolated: candidates the inputs and that sensor.

``inverse`` (the input residuals ``r_u`` only: GENISA)
    One input residual is that input (``input.<side>``). Both together are a velocity sensor:
    GENISA starts each step from the measured velocities, so a speed bias ``b`` shifts the
    back-EMF and drag it assumes on both sides alike (common mode: ``sensor.u``, sized from
    ``r_u.left`` through ``surge_drag / (2 volt_surge)`` V per m/s) and a yaw-rate bias shifts
    them in opposite senses (differential mode: ``sensor.r``, sized from ``r_u.right`` through
    ``yaw_drag / (2 volt_yaw)`` V per rad/s); measured: ``sensor.u=+-0.2`` gives both at 1.4-1.7
    times their thresholds with one sign, ``sensor.r=+-0.2`` both with opposite signs, an input
    fault its own side only (the other under 0.11 of its threshold). GENISA is driven by
    accelerations, not positions: the pose sensors (``sensor.x, y, psi``) and the sway sensor
    (``sensor.v``, which moves no input residual) are invisible to it.

Several faults
--------------
The built-ins assume one fault within the isolation window (3 s): the residuals that fire
within it of the first alarm form one signature. After an isolated finding they keep
watching the residuals that every row of its location holds at ``0``
(:meth:`analytic_model.signatures.Table.insensitive`: the pose residuals after an input fault,
the velocity residuals after a pose-sensor fault; nothing after a velocity-sensor bias, nor
after a finding of kind ``stuck`` or ``dropout``, after which the rover steers blind in that
channel and its departure from normal driving reaches every residual), from the end of its
isolation on, with the detector restricted to them (an input fault there is read as the
forward detector reads it, from ``r_y.u`` and ``r_y.r``). A later alarm is isolated against
the table restricted to the watched residuals; its finding joins ``diagnosis`` (in order of
onset) and narrows the watch again (with the built-in table nothing is left after a second
finding).
``isolation.later`` lists every later alarm (``alarm_s``, ``watched``, ``signature``,
``isolated``, ``candidates``, ``pairs``), ``isolation.single_fault_within_s`` the window. Where
no single location fits a signature, ``isolation.pairs`` lists the pairs of locations that
together explain it (:func:`analytic_model.signatures.pairs`).
"""

from __future__ import annotations

import dataclasses
import importlib
import math
from dataclasses import dataclass
from typing import Callable, Mapping, Protocol, Sequence

import numpy as np

from .. import evaluation, signatures
from . import motors
from ..evaluation import (INPUT_RESIDUALS, LOCATION_RESIDUAL, POSE_RESIDUALS, RESIDUALS,
                          VELOCITY_RESIDUALS, WINDOW_S)

#: The keys of a detector's result, in the order ``diagnosis.json`` holds them.
DETECTOR_KEYS: tuple[str, ...] = ("alarm", "diagnosis", "signature", "isolation", "residuals")

OUTPUT_RESIDUALS: tuple[str, ...] = VELOCITY_RESIDUALS + POSE_RESIDUALS


class Detector(Protocol):
    """What the campaign needs of a detector (module docstring)."""

    def __call__(self, columns: Mapping[str, np.ndarray], t: np.ndarray,
                 thresholds: Mapping[str, float], *,
                 extra: Mapping[str, np.ndarray] | None = None) -> dict: ...


class DetectorError(ValueError):
    """A detector cannot be loaded (one line for the user)."""


def json_time(v: float | None) -> float | None:
    """A tick time for JSON: ``k * dt`` carries rounding (30.970000000000002); ticks are whole
    milliseconds or coarser, so nine decimals keep every digit that means something."""
    return None if v is None or not math.isfinite(v) else round(float(v), 9)


def _coefficients():
    from ..calibration import default_params
    return default_params().coefficients     # cached per calibration file


def _forward_gains() -> dict[str, float]:
    """m/s of ``r_y.u`` per V of input fault (the model's steady surge gain, one side)."""
    k = _coefficients()
    g = k.volt_surge / k.surge_drag
    return {"input.left": g, "input.right": g}


def _inverse_gains() -> dict[str, float]:
    """V of ``r_u`` per unit of velocity-sensor bias (module docstring)."""
    k = _coefficients()
    return {"sensor.u": k.surge_drag / (2.0 * k.volt_surge),
            "sensor.r": k.yaw_drag / (2.0 * k.volt_yaw)}


def _envelope(extra: Mapping | None) -> dict[str, float]:
    """The onboard model's top speed and yaw rate at the voltage limit ``V`` (both sides at
    ``+-V``: the steady state of the calibrated surge and yaw equations, ``volt_surge 2V /
    surge_drag`` and ``volt_yaw 2V / yaw_drag``; :func:`analytic_model.evaluation._implausible`).
    ``V`` is ``extra[VOLTAGE_LIMIT_KEY]``, 12 V where absent."""
    k = _coefficients()
    v = float((extra or {}).get(evaluation.VOLTAGE_LIMIT_KEY, 12.0))
    return {"u_max": k.volt_surge * 2 * v / k.surge_drag, "r_max": k.volt_yaw * 2 * v / k.yaw_drag}


def _isolate_with(monitored: Sequence[str]) -> Callable:
    """The ``isolate=`` hook of a detector reading ``monitored``: the fault signature table
    restricted to those residuals (:meth:`analytic_model.signatures.Table.restrict`)."""
    table = signatures.TABLE.restrict(monitored)

    def isolate(sig, rel, s, k, dt, thresholds, columns=None):
        m = signatures.match(table, signatures.observe(sig, rel, s, k, dt, thresholds))
        return m.location, list(m.candidates), m.kind

    return isolate


#: The forward detector's isolation (module docstring): the table without ``r_u``.
_isolate_forward = _isolate_with(VELOCITY_RESIDUALS + POSE_RESIDUALS)
#: The inverse detector's isolation (module docstring): the table with ``r_u`` only.
_isolate_inverse = _isolate_with(INPUT_RESIDUALS)


#: A finding of these kinds ends the watch for later faults (:meth:`ResidualDetector.evaluate`).
BLIND_KINDS: tuple[str, ...] = ("dropout", "stuck")


def next_watch(cur: evaluation.Evaluation, t_end: float) -> tuple[tuple[str, ...], float] | None:
    """What the watch for a later fault reads after the evaluation ``cur`` (module docstring,
    "Several faults"): the residuals its last finding's row holds at 0 that are not in its
    signature, from the end of its isolation on; None where there is no watch (no finding, a
    finding that leaves the rover blind, nothing left to watch, or a log ending first)."""
    if not cur.findings or cur.findings[-1].kind in BLIND_KINDS or cur.blind:
        return None
    f = cur.findings[-1]
    table = signatures.TABLE.restrict(cur.watched)
    watched = tuple(n for n in table.insensitive(f.location) if n not in cur.signature)
    if not watched or cur.isolated_s is None or cur.isolated_s >= t_end:
        return None
    return watched, cur.isolated_s


def _restricted(watched: Sequence[str]) -> dict:
    """How a detector reading only ``watched`` times and sizes an input fault: as the
    ``forward`` detector does (from ``r_y.u`` through its gains) without the input residuals,
    from ``r_u`` with them."""
    if any(n in INPUT_RESIDUALS for n in watched):
        return {}
    return {"location_residual": forward.location_residual, "size_gain": forward.size_gain()}


def _normalisation(extra: Mapping | None):
    """The shipped normalisation for ``extra["noise"]`` (default ``"none"``)."""
    from ..calibration import detector_design
    return detector_design(str((extra or {}).get("noise", "none")))[1]


def alarm_envelopes(columns: Mapping[str, np.ndarray], t: np.ndarray,
                    names: Sequence[str] = RESIDUALS, *, extra: Mapping | None = None,
                    normalisation: evaluation.Normalisation | None = None
                    ) -> dict[str, np.ndarray]:
    """Per residual, the running maximum of its CUSUM statistic (the built-ins' alarm logic:
    :func:`analytic_model.evaluation.cusum_envelopes`); the normalisation defaults to the shipped
    one of ``extra["noise"]``."""
    norm = normalisation if normalisation is not None else _normalisation(extra)
    return evaluation.cusum_envelopes(columns, t, norm, extra, names)


#: The firing time a residual's ``level`` is quoted for, s (:func:`level`).
LEVEL_TIME_S = 1.0


def level(name: str, threshold: float, extra: Mapping | None = None, dt: float = 0.01) -> float:
    """The smoothed-residual level, in the residual's unit, that fires ``name`` within
    :data:`LEVEL_TIME_S` on a straight stretch: a constant shift ``|mean| + spread (drift +
    threshold / ticks)`` of the preset's normalisation. For people sizing faults; the
    detector decides on the CUSUM, not on this level, and the figures draw the CUSUM
    (:meth:`ResidualDetector.statistics`)."""
    norm = _normalisation(extra)
    i = evaluation.CONTEXTS.index("straight")
    spread = norm.spread[name][i]
    drift = float(norm.drift(name, np.array([i]))[0])
    ticks = LEVEL_TIME_S / dt
    return round(abs(norm.mean[name][i]) + spread * (drift + float(threshold) / ticks), 12)


@dataclass(frozen=True)
class Stage:
    """One watch of a built-in detector (:meth:`ResidualDetector.statistics`): the first from
    the warm-up, or a later fault's after a finding (``isolation.later`` of diagnosis.json).

    Attributes
    ----------
    start_s : float
        Its first tested tick, s.
    alarm_s : float or None
        Its alarm (the first residual to fire, or a channel declared stopped), s.
    watched : tuple of str
        The residuals it read.
    statistics : dict of str -> Statistic
        Per watched residual, the CUSUM statistic it tested and its threshold; its
        ``fired_s`` is ``residuals.<name>.fired_s`` of diagnosis.json for the first stage.
    missing : dict of str -> Statistic
        Per residual that went missing, how long, against the dropout persistence.
    """

    start_s: float
    alarm_s: float | None
    watched: tuple[str, ...]
    statistics: dict
    missing: dict


@dataclass(frozen=True)
class ResidualDetector:
    """A built-in detector: :func:`analytic_model.evaluation.evaluate` over ``monitored``.

    Attributes
    ----------
    name : str
    monitored : tuple of str
        The residuals it reads; the others are ignored.
    isolate : callable or None
        The isolation (None: the fault signature table restricted to ``monitored``,
        :mod:`analytic_model.signatures`).
    location_residual : mapping of location -> residual
        What each isolated location is timed and sized from.
    size_gain : callable or None
        Returns the residual units per unit of fault for locations sized across domains.
    wheel_evidence : bool
        Refine the isolation with the wheel encoders (``extra["y.w_*"]``).
    """

    name: str
    monitored: tuple[str, ...]
    isolate: Callable | None = None
    location_residual: Mapping[str, str] = None  # type: ignore[assignment]
    size_gain: Callable[[], Mapping[str, float]] | None = None
    #: refine with the wheel encoders (:mod:`analytic_model.wheels`) and, with noisy sensors,
    #: the kinds the residuals' per-tick noise tells (``combined`` only)
    wheel_evidence: bool = False

    def evaluate(self, columns: Mapping[str, np.ndarray], t: np.ndarray,
                 thresholds: Mapping[str, float], *,
                 extra: Mapping[str, np.ndarray] | None = None) -> evaluation.Evaluation:
        """The :class:`~analytic_model.evaluation.Evaluation` behind :meth:`__call__`."""
        extra = extra or {}
        kw = {}
        if self.monitored != RESIDUALS:
            kw["monitored"] = self.monitored
        if self.isolate is not None:
            kw["isolate"] = self.isolate
        if self.location_residual is not None:
            kw["location_residual"] = self.location_residual
        if self.size_gain is not None:
            kw["size_gain"] = self.size_gain()
        # The motor currents' verdict (combined only), taken first: until its alarm their test
        # has cleared both input sides, which the direction test of the residuals' verdict then
        # does not weigh (evaluation._unexplained; causal: the alarm is a block's end, and a
        # verdict decided before it read no current after it).
        currents = motors.verdict_of(extra, t) if self.wheel_evidence else None
        cleared = None if currents is None else \
            (math.inf if currents.alarm_s is None else float(currents.alarm_s))
        common = dict(yaw_stuck=extra.get("genisa.yaw_stuck"), normalisation=_normalisation(extra),
                      envelope=_envelope(extra),
                      extra=extra, wheel_evidence=self.wheel_evidence,
                      sensor_noise=(str(extra.get("noise", "none"))
                                    if self.wheel_evidence else None),
                      inputs_cleared_s=cleared)
        ev = evaluation.evaluate(columns, t, thresholds, **common, **kw)
        # Later faults (module docstring, "Several faults"): after an isolated finding, the
        # residuals its location's rows hold at 0 are watched from the end of its isolation on,
        # by the detector restricted to them; each later finding narrows the watch again. Not
        # after a sensor that stopped or repeats: the rover then steers blind in that channel,
        # and its departure from normal driving reaches every residual (measured: a stuck
        # heading on the lawnmower, default sensors, voltages at their limit on 32 % of the
        # steps, r_y.u and r_y.r fired 11 s later and read as input.left).
        cur = ev
        while True:
            watch = next_watch(cur, float(t[-1]))
            if watch is None:
                break
            watched, start_s = watch
            nxt = evaluation.evaluate(columns, t, thresholds, monitored=watched,
                                      start_s=start_s, **common, **_restricted(watched))
            if not nxt.alarm:
                break
            # A later verdict rests on the earlier one (what it watches, from when): it is
            # decided no earlier than that was.
            nxt.decided_s = max(nxt.decided_s, cur.decided_s)
            nxt.findings = [dataclasses.replace(x, decided_s=max(x.decided_s, cur.decided_s))
                            for x in nxt.findings]
            ev.later.append(nxt)
            ev.findings.extend(nxt.findings)
            cur = nxt
        # No silent failures: a channel that stops reporting after an earlier finding, outside
        # the residuals the watch kept, is a finding too, decided once its persistence passed.
        if ev.alarm:
            dt = float(t[1] - t[0])
            have = {f.location for f in ev.findings if f.kind == "dropout"}
            for n, k_stop, k_drop in evaluation.dropouts(
                    columns, self.monitored, int(round(evaluation.WARMUP_S / dt)), dt):
                loc = "sensor." + n.split(".")[1]
                if n in INPUT_RESIDUALS or loc in have:
                    continue
                ev.findings.append(evaluation.Finding(loc, float(t[k_stop]), None,
                                                      float(t[k_drop]), n, "dropout",
                                                      decided_s=float(t[k_drop])))
        if self.wheel_evidence:     # the drivetrain's faults, from the model's current law
            motors.refine(ev, extra, t, verdict=currents)
        ev.findings.sort(key=lambda x: x.onset_s)
        return ev

    def statistics(self, columns: Mapping[str, np.ndarray], t: np.ndarray,
                   thresholds: Mapping[str, float], *,
                   extra: Mapping[str, np.ndarray] | None = None) -> list["Stage"]:
        """What the detector tested, stage by stage (:class:`Stage`): first the watch from
        the warm-up over every residual it reads, then each later alarm's watch ("Several
        faults"), each with, per residual, the statistic it compared with its threshold
        (:class:`analytic_model.evaluation.Statistic`): the arrays the verdict of
        :meth:`__call__` was decided on, taken from the evaluation itself. Figures, the
        examples and the video draw these, so what they show is the decision."""
        ev = self.evaluate(columns, t, thresholds, extra=extra)
        return [Stage(x.statistics[next(iter(x.statistics))].start_s if x.statistics
                      else float(t[0]), x.first_alarm_s, tuple(x.watched), dict(x.statistics),
                      dict(x.missing))
                for x in [ev, *ev.later]]

    def __call__(self, columns: Mapping[str, np.ndarray], t: np.ndarray,
                 thresholds: Mapping[str, float], *,
                 extra: Mapping[str, np.ndarray] | None = None) -> dict:
        return self.document(self.evaluate(columns, t, thresholds, extra=extra), thresholds,
                             extra)

    def document(self, ev: evaluation.Evaluation, thresholds: Mapping[str, float],
                 extra: Mapping | None = None) -> dict:
        """The detector's part of ``diagnosis.json`` for the evaluation ``ev`` (what
        :meth:`__call__` returns; the onboard object, :mod:`analytic_model.onboard`, writes its
        verdict with it too)."""
        return {
            "alarm": {"raised": ev.alarm, "first_s": json_time(ev.first_alarm_s)},
            "diagnosis": [f.to_dict() for f in ev.findings],
            "signature": ev.signature,
            "isolation": {"isolated": bool(ev.findings) or not ev.alarm,
                          "decided_s": json_time(ev.decided_s),
                          "candidates": ev.candidates,
                          "pairs": [list(p) for p in ev.pairs],
                          "single_fault_within_s": evaluation.ISOLATION_WINDOW_S,
                          "later": [{"alarm_s": json_time(x.first_alarm_s),
                                     "watched": list(x.watched), "signature": x.signature,
                                     "isolated": bool(x.findings), "candidates": x.candidates,
                                     "pairs": [list(p) for p in x.pairs]}
                                    for x in ev.later]},
            "residuals": {n: {"threshold": float(thresholds[n]), "window_s": WINDOW_S[n],
                              "level": level(n, thresholds[n], extra),
                              "fired_s": json_time(ev.fired_s[n])} for n in self.monitored},
        }

    def first_alarm_s(self, columns: Mapping[str, np.ndarray], t: np.ndarray,
                      thresholds: Mapping[str, float], scales: Sequence[float], *,
                      extra: Mapping[str, np.ndarray] | None = None,
                      envelopes: Mapping[str, np.ndarray] | None = None) -> list[float | None]:
        """First alarm time (s, or None) with every threshold times each of ``scales``.

        The same alarm as :meth:`__call__` would raise with the scaled thresholds (the first
        persistent crossing of any monitored residual; isolation never moves the alarm), from
        one pass over the residuals: ``envelopes`` (:func:`alarm_envelopes`) may be shared
        between detectors.
        """
        env = envelopes if envelopes is not None else alarm_envelopes(columns, t, self.monitored,
                                                                      extra=extra)
        out: list[float | None] = []
        for c in scales:
            ks = [int(np.searchsorted(env[n], c * float(thresholds[n]), side="right"))
                  for n in self.monitored]
            k = min(ks)
            out.append(None if k >= len(t) else json_time(float(t[k])))
        return out


#: Today's detector: every residual, the signature table of :mod:`analytic_model.evaluation`.
combined = ResidualDetector("combined", RESIDUALS, wheel_evidence=True)
#: Output residuals only (the paper's forward, parallel-model method).
forward = ResidualDetector("forward", OUTPUT_RESIDUALS, isolate=_isolate_forward,
                           location_residual={**LOCATION_RESIDUAL, "input.left": "r_y.u",
                                              "input.right": "r_y.u"},
                           size_gain=_forward_gains)
#: Input residuals only (the paper's inverse-simulation method, GENISA).
inverse = ResidualDetector("inverse", INPUT_RESIDUALS, isolate=_isolate_inverse,
                           location_residual={**LOCATION_RESIDUAL, "sensor.u": "r_u.left",
                                              "sensor.r": "r_u.right"},
                           size_gain=_inverse_gains)

#: The built-in methods, by the names the campaign reports them under.
METHODS: dict[str, Detector] = {"forward": forward, "inverse": inverse, "combined": combined}


def first_alarm_curve(detector: Detector, columns: Mapping[str, np.ndarray], t: np.ndarray,
                      thresholds: Mapping[str, float], scales: Sequence[float], *,
                      extra: Mapping[str, np.ndarray] | None = None,
                      envelopes: Mapping[str, np.ndarray] | None = None) -> list[float | None]:
    """First alarm time per threshold scale, with the detector's own alarm logic.

    A detector with a ``first_alarm_s`` method (the built-ins) answers in one pass; any other
    is called once per scale with every threshold scaled (a user's detector needs nothing more
    than the interface).
    """
    fast = getattr(detector, "first_alarm_s", None)
    if fast is not None:
        if isinstance(detector, ResidualDetector):
            return fast(columns, t, thresholds, scales, extra=extra, envelopes=envelopes)
        return list(fast(columns, t, thresholds, scales, extra=extra))
    out = []
    for c in scales:
        d = detector(columns, t, {n: c * float(v) for n, v in thresholds.items()}, extra=extra)
        a = d.get("alarm") or {}
        out.append(json_time(a.get("first_s")) if a.get("raised") else None)
    return out


def load_detector(target: str) -> Detector:
    """Import a detector from ``"module:attr"`` (``attr`` may be dotted: ``pkg.mod:Class.det``).

    Raises
    ------
    DetectorError
        One line, without the flag's name (the command prefixes ``--detector TARGET: ``): the
        form is wrong, the module cannot be imported, the attribute is missing, or it is not
        callable.
    """
    module_name, sep, attr = str(target).partition(":")
    if not sep or not module_name or not attr:
        raise DetectorError("expected MODULE:ATTR, e.g. mypkg.detect:my_detector")
    try:
        obj = importlib.import_module(module_name)
    except Exception as e:                  # whatever the user's module raises on import
        first = str(e).splitlines()[0] if str(e) else ""
        raise DetectorError(f"cannot import {module_name!r} "
                            f"({type(e).__name__}{': ' + first if first else ''})") from None
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise DetectorError(f"{module_name!r} has no attribute {attr!r}")
        obj = getattr(obj, part)
    if not callable(obj):
        raise DetectorError(f"{attr!r} of {module_name!r} is not callable")
    return obj
