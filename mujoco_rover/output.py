"""Run outputs: ``timeseries.csv``, ``summary.json`` and the figures (README "Output files").

The output folder is written whole or not at all: everything goes into a temporary sibling
folder that is renamed into place at the end, so a failed run never leaves a half-written folder.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

import numpy as np

from .runner import RunResult

SUMMARY_SCHEMA = "mujoco-rover.summary/1"


class OutputError(ValueError):
    """The output folder cannot be used (one line for the user)."""


def write_timeseries(result: RunResult, path: Path) -> None:
    """``timeseries.csv``: a header row, then one row per control tick.

    Floats are written with 10 significant digits (``%.10g``): a deterministic text form, far
    finer than any signal's noise or mismatch.
    """
    names, table = result.columns()
    with open(path, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(",".join(names) + "\n")
        np.savetxt(fh, table, fmt="%.10g", delimiter=",")


def _json_float(v: float) -> float | None:
    return None if not math.isfinite(v) else float(v)


def summarise(result: RunResult, model_path: Path | None = None) -> dict:
    """The content of ``summary.json`` (deterministic: no wall times, no dates)."""
    s = result.scenario
    lo, hi = result.ctrl_range
    at_limit = (np.abs(result.u_a - lo) < 1e-9) | (np.abs(result.u_a - hi) < 1e-9)
    reached = np.isfinite(result.reached_s)
    pos_true = result.x[:, 3:5]
    summary = {
        "schema": SUMMARY_SCHEMA,
        "scenario": s.to_dict(),
        "ticks": int(len(result.t)),
        "control_period_s": float(result.t[1] - result.t[0]) if len(result.t) > 1 else s.control_period_s,
        "waypoints": {
            "count": int(len(result.waypoints)),
            "reached": int(reached.sum()),
            "all_reached": bool(reached.all()),
            "reached_s": [_json_float(v) for v in result.reached_s],
            "acceptance_radius_m": s.guidance.acceptance_radius_m,
        },
        "voltages": {
            "ctrl_range_v": [float(lo), float(hi)],
            "commanded_min_v": [float(v) for v in result.u.min(axis=0)],
            "commanded_max_v": [float(v) for v in result.u.max(axis=0)],
            "applied_at_limit_ticks": int(at_limit.any(axis=1).sum()),
        },
        "final_state": {n: float(v) for n, v in zip(("u", "v", "r", "x", "y", "psi"), result.x[-1])},
        "path_length_m": float(np.hypot(*np.diff(pos_true, axis=0).T).sum()),
    }
    if result.genisa is not None:
        summary["genisa"] = result.genisa
    if model_path is not None:
        summary["model"] = {
            "path": Path(model_path).name,
            "sha256": hashlib.sha256(Path(model_path).read_bytes()).hexdigest(),
        }
    try:
        import mujoco
        summary["mujoco_version"] = mujoco.__version__
    except ImportError:  # pragma: no cover - the system always has mujoco
        pass
    return summary


DIAGNOSIS_SCHEMA = "mujoco-rover.diagnosis/1"


def diagnose(result: RunResult, thresholds: dict[str, float] | None = None) -> dict:
    """The content of ``diagnosis.json``: the onboard detector's verdict on a run.

    Thresholds default to the shipped calibration's (``mujoco-rover calibrate`` derives them).
    """
    from analytic_model import calibration, evaluation
    if thresholds is None:
        thresholds = calibration.load_document().get("thresholds")
        if thresholds is None:
            raise OutputError("the calibration file holds no thresholds: run `mujoco-rover calibrate`")
    cols = {n: result.extra[n] for n in evaluation.RESIDUALS}
    ev = evaluation.evaluate(cols, result.t, thresholds, yaw_stuck=result.extra.get("genisa.yaw_stuck"))
    return {
        "schema": DIAGNOSIS_SCHEMA,
        "faults_injected": [{"location": f.location, "magnitude": f.magnitude, "onset_s": f.onset_s}
                            for f in result.scenario.faults],
        "alarm": {"raised": ev.alarm, "first_s": ev.first_alarm_s},
        "diagnosis": [f.to_dict() for f in ev.findings],
        "signature": ev.signature,
        "isolation": {"isolated": bool(ev.findings) or not ev.alarm, "candidates": ev.candidates},
        "residuals": {n: {"threshold": float(thresholds[n]), "window_s": evaluation.WINDOW_S[n],
                          "fired_s": ev.fired_s[n]} for n in evaluation.RESIDUALS},
        "genisa": {k: result.genisa[k] for k in ("mean_iterations", "max_iterations",
                                                  "nonconverged_steps", "bound_steps",
                                                  "yaw_stuck_steps", "saturated_steps")}
        if result.genisa else None,
        "evaluation": {"persistence_s": evaluation.PERSISTENCE_S, "warmup_s": evaluation.WARMUP_S,
                       "threshold_margin": evaluation.MARGIN,
                       "isolation_window_s": evaluation.ISOLATION_WINDOW_S,
                       "onset_lookback_s": evaluation.ONSET_LOOKBACK_S,
                       "magnitude_window_s": evaluation.MAGNITUDE_WINDOW_S},
    }


def write_summary(summary: dict, path: Path) -> None:
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(summary, fh, indent=2, allow_nan=False)
        fh.write("\n")


def write_run(result: RunResult, folder: Path, plots: bool = True) -> None:
    """Everything a run folder holds: timeseries.csv, summary.json, diagnosis.json, figures."""
    from .plant import default_model_path
    write_timeseries(result, folder / "timeseries.csv")
    write_summary(summarise(result, default_model_path()), folder / "summary.json")
    if result.extra:
        write_summary(diagnose(result), folder / "diagnosis.json")
    if plots:
        from .plots import write_figures
        write_figures(result, folder)


@contextmanager
def staged_folder(out: Path) -> Iterator[Path]:
    """Yield a temporary folder beside ``out``; on success it replaces ``out`` atomically.

    An existing ``out`` is replaced only if it is empty or an earlier run folder (it holds a
    ``summary.json``); anything else is refused, so a typo cannot delete a user's folder.
    """
    out = Path(out)
    if out.exists():
        if not out.is_dir():
            raise OutputError(f"--out {str(out)!r} exists and is not a folder")
        if any(out.iterdir()) and not ((out / "summary.json").is_file() or (out / "report.md").is_file()):
            raise OutputError(f"--out {str(out)!r} exists and is not an earlier run folder; choose another")
    parent = out.parent if str(out.parent) else Path(".")
    try:
        parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=parent))
    except OSError as e:
        raise OutputError(f"cannot create the output folder {str(out)!r}: {e.strerror}") from None
    try:
        yield tmp
        if out.exists():
            shutil.rmtree(out)
        os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
