"""What a campaign keeps of one run: every detector's verdict, the ROC alarms and residual peaks.

:func:`score` is what a worker returns for a finished run (the ledger stores it; the metrics,
the ROC and the report are computed from it alone, without re-simulating):

``diagnoses``
    ``{method: detector dict}`` (:mod:`analytic_model.detect`): the ``alarm``, ``diagnosis``,
    ``signature``, ``isolation`` and ``residuals`` of each method. ``diagnoses["combined"]`` is
    the detector part of the run's ``diagnosis.json`` (:func:`mujoco_rover.output.diagnose`
    builds it through the same detector).
``roc``
    ``{method: {"scales": [...], "first_alarm_s": [s | None, ...]}}``: the first alarm of the
    method with every threshold multiplied by each scale of :data:`ROC_SCALES` (0.5 to 3.0 in
    steps of 0.1), with the method's own alarm logic (smoothing, persistence, warm-up). A run
    is detected at a scale if that alarm comes at or after the onset; a fault-free run with an
    alarm is a false alarm.
``peaks``
    ``{residual: {"threshold", "before_onset", "whole_run"}}``: the largest level that the
    smoothed ``|residual|`` stayed above for the persistence time after the warm-up, before the
    first injected onset and over the whole run (the built-ins fire on that residual at a
    threshold scale ``c`` exactly when this level exceeds ``c * threshold``); ``before_onset``
    is the whole run's for a fault-free run, None if no full persistence window fits.
``thresholds``
    The thresholds the detectors were given (the shipped calibration's by default).
"""

from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from analytic_model.detect import METHODS, Detector
from analytic_model.detect.detectors import alarm_envelopes, first_alarm_curve

from .. import output
from ..runner import RunResult

#: Threshold scales of the ROC curves: 0.5, 0.6, ..., 3.0 (26 points).
ROC_SCALES: tuple[float, ...] = tuple(round(0.5 + 0.1 * i, 10) for i in range(26))


def _jsonable(v):
    """``v`` with NumPy scalars and arrays turned into Python values, non-finite floats into
    None (a user's detector may return them; the ledger stores JSON)."""
    if isinstance(v, Mapping):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple, np.ndarray)):
        return [_jsonable(x) for x in v]
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    return v


def _level(envelope: np.ndarray, k: int) -> float | None:
    """The envelope's value at tick ``k`` (None before its first full window)."""
    if k < 0:
        return None
    v = float(envelope[min(k, len(envelope) - 1)])
    return v if math.isfinite(v) else None


def score(result: RunResult, detectors: Mapping[str, Detector] | None = None,
          thresholds: Mapping[str, float] | None = None) -> dict:
    """Score one run with each detector (module docstring); JSON-serialisable.

    Parameters
    ----------
    result : RunResult
        A run with the onboard FDI (its ``extra`` holds the residual columns).
    detectors : mapping of method name -> detector, optional
        Default: :data:`analytic_model.detect.METHODS` (``forward``, ``inverse``, ``combined``).
    thresholds : mapping of residual -> float, optional
        Default: the shipped calibration's.

    Raises
    ------
    Whatever a detector raises (the campaign records the run as failed with that line).
    """
    detectors = METHODS if detectors is None else detectors
    thresholds = {n: float(v) for n, v in output.run_thresholds(thresholds).items()}
    cols = output.detector_columns(result)
    extra = output.detector_extra(result)
    t = result.t
    # smoothed once per run: every built-in reads the same persistent envelopes
    env = alarm_envelopes(cols, t)
    diagnoses, roc = {}, {}
    for name, det in detectors.items():
        diagnoses[name] = _jsonable(det(cols, t, thresholds, extra=extra))
        roc[name] = {"scales": list(ROC_SCALES),
                     "first_alarm_s": _jsonable(first_alarm_curve(det, cols, t, thresholds,
                                                                  ROC_SCALES, extra=extra,
                                                                  envelopes=env))}
    onsets = [f.onset_s for f in result.scenario.faults]
    k_on = int(np.searchsorted(t, min(onsets), side="left")) if onsets else None
    peaks = {}
    for n, e in env.items():
        peaks[n] = {"threshold": thresholds[n],
                    "before_onset": _level(e, len(t) - 1 if k_on is None else k_on - 1),
                    "whole_run": _level(e, len(t) - 1)}
    return {"diagnoses": diagnoses, "roc": roc, "peaks": peaks, "thresholds": thresholds}
