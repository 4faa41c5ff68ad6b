"""What the 4WD3's one held-out false alarm was, and what the stiction's hold feeds now.

    python benchmarks/studies/sprint_straight_hold.py [--designed-set]

A study (not maintained, no tests). It runs ``validation-sprint-3102`` on the 4WD3 with seed
3131 and ``default`` sensors for 40 s (the run of ``benchmarks/specs/4wd3-turns-held-out.toml``
that alarmed, ``r_u.right`` at 37.12 s, while a turning step fed the held yaw residual whole),
catches the one-pass stiction projection's inputs (GENISA's smooth solutions, the commands, the
measured yaw rates, the traction band) and prints, for the 10 s straight after the gentle turn
(28-38 s): the share of stuck steps, the commanded difference, how far it lies inside the
stiction set's edge, and the held value; for the turning steps fed into the hold in the turn's
last 3 s (27-30 s): their yaw rates, their residuals ``D* - D_cmd``, the gap between the smooth
law's reading and Coulomb's, and what they feed (:func:`analytic_model.stiction._unexplained`),
with the hold both ways (the residual fed whole, and now). ``--designed-set`` also drives the
4WD3's designed manoeuvre set (``calibrate.designed_set``, ideal sensors, about 25 s of CPU)
and prints, from MuJoCo's true states, the turning moment the contacts held on its stuck steps
as a share of the fitted ``M_r``.

It showed (docs/detection.md, "The sprint's straight after a gentle turn") that the alarm was
not the set's edge: the command lay 0.83 V inside it at the median stuck step, and on the
designed set the plant's held moment stays within 0.90 ``M_r`` on 99.9 % of the stuck steps, so
widening the set by the turning moment's uncertainty, or fitting a larger breakaway moment,
would change nothing there. It was the held value: 0.25 V of the gentle turn's mismatch on
steps just past the band, where the smooth law falls 0.44-1.09 V of difference short of
Coulomb's, carried through the straight. It decided that a turning step feeds the hold only
what neither reading explains (-0.015 V held on that straight).
"""

from __future__ import annotations

import argparse

import numpy as np

import analytic_model.batch as batch
from analytic_model.evaluation import observed_mean
from analytic_model.stiction import _unexplained
from mujoco_rover import runner, scenario
from mujoco_rover.rovers import ROVERS, calibration_context

ROUTE = "mujoco_rover/campaigns/routes/validation-sprint-3102.toml"


def _pct(x, q=(10, 50, 90)):
    return " ".join(f"{v:+.3f}" for v in np.percentile(x, q))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--designed-set", action="store_true")
    args = ap.parse_args()
    caught = {}
    project = batch.stiction_project

    def catch(p, dt, u_hat, u_cmd, r, converged, u_limits, **kw):
        out, st = project(p, dt, u_hat, u_cmd, r, converged, u_limits, **kw)
        caught.update(p=p, dt=dt, u_hat=np.array(u_hat), u_cmd=np.array(u_cmd), r=np.array(r),
                      conv=np.asarray(converged, bool), st=st, out=out)
        return out, st

    batch.stiction_project = catch
    s = scenario.load(ROUTE).with_rover("4wd3").replace(seed=3131, noise="default",
                                                         duration_s=40.0)
    with calibration_context("4wd3"):
        runner.run(s)
    batch.stiction_project = project
    p, dt, st = caught["p"], caught["dt"], caught["st"]
    k = p.coefficients
    w = k.yaw_friction / k.volt_yaw
    ds = caught["u_hat"][:, 1] - caught["u_hat"][:, 0]
    dc = caught["u_cmd"][:, 1] - caught["u_cmd"][:, 0]
    r = caught["r"]
    rm = 0.5 * (r[:-1] + r[1:])
    t = np.tanh(rm * k.inv_smoothing_radps)
    tt = np.arange(len(ds)) * dt
    feed = caught["conv"] & ~st
    n = int(round(1.0 / dt))
    whole = np.zeros(len(ds))
    whole[1:] = observed_mean(ds - dc, ~feed, n)[:-1]
    seen = _unexplained(ds - dc, w, np.sign(rm), t)
    now = np.zeros(len(ds))
    now[1:] = observed_mean(seen, ~feed, n)[:-1]
    print(f"4WD3: M_r {p.yaw_friction_nm:.3f} N m, width {w:.2f} V of D, eps_r "
          f"{p.friction_smoothing_radps:.3f} rad/s")
    straight = (tt >= 28) & (tt < 38)
    sel = straight & st
    print(f"straight 28-38 s: stuck {st[straight].mean():.1%} of the steps; D_cmd 1/50/99 % "
          f"{_pct(dc[sel], (1, 50, 99))} V; D_cmd inside the set's edge by (median) "
          f"{np.median(dc[sel] - (ds[sel] + w * (-1 - t[sel]))):.2f} V")
    print(f"  held value (median over the stuck steps): fed whole {np.median(whole[sel]):+.3f} V,"
          f" now {np.median(now[sel]):+.3f} V")
    fed = feed & (tt >= 27) & (tt < 30)
    gap = w * (np.sign(rm) - t)
    print(f"turn's last 3 s (27-30 s): {fed.sum()} steps fed; yaw rate min/median/max "
          f"{rm[fed].min():+.4f} / {np.median(rm[fed]):+.4f} / {rm[fed].max():+.4f} rad/s")
    print(f"  D* - D_cmd 10/50/90 %: {_pct((ds - dc)[fed])} V; Coulomb minus smooth reading "
          f"|gap| {np.abs(gap[fed]).min():.2f}-{np.abs(gap[fed]).max():.2f} V; fed now 10/50/90 %:"
          f" {_pct(seen[fed])} V")
    if args.designed_set:
        from analytic_model.dynamics import step_mean_inverse
        from mujoco_rover import calibrate
        held = []
        eps = p.friction_smoothing_radps
        for X, U, dt_ in calibrate.designed_set("4wd3"):
            vl, vr = step_mean_inverse(X[:-1, 0], X[:-1, 1], X[:-1, 2], np.diff(X[:, 0]) / dt_,
                                       np.diff(X[:, 2]) / dt_, dt_, k, np.tanh)
            r0, r1 = X[:-1, 2], X[1:, 2]
            stuck = (np.abs(r0) <= eps) & (np.abs(r1) <= eps)
            m = np.tanh(0.5 * (r0 + r1) / eps) + ((U[:, 1] - U[:, 0]) - (vr - vl)) / w
            held.append(np.abs(m[stuck]))
        held = np.concatenate(held)
        print(f"designed set, true states: {len(held)} stuck steps; held moment / M_r 50/99/99.9/"
              f"100 %: " + " ".join(f"{v:.3f}" for v in np.percentile(held, (50, 99, 99.9, 100))))


if __name__ == "__main__":
    main()
