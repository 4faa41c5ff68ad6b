"""The speed benchmark (issue 7): what the pipeline costs against bare MuJoCo physics.

``mujoco-rover bench [--json FILE] [--repeats N]`` (:func:`cmd_bench`) runs :func:`run_bench`
and prints :func:`format_table`. Everything is measured in one process (plus the subprocesses
named below), one core, and the measurements are *interleaved*: each repeat takes every
measurement once (in an order rotated by one per repeat), so a change of machine load hits all
of them alike and the ratios hold on a noisy machine. Reported values are medians over the
repeats. Wall time is the quantity of interest; CPU time (user + system) is recorded beside it
as a check against a loaded machine.

Measurements (``result["measurements"]``), on the scenario's duration (``paper-input-fault``:
100 s = 10^4 control ticks of 10 ms = 10^5 physics steps of the MJCF's 1 ms):

==========================  ==========================================================================
key                         what is timed
==========================  ==========================================================================
``bare_physics_constant``   ``mj_step(model, data, nstep=physics_steps)``: one call, ``models/jackal.xml``
                            reset to the scenario's start, all four motors at a constant 4 V (driving
                            straight: the cheapest contact case).
``bare_physics_replay``     the same model stepped with the run's recorded *applied* voltages
                            ``u_a``: per tick ``d.ctrl[:] = ...`` and one ``mj_step(nstep=10)``. This is
                            the physics of the serpentine (skidding turns cost twice as much per step
                            as driving straight), so the ratio against it is the honest one.
``pipeline``                ``runner.run(scenario)``: plant, sensors, faults, guidance, control and the
                            onboard FDI, no output files, no plots.
``pipeline_no_fdi``         ``runner.run(scenario, onboard=False)``: the same without the onboard FDI.
``fdi_alone``               the onboard FDI as the pipeline runs it, over the run's recorded
                            measurements ``y`` and commanded voltages ``u``: residual generation
                            (:func:`analytic_model.batch.fdi_columns`: parallel model, GENISA,
                            drift-bounded residuals, one vectorised pass) and evaluation
                            (:func:`analytic_model.evaluation.evaluate`: thresholds, persistence,
                            isolation, onset, magnitude).
``fdi_ticks``               residual generation tick by tick, as a rover runs it
                            (:class:`analytic_model.onboard.OnboardFDI`, ``fdi.step(y_k, u_k)`` per
                            tick, same ``y`` and ``u``); ``us_per_tick`` is the onboard cost.
``onboard_ticks``           the whole onboard diagnosis tick by tick
                            (:class:`analytic_model.onboard.OnboardDiagnosis`: residuals, the alarm in
                            tick form, the verdicts once alarmed; ``step`` per tick with ``y``, ``u``,
                            the IMU, encoders and currents, then ``close``); ``us_per_tick``.
``pipeline_fdir``           ``runner.run(scenario with [fdir] enabled)``: the onboard diagnosis and
                            the responses inside the control loop (docs/fdir.md).
``bare_physics_replay_fdir`` bare physics replaying the FDIR run's own applied voltages (its
                            responses change the commands, so the honest baseline is its own).
``shell_pipeline``          wall time of ``mujoco-rover run SCENARIO --no-plots --out TMP`` as a
                            subprocess (interpreter start-up, imports, run, CSV and JSON writing).
``shell_bare_replay``       a ``python -c`` subprocess that imports mujoco, compiles the MJCF and does
                            ``bare_physics_replay`` (voltages read from a ``.npy``), start-up included.
``shell_bare_constant``     the same for ``bare_physics_constant``.
``pipeline_peak_rss``       peak resident memory of a fresh ``python -c`` process that runs
                            ``runner.run(scenario)`` (``VmHWM`` of ``/proc/self/status``), so it is the
                            pipeline's own peak, not this process's. (Not ``ru_maxrss``: on Linux a
                            child's ``ru_maxrss``, from inside or from ``wait4``, includes the RSS of
                            the forked copy of the parent before ``exec``: the benchmark's own ~80 MB.)
==========================  ==========================================================================

Every timed entry holds ``unit`` (``"s"``), ``median`` and ``repeats`` (wall, s, one per
repeat, in repeat order), ``cpu_median`` and ``cpu_repeats`` (CPU time, s) and a throughput:
``steps_per_s`` (physics steps per wall second, bare physics), ``us_per_tick`` (pipeline, FDI),
``sim_s_per_wall_s`` (every timed entry: simulated seconds per wall second).
``pipeline_peak_rss`` holds ``unit`` (``"MB"``, 2^20 bytes), ``median``, ``repeats``,
``import_rss_mb`` (``VmRSS`` after the imports, before the run; median and repeats),
``source`` (``"VmHWM"``; ``"ru_maxrss"`` only where ``/proc`` is missing, then an overestimate)
and ``target``.

Other keys of the result:

- ``schema``: ``"mujoco-rover.bench/2"`` (``/1`` timed ``fdi_alone`` tick by tick and without
  evaluation; that is ``fdi_ticks`` now).
- ``machine``: ``platform``, ``python``, ``implementation``, ``mujoco``, ``numpy``,
  ``cpu_count`` (``os.cpu_count()``), ``loadavg_start`` and ``loadavg_end``
  (``os.getloadavg()``, 1/5/15 min, at the start and at the end of the benchmark; another
  process may share the machine), ``date`` (UTC, ISO 8601), ``onboard_kernels``
  (``"numba"`` or ``"cpython"``: whether the onboard object's model kernels,
  :mod:`analytic_model.onboard.kernel`, ran compiled; the ``fdi_ticks``, ``onboard_ticks`` and
  ``pipeline_fdir`` rows depend on it).
- ``config``: ``scenario``, ``duration_s``, ``control_period_s``, ``ticks``, ``physics_steps``,
  ``physics_timestep_s``, ``nstep_per_tick``, ``repeats``, ``constant_voltage_v``, ``order``
  (measurement order of the first repeat; repeat ``i`` starts ``i`` places further),
  ``shell_command`` (the argv of ``shell_pipeline``, the output folder shown as ``TMP``),
  ``python`` (``sys.executable``, used for the ``python -c`` subprocesses).
- ``genisa``: ``result.genisa`` of the pipeline run: ``steps``, ``mean_iterations``,
  ``max_iterations``, ``nonconverged_steps``, ``bound_steps``, ``yaw_stuck_steps``,
  ``saturated_steps``, ``tol``.
- ``imports``: ``matplotlib_imported`` (bool: whether ``matplotlib`` is in ``sys.modules``
  after ``mujoco_rover.cli.main(["run", SCENARIO, "--no-plots", ...])`` in a fresh process),
  ``modules`` (the same for each of a few heavy modules), ``module_count`` (``len(sys.modules)``).
- ``checks``: ``fdi_replay_matches_pipeline`` (bool: the FDI replay reproduces the pipeline's
  residual columns bit for bit: the pipeline computes them from the recorded ``y`` and ``u``
  alone, so the replay times the same work); ``fdi_ticks_max_abs_diff`` (per residual column, the
  largest difference between the tick-by-tick form and the pipeline's: zero for the open-loop
  model; for ``r_u`` GENISA's tolerance, over the steps both forms converged on (at the others
  each reports where its solver stopped); for the poses the summed tolerance over every step
  (a step not converged is dead-reckoned along the measured velocities in both));
  ``onboard_ticks_verdict_matches`` (bool: the ``onboard_ticks`` object's closed verdict is
  ``diagnosis.json``'s, :func:`mujoco_rover.output.stream_mismatch`).
- ``ratios``: each ``{"value", "per_repeat", "cpu_value", "numerator", "denominator",
  "target"}``; ``value`` is the ratio of the *medians* (``per_repeat`` pairs the measurements of
  each repeat, ``cpu_value`` uses the CPU-time medians):

  ===================================  =========================================================
  key                                  value
  ===================================  =========================================================
  ``pipeline_over_bare_replay``        ``pipeline / bare_physics_replay`` (the honest one)
  ``pipeline_over_bare_constant``      ``pipeline / bare_physics_constant``
  ``pipeline_no_fdi_over_bare_replay``  ``pipeline_no_fdi / bare_physics_replay``
  ``pipeline_fdir_over_bare_replay``    ``pipeline_fdir / bare_physics_replay_fdir`` (target
                                       at most 1.6x, issue 31)
  ``shell_pipeline_over_shell_bare``   ``shell_pipeline / shell_bare_replay`` (what a user feels)
  ``shell_pipeline_over_shell_bare_constant``  ``shell_pipeline / shell_bare_constant``
  ``fdi_share_of_pipeline``            ``(pipeline - pipeline_no_fdi) / pipeline``
  ``fdi_alone_sim_s_per_wall_s``       ``duration_s / fdi_alone`` (simulated s per wall s)
  ===================================  =========================================================

  ``target`` is ``None`` or ``{"comparison": "<=" | ">=" | "<", "value", "met"}``: the issue's
  targets are the full pipeline at most 1.5x bare physics (given for the four pipeline ratios),
  the onboard FDI at least 1000x faster than real time on one core, and a peak RSS under 250 MB
  for a 100 s run without video (on ``pipeline_peak_rss``).

:func:`profile_pipeline` profiles one pipeline run with cProfile (top functions by tottime).
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import math
import os
import platform
import pstats
import statistics
import subprocess
import sys
import tempfile
import time
from datetime import datetime, timezone
from pathlib import Path
from typing import Callable

import numpy as np

SCHEMA = "mujoco-rover.bench/2"
DEFAULT_SCENARIO = "paper-input-fault"
CONSTANT_VOLTAGE_V = 4.0
HEAVY_MODULES = ("matplotlib", "PIL", "scipy", "imageio", "mujoco_rover.plots", "mujoco_rover.video")

#: The issue's targets: (comparison, value).
TARGET_PIPELINE_RATIO = ("<=", 1.5)
#: The pipeline with in-loop FDIR against the bare replay of its own physics (issue 31).
TARGET_FDIR_RATIO = ("<=", 1.6)
TARGET_FDI_REALTIME = (">=", 1000.0)
TARGET_PEAK_RSS_MB = ("<", 250.0)
#: The pipeline on the roughest bundled terrain against the same run on the plane (issue 29).
TERRAIN_SCENARIO = "rough-ground"
TARGET_TERRAIN_RATIO = ("<=", 2.0)

MEASUREMENTS = ("bare_physics_constant", "bare_physics_replay", "pipeline", "pipeline_no_fdi",
                "fdi_alone", "fdi_ticks", "onboard_ticks", "pipeline_fdir",
                "bare_physics_replay_fdir", "shell_pipeline", "shell_bare_replay",
                "shell_bare_constant",
                "pipeline_peak_rss")

# --- code run in fresh interpreters ------------------------------------------------------------

_BARE_REPLAY_CODE = """\
import sys, numpy as np, mujoco
m = mujoco.MjModel.from_xml_path(sys.argv[1]); d = mujoco.MjData(m)
z = np.load(sys.argv[2]); ctrl, nstep = z["ctrl"], int(z["nstep"])
d.qpos[:] = z["qpos0"]; mujoco.mj_forward(m, d)
for row in ctrl:
    d.ctrl[:] = row
    mujoco.mj_step(m, d, nstep=nstep)
"""

_BARE_CONSTANT_CODE = """\
import sys, numpy as np, mujoco
m = mujoco.MjModel.from_xml_path(sys.argv[1]); d = mujoco.MjData(m)
z = np.load(sys.argv[2])
d.qpos[:] = z["qpos0"]; mujoco.mj_forward(m, d)
d.ctrl[:] = float(sys.argv[3])
mujoco.mj_step(m, d, nstep=int(sys.argv[4]))
"""

_RSS_CODE = """\
import json, resource, sys
from mujoco_rover import runner, scenario
def status(key):
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith(key + ":"):
                    return int(line.split()[1])
    except OSError:
        pass
    return None
s = scenario.resolve(sys.argv[1])
if sys.argv[2] != "-":
    s = s.replace(duration_s=float(sys.argv[2]))
import analytic_model.calibration, analytic_model.onboard, mujoco_rover.plant
base = status("VmRSS")
r = runner.run(s)
peak = status("VmHWM")
maxrss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({"import_rss_kb": base, "vmhwm_kb": peak, "ru_maxrss_kb": maxrss}))
"""

_IMPORTS_CODE = """\
import json, sys
from mujoco_rover.cli import main
rc = main(sys.argv[1:])
mods = %r
print(json.dumps({"rc": rc, "modules": {m: m in sys.modules for m in mods},
                  "module_count": len(sys.modules)}))
""" % (HEAVY_MODULES,)


# --- helpers -----------------------------------------------------------------------------------

def _kernels_compiled() -> bool:
    from analytic_model.onboard import kernel
    return kernel.load()


def _clock() -> tuple[float, float]:
    return time.perf_counter(), time.process_time()


def _since(t0: tuple[float, float]) -> tuple[float, float]:
    w, c = _clock()
    return w - t0[0], c - t0[1]


def _child_env() -> dict:
    """The environment of the subprocesses: this one, with one thread for the linear algebra."""
    env = dict(os.environ)
    for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        env.setdefault(k, "1")
    return env


def _timed_subprocess(argv: list[str], cwd: str | None = None) -> dict:
    """Run ``argv``; wall time from before the fork to the reaping, the child's CPU time from
    ``wait4``."""
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        t0 = time.perf_counter()
        p = subprocess.Popen(argv, stdout=out, stderr=err, stdin=subprocess.DEVNULL, cwd=cwd,
                             env=_child_env())
        _, status, ru = os.wait4(p.pid, 0)
        wall = time.perf_counter() - t0
        p.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        err.seek(0)
        stdout, stderr = out.read().decode(errors="replace"), err.read().decode(errors="replace")
    if p.returncode != 0:
        raise RuntimeError(f"{' '.join(argv[:3])} ... exited with {p.returncode}: {stderr.strip()[-2000:]}")
    # (ru.ru_maxrss is not the child's own peak: it includes the forked copy of this process.)
    return {"wall": wall, "cpu": ru.ru_utime + ru.ru_stime, "stdout": stdout, "stderr": stderr}


def _cli_command() -> list[str]:
    """The ``mujoco-rover`` console script of this interpreter (what a pyenv shim would exec)."""
    script = Path(sys.executable).parent / "mujoco-rover"
    if script.is_file() and os.access(script, os.X_OK):
        return [str(script)]
    import shutil
    found = shutil.which("mujoco-rover")
    if found:
        return [found]
    return [sys.executable, "-m", "mujoco_rover"]


def _last_json_line(text: str) -> dict:
    for line in reversed(text.strip().splitlines()):
        line = line.strip()
        if line.startswith("{"):
            return json.loads(line)
    raise RuntimeError(f"no JSON line in subprocess output: {text[-500:]!r}")


def _median(v: list[float]) -> float:
    return float(statistics.median(v))


def _target(comparison: str, value: float, measured: float) -> dict:
    ok = {"<=": measured <= value, ">=": measured >= value, "<": measured < value}[comparison]
    return {"comparison": comparison, "value": value, "met": bool(ok)}


def _replay_physics(model, data, ctrl: np.ndarray, nstep: int) -> None:
    """Bare physics over recorded voltages: per tick set ``d.ctrl`` and take ``nstep`` steps."""
    import mujoco
    step = mujoco.mj_step
    dctrl = data.ctrl
    for row in ctrl:
        dctrl[:] = row
        step(model, data, nstep=nstep)


def _ctrl_rows(plant, u_a: np.ndarray) -> np.ndarray:
    """Per-tick ``d.ctrl`` rows (N, nu) from the side voltages ``u_a`` (N, 2)."""
    import mujoco
    m = plant.model
    from .plant import LEFT_ACTUATORS, RIGHT_ACTUATORS
    rows = np.zeros((len(u_a), m.nu))
    for name in LEFT_ACTUATORS:
        rows[:, mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, name)] = u_a[:, 0]
    for name in RIGHT_ACTUATORS:
        rows[:, mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, name)] = u_a[:, 1]
    return rows


def _scenario(scenario_name: str, duration_s: float | None):
    from .scenario import resolve
    s = resolve(scenario_name)
    if duration_s is not None:
        late = [f for f in s.faults if f.onset_s >= duration_s]
        if late:
            raise ValueError(f"duration {duration_s:g} s ends before the fault onsets of {scenario_name!r}; "
                             "choose a longer duration or a scenario without faults")
        s = s.replace(duration_s=float(duration_s))
    return s


# --- the benchmark -----------------------------------------------------------------------------

def run_bench(repeats: int = 3, scenario_name: str = DEFAULT_SCENARIO, *,
              duration_s: float | None = None,
              progress: Callable[[str], None] | None = None) -> dict:
    """Measure the pipeline against bare physics; returns the result dict (module docstring).

    Parameters
    ----------
    repeats : int
        Repeats of every measurement (interleaved); medians are reported.
    scenario_name : str
        Bundled scenario name or TOML path (also passed to the ``mujoco-rover run`` subprocess).
    duration_s : float, optional
        Override the scenario's duration (short smoke runs; the issue's targets are for 100 s).
    progress : callable, optional
        Called with a short text before each measurement.
    """
    if repeats < 1:
        raise ValueError("repeats must be >= 1")
    import mujoco
    from analytic_model import batch, calibration, evaluation
    from analytic_model.onboard import OnboardFDI
    from . import runner
    from .plant import MujocoPlant, default_model_path

    say = progress or (lambda _msg: None)
    load_start = list(os.getloadavg())
    scen = _scenario(scenario_name, duration_s)
    duration = scen.n_ticks * scen.control_period_s

    # Warm-up run: imports, caches, and the recorded signals the replays use.
    say("warm-up pipeline run (records y, u, u_a)")
    rec = runner.run(scen)
    scen_fdir = scen.replace(fdir=True)
    say("warm-up pipeline run with FDIR (records its own u_a)")
    rec_fdir = runner.run(scen_fdir)
    tf = runner.target_filter(scen.noise, scen.control_period_s)   # None for ideal sensors
    probe = MujocoPlant(scen.control_period_s)
    probe.reset(scen.start)
    nstep, n = probe.nstep, scen.n_ticks
    physics_steps = n * nstep
    qpos0 = probe.data.qpos.copy()
    ctrl = _ctrl_rows(probe, rec.u_a)
    ctrl_fdir = _ctrl_rows(probe, rec_fdir.u_a)     # FDIR changes the commands: its own replay
    lo, hi = probe.ctrl_range
    params = calibration.default_params()
    model_path = str(default_model_path())

    def fresh_plant():
        p = MujocoPlant(scen.control_period_s, model=probe.model)
        p.reset(scen.start)
        return p

    checks: dict = {}
    tmp = tempfile.TemporaryDirectory(prefix="mujoco-rover-bench-")
    tmpdir = Path(tmp.name)
    replay_file = tmpdir / "replay.npz"
    np.savez(replay_file, ctrl=ctrl, qpos0=qpos0, nstep=nstep)
    cli = _cli_command()
    run_count = [0]
    source = ["VmHWM"]

    def shell_argv(out: str) -> list[str]:
        argv = cli + ["run", scenario_name, "--no-plots", "--out", out]
        if duration_s is not None:
            argv += ["--duration", repr(float(duration_s))]
        return argv

    def m_bare_constant():
        p = fresh_plant()
        p.data.ctrl[:] = CONSTANT_VOLTAGE_V
        t0 = _clock()
        mujoco.mj_step(p.model, p.data, nstep=physics_steps)
        return _since(t0), {}

    def m_bare_replay():
        p = fresh_plant()
        t0 = _clock()
        _replay_physics(p.model, p.data, ctrl, nstep)
        return _since(t0), {}

    def m_pipeline():
        t0 = _clock()
        runner.run(scen)
        return _since(t0), {}

    def m_pipeline_fdir():
        t0 = _clock()
        runner.run(scen_fdir)
        return _since(t0), {}

    def m_bare_replay_fdir():
        p = fresh_plant()
        t0 = _clock()
        _replay_physics(p.model, p.data, ctrl_fdir, nstep)
        return _since(t0), {}

    def m_pipeline_no_fdi():
        t0 = _clock()
        runner.run(scen, onboard=False)
        return _since(t0), {}

    thresholds, normalisation = calibration.detector_design(scen.noise)
    context = {"u.left": rec.u[:, 0], "u.right": rec.u[:, 1], "y.u": rec.y[:, 0],
               "y.r": rec.y[:, 2]}

    def m_fdi_alone():
        t0 = _clock()
        cols, _ = batch.fdi_columns(params, scen.control_period_s, rec.y, rec.u, u_limits=(lo, hi),
                                    accel=rec.y_aux[:, :2], target_filter=tf,
                                    wheel_speed=rec.y_aux[:, 2:], current=rec.y_current)
        evaluation.evaluate({k: cols[k] for k in evaluation.RESIDUALS}, rec.t, thresholds,
                            yaw_stuck=cols["genisa.yaw_stuck"], normalisation=normalisation,
                            extra=context)
        wc = _since(t0)
        if "fdi_replay_matches_pipeline" not in checks:
            checks["fdi_replay_matches_pipeline"] = bool(
                cols.keys() == rec.extra.keys()
                and all(np.array_equal(cols[k], rec.extra[k], equal_nan=True) for k in cols))
        return wc, {}

    def m_fdi_ticks():
        fdi = OnboardFDI(params, scen.control_period_s, u_limits=(lo, hi), target_filter=tf)
        Y, U, A = rec.y, rec.u, rec.y_aux[:, :2]
        step = fdi.step
        t0 = _clock()
        for k in range(n):
            step(Y[k], U[k], A[k])
        wc = _since(t0)
        if "fdi_ticks_max_abs_diff" not in checks:
            cols = fdi.columns()
            # r_u where both forms converged (elsewhere each reports where its solver stopped);
            # poses and the open-loop model over every step
            both = (cols["genisa.converged"] > 0.5) & (rec.extra["genisa.converged"] > 0.5)
            checks["fdi_ticks_max_abs_diff"] = {
                k: float(np.nanmax(np.abs(cols[k] - rec.extra[k])[both if k.startswith("r_u.")
                                                                    else slice(None)]))
                for k in cols if k.startswith(("r_u.", "r_y.", "r_y_ol."))}
        return wc, {}

    def m_onboard_ticks():
        from .output import onboard_diagnosis, stream_mismatch
        od = onboard_diagnosis(rec)
        step, YA, YI = od.step, rec.y_aux, rec.y_current
        t0 = _clock()
        for k in range(n):
            step(rec.y[k], rec.u[k], float(rec.t[k]), accel=YA[k, :2], wheel_speed=YA[k, 2:],
                 current=YI[k])
        od.close()
        wc = _since(t0)
        if "onboard_ticks_verdict_matches" not in checks:
            from .output import diagnose
            checks["onboard_ticks_verdict_matches"] = stream_mismatch(od, diagnose(rec)) is None
        return wc, {}

    def m_shell_pipeline():
        run_count[0] += 1
        r = _timed_subprocess(shell_argv(str(tmpdir / f"run-{run_count[0]}")))
        return (r["wall"], r["cpu"]), {}

    def m_shell_bare_replay():
        r = _timed_subprocess([sys.executable, "-c", _BARE_REPLAY_CODE, model_path, str(replay_file)])
        return (r["wall"], r["cpu"]), {}

    def m_shell_bare_constant():
        r = _timed_subprocess([sys.executable, "-c", _BARE_CONSTANT_CODE, model_path, str(replay_file),
                               repr(CONSTANT_VOLTAGE_V), str(physics_steps)])
        return (r["wall"], r["cpu"]), {}

    def m_peak_rss():
        r = _timed_subprocess([sys.executable, "-c", _RSS_CODE, scenario_name,
                               "-" if duration_s is None else repr(float(duration_s))])
        doc = _last_json_line(r["stdout"])
        source[0] = "VmHWM" if doc["vmhwm_kb"] is not None else "ru_maxrss"
        peak_kb = doc["vmhwm_kb"] if doc["vmhwm_kb"] is not None else doc["ru_maxrss_kb"]
        base_kb = doc["import_rss_kb"] if doc["import_rss_kb"] is not None else peak_kb
        return None, {"peak_mb": peak_kb / 1024.0, "import_mb": base_kb / 1024.0}

    funcs = {"bare_physics_constant": m_bare_constant, "bare_physics_replay": m_bare_replay,
             "pipeline": m_pipeline, "pipeline_no_fdi": m_pipeline_no_fdi, "fdi_alone": m_fdi_alone,
             "fdi_ticks": m_fdi_ticks, "onboard_ticks": m_onboard_ticks,
             "pipeline_fdir": m_pipeline_fdir, "bare_physics_replay_fdir": m_bare_replay_fdir,
             "shell_pipeline": m_shell_pipeline, "shell_bare_replay": m_shell_bare_replay,
             "shell_bare_constant": m_shell_bare_constant, "pipeline_peak_rss": m_peak_rss}
    order = list(MEASUREMENTS)
    wall: dict[str, list[float]] = {k: [] for k in order}
    cpu: dict[str, list[float]] = {k: [] for k in order}
    extra: dict[str, dict[str, list[float]]] = {k: {} for k in order}
    try:
        for i in range(repeats):
            rot = order[i % len(order):] + order[:i % len(order)]
            for name in rot:
                say(f"repeat {i + 1}/{repeats}: {name}")
                wc, ex = funcs[name]()
                if wc is not None:
                    wall[name].append(float(wc[0]))
                    cpu[name].append(float(wc[1]))
                for k, v in ex.items():
                    extra[name].setdefault(k, []).append(float(v))
        say("import check (--no-plots run in a fresh process)")
        r = _timed_subprocess([sys.executable, "-c", _IMPORTS_CODE, "run", scenario_name, "--no-plots",
                               "--out", str(tmpdir / "imports-run")]
                              + ([] if duration_s is None else ["--duration", repr(float(duration_s))]))
        imp = _last_json_line(r["stdout"])
    finally:
        tmp.cleanup()

    meas: dict[str, dict] = {}
    for name in order:
        if name == "pipeline_peak_rss":
            continue
        e = {"unit": "s", "median": _median(wall[name]), "repeats": wall[name],
             "cpu_median": _median(cpu[name]), "cpu_repeats": cpu[name]}
        e["sim_s_per_wall_s"] = duration / e["median"]
        if name.startswith("bare_physics"):
            e["steps_per_s"] = physics_steps / e["median"]
        if name in ("pipeline", "pipeline_no_fdi", "fdi_alone", "fdi_ticks", "onboard_ticks",
                    "pipeline_fdir"):
            e["us_per_tick"] = 1e6 * e["median"] / n
        meas[name] = e
    peaks, bases = extra["pipeline_peak_rss"]["peak_mb"], extra["pipeline_peak_rss"]["import_mb"]
    peak = _median(peaks)
    meas["pipeline_peak_rss"] = {"unit": "MB", "median": peak, "repeats": peaks,
                                 "import_rss_mb": {"median": _median(bases), "repeats": bases},
                                 "source": source[0],
                                 "target": _target(*TARGET_PEAK_RSS_MB, peak)}

    def ratio(num: str, den: str, target=None) -> dict:
        v = meas[num]["median"] / meas[den]["median"]
        return {"value": v,
                "per_repeat": [a / b for a, b in zip(wall[num], wall[den])],
                "cpu_value": meas[num]["cpu_median"] / meas[den]["cpu_median"],
                "numerator": num, "denominator": den,
                "target": _target(*target, v) if target else None}

    ratios = {
        "pipeline_over_bare_replay": ratio("pipeline", "bare_physics_replay", TARGET_PIPELINE_RATIO),
        "pipeline_over_bare_constant": ratio("pipeline", "bare_physics_constant", TARGET_PIPELINE_RATIO),
        "pipeline_no_fdi_over_bare_replay": ratio("pipeline_no_fdi", "bare_physics_replay"),
        "pipeline_fdir_over_bare_replay": ratio("pipeline_fdir", "bare_physics_replay_fdir",
                                                TARGET_FDIR_RATIO),
        "shell_pipeline_over_shell_bare": ratio("shell_pipeline", "shell_bare_replay", TARGET_PIPELINE_RATIO),
        "shell_pipeline_over_shell_bare_constant": ratio("shell_pipeline", "shell_bare_constant",
                                                         TARGET_PIPELINE_RATIO),
    }
    p, q = meas["pipeline"], meas["pipeline_no_fdi"]
    ratios["fdi_share_of_pipeline"] = {
        "value": (p["median"] - q["median"]) / p["median"],
        "per_repeat": [(a - b) / a for a, b in zip(wall["pipeline"], wall["pipeline_no_fdi"])],
        "cpu_value": (p["cpu_median"] - q["cpu_median"]) / p["cpu_median"],
        "numerator": "pipeline - pipeline_no_fdi", "denominator": "pipeline", "target": None}
    f = meas["fdi_alone"]
    rt = duration / f["median"]
    ratios["fdi_alone_sim_s_per_wall_s"] = {
        "value": rt, "per_repeat": [duration / w for w in wall["fdi_alone"]],
        "cpu_value": duration / f["cpu_median"], "numerator": "duration_s", "denominator": "fdi_alone",
        "target": _target(*TARGET_FDI_REALTIME, rt)}

    say("rough ground against the plane")
    terrain = terrain_cost(repeats, duration_s)
    g = dict(rec.genisa or {})
    g.pop("options", None)
    shell_cmd = shell_argv("TMP")
    return {
        "schema": SCHEMA,
        "machine": {
            "platform": platform.platform(), "python": platform.python_version(),
            "implementation": platform.python_implementation(), "mujoco": mujoco.__version__,
            "numpy": np.__version__, "cpu_count": os.cpu_count(),
            # the onboard object's model kernels (analytic_model.onboard.kernel): "numba"
            # (a dependency) or "cpython" (MUJOCO_ROVER_JIT=0, or numba missing)
            "onboard_kernels": "numba" if _kernels_compiled() else "cpython",
            "loadavg_start": load_start, "loadavg_end": list(os.getloadavg()),
            "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        },
        "config": {
            "scenario": scenario_name, "duration_s": duration,
            "control_period_s": scen.control_period_s, "ticks": n, "physics_steps": physics_steps,
            "physics_timestep_s": float(probe.model.opt.timestep), "nstep_per_tick": nstep,
            "repeats": repeats, "constant_voltage_v": CONSTANT_VOLTAGE_V, "order": order,
            "shell_command": shell_cmd, "python": sys.executable,
        },
        "measurements": meas,
        "genisa": g,
        "imports": {"matplotlib_imported": bool(imp["modules"]["matplotlib"]),
                    "modules": imp["modules"], "module_count": imp["module_count"]},
        "checks": checks,
        "ratios": ratios,
        "terrain": terrain,
    }


def terrain_cost(repeats: int, duration_s: float | None = None) -> dict:
    """The cost of rough ground (``result["terrain"]``): :data:`TERRAIN_SCENARIO` (the
    roughest bundled heightfield) and the same scenario on the plane (default conditions),
    each timed as ``runner.run`` (the pipeline with the onboard FDI) and as bare physics
    replaying its own applied voltages, interleaved, medians over ``repeats``; with the mean
    number of contacts per physics step (``d.ncon`` after every step of the replay) and the
    heightfield's grid. MuJoCo has no CPU midphase for heightfields: the cost grows with the
    grid, so it is measured."""
    import mujoco
    from . import conditions, runner
    from .conditions import Conditions
    rough = _scenario(TERRAIN_SCENARIO, duration_s)
    cases = {"plane": rough.replace(conditions=Conditions()), "heightfield": rough}
    recs = {k: runner.run(s, onboard=False) for k, s in cases.items()}
    wall: dict[str, list[float]] = {f"{k}.{w}": [] for k in cases for w in ("pipeline", "physics")}
    cpu: dict[str, list[float]] = {k: [] for k in wall}
    contacts: dict[str, float] = {}
    for i in range(repeats):
        for k in (list(cases) if i % 2 == 0 else list(cases)[::-1]):
            s = cases[k]
            t0 = _clock()
            runner.run(s)
            w, c = _since(t0)
            wall[f"{k}.pipeline"].append(w)
            cpu[f"{k}.pipeline"].append(c)
            plant = runner.mujoco_plant(s)
            plant.reset(s.start)
            ctrl = _ctrl_rows(plant, recs[k].u_a)
            m, d = plant.model, plant.data
            t0 = _clock()
            _replay_physics(m, d, ctrl, plant.nstep)
            w, c = _since(t0)
            wall[f"{k}.physics"].append(w)
            cpu[f"{k}.physics"].append(c)
            if k not in contacts:      # contacts per step: a separate, untimed replay
                plant.reset(s.start)
                n = 0
                for row in ctrl:
                    d.ctrl[:] = row
                    for _ in range(plant.nstep):
                        mujoco.mj_step(m, d)
                        n += d.ncon
                contacts[k] = n / (len(ctrl) * plant.nstep)
    steps = rough.n_ticks * plant.nstep
    field = conditions.field_for(rough.conditions, rough.region())
    out = {"scenario": TERRAIN_SCENARIO, "duration_s": rough.duration_s,
           "grid": [field.nrow, field.ncol], "cell_m": field.cell_m,
           "roughness_m": rough.conditions.roughness_m}
    for k in cases:
        ph = _median(wall[f"{k}.physics"])
        out[k] = {"pipeline_s": _median(wall[f"{k}.pipeline"]),
                  "pipeline_repeats": wall[f"{k}.pipeline"], "physics_s": ph,
                  "physics_repeats": wall[f"{k}.physics"], "steps_per_s": steps / ph,
                  "pipeline_cpu_s": _median(cpu[f"{k}.pipeline"]),
                  "physics_cpu_s": _median(cpu[f"{k}.physics"]),
                  "contacts_per_step": contacts[k]}
    v = out["heightfield"]["pipeline_s"] / out["plane"]["pipeline_s"]
    out["pipeline_ratio"] = {"value": v, "target": _target(*TARGET_TERRAIN_RATIO, v),
                             "cpu_value": (out["heightfield"]["pipeline_cpu_s"]
                                           / out["plane"]["pipeline_cpu_s"])}
    out["physics_ratio"] = out["heightfield"]["physics_s"] / out["plane"]["physics_s"]
    return out


# --- the table ---------------------------------------------------------------------------------

_ROWS = (
    ("bare_physics_constant", "bare physics, constant {v:g} V (one mj_step call)"),
    ("bare_physics_replay", "bare physics, replayed u_a (mj_step per tick)"),
    ("pipeline", "pipeline: runner.run (with onboard FDI)"),
    ("pipeline_no_fdi", "pipeline without onboard FDI"),
    ("fdi_alone", "onboard FDI alone (replayed y, u; + evaluation)"),
    ("fdi_ticks", "onboard FDI tick by tick (OnboardFDI.step)"),
    ("onboard_ticks", "onboard diagnosis tick by tick (OnboardDiagnosis.step)"),
    ("pipeline_fdir", "pipeline with in-loop FDIR (runner.run, --fdir)"),
    ("bare_physics_replay_fdir", "bare physics, replayed u_a of the FDIR run"),
    ("shell_pipeline", "shell: mujoco-rover run --no-plots"),
    ("shell_bare_replay", "shell: python -c bare physics, replay"),
    ("shell_bare_constant", "shell: python -c bare physics, constant"),
)

_RATIO_ROWS = (
    ("pipeline_over_bare_replay", "pipeline / bare physics (replayed u_a)"),
    ("pipeline_over_bare_constant", "pipeline / bare physics (constant V)"),
    ("pipeline_no_fdi_over_bare_replay", "pipeline without FDI / bare (replayed)"),
    ("pipeline_fdir_over_bare_replay", "pipeline with FDIR / bare (its own replay)"),
    ("fdi_share_of_pipeline", "FDI share of the pipeline"),
    ("shell_pipeline_over_shell_bare", "pipeline (shell) / bare (shell, replay)"),
    ("shell_pipeline_over_shell_bare_constant", "pipeline (shell) / bare (shell, constant)"),
    ("fdi_alone_sim_s_per_wall_s", "onboard FDI alone: simulated s / wall s"),
)


def _fmt_target(t: dict | None, unit: str = "") -> tuple[str, str]:
    if not t:
        return "", ""
    return f"{t['comparison']} {t['value']:g}{unit}", "yes" if t["met"] else "NO"


def format_table(result: dict) -> str:
    """The result as a plain-text table (measurements, then ratios against the issue's targets)."""
    mc, cf, ms = result["machine"], result["config"], result["measurements"]
    load = " ".join(f"{x:.2f}" for x in mc["loadavg_start"])
    load_end = " ".join(f"{x:.2f}" for x in mc["loadavg_end"])
    lines = [
        f"mujoco-rover bench: {cf['scenario']}, {cf['duration_s']:g} s simulated "
        f"({cf['physics_steps']} physics steps, {cf['ticks']} ticks), medians of {cf['repeats']} "
        f"interleaved repeats",
        f"machine: {mc['platform']}, Python {mc['python']}, MuJoCo {mc['mujoco']}, "
        f"{mc['cpu_count']} CPUs; load average {load} at start, {load_end} at end; onboard "
        f"kernels {mc.get('onboard_kernels', 'cpython')}",
        "",
        f"{'measurement':<48} {'wall':>9} {'cpu':>9}  {'rate':<22} repeats (wall, s)",
    ]
    for key, label in _ROWS:
        e = ms[key]
        if "steps_per_s" in e:
            rate = f"{e['steps_per_s'] / 1e3:.1f}k steps/s"
        elif "us_per_tick" in e:
            rate = f"{e['us_per_tick']:.0f} us/tick"
        else:
            rate = f"{e['sim_s_per_wall_s']:.1f}x real time"
        reps = " ".join(f"{w:.3f}" for w in e["repeats"])
        lines.append(f"{label.format(v=cf['constant_voltage_v']):<48} {e['median']:>8.3f}s "
                     f"{e['cpu_median']:>8.3f}s  {rate:<22} {reps}")
    rss = ms["pipeline_peak_rss"]
    g = result["genisa"]
    imp = result["imports"]
    lines += [
        f"{'peak RSS, pipeline in a fresh process':<48} {rss['median']:>7.1f}MB "
        f"{'':>9}  after imports {rss['import_rss_mb']['median']:.0f} MB"
        f"{'':<3} {' '.join(f'{v:.1f}' for v in rss['repeats'])}",
        f"{'GENISA iterations per step':<48} mean {g.get('mean_iterations', math.nan):.2f}, "
        f"max {g.get('max_iterations', 0)} ({g.get('steps', 0)} steps, "
        f"{g.get('nonconverged_steps', 0)} not converged, {g.get('bound_steps', 0)} at a bound)",
        f"{'matplotlib imported by a --no-plots run':<48} {'yes' if imp['matplotlib_imported'] else 'no'}"
        f" ({imp['module_count']} modules loaded)",
        "",
        f"{'ratio':<48} {'measured':>9} {'cpu':>9}  {'target':<10} {'met':<4} per repeat",
    ]
    for key, label in _RATIO_ROWS:
        r = result["ratios"][key]
        tgt, met = _fmt_target(r["target"])
        if key == "fdi_share_of_pipeline":
            val, cv = f"{100 * r['value']:.0f} %", f"{100 * r['cpu_value']:.0f} %"
            reps = " ".join(f"{100 * x:.0f}%" for x in r["per_repeat"])
        elif key == "fdi_alone_sim_s_per_wall_s":
            val, cv = f"{r['value']:.0f}x", f"{r['cpu_value']:.0f}x"
            reps = " ".join(f"{x:.0f}" for x in r["per_repeat"])
        else:
            val, cv = f"{r['value']:.2f}x", f"{r['cpu_value']:.2f}x"
            reps = " ".join(f"{x:.2f}" for x in r["per_repeat"])
        lines.append(f"{label:<48} {val:>9} {cv:>9}  {tgt:<10} {met:<4} {reps}")
    tgt, met = _fmt_target(rss["target"], " MB")
    lines.append(f"{'peak RSS of the pipeline run':<48} {rss['median']:>6.1f} MB {'':>9}  {tgt:<10} {met:<4}")
    tr = result.get("terrain")
    if tr:
        lines += ["", f"rough ground ({tr['scenario']}: {100 * tr['roughness_m']:g} cm RMS, "
                  f"{tr['grid'][1]} x {tr['grid'][0]} heightfield, {tr['cell_m']:.3f} m cells) "
                  "against the plane:"]
        for k in ("plane", "heightfield"):
            e = tr[k]
            lines.append(f"  {k:<12} pipeline {e['pipeline_s']:.3f} s, bare physics "
                         f"{e['steps_per_s'] / 1e3:.1f}k steps/s, {e['contacts_per_step']:.2f} "
                         "contacts/step")
        tgt, met = _fmt_target(tr["pipeline_ratio"]["target"])
        lines.append(f"  {'pipeline, heightfield / plane':<46} {tr['pipeline_ratio']['value']:>6.2f}x"
                     f"  {tgt:<10} {met:<4} (cpu {tr['pipeline_ratio']['cpu_value']:.2f}x; "
                     f"bare physics {tr['physics_ratio']:.2f}x)")
    chk = result.get("checks", {})
    if "fdi_replay_matches_pipeline" in chk:
        lines.append("")
        lines.append("check: FDI replay reproduces the pipeline's residual columns: "
                     + ("yes" if chk["fdi_replay_matches_pipeline"] else "NO"))
    return "\n".join(lines) + "\n"


# --- profiling ---------------------------------------------------------------------------------

def profile_pipeline(path: str | Path, scenario_name: str = DEFAULT_SCENARIO, *,
                     duration_s: float | None = None, top: int = 25) -> str:
    """Run the pipeline once under cProfile; write the ``top`` functions by tottime to ``path``.

    Returns the written text. (cProfile slows the Python parts several-fold, MuJoCo's C calls
    not at all: read the shares of the Python functions against each other, not against
    ``mj_step``.)
    """
    from . import runner
    scen = _scenario(scenario_name, duration_s)
    runner.run(scen.replace(duration_s=min(1.0, scen.duration_s), faults=()))  # imports, caches
    prof = cProfile.Profile()
    t0 = time.perf_counter()
    prof.enable()
    runner.run(scen)
    prof.disable()
    wall = time.perf_counter() - t0
    buf = io.StringIO()
    buf.write(f"cProfile of runner.run({scenario_name!r}), {scen.duration_s:g} s simulated, "
              f"{wall:.2f} s wall under the profiler; top {top} by tottime\n\n")
    st = pstats.Stats(prof, stream=buf)
    st.sort_stats(pstats.SortKey.TIME).print_stats(top)
    text = buf.getvalue()
    Path(path).write_text(text, encoding="utf-8")
    return text


# --- command line ------------------------------------------------------------------------------

def _repeats(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        v = 0
    if v < 1:
        raise argparse.ArgumentTypeError(f"--repeats must be an integer >= 1, got {text!r}")
    return v


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``bench`` subcommand's flags: ``--json FILE``, ``--repeats N``."""
    parser.add_argument("--json", type=Path, metavar="FILE",
                        help="also write the full result (every repeat, the machine) as JSON")
    parser.add_argument("--repeats", type=_repeats, default=3, metavar="N",
                        help="interleaved repeats of every measurement; medians are reported (default: 3)")


def cmd_bench(args) -> int:
    """``mujoco-rover bench``: print the table, write the JSON if asked; returns 0."""
    out = getattr(args, "json", None)
    if out is not None:
        out = Path(out)
        if out.is_dir() or not out.parent.is_dir():
            from .cli_common import UsageError
            raise UsageError(f"--json {str(out)!r} must be a file path in an existing folder")
    repeats = getattr(args, "repeats", 3)
    t0 = time.perf_counter()
    result = run_bench(repeats=repeats,
                       progress=lambda msg: print(f"bench: {msg}", file=sys.stderr, flush=True))
    print(format_table(result), end="")
    if out is not None:
        out.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
        print(f"wrote {out}")
    print(f"benchmark took {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":  # python -m mujoco_rover.bench [--json FILE] [--repeats N] [--profile FILE]
    _p = argparse.ArgumentParser(prog="python -m mujoco_rover.bench")
    add_arguments(_p)
    _p.add_argument("--profile", type=Path, metavar="FILE",
                    help="instead: profile one pipeline run, top 25 functions by tottime into FILE")
    _a = _p.parse_args()
    if _a.profile is not None:
        print(profile_pipeline(_a.profile), end="")
        sys.exit(0)
    sys.exit(cmd_bench(_a))
