"""What the rover runs onboard, once per control tick: residual generation (paper Fig. 6).

:class:`OnboardFDI` takes the measurements ``y_k`` and the commanded voltages ``u_k`` of each
tick, and nothing else (it never sees the applied voltages or the true state), and produces

- output residuals ``r_y = y - y_hat`` from the drift-bounded generator (the detector's) and
  ``r_y_ol`` from the paper's open-loop parallel model (:mod:`analytic_model.residuals`);
- input residuals ``r_u = u_hat - u`` from GENISA (:mod:`analytic_model.genisa`), driven by
  step-mean surge and yaw accelerations from :mod:`analytic_model.targets`: with ideal sensors
  the measured velocities differenced over one tick (the paper's form; velocity noise would
  enter amplified by ``sqrt(2) / dt``), each step started from the measured velocities; with
  noisy sensors (``target_filter``) the accelerometer's mean specific force, bias-corrected by a
  Kalman filter that fuses it with the velocity sensor, each step started from the filter's
  surge speed. Either way one tick of delay and no filter lag. The same GENISA steps advance
  the drift-bounded generator's pose. On a step where the rover does not
  turn, the yaw channel of the inverse is set-valued (Coulomb stiction) and the reported
  ``u_hat`` is chosen in that set by :mod:`analytic_model.stiction`. On a step where a side is
  at its traction limit at all four RK4 stages the inverse is set-valued too, and
  :mod:`analytic_model.saturation` chooses. The stiction set assumes both sides below the limit
  throughout, so (with RK4 and the rover model, where the stages are known) the stiction choice
  is not made on a step with a side at the limit at any stage (such a step reports GENISA's
  solution), and elsewhere it is kept to the differences that leave both sides below it
  (:func:`analytic_model.saturation.difference_band`).
  GENISA's first guess is the closed-form inverse of the model without the limit, with a side
  near the limit started at its edge (:func:`analytic_model.dynamics.inverse_guess`), as in
  :mod:`analytic_model.batch`.

Missing measurements: a channel of ``y_k`` that is NaN (a sensor dropout) is replaced by its last
valid value for the models' use, and its residuals are NaN (:mod:`analytic_model.missing`).

Timing: ``u_hat_k`` (the voltage held over ``[t_k, t_k+1)``) needs ``y_k+1``, so it is known one
tick later, at ``t_k+1``; the last tick's ``u_hat`` is NaN. Columns are aligned with ``u_k``.

This is the form a rover runs (143-161 us a tick in CPython, measured by ``mujoco-rover bench`` as
``fdi_ticks``). The testbed computes the same columns after the physics loop in one vectorised
pass, :func:`analytic_model.batch.fdi_columns`, which agrees with this class bit for bit on the
parallel model and within GENISA's tolerance on ``u_hat`` at the steps both converged on and
on the dead-reckoned pose everywhere (a step not converged is dead-reckoned along the measured
velocities in both, :func:`analytic_model.residuals.sensor_pose_step`).
"""

from __future__ import annotations

import math
from typing import Callable, Sequence

import numpy as np

from .. import saturation
from ..dynamics import f as rover_f
from ..dynamics import inverse_guess
from ..genisa import Genisa, GenisaOptions, MeanAcceleration
from ..integrate import rk4_step
from ..missing import input_steps_missing
from ..params import RoverParams
from ..residuals import OUTPUT_NAMES, DriftBoundedGenerator, ParallelModel
from ..stiction import YawStiction
from ..targets import TargetEstimator, TargetFilter

INPUT_NAMES: tuple[str, ...] = ("left", "right")


def _limit(bound, default: float, pick) -> float:
    """GENISA's input bound as one voltage for both sides (its tighter side), or the default."""
    if bound is None:
        return default
    return float(pick(np.broadcast_to(np.asarray(bound, dtype=float), (2,))))


def rover_genisa(params: RoverParams, dt: float, options: GenisaOptions | None = None,
                 f: Callable = rover_f, integrator: Callable = rk4_step) -> Genisa:
    """GENISA on the rover's surge and yaw step-mean accelerations, as the onboard FDI runs it.

    For the rover model (``f`` the default) it gets the model's own first guess, the closed-form
    inverse without the traction limit with a side near the limit started at its edge
    (:func:`analytic_model.dynamics.inverse_guess`), and the slope below the limit as its
    Jacobian floor: past the limit a side's column vanishes, and without them Newton started
    there cannot move that side (:class:`Genisa`).
    """
    guess: Callable | None = None
    floor = None
    if f is rover_f:
        k = params.coefficients

        def _guess(x, tgt):
            return list(inverse_guess(x[0], x[1], x[2], tgt[0], tgt[1], dt, k))

        guess = _guess
        floor = [[k.volt_surge, k.volt_surge], [-k.volt_yaw, k.volt_yaw]]
    return Genisa(f, params, dt, output=MeanAcceleration(indices=(0, 2)), options=options,
                  integrator=integrator, first_guess=guess, jacobian_floor=floor)


class OnboardFDI:
    """Residual generation beside the rover, tick by tick.

    Parameters
    ----------
    params : RoverParams
    dt : float
        Control period, s.
    u_limits : (float, float)
        Voltage limits, V: GENISA's input bounds (an estimate pinned there is flagged).
    genisa_options : GenisaOptions, optional
    f, integrator : callable, optional
        Model and one-step integrator shared by the forward model and GENISA.
    target_filter : TargetFilter, optional
        Where GENISA's start velocities and targets come from (:mod:`analytic_model.targets`):
        None, the measured velocities and their differences (the paper's form); a filter needs
        the accelerometer in :meth:`step`.
    """

    def __init__(self, params: RoverParams, dt: float, u_limits: tuple[float, float] = (-12.0, 12.0),
                 genisa_options: GenisaOptions | None = None, f: Callable = rover_f,
                 integrator: Callable = rk4_step, target_filter: TargetFilter | None = None):
        self.params, self.dt, self.f, self.integrator = params, dt, f, integrator
        self.targets = TargetEstimator(dt, target_filter)
        lo, hi = u_limits
        # tol 1e-10 m/s^2 (not the 1e-8 default): the drift-bounded pose is the sum of 10^4
        # accepted GENISA steps, and with the model as the plant it must stay exact to 1e-9 m
        # (measured: 2e-11 m with 1e-10, 1.4e-9 m with 1e-8; 2.4 instead of 2.0 corrections).
        opts = genisa_options or GenisaOptions(u_min=lo, u_max=hi, tol=1e-10)
        self.genisa = rover_genisa(params, dt, opts, f, integrator)
        # the stages of saturation.step_stages are RK4's: the choice is made for that integrator
        self._limited = (f is rover_f and integrator is rk4_step
                         and params.traction_limit_n != math.inf)
        self.u_limits = (_limit(opts.u_min, lo, max), _limit(opts.u_max, hi, min))
        self.stiction = YawStiction(params, dt, (_limit(opts.u_min, lo, max),
                                                  _limit(opts.u_max, hi, min)))
        self._parallel: ParallelModel | None = None
        self._gen: DriftBoundedGenerator | None = None
        self._prev_y: list[float] | None = None
        self._yhat: list[list[float]] = []
        self._yhat_ol: list[list[float]] = []
        self._y: list[list[float]] = []
        self._y_raw: list[list[float]] = []
        self._missing = False
        self._u: list[list[float]] = []
        self._uhat: list[tuple[float, ...]] = []
        self._iters: list[int] = []
        self._converged: list[bool] = []
        self._bound: list[bool] = []
        self._stuck: list[bool] = []
        self._saturated: list[bool] = []

    def step(self, y: Sequence[float], u: Sequence[float],
             accel: Sequence[float] | None = None) -> None:
        """Take tick ``k``: its measurement ``y_k`` (6,), NaN in a channel that reported
        nothing, commanded voltages ``u_k`` (2,) and, with a target filter, the accelerometer's
        ``[f_x, f_y]`` (its mean over step ``k - 1``)."""
        y_raw = [float(v) for v in y]
        u = [float(v) for v in u]
        if any(math.isinf(v) for v in y_raw):
            raise ValueError("measurements must be finite or NaN (missing), not infinite")
        if self._prev_y is None:
            if any(v != v for v in y_raw):
                raise ValueError("the first measurement must be finite in every channel: the "
                                 "onboard models start from it")
            y = y_raw
        else:   # hold the last valid value of a missing channel (analytic_model.missing)
            y = [p if v != v else v for v, p in zip(y_raw, self._prev_y)]
            self._missing = self._missing or y != y_raw
        self._y_raw.append(y_raw)
        est = self.targets
        est.step(y, accel)
        if self._parallel is None:
            self._parallel = ParallelModel(self.params, self.dt, y, self.f, self.integrator)
            self._gen = DriftBoundedGenerator(self._parallel, self.genisa, y)
            self._yhat.append(list(y))
            self._yhat_ol.append(list(y))
        else:
            self._yhat_ol.append(self._parallel.x_hat)
            start = est.start
            measured = None if est.tf is None else (self._prev_y, y)
            yhat, res = self._gen.step_from(start, est.target, est.nu, measured)
            self._yhat.append(yhat)
            u_hat, sat = res.u_hat, False
            if self._limited:
                u_hat, sat = saturation.estimate_step(self.params, res.u_hat, self._u[-1],
                                                      start, self.dt, self.u_limits)
            stuck = False
            if not sat:
                below_limit = None
                if self._limited:
                    p, g_u = self.params, res.u_hat

                    def below_limit():
                        return saturation.difference_band(
                            p, g_u, saturation.step_stages(p, start, g_u, self.dt))
                u_hat, stuck = self.stiction.estimate(res.u_hat, self._u[-1], self._prev_y[2],
                                                      y[2], res.converged, below_limit)
            self._uhat.append(u_hat)
            self._stuck.append(stuck)
            self._saturated.append(sat)
            self._iters.append(res.iterations)
            self._converged.append(res.converged)
            self._bound.append(res.hit_bound)
        self._parallel.step(u)
        self._prev_y = y
        self._y.append(y)
        self._u.append(u)

    def model_velocity(self) -> list[float] | None:
        """The open-loop parallel model's velocities ``[u, v, r]`` after the last step (the
        onboard model driven by the commands alone: what closed-loop FDIR uses in place of an
        excluded velocity channel); None before the first step."""
        return None if self._parallel is None else list(self._parallel.x_hat[:3])

    @property
    def yhat_ol_last(self) -> list[float]:
        """The open-loop parallel model's prediction of the last tick (row ``k`` of
        :meth:`columns`' ``yhat_ol.*``)."""
        return self._yhat_ol[-1]

    def latest(self) -> tuple[list[float], tuple[float, float, bool, bool] | None]:
        """What the last :meth:`step` (tick ``k``) made known: the output residuals
        ``r_y_k = y_k - y_hat_k`` (NaN in a channel that reported nothing), and the step just
        taken, row ``k - 1``: ``(r_u.left, r_u.right, yaw_stuck, converged)`` (None at the
        first tick). The same numbers as row ``k`` and ``k - 1`` of :meth:`columns` (the input
        residuals NaN where the step misses a measured velocity, :mod:`analytic_model.missing`),
        without building the columns."""
        y, yh = self._y_raw[-1], self._yhat[-1]
        r_y = [a - b for a, b in zip(y, yh)]
        if not self._uhat:
            return r_y, None
        uh, u = self._uhat[-1], self._u[-2]
        r_u = (uh[0] - u[0], uh[1] - u[1])
        prev = self._y_raw[-2]
        if any(v != v for v in y[:3]) or any(v != v for v in prev[:3]):
            r_u = (math.nan, math.nan)
        return r_y, (r_u[0], r_u[1], self._stuck[-1], self._converged[-1])

    def columns(self) -> dict[str, np.ndarray]:
        """The residual columns of ``timeseries.csv``, each of shape (N,)."""
        n = len(self._y)
        Y = np.array(self._y_raw).reshape(n, 6)
        U = np.array(self._u).reshape(n, 2)
        YH = np.array(self._yhat).reshape(n, 6)
        YO = np.array(self._yhat_ol).reshape(n, 6)
        UH = np.full((n, 2), np.nan)
        UH[:len(self._uhat)] = np.array(self._uhat).reshape(-1, 2)
        it = np.zeros(n)
        it[:len(self._iters)] = self._iters
        conv = np.ones(n)
        conv[:len(self._converged)] = self._converged
        stuck = np.zeros(n)
        stuck[:len(self._stuck)] = self._stuck
        sat = np.zeros(n)
        sat[:len(self._saturated)] = self._saturated
        if self._missing:
            UH[input_steps_missing(~np.isnan(Y))] = np.nan
        return residual_columns(Y, U, YH, YO, UH, it, conv, stuck, sat)

    def genisa_stats(self) -> dict:
        """Mean and max iterations, non-converged, bound-hitting and yaw-stuck steps (summary.json)."""
        it = np.array(self._iters, dtype=float)
        return {
            "steps": int(len(it)),
            "mean_iterations": float(it.mean()) if len(it) else math.nan,
            "max_iterations": int(it.max()) if len(it) else 0,
            "nonconverged_steps": int(len(it) - sum(self._converged)),
            "bound_steps": int(sum(self._bound)),
            "yaw_stuck_steps": int(sum(self._stuck)),
            "saturated_steps": int(sum(self._saturated)),
            "tol": self.genisa.options.tol,
        }


def residual_columns(Y: np.ndarray, U: np.ndarray, YH: np.ndarray, YO: np.ndarray, UH: np.ndarray,
                     iterations: np.ndarray, converged: np.ndarray,
                     yaw_stuck: np.ndarray, saturated: np.ndarray) -> dict[str, np.ndarray]:
    """The residual columns of ``timeseries.csv`` from the aligned (N, .) arrays.

    ``Y`` measurements and ``U`` commands; ``YH`` the drift-bounded and ``YO`` the open-loop
    predictions; ``UH`` the input estimates (NaN on the last tick); per-tick GENISA corrections,
    1/0 convergence flags, 1/0 flags of the steps whose yaw channel was stuck
    (:mod:`analytic_model.stiction`) and of the steps with a side at its traction limit
    (:mod:`analytic_model.saturation`).
    """
    cols: dict[str, np.ndarray] = {}
    for i, name in enumerate(OUTPUT_NAMES):
        cols[f"yhat.{name}"] = YH[:, i]
        cols[f"r_y.{name}"] = Y[:, i] - YH[:, i]
    for i, name in enumerate(OUTPUT_NAMES):
        cols[f"yhat_ol.{name}"] = YO[:, i]
        cols[f"r_y_ol.{name}"] = Y[:, i] - YO[:, i]
    for i, name in enumerate(INPUT_NAMES):
        cols[f"uhat.{name}"] = UH[:, i]
        cols[f"r_u.{name}"] = UH[:, i] - U[:, i]
    cols["genisa.iterations"] = iterations
    cols["genisa.converged"] = converged
    cols["genisa.yaw_stuck"] = yaw_stuck
    cols["genisa.saturated"] = saturated
    return cols
