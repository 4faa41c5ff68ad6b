"""Fossen 3-DOF dynamics of a 4-wheel skid-steer rover with DC motors (paper's eq. (1)).

.. math::

    \\dot\\nu = -M^{-1}\\,[(C(\\nu) + D(\\nu))\\,\\nu + g(\\eta) - \\tau(\\nu, V)], \\qquad
    \\dot\\eta = J(\\psi)\\,\\nu

Signals (SI units, radians)
---------------------------

====  ======  ===========================================  =========
idx   name    meaning                                      unit
====  ======  ===========================================  =========
x[0]  u       surge velocity, body frame                   m/s
x[1]  v       sway velocity, body frame                    m/s
x[2]  r       yaw rate                                     rad/s
x[3]  x       inertial position, X                         m
x[4]  y       inertial position, Y                         m
x[5]  psi     heading (continuous, never wrapped)          rad
u[0]  V_L     left-side motor terminal voltage             V
u[1]  V_R     right-side motor terminal voltage            V
====  ======  ===========================================  =========

Model (Fossen, Handbook of Marine Craft Hydrodynamics and Motion Control, 2011; domain notes
section 2), with the centre of mass at the body origin (x_g = 0):

* ``M = diag(m_u, m, I_r)``: rigid-body mass and yaw inertia, plus the wheels' spin inertia
  reflected through the no-slip kinematics (surge and yaw only; see :class:`RoverParams`).
* ``C(nu) = C_RB(nu)`` with the rigid-body mass m. The wheel spin inertia adds no planar Coriolis
  term: the wheels' spin angular momentum lies along the body y axis, so turning the body makes
  a roll moment that the ground reacts. ``C`` is skew-symmetric, ``nu^T C nu = 0``.
* ``D(nu)``: linear damping ``diag(d_u, d_v, d_r)`` plus smooth Coulomb terms
  ``F tanh(s / eps)`` written as a nonlinear damping ``F tanh(s / eps) / s`` (limit ``F / eps``
  at ``s = 0``), so that ``D(nu) nu`` is exactly the friction force vector.
* ``g(eta) = 0`` on flat ground.
* ``tau(nu, V)``: DC motors neglecting inductance, with a traction factor and a traction
  limit. Per side ``F_s = clip(gamma (k_v V_s - k_d u_s), -F_max, F_max)`` with
  ``u_L,R = u -/+ r B_eff / 2``; ``tau = [F_L + F_R, 0, (B_eff / 2) (F_R - F_L)]``. Back-EMF is
  part of ``tau`` (the motor model), not of ``D``. With ``gamma = 1`` and ``F_max = inf`` (the
  defaults) this is the paper's rigid, no-slip wheel.

While neither side is at its limit, ``tau`` is affine in ``V`` with a constant gain, so
``nu_dot = A0(x) + Bv V`` with constant ``Bv`` (:func:`nu_dot_input_jacobian`); a side at its
limit passes no voltage through (its column of the gain is zero). Sway acceleration never
depends on ``V`` (row 1 of ``Bv`` is zero), so an inversion targets surge and yaw accelerations.

The named pieces (:func:`J`, :func:`M`, :func:`C`, :func:`D`, :func:`g`, :func:`tau`) return NumPy
arrays for readers and tests; :func:`f` is the fast scalar implementation used by integration and
inverse simulation, checked against the matrix form in the tests.
"""

from __future__ import annotations

import math
from math import cos, sin
from typing import Sequence

import numpy as np

from .params import ModelCoefficients, RoverParams

__all__ = [
    "STATE_NAMES",
    "INPUT_NAMES",
    "J",
    "M",
    "C",
    "D",
    "g",
    "tau",
    "side_forces",
    "body_acceleration",
    "array_clip",
    "unlimited_inverse",
    "step_mean_inverse",
    "inverse_guess",
    "NEAR_LIMIT_N",
    "f",
    "f_array",
    "input_matrix",
    "nu_dot_input_jacobian",
    "nu_dot_drift",
    "decay_rates",
    "RK4_REAL_STABILITY",
]

RK4_REAL_STABILITY = 2.785293563405282
"""Classical RK4 is stable on ``x_dot = -lambda x`` for ``0 <= lambda dt <= 2.7853`` (the real
axis of its stability region, ``|1 - z + z^2/2 - z^3/6 + z^4/24| <= 1``)."""

STATE_NAMES = ("u", "v", "r", "x", "y", "psi")
"""Names of the six state components, in order (see the module table)."""
INPUT_NAMES = ("V_L", "V_R")
"""Names of the two inputs, in order."""


def _tanh_over(s: float, inv_eps: float) -> float:
    """``tanh(s * inv_eps) / s``, with its limit ``inv_eps`` at ``s = 0``."""
    if s == 0.0:
        return inv_eps
    return math.tanh(s * inv_eps) / s


# ---------------------------------------------------------------------- named pieces (arrays)
def J(psi: float) -> np.ndarray:
    """Kinematic transformation body -> inertial, ``eta_dot = J(psi) nu``.

    Parameters
    ----------
    psi : float
        Heading [rad].

    Returns
    -------
    numpy.ndarray, shape (3, 3)
        Rotation about z.
    """
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def M(p: RoverParams) -> np.ndarray:
    """Mass-inertia matrix ``diag(m_u, m, I_r)``.

    Parameters
    ----------
    p : RoverParams

    Returns
    -------
    numpy.ndarray, shape (3, 3)
        [kg, kg, kg m^2] on the diagonal; ``m_u`` and ``I_r`` include the reflected wheel spin
        inertia (:attr:`RoverParams.surge_mass_kg`, :attr:`RoverParams.yaw_inertia_eff_kgm2`).
    """
    return np.diag([p.surge_mass_kg, p.mass_kg, p.yaw_inertia_eff_kgm2])


def C(nu: Sequence[float], p: RoverParams) -> np.ndarray:
    """Rigid-body Coriolis-centripetal matrix ``C_RB(nu)`` (Fossen) with ``x_g = 0``.

    Parameters
    ----------
    nu : sequence of float, shape (3,)
        ``[u, v, r]`` [m/s, m/s, rad/s].
    p : RoverParams

    Returns
    -------
    numpy.ndarray, shape (3, 3)
        ``[[0, 0, -m v], [0, 0, m u], [m v, -m u, 0]]``, skew-symmetric.
    """
    u, v, _ = (float(a) for a in nu)
    m = p.mass_kg
    return np.array([[0.0, 0.0, -m * v], [0.0, 0.0, m * u], [m * v, -m * u, 0.0]])


def D(nu: Sequence[float], p: RoverParams) -> np.ndarray:
    """Damping matrix: linear terms plus smooth Coulomb friction as nonlinear damping.

    Parameters
    ----------
    nu : sequence of float, shape (3,)
        ``[u, v, r]`` [m/s, m/s, rad/s].
    p : RoverParams

    Returns
    -------
    numpy.ndarray, shape (3, 3)
        ``diag(d_u + F_u tanh(u/eps_v)/u, d_v + F_v tanh(v/eps_v)/v, d_r + M_r tanh(r/eps_r)/r)``
        [N s/m, N s/m, N m s/rad], each ratio replaced by its limit ``F / eps`` at zero speed;
        ``M_r`` plus ``M_s q``, the extra turning resistance of a turn on the spot falling with
        the turn radius, ``q = r^2 / (r^2 + (u / R_0)^2 + eps_r^2)`` (``yaw_friction_spin_nm``
        M_s, 0 by default; ``turn_radius_scale_m`` R_0).
        ``D(nu) @ nu`` is the vector of damping and friction forces/moment opposing the motion.
    """
    u, v, r = (float(a) for a in nu)
    ie_v, ie_r = 1.0 / p.friction_smoothing_mps, 1.0 / p.friction_smoothing_radps
    return np.diag(
        [
            p.surge_damping_ns_per_m + p.surge_friction_n * _tanh_over(u, ie_v),
            p.sway_damping_ns_per_m + p.lateral_friction_n * _tanh_over(v, ie_v),
            p.yaw_damping_nms_per_rad + (p.yaw_friction_nm + p.yaw_friction_spin_nm * r * r / (
                r * r + (u / p.turn_radius_scale_m) ** 2 + p.friction_smoothing_radps ** 2))
            * _tanh_over(r, ie_r),
        ]
    )


def g(eta: Sequence[float], p: RoverParams) -> np.ndarray:
    """Gravity/restoring vector; zero on flat ground.

    Parameters
    ----------
    eta : sequence of float, shape (3,)
        ``[x, y, psi]`` [m, m, rad]; unused on flat ground.
    p : RoverParams

    Returns
    -------
    numpy.ndarray, shape (3,)
        Zeros [N, N, N m].
    """
    return np.zeros(3)


def input_matrix(x: Sequence[float], p: RoverParams) -> np.ndarray:
    """Gain of the generalised force with respect to the voltages, ``d tau / d V``.

    ``tau(nu, V) = input_matrix(x, p) @ V + tau(nu, 0, p)``.

    Parameters
    ----------
    x : sequence of float, shape (6,)
        State; unused because the motor model's gain is constant (kept so that a model with a
        state-dependent gain fits the same signature).
    p : RoverParams

    Returns
    -------
    numpy.ndarray, shape (3, 2)
        ``[[k_v, k_v], [0, 0], [-k_v B_eff/2, k_v B_eff/2]]`` [N/V, N/V, N m/V], with
        ``k_v = gamma * n N Kt / (R r_w)``: the gain while neither side is at its traction limit
        (a side at its limit has gain 0).
    """
    kv, hb = p.force_per_volt, 0.5 * p.effective_track_m
    return np.array([[kv, kv], [0.0, 0.0], [-hb * kv, hb * kv]])


def tau(nu: Sequence[float], V: Sequence[float], p: RoverParams) -> np.ndarray:
    """Generalised motor force vector (DC motors with back-EMF, no inductance, no slip).

    Parameters
    ----------
    nu : sequence of float, shape (3,)
        ``[u, v, r]`` [m/s, m/s, rad/s].
    V : sequence of float, shape (2,)
        ``[V_L, V_R]`` [V].
    p : RoverParams

    Returns
    -------
    numpy.ndarray, shape (3,)
        ``[F_L + F_R, 0, (B_eff/2)(F_R - F_L)]`` [N, N, N m] with
        ``F_s = clip(k_v V_s - k_d u_s, -F_max, F_max)``, ``u_L,R = u -/+ r B_kin/2``,
        ``B_kin = kinematic_track_ratio B_eff`` (``B_eff`` by default).
    """
    u, _, r = (float(a) for a in nu)
    v_l, v_r = (float(a) for a in V)
    kv, kd, hb = p.force_per_volt, p.force_per_speed, 0.5 * p.effective_track_m
    hk = hb * p.kinematic_track_ratio     # the sides' ground speeds' arm (hb by default)
    cap = p.traction_limit_n
    f_l = _clip(kv * v_l - kd * (u - hk * r), cap)
    f_r = _clip(kv * v_r - kd * (u + hk * r), cap)
    return np.array([f_l + f_r, 0.0, hb * (f_r - f_l)])


# ---------------------------------------------------------------------- fast scalar dynamics
def _clip(d: float, cap: float) -> float:
    """``d`` clipped to ``[-cap, cap]``; NaN stays NaN (comparisons, not calls: 3x faster than
    ``min(max(...))`` in CPython)."""
    return cap if d > cap else (-cap if d < -cap else d)


def array_clip(d, cap: float):
    """:func:`_clip` on arrays (exact operations, so the same numbers; NaN stays NaN)."""
    return np.minimum(np.maximum(d, -cap), cap)


def side_forces(su, sr, v_l, v_r, k: ModelCoefficients, clip=_clip):
    """Traction forces of the left and right side, ``F_s = clip(D_s, -F_max, F_max)``.

    ``D_s = gamma (k_v V_s - k_d u_s)`` is what the motors ask of the ground at the side's ground
    speed ``u_L,R = u -/+ r B_eff / 2``; the ground passes at most ``F_max``. Floats (with the
    default ``clip``) or NumPy arrays (with :func:`array_clip`).

    Returns
    -------
    tuple of 2 (float or numpy.ndarray)
        ``(F_L, F_R)`` [N].
    """
    kv, cap = k.side_volt, k.traction_limit
    back, turn = k.side_speed * su, k.side_speed_arm * sr
    return clip(kv * v_l - back + turn, cap), clip(kv * v_r - back - turn, cap)


def body_acceleration(su, sv, sr, v_l, v_r, k: ModelCoefficients, tanh=math.tanh, clip=_clip):
    """Body acceleration ``nu_dot`` of eq. (1): the one formula of the model.

    The side traction forces (:func:`side_forces`) drive surge and yaw; the rest is linear
    damping, Coriolis ``C(nu) nu`` and smooth Coulomb friction
    (:class:`~analytic_model.params.ModelCoefficients` has the coefficients). The pose does not
    enter (``g(eta) = 0``). Plain arithmetic, so it runs on Python floats (with ``math.tanh`` and
    the scalar clip, the defaults: :func:`f`, the integrators, GENISA) and on NumPy arrays, one
    element per time step (with array functions: :mod:`analytic_model.batch`).

    Parameters
    ----------
    su, sv, sr : float or numpy.ndarray
        Surge, sway speed and yaw rate [m/s, m/s, rad/s].
    v_l, v_r : float or numpy.ndarray
        Left and right voltages [V].
    k : ModelCoefficients
        ``RoverParams.coefficients``.
    tanh, clip : callable
        ``math.tanh`` and the scalar clip for floats; array functions for arrays.

    Returns
    -------
    tuple of 3 (float or numpy.ndarray)
        [m/s^2, m/s^2, rad/s^2].
    """
    (kv, kd, _, kdh, cap, im, arm, d_u, d_r, _, _, _, c_v, _, x_u, f_u, f_v, f_r, ie_v,
     ie_r, f_s, ir0, e2) = k
    back, turn = kd * su, kdh * sr     # back-EMF of the common and the differential motion
    f_left = clip(kv * v_l - back + turn, cap)
    f_right = clip(kv * v_r - back - turn, cap)
    if f_s:     # a turn on the spot's extra resistance, falling with the turn radius |u / r|
        r2, w = sr * sr, su * ir0
        yaw_resist = (f_r + f_s * r2 / (r2 + w * w + e2)) * tanh(sr * ie_r)
    else:       # the model without it (the same operations as before the term existed)
        yaw_resist = f_r * tanh(sr * ie_r)
    return (
        im * (f_left + f_right) - d_u * su + x_u * sv * sr - f_u * tanh(su * ie_v),
        -su * sr - c_v * sv - f_v * tanh(sv * ie_v),
        arm * (f_right - f_left) - d_r * sr - yaw_resist,
    )


def _no_clip(d, cap):
    return d


def unlimited_inverse(su, sv, sr, t_u, t_r, dt: float, k: ModelCoefficients, tanh=math.tanh):
    """Voltages that give the surge and yaw accelerations ``(t_u, t_r)``, in closed form.

    The model without its traction limit is affine in ``V`` with the constant gains
    ``volt_surge`` and ``volt_yaw``, so its derivative at the midpoint state the targets imply
    (``u + dt t_u / 2``, ``r + dt t_r / 2``) is inverted exactly, O(dt^2) from the step-mean
    solution below the limit. Past the limit it puts the side at the limit at the midpoint state,
    on the clip's kink: GENISA's first guess (:func:`inverse_guess`) moves a side near the limit
    to the edge instead. Floats or arrays.

    Returns
    -------
    tuple of 2 (float or numpy.ndarray)
        ``(V_L, V_R)`` [V], unbounded.
    """
    a = body_acceleration(su + 0.5 * dt * t_u, sv, sr + 0.5 * dt * t_r, 0.0 * su, 0.0 * su, k,
                          tanh, _no_clip)
    common = (t_u - a[0]) / k.volt_surge
    differential = (t_r - a[2]) / k.volt_yaw
    return 0.5 * (common - differential), 0.5 * (common + differential)


_GAUSS = 0.5 / math.sqrt(3.0)    # 2-point Gauss nodes at the middle -+ dt / (2 sqrt 3)


def step_mean_inverse(su, sv, sr, t_u, t_r, dt: float, k: ModelCoefficients, tanh=math.tanh):
    """Voltages whose step-mean surge and yaw accelerations over ``dt`` are ``(t_u, t_r)``, in
    closed form for the model without its traction limit: GENISA's first guess
    (:func:`inverse_guess`).

    Below the limit ``nu_dot = A0(nu) + Bv V`` with a constant gain ``Bv``, so the step mean is
    ``mean A0(nu(s)) + Bv V`` and the guess is ``Bv^-1 (t - mean A0)`` with the mean of the drift
    along the step's path estimated from what the targets imply. :func:`unlimited_inverse`
    takes ``A0`` at the midpoint of the straight path ``nu_0 + s t``; two things move the mean
    away from it, each ``O(dt^2)``, and both are taken here:

    - **The path bends.** With the second derivative ``nu_ddot`` constant over the step
      (``nu(s) = nu_0 + s nu_dot_0 + s^2 nu_ddot / 2`` with ``nu_dot_0 + dt nu_ddot / 2 = t``),
      the mean state is ``nu_0 + dt t / 2 - dt^2 nu_ddot / 12``, not the midpoint. The drag
      that sets ``nu_ddot`` is linear: ``nu_ddot = -surge_drag t_u`` and ``-yaw_drag t_r``
      (back-EMF plus linear damping; the friction's slopes are left out: they matter only
      within the smoothing width, measured: taking them by differences changed nothing).
    - **The drift is curved along the path.** Its mean over the step is taken by 2-point Gauss
      quadrature about the mean state, at ``-+ dt / (2 sqrt 3)`` along ``t``: exact for a drift
      cubic along the path (the turn term's radius factor and the friction's ``tanh`` bend it
      most).

    The sway, which no target sets and no voltage enters, is taken at its own rate from the start
    (a first-order term of the surge's Coriolis coupling ``v r``). What is left is the friction
    slopes and the couplings the bend leaves out: on random states outside the smoothing widths
    the guess meets the step mean 77 times closer than the midpoint at 10 ms, its error falling
    8.6 times from 20 to 10 ms (``tests/test_saturation.py``).

    Measured on issue 4's round trip (white random +-12 V on the shipped model without its
    limit, ``tests/test_batch.py``): the first guess's median error 0.13 rad/s^2 with the
    midpoint, 3.6e-3 here (1.0e-3 without the turn term), and the corrections a step at
    ``tol`` 1e-10 from 2.28 to 1.87 (``"fd"``) and 2.60 to 2.14 (``"fd-once"``). Two
    evaluations of the drift instead of one. Floats or arrays.

    Returns
    -------
    tuple of 2 (float or numpy.ndarray)
        ``(V_L, V_R)`` [V], unbounded.
    """
    c = dt * dt / 12.0
    mu = su + 0.5 * dt * t_u + c * k.surge_drag * t_u
    mr = sr + 0.5 * dt * t_r + c * k.yaw_drag * t_r
    # the sway, not targeted, moves at its own rate (no voltage enters it): body_acceleration's
    # sway row at the start
    t_v = -su * sr - k.sway_drag * sv - k.sway_friction * tanh(sv * k.inv_smoothing_mps)
    mv = sv + 0.5 * dt * t_v
    g = _GAUSS * dt
    zero = 0.0 * su
    a = body_acceleration(mu - g * t_u, mv - g * t_v, mr - g * t_r, zero, zero, k, tanh, _no_clip)
    b = body_acceleration(mu + g * t_u, mv + g * t_v, mr + g * t_r, zero, zero, k, tanh, _no_clip)
    common = (t_u - 0.5 * (a[0] + b[0])) / k.volt_surge
    differential = (t_r - 0.5 * (a[2] + b[2])) / k.volt_yaw
    return 0.5 * (common - differential), 0.5 * (common + differential)


NEAR_LIMIT_N = 5.5
"""A side whose midpoint demand in :func:`unlimited_inverse` comes within this of the traction
limit starts GENISA at the edge of the limit (:func:`inverse_guess`) [N]. Tuned, in N (it does
not scale with ``dt``, the back-EMF or the limit), on seed 0 of the inputs the round trip is
scored on, seeded white +-12 V (the harshest: a jump of up to 24 V every step): there the
midpoint demand of a side that stays at the limit over the whole step lies 5.1 N below to 2.2 N
above it (5.19 N below on seeds 0-3), and a side that never reaches the limit stays 0.97 N or
more below it (measured). The trade-off, seed 0: the 878 steps with a side at the limit take
1.61 corrections instead of 4.04; the 27 with a side below the limit but within 5.5 N of it,
started at the edge up to 0.49 V (0.54 V on seed 1) from their solution, take 5.7 (4 to 9)
instead of 3.3. On the MuJoCo paper runs the mean rises slightly (1.482 to 1.488 with ideal
sensors, 3.10 to 3.28 with the default noise; README "Input residuals"). Those figures were
measured with the midpoint inverse (:func:`unlimited_inverse`) as the guess and not re-tuned for
:func:`step_mean_inverse`; with it the round trip through the limit takes 1.91 corrections a step
on seed 0 (1.90-2.02 on seeds 0-3, ``tests/test_genisa.py``)."""


def inverse_guess(su, sv, sr, t_u, t_r, dt: float, k: ModelCoefficients, tanh=math.tanh):
    """GENISA's first guess for the rover: :func:`step_mean_inverse`, with a side near its limit
    started at the edge of the limit.

    A side whose demand at the midpoint state, under that closed form, is within
    :data:`NEAR_LIMIT_N` of ``+-traction_limit`` (or past it) is given the voltage that just keeps
    it at the limit at both ends of the velocity path the targets imply (``u + c dt t_u``,
    ``r + c dt t_r``, ``c`` = 0 and 1; the back-EMF is linear along it, so its ends bound it):
    ``max`` (or ``min``) of ``(+-F_max + lost_s) / side_volt``. Started from the unlimited
    inverse itself, such a side sits on the kink of the clip, part of the step past the limit and
    part below, and Newton's finite-difference slopes there are neither side's: 3.86 corrections
    a step on white +-12 V inputs, against 1.78 from the edge (with the midpoint inverse) (``tests/test_genisa.py``). Floats
    or arrays (with ``tanh`` the array function).

    Returns
    -------
    tuple of 2 (float or numpy.ndarray)
        ``(V_L, V_R)`` [V], unbounded.
    """
    v_l, v_r = step_mean_inverse(su, sv, sr, t_u, t_r, dt, k, tanh)
    cap = k.traction_limit
    if cap == math.inf:
        return v_l, v_r
    near = cap - NEAR_LIMIT_N
    if near <= 0.0:              # a limit this low: every side is near it; no edge start
        return v_l, v_r
    kv, kd, kdh = k.side_volt, k.side_speed, k.side_speed_arm
    u1, r1 = su + dt * t_u, sr + dt * t_r
    um, rm = su + 0.5 * dt * t_u, sr + 0.5 * dt * t_r
    # back-EMF part of each side's demand ("lost"), as body_acceleration forms it
    sides = ((v_l, kd * su - kdh * sr, kd * um - kdh * rm, kd * u1 - kdh * r1),
             (v_r, kd * su + kdh * sr, kd * um + kdh * rm, kd * u1 + kdh * r1))
    out = []
    if isinstance(v_l, np.ndarray):
        for v, q0, qm, q1 in sides:
            d = kv * v - qm
            v = np.where(d >= near, np.maximum(cap + q0, cap + q1) / kv,
                         np.where(d <= -near, np.minimum(q0 - cap, q1 - cap) / kv, v))
            out.append(v)
    else:
        for v, q0, qm, q1 in sides:
            d = kv * v - qm
            if d >= near:
                v = max(cap + q0, cap + q1) / kv
            elif d <= -near:
                v = min(q0 - cap, q1 - cap) / kv
            out.append(v)
    return out[0], out[1]


def f(x: Sequence[float], u: Sequence[float], p: RoverParams) -> tuple[float, ...]:
    """State derivative ``x_dot = F(x, u)`` of eq. (1), fast scalar implementation.

    Parameters
    ----------
    x : sequence of float, shape (6,)
        ``[u, v, r, x, y, psi]`` [m/s, m/s, rad/s, m, m, rad]. Python floats are fastest
        (:func:`analytic_model.integrate.rk4_step` converts arrays once per step).
    u : sequence of float, shape (2,)
        ``[V_L, V_R]`` [V].
    p : RoverParams

    Returns
    -------
    tuple of 6 float
        ``[u_dot, v_dot, r_dot, x_dot, y_dot, psi_dot]``
        [m/s^2, m/s^2, rad/s^2, m/s, m/s, rad/s].

    Notes
    -----
    Identical to ``-M^-1 [(C + D) nu + g - tau]`` and ``J(psi) nu`` built from the named pieces
    (tested to 1e-12), written out with the ``math`` module: a few microseconds per call. The
    body acceleration is :func:`body_acceleration`.
    """
    su, sv, sr, _, _, psi = x
    u_dot, v_dot, r_dot = body_acceleration(su, sv, sr, u[0], u[1], p.coefficients)
    c, s = cos(psi), sin(psi)
    return (u_dot, v_dot, r_dot, c * su - s * sv, s * su + c * sv, sr)


def f_array(x: Sequence[float], u: Sequence[float], p: RoverParams) -> np.ndarray:
    """:func:`f` returning a NumPy array.

    Parameters
    ----------
    x : array_like, shape (6,)
        State [m/s, m/s, rad/s, m, m, rad].
    u : array_like, shape (2,)
        ``[V_L, V_R]`` [V].
    p : RoverParams

    Returns
    -------
    numpy.ndarray, shape (6,)
        State derivative.
    """
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    if x.shape != (6,) or u.shape != (2,):
        raise ValueError(f"f_array: expected x shape (6,) and u shape (2,), got {x.shape}, {u.shape}")
    return np.array(f(x.tolist(), u.tolist(), p))


def nu_dot_input_jacobian(p: RoverParams) -> np.ndarray:
    """Constant Jacobian ``Bv = d nu_dot / d V = M^-1 input_matrix`` (below the traction limit).

    Parameters
    ----------
    p : RoverParams

    Returns
    -------
    numpy.ndarray, shape (3, 2)
        Rows ``[u_dot, v_dot, r_dot]``, columns ``[V_L, V_R]``
        [m/s^2/V, m/s^2/V, rad/s^2/V]. Row 1 (sway) is zero.
    """
    return np.linalg.solve(M(p), input_matrix(np.zeros(6), p))


def nu_dot_drift(x: Sequence[float], p: RoverParams) -> np.ndarray:
    """Voltage-free part of the body acceleration, ``A0(x) = nu_dot(x, V=0)``.

    ``nu_dot(x, V) = nu_dot_drift(x, p) + nu_dot_input_jacobian(p) @ V`` exactly while neither
    side is at its traction limit, at ``V`` or at ``0``.

    Parameters
    ----------
    x : array_like, shape (6,)
        State [m/s, m/s, rad/s, m, m, rad].
    p : RoverParams

    Returns
    -------
    numpy.ndarray, shape (3,)
        [m/s^2, m/s^2, rad/s^2].
    """
    return f_array(x, (0.0, 0.0), p)[:3]


def decay_rates(p: RoverParams) -> tuple[float, float, float]:
    """The fastest rate at which each body velocity relaxes: ``-d nu_dot_i / d nu_i`` at rest.

    Back-EMF and linear damping plus the slope of the smooth Coulomb term at zero speed,
    ``F / eps`` divided by the mass (or inertia), which is where the friction is stiffest. An
    explicit integrator with step ``dt`` follows the model only while every ``rate * dt`` stays
    inside its stability region (RK4: :data:`RK4_REAL_STABILITY`); beyond it the integrated
    model chatters around zero speed and amplifies rounding, which is a property of the
    integration, not of the rover.

    Returns
    -------
    tuple of 3 float
        Surge, sway and yaw rates [1/s].
    """
    k = p.coefficients
    return (
        k.surge_drag + k.surge_friction * k.inv_smoothing_mps,
        k.sway_drag + k.sway_friction * k.inv_smoothing_mps,
        k.yaw_drag + k.yaw_friction * k.inv_smoothing_radps,
    )
