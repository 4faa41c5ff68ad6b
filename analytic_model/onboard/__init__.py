"""What the rover runs onboard, once per control tick.

- :mod:`.fdi`: residual generation, :class:`OnboardFDI` (paper Fig. 6): the drift-bounded and
  open-loop output residuals and GENISA's input residuals from ``y_k`` and ``u_k``;
- :mod:`.diagnosis`: the onboard diagnosis, :class:`OnboardDiagnosis`: the residuals, then the
  detector's alarm tick by tick and its verdicts (findings, or "not isolated") as they are
  decided, with the settings object (:class:`DetectorSettings`) the one-pass form
  (:mod:`analytic_model.detect`, ``mujoco_rover.output.diagnose``) uses too.

Every name the former ``analytic_model/onboard.py`` held is imported from here as before.
"""

from .fdi import INPUT_NAMES, OnboardFDI, residual_columns, rover_genisa  # noqa: F401
from .fdi import _limit  # noqa: F401  (kept importable from here as before)
from .diagnosis import CADENCE_S, DetectorSettings, OnboardDiagnosis  # noqa: F401

__all__ = ["OnboardFDI", "rover_genisa", "residual_columns", "INPUT_NAMES", "OnboardDiagnosis",
           "DetectorSettings", "CADENCE_S"]
