"""GENISA: Generic Inverse Simulation Algorithm, generic over the model.

Given a model ``f(x, u, p) -> x_dot``, a one-step integrator (signature of
:func:`analytic_model.integrate.rk4_step`) and a sequence of targets for chosen outputs, find
per time step the zero-order-hold input that makes the model's outputs meet the targets. This is
the inverted model ``F^-1`` of the paper (Shilliday, McGookin & Thomson, CoDIT 2022, Fig. 6b) and
produces the input estimate ``u_hat`` for the input residual ``r_u = u_hat - u``.

Algorithm (the paper's Fig. 8; domain notes section 3)
------------------------------------------------------
For each step k -> k+1, inputs held constant over the step:

1. Start from the state ``x_k`` (see *Start state* below) and a guess ``u`` (warm start: the
   input accepted at the previous step, or optionally its linear extrapolation; ``u0`` at the
   first step).
2. Integrate the model over the step with the guess, ``x_{k+1} = step(f, x_k, u, dt, p)``, and
   compute the targeted outputs ``y = h(x_k, x_{k+1}, u)``.
3. ``e = target_k - y``; stop if ``max_i |e_i| <= tol`` (converged) or at the iteration cap
   (flagged not converged).
4. Jacobian ``dy/du`` by forward differences, perturbing each input by ``fd_step`` (one extra
   integration per input), or reused (see *Jacobian*); Newton update
   ``u <- clip(u + damping * J^-1 e, u_min, u_max)``; back to 2.
5. Save ``u`` as ``u_hat_k`` and the state integrated with it as the accepted ``x_{k+1}``;
   advance.

The number of outputs must equal the number of inputs (a square Newton system, as in GENISA);
for the rover, two outputs for the two voltages. 2 x 2 systems are solved by hand with Python
floats, which keeps a step at a few integrations' cost.

Targets: accelerations (the design choice)
------------------------------------------
The output map ``h`` decides what is targeted; three are provided:

* :class:`MeanAcceleration` (default): the step-mean body acceleration of the integrated model,
  ``(nu_{k+1} - nu_k) / dt`` for the surge and yaw components. This is what the paper does ("the
  GENISA is driven by the measured accelerations of the rover") written as a sampled quantity: it
  is exactly what differencing measured velocities at the control rate, or averaging an IMU over
  the tick, gives, and its targets follow from a state log with
  :meth:`MeanAcceleration.targets_from_states`. It is the integrated model's output, as in Fig. 8.
  Its Jacobian is nearly constant (exactly constant for the linear part of the model; the
  Coriolis and smooth-Coulomb terms make it vary with the state), so a reused Jacobian works,
  but each correction costs one integration and reaching the default tolerance takes about two
  (controller-like inputs: 1.9 to 2.5 corrections per step measured; random +-12 V jumps, where
  the yaw rate crosses zero inside most steps: 2.6 with ``"fd"``).
* :class:`DerivativeAtStep`: the model's instantaneous ``f(x_k, u)`` at the start of the step.
  For the rover below its traction limit this is exactly affine in the voltages,
  ``nu_dot = A0(x) + Bv V`` with constant ``Bv``
  (:func:`analytic_model.dynamics.nu_dot_input_jacobian`), so with that Jacobian (or a
  reused finite-difference one) Newton is exact in one correction and agrees with the algebraic
  inverse; no integration is needed inside the Newton loop (the step is integrated once, after
  convergence), which makes it the cheapest option. Its target is the acceleration just after
  the input change at ``t_k``, an instantaneous quantity that a measured signal gives only if it
  is sampled (not averaged) over the tick.
* :class:`StateAtStepEnd`: states at the end of the step, e.g. position and heading. Provided to
  demonstrate why the paper does not do this (next section).

Why accelerations (Astrom, Hagander & Sternby, Automatica 1984): exactly inverting, step by step,
an output of relative degree 2 (voltage -> position, through velocity) inverts a zero-order-hold
discretisation that has a sampling zero near -1 (exactly -1 for a double integrator, about -0.94
for this rover's motor time constant at 100 Hz). The inverse therefore has a pole near -1: any
error or noise in the targets excites an alternating +-1 "chatter" of the inputs that decays only
slowly (relative degree 3, e.g. with motor inductance, gives a zero outside the unit circle and an
unstable inverse). Accelerations have relative degree 0: the inverse is static, the Jacobian is
well conditioned, and for a linear motor model it is constant, so Newton converges in about one
iteration (domain notes section 3). The tests demonstrate both behaviours.

Start state
-----------
Each step starts either from the model's own accepted state (``"model"``: the paper's Fig. 8,
the state integrated with the previous step's accepted input) or from a state supplied per step
by the caller (measured velocities and pose, onboard). The streaming :class:`Genisa` takes
``x_k`` per call (``None`` for the model state); :func:`invert` takes ``x0`` (model mode) or
``states`` (one supplied state per step).

Jacobian
--------
``options.jacobian`` is

* ``"fd"``: recompute by forward differences at every Newton iteration (classic GENISA;
  quadratic convergence, ``n_u`` extra integrations per iteration);
* ``"fd-once"`` (default): compute once, at the first iteration that needs it, and reuse it across
  steps while it stays valid: after every correction it is refreshed by Broyden's rank-one secant
  update from the step just taken (free: no extra integration; Broyden, Math. Comp. 19, 1965),
  and it is recomputed at the current guess whenever a correction made with it fails to shrink
  the error to ``options.contraction`` of its previous value (with a ``first_guess`` predictor,
  :class:`Genisa`: computed afresh at every step's predicted input instead);
* an explicit ``(n_y, n_u)`` matrix, used as given and never updated: pass it when it is exact,
  e.g. ``nu_dot_input_jacobian(p)[[0, 2]]`` with :class:`DerivativeAtStep`.

Non-convergence is never silent: each step returns ``converged`` and ``hit_bound`` flags, the
batch result counts them, and :func:`invert` warns when any step did not converge.

References
----------
Hess, Gao & Wang, "Generalized technique for inverse simulation applied to aircraft
manoeuvres", J. Guidance, Control, and Dynamics 14(5), 1991 (integration-based inverse
simulation). Rutherford & Thomson, "Improved methodology for inverse simulation", Aeronautical
Journal 100(993), 1996 (GENISA: model as a black box, numerical Jacobian). Murray-Smith, "The
inverse simulation approach: a focused review of methods and applications", Mathematics and
Computers in Simulation 53, 2000. Thomson & Bradley, "Inverse simulation as a tool for flight
dynamics research - principles and applications", Progress in Aerospace Sciences 42, 2006.
Lu, Murray-Smith & Thomson, "Sensitivity-analysis method for inverse simulation application",
J. Guidance, Control, and Dynamics 30(1), 2007 (sensitivity equations instead of finite
differences). Astrom, Hagander & Sternby, "Zeros of sampled systems", Automatica 20(1), 1984.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from typing import Any, Callable, ClassVar, NamedTuple, Protocol, Sequence

import numpy as np

from .integrate import Dynamics, rk4_step

_GAUSS = 0.5 / math.sqrt(3.0)    # 2-point Gauss nodes at the middle -+ dt / (2 sqrt 3)

__all__ = [
    "OutputMap",
    "MeanAcceleration",
    "DerivativeAtStep",
    "StateAtStepEnd",
    "GenisaOptions",
    "StepResult",
    "GenisaResult",
    "Genisa",
    "invert",
]


# ---------------------------------------------------------------------- output maps
class OutputMap(Protocol):
    """What GENISA drives to the targets.

    Attributes
    ----------
    size : int
        Number of outputs n_y (must equal the number of inputs).
    needs_next_state : bool
        True if the outputs depend on the integrated end-of-step state; if False, GENISA calls
        the map with ``x_next=None`` and integrates the step only once, after convergence.
    """

    size: int
    needs_next_state: bool

    def __call__(
        self,
        f: Dynamics,
        p: Any,
        x_k: Sequence[float],
        x_next: Sequence[float] | None,
        u: Sequence[float],
        dt: float,
    ) -> Sequence[float]:
        """Return the n_y outputs for start state ``x_k``, end state ``x_next``, input ``u``."""
        ...


@dataclasses.dataclass(frozen=True)
class MeanAcceleration:
    """Step-mean rate of chosen states, ``(x_{k+1}[i] - x_k[i]) / dt`` (default GENISA output).

    Parameters
    ----------
    indices : tuple of int
        State components whose step-mean rate is targeted; default ``(0, 2)``: surge and yaw
        accelerations [m/s^2, rad/s^2] of the rover (sway acceleration does not depend on the
        voltages).
    """

    indices: tuple[int, ...] = (0, 2)
    needs_next_state: ClassVar[bool] = True

    @property
    def size(self) -> int:
        """Number of outputs."""
        return len(self.indices)

    def __call__(self, f, p, x_k, x_next, u, dt):
        """Outputs ``(x_next[i] - x_k[i]) / dt``, shape (n_y,)."""
        if len(self.indices) == 2:  # scalar fast path (the rover's surge and yaw)
            i, j = self.indices
            return ((x_next[i] - x_k[i]) / dt, (x_next[j] - x_k[j]) / dt)
        return [(x_next[i] - x_k[i]) / dt for i in self.indices]

    def targets_from_states(self, X: np.ndarray, dt: float) -> np.ndarray:
        """Targets matching this output from a state log.

        Parameters
        ----------
        X : array_like, shape (N + 1, n_x)
            States at the sample instants (measured or simulated).
        dt : float
            Sample period [s].

        Returns
        -------
        numpy.ndarray, shape (N, n_y)
            ``(X[k + 1, i] - X[k, i]) / dt``.
        """
        X = np.asarray(X, dtype=float)
        idx = list(self.indices)
        return (X[1:, idx] - X[:-1, idx]) / dt


@dataclasses.dataclass(frozen=True)
class DerivativeAtStep:
    """Model derivative at the start of the step, ``f(x_k, u)[i]``.

    Parameters
    ----------
    indices : tuple of int
        Components of ``f`` targeted; default ``(0, 2)``: instantaneous surge and yaw
        accelerations [m/s^2, rad/s^2].
    """

    indices: tuple[int, ...] = (0, 2)
    needs_next_state: ClassVar[bool] = False

    @property
    def size(self) -> int:
        """Number of outputs."""
        return len(self.indices)

    def __call__(self, f, p, x_k, x_next, u, dt):
        """Outputs ``f(x_k, u, p)[i]``, shape (n_y,)."""
        xdot = f(x_k, u, p)
        if len(self.indices) == 2:  # scalar fast path
            i, j = self.indices
            return (xdot[i], xdot[j])
        return [xdot[i] for i in self.indices]


@dataclasses.dataclass(frozen=True)
class StateAtStepEnd:
    """States at the end of the step, ``x_{k+1}[i]`` (e.g. position and heading).

    Parameters
    ----------
    indices : tuple of int
        State components targeted; default ``(3, 5)``: X position [m] and heading [rad].
    """

    indices: tuple[int, ...] = (3, 5)
    needs_next_state: ClassVar[bool] = True

    @property
    def size(self) -> int:
        """Number of outputs."""
        return len(self.indices)

    def __call__(self, f, p, x_k, x_next, u, dt):
        """Outputs ``x_next[i]``, shape (n_y,)."""
        return [x_next[i] for i in self.indices]

    def targets_from_states(self, X: np.ndarray, dt: float) -> np.ndarray:
        """Targets ``X[k + 1, i]`` from a state log ``X`` of shape (N + 1, n_x); (N, n_y)."""
        X = np.asarray(X, dtype=float)
        return X[1:, list(self.indices)].copy()


# ---------------------------------------------------------------------- options and results
def _bound_vector(value: Any, name: str) -> tuple[float, ...] | float | None:
    if value is None:
        return None
    arr = np.asarray(value, dtype=float)
    if arr.ndim > 1 or np.any(np.isnan(arr)):
        raise ValueError(f"GenisaOptions.{name} must be None, a number or a 1-D sequence")
    return float(arr) if arr.ndim == 0 else tuple(arr.tolist())


@dataclasses.dataclass(frozen=True)
class GenisaOptions:
    """Settings of the per-step Newton-Raphson solve.

    Parameters
    ----------
    tol : float
        Convergence threshold on ``max_i |target_i - y_i|``, in the units of the outputs.
        Default 1e-8, meant for accelerations [m/s^2, rad/s^2]: for the rover that is a few
        1e-9 V per step, and it keeps the velocity drift of a model-mode run (at most
        ``tol * dt`` per step) negligible. Choose it for the output's units (position targets
        need about 1e-12 m for the same input accuracy).
    max_iter : int
        Iteration cap: the most Newton corrections per step (>= 1). Default 20.
    fd_step : float
        Forward-difference input perturbation [input units, V]. Default 1e-4 V: small against
        the nonlinearity over one step, large against rounding (the relative Jacobian error from
        rounding is ~1e-10 for accelerations at 100 Hz).
    damping : float
        Newton step factor in (0, 1]; 1 is the full step. Default 1.
    u_min, u_max : float or sequence of float or None
        Input bounds [input units]; each update is clipped to them and the step flagged
        ``hit_bound``. None: unbounded.
    jacobian : {"fd", "fd-once"} or array_like, shape (n_y, n_u)
        Jacobian strategy, see the module docstring. Default ``"fd-once"``.
    contraction : float
        A reused ``"fd-once"`` Jacobian stays valid while each correction made with it shrinks
        the error to at most this fraction of its previous value; in (0, 1). Default 0.5.
    secant_update : bool
        With ``"fd-once"``, refresh the reused Jacobian after every correction by Broyden's
        rank-one secant update from the step just taken (no extra integrations). Default True.
    warm_start : {"previous", "extrapolate", "derivative"}
        First guess of a step: the previous accepted input (default, as in GENISA), its
        linear extrapolation ``2 u_{k-1} - u_{k-2}``, which needs fewer corrections when the
        inputs are smooth (a controller's output) and more when they jump, or ``"derivative"``:
        the input that meets the targets with the model's derivative at the start of the
        step (one Newton step on ``f(x_k, u)``, three calls of ``f``, no integration; with
        :class:`MeanAcceleration` targets the derivative's mean along the path they imply,
        eight calls), which needs fewer corrections whatever the inputs do.
    """

    tol: float = 1e-8
    max_iter: int = 20
    fd_step: float = 1e-4
    damping: float = 1.0
    u_min: Any = None
    u_max: Any = None
    jacobian: Any = "fd-once"
    contraction: float = 0.5
    secant_update: bool = True
    warm_start: str = "previous"

    def __post_init__(self) -> None:
        if not (math.isfinite(self.tol) and self.tol > 0):
            raise ValueError(f"GenisaOptions.tol must be finite and > 0, got {self.tol!r}")
        if int(self.max_iter) != self.max_iter or self.max_iter < 1:
            raise ValueError(f"GenisaOptions.max_iter must be an integer >= 1, got {self.max_iter!r}")
        if not (math.isfinite(self.fd_step) and self.fd_step != 0):
            raise ValueError(f"GenisaOptions.fd_step must be finite and nonzero, got {self.fd_step!r}")
        if not 0 < self.damping <= 1:
            raise ValueError(f"GenisaOptions.damping must be in (0, 1], got {self.damping!r}")
        if not 0 < self.contraction < 1:
            raise ValueError(f"GenisaOptions.contraction must be in (0, 1), got {self.contraction!r}")
        if self.warm_start not in ("previous", "extrapolate", "derivative"):
            raise ValueError(
                "GenisaOptions.warm_start must be 'previous', 'extrapolate' or 'derivative', "
                f"got {self.warm_start!r}"
            )
        object.__setattr__(self, "max_iter", int(self.max_iter))
        object.__setattr__(self, "u_min", _bound_vector(self.u_min, "u_min"))
        object.__setattr__(self, "u_max", _bound_vector(self.u_max, "u_max"))
        if isinstance(self.jacobian, str):
            if self.jacobian not in ("fd", "fd-once"):
                raise ValueError(
                    f"GenisaOptions.jacobian must be 'fd', 'fd-once' or a matrix, got {self.jacobian!r}"
                )
        else:
            jac = np.asarray(self.jacobian, dtype=float)
            if jac.ndim != 2 or not np.all(np.isfinite(jac)):
                raise ValueError("GenisaOptions.jacobian matrix must be 2-D and finite")
            object.__setattr__(self, "jacobian", tuple(tuple(row) for row in jac.tolist()))


class StepResult(NamedTuple):
    """Outcome of one GENISA step (unpacks as ``u_hat, iterations, error, converged, hit_bound``)."""

    u_hat: tuple[float, ...]
    """Accepted input for the step, shape (n_u,) [input units, V]."""
    iterations: int
    """Newton corrections applied (0 if the warm start already met the tolerance)."""
    error: float
    """Final ``max_i |target_i - y_i|`` [output units]."""
    converged: bool
    """True if ``error <= tol``."""
    hit_bound: bool
    """True if the accepted input was clipped to a bound by its last correction."""


@dataclasses.dataclass(frozen=True, eq=False)
class GenisaResult:
    """Inverse simulation over a target sequence; time on axis 0, step k covers [t_k, t_k + dt).

    Attributes
    ----------
    u_hat : numpy.ndarray, shape (N, n_u)
        Estimated inputs [input units; V for the rover].
    iterations : numpy.ndarray of int, shape (N,)
        Newton corrections per step.
    error : numpy.ndarray, shape (N,)
        Final ``max_i |target_i - y_i|`` per step [output units].
    converged : numpy.ndarray of bool, shape (N,)
        ``error <= tol`` per step.
    hit_bound : numpy.ndarray of bool, shape (N,)
        Accepted input clipped to a bound, per step.
    x_start : numpy.ndarray, shape (N, n_x)
        State each step started from (model state, or the supplied state).
    x_end : numpy.ndarray, shape (N, n_x)
        Model state at the end of each step, integrated with ``u_hat[k]`` from ``x_start[k]``.
        In model mode ``x_start[k + 1] == x_end[k]``.
    dt : float
        Step length [s].
    jacobian_evaluations : int
        Finite-difference Jacobians computed over the run.
    """

    u_hat: np.ndarray
    iterations: np.ndarray
    error: np.ndarray
    converged: np.ndarray
    hit_bound: np.ndarray
    x_start: np.ndarray
    x_end: np.ndarray
    dt: float
    jacobian_evaluations: int

    @property
    def nonconverged_steps(self) -> int:
        """Number of steps that did not meet the tolerance."""
        return int(np.count_nonzero(~self.converged))

    @property
    def bound_steps(self) -> int:
        """Number of steps whose accepted input is clipped to a bound."""
        return int(np.count_nonzero(self.hit_bound))

    @property
    def mean_iterations(self) -> float:
        """Mean Newton corrections per step."""
        return float(np.mean(self.iterations)) if self.iterations.size else 0.0

    @property
    def max_iterations(self) -> int:
        """Most Newton corrections taken in one step."""
        return int(np.max(self.iterations)) if self.iterations.size else 0


# ---------------------------------------------------------------------- small-vector kernels
# The Newton loop runs on Python lists. For the rover's two inputs the kernels are written out
# with scalars: a two-element list comprehension costs several times a scalar expression in
# CPython, and these run several times per step at 100 Hz.


def _maxabs_n(e: Sequence[float]) -> float:
    """``max_i |e_i|``, NaN if any entry is NaN."""
    a = [abs(x) for x in e]
    return math.nan if any(x != x for x in a) else max(a)


def _maxabs_2(e: Sequence[float]) -> float:
    a, b = abs(e[0]), abs(e[1])
    return a if (a > b or a != a) else b


def _sub_n(a: Sequence[float], b: Sequence[float]) -> list[float]:
    """``a - b``."""
    return [x - y for x, y in zip(a, b)]


def _sub_2(a: Sequence[float], b: Sequence[float]) -> list[float]:
    return [a[0] - b[0], a[1] - b[1]]


def _axpy_n(u: Sequence[float], c: float, d: Sequence[float]) -> list[float]:
    """``u + c d``."""
    return [x + c * y for x, y in zip(u, d)]


def _axpy_2(u: Sequence[float], c: float, d: Sequence[float]) -> list[float]:
    return [u[0] + c * d[0], u[1] + c * d[1]]


def _solve_n(jac: list[list[float]], e: Sequence[float]) -> list[float] | None:
    """Solve ``jac @ d = e``; None if singular or not finite."""
    try:
        sol = np.linalg.solve(np.asarray(jac, dtype=float), np.asarray(e, dtype=float))
    except np.linalg.LinAlgError:
        return None
    return sol.tolist() if np.all(np.isfinite(sol)) else None


def _solve_2(jac: list[list[float]], e: Sequence[float]) -> list[float] | None:
    (a, b), (c, d) = jac
    det = a * d - b * c
    if det == 0.0 or not math.isfinite(det):
        return None
    e0, e1 = e
    return [(d * e0 - b * e1) / det, (a * e1 - c * e0) / det]


def _broyden_n(jac: list[list[float]], du: Sequence[float], dy: Sequence[float], min_sq: float) -> None:
    """Broyden rank-one update in place, ``J += (dy - J du) du^T / (du^T du)``.

    Skipped when ``du^T du < min_sq``: for corrections that small ``dy`` is mostly rounding.
    """
    ss = sum(x * x for x in du)
    if not ss >= min_sq:
        return
    for row, dyi in zip(jac, dy):
        r = (dyi - sum(a * b for a, b in zip(row, du))) / ss
        for j, dj in enumerate(du):
            row[j] += r * dj


def _broyden_2(jac: list[list[float]], du: Sequence[float], dy: Sequence[float], min_sq: float) -> None:
    d0, d1 = du
    ss = d0 * d0 + d1 * d1
    if not ss >= min_sq:
        return
    for row, dyi in zip(jac, dy):
        r = (dyi - row[0] * d0 - row[1] * d1) / ss
        row[0] += r * d0
        row[1] += r * d1


class _Kernels(NamedTuple):
    maxabs: Any
    sub: Any
    axpy: Any
    solve: Any
    broyden: Any


_KERNELS_2 = _Kernels(_maxabs_2, _sub_2, _axpy_2, _solve_2, _broyden_2)
_KERNELS_N = _Kernels(_maxabs_n, _sub_n, _axpy_n, _solve_n, _broyden_n)


def _per_input(bound: Any, n: int, default: float) -> list[float]:
    if bound is None:
        return [default] * n
    if isinstance(bound, float):
        return [bound] * n
    if len(bound) != n:
        raise ValueError(f"GENISA: input bound has {len(bound)} entries for {n} inputs")
    return list(bound)


# ---------------------------------------------------------------------- streaming stepper
class Genisa:
    """Streaming GENISA: one inversion step per call, for tick-by-tick onboard use.

    Parameters
    ----------
    f : callable
        Model ``f(x, u, p) -> x_dot``.
    params : object
        Model parameters, passed to ``f``.
    dt : float
        Step length [s], > 0 (the control period; inputs are held over it).
    output : OutputMap, optional
        What is targeted; default :class:`MeanAcceleration` ``(0, 2)``.
    options : GenisaOptions, optional
        Newton settings.
    integrator : callable, optional
        One-step integrator with the signature of :func:`~analytic_model.integrate.rk4_step`.
    u0 : sequence of float, shape (n_u,), optional
        Guess for the first step [V]; default zeros. Later steps warm-start from the accepted
        inputs (``options.warm_start``).
    x0 : sequence of float, shape (n_x,), optional
        Initial model state, required for model-state mode (``step(None, target)``).
    first_guess : callable, optional
        ``first_guess(x_k, target_k) -> u`` (lists of float): a model-specific predictor that
        replaces ``options.warm_start`` (clipped to the bounds), e.g. the closed-form inverse of
        a model's affine part (:func:`analytic_model.dynamics.unlimited_inverse`). A model whose
        input gain vanishes somewhere (a saturation) needs one: Newton cannot leave a region
        where the Jacobian is singular, and a warm start from the previous step may be in one.
        With a predictor, an ``"fd-once"`` Jacobian is computed afresh at the predicted input of
        every step and then only secant-updated within the step (no contraction-triggered
        refresh), the choice of :func:`analytic_model.batch.genisa_steps`: a Jacobian carried
        over from another step may belong to the other side of a saturation.
    jacobian_floor : (n_y, n_u) matrix, optional
        For a model that saturates: a column of the finite-difference (or secant-updated)
        Jacobian whose squared norm is below 1e-6 of this matrix's column is replaced by it.
        Past a saturation the column is exactly zero and Newton cannot move that input even when
        the target is reachable by moving it back; the floor (the slope below the saturation)
        gives a chord step towards it. Columns that are merely small (part of the step past the
        limit) keep their true slope, so Newton stays fast there.

    Attributes
    ----------
    x_next : list of float or None
        Accepted model state at the end of the last step (the next model-mode start state).
    u_prev : list of float
        Last accepted input.
    steps, nonconverged_steps, bound_steps, jacobian_evaluations : int
        Running counts.
    """

    def __init__(
        self,
        f: Dynamics,
        params: Any,
        dt: float,
        output: OutputMap | None = None,
        options: GenisaOptions | None = None,
        integrator=rk4_step,
        u0: Sequence[float] | None = None,
        x0: Sequence[float] | None = None,
        first_guess: Callable[[list[float], list[float]], Sequence[float]] | None = None,
        jacobian_floor: Sequence[Sequence[float]] | None = None,
    ) -> None:
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"Genisa: dt must be finite and > 0, got {dt!r}")
        self.f = f
        self.params = params
        self.dt = float(dt)
        self.output = MeanAcceleration() if output is None else output
        self.options = GenisaOptions() if options is None else options
        self.integrator = integrator
        self._predictor = first_guess
        n = self.output.size
        self._floor = None
        if jacobian_floor is not None:
            fl = [[float(a) for a in row] for row in jacobian_floor]
            if len(fl) != n or any(len(row) != n for row in fl):
                raise ValueError(f"Genisa: jacobian_floor must be {n} x {n}")
            # per column: (column, 1e-6 of its squared norm)
            self._floor = [([row[j] for row in fl], 1e-6 * sum(row[j] ** 2 for row in fl))
                           for j in range(n)]
        self.n_inputs = n
        self.u_prev = [0.0] * n if u0 is None else [float(a) for a in u0]
        if len(self.u_prev) != n:
            raise ValueError(
                f"Genisa: u0 has {len(self.u_prev)} entries but the output map has {n} outputs "
                "(GENISA needs as many outputs as inputs)"
            )
        self._u_prev2: list[float] | None = None  # input accepted two steps ago (extrapolation)
        self.x_next = None if x0 is None else np.asarray(x0, dtype=float).tolist()
        opts = self.options
        self._lo = _per_input(opts.u_min, n, -math.inf)
        self._hi = _per_input(opts.u_max, n, math.inf)
        if any(lo > hi for lo, hi in zip(self._lo, self._hi)):
            raise ValueError("Genisa: u_min must not exceed u_max")
        self._bounded = opts.u_min is not None or opts.u_max is not None
        if isinstance(opts.jacobian, str):
            self._mode, self._jac = opts.jacobian, None
        else:
            self._mode, self._jac = "fixed", [list(row) for row in opts.jacobian]
            if len(self._jac) != n or any(len(row) != n for row in self._jac):
                raise ValueError(f"Genisa: explicit jacobian must be {n} x {n}")
        self._secant = opts.secant_update and self._mode == "fd-once"
        self._secant_min_sq = (1e-4 * opts.fd_step) ** 2  # see _broyden_n
        self._k = _KERNELS_2 if n == 2 else _KERNELS_N
        self.steps = 0
        self.nonconverged_steps = 0
        self.bound_steps = 0
        self.jacobian_evaluations = 0

    # ------------------------------------------------------------------
    def _outputs(self, x_k: list[float], u: list[float]) -> tuple[list[float] | None, Sequence[float]]:
        """Integrate the step if the output needs it; return ``(x_next, y)``."""
        x_next = (
            self.integrator(self.f, x_k, u, self.dt, self.params)
            if self.output.needs_next_state
            else None
        )
        return x_next, self.output(self.f, self.params, x_k, x_next, u, self.dt)

    def _fd_jacobian(self, x_k: list[float], u: list[float], y: Sequence[float]) -> list[list[float]]:
        """Forward-difference ``dy/du`` at ``u`` (one evaluation per input); rows = outputs."""
        h = self.options.fd_step
        cols = []
        for j in range(self.n_inputs):
            up = list(u)
            up[j] += h
            yp = self._outputs(x_k, up)[1]
            cols.append([(a - b) / h for a, b in zip(yp, y)])
        self.jacobian_evaluations += 1
        return [list(row) for row in zip(*cols)]

    def _apply_floor(self) -> None:
        """Replace the flat columns of the current Jacobian (``jacobian_floor``)."""
        jac = self._jac
        for j, (col, min_sq) in enumerate(self._floor):
            if sum(row[j] ** 2 for row in jac) < min_sq:
                for row, c in zip(jac, col):
                    row[j] = c

    def _clip(self, u: list[float]) -> bool:
        """Clip ``u`` in place to the bounds; return True if any component was clipped."""
        clipped = False
        for i, (lo, hi) in enumerate(zip(self._lo, self._hi)):
            if u[i] < lo:
                u[i], clipped = lo, True
            elif u[i] > hi:
                u[i], clipped = hi, True
        return clipped

    def _first_guess(self, x: list[float], tgt: list[float]) -> list[float]:
        """Warm start: previous accepted input, its linear extrapolation, or the input that meets
        the targets with the derivative at the start of the step (clipped); or the model's own
        predictor when one was given."""
        if self._predictor is not None:
            u = [float(a) for a in self._predictor(x, tgt)]
            if self._bounded:
                self._clip(u)
            return u
        if self.options.warm_start == "derivative":
            u = self._derivative_guess(x, tgt)
            if u is not None:
                if self._bounded:
                    self._clip(u)
                return u
        if self.options.warm_start == "extrapolate" and self._u_prev2 is not None:
            u = self._k.axpy(self.u_prev, 1.0, self._k.sub(self.u_prev, self._u_prev2))
            if self._bounded:
                self._clip(u)
            return u
        return list(self.u_prev)

    def _derivative_guess(self, x: list[float], tgt: list[float]) -> list[float] | None:
        """One Newton step from the previous input on the *instantaneous* map
        ``u -> f(x_k, u)[indices]``, with its Jacobian by finite differences (n_u + 1 calls of
        ``f``, no integration). For a model affine in ``u`` (the rover: tau is affine in the
        voltages) this is the closed-form inverse of the derivative at the start of the step,
        and it differs from the step-mean target's solution only by the change of the state
        over one step: the Newton corrections that follow start O(dt) away instead of a whole
        input step away.
        """
        idx = getattr(self.output, "indices", None)
        if idx is None or len(idx) != self.n_inputs:
            return None
        f, p, h = self.f, self.params, self.options.fd_step
        u0 = list(self.u_prev)
        if isinstance(self.output, MeanAcceleration):
            # Step-mean rates: the mean of the derivative over the path the targets imply
            # (analytic_model.dynamics.step_mean_inverse, the rover's closed form of the same):
            # the targeted components at the step's mean state, the midpoint less
            # dt^2 x_ddot / 12 (x_ddot = df/dx . t, by a difference along t), the derivative
            # averaged over the 2-point Gauss nodes about it, -+ dt / (2 sqrt 3) along t.
            # It takes the midpoint's O(dt^2) terms: on white random +-12 V inputs to the shipped
            # rover model 1.56 corrections a step, 2.05 from the midpoint (tests/test_genisa.py).
            dt = self.dt
            mid = list(x)
            for i, a in zip(idx, tgt):
                mid[i] += 0.5 * dt * a
            dm = f(mid, u0, p)
            probe = list(mid)
            for i, a in zip(idx, tgt):
                probe[i] += h * a
            dp = f(probe, u0, p)
            nodes = []
            for sgn in (-1.0, 1.0):
                xn = list(mid)
                for i, a in zip(idx, tgt):
                    xn[i] += -dt * dt / 12.0 * (dp[i] - dm[i]) / h + sgn * _GAUSS * dt * a
                nodes.append(xn)
        else:
            nodes = [list(x)]
        y0 = [0.0] * len(idx)
        cols = [[0.0] * len(idx) for _ in range(self.n_inputs)]
        w = 1.0 / len(nodes)
        for xn in nodes:
            d0 = f(xn, u0, p)
            for m, i in enumerate(idx):
                y0[m] += w * d0[i]
            for j in range(self.n_inputs):
                up = list(u0)
                up[j] += h
                dj = f(xn, up, p)
                for m, i in enumerate(idx):
                    cols[j][m] += w * (dj[i] - d0[i]) / h
        jac = [list(row) for row in zip(*cols)]
        du = self._k.solve(jac, self._k.sub(tgt, y0))
        return None if du is None else self._k.axpy(u0, 1.0, du)

    def step(self, x_k: Sequence[float] | None, target_k: Sequence[float]) -> StepResult:
        """Invert one step: find the held input that meets ``target_k`` from ``x_k``.

        Parameters
        ----------
        x_k : sequence of float, shape (n_x,), or None
            State to start the step from (e.g. measured velocities and pose). None: the model's
            accepted state from the previous step (paper's Fig. 8), or ``x0`` at the first step.
        target_k : sequence of float, shape (n_y,)
            Targets for the outputs over this step [output units].

        Returns
        -------
        StepResult
            ``(u_hat, iterations, error, converged, hit_bound)``; the accepted end state is in
            :attr:`x_next`.

        Raises
        ------
        ValueError
            If ``x_k`` is None with no model state yet, or ``target_k`` has the wrong length or
            is not finite.
        """
        if x_k is None:
            if self.x_next is None:
                raise ValueError("Genisa.step: x_k is None but there is no model state (give x0)")
            x = self.x_next
        else:
            x = x_k.tolist() if isinstance(x_k, np.ndarray) else list(x_k)
        tgt = target_k.tolist() if isinstance(target_k, np.ndarray) else list(target_k)
        if len(tgt) != self.n_inputs or not all(map(math.isfinite, tgt)):
            raise ValueError(
                f"Genisa.step: target must be {self.n_inputs} finite numbers, got {target_k!r}"
            )
        opts = self.options
        tol, max_iter, damping, contraction = opts.tol, opts.max_iter, opts.damping, opts.contraction
        mode, k, outputs = self._mode, self._k, self._outputs

        u = self._first_guess(x, tgt)
        per_step = self._predictor is not None and mode == "fd-once"
        if per_step:
            self._jac = None
        x_next, y = outputs(x, u)
        e = k.sub(tgt, y)
        err = k.maxabs(e)
        iterations = 0
        converged = hit = False
        while True:
            if err <= tol:
                converged = True
                break
            if iterations >= max_iter or not math.isfinite(err):
                break
            fresh = mode == "fd" or self._jac is None
            if fresh:
                self._jac = self._fd_jacobian(x, u, y)
                if self._floor is not None:
                    self._apply_floor()
            du = k.solve(self._jac, e)
            if du is None:  # singular or non-finite Jacobian: no correction possible
                if mode != "fixed":
                    self._jac = None
                break
            u_new = k.axpy(u, damping, du)
            if self._bounded:
                hit = self._clip(u_new)
                if hit and u_new == u:  # pinned at a bound: the target is unreachable
                    break
            x_next, y_new = outputs(x, u_new)
            e = k.sub(tgt, y_new)
            err_new = k.maxabs(e)
            iterations += 1
            if self._secant:
                k.broyden(self._jac, k.sub(u_new, u), k.sub(y_new, y), self._secant_min_sq)
                if self._floor is not None:
                    self._apply_floor()
            if (mode == "fd-once" and not per_step and not fresh and not hit
                    and not err_new <= contraction * err):
                self._jac = None  # no longer valid here: recompute at the current guess
            u, y, err = u_new, y_new, err_new

        if x_next is None:  # the output did not need the end state: integrate the accepted input
            x_next = self.integrator(self.f, x, u, self.dt, self.params)
        self.x_next = x_next
        self._u_prev2, self.u_prev = self.u_prev, u
        self.steps += 1
        self.nonconverged_steps += not converged
        self.bound_steps += hit
        return StepResult(tuple(u), iterations, err, converged, hit)


# ---------------------------------------------------------------------- batch interface
def invert(
    f: Dynamics,
    params: Any,
    targets: np.ndarray,
    dt: float,
    *,
    output: OutputMap | None = None,
    x0: Sequence[float] | None = None,
    states: np.ndarray | None = None,
    u0: Sequence[float] | None = None,
    options: GenisaOptions | None = None,
    integrator=rk4_step,
    warn: bool = True,
) -> GenisaResult:
    """Run GENISA over a whole target sequence.

    Parameters
    ----------
    f : callable
        Model ``f(x, u, p) -> x_dot``.
    params : object
        Model parameters.
    targets : array_like, shape (N, n_y)
        Target outputs per step [output units]; e.g. ``MeanAcceleration().targets_from_states``.
    dt : float
        Step length [s].
    output : OutputMap, optional
        Default :class:`MeanAcceleration` ``(0, 2)``.
    x0 : array_like, shape (n_x,), optional
        Model mode: initial state; each later step starts from the accepted model state.
    states : array_like, shape (N, n_x), optional
        Supplied-state mode: the state to start each step from (e.g. measured). Give exactly one
        of ``x0`` and ``states``.
    u0 : array_like, shape (n_u,), optional
        Guess for the first step [V]; default zeros.
    options : GenisaOptions, optional
    integrator : callable, optional
        One-step integrator, default :func:`~analytic_model.integrate.rk4_step`.
    warn : bool, optional
        Emit a ``RuntimeWarning`` if any step did not converge (default True).

    Returns
    -------
    GenisaResult

    Raises
    ------
    ValueError
        On inconsistent shapes, non-finite data, or not exactly one of ``x0`` / ``states``.
    """
    T = np.asarray(targets, dtype=float)
    if T.ndim != 2 or not np.all(np.isfinite(T)):
        raise ValueError(f"invert: targets must be a finite (N, n_y) array, got shape {T.shape}")
    if (x0 is None) == (states is None):
        raise ValueError("invert: give exactly one of x0 (model mode) or states (supplied states)")
    if states is not None:
        S = np.asarray(states, dtype=float)
        if S.ndim != 2 or S.shape[0] != T.shape[0] or not np.all(np.isfinite(S)):
            raise ValueError(
                f"invert: states must be a finite (N, n_x) array with N = {T.shape[0]}, got {S.shape}"
            )
        x_init, n_x = None, S.shape[1]
        rows = S.tolist()
    else:
        x_init = np.asarray(x0, dtype=float)
        if x_init.ndim != 1 or not np.all(np.isfinite(x_init)):
            raise ValueError("invert: x0 must be a finite 1-D array")
        n_x = x_init.shape[0]
        rows = [None] * T.shape[0]
    stepper = Genisa(
        f, params, dt, output=output, options=options, integrator=integrator, u0=u0, x0=x_init
    )
    if T.shape[1] != stepper.n_inputs:
        raise ValueError(
            f"invert: targets have {T.shape[1]} columns, the output map has {stepper.n_inputs}"
        )
    x_start, x_end, outcomes = [], [], []
    for row, tgt in zip(rows, T.tolist()):
        x_start.append(stepper.x_next if row is None else row)
        outcomes.append(stepper.step(row, tgt))
        x_end.append(stepper.x_next)
    u_hat, iters, err, conv, hit = zip(*outcomes) if outcomes else ((),) * 5
    N = T.shape[0]
    result = GenisaResult(
        u_hat=np.array(u_hat, dtype=float).reshape(N, stepper.n_inputs),
        iterations=np.array(iters, dtype=int),
        error=np.array(err, dtype=float),
        converged=np.array(conv, dtype=bool),
        hit_bound=np.array(hit, dtype=bool),
        x_start=np.array(x_start, dtype=float).reshape(N, n_x),
        x_end=np.array(x_end, dtype=float).reshape(N, n_x),
        dt=float(dt),
        jacobian_evaluations=stepper.jacobian_evaluations,
    )
    if warn and result.nonconverged_steps:
        warnings.warn(
            f"GENISA: {result.nonconverged_steps} of {N} steps did not converge "
            f"({result.bound_steps} at an input bound); see GenisaResult.converged",
            RuntimeWarning,
            stacklevel=2,
        )
    return result
