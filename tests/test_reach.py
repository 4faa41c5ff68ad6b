"""analytic_model.reach: the certificate that a non-converged GENISA step asks for more than the
traction limit gives (docs/genisa.md, "Out of reach")."""

from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from analytic_model import batch, calibration, reach
from analytic_model.dynamics import f
from analytic_model.integrate import simulate

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks" / "studies"))
from genisa_reach import search  # noqa: E402

P = calibration.default_params()
DT = 0.01


def _model_steps(seed=3, n=400):
    """The shipped model (traction limit, turn term) driven by white random +-12 V inputs: its
    own step-mean accelerations, reachable by construction, with the voltages that made them."""
    rng = np.random.default_rng(seed)
    U = rng.uniform(-12.0, 12.0, (n, 2))
    X = simulate(f, np.zeros(6), U, DT, P)
    return X[:-1, :3], np.diff(X[:, [0, 2]], axis=0) / DT, U


def test_reachable_targets_are_never_certified():
    """Every step of the model's own run is reachable (the model made it): examined as if
    GENISA had not converged, at GENISA's solution and at the command, none is certified,
    although most have a side at the limit (the certificate's saturated case)."""
    start, T, U = _model_steps()
    g = batch.genisa_steps(P, DT, start, T)
    assert g.converged.all()
    every = np.ones(len(T), dtype=bool)
    assert not reach.beyond_limit(P, DT, start, T, g.u_hat, every).any()
    assert not reach.beyond_limit(P, DT, start, T, U, every).any()


def test_certified_steps_are_out_of_reach_by_exhaustive_search():
    """Targets pushed past the limit (the model's own surge target plus 1-4 m/s^2 on steps with a
    side at the limit: what MuJoCo's contact transients ask for): GENISA does not converge, the
    certificate names most of them, and a branch-and-bound search over the voltage box finds no
    voltage meeting any certified step (a cell discarded only where the model's voltage gains
    cannot close its centre's error)."""
    start, T, U = _model_steps(seed=4, n=300)
    rng = np.random.default_rng(5)
    kick = rng.uniform(1.0, 4.0, len(T)) * np.sign(U[:, 0] + U[:, 1])
    T2 = T.copy()
    T2[:, 0] += kick
    g = batch.genisa_steps(P, DT, start, T2)
    bad = ~g.converged
    cert = reach.beyond_limit(P, DT, start, T2, g.u_hat, bad)
    assert bad.sum() > 100                       # most kicks leave the model's reach
    assert cert.sum() > 0.5 * bad.sum()          # and the certificate names most of those
    assert not (cert & ~bad).any()
    for j in np.flatnonzero(cert)[::4]:
        found, _ = search(P, start[j], T2[j])
        assert not found, j


def test_nothing_is_certified_without_a_limit():
    """Without a traction limit nothing bounds a side's force: no certificate."""
    p = dataclasses.replace(P, traction_limit_n=math.inf)
    start, T, _ = _model_steps(n=50)
    T = T * 10.0
    g = batch.genisa_steps(p, DT, start, T)
    assert not reach.beyond_limit(p, DT, start, T, g.u_hat, ~g.converged).any()


@pytest.mark.parametrize("n", [1, 3])
def test_fdi_columns_reports_out_of_reach_steps(n):
    """fdi_columns counts them in its statistics, never more than the non-converged steps."""
    start, T, U = _model_steps(seed=6, n=200)
    Y = simulate(f, np.zeros(6), U, DT, P)[:-1]
    Y[::7, 0] += 0.05 * n                        # velocity spikes: targets out of reach
    _, stats = batch.fdi_columns(P, DT, Y, U)
    assert 0 < stats["out_of_reach_steps"] <= stats["nonconverged_steps"]


@pytest.mark.parametrize("fit", ["shipped", "no-turn-term"])
def test_the_tick_forms_kernel_certifies_what_beyond_limit_certifies(fit):
    """The tick form counts its out-of-reach steps with the kernel's float certificate
    (:func:`analytic_model.onboard.kernel.out_of_reach`, compiled where numba is installed):
    on kicked targets (reachable and not), at GENISA's stops and at random voltages, it flags
    exactly the steps :func:`analytic_model.reach.beyond_limit` flags (the same operations on
    floats), and where compiled the same as CPython running its source."""
    import importlib.util
    from analytic_model.onboard import kernel
    from analytic_model.saturation import BAND_N
    p = P if fit == "shipped" else dataclasses.replace(P, yaw_friction_spin_nm=0.0)
    start, T, U = _model_steps(seed=7, n=400)
    rng = np.random.default_rng(8)
    T2 = T.copy()
    T2[:, 0] += rng.uniform(-4.0, 4.0, len(T))
    T2[:, 1] += rng.uniform(-20.0, 20.0, len(T)) * (rng.random(len(T)) < 0.3)
    g = batch.genisa_steps(p, DT, start, T2)
    every = np.ones(len(T), dtype=bool)
    c = kernel.coefficients(p)
    plain = None
    if kernel.COMPILED:
        spec = importlib.util.spec_from_file_location("kernel_interpreted", kernel.__file__)
        plain = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(plain)      # load() never called: plain Python functions
    c_py = tuple(float(v) for v in p.coefficients)
    for V in (g.u_hat, rng.uniform(-12.0, 12.0, U.shape)):
        want = reach.beyond_limit(p, DT, start, T2, V, every)
        got = np.array([kernel.out_of_reach(c, BAND_N, reach.SPREAD_FACTOR, *start[j].tolist(),
                                            *T2[j].tolist(), *V[j].tolist(), DT)
                        for j in range(len(T))])
        assert np.array_equal(got, want)
        assert 20 < want.sum() < len(T) - 20         # both verdicts met
        if plain is not None:
            assert all(plain.out_of_reach(c_py, BAND_N, reach.SPREAD_FACTOR, *start[j].tolist(),
                                          *T2[j].tolist(), *V[j].tolist(), DT) == got[j]
                       for j in range(len(T)))
    # no limit: nothing certified
    q = dataclasses.replace(p, traction_limit_n=math.inf)
    assert not kernel.out_of_reach(kernel.coefficients(q), BAND_N, reach.SPREAD_FACTOR,
                                   *start[0].tolist(), 1e3, 1e3, 12.0, 12.0, DT)
