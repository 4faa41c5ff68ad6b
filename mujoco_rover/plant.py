"""The plant: the MJCF rover in MuJoCo ("the system", F(x, u_A) of the paper's Fig. 3).

The plant loads and resets ``models/jackal.xml``, applies the two side voltages to the four
``<dcmotor>`` actuators, advances ``nstep`` physics steps per control tick in one C call, and reads
the true state

======= ====== ========================================================== =====
index   name   meaning                                                    unit
======= ====== ========================================================== =====
0       u      surge speed of the chassis frame origin, body frame         m/s
1       v      sway speed of the chassis frame origin, body frame          m/s
2       r      yaw rate                                                    rad/s
3       x      inertial X of the chassis frame origin                      m
4       y      inertial Y of the chassis frame origin                      m
5       psi    heading, continuous (not wrapped to +-pi)                   rad
======= ====== ========================================================== =====

Besides the state, the plant gives what the IMU and the wheel encoders sense
(:meth:`MujocoPlant.aux_truth`): the mean specific force at the chassis frame origin over the last
control period in body axes, and the four wheel angles (hinge ``qpos``, positive rolling
forwards: every wheel axis is the chassis +y).

Physics warnings, NaN or Inf in the state stop the run with :class:`PhysicsError`, which names
MuJoCo's message and the simulated time it gives. MuJoCo's warnings come to the plant
(``mujoco.set_mju_user_warning``, installed once unless the user installed a handler of their
own), so MuJoCo writes no ``MUJOCO_LOG.TXT`` into the current folder and prints nothing itself.

Motor and wheel faults (:mod:`mujoco_rover.faults`) change the compiled model while the run goes
on, the MuJoCo way: writes to ``mjModel`` arrays, no recompilation (:meth:`MujocoPlant.set_model_faults`).
A stateless ``<dcmotor>`` compiles to ``gaintype = biastype = dcmotor`` with
``actuator_gainprm[i, :2] = [R, K]`` (winding resistance, ohm; motor constant
``K = sqrt(Kt Ke)``, N m/A = V s/rad; ``biasprm`` all zero) and produces, in actuator space
(the joint torque is ``gear`` times it), ``force = K/R * V - K^2/R * gear * qdot`` (measured on
``models/jackal.xml``: 1.96 N m at 12 V stalled, -0.800 N m at 0 V and 10 rad/s, as the law
says). So a torque-constant factor ``g`` writes ``K -> g K`` (stall torque times ``g``, back-EMF
damping times ``g^2``; 0 is an open circuit: no current, no torque, no back-EMF braking), a
resistance factor ``s`` writes ``R -> s R`` (both terms divided by ``s``). No derived constant
depends on them. A radius factor writes the wheel's collision sphere ``geom_size[g, 0]`` and
then ``mj_setConst`` (on a scratch ``mjData``, not the run's), which recomputes the derived
bounding radius ``geom_rbound`` and box ``geom_aabb`` from it; the wheel's mass and inertia stay
as compiled (a deflated tyre keeps its mass).

Motor currents (:meth:`MujocoPlant.motor_currents`, the ``y.i_*`` channels' truth): the stateless
motor's winding current is ``i = (V - K gear qdot) / R`` (``force = K i`` in actuator space, ``gear K
i`` at the joint), with ``V`` the actuator's ``ctrl`` clamped to ``ctrlrange`` and ``[R, K]`` the
live ``actuator_gainprm`` (so a ``gain`` or ``resistance`` fault is in it); an open motor
(``K = 0``) carries no current, ``i = 0`` (the plant writes the open circuit as ``K = 0``, which
gives zero force; ``V / R`` would be the current of a shorted back-EMF, not of an open winding).
The value given for a tick is the mean over its physics steps of the current that moved the
wheel. ``implicitfast`` integrates the dcmotor's back-EMF term implicitly (tested on a one-joint
model: the step's velocity change is ``dt`` times the force at the step's *end* velocity, while
``actuator_force`` reports it at the step's start velocity), so that mean is exactly
``(V - K gear Delta theta / T) / R`` with ``Delta theta`` the joint's angle change over the tick
(qpos advances by the end velocity): two readings of ``qpos`` a tick, no per-step Python. A
current sense with an anti-alias filter reports such a mean; the sample at the tick's end
differs from it by 0.85 A rms on ``paper-nominal`` (up to 19 A at the start: the wheel speeds
chatter from step to step in contact), and ``actuator_force / K`` averaged over the steps by
0.15 A rms (the start- against the end-velocity evaluation).

Motor power (:meth:`MujocoPlant.set_motor_power`, the actuator command ``motor_power``): a
motor-power relay between the battery and the motor drivers, as field rovers carry one for the
emergency stop (the e-stop circuit sits "between the high power battery system and the ...
motor controllers", wiki.robojackets.org/Emergency_Stop_System). With the power cut no driver
output reaches the motors, whatever the fault on the applied voltage: the relay's
normally-closed contacts short each motor's terminals (dynamic braking: a drive "drops into a
dynamic brake condition upon power loss or emergency stop", machinedesign.com's DC reversing
control), so the terminal voltage is 0 V and the motor is the stateless dcmotor at ``V = 0``:
``force = -K^2/R gear qdot``, the back EMF's braking, and the winding current
``-K gear qdot / R``. Braking rather than an open circuit (coasting, no torque), because an
open circuit does not stop this rover: its rolling resistance is the surge friction of the
calibration, 0.13 N on 18.4 kg (7 mm/s^2: over two minutes from 1 m/s), while shorted
terminals brake it with the four motors' ``4 K^2 gear^2 / (R r^2)`` = 666 N s/m, a time
constant of 0.03 s on its 20 kg (mass and wheel inertia), traction-limited. The relay is
closed (power on) after :meth:`MujocoPlant.reset`; a run without FDIR never opens it.

This module is part of "the system" and never imports ``analytic_model``.
"""

from __future__ import annotations

import collections
import math
import re
from importlib import resources
from pathlib import Path

import mujoco
import numpy as np

WHEELS = ("fl", "fr", "rl", "rr")          # mujoco_rover.faults.WHEEL_NAMES, same order
LEFT_ACTUATORS = ("motor_fl", "motor_rl")
RIGHT_ACTUATORS = ("motor_fr", "motor_rr")
WHEEL_JOINTS = ("wheel_fl", "wheel_rl", "wheel_fr", "wheel_rr")
#: The encoders' order (the ``y.w_*`` columns): fl, fr, rl, rr.
ENCODER_JOINTS = ("wheel_fl", "wheel_fr", "wheel_rl", "wheel_rr")
CHASSIS_BODY = "chassis"


# ------------------------------------------------------------------------ MJCF numbers

def mjcf_params(model: mujoco.MjModel) -> dict[str, float]:
    """The analytic model's physical parameters, read from the compiled MJCF.

    Yaw inertia is that of the whole vehicle (chassis and wheels, at the reset pose) about the
    vertical axis through the chassis frame origin, by the parallel-axis theorem.
    """
    d = mujoco.MjData(model)
    mujoco.mj_forward(model, d)
    chassis = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "chassis")
    bodies = [b for b in range(model.nbody) if b == chassis or model.body_rootid[b] == chassis]
    origin = d.xpos[chassis]
    mass = float(sum(model.body_mass[b] for b in bodies))
    izz = 0.0
    for b in bodies:
        R = d.ximat[b].reshape(3, 3)
        I_world = R @ np.diag(model.body_inertia[b]) @ R.T
        dx, dy = d.xipos[b, :2] - origin[:2]
        izz += I_world[2, 2] + model.body_mass[b] * (dx * dx + dy * dy)
    wheel = {n: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n) for n in WHEEL_JOINTS}
    pos = {n: d.xpos[b] - origin for n, b in wheel.items()}
    track = float(pos["wheel_fl"][1] - pos["wheel_fr"][1])
    wheelbase = float(pos["wheel_fl"][0] - pos["wheel_rl"][0])
    wgeom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "wheel_fl")
    radius = float(model.geom_size[wgeom, 0])
    jnt = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "wheel_fl")
    dof = model.jnt_dofadr[jnt]
    wb = wheel["wheel_fl"]
    R = d.ximat[wb].reshape(3, 3)
    axis = R @ model.jnt_axis[jnt]
    I_axle = float(axis @ (R @ np.diag(model.body_inertia[wb]) @ R.T) @ axis)
    a = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, LEFT_ACTUATORS[0])
    resistance, K = (float(v) for v in model.actuator_gainprm[a, :2])
    return {
        "mass_kg": mass,
        "yaw_inertia_kgm2": float(izz),
        "wheel_radius_m": radius,
        "track_m": track,
        "wheelbase_m": wheelbase,
        "wheels_per_side": 2,
        "motor_resistance_ohm": resistance,
        "motor_kt_nm_per_a": K,
        "motor_ke_v_s_per_rad": K,
        "gear_ratio": float(model.actuator_gear[a, 0]),
        "wheel_spin_inertia_kgm2": I_axle + float(model.dof_armature[dof]),
    }


class PlantConfigError(ValueError):
    """The plant cannot run at the requested control period (not a whole number of physics
    steps). A usage error, reported before anything is simulated."""


class PhysicsError(RuntimeError):
    """MuJoCo raised a warning or the state became non-finite."""


#: MuJoCo's latest warning messages (the handler keeps them; :class:`MujocoPlant` reports them).
_MESSAGES: collections.deque[str] = collections.deque(maxlen=8)
_TIME = re.compile(r"Time = ([-+0-9.eE]+)")


def _on_warning(message: str) -> None:
    """MuJoCo's warning handler: keep the message (no log file, no console line)."""
    _MESSAGES.append(str(message).strip())


def route_mujoco_warnings() -> None:
    """Install :func:`_on_warning` as MuJoCo's warning handler, unless one is installed."""
    if mujoco.get_mju_user_warning() is None:
        mujoco.set_mju_user_warning(_on_warning)


def default_model_path() -> Path:
    """Path of the bundled ``jackal.xml`` (works for editable and plain installs)."""
    return Path(str(resources.files("mujoco_rover.models") / "jackal.xml"))


def load_model(path: str | Path | None = None) -> mujoco.MjModel:
    """Compile an MJCF file (default: the bundled rover)."""
    path = Path(path) if path is not None else default_model_path()
    return mujoco.MjModel.from_xml_path(str(path))


class MujocoPlant:
    """The rover in MuJoCo, stepped one control tick at a time.

    Parameters
    ----------
    control_period_s : float
        Control period; must be an integer multiple of the MJCF's ``<option timestep>``.
    model : mujoco.MjModel, optional
        Compiled model (default: the bundled ``jackal.xml``).
    """

    def __init__(self, control_period_s: float, model: mujoco.MjModel | None = None):
        self.model = model if model is not None else load_model()
        self.data = mujoco.MjData(self.model)
        dt = self.model.opt.timestep
        ratio = control_period_s / dt
        self.nstep = int(round(ratio))
        if self.nstep < 1 or abs(ratio - self.nstep) > 1e-9 * ratio:
            raise PlantConfigError(
                f"control period {control_period_s:g} s is not an integer multiple of the "
                f"physics timestep {dt:g} s")
        self.control_period_s = self.nstep * dt
        m = self.model
        act = lambda name: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
        self._left = np.array([act(n) for n in LEFT_ACTUATORS])
        self._right = np.array([act(n) for n in RIGHT_ACTUATORS])
        if (self._left < 0).any() or (self._right < 0).any():
            raise ValueError("the MJCF lacks the motor_fl/rl/fr/rr actuators")
        body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, CHASSIS_BODY)
        jnt = m.body_jntadr[body]
        if jnt < 0 or m.jnt_type[jnt] != mujoco.mjtJoint.mjJNT_FREE:
            raise ValueError("the chassis body must have a free joint")
        self._qadr = m.jnt_qposadr[jnt]
        self._vadr = m.jnt_dofadr[jnt]
        self.ctrl_range = m.actuator_ctrlrange[self._left[0]].copy()
        # A live NumPy view of d.warning[i].number: checking it costs ~1 us per tick, where
        # iterating d.warning costs ~130 us.
        self._warnings = self.data.warning.number
        # Live views, read once per tick as Python lists (cheaper than indexing NumPy scalars).
        self._qpos = self.data.qpos
        self._qvel = self.data.qvel
        self._ctrl = self.data.ctrl
        self._left_ids = [int(i) for i in self._left]
        self._right_ids = [int(i) for i in self._right]
        jid = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in ENCODER_JOINTS]
        if min(jid) < 0:
            raise ValueError("the MJCF lacks the wheel_fl/fr/rl/rr joints")
        self._wheel_qadr = [int(m.jnt_qposadr[j]) for j in jid]
        # Per wheel (WHEELS order): its actuator and collision geom, and their healthy values.
        self._motor_ids = [act(f"motor_{w}") for w in WHEELS]
        self._wheel_geoms = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"wheel_{w}")
                             for w in WHEELS]
        joints = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"wheel_{w}") for w in WHEELS]
        if min(self._motor_ids) < 0 or min(self._wheel_geoms) < 0 or min(joints) < 0:
            raise ValueError("the MJCF lacks the motor_<w> actuators or wheel_<w> geoms/joints")
        self._wheel_dofs = [int(m.jnt_dofadr[j]) for j in joints]
        self._motor_qadr = [int(m.jnt_qposadr[j]) for j in joints]
        self._ctrl_lo, self._ctrl_hi = (float(v) for v in m.actuator_ctrlrange[self._left[0]])
        self._current = [0.0] * 4
        self._motor_law: list[tuple[float, float, float, bool, int]] = []
        self._read_motor_law()
        self._gainprm0 = m.actuator_gainprm[self._motor_ids, :2].copy()   # [R, K] per motor
        self._radius0 = m.geom_size[self._wheel_geoms, 0].copy()
        self._model_faults = None
        self._scratch: mujoco.MjData | None = None
        self._tick_start_s = 0.0
        self.motor_power = True          # the motor-power relay closed (module docstring)
        route_mujoco_warnings()
        self.reset()

    def set_model_faults(self, state) -> None:
        """Write motor and wheel faults into ``mjModel`` (module docstring): ``state`` a
        :class:`mujoco_rover.faults.ModelFaultState` of factors on the healthy values (all 1:
        the model as compiled). Writes only what changed since the last call."""
        if state == self._model_faults:
            return
        m = self.model
        for i, a in enumerate(self._motor_ids):
            r0, k0 = self._gainprm0[i]
            m.actuator_gainprm[a, 0] = r0 * state.resistance[i]
            m.actuator_gainprm[a, 1] = k0 * state.torque_constant[i]
        self._read_motor_law()
        old = self._model_faults.radius if self._model_faults is not None else (1.0,) * 4
        if tuple(state.radius) != tuple(old):
            for i, g in enumerate(self._wheel_geoms):
                m.geom_size[g, 0] = self._radius0[i] * state.radius[i]
            if self._scratch is None:
                self._scratch = mujoco.MjData(m)
            mujoco.mj_setConst(m, self._scratch)    # geom_rbound, geom_aabb from geom_size
        self._model_faults = state

    def reset(self, pose: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> np.ndarray:
        """Reset to rest at ``pose = (x, y, psi)`` on the ground; returns the true state."""
        m, d = self.model, self.data
        if self._model_faults is not None:      # the model as compiled again
            from .faults import HEALTHY
            self.set_model_faults(HEALTHY)
        mujoco.mj_resetData(m, d)
        _MESSAGES.clear()          # a message from before this run is not this run's
        x, y, psi = pose
        q = self._qadr
        d.qpos[q:q + 2] = x, y
        d.qpos[q + 3:q + 7] = math.cos(psi / 2), 0.0, 0.0, math.sin(psi / 2)
        mujoco.mj_forward(m, d)
        # At rest the specific force is minus gravity (in body axes: 0, 0 on level ground).
        self._gravity = [float(gi) for gi in m.opt.gravity]
        self._sf = self._body_axes(self._qpos[q + 3:q + 7].tolist(), [-gi for gi in self._gravity])
        # The quaternion holds psi modulo 2 pi; the whole turns go into the unwrapping offset, so
        # a start heading beyond +-pi is reported as given (with 0 turns, the per-tick unwrap
        # corrects one 2 pi only: psi = 10 read back as 3.717).
        self._psi_prev = psi
        self._psi_turns = psi - math.atan2(math.sin(psi), math.cos(psi))
        self._current = [0.0] * 4          # at rest, no voltage yet
        self.motor_power = True
        return self._checked_state()

    def set_motor_power(self, on: bool) -> None:
        """The actuator command ``motor_power``: close (True) or open (False) the motor-power
        relay (module docstring: with the power cut the motor terminals are shorted, 0 V,
        whatever the drivers output)."""
        self.motor_power = bool(on)

    def terminal_voltages(self, u_applied) -> np.ndarray:
        """The voltages the motors' terminals get for the drivers' ``u_applied``: themselves
        with the power on, 0 V with it cut (shorted terminals)."""
        if self.motor_power:
            return np.asarray(u_applied, dtype=float)
        return np.zeros(2)

    def step(self, u_applied: np.ndarray) -> np.ndarray:
        """Apply ``u_A = [V_L, V_R]`` (volts) for one control period; returns the true state.

        Voltages outside ``ctrlrange`` are clipped by MuJoCo (``ctrllimited``); the runner
        records what it asked for and what was applied.
        """
        ctrl = self._ctrl
        v_l, v_r = float(u_applied[0]), float(u_applied[1])
        if not self.motor_power:         # the relay open: terminals shorted, 0 V
            v_l = v_r = 0.0
        for i in self._left_ids:
            ctrl[i] = v_l
        for i in self._right_ids:
            ctrl[i] = v_r
        q, v = self._qadr, self._vadr
        qvel, qpos = self._qvel, self._qpos
        vel0 = qvel[v:v + 3].tolist()
        quat0 = qpos[q + 3:q + 7].tolist()
        theta0 = [qpos[i] for i in self._motor_qadr]
        self._tick_start_s = self.data.time     # MuJoCo resets data.time on a bad acceleration
        mujoco.mj_step(self.model, self.data, nstep=self.nstep)
        state = self._checked_state()
        self._tick_currents(v_l, v_r, theta0)
        # Mean specific force over the period: the mean world-frame acceleration is exactly the
        # velocity change over the period; minus gravity; in the body axes of the mid-period
        # attitude (the normalised mean of the two quaternions; its error is of order
        # (omega dt)^2 of the force, 1e-4 relative at 1 rad/s).
        quat1 = qpos[q + 3:q + 7].tolist()
        h = 1.0 / self.control_period_s
        g = self._gravity
        acc = [(a - b) * h - gi for a, b, gi in zip(qvel[v:v + 3].tolist(), vel0, g)]
        self._sf = self._body_axes([a + b for a, b in zip(quat0, quat1)], acc)
        return state

    def _read_motor_law(self) -> None:
        """Per motor (WHEELS order) ``(R, K, gear, on the left, qpos address)`` as ``mjModel``
        holds them now (after :meth:`set_model_faults`, the only writer of ``gainprm``)."""
        m = self.model
        self._motor_law = [(float(m.actuator_gainprm[a, 0]), float(m.actuator_gainprm[a, 1]),
                            float(m.actuator_gear[a, 0]), a in self._left_ids, adr)
                           for a, adr in zip(self._motor_ids, self._motor_qadr)]

    def _tick_currents(self, v_l: float, v_r: float, theta0: list[float]) -> None:
        """The mean winding current of each motor over the tick just stepped (module
        docstring): ``(V - K gear Delta theta / T) / R``, 0 for an open motor."""
        lo, hi = self._ctrl_lo, self._ctrl_hi
        v_l, v_r = min(max(v_l, lo), hi), min(max(v_r, lo), hi)
        qpos = self._qpos
        h = 1.0 / self.control_period_s
        out = self._current
        for i, (r, k, gear, left, adr) in enumerate(self._motor_law):
            if k == 0.0:
                out[i] = 0.0
            else:
                out[i] = ((v_l if left else v_r) - k * gear * (qpos[adr] - theta0[i]) * h) / r

    def motor_currents(self) -> np.ndarray:
        """Each motor's mean winding current over the last control tick, A, wheels in the
        order ``fl, fr, rl, rr`` (module docstring); 0 after :meth:`reset`."""
        return np.array(self._current)

    @staticmethod
    def _body_axes(quat, vec) -> tuple[float, float]:
        """The body x and y components of the world vector ``vec`` for the (not necessarily
        unit) quaternion ``quat`` (``R^T vec``, ``R`` its body-to-world rotation)."""
        w, x, y, z = quat
        n = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
        w, x, y, z = w * n, x * n, y * n, z * n
        a, b, c = vec
        return ((1 - 2 * (y * y + z * z)) * a + 2 * (x * y + w * z) * b + 2 * (x * z - w * y) * c,
                2 * (x * y - w * z) * a + (1 - 2 * (x * x + z * z)) * b + 2 * (y * z + w * x) * c)

    def aux_truth(self) -> tuple[np.ndarray, np.ndarray]:
        """What the IMU and the encoders sense now: the mean specific force ``[f_x, f_y]``
        (m/s^2, body axes, at the chassis frame origin) over the last control period (minus
        gravity at rest after :meth:`reset`), and the wheel angles ``fl fr rl rr`` (rad)."""
        qpos = self._qpos
        return np.array(self._sf), np.array([qpos[i] for i in self._wheel_qadr])

    def motor_readings(self) -> list[float]:
        """MuJoCo's actuator force of each dcmotor (N m, actuator space: from the last physics
        step's forward pass), then each wheel joint's speed (rad/s, after it), wheels in the
        order ``fl, fr, rl, rr``: 8 numbers."""
        f, v = self.data.actuator_force, self._qvel
        return [float(f[i]) for i in self._motor_ids] + [float(v[i]) for i in self._wheel_dofs]

    @property
    def time(self) -> float:
        return self.data.time

    def state(self) -> np.ndarray:
        """True state ``x = [u, v, r, x, y, psi]`` (see the module table)."""
        return self._state(self._qpos.tolist(), self._qvel.tolist())

    def _state(self, qpos: list[float], qvel: list[float]) -> np.ndarray:
        q, v = self._qadr, self._vadr
        w, qx, qy, qz = qpos[q + 3:q + 7]
        # Heading: the rotation of the body x axis about world z (yaw of the ZYX convention).
        psi_w = math.atan2(2.0 * (w * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        # Unwrap against the previous reading (the rover turns far less than pi per tick).
        dpsi = psi_w - (self._psi_prev - self._psi_turns)
        if dpsi > math.pi:
            self._psi_turns -= 2 * math.pi
        elif dpsi < -math.pi:
            self._psi_turns += 2 * math.pi
        psi = psi_w + self._psi_turns
        self._psi_prev = psi
        # Free joint: qvel[0:3] is the world-frame linear velocity of the body frame origin,
        # qvel[3:6] the angular velocity in the body frame.
        vx, vy = qvel[v], qvel[v + 1]
        c, s = math.cos(psi_w), math.sin(psi_w)
        u_b = c * vx + s * vy
        v_b = -s * vx + c * vy
        # Yaw rate: body-frame z component of the angular velocity (Fossen's r).
        r = qvel[v + 5]
        return np.array([u_b, v_b, r, qpos[q], qpos[q + 1], psi])

    def _checked_state(self) -> np.ndarray:
        """The true state, after raising :class:`PhysicsError` on any MuJoCo warning or a
        non-finite ``qpos``/``qvel``.

        MuJoCo counts warnings (and resets the state on a bad acceleration) without raising;
        the count is checked once per control tick, so a warning in any of its physics steps
        is caught.
        """
        if any(self._warnings.tolist()):
            i = int(np.flatnonzero(self._warnings)[0])
            text = _MESSAGES[-1] if _MESSAGES else ""
            _MESSAGES.clear()
            # MuJoCo's message gives the time of the step that failed; it has reset the data
            # (data.time too) on a bad acceleration, so without one, the tick's start time
            found = _TIME.search(text)
            when = (f"t={float(found.group(1).rstrip('.')):.3f} s" if found else
                    f"the control tick from t={self._tick_start_s:.3f} s")
            raise PhysicsError(f"MuJoCo warning {mujoco.mjtWarning(i).name} at {when} (count "
                               f"{int(self._warnings[i])})" + (f": {text}" if text else ""))
        qpos, qvel = self._qpos.tolist(), self._qvel.tolist()
        if not math.isfinite(sum(qpos) + sum(qvel)):
            raise PhysicsError(f"non-finite state at t={self.data.time:.3f} s")
        return self._state(qpos, qvel)
