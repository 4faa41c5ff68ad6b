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
  GENISA's first guess is the closed-form inverse of the model's step-mean derivative without
  the limit (:func:`analytic_model.dynamics.step_mean_inverse`), with a side near the limit
  started at its edge (:func:`analytic_model.dynamics.inverse_guess`), as in
  :mod:`analytic_model.batch`; a step left unconverged is checked for being out of the model's
  reach (:mod:`analytic_model.reach`, by the kernel's float form) and counted in
  :meth:`OnboardFDI.genisa_stats`.

Missing measurements: a channel of ``y_k`` that is NaN (a sensor dropout) is replaced by its last
valid value for the models' use, and its residuals are NaN (:mod:`analytic_model.missing`).

Timing: ``u_hat_k`` (the voltage held over ``[t_k, t_k+1)``) needs ``y_k+1``, so it is known one
tick later, at ``t_k+1``; the last tick's ``u_hat`` is NaN. Columns are aligned with ``u_k``.

This is the form a rover runs (``mujoco-rover bench`` times it as ``fdi_ticks``;
docs/performance.md, "The onboard diagnosis in the loop"), one scalar step a tick: the open-loop
model's and GENISA's RK4 steps and GENISA's Newton step are the kernels of
:mod:`analytic_model.onboard.kernel` (:func:`rover_rk4_step`, :func:`rover_rk4_body`,
:class:`_RoverGenisa` call them; compiled by numba where it is installed), the same floats as
the generic ones. After the first tick, with every part the kernels', the usual tick takes
them, the pose, the traction limit's first-stage test and the stiction's band in one call
(:meth:`OnboardFDI.take`, :func:`analytic_model.onboard.kernel.fdi_tick`; the same floats,
tests/test_onboard_tick.py). The testbed computes the same columns after the physics loop
in one vectorised pass, :func:`analytic_model.batch.fdi_columns`, which agrees with this class
bit for bit on the parallel model and within GENISA's tolerance on ``u_hat`` at the steps both
converged on and on the dead-reckoned pose everywhere (a step not converged is dead-reckoned
along the measured velocities in both, :func:`analytic_model.residuals.sensor_pose_step`).
"""

from __future__ import annotations

import itertools
import math
import operator
from typing import Callable, Sequence

import numpy as np

from .. import reach, saturation
from ..dynamics import f as rover_f
from ..dynamics import NEAR_LIMIT_N, inverse_guess
from ..genisa import Genisa, GenisaOptions, MeanAcceleration, StepResult
from ..integrate import rk4_step
from ..missing import input_steps_missing
from ..params import RoverParams
from ..residuals import OUTPUT_NAMES, DriftBoundedGenerator, ParallelModel, sensor_pose_step
from ..saturation import BAND_N
from ..stiction import YawStiction
from ..targets import TargetEstimator, TargetFilter
from . import kernel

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
    step-mean inverse without the traction limit with a side near the limit started at its edge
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
    cls = _RoverGenisa if f is rover_f else Genisa
    return cls(f, params, dt, output=MeanAcceleration(indices=(0, 2)), options=options,
               integrator=integrator, first_guess=guess, jacobian_floor=floor)


class _RoverGenisa(Genisa):
    """:class:`Genisa` as :func:`rover_genisa` sets it up, its step the compiled kernel's
    (:func:`analytic_model.onboard.kernel.genisa_step`) with the rover RK4 of this module.

    The same algorithm and the same floats as :meth:`Genisa.step` with that set-up (the
    model's first guess, so a fresh forward-difference Jacobian at every step, then Broyden's
    secant update after each correction, the Jacobian floor, the input bounds; tested bit for
    bit against it), without the generic step's per-call machinery (the output object, the
    kernels, the list copies): a tick's five or six integrations were most of its cost.
    Another set-up (a fixed Jacobian, no first guess, ``"fd"``, another integrator) takes
    :meth:`Genisa.step`."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        k = self.params.coefficients
        vs, vy = k.volt_surge, k.volt_yaw
        fmin = 1e-6 * sum(v ** 2 for v in (vs, -vy))      # as Genisa forms the floor's norm
        self._fast = (self.n_inputs == 2 and self._predictor is not None and
                      self._mode == "fd-once" and self._secant and
                      self.integrator in (rover_rk4_step, rover_rk4_body) and
                      self._floor == [([vs, -vy], fmin), ([vs, vy], fmin)])
        if self._fast:
            (lo0, lo1), (hi0, hi1) = self._lo, self._hi
            o = self.options
            self._args = (kernel.coefficients(self.params), vs, vy, NEAR_LIMIT_N)
            self._tail = (self.dt, lo0, lo1, hi0, hi1, o.tol, int(o.max_iter), o.damping,
                          o.fd_step, fmin, self._secant_min_sq,
                          self.integrator is rover_rk4_step)

    def step(self, x_k, target_k) -> StepResult:
        if not self._fast or x_k is None:
            return super().step(x_k, target_k)
        x = x_k.tolist() if isinstance(x_k, np.ndarray) else x_k
        tgt = target_k.tolist() if isinstance(target_k, np.ndarray) else target_k
        if len(tgt) != 2 or not all(map(math.isfinite, tgt)):
            raise ValueError(f"Genisa.step: target must be 2 finite numbers, got {target_k!r}")
        (u0, u1, iterations, err, converged, hit, evals, has_jac, j00, j01, j10, j11,
         *x_next) = kernel.genisa_step(*self._args, float(x[0]), float(x[1]), float(x[2]),
                                       float(x[3]), float(x[4]), float(x[5]),
                                       float(tgt[0]), float(tgt[1]), *self._tail)
        self._took(u0, u1, converged, hit, evals, has_jac, j00, j01, j10, j11, x_next)
        return StepResult((u0, u1), iterations, err, converged, hit)

    def _took(self, u0, u1, converged, hit, evals, has_jac, j00, j01, j10, j11, x_next):
        """Record a step the kernel took (:meth:`step`'s, or the onboard FDI's compiled tick's,
        :func:`analytic_model.onboard.kernel.fdi_tick`): the object's state as :meth:`Genisa.step`
        leaves it."""
        self.jacobian_evaluations += evals
        self._jac = [[j00, j01], [j10, j11]] if has_jac else None
        self.x_next = x_next
        self._u_prev2, self.u_prev = self.u_prev, [u0, u1]
        self.steps += 1
        self.nonconverged_steps += not converged
        self.bound_steps += hit


def rover_rk4_step(f: Callable, x: Sequence[float], u: Sequence[float], dt: float,
                   p: RoverParams) -> list[float]:
    """:func:`analytic_model.integrate.rk4_step` of the rover model, the compiled kernel's
    (:func:`analytic_model.onboard.kernel.full_step`): the same floats (bit for bit, tested).
    Any other ``f`` goes to ``rk4_step``. The open-loop model's step, once a tick."""
    if f is not rover_f:
        return rk4_step(f, x, u, dt, p)
    if isinstance(x, np.ndarray):
        x = x.tolist()
    return list(kernel.full_step(kernel.coefficients(p), float(x[0]), float(x[1]), float(x[2]),
                                 float(x[3]), float(x[4]), float(x[5]), float(u[0]),
                                 float(u[1]), dt))


def rover_rk4_body(f: Callable, x: Sequence[float], u: Sequence[float], dt: float,
                   p: RoverParams) -> list[float]:
    """:func:`rover_rk4_step`'s body rows alone: the velocities after the step (the same floats),
    the pose left at the start's. For a caller that reads only the velocities of the state it
    integrates: GENISA's steps when the pose is dead-reckoned along the measured velocities
    (a target filter, :meth:`analytic_model.residuals.DriftBoundedGenerator.step_from`); its
    step-mean accelerations read rows 0 and 2 (:class:`analytic_model.genisa.MeanAcceleration`),
    and the body accelerations do not depend on the pose (``g(eta) = 0``). Any other ``f`` goes
    to ``rk4_step``."""
    if f is not rover_f:
        return rk4_step(f, x, u, dt, p)
    if isinstance(x, np.ndarray):
        x = x.tolist()
    n0, n1, n2 = kernel.body_step(kernel.coefficients(p), float(x[0]), float(x[1]),
                                  float(x[2]), float(u[0]), float(u[1]), dt)
    return [n0, n1, n2, x[3], x[4], x[5]]


def _pose_step(pose: Sequence[float], y0: Sequence[float], y1: Sequence[float],
               dt: float) -> list[float]:
    """:func:`analytic_model.residuals.sensor_pose_step` by the kernel
    (:func:`analytic_model.onboard.kernel.pose_step`, compiled where numba is installed)."""
    kernel.load()
    return list(kernel.pose_step(float(pose[0]), float(pose[1]), float(pose[2]), float(y0[0]),
                                 float(y0[1]), float(y0[2]), float(y1[0]), float(y1[1]),
                                 float(y1[2]), dt))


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
        # RK4 of the rover model, the kernel's (the same floats as rk4_step, rover_rk4_step);
        # GENISA's steps without the pose where nothing reads it (a target filter: the pose is
        # dead-reckoned along the measured velocities, rover_rk4_body)
        fast = f is rover_f and integrator is rk4_step
        self._step = rover_rk4_step if fast else integrator
        # the pose along the measured velocities: the kernel's (the same floats)
        self._pose_step = _pose_step if fast else sensor_pose_step
        inverse = (rover_rk4_body if target_filter is not None else rover_rk4_step) if fast \
            else integrator
        self.genisa = rover_genisa(params, dt, opts, f, inverse)
        # the stages of saturation.step_stages are RK4's: the choice is made for that integrator
        self._limited = (f is rover_f and integrator is rk4_step
                         and params.traction_limit_n != math.inf)
        self.u_limits = (_limit(opts.u_min, lo, max), _limit(opts.u_max, hi, min))
        self.stiction = YawStiction(params, dt, (_limit(opts.u_min, lo, max),
                                                  _limit(opts.u_max, hi, min)))
        self._parallel: ParallelModel | None = None
        self._gen: DriftBoundedGenerator | None = None
        self._prev_y: list[float] | None = None
        self._yhat: list[tuple[float, ...]] = []
        self._yhat_ol: list[tuple[float, ...]] = []
        self._y: list[tuple[float, ...]] = []
        self._y_raw: list[tuple[float, ...]] = []
        self._missing = False
        self._u: list[tuple[float, ...]] = []
        self._uhat: list[tuple[float, ...]] = []
        self._iters: list[int] = []
        self._converged: list[bool] = []
        self._bound: list[bool] = []
        self._stuck: list[bool] = []
        self._saturated: list[bool] = []
        self._out_of_reach = 0
        self._fused: tuple | None = None     # the compiled tick's c and k (take)

    def step(self, y: Sequence[float], u: Sequence[float],
             accel: Sequence[float] | None = None) -> None:
        """Take tick ``k``: its measurement ``y_k`` (6,), NaN in a channel that reported
        nothing, commanded voltages ``u_k`` (2,) and, with a target filter, the accelerometer's
        ``[f_x, f_y]`` (its mean over step ``k - 1``)."""
        self.take(_floats(y), _floats(u), accel)

    def take(self, y_raw: list[float], u: list[float],
             accel: Sequence[float] | None = None) -> None:
        """:meth:`step` with ``y_k`` and ``u_k`` already new lists of floats that nothing else
        changes (:class:`analytic_model.onboard.OnboardDiagnosis` makes them): kept as given,
        not copied."""
        s = sum(y_raw)
        if s - s == 0.0:    # every channel finite (a NaN or an infinity makes the sum NaN or
            y = y_raw       # infinite; a finite sum past the float range takes the checks)
        elif any(map(math.isinf, y_raw)):
            raise ValueError("measurements must be finite or NaN (missing), not infinite")
        elif self._prev_y is None:
            if any(v != v for v in y_raw):
                raise ValueError("the first measurement must be finite in every channel: the "
                                 "onboard models start from it")
            y = y_raw
        else:   # hold the last valid value of a missing channel (analytic_model.missing)
            y = [p if v != v else v for v, p in zip(y_raw, self._prev_y)]
            self._missing = self._missing or y != y_raw
        # the log's rows as tuples of floats: the cyclic GC stops tracking those, while a long
        # run's lists are walked by every collection (gc.callbacks on paper-input-fault with
        # FDIR, 100 s: 0.09 s of its 4 s of CPU in the GC with lists, 0.03 s with tuples)
        row = tuple(y_raw)
        self._y_raw.append(row)
        if y is not y_raw:
            row = tuple(y)
        est = self.targets
        est.step(y, accel)
        if self._parallel is None:
            self._parallel = ParallelModel(self.params, self.dt, y, self.f, self._step)
            self._gen = DriftBoundedGenerator(self._parallel, self.genisa, y)
            self._gen.pose_step = self._pose_step
            self._yhat.append(tuple(y))
            self._yhat_ol.append(tuple(y))
            g = self.genisa
            # every part the kernels' (set when the first tick is taken, so a caller that
            # swapped one for a generic part before it takes the generic tick below)
            if (self._step is rover_rk4_step and self._pose_step is _pose_step
                    and type(g) is _RoverGenisa and g._fast):
                self._fused = (g._args[0], kernel.tick_constants(
                    *g._args[1:], *g._tail, est.tf is not None, self._limited, BAND_N,
                    self.stiction.band))
            self._parallel.step(u)
        else:
            start, tgt = est.start, est.target
            prev = self._prev_y
            if self._fused is not None:
                # the usual tick, every part the kernels': the drift-bounded generator's GENISA
                # step and pose, the saturation's first-stage test, the stiction's difference
                # band and the parallel model's step in one compiled call (kernel.fdi_tick: the
                # operations of DriftBoundedGenerator.step_from, _RoverGenisa.step,
                # saturation.estimate_step, saturation.difference_band and rover_rk4_step),
                # the objects' state left as those leave it; a side at its traction limit at
                # the step's start takes _estimate, as below (tests/test_onboard_tick.py)
                xo = self._parallel.x_hat
                self._yhat_ol.append(tuple(xo))
                gen = self._gen
                t0, t1 = tgt
                if not (math.isfinite(t0) and math.isfinite(t1)):
                    raise ValueError(f"Genisa.step: target must be 2 finite numbers, got "
                                     f"{tgt!r}")
                pose = gen.pose
                a, b = (prev, y) if est.tf is not None else (start, est.nu)
                c, k = self._fused
                (u0, u1, it, _err, conv, hit, evals, has_jac, j00, j01, j10, j11, n0, n1, n2,
                 n3, n4, n5, q0, q1, q2, edge, band, blo, bhi, x0, x1, x2, x3, x4,
                 x5) = kernel.fdi_tick(c, k, start[0], start[1], start[2], pose[0], pose[1],
                                       pose[2], t0, t1, a[0], a[1], a[2], b[0], b[1], b[2],
                                       prev[2], y[2], xo[0], xo[1], xo[2], xo[3], xo[4], xo[5],
                                       u[0], u[1])
                self.genisa._took(u0, u1, conv, hit, evals, has_jac, j00, j01, j10, j11,
                                  [n0, n1, n2, n3, n4, n5])
                gen.pose = [q0, q1, q2]
                self._yhat.append((xo[0], xo[1], xo[2], q0, q1, q2))
                self._parallel.x_hat = [x0, x1, x2, x3, x4, x5]
                g_u = (u0, u1)
                if edge:            # a side at its limit at the first stage
                    u_hat, sat, stuck = self._estimate(g_u, start, y[2], conv)
                else:
                    sat = False
                    u_hat, stuck = self.stiction.estimate_banded(
                        g_u, self._u[-1], prev[2], y[2], conv, self._limited,
                        (blo, bhi) if band == 2 else None)
            else:
                self._yhat_ol.append(tuple(self._parallel.x_hat))
                measured = None if est.tf is None else (self._prev_y, y)
                yhat, res = self._gen.step_from(start, tgt, est.nu, measured)
                self._yhat.append(tuple(yhat))
                g_u, it, conv, hit = res.u_hat, res.iterations, res.converged, res.hit_bound
                if self._limited:
                    u_hat, sat, stuck = self._estimate(g_u, start, y[2], conv)
                else:
                    sat = False
                    u_hat, stuck = self.stiction.estimate(g_u, self._u[-1], prev[2], y[2],
                                                          conv)
                self._parallel.step(u)
            self._uhat.append(u_hat)
            self._stuck.append(stuck)
            self._saturated.append(sat)
            self._iters.append(it)
            self._converged.append(conv)
            self._bound.append(hit)
            if self._limited and not conv:
                # analytic_model.reach.beyond_limit's certificate on this step, by the kernel
                # (the same flags, tests/test_reach.py; the array function costs ~0.5 ms a call)
                t_u, t_r = tgt
                self._out_of_reach += kernel.out_of_reach(
                    kernel.coefficients(self.params), BAND_N, reach.SPREAD_FACTOR,
                    float(start[0]), float(start[1]), float(start[2]), float(t_u), float(t_r),
                    float(g_u[0]), float(g_u[1]), self.dt)
        self._prev_y = y
        self._y.append(row)
        self._u.append(tuple(u))

    def _estimate(self, g_u, start, r1: float, converged: bool):
        """The reported ``u_hat`` of a step with the traction limit in the model: the
        saturation's choice (:func:`analytic_model.saturation.estimate_step`), else the
        stiction's with the band below the limit (:func:`saturation.difference_band`, formed
        only on a step that would be stuck). Returns ``(u_hat, saturated, stuck)``."""
        u_cmd = self._u[-1]
        u_hat, sat = saturation.estimate_step(self.params, g_u, u_cmd, start, self.dt,
                                              self.u_limits)
        if sat:
            return u_hat, True, False
        p = self.params

        def below_limit():
            return saturation.difference_band(p, g_u,
                                              saturation.step_stages(p, start, g_u, self.dt))
        u_hat, stuck = self.stiction.estimate(g_u, u_cmd, self._prev_y[2], r1, converged,
                                              below_limit)
        return u_hat, False, stuck

    def model_velocity(self) -> list[float] | None:
        """The open-loop parallel model's velocities ``[u, v, r]`` after the last step (the
        onboard model driven by the commands alone: what closed-loop FDIR uses in place of an
        excluded velocity channel); None before the first step."""
        return None if self._parallel is None else list(self._parallel.x_hat[:3])

    def open_loop(self) -> np.ndarray:
        """The open-loop parallel model's predictions of every tick so far, ``(N, 6)``: the
        ``yhat_ol.*`` columns of :meth:`columns` alone, which
        :func:`analytic_model.batch.fdi_columns` takes (``open_loop``) instead of running the
        recurrence again (the same floats)."""
        n = len(self._yhat_ol)
        return np.fromiter(itertools.chain.from_iterable(self._yhat_ol), dtype=float,
                           count=6 * n).reshape(n, 6)

    @property
    def yhat_ol_last(self) -> tuple[float, ...]:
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
        r_y = list(map(operator.sub, y, yh))
        if not self._uhat:
            return r_y, None
        uh, u = self._uhat[-1], self._u[-2]
        r_u = (uh[0] - u[0], uh[1] - u[1])
        prev = self._y_raw[-2]
        if self._missing and (any(v != v for v in y[:3]) or any(v != v for v in prev[:3])):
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
        """Mean and max iterations, non-converged, bound-hitting, yaw-stuck, saturated and
        out-of-reach steps (summary.json; analytic_model.reach)."""
        it = np.array(self._iters, dtype=float)
        return {
            "steps": int(len(it)),
            "mean_iterations": float(it.mean()) if len(it) else math.nan,
            "max_iterations": int(it.max()) if len(it) else 0,
            "nonconverged_steps": int(len(it) - sum(self._converged)),
            "bound_steps": int(sum(self._bound)),
            "yaw_stuck_steps": int(sum(self._stuck)),
            "saturated_steps": int(sum(self._saturated)),
            "out_of_reach_steps": int(self._out_of_reach),
            "tol": self.genisa.options.tol,
        }


def _floats(v) -> list[float]:
    """A tick's values as a new list of floats."""
    if isinstance(v, np.ndarray) and v.dtype == np.float64:
        return v.tolist()
    return list(map(float, v))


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
