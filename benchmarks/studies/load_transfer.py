"""Front-to-rear load transfer in the MuJoCo rover, and what modelling it does to the yaw fit.

    python benchmarks/studies/load_transfer.py

A study for issue 3's yaw criterion (not maintained, no tests). It showed that MuJoCo's
front-rear load moves with the traction as a rigid chassis predicts, and that the variants below
fit the held-out yaw better than the shipped model (worst r 0.091 against 0.138) while GENISA
needs more corrections a step on them (about 2.2 against 1.6). It decided that none of them is
shipped (docs/model.md, "Load transfer").

1. **The contacts.** On the held-out random voltage steps the script samples, once a tick, each
   wheel's contact normal force and the longitudinal contact forces' sum (the traction), and
   regresses the front axle's load minus the rear's on the traction. A rigid chassis whose
   centre of mass is ``h`` above the ground puts ``-2 h / L`` of the traction onto the rear
   axle (``L`` the wheelbase; ``h`` and ``L`` from the compiled MJCF; the wheels' spin inertia
   ignored).
2. **The model.** Two variants of the shipped structure, fitted with the calibration's least
   squares, its fit manoeuvres and bounds, from start values near the optimum this script found
   (held-out open-loop NRMSE printed beside the shipped model's):

   - *axle*: the lumped lateral friction ``F_v tanh(v / eps_v)`` replaced by one per axle. Each
     axle skids sideways at its own speed, ``v +/- r L/2``, and carries its share of the load,
     ``0.5 -/+ clip(kappa (F_L + F_R), -0.5, 0.5)``, where ``F_L + F_R`` is the model's own
     traction (fitted: ``F_a``, ``eps_l``, ``kappa``). Without the load transfer
     (``kappa = 0``) the per-axle friction alone barely helps (README); the clip matters too:
     with ``kappa`` bounded so that the shares never reach it, held-out yaw is 0.131 on the
     random steps (scratch fits).
   - *axle + ellipse*: also the friction ellipse. Traction uses up the contacts' friction, so
     the lateral friction and the turning resistance (``d_r r + M_r tanh(r / eps_r)``) are
     scaled by ``1 - c X^2``, ``X = (F_L + F_R) / (2 F_max)`` the share of the traction limit in
     use (fitted: ``c`` in [0, 1] as well). Found by a helper session; a square-root ellipse
     fits the same, and scaling only the lateral friction does nothing (``c`` goes to 0 in its
     scratch fit).
   - *ellipse, wide*: axle + ellipse with the axles' friction smoothed over at least 0.48 m/s of
     skid speed (section 3 says why that width).
3. **GENISA.** Issue 4's round trip on each fitted variant and on the shipped model (what
   ``tests/test_genisa.py`` runs on the shipped model): mean Newton corrections a step, against
   issue 4's "at most 2"; the fitted axle + ellipse model with its axles' friction smoothed 3, 6
   and 12 times wider, not refitted; and the same inputs held for 2, 5 and 10 steps instead of
   white.

Deterministic; about 11 minutes (recording the manoeuvres as ``mujoco-rover calibrate`` does,
three fits of 20 to 50 Levenberg-Marquardt iterations on arrays of windows, then the round
trips).
"""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np
from mujoco import minimize

from analytic_model import (GenisaOptions, MeanAcceleration, RoverParams, calibration, f, invert,
                            simulate)
from mujoco_rover import calibrate
from mujoco_rover.plant import WHEEL_JOINTS, MujocoPlant, load_model

DT = calibrate.CONTROL_DT
WINDOW = int(round(calibrate.WINDOW_S / DT))

# The variants' parameters beyond RoverParams: (start, lower, upper). Start values are the optima
# this script converged to, rounded (a scratch fit of the axle variant from 30 N, 0.05 m/s and
# the shipped values reached the same optimum).
EXTRA = {"axle_friction_n": (35.0, 0.0, 1000.0), "axle_smoothing_mps": (0.08, 0.01, 1.0),
         "load_transfer_per_n": (0.008, 0.0, 0.02), "ellipse": (0.0, 0.0, 1.0)}
# The calibration's table (its bounds, and its start values for the motor terms) without the
# lumped lateral friction, which the axles' replaces; the turning-resistance and track start values
# moved near each variant's optimum; and the variants' own parameters. The axle variant has no
# ellipse (``c`` held at 0).
AXLE = {**{n: b for n, b in calibrate.FITTED.items() if n != "lateral_friction_n"},
        "yaw_damping_nms_per_rad": (7.5, 0.0, 200.0), "yaw_friction_nm": (1.5, 0.0, 100.0),
        "sway_damping_ns_per_m": (0.0, 0.0, 5000.0),
        **{n: b for n, b in EXTRA.items() if n != "ellipse"}}
ELLIPSE = {**AXLE, "yaw_damping_nms_per_rad": (7.9, 0.0, 200.0),
           "yaw_friction_nm": (1.7, 0.0, 100.0), "track_multiplier": (0.74, 0.5, 5.0),
           "load_transfer_per_n": (0.0063, 0.0, 0.02), "ellipse": (0.74, 0.0, 1.0)}
# axle + ellipse with the axles' friction smoothed over at least 0.48 m/s of skid speed: the width
# at which the fitted axle + ellipse model, not refitted, first needs fewer than 2 GENISA
# corrections a step (section 3). Start values near this table's own optimum.
ELLIPSE_WIDE = {**ELLIPSE, "yaw_damping_nms_per_rad": (8.7, 0.0, 200.0),
                "yaw_friction_nm": (2.7, 0.0, 100.0), "track_multiplier": (0.78, 0.5, 5.0),
                "axle_friction_n": (74.0, 0.0, 1000.0), "axle_smoothing_mps": (0.48, 0.48, 1.0),
                "load_transfer_per_n": (0.02, 0.0, 0.02), "ellipse": (0.81, 0.0, 1.0)}


# ------------------------------------------------------------------------ 1. the contacts
def contact_loads() -> float:
    """Print the regression; return the rigid chassis' load transfer ``h / (L m g)`` [1/N]."""
    plant = MujocoPlant(DT)
    m, d = plant.model, plant.data
    wheels = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) for n in WHEEL_JOINTS]
    front = np.array([float(m.body_pos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n), 0]) > 0
                      for n in WHEEL_JOINTS])
    chassis = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "chassis")
    L = 2 * abs(float(m.body_pos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, WHEEL_JOINTS[0]), 0]))
    plant.reset()
    mujoco.mj_forward(m, d)
    h = float(d.subtree_com[chassis, 2])          # centre of mass height over the ground plane
    weight = float(m.body_subtreemass[chassis]) * -float(m.opt.gravity[2])
    force = np.zeros(6)
    rows = []
    for u in calibrate.excitation("steps", 101, 60.0):
        plant.step(u)
        Rb = d.xmat[chassis].reshape(3, 3)
        load = np.zeros(4)
        fx = 0.0
        for c in range(d.ncon):
            con = d.contact[c]
            g = con.geom1 if con.geom1 in wheels else con.geom2
            if g not in wheels:
                continue
            mujoco.mj_contactForce(m, d, c, force)
            fw = con.frame.reshape(3, 3).T @ force[:3]          # world frame, on geom2
            if con.geom2 != g:
                fw = -fw                                        # the force on the wheel
            fb = Rb.T @ fw
            load[wheels.index(g)] += fb[2]
            fx += fb[0]
        rows.append((fx, load[front].sum() - load[~front].sum(),
                     int((load <= 0.0).sum())))
    R = np.array(rows)
    slope, icpt = np.polyfit(R[:, 0], R[:, 1], 1)
    pred = slope * R[:, 0] + icpt
    r2 = 1 - np.var(R[:, 1] - pred) / np.var(R[:, 1])
    print(f"contact loads, held-out random steps (60 s, sampled once a tick): front - rear load "
          f"= {slope:.3f} x traction {icpt:+.1f} N (R^2 {r2:.2f}); rigid chassis: "
          f"-2 h / L = {-2 * h / L:.3f} (h {h:.3f} m, L {L:.3f} m); "
          f"a wheel without contact at {R[:, 2].mean() / 4:.1%} of the sampled instants")
    return h / (L * weight)


# ------------------------------------------------------------------------ 2. the model
def _variant_acceleration(k, ex, su, sv, sr, v_l, v_r):
    """The shipped body acceleration with the lumped lateral friction replaced by the axles',
    and the lateral friction and turning resistance scaled by the friction ellipse."""
    (kv, kd, _, kdh, cap, im, arm, d_u, d_r, _, _, _, c_v, _, x_u, f_u, _, f_r, ie_v,
     ie_r) = k
    f_a, ie_a, kap, c_e, hw, m, i_r = ex  # axle friction [N], 1/eps_l, kappa, c, L/2, mass, I_r
    back, turn = kd * su, kdh * sr
    fl = np.minimum(np.maximum(kv * v_l - back + turn, -cap), cap)
    fr = np.minimum(np.maximum(kv * v_r - back - turn, -cap), cap)
    traction = fl + fr
    shift = np.minimum(np.maximum(kap * traction, -0.5), 0.5)
    ellipse = 1.0 - c_e * (0.5 * traction / cap) ** 2
    front = ellipse * (0.5 - shift) * np.tanh((sv + hw * sr) * ie_a)
    rear = ellipse * (0.5 + shift) * np.tanh((sv - hw * sr) * ie_a)
    return (im * traction - d_u * su + x_u * sv * sr - f_u * np.tanh(su * ie_v),
            -su * sr - c_v * sv - f_a / m * (front + rear),
            arm * (fr - fl) - ellipse * (d_r * sr + f_r * np.tanh(sr * ie_r))
            - hw * f_a / i_r * (front - rear))


def _params(base: dict, theta, table: dict) -> tuple[RoverParams, tuple]:
    vals = {n: min(max(float(v), b[1]), b[2]) for (n, b), v in zip(table.items(), theta)}
    vals.setdefault("ellipse", 0.0)          # the only extra a table may leave out: no ellipse
    extra = [vals.pop(n) for n in EXTRA]
    p = RoverParams.from_dict({**base, **vals})
    f_a, eps_a, kap, c_e = extra
    return p, (f_a, 1.0 / eps_a, kap, c_e, 0.5 * p.wheelbase_m, p.mass_kg, p.yaw_inertia_eff_kgm2)


def _windows(mans):
    X0, U, Xt = [], [], []
    for man in mans:
        for k0 in range(0, len(man.u) - WINDOW + 1, WINDOW):
            X0.append(man.x[k0, :3])
            U.append(man.u[k0:k0 + WINDOW])
            Xt.append(man.x[k0 + 1:k0 + WINDOW + 1, :3])
    return np.array(X0), np.array(U), np.array(Xt)


def _simulate(p: RoverParams, ex: tuple, X0, U):
    """Open-loop RK4 of the variant, all windows at once: (windows, steps, 3)."""
    k = p.coefficients
    s = tuple(X0[:, i].copy() for i in range(3))
    out = np.empty(U.shape[:2] + (3,))
    h2, h6 = 0.5 * DT, DT / 6.0
    for j in range(U.shape[1]):
        vl, vr = U[:, j, 0], U[:, j, 1]
        a = _variant_acceleration(k, ex, *s, vl, vr)
        b = _variant_acceleration(k, ex, *(x + h2 * y for x, y in zip(s, a)), vl, vr)
        c = _variant_acceleration(k, ex, *(x + h2 * y for x, y in zip(s, b)), vl, vr)
        d = _variant_acceleration(k, ex, *(x + DT * y for x, y in zip(s, c)), vl, vr)
        s = tuple(x + h6 * (p1 + 2.0 * (p2 + p3) + p4) for x, p1, p2, p3, p4 in zip(s, a, b, c, d))
        out[:, j] = np.column_stack(s)
    return out


def fit_variant(base: dict, mans, table: dict) -> tuple[RoverParams, tuple, int]:
    train = [man for man in mans if man.role == "fit"]
    X0, U, Xt = _windows(train)
    sig = list(calibrate.FIT_SIGNALS)
    scale = np.concatenate([man.x[:, calibrate.FIT_SIGNALS] for man in train]).std(axis=0)
    target = Xt[..., sig]

    def residual(theta):
        theta = theta[:, None] if theta.ndim == 1 else theta
        cols = []
        for j in range(theta.shape[1]):
            p, ex = _params(base, theta[:, j], table)
            r = ((_simulate(p, ex, X0, U)[..., sig] - target) / scale).ravel()
            r /= math.sqrt(r.size)
            cols.append(r if np.isfinite(r).all() else np.full_like(r, 1e3))
        return np.column_stack(cols)

    x0 = np.array([v[0] for v in table.values()])
    lo = np.array([v[1] for v in table.values()])
    hi = np.array([v[2] for v in table.values()])
    theta, trace = minimize.least_squares(x0, residual, bounds=(lo, hi), max_iter=80,
                                          verbose=0, x_scale="jac")
    p, ex = _params(base, theta, table)
    return p, ex, len(trace)


def main() -> None:
    kappa_rigid = contact_loads()
    mans = calibrate.manoeuvres()
    base = {**calibrate.mjcf_params(load_model()), "lateral_friction_n": 0.0}
    shipped = calibration.default_params()
    fits = {}
    for name, table in (("axle", AXLE), ("axle + ellipse", ELLIPSE),
                        ("ellipse, wide", ELLIPSE_WIDE)):
        p, ex, iters = fit_variant(base, mans, table)
        fits[name] = (p, ex)
        print(f"\n{name}: fitted in {iters} iterations: axle friction {ex[0]:.1f} N, smoothing "
              f"{1 / ex[1]:.3f} m/s, load transfer {ex[2]:.4f} 1/N (rigid chassis h / (L m g) = "
              f"{kappa_rigid:.4f}), ellipse c {ex[3]:.3f}, yaw friction {p.yaw_friction_nm:.2f} "
              f"N m, yaw damping {p.yaw_damping_nms_per_rad:.2f} N m s, track x "
              f"{p.track_multiplier:.3f}, traction limit {p.traction_limit_n:.1f} N")
    print("\nopen-loop NRMSE over 10 s windows (u, r, and v, which the fit does not score)")
    print(f"{'manoeuvre':20s} {'role':9s} {'shipped u':>10s} {'r':>6s} {'v':>6s}"
          + "".join(f" {name[:14]:>16s} {'r':>6s} {'v':>6s}" for name in fits))
    n = calibrate.nrmse
    for man in mans:
        X0, U, Xt = _windows([man])
        Xt = Xt.reshape(-1, 3)
        Xs, Xt6 = calibrate.open_loop_prediction(shipped, man)
        assert np.array_equal(Xt, Xt6[:, :3])
        line = (f"{man.name:20s} {man.role:9s} {n(Xs[:, 0], Xt[:, 0]):10.3f} "
                f"{n(Xs[:, 2], Xt[:, 2]):6.3f} {n(Xs[:, 1], Xt[:, 1]):6.3f}")
        for p, ex in fits.values():
            Xv = _simulate(p, ex, X0, U).reshape(-1, 3)
            line += (f" {n(Xv[:, 0], Xt[:, 0]):16.3f} {n(Xv[:, 2], Xt[:, 2]):6.3f} "
                     f"{n(Xv[:, 1], Xt[:, 1]):6.3f}")
        print(line)
    genisa_round_trips(shipped, fits)


# ------------------------------------------------------------------------ 3. GENISA on the variants
def _variant_f(x, u, model):
    """A variant as GENISA's generic ``f(x, u, p)``: its body acceleration and the planar
    kinematics ``eta_dot = J(eta) nu``, on floats."""
    k, ex = model
    a = _variant_acceleration(k, ex, x[0], x[1], x[2], u[0], u[1])
    c, s = math.cos(x[5]), math.sin(x[5])
    return [float(a[0]), float(a[1]), float(a[2]), c * x[0] - s * x[1], s * x[0] + c * x[1], x[2]]


def round_trip(f, p, seed: int, hold: int = 1, probe: bool = False) -> tuple:
    """Issue 4's round trip, as ``tests/test_genisa.py`` runs it on the shipped model: the model
    without its traction limit, seeded uniform voltages within +-12 V (white: a new pair every
    step; ``hold`` > 1 keeps each pair that many steps), inverted from the model's own step-mean
    accelerations with the derivative warm start (its mean along the path the targets imply,
    :class:`analytic_model.genisa.GenisaOptions`) and a fresh finite-difference Jacobian per
    correction. Returns (mean corrections, steps not converged, max |u_hat - u| [V],
    histogram of corrections) and, with ``probe``, two more inversions' medians: the warm start's
    voltage error [V] and the error after exactly one correction [m/s^2 or rad/s^2], against the
    tolerance 1e-8."""
    rng = np.random.default_rng(seed)
    U = np.repeat(rng.uniform(-12.0, 12.0, (1000 // hold + 1, 2)), hold, axis=0)[:1000]
    X = simulate(f, np.zeros(6), U, DT, p)
    targets = MeanAcceleration().targets_from_states(X, DT)
    options = GenisaOptions(warm_start="derivative", jacobian="fd", u_min=-12.0, u_max=12.0)
    res = invert(f, p, targets, DT, states=X[:-1], warn=False, options=options)
    out = (res.mean_iterations, res.nonconverged_steps, float(np.abs(res.u_hat - U).max()),
           np.bincount(res.iterations))
    if not probe:
        return out
    # the warm start alone (a tolerance every guess meets), and exactly one correction from it
    guess = invert(f, p, targets, DT, states=X[:-1], warn=False,
                   options=dataclasses.replace(options, tol=1e300))
    one = invert(f, p, targets, DT, states=X[:-1], warn=False,
                 options=dataclasses.replace(options, max_iter=1, tol=1e-300))
    return out + (float(np.median(np.abs(guess.u_hat - U).max(axis=1))),
                  float(np.median(one.error)))


def genisa_round_trips(shipped: RoverParams, fits: dict) -> None:
    """Issue 4 asks for at most 2 corrections a step on this round trip. Without the traction
    limit the ellipse is off too (``X = (F_L + F_R) / (2 F_max)`` is 0), so what the variants
    add here is the axles' friction and the load shares."""
    unlimited = {"shipped": (f, dataclasses.replace(shipped, traction_limit_n=math.inf))}
    for name, (p, ex) in fits.items():
        p = dataclasses.replace(p, traction_limit_n=math.inf)
        unlimited[name] = (_variant_f, (p.coefficients, ex))
    p, ex = fits["axle + ellipse"]
    p = dataclasses.replace(p, traction_limit_n=math.inf)
    for mult in (3, 6, 12):
        wide = (ex[0], ex[1] / mult) + ex[2:]
        unlimited[f"axle + ellipse, smoothing x {mult} (not refitted)"] = (
            _variant_f, (p.coefficients, wide))
    print("\nGENISA, issue 4's round trip (no traction limit, white +-12 V, 1000 steps): mean "
          "corrections a step, seeds 0 / 1 / 2; steps not converged; max |u_hat - u|; "
          "histogram of corrections (seed 0); seed 0's medians of the warm start's voltage "
          "error and of the error after one correction (the tolerance is 1e-8)")
    for name, (fun, p) in unlimited.items():
        runs = [round_trip(fun, p, seed, probe=seed == 0) for seed in (0, 1, 2)]
        print(f"  {name:48s} " + " / ".join(f"{r[0]:.3f}" for r in runs)
              + f"; {sum(r[1] for r in runs)}; {max(r[2] for r in runs):.1e}; {runs[0][3].tolist()}"
              f"; {runs[0][4] * 1e3:.1f} mV, {runs[0][5]:.1e}")
    print("\nthe same with each voltage pair held for several steps (seeds 0 / 1 / 2)")
    for name in ("shipped", "axle + ellipse"):
        fun, p = unlimited[name]
        for hold in (2, 5, 10):
            runs = [round_trip(fun, p, seed, hold) for seed in (0, 1, 2)]
            print(f"  {name:16s} held {hold:2d} steps: " + " / ".join(f"{r[0]:.3f}" for r in runs)
                  + f"; not converged {sum(r[1] for r in runs)}")


if __name__ == "__main__":
    main()
