"""What the onboard side is given for a run, and how it is set up there.

One home for the testbed's side of the boundary between a run and the rover's onboard software
(:mod:`analytic_model`): the target filter a sensor preset gets, the detector's inputs read off
a run (:func:`detector_columns`, :func:`detector_extra`: the residuals and :data:`DETECTOR_EXTRA`)
or off a run folder (:func:`read_run_folder`), its settings (:func:`detector_settings`, the
thresholds of :func:`run_thresholds`) and the tick-form diagnosis built for a scenario
(:func:`onboard_diagnosis_for`). The runner, the run's outputs, the figures and the campaign's
scoring all read these from here; it imports none of them (a run's ``RunResult`` is named in
annotations only), so none of them circles back through another.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .folders import DIAGNOSIS, SUMMARY, TIMESERIES, read_run
from .folders import read_json
from .folders import FolderError as OutputError   # the output folder cannot be used (one line)
from .sensors import AUX_CHANNELS, PRESETS

if TYPE_CHECKING:
    from .runner import RunResult


#: Sensor presets whose onboard FDI uses the accelerometer-aided target filter
#: (:func:`target_filter`): every noisy one. With ``default`` the differenced velocities left
#: about 9 % of GENISA's steps unconverged (benchmarks/tools/genisa_noise.py: 90.75 % converged
#: against 99.58 % with the filter); the thresholds ``mujoco-rover calibrate`` derives from
#: ``default`` runs change with it, so the shipped calibration must be regenerated with it.
FILTERED_PRESETS: frozenset[str] = frozenset({"default", "field"})


def filter_for(noise: str, dt: float):
    """The accelerometer-aided target filter tuned to a sensor preset
    (:class:`analytic_model.targets.TargetFilter`), or None for ideal sensors.

    The rover's onboard software is tuned to the datasheets of the sensors it carries: the
    filter takes the preset's white figures for the accelerometer and the velocity sensor, the
    velocity's sample period, and as the bias prior the BMI088's zero-g offset (20 mg) whether
    or not the preset draws one.
    """
    from analytic_model.targets import TargetFilter
    p = PRESETS[noise]
    if not (p.u.sigma and p.ax.sigma):
        return None
    return TargetFilter(accel_sigma=p.ax.sigma, velocity_sigma=p.u.sigma,
                        velocity_period=p.u.period_ticks(dt), bias_sigma0=0.020 * 9.81)


def target_filter(noise: str, dt: float, adapt: bool = False):
    """The target filter the runner's onboard FDI uses with this preset: :func:`filter_for`
    for the presets in :data:`FILTERED_PRESETS`, else None (the paper's differenced
    velocities); with ``adapt`` (a scenario's ``[adapt] enabled``) with the grade states
    (:func:`analytic_model.adapt.grade_filter`)."""
    tf = filter_for(noise, dt) if noise in FILTERED_PRESETS else None
    if adapt:
        from analytic_model.adapt import grade_filter
        tf = grade_filter(tf)
    return tf


def adapt_settings(scenario):
    """The adaptation's settings for ``scenario``'s rover and sensors
    (:class:`analytic_model.adapt.AdaptSettings`): the defaults, with the output residuals'
    spreads from the rover's shipped detector design for the preset (its normalisation's
    ``straight`` context) and the noise floors (each residual's largest spread over the
    contexts the detector judges: :data:`analytic_model.adapt.JUDGED_CONTEXTS`; the larger
    side's for ``r_u``); none where the design holds no such preset."""
    from analytic_model import calibration
    from analytic_model.adapt import AdaptSettings
    from analytic_model.evaluation import CONTEXTS

    from .rovers import calibration_context
    with calibration_context(scenario.rover):
        try:
            _, norm = calibration.detector_design(scenario.noise)
        except ValueError:
            return AdaptSettings()
    from analytic_model.adapt import JUDGED_CONTEXTS
    i = CONTEXTS.index("straight")
    judged = [CONTEXTS.index(c) for c in JUDGED_CONTEXTS]

    def floor(*names):
        return max(float(norm.spread[n][j]) for n in names for j in judged)
    return AdaptSettings(output_spread=(float(norm.spread["r_y.u"][i]),
                                        float(norm.spread["r_y.r"][i])),
                         noise_floor=(floor("r_u.left", "r_u.right"), floor("r_y.u"),
                                      floor("r_y.v"), floor("r_y.r")))


def fdi_columns_for(scenario, params, Y, U, u_limits, y_aux=None, y_current=None,
                    open_loop=None):
    """The onboard FDI's residual columns of a log, as the runner computes them after the loop
    (:func:`analytic_model.batch.fdi_columns` with the preset's target filter), adapted to the
    conditions where the scenario asks it (``[adapt] enabled``:
    :func:`analytic_model.adapt.adapt_columns`, with the ``est.*`` columns). Returns
    ``(columns, genisa_stats)``."""
    from analytic_model import batch
    s = scenario
    dt = s.control_period_s
    accel = None if y_aux is None else y_aux[:, :2]
    cols, stats = batch.fdi_columns(params, dt, Y, U, u_limits=u_limits, accel=accel,
                                    target_filter=target_filter(s.noise, dt, s.adapt),
                                    wheel_speed=None if y_aux is None else y_aux[:, 2:],
                                    current=y_current, open_loop=open_loop)
    if s.adapt:
        from analytic_model import adapt
        lo, hi = u_limits
        cols = adapt.adapt_columns(params, dt, Y, U, accel, cols, adapt_settings(s),
                                   u_limit=min(-float(lo), float(hi)))
    return cols, stats


def run_thresholds(thresholds: dict[str, float] | None = None,
                   noise: str = "none") -> dict[str, float]:
    """``thresholds``, or the shipped calibration's CUSUM thresholds for the noise preset when
    None (:class:`OutputError` if it holds none for it)."""
    from analytic_model import calibration
    if thresholds is None:
        try:
            thresholds, _ = calibration.detector_design(noise)
        except ValueError as e:
            raise OutputError(str(e)) from None
    return thresholds


def detector_columns(result: RunResult) -> dict[str, np.ndarray]:
    """The residual columns a detector reads (:mod:`analytic_model.detect`)."""
    from analytic_model import evaluation
    return {n: result.extra[n] for n in evaluation.RESIDUALS}


#: The columns a detector may read beside the residuals (``extra``): the GENISA flags, and the
#: commanded voltages and measured yaw rate the normalisation's context is read from
#: (:func:`analytic_model.evaluation.context_index`), and the wheel encoders ``y.w_*`` (rad/s) that
#: refine an input side to a motor or a wheel (:mod:`analytic_model.wheels`), and the motor
#: currents ``y.i_*`` (A) the drivetrain's isolation reads (:mod:`analytic_model.detect.motors`),
#: and the open-loop model's yaw rate ``yhat_ol.r`` that confirms a sharp turn the gyro reports
#: (:func:`analytic_model.evaluation.context_index`).
#: ``extra["noise"]`` names the sensor preset (the detector design is per preset).
DETECTOR_EXTRA: tuple[str, ...] = ("genisa.yaw_stuck", "genisa.converged", "u.left", "u.right",
                                   "y.u", "y.r", "y.x", "y.y", "y.psi", "y.w_fl", "y.w_fr", "y.w_rl",
                                   "y.w_rr", "y.i_fl", "y.i_fr", "y.i_rl", "y.i_rr", "yhat_ol.r")


def held_residuals(noise: str, dt: float) -> tuple[str, ...]:
    """The channel residuals whose sensor, under the preset ``noise``, is sampled less often
    than every control tick (held between samples): what the detector's kinds must not read
    tick by tick (``analytic_model.evaluation.HELD_KEY``)."""
    preset = PRESETS.get(noise)
    if preset is None:
        return ()
    return tuple(f"r_y.{c}" for c in ("u", "v", "r", "x", "y", "psi")
                 if getattr(preset, c).period_ticks(dt) > 1)


def detector_settings(result: RunResult, thresholds: dict[str, float] | None = None):
    """The onboard detector's settings for a run (:class:`analytic_model.onboard.DetectorSettings`,
    the one object the one-pass form here and the tick form,
    :class:`analytic_model.onboard.OnboardDiagnosis`, read): the run's sensor preset, the
    thresholds (default: the shipped calibration's, :func:`run_thresholds`), the rover's motor
    voltage limit (V, the onboard side's own figure: its actuators' range) and the channels its
    sensors hold between samples (:func:`held_residuals`)."""
    return _settings(result.scenario, result.ctrl_range,
                     run_thresholds(thresholds, result.scenario.noise))


def _settings(s, ctrl_range, thresholds: dict[str, float]):
    from analytic_model.onboard import DetectorSettings
    lo, hi = (float(v) for v in ctrl_range)
    return DetectorSettings(s.noise, thresholds, min(-lo, hi),
                            held_residuals(s.noise, s.control_period_s))


def detector_extra(result: RunResult, settings=None) -> dict:
    """What a detector may read beside the residuals (:data:`DETECTOR_EXTRA`), those the run has,
    and the settings' entries (:meth:`analytic_model.onboard.DetectorSettings.constants`: the
    noise preset, :data:`analytic_model.evaluation.VOLTAGE_LIMIT_KEY`,
    :data:`analytic_model.evaluation.HELD_KEY`; default :func:`detector_settings`)."""
    out = {n: result.extra[n] for n in DETECTOR_EXTRA if n in result.extra}
    if settings is None:    # the thresholds are not read here: no calibration lookup
        settings = _settings(result.scenario, result.ctrl_range, {})
    out.update({"u.left": result.u[:, 0], "u.right": result.u[:, 1], "y.u": result.y[:, 0],
                "y.r": result.y[:, 2], "y.x": result.y[:, 3], "y.y": result.y[:, 4],
                "y.psi": result.y[:, 5], **settings.constants()})
    if result.y_aux is not None:
        out.update({f"y.{n}": result.y_aux[:, i] for i, n in enumerate(AUX_CHANNELS)
                    if n.startswith("w_")})
    if result.y_current is not None:
        out.update({f"y.i_{w}": result.y_current[:, i]
                    for i, w in enumerate(("fl", "fr", "rl", "rr"))})
    return out


def onboard_diagnosis_for(scenario, ctrl_range, params=None,
                          thresholds: dict[str, float] | None = None):
    """The onboard diagnosis for ``scenario`` on a plant with the voltage range ``ctrl_range``:
    the rover's calibrated model (or ``params``), :class:`analytic_model.onboard.DetectorSettings`
    as :func:`detector_settings` gives them, the voltage limits and the target filter."""
    from analytic_model import calibration
    from analytic_model.onboard import OnboardDiagnosis

    from .rovers import calibration_context
    s = scenario
    dt = s.control_period_s
    lo, hi = (float(v) for v in ctrl_range)
    with calibration_context(s.rover):
        if params is None:
            params = calibration.default_params()
        settings = _settings(s, ctrl_range, run_thresholds(thresholds, s.noise))
        adapt = adapt_settings(s) if s.adapt else None
        return OnboardDiagnosis(params, dt, settings, (lo, hi),
                                target_filter(s.noise, dt, s.adapt), adapt=adapt)


def read_run_folder(folder: Path) -> tuple[dict[str, np.ndarray], np.ndarray,
                                           dict[str, np.ndarray], list[float]]:
    """The residual columns, tick times, GENISA flags and fault onsets of a run folder that
    ``mujoco-rover run`` (or ``campaign --keep-runs``) wrote: ``timeseries.csv`` and
    ``diagnosis.json``'s ``faults_injected``.

    The CSV holds 10 significant digits (:func:`mujoco_rover.output.write_timeseries`), so a
    detector sees the residuals to about 1e-10 relative: the built-ins' verdicts are the
    in-memory run's unless a smoothed residual lies that close to a threshold.

    Raises
    ------
    mujoco_rover.folders.RunFolderError
        (a ValueError) One line: a file is missing or unreadable, or lacks a residual column.
    """
    from analytic_model.evaluation import HELD_KEY, RESIDUALS, TRACTION_KEY, VOLTAGE_LIMIT_KEY
    run = read_run(folder, columns=["t", *RESIDUALS], optional=DETECTOR_EXTRA,
                   require=(TIMESERIES, DIAGNOSIS))
    col, diag = run.columns, run.diagnosis
    onsets = [float(f["onset_s"]) for f in diag.get("faults_injected", [])]
    extra = {n: col[n] for n in DETECTOR_EXTRA if n in col}
    extra["noise"] = (diag.get("evaluation") or {}).get("noise", "none")
    extra[HELD_KEY] = held_residuals(extra["noise"], float(col["t"][1] - col["t"][0]))
    from analytic_model.calibration import default_params
    extra[TRACTION_KEY] = float(default_params().traction_factor)   # the calibration in use's
    limit = ((run.summary or {}).get("rover") or {}).get("voltage_limit_v")
    if isinstance(limit, (int, float)) and not isinstance(limit, bool):
        extra[VOLTAGE_LIMIT_KEY] = float(limit)     # the run's rover's, as the run was judged
    return {n: col[n] for n in RESIDUALS}, col["t"], extra, onsets


def run_folder_rover(folder: Path) -> str:
    """The rover a run folder was driven by (``summary.json`` ``rover.name``; ``jackal`` for a
    folder without it, as runs were before there was a second rover)."""
    path = Path(folder) / SUMMARY
    summary = read_json(path) if path.is_file() else None
    name = ((summary or {}).get("rover") or {}).get("name")
    return name if isinstance(name, str) and name else "jackal"
