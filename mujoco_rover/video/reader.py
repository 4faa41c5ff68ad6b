"""The run folder as the video reads it: ``timeseries.csv``, ``summary.json`` and (optional)
``diagnosis.json``, in :func:`read_run` (the one entry point: the rest of the package sees only
its :class:`_Run`), and the helpers that read summary.json's fault records.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..folders import RunFolderError, read_run as read_folder
from .errors import VideoError

REQUIRED_COLUMNS = ("t", "x.x", "x.y", "x.psi", "y.x", "y.y", "y.psi")
GHOST_COLUMNS = ("yhat_ol.x", "yhat_ol.y", "yhat_ol.psi")
CHART_COLUMNS = ("r_u.left", "r_u.right", "r_y.x", "r_y.y", "r_y.psi")
#: Drawn on the chart when present (older run folders may lack them).
CHART_OPTIONAL_COLUMNS = ("r_y.u", "r_y.v", "r_y.r")
OPTIONAL_COLUMNS = ("x.u", "x.r", "ref.waypoint")


@dataclass
class _Run:
    name: str
    dt: float
    n: int
    cols: dict[str, np.ndarray]
    waypoints: np.ndarray
    acceptance_m: float
    faults: list[dict]
    thresholds: dict[str, float]
    windows: dict[str, float]
    alarm_s: float | None
    findings: list[dict]
    #: first firing time per residual that fired (diagnosis.json ``residuals.<name>.fired_s``), s
    fired: dict[str, float] = field(default_factory=dict)
    #: start-up time the detector ignores (diagnosis.json ``evaluation.warmup_s``), s
    warmup_s: float | None = None
    #: the scenario's operating conditions (summary.json ``scenario.conditions``) and the
    #: route's region they were built over; None for the default conditions
    conditions: dict | None = None
    region: tuple | None = None
    #: the rover that ran (``scenario.rover``; absent from older folders: the Jackal)
    rover: str = "jackal"
    #: what the detector tested (:func:`mujoco_rover.plots.decision_stages`: per watch, per
    #: residual, the statistic against its threshold); None for a folder without the detector's
    #: columns or a diagnosis.json of today's form
    stages: list | None = None

    @property
    def duration_s(self) -> float:
        return self.n * self.dt

    def has(self, names) -> bool:
        return all(c in self.cols for c in names)


def _diagnosis(diagnosis: dict | None, summary: dict) -> dict:
    """Thresholds, smoothing windows and firing times per residual, the alarm time, the
    isolated faults and the warm-up, from ``diagnosis.json`` (``{"residuals": {name:
    {"threshold", "window_s", "fired_s"}}, "alarm": {"raised", "first_s"}, "diagnosis":
    [{"location", "magnitude", "onset_s"}], "evaluation": {"warmup_s"}}``), else from
    ``summary.json`` (``summary["diagnosis"]`` if a dict, or its top level); all optional.
    Returns the keyword arguments of :class:`_Run` they fill."""
    if diagnosis is not None:
        doc = diagnosis
    elif isinstance(summary.get("diagnosis"), dict):
        doc = summary["diagnosis"]
    else:
        doc = summary
    thresholds, windows, fired = {}, {}, {}
    res = doc.get("residuals")
    if isinstance(res, dict):
        for k, v in res.items():
            if not isinstance(v, dict):
                continue
            # the residual-unit level that fires within 1 s (the CUSUM threshold is in
            # spread-ticks); older folders hold the threshold in residual units
            th = _num(v.get("level", v.get("threshold")), math.nan)
            win = _num(v.get("window_s"), math.nan)
            if math.isfinite(th) and th > 0:
                thresholds[str(k)] = th
            if math.isfinite(win) and win > 0:
                windows[str(k)] = win
            f = _num(v.get("fired_s"), math.nan)
            if math.isfinite(f):
                fired[str(k)] = f
    alarm_s = None
    alarm = doc.get("alarm")
    if isinstance(alarm, dict) and alarm.get("raised", True):
        first = alarm.get("first_s")
        if isinstance(first, (int, float)) and math.isfinite(first):
            alarm_s = float(first)
    found = doc.get("diagnosis")
    findings = [f for f in found if isinstance(f, dict)] if isinstance(found, list) else []
    ev = doc.get("evaluation")
    warm = _num(ev.get("warmup_s"), math.nan) if isinstance(ev, dict) else math.nan
    return {"thresholds": thresholds, "windows": windows, "alarm_s": alarm_s,
            "findings": findings, "fired": fired,
            "warmup_s": warm if math.isfinite(warm) and warm > 0 else None}


def read_run(run_dir: Path) -> _Run:
    """The run folder ``run_dir`` as the video needs it; raises :class:`VideoError`."""
    try:    # the one reader of a run folder: missing files, columns, rows, one line each
        folder = read_folder(Path(run_dir), columns=REQUIRED_COLUMNS,
                             optional=GHOST_COLUMNS + CHART_COLUMNS + CHART_OPTIONAL_COLUMNS
                             + OPTIONAL_COLUMNS)
    except RunFolderError as e:
        raise VideoError(str(e)) from None
    run_dir, summary, cols = folder.path, folder.summary, folder.columns
    try:
        n = int(summary["ticks"])
        dt = float(summary["control_period_s"])
        scen = summary["scenario"]
        waypoints = np.array(scen["waypoints"], dtype=float).reshape(-1, 2)
        faults = list(scen.get("faults", []))
        name = str(scen.get("name", run_dir.name))
        acc = float(summary.get("waypoints", {}).get(
            "acceptance_radius_m", scen.get("guidance", {}).get("acceptance_radius_m", 1.0)))
    except (KeyError, TypeError, ValueError) as e:
        raise VideoError(f"summary.json lacks or garbles {e} (ticks, control_period_s, "
                         f"scenario.waypoints needed)") from None
    if n < 1 or not (math.isfinite(dt) and dt > 0):
        raise VideoError(f"summary.json: ticks {n} and control_period_s {dt:g} describe no run")

    if folder.ticks != n:
        raise VideoError(f"timeseries.csv has {folder.ticks} rows but summary.json says {n} ticks")
    # the sensed pose y.* may be NaN where a sensor stopped reporting (a dropout: nothing to
    # draw there, analytic_model.missing); time and the true pose may not
    for c in (c for c in REQUIRED_COLUMNS if not c.startswith("y.")):
        if not np.isfinite(cols[c]).all():
            raise VideoError(f"timeseries.csv: column {c} has non-finite values")
    cond = scen.get("conditions") if isinstance(scen.get("conditions"), dict) else None
    region = None
    if cond is not None:
        from ..conditions import region_of
        region = region_of(scen.get("start", [0.0, 0.0, 0.0]), waypoints)
    return _Run(name=name, dt=dt, n=n, cols=cols, waypoints=waypoints, acceptance_m=acc,
                faults=faults, **_diagnosis(folder.diagnosis, summary), conditions=cond,
                region=region, rover=str(scen.get("rover", "jackal")),
                stages=_stages(run_dir, folder.diagnosis))


def _stages(run_dir: Path, diagnosis: dict | None) -> list | None:
    """The statistics the detector tested (:func:`mujoco_rover.plots.decision_stages`, from
    the folder's residual and detector columns), or None where the folder lacks them (no
    diagnosis.json, one of another form, or no residual columns). Raises :class:`VideoError`
    where diagnosis.json records a decision its residuals do not give."""
    from analytic_model.evaluation import RESIDUALS
    res = (diagnosis or {}).get("residuals")
    if not isinstance(res, dict) or set(res) != set(RESIDUALS) or \
            not isinstance(diagnosis.get("evaluation"), dict) or \
            not all(isinstance(v, dict) and "threshold" in v for v in res.values()):
        return None
    from ..plots import DiagnosisMismatch, folder_stages
    try:
        return folder_stages(run_dir, diagnosis)
    except RunFolderError:
        return None     # an older folder without the detector's columns: no statistics
    except DiagnosisMismatch as e:
        raise VideoError(f"{run_dir}: {e}") from None
    except (KeyError, TypeError, ValueError) as e:
        raise VideoError(f"{run_dir}/diagnosis.json: cannot read the detector's thresholds "
                         f"({type(e).__name__}: {e})") from None



#: The name the package used before :func:`read_run` (benchmarks call it).
_load_run = read_run


def _num(v, default: float) -> float:
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else default


def _fault_spec(f):
    """The :class:`~mujoco_rover.faults.FaultSpec` of a summary.json fault, or None if the
    record is not one."""
    from ..faults import FaultSpecError, fault_from_dict
    if not isinstance(f, dict):
        return None
    try:
        return fault_from_dict(f)
    except (FaultSpecError, TypeError):
        return None


def _fault_label(f) -> str:
    """A summary.json fault as its ``--fault`` spec (``location=magnitude@onset`` for an
    offset step, ``sensor.x:stuck@40`` ...)."""
    spec = _fault_spec(f)
    if spec is not None:
        return str(spec)
    if not isinstance(f, dict):
        return str(f)
    return (f"{f.get('location', '?')}={_num(f.get('magnitude'), math.nan):g}"
            f"@{_num(f.get('onset_s'), math.nan):g}")


def _fault_active(f, t: float) -> bool:
    """Whether a summary.json fault acts at ``t`` (its onset passed, for a record that is not
    a fault spec)."""
    spec = _fault_spec(f)
    if spec is not None:
        return spec.active(t)
    return t >= _num(f.get("onset_s") if isinstance(f, dict) else None, math.inf)

