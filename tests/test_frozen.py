"""A sensor that latches its reading (kind ``stuck``) is named from the reading itself
(:func:`analytic_model.evaluation._frozen`): its residual fired while the measurement repeated
bit for bit at its own sample period, which no sensor noise and no motion of the rover does.

The rule on synthetic logs (fast), then on runs: with ``default`` sensors (every channel each
tick) and with the ``field`` GNSS (10 Hz, held between samples), the finding is the channel,
kind ``stuck``, dated at the latch and decided within the isolation window of the alarm.
"""

from __future__ import annotations

import numpy as np
import pytest

from analytic_model import evaluation
from mujoco_rover import output, runner, scenario
from mujoco_rover.faults import parse_fault_spec

DT = 0.01
N = 3000
K0 = int(evaluation.WARMUP_S / DT)
#: the repeat's persistence, ticks (two samples of the slowest sensor)
N_REP = int(round(evaluation.DROPOUT_S / DT))


def _moving(held: bool = False, seed: int = 0) -> np.ndarray:
    """A reading that moves and is noisy; ``held``: sampled every 10 ticks and held."""
    rng = np.random.default_rng(seed)
    y = 0.5 * np.arange(N) * DT + 0.01 * rng.standard_normal(N)
    if held:
        y = y[(np.arange(N) // 10) * 10]
    return y


def _frozen(y, fired_k, k_alarm, held=(), fired="r_y.y", n=N):
    extra = {"y.y": y[:n], evaluation.HELD_KEY: tuple(held)}
    t = np.arange(N)[:n] * DT
    return evaluation._frozen(extra, ("r_y.y",), {fired: fired_k}, t, k_alarm, K0,
                              k_alarm + int(evaluation.ISOLATION_WINDOW_S / DT))


def test_a_latched_reading_is_found_at_its_latch():
    # the sensor latches the reading of the fault's first tick (mujoco_rover.faults)
    y = _moving()
    y[1000:] = y[1000]
    assert _frozen(y, 1200, 1200) == [("r_y.y", 1000, 1200)]


def test_the_repeat_must_persist_after_the_residual_fired():
    # latched just before the alarm: decided once the repeat has lasted DROPOUT_S
    y = _moving()
    y[1195:] = y[1195]
    assert _frozen(y, 1200, 1200) == [("r_y.y", 1195, 1195 + N_REP)]


def test_a_repeat_short_of_the_persistence_asks_for_a_second_evaluation():
    # the log ends 5 ticks into the repeat: nothing found yet, and the verdict is to be taken
    # again at the tick the repeat would persist (the onboard stream has no other trigger)
    y = _moving()
    y[1195:] = y[1195]
    t = np.arange(1201) * DT
    found, pending = evaluation._latches({"y.y": y[:1201]}, ("r_y.y",), {"r_y.y": 1200}, t,
                                         1200, K0, 1500)
    assert found == [] and pending == 1195 + N_REP


def test_no_residual_fired_no_finding():
    y = _moving()
    y[1000:] = y[1000]
    assert _frozen(y, 1200, 1200, fired="r_y.x") == []


@pytest.mark.parametrize("seed", range(5))
def test_noise_never_repeats(seed):
    assert _frozen(_moving(seed=seed), 1200, 1200) == []


def test_a_held_channel_is_compared_over_its_sample_period():
    # a 10 Hz channel repeats 9 ticks in 10 while it works: compared with the reading one
    # period before, it never repeats; latched, it does, dated at the sample it holds
    y = _moving(held=True)
    assert _frozen(y, 1200, 1200, held=("r_y.y",)) == []
    y[1000:] = y[1000]
    assert _frozen(y, 1200, 1200, held=("r_y.y",)) == [("r_y.y", 1000, 1200)]


def test_a_channel_that_stopped_is_not_latched():
    y = _moving()
    y[1000:] = np.nan
    assert _frozen(y, 1200, 1200) == []


def test_only_the_first_decision_is_read():
    # two channels latched at different times: the verdict is the first one's, at its tick,
    # and reads nothing after it (a log cut there gives the same)
    rng = np.random.default_rng(3)
    t = np.arange(N) * DT
    ys = {c: 0.5 * t + 0.01 * rng.standard_normal(N) for c in ("x", "y")}
    ys["x"][1000:] = ys["x"][1000]
    ys["y"][1300:] = ys["y"][1300]
    extra = {f"y.{c}": ys[c] for c in ys}
    mon = ("r_y.x", "r_y.y")
    fired = {"r_y.x": 1100, "r_y.y": 1350}
    want = [("r_y.x", 1000, 1100)]
    end = 1100 + int(evaluation.ISOLATION_WINDOW_S / DT)
    assert evaluation._frozen(extra, mon, fired, t, 1100, K0, end) == want
    cut = {k: v[:1101] for k, v in extra.items()}
    assert evaluation._frozen(cut, mon, {"r_y.x": 1100}, t[:1101], 1100, K0, end) == want


def _diagnose(spec: str, noise: str) -> dict:
    s = scenario.bundled("paper-nominal").replace(duration_s=45.0, noise=noise, seed=11,
                                                  faults=(parse_fault_spec(spec),))
    return output.diagnose(runner.run(s))


@pytest.mark.slow
@pytest.mark.parametrize("spec,noise", [
    ("sensor.x:stuck@30", "default"), ("sensor.y:stuck@30", "default"),
    ("sensor.psi:stuck@30", "default"), ("sensor.u:stuck@30", "default"),
    ("sensor.x:stuck@30", "field"), ("sensor.psi:stuck@30", "field")])
def test_a_stuck_sensor_is_named_stuck_at_its_latch(spec, noise):
    d = _diagnose(spec, noise)
    f = parse_fault_spec(spec)
    assert d["alarm"]["raised"] and d["alarm"]["first_s"] >= 30.0
    (x,) = d["diagnosis"]
    assert (x["location"], x["kind"]) == (f.location, "stuck"), d["diagnosis"]
    # the latch is dated at the sample it holds: the onset's tick, or for the field GNSS (10 Hz,
    # held) its last sample at or before the onset
    period = 0.1 if noise == "field" and f.location != "sensor.u" else 0.0
    assert 30.0 - period - 1e-9 <= x["onset_s"] <= 30.0 + 1e-9
    # decided within the isolation window of the alarm (the repeat has persisted by then)
    assert x["decided_s"] <= d["alarm"]["first_s"] + evaluation.ISOLATION_WINDOW_S
