"""Mission outcome of a run (issue 31): did the rover finish, and how far off the route was it?

Judged from the truth side (the true pose ``x.x``, ``x.y``), never from what the rover measured,
so that a faulty sensor cannot hide its own effect. ``summary.json``'s block ``mission`` and a
campaign's ``mission.*`` columns come from here (docs/output.md, "The mission block").

**Cross-track error.** At tick ``k`` the rover follows the leg guidance had active at that tick
(:class:`mujoco_rover.guidance.LOSGuidance`: the leg from the previous waypoint, or the start,
to the active waypoint ``ref.waypoint``); the cross-track error is the true position's distance
from that leg's line, Fossen's ``e`` that the LOS law steers to zero. The active leg rather than
the nearest one, because the nearest leg under-reports a rover that is lost: on a lawnmower whose
rows are 5 m apart a rover driven off its row by a position fault is never more than 2.5 m from
*some* row, and a dropout that freezes guidance on one leg would read as small whenever the
rover wanders near another. The active leg is the one the rover was trying to follow, so its
error is the one the mission pays. A leg of zero length (a waypoint on the previous one) counts
the distance to the waypoint.

**Mission ticks.** The statistics are over the ticks before the last waypoint is reached (all
ticks if it never is): once there the rover is parked with its motors off, and a faulty run that
finishes earlier or later would otherwise average in a different amount of parked time.

**Recovery.** ``recovered_s`` is the first tick ``t >= onset`` from which the cross-track error
stays under the fault-free twin's 95th percentile (over the twin's mission ticks) for
:data:`RECOVERY_WINDOW_S`, every tick of ``[t, t + 5 s]`` (the window must fit in the run; the
ticks after the last waypoint count, the rover being parked where it arrived). The window's
maximum is compared at :data:`RESOLUTION_M` (rounded up to the millimetre), so that a campaign,
which learns the twin's percentile only once both runs are done, can store a run's whole
recovery curve in at most one entry per millimetre (:func:`recovery_profile`) and recover the
same ``recovered_s`` as ``mujoco-rover run`` does from it (:func:`recovered_from_profile`).

Note what the definition reads: a fault that takes longer than 5 s to push the rover past the
reference counts as recovered at its onset (nothing was lost yet); the after-fault RMS, not
``recovered_s``, measures how much a slow fault costs.

Nothing here imports the onboard model (``analytic_model``): this is the truth side.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

#: How long the error must stay under the reference to count as recovered, s (issue 31).
RECOVERY_WINDOW_S = 5.0
#: The percentile of the fault-free twin's cross-track error that is the reference (issue 31).
REFERENCE_PERCENTILE = 95.0
#: Resolution the recovery window's maximum is compared at, m: far below any reference (the
#: fault-free error's 95th percentile is centimetres), coarse enough that a recovery curve holds
#: at most one entry per millimetre of error.
RESOLUTION_M = 1e-3


def cross_track(xy: np.ndarray, waypoints: np.ndarray, start: Sequence[float],
                active: np.ndarray) -> np.ndarray:
    """Per tick, the distance of ``xy`` (N, 2; m) from the line of the leg guidance had active.

    Parameters
    ----------
    xy : ndarray (N, 2)
        Positions, m (the true pose).
    waypoints : ndarray (n, 2)
        The route's waypoints, m.
    start : sequence of float
        ``(x, y, ...)`` the first leg starts from, m.
    active : ndarray (N,) of int
        The active waypoint per tick (``ref.waypoint``); ``n`` once the last one is reached
        (the last leg then).
    """
    wp = np.asarray(waypoints, dtype=float).reshape(-1, 2)
    n = len(wp)
    if n == 0:
        raise ValueError("a route needs at least one waypoint")
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    p0 = np.vstack([np.asarray(start, dtype=float)[:2], wp[:-1]])   # leg k: p0[k] -> wp[k]
    k = np.clip(np.asarray(active, dtype=np.int64), 0, n - 1)
    a, b = p0[k], wp[k]
    d = b - a
    length = np.hypot(d[:, 0], d[:, 1])
    rel = xy - a
    cross = np.abs(d[:, 0] * rel[:, 1] - d[:, 1] * rel[:, 0])
    point = np.hypot(xy[:, 0] - b[:, 0], xy[:, 1] - b[:, 1])
    degenerate = length < 1e-9
    return np.where(degenerate, point, cross / np.where(degenerate, 1.0, length))


def nearest_leg_distance(xy: np.ndarray, waypoints: np.ndarray,
                         start: Sequence[float]) -> np.ndarray:
    """Per tick, the distance of ``xy`` (N, 2; m) from the nearest point of any leg of the
    route (the segments ``start -> waypoint 1 -> ...``): how far off the route the rover is,
    whichever leg it meant to follow. :func:`cross_track` (the active leg) is the mission
    block's measure; this one reads no guidance state, for studies that compare runs whose
    guidance switched legs at different times."""
    pts = np.vstack([np.asarray(start, dtype=float)[:2],
                     np.asarray(waypoints, dtype=float).reshape(-1, 2)])
    p = np.asarray(xy, dtype=float).reshape(-1, 2)
    best = np.full(len(p), np.inf)
    for a, b in zip(pts[:-1], pts[1:]):
        d = b - a
        s = np.clip(((p - a) @ d) / (d @ d), 0.0, 1.0)
        best = np.minimum(best, np.hypot(*(p - a - s[:, None] * d).T))
    return best


def mission_ticks(active: np.ndarray, n_waypoints: int) -> int:
    """The number of ticks before the last waypoint was reached (all ticks if never)."""
    done = np.flatnonzero(np.asarray(active) >= n_waypoints)
    return int(done[0]) if len(done) else len(active)


def _window_max(a: np.ndarray, length: int) -> np.ndarray:
    """``max(a[i : i + length])`` for ``i = 0 .. len(a) - length`` (van Herk / Gil-Werman: two
    passes of block-wise running maxima, O(len(a)))."""
    n = len(a)
    if length < 1 or n < length:
        return np.empty(0)
    pad = (-n) % length
    blocks = np.concatenate([a, np.full(pad, -np.inf)]).reshape(-1, length)
    prefix = np.maximum.accumulate(blocks, axis=1).ravel()
    suffix = np.maximum.accumulate(blocks[:, ::-1], axis=1)[:, ::-1].ravel()
    i = np.arange(n - length + 1)
    return np.maximum(suffix[i], prefix[i + length - 1])


def recovery_profile(t: np.ndarray, e: np.ndarray, onset_s: float,
                     window_s: float = RECOVERY_WINDOW_S) -> dict:
    """The run's recovery curve: the times from the onset on at which the maximum of ``e`` over
    the next ``window_s`` (rounded up to :data:`RESOLUTION_M`) reaches a new low, and those
    lows. ``recovered_s`` for any reference is the first time whose low is under it
    (:func:`recovered_from_profile`); at most one entry per millimetre.

    Returns
    -------
    dict
        ``{"t_s": [...], "max_m": [...]}`` (empty lists if no full window fits after the onset).
    """
    t = np.asarray(t, dtype=float)
    e = np.asarray(e, dtype=float)
    dt = float(t[1] - t[0]) if len(t) > 1 else 1.0
    span = int(round(window_s / dt))
    k0 = int(np.searchsorted(t, onset_s - 1e-9 * max(1.0, abs(onset_s)), side="left"))
    m = _window_max(e[k0:], span + 1)            # ticks j .. j + span: window_s inclusive
    if not len(m):
        return {"t_s": [], "max_m": []}
    q = np.ceil(np.round(m / RESOLUTION_M, 6)) * RESOLUTION_M   # up to the millimetre
    low = np.minimum.accumulate(q)
    new = np.flatnonzero(np.r_[True, low[1:] < low[:-1]])
    return {"t_s": [round(float(v), 9) for v in t[k0 + new]],
            "max_m": [round(float(v), 6) for v in q[new]]}


def recovered_from_profile(profile: dict | None, reference_m: float | None) -> float | None:
    """The first time of ``profile`` whose window maximum is under ``reference_m`` (None if
    never, or without a profile or a reference)."""
    if not profile or reference_m is None or not math.isfinite(reference_m):
        return None
    for ts, mx in zip(profile["t_s"], profile["max_m"]):
        if mx < reference_m:
            return float(ts)
    return None


def _stat(x: np.ndarray, how: str) -> float | None:
    if not len(x):
        return None
    if how == "rms":
        return float(np.sqrt(np.mean(x * x)))
    if how == "max":
        return float(np.max(x))
    return float(np.percentile(x, REFERENCE_PERCENTILE))


def evaluate(t: np.ndarray, xy: np.ndarray, waypoints: np.ndarray, start: Sequence[float],
             active: np.ndarray, reached_s: np.ndarray, onsets: Sequence[float],
             reference_p95_m: float | None = None,
             safe_stop_s: float | None = None) -> tuple[dict, dict | None]:
    """The ``mission`` block of one run and its recovery curve.

    Parameters
    ----------
    t, xy, waypoints, start, active
        As :func:`cross_track` (``t`` the tick times, s).
    reached_s : ndarray (n,)
        Time each waypoint was reached (NaN if never), s.
    onsets : sequence of float
        The injected faults' onsets, s (empty: a fault-free run).
    reference_p95_m : float, optional
        The fault-free twin's ``cross_track_p95_m`` (None: ``recovered_s`` is null).
    safe_stop_s : float, optional
        When FDIR's hold brought the command to 0 V (:class:`analytic_model.fdir.FDIR`), s;
        None: no safe stop (and always without FDIR).

    Returns
    -------
    block : dict
        ``completed``, ``completed_s``, ``cross_track_rms_m``, ``cross_track_max_m``,
        ``cross_track_p95_m``, ``cross_track_rms_after_fault_m``, ``recovered_s``,
        ``recovery_reference_m``, ``safe_stop_s``.
    profile : dict or None
        :func:`recovery_profile` from the first onset (None for a fault-free run).
    """
    t = np.asarray(t, dtype=float)
    e = cross_track(xy, waypoints, start, active)
    n_wp = len(np.asarray(waypoints).reshape(-1, 2))
    k_end = mission_ticks(active, n_wp)
    em = e[:k_end]
    last = float(np.asarray(reached_s, dtype=float)[-1])
    completed = math.isfinite(last)
    after = None
    profile = None
    if len(onsets):
        onset = float(min(onsets))
        k_on = int(np.searchsorted(t, onset - 1e-9 * max(1.0, abs(onset)), side="left"))
        after = _stat(em[k_on:], "rms")
        profile = recovery_profile(t, e, onset)
    block = {
        "completed": completed,
        "completed_s": round(last, 9) if completed else None,
        "cross_track_rms_m": _stat(em, "rms"),
        "cross_track_max_m": _stat(em, "max"),
        "cross_track_p95_m": _stat(em, "p95"),
        "cross_track_rms_after_fault_m": after,
        "recovered_s": recovered_from_profile(profile, reference_p95_m),
        "recovery_reference_m": reference_p95_m if len(onsets) else None,
        "safe_stop_s": None if safe_stop_s is None else round(float(safe_stop_s), 9),
    }
    return block, profile


def of_result(result, reference_p95_m: float | None = None) -> tuple[dict, dict | None]:
    """:func:`evaluate` of a :class:`mujoco_rover.runner.RunResult`."""
    s = result.scenario
    fdir = getattr(result, "fdir", None)
    return evaluate(result.t, result.x[:, 3:5], result.waypoints, s.start, result.active_wp,
                    result.reached_s, [f.onset_s for f in s.faults], reference_p95_m,
                    safe_stop_s=getattr(fdir, "safe_stop_s", None))


def reference_p95(result) -> float | None:
    """A fault-free run's ``cross_track_p95_m``: the reference of its faulty twins."""
    return of_result(result)[0]["cross_track_p95_m"]
