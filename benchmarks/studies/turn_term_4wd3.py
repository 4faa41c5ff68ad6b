"""Should the 4WD3's fit carry the turn on the spot's resistance (issue 33)?

    python benchmarks/studies/turn_term_4wd3.py [--json FILE] [--skip-families]

What it measures, all on the 4WD3 (``--rover 4wd3``), from the shipped 4WD3 fit
(``analytic_model/calibration-4wd3.json``, which carries no turn term):

1. The designed manoeuvre set (bundled campaign ``envelope-calibration`` driven by the 4WD3,
   ``calibrate.designed_set``, ideal sensors) and, on it, ``calibrate.fit_turn_resistance``'s
   criterion for every turn radius scale ``R_0`` of the calibration's grid
   (``calibrate.TURN_RADII_M``, 0.5-4 m) and of a wider one below it (0.1-0.4 m): the fitted
   ``M_s`` and the RMS of the 1 s mean differential input residual left, beside the RMS with no
   term. A minimum at the grid's edge is no identified radius (``calibrate`` then keeps the model
   without the term, ``turn_fit.identified``).
2. The open-loop 10 s and one-step NRMSE (``calibrate.fit_report``) on the calibration's
   held-out manoeuvres driven by the 4WD3 (the same as ``calibration-4wd3-report.json``'s),
   without the term and with the grid's best and the wide grid's best.
3. Unless ``--skip-families``: the in-turn (``|r| >= 0.4`` rad/s) and per-class spread of the
   residuals' 1 s means on the held-out route families (validation seeds 3001-3002, ideal
   sensors; ``benchmarks/tools/turn_mismatch.py``'s table) with and without the term.

Deterministic (seeded routes, MuJoCo, the fits are linear least squares).

What it showed (76 s of CPU, 45 s with --skip-families; docs/model.md, "The 4WD3's fit"):
the designed set drives the 4WD3 with a side at its 7 V limit on 27.1 % of the ticks (its
routes ask for 1.0-1.3 m/s, the rover's no-load speed is 1.27 m/s). On the whole set the term
buys 0.9 % of the criterion (1.165 V RMS without it; 1.156 V at the grid's best, R_0 = 0.5 m,
its lower edge, M_s 0.188 N m; 1.154 V at the wide grid's 0.2 m); on the 52.1 % of windows with
no side at the limit the least squares put M_s at its bound 0 for every R_0 (unbounded it is
negative, -0.02 to -0.33 N m: less resistance as the turn tightens, not the term's shape). Held
out, the grid's fit worsens the open-loop yaw NRMSE (turns on the spot 0.178 -> 0.619, random
steps 0.266 -> 0.440, lawnmower 0.235 -> 0.279), and on the route families the in-turn `r_y.r`
spread (std 0.198 -> 0.310 rad/s), the gentle turns' `r_u` (0.096 -> 0.122 V) and GENISA's
saturated steps in turns (10.9 -> 16.2 %). Decided: the 4WD3 carries the model without the
term (calibrate's rule, ``turn_fit.identified`` false, agrees with every measure here).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "benchmarks" / "tools"))

from analytic_model import calibration  # noqa: E402
from mujoco_rover import calibrate, runner  # noqa: E402
from mujoco_rover.rovers import ROVERS  # noqa: E402

WIDE_RADII_M = (0.1, 0.2, 0.3, 0.4)      # below the calibration grid's 0.5 m edge
FAMILY_SEEDS = (3001, 3002)              # validation seeds (routes.SEED_ROLES)


def held_out_manoeuvres(rover) -> list:
    """The calibration's held-out manoeuvres on ``rover`` (``calibrate.manoeuvres``' held-out
    ones, recorded the same way; the fit manoeuvres are not needed here)."""
    return [m for m in calibrate.manoeuvres(rover) if m.role == "held-out"]


def rms_without(p, recordings, window: int = 100) -> float:
    """The RMS of the 1 s mean differential input residual with no term (``M_s`` = 0): the
    quantity ``calibrate.fit_turn_resistance`` minimises, computed the same way."""
    from analytic_model.dynamics import unlimited_inverse
    from analytic_model.signals import trailing_mean
    k = p.coefficients
    d = []
    for X, U, dt in recordings:
        tu, tr = np.diff(X[:, 0]) / dt, np.diff(X[:, 2]) / dt
        vl, vr = unlimited_inverse(X[:-1, 0], X[:-1, 1], X[:-1, 2], tu, tr, dt, k, np.tanh)
        d.append(trailing_mean(vr - vl - U[:, 1] + U[:, 0], window)[window:])
    d = np.concatenate(d)
    return float(np.sqrt(np.mean(d * d)))


def fit_unsaturated(p, recordings, radii, limit_v: float, window: int = 100):
    """``calibrate.fit_turn_resistance``'s least squares on the 1 s windows whose every tick has
    both sides below the voltage limit (the unlimited inverse is the model's answer only
    there). Returns ``[(R_0, M_s, RMS left)]``, the RMS with no term and the share of windows
    kept."""
    from analytic_model.signals import trailing_mean
    k = p.coefficients
    d, states = calibrate.turn_differential(recordings, k, window)
    keep = []
    for _X, U, _dt in recordings:
        sat = np.any(np.abs(U) >= limit_v - 1e-6, axis=1).astype(float)
        keep.append(trailing_mean(sat, window)[window:] == 0.0)
    d, keep = np.concatenate(d), np.concatenate(keep)
    rows = []
    for r0 in radii:
        phi = calibrate.turn_regressor(states, r0, k, window)[keep]
        dk = d[keep]
        free = float(-(phi @ dk) / (phi @ phi))     # unbounded: the sign the data ask for
        c = max(0.0, free)
        rows.append((r0, c * p.yaw_inertia_eff_kgm2, float(np.sqrt(np.mean((dk + c * phi) ** 2))),
                     free * p.yaw_inertia_eff_kgm2))
    return rows, float(np.sqrt(np.mean(d[keep] ** 2))), float(keep.mean())


def grid(p, recordings, radii) -> list[dict]:
    rows = []
    for r0 in radii:
        q, rms = calibrate.fit_turn_resistance(p, recordings, radii=(r0,))
        rows.append({"R_0_m": r0, "M_s_nm": q.yaw_friction_spin_nm, "rms_v": rms})
    return rows


def family_runs() -> list:
    """The held-out route families on the 4WD3 (validation seeds, ideal sensors), simulated once
    (the plant alone: each model's residuals are computed from the recordings)."""
    import turn_mismatch as tm
    return [runner.run(tm.route_scenario(fam, seed, tm.DURATION_S).with_rover("4wd3"),
                       onboard=False)
            for fam in tm.DEFAULT_FAMILIES for seed in FAMILY_SEEDS]


def saturation_share(recordings, limit_v: float) -> float:
    """The share of the designed set's ticks with a side's applied voltage at the limit."""
    U = np.concatenate([U for _, U, _ in recordings])
    return float(np.mean(np.any(np.abs(U) >= limit_v - 1e-6, axis=1)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", help="write the measurements to this file")
    ap.add_argument("--skip-families", action="store_true",
                    help="leave out part 3 (the route families' residual spreads)")
    args = ap.parse_args(argv)
    t0 = time.process_time()
    p0 = calibration.load_params(ROVERS["4wd3"].calibration)
    if p0.yaw_friction_spin_nm:
        print("the shipped 4WD3 fit already carries the term; this study starts without it")
        p0 = dataclasses.replace(p0, yaw_friction_spin_nm=0.0)
    recordings = calibrate.designed_set("4wd3")
    print(f"designed set on the 4WD3: {len(recordings)} routes, "
          f"{sum(len(U) * dt for _, U, dt in recordings):.0f} s driven; "
          f"{time.process_time() - t0:.0f} s CPU")
    base = grid(p0, recordings, calibrate.TURN_RADII_M)
    wide = grid(p0, recordings, WIDE_RADII_M)
    out = {"grid": base, "wide": wide}
    rows, rms_u0, kept = fit_unsaturated(p0, recordings, WIDE_RADII_M + calibrate.TURN_RADII_M,
                                         ROVERS["4wd3"].voltage_limit_v)
    out["unsaturated"] = {"kept_share": kept, "rms_without_v": rms_u0,
                          "grid": [{"R_0_m": a, "M_s_nm": b, "rms_v": c, "M_s_unbounded_nm": e}
                                   for a, b, c, e in rows]}
    print(f"on the {100 * kept:.1f} % of 1 s windows with no side at the limit: RMS without the "
          f"term {rms_u0:.4f} V; " + ", ".join(
              f"R_0 {a:g} m: M_s {b:.4f} N m ({e:+.4f} unbounded), {c:.4f} V"
              for a, b, c, e in rows))
    best_u = min(rows, key=lambda row: (row[2], row[0]))
    q_unsat = dataclasses.replace(p0, yaw_friction_spin_nm=best_u[1],
                                  turn_radius_scale_m=best_u[0])
    q_grid, rms_grid = calibrate.fit_turn_resistance(p0, recordings)
    q_wide, rms_wide = calibrate.fit_turn_resistance(p0, recordings,
                                                     radii=WIDE_RADII_M + calibrate.TURN_RADII_M)
    zero = rms_without(p0, recordings)
    out["saturated_share"] = saturation_share(recordings, ROVERS["4wd3"].voltage_limit_v)
    print(f"ticks of the designed set with a side at the 4WD3's "
          f"{ROVERS['4wd3'].voltage_limit_v:g} V limit: {100 * out['saturated_share']:.1f} %")
    out["rms_without_v"] = zero
    print(f"RMS of the 1 s mean differential input residual without the term: {zero:.4f} V")
    print("R_0 (m)   M_s (N m)   RMS left (V)")
    for row in wide + base:
        print(f"{row['R_0_m']:7.2f}   {row['M_s_nm']:9.4f}   {row['rms_v']:.4f}")
    print(f"calibration grid's best: R_0 {q_grid.turn_radius_scale_m} m, M_s "
          f"{q_grid.yaw_friction_spin_nm:.4f} N m, RMS {rms_grid:.4f} V (identified: "
          f"{calibrate.TURN_RADII_M[0] < q_grid.turn_radius_scale_m < calibrate.TURN_RADII_M[-1]})")
    print(f"wide grid's best: R_0 {q_wide.turn_radius_scale_m} m, M_s "
          f"{q_wide.yaw_friction_spin_nm:.4f} N m, RMS {rms_wide:.4f} V")
    print(f"({time.process_time() - t0:.0f} s CPU)")
    mans = held_out_manoeuvres(ROVERS["4wd3"])
    fits = {"without": p0, "grid best": q_grid, "wide best": q_wide,
            "unsaturated best": q_unsat}
    out["held_out_nrmse"] = {}
    print("held-out NRMSE (by std), open loop 10 s u / r; one step u / r:")
    for name, p in fits.items():
        rep = calibrate.fit_report(p, mans)
        out["held_out_nrmse"][name] = rep
        cells = "; ".join(f"{m} {v['open_loop_10s']['u']:.3f} / {v['open_loop_10s']['r']:.3f}, "
                          f"{v['one_step']['u']:.3f} / {v['one_step']['r']:.3f}"
                          for m, v in rep.items())
        print(f"  {name}: {cells}")
    print(f"({time.process_time() - t0:.0f} s CPU)")
    if not args.skip_families:
        import turn_mismatch as tm
        out["families"] = {}
        results = family_runs()
        print(f"route families simulated ({time.process_time() - t0:.0f} s CPU)")
        for name in ("without", "grid best"):
            tab = tm.table([tm.window_means(r, fits[name]) for r in results])
            out["families"][name] = tab
            print(f"route families, validation seeds {FAMILY_SEEDS}, ideal sensors: {name}")
            tm.print_table(tab)
            tm.print_genisa(tab)
        print(f"({time.process_time() - t0:.0f} s CPU)")
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1, default=float) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
