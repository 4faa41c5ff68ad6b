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
#: An FDIR run's navigation pose (the pose guidance read: FDIR's estimate where it replaces
#: or corrects a sensor; :data:`mujoco_rover.runner.FDIR_COLUMNS`).
NAV_COLUMNS = ("nav.x", "nav.y", "nav.psi")
#: The FDIR mode in force per tick (analytic_model.fdir.MODE_CODES); only FDIR runs have it.
FDIR_COLUMN = "fdir.mode"
#: The motor-power command of an FDIR run (1 on, 0 cut; mujoco_rover.runner.FDIR_COLUMNS).
POWER_COLUMN = "u.motor_power"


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
    #: diagnosis.json ``responses`` of an FDIR run (the records, in time order); empty without
    responses: list[dict] = field(default_factory=list)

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
                             + OPTIONAL_COLUMNS + NAV_COLUMNS + (POWER_COLUMN, FDIR_COLUMN))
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
                stages=_stages(run_dir, folder.diagnosis),
                responses=_responses(folder.diagnosis, cols))


def _responses(diagnosis: dict | None, cols: dict) -> list[dict]:
    """diagnosis.json ``responses`` (records with a numeric ``t_s`` and a ``response`` name),
    sorted by time; raises :class:`VideoError` where an FDIR run's ``fdir.mode`` column holds
    a code :data:`analytic_model.fdir.MODE_CODES` does not know (the banner could not name
    it)."""
    if FDIR_COLUMN in cols:
        from analytic_model.fdir import MODE_CODES
        codes = cols[FDIR_COLUMN]
        bad = ~np.isin(codes, list(MODE_CODES.values()))
        if bad.any():
            raise VideoError(f"timeseries.csv: column {FDIR_COLUMN} holds "
                             f"{codes[bad][0]:g}, not a mode code {sorted(MODE_CODES.values())}")
    recs = (diagnosis or {}).get("responses")
    if not isinstance(recs, list):
        return []
    out = [r for r in recs if isinstance(r, dict) and isinstance(r.get("response"), str)
           and math.isfinite(_num(r.get("t_s"), math.nan))]
    return sorted(out, key=lambda r: float(r["t_s"]))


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



#: The unit of a compensation's or correction's estimate, by the finding's location (an input
#: offset in volts; a sensor's in that channel's unit, analytic_model.fdir.CHANNELS).
_UNITS = {"input": "V", "sensor.x": "m", "sensor.y": "m", "sensor.psi": "rad",
          "sensor.u": "m/s", "sensor.v": "m/s", "sensor.r": "rad/s"}
#: The banner's words per mode (analytic_model.fdir.MODE_CODES' names).
_BANNER = {"nominal": "NOMINAL", "compensate": "COMPENSATING", "correct": "CORRECTING",
           "exclude": "DEAD RECKONING", "reallocate": "REALLOCATING", "hold": "SAFE STOP"}


def mode_banner(run: _Run, k: int, t: float) -> str | None:
    """The FDIR mode banner of the frame at tick ``k`` (time ``t``, s), or None for a run
    without FDIR (no ``fdir.mode`` column).

    The mode is the run's own record of it, ``fdir.mode`` at tick ``k`` (the highest active
    response); the detail is that of the latest ``responses`` record of that mode at or before
    ``t``: ``COMPENSATING input.left -1.05 V``, ``CORRECTING sensor.x +0.50 m``,
    ``DEAD RECKONING x`` (the excluded channel), ``REALLOCATING motor.fl``, ``SAFE STOP``;
    ``NOMINAL`` before any response and after a restore. Where the run's ``u.motor_power`` is
    0 at that tick: ``SAFE STOP, POWER CUT`` (the hold's cut), else ``POWER CUT`` (the park's
    cut at the last waypoint)."""
    col = run.cols.get(FDIR_COLUMN)
    if col is None:
        return None
    text = _mode_text(run, col, k, t)
    power = run.cols.get(POWER_COLUMN)
    if power is not None and power[min(max(int(k), 0), run.n - 1)] == 0.0:
        # nothing reaches the motors: a response's detail no longer acts (and the longest
        # detail with the words would not fit the 3D view at 640x360)
        return "SAFE STOP, POWER CUT" if text == _BANNER["hold"] else "POWER CUT"
    return text


def _mode_text(run: _Run, col, k: int, t: float) -> str:
    """:func:`mode_banner`'s text of the mode in force at tick ``k``."""
    from analytic_model.fdir import MODE_CODES
    code = int(col[min(max(int(k), 0), run.n - 1)])
    name = next(m for m, c in MODE_CODES.items() if c == code)
    word = _BANNER.get(name, name.upper())
    if name in ("nominal", "hold"):
        return word
    # A record's t_s is rounded to 1e-6 s and the column's tick time to the CSV's digits: half
    # a tick's grace keeps the record of the tick that switched the mode.
    rec = None
    for r in run.responses:
        if float(r["t_s"]) > t + 0.5 * run.dt:
            break
        if r["response"] == name:
            rec = r
    if rec is None:
        return word
    f = rec.get("finding") if isinstance(rec.get("finding"), dict) else {}
    loc = str(f.get("location", "?"))
    if name == "exclude":
        return f"{word} {loc.split('.', 1)[1] if loc.startswith('sensor.') else loc}"
    if name == "reallocate":
        return f"{word} {loc}"
    est = _num(rec.get("estimate"), math.nan)
    if not math.isfinite(est):
        est = _num(f.get("magnitude"), math.nan)
    if not math.isfinite(est):
        return f"{word} {loc}"
    unit = _UNITS.get(loc, _UNITS.get(loc.split(".", 1)[0], ""))
    return f"{word} {loc} {est:+.2f} {unit}".rstrip()
