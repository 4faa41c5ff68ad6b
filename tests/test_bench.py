"""The benchmark tool (issue 7): structure of its result, table and command; no timing assertions
(speed is measured by ``mujoco-rover bench``, not asserted by tests)."""

from __future__ import annotations

import argparse
import json
import math
import statistics

import numpy as np
import pytest

from mujoco_rover import bench, runner, scenario
from mujoco_rover.plant import MujocoPlant

DURATION = 2.0
SCENARIO = "paper-nominal"  # no fault onset inside a 2 s run


@pytest.fixture(scope="module")
def result():
    return bench.run_bench(repeats=2, scenario_name=SCENARIO, duration_s=DURATION)


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def test_machine_and_config(result):
    assert result["schema"] == bench.SCHEMA
    m = result["machine"]
    for k in ("platform", "python", "implementation", "mujoco", "numpy", "date"):
        assert isinstance(m[k], str) and m[k]
    assert isinstance(m["cpu_count"], int) and m["cpu_count"] >= 1
    from analytic_model.onboard import kernel
    assert m["onboard_kernels"] == ("numba" if kernel.load() else "cpython")
    for k in ("loadavg_start", "loadavg_end"):
        assert len(m[k]) == 3 and all(_finite(x) for x in m[k])
    c = result["config"]
    assert c["scenario"] == SCENARIO and c["duration_s"] == pytest.approx(DURATION)
    assert c["ticks"] == 200 and c["nstep_per_tick"] == 10 and c["physics_steps"] == 2000
    assert c["physics_timestep_s"] == pytest.approx(0.001)
    assert c["repeats"] == 2
    assert sorted(c["order"]) == sorted(bench.MEASUREMENTS)
    assert c["shell_command"][-4:] == ["--out", "TMP", "--duration", repr(DURATION)]
    assert "--no-plots" in c["shell_command"]


def test_measurements_finite_with_every_repeat(result):
    ms = result["measurements"]
    assert set(ms) == set(bench.MEASUREMENTS)
    for name, e in ms.items():
        assert len(e["repeats"]) == 2, name
        assert all(_finite(x) and x > 0 for x in e["repeats"]), name
        assert e["median"] == pytest.approx(statistics.median(e["repeats"])), name
        if e["unit"] == "s":
            assert len(e["cpu_repeats"]) == 2 and all(_finite(x) for x in e["cpu_repeats"])
            assert e["cpu_median"] == pytest.approx(statistics.median(e["cpu_repeats"]))
            assert e["sim_s_per_wall_s"] == pytest.approx(DURATION / e["median"])
        else:
            assert e["unit"] == "MB" and name == "pipeline_peak_rss"
    for name in ("bare_physics_constant", "bare_physics_replay"):
        assert ms[name]["steps_per_s"] == pytest.approx(2000 / ms[name]["median"])
    for name in ("pipeline", "pipeline_no_fdi", "fdi_alone", "fdi_ticks", "onboard_ticks",
                 "pipeline_fdir"):
        assert ms[name]["us_per_tick"] == pytest.approx(1e6 * ms[name]["median"] / 200)
    rss = ms["pipeline_peak_rss"]
    assert 0 < rss["import_rss_mb"]["median"] <= rss["median"]
    assert rss["source"] == "VmHWM"
    assert rss["target"] == {"comparison": "<", "value": 250.0, "met": rss["median"] < 250.0}


def test_ratios_are_ratios_of_the_medians(result):
    ms, rs = result["measurements"], result["ratios"]
    pairs = {
        "pipeline_over_bare_replay": ("pipeline", "bare_physics_replay"),
        "pipeline_over_bare_constant": ("pipeline", "bare_physics_constant"),
        "pipeline_no_fdi_over_bare_replay": ("pipeline_no_fdi", "bare_physics_replay"),
        "pipeline_fdir_over_bare_replay": ("pipeline_fdir", "bare_physics_replay_fdir"),
        "shell_pipeline_over_shell_bare": ("shell_pipeline", "shell_bare_replay"),
        "shell_pipeline_over_shell_bare_constant": ("shell_pipeline", "shell_bare_constant"),
    }
    for key, (num, den) in pairs.items():
        r = rs[key]
        assert (r["numerator"], r["denominator"]) == (num, den)
        assert r["value"] == pytest.approx(ms[num]["median"] / ms[den]["median"])
        assert r["cpu_value"] == pytest.approx(ms[num]["cpu_median"] / ms[den]["cpu_median"])
        assert r["per_repeat"] == pytest.approx([a / b for a, b in zip(ms[num]["repeats"], ms[den]["repeats"])])
        t = r["target"]
        if key == "pipeline_no_fdi_over_bare_replay":
            assert t is None
        elif key == "pipeline_fdir_over_bare_replay":
            assert t == {"comparison": "<=", "value": 1.6, "met": r["value"] <= 1.6}
        else:
            assert t == {"comparison": "<=", "value": 1.5, "met": r["value"] <= 1.5}
    fdi = rs["fdi_alone_sim_s_per_wall_s"]
    assert fdi["value"] == pytest.approx(DURATION / ms["fdi_alone"]["median"])
    assert fdi["target"] == {"comparison": ">=", "value": 1000.0, "met": fdi["value"] >= 1000.0}
    share = rs["fdi_share_of_pipeline"]
    p, q = ms["pipeline"]["median"], ms["pipeline_no_fdi"]["median"]
    assert share["value"] == pytest.approx((p - q) / p) and share["target"] is None
    for r in rs.values():
        assert _finite(r["value"]) and _finite(r["cpu_value"]) and len(r["per_repeat"]) == 2


def test_genisa_imports_and_checks(result):
    g = result["genisa"]
    assert g["steps"] == 199
    assert _finite(g["mean_iterations"]) and g["mean_iterations"] >= 1
    assert isinstance(g["max_iterations"], int) and g["max_iterations"] >= g["mean_iterations"]
    imp = result["imports"]
    assert isinstance(imp["matplotlib_imported"], bool)
    assert imp["matplotlib_imported"] is False, "a --no-plots run imported matplotlib"
    assert imp["modules"]["matplotlib"] is False and imp["module_count"] > 0
    assert result["checks"]["fdi_replay_matches_pipeline"] is True
    # the onboard object fed the recorded run tick by tick gives diagnosis.json's verdict
    assert result["checks"]["onboard_ticks_verdict_matches"] is True
    # The tick-by-tick onboard form agrees with the pipeline's one-pass FDI within GENISA's
    # tolerance (1e-10 m/s^2 on accelerations whose gain is about 0.7 m/s^2 per volt: a few
    # 1e-10 V; poses sum 200 such steps). The open-loop model is the same arithmetic: exact.
    diff = result["checks"]["fdi_ticks_max_abs_diff"]
    assert set(diff) >= {"r_u.left", "r_u.right", "r_y.x", "r_y_ol.x"}
    for k, v in diff.items():
        bound = 0.0 if k.startswith("r_y_ol.") or k in ("r_y.u", "r_y.v", "r_y.r") else 1e-8
        assert v <= bound, (k, v)


def test_json_round_trip_and_table(result):
    text = json.dumps(result, allow_nan=False)  # every number finite
    back = json.loads(text)
    table = bench.format_table(back)
    assert table == bench.format_table(result)
    for _, label in bench._ROWS:
        assert label.format(v=bench.CONSTANT_VOLTAGE_V) in table
    for _, label in bench._RATIO_ROWS:
        assert label in table
    for label in ("peak RSS, pipeline in a fresh process", "GENISA iterations per step",
                  "matplotlib imported by a --no-plots run", "peak RSS of the pipeline run",
                  "<= 1.5", ">= 1000", "< 250 MB", "load average"):
        assert label in table
    r = result["ratios"]["pipeline_over_bare_replay"]
    assert f"{r['value']:.2f}x" in table


def test_replay_is_the_runs_physics():
    """Replaying the recorded applied voltages reproduces the run's trajectory exactly, so the
    bare-replay measurement steps the same contacts as the pipeline."""
    s = scenario.bundled(SCENARIO).replace(duration_s=1.0)
    rec = runner.run(s, onboard=False)
    plant = MujocoPlant(s.control_period_s)
    plant.reset(s.start)
    bench._replay_physics(plant.model, plant.data, bench._ctrl_rows(plant, rec.u_a)[:-1], plant.nstep)
    np.testing.assert_array_equal(plant.data.qpos[:2], rec.x[-1, 3:5])


def test_bad_arguments():
    with pytest.raises(ValueError):
        bench.run_bench(repeats=0)
    with pytest.raises(ValueError, match="fault onsets"):
        bench.run_bench(repeats=1, scenario_name="paper-input-fault", duration_s=2.0)
    p = argparse.ArgumentParser()
    bench.add_arguments(p)
    a = p.parse_args([])
    assert a.repeats == 3 and a.json is None
    a = p.parse_args(["--json", "b.json", "--repeats", "5"])
    assert a.repeats == 5 and str(a.json) == "b.json"
    for bad in ("0", "-1", "x", "1.5"):
        with pytest.raises(SystemExit):
            p.parse_args(["--repeats", bad])


def test_cmd_bench_prints_and_writes(result, tmp_path, monkeypatch, capsys):
    seen = {}

    def fake(repeats, **kw):
        seen["repeats"] = repeats
        return result

    monkeypatch.setattr(bench, "run_bench", fake)
    out = tmp_path / "bench.json"
    assert bench.cmd_bench(argparse.Namespace(json=out, repeats=4)) == 0
    assert seen["repeats"] == 4
    printed = capsys.readouterr().out
    assert bench.format_table(result) in printed and str(out) in printed
    assert json.loads(out.read_text()) == json.loads(json.dumps(result))
    assert bench.cmd_bench(argparse.Namespace(json=None, repeats=1)) == 0


def test_profile_pipeline(tmp_path):
    path = tmp_path / "profile.txt"
    text = bench.profile_pipeline(path, SCENARIO, duration_s=0.5)
    assert path.read_text() == text
    assert "tottime" in text and "cumtime" in text and "function calls" in text
