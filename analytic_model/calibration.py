"""The shipped calibration: the parameters the analytic model uses by default.

``calibration.json`` beside this module is written by ``mujoco-rover calibrate`` (which fits the
model to MuJoCo runs; see ``mujoco_rover.calibrate``) and committed with the repository. This
module only reads it: the onboard model needs the numbers, not the simulator.
"""

from __future__ import annotations

import contextlib
import contextvars
import json
from functools import lru_cache
from importlib import resources
from pathlib import Path

from .params import RoverParams

CALIBRATION_SCHEMA = "mujoco-rover.calibration/1"


def default_calibration_path() -> Path:
    """Path of the shipped ``calibration.json``."""
    return Path(str(resources.files("analytic_model") / "calibration.json"))


#: The calibration file in use where none is named (:func:`using`); None: the shipped one.
_ACTIVE: contextvars.ContextVar[Path | None] = contextvars.ContextVar("calibration", default=None)


def active_path() -> Path:
    """The calibration file the defaults read: the one :func:`using` set, else the shipped one
    (the Jackal's)."""
    p = _ACTIVE.get()
    return p if p is not None else default_calibration_path()


@contextlib.contextmanager
def using(path: str | Path):
    """Within the block, every default (:func:`load_document`, :func:`default_params`,
    :func:`detector_design`) reads ``path``: a rover's own calibration (``mujoco_rover.rovers``)."""
    token = _ACTIVE.set(Path(path))
    try:
        yield Path(path)
    finally:
        _ACTIVE.reset(token)


def load_document(path: str | Path | None = None) -> dict:
    """The calibration document (schema checked)."""
    path = Path(path) if path is not None else active_path()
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


def default_params() -> RoverParams:
    """The calibration in use's parameters (:func:`active_path`; each file read once)."""
    return _params_for(active_path())


@lru_cache(maxsize=8)
def _params_for(path: Path) -> RoverParams:
    return load_params(path)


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


def _document() -> dict:
    return _document_for(active_path())


@lru_cache(maxsize=8)
def _document_for(path: Path) -> dict:
    return load_document(path)


def envelope(doc: dict | None = None):
    """The operating envelope the calibration claims (:class:`analytic_model.envelope.Envelope`),
    designed by ``mujoco-rover calibrate`` from its designed manoeuvre set, or None where the
    document holds none."""
    from .envelope import Envelope
    doc = doc if doc is not None else _document()
    block = doc.get("envelope")
    return Envelope.from_dict(block["bounds"]) if block else None
