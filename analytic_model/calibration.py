"""The shipped calibration: the parameters the analytic model uses by default.

``calibration.json`` beside this module is written by ``mujoco-rover calibrate`` (which fits the
model to MuJoCo runs; see ``mujoco_rover.calibrate``) and committed with the repository. This
module only reads it: the onboard model needs the numbers, not the simulator.
"""

from __future__ import annotations

import json
from functools import lru_cache
from importlib import resources
from pathlib import Path

from .params import RoverParams

CALIBRATION_SCHEMA = "mujoco-rover.calibration/1"


def default_calibration_path() -> Path:
    """Path of the shipped ``calibration.json``."""
    return Path(str(resources.files("analytic_model") / "calibration.json"))


def load_document(path: str | Path | None = None) -> dict:
    """The calibration document (schema checked)."""
    path = Path(path) if path is not None else default_calibration_path()
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValueError(f"calibration file {str(path)!r} not found; run `mujoco-rover calibrate`") from None
    except json.JSONDecodeError as e:
        raise ValueError(f"calibration file {str(path)!r} is not valid JSON: {e}") from None
    if doc.get("schema") != CALIBRATION_SCHEMA:
        raise ValueError(f"calibration file {str(path)!r} has schema {doc.get('schema')!r}, "
                         f"expected {CALIBRATION_SCHEMA!r}")
    return doc


def load_params(path: str | Path | None = None) -> RoverParams:
    """Model parameters from a calibration file (default: the shipped one)."""
    return RoverParams.from_dict(load_document(path)["params"])


@lru_cache(maxsize=1)
def default_params() -> RoverParams:
    """The shipped calibration's parameters (read once)."""
    return load_params()


def detector_design(noise: str, doc: dict | None = None):
    """``(thresholds, normalisation)`` of the shipped detector design for a noise preset.

    ``mujoco-rover calibrate`` designs them per preset (:mod:`analytic_model.design`): the CUSUM
    thresholds per residual (spread-ticks) and the fault-free centre and spread per residual and
    manoeuvre context.

    Raises
    ------
    ValueError
        The calibration holds no design for ``noise`` (one line).
    """
    from .evaluation import Normalisation
    doc = doc if doc is not None else _document()
    presets = (doc.get("detector") or {}).get("presets") or {}
    if noise not in presets:
        raise ValueError(f"the calibration holds no detector design for noise preset {noise!r} "
                         f"(it has {', '.join(sorted(presets)) or 'none'}): run `mujoco-rover calibrate`")
    p = presets[noise]
    return ({n: float(v) for n, v in p["thresholds"].items()},
            Normalisation.from_dict(p["normalisation"]))


@lru_cache(maxsize=1)
def _document() -> dict:
    return load_document()
