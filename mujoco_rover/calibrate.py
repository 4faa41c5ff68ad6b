"""Calibration of the analytic model against the MuJoCo rover (``mujoco-rover calibrate``).

The analytic model (:mod:`analytic_model`) is identified from MuJoCo runs:

1. **Taken from the compiled MJCF** (:func:`mjcf_params`): mass, yaw inertia, wheel radius,
   track, wheelbase, motor resistance and constants, gear ratio, wheel spin inertia (wheel body
   about its axle plus the joint armature).
2. **Fitted** (:data:`FITTED`): the skid-steer terms the Fossen + DC-motor model lacks, by
   least squares (``mujoco.minimize.least_squares``, Levenberg-Marquardt) on the open-loop
   prediction error of surge speed, sway speed and yaw rate over 10 s windows of excitation
   manoeuvres that are *not* the paper's serpentine (random voltage steps, sweeps, turns on the
   spot, closed-loop drives over random waypoints), each window started from the MuJoCo state
   at its beginning.
3. **Judged on held-out manoeuvres** the fit never saw: another random-step sequence and
   spin sequence, a closed-loop drive over other random waypoints, the closed-loop paper
   serpentine and a lawnmower survey. The figure of merit is the normalised
   RMS error ``NRMSE = RMS(y - y_model) / std(y)`` (the complement of MATLAB's "fit" measure)
   of surge speed ``u`` and yaw rate ``r``, open-loop over 10 s windows and one step ahead.

Everything here is deterministic: the manoeuvres are seeded, MuJoCo is deterministic, and the
solver's iterations are fixed by its inputs.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import tempfile
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from analytic_model import RoverParams, f, rk4_step
from analytic_model.calibration import CALIBRATION_SCHEMA

from .folders import read_timeseries
from .folders import write_atomic as _replace_with   # each file the new one or the old one
from .plant import MujocoPlant, load_model
from .plant import mjcf_params   # the MJCF's physical numbers (also calibrate.mjcf_params)
from .progress import none as progress_none

#: Parameters fitted by least squares, with (initial value, lower bound, upper bound).
#: The initial values are near the optimum (the previous calibration's, rounded, and a traction
#: limit above the fitted one): the clip of the traction limit makes the cost piecewise smooth,
#: and from far away (the old start: 0.3, 2.0, 1.0, 100, ...) Levenberg-Marquardt stalled after 6
#: iterations at 20 times the optimal cost (measured).
FITTED: dict[str, tuple[float, float, float]] = {
    "traction_factor": (0.25, 0.02, 1.0),
    "traction_limit_n": (80.0, 10.0, 500.0),
    "track_multiplier": (0.7, 0.5, 5.0),
    "surge_damping_ns_per_m": (0.1, 0.0, 500.0),
    "sway_damping_ns_per_m": (50.0, 0.0, 5000.0),
    "yaw_damping_nms_per_rad": (9.0, 0.0, 200.0),
    "lateral_friction_n": (6.0, 0.0, 500.0),
    "yaw_friction_nm": (2.0, 0.0, 100.0),
    "surge_friction_n": (0.1, 0.0, 100.0),
    # Lower bounds keep the smooth Coulomb terms integrable by RK4 at the 10 ms control step
    # (analytic_model.dynamics.decay_rates): with 1e-3 the lateral friction's slope at rest was
    # 5.5 / dt, past RK4's 2.79, the integrated sway chattered and amplified rounding, and a
    # refit with rounding-level changes could stop far from the optimum (measured). With these
    # bounds the held-out fit is within 0.003 of the old one (measured).
    "friction_smoothing_mps": (0.02, 0.01, 0.5),
    "friction_smoothing_radps": (0.05, 0.02, 0.5),
}

def fitted_for(base: dict, reference: dict) -> dict[str, tuple[float, float, float]]:
    """:data:`FITTED`'s start and bounds carried from the Jackal (``reference``, its MJCF numbers)
    to another rover (``base``): forces and sway/surge damping scale with the mass (a Coulomb
    force with the weight), yaw moments with mass x track, yaw damping with mass x track^2;
    the dimensionless factors and the smoothing scales stay. For the Jackal every factor is 1
    (its calibration is unchanged). Without it the 4WD3's traction limit (mu m g / 2 = 6.3 N)
    would sit below the Jackal's lower bound of 10 N."""
    sm = base["mass_kg"] / reference["mass_kg"]
    sb = base["track_m"] / reference["track_m"]
    scale = {"traction_limit_n": sm, "surge_damping_ns_per_m": sm, "sway_damping_ns_per_m": sm,
             "lateral_friction_n": sm, "surge_friction_n": sm,
             "yaw_friction_nm": sm * sb, "yaw_damping_nms_per_rad": sm * sb * sb}
    return {k: tuple(v * scale.get(k, 1.0) for v in b) for k, b in FITTED.items()}


CONTROL_DT = 0.01
WINDOW_S = 10.0
#: Signals of the fit's residual (indices into x = [u, v, r, x, y, psi]): surge speed and yaw rate,
#: the criterion's signals. Sway is left out: it is small (a few cm/s) and dominated by contact
#: chatter, and fitting it bent the surge and yaw terms.
FIT_SIGNALS = (0, 2)


# ------------------------------------------------------------------------ manoeuvres

@dataclass(frozen=True)
class Manoeuvre:
    """A recorded MuJoCo run: true states ``x`` (N+1, 6) and applied voltages ``u`` (N, 2)."""

    name: str
    role: str            # "fit" or "held-out"
    x: np.ndarray
    u: np.ndarray


def excitation(kind: str, seed: int, duration_s: float, dt: float = CONTROL_DT,
               vscale: float = 1.0) -> np.ndarray:
    """Open-loop voltage sequences ``(N, 2)`` for identification (not the serpentine).

    ``steps``: piecewise-constant random common and differential voltages, held 0.4 to 3 s;
    ``sweep``: a common-voltage offset with sinusoidal common and differential parts whose
    frequency sweeps 0.05 to 1 Hz; ``spin``: turns on the spot and tight arcs, alternating sign.
    """
    rng = np.random.default_rng(seed)
    n = int(round(duration_s / dt))
    t = np.arange(n) * dt
    if kind == "steps":
        U = np.empty((n, 2))
        k = 0
        while k < n:
            hold = int(rng.uniform(0.4, 3.0) / dt)
            vc = rng.uniform(-3.0, 9.0)
            dv = rng.uniform(-4.0, 4.0) if rng.random() < 0.8 else 0.0
            U[k:k + hold] = vc - dv, vc + dv
            k += hold
    elif kind == "sweep":
        phase = 2 * np.pi * (0.05 * t + (1.0 - 0.05) * t**2 / (2 * duration_s))
        vc = 4.0 + 3.0 * np.sin(phase)
        dv = 3.0 * np.sin(1.3 * phase + rng.uniform(0, 2 * np.pi))
        U = np.column_stack([vc - dv, vc + dv])
    elif kind == "spin":
        U = np.empty((n, 2))
        k = 0
        sign = 1.0
        while k < n:
            hold = int(rng.uniform(1.0, 3.0) / dt)
            vc = rng.choice([0.0, 1.0, 2.5])
            dv = sign * rng.uniform(1.5, 5.0)
            U[k:k + hold] = vc - dv, vc + dv
            sign = -sign
            k += hold
    else:
        raise ValueError(f"unknown excitation {kind!r}")
    if vscale != 1.0:     # another rover: the same sequences as a share of its voltage range
        return np.clip(U * vscale, -11.0 * vscale, 11.0 * vscale)
    return np.clip(U, -11.0, 11.0)


def record_open_loop(U: np.ndarray, dt: float = CONTROL_DT, model=None) -> np.ndarray:
    """True MuJoCo states ``(N+1, 6)`` under the voltages ``U`` (``model``: the rover's
    compiled MJCF, default the Jackal's)."""
    plant = MujocoPlant(dt, model=model)
    X = np.empty((len(U) + 1, 6))
    X[0] = plant.reset()
    for k, u in enumerate(U):
        X[k + 1] = plant.step(u)
    return X


def record_closed_loop(scenario) -> tuple[np.ndarray, np.ndarray]:
    """States and applied voltages of a closed-loop run (up to the last waypoint)."""
    from .runner import run
    r = run(scenario, onboard=False)
    moving = int(np.searchsorted(r.t, np.nanmax(r.reached_s)))
    return r.x[:moving + 1], r.u_a[:moving]


def _random_waypoints(seed: int):
    from .scenario import Pattern, Scenario
    return Scenario(name=f"random-{seed}", duration_s=120.0,
                    pattern=Pattern("random", (("seed", float(seed)),)))


def manoeuvres(rover=None) -> list[Manoeuvre]:
    """The fit and held-out manoeuvres (deterministic), on ``rover`` (a
    :class:`mujoco_rover.rovers.Rover`, default the Jackal): the open-loop voltages scaled to
    its voltage limit (12 V for the Jackal), the closed-loop drives with its own controller."""
    from .rovers import ROVERS, load_model as load_rover
    rover = rover if rover is not None else ROVERS["jackal"]
    vscale = rover.voltage_limit_v / ROVERS["jackal"].voltage_limit_v
    model = load_rover(rover)
    out = []
    for name, kind, seed, dur, role in [
        ("steps-1", "steps", 1, 60.0, "fit"),
        ("sweep-1", "sweep", 2, 40.0, "fit"),
        ("spin-1", "spin", 3, 30.0, "fit"),
        ("steps-held-out", "steps", 101, 60.0, "held-out"),
        ("spin-held-out", "spin", 103, 30.0, "held-out"),
    ]:
        U = excitation(kind, seed, dur, vscale=vscale)
        out.append(Manoeuvre(name, role, record_open_loop(U, model=model), U))
    from .scenario import bundled
    # Closed-loop drives over random waypoints teach the fit the smooth, small-differential
    # voltages a controller produces (the open-loop excitations are all steps and sweeps).
    closed = [(_random_waypoints(11), "fit"), (_random_waypoints(12), "fit"),
              (_random_waypoints(13), "held-out"),
              (bundled("paper-nominal"), "held-out"), (bundled("lawnmower-nominal"), "held-out")]
    rover_key = rover.name if ROVERS.get(rover.name) == rover else str(rover.mjcf)
    for scen, role in closed:
        if rover_key != "jackal":
            scen = scen.with_rover(rover_key)
        X, U = record_closed_loop(scen)
        out.append(Manoeuvre(scen.name, role, X, U))
    return out


# ------------------------------------------------------------------------ prediction errors

def _windows(m: Manoeuvre, window_s: float, dt: float = CONTROL_DT):
    n = int(round(window_s / dt))
    for k0 in range(0, len(m.u) - n + 1, n):
        yield k0, k0 + n


def open_loop_prediction(p: RoverParams, m: Manoeuvre, window_s: float = WINDOW_S,
                         dt: float = CONTROL_DT) -> tuple[np.ndarray, np.ndarray]:
    """Model and MuJoCo states over consecutive windows, each restarted from MuJoCo's state.

    Returns ``(X_model, X_true)``, both ``(n_windows * n, 6)``: the states after each step.
    """
    pred, true = [], []
    for k0, k1 in _windows(m, window_s, dt):
        x = m.x[k0].tolist()
        for k in range(k0, k1):
            x = rk4_step(f, x, m.u[k], dt, p)
            pred.append(x)
        true.append(m.x[k0 + 1:k1 + 1])
    return np.array(pred).reshape(-1, 6), np.concatenate(true)


def one_step_prediction(p: RoverParams, m: Manoeuvre, dt: float = CONTROL_DT) -> np.ndarray:
    """Model state one step ahead of every MuJoCo state, ``(N, 6)``."""
    return np.array([rk4_step(f, m.x[k], m.u[k], dt, p) for k in range(len(m.u))])


def nrmse(pred: np.ndarray, true: np.ndarray) -> float:
    """``RMS(true - pred) / std(true)`` (the strict reading: normalised by the signal's spread)."""
    return float(np.sqrt(np.mean((true - pred) ** 2)) / np.std(true))


def nrmse_range(pred: np.ndarray, true: np.ndarray) -> float:
    """``RMS(true - pred) / (max(true) - min(true))``: normalised by the signal's range (smaller
    than :func:`nrmse` by the range-to-std ratio; reported beside it, labelled)."""
    return float(np.sqrt(np.mean((true - pred) ** 2)) / np.ptp(true))


def fit_report(p: RoverParams, mans: list[Manoeuvre]) -> dict:
    """NRMSE of u and r per manoeuvre, open-loop (10 s windows) and one step ahead."""
    rep = {}
    for m in mans:
        Xp, Xt = open_loop_prediction(p, m)
        X1 = one_step_prediction(p, m)
        rep[m.name] = {
            "role": m.role,
            "duration_s": round(len(m.u) * CONTROL_DT, 6),
            "open_loop_10s": {"u": nrmse(Xp[:, 0], Xt[:, 0]), "r": nrmse(Xp[:, 2], Xt[:, 2])},
            "one_step": {"u": nrmse(X1[:, 0], m.x[1:, 0]), "r": nrmse(X1[:, 2], m.x[1:, 2])},
            "open_loop_10s_by_range": {"u": nrmse_range(Xp[:, 0], Xt[:, 0]),
                                       "r": nrmse_range(Xp[:, 2], Xt[:, 2])},
        }
    return rep


# ------------------------------------------------------------------------ the fit

def _params(base: dict, theta: np.ndarray, fitted: dict | None = None) -> RoverParams:
    # Clamped to FITTED's bounds: mujoco.minimize can step a rounding error past a bound (a fit of
    # a suspended rover variant stopped on surge_friction_n = -1.7e-18, which RoverParams
    # refuses). Inside the bounds this is the identity.
    fitted = FITTED if fitted is None else fitted
    vals = (min(max(float(v), b[1]), b[2]) for v, b in zip(theta, fitted.values()))
    return RoverParams.from_dict({**base, **dict(zip(fitted, vals))})


def fit(base: dict, mans: list[Manoeuvre], max_iter: int = 60,
        fitted: dict | None = None, start: RoverParams | None = None) -> tuple[RoverParams, int]:
    """Least-squares fit of :data:`FITTED` on the ``fit`` manoeuvres.

    The residual stacks the open-loop window errors of ``u`` and ``r``, each divided by the signal's
    standard deviation over the fit data, so the two have equal weight.
    """
    from mujoco import minimize
    train = [m for m in mans if m.role == "fit"]
    scale = np.concatenate([m.x[:, FIT_SIGNALS] for m in train]).std(axis=0)

    fitted = FITTED if fitted is None else fitted

    def residual_one(theta: np.ndarray) -> np.ndarray:
        p = _params(base, theta, fitted)
        res = []
        for m in train:
            Xp, Xt = open_loop_prediction(p, m)
            res.append(((Xp[:, FIT_SIGNALS] - Xt[:, FIT_SIGNALS]) / scale).ravel())
        r = np.concatenate(res) / math.sqrt(sum(len(x) for x in res))
        if not np.isfinite(r).all():
            return np.full_like(r, 1e3)
        return r

    def residual(theta: np.ndarray) -> np.ndarray:
        theta = np.atleast_2d(theta.T).T if theta.ndim == 1 else theta
        return np.column_stack([residual_one(theta[:, j]) for j in range(theta.shape[1])])

    x0 = np.array([v[0] for v in fitted.values()])
    if start is not None:     # a refit (fit_integrable) goes on from where the last one stopped
        x0 = np.array([min(max(getattr(start, k), b[1]), b[2]) for k, b in fitted.items()])
    lo = np.array([v[1] for v in fitted.values()])
    hi = np.array([v[2] for v in fitted.values()])
    theta, trace = minimize.least_squares(x0, residual, bounds=(lo, hi), max_iter=max_iter,
                                          verbose=0, x_scale="jac")
    return _params(base, theta, fitted), len(trace)


#: The detector's nominal campaigns per noise preset (bundled specs, ``mujoco_rover/campaigns``):
#: the design is fitted on the first and its false-alarm rate checked on the second, whose
#: routes and seeds the first never used. A new preset is one more entry.
DETECTOR_CAMPAIGNS: dict[str, tuple[str, str]] = {
    "none": ("calibration-none", "calibration-check-none"),
    "default": ("calibration-default", "calibration-check-default"),
    "field": ("calibration-field", "calibration-check-field"),
}


def nominal_campaign(spec: str, rover: str = "jackal"):
    """The bundled nominal campaign ``spec`` driven by ``rover``: the same routes and seeds."""
    from .campaign.spec import resolve
    campaign = resolve(spec)
    if rover == "jackal":
        return campaign
    # Each run carries its rover (the spec's, the Jackal's): the runs must name this one too, or
    # run.flags() would put them back on the Jackal (the first 4WD3 design did: its runs were
    # the Jackal's).
    return dataclasses.replace(
        campaign,
        scenarios=tuple((label, s.with_rover(rover)) for label, s in campaign.scenarios),
        runs=tuple(dataclasses.replace(r, rover=rover, rover_flag=True) for r in campaign.runs))


def redesign_detector(path: Path, rover: str, workers: int = 2, workdir: Path | None = None,
                      progress=None, budget: float | None = None) -> dict:
    """Design the detector again for a calibration file's fitted model, keeping its fit: the
    last stage of :func:`calibrate` alone (deterministic like it), rewriting the file's
    ``detector`` section and the report's. For a design that changed after a fit."""
    path = Path(path)
    doc = json.loads(path.read_text(encoding="utf-8"))
    params = RoverParams.from_dict(doc["params"])
    budget = doc["detector"]["budget_per_hour"] if budget is None else budget
    with (progress or progress_none)(total=1, desc="detector", unit="design") as bar:
        with tempfile.TemporaryDirectory(prefix="mujoco-rover-design-") as tmp:
            from analytic_model import calibration
            detector = design_detector(
                params, workers, Path(workdir or tmp), budget,
                lambda what: bar.set_postfix(stage=f"detector {what}"),
                envelope=calibration.envelope(doc),
                **({} if rover == "jackal" else {"rover": rover}))
        bar.update(1)
    doc["detector"] = detector
    report_path = path.with_name(path.stem + "-report.json")
    try:
        _replace_with(path, lambda tmp: tmp.write_text(json.dumps(doc, indent=2) + "\n"))
        _replace_with(report_path, lambda tmp: tmp.write_text(json.dumps(
            report_document(doc["report"], detector), indent=2) + "\n"))
    except OSError as e:
        raise CalibrationWriteError(f"cannot write {e.filename or path}: {e.strerror}") from None
    return {**doc, "path": str(path)}


def nominal_runs(spec: str, folder: Path, params: RoverParams, workers: int,
                 rover: str = "jackal") -> list:
    """Run the bundled nominal campaign ``spec`` (the campaign engine, unscored, with the onboard
    model ``params``) into ``folder`` and read back every run's residuals and context columns.

    Returns a list of :class:`analytic_model.design.NominalRun`, in spec order.
    """
    from analytic_model.design import NominalRun
    from analytic_model.evaluation import RESIDUALS

    from .campaign.execute import execute
    from .campaign.ledger import Ledger
    from .output import DETECTOR_EXTRA
    campaign = nominal_campaign(spec, rover)
    if any(r.location is not None for r in campaign.runs):
        raise ValueError(f"the detector's campaign {spec!r} must be fault-free")
    folder.mkdir(parents=True, exist_ok=True)
    with Ledger.open_for(folder, campaign, mujoco_version=mujoco.__version__,
                         detectors=[]) as ledger:
        out = execute(campaign, ledger, workers=workers, keep_dir=folder / "runs",
                      model_params=params.to_dict(), score=False, progress=False)
        if out.interrupted:
            raise KeyboardInterrupt
        failed = [r for r in ledger.rows() if r["status"] != "done"]
    if failed or out.lost:
        what = failed[0]["error"] if failed else out.lost[0]
        raise CalibrationError(f"the nominal campaign {spec!r} lost or failed runs ({what})")
    runs = []
    for r in campaign.runs:
        col = read_timeseries(folder / "runs" / f"run-{r.run:05d}" / "timeseries.csv",
                              ["t", *RESIDUALS], optional=DETECTOR_EXTRA)
        runs.append(NominalRun({n: col[n] for n in RESIDUALS}, col["t"],
                               {n: col[n] for n in DETECTOR_EXTRA if n in col}))
    return runs


def design_detector(params: RoverParams, workers: int, workdir: Path,
                    budget_per_hour: float | None = None, progress=None,
                    rover: str = "jackal", envelope=None) -> dict:
    """The detector design per noise preset (:mod:`analytic_model.design`) from the nominal
    campaigns of :data:`DETECTOR_CAMPAIGNS`, and its false-alarm rate on the check campaigns.

    Returns the calibration document's ``detector`` section.
    """
    from analytic_model import design, evaluation
    budget = design.BUDGET_PER_HOUR if budget_per_hour is None else float(budget_per_hour)
    on = {} if rover == "jackal" else {"rover": rover}    # the Jackal's call as before
    presets = {preset: design_preset(preset, params, workers, workdir, budget, progress,
                                     envelope=envelope, **on)
               for preset in DETECTOR_CAMPAIGNS}
    return {
        "method": ("two-sided CUSUM (Page) of each residual's trailing mean (pose residuals over "
                   f"a {evaluation.POSE_HORIZON_S:g} s horizon), centred and divided by its "
                   "fault-free spread per manoeuvre context; thresholds from an exponential tail "
                   f"fitted above the {design.TAIL_QUANTILE:g} quantile of {design.BLOCK_S:g} s "
                   "block maxima of the statistic over the fit campaign"),
        "budget_per_hour": budget,
        "judged_time": ("the block maxima are read on the ticks not held (tight turns, spins "
                        "and the second after) and, with the calibration's envelope, inside it"
                        + ("" if envelope is not None else " (no envelope: every unheld tick)")),
        "budget_split": f"equal over the {len(evaluation.RESIDUALS)} residuals "
                        "(union bound: the detector alarms when any residual fires)",
        "cusum_drift": evaluation.CUSUM_DRIFT,
        "pose_horizon_s": evaluation.POSE_HORIZON_S,
        "warmup_s": evaluation.WARMUP_S,
        "contexts": {"names": list(evaluation.CONTEXTS), "still_v": evaluation.STILL_V,
                     "stop_speed_mps": evaluation.STOP_SPEED,
                     "turn_rate_radps": evaluation.TURN_RATE,
                     "tight_turn_rate_radps": evaluation.TIGHT_TURN_RATE,
                     "spin_speed_mps": evaluation.SPIN_SPEED},
        "block_s": design.BLOCK_S,
        "tail_quantile": design.TAIL_QUANTILE,
        "presets": presets,
    }


def design_preset(preset: str, params: RoverParams, workers: int, workdir: Path,
                  budget_per_hour: float, progress=None, rover: str = "jackal",
                  envelope=None) -> dict:
    """One noise preset's detector design (the ``detector.presets.<preset>`` section of the
    calibration document): normalisation and thresholds from its fit campaign, its false alarms
    on the fit and the check campaigns of :data:`DETECTOR_CAMPAIGNS`. Presets are independent:
    each reads only its own two campaigns."""
    from analytic_model import design
    fit_spec, check_spec = DETECTOR_CAMPAIGNS[preset]
    if progress is not None:
        progress(f"{preset}: {fit_spec}")
    fit_runs = nominal_runs(fit_spec, workdir / fit_spec, params, workers, rover)
    norm = design.learn_normalisation(fit_runs)
    # per hour of judged time inside the envelope: the claim (design.judged_ticks)
    tails = design.design_thresholds(fit_runs, norm, budget_per_hour, envelope=envelope)
    thresholds = {n: f.threshold for n, f in tails.items()}
    if progress is not None:
        progress(f"{preset}: {check_spec}")
    check_runs = nominal_runs(check_spec, workdir / check_spec, params, workers, rover)
    return {
        "thresholds": thresholds,
        "normalisation": norm.to_dict(),
        "tails": {n: f.to_dict() for n, f in tails.items()},
        "fit": {"campaign": fit_spec, "runs": len(fit_runs),
                "simulated_hours": sum(r.hours for r in fit_runs),
                **{k: v for k, v in design.false_alarms(fit_runs, norm, thresholds).items()
                   if k != "runs" and k != "simulated_hours"}},
        "check": {"campaign": check_spec,
                  **design.false_alarms(check_runs, norm, thresholds)},
    }


#: The share of RK4's real stability limit a refit's smoothing scales are set for
#: (:func:`fit_integrable`): a margin, so that the refit's own small changes stay inside.
INTEGRABLE_MARGIN = 0.9


def smoothing_needed(p: RoverParams, dt: float, margin: float = INTEGRABLE_MARGIN) -> dict[str, float]:
    """The smallest friction smoothing scales that make ``p``'s Coulomb terms integrable by RK4
    at ``dt`` with ``margin``: each rate of :func:`analytic_model.dynamics.decay_rates` is
    ``drag + F / (M eps)``, so ``eps >= (F / M) / (margin * limit / dt - drag)``."""
    from analytic_model.dynamics import RK4_REAL_STABILITY
    k = p.coefficients
    cap = margin * RK4_REAL_STABILITY / dt

    def need(friction: float, drag: float) -> float:
        return friction / max(cap - drag, 1e-9 * cap)
    return {"friction_smoothing_mps": max(need(k.surge_friction, k.surge_drag),
                                          need(k.sway_friction, k.sway_drag)),
            "friction_smoothing_radps": need(k.yaw_friction, k.yaw_drag)}


def fit_integrable(base: dict, mans: list[Manoeuvre], max_iter: int, fitted: dict,
                   dt: float = CONTROL_DT, attempts: int = 4) -> tuple[RoverParams, int, dict]:
    """:func:`fit`, then, while RK4 cannot integrate the result at ``dt``, raise the friction
    smoothing's lower bounds to :func:`smoothing_needed` and refit from there.

    A light rover's Coulomb terms are stiff against its small inertia: the 4WD3's first fit
    stopped on a yaw relaxation of 539 1/s (5.4 per 10 ms step, RK4 holds 2.79). The Jackal's
    first fit is integrable, so its calibration is :func:`fit`'s. Returns the parameters, the
    iterations of all fits and the bounds the last one used."""
    params, iters = fit(base, mans, max_iter=max_iter, fitted=fitted)
    for _ in range(attempts):
        try:
            check_integrable(params, dt)
            return params, iters, fitted
        except CalibrationError:
            pass
        need = smoothing_needed(params, dt)
        fitted = dict(fitted)
        for k, eps in need.items():
            x0, lo, hi = fitted[k]
            lo = min(max(lo, eps), hi)
            fitted[k] = (max(x0, lo), lo, hi)
        params, more = fit(base, mans, max_iter=max_iter, fitted=fitted, start=params)
        iters += more
    check_integrable(params, dt)
    return params, iters, fitted


class CalibrationError(RuntimeError):
    """The fitted model is not fit to ship (e.g. RK4 cannot integrate it at the control rate)."""


def check_integrable(p: RoverParams, dt: float) -> None:
    """Raise :class:`CalibrationError` unless RK4 at step ``dt`` is stable on every velocity."""
    from analytic_model.dynamics import RK4_REAL_STABILITY, decay_rates
    for name, rate in zip(("surge", "sway", "yaw"), decay_rates(p)):
        if rate * dt > RK4_REAL_STABILITY:
            raise CalibrationError(
                f"fitted {name} dynamics relax at {rate:.4g} 1/s: {rate * dt:.3g} per {dt:g} s step, "
                f"beyond RK4's stability limit {RK4_REAL_STABILITY:.3f}; raise the friction "
                "smoothing's lower bound")


def calibrate(out: Path | None = None, max_iter: int = 60, progress=None,
              workers: int = 2, workdir: Path | None = None,
              budget: float | None = None, rover: str = "jackal") -> dict:
    """Run the whole calibration; write the calibration file, its report (JSON) and a figure.

    ``progress`` is a bar factory with the signature of :func:`mujoco_rover.progress.bar`
    (default: none), advanced once per stage: the manoeuvres recorded in MuJoCo, the fit, its
    report, the detector design for ``budget`` false alarms per simulated hour (default
    :data:`analytic_model.design.BUDGET_PER_HOUR`; the nominal campaigns of
    :data:`DETECTOR_CAMPAIGNS` on ``workers`` local processes, kept in ``workdir``, default a
    temporary folder removed at the end), the files written.

    Returns the calibration document.
    """
    from .rovers import resolve as resolve_rover
    r = resolve_rover(rover)      # ``rover``: a registry name or an MJCF path
    out = Path(out) if out is not None else r.calibration
    with (progress or progress_none)(total=5, desc="calibrate", unit="stage") as bar:
        if workdir is not None:
            return _calibrate(out, max_iter, bar, workers, Path(workdir), budget, r)
        with tempfile.TemporaryDirectory(prefix="mujoco-rover-calibrate-") as tmp:
            return _calibrate(out, max_iter, bar, workers, Path(tmp), budget, r)


def _calibrate(out: Path, max_iter: int, bar, workers: int, workdir: Path,
               budget: float | None, rover=None) -> dict:
    from .rovers import ROVERS
    rover = rover if rover is not None else ROVERS["jackal"]
    rover_key = rover.name if ROVERS.get(rover.name) == rover else str(rover.mjcf)
    model_path = rover.mjcf
    base = mjcf_params(load_model(model_path))
    fitted = fitted_for(base, mjcf_params(load_model(ROVERS["jackal"].mjcf)))
    bar.set_postfix(stage="manoeuvres")
    mans = manoeuvres(rover)
    bar.update(1)
    bar.set_postfix(stage="fit")
    params, iters, fitted = fit_integrable(base, mans, max_iter, fitted)
    # The turn on the spot's resistance, on the designed manoeuvre set (issue 33), whose
    # coverage is also the envelope the model and the detector claim.
    bar.set_postfix(stage="designed set")
    recordings = designed_set(rover_key)
    turned, turn_rms = fit_turn_resistance(params, recordings)
    # The term is identified only where the best radius scale is inside the grid (a minimum of
    # the residual in R_0); at an edge the data ask for a shape the term does not have, and the
    # rover keeps the model without it (the 4WD3: R_0 at 0.5 m, its open-loop yaw fit on held-out
    # turns on the spot went from 0.18 to 0.62 NRMSE with it).
    identified = TURN_RADII_M[0] < turned.turn_radius_scale_m < TURN_RADII_M[-1]
    params = turned if identified else params
    check_integrable(params, CONTROL_DT)
    envelope = design_envelope(recordings)
    bar.update(1)
    bar.set_postfix(stage="fit report")
    report = fit_report(params, mans)
    bar.update(1)
    bar.set_postfix(stage="detector")
    from analytic_model import calibration
    detector = design_detector(params, workers, workdir, budget,
                               progress=lambda what: bar.set_postfix(stage=f"detector {what}"),
                               envelope=calibration.envelope({"envelope": envelope}),
                               **({} if rover_key == "jackal" else {"rover": rover_key}))
    bar.update(1)
    bar.set_postfix(stage="write")
    doc = {
        "schema": CALIBRATION_SCHEMA,
        "mjcf_sha256": hashlib.sha256(model_path.read_bytes()).hexdigest(),
        "mujoco_version": mujoco.__version__,
        "params": params.to_dict(),
        "from_mjcf": sorted(base),
        "fitted": sorted(FITTED),
        **({} if rover_key == "jackal" else {
            "rover": rover.name,
            "fitted_start_and_bounds": {k: list(v) for k, v in fitted.items()}}),
        "fit": {"method": "mujoco.minimize.least_squares (Levenberg-Marquardt), open-loop 10 s windows",
                "iterations": iters,
                "fit_manoeuvres": [m.name for m in mans if m.role == "fit"],
                "held_out_manoeuvres": [m.name for m in mans if m.role == "held-out"]},
        "report": report,
        "detector": detector,
        "turn_fit": {"method": "linear least squares of the 1 s mean input-residual difference "
                               "on the designed set, the turn radius scale on a grid",
                     "fitted": ["yaw_friction_spin_nm", "turn_radius_scale_m"],
                     "campaign": ENVELOPE_CAMPAIGN, "radii_m": list(TURN_RADII_M),
                     "rms_after_v": round(turn_rms, 5), "identified": identified,
                     "best_radius_m": turned.turn_radius_scale_m},
        "envelope": envelope,
    }
    # Each file is written beside its name and renamed over it: whole, the new one or the old.
    report_path = out.with_name(out.stem + "-report.json")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        _replace_with(out, lambda tmp: tmp.write_text(json.dumps(doc, indent=2) + "\n"))
        _replace_with(report_path, lambda tmp: tmp.write_text(json.dumps(
            report_document(report, detector), indent=2) + "\n"))
        _replace_with(out.with_name(out.stem + "-fit.png"), lambda tmp: plot_fit(params, mans, tmp))
    except OSError as e:
        raise CalibrationWriteError(f"cannot write {e.filename or out}: {e.strerror}") from None
    bar.update(1)
    return {**doc, "path": str(out)}


#: The designed manoeuvre set whose coverage is the envelope the model and the detector claim
#: (issue 33): the bundled campaign of that name, driven on the rover being calibrated.
ENVELOPE_CAMPAIGN = "envelope-calibration"


#: How long past the last waypoint the envelope set is judged, s: the guidance cuts the
#: voltages there and the rover brakes to rest within about 1 s (the detector's "stopping"
#: context, analytic_model.evaluation), so 3 s hold the whole stop and some rest.
STOP_S = 3.0


def designed_set(rover: str = "jackal", campaign: str = ENVELOPE_CAMPAIGN) -> list:
    """The designed manoeuvre set driven on ``rover``: ``[(X (N+1, 6), U (N, 2), dt)]``, MuJoCo's
    true states and the applied voltages of each fault-free route of ``campaign``, up to its last
    waypoint and through the stop after it (:data:`STOP_S`: every run ends so). Deterministic
    (the campaign's routes and seeds; ideal sensors). A route not finished is a
    :class:`CalibrationError`: the set would not span what it claims."""
    from . import runner
    from .campaign import spec as spec_mod
    c = spec_mod.resolve(campaign)
    out = []
    for run in c.runs:
        s = spec_mod.scenario_for(c, run)
        if rover != s.rover:
            s = s.with_rover(rover)
        r = runner.run(s, onboard=False)
        if not np.isfinite(r.reached_s).all():
            raise CalibrationError(f"designed set: route {run.scenario} did not reach its last "
                                   f"waypoint in {s.duration_s:.0f} s on the {rover}")
        stop = min(int(np.searchsorted(r.t, np.nanmax(r.reached_s) + STOP_S)), len(r.t) - 1)
        out.append((r.x[:stop + 1], r.u_a[:stop], s.control_period_s))
    return out


def design_envelope(recordings, campaign: str = ENVELOPE_CAMPAIGN) -> dict:
    """The operating envelope the model and the detector claim, from the designed manoeuvre set
    (:func:`designed_set`'s ``recordings``).

    The envelope of the features (:func:`analytic_model.envelope.envelope_of`: the central
    99.8 % of each 1 s window feature, yaw rate and curvature symmetric). The rover is at rest in
    every run (before it starts, after it stops) and the model holds there (the stiction of
    :mod:`analytic_model.stiction`), so the speed range reaches down to ``-U_FLOOR`` (0.05 m/s,
    :data:`analytic_model.envelope.U_FLOOR`): a window mean within that of zero is a rover at
    rest, whatever the sign a sensor's noise gives it; reversing faster is not in the set and
    stays outside.

    Returns the calibration document's ``envelope`` block: ``bounds``
    (:meth:`analytic_model.envelope.Envelope.to_dict`), the campaign, the coverage, the time
    driven and the share of it per manoeuvre class.
    """
    from analytic_model.envelope import (CLASSES, U_FLOOR, Envelope, classify, envelope_of,
                                         features)
    feats = [features(X, dt) for X, _, dt in recordings]
    driven = sum(len(U) * dt for _, U, dt in recordings)
    bounds = envelope_of(feats).to_dict()
    bounds["speed_mps"][0] = min(bounds["speed_mps"][0], -U_FLOOR)
    code = np.concatenate([classify(f)[f["full"]] for f in feats])
    return {"campaign": campaign, "coverage": 0.998, "driven_s": round(driven, 2),
            "bounds": Envelope.from_dict(bounds).to_dict(),
            "share_per_class": {k: round(float(np.mean(code == i)), 4)
                                for i, k in enumerate(CLASSES)}}


def replace_envelope(path: Path, rover: str = "jackal") -> dict:
    """Design the envelope again for a calibration file, keeping its fit and detector: the
    file's ``envelope`` block rewritten (whole: the new file or the old one)."""
    path = Path(path)
    doc = json.loads(path.read_text(encoding="utf-8"))
    doc["envelope"] = design_envelope(designed_set(rover))
    try:
        _replace_with(path, lambda tmp: tmp.write_text(json.dumps(doc, indent=2) + "\n"))
    except OSError as e:
        raise CalibrationWriteError(f"cannot write {e.filename or path}: {e.strerror}") from None
    return {**doc, "path": str(path)}


def report_document(report: dict, detector: dict) -> dict:
    """The calibration report: the model's held-out fit and the detector's false alarms."""
    return {
        "schema": CALIBRATION_SCHEMA + "/report",
        "nrmse": report,
        "nrmse_note": ("NRMSE = RMS(y - y_model) / std(y), open-loop over 10 s windows and one step "
                       "ahead; open_loop_10s_by_range divides by the range (max - min) instead, "
                       "labelled. No bar: the model is judged by what it buys the detector "
                       "(docs/model.md)."),
        "detector": {
            "budget_per_hour": detector["budget_per_hour"],
            "presets": {p: {"fit": d["fit"], "check": d["check"]}
                        for p, d in detector["presets"].items()},
        },
    }


class CalibrationWriteError(Exception):
    """The fit ran, but its files could not be written."""


def plot_fit(p: RoverParams, mans: list[Manoeuvre], path: Path) -> None:
    """Open-loop model against MuJoCo, u and r, on each held-out manoeuvre."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    held = [m for m in mans if m.role == "held-out"]
    fig, axes = plt.subplots(len(held), 2, figsize=(12, 2.3 * len(held)), dpi=100, squeeze=False)
    for row, m in zip(axes, held):
        Xp, Xt = open_loop_prediction(p, m)
        t = (np.arange(len(Xt)) + 1) * CONTROL_DT
        for ax, i, lab in ((row[0], 0, "u (m/s)"), (row[1], 2, "r (rad/s)")):
            ax.plot(t, Xt[:, i], color="C0", lw=1.0, label="MuJoCo")
            ax.plot(t, Xp[:, i], color="C3", lw=0.9, ls="--", label="model, open loop")
            ax.set_ylabel(lab)
            ax.set_title(f"{m.name}: NRMSE {nrmse(Xp[:, i], Xt[:, i]):.3f}", fontsize=9)
            ax.grid(alpha=0.3)
        row[0].legend(fontsize=7, loc="upper right")
    for ax in axes[-1]:
        ax.set_xlabel("time (s), 10 s windows restarted from MuJoCo's state")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


# ---------------------------------------------------------------------- the model in turns
#: The turn radii ``R_0`` [m] :func:`fit_turn_resistance` tries: from half the smallest hairpin
#: radius of the route families (1 m, ``uturn``: 1-2 m) to twice the largest (2 m); the fitted
#: ``R_0`` must be an inner point of the grid to be a minimum (the Jackal's: 2 m).
TURN_RADII_M = (0.5, 0.75, 1.0, 1.5, 2.0, 3.0, 4.0)
def turn_differential(recordings, k, window: int = 100) -> tuple[list, list]:
    """Per recording of :func:`fit_turn_resistance`, the 1 s means of the differential input
    residual of the model's closed-form unlimited inverse of the differenced velocities,
    ``(V_R - V_L)_hat - (V_R - V_L)`` [V], and the states it was taken at (``X[:-1]``)."""
    from analytic_model.dynamics import unlimited_inverse
    from analytic_model.signals import trailing_mean
    d, states = [], []
    for X, U, dt in recordings:
        tu, tr = np.diff(X[:, 0]) / dt, np.diff(X[:, 2]) / dt
        vl, vr = unlimited_inverse(X[:-1, 0], X[:-1, 1], X[:-1, 2], tu, tr, dt, k, np.tanh)
        d.append(trailing_mean(vr - vl - U[:, 1] + U[:, 0], window)[window:])
        states.append(X[:-1])
    return d, states


def turn_regressor(states, r0: float, k, window: int = 100) -> np.ndarray:
    """What a unit ``M_s / I_r`` moves :func:`turn_differential` by, at ``R_0 = r0``: the 1 s
    means of ``q tanh(r / eps_r) / volt_yaw``, the recordings concatenated."""
    from analytic_model.signals import trailing_mean
    phi = []
    for X in states:
        u, r = X[:, 0], X[:, 2]
        q = r * r / (r * r + (u / r0) ** 2 + k.smoothing_radps_sq)
        phi.append(trailing_mean(np.tanh(r * k.inv_smoothing_radps) * q / k.volt_yaw,
                                 window)[window:])
    return np.concatenate(phi)


def fit_turn_resistance(p: RoverParams, recordings, radii=TURN_RADII_M,
                        window: int = 100) -> tuple[RoverParams, float]:
    """``p`` with the turn on the spot's extra resistance fitted on ``recordings``:
    ``[(X (N+1, 6), U (N, 2), dt)]``, MuJoCo's true states and the applied voltages of the
    designed set (bundled campaign ``envelope-calibration``, driven to the last waypoint as
    ``benchmarks/studies/envelope_set.py`` records it).

    The term (``yaw_friction_spin_nm`` ``M_s``, ``turn_radius_scale_m`` ``R_0``;
    :func:`analytic_model.dynamics.body_acceleration`) adds ``M_s q tanh(r / eps_r) / I_r`` to the
    yaw deceleration. The model's closed-form unlimited inverse of MuJoCo's differenced
    velocities (GENISA's first guess) then moves ``V_R - V_L`` by ``M_s / I_r`` times
    ``q tanh(r / eps_r) / volt_yaw``, so over the 1 s means the detector judges (``window``
    ticks) the input residual is linear in ``M_s``: least squares, for each ``R_0`` of
    ``radii``, bounded at ``M_s >= 0`` (a resistance); the ``R_0`` with the smallest residual
    wins. The other parameters are ``p``'s.

    Returns
    -------
    (RoverParams, float)
        The parameters and the RMS of the 1 s mean of ``(V_R - V_L)_hat - (V_R - V_L)`` after
        the fit [V].
    """
    if not recordings:
        raise ValueError("fit_turn_resistance: no recordings")
    k = p.coefficients
    d, states = turn_differential(recordings, k, window)
    d = np.concatenate(d)
    best = None
    for r0 in radii:
        phi = turn_regressor(states, r0, k, window)
        c = max(0.0, float(-(phi @ d) / (phi @ phi)))
        rms = float(np.sqrt(np.mean((d + c * phi) ** 2)))
        if best is None or rms < best[0]:
            best = (rms, r0, c)
    rms, r0, c = best
    return dataclasses.replace(p, yaw_friction_spin_nm=c * p.yaw_inertia_eff_kgm2,
                               turn_radius_scale_m=r0), rms
