"""Tests of the analytic rover model: parameters, dynamics (eq. (1)) and integration.

Layer "analytic model against itself": exact identities to rounding, and closed forms with
tolerances derived from the RK4 truncation error.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
import subprocess
import sys
import timeit

import numpy as np
import pytest

from analytic_model import (
    C,
    D,
    J,
    M,
    RoverParams,
    f,
    f_array,
    g,
    input_matrix,
    nu_dot_drift,
    nu_dot_input_jacobian,
    rk4_step,
    simulate,
    tau,
)

from model_params import SKID, SKID_LIMITED  # noqa: E402  (shared with the other model tests)



def random_states(rng: np.random.Generator, n: int) -> np.ndarray:
    """States spanning normal driving, (n, 6); a few exactly at rest (the D(nu) limit)."""
    X = rng.uniform([-2, -0.3, -4, -50, -50, -20], [2, 0.3, 4, 50, 50, 20], size=(n, 6))
    X[:3, :3] = 0.0  # zero speeds: the tanh(s)/s limit of D must be taken
    X[3, 1] = 1e-300  # a denormal-scale speed must not overflow tanh(s)/s
    return X


# ---------------------------------------------------------------------- dynamics identities
@pytest.mark.parametrize("p", [RoverParams(), SKID, SKID_LIMITED,
                               dataclasses.replace(SKID_LIMITED, yaw_friction_spin_nm=0.9,
                                                   turn_radius_scale_m=0.7),
                               dataclasses.replace(SKID_LIMITED, kinematic_track_ratio=2.5)],
                         ids=["pure", "skid", "limited", "spin-resistance", "kinematic-track"])
def test_f_equals_matrix_form(p):
    """f equals -M^-1[(C + D) nu + g - tau] and J(psi) nu built from the named pieces."""
    rng = np.random.default_rng(0)
    for x in random_states(rng, 200):
        V = rng.uniform(-12, 12, size=2)
        nu, eta = x[:3], x[3:]
        nu_dot = -np.linalg.solve(M(p), (C(nu, p) + D(nu, p)) @ nu + g(eta, p) - tau(nu, V, p))
        expected = np.concatenate([nu_dot, J(eta[2]) @ nu])
        # Same float operations in a different order: rounding of terms up to ~1e3 N divided by
        # ~18 kg gives ~1e-14 m/s^2; 1e-12 leaves margin while catching any wrong term (the
        # smallest physical term here, e.g. d_v v / m, is ~1e-3).
        np.testing.assert_allclose(f_array(x, V, p), expected, rtol=1e-12, atol=1e-12)


def test_f_types_and_shapes():
    x, V = [0.5, 0.01, 0.3, 1.0, 2.0, 0.4], [3.0, 4.0]
    out = f(x, V, SKID)
    assert isinstance(out, tuple) and len(out) == 6 and all(isinstance(a, float) for a in out)
    arr = f_array(np.array(x), np.array(V), SKID)
    assert arr.shape == (6,)
    assert np.array_equal(arr, np.array(out))  # same code path: bitwise equal
    with pytest.raises(ValueError):
        f_array(np.zeros(5), V, SKID)


def test_nu_dot_affine_in_voltage():
    """nu_dot = A0(x) + Bv V with constant Bv, and Bv = M^-1 dtau/dV."""
    p = SKID
    Bv = nu_dot_input_jacobian(p)
    assert Bv.shape == (3, 2)
    assert np.all(Bv[1] == 0.0)  # sway is not driven by the voltages
    kv, hb = p.k_v, 0.5 * p.effective_track_m
    np.testing.assert_allclose(
        Bv,
        [
            [kv / p.surge_mass_kg, kv / p.surge_mass_kg],
            [0.0, 0.0],
            [-hb * kv / p.yaw_inertia_eff_kgm2, hb * kv / p.yaw_inertia_eff_kgm2],
        ],
        rtol=1e-15,  # two roundings of the same products
    )
    rng = np.random.default_rng(1)
    for x in random_states(rng, 50):
        V = rng.uniform(-12, 12, size=2)
        # Affine exactly; the only difference is rounding of ~40 m/s^2 sums (~1e-14).
        np.testing.assert_allclose(
            f_array(x, V, p)[:3], nu_dot_drift(x, p) + Bv @ V, rtol=0, atol=1e-12
        )
        np.testing.assert_allclose(
            tau(x[:3], V, p), input_matrix(x, p) @ V + tau(x[:3], [0.0, 0.0], p), rtol=0, atol=1e-11
        )


def test_coriolis_skew_symmetric_and_workless():
    rng = np.random.default_rng(2)
    for nu in rng.uniform(-3, 3, size=(20, 3)):
        Cm = C(nu, SKID)
        assert np.array_equal(Cm, -Cm.T)
        assert abs(nu @ Cm @ nu) <= 1e-12  # exactly 0 up to rounding of ~50-size products


def test_damping_is_the_friction_force():
    """D(nu) nu equals the linear damping plus the smooth Coulomb forces, term by term."""
    p = SKID
    nu = np.array([0.013, -0.004, 0.021])
    eps_v, eps_r = p.friction_smoothing_mps, p.friction_smoothing_radps
    expected = [
        p.surge_damping_ns_per_m * nu[0] + p.surge_friction_n * math.tanh(nu[0] / eps_v),
        p.sway_damping_ns_per_m * nu[1] + p.lateral_friction_n * math.tanh(nu[1] / eps_v),
        p.yaw_damping_nms_per_rad * nu[2] + p.yaw_friction_nm * math.tanh(nu[2] / eps_r),
    ]
    np.testing.assert_allclose(D(nu, p) @ nu, expected, rtol=1e-14)  # a division and product
    # At rest the nonlinear damping takes its limit F / eps (slope of F tanh(s / eps) at 0).
    np.testing.assert_allclose(
        np.diag(D([0.0, 0.0, 0.0], p)),
        [
            p.surge_damping_ns_per_m + p.surge_friction_n / eps_v,
            p.sway_damping_ns_per_m + p.lateral_friction_n / eps_v,
            p.yaw_damping_nms_per_rad + p.yaw_friction_nm / eps_r,
        ],
        rtol=1e-15,
    )


def test_kinematics_rotation():
    assert np.allclose(J(0.3) @ J(-0.3), np.eye(3), atol=1e-15)
    x = [1.0, 0.0, 0.0, 0.0, 0.0, math.pi / 2]  # driving forward while facing +Y
    xd = f(x, [0.0, 0.0], RoverParams())
    assert abs(xd[3]) < 1e-15 and abs(xd[4] - 1.0) < 1e-15


# ---------------------------------------------------------------------- closed forms
def test_surge_decay_time_constant():
    """V = 0, only back-EMF: u(t) = u0 exp(-t / tau), tau = m_u / (2 k_d); RK4 within its error."""
    p = RoverParams(wheel_spin_inertia_kgm2=0.002)  # m_u != m: checks the reflected inertia too
    tau_s = p.surge_mass_kg / (2.0 * p.k_d)
    assert p.surge_mass_kg > p.mass_kg
    for dt in (0.01, 0.001):
        n = int(round(5 * tau_s / dt))
        X = simulate(f, [1.0, 0, 0, 0, 0, 0], np.zeros((n, 2)), dt, p)
        k = np.arange(n + 1)
        z = -dt / tau_s
        # For a linear ODE RK4 multiplies by R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24 per step:
        # exact algebra, so only rounding (~1e-15 per step) separates simulation and formula.
        R = 1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24
        np.testing.assert_allclose(X[:, 0], R**k, rtol=1e-12, atol=1e-15)
        # Against the exact exponential: |R^k - e^{kz}| <= k |R - e^z| (both < 1), and
        # |R - e^z| ~ |z|^5 / 120 (the first omitted Taylor term); 1.1 covers the next terms.
        bound = k * abs(z) ** 5 / 120 * 1.1 + 1e-15
        assert np.all(np.abs(X[:, 0] - np.exp(k * z)) <= bound)
        assert np.all(X[:, 1:3] == 0.0)  # no sway or yaw appears from pure surge


def test_kinetic_energy_never_increases_without_voltage():
    """With V = 0 every term dissipates (C does no work): T = nu^T M nu / 2 is non-increasing."""
    p = SKID
    X = simulate(f, [1.5, 0.2, 2.0, 0, 0, 0], np.zeros((300, 2)), 0.01, p)
    Mm = M(p)
    T = 0.5 * np.einsum("ki,ij,kj->k", X[:, :3], Mm, X[:, :3])
    # Strictly dissipative; 1e-15 relative allows rounding once T is near zero.
    assert np.all(np.diff(T) <= 1e-15 * T[:-1])
    assert T[-1] < 1e-6 * T[0]  # and it actually dissipates (3 s >> every time constant)


def test_steady_state_straight():
    """V_L = V_R = V: u_ss = k_v 2 V / (2 k_d + d_u), no sway or yaw."""
    p = RoverParams(surge_damping_ns_per_m=7.0, track_multiplier=1.5, sway_damping_ns_per_m=3.0)
    V = 6.0
    u_ss = p.k_v * 2 * V / (2 * p.k_d + p.surge_damping_ns_per_m)
    tau_s = p.surge_mass_kg / (2 * p.k_d + p.surge_damping_ns_per_m)
    n = int(40 * tau_s / 0.01)  # 40 time constants: transient e^-40 ~ 4e-18
    X = simulate(f, np.zeros(6), np.full((n, 2), V), 0.01, p)
    assert abs(X[-1, 0] - u_ss) <= 1e-12 * u_ss  # rounding only
    assert np.all(X[:, 1:3] == 0.0) and np.all(X[:, 4:] == 0.0)


def test_steady_state_spin_in_place():
    """V_L = -V_R: u = v = 0, r_ss = (B_eff/2) k_v (V_R - V_L) / (2 (B_eff/2)^2 k_d + d_r)."""
    p = RoverParams(track_multiplier=1.5, yaw_damping_nms_per_rad=0.4)
    hb = 0.5 * p.effective_track_m
    VL, VR = -3.0, 3.0
    r_ss = hb * p.k_v * (VR - VL) / (2 * hb**2 * p.k_d + p.yaw_damping_nms_per_rad)
    tau_r = p.yaw_inertia_eff_kgm2 / (2 * hb**2 * p.k_d + p.yaw_damping_nms_per_rad)
    n = int(40 * tau_r / 0.01)
    X = simulate(f, np.zeros(6), np.tile([VL, VR], (n, 1)), 0.01, p)
    assert abs(X[-1, 2] - r_ss) <= 1e-12 * r_ss
    assert np.all(X[:, :2] == 0.0)


def test_heading_is_not_wrapped():
    p = RoverParams()
    X = simulate(f, np.zeros(6), np.tile([-6.0, 6.0], (300, 1)), 0.01, p)
    assert X[-1, 5] > 4 * math.pi  # spun more than two turns, heading continuous
    assert np.all(np.diff(X[:, 5]) > 0)


# ---------------------------------------------------------------------- integrator
def test_rk4_generic_path_equals_unrolled_path():
    """The 6-state fast path does the same arithmetic as the generic one: bitwise equal."""

    def f7(x, u, p):  # the rover plus an extra clock state, forcing the generic path
        return (*f(x[:6], u, p), 1.0)

    rng = np.random.default_rng(3)
    for x in random_states(rng, 20):
        V = rng.uniform(-12, 12, size=2).tolist()
        x6 = rk4_step(f, x.tolist(), V, 0.01, SKID)
        x7 = rk4_step(f7, x.tolist() + [0.0], V, 0.01, SKID)
        assert x6 == x7[:6]
        assert x7[6] == pytest.approx(0.01, rel=1e-15)


def test_simulate_checks_inputs():
    with pytest.raises(ValueError):
        simulate(f, np.zeros(6), np.zeros(4), 0.01, SKID)  # U must be (N, n_u)
    with pytest.raises(ValueError):
        simulate(f, np.zeros(6), np.zeros((3, 2)), 0.0, SKID)
    with pytest.raises(ValueError):
        simulate(f, np.zeros(6), np.array([[np.nan, 0.0]]), 0.01, SKID)
    X = simulate(f, np.zeros(6), np.zeros((0, 2)), 0.01, SKID)
    assert X.shape == (1, 6)


# ---------------------------------------------------------------------- parameters
def test_params_derived_constants():
    p = RoverParams()
    # n N Kt / (R r_w) and n N^2 Kt Ke / (R r_w^2) for the defaults, computed by hand.
    assert p.k_v == pytest.approx(2 * 20 * 0.0245 / (0.3 * 0.098), rel=1e-15)
    assert p.k_d == pytest.approx(2 * 400 * 0.0245**2 / (0.3 * 0.098**2), rel=1e-15)
    q = dataclasses.replace(p, wheel_spin_inertia_kgm2=0.01, track_multiplier=2.0)
    assert q.surge_mass_kg == pytest.approx(p.mass_kg + 4 * 0.01 / 0.098**2, rel=1e-15)
    assert q.yaw_inertia_eff_kgm2 == pytest.approx(
        p.yaw_inertia_kgm2 + 4 * 0.01 * (0.376 / 0.098) ** 2, rel=1e-15
    )
    # cached coefficients come from the same properties
    assert p.coefficients.volt_surge == p.force_per_volt / p.surge_mass_kg


def test_params_dict_round_trip_and_rejection():
    d = SKID.to_dict()
    assert RoverParams.from_dict(d) == SKID
    with pytest.raises(ValueError, match="mass_kgg"):
        RoverParams.from_dict({**d, "mass_kgg": 1.0})
    missing = dict(d)
    del missing["yaw_friction_nm"]
    with pytest.raises(ValueError, match="yaw_friction_nm"):
        RoverParams.from_dict(missing)


@pytest.mark.parametrize(
    "field, value",
    [
        ("mass_kg", 0.0),
        ("yaw_inertia_kgm2", -1.0),
        ("wheel_radius_m", float("nan")),
        ("gear_ratio", float("inf")),
        ("surge_damping_ns_per_m", -0.1),
        ("wheels_per_side", 1.5),
        ("wheels_per_side", 0),
        ("friction_smoothing_radps", 0.0),
        ("track_multiplier", True),
        ("motor_kt_nm_per_a", "0.02"),
    ],
)
def test_params_validation_names_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        RoverParams(**{field: value})


def test_params_are_plain_python_numbers():
    p = RoverParams(mass_kg=np.float64(20.0), wheels_per_side=np.int64(2))
    assert type(p.mass_kg) is float and type(p.wheels_per_side) is int


# ---------------------------------------------------------------------- onboard rule
def test_package_never_imports_mujoco():
    """The onboard model must run without MuJoCo: no import in the source, none at run time."""
    pkg = pathlib.Path(__file__).resolve().parents[1] / "analytic_model"
    for path in pkg.glob("*.py"):
        for line in path.read_text().splitlines():
            stripped = line.strip()
            assert not stripped.startswith(("import mujoco", "from mujoco")), f"{path.name}: {line}"
    code = (
        "import sys, analytic_model\n"
        "sys.exit(1 if any(m.startswith('mujoco') for m in sys.modules) else 0)"
    )
    assert subprocess.run([sys.executable, "-c", code], cwd=pkg.parent).returncode == 0


# ---------------------------------------------------------------------- timing (reported, not asserted)
def test_report_timing(capsys):
    x, V = [0.5, 0.01, 0.3, 1.0, 2.0, 0.4], [3.0, 4.0]
    n = 20000
    t_f = min(timeit.repeat(lambda: f(x, V, SKID), number=n, repeat=3)) / n
    m = n // 4
    t_rk4 = min(timeit.repeat(lambda: rk4_step(f, x, V, 0.01, SKID), number=m, repeat=3)) / m
    with capsys.disabled():
        print(f"\n[timing] f: {t_f * 1e6:.2f} us/call, rk4_step: {t_rk4 * 1e6:.2f} us/step")
