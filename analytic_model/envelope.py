"""Manoeuvre features, manoeuvre classes and the operating envelope (issue 33). Pure NumPy.

The features of a tick are means over the trailing window that ends at it (by default 1 s, the
detector's window), so a tick's class says what the rover did over the window whose residual
mean is judged there:

* ``u``: mean surge speed [m/s]; ``r``: mean yaw rate [rad/s];
* ``a``: mean longitudinal acceleration, ``(u_k - u_{k-n}) / (n dt)`` [m/s^2] (the window mean
  of ``du/dt``, exactly, and blind to the 20-50 Hz contact chatter);
* ``kappa``: path curvature ``r / max(|u|, U_FLOOR)`` [1/m] (a turn on the spot has a large,
  finite curvature).

The same functions run on the true state (the benchmarks) and on the measurements (onboard).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from .signals import trailing_mean

__all__ = ["U_FLOOR", "THRESHOLDS", "CLASSES", "features", "classify", "Envelope",
           "envelope_of", "inside", "outside_summary", "measured_features", "judged_inside",
           "diagnosis_block"]

U_FLOOR = 0.05
"""Speed below which the curvature is computed at this speed [m/s] (a bound, not a division by
zero: 0.05 m/s is a tenth of the slowest speed the guidance commands away from a waypoint)."""

THRESHOLDS = {
    "turn_radps": 0.4,     # the "in turns": true yaw rate over 0.4 rad/s
    "gentle_radps": 0.1,   # below this a window is straight: 10 m radius and more at 1 m/s
    "moving_mps": 0.2,     # below this a turning window is a turn on the spot
    "accel_mps2": 0.2,     # past this a straight window accelerates or brakes
}
"""Class thresholds (:func:`classify`)."""

CLASSES = ("straight", "gentle turn", "tight turn", "spin", "accel/brake", "slow")
"""The manoeuvre classes, in :func:`classify`'s order of codes 0..5."""


def features(x: np.ndarray, dt: float, window_s: float = 1.0) -> dict[str, np.ndarray]:
    """Trailing-window features of the states ``x`` (N, >=3: ``u, v, r, ...``), see the module.

    Returns
    -------
    dict of str -> ndarray (N,)
        ``u`` [m/s], ``r`` [rad/s], ``a`` [m/s^2], ``kappa`` [1/m], and ``full`` (bool): the
        window is complete (the first ``n - 1`` ticks average over fewer samples).
    """
    x = np.asarray(x, dtype=float)
    n = max(1, int(round(window_s / dt)))
    u = trailing_mean(x[:, 0], n)
    r = trailing_mean(x[:, 2], n)
    lag = np.maximum(np.arange(len(x)) - n, 0)
    span = np.maximum(np.arange(len(x)) - lag, 1) * dt
    a = (x[:, 0] - x[lag, 0]) / span
    kappa = r / np.maximum(np.abs(u), U_FLOOR)
    full = np.arange(len(x)) >= n
    return {"u": u, "r": r, "a": a, "kappa": kappa, "full": full}


def classify(feat: dict[str, np.ndarray], thresholds: dict[str, float] = THRESHOLDS) -> np.ndarray:
    """Class code per tick (index into :data:`CLASSES`):

    * ``spin``: ``|r| >= turn`` and ``|u| < moving`` (turning on the spot);
    * ``tight turn``: ``|r| >= turn`` and ``|u| >= moving``;
    * ``gentle turn``: ``gentle <= |r| < turn``;
    * ``accel/brake``: ``|r| < gentle`` and ``|a| >= accel``;
    * ``straight``: ``|r| < gentle``, ``|a| < accel`` and ``|u| >= moving``;
    * ``slow``: the rest (``|r| < gentle``, ``|a| < accel``, ``|u| < moving``: starting, stopping).
    """
    th = thresholds
    u, r, a = np.abs(feat["u"]), np.abs(feat["r"]), np.abs(feat["a"])
    code = np.full(len(u), CLASSES.index("slow"))
    still = r < th["gentle_radps"]
    code[still & (a < th["accel_mps2"]) & (u >= th["moving_mps"])] = CLASSES.index("straight")
    code[still & (a >= th["accel_mps2"])] = CLASSES.index("accel/brake")
    code[(r >= th["gentle_radps"]) & (r < th["turn_radps"])] = CLASSES.index("gentle turn")
    turn = r >= th["turn_radps"]
    code[turn & (u >= th["moving_mps"])] = CLASSES.index("tight turn")
    code[turn & (u < th["moving_mps"])] = CLASSES.index("spin")
    return code


@dataclass(frozen=True)
class Envelope:
    """The operating envelope a model was fitted on: a range per feature (:func:`features`).

    ``speed_mps`` is ``(min, max)`` of the window-mean surge speed, ``yaw_rate_radps`` of the
    yaw rate, ``curvature_per_m`` of the curvature, ``accel_mps2`` of the longitudinal
    acceleration; each a pair of floats.
    """

    speed_mps: tuple[float, float]
    yaw_rate_radps: tuple[float, float]
    curvature_per_m: tuple[float, float]
    accel_mps2: tuple[float, float]

    def to_dict(self) -> dict:
        return {k: [float(v[0]), float(v[1])] for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict) -> "Envelope":
        return cls(**{k: (float(d[k][0]), float(d[k][1])) for k in
                      ("speed_mps", "yaw_rate_radps", "curvature_per_m", "accel_mps2")})


_KEYS = (("speed_mps", "u"), ("yaw_rate_radps", "r"), ("curvature_per_m", "kappa"),
         ("accel_mps2", "a"))


#: Features whose envelope is symmetric about zero: the rover is left-right symmetric, so a data
#: set that turned further one way than the other covers both.
SYMMETRIC = ("r", "kappa")


def envelope_of(feats: list[dict[str, np.ndarray]], coverage: float = 0.998) -> Envelope:
    """The envelope the data covers: per feature, the central ``coverage`` share of the ticks
    with a complete window (``full``) of all runs pooled (default 99.8 %: 0.1 % cut from each
    tail, so a single contact spike does not set a bound, while every manoeuvre held for a few
    ticks does). Yaw rate and curvature (:data:`SYMMETRIC`): ``+-`` the ``coverage`` quantile of
    ``|value|``."""
    lo_q, hi_q = 0.5 * (1.0 - coverage), 1.0 - 0.5 * (1.0 - coverage)
    out = {}
    for name, key in _KEYS:
        v = np.concatenate([np.asarray(f[key], dtype=float)[np.asarray(f.get("full", True))]
                            .reshape(-1) for f in feats])
        v = v[np.isfinite(v)]
        if key in SYMMETRIC:
            b = float(np.quantile(np.abs(v), coverage))
            out[name] = (-b, b)
        else:
            out[name] = (float(np.quantile(v, lo_q)), float(np.quantile(v, hi_q)))
    return Envelope(**out)


def inside(feat: dict[str, np.ndarray], env: Envelope) -> np.ndarray:
    """Per tick, whether every feature lies within the envelope (bool, shape (N,))."""
    ok = np.ones(len(feat["u"]), dtype=bool)
    for name, key in _KEYS:
        lo, hi = getattr(env, name)
        v = feat[key]
        ok &= (v >= lo) & (v <= hi)
    return ok


def outside_summary(feat: dict[str, np.ndarray], env: Envelope, dt: float,
                    at_s=()) -> dict:
    """What a diagnosis can say about the envelope: the time outside it and, per time in
    ``at_s`` (e.g. each finding's alarm), whether the rover was inside at that tick.

    Returns
    -------
    dict
        ``time_outside_s`` [s], ``share_outside`` [-] (of the ticks), ``inside_at``: list of
        bool, one per ``at_s`` (ticks past the end count as the last tick).
    """
    ok = inside(feat, env)
    n = len(ok)
    ks = [min(max(int(round(t / dt)), 0), n - 1) for t in at_s]
    return {"time_outside_s": float((~ok).sum() * dt),
            "share_outside": float((~ok).mean()) if n else 0.0,
            "inside_at": [bool(ok[k]) for k in ks]}


def measured_features(y_u: np.ndarray, y_r: np.ndarray, dt: float,
                      window_s: float = 1.0) -> dict[str, np.ndarray]:
    """:func:`features` of the measured surge speed and yaw rate, as the onboard side has them: a
    channel that stopped reporting (NaN) holds its last value (:mod:`analytic_model.missing`;
    NaN before the first valid sample is 0, the rover starts at rest)."""
    cols = []
    for v in (y_u, y_r):
        v = np.asarray(v, dtype=float)
        ok = np.isfinite(v)
        idx = np.where(ok, np.arange(len(v)), -1)
        np.maximum.accumulate(idx, out=idx)
        cols.append(np.where(idx >= 0, v[np.maximum(idx, 0)], 0.0))
    x = np.column_stack([cols[0], np.zeros(len(cols[0])), cols[1]])
    return features(x, dt, window_s)


def judged_inside(y_u: np.ndarray, y_r: np.ndarray, dt: float, env: "Envelope") -> np.ndarray:
    """Per tick, whether the rover is inside ``env`` by its measured features
    (:func:`measured_features`); the first second, with no complete window yet, is not judged
    and counts as inside."""
    feat = measured_features(y_u, y_r, dt)
    return inside(feat, env) | ~feat["full"]


def diagnosis_block(diagnosis: dict, y_u: np.ndarray, y_r: np.ndarray, dt: float,
                    env: "Envelope | None", source: str, held: np.ndarray | None = None,
                    ok: np.ndarray | None = None) -> dict:
    """``diagnosis.json``'s envelope statement, added to ``diagnosis`` in place (and returned).

    ``diagnosis["envelope"]``: the ``bounds`` claimed (``source``: where they come from), the
    ``time_outside_s`` and ``share_outside`` of the run by the measured features
    (:func:`measured_features`, the onboard side's own view), and ``intervals_outside``: the
    first :data:`MAX_INTERVALS` spans ``[start_s, end_s]`` outside. The alarm and each finding
    gain ``inside_envelope``: whether the rover was inside at the alarm tick (``first_s``,
    ``detected_s``); None where there is no alarm, or no envelope (``bounds`` null: the
    calibration holds none, and the diagnosis says so rather than claiming one). ``ok``:
    :func:`judged_inside` of the same measurements, for a caller that annotates several
    diagnoses of one run. ``held`` (bool per tick, optional): where the detection held its
    statistics (:data:`analytic_model.evaluation.HELD_CONTEXTS`); their time is
    ``detection_held_s``.
    """
    held_s = None if held is None else round(float(np.count_nonzero(held) * dt), 3)
    alarm = diagnosis.get("alarm") or {}
    findings = diagnosis.get("diagnosis") or []
    if env is None:
        diagnosis["envelope"] = {"bounds": None, "source": source, "time_outside_s": None,
                                 "share_outside": None, "intervals_outside": [],
                                 "detection_held_s": held_s}
        alarm["inside_envelope"] = None
        for f in findings:
            f["inside_envelope"] = None
        return diagnosis
    ok = judged_inside(y_u, y_r, dt, env) if ok is None else ok
    times = [alarm.get("first_s")] + [f.get("detected_s") for f in findings]
    flags = iter([bool(ok[min(max(int(round(t / dt)), 0), len(ok) - 1)])
                  for t in times if t is not None])
    alarm["inside_envelope"] = next(flags) if alarm.get("first_s") is not None else None
    for f in findings:
        f["inside_envelope"] = next(flags) if f.get("detected_s") is not None else None
    edges = np.flatnonzero(np.diff(np.concatenate([[0], (~ok).astype(np.int8), [0]])))
    spans = [[round(float(a * dt), 3), round(float(b * dt), 3)]
             for a, b in zip(edges[0::2], edges[1::2])]
    diagnosis["envelope"] = {"bounds": env.to_dict(), "source": source,
                             "time_outside_s": round(float((~ok).sum() * dt), 3),
                             "share_outside": round(float((~ok).mean()) if len(ok) else 0.0, 4),
                             "intervals_outside": spans[:MAX_INTERVALS],
                             "intervals_outside_count": len(spans),
                             "detection_held_s": held_s}
    return diagnosis


MAX_INTERVALS = 20
"""Spans outside the envelope listed in ``diagnosis.json`` (the count gives them all)."""
