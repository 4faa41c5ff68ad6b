"""Run outputs: ``timeseries.csv``, ``summary.json`` and the figures (README "Output files").

The output folder is written whole or not at all (:func:`staged_folder`, on
:func:`mujoco_rover.folders.publish_folder`): everything goes into a temporary sibling folder that
is renamed into place at the end, so a failed run never leaves a half-written folder.
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path
from typing import Iterator

import numpy as np

from .folders import FolderError as OutputError   # the output folder cannot be used (one line)
from .onboard_inputs import (DETECTOR_EXTRA, detector_columns,  # noqa: F401 (re-exported)
                             detector_extra, detector_settings, onboard_diagnosis_for,
                             run_thresholds)
from .folders import current_umask, publish_folder  # noqa: F401  (current_umask: for callers)
from . import mission
from .runner import RunResult

SUMMARY_SCHEMA = "mujoco-rover.summary/1"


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


def _json_time(v: float | None) -> float | None:
    """A tick time for JSON: ``k * dt`` carries rounding (30.970000000000002); ticks are whole
    milliseconds or coarser, so nine decimals keep every digit that means something."""
    return None if v is None or not math.isfinite(v) else round(float(v), 9)


def summarise(result: RunResult, model_path: Path | None = None,
              overrides: dict | None = None, mission_reference_m: float | None = None) -> dict:
    """The content of ``summary.json`` (deterministic: no wall times, no dates).

    ``overrides`` records what the command line replaced in the scenario it was given
    (``faults``, ``duration_s``, ``seed``, ``noise``: exactly the flags given, in the form of
    ``scenario``'s keys); ``scenario`` holds the scenario as run. ``mission_reference_m`` is the
    fault-free twin's ``cross_track_p95_m`` (:func:`mujoco_rover.pipeline.twin_reference`), from
    which the ``mission`` block's ``recovered_s`` is found (null without it)."""
    s = result.scenario
    lo, hi = result.ctrl_range
    at_limit = (np.abs(result.u_a - lo) < 1e-9) | (np.abs(result.u_a - hi) < 1e-9)
    reached = np.isfinite(result.reached_s)
    pos_true = result.x[:, 3:5]
    summary = {
        "schema": SUMMARY_SCHEMA,
        "scenario": s.to_dict(),
        "overrides": dict(overrides or {}),
        "ticks": int(len(result.t)),
        "control_period_s": float(result.t[1] - result.t[0]) if len(result.t) > 1 else s.control_period_s,
        "waypoints": {
            "count": int(len(result.waypoints)),
            "reached": int(reached.sum()),
            "all_reached": bool(reached.all()),
            "reached_s": [_json_time(v) for v in result.reached_s],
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
        # issue 31: the mission's outcome from the true pose (mujoco_rover.mission)
        "mission": mission.of_result(result, mission_reference_m)[0],
    }
    if result.genisa is not None:
        summary["genisa"] = result.genisa
    if result.conditions is not None:
        summary["conditions"] = result.conditions
    if model_path is not None:
        summary["model"] = {
            "path": Path(model_path).name,
            "sha256": hashlib.sha256(Path(model_path).read_bytes()).hexdigest(),
        }
    import mujoco
    from analytic_model import calibration
    summary["mujoco_version"] = mujoco.__version__
    # The release the onboard model and thresholds were fitted on: a run on another release
    # says so once on stderr (README, "MuJoCo version").
    summary["calibration_mujoco_version"] = calibration.load_document().get("mujoco_version")
    return summary


DIAGNOSIS_SCHEMA = "mujoco-rover.diagnosis/1"


def diagnose(result: RunResult, thresholds: dict[str, float] | None = None) -> dict:
    """The content of ``diagnosis.json``: the onboard detector's verdict on a run.

    The verdict is the ``combined`` detector's (:data:`analytic_model.detect.METHODS`), framed
    by the injected faults, GENISA's statistics and the evaluation settings. Thresholds default
    to the shipped calibration's (``mujoco-rover calibrate`` derives them).
    """
    from analytic_model import calibration, evaluation, missing
    from analytic_model.detect import combined
    from analytic_model.envelope import diagnosis_block
    settings = detector_settings(result, thresholds)
    doc = {
        "schema": DIAGNOSIS_SCHEMA,
        "faults_injected": [f.to_dict() for f in result.scenario.faults],
        # channels that reported NaN, as the onboard side sees them in y (analytic_model.missing)
        "sensors_stopped": missing.stopped_sensors(result.y, result.t),
        **combined(detector_columns(result), result.t, settings.thresholds,
                   extra=detector_extra(result, settings)),
        "genisa": {k: result.genisa[k] for k in ("mean_iterations", "max_iterations",
                                                  "nonconverged_steps", "bound_steps",
                                                  "yaw_stuck_steps", "saturated_steps",
                                                  "out_of_reach_steps")}
        if result.genisa else None,
        "evaluation": {"persistence_s": evaluation.PERSISTENCE_S, "warmup_s": evaluation.WARMUP_S,
                       "cusum_drift": evaluation.CUSUM_DRIFT,
                       "pose_horizon_s": evaluation.POSE_HORIZON_S,
                       "noise": result.scenario.noise,
                       "isolation_window_s": evaluation.ISOLATION_WINDOW_S,
                       "onset_lookback_s": evaluation.ONSET_LOOKBACK_S,
                       "magnitude_window_s": evaluation.MAGNITUDE_WINDOW_S,
                       "dropout_s": evaluation.DROPOUT_S},
    }
    # The envelope the model and the detector claim (issue 33), judged on the measurements.
    dt = result.scenario.control_period_s
    held = evaluation.held_ticks(evaluation.context_index(detector_extra(result), len(result.t), dt),
                                  dt)
    doc = diagnosis_block(doc, result.y[:, 0], result.y[:, 2], dt, calibration.envelope(),
                          "calibration", held=held)
    if result.scenario.adapt:     # the onboard model's estimates of the conditions, last
        from analytic_model import adapt
        from .onboard_inputs import adapt_settings
        doc["adaptation"] = adapt.summary(result.extra, adapt_settings(result.scenario))
    return doc


def cut_result(result: RunResult, t_cut: float) -> RunResult:
    """What the onboard side had at tick ``t_cut``: the run's log up to it, inclusive, and the
    onboard FDI run again on that alone, as :func:`mujoco_rover.runner.run` runs it (so GENISA's
    step from the last tick, which needs the next measurement, is not taken: its ``r_u`` row is
    NaN). The contract of a finding's ``decided_s`` (docs/detection.md, "When a verdict is
    decided"): :func:`diagnose` of the run cut there gives the same finding."""
    import dataclasses

    from analytic_model import calibration

    from .rovers import calibration_context
    from .onboard_inputs import fdi_columns_for
    k = int(np.searchsorted(result.t, t_cut - 1e-9)) + 1
    sl = {name: getattr(result, name)[:k] for name in
          ("t", "x", "y", "u", "u_a", "speed_d", "heading_d", "active_wp", "y_aux",
           "motor_force", "wheel_speed", "y_current") if getattr(result, name) is not None}
    s = result.scenario
    dt = s.control_period_s
    with calibration_context(s.rover):
        params = calibration.default_params()
    lo, hi = (float(v) for v in result.ctrl_range)
    cols, genisa = fdi_columns_for(s, params, sl["y"], sl["u"], (lo, hi),
                                   y_aux=sl.get("y_aux"), y_current=sl.get("y_current"))
    return dataclasses.replace(result, extra=dict(cols), genisa=genisa, **sl)


def onboard_diagnosis(result: RunResult, thresholds: dict[str, float] | None = None):
    """A fresh onboard diagnosis (:class:`analytic_model.onboard.OnboardDiagnosis`) set up for
    ``result``'s rover, sensors and control period as the rover runs it
    (:func:`onboard_diagnosis_for`). Feed it inside the rover's calibration context
    (:func:`mujoco_rover.rovers.calibration_context`; the detector's normalisation is the
    context's), as :func:`replay_onboard` does."""
    return onboard_diagnosis_for(result.scenario, result.ctrl_range, thresholds=thresholds)


def stream_mismatch(od, diagnosis: dict) -> str | None:
    """Where the onboard object's closed verdict differs from ``diagnosis`` (``diagnosis.json``'s
    content), in one line; None where they agree (the alarm, every finding's location, kind,
    onset, size and ``decided_s``, and the candidates)."""
    d = od.diagnosis()
    keys = ("location", "kind", "onset_s", "magnitude", "decided_s")
    if d["alarm"]["first_s"] != diagnosis["alarm"]["first_s"]:
        return f"alarm at {d['alarm']['first_s']} s, diagnosis.json {diagnosis['alarm']['first_s']} s"
    a = [{k: f[k] for k in keys} for f in d["diagnosis"]]
    b = [{k: f[k] for k in keys} for f in diagnosis["diagnosis"]]
    if a != b:
        return f"findings {a}, diagnosis.json {b}"
    if d["isolation"]["candidates"] != diagnosis["isolation"]["candidates"]:
        return (f"candidates {d['isolation']['candidates']}, diagnosis.json "
                f"{diagnosis['isolation']['candidates']}")
    return None


def replay_onboard(result: RunResult, until_s: float | None = None, on_tick=None,
                   close: bool = True):
    """The onboard diagnosis fed ``result``'s log tick by tick (up to ``until_s``, inclusive,
    if given) and, with ``close``, closed. ``on_tick(k, diagnosis, events)`` is called after
    each tick. Returns the :class:`analytic_model.onboard.OnboardDiagnosis`."""
    from .rovers import calibration_context
    od = onboard_diagnosis(result)
    n = len(result.t) if until_s is None else \
        int(np.searchsorted(result.t, until_s - 1e-9)) + 1
    aux, cur = result.y_aux, result.y_current
    with calibration_context(result.scenario.rover):
        for k in range(n):
            ev = od.step(result.y[k], result.u[k], float(result.t[k]),
                         accel=None if aux is None else aux[k, :2],
                         wheel_speed=None if aux is None or cur is None else aux[k, 2:],
                         current=None if aux is None or cur is None else cur[k])
            if on_tick is not None:
                on_tick(k, od, ev)
        if close:
            od.close()
    return od


def write_summary(summary: dict, path: Path) -> None:
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(summary, fh, indent=2, allow_nan=False)
        fh.write("\n")


def write_run(result: RunResult, folder: Path, plots: bool = True,
              overrides: dict | None = None,
              mission_reference_m: float | None = None) -> dict | None:
    """Everything a run folder holds: timeseries.csv, summary.json, diagnosis.json, figures.
    ``overrides`` and ``mission_reference_m`` as :func:`summarise`. Returns the diagnosis (None
    for a run without the onboard FDI)."""
    from .rovers import calibration_context, describe, resolve
    rover = resolve(result.scenario.rover)
    write_timeseries(result, folder / "timeseries.csv")
    with calibration_context(result.scenario.rover):    # the rover's calibration and design
        summary = summarise(result, rover.mjcf, overrides, mission_reference_m)
        summary["rover"] = describe(rover)     # name, MJCF sha256, the calibration used
        write_summary(summary, folder / "summary.json")
        diagnosis = None
        if result.extra:
            diagnosis = diagnose(result)
            if result.fdir is not None:     # closed-loop FDIR: what it did (docs/fdir.md)
                diagnosis["responses"] = list(result.fdir.responses)
            write_summary(diagnosis, folder / "diagnosis.json")
        if plots:
            from .plots import write_figures
            write_figures(result, folder, diagnosis)
    return diagnosis


#: What a run folder may hold: ``write_run``'s files and figures (``plots.write_figures``) and
#: ``--video``'s video.
RUN_FILES = frozenset({"summary.json", "timeseries.csv", "diagnosis.json", "video.mp4",
                       "trajectory.png", "voltages.png", "output_residuals.png",
                       "input_residuals.png", "detector.png"})
#: The first line of a paper folder's ``report.md`` (``mujoco_rover.paper``).
PAPER_REPORT_TITLE = "# The paper reproduced across the MuJoCo model-mismatch gap"
#: A paper folder's layout (``mujoco_rover.paper`` writes it; here so that checking a folder
#: does not import the paper): its run folders, one per scenario, ...
PAPER_SCENARIOS = ("paper-nominal", "paper-input-fault", "paper-sensor-fault")
#: ... the detector's view of each run (``plots.plot_detector``), beside the paper's figures ...
PAPER_DETECTOR_FIGURES = {"paper-nominal": "fig_detector_nominal.png",
                          "paper-input-fault": "fig_detector_input_fault.png",
                          "paper-sensor-fault": "fig_detector_sensor_fault.png"}
#: ... and every figure it holds (``paper._figures`` draws exactly these).
PAPER_FIGURES = ("fig2a_trajectory.png", "fig2b_voltages.png", "fig4a_trajectory_input_fault.png",
                 "fig4b_voltages_input_fault.png", "fig5a_trajectory_sensor_fault.png",
                 "fig5b_voltages_sensor_fault.png", "fig7a_input_fault.png",
                 "fig9a_input_fault.png", "fig7b_sensor_fault.png", "fig9b_sensor_fault.png",
                 *PAPER_DETECTOR_FIGURES.values())


def _foreign_entry(folder: Path, nested: bool = False) -> str | None:
    """Why ``folder`` is not an output folder this program wrote, or None if it is one.

    A run folder holds a ``summary.json`` of this program's schema and only the files a run
    writes (:data:`RUN_FILES`); a paper folder holds its ``report.md``, its figures and its
    three run folders (``mujoco_rover.paper``). Anything else (a user's file, another
    subfolder, a link) makes it someone else's.
    """
    summary, report = folder / "summary.json", folder / "report.md"
    if summary.is_symlink() or report.is_symlink():
        return f"its {'summary.json' if summary.is_symlink() else 'report.md'} is a link"
    if summary.is_file():
        try:
            ok = json.loads(summary.read_text(encoding="utf-8")).get("schema") == SUMMARY_SCHEMA
        except (OSError, ValueError, AttributeError, RecursionError):   # not ours, whatever it is
            ok = False
        if not ok:
            return "its summary.json is not a mujoco-rover summary"
        allowed, subfolders = RUN_FILES, ()
    elif not nested and report.is_file():
        try:
            with open(report, encoding="utf-8") as fh:
                paper = fh.readline().rstrip("\n") == PAPER_REPORT_TITLE
        except (OSError, ValueError):
            paper = False
        if not paper:
            return "its report.md is not a mujoco-rover paper report"
        allowed, subfolders = {"report.md", *PAPER_FIGURES}, PAPER_SCENARIOS
    else:
        return "it holds no mujoco-rover summary.json or paper report.md"
    for entry in sorted(folder.iterdir()):
        name = entry.name
        if entry.is_symlink():
            return f"it holds the link {name!r}"
        if entry.is_file() and name in allowed:
            continue
        if entry.is_dir() and name in subfolders:
            why = _foreign_entry(entry, nested=True)
            if why is None:
                continue
            return f"its run folder {name!r} is not one any more: {why}"
        return f"it holds {name!r}, not one of the files mujoco-rover writes there"
    return None


def staged_folder(out: Path) -> Iterator[Path]:
    """Yield a temporary folder beside ``out``; on success it replaces ``out``
    (:func:`mujoco_rover.folders.publish_folder`).

    An existing ``out`` is replaced only if it is empty or an output folder this program wrote
    and nothing else (:func:`_foreign_entry`): checked before the run and again, after moving it
    aside, at the end (a file added meanwhile is not deleted: the run's results are then left in
    the temporary folder, named in the error). Anything else is refused, so a typo cannot delete
    a user's files; so are the current folder and its ancestors. Filesystem errors are
    :class:`OutputError` too, and leave an existing ``out`` as it was; a failed run leaves no
    folder behind, nor the parent folders made for it.
    """
    return publish_folder(out, foreign=_foreign_entry)
