"""Fixed-step integration of ``x_dot = f(x, u, p)``, kept apart from the dynamics.

Any model with the signature ``f(x, u, p) -> sequence of floats`` can be integrated; the forward
model, GENISA (:mod:`analytic_model.genisa`) and any solver share the same ``f``.

Inputs are held constant over a step (zero-order hold, as a digital controller applies them).
The heading ``psi`` is integrated as a continuous angle and never wrapped here: wrapping inside
the integrator would put 2 pi jumps into the state and into any difference of states (a residual,
a finite-difference Jacobian). Wrap only for display, or when comparing headings.
"""

from __future__ import annotations

from typing import Any, Callable, Sequence

import numpy as np

__all__ = ["rk4_step", "simulate", "Dynamics"]

Dynamics = Callable[[Sequence[float], Sequence[float], Any], Sequence[float]]
"""Type of a model: ``f(x, u, params) -> x_dot``."""


def rk4_step(f: Dynamics, x: Sequence[float], u: Sequence[float], dt: float, p: Any) -> list[float]:
    """One classical 4th-order Runge-Kutta step with the input held over the step.

    Parameters
    ----------
    f : callable
        Model ``f(x, u, p) -> x_dot`` (any state length).
    x : sequence of float, shape (n_x,)
        State at the start of the step.
    u : sequence of float, shape (n_u,)
        Input, held constant (zero-order hold) over ``[t, t + dt)``.
    dt : float
        Step length [s].
    p : object
        Parameters passed through to ``f``.

    Returns
    -------
    list of float, shape (n_x,)
        State at ``t + dt``. Angles are not wrapped.

    Notes
    -----
    Written with Python scalars: NumPy arrays are converted once (``tolist``), which for a
    6-state model is several times faster than small-array arithmetic. Six-state models (the
    rover) take an unrolled path that does the same arithmetic in the same order as the generic
    path, about 30 % faster in CPython; the two are tested against each other.
    """
    if isinstance(x, np.ndarray):
        x = x.tolist()
    if isinstance(u, np.ndarray):
        u = u.tolist()
    if len(x) == 6:
        return _rk4_step6(f, x, u, dt, p)
    h2 = 0.5 * dt
    k1 = f(x, u, p)
    k2 = f([a + h2 * b for a, b in zip(x, k1)], u, p)
    k3 = f([a + h2 * b for a, b in zip(x, k2)], u, p)
    k4 = f([a + dt * b for a, b in zip(x, k3)], u, p)
    h6 = dt / 6.0
    return [a + h6 * (b1 + 2.0 * (b2 + b3) + b4) for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4)]


def _rk4_step6(f: Dynamics, x: Sequence[float], u: Sequence[float], dt: float, p: Any) -> list[float]:
    """:func:`rk4_step` unrolled for a 6-state model (same arithmetic, same order)."""
    h2 = 0.5 * dt
    x0, x1, x2, x3, x4, x5 = x
    a0, a1, a2, a3, a4, a5 = f(x, u, p)
    b0, b1, b2, b3, b4, b5 = f(
        (x0 + h2 * a0, x1 + h2 * a1, x2 + h2 * a2, x3 + h2 * a3, x4 + h2 * a4, x5 + h2 * a5), u, p
    )
    c0, c1, c2, c3, c4, c5 = f(
        (x0 + h2 * b0, x1 + h2 * b1, x2 + h2 * b2, x3 + h2 * b3, x4 + h2 * b4, x5 + h2 * b5), u, p
    )
    d0, d1, d2, d3, d4, d5 = f(
        (x0 + dt * c0, x1 + dt * c1, x2 + dt * c2, x3 + dt * c3, x4 + dt * c4, x5 + dt * c5), u, p
    )
    h6 = dt / 6.0
    return [
        x0 + h6 * (a0 + 2.0 * (b0 + c0) + d0),
        x1 + h6 * (a1 + 2.0 * (b1 + c1) + d1),
        x2 + h6 * (a2 + 2.0 * (b2 + c2) + d2),
        x3 + h6 * (a3 + 2.0 * (b3 + c3) + d3),
        x4 + h6 * (a4 + 2.0 * (b4 + c4) + d4),
        x5 + h6 * (a5 + 2.0 * (b5 + c5) + d5),
    ]


def simulate(
    f: Dynamics,
    x0: Sequence[float],
    U: np.ndarray,
    dt: float,
    p: Any,
    step: Callable[..., Sequence[float]] = rk4_step,
) -> np.ndarray:
    """Integrate a model over a sequence of zero-order-hold inputs.

    Parameters
    ----------
    f : callable
        Model ``f(x, u, p) -> x_dot``.
    x0 : array_like, shape (n_x,)
        Initial state.
    U : array_like, shape (N, n_u)
        Input applied over step k, ``[t_k, t_k + dt)``; time on axis 0.
    dt : float
        Step length [s], > 0.
    p : object
        Parameters passed through to ``f``.
    step : callable, optional
        One-step integrator with the signature of :func:`rk4_step` (default).

    Returns
    -------
    numpy.ndarray, shape (N + 1, n_x)
        ``X[0] = x0`` and ``X[k + 1]`` the state after step k. Angles are not wrapped.

    Raises
    ------
    ValueError
        If shapes are wrong, ``dt`` is not positive, or an input or state is not finite.
    """
    x = np.asarray(x0, dtype=float)
    U = np.asarray(U, dtype=float)
    if x.ndim != 1 or U.ndim != 2:
        raise ValueError(f"simulate: x0 must be 1-D and U 2-D (N, n_u), got {x.shape}, {U.shape}")
    if not dt > 0.0:
        raise ValueError(f"simulate: dt must be > 0, got {dt!r}")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(U))):
        raise ValueError("simulate: x0 and U must be finite")
    X = np.empty((U.shape[0] + 1, x.shape[0]))
    X[0] = x
    xk = x.tolist()
    for k, uk in enumerate(U.tolist()):
        xk = step(f, xk, uk, dt, p)
        X[k + 1] = xk
    if not np.all(np.isfinite(X)):
        raise ValueError("simulate: the state became non-finite (step too long for the model?)")
    return X
