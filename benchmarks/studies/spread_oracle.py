"""An oracle for issue 33's spread bar: MuJoCo itself as the model of six states.

    python benchmarks/studies/spread_oracle.py [--cache FILE.npz] [--json FILE]
        [--families F,F] [--seeds S,S] [--variants V,V] [--check]

A study (not maintained, no tests). What it showed (docs/model.md, "An oracle for the spread
bar"; in-turn std of the 1 s mean, pooled over the 24 held-out runs, ``r_u`` left / right V,
``r_y.v`` m/s, ``r_y.r`` rad/s; the shipped model 0.212 / 0.224, 0.039, 0.181; the bar 0.06,
0.02, 0.018):

- MuJoCo restarted every tick from the six states alone (``six``) is no bound: it is far worse
  than the shipped model (1.318 / 1.319, 0.060, 0.890; on zigzag-tight, uturn, slalom 0.77-1.12
  V and 0.56-0.78 rad/s), because a tick of MuJoCo's rover depends on states the six do not
  hold, and a fixed guess of them is wrong in the same direction at every tick;
- with the wheel speeds known (``wheels``, what the encoders measure) it is still worse than
  the shipped model on ``r_u`` and ``r_y.r`` (0.357 / 0.361, 0.350), better on ``r_y.v``
  (0.028, above the bar); with the chassis' heave, roll and pitch known but the wheels guessed
  (``tilt``, ``--variants tilt``) worse still (0.846 / 0.869, 0.037, 0.476);
- with every MuJoCo state but the solver's warm start (``body``) it is exact (at most 0.001 in
  every cell): the inversion and the restarts are sound, and what a tick depends on is the
  wheels and the chassis' heave, roll and pitch;
- with the hidden states drawn from the designed set's ticks nearest in what a six-state model
  knows (``analog``, the conditional mean of MuJoCo's response; three runs only, 1-2 min of
  CPU each, up to 2.5) it is about the shipped model on ``zigzag-tight-3001`` and ``uturn-3001`` on
  ``r_u`` and ``r_y.r`` (0.097 / 0.100 and 0.121 / 0.113 V against 0.090 / 0.068 and 0.114 /
  0.092; 0.024 rad/s against 0.021 on both) and under the bar on ``r_y.v`` (0.012 and 0.007
  m/s against 0.017 and 0.031), and better on ``r_y`` on ``spin-3001``
  (``r_y.r`` 0.077 against 0.326) but 4 times the bar, with 50-62 % of its in-turn inversions
  not converged (a tick's chatter that no voltage explains through the mean response).

Decided: the oracle gives no lower bound, so it cannot mark the bar blocked; nor does it show
a way to meet it. A model with MuJoCo's exact physics meets the bar only when it carries the
hidden states (exact with them); knowing the six states, or the six and the encoders, it is
no better than the shipped model on ``r_u`` and ``r_y.r``; the sway (``r_y.v``) is within a
six-state model's reach on the routes that do not spin. The bar stays open, and its evidence
is this table.

The bar (issue 33): fault-free, ideal sensors, held-out route families, the in-turn
(``|r| >= 0.4`` rad/s) standard deviation of the 1 s mean of each residual at most
``r_u`` 0.06 V, ``r_y.r`` 0.018 rad/s, ``r_y.v`` 0.02 m/s. This study forms those residuals as
the product does (:func:`analytic_model.batch.fdi_columns`, ideal sensors, no target filter)
with the analytic model replaced by MuJoCo restarted from the six states the analytic model has:

- ``r_u``: GENISA's step starts at the measured ``[u, v, r, x, y, psi]`` of tick ``k`` and
  targets the measured ``u`` and ``r`` of tick ``k + 1`` (the mean-acceleration targets, the
  measured velocities' differences). The oracle restarts MuJoCo from those six states and finds
  the two side voltages whose one control tick (10 physics steps) ends at the measured ``u``
  and ``r`` (:func:`invert`: Newton on the restarted step, forward-difference Jacobian, Broyden
  updates, refreshed when a correction does not contract; a step whose target no voltage in
  ``ctrlrange`` reaches is flagged not converged and keeps its last iterate, as GENISA's are).
  ``r_u = V_hat - V`` (estimate minus command).
- ``r_y.v``, ``r_y.r``: the product's parallel model is open loop, started from the first
  measurement and never corrected (``analytic_model/residuals.py``): ``x_hat_{k+1} =
  Phi(x_hat_k, V_k)``. The oracle's ``Phi`` is MuJoCo restarted from the six states
  ``x_hat_k`` and stepped one tick with the commanded voltages; its six states after the tick
  are ``x_hat_{k+1}``. A model whose state is six numbers can carry nothing else from tick to
  tick, so the hidden state is guessed afresh at every restart. (Run without restarts, MuJoCo
  from the first measurement, a rover at rest, is the plant itself and ``r_y`` is exactly 0: a
  20-state model, not a bound on six-state ones.)

The hidden state at a restart (what the six states do not say): the chassis at its settled rest
height, level, with no heave, roll or pitch rate; no solver warm start; the wheels

- ``six``: rolling at their sides' ground speeds ``(u -/+ r b) / radius`` (as
  ``benchmarks/studies/predictability.py`` guesses them);
- ``wheels``: at MuJoCo's true wheel angular velocities of that tick (what the encoders
  measure; the true instantaneous speed, so at least as good as an encoder's tick mean). In the
  ``r_y`` recurrence the chassis states are the oracle's own and the wheel speeds the rover's;
- ``tilt``: the chassis' heave, roll and pitch and their rates at MuJoCo's (the recorded
  attitude turned to the restart's heading), the wheels rolling as in ``six``;
- ``body``: every state MuJoCo has but the six and the solver's warm start at its recorded
  value (heave, roll, pitch, their rates, the wheels; the recorded attitude turned to the
  restart's heading): where what is left of the spread lives.

A check: restarted from MuJoCo's full recorded state (``qpos``, ``qvel``, warm start) the
inversion must return the commanded voltages and the recurrence the true states (``--check``,
on the first run: printed as the largest ``|r_u|`` and ``|r_y|``).

Scored as ``benchmarks/tools/turn_mismatch.py`` scores the shipped model (its 24 runs: six
families, validation seeds 3001-3004, fault-free, ideal sensors; ticks from 5 s to the last
waypoint; classes from the true state's 1 s means, ``analytic_model.envelope``): per class and
per family the p99 of ``|1 s mean|`` and the std of the 1 s mean, beside the shipped model's on
the same ticks. ``--cache`` keeps the recordings (with MuJoCo's full state per tick); CPU time
is printed (``time.process_time``).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import mujoco
import numpy as np

from analytic_model import batch, calibration
from analytic_model.envelope import CLASSES, classify, features
from analytic_model.signals import trailing_mean

WINDOW = 100                # the detector's 1 s trailing mean at 100 Hz
SKIP_S = 5.0                # the start transient, as turn_mismatch.py
FAMILIES = ("zigzag-tight", "uturn", "slalom", "spin", "sprint", "mixed")
SEEDS = (3001, 3002, 3003, 3004)
DURATION_S = 150.0          # as turn_mismatch.py
RESIDUALS = ("r_u.left", "r_u.right", "r_y.v", "r_y.r")
ROWS = CLASSES[:5] + ("turn",)
BAR = {"r_u.left": 0.06, "r_u.right": 0.06, "r_y.v": 0.02, "r_y.r": 0.018}
VARIANTS = ("six", "wheels", "body")                 # the default run: about 10 min of CPU
OPTIONAL = ("tilt", "analog", "analog-wheels")       # on request (tilt: 8 min of CPU in all;
                                                     # the analog ones 1-2 min a run each)
# Newton on the restarted step. FD_STEP: the map from the voltages to the end velocities is
# smooth at this scale (the dcmotor's torque is affine in V; the contact solver's answer moves
# continuously with the torque); 10 mV is 1/6 of the bar, small against the 0.1-1 V
# corrections, large against the solver's tolerance-level noise. TOL_V: a converged step's
# last correction is below 0.1 mV, 1/600 of the bar.
FD_STEP = 0.01
TOL_V = 1e-4
MAX_ITER = 12
CUT = 1e-3
K_DONORS = 4


# --------------------------------------------------------------------------- recordings

def route_scenario(family, seed, duration_s):      # as benchmarks/tools/turn_mismatch.py
    from mujoco_rover.scenario import Pattern, Scenario
    return Scenario(name=f"{family}-{seed}", duration_s=duration_s,
                    pattern=Pattern(family, (("seed", seed),)))


def record_one(family, seed):
    """One fault-free ideal-sensor run with MuJoCo's full state before every tick's step."""
    return record_scenario(route_scenario(family, seed, DURATION_S))


def record_scenario(s):
    """Run ``s`` (onboard off) with MuJoCo's full state before every tick's step."""
    from mujoco_rover import runner
    full = {"qpos": [], "qvel": [], "warm": []}

    def factory(sc):
        plant = runner.mujoco_plant(sc)
        step = plant.step
        d = plant.data

        def recording_step(u):
            full["qpos"].append(d.qpos.copy())
            full["qvel"].append(d.qvel.copy())
            full["warm"].append(d.qacc_warmstart.copy())
            return step(u)
        plant.step = recording_step
        return plant
    r = runner.run(s, plant_factory=factory, onboard=False)
    stop = float(np.nanmax(r.reached_s)) if np.isfinite(r.reached_s).any() else r.t[-1]
    out = {"t": r.t, "x": r.x, "y": r.y, "u": r.u, "ctrl": np.asarray(r.ctrl_range, dtype=float),
           "stop": np.array(stop), "dt": np.array(s.control_period_s)}
    out.update({k: np.array(v) for k, v in full.items()})
    return out


def record(cache: Path | None, families, seeds):
    """``[(family, seed, dict of arrays)]``, from ``cache`` when it holds these runs."""
    labels = [(f, str(s)) for f in families for s in seeds]
    if cache is not None and cache.is_file():
        z = np.load(cache, allow_pickle=False)
        if (str(z["mujoco"]) == mujoco.__version__
                and [tuple(map(str, lbl)) for lbl in z["labels"]] == labels):
            return [(f, int(s), {k.split(":", 1)[1]: z[k] for k in z.files
                                 if k.startswith(f"{i}:")}) for i, (f, s) in enumerate(labels)]
    out = [(f, int(s), record_one(f, int(s))) for f, s in labels]
    if cache is not None:
        cache.parent.mkdir(parents=True, exist_ok=True)
        arrays = {f"{i}:{k}": v for i, (_, _, d) in enumerate(out) for k, v in d.items()}
        np.savez(cache, labels=np.array(labels), mujoco=np.array(mujoco.__version__), **arrays)
    return out


def record_designed(cache: Path | None):
    """The designed calibration set (bundled campaign ``envelope-calibration``: calibration
    seeds, no held-out route), with MuJoCo's full state: the analog variants' library."""
    from mujoco_rover.campaign import spec as spec_mod
    c = spec_mod.resolve("envelope-calibration")
    labels = [run.scenario for run in c.runs]
    if cache is not None and cache.is_file():
        z = np.load(cache, allow_pickle=False)
        if str(z["mujoco"]) == mujoco.__version__ and [str(x) for x in z["labels"]] == labels:
            return [{k.split(":", 1)[1]: z[k] for k in z.files if k.startswith(f"{i}:")}
                    for i in range(len(labels))]
    out = [record_scenario(spec_mod.scenario_for(c, run)) for run in c.runs]
    if cache is not None:
        arrays = {f"{i}:{k}": v for i, d in enumerate(out) for k, v in d.items()}
        np.savez(cache, labels=np.array(labels), mujoco=np.array(mujoco.__version__), **arrays)
    return out


# --------------------------------------------------------------------------- the oracle

class Oracle:
    """MuJoCo restarted from six states (and a guess or a given value of the rest)."""

    def __init__(self, dt: float):
        from mujoco_rover.plant import MujocoPlant, WHEEL_JOINTS
        self.plant = MujocoPlant(dt)
        m, d = self.m, self.d = self.plant.model, self.plant.data
        p = self.plant
        self.q, self.v, self.nstep = p._qadr, p._vadr, p.nstep
        self.left, self.right = list(p._left_ids), list(p._right_ids)
        # Wheel dofs and the signed half-track and radius of each (body frame: +y left).
        self.wdof, self.wk = [], []
        for name in WHEEL_JOINTS:
            j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
            b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)
            g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name)
            self.wdof.append(int(m.jnt_dofadr[j]))
            self.wk.append((float(m.body_pos[b, 1]), float(m.geom_size[g, 0])))
        # The settled rest height: reset, then 3 s at rest (the chassis sinks 0.25 mm into
        # the soft contact and stops).
        p.reset((0.0, 0.0, 0.0))
        mujoco.mj_step(m, d, nstep=3000)
        self.z_rest = float(d.qpos[self.q + 2])
        self.wheel_qpos = [int(m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)])
                           for n in WHEEL_JOINTS]
        self.steps = 0
        # The rolling Jacobian of a tick's end (u, r) in the voltages: 0.5 m/s straight, 3 V
        # a side; its smaller singular value is the scale of invert()'s cut.
        def at_rest_state():
            self.restart((0.5, 0.0, 0.0, 0.0, 0.0, 0.0))
        base = self.ur_after(at_rest_state, np.array([3.0, 3.0]))
        J = np.column_stack([(self.ur_after(at_rest_state, np.array(v)) - base) / FD_STEP
                             for v in ([3.0 + FD_STEP, 3.0], [3.0, 3.0 + FD_STEP])])
        self.sigma_rolling = float(np.linalg.svd(J, compute_uv=False).min())

    def restart(self, x6, wheels=None, hidden=None, roll_wheels=False):
        """Chassis at ``x6`` (settled height, level), wheels rolling or at ``wheels``
        (rad/s, :data:`mujoco_rover.plant.WHEEL_JOINTS` order), no warm start. ``hidden``:
        MuJoCo's recorded ``(qpos, qvel)``, whose every state but the six (heave, roll,
        pitch and their rates, the wheels) the restart takes instead of the guess;
        ``roll_wheels``: but the wheels rolling."""
        m, d, q, v = self.m, self.d, self.q, self.v
        u, vv, r, x, y, psi = (float(a) for a in x6)
        mujoco.mj_resetData(m, d)
        c, s = math.cos(psi), math.sin(psi)
        yaw = np.array([math.cos(psi / 2), 0.0, 0.0, math.sin(psi / 2)])
        if hidden is None:
            d.qpos[q:q + 3] = x, y, self.z_rest
            d.qpos[q + 3:q + 7] = yaw
        else:
            qpos, qvel = hidden
            d.qpos[:], d.qvel[:] = qpos, qvel
            w, qx, qy, qz = qpos[q + 3:q + 7]
            p_true = math.atan2(2.0 * (w * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
            tilt = np.empty(4)      # the recorded attitude without its heading
            mujoco.mju_mulQuat(tilt, np.array([math.cos(p_true / 2), 0.0, 0.0,
                                               -math.sin(p_true / 2)]), qpos[q + 3:q + 7])
            quat = np.empty(4)
            mujoco.mju_mulQuat(quat, yaw, tilt)
            d.qpos[q:q + 2] = x, y
            d.qpos[q + 3:q + 7] = quat
        d.qvel[v:v + 2] = c * u - s * vv, s * u + c * vv
        d.qvel[v + 5] = r
        if hidden is None or roll_wheels:
            for i, (dof, (half, radius)) in enumerate(zip(self.wdof, self.wk)):
                d.qvel[dof] = (u - r * half) / radius if wheels is None else wheels[i]

    def hidden_of(self, qpos, qvel, x6):
        """The states of a recorded tick that the six do not hold, relative to them: heave,
        the attitude without its heading, heave/roll/pitch rates, and each wheel's speed
        minus its side's rolling speed (its slip)."""
        q, v = self.q, self.v
        w, qx, qy, qz = qpos[q + 3:q + 7]
        psi = math.atan2(2.0 * (w * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        tilt = np.empty(4)
        mujoco.mju_mulQuat(tilt, np.array([math.cos(psi / 2), 0.0, 0.0, -math.sin(psi / 2)]),
                           qpos[q + 3:q + 7])
        u, r = x6[0], x6[2]
        slip = [qvel[dof] - (u - r * half) / radius
                for dof, (half, radius) in zip(self.wdof, self.wk)]
        return np.concatenate([[qpos[q + 2]], tilt, [qvel[v + 2], qvel[v + 3], qvel[v + 4]],
                               slip])

    def restart_hidden(self, x6, h, wheels=None):
        """Chassis at ``x6`` with the hidden states ``h`` of :meth:`hidden_of` (another
        tick's); ``wheels``: these wheel speeds instead of ``h``'s slips."""
        m, d, q, v = self.m, self.d, self.q, self.v
        u, vv, r, x, y, psi = (float(a) for a in x6)
        mujoco.mj_resetData(m, d)
        quat = np.empty(4)
        mujoco.mju_mulQuat(quat, np.array([math.cos(psi / 2), 0.0, 0.0, math.sin(psi / 2)]),
                           h[1:5])
        d.qpos[q:q + 3] = x, y, h[0]
        d.qpos[q + 3:q + 7] = quat
        c, s = math.cos(psi), math.sin(psi)
        d.qvel[v:v + 3] = c * u - s * vv, s * u + c * vv, h[5]
        d.qvel[v + 3:v + 6] = h[6], h[7], r
        for i, (dof, (half, radius)) in enumerate(zip(self.wdof, self.wk)):
            d.qvel[dof] = (u - r * half) / radius + h[8 + i] if wheels is None else wheels[i]

    def restore(self, qpos, qvel, warm):
        """MuJoCo's full recorded state (the check)."""
        mujoco.mj_resetData(self.m, self.d)
        self.d.qpos[:], self.d.qvel[:], self.d.qacc_warmstart[:] = qpos, qvel, warm

    def step(self, volts):
        """One control tick from the state set; returns the six states after it."""
        d = self.d
        for i in self.left:
            d.ctrl[i] = volts[0]
        for i in self.right:
            d.ctrl[i] = volts[1]
        mujoco.mj_step(self.m, d, nstep=self.nstep)
        self.steps += 1
        if not np.isfinite(d.qvel).all() or any(d.warning.number.tolist()):
            raise RuntimeError("MuJoCo warning or non-finite state in a restarted step")
        q, v = self.q, self.v
        w, qx, qy, qz = d.qpos[q + 3:q + 7]
        psi = math.atan2(2.0 * (w * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        vx, vy = d.qvel[v], d.qvel[v + 1]
        c, s = math.cos(psi), math.sin(psi)
        return np.array([c * vx + s * vy, -s * vx + c * vy, d.qvel[v + 5],
                         d.qpos[q], d.qpos[q + 1], psi])

    def ur_after(self, set_state, volts):
        """End ``(u, r)`` of a tick from ``set_state()``; a list of them: the mean."""
        if isinstance(set_state, list):
            return np.mean([self.ur_after(f, volts) for f in set_state], axis=0)
        set_state()
        x = self.step(volts)
        return np.array([x[0], x[2]])


def invert(oracle: Oracle, set_state, target, v0, lo, hi):
    """Voltages whose restarted tick ends at ``target = (u, r)``, Newton from ``v0`` (the
    command): ``(V, converged, cut)``.

    Where the wheels slide the tick's ``u`` and ``r`` barely depend on a combination of the
    voltages (in a turn on the spot the yaw rate moves by 7e-6 rad/s per volt of difference,
    against ``oracle.sigma_rolling`` rolling): the Jacobian's singular values below
    :data:`CUT` of the rolling one's are taken as zero (the product's ``jacobian_floor``, 1e-6
    of the squared column norm), so the Newton step is the minimum-norm one and that
    combination keeps the command's value, as the product's saturation set reports the
    command's projection (``analytic_model/saturation.py``). ``cut``: such a step was taken.
    """
    V = np.clip(np.asarray(v0, dtype=float), lo, hi)
    F = oracle.ur_after(set_state, V) - target
    floor = CUT * oracle.sigma_rolling
    cut = False

    def jacobian(V, F):
        J = np.empty((2, 2))
        for j in range(2):
            Vp = V.copy()
            Vp[j] += FD_STEP if V[j] + FD_STEP <= hi else -FD_STEP
            J[:, j] = (oracle.ur_after(set_state, Vp) - target - F) / (Vp[j] - V[j])
        return J
    J = jacobian(V, F)
    for _ in range(MAX_ITER):
        if not np.isfinite(J).all():
            return V, False, cut
        W, sv, Vt = np.linalg.svd(J)
        keep = sv > floor
        cut |= not keep.all()
        dV = -(Vt[keep].T @ ((W[:, keep].T @ F) / sv[keep]))
        if np.abs(dV).max() <= TOL_V:        # the remaining correction is below the tolerance
            return np.clip(V + dV, lo, hi), True, cut
        Vn = np.clip(V + dV, lo, hi)
        if np.array_equal(Vn, V):
            return V, False, cut              # pinned at a bound: the target is out of reach
        Fn = oracle.ur_after(set_state, Vn) - target
        step = Vn - V
        if np.abs(Fn).max() > 0.5 * np.abs(F).max():    # not contracting: fresh Jacobian
            J = jacobian(Vn, Fn)
        else:                                            # Broyden's secant update
            J = J + np.outer((Fn - F) - J @ step, step) / (step @ step)
        V, F = Vn, Fn
    return V, False, cut


def oracle_columns(oracle: Oracle, d, variant: str, k0: int, k1: int, full=False):
    """``r_u.left/right`` (ticks ``k0 .. k1 - 1``, NaN elsewhere), ``r_y.v/r`` (every tick to
    ``k1``) and the not-converged flags, for ``variant`` (``six``, ``wheels``; ``full=True``:
    MuJoCo's recorded full state, the check)."""
    Y, U = d["y"], d["u"]
    lo, hi = (float(a) for a in d["ctrl"])
    n = len(Y)
    W = d["qvel"][:, oracle.wdof]            # true wheel speeds, WHEEL_JOINTS order
    ru = np.full((n, 2), np.nan)
    bad = np.zeros(n, dtype=bool)
    cut = np.zeros(n, dtype=bool)
    for k in range(k0, min(k1, n - 1)):
        if full:
            def set_state(k=k):
                oracle.restore(d["qpos"][k], d["qvel"][k], d["warm"][k])
        else:
            wheels = W[k] if variant == "wheels" else None
            hidden = (d["qpos"][k], d["qvel"][k]) if variant in ("body", "tilt") else None

            def set_state(k=k, wheels=wheels, hidden=hidden):
                oracle.restart(Y[k], wheels, hidden, variant == "tilt")
        target = np.array([Y[k + 1, 0], Y[k + 1, 2]])
        V, ok, c = invert(oracle, set_state, target, U[k], lo, hi)
        ru[k] = V - U[k]
        bad[k] = not ok
        cut[k] = c
    # The parallel model: open loop from the first measurement, six states from tick to tick.
    yo = np.full((n, 6), np.nan)
    yo[0] = Y[0]
    for k in range(min(k1, n - 1)):
        if full:
            oracle.restore(d["qpos"][k], d["qvel"][k], d["warm"][k])
        else:
            oracle.restart(yo[k], W[k] if variant == "wheels" else None,
                           (d["qpos"][k], d["qvel"][k]) if variant in ("body", "tilt") else None,
                           variant == "tilt")
        yo[k + 1] = oracle.step(U[k])
        # unwrap the heading against the last one (a tick turns far less than pi)
        yo[k + 1, 5] = yo[k, 5] + math.remainder(yo[k + 1, 5] - yo[k, 5], 2 * math.pi)
    ry = Y - yo
    return {"r_u.left": ru[:, 0], "r_u.right": ru[:, 1], "r_y.v": ry[:, 1], "r_y.r": ry[:, 2],
            "not_converged": bad, "cut": cut}


class Library:
    """The designed set's ticks as donors of hidden states (:meth:`Oracle.hidden_of`), found
    by nearest neighbours in scaled features (each divided by its std over the library)."""

    def __init__(self, oracle: Oracle, recs, stride: int = 3):
        fu, fy, hid = [], [], []
        for d in recs:
            dt = float(d["dt"])
            stop = int(round(float(d["stop"]) / dt))
            X, U = d["x"], d["u"]
            for k in range(int(round(1.0 / dt)), min(stop, len(X) - 1), stride):
                hid.append(oracle.hidden_of(d["qpos"][k], d["qvel"][k], X[k]))
                fu.append([X[k, 0], X[k, 1], X[k, 2], (X[k + 1, 0] - X[k, 0]) / dt,
                           (X[k + 1, 2] - X[k, 2]) / dt])
                fy.append([X[k, 0], X[k, 1], X[k, 2], U[k, 0], U[k, 1]])
        self.hidden = np.array(hid)
        self.fu, self.fy = np.array(fu), np.array(fy)
        self.su, self.sy = self.fu.std(axis=0), self.fy.std(axis=0)
        self.fu_s, self.fy_s = self.fu / self.su, self.fy / self.sy

    def near(self, lib_scaled, scale, queries, k):
        """Indices (Q, k) of the ``k`` nearest library rows of each query row."""
        Q = np.atleast_2d(queries) / scale
        out = np.empty((len(Q), k), dtype=np.int64)
        l2 = (lib_scaled ** 2).sum(axis=1)
        for i in range(0, len(Q), 512):
            q = Q[i:i + 512]
            d2 = l2[None, :] - 2.0 * q @ lib_scaled.T
            out[i:i + 512] = np.argpartition(d2, k, axis=1)[:, :k]
        return out


def analog_columns(oracle: Oracle, lib: Library, d, variant: str, k0: int, k1: int,
                   need: np.ndarray):
    """As :func:`oracle_columns` for ``analog`` (each restart's hidden states those of the
    :data:`K_DONORS` designed-set ticks nearest in six states and targets, for ``r_u``, or in
    six states and voltages, for ``r_y``; the restarted tick's mean over them: MuJoCo's
    response given what a six-state model knows) and ``analog-wheels`` (the same with the
    rover's true wheel speeds). ``r_u`` only on the ticks ``need`` (the windows of in-turn
    ticks), NaN elsewhere."""
    Y, U = d["y"], d["u"]
    dt = float(d["dt"])
    lo, hi = (float(a) for a in d["ctrl"])
    n = len(Y)
    W = d["qvel"][:, oracle.wdof]
    use_w = variant == "analog-wheels"
    ru = np.full((n, 2), np.nan)
    bad = np.zeros(n, dtype=bool)
    cut = np.zeros(n, dtype=bool)
    ks = [k for k in range(k0, min(k1, n - 1)) if need[k]]
    if ks:
        kk = np.array(ks)
        feats = np.column_stack([Y[kk, 0], Y[kk, 1], Y[kk, 2], (Y[kk + 1, 0] - Y[kk, 0]) / dt,
                                 (Y[kk + 1, 2] - Y[kk, 2]) / dt])
        donors = lib.near(lib.fu_s, lib.su, feats, K_DONORS)
        for k, dn in zip(ks, donors):
            states = [lambda k=k, h=lib.hidden[j]: oracle.restart_hidden(
                Y[k], h, W[k] if use_w else None) for j in dn]
            target = np.array([Y[k + 1, 0], Y[k + 1, 2]])
            V, ok, c = invert(oracle, states, target, U[k], lo, hi)
            ru[k] = V - U[k]
            bad[k], cut[k] = not ok, c
    yo = np.full((n, 6), np.nan)
    yo[0] = Y[0]
    for k in range(min(k1, n - 1)):
        dn = lib.near(lib.fy_s, lib.sy, np.array([[yo[k, 0], yo[k, 1], yo[k, 2], U[k, 0],
                                                   U[k, 1]]]), K_DONORS)[0]
        nxt = []
        for j in dn:
            oracle.restart_hidden(yo[k], lib.hidden[j], W[k] if use_w else None)
            nxt.append(oracle.step(U[k]))
        yo[k + 1] = np.mean(nxt, axis=0)
        yo[k + 1, 5] = yo[k, 5] + math.remainder(yo[k + 1, 5] - yo[k, 5], 2 * math.pi)
    ry = Y - yo
    return {"r_u.left": ru[:, 0], "r_u.right": ru[:, 1], "r_y.v": ry[:, 1], "r_y.r": ry[:, 2],
            "not_converged": bad, "cut": cut}


# --------------------------------------------------------------------------- scoring

def judged(d):
    t = d["t"]
    return (t >= SKIP_S) & (t <= float(d["stop"]))


def means(cols, d):
    return {n: trailing_mean(np.asarray(cols[n], dtype=float), WINDOW) for n in RESIDUALS}


def table(runs) -> dict:
    """Per row: share, ticks, and per residual ``(p99 |mean|, std of mean)``; runs are
    ``(means, class codes, judged mask, not-converged flags)``."""
    m = {n: np.concatenate([r[0][n][r[2]] for r in runs]) for n in RESIDUALS}
    code = np.concatenate([r[1][r[2]] for r in runs])
    nc = np.concatenate([r[3][r[2]] for r in runs])
    cut = np.concatenate([r[4][r[2]] for r in runs])
    out = {}
    for row in ROWS:
        sel = ((code >= CLASSES.index("tight turn")) & (code <= CLASSES.index("spin"))
               if row == "turn" else code == CLASSES.index(row))
        e = {"share": float(sel.mean()) if len(sel) else 0.0, "ticks": int(sel.sum()),
             "not_converged": float(nc[sel].mean()) if sel.any() else 0.0,
             "cut": float(cut[sel].mean()) if sel.any() else 0.0}
        for n in RESIDUALS:
            v = m[n][sel]
            e[n] = ((float(np.quantile(np.abs(v), 0.99)), float(v.std()))
                    if len(v) else (math.nan, math.nan))
        out[row] = e
    return out


def print_table(tab, label_width=14):
    print(f"{'':<{label_width}}{'share':>8}" + "".join(f"{n:>16}" for n in RESIDUALS)
          + "   not conv.   cut/sat.")
    for row, e in tab.items():
        cells = "".join(f"{e[n][0]:>9.3f}/{e[n][1]:<6.3f}" for n in RESIDUALS)
        print(f"{row:<{label_width}}{100 * e['share']:>6.1f} %{cells}"
              f"{100 * e['not_converged']:>8.1f} %{100 * e['cut']:>8.1f} %")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cache", type=Path, help="save / read the recordings (.npz)")
    ap.add_argument("--json", type=Path, help="also write the tables here")
    ap.add_argument("--families", default=",".join(FAMILIES))
    ap.add_argument("--seeds", default=",".join(map(str, SEEDS)))
    ap.add_argument("--variants", default=",".join(VARIANTS))
    ap.add_argument("--check", action="store_true",
                    help="also restart from MuJoCo's full state on the first run (must be exact)")
    args = ap.parse_args(argv)
    from mujoco_rover import routes
    fams = [f for f in args.families.split(",") if f]
    bad = [f for f in fams if f not in routes.FAMILIES]
    if bad:
        ap.error(f"unknown family {bad[0]!r}; known: {', '.join(routes.FAMILIES)}")
    try:
        seeds = [int(s) for s in args.seeds.split(",") if s]
    except ValueError:
        ap.error(f"--seeds must be integers, got {args.seeds!r}")
    variants = [v for v in args.variants.split(",") if v]
    if not variants or any(v not in VARIANTS + OPTIONAL for v in variants):
        ap.error(f"--variants: choose from {', '.join(VARIANTS + OPTIONAL)}")
    t0 = time.process_time()
    recs = record(args.cache, fams, seeds)
    print(f"{len(recs)} runs (families {', '.join(fams)}; seeds {', '.join(map(str, seeds))}); "
          f"recorded or read in {time.process_time() - t0:.0f} s CPU")
    dt = float(recs[0][2]["dt"])
    oracle = Oracle(dt)
    print(f"settled rest height {oracle.z_rest:.5f} m; rolling Jacobian's smaller singular "
          f"value {oracle.sigma_rolling:.3g} (per V, end u in m/s and r in rad/s of one tick)")
    p = calibration.default_params()
    results = {"shipped": [], **{v: [] for v in variants}}
    fam_runs = {name: {} for name in results}
    if args.check:
        f0, s0, d = recs[0]
        k1 = int(round(float(d["stop"]) / dt))
        c = oracle_columns(oracle, d, "six", 0, k1, full=True)
        err_u = np.nanmax(np.abs(np.column_stack([c["r_u.left"], c["r_u.right"]])))
        err_y = np.nanmax(np.abs(np.column_stack([c["r_y.v"], c["r_y.r"]])[:k1 + 1]))
        print(f"check, {f0}-{s0} from MuJoCo's full state: max |r_u| {err_u:.2e} V, max |r_y| "
              f"{err_y:.2e}, not converged {int(c['not_converged'].sum())}")
    cpu = {}
    lib = None
    for fam, seed, d in recs:
        code = classify(features(d["x"], dt, WINDOW * dt))
        j = judged(d)
        k1 = int(np.flatnonzero(j)[-1]) + 1
        k0 = max(int(np.flatnonzero(j)[0]) - WINDOW, 0)    # the first judged tick's window
        cols, _ = batch.fdi_columns(p, dt, d["y"], d["u"], u_limits=tuple(d["ctrl"]))
        jj = j & np.isfinite(np.asarray(cols["r_u.left"], dtype=float))
        entry = (means(cols, d), code, jj, 1.0 - np.asarray(cols["genisa.converged"]) > 0.5,
                 np.asarray(cols["genisa.saturated"]) > 0.5)
        results["shipped"].append(entry)
        fam_runs["shipped"].setdefault(fam, []).append(entry)
        turn = j & (code >= CLASSES.index("tight turn")) & (code <= CLASSES.index("spin"))
        # the ticks in the 1 s window of an in-turn tick
        need = np.convolve(turn.astype(float), np.ones(WINDOW))[WINDOW - 1:] > 0
        for v in variants:
            c0 = time.process_time()
            if v.startswith("analog"):
                if lib is None:
                    lib = Library(oracle, record_designed(
                        None if args.cache is None
                        else args.cache.with_name(args.cache.stem + "-designed.npz")))
                    print(f"  library: {len(lib.hidden)} designed-set ticks")
                c = analog_columns(oracle, lib, d, v, k0, k1, need)
                ok = np.isfinite(c["r_u.left"])
                whole = np.convolve(ok.astype(float), np.ones(WINDOW))[:len(ok)] >= WINDOW
                jv = j & whole & turn          # in-turn ticks whose whole window was inverted
            else:
                c = oracle_columns(oracle, d, v, k0, k1)
                jv = j & np.isfinite(c["r_u.left"])
            cpu[v] = cpu.get(v, 0.0) + time.process_time() - c0
            entry = (means(c, d), code, jv, c["not_converged"], c["cut"])
            results[v].append(entry)
            fam_runs[v].setdefault(fam, []).append(entry)
        print(f"  {fam}-{seed}: {k1 - k0} ticks; CPU so far "
              + ", ".join(f"{v} {s:.0f} s" for v, s in cpu.items()), flush=True)
    out = {}
    for name in results:
        tab = table(results[name])
        fam_tab = {fam: table(rs)["turn"] for fam, rs in fam_runs[name].items()}
        out[name] = {"classes": tab, "turn_by_family": fam_tab}
        print(f"\n== {name}: p99 |1 s mean| / std of the 1 s mean; not converged, and "
              f"{'GENISA at the traction limit' if name == 'shipped' else 'a direction cut'}: "
              "share of the steps")
        print_table(tab)
        print("per family, the turn row:")
        print_table(fam_tab)
    print("\nthe bar (std in turns): " + ", ".join(f"{n} {b:g}" for n, b in BAR.items()))
    print("oracle CPU: " + ", ".join(f"{v} {s:.0f} s ({oracle.steps} restarted ticks in all)"
                                     for v, s in cpu.items()))
    if args.json:
        args.json.write_text(json.dumps(out, indent=1), encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
