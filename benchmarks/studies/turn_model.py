"""Prototype of a model that holds in turns (issue 33, step 4): fit on the designed set.

    python benchmarks/studies/turn_model.py --cache FILE.npz --out-dir DIR [--max-iter N]
        [--only VARIANT,VARIANT] [--ru-scale V] [--suffix=TEXT]

Reads the recordings of ``envelope_set.py --cache`` (the designed calibration set, calibration
seeds), and fits, as ``mujoco-rover calibrate`` fits (``mujoco_rover.calibrate``: its
``FITTED`` parameters, bounds and criterion, the open-loop error of surge speed and yaw rate over
10 s windows restarted from MuJoCo's state, each signal divided by its standard deviation), two
variants from the shipped calibration:

* ``refit``: the shipped model's structure, refitted on the designed set (what the data alone
  buys);
* ``spin``: the same plus the extra turning resistance of a turn on the spot, falling with the
  turn radius, ``(M_r + M_s q) tanh(r / eps_r)``, ``q = r^2 / (r^2 + (u / R_0)^2 + eps_r^2)``
  (``RoverParams.yaw_friction_spin_nm`` M_s, ``turn_radius_scale_m`` R_0;
  ``analytic_model/dynamics.py``), the term ``benchmarks/studies/turn_diagnosis.py`` points to;
* ``joint`` and ``joint-spin``: the two, fitted on a joint criterion: the velocity errors
  plus the 1 s means of the input residual (the voltages minus the model's unlimited inverse of
  MuJoCo's differenced velocities, GENISA's first guess), what the detector judges;
* ``refit-kinematic``, ``joint-kinematic``: the shipped structure with the track that sets the
  sides' ground speeds (the back-EMF's arm) apart from the moment arm
  (``RoverParams.kinematic_track_ratio``, an instantaneous-centre-of-rotation coefficient),
  on either criterion.

* ``linear-spin``: the shipped model plus only the ``spin`` term, its ``M_s`` fitted by linear
  least squares on the 1 s means of the differential input residual (closed-form unlimited
  inverse of MuJoCo's differenced velocities; the residual moves by the term over ``volt_yaw``,
  ``mujoco_rover.calibrate.fit_turn_resistance``), ``R_0`` the best of a grid; seconds of CPU, no open-loop refit.

The windows run vectorised, all at once, through ``body_acceleration`` with array functions.
Writes ``DIR/<variant>.json`` (calibration documents: the shipped one with
the ``params`` replaced), which ``benchmarks/tools/turn_mismatch.py --params`` measures on the
held-out families. A study: nothing in it is shipped. A few minutes of CPU.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from analytic_model import calibration
from analytic_model.dynamics import array_clip, body_acceleration, unlimited_inverse
from analytic_model.signals import trailing_mean
from analytic_model.params import RoverParams
from mujoco_rover.calibrate import FIT_SIGNALS, FITTED

WINDOW_S = 10.0
SPIN = {"yaw_friction_spin_nm": (0.5, 0.0, 20.0),
        "turn_radius_scale_m": (1.5, 0.2, 10.0)}
KINEMATIC = {"kinematic_track_ratio": (1.0, 0.3, 5.0)}


def windows(cache: str):
    """``(x0 (nw, 3), U (n, nw, 2), X_true (n, nw, 3), dt)``: every whole 10 s window."""
    z = np.load(cache)
    dt = float(z["dt"])
    n = int(round(WINDOW_S / dt))
    x0, us, xs = [], [], []
    for i in range(len(z["labels"])):
        X, U = z[f"x_{i}"], z[f"u_{i}"]
        for k0 in range(0, len(U) - n + 1, n):
            x0.append(X[k0, :3])
            us.append(U[k0:k0 + n])
            xs.append(X[k0 + 1:k0 + n + 1, :3])
    return (np.array(x0), np.stack(us, axis=1), np.stack(xs, axis=1), dt)


def routes_of(cache: str):
    """``[(X (N+1, 6), U (N, 2))]`` per route, and ``dt``."""
    z = np.load(cache)
    return [(z[f"x_{i}"], z[f"u_{i}"]) for i in range(len(z["labels"]))], float(z["dt"])


#: Scale of the input-residual block of the joint criterion [V]: the 1 s means of r_u are a
#: few tenths of a volt in turns, so at 1 V the block weighs about what the velocity block
#: (normalised errors of about 0.1) weighs.
RU_SCALE_V = 1.0
WINDOW_TICKS = 100     # the detector's 1 s trailing mean at 100 Hz


def input_residual_means(p: RoverParams, routes, dt):
    """The 1 s means of ``V - V_hat`` per side, ``V_hat`` the model's unlimited inverse of
    MuJoCo's differenced velocities (GENISA's first guess; the traction limit left out), over
    every route: (M, 2)."""
    k = p.coefficients
    out = []
    for X, U in routes:
        tu, tr = np.diff(X[:, 0]) / dt, np.diff(X[:, 2]) / dt
        vl, vr = unlimited_inverse(X[:-1, 0], X[:-1, 1], X[:-1, 2], tu, tr, dt, k, np.tanh)
        out.append(np.column_stack([trailing_mean(U[:, 0] - vl, WINDOW_TICKS),
                                    trailing_mean(U[:, 1] - vr, WINDOW_TICKS)])[WINDOW_TICKS:])
    return np.concatenate(out)


def predict(p: RoverParams, x0, U, dt):
    """Open-loop RK4 from every window start at once: ``(n, nw, 3)``."""
    k = p.coefficients
    h2 = 0.5 * dt
    su, sv, sr = x0[:, 0].copy(), x0[:, 1].copy(), x0[:, 2].copy()
    out = np.empty((U.shape[0],) + x0.shape)

    def acc(a, b, c, vl, vr):
        return body_acceleration(a, b, c, vl, vr, k, np.tanh, array_clip)

    for j in range(U.shape[0]):
        vl, vr = U[j, :, 0], U[j, :, 1]
        a = acc(su, sv, sr, vl, vr)
        b = acc(su + h2 * a[0], sv + h2 * a[1], sr + h2 * a[2], vl, vr)
        c = acc(su + h2 * b[0], sv + h2 * b[1], sr + h2 * b[2], vl, vr)
        d = acc(su + dt * c[0], sv + dt * c[1], sr + dt * c[2], vl, vr)
        su = su + dt / 6.0 * (a[0] + 2.0 * (b[0] + c[0]) + d[0])
        sv = sv + dt / 6.0 * (a[1] + 2.0 * (b[1] + c[1]) + d[1])
        sr = sr + dt / 6.0 * (a[2] + 2.0 * (b[2] + c[2]) + d[2])
        out[j, :, 0], out[j, :, 1], out[j, :, 2] = su, sv, sr
    return out


def nrmse(p, data) -> tuple[float, float]:
    x0, U, X, dt = data
    P = predict(p, x0, U, dt)
    return tuple(float(np.sqrt(np.mean((P[..., i] - X[..., i]) ** 2)) / X[..., i].std())
                 for i in (0, 2))


def fit(base: dict, names: dict, data, max_iter: int, routes=None, ru_scale=RU_SCALE_V):
    from mujoco import minimize
    x0_, U, X, dt = data
    sig = [0, 2] if FIT_SIGNALS == (0, 2) else list(FIT_SIGNALS)
    scale = X[..., sig].reshape(-1, len(sig)).std(axis=0)

    def params(theta):
        vals = (min(max(float(v), b[1]), b[2]) for v, b in zip(theta, names.values()))
        return RoverParams.from_dict({**base, **dict(zip(names, vals))})

    def one(theta):
        P = predict(params(theta), x0_, U, dt)
        r = ((P[..., sig] - X[..., sig]) / scale).ravel() / math.sqrt(P[..., sig].size)
        if routes is not None:     # the joint criterion: also the input residuals' 1 s means
            ru = input_residual_means(params(theta), routes, dt).ravel() / ru_scale
            r = np.concatenate([r, ru / math.sqrt(ru.size)])
        return r if np.isfinite(r).all() else np.full_like(r, 1e3)

    def residual(theta):
        theta = np.atleast_2d(theta.T).T if theta.ndim == 1 else theta
        return np.column_stack([one(theta[:, j]) for j in range(theta.shape[1])])

    start = np.array([base.get(n, v[0]) for n, v in names.items()])
    lo = np.array([v[1] for v in names.values()])
    hi = np.array([v[2] for v in names.values()])
    start = np.clip(start, lo, hi)
    theta, trace = minimize.least_squares(start, residual, bounds=(lo, hi), max_iter=max_iter,
                                          verbose=0, x_scale="jac")
    return params(theta), len(trace)


def fit_spin_linear(p: RoverParams, routes, dt):
    """:func:`mujoco_rover.calibrate.fit_turn_resistance` on the cached designed set."""
    from mujoco_rover.calibrate import fit_turn_resistance
    return fit_turn_resistance(p, [(X, U, dt) for X, U in routes])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cache", required=True)
    ap.add_argument("--out-dir", required=True)
    ap.add_argument("--max-iter", type=int, default=40)
    ap.add_argument("--only", help="comma-separated variants (default: all)")
    ap.add_argument("--ru-scale", type=float, default=RU_SCALE_V,
                    help="V: scale of the input-residual block of the joint criterion")
    ap.add_argument("--suffix", default="", help="appended to each variant's file name")
    args = ap.parse_args(argv)
    data = windows(args.cache)
    print(f"{data[1].shape[1]} windows of {WINDOW_S:g} s")
    doc = calibration.load_document()
    shipped = calibration.default_params()
    u, r = nrmse(shipped, data)
    print(f"shipped: NRMSE on the designed set u {u:.3f}, r {r:.3f}")
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    base = shipped.to_dict()
    routes, dt = routes_of(args.cache)

    def ru_rms(p):
        return float(np.sqrt(np.mean(input_residual_means(p, routes, dt) ** 2)))

    print(f"shipped: RMS of the 1 s mean of the input residual (unlimited inverse) "
          f"{ru_rms(shipped):.3f} V")
    variants = [("refit", dict(FITTED), None), ("spin", {**FITTED, **SPIN}, None),
                ("joint", dict(FITTED), routes), ("joint-spin", {**FITTED, **SPIN}, routes),
                ("joint-spin-kinematic", {**FITTED, **SPIN, **KINEMATIC}, routes),
                ("refit-kinematic", {**FITTED, **KINEMATIC}, None),
                ("joint-kinematic", {**FITTED, **KINEMATIC}, routes)]
    if not args.only or "linear-spin" in args.only.split(","):
        t0 = time.process_time()
        p, rms = fit_spin_linear(shipped, routes, dt)
        u, r = nrmse(p, data)
        print(f"linear-spin: {time.process_time() - t0:.1f} s CPU; M_s {p.yaw_friction_spin_nm:.4g}"
              f" N m, R_0 {p.turn_radius_scale_m:g} m; differential r_u RMS {rms:.3f} V; NRMSE u "
              f"{u:.3f}, r {r:.3f}; 1 s mean r_u RMS {ru_rms(p):.3f} V")
        (out / f"linear-spin{args.suffix}.json").write_text(
            json.dumps({**doc, "params": p.to_dict()}, indent=1))
    for label, names, joint in variants:
        if args.only and label not in args.only.split(","):
            continue
        t0 = time.process_time()
        p, iters = fit(base, names, data, args.max_iter, joint, args.ru_scale)
        u, r = nrmse(p, data)
        print(f"{label}: {iters} iterations, {time.process_time() - t0:.0f} s CPU; NRMSE u "
              f"{u:.3f}, r {r:.3f}; 1 s mean r_u RMS {ru_rms(p):.3f} V; "
              + ", ".join(f"{n} {getattr(p, n):.4g}" for n in names))
        (out / f"{label}{args.suffix}.json").write_text(json.dumps({**doc, "params": p.to_dict()}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
