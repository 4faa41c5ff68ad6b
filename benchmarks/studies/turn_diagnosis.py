"""Where the model's mismatch in turns is (issue 33): static, transient, or GENISA's.

    python benchmarks/studies/turn_diagnosis.py [--cache FILE.npz] [--params FILE]

Drives (once; ``--cache`` keeps the recordings) the designed calibration set (bundled campaign
``envelope-calibration``: calibration seeds 1001-1003) and the held-out families of
``benchmarks/tools/turn_mismatch.py`` (six families, validation seeds 3001-3004), fault-free,
ideal sensors, MuJoCo plant, and computes the onboard residuals with the shipped model
(``--params``: another calibration JSON) through :func:`analytic_model.batch.fdi_columns`.
Then, for the in-turn ticks (``|r| >= 0.4`` rad/s, 1 s trailing means, as turn_mismatch.py),
three questions:

1. **Static**: how much of the in-turn variance of the 1 s mean of ``r_u.left``, ``r_u.right``,
   ``r_y.r``, ``r_y.v`` is a smooth low-order function of the operating point (1 s means of
   ``u``, ``r``, ``a`` and the curvature)? A ridge-regularised polynomial (degree 3 in ``u``,
   ``r``, ``a`` plus ``|r|`` and a bounded curvature, :func:`basis`) is fitted on the designed
   set and scored on the held-out families: the in-turn std of the residual before and after
   subtracting it. A second basis adds the 1 s change of the yaw rate and its previous-second
   mean (history: the transient) to say how much more a dynamic term could buy.
2. **Transient / spin**: the same per family (the spin family separately), and the share of the
   in-turn variance that sits in ticks whose yaw rate changed by more than 0.5 rad/s over the
   trailing second (drive-off while still turning, spin-up).
3. **GENISA's share**: ``r_u`` from GENISA (traction limit, saturation and stiction sets,
   mean-acceleration targets) against ``V - V_hat`` with ``V_hat`` the model's closed-form
   unlimited inverse (:func:`analytic_model.dynamics.unlimited_inverse`) of MuJoCo's true
   differenced velocities: the in-turn std of both 1 s means.
4. **Which physical term**: the closed-form input residual is linear in any term added to the
   model's surge or yaw acceleration (``V_hat`` moves by the term over ``volt_surge`` or
   ``volt_yaw``), so each candidate term's coefficient is a linear least-squares fit of the
   1 s means on the designed set; scored as the in-turn std per side on the held-out families,
   without and with the spin-bearing families (``spin``, ``mixed``). Yaw candidates: a larger
   constant turning resistance ``tanh(r / eps_r)``; one falling with the turn radius
   ``R = |u / r|``, ``tanh(r / eps_r) / (1 + (R / R_0)^2)`` (smooth:
   ``r^2 / (r^2 + (u / R_0)^2 + eps_r^2)``) or Yu et al.'s ``1 / (1 + R / R_0)``; lateral
   friction per axle (the load_transfer study's). Surge: a turning drag ``u r^2`` and ``v r``.
   Then two traction-factor hypotheses per side (a changed ``gamma_s`` moves ``V_s`` by the
   side force the model needs times the change, over ``gamma k_v``): ``gamma`` falling with
   the wheels' lateral skid, and moved between the sides by the lateral load transfer.
5. **The sway channel**: MuJoCo's differenced sway velocity minus the model's sway acceleration
   at MuJoCo's own states, 1 s means, fitted on the designed set by each candidate (the lateral
   acceleration ``u r``, ``u r |u r|``, the sway ``v``, lateral friction per axle), scored as
   the held-out in-turn std without the spin families.

A study: nothing in it is shipped. About 1 minute of CPU (46 s of it driving the 39 routes;
10 s with the recordings cached).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from analytic_model import batch, calibration
from analytic_model.dynamics import unlimited_inverse
from analytic_model.envelope import features
from analytic_model.signals import trailing_mean

WINDOW = 100                # the detector's 1 s trailing mean at 100 Hz
SKIP_S = 5.0                # the start transient, as turn_mismatch.py
TURN = 0.4                  # rad/s: the "in turns"
FAMILIES = ("zigzag-tight", "uturn", "slalom", "spin", "sprint", "mixed")
SEEDS = (3001, 3002, 3003, 3004)
RESID = ("r_u.left", "r_u.right", "r_y.v", "r_y.r")


def record(cache: Path | None):
    """``[(role, label, dict of arrays)]`` for the designed set and the held-out runs."""
    if cache is not None and cache.is_file():
        z = np.load(cache, allow_pickle=False)
        out = []
        for i, (role, label) in enumerate(z["labels"]):
            out.append((str(role), str(label), {k.split(":", 1)[1]: z[k] for k in z.files
                                                 if k.startswith(f"{i}:")}))
        return out
    from mujoco_rover import runner
    from mujoco_rover.campaign import spec as spec_mod
    from mujoco_rover.scenario import Pattern, Scenario

    def route_scenario(family, seed, duration_s):     # as benchmarks/tools/turn_mismatch.py
        return Scenario(name=f"{family}-{seed}", duration_s=duration_s,
                        pattern=Pattern(family, (("seed", seed),)))
    todo = []
    c = spec_mod.resolve("envelope-calibration")
    for run in c.runs:
        todo.append(("calibration", run.scenario, spec_mod.scenario_for(c, run)))
    for fam in FAMILIES:
        for seed in SEEDS:
            todo.append(("validation", f"{fam}-{seed}", route_scenario(fam, seed, 150.0)))
    out = []
    for role, label, s in todo:
        r = runner.run(s, onboard=False)
        stop = float(np.nanmax(r.reached_s)) if np.isfinite(r.reached_s).any() else r.t[-1]
        out.append((role, label, {"t": r.t, "x": r.x, "y": r.y, "u": r.u,
                                  "ctrl": np.asarray(r.ctrl_range, dtype=float),
                                  "stop": np.array(stop), "dt": np.array(s.control_period_s)}))
    if cache is not None:
        arrays = {f"{i}:{k}": v for i, (_, _, d) in enumerate(out) for k, v in d.items()}
        np.savez(cache, labels=np.array([(r, lbl) for r, lbl, _ in out]), **arrays)
    return out


def ticks(recs, params):
    """Per run, the judged ticks' 1 s means: features, residuals and the closed-form ``r_u``."""
    k = params.coefficients
    rows = []
    for role, label, d in recs:
        dt = float(d["dt"])
        cols, _ = batch.fdi_columns(params, dt, d["y"], d["u"], u_limits=tuple(d["ctrl"]))
        f = features(d["x"], dt, WINDOW * dt)
        X, U = d["x"], d["u"]
        tu, tr = np.diff(X[:, 0]) / dt, np.diff(X[:, 2]) / dt
        vl, vr = unlimited_inverse(X[:-1, 0], X[:-1, 1], X[:-1, 2], tu, tr, dt, k, np.tanh)
        ci_l = np.append(vl - U[:-1, 0], np.nan)      # the sign of r_u: estimate - command
        ci_r = np.append(vr - U[:-1, 1], np.nan)
        m = {n: trailing_mean(np.asarray(cols[n], dtype=float), WINDOW) for n in RESID}
        m["ci.left"], m["ci.right"] = trailing_mean(ci_l, WINDOW), trailing_mean(ci_r, WINDOW)
        lag = np.maximum(np.arange(len(X)) - WINDOW, 0)
        m["dr"] = f["r"] - f["r"][lag]          # the change of the 1 s mean yaw rate over 1 s
        m["r_prev"] = f["r"][lag]
        m["sat"] = np.asarray(cols["genisa.saturated"], dtype=float)
        for n in ("u", "r", "a", "kappa"):
            m[n] = f[n]
        judged = (d["t"] >= SKIP_S) & (d["t"] <= float(d["stop"])) & f["full"]
        for n in RESID + ("ci.left", "ci.right"):
            judged &= np.isfinite(m[n])
        rows.append((role, label, {n: v[judged] for n, v in m.items()}))
    return rows


def basis(m, dynamic=False):
    """Smooth low-order functions of the operating point (and, ``dynamic``, of its history)."""
    u, r, a = m["u"], m["r"], m["a"]
    kap = np.tanh(m["kappa"] / 5.0)            # bounded curvature (spins: |kappa| up to ~50)
    cols = [np.ones_like(u), u, r, a, np.abs(r), kap, np.abs(kap)]
    base = [u, r, a, np.abs(r)]
    for i in range(len(base)):
        for j in range(i, len(base)):
            cols.append(base[i] * base[j])
    cols += [u ** 3, r ** 3, a ** 3, u * u * r, u * r * r, kap * u, kap * np.abs(r)]
    if dynamic:
        dr, rp = m["dr"], m["r_prev"]
        cols += [dr, rp, dr * u, dr * np.abs(r), dr * r, rp * np.abs(rp), dr ** 3,
                 np.abs(dr), np.abs(dr) * r]
    return np.column_stack(cols)


def fit_ridge(A, y, lam=1e-3):
    s = A.std(axis=0)
    s[s == 0] = 1.0
    An = A / s
    w = np.linalg.solve(An.T @ An + lam * len(y) * np.eye(A.shape[1]), An.T @ y)
    return w / s


def pool(rows, role, sel=None):
    picked = [m for r, lbl, m in rows if r == role and (sel is None or sel(lbl))]
    return {n: np.concatenate([m[n] for m in picked]) for n in picked[0]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cache", type=Path, help="save / read the recordings (.npz)")
    ap.add_argument("--params", help="calibration JSON of the model (default: shipped)")
    args = ap.parse_args(argv)
    t0 = time.process_time()
    recs = record(args.cache)
    print(f"{len(recs)} runs recorded ({time.process_time() - t0:.0f} s CPU)")
    params = calibration.load_params(args.params) if args.params else calibration.default_params()
    rows = ticks(recs, params)
    cal, val = pool(rows, "calibration"), pool(rows, "validation")
    turn_c, turn_v = np.abs(cal["r"]) >= TURN, np.abs(val["r"]) >= TURN
    print(f"{time.process_time() - t0:.0f} s CPU; designed set {len(cal['u'])} ticks "
          f"({turn_c.mean():.1%} in turns), held out {len(val['u'])} ({turn_v.mean():.1%})")

    print("\n1. static (and dynamic) functions of the operating point, fitted on the designed "
          "set (all its ticks), in-turn std on the held-out families:")
    print(f"{'residual':<10}{'as is':>9}{'- static':>10}{'- dynamic':>11}{'fit on turns':>14}"
          f"{'in-sample turns':>17}")
    for n in RESID:
        line = f"{n:<10}{val[n][turn_v].std():>9.4f}"
        for dyn in (False, True):
            w = fit_ridge(basis(cal, dyn), cal[n])
            line += f"{(val[n] - basis(val, dyn) @ w)[turn_v].std():>10.4f} "
        w = fit_ridge(basis(cal, True)[turn_c], cal[n][turn_c])
        line += f"{(val[n] - basis(val, True) @ w)[turn_v].std():>13.4f}"
        wv = fit_ridge(basis(val, True)[turn_v], val[n][turn_v])     # the best any such could do
        line += f"{(val[n] - basis(val, True) @ wv)[turn_v].std():>17.4f}"
        print(line)

    print("\n2. per family, in-turn std held out: as is / minus the static fit (designed set)")
    ws = {n: fit_ridge(basis(cal), cal[n]) for n in RESID}
    for fam in FAMILIES:
        v = pool(rows, "validation", lambda lbl, f=fam: lbl.rsplit("-", 1)[0] == f)
        t = np.abs(v["r"]) >= TURN
        if not t.any():
            continue
        cells = "  ".join(f"{n} {v[n][t].std():.3f}/{(v[n] - basis(v) @ ws[n])[t].std():.3f}"
                          for n in RESID)
        print(f"{fam:<13}{t.mean():>6.1%}  {cells}")
    fast = turn_v & (np.abs(val["dr"]) > 0.5)
    print(f"held-out in-turn ticks whose 1 s mean yaw rate changed by > 0.5 rad/s over the last "
          f"second: {fast.sum() / turn_v.sum():.1%} of them; their share of the in-turn sum of "
          "squares (about the in-turn mean): " + ", ".join(
              f"{n} {np.sum((val[n][fast] - val[n][turn_v].mean()) ** 2) / np.sum((val[n][turn_v] - val[n][turn_v].mean()) ** 2):.1%}"
              for n in RESID))
    steady = turn_v & ~fast
    print("in-turn std on the steady in-turn ticks only (|dr| <= 0.5): " + ", ".join(
        f"{n} {val[n][steady].std():.4f} (static fit removed {(val[n] - basis(val) @ ws[n])[steady].std():.4f})"
        for n in RESID))
    print(f"GENISA saturated steps in turns: {val['sat'][turn_v].mean():.1%} (steady "
          f"{val['sat'][steady].mean():.1%}, fast-changing {val['sat'][fast].mean():.1%})")

    print("\n3. r_u from GENISA against the closed-form unlimited inverse of MuJoCo's true "
          "accelerations, held-out in-turn std (and p99 |.|) of the 1 s mean:")
    for side in ("left", "right"):
        g, c = val[f"r_u.{side}"][turn_v], val[f"ci.{side}"][turn_v]
        print(f"  {side}: GENISA {g.std():.4f} (p99 {np.quantile(np.abs(g), 0.99):.3f}), "
              f"closed form {c.std():.4f} (p99 {np.quantile(np.abs(c), 0.99):.3f}), "
              f"their difference {(g - c).std():.4f}; on straights GENISA "
              f"{val[f'r_u.{side}'][np.abs(val['r']) < 0.1].std():.4f}")
    physical_terms(recs, params)
    sway_terms(recs, params)
    print(f"{time.process_time() - t0:.0f} s CPU")
    return 0


def _candidates(X, p):
    u, v, r = X[:, 0], X[:, 1], X[:, 2]
    e_r, e_v, half_l = p.friction_smoothing_radps, p.friction_smoothing_mps, 0.5 * p.wheelbase_m
    t = np.tanh(r / e_r)
    ra, ua = np.sqrt(r * r + e_r ** 2), np.sqrt(u * u + e_v ** 2)
    yaw = {"M_r tanh(r/eps)": t, "axle friction": np.tanh((v + r * half_l) / 0.1)
           - np.tanh((v - r * half_l) / 0.1), "Yu 1/(1+R/1m)": t * ra / (ra + ua)}
    for r0 in (0.5, 1.0, 2.0):
        yaw[f"1/(1+(R/{r0:g}m)^2)"] = t * r * r / (r * r + (u / r0) ** 2 + e_r ** 2)
    return yaw, {"u r^2": u * r * r, "v r": v * r}


def sway_terms(recs, p):
    """Section 5 (the module docstring)."""
    from analytic_model.dynamics import array_clip, body_acceleration
    k, half_l = p.coefficients, 0.5 * p.wheelbase_m
    data = {"calibration": [], "validation": []}
    for role, label, d in recs:
        dt, X, U = float(d["dt"]), d["x"][:-1], d["u"][:-1]
        u, v, r = X[:, 0], X[:, 1], X[:, 2]
        a = body_acceleration(u, v, r, U[:, 0], U[:, 1], k, np.tanh, array_clip)
        f = features(X, dt)
        j = (d["t"][:-1] >= SKIP_S) & (d["t"][:-1] <= float(d["stop"])) & f["full"]
        j &= (np.abs(f["r"]) >= TURN) if role == "validation" else True
        if role == "validation" and label.split("-")[0] in ("spin", "mixed"):
            continue
        cand = {"u r": u * r, "u r |u r|": u * r * np.abs(u * r), "v": v,
                "axle friction": np.tanh((v + r * half_l) / 0.1) + np.tanh((v - r * half_l) / 0.1)}
        m = {"res": trailing_mean(np.diff(d["x"][:, 1]) / dt - a[1], WINDOW)}
        m.update({n: trailing_mean(c, WINDOW) for n, c in cand.items()})
        data[role].append({n: x[j] for n, x in m.items()})
    cal, val = ({n: np.concatenate([m[n] for m in data[r]]) for n in data[r][0]}
                for r in ("calibration", "validation"))
    print(f"\n5. sway: MuJoCo's sway acceleration minus the model's at MuJoCo's states, 1 s mean, "
          f"held-out in-turn std without spins: {val['res'].std():.3f} m/s^2 as is")
    for names in (["u r"], ["u r |u r|"], ["v"], ["axle friction"], ["u r |u r|", "v"]):
        A = np.column_stack([cal[n] for n in names])
        w, *_ = np.linalg.lstsq(A, cal["res"], rcond=None)
        e = val["res"] - np.column_stack([val[n] for n in names]) @ w
        print(f"  + {' + '.join(names)}: {e.std():.3f} m/s^2 (coefficients "
              + ", ".join(f"{c:+.3f}" for c in w) + ")")


def physical_terms(recs, p):
    """Section 4 (the module docstring)."""
    k = p.coefficients
    data = {"calibration": [], "validation": []}
    for role, label, d in recs:
        dt, X, U = float(d["dt"]), d["x"][:-1], d["u"][:-1]
        tu, tr = np.diff(d["x"][:, 0]) / dt, np.diff(d["x"][:, 2]) / dt
        vl, vr = unlimited_inverse(X[:, 0], X[:, 1], X[:, 2], tu, tr, dt, k, np.tanh)
        f = features(X, dt)
        j = (d["t"][:-1] >= SKIP_S) & (d["t"][:-1] <= float(d["stop"])) & f["full"]
        yaw, surge = _candidates(X, p)
        # Two traction-factor hypotheses, per side: V_s = F_s / (gamma_s k_v) + k_d u_s / k_v
        # with F_s the side force the model needs (its closed-form inverse), so a gamma_s
        # changed by a share x moves V_s by about -x F_s / (gamma k_v): a linear basis.
        fl = k.side_volt * vl - k.side_speed * X[:, 0] + k.side_speed_arm * X[:, 2]
        fr = k.side_volt * vr - k.side_speed * X[:, 0] - k.side_speed_arm * X[:, 2]
        lat2 = X[:, 1] ** 2 + (X[:, 2] * 0.5 * p.wheelbase_m) ** 2   # wheels' lateral skid^2
        ay = X[:, 0] * X[:, 2]                                        # lateral acceleration
        sides = {"skid": (fl * lat2, fr * lat2),       # gamma / (1 + lat2 / s0^2), both sides
                 "load": (fl * ay, -fr * ay)}          # gamma (1 -/+ beta a_y): load transfer
        m = {"L": trailing_mean(vl - U[:, 0], WINDOW), "R": trailing_mean(vr - U[:, 1], WINDOW),
             "c": trailing_mean(vl + vr - U[:, 0] - U[:, 1], WINDOW),
             "d": trailing_mean(vr - vl - U[:, 1] + U[:, 0], WINDOW),
             "turn": np.abs(f["r"]) >= TURN, "spin": np.full(len(X), label.split("-")[0] in
                                                             ("spin", "mixed"))}
        for n, v in yaw.items():
            m["y:" + n] = trailing_mean(v, WINDOW) / k.volt_yaw
        for n, v in surge.items():
            m["s:" + n] = trailing_mean(v, WINDOW) / k.volt_surge
        for n, (bl, br) in sides.items():
            m["gL:" + n] = trailing_mean(bl, WINDOW) / k.side_volt
            m["gR:" + n] = trailing_mean(br, WINDOW) / k.side_volt
        data[role].append({n: v[j] for n, v in m.items()})
    cal, val = ({n: np.concatenate([m[n] for m in data[r]]) for n in data[r][0]}
                for r in ("calibration", "validation"))
    yaw_names = [n[2:] for n in cal if n.startswith("y:")]
    print("\n4. terms added to the model, fitted linearly on the designed set (closed-form r_u), "
          "held-out in-turn std per side, without / with the spin and mixed families:")

    def score(ynames, snames):
        c, d = val["c"].copy(), val["d"].copy()
        for block, names, tgt in (("y:", ynames, "d"), ("s:", snames, "c")):
            if names:
                A = np.column_stack([cal[block + n] for n in names])
                w, *_ = np.linalg.lstsq(A, -cal[tgt], rcond=None)
                corr = np.column_stack([val[block + n] for n in names]) @ w
                if tgt == "d":
                    d = d + corr
                else:
                    c = c + corr
        left, right = 0.5 * (c - d), 0.5 * (c + d)
        out = []
        for sel in (val["turn"] & ~val["spin"], val["turn"] & val["spin"]):
            out.append(f"{left[sel].std():.3f}/{right[sel].std():.3f}")
        return "   ".join(out)

    print(f"  {'the model as is':<28}{score([], [])}")
    for n in yaw_names:
        print(f"  yaw + {n:<22}{score([n], [])}")
    for n in ("u r^2", "v r"):
        print(f"  surge + {n:<20}{score([], [n])}")
    for ys, ss in ((["1/(1+(R/2m)^2)"], ["v r"]), (["1/(1+(R/2m)^2)"], ["u r^2", "v r"])):
        print(f"  yaw {ys[0]}, surge {' + '.join(ss)}: {score(ys, ss)}")
    ns, sp = val["turn"] & ~val["spin"], val["turn"] & val["spin"]
    for n, what in (("skid", "traction factor falling with the wheels' lateral skid"),
                    ("load", "traction factor moved between the sides by the lateral load")):
        a = np.concatenate([cal["gL:" + n], cal["gR:" + n]])
        y = np.concatenate([cal["L"], cal["R"]])
        c = -float(a @ y) / float(a @ a)
        left, right = val["L"] + c * val["gL:" + n], val["R"] + c * val["gR:" + n]
        print(f"  {what} (coefficient {c:+.3f}): {left[ns].std():.3f}/{right[ns].std():.3f}   "
              f"{left[sp].std():.3f}/{right[sp].std():.3f}")


if __name__ == "__main__":
    raise SystemExit(main())
