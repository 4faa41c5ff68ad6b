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
    is the whole run's for a fault-free run, None if no full persistence window fits. For a
    built-in these classify the run at any scale ``c``, not only the stored ones: an early
    alarm iff some read residual's ``before_onset`` exceeds ``c * threshold``, else a
    detection (or, fault-free, a false alarm) iff some ``whole_run`` does.
``thresholds``
    The thresholds the detectors were given (the shipped calibration's by default).
``mission``
    The run's mission outcome (:func:`mission_record`; issue 31), from the true pose.
``fdir_responses``, ``fdir_wrong_responses``
    With FDIR: how many records its response log holds, and how many of them a wrong finding
    triggered (:func:`wrong_finding_responses`: a location or kind the run's faults do not
    have, or decided before the fault's onset); None without FDIR.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Mapping

import numpy as np

from analytic_model import calibration
from analytic_model.detect import METHODS, Detector
from analytic_model.detect.detectors import alarm_envelopes, first_alarm_curve
from analytic_model.envelope import diagnosis_block, judged_inside
from analytic_model.evaluation import context_index, held_ticks

from .. import mission, output
from ..onboard_inputs import read_run_folder, run_folder_rover  # noqa: F401 (read_run_folder re-exported: the campaign reads a folder so)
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
    out = score_columns(output.detector_columns(result), result.t,
                        extra=output.detector_extra(result),
                        onsets=[f.onset_s for f in result.scenario.faults],
                        detectors=detectors, thresholds=thresholds)
    out["mission"] = mission_record(result)
    # Issue 31: how many records FDIR's response log holds (each response as it started and
    # each revert: diagnosis.json's ``responses``); None for a run without FDIR.
    fdir = getattr(result, "fdir", None)
    out["fdir_responses"] = None if fdir is None else len(fdir.responses)
    # ... and how many of them a wrong finding triggered (wrong_finding_responses)
    out["fdir_wrong_responses"] = (None if fdir is None else
                                   len(wrong_finding_responses(fdir.responses,
                                                               result.scenario.faults)))
    return out


#: The response records a finding triggers (a hold FDIR decides itself has no finding; a
#: restore and a cut answer no finding of their own).
FINDING_RESPONSES: tuple[str, ...] = ("compensate", "correct", "exclude", "reallocate", "hold")


def wrong_finding(finding: Mapping | None, faults) -> bool:
    """Is ``finding`` (a ``diagnosis.json`` response record's ``finding``) wrong for the run's
    injected ``faults`` (:class:`mujoco_rover.faults.FaultSpec`)? Wrong: it names a location no
    fault has; or a kind other than that fault's (``unknown`` claims no kind: not wrong); or it
    was decided before that fault's onset (the fault was not there yet). A "not isolated"
    verdict (no location) claims nothing and is not wrong; on a fault-free run every finding
    with a location is."""
    if not finding or not finding.get("location"):
        return False
    same = [f for f in faults if f.location == finding["location"]]
    if not same:
        return True
    kind = finding.get("kind")
    decided = finding.get("decided_s")
    for f in same:
        kind_ok = kind in (None, "unknown") or kind == f.kind
        time_ok = decided is None or decided >= f.onset_s
        if kind_ok and time_ok:
            return False
    return True


def wrong_finding_responses(responses, faults) -> list[dict]:
    """The records of ``responses`` (FDIR's, in order) that a wrong finding triggered
    (:func:`wrong_finding`; :data:`FINDING_RESPONSES` only)."""
    return [r for r in responses if r.get("response") in FINDING_RESPONSES
            and wrong_finding(r.get("finding"), faults)]


def mission_record(result: RunResult) -> dict:
    """What a campaign keeps of a run's mission outcome (:mod:`mujoco_rover.mission`): the
    ``summary.json`` block without ``recovered_s`` and its reference, which need the fault-free
    twin's ``cross_track_p95_m`` (another row of the ledger: :func:`.outcome.missions` finds
    them), and in their place the run's recovery curve ``recovery`` (null for a fault-free run)."""
    block, profile = mission.of_result(result)
    block = {k: v for k, v in block.items() if k not in ("recovered_s", "recovery_reference_m")}
    block["recovery"] = profile
    return block


def score_columns(columns: Mapping[str, np.ndarray], t: np.ndarray, *,
                  extra: Mapping[str, np.ndarray] | None = None, onsets=(),
                  detectors: Mapping[str, Detector] | None = None,
                  thresholds: Mapping[str, float] | None = None) -> dict:
    """:func:`score` from the residual columns themselves (a stored run's, for one).

    ``onsets`` are the injected faults' onsets, s (empty for a fault-free run): they split the
    residual peaks. Everything else as :func:`score`.
    """
    detectors = METHODS if detectors is None else detectors
    extra = dict(extra or {})
    thresholds = {n: float(v) for n, v in
                  output.run_thresholds(thresholds, extra.get("noise", "none")).items()}
    # once per run: every built-in reads the same CUSUM envelopes
    env = alarm_envelopes(columns, t, extra=extra)
    diagnoses, roc = {}, {}
    # The alarm's and findings' inside_envelope, as the run's diagnosis.json has them: the
    # envelope judged once per run, each detector's times looked up in it.
    claim = calibration.envelope()
    dt = float(t[1] - t[0]) if len(t) > 1 else 0.01
    judged = "y.u" in extra and "y.r" in extra
    ok = (judged_inside(extra["y.u"], extra["y.r"], dt, claim)
          if judged and claim is not None else None)
    held = held_ticks(context_index(extra, len(t), dt), dt)
    envelope = None
    for name, det in detectors.items():
        diagnoses[name] = _jsonable(det(columns, t, thresholds, extra=extra))
        if judged:
            envelope = diagnosis_block(diagnoses[name], extra["y.u"], extra["y.r"], dt, claim,
                                       "calibration", held=held, ok=ok).pop("envelope")
        roc[name] = {"scales": list(ROC_SCALES),
                     "first_alarm_s": _jsonable(first_alarm_curve(det, columns, t, thresholds,
                                                                  ROC_SCALES, extra=extra,
                                                                  envelopes=env))}
    onsets = list(onsets)
    k_on = int(np.searchsorted(t, min(onsets), side="left")) if onsets else None
    peaks = {}
    for n, e in env.items():
        peaks[n] = {"threshold": thresholds[n],
                    "before_onset": _level(e, len(t) - 1 if k_on is None else k_on - 1),
                    "whole_run": _level(e, len(t) - 1)}
    out = {"diagnoses": diagnoses, "roc": roc, "peaks": peaks, "thresholds": thresholds}
    if envelope is not None:
        out["envelope"] = envelope
    return out


def score_run_folder(folder: Path, detectors: Mapping[str, Detector] | None = None,
                     thresholds: Mapping[str, float] | None = None) -> dict:
    """:func:`score` of a stored run folder, without re-simulating (:func:`read_run_folder`):
    how a user's detector is scored on a campaign kept with ``--keep-runs``. The run is judged
    as its campaign judged it: with its rover's calibration (thresholds, envelope) and voltage
    limit, read from the folder's ``summary.json``."""
    from ..rovers import calibration_context
    with calibration_context(run_folder_rover(folder)):
        columns, t, extra, onsets = read_run_folder(folder)
        return score_columns(columns, t, extra=extra, onsets=onsets, detectors=detectors,
                             thresholds=thresholds)
