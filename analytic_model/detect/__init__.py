"""Detectors: from residual columns to the detector part of ``diagnosis.json`` (issue 20).

A detector is any callable ``detect(columns, t, thresholds, *, extra=None) -> dict``
(:class:`~analytic_model.detect.detectors.Detector`); the campaign scores every run with each
detector over the same residuals, ours and a user's alike (``docs/detectors.md``).

Built-ins (:data:`METHODS`): ``forward`` (the output residuals ``r_y`` only: the parallel
model), ``inverse`` (the input residuals ``r_u`` only: GENISA) and ``combined`` (both: the
detector of :mod:`analytic_model.evaluation`, which ``mujoco-rover run`` writes into
``diagnosis.json``). :func:`load_detector` imports a user's detector from ``"module:attr"``.
"""

from .detectors import (
    DETECTOR_KEYS,
    METHODS,
    Detector,
    DetectorError,
    ResidualDetector,
    Stage,
    combined,
    first_alarm_curve,
    forward,
    inverse,
    load_detector,
)

__all__ = ["DETECTOR_KEYS", "METHODS", "Detector", "DetectorError", "ResidualDetector", "Stage",
           "combined", "first_alarm_curve", "forward", "inverse", "load_detector"]
