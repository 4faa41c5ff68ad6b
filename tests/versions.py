"""The MuJoCo release the tests' numbers were measured on."""

import pytest


def _calibrated_mujoco() -> tuple[bool, str]:
    import mujoco

    from analytic_model import calibration
    fitted = calibration.load_document()["mujoco_version"]
    return (mujoco.__version__ == fitted,
            f"compares numbers measured on MuJoCo {fitted} (the calibration's release); this is "
            f"MuJoCo {mujoco.__version__}, whose physics differ in the last digits")


_same, _why = _calibrated_mujoco()
#: For tests that compare numbers across a regeneration of the calibration, or counts that the
#: last digits of the physics move (GENISA's flagged steps): they run only on the release the
#: calibration was fitted on, and say so when skipped. ``pyproject.toml`` pins that release.
calibrated_mujoco = pytest.mark.skipif(not _same, reason=_why)
