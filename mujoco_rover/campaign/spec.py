"""Campaign specs: a TOML grid of runs, parsed, validated and expanded (docs/campaigns.md).

A spec names scenarios, noise presets, seeds, a number of fault-free runs and fault grids
(``[[faults]]``: one location over magnitudes x onsets), optionally random fault draws
(``[random]``). :func:`load` validates it whole before anything runs (every error is one line
naming the key, :class:`SpecError`) and expands it into :class:`Run` s in the spec order, the
order of ``runs.csv``::

    for scenario in scenarios:
     for condition set in conditions (issue 29; one pass without the axis):
      for noise in noise:
       for fdir in fdir (issue 31; default [false]):
        for seed in seeds:
          nominal_runs fault-free runs
          for each [[faults]]: for magnitude in magnitudes: for onset in onsets_s
          [random]: runs random faults

Each run is exactly ``mujoco-rover run SCENARIO --noise N --seed S [--duration D]
[--fault LOCATION=MAGNITUDE@ONSET] [--condition KEY=VALUE ...] [--fdir]`` (fault-free runs
drop the scenario's own faults).
The campaign is identified by :attr:`Campaign.hash`, the SHA-256 of a canonical JSON of the
expanded runs and the scenarios' content, not of the file's bytes (comments do not count).
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from ..faults import VALUELESS, FaultSpec, FaultSpecError
from ..pipeline import RunFlags, apply_flags
from ..scenario import Scenario, ScenarioError, _with_line, bundled_names, check_size, load as load_scenario
from ..scenario import max_duration_s  # noqa: F401  (re-exported: the campaign's limit is the run's)
from ..scenario import bundled as bundled_scenario
from ..sensors import NOISE_PRESETS

SPEC_SCHEMA = "mujoco-rover.campaign-spec/1"

TOP_KEYS = ("name", "scenarios", "duration_s", "noise", "seeds", "nominal_runs", "faults",
            "random", "conditions")
FAULT_KEYS = ("location", "magnitudes", "onsets_s")
#: Optional [[faults]] keys: the fault's kind and shape, as in a scenario's [[faults]].
FAULT_OPTION_KEYS = ("kind", "ramp_s", "until_s", "period_s", "duty")
RANDOM_KEYS = ("seed", "runs", "locations", "magnitude_range", "onset_range_s", "signs")
# Rovers (issue 29): ``rovers = ["jackal", "4wd3"]``, a grid axis like ``noise`` (outside it:
# for scenario, for rover, for noise, for seed); without it each scenario's own rover.
TOP_KEYS = TOP_KEYS + ("rovers",)
# Closed-loop FDIR (issue 31): ``fdir = [false, true]``, a grid axis (for noise, for fdir, for
# seed); default [false]. A run with fdir true is ``run --fdir`` (scenario ``[fdir] enabled``).
TOP_KEYS = TOP_KEYS + ("fdir",)
# The onboard model's adaptation to the conditions (issue 30): ``adapt = true`` runs every
# scenario of the campaign with ``[adapt] enabled`` (``run --adapt``); default false. It is in
# each scenario's canonical form, so in the hash only where a spec sets it.
TOP_KEYS = TOP_KEYS + ("adapt",)

#: Decimals the random draws are rounded to: magnitudes (in the location's unit) and onsets
#: (s; 0.01 s is the control tick at the default 100 Hz), so a row reads back as typed.
RANDOM_MAGNITUDE_DECIMALS = 4
RANDOM_ONSET_DECIMALS = 2


class SpecError(ValueError):
    """A campaign spec that cannot be run (the message is one line for the user)."""


# ----------------------------------------------------------------------------- run limits
#
# A run's duration is bounded by the memory its log takes (mujoco_rover.scenario.check_size:
# ticks x LOG_COLUMNS x 8 bytes within MAX_LOG_BYTES); the spec checks every run of its grid with
# that one function when it is read, so --dry-run refuses what the runs would fail on.

#: The largest seed a run may have: the ledger stores it in an SQLite INTEGER (64-bit signed).
MAX_SEED = 2 ** 63 - 1
#: A campaign expands to at most this many runs (checked before expanding, so that a typo
#: such as ``nominal_runs = 100000000`` is one line, not an exhausted memory).
MAX_RUNS = 1_000_000


def check_duration(duration_s: float, control_rate_hz: float, where: str = "duration_s") -> None:
    """Refuse a run time that cannot be simulated or kept (:func:`mujoco_rover.scenario.check_size`).

    Raises
    ------
    SpecError
        One line naming ``where``.
    """
    if not (_number(duration_s) and duration_s > 0):
        raise SpecError(f"{where} must be a finite time > 0 in s, got {duration_s!r}")
    if not (_number(control_rate_hz) and control_rate_hz > 0):
        return                      # the scenario's own validation names control_rate_hz
    try:
        check_size(duration_s, control_rate_hz)
    except ScenarioError as e:
        raise SpecError(f"{where}: {e}") from None


@dataclass(frozen=True)
class Run:
    """One run of a campaign: a scenario and the ``run`` flags it is run with.

    Parameters
    ----------
    run : int
        0-based index in the spec order.
    scenario : str
        The scenario as the spec names it (a bundled name or a path relative to the spec).
    noise : str
        Sensor noise preset.
    seed : int
        Seed of the run's random draws (sensor noise).
    location : str or None
        Fault location; None for a fault-free run.
    magnitude : float or None
        Fault magnitude, in the location's unit.
    onset_s : float or None
        Fault onset, s.
    duration_s : float
        Simulated time, s.
    rover : str
        The rover (a registry name or an MJCF path): the ``rovers`` axis, else the scenario's.
    rover_flag : bool
        Whether the ``rovers`` axis set it: then the run is ``run --rover ROVER`` (under
        ``overrides``), else the scenario's own rover with no flag.
    """

    run: int
    scenario: str
    noise: str
    seed: int
    location: str | None
    magnitude: float | None
    onset_s: float | None
    duration_s: float
    #: The condition set's name (the spec's ``conditions`` axis), None without the axis.
    conditions: str | None = None
    #: Its keys, as ``--condition`` pairs merged into the scenario's conditions.
    condition_pairs: tuple[tuple[str, Any], ...] = ()
    #: The fault's kind and shape (``[[faults]]`` ``kind``, ``ramp_s`` ...), as pairs.
    fault_options: tuple[tuple[str, Any], ...] = ()
    rover: str = "jackal"
    rover_flag: bool = False
    #: The ``fdir`` axis: the run is ``run --fdir`` (closed-loop FDIR, docs/fdir.md).
    fdir: bool = False

    @property
    def fault(self) -> FaultSpec | None:
        return (None if self.location is None
                else FaultSpec(self.location, self.magnitude, self.onset_s, **dict(self.fault_options)))

    def flags(self) -> RunFlags:
        """The ``mujoco-rover run`` flags of this run (fault-free: no faults at all) but
        ``--fdir``, which :func:`scenario_for` applies as ``run`` does (after the flags, and not
        among ``summary.json``'s ``overrides``)."""
        f = self.fault
        return RunFlags(seed=self.seed, duration_s=self.duration_s, noise=self.noise,
                        faults=() if f is None else (f,),
                        conditions=self.condition_pairs or None,
                        rover=self.rover if self.rover_flag else None)

    def params(self) -> dict:
        """The run's parameters as a ledger row holds them."""
        return {"run": self.run, "scenario": self.scenario, "noise": self.noise,
                "seed": self.seed, "location": self.location, "magnitude": self.magnitude,
                "onset_s": self.onset_s, "duration_s": self.duration_s, "rover": self.rover,
                "fdir": self.fdir}

    def key(self) -> tuple:
        """What makes two runs the same run (everything but the index; the condition set, the
        fault's options, a rover other than the Jackal and FDIR on only where the spec has them,
        so older hashes stand)."""
        return ((self.scenario, self.noise, self.seed, self.location, self.magnitude,
                 self.onset_s, self.duration_s)
                + ((self.conditions,) if self.conditions is not None else ())
                + ((tuple(self.fault_options),) if self.fault_options else ())
                + (() if self.rover == "jackal" else (self.rover,))
                + (("fdir",) if self.fdir else ()))

    def argv(self) -> list[str]:
        """The equivalent ``mujoco-rover run`` arguments (scenario path as the spec gives it)."""
        a = [self.scenario, "--noise", self.noise, "--seed", str(self.seed),
             "--duration", f"{self.duration_s:g}"]
        if self.location is not None:
            a += ["--fault", str(self.fault) if self.fault_options
                  else f"{self.location}={self.magnitude:g}@{self.onset_s:g}"]
        for k, v in self.condition_pairs:
            if k not in ("patches", "events"):
                a += ["--condition", f"{k}={list(v) if isinstance(v, tuple) else v}"]
        if self.rover_flag:
            a += ["--rover", self.rover]
        if self.fdir:
            a += ["--fdir"]
        return a


@dataclass(frozen=True)
class Campaign:
    """A parsed, validated, expanded campaign spec.

    Attributes
    ----------
    name : str
    source : str
        Where the spec came from (a path, or ``bundled:NAME``).
    text : str
        The spec's TOML text, as read.
    scenarios : tuple of (str, Scenario)
        Each scenario label of the spec and the scenario it resolves to (before the flags).
    runs : tuple of Run
        In spec order.
    grid : tuple of int
        (scenarios, noise presets, seeds, runs per cell), a cell being a (scenario, condition
        set, rover, noise, seed); the condition sets and rovers are ``condition_sets`` and the
        runs' ``rover``.
    """

    name: str
    source: str
    text: str
    scenarios: tuple[tuple[str, Scenario], ...]
    runs: tuple[Run, ...]
    grid: tuple[int, int, int, int] = (0, 0, 0, 0)
    #: The ``conditions`` axis: each set's name and its table (empty without the axis).
    condition_sets: tuple[tuple[str, dict], ...] = ()

    def scenario(self, label: str) -> Scenario:
        return dict(self.scenarios)[label]

    def canonical(self) -> dict:
        """The expanded spec as JSON-able data: what the hash covers."""
        d = {
            "schema": SPEC_SCHEMA,
            "name": self.name,
            "scenarios": {label: s.to_dict() for label, s in self.scenarios},
            "runs": [list(r.key()) for r in self.runs],
        }
        if self.condition_sets:        # absent without the axis: older hashes stand
            d["conditions"] = {n: t for n, t in self.condition_sets}
            d["run_conditions"] = [r.conditions for r in self.runs]
        if any(r.fdir for r in self.runs):     # absent without FDIR runs: older hashes stand
            d["run_fdir"] = [r.fdir for r in self.runs]
        return d

    @property
    def hash(self) -> str:
        """SHA-256 (hex) of :meth:`canonical` as compact JSON with sorted keys."""
        text = json.dumps(self.canonical(), sort_keys=True, separators=(",", ":"),
                          allow_nan=False)
        return hashlib.sha256(text.encode("utf-8")).hexdigest()

    @property
    def simulated_s(self) -> float:
        return float(sum(r.duration_s for r in self.runs))


# ----------------------------------------------------------------------------- reading

def bundled_campaign_names() -> list[str]:
    """Names of the bundled campaigns (``mujoco_rover/campaigns/*.toml``)."""
    root = resources.files("mujoco_rover.campaigns")
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def _no_nul(text: str, what: str) -> None:
    """A path with a NUL byte reaches no file (the OS refuses it: ValueError, not OSError)."""
    if "\x00" in text:
        raise SpecError(f"{what} {text!r} holds a NUL byte: no file has that name")


def resolve(name_or_path: str) -> Campaign:
    """A bundled campaign name (``smoke``, ``paper``, ``full``) or a path to a TOML spec."""
    _no_nul(name_or_path, "campaign")
    if name_or_path.endswith(".toml") or "/" in name_or_path or Path(name_or_path).is_file():
        return load(name_or_path)
    if name_or_path not in bundled_campaign_names():
        raise SpecError(f"unknown campaign {name_or_path!r}; bundled: "
                        f"{', '.join(bundled_campaign_names())} (or give a .toml path)")
    path = Path(str(resources.files("mujoco_rover.campaigns") / f"{name_or_path}.toml"))
    text = path.read_text(encoding="utf-8")
    return from_toml_text(text, source=f"{name_or_path}.toml", base=path.parent,
                          default_name=name_or_path)


def load(path: str | Path) -> Campaign:
    """Load a campaign spec from a TOML file; scenario paths are relative to its folder."""
    _no_nul(str(path), "campaign spec")
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SpecError(f"campaign spec {str(path)!r} not found") from None
    except (OSError, UnicodeDecodeError) as e:
        raise SpecError(f"cannot read campaign spec {str(path)!r}: {e}") from None
    return from_toml_text(text, source=str(path), base=path.parent, default_name=path.stem)


def from_toml_text(text: str, *, source: str = "<string>", base: Path | None = None,
                   default_name: str = "campaign") -> Campaign:
    """Parse, validate and expand a spec given as TOML text.

    Parameters
    ----------
    base : Path, optional
        Folder that scenario paths are relative to (default: the current folder).

    Raises
    ------
    SpecError
        ``SOURCE: KEY ...`` in one line, with the TOML line where one can be found.
    """
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise SpecError(f"{source}: malformed TOML: {e}") from None
    try:
        return _expand(doc, text, source, Path(".") if base is None else Path(base), default_name)
    except SpecError as e:
        msg = str(e)
        if "(line " not in msg:
            msg = _with_line(msg, text)
        raise SpecError(f"{source}: {msg}") from None


# ----------------------------------------------------------------------------- checks

def _check_keys(table: dict, allowed: tuple[str, ...], where: str) -> None:
    for k in table:
        if k not in allowed:
            raise SpecError(f"{where}{k} is not a campaign key; allowed: {', '.join(allowed)}")


def _number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _list(doc: dict, key: str, where: str = "") -> list:
    v = doc[key]
    if not isinstance(v, list):
        raise SpecError(f"{where}{key} must be a list, got {v!r}")
    if not v:
        raise SpecError(f"{where}{key} must not be empty")
    return v


def _no_repeats(values: list, key: str) -> None:
    seen = set()
    for v in values:
        if v in seen:
            raise SpecError(f"{key} holds {v!r} twice: the runs would be duplicates")
        seen.add(v)


def _numbers(doc: dict, key: str, where: str) -> list[float]:
    vals = _list(doc, key, where)
    for v in vals:
        if not _number(v):
            raise SpecError(f"{where}{key} must hold finite numbers, got {v!r}")
    vals = [float(v) for v in vals]
    _no_repeats(vals, f"{where}{key}")
    return vals


def _range(doc: dict, key: str, where: str) -> tuple[float, float]:
    v = doc[key]
    if not (isinstance(v, list) and len(v) == 2 and all(_number(x) for x in v) and v[0] <= v[1]):
        raise SpecError(f"{where}{key} must be [low, high] with low <= high, got {v!r}")
    return float(v[0]), float(v[1])


def _count(doc: dict, key: str, where: str = "", minimum: int = 0) -> int:
    v = doc[key]
    if isinstance(v, bool) or not isinstance(v, int) or v < minimum:
        raise SpecError(f"{where}{key} must be an integer >= {minimum}, got {v!r}")
    return v


def _location(v: Any, key: str, opts: tuple = ()) -> str:
    if not isinstance(v, str):
        raise SpecError(f"{key} must be a fault location (a string such as 'input.left'), "
                        f"got {v!r}")
    kw = dict(opts)
    try:      # with the grid's kind: a motor or wheel location has no default kind
        return FaultSpec(v, None if kw.get("kind") in VALUELESS else 1.0, 0.0, **kw).location
    except FaultSpecError as e:
        raise SpecError(f"{key}: {e}") from None


def _scenario(label: Any, base: Path, i: int) -> Scenario:
    if not isinstance(label, str) or not label:
        raise SpecError(f"scenarios[{i}] must be a bundled scenario name or a .toml path, "
                        f"got {label!r}")
    _no_nul(label, f"scenarios[{i}]")
    try:
        if label.endswith(".toml") or "/" in label:
            return load_scenario(base / label)
        if label in bundled_names():
            return bundled_scenario(label)
        if (base / label).is_file():
            return load_scenario(base / label)
        return bundled_scenario(label)        # the error lists the bundled names
    except ScenarioError as e:
        raise SpecError(f"scenarios[{i}] {label!r}: {e}") from None


def derived_seed(seed: int, replicate: int) -> int:
    """The seed of fault-free replicate ``replicate`` (>= 1) of ``seed`` when
    ``nominal_runs > 1``: replicate 0 uses ``seed`` itself, the others seeds drawn from
    ``numpy.random.SeedSequence([seed, replicate])`` (recorded in each row)."""
    return int(np.random.SeedSequence([seed, replicate]).generate_state(1, np.uint32)[0])


# ----------------------------------------------------------------------------- expansion

def _expand(doc: dict, text: str, source: str, base: Path, default_name: str) -> Campaign:
    _check_keys(doc, TOP_KEYS, "")
    for k in ("scenarios", "noise", "seeds"):
        if k not in doc:
            raise SpecError(f"{k} is missing: a campaign needs scenarios, noise and seeds")
    name = doc.get("name", default_name)
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9_.-]+", name):
        raise SpecError(f"name must be a word of letters, digits, '-', '_' or '.', got {name!r}")

    labels = _list(doc, "scenarios")
    scenarios = [(label, _scenario(label, base, i)) for i, label in enumerate(labels)]
    if "adapt" in doc:
        if not isinstance(doc["adapt"], bool):
            raise SpecError(f"adapt must be true or false, got {doc['adapt']!r}")
        if doc["adapt"]:
            scenarios = [(label, s.replace(adapt=True)) for label, s in scenarios]
    _no_repeats(list(labels), "scenarios")

    duration = None
    if "duration_s" in doc:
        duration = doc["duration_s"]
        if not _number(duration) or duration <= 0:
            raise SpecError(f"duration_s must be a finite time > 0 in s, got {duration!r}")
        duration = float(duration)

    noises = _list(doc, "noise")
    for v in noises:
        if not isinstance(v, str) or v not in NOISE_PRESETS:
            raise SpecError(f"noise must hold presets of {', '.join(NOISE_PRESETS)}, got {v!r}")
    _no_repeats(noises, "noise")

    seeds = _list(doc, "seeds")
    for v in seeds:
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise SpecError(f"seeds must hold non-negative integers, got {v!r}")
        if v > MAX_SEED:
            raise SpecError(f"seeds must hold integers <= {MAX_SEED} (2**63 - 1, what the "
                            f"ledger's INTEGER column holds), got {v!r}")
    _no_repeats(seeds, "seeds")

    nominal = _count(doc, "nominal_runs") if "nominal_runs" in doc else 1

    rovers = _rovers(doc, base)     # None: each scenario's own

    fdirs = [False]
    if "fdir" in doc:
        fdirs = _list(doc, "fdir")
        for v in fdirs:
            if not isinstance(v, bool):
                raise SpecError(f"fdir must hold true and/or false, got {v!r}")
        _no_repeats(fdirs, "fdir")
    if any(fdirs) and any(sc.adapt for _, sc in scenarios):
        raise SpecError("adapt with fdir runs is not supported: FDIR's responses read the "
                        "unadapted residuals and model")

    faults = doc.get("faults", [])
    if not isinstance(faults, list) or not all(isinstance(f, dict) for f in faults):
        raise SpecError("faults must be an array of tables: [[faults]]")
    grids: list[tuple[str, list, list[float], tuple]] = []
    for i, f in enumerate(faults):
        where = f"faults[{i}]."
        _check_keys(f, FAULT_KEYS + FAULT_OPTION_KEYS, where)
        opts = tuple((k, f[k]) for k in FAULT_OPTION_KEYS if k in f)
        takes_value = True
        if opts:
            try:                                # the kind's and shape's own checks
                FaultSpec(f.get("location"), 1.0, 0.0, **dict(opts))
            except FaultSpecError as e:
                if "takes no value" not in str(e):
                    raise SpecError(f"{where[:-1]}: {e}") from None
                takes_value = False
                if "magnitudes" in f:
                    raise SpecError(f"{where}magnitudes: kind {f['kind']!r} takes no value") from None
        for k in FAULT_KEYS:
            if k not in f and (k != "magnitudes" or takes_value):
                raise SpecError(f"{where}{k} is missing")
        loc = _location(f["location"], f"{where}location", opts)
        mags = _numbers(f, "magnitudes", where) if takes_value else [None]
        if 0.0 in mags:
            raise SpecError(f"{where}magnitudes holds 0, which is no fault: count fault-free "
                            "runs with nominal_runs")
        onsets = _numbers(f, "onsets_s", where)
        for j, g in enumerate(grids):
            if (g[0] == loc and set(g[1]) & set(mags) and set(g[2]) & set(onsets)
                    and g[3] == opts):
                raise SpecError(f"faults[{i}] repeats runs of faults[{j}] ({loc} at the same "
                                "magnitude and onset): the runs would be duplicates")
        grids.append((loc, mags, onsets, opts))

    rnd = None
    if "random" in doc:
        r = doc["random"]
        if not isinstance(r, dict):
            raise SpecError("random must be a table: [random]")
        _check_keys(r, RANDOM_KEYS, "random.")
        for k in ("seed", "runs", "locations", "magnitude_range", "onset_range_s"):
            if k not in r:
                raise SpecError(f"random.{k} is missing")
        rseed = _count(r, "seed", "random.")
        rruns = _count(r, "runs", "random.", minimum=1)
        rlocs = [_location(v, "random.locations") for v in _list(r, "locations", "random.")]
        _no_repeats(rlocs, "random.locations")
        mlo, mhi = _range(r, "magnitude_range", "random.")
        if mlo <= 0:
            raise SpecError(f"random.magnitude_range must be sizes > 0 (the sign is drawn "
                            f"from random.signs), got {r['magnitude_range']!r}")
        olo, ohi = _range(r, "onset_range_s", "random.")
        signs = r.get("signs", [-1, 1])
        if not (isinstance(signs, list) and signs and all(type(x) is int for x in signs)
                and set(signs) <= {-1, 1} and len(set(signs)) == len(signs)):
            raise SpecError(f"random.signs must be [-1], [1] or [-1, 1], got {signs!r}")
        rnd = (np.random.default_rng(rseed), rruns, rlocs, (mlo, mhi), (olo, ohi), signs)

    condition_sets = _condition_sets(doc)
    per_cell = nominal + sum(len(m) * len(o) for _, m, o, _ in grids) + (rnd[1] if rnd else 0)
    total = (len(scenarios) * len(noises) * len(seeds) * max(1, len(condition_sets))
             * len(rovers or [None]) * len(fdirs) * per_cell)
    if total > MAX_RUNS:
        raise SpecError(f"the spec expands to {total} runs, over the {MAX_RUNS} a campaign "
                        "may hold: split it")

    runs: list[Run] = []
    for label, base_s in scenarios:
        dur = duration if duration is not None else float(base_s.duration_s)
        check_duration(dur, base_s.control_rate_hz,
                       "duration_s" if duration is not None else f"scenarios {label!r}: duration_s")
        for i, (loc, _, onsets, _) in enumerate(grids):
            for o in onsets:
                if not 0.0 <= o < dur:
                    raise SpecError(f"faults[{i}].onsets_s holds {o:g} s, outside the "
                                    f"{dur:g} s run of {label!r} (0 <= onset < {dur:g})")
        if rnd is not None and not (0.0 <= rnd[4][0] and rnd[4][1] < dur):
            raise SpecError(f"random.onset_range_s {list(rnd[4])!r} reaches outside the "
                            f"{dur:g} s run of {label!r} (0 <= onset < {dur:g})")
        for cname, cpairs in (condition_sets or [(None, ())]):
            for rover, noise, fd in [(rv, nz, f) for rv in (rovers or [base_s.rover])
                                     for nz in noises for f in fdirs]:
                for seed in seeds:
                    def add(s, loc=None, mag=None, onset=None, opts=()):
                        runs.append(Run(len(runs), label, noise, s, loc, mag, onset, dur,
                                        conditions=cname, condition_pairs=cpairs,
                                        fault_options=opts, rover=rover,
                                        rover_flag=rovers is not None, fdir=fd))
                    add(seed)
                    if nominal == 0:
                        runs.pop()
                    for k in range(1, nominal):
                        add(derived_seed(seed, k))
                    for loc, mags, onsets, opts in grids:
                        for m in mags:
                            for o in onsets:
                                add(seed, loc, m, o, opts)
                    if rnd is not None:
                        rng, n, locs, (mlo, mhi), (olo, ohi), sgn = rnd
                        for _ in range(n):
                            loc = locs[int(rng.integers(len(locs)))]
                            size = round(float(rng.uniform(mlo, mhi)), RANDOM_MAGNITUDE_DECIMALS)
                            sign = sgn[int(rng.integers(len(sgn)))]
                            onset = min(round(float(rng.uniform(olo, ohi)), RANDOM_ONSET_DECIMALS), ohi)
                            add(seed, loc, sign * size, onset)
    if not runs:
        raise SpecError("nominal_runs is 0 and there are no [[faults]] or [random]: "
                        "the spec expands to no runs")

    seen: dict[tuple, int] = {}
    for r in runs:
        k = r.key()
        if k in seen:
            raise SpecError(f"run {r.run} repeats run {seen[k]} ({' '.join(r.argv())}): "
                            "change random.seed or the seeds")
        seen[k] = r.run

    # Every run built as `run` builds it: the scenario's own checks, once per distinct flags.
    for r in runs:
        try:
            apply_flags(dict(scenarios)[r.scenario], r.flags())
        except ScenarioError as e:
            raise SpecError(f"run {r.run} ({' '.join(r.argv())}): {e}") from None
    return Campaign(name=name, source=source, text=text, scenarios=tuple(scenarios),
                    runs=tuple(runs),
                    grid=(len(scenarios), len(noises), len(seeds),
                          len(runs) // (len(scenarios) * len(noises) * len(seeds)
                                        * max(1, len(condition_sets))
                                        * len(rovers or [None]) * len(fdirs))),
                    condition_sets=tuple((n, t) for n, t in _condition_tables(doc)))


def _condition_tables(doc: dict) -> list[tuple[str, dict]]:
    """The ``conditions`` axis as (name, table without the name), validated by
    :func:`_condition_sets`."""
    return [(t["name"], {k: v for k, v in t.items() if k != "name"})
            for t in doc.get("conditions", [])]


def _condition_sets(doc: dict) -> list[tuple[str, tuple]]:
    """``conditions = [{ name = "heavy", payload_kg = 5.0 }, ...]``: per set its name and its
    keys as ``--condition`` pairs (merged into each scenario's own conditions); [] without
    the axis."""
    from ..conditions import ConditionsError, from_dict
    if "conditions" not in doc:
        return []
    sets = _list(doc, "conditions")
    out = []
    for i, t in enumerate(sets):
        if not isinstance(t, dict):
            raise SpecError(f"conditions[{i}] must be a table {{ name = ..., KEY = VALUE }}, got {t!r}")
        name = t.get("name")
        if not isinstance(name, str) or not re.fullmatch(r"[\w.-]+", name):
            raise SpecError(f"conditions[{i}].name must be a word of letters, digits, '-', '_' "
                            f"or '.', got {name!r}")
        try:
            c = from_dict({k: v for k, v in t.items() if k != "name"}, f"conditions[{i}].")
        except ConditionsError as e:
            raise SpecError(str(e)) from None
        out.append((name, tuple((k, getattr(c, k)) for k in t if k != "name")))
    _no_repeats([n for n, _ in out], "conditions names")
    return out


def _rovers(doc: dict, base: Path) -> list[str] | None:
    """The ``rovers`` axis: registry names, or MJCF paths relative to the spec (made absolute)."""
    if "rovers" not in doc:
        return None
    from ..rovers import RoverError, is_path, load_model, resolve as resolve_rover
    out = []
    for v in _list(doc, "rovers"):
        if not isinstance(v, str):
            raise SpecError(f"rovers must hold rover names or MJCF paths, got {v!r}")
        name = str((base / v).resolve()) if is_path(v) else v
        try:
            load_model(resolve_rover(name))
        except RoverError as e:
            raise SpecError(f"rovers: {e}") from None
        out.append(name)
    _no_repeats(out, "rovers")
    return out


def scenario_for(campaign: Campaign, run: Run) -> Scenario:
    """The scenario that run ``run`` simulates (``mujoco-rover run`` with its flags; with
    ``--fdir`` for a run of the ``fdir`` axis)."""
    s = apply_flags(campaign.scenario(run.scenario), run.flags())
    return s.replace(fdir=True) if run.fdir else s
