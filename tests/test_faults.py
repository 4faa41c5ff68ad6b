"""Faults as rovers have them (issue 22, the injection side): the spec grammar, every kind's
effect in the logged signals, model faults against the dcmotor law, missing data in the onboard
chain, determinism."""

from __future__ import annotations

import math
import re

import mujoco
import numpy as np
import pytest

from analytic_model import calibration
from analytic_model.batch import fdi_columns
from analytic_model.onboard import OnboardFDI
from mujoco_rover import output, runner, scenario
from mujoco_rover.faults import (FaultSchedule, fault_from_dict, FaultSpec, FaultSpecError, ModelFaultState,
                                 WHEEL_NAMES, check_onsets, parse_fault_spec)
from mujoco_rover.plant import MujocoPlant

#: The issue's table, verbatim.
TABLE = ["sensor.psi=0.2@30,ramp=20", "input.right=-1@30,period=4,duty=0.5", "sensor.y=1@40,until=55",
         "sensor.x:stuck@40", "sensor.y:dropout@35", "sensor.r:gain=0.8@30", "sensor.u:noise=0.1@30",
         "input.left:gain=0.7@30", "motor.rl:open@30", "motor.fr:gain=0.5@45",
         "motor.fl:resistance=2@30", "wheel.fl:radius=0.9@30"]

#: The table's specs as short runs: the same kinds and options, onset at 6 s, times scaled.
SHORT = {
    "sensor.psi=0.2@30,ramp=20": "sensor.psi=0.2@6,ramp=4",
    "input.right=-1@30,period=4,duty=0.5": "input.right=-1@6,period=4,duty=0.5",
    "sensor.y=1@40,until=55": "sensor.y=1@6,until=10",
    "sensor.x:stuck@40": "sensor.x:stuck@6",
    "sensor.y:dropout@35": "sensor.y:dropout@6",
    "sensor.r:gain=0.8@30": "sensor.r:gain=0.8@6",
    "sensor.u:noise=0.1@30": "sensor.u:noise=0.1@6",
    "input.left:gain=0.7@30": "input.left:gain=0.7@6",
    "motor.rl:open@30": "motor.rl:open@6",
    "motor.fr:gain=0.5@45": "motor.fr:gain=0.5@6",
    "motor.fl:resistance=2@30": "motor.fl:resistance=2@6",
    "wheel.fl:radius=0.9@30": "wheel.fl:radius=0.9@6",
}
ONSET = 6.0
DURATION = 14.0
#: The motor of ``models/jackal.xml``: R ohm, K N m/A (V s/rad), gear (README "The rover").
R0, K0, GEAR = 0.15, 0.0245, 20.0


def _base(**changes) -> scenario.Scenario:
    return scenario.bundled("paper-nominal").replace(duration_s=DURATION, **changes)


@pytest.fixture(scope="module")
def nominal():
    return runner.run(_base(), onboard=False)


_RUNS: dict[str, runner.RunResult] = {}


def _run(spec: str) -> runner.RunResult:
    if spec not in _RUNS:
        _RUNS[spec] = runner.run(_base(faults=(parse_fault_spec(spec),)), onboard=False)
    return _RUNS[spec]


# ------------------------------------------------------------------------------ the grammar

@pytest.mark.parametrize("text", TABLE)
def test_every_spec_of_the_table_parses_and_prints_back(text):
    f = parse_fault_spec(text)
    assert str(f) == text                      # the canonical form is the table's
    assert parse_fault_spec(str(f)) == f
    d = f.to_dict()
    assert list(d) == ["location", "kind", "magnitude", "onset_s", "shape", "ramp_s", "until_s",
                       "period_s", "duty"]
    assert d.pop("shape") == f.shape           # derived from the options, kept for old readers
    assert FaultSpec(**d) == f                 # the record is the whole spec
    assert fault_from_dict(f.to_dict()) == f


def test_the_table_resolved():
    got = {t: parse_fault_spec(t).to_dict() for t in TABLE}
    assert got["sensor.psi=0.2@30,ramp=20"] == {
        "location": "sensor.psi", "kind": "offset", "magnitude": 0.2, "onset_s": 30.0,
        "shape": "ramp", "ramp_s": 20.0, "until_s": None, "period_s": None, "duty": None}
    assert got["input.right=-1@30,period=4,duty=0.5"]["period_s"] == 4.0
    assert got["input.right=-1@30,period=4,duty=0.5"]["duty"] == 0.5
    assert got["input.right=-1@30,period=4,duty=0.5"]["shape"] == "intermittent"
    assert got["sensor.y=1@40,until=55"]["shape"] == "transient"
    assert got["sensor.y=1@40,until=55"]["until_s"] == 55.0
    assert got["sensor.x:stuck@40"]["kind"] == "stuck" and got["sensor.x:stuck@40"]["magnitude"] is None
    assert got["motor.rl:open@30"]["kind"] == "open"
    assert got["wheel.fl:radius=0.9@30"] == {
        "location": "wheel.fl", "kind": "radius", "magnitude": 0.9, "onset_s": 30.0,
        "shape": "step", "ramp_s": None, "until_s": None, "period_s": None, "duty": None}


def test_todays_form_keeps_its_meaning():
    f = parse_fault_spec("input.left=-1.0@30")
    assert f == FaultSpec("input.left", -1.0, 30.0) and f.kind == "offset"
    assert str(f) == "input.left=-1@30"
    assert [f.value(t) for t in (29.99, 30.0, 1e6)] == [0.0, -1.0, -1.0]


def test_time_shapes():
    ramp = parse_fault_spec("sensor.psi=0.2@30,ramp=20")
    assert [ramp.value(t) for t in (29.0, 30.0, 40.0, 50.0, 80.0)] == pytest.approx(
        [0.0, 0.0, 0.1, 0.2, 0.2], abs=1e-15)
    gain = parse_fault_spec("motor.fr:gain=0.5@10,ramp=10")
    assert [gain.size(t) for t in (10.0, 15.0, 20.0, 30.0)] == pytest.approx([1.0, 0.75, 0.5, 0.5])
    burst = parse_fault_spec("input.right=-1@30,period=4,duty=0.5")
    t = np.round(np.arange(2900, 4000) * 0.01, 9)
    on = np.array([burst.active(x) for x in t])
    assert not on[t < 30].any()
    expect = (t >= 30) & (((t - 30) % 4) < 2 - 1e-9)
    assert np.array_equal(on, expect)
    # tick times carry rounding (k * 0.01): the bursts start and end on the ticks they name
    tk = np.arange(4000) * 0.01
    on = np.array([burst.active(x) for x in tk])
    starts = tk[1:][on[1:] & ~on[:-1]]
    assert np.allclose(starts, [30, 34, 38]) and np.allclose(tk[1:][~on[1:] & on[:-1]], [32, 36])
    assert burst.intervals(40.0) == [(30.0, 32.0), (34.0, 36.0), (38.0, 40.0)]
    transient = parse_fault_spec("sensor.y=1@40,until=55")
    assert [transient.value(t) for t in (39.9, 40.0, 54.99, 55.0)] == [0.0, 1.0, 1.0, 0.0]
    assert transient.intervals(100.0) == [(40.0, 55.0)]


@pytest.mark.parametrize("text, expect", [
    ("sensor.x:stuck=1@40", "takes no value"),
    ("sensor.y:dropout=0@35", "takes no value"),
    ("motor.rl:open=1@30", "takes no value"),
    ("sensor.r:gain=0@30", "must not be 0"),
    ("input.left:gain=0@30", "must not be 0"),
    ("sensor.r:gain=nan@30", "magnitude 'nan'"),
    ("motor.fr:gain=0@30", "must be > 0"),
    ("motor.fl:resistance=-2@30", "must be > 0"),
    ("wheel.fl:radius=0@30", "must be > 0"),
    ("sensor.u:noise=0@30", "must be > 0"),
    ("input.right=-1@30,period=4,duty=0", "duty must lie in (0, 1]"),
    ("input.right=-1@30,period=4,duty=1.5", "duty must lie in (0, 1]"),
    ("input.right=-1@30,period=4", "needs both period and duty"),
    ("input.right=-1@30,duty=0.5", "needs both period and duty"),
    ("input.right=-1@30,period=0,duty=0.5", "period must be > 0"),
    ("sensor.y=1@40,until=30", "must be after the onset"),
    ("sensor.y=1@40,until=40", "must be after the onset"),
    ("sensor.x:stuck@40,ramp=5", "ramp does not fit the kind stuck"),
    ("motor.rl:open@30,ramp=5", "ramp does not fit the kind open"),
    ("sensor.x=1@30,ramp=0", "ramp must be > 0"),
    ("sensor.x:sticky@40", "unknown fault kind 'sticky'"),
    ("input.left:dropout@40", "unknown fault kind 'dropout' for input.left"),
    ("motor.fl:radius=0.9@30", "unknown fault kind 'radius' for motor.fl"),
    ("motor.fx:open@30", "unknown fault location 'motor.fx'"),
    ("wheel.front:radius=0.9@30", "unknown fault location 'wheel.front'"),
    ("motor.fl=0.5@30", "needs a kind"),
    ("sensor.r:gain@30", "needs a value"),
    ("sensor.x=1@30,lag=2", "unknown fault option 'lag=2'"),
    ("sensor.x=1@30,ramp=2,ramp=3", "given twice"),
    ("sensor.x=1@30,until=abc", "until 'abc'"),
    ("sensor.x=1@30,", "empty option"),
    ("sensor.x:=1@30", "no kind after ':'"),
    ("sensor.x@30", "malformed fault"),
])
def test_bad_specs(text, expect):
    with pytest.raises(FaultSpecError) as e:
        parse_fault_spec(text)
    msg = str(e.value)
    assert expect in msg and "\n" not in msg, msg


def test_two_faults_on_one_location_at_one_time_are_refused():
    a = parse_fault_spec("sensor.x=1@10,until=20")
    check_onsets([a, parse_fault_spec("sensor.x:stuck@20")], 100.0)       # one after the other
    check_onsets([a, parse_fault_spec("sensor.y:stuck@12")], 100.0)       # another location
    check_onsets([parse_fault_spec("motor.fl:open@5"), parse_fault_spec("input.left=-1@5")], 100.0)
    for b in ("sensor.x:gain=2@15", "sensor.x=1@5,until=11", "sensor.x:noise=0.1@0"):
        with pytest.raises(FaultSpecError, match="at the same time"):
            check_onsets([a, parse_fault_spec(b)], 100.0)
    with pytest.raises(FaultSpecError, match="must start after 0 s"):
        check_onsets([parse_fault_spec("sensor.y:dropout@0")], 100.0)


def test_toml_takes_the_same_fields():
    text = """duration_s = 20
waypoints = [[5, 0]]
[[faults]]
location = "sensor.psi"
magnitude = 0.2
onset_s = 3
ramp_s = 5
[[faults]]
location = "motor.rl"
kind = "open"
onset_s = 4
until_s = 9
[[faults]]
location = "input.right"
magnitude = -1
onset_s = 2
period_s = 4
duty = 0.5
"""
    s = scenario.from_toml_text(text, "mine.toml")
    assert [str(f) for f in s.faults] == ["sensor.psi=0.2@3,ramp=5", "motor.rl:open@4,until=9",
                                          "input.right=-1@2,period=4,duty=0.5"]
    assert s.to_dict()["faults"][1] == {"location": "motor.rl", "kind": "open", "magnitude": None,
                                        "onset_s": 4.0, "shape": "transient", "ramp_s": None,
                                        "until_s": 9.0,
                                        "period_s": None, "duty": None}
    for bad, expect in [('kind = "stuck"\nmagnitude = 1.0', "takes no value"),
                        ('kind = 3\nmagnitude = 1.0', "kind must be a string"),
                        ('magnitude = 1.0\nduty = 2.0\nperiod_s = 1.0', "duty must lie"),
                        ('magnitude = 1.0\nlag_s = 1.0', "unknown key faults[0].'lag_s'")]:
        with pytest.raises(scenario.ScenarioError, match=re.escape(expect)):
            scenario.from_toml_text(f'waypoints = [[5, 0]]\n[[faults]]\nlocation = "sensor.x"\n'
                                    f'onset_s = 3\n{bad}\n', "bad.toml")


# ---------------------------------------------------------------------- effects in the runs

def _after(r, t0=ONSET, t1=math.inf):
    return (r.t >= t0) & (r.t < t1)


@pytest.mark.parametrize("spec", TABLE)
def test_each_fault_changes_nothing_before_its_onset_and_something_after(spec, nominal):
    """Before the onset the run is the fault-free one to the bit (the fault draws no random
    number and writes nothing into the model before it); after it, the logged signals differ."""
    r = _run(SHORT[spec])
    before = r.t < ONSET
    for a, b in ((r.x, nominal.x), (r.y, nominal.y), (r.u, nominal.u), (r.u_a, nominal.u_a),
                 (r.motor_force, nominal.motor_force)):
        assert np.array_equal(a[before], b[before])
    after = ~before
    assert not np.array_equal(r.y[after], nominal.y[after], equal_nan=True) \
        or not np.array_equal(r.u_a[after], nominal.u_a[after])


def test_incipient_offset_ramps(nominal):
    r = _run(SHORT["sensor.psi=0.2@30,ramp=20"])
    f = r.y[:, 5] - r.x[:, 5]
    expect = np.where(r.t >= ONSET, 0.2 * np.clip((r.t - ONSET) / 4.0, 0.0, 1.0), 0.0)
    assert np.abs(f - expect).max() < 1e-12     # ideal sensors: y = x + f exactly, rounding aside
    assert np.array_equal(r.y[:, :5], r.x[:, :5])


def test_intermittent_input_offset():
    r = _run(SHORT["input.right=-1@30,period=4,duty=0.5"])
    d = r.u_a[:, 1] - r.u[:, 1]
    on = np.array([parse_fault_spec(SHORT["input.right=-1@30,period=4,duty=0.5"]).active(t)
                   for t in r.t])
    assert np.allclose(d[on], -1.0, atol=1e-12) and np.array_equal(d[~on], np.zeros((~on).sum()))
    assert on.sum() == pytest.approx(0.5 * (DURATION - ONSET) / 0.01, abs=2)   # 2 s of every 4
    assert np.array_equal(r.u_a[:, 0], r.u[:, 0])


def test_transient_sensor_offset():
    r = _run(SHORT["sensor.y=1@40,until=55"])
    f = r.y[:, 4] - r.x[:, 4]
    window = _after(r, ONSET, 10.0)
    assert np.allclose(f[window], 1.0, atol=1e-12) and np.array_equal(f[~window], np.zeros((~window).sum()))


def test_stuck_sensor_repeats_its_value_at_the_onset():
    r = _run(SHORT["sensor.x:stuck@40"])
    k = int(np.searchsorted(r.t, ONSET))
    assert np.all(r.y[k:, 3] == r.x[k, 3])
    assert np.ptp(r.x[k:, 3]) > 1.0             # the rover moved on (metres)
    assert np.array_equal(r.y[:k, 3], r.x[:k, 3])


def test_dropout_is_nan_and_the_run_goes_on():
    r = _run(SHORT["sensor.y:dropout@35"])
    after = _after(r)
    assert np.isnan(r.y[after, 4]).all() and np.isfinite(r.y[~after, 4]).all()
    assert np.isfinite(np.delete(r.y, 4, axis=1)).all() and np.isfinite(r.u).all()
    assert np.isfinite(r.x).all() and len(r.t) == round(DURATION / 0.01)


def test_sensor_gain():
    r = _run(SHORT["sensor.r:gain=0.8@30"])
    after = _after(r)
    assert np.array_equal(r.y[after, 2], 0.8 * r.x[after, 2])
    assert np.array_equal(r.y[~after, 2], r.x[~after, 2])


def test_extra_noise_has_its_sigma_and_leaves_the_sensors_own_noise_alone():
    s = _base(noise="default", seed=4)
    healthy = runner.run(s, onboard=False)
    spec = parse_fault_spec(SHORT["sensor.u:noise=0.1@30"])
    r = runner.run(s.replace(faults=(spec,)), onboard=False)
    after = _after(r)
    # the fault's draws come from a child stream: the sensors' own noise is the fault-free
    # run's, so before the onset everything and after it y - x of the other channels (the
    # states differ once the controller sees the noise) carry the same noise
    sigma = np.array([0.02, 0.02, 0.002, 0.01, 0.01, 0.005])
    assert np.array_equal(r.y[~after], healthy.y[~after])
    own = (r.y - r.x)[after][:, 1:]
    # (x + n) - x rounds at the ulp of x (below 1e-14 for |x| < 20 m): the same draws
    assert np.abs(own - (healthy.y - healthy.x)[after][:, 1:]).max() < 1e-12
    assert np.abs(own).max() > 1e-3
    extra = (r.y - r.x)[after, 0]
    n = int(after.sum())
    total = math.hypot(0.1, sigma[0])   # the sensor's 0.02 m/s and the fault's 0.1, independent
    # the sample standard deviation of n = 800 normal draws: relative standard error
    # 1/sqrt(2n) = 2.5 %; 4 of them
    assert abs(extra.std() / total - 1.0) < 4.0 / math.sqrt(2 * n)
    assert abs(extra.mean()) < 4.0 * total / math.sqrt(n)


def test_noise_fault_run_is_a_pure_function_of_scenario_and_seed(tmp_path):
    from mujoco_rover.cli import main
    args = ["run", "paper-nominal", "--duration", "10", "--fault", "sensor.u:noise=0.1@4",
            "--fault", "sensor.x:stuck@6", "--seed", "3", "--no-plots"]
    assert main([*args, "--out", str(tmp_path / "a")]) == 0
    assert main([*args, "--out", str(tmp_path / "b")]) == 0
    a = (tmp_path / "a" / "timeseries.csv").read_bytes()
    assert a == (tmp_path / "b" / "timeseries.csv").read_bytes()
    assert main([*args[:-3], "--seed", "4", "--no-plots", "--out", str(tmp_path / "c")]) == 0
    assert a != (tmp_path / "c" / "timeseries.csv").read_bytes()


def test_input_gain():
    r = _run(SHORT["input.left:gain=0.7@30"])
    after = _after(r)
    assert np.allclose(r.u_a[after, 0], 0.7 * r.u[after, 0], rtol=0, atol=1e-15)
    assert np.abs(r.u[after, 0]).max() * 0.7 < 12.0       # no clip hides it
    assert np.array_equal(r.u_a[~after, 0], r.u[~after, 0])


def test_stuck_input_repeats_the_command_at_the_onset():
    r = _run("input.left:stuck@6,until=9")
    k, k1 = np.searchsorted(r.t, (ONSET, 9.0))
    assert np.all(r.u_a[k:k1, 0] == r.u[k, 0]) and np.ptp(r.u[k:k1, 0]) > 0.1
    assert np.array_equal(r.u_a[k1:, 0], r.u[k1:, 0])


def _wheel(name: str) -> int:
    return WHEEL_NAMES.index(name)


def _fit_motor_law(r, wheel: str, side: int, sel):
    """Least-squares ``force = a V - b (gear qdot)`` on the ticks ``sel``: (a, b)."""
    i = _wheel(wheel)
    A = np.column_stack([r.u_a[sel, side], -GEAR * r.wheel_speed[sel, i]])
    (a, b), *_ = np.linalg.lstsq(A, r.motor_force[sel, i], rcond=None)
    return a, b


def test_open_motor_gives_no_force():
    r = _run(SHORT["motor.rl:open@30"])
    after = _after(r)
    i = _wheel("rl")
    assert np.all(r.motor_force[after, i] == 0.0)
    assert np.abs(r.motor_force[~after, i]).min() > 0.0
    assert np.abs(r.motor_force[after][:, [_wheel(w) for w in ("fl", "fr", "rr")]]).min() > 0.0


@pytest.mark.parametrize("spec, wheel, side, k_factor, r_factor", [
    ("motor.fr:gain=0.5@45", "fr", 1, 0.5, 1.0),
    ("motor.fl:resistance=2@30", "fl", 0, 1.0, 2.0),
])
def test_motor_faults_follow_the_dcmotor_law_in_the_run(spec, wheel, side, k_factor, r_factor):
    """force = K/R V - K^2/R gear qdot: fitted on the logged voltage, wheel speed and force.
    The speed is the one after the tick's last physics step, the force from before it: the
    law holds to one physics step's change of speed: fit errors measured up to 0.44 %, so 1 %
    (a factor 0.5 or 2 on either coefficient is 50 to 300 % away)."""
    r = _run(SHORT[spec])
    after, before = _after(r, ONSET + 0.05), r.t < ONSET
    a0, b0 = _fit_motor_law(r, wheel, side, before & (r.t > 1.0))
    a, b = _fit_motor_law(r, wheel, side, after)
    k, res = K0 * k_factor, R0 * r_factor
    assert a0 == pytest.approx(K0 / R0, rel=1e-2) and b0 == pytest.approx(K0 ** 2 / R0, rel=1e-2)
    assert a == pytest.approx(k / res, rel=1e-2) and b == pytest.approx(k ** 2 / res, rel=1e-2)


def test_wheel_radius_fault_runs_and_changes_the_path(nominal):
    r = _run(SHORT["wheel.fl:radius=0.9@30"])
    after = _after(r)
    assert np.abs(r.x[after, 3:5] - nominal.x[after, 3:5]).max() > 0.01   # metres


# ------------------------------------------------------- model faults written into mjModel

def _forward(plant: MujocoPlant, wheel: str, volts: float, qdot: float) -> float:
    m, d = plant.model, plant.data
    mujoco.mj_resetData(m, d)
    a = plant._motor_ids[_wheel(wheel)]
    d.ctrl[:] = 0.0
    d.ctrl[a] = volts
    d.qvel[plant._wheel_dofs[_wheel(wheel)]] = qdot
    mujoco.mj_forward(m, d)
    return float(d.actuator_force[a])


@pytest.mark.parametrize("state, wheel, k, res", [
    (ModelFaultState(), "fr", K0, R0),
    (ModelFaultState(torque_constant=(1, 0.5, 1, 1)), "fr", 0.5 * K0, R0),
    (ModelFaultState(resistance=(2, 1, 1, 1)), "fl", K0, 2 * R0),
    (ModelFaultState(torque_constant=(1, 1, 0, 1)), "rl", 0.0, R0),
])
def test_dcmotor_law_at_a_given_voltage_and_speed(state, wheel, k, res):
    """The stateless dcmotor: force = K/R V - K^2/R gear qdot (actuator space), exactly as
    written into actuator_gainprm[:, :2] = [R, K]."""
    p = MujocoPlant(0.01)
    p.set_model_faults(state)
    stall = _forward(p, wheel, 12.0, 0.0)
    assert stall == pytest.approx(k / res * 12.0, rel=1e-12, abs=1e-15)
    emf = _forward(p, wheel, 0.0, 10.0)
    assert emf == pytest.approx(-(k * k / res) * GEAR * 10.0, rel=1e-12, abs=1e-15)
    healthy = [w for w in WHEEL_NAMES if w != wheel]
    assert [_forward(p, w, 12.0, 0.0) for w in healthy] == pytest.approx([K0 / R0 * 12] * 3, rel=1e-12)
    p.reset()                                                     # the model as compiled again
    assert _forward(p, wheel, 12.0, 0.0) == pytest.approx(K0 / R0 * 12.0, rel=1e-12)


def test_gain_halves_the_stall_torque():
    p = MujocoPlant(0.01)
    full = _forward(p, "fr", 7.0, 0.0)
    p.set_model_faults(ModelFaultState(torque_constant=(1, 0.5, 1, 1)))
    assert _forward(p, "fr", 7.0, 0.0) == pytest.approx(0.5 * full, rel=1e-12)


def test_radius_writes_the_geom_and_its_bounds_and_scales_the_rolling_speed():
    """Four wheels at 0.9 of their radius, 6 V on both sides for 6 s: the rover rolls at 0.9 of
    the speed per wheel spin (u / mean wheel speed over the last 2 s; both measured 0.1 %
    below the radius: the wheels slip that much at this speed)."""
    def roll(factor):
        p = MujocoPlant(0.01)
        p.set_model_faults(ModelFaultState(radius=(factor,) * 4))
        rows = []
        for _ in range(600):
            x = p.step(np.array([6.0, 6.0]))
            rows.append((x[0], np.mean(p.motor_readings()[4:])))
        rows = np.array(rows[-200:])
        return p, float(np.mean(rows[:, 0] / rows[:, 1]))
    p0, per_spin0 = roll(1.0)
    p, per_spin = roll(0.9)
    g = p._wheel_geoms
    assert np.allclose(p.model.geom_size[g, 0], 0.9 * 0.098, rtol=1e-15)
    assert np.allclose(p.model.geom_rbound[g], 0.9 * 0.098, rtol=1e-15)    # mj_setConst's
    assert np.allclose(p.model.geom_aabb[g, 3:], 0.9 * 0.098, rtol=1e-15)
    assert per_spin0 == pytest.approx(0.098, rel=2e-3)
    assert per_spin / per_spin0 == pytest.approx(0.9, abs=1e-3)    # measured 0.89987
    p.reset()
    assert np.allclose(p.model.geom_size[g, 0], 0.098, rtol=0)


def test_one_wheel_radius_in_the_plant_leaves_the_others():
    p = MujocoPlant(0.01)
    p.set_model_faults(ModelFaultState(radius=(0.9, 1, 1, 1)))
    sizes = p.model.geom_size[p._wheel_geoms, 0]
    assert sizes[0] == pytest.approx(0.0882) and np.all(sizes[1:] == 0.098)


def test_model_faults_refused_on_the_analytic_plant():
    from mujoco_rover.plant import PlantConfigError
    with pytest.raises(PlantConfigError, match="need the MuJoCo plant"):
        runner.run(_base(faults=(parse_fault_spec("motor.rl:open@3"),)),
                   plant_factory=runner.analytic_plant, onboard=False)


def test_schedule_needs_the_generator_for_noise():
    with pytest.raises(ValueError, match="random generator"):
        FaultSchedule([parse_fault_spec("sensor.u:noise=0.1@3")])


# ------------------------------------------------------------------ missing data onboard

@pytest.fixture(scope="module")
def dropout_run():
    """sensor.y:dropout at 6 s of a 14 s serpentine, with the onboard FDI."""
    return runner.run(_base(faults=(parse_fault_spec("sensor.y:dropout@6"),)))


def test_dropout_residual_chain(dropout_run, tmp_path):
    r = dropout_run
    after = _after(r)
    ex = r.extra
    assert np.isnan(ex["r_y.y"][after]).all() and np.isnan(ex["r_y_ol.y"][after]).all()
    assert np.isfinite(ex["r_y.y"][~after]).all()
    for c in ("u", "v", "r", "x", "psi"):              # the others go on
        assert np.isfinite(ex[f"r_y.{c}"]).all() and np.isfinite(ex[f"r_y_ol.{c}"]).all(), c
    assert np.isfinite(ex["r_u.left"][:-1]).all()      # the position plays no part in GENISA
    # the model holds the last valid measurement: its prediction of y goes on
    assert np.isfinite(ex["yhat.y"]).all() and np.isfinite(ex["yhat_ol.y"]).all()
    d = output.diagnose(r)
    assert d["sensors_stopped"] == [{"channel": "y", "since_s": 6.0, "resumed_s": None,
                                     "missing_ticks": int(after.sum())}]
    assert d["faults_injected"][0]["kind"] == "dropout"
    assert "r_y.y" in d["residuals"] and d["residuals"]["r_y.y"]["fired_s"] is None
    # no silent failure: the stop is a finding with its alarm within 0.5 s (issue 30)
    assert d["alarm"]["raised"] and 6.0 < d["alarm"]["first_s"] <= 6.5, d["alarm"]
    assert [(f["location"], f["kind"], f["onset_s"]) for f in d["diagnosis"]] == \
        [("sensor.y", "dropout", 6.0)]
    output.write_run(r, tmp_path, plots=True)           # NaN goes into the CSV and figures
    import csv
    with open(tmp_path / "timeseries.csv") as fh:
        rows = list(csv.reader(fh))
    col = rows[0].index("y.y")
    k = int(np.searchsorted(r.t, ONSET))
    assert {row[col] for row in rows[1 + k:]} == {"nan"} and rows[k][col] != "nan"
    assert (tmp_path / "detector.png").is_file()


def _tick_columns(Y, U):
    fdi = OnboardFDI(calibration.default_params(), 0.01)
    for y, u in zip(Y, U):
        fdi.step(y, u)
    return fdi.columns()


@pytest.mark.parametrize("channel", [4, 0])
def test_dropout_tick_form_and_one_pass_form_agree(dropout_run, channel):
    """The onboard chain with a channel of y missing from 6 s, tick by tick and in one pass:
    NaN in the same places, the same numbers elsewhere (the open-loop model to the bit, the
    rest as tests/test_batch.py bounds them). Channel 0 (u) is a velocity GENISA inverts: its
    input residuals are NaN from the dropout on."""
    Y = dropout_run.y.copy()
    if channel != 4:
        Y[:, 4] = dropout_run.x[:, 4]
        Y[dropout_run.t >= ONSET, channel] = np.nan
    U = dropout_run.u
    ref = _tick_columns(Y, U)
    cols, _ = fdi_columns(calibration.default_params(), 0.01, Y, U)
    assert cols.keys() == ref.keys()
    for k in cols:
        assert np.array_equal(np.isnan(cols[k]), np.isnan(ref[k])), k
    for k in (k for k in cols if k.startswith("yhat_ol.")):
        assert np.array_equal(cols[k], ref[k], equal_nan=True), k
    conv = ref["genisa.converged"].astype(bool) & cols["genisa.converged"].astype(bool)
    for side in ("left", "right"):
        d = np.abs(cols[f"uhat.{side}"] - ref[f"uhat.{side}"])[conv]
        assert np.nanmax(d) < 1e-8, (side, np.nanmax(d))
    for name, bound in (("x", 1e-7), ("y", 1e-7), ("psi", 1e-8)):
        assert np.nanmax(np.abs(cols[f"yhat.{name}"] - ref[f"yhat.{name}"])) < bound, name
    after = dropout_run.t >= ONSET
    name = ("u", "v", "r", "x", "y", "psi")[channel]
    assert np.isnan(cols[f"r_y.{name}"][after]).all()
    if channel == 0:
        assert np.isnan(cols["r_u.left"][after[1:].nonzero()[0][0]:]).all()
        assert np.isfinite(cols["r_u.left"][:int(ONSET / 0.01) - 1]).all()


def test_a_first_measurement_must_be_complete():
    Y = np.zeros((4, 6))
    Y[0, 2] = np.nan
    with pytest.raises(ValueError, match="first measurement"):
        fdi_columns(calibration.default_params(), 0.01, Y, np.zeros((4, 2)))
    fdi = OnboardFDI(calibration.default_params(), 0.01)
    with pytest.raises(ValueError, match="first measurement"):
        fdi.step(Y[0], [0.0, 0.0])


# ------------------------------------------------------------------------- shown in figures

def test_figures_shade_each_faults_active_intervals():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mujoco_rover.plots import shade_faults
    faults = [parse_fault_spec("input.right=-1@6,period=4,duty=0.5"),
              parse_fault_spec("sensor.y=1@5,until=8")]
    fig, ax = plt.subplots()
    drawn = shade_faults(ax, faults, 14.0)
    assert drawn == [(6.0, 8.0), (10.0, 12.0), (5.0, 8.0)]
    spans = [p for p in ax.patches if p.get_gid() == "fault_span"]
    assert len(spans) == 3
    labels = [p.get_label() for p in spans if p.get_label() and not p.get_label().startswith("_")]
    assert labels == ["offset: input.right=-1@6,period=4,duty=0.5", "offset: sensor.y=1@5,until=8"]
    plt.close(fig)
    # an intermittent fault of more bursts than MAX_SPANS: its whole span, hatched
    fig, ax = plt.subplots()
    (span,) = shade_faults(ax, [parse_fault_spec("sensor.x:dropout@1,period=0.1,duty=0.5")], 40.0)
    assert span == pytest.approx((1.0, 39.95))       # the last burst ends at 39.95 s
    assert [p.get_hatch() for p in ax.patches] == ["//"]
    plt.close(fig)


def test_video_chart_shades_the_spans():
    from matplotlib.figure import Figure
    from mujoco_rover import video
    faults = [parse_fault_spec(s).to_dict() for s in ("motor.rl:open@6,until=9",
                                                       "sensor.x:stuck@5,period=2,duty=0.25")]
    run = video._Run(name="x", dt=0.01, n=1400, cols={}, waypoints=np.zeros((1, 2)),
                     acceptance_m=1.0, faults=faults, thresholds={}, windows={}, alarm_s=None,
                     findings=[])
    ax = Figure().subplots()
    patches = video._Chart._fault_spans(ax, run)
    extents = [(round(p.get_x(), 9), round(p.get_x() + p.get_width(), 9)) for p in patches]
    assert extents == [(6.0, 9.0), (5.0, 5.5), (7.0, 7.5), (9.0, 9.5), (11.0, 11.5), (13.0, 13.5)]
    assert video._fault_label(faults[0]) == "motor.rl:open@6,until=9"
    assert video._fault_active(faults[1], 5.4) and not video._fault_active(faults[1], 5.6)
    # an older summary.json record (three keys and a shape) still reads as its offset step
    old = {"location": "input.left", "magnitude": -1.0, "onset_s": 30.0, "shape": "step"}
    assert video._fault_label(old) == "input.left=-1@30" and video._fault_active(old, 30.0)
