"""Onboard analytic model of a 4-wheel skid-steer rover and its inverse simulation.

This is "the model" of the paper (Shilliday, McGookin & Thomson, CoDIT 2022): the forward model
``F^(x^, u)`` (Fossen 3-DOF + DC motors, eq. (1)) and its inversion by GENISA (Fig. 8). It is the
model a rover carries onboard, so it depends on NumPy and the standard library only (never on
MuJoCo, which simulates "the system").

Modules
-------
params
    :class:`RoverParams`, the frozen parameter set (units in the names).
dynamics
    Named pieces ``J, M, C, D, g, tau`` and the fast ``f(x, u, p) -> x_dot``.
integrate
    :func:`rk4_step` (zero-order-hold input) and :func:`simulate`.
genisa
    Generic inverse simulation: :class:`Genisa` (streaming), :func:`invert` (batch), output maps.
stiction
    The input estimate where the inverse is set-valued (the rover not turning: Coulomb stiction).
targets
    GENISA's start velocities and step-mean acceleration targets from the measurements: the
    differenced velocities (ideal sensors), or a Kalman filter fusing the accelerometer with the
    velocity sensor (:class:`targets.TargetFilter`).
residuals, onboard
    The parallel model and drift-bounded output residuals; :class:`onboard.OnboardFDI`, the
    residual generation a rover runs tick by tick.
batch
    The same residual generation over a recorded run in one vectorised pass (what the testbed's
    runner uses): :func:`batch.fdi_columns`.
evaluation, calibration
    Residual evaluation and diagnosis; the shipped calibration file and its loader.
"""

from .dynamics import (
    INPUT_NAMES,
    STATE_NAMES,
    C,
    D,
    J,
    M,
    f,
    f_array,
    g,
    input_matrix,
    nu_dot_drift,
    nu_dot_input_jacobian,
    tau,
)
from .genisa import (
    DerivativeAtStep,
    Genisa,
    GenisaOptions,
    GenisaResult,
    MeanAcceleration,
    OutputMap,
    StateAtStepEnd,
    StepResult,
    invert,
)
from .integrate import rk4_step, simulate
from .params import ModelCoefficients, RoverParams

__all__ = [
    "RoverParams",
    "ModelCoefficients",
    "STATE_NAMES",
    "INPUT_NAMES",
    "J",
    "M",
    "C",
    "D",
    "g",
    "tau",
    "f",
    "f_array",
    "input_matrix",
    "nu_dot_input_jacobian",
    "nu_dot_drift",
    "rk4_step",
    "simulate",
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
