"""analytic_model/envelope.py: manoeuvre features, classes and the operating envelope."""

from __future__ import annotations

import numpy as np
import pytest

from analytic_model import envelope
from analytic_model.envelope import (CLASSES, Envelope, classify, envelope_of, features, inside,
                                     outside_summary)

DT = 0.01


def _states(u, r):
    x = np.zeros((len(u), 6))
    x[:, 0], x[:, 2] = u, r
    return x


def test_features_of_a_steady_turn_and_a_ramp():
    n = 500
    f = features(_states(np.full(n, 0.8), np.full(n, 0.4)), DT)
    # exact arithmetic on constants: rounding only (1e-12)
    np.testing.assert_allclose(f["u"], 0.8, atol=1e-12)
    np.testing.assert_allclose(f["kappa"], 0.5, atol=1e-12)
    np.testing.assert_allclose(f["a"], 0.0, atol=1e-12)
    t = np.arange(n) * DT
    f = features(_states(0.5 * t, np.zeros(n)), DT)
    # a linear ramp: the window's difference quotient is its slope (rounding only)
    np.testing.assert_allclose(f["a"][100:], 0.5, atol=1e-9)
    # the curvature of a spin is finite: |r| / U_FLOOR at rest
    f = features(_states(np.zeros(n), np.full(n, 1.0)), DT)
    np.testing.assert_allclose(f["kappa"], 1.0 / envelope.U_FLOOR)


@pytest.mark.parametrize("u, r, a, cls", [
    (1.0, 0.0, 0.0, "straight"),
    (1.0, 0.2, 0.0, "gentle turn"),
    (0.8, -0.6, 0.0, "tight turn"),
    (0.05, 1.5, 0.0, "spin"),
    (0.6, 0.05, 0.5, "accel/brake"),
    (0.6, 0.05, -0.5, "accel/brake"),
    (0.1, 0.0, 0.0, "slow"),
])
def test_classify(u, r, a, cls):
    feat = {k: np.array([v]) for k, v in (("u", u), ("r", r), ("a", a))}
    feat["kappa"] = feat["r"] / np.maximum(np.abs(feat["u"]), envelope.U_FLOOR)
    assert CLASSES[classify(feat)[0]] == cls


def test_envelope_covers_its_data_and_flags_what_is_outside():
    rng = np.random.default_rng(0)
    n = 20000
    feat = {"u": rng.uniform(0, 1.2, n), "r": rng.uniform(-1, 1, n), "a": rng.normal(0, 0.3, n)}
    feat["kappa"] = feat["r"] / np.maximum(np.abs(feat["u"]), envelope.U_FLOOR)
    env = envelope_of([feat])
    # 99.8 % coverage per feature, four features: at least 1 - 4 * 0.2 % inside
    assert inside(feat, env).mean() >= 1 - 4 * 0.002 - 1e-9
    # uniform data: the bounds sit within 1 % of the range of the support
    assert env.speed_mps[0] == pytest.approx(0.0, abs=0.012)
    assert env.speed_mps[1] == pytest.approx(1.2, abs=0.012)
    out = {"u": np.array([0.5, 2.0]), "r": np.array([0.0, 0.0]), "a": np.array([0.0, 0.0]),
           "kappa": np.array([0.0, 0.0])}
    assert inside(out, env).tolist() == [True, False]
    assert Envelope.from_dict(env.to_dict()) == env
    # yaw rate and curvature: symmetric bounds (uniform on [-1, 1]: 1 within 1 %)
    assert env.yaw_rate_radps[0] == -env.yaw_rate_radps[1]
    assert env.yaw_rate_radps[1] == pytest.approx(1.0, abs=0.01)


def test_envelope_ignores_incomplete_windows():
    """A start from rest: u jumps to 1 m/s in one tick. Over incomplete windows the difference
    quotient reads up to 1 / dt = 100 m/s^2; from the first complete window on, 1 m/s over 1 s."""
    u = np.ones(300)
    u[0] = 0.0
    f = features(_states(u, np.zeros(300)), DT)
    assert f["a"][1] == pytest.approx(100.0) and not f["full"][1]
    env = envelope_of([f], coverage=1.0)
    assert env.accel_mps2[1] == pytest.approx(1.0)


def test_outside_summary_times_and_findings():
    env = Envelope((0.0, 1.0), (-1.0, 1.0), (-5.0, 5.0), (-1.0, 1.0))
    n = 1000                      # 10 s at 100 Hz; 1.5 rad/s from 4 s to 6 s: outside
    r = np.zeros(n)
    r[400:600] = 1.5
    feat = {"u": np.full(n, 0.5), "r": r, "a": np.zeros(n), "kappa": r / 0.5}
    out = outside_summary(feat, env, DT, at_s=(1.0, 5.0, 99.0))
    assert out["time_outside_s"] == pytest.approx(2.0)
    assert out["share_outside"] == pytest.approx(0.2)
    assert out["inside_at"] == [True, False, True]


# ---- the envelope the rover knows: diagnosis.json (issue 33) ----------------------------------

from analytic_model import calibration  # noqa: E402
from analytic_model.envelope import diagnosis_block, measured_features  # noqa: E402

BOX = Envelope(speed_mps=(-0.05, 1.0), yaw_rate_radps=(-1.0, 1.0),
               curvature_per_m=(-20.0, 20.0), accel_mps2=(-1.0, 1.0))


def _diag(first_s, detected):
    return {"alarm": {"raised": first_s is not None, "first_s": first_s},
            "diagnosis": [{"location": "input.left", "detected_s": d} for d in detected]}


def test_diagnosis_block_times_outside_and_flags_each_finding():
    n = 3000                                   # 30 s: 0.5 m/s, then 1.5 m/s (outside) 10-20 s
    u = np.where((np.arange(n) >= 1000) & (np.arange(n) < 2000), 1.5, 0.5)
    d = diagnosis_block(_diag(5.0, [5.0, 15.0]), u, np.zeros(n), DT, BOX, "test")
    env = d["envelope"]
    # the 1 s window mean crosses 1.0 m/s half a window after each step (ticks 1050 and 2050):
    # exactly 10 s outside (one tick of rounding at each edge)
    assert env["time_outside_s"] == pytest.approx(10.0, abs=2 * DT)
    assert env["intervals_outside_count"] == 1
    (a, b), = env["intervals_outside"]
    assert a == pytest.approx(10.5, abs=2 * DT) and b == pytest.approx(20.5, abs=2 * DT)
    assert d["alarm"]["inside_envelope"] is True
    assert [f["inside_envelope"] for f in d["diagnosis"]] == [True, False]
    assert env["bounds"] == BOX.to_dict() and env["source"] == "test"


def test_diagnosis_block_without_an_envelope_says_so():
    d = diagnosis_block(_diag(None, []), np.zeros(100), np.zeros(100), DT, None, "calibration")
    assert d["envelope"]["bounds"] is None and d["envelope"]["time_outside_s"] is None
    assert d["alarm"]["inside_envelope"] is None


def test_measured_features_hold_a_stopped_sensor():
    u = np.full(300, 0.5)
    u[150:] = np.nan                            # the speed sensor stops: its last value holds
    f = measured_features(u, np.zeros(300), DT)
    np.testing.assert_allclose(f["u"], 0.5, atol=1e-12)


@pytest.mark.parametrize("rover", ["jackal", "4wd3"])
def test_each_rovers_calibration_claims_an_envelope_from_its_designed_set(rover):
    from mujoco_rover.rovers import resolve
    doc = calibration.load_document(resolve(rover).calibration)
    block = doc["envelope"]
    assert block["campaign"] == "envelope-calibration"
    env = calibration.envelope(doc)
    # the designed set turns on the spot past 1.5 rad/s and cruises past 1.2 m/s on both rovers
    # (docs/model.md): an envelope narrower than that was not designed from it
    assert env.yaw_rate_radps[1] > 1.5 and env.speed_mps[1] > 1.2
    assert env.speed_mps[0] == pytest.approx(-0.05)       # at rest within the speed floor
    assert sum(block["share_per_class"].values()) == pytest.approx(1.0, abs=1e-3)


def test_a_fault_free_run_stays_inside_the_envelope(paper_runs):
    from mujoco_rover.output import diagnose
    d = diagnose(paper_runs("paper-nominal"))
    # the serpentine's turns (under 1 rad/s at 0.8 m/s) and its stop are inside the designed set
    assert d["envelope"]["time_outside_s"] == 0.0
    assert d["envelope"]["bounds"] == calibration.envelope().to_dict()


def test_turns_on_the_spot_past_the_envelope_are_said(tmp_path):
    """A validation-seed spin route drives out of the envelope (the spin family peaks near
    2.8 rad/s, past the designed set's 99.8 % bound): the diagnosis says for how long, and any
    alarm says whether it was raised inside."""
    from mujoco_rover import runner
    from mujoco_rover.output import diagnose
    from mujoco_rover.scenario import load
    p = tmp_path / "spin.toml"
    p.write_text('name = "spin-3009"\nduration_s = 40.0\n[pattern]\nkind = "spin"\nseed = 3009\n'
                 '[guidance]\nspeed_max_mps = 1.3\n')
    d = diagnose(runner.run(load(p)))
    assert d["envelope"]["time_outside_s"] > 0.0
    assert d["envelope"]["intervals_outside_count"] >= 1
    assert (d["alarm"]["inside_envelope"] is None) == (not d["alarm"]["raised"])


def test_diagnosis_block_says_how_long_detection_was_held():
    held = np.zeros(1000, dtype=bool)
    held[200:450] = True                       # 250 ticks of 10 ms
    d = diagnosis_block(_diag(None, []), np.full(1000, 0.5), np.zeros(1000), DT, BOX, "t", held)
    assert d["envelope"]["detection_held_s"] == pytest.approx(2.5)
    d = diagnosis_block(_diag(None, []), np.zeros(10), np.zeros(10), DT, None, "t", held[:10])
    assert d["envelope"]["detection_held_s"] == 0.0


def test_held_contexts_hold_every_cusum_side():
    """In a held context z and the drift are 0: each side of the CUSUM keeps its value there
    (the closed form's running sum is flat), and goes on from it afterwards."""
    from analytic_model import evaluation
    z = np.concatenate([np.full(100, 3.0), np.full(100, 50.0), np.full(100, 3.0)])
    held = np.zeros(300, dtype=bool)
    held[100:200] = True
    zz, dd = np.where(held, 0.0, z), np.where(held, 0.0, 2.0)
    gp, _ = evaluation.cusum(zz, 0, dd)
    np.testing.assert_allclose(gp[99], 100.0)           # (3 - 2) x 100 ticks, exact
    np.testing.assert_allclose(gp[100:200], 100.0)      # held: neither grows nor drains
    np.testing.assert_allclose(gp[-1], 200.0)
    assert set(evaluation.HELD_CONTEXTS) <= set(evaluation.CONTEXTS)


def test_a_held_stretch_ends_after_half_a_turn_at_the_slowest_sharp_rate():
    from analytic_model import evaluation
    spin = evaluation.CONTEXTS.index("spin")
    ctx = np.full(3000, evaluation.CONTEXTS.index("straight"))
    ctx[100:2100] = spin                                     # 20 s "spinning"
    held = evaluation.held_ticks(ctx, DT)
    n = int(round(evaluation.MAX_HELD_S / DT))               # pi / 0.4 = 7.85 s
    tail = int(round(evaluation.HELD_TAIL_S / DT))           # and the trailing means' second
    assert held[100:100 + n + tail].all() and not held[100 + n + tail:].any()
    assert not held[:100].any()
    ctx[2500:2600] = spin                                    # a new turn is held again
    assert evaluation.held_ticks(ctx, DT)[2500:2600].all()
