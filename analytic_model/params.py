"""Physical and fitted parameters of the onboard analytic rover model.

One frozen dataclass, :class:`RoverParams`, holds every number the analytic model
(:mod:`analytic_model.dynamics`) uses, with the unit in each name. Variants are made with
:func:`dataclasses.replace`; the calibration step overwrites the defaults through
:meth:`RoverParams.from_dict`, which refuses unknown and missing keys so that a misspelled key
can never fall back silently to a default.

The defaults describe a Clearpath-Jackal-sized rover (domain notes section 7: 16.5 kg chassis +
4 x 0.48 kg wheels, wheel radius 0.098 m, track 0.376 m, wheelbase 0.262 m). The motor numbers are
not in the paper; they are a plausible small brushed DC motor with a 20:1 gearbox. All fitted
skid-steer terms default to the values that make the model the pure Fossen + DC-motor model of the
paper's eq. (1) (multiplier 1, damping and friction 0).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from functools import cached_property
from typing import Any, Mapping, NamedTuple

__all__ = ["RoverParams", "ModelCoefficients"]


class ModelCoefficients(NamedTuple):
    """Derived constants of the fast dynamics, computed once per parameter set.

    Eq. (1) written out per component and divided by the mass or inertia
    (:func:`analytic_model.dynamics.body_acceleration`), with the side traction forces
    ``F_s = clip(side_volt V_s - side_speed u_s, -traction_limit, traction_limit)``,
    ``u_L,R = u -/+ half_track r`` (``side_speed u_L,R = side_speed u -/+ side_speed_arm r``)::

        u_dot = inv_surge_mass (F_L + F_R) - surge_damp u + surge_coriolis v r - surge_friction tanh(u / eps_v)
        v_dot = - u r - sway_drag v - sway_friction tanh(v / eps_v)
        r_dot = yaw_arm (F_R - F_L) - yaw_damp r - (yaw_friction + yaw_friction_spin q) tanh(r / eps_r)

    with ``q = r^2 / (r^2 + (u / R_0)^2 + eps_r^2)``, the share of a turn on the spot's extra
    turning resistance left at the turn radius ``|u / r|`` (:attr:`RoverParams.yaw_friction_spin_nm`).

    While neither side is at its limit this is the affine form ``nu_dot = A0(nu) + Bv V``::

        u_dot = volt_surge (V_L + V_R) - surge_drag u + ...,   r_dot = volt_yaw (V_R - V_L) - yaw_drag r - ...

    with the constants ``volt_surge``, ``volt_yaw``, ``surge_drag``, ``yaw_drag`` below (used by
    closed-form first guesses, the stiction set and the stability check).

    Plain floats, unpacked as a tuple so that the per-call cost is one attribute lookup. SI units.
    """

    side_volt: float
    """``gamma k_v``: traction force demanded per volt on one side [N/V]."""
    side_speed: float
    """``gamma k_d``: traction force lost per m/s of that side's ground speed (back-EMF) [N s/m]."""
    half_track: float
    """``B_eff / 2``: moment arm of the side forces and of the wheel-speed kinematics [m]."""
    side_speed_arm: float
    """``gamma k_d B_eff / 2``: traction force lost per rad/s of yaw rate on each side [N s]."""
    traction_limit: float
    """``F_max``: the most traction force one side can pass to the ground [N] (``inf``: none)."""
    inv_surge_mass: float
    """``1 / m_u`` [1/kg]."""
    yaw_arm: float
    """``(B_eff / 2) / I_r``: yaw acceleration per newton of ``F_R - F_L`` [1/(kg m)]."""
    surge_damp: float
    """``d_u / m_u``: linear surge damping beyond back-EMF [1/s]."""
    yaw_damp: float
    """``d_r / I_r``: linear yaw damping beyond back-EMF [1/s]."""
    volt_surge: float
    """``k_v / m_u``: surge acceleration per volt on either side, below the limit [m/s^2/V]."""
    volt_yaw: float
    """``k_v (B_eff/2) / I_r``: yaw acceleration per volt of ``V_R - V_L`` [rad/s^2/V]."""
    surge_drag: float
    """``(2 k_d + d_u) / m_u``: back-EMF of both sides plus linear surge damping [1/s]."""
    sway_drag: float
    """``d_v / m`` [1/s]."""
    yaw_drag: float
    """``(2 k_d (B_eff/2)^2 + d_r) / I_r``: back-EMF plus linear yaw damping [1/s]."""
    surge_coriolis: float
    """``m / m_u``: gain of ``v r`` in the surge equation [-]."""
    surge_friction: float
    """``F_u / m_u``: smooth Coulomb surge (rolling) resistance [m/s^2]."""
    sway_friction: float
    """``F_v / m``: smooth Coulomb lateral friction [m/s^2]."""
    yaw_friction: float
    """``M_r / I_r``: smooth Coulomb turning resistance [rad/s^2]."""
    inv_smoothing_mps: float
    """``1 / eps_v = 1 / friction_smoothing_mps`` [s/m]."""
    inv_smoothing_radps: float
    """``1 / eps_r = 1 / friction_smoothing_radps`` [s/rad]."""
    yaw_friction_spin: float = 0.0
    """``M_s / I_r``: the extra turning resistance of a turn on the spot, falling with the turn
    radius [rad/s^2]; 0 (the default) is the model without it."""
    inv_turn_radius: float = 1.0
    """``1 / R_0 = 1 / turn_radius_scale_m`` [1/m]."""
    smoothing_radps_sq: float = 4e-4
    """``eps_r^2`` [rad^2/s^2] (keeps ``q`` defined at rest)."""


# Fields that must be strictly positive, and fields that must be non-negative.
_POSITIVE = (
    "mass_kg",
    "yaw_inertia_kgm2",
    "wheel_radius_m",
    "track_m",
    "wheelbase_m",
    "motor_resistance_ohm",
    "motor_kt_nm_per_a",
    "motor_ke_v_s_per_rad",
    "gear_ratio",
    "track_multiplier",
    "friction_smoothing_mps",
    "friction_smoothing_radps",
    "traction_factor",
    "traction_limit_n",
    "turn_radius_scale_m",
    "kinematic_track_ratio",
)
_NON_NEGATIVE = (
    "wheel_spin_inertia_kgm2",
    "surge_damping_ns_per_m",
    "sway_damping_ns_per_m",
    "yaw_damping_nms_per_rad",
    "lateral_friction_n",
    "yaw_friction_nm",
    "surge_friction_n",
    "yaw_friction_spin_nm",
)


#: Fields a parameter document may leave out (their default is the model without the term):
#: the extra turning resistance of a turn on the spot and its turn-radius scale (issue 33).
#: And the ratio of the track that sets the sides' ground speeds (the back-EMF's arm,
#: ``u_L,R = u -/+ r B_kin / 2``) to the moment arm's ``B_eff``: 1 is one track for both.
OPTIONAL_FIELDS: dict[str, float] = {"yaw_friction_spin_nm": 0.0,
                                     "turn_radius_scale_m": 1.0,
                                     "kinematic_track_ratio": 1.0}


@dataclasses.dataclass(frozen=True)
class RoverParams:
    """Parameters of the analytic 4-wheel skid-steer rover model (Fossen 3-DOF + DC motors).

    Parameters
    ----------
    mass_kg : float
        Whole-vehicle mass m, wheels included [kg]. Default 18.431 (Jackal: 16.5 + 4 x 0.48 kg).
    yaw_inertia_kgm2 : float
        Whole-vehicle moment of inertia about the vertical axis through the centre of mass
        I_z [kg m^2]. The centre of mass is at the body origin (x_g = 0).
    wheel_radius_m : float
        Wheel rolling radius r_w [m].
    track_m : float
        Geometric track B, lateral distance between left and right wheel centres [m].
    wheelbase_m : float
        Longitudinal distance between front and rear axles L [m]. Not used by the 3-DOF
        equations; kept for geometry checks and turning-friction estimates (about
        mu m g L / 2, domain notes section 2).
    wheels_per_side : int
        Number of driven wheels per side n (each with its own motor) [-].
    motor_resistance_ohm : float
        Armature resistance R of one motor [ohm].
    motor_kt_nm_per_a : float
        Torque constant Kt of one motor, at the motor shaft [N m/A].
    motor_ke_v_s_per_rad : float
        Back-EMF constant Ke of one motor, at the motor shaft [V s/rad].
    gear_ratio : float
        Gearbox reduction N, motor speed / wheel speed [-].
    wheel_spin_inertia_kgm2 : float
        Spin inertia I_w of one wheel about its axle, reflected at the wheel and including the
        motor armature (N^2 I_armature) [kg m^2]. With no longitudinal slip the wheel speed is
        omega = u_side / r_w, so the wheels' spin kinetic energy adds
        ``2 n I_w / r_w^2`` to the surge mass (all 2n wheels) and
        ``2 n I_w (B_eff/2)^2 / r_w^2`` to the yaw inertia; see :attr:`surge_mass_kg` and
        :attr:`yaw_inertia_eff_kgm2`. It does not change the sway mass or the Coriolis terms.
    track_multiplier : float
        Fitted skid-steer effective-track factor [-]. ``B_eff = track_multiplier * track_m`` is
        used both in the yaw moment of the motor forces and in the wheel-speed kinematics
        ``u_L,R = u -/+ r B_eff / 2`` (Clearpath ships 1.5 for the Jackal). 1.0 is the pure model.
    surge_damping_ns_per_m : float
        Linear surge damping d_u beyond the motor back-EMF [N s/m].
    sway_damping_ns_per_m : float
        Linear sway damping d_v [N s/m].
    yaw_damping_nms_per_rad : float
        Linear yaw damping d_r beyond the motor back-EMF [N m s/rad].
    lateral_friction_n : float
        Amplitude of the smooth Coulomb lateral force opposing sway,
        ``F_v tanh(v / friction_smoothing_mps)`` [N].
    yaw_friction_nm : float
        Amplitude of the smooth Coulomb turning-resistance moment opposing the yaw rate,
        ``M_r tanh(r / friction_smoothing_radps)`` [N m] (skid-steer turning needs lateral
        skidding of the wheels; a viscous term has no breakaway).
    friction_smoothing_mps : float
        Velocity scale of the tanh smoothing of the surge and lateral Coulomb terms [m/s].
    friction_smoothing_radps : float
        Yaw-rate scale of the tanh smoothing of the turning-resistance term [rad/s].
    surge_friction_n : float
        Amplitude of the smooth Coulomb rolling resistance ``F_u tanh(u / friction_smoothing_mps)``
        [N].
    traction_factor : float
        Fitted fraction ``gamma`` of the motor force that reaches the chassis, in (0, 1] [-]:
        the side force is ``gamma (k_v V - k_d u_side)``. It is the series combination of the
        motor's back-EMF damping with a longitudinal tyre slip damping ``c_s`` (the wheel speed
        settles quasi-statically between the two), ``gamma = c_s / (c_s + k_d / n)``: steady
        states keep the motor's no-load speed, transients are ``1 / gamma`` slower. 1.0 is the
        rigid (no-slip) wheel of the paper's model.
    traction_limit_n : float
        Fitted most traction force one side passes to the ground, ``F_max`` [N]: the side force
        is ``clip(gamma (k_v V - k_d u_side), -F_max, F_max)``. Friction caps it: the MuJoCo
        rover's wheels slip after large voltage steps and the chassis then decelerates at a few
        m/s^2, whatever the voltage (README "Calibration"); the Coulomb bound of one side is
        ``mu m g / 2``. ``inf`` (the default, the only non-finite value accepted) is the
        unlimited traction of the paper's model.
    yaw_friction_spin_nm : float
        Extra turning resistance of a turn on the spot ``M_s`` [N m], falling with the turn
        radius ``R = |u / r|``: the moment is ``(M_r + M_s q) tanh(r / friction_smoothing_radps)``
        with ``q = r^2 / (r^2 + (u / R_0)^2 + eps_r^2) ~ 1 / (1 + (R / R_0)^2)`` (skid-steer
        turning resistance falls with the turn radius: Wong; Yu et al. 2010; domain notes 2
        and 9). ``q`` vanishes as ``r^2`` at ``r = 0``, so the breakaway moment (and the
        stiction set) is ``M_r``'s alone. 0 (the default): the model without it.
    turn_radius_scale_m : float
        ``R_0`` [m], the turn radius at which half of ``M_s`` is left. Default 1.
    kinematic_track_ratio : float
        Ratio of the track that sets the sides' ground speeds (the back-EMF's arm,
        ``u_L,R = u -/+ r B_kin / 2``) to ``B_eff``, the moment arm of the side forces [-]
        (an instantaneous-centre-of-rotation coefficient). 1 (the default): one track.

    Raises
    ------
    ValueError
        If a value is not a finite real number, a positive quantity is not > 0, a damping,
        friction or inertia term is negative, or ``wheels_per_side`` is not a positive integer.
        The message names the field.

    Notes
    -----
    Values are converted to Python ``float`` (``int`` for ``wheels_per_side``) on construction,
    so scalar math in the dynamics never runs on NumPy scalars.
    """

    mass_kg: float = 18.431
    yaw_inertia_kgm2: float = 0.62
    wheel_radius_m: float = 0.098
    track_m: float = 0.376
    wheelbase_m: float = 0.262
    wheels_per_side: int = 2
    motor_resistance_ohm: float = 0.3
    motor_kt_nm_per_a: float = 0.0245
    motor_ke_v_s_per_rad: float = 0.0245
    gear_ratio: float = 20.0
    wheel_spin_inertia_kgm2: float = 0.0
    track_multiplier: float = 1.0
    surge_damping_ns_per_m: float = 0.0
    sway_damping_ns_per_m: float = 0.0
    yaw_damping_nms_per_rad: float = 0.0
    lateral_friction_n: float = 0.0
    yaw_friction_nm: float = 0.0
    friction_smoothing_mps: float = 0.02
    friction_smoothing_radps: float = 0.02
    surge_friction_n: float = 0.0
    traction_factor: float = 1.0
    traction_limit_n: float = math.inf
    yaw_friction_spin_nm: float = 0.0
    turn_radius_scale_m: float = 1.0
    kinematic_track_ratio: float = 1.0

    def __post_init__(self) -> None:
        for fld in dataclasses.fields(self):
            value = getattr(self, fld.name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise ValueError(f"RoverParams.{fld.name} must be a real number, got {value!r}")
            if not math.isfinite(value) and not (fld.name == "traction_limit_n"
                                                 and value == math.inf):
                raise ValueError(f"RoverParams.{fld.name} must be finite, got {value!r}")
            if fld.name == "wheels_per_side":
                if value != int(value) or value < 1:
                    raise ValueError(
                        f"RoverParams.wheels_per_side must be a positive integer, got {value!r}"
                    )
                object.__setattr__(self, fld.name, int(value))
            else:
                object.__setattr__(self, fld.name, float(value))
        for name in _POSITIVE:
            if getattr(self, name) <= 0.0:
                raise ValueError(f"RoverParams.{name} must be > 0, got {getattr(self, name)!r}")
        for name in _NON_NEGATIVE:
            if getattr(self, name) < 0.0:
                raise ValueError(f"RoverParams.{name} must be >= 0, got {getattr(self, name)!r}")

    # ------------------------------------------------------------------ derived quantities
    @property
    def k_v(self) -> float:
        """Motor force per volt per side, ``n N Kt / (R r_w)`` [N/V]."""
        return (
            self.wheels_per_side
            * self.gear_ratio
            * self.motor_kt_nm_per_a
            / (self.motor_resistance_ohm * self.wheel_radius_m)
        )

    @property
    def k_d(self) -> float:
        """Back-EMF damping per side, ``n N^2 Kt Ke / (R r_w^2)`` [N s/m]."""
        return (
            self.wheels_per_side
            * self.gear_ratio**2
            * self.motor_kt_nm_per_a
            * self.motor_ke_v_s_per_rad
            / (self.motor_resistance_ohm * self.wheel_radius_m**2)
        )

    @property
    def force_per_volt(self) -> float:
        """Traction force per volt per side reaching the chassis, ``traction_factor * k_v`` [N/V]."""
        return self.traction_factor * self.k_v

    @property
    def force_per_speed(self) -> float:
        """Traction force per unit wheel-ground speed per side, ``traction_factor * k_d`` [N s/m]."""
        return self.traction_factor * self.k_d

    @property
    def effective_track_m(self) -> float:
        """Effective skid-steer track ``B_eff = track_multiplier * track_m`` [m]."""
        return self.track_multiplier * self.track_m

    @property
    def surge_mass_kg(self) -> float:
        """Surge mass ``m_u = m + 2 n I_w / r_w^2`` (wheel spin inertia reflected) [kg]."""
        return self.mass_kg + 2 * self.wheels_per_side * self.wheel_spin_inertia_kgm2 / (
            self.wheel_radius_m**2
        )

    @property
    def yaw_inertia_eff_kgm2(self) -> float:
        """Yaw inertia ``I_r = I_z + 2 n I_w (B_eff/2)^2 / r_w^2`` [kg m^2]."""
        half_b = 0.5 * self.effective_track_m
        return self.yaw_inertia_kgm2 + 2 * self.wheels_per_side * self.wheel_spin_inertia_kgm2 * (
            half_b / self.wheel_radius_m
        ) ** 2

    @cached_property
    def coefficients(self) -> ModelCoefficients:
        """Derived constants for the fast dynamics (computed once, then cached).

        Returns
        -------
        ModelCoefficients
            See :class:`ModelCoefficients` for the meaning and unit of each entry.
        """
        m, m_u, i_r = self.mass_kg, self.surge_mass_kg, self.yaw_inertia_eff_kgm2
        kv, kd, hb = self.force_per_volt, self.force_per_speed, 0.5 * self.effective_track_m
        hk = hb * self.kinematic_track_ratio     # the ground speeds' arm (hb by default)
        return ModelCoefficients(
            side_volt=kv,
            side_speed=kd,
            half_track=hb,
            side_speed_arm=kd * hk,
            traction_limit=self.traction_limit_n,
            inv_surge_mass=1.0 / m_u,
            yaw_arm=hb / i_r,
            surge_damp=self.surge_damping_ns_per_m / m_u,
            yaw_damp=self.yaw_damping_nms_per_rad / i_r,
            volt_surge=kv / m_u,
            volt_yaw=kv * hb / i_r,
            surge_drag=(2.0 * kd + self.surge_damping_ns_per_m) / m_u,
            sway_drag=self.sway_damping_ns_per_m / m,
            yaw_drag=(2.0 * kd * hb * hk + self.yaw_damping_nms_per_rad) / i_r,
            surge_coriolis=m / m_u,
            surge_friction=self.surge_friction_n / m_u,
            sway_friction=self.lateral_friction_n / m,
            yaw_friction=self.yaw_friction_nm / i_r,
            inv_smoothing_mps=1.0 / self.friction_smoothing_mps,
            inv_smoothing_radps=1.0 / self.friction_smoothing_radps,
            yaw_friction_spin=self.yaw_friction_spin_nm / i_r,
            inv_turn_radius=1.0 / self.turn_radius_scale_m,
            smoothing_radps_sq=self.friction_smoothing_radps ** 2,
        )

    # ------------------------------------------------------------------ serialisation
    def to_dict(self) -> dict[str, float | int]:
        """Return every field as ``{name: value}`` (plain Python numbers, JSON-ready); the
        :data:`OPTIONAL_FIELDS` only where they differ from their default, so a model without
        them writes the documents it wrote before they existed."""
        return {fld.name: getattr(self, fld.name) for fld in dataclasses.fields(self)
                if fld.name not in OPTIONAL_FIELDS
                or getattr(self, fld.name) != OPTIONAL_FIELDS[fld.name]}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "RoverParams":
        """Build parameters from a mapping holding exactly the fields of this class.

        Parameters
        ----------
        data : Mapping[str, Any]
            One entry per field, keyed by field name (as produced by :meth:`to_dict`).

        Returns
        -------
        RoverParams

        Raises
        ------
        ValueError
            If a key is not a field of :class:`RoverParams`, a field is missing, or a value fails
            validation. The message names the offending key.
        """
        names = [fld.name for fld in dataclasses.fields(cls)]
        unknown = sorted(set(data) - set(names))
        if unknown:
            raise ValueError(f"RoverParams.from_dict: unknown key(s): {', '.join(map(str, unknown))}")
        missing = [name for name in names if name not in data and name not in OPTIONAL_FIELDS]
        if missing:
            raise ValueError(f"RoverParams.from_dict: missing key(s): {', '.join(missing)}")
        return cls(**{name: data[name] for name in names if name in data})
