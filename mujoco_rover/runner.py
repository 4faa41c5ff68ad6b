"""The runner: a pure function ``Scenario -> RunResult`` (the loop of the paper's Fig. 1 and 3).

Per control tick ``k`` (time ``t_k = k * dt``)::

    x_k   = plant state                      (truth)
    y_k   = sensors(x_k) + f_y(t_k)          (sensor boundary)
    a_k   = IMU specific force and wheel speeds over [t_k-1, t_k]  (y_aux: y.ax ... y.w_rr)
    v_d, psi_d = guidance(y_k)
    u_k   = controller(v_d, psi_d, y_k)      (commanded voltages; 0 V once the last waypoint
                                              is reached: mission complete, motors off)
    u_A,k = clip(u_k + f_u(t_k))             (input boundary; MuJoCo's ctrlrange clips)
    plant advances nstep physics steps with u_A,k held

Row ``k`` of the result holds ``t_k, x_k, y_k, u_k, u_A,k`` and the IMU, encoder and motor-current samples. Python runs once per tick; the
physics steps run inside one ``mj_step(..., nstep)`` call.

Faults (:mod:`mujoco_rover.faults`): the sensor boundary applies the sensor faults to the healthy
measurement, the input boundary the input faults to the command (before the clip), and motor and
wheel faults are written into the plant's ``mjModel`` before the tick's physics steps
(:meth:`mujoco_rover.plant.MujocoPlant.set_model_faults`). A channel that reports NaN (a
``dropout``) is logged as NaN in ``y``; the rover's guidance and controller use the last valid
measurement of that channel instead (as a navigation filter holds its last fix; 0 before the
first one).

The onboard FDI (residual generation, paper Fig. 6) sees only the measurements and ``u_k``
(with the ``field`` sensors its GENISA targets come from the accelerometer through a Kalman
filter tuned to the preset's datasheet figures, :func:`target_filter`). Nothing in the
loop depends on its output, and its output at tick ``k`` depends on ticks ``0 .. k`` only, so the
runner computes it after the loop over the recorded ``y`` and ``u`` in one vectorised pass
(:func:`analytic_model.batch.fdi_columns`): the numbers a rover running
:class:`analytic_model.onboard.OnboardFDI` tick by tick would get (the open-loop model to the
bit; GENISA within its tolerance at converged steps, differing after a step pinned at a voltage
bound), at a thirteenth of the cost. A run that steps that object in its loop anyway
(closed-loop FDIR, ``onboard_stream``) hands the pass the object's open-loop model rows
(``batch.fdi_columns(open_loop=...)``: the same floats, tests/test_runner_stream_columns.py),
the pass's costliest part; GENISA's columns still come from the pass (the tick form's agree
with them within GENISA's tolerance, not to the bit).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Callable, Protocol

import numpy as np

from .control import Controller
from .faults import INPUT_NAMES, OUTPUT_NAMES, FaultSchedule
from .guidance import LOSGuidance
from .onboard_inputs import FILTERED_PRESETS, filter_for, target_filter  # noqa: F401 (re-exported)
from .scenario import Scenario
from .sensors import AUX_CHANNELS, CURRENT_CHANNELS, Sensors, aux_rng, current_rng


class Plant(Protocol):
    """What the runner needs of a plant (MuJoCo, or the analytic model as a stand-in)."""

    control_period_s: float
    ctrl_range: np.ndarray

    def reset(self, pose: tuple[float, float, float]) -> np.ndarray: ...
    def step(self, u_applied: np.ndarray) -> np.ndarray: ...


class CalibrationVersionWarning(UserWarning):
    """The running MuJoCo is not the release the shipped calibration was fitted on."""


def calibration_version_mismatch() -> str | None:
    """One line saying that the running MuJoCo differs from the calibration's, or None.

    Physics differ in the last digits between MuJoCo releases, so the shipped model fit and
    thresholds hold exactly only on the release that fitted them (README, "MuJoCo version")."""
    import mujoco
    from analytic_model import calibration
    fitted = calibration.load_document().get("mujoco_version")   # the rover's (calibration.using)
    if fitted == mujoco.__version__:
        return None
    return (f"MuJoCo {mujoco.__version__} is running, but the shipped calibration was fitted on "
            f"MuJoCo {fitted}: results differ in the last digits and the thresholds are not "
            "this release's (run `mujoco-rover calibrate`, then the tests)")


_version_checked = False


def warn_calibration_version() -> None:
    """Issue :class:`CalibrationVersionWarning` once per process when the versions differ."""
    global _version_checked
    if _version_checked:
        return
    _version_checked = True
    msg = calibration_version_mismatch()
    if msg is not None:
        warnings.warn(msg, CalibrationVersionWarning, stacklevel=3)


def mujoco_plant(scenario: Scenario) -> Plant:
    """The default plant: the scenario's rover (:mod:`mujoco_rover.rovers`), built under the
    scenario's conditions (:func:`mujoco_rover.conditions.build_model`; the default conditions
    leave its MJCF as compiled)."""
    from . import conditions
    from .plant import MujocoPlant
    from .rovers import calibration_context, load_model, resolve
    rover = resolve(scenario.rover)
    if rover.calibration.is_file():   # none yet while `mujoco-rover calibrate --rover` makes it
        with calibration_context(scenario.rover):
            warn_calibration_version()
    c = scenario.conditions
    if c.is_default:
        model = load_model(rover)
        plant = MujocoPlant(scenario.control_period_s, model=model)
    else:
        from .conditioned_plant import ConditionedPlant
        model, info = conditions.build_model(rover.mjcf, c, scenario.region())
        plant = ConditionedPlant(scenario.control_period_s, model, c, info)
    plant.conditions_info = conditions.resolved(c, model)
    return plant


#: Column names of the core signals, a contract other tools read (README "Output files").
CORE_COLUMNS: tuple[str, ...] = (
    ("t",)
    + tuple(f"x.{n}" for n in OUTPUT_NAMES)
    + tuple(f"y.{n}" for n in OUTPUT_NAMES)
    + tuple(f"u.{n}" for n in INPUT_NAMES)
    + tuple(f"u_a.{n}" for n in INPUT_NAMES)
)
#: The IMU accelerometer (m/s^2) and wheel encoder (rad/s) columns, after the ``ref.*`` ones.
AUX_COLUMNS: tuple[str, ...] = tuple(f"y.{n}" for n in AUX_CHANNELS)
#: The motor current columns (A), appended after the onboard residuals; then the model's
#: prediction and residual ``ihat.<w>``, ``r_i.<w>`` (:data:`CURRENT_MODEL_COLUMNS`).
CURRENT_COLUMNS: tuple[str, ...] = tuple(f"y.{n}" for n in CURRENT_CHANNELS)
#: The onboard model's current columns (:data:`analytic_model.current.COLUMNS`), kept last.
CURRENT_MODEL_COLUMNS: tuple[str, ...] = (tuple(f"ihat.{w}" for w in ("fl", "fr", "rl", "rr"))
                                          + tuple(f"r_i.{w}" for w in ("fl", "fr", "rl", "rr")))


#: With FDIR, the last columns: the navigation pose guidance and control read at each tick
#: (``nav.x``, ``nav.y``, ``nav.psi``: the sensed pose with FDIR's corrections, or its estimate
#: where an exclusion replaces a channel; the held last value of a dropout before it), the
#: actuator command ``motor_power`` (1 on, 0 cut: the plant's motor-power relay), then the
#: mode in force (:data:`analytic_model.fdir.MODE_CODES`: 0 nominal ... 5 hold).
FDIR_COLUMNS: tuple[str, ...] = ("nav.x", "nav.y", "nav.psi", "u.motor_power", "fdir.mode")


@dataclass
class RunResult:
    """Signals of one run, time on axis 0, SI units, radians.

    Attributes
    ----------
    scenario : Scenario
    t : ndarray (N,)
        Tick times, s.
    x : ndarray (N, 6)
        True state ``[u, v, r, x, y, psi]``.
    y : ndarray (N, 6)
        Measurements (with noise and sensor faults).
    y_aux : ndarray (N, 6)
        IMU and encoder samples ``[ax, ay, w_fl, w_fr, w_rl, w_rr]`` (m/s^2, rad/s; the means over
        the period ending at each tick, :mod:`mujoco_rover.sensors`); NaN where the plant has no
        such sensor.
    u : ndarray (N, 2)
        Commanded voltages ``[V_L, V_R]``, V.
    u_a : ndarray (N, 2)
        Applied voltages (``u + f_u``, clipped to ``ctrlrange``), V: what reaches the motors'
        terminals, so 0 V once FDIR has cut the motor power (``u.motor_power`` 0).
    speed_d, heading_d : ndarray (N,)
        Guidance outputs, m/s and rad.
    active_wp : ndarray (N,) of int
        Active waypoint index.
    waypoints : ndarray (n, 2)
    motor_force : ndarray (N, 4) or None
        MuJoCo's actuator force of each dcmotor (``d.actuator_force``, actuator space, N m; the
        joint torque is ``gear`` times it) at the last physics step of tick ``k``, wheels in the
        order ``fl, fr, rl, rr``; None for a plant without motors. Not in ``timeseries.csv``.
    wheel_speed : ndarray (N, 4) or None
        The wheel joints' true speeds at the end of tick ``k``, rad/s, same order; None as
        ``motor_force``. Not in ``timeseries.csv``.
    y_current : ndarray (N, 4) or None
        Measured motor currents ``i_fl i_fr i_rl i_rr`` (A; row ``k`` the mean over
        ``[t_k-1, t_k]``, :meth:`mujoco_rover.plant.MujocoPlant.motor_currents`, through the
        preset's current sense); NaN for a plant without motors. In ``timeseries.csv`` after
        the onboard residuals, then ``ihat.*``, ``r_i.*``.
    reached_s : ndarray (n,)
        Time each waypoint's circle of acceptance was entered (NaN if never), s.
    ctrl_range : ndarray (2,)
        Voltage limits of the plant, V.
    extra : dict of str -> ndarray (N,)
        Further named columns: the onboard residuals (``yhat.*``, ``r_y.*``, ``yhat_ol.*``,
        ``r_y_ol.*``, ``uhat.*``, ``r_u.*``, ``genisa.*``).
    genisa : dict or None
        GENISA statistics of the run (iterations, non-converged steps).
    """

    scenario: Scenario
    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    u: np.ndarray
    u_a: np.ndarray
    speed_d: np.ndarray
    heading_d: np.ndarray
    active_wp: np.ndarray
    waypoints: np.ndarray
    reached_s: np.ndarray
    ctrl_range: np.ndarray
    extra: dict[str, np.ndarray] = field(default_factory=dict)
    genisa: dict | None = None
    y_aux: np.ndarray | None = None
    motor_force: np.ndarray | None = None
    wheel_speed: np.ndarray | None = None
    #: The resolved operating conditions (summary.json ``conditions``); None for a plant
    #: without them (the analytic one).
    conditions: dict | None = None
    y_current: np.ndarray | None = None
    #: With ``run(..., onboard_stream=True)``: the onboard diagnosis that ran inside the loop,
    #: closed (:class:`analytic_model.onboard.OnboardDiagnosis`; its ``events``)
    onboard_stream: object = None
    #: With FDIR (``scenario.fdir``): the supervisor that acted in the loop
    #: (:class:`analytic_model.fdir.FDIR`: its ``responses``, ``safe_stop_s``), else None.
    #: ``fdir.safe_stop_s`` is the hook for summary.json's ``mission.safe_stop_s``.
    fdir: object = None

    def columns(self) -> tuple[list[str], np.ndarray]:
        """Column names and the (N, ncol) table of ``timeseries.csv``."""
        names = list(CORE_COLUMNS) + ["ref.speed_d", "ref.heading_d", "ref.waypoint"]
        cols = [self.t[:, None], self.x, self.y, self.u, self.u_a,
                self.speed_d[:, None], self.heading_d[:, None], self.active_wp[:, None]]
        if self.y_aux is not None:
            names += list(AUX_COLUMNS)
            cols.append(self.y_aux)
        last = [k for k in CURRENT_MODEL_COLUMNS + FDIR_COLUMNS if k in self.extra]
        # with [adapt] enabled, the adaptation's estimates (analytic_model.adapt) after them
        last += [k for k in self.extra if k.startswith("est.")]
        for k, v in self.extra.items():
            if k not in last:
                names.append(k)
                cols.append(np.asarray(v, dtype=float)[:, None])
        if self.y_current is not None:      # appended: every earlier column keeps its place
            names += list(CURRENT_COLUMNS)
            cols.append(self.y_current)
        for k in last:
            names.append(k)
            cols.append(np.asarray(self.extra[k], dtype=float)[:, None])
        return names, np.hstack(cols)


def analytic_plant(scenario: Scenario) -> Plant:
    """The analytic model as the plant (no model mismatch: residuals vanish)."""
    from .analytic_plant import AnalyticPlant
    from .rovers import calibration_context, resolve
    rover = resolve(scenario.rover)      # its own calibrated model and voltage limit
    with calibration_context(scenario.rover):
        from analytic_model import calibration
        params = calibration.default_params()
    v = rover.voltage_limit_v
    return AnalyticPlant(scenario.control_period_s, params=params, ctrl_range=(-v, v))


PLANTS: dict[str, Callable[[Scenario], Plant]] = {"mujoco": mujoco_plant, "analytic": analytic_plant}


def run(scenario: Scenario, plant_factory: Callable[[Scenario], Plant] = mujoco_plant,
        onboard: bool = True, model_params=None, onboard_stream: bool = False,
        on_response: Callable[[dict], None] | None = None) -> RunResult:
    """Simulate ``scenario``; a pure function of the scenario (and its seed).

    Parameters
    ----------
    scenario : Scenario
    plant_factory : callable
        Builds "the system" (default: the MJCF rover in MuJoCo).
    onboard : bool
        Run the onboard FDI beside the rover (:func:`analytic_model.batch.fdi_columns`, the
        module docstring says why after the loop): the model sees only ``y_k`` and ``u_k``. Its
        residual columns go into ``extra``.
    model_params : analytic_model.RoverParams, optional
        The onboard model's parameters (default: the shipped calibration).
    onboard_stream : bool
        Also run the onboard diagnosis inside the loop, one ``step`` per tick with what the
        rover has at that tick (:class:`analytic_model.onboard.OnboardDiagnosis`), into
        ``result.onboard_stream``; nothing in the loop acts on it. Run it inside the rover's
        calibration context (:func:`mujoco_rover.pipeline.run_scenario` does).
        With ``scenario.fdir`` the object runs in the loop whatever this says, and the FDIR
        supervisor (:class:`analytic_model.fdir.FDIR`) acts on its findings: guidance and
        control read the measurement it corrects or replaces, the speed it scales and it
        shapes the commanded voltages (``u`` is what was sent, as the onboard model is fed).
    on_response : callable, optional
        Called with each FDIR response's record as it starts (``mujoco-rover run`` prints it).

    Raises
    ------
    mujoco_rover.plant.PhysicsError
        On a MuJoCo warning or a non-finite state.
    """
    plant = plant_factory(scenario)
    dt = plant.control_period_s
    if abs(dt - scenario.control_period_s) > 1e-9 * scenario.control_period_s:
        from .plant import PlantConfigError
        raise PlantConfigError(f"the plant's control period {dt:g} s differs from the "
                               f"scenario's {scenario.control_period_s:g} s")
    n = scenario.n_ticks
    rng = np.random.default_rng(scenario.seed)
    sensors = Sensors(scenario.noise, rng, dt, aux_rng(scenario.seed), current_rng(scenario.seed))
    aux_truth = getattr(plant, "aux_truth", None)
    motor_currents = getattr(plant, "motor_currents", None)
    no_current = np.full(4, np.nan)
    no_aux = (np.zeros(2), np.full(4, np.nan))
    faults = FaultSchedule(scenario.faults, rng)
    model_faults = faults.has_model_faults
    if model_faults and not hasattr(plant, "set_model_faults"):
        from .plant import PlantConfigError
        raise PlantConfigError("motor and wheel faults change the MJCF model: they need the "
                               "MuJoCo plant")
    if not scenario.conditions.is_default and not hasattr(plant, "supply_clip"):
        from .plant import PlantConfigError
        raise PlantConfigError("operating conditions are built into the MJCF model: they need "
                               "the MuJoCo plant")
    # A dropout makes a channel NaN: the rover's navigation holds its last valid value.
    hold = any(f.kind == "dropout" for f in scenario.faults)
    y_last = np.zeros(6)
    read_motors = getattr(plant, "motor_readings", None)
    supply_clip = getattr(plant, "supply_clip", None)     # the battery's limit (conditions)
    waypoints = scenario.resolved_waypoints()
    guidance = LOSGuidance(waypoints, scenario.start[:2], scenario.guidance)
    lo, hi = (float(v) for v in plant.ctrl_range)
    controller = Controller(scenario.control, dt, voltage_limit=min(-lo, hi))

    t = np.arange(n) * dt
    X = np.empty((n, 6))
    Y = np.empty((n, 6))
    YA = np.empty((n, 6))
    YI = np.empty((n, 4))
    U = np.empty((n, 2))
    UA = np.empty((n, 2))
    SPD = np.empty(n)
    HDG = np.empty(n)
    WP = np.empty(n, dtype=np.int64)
    M = np.empty((n, 8)) if read_motors is not None else None

    params = None
    if onboard:  # loaded before the loop: a broken calibration file stops the run at once
        from analytic_model import calibration
        if model_params is not None:
            params = model_params
        else:     # the rover's own calibration (mujoco_rover.rovers), never its MJCF
            from .rovers import calibration_context
            with calibration_context(scenario.rover):
                params = calibration.default_params()

    stream = None
    fdir = None
    if scenario.fdir and not onboard:
        raise ValueError("FDIR acts on the onboard diagnosis: it needs onboard=True")
    if onboard and (onboard_stream or scenario.fdir):
        from .onboard_inputs import onboard_diagnosis_for
        stream = onboard_diagnosis_for(scenario, plant.ctrl_range, params)
    if scenario.fdir:
        from analytic_model import sensing
        from analytic_model.detect import motors
        from analytic_model.fdir import FDIR
        sc = scenario.control
        fdir = FDIR(dt, (lo, hi), scenario.guidance.acceptance_radius_m,
                    cruise_voltage_v=sc.speed_feedforward_v_per_mps
                    * scenario.guidance.speed_max_mps,
                    heading_margin_v=sc.heading.integral_limit, params=params,
                    normalisation=stream.settings.normalisation(),
                    current_sense=motors.SENSES.get(scenario.noise),
                    navigation=sensing.NAV_SENSES[scenario.noise])
        modes: list[int] = []        # fdir.mode per tick
        nav_flat: list = []          # the pose guidance and control read, 3 a tick
        POWER = np.ones(n)
        cut = getattr(plant, "set_motor_power", None)
        if cut is None:
            from .plant import PlantConfigError
            raise PlantConfigError("FDIR's safe stop needs a plant with a motor-power relay "
                                   "(set_motor_power)")
        n_printed = 0
        hold = True          # the navigation's held values are what FDIR corrects or replaces
    t_list = t.tolist()       # the tick times as Python floats (the same values)
    x = plant.reset(scenario.start)
    for k in range(n):
        tk = t_list[k]
        y = faults.apply_sensor(sensors.measure(x), tk)
        YA[k] = ya = sensors.measure_aux(*(aux_truth() if aux_truth is not None else no_aux))
        YI[k] = yi = sensors.measure_current(motor_currents() if motor_currents is not None
                                             else no_current)
        y_nav = y
        if fdir is not None:
            s_y = sum(y.tolist())
            if not s_y - s_y == 0.0:   # a channel NaN (or infinite): the held values
                y_nav = np.where(np.isnan(y), y_last, y)
            y_last = y_nav
            y_nav = fdir.measurement(y_nav, tk, stream.fdi.model_velocity()
                                     if fdir.reads_model_velocity else None, y)
            nav_flat.extend(y_nav[3:6])   # floats (no list kept a tick for the GC to walk)
        elif hold:
            y_nav = np.where(np.isnan(y), y_last, y)
            y_last = y_nav
        g = guidance.update(tk, y_nav[3], y_nav[4], y_nav[5])
        if guidance.finished:
            u = controller.stop()
            if fdir is not None:
                # motors off as applied: 0 V commanded with an offset on a side would drive the
                # parked rover (docs/fdir.md "The input offset"): with an input compensation
                # FDIR cuts the motor power (from the next tick; until then the compensation
                # holds); the other responses leave 0 V as it is
                fdir.mission_complete(tk)
                u = fdir.command(u, tk)       # a tuple of floats, as every reader takes it
                fdir.bump = None          # the integrators are cleared at rest: no hand-over
        elif fdir is not None:
            u = controller.update(g.speed_d * fdir.speed_scale, g.heading_d, y_nav[0],
                                  y_nav[2], y_nav[5])
            u = fdir.command(u, tk)
            if fdir.bump is not None:      # a compensation starts: bumpless hand-over
                controller.shift(*fdir.bump)
                fdir.bump = None
        else:
            u = controller.update(g.speed_d, g.heading_d, y_nav[0], y_nav[2], y_nav[5])
        a_l, a_r = faults.apply_input(u, tk).tolist()
        # np.clip's result with Python floats (np.clip costs 5 us on two elements).
        u_a = np.array([min(max(a_l, lo), hi), min(max(a_r, lo), hi)])
        if supply_clip is not None:
            u_a = supply_clip(u_a)
        if fdir is not None:
            if not fdir.motor_power and plant.motor_power:   # cut at the last tick: from this
                cut(False)                                    # tick's physics step on
            if not plant.motor_power:    # the relay open: the terminals get 0 V (u_a is what
                u_a = plant.terminal_voltages(u_a)            # reaches the motors)
                POWER[k] = 0.0
        X[k], Y[k], U[k], UA[k] = x, y, u, u_a
        if stream is not None:       # what the rover has at tick k: y, u, the IMU, encoders
            ws = ya[2:]              # (this tick's arrays: YA[k], YI[k] hold the same values)
            events = stream.step(y, u, tk, accel=ya[:2], wheel_speed=ws, current=yi)
            if fdir is not None:     # acts from the next tick on: a verdict at t uses data to t
                fdir.check(tk, y, *stream.latest, current=yi,   # a revert is a record too
                           wheel_speed=ws, held=stream.held_at)
                if events:               # (none: nothing to react to)
                    fdir.observe(events, tk, inputs=stream.input_log,
                                 channels=stream.channel_log)
                if on_response is not None and len(fdir.responses) > n_printed:
                    for rec in fdir.responses[n_printed:]:   # each record of this tick
                        on_response(rec)                     # (restores too)
                    n_printed = len(fdir.responses)
                modes.append(fdir.mode_code)
        SPD[k], HDG[k], WP[k] = g.speed_d, g.heading_d, g.active
        if model_faults:
            plant.set_model_faults(faults.model_state(tk))
        x = plant.step(u_a)
        if M is not None:
            M[k] = read_motors()

    result = RunResult(scenario=scenario, t=t, x=X, y=Y, u=U, u_a=UA, speed_d=SPD, heading_d=HDG,
                       active_wp=WP, waypoints=waypoints, reached_s=guidance.reached_s.copy(),
                       ctrl_range=np.array([lo, hi]), y_aux=YA,
                       motor_force=None if M is None else M[:, :4],
                       wheel_speed=None if M is None else M[:, 4:],
                       conditions=getattr(plant, "conditions_info", None), y_current=YI,
                       onboard_stream=stream if onboard_stream else None, fdir=fdir)
    if onboard_stream and stream is not None:   # kept: its verdict on the whole log (FDIR alone
        stream.close()                           # needs none: the one-pass form below gives it)
    if onboard:
        from .onboard_inputs import fdi_columns_for
        # With the tick form stepped in the loop, its open-loop model's rows are the ones the
        # one pass would compute again (the same floats: tests/test_runner_stream_columns.py);
        # with [adapt] enabled the columns are the adapted model's (analytic_model.adapt)
        cols, result.genisa = fdi_columns_for(scenario, params, Y, U, (lo, hi), y_aux=YA,
                                              y_current=YI,
                                              open_loop=None if stream is None
                                              else stream.fdi.open_loop())
        result.extra.update(cols)
    if fdir is not None:     # the last columns of timeseries.csv (RunResult.columns)
        NAV = np.array(nav_flat, dtype=float).reshape(n, 3)
        MODE = np.array(modes, dtype=float)
        for i, name in enumerate(FDIR_COLUMNS[:3]):
            result.extra[name] = NAV[:, i]
        result.extra["u.motor_power"] = POWER
        result.extra["fdir.mode"] = MODE
    return result
