"""Scenarios: pure data describing a run (README "Scenario files").

A scenario holds everything a run depends on: duration, start pose, waypoints, guidance and
controller settings, control rate, faults, sensor noise and the seed. The runner is a pure
function of it. Scenarios come from bundled TOML files (``mujoco_rover/scenarios/``), from a
user's TOML file, or are built in Python; every key has a default, so a file holding only
``waypoints = [[x, y], ...]`` is a valid scenario.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import re
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from .conditions import Conditions, ConditionsError, check_run as check_conditions
from .conditions import from_dict as conditions_from_dict, region_of
from .control import ControlSettings, PIDGains
from .faults import FaultSpec, FaultSpecError, check_onsets
from .guidance import PATTERNS, GuidanceSettings
from .sensors import PRESETS as NOISE_PRESETS


class ScenarioError(ValueError):
    """A scenario that cannot be run (the message is one line for the user)."""


@dataclass(frozen=True)
class Pattern:
    """A generated waypoint pattern: ``kind`` in :data:`mujoco_rover.guidance.PATTERNS` and its
    keyword arguments (see :func:`~mujoco_rover.guidance.serpentine`,
    :func:`~mujoco_rover.guidance.lawnmower`)."""

    kind: str = "serpentine"
    params: tuple[tuple[str, float], ...] = ()

    def waypoints(self, start: tuple[float, float]) -> np.ndarray:
        return PATTERNS[self.kind](start=start, **dict(self.params))


@dataclass(frozen=True)
class Scenario:
    """One run, as data.

    Parameters
    ----------
    name : str
        Label, used in the default output folder name.
    description : str
        One line saying what the scenario is for (``mujoco-rover scenarios`` lists it); optional.
    duration_s : float
        Simulated time, s.
    control_rate_hz : float
        Rate of guidance, control, sensing and logging, Hz; its period must be an integer multiple
        of the MJCF timestep.
    seed : int
        Seed of every random draw of the run (sensor noise).
    noise : str
        Sensor preset (:data:`mujoco_rover.sensors.PRESETS`): ``"none"`` (ideal, the paper),
        ``"default"`` (white noise) or ``"field"`` (10 Hz held GNSS, Gauss-Markov position
        error, gyro bias walk, accelerometer offset, quantised encoders).
    start : tuple of float
        Initial pose ``(x, y, psi)``, m and rad; the rover starts at rest.
    waypoints : tuple of (float, float) or None
        Explicit waypoints, m; ``None`` means "generate from ``pattern``".
    pattern : Pattern
        Waypoint generator used when ``waypoints`` is ``None``.
    guidance : GuidanceSettings
    control : ControlSettings
    faults : tuple of FaultSpec
    conditions : Conditions
        Operating conditions (:mod:`mujoco_rover.conditions`): payload, friction, patches,
        slope, terrain, battery, events; the default is today's rover on flat ground.
    fdir : bool
        ``[fdir] enabled``: the rover acts on its onboard diagnosis (closed-loop FDIR,
        :mod:`analytic_model.fdir`, docs/fdir.md). Default False: nothing changes.
    adapt : bool
        ``[adapt] enabled``: the onboard model adapts online to the operating conditions
        (:mod:`analytic_model.adapt`, docs/conditions.md): the detector reads what the adapted
        model cannot explain. Default False: nothing changes.
    rover : str
        The rover (:mod:`mujoco_rover.rovers`): ``"jackal"`` (default), ``"4wd3"``, or a path to an
        MJCF file (in a TOML file, relative to it). Its controller gains and guidance settings are
        the defaults of the ``[control]`` and ``[guidance]`` keys the scenario does not set.
    explicit : frozenset of str
        The ``[control]`` and ``[guidance]`` keys the scenario set (``control.speed.kp``,
        ``guidance.speed_max_mps``, ...): :meth:`with_rover` keeps them and takes the rest from
        the new rover. Not part of the scenario's identity.
    """

    name: str = "custom"
    description: str = ""
    duration_s: float = 100.0
    control_rate_hz: float = 100.0
    seed: int = 0
    noise: str = "none"
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)
    waypoints: tuple[tuple[float, float], ...] | None = None
    pattern: Pattern = field(default_factory=Pattern)
    guidance: GuidanceSettings = field(default_factory=GuidanceSettings)
    control: ControlSettings = field(default_factory=ControlSettings)
    faults: tuple[FaultSpec, ...] = ()
    conditions: Conditions = field(default_factory=Conditions)
    rover: str = "jackal"
    fdir: bool = False
    adapt: bool = False
    explicit: frozenset = field(default=frozenset(), compare=False, repr=False)

    def __post_init__(self) -> None:
        validate(self)
        # Built in Python with the Jackal's defaults for another rover: that rover's defaults.
        if self.rover != "jackal" and not self.explicit:
            from .rovers import resolve
            r = resolve(self.rover)
            if self.control == ControlSettings():
                object.__setattr__(self, "control", r.control)
            if self.guidance == GuidanceSettings():
                object.__setattr__(self, "guidance", r.guidance)

    def with_rover(self, rover: str) -> "Scenario":
        """This scenario on ``rover`` (a name or an MJCF path, relative to the current folder):
        the ``[control]`` and ``[guidance]`` keys it set (:attr:`explicit`) are kept, the others
        are the new rover's defaults."""
        from .rovers import RoverError, is_path, resolve
        if isinstance(rover, str) and is_path(rover):
            rover = str(Path(rover).resolve())
        try:
            new, old = resolve(rover), resolve(self.rover)
        except RoverError as e:
            raise ScenarioError(str(e)) from None
        def keep(cur, old_d, new_d, prefix):
            return dataclasses.replace(new_d, **{f.name: getattr(cur, f.name)
                                                 for f in dataclasses.fields(cur)
                                                 if f"{prefix}{f.name}" in self.explicit})
        c = self.control
        control = ControlSettings(
            speed=keep(c.speed, old.control.speed, new.control.speed, "control.speed."),
            heading=keep(c.heading, old.control.heading, new.control.heading, "control.heading."),
            speed_feedforward_v_per_mps=(c.speed_feedforward_v_per_mps
                                         if "control.speed_feedforward_v_per_mps" in self.explicit
                                         else new.control.speed_feedforward_v_per_mps))
        guidance = keep(self.guidance, old.guidance, new.guidance, "guidance.")
        return dataclasses.replace(self, rover=rover, control=control, guidance=guidance,
                                   explicit=self.explicit | {"rover"})

    @property
    def control_period_s(self) -> float:
        return 1.0 / self.control_rate_hz

    @property
    def n_ticks(self) -> int:
        """Number of control ticks (rows of the time series)."""
        return int(round(self.duration_s * self.control_rate_hz))

    def resolved_waypoints(self) -> np.ndarray:
        """Waypoints as an array of shape (n, 2), m."""
        if self.waypoints is not None:
            return np.array(self.waypoints, dtype=float).reshape(-1, 2)
        return self.pattern.waypoints(self.start[:2])

    def replace(self, **changes) -> "Scenario":
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        """A JSON-able dict (also the TOML schema, table by table)."""
        d = {
            "name": self.name, "description": self.description, "duration_s": self.duration_s,
            "control_rate_hz": self.control_rate_hz, "seed": self.seed, "noise": self.noise,
            "start": list(self.start),
            "waypoints": self.resolved_waypoints().tolist(),
            "guidance": dataclasses.asdict(self.guidance),
            "control": {
                "speed": dataclasses.asdict(self.control.speed),
                "heading": dataclasses.asdict(self.control.heading),
                "speed_feedforward_v_per_mps": self.control.speed_feedforward_v_per_mps,
            },
            "faults": [f.to_dict() for f in self.faults],
        }
        if self.rover != "jackal":     # absent for the Jackal: older scenarios hash as before
            d["rover"] = self.rover
        if self.waypoints is None:
            d["pattern"] = {"kind": self.pattern.kind, **dict(self.pattern.params)}
        if not self.conditions.is_default:     # absent by default: campaign hashes unchanged
            d["conditions"] = self.conditions.to_dict()
        if self.fdir:                          # absent by default: hashes unchanged
            d["fdir"] = {"enabled": True}
        if self.adapt:                         # absent by default: hashes unchanged
            d["adapt"] = {"enabled": True}
        return d

    def region(self) -> tuple[float, float, float, float]:
        """The route's region (:func:`mujoco_rover.conditions.region_of`)."""
        return region_of(self.start, self.resolved_waypoints())


#: How much faster than the guidance's cruise speed (``guidance.speed_max_mps``)
#: :func:`shortest_route_time_s` lets the rover drive: the speed loop overshoots the cruise speed
#: on long straight legs (measured peak surge 1.193 m/s at 1 m/s on lawnmower-nominal, 1.076 m/s
#: on the paper's serpentine), and the average over a route is below its peak.
ROUTE_SPEED_MARGIN = 1.25


def route_length_m(s: Scenario) -> float:
    """Length of the route from the start position through every waypoint in order, m."""
    p = np.vstack([np.asarray(s.start[:2], dtype=float), s.resolved_waypoints()])
    return float(np.hypot(*np.diff(p, axis=0).T).sum())


def shortest_route_time_s(s: Scenario) -> float:
    """A lower bound on the time the rover takes to reach the last waypoint, s.

    The rover need only enter each waypoint's circle of acceptance, so each leg may be shorter
    than the distance between its waypoints by up to two radii (one for the first leg, which
    starts at the start position); the bound drives those shortened legs at
    :data:`ROUTE_SPEED_MARGIN` times the cruise speed, without slowing down at the waypoints.
    paper-nominal needs 51.5 s by this bound and 90.9 s in fact; lawnmower-nominal 52.8 s and
    85.2 s (``runner.run`` on the bundled scenarios, the last ``reached_s``).
    """
    p = np.vstack([np.asarray(s.start[:2], dtype=float), s.resolved_waypoints()])
    legs = np.hypot(*np.diff(p, axis=0).T)
    radius = s.guidance.acceptance_radius_m
    cut = np.full(len(legs), 2.0 * radius)
    cut[0] = radius
    speed = ROUTE_SPEED_MARGIN * s.guidance.speed_max_mps
    return float(np.maximum(legs - cut, 0.0).sum() / speed)


MIN_TICKS = 2
"""Fewest control ticks a run may have: the onboard FDI's accelerations need two measurements."""

#: The largest log a run may keep, bytes: ticks x :data:`LOG_COLUMNS` x 8-byte floats. A run
#: holds its whole log in memory (the state, measurement, voltage and residual arrays, then the
#: table ``timeseries.csv`` is written from: several copies at its peak), and the CSV takes about
#: twice the log on disk (10 significant digits and a comma per value). 1 GiB keeps a run within
#: a few GB of memory on an ordinary machine; at the default 100 Hz it is
#: ``max_duration_s(100) = 15978.30`` s (4.4 h) of simulated time, far beyond any route here
#: (the bundled ones take 100-120 s): longer studies are campaigns of shorter runs.
MAX_LOG_BYTES = 1 << 30
#: Columns of the log counted against :data:`MAX_LOG_BYTES`: ``timeseries.csv`` has 70 with the
#: onboard FDI (58, then the four motor currents ``y.i_*`` and their ``ihat.*``, ``r_i.*``),
#: 75 with FDIR's and 84 with the adaptation's fourteen ``est.*`` (the two are not run
#: together), the bound itself (a test checks it holds).
LOG_COLUMNS = 84


#: The most legs (rows) a generated pattern may have. A serpentine's default 7 m leg takes 7 s
#: at the cruise speed: 10,000 legs are 70,000 s, beyond the longest run a log may hold
#: (:func:`max_duration_s`, 15,978 s at 100 Hz), so no runnable route is refused; more only costs
#: time (10^7 legs took 19 s to generate, before anything ran).
MAX_PATTERN_LEGS = 10_000


def max_ticks() -> int:
    """The most control ticks a run may have (:data:`MAX_LOG_BYTES`)."""
    return MAX_LOG_BYTES // (LOG_COLUMNS * 8)


def max_duration_s(control_rate_hz: float) -> float:
    """The longest simulated time, s, a run at ``control_rate_hz`` may have (:func:`max_ticks`)."""
    return max_ticks() / control_rate_hz


def check_size(duration_s: float, control_rate_hz: float) -> None:
    """Raise :class:`ScenarioError` if a run of ``duration_s`` at ``control_rate_hz`` (both
    finite and > 0) cannot be simulated and stored: fewer than :data:`MIN_TICKS` ticks, or a log
    beyond :data:`MAX_LOG_BYTES`. Checked by :func:`validate` on every scenario; a campaign
    checks its grid's longest run with it before running any."""
    ticks = duration_s * control_rate_hz          # a float: no overflow, however large
    if ticks > max_ticks():
        raise ScenarioError(
            f"duration_s {duration_s:g} s at control_rate_hz {control_rate_hz:g} is "
            f"{ticks:.3g} control ticks, more than the {max_ticks()} a run's log may hold "
            f"({LOG_COLUMNS} columns of 8 bytes within {MAX_LOG_BYTES >> 30} GiB); at this rate "
            f"a run may last at most {max_duration_s(control_rate_hz):g} s")
    n = int(round(ticks))
    if n < MIN_TICKS:
        raise ScenarioError(
            f"duration_s {duration_s:g} s at control_rate_hz {control_rate_hz:g} is "
            f"{n} control tick(s); a run needs at least {MIN_TICKS}")


def _finite(name: str, v: Any, positive: bool = False, nonneg: bool = False) -> None:
    try:     # an integer too large for a float is not finite either (TOML allows it)
        finite = not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v)
    except OverflowError:
        finite = False
    if not finite:
        raise ScenarioError(f"{name} must be a finite number, got {v!r}")
    if positive and v <= 0:
        raise ScenarioError(f"{name} must be > 0, got {v!r}")
    if nonneg and v < 0:
        raise ScenarioError(f"{name} must be >= 0, got {v!r}")


def validate(s: Scenario) -> None:
    """Raise :class:`ScenarioError` naming the first problem of ``s``."""
    if not isinstance(s.description, str) or "\n" in s.description or "\r" in s.description:
        raise ScenarioError(f"description must be one line of text, got {s.description!r}")
    _finite("duration_s", s.duration_s, positive=True)
    _finite("control_rate_hz", s.control_rate_hz, positive=True)
    check_size(s.duration_s, s.control_rate_hz)
    if isinstance(s.seed, bool) or not isinstance(s.seed, int) or s.seed < 0:
        raise ScenarioError(f"seed must be a non-negative integer, got {s.seed!r}")
    if not isinstance(s.fdir, bool):
        raise ScenarioError(f"fdir.enabled must be true or false, got {s.fdir!r}")
    if not isinstance(s.adapt, bool):
        raise ScenarioError(f"adapt.enabled must be true or false, got {s.adapt!r}")
    if s.adapt and s.fdir:
        raise ScenarioError("adapt.enabled and fdir.enabled together are not supported: FDIR's "
                            "responses read the unadapted residuals and model "
                            "(docs/conditions.md, \"Adapting to the conditions\")")
    if s.noise not in NOISE_PRESETS:
        raise ScenarioError(f"noise must be one of {', '.join(NOISE_PRESETS)}, got {s.noise!r}")
    if len(s.start) != 3:
        raise ScenarioError(f"start must be [x, y, psi], got {list(s.start)!r}")
    for i, v in enumerate(s.start):
        _finite(f"start[{i}]", v)
    if s.waypoints is not None:
        if len(s.waypoints) == 0:
            raise ScenarioError("waypoints must hold at least one [x, y] pair")
        for i, w in enumerate(s.waypoints):
            if len(w) != 2:
                raise ScenarioError(f"waypoints[{i}] must be [x, y], got {list(w)!r}")
            for v in w:
                _finite(f"waypoints[{i}]", v)
    elif s.pattern.kind not in PATTERNS:
        raise ScenarioError(
            f"pattern kind must be one of {', '.join(PATTERNS)}, got {s.pattern.kind!r}")
    else:
        for k, v in s.pattern.params:
            if k in ("legs", "rows") and isinstance(v, (int, float)) and v > MAX_PATTERN_LEGS:
                raise ScenarioError(f"pattern.{k} must be at most {MAX_PATTERN_LEGS}, got {v!r}")
        try:
            s.pattern.waypoints(s.start[:2])
        except (TypeError, ValueError) as e:
            raise ScenarioError(f"pattern {s.pattern.kind}: {e}") from None
    g = s.guidance
    for k in ("lookahead_m", "acceptance_radius_m", "slowdown_distance_m", "speed_max_mps"):
        _finite(f"guidance.{k}", getattr(g, k), positive=True)
    _finite("guidance.speed_min_mps", g.speed_min_mps, nonneg=True)
    if g.speed_min_mps > g.speed_max_mps:
        raise ScenarioError("guidance.speed_min_mps must not exceed guidance.speed_max_mps")
    for loop in ("speed", "heading"):
        gains = getattr(s.control, loop)
        for k in ("kp", "ki", "kd", "integral_limit"):
            _finite(f"control.{loop}.{k}", getattr(gains, k), nonneg=True)
    _finite("control.speed_feedforward_v_per_mps", s.control.speed_feedforward_v_per_mps, nonneg=True)
    try:
        check_onsets(s.faults, s.duration_s)
    except FaultSpecError as e:
        raise ScenarioError(str(e)) from None
    from .rovers import ROVERS, is_path
    if not isinstance(s.rover, str) or not (s.rover in ROVERS or is_path(s.rover)):
        raise ScenarioError(f"rover must be one of {', '.join(ROVERS)} or a path to an MJCF "
                            f"file, got {s.rover!r}")
    if is_path(s.rover) and not Path(s.rover).is_file():
        raise ScenarioError(f"rover MJCF file {s.rover!r} not found")
    if not isinstance(s.conditions, Conditions):
        raise ScenarioError(f"conditions must be a Conditions, got {s.conditions!r}")
    if not s.conditions.is_default:
        try:
            check_conditions(s.conditions, s.duration_s, s.region())
        except ConditionsError as e:
            raise ScenarioError(str(e)) from None


# ----------------------------------------------------------------------------- TOML

_TOP_KEYS = {"name", "description", "duration_s", "control_rate_hz", "seed", "noise", "start",
             "waypoints", "pattern", "guidance", "control", "faults", "conditions",
             "rover", "fdir", "adapt"}
_SWITCH_KEYS = {"enabled"}   # the [fdir] and [adapt] tables
_GUIDANCE_KEYS = {f.name for f in dataclasses.fields(GuidanceSettings)}
_PID_KEYS = {f.name for f in dataclasses.fields(PIDGains)}
_CONTROL_KEYS = {"speed", "heading", "speed_feedforward_v_per_mps"}
_FAULT_KEYS = {"location", "kind", "magnitude", "onset_s", "ramp_s", "until_s", "period_s", "duty"}
_FAULT_REQUIRED = {"location", "onset_s"}     # magnitude too, for the kinds that take one


def _line_of(text: str, key: str) -> str:
    """' (line N)' for the first line assigning or opening ``key``, or '' if not found."""
    pat = re.compile(rf"^\s*(\[\[?\s*)?([\w.\"]*\.)?\"?{re.escape(key)}\"?\s*(=|\]|\.)")
    for i, line in enumerate(text.splitlines(), 1):
        if pat.match(line):
            return f" (line {i})"
    return ""


def _line_in_table(text: str, table: str, key: str) -> str:
    """' (line N)' for ``key`` inside the ``[table]`` table of ``text``, or ''."""
    head = re.compile(rf"^\s*\[\s*{re.escape(table)}\s*\]")
    pat = re.compile(rf"^\s*\"?{re.escape(key)}\"?\s*=")
    inside = False
    for i, line in enumerate(text.splitlines(), 1):
        if line.lstrip().startswith("["):
            inside = bool(head.match(line))
        elif inside and pat.match(line):
            return f" (line {i})"
    return ""


def _check_keys(table: dict, allowed: set[str], where: str, text: str) -> None:
    for k in table:
        if k not in allowed:
            raise ScenarioError(
                f"unknown key {where}{k!r}{_line_of(text, k)}; allowed: {', '.join(sorted(allowed))}")


def _table(d: dict, key: str, where: str) -> dict:
    v = d.get(key, {})
    if not isinstance(v, dict):
        raise ScenarioError(f"{where}{key} must be a table")
    return v


def from_toml_text(text: str, source: str = "<string>") -> Scenario:
    """Build a scenario from TOML text (unknown keys are errors)."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        msg = str(e)
        if "end of document" in msg:     # tomllib names no line then: the last one is at fault
            msg = msg.replace("at end of document", f"at end of document, line {len(text.splitlines())}")
        raise ScenarioError(f"{source}: malformed TOML: {msg}") from None
    try:
        return _from_dict(doc, text, Path(source).stem, Path(source).parent)
    except ScenarioError as e:
        msg = str(e)
        if "(line " not in msg:
            msg = _with_line(msg, text)
        raise ScenarioError(f"{source}: {msg}") from None


def _with_line(msg: str, text: str) -> str:
    """``msg``, whose first word names the value at fault (``duration_s``, ``guidance.lookahead_m``,
    ``faults[1]``, ``pattern.legs``), with the TOML line that sets it, where one can be found."""
    m = re.match(r"([A-Za-z_]\w*(?:\[\d+\])?(?:\.[A-Za-z_]\w*)*)(?=[\s:,]|$)", msg)
    if not m:
        return msg
    parts = m.group(1).split(".")
    index = re.fullmatch(r"(\w+)\[(\d+)\]", parts[0])
    if index:                                   # faults[i]: the i-th [[faults]] header
        name, i = index.group(1), int(index.group(2))
        heads = [n for n, line in enumerate(text.splitlines(), 1)
                 if re.match(rf"^\s*\[\[\s*{name}\s*\]\]", line)]
        return f"{msg} (line {heads[i]})" if i < len(heads) else msg
    key, table = parts[-1], parts[:-1]
    current: list[str] = []
    for n, line in enumerate(text.splitlines(), 1):
        head = re.match(r"^\s*\[\s*([\w.]+)\s*\]", line)
        if head:
            current = head.group(1).split(".")
            if current == parts:                # the key names a table: its header
                return f"{msg} (line {n})"
            continue
        if current == table and re.match(rf"^\s*\"?{re.escape(key)}\"?\s*=", line):
            return f"{msg} (line {n})"
    return msg


def _from_dict(doc: dict, text: str, default_name: str, base_dir: Path = Path(".")) -> Scenario:
    _check_keys(doc, _TOP_KEYS, "", text)
    kw: dict[str, Any] = {"name": doc.get("name", default_name)}
    # The rover first: its gains and guidance are the defaults of the keys not set below.
    from .rovers import RoverError, is_path, resolve as resolve_rover
    rover = doc.get("rover", "jackal")
    if isinstance(rover, str) and is_path(rover):
        rover = str((base_dir / rover).resolve())
    try:
        rover_d = resolve_rover(rover)
    except RoverError as e:
        raise ScenarioError(f"{e}{_line_of(text, 'rover')}") from None
    kw["rover"] = rover
    explicit = set()
    if not isinstance(kw["name"], str) or not re.fullmatch(r"[\w.-]+", kw["name"]):
        raise ScenarioError(f"name must be a word of letters, digits, '-', '_' or '.', got {kw['name']!r}")
    for k in ("description", "duration_s", "control_rate_hz", "seed", "noise"):
        if k in doc:
            kw[k] = doc[k]
    if "start" in doc:
        if not isinstance(doc["start"], list):
            raise ScenarioError("start must be [x, y, psi]")
        kw["start"] = tuple(doc["start"])
    if "waypoints" in doc:
        if "pattern" in doc:
            raise ScenarioError("give either waypoints or [pattern], not both")
        wps = doc["waypoints"]
        if not isinstance(wps, list) or not all(isinstance(w, list) for w in wps):
            raise ScenarioError(f"waypoints must be a list of [x, y] pairs{_line_of(text, 'waypoints')}")
        kw["waypoints"] = tuple(tuple(w) for w in wps)
    if "pattern" in doc:
        p = dict(_table(doc, "pattern", ""))
        kind = p.pop("kind", "serpentine")
        if isinstance(kind, str) and kind in PATTERNS:
            params = inspect.signature(PATTERNS[kind]).parameters
            _check_keys(p, {n for n in params if n != "start"}, "pattern.", text)
            for k, v in p.items():
                if isinstance(params[k].default, int) and (isinstance(v, bool) or not isinstance(v, int)):
                    raise ScenarioError(f"pattern.{k} must be an integer, got {v!r}")
        for k, v in p.items():
            _finite(f"pattern.{k}", v)
        kw["pattern"] = Pattern(kind, tuple(sorted(p.items())))
    g = _table(doc, "guidance", "")
    _check_keys(g, _GUIDANCE_KEYS, "guidance.", text)
    kw["guidance"] = dataclasses.replace(rover_d.guidance, **g)
    explicit |= {f"guidance.{k}" for k in g}
    c = _table(doc, "control", "")
    _check_keys(c, _CONTROL_KEYS, "control.", text)
    base = rover_d.control
    explicit |= {f"control.{k}" for k in c if k == "speed_feedforward_v_per_mps"}
    loops = {}
    for loop in ("speed", "heading"):
        t = _table(c, loop, "control.")
        _check_keys(t, _PID_KEYS, f"control.{loop}.", text)
        loops[loop] = dataclasses.replace(getattr(base, loop), **t)
        explicit |= {f"control.{loop}.{k}" for k in t}
    kw["control"] = ControlSettings(
        speed=loops["speed"], heading=loops["heading"],
        speed_feedforward_v_per_mps=c.get("speed_feedforward_v_per_mps", base.speed_feedforward_v_per_mps))
    faults = doc.get("faults", [])
    if not isinstance(faults, list):
        raise ScenarioError("faults must be an array of tables: [[faults]]")
    specs = []
    for i, f in enumerate(faults):
        if not isinstance(f, dict):
            raise ScenarioError("faults must be an array of tables: [[faults]]")
        _check_keys(f, _FAULT_KEYS, f"faults[{i}].", text)
        missing = _FAULT_REQUIRED - set(f)
        if missing:
            raise ScenarioError(f"faults[{i}] lacks {', '.join(sorted(missing))}")
        kind = f.get("kind")
        if kind is not None and not isinstance(kind, str):
            raise ScenarioError(f"faults[{i}]: kind must be a string, got {kind!r}")
        try:
            specs.append(FaultSpec(f["location"], f.get("magnitude"), f["onset_s"], kind=kind,
                                   **{k: f[k] for k in ("ramp_s", "until_s", "period_s", "duty")
                                      if k in f}))
        except FaultSpecError as e:
            raise ScenarioError(f"faults[{i}]: {e}") from None
    kw["faults"] = tuple(specs)
    if "conditions" in doc:
        try:
            kw["conditions"] = conditions_from_dict(doc["conditions"])
        except ConditionsError as e:
            raise ScenarioError(str(e)) from None
    for name in ("fdir", "adapt"):      # [fdir] enabled, [adapt] enabled: switches
        if name in doc:
            sw = _table(doc, name, "")
            _check_keys(sw, _SWITCH_KEYS, f"{name}.", text)
            if "enabled" in sw:
                if not isinstance(sw["enabled"], bool):
                    raise ScenarioError(f"{name}.enabled must be true or false, got "
                                        f"{sw['enabled']!r}{_line_in_table(text, name, 'enabled')}")
                kw[name] = sw["enabled"]
    kw["explicit"] = frozenset(explicit | ({"rover"} if "rover" in doc else set()))
    try:
        return Scenario(**kw)
    except TypeError as e:   # a value of the wrong type that validation did not name
        raise ScenarioError(str(e)) from None


def load(path: str | Path) -> Scenario:
    """Load a scenario from a TOML file."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError(f"scenario file {str(path)!r} not found") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ScenarioError(f"cannot read scenario file {str(path)!r}: {e}") from None
    return from_toml_text(text, str(path))


def bundled_names() -> list[str]:
    """Names of the bundled scenarios."""
    root = resources.files("mujoco_rover.scenarios")
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def bundled(name: str) -> Scenario:
    """A bundled scenario by name (``paper-nominal``, ``paper-input-fault``, ...)."""
    if name not in bundled_names():
        raise ScenarioError(
            f"unknown scenario {name!r}; bundled: {', '.join(bundled_names())} (or give a .toml path)")
    text = (resources.files("mujoco_rover.scenarios") / f"{name}.toml").read_text(encoding="utf-8")
    return from_toml_text(text, f"{name}.toml")


def resolve(name_or_path: str) -> Scenario:
    """A bundled scenario name, or a path to a TOML file."""
    if name_or_path.endswith(".toml") or "/" in name_or_path or Path(name_or_path).is_file():
        return load(name_or_path)
    return bundled(name_or_path)
