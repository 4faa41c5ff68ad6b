"""One run, as ``mujoco-rover run`` does it: scenario + flags -> RunResult (and its folder).

``mujoco-rover run`` and a campaign worker both simulate and write through
:func:`run_scenario`, so a campaign row and a single run with the same inputs cannot drift
apart: the same plant, the same files, the same ``diagnosis.json``. One difference, by design:
``run --twin`` of a faulty scenario also simulates its fault-free twin for ``summary.json``'s
``mission.recovered_s`` (``twin=True``, :func:`twin_reference`); a worker does not, and a
campaign reads ``recovered_s`` off the run's stored recovery curve against its own fault-free
run of the cell instead (so a kept run folder's ``recovered_s`` is null; ``runs.csv`` has it). :func:`apply_flags` is
what ``run``'s ``--seed``, ``--duration``, ``--noise`` and ``--fault`` do to a scenario
(``Scenario.replace`` of the same fields); a campaign run applies its flags with it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from .faults import FaultSpec, FaultSpecError
from .runner import PLANTS, RunResult, run
from .scenario import Scenario, ScenarioError


@dataclass(frozen=True)
class RunFlags:
    """The flags of ``mujoco-rover run`` that change a scenario (``None``: the scenario's).

    Parameters
    ----------
    seed : int or None
        ``--seed``: seed of the run's random draws (sensor noise).
    duration_s : float or None
        ``--duration``: simulated time, s.
    noise : str or None
        ``--noise``: sensor noise preset.
    faults : tuple of FaultSpec or None
        ``--fault`` (repeated): replaces the scenario's faults; ``()`` makes a fault-free run.
    conditions : tuple of (key, value) or None
        ``--condition KEY=VALUE`` (repeated): replaces those keys of the scenario's
        ``[conditions]`` (:func:`mujoco_rover.conditions.parse_override`).
    """

    seed: int | None = None
    duration_s: float | None = None
    noise: str | None = None
    faults: tuple[FaultSpec, ...] | None = None
    conditions: tuple[tuple[str, object], ...] | None = None
    rover: str | None = None     #: ``--rover``: a registry name or an MJCF path

    def changes(self) -> dict:
        """The flags given, as ``Scenario`` fields (``--fault``, ``--duration``, ``--seed``,
        ``--noise`` order: the order of ``summary.json``'s ``overrides`` and of the run line)."""
        given = {"faults": None if self.faults is None else tuple(self.faults),
                 "duration_s": self.duration_s, "seed": self.seed, "noise": self.noise,
                 # the --condition pairs (apply_flags merges them into scenario.conditions)
                 "conditions": dict(self.conditions) if self.conditions else None,
                 "rover": self.rover}
        return {k: v for k, v in given.items() if v is not None}

    def overrides(self) -> dict:
        """``summary.json``'s ``overrides``: the flags given (faults as in ``scenario.faults``)."""
        return {k: [f.to_dict() for f in v] if k == "faults"
                else _conditions_json(v) if k == "conditions" else v
                for k, v in self.changes().items()}


def _conditions_json(pairs: dict) -> dict:
    """The given condition keys as ``[conditions]`` holds them (JSON-able)."""
    from .conditions import Conditions
    d = Conditions().replace(**pairs).to_dict()
    return {k: d[k] for k in pairs}


def apply_flags(scenario: Scenario, flags: RunFlags) -> Scenario:
    """``scenario`` with the given flags applied (validated like any scenario).

    Raises
    ------
    ScenarioError
        One line naming the problem (e.g. a fault onset outside the run).
    """
    changes = flags.changes()
    if not changes:
        return scenario
    rover = changes.pop("rover", None)
    if rover is not None and rover != scenario.rover:   # first: the rest apply on that rover
        scenario = scenario.with_rover(rover)
    if not changes:
        return scenario
    if "conditions" in changes:
        from .conditions import ConditionsError, with_overrides
        try:
            changes["conditions"] = with_overrides(scenario.conditions,
                                                   changes["conditions"].items())
        except ConditionsError as e:
            raise ScenarioError(str(e)) from None
    try:
        return scenario.replace(**changes)
    except FaultSpecError as e:
        raise ScenarioError(str(e)) from None


def twin_reference(scenario: Scenario, plant: str = "mujoco") -> float | None:
    """The fault-free twin's ``cross_track_p95_m`` (:mod:`mujoco_rover.mission`): ``scenario``
    without its faults, the same route, seed, noise and conditions, simulated without the
    onboard FDI (nothing of it is read: only the true pose counts). None for a fault-free
    scenario, which is its own twin and has no recovery to judge.

    One more physics pass: on three 90 s held-out routes with ``default`` noise it costs
    0.85-1.3x the faulty run's own simulation and onboard FDI (1.2-1.9 s of CPU on the shared
    machine; ``python benchmarks/tools/mission_baseline.py --twin-cost``): ``run
    paper-input-fault --no-plots`` takes 1.9x the CPU it takes without it; drawing the
    figures costs far more than either (docs/output.md, "The mission block")."""
    if not scenario.faults:
        return None
    from . import mission
    from .rovers import calibration_context
    with calibration_context(scenario.rover):
        twin = run(scenario.replace(faults=()), plant_factory=PLANTS[plant], onboard=False)
    return mission.reference_p95(twin)


def run_scenario(scenario: Scenario, *, plant: str = "mujoco", folder: Path | None = None,
                 plots: bool = True, model_params=None, twin: bool = False,
                 onboard_stream: bool = False, on_response=None,
                 **write_options) -> tuple[RunResult, dict | None]:
    """Simulate ``scenario`` and, with ``folder``, write the run's files into it.

    Parameters
    ----------
    scenario : Scenario
        The run, flags already applied (:func:`apply_flags`).
    plant : str
        A key of :data:`mujoco_rover.runner.PLANTS` (``"mujoco"`` or ``"analytic"``).
    folder : Path, optional
        An existing (staged) folder to write ``timeseries.csv``, ``summary.json``,
        ``diagnosis.json`` and, with ``plots``, the figures into.
    plots : bool
        Draw the figures (only with ``folder``).
    model_params : RoverParams, optional
        The onboard model's parameters (default: the shipped calibration's).
    twin : bool
        With ``folder`` and a faulty scenario, also simulate its fault-free twin
        (:func:`twin_reference`) for ``summary.json``'s ``mission.recovered_s``; ``mujoco-rover
        run --twin`` does, a campaign does not (it takes the reference from its own fault-free run of
        the same cell when the spec has one: docs/campaigns.md, "Mission outcome").
    onboard_stream : bool
        Also run the onboard diagnosis inside the loop (:func:`mujoco_rover.runner.run`).
    on_response : callable, optional
        With ``scenario.fdir``: called with each FDIR response as it starts.
    **write_options
        Further keyword arguments of :func:`mujoco_rover.output.write_run`.

    Returns
    -------
    result : RunResult
    diagnosis : dict or None
        The ``diagnosis.json`` content when ``folder`` was given, else None.

    Raises
    ------
    mujoco_rover.plant.PlantConfigError
        Before the first tick, when the control period does not fit the physics timestep.
    mujoco_rover.plant.PhysicsError
        On a MuJoCo warning or a non-finite state.
    """
    from .rovers import calibration_context
    with calibration_context(scenario.rover):     # the rover's own model and detector design
        result = run(scenario, plant_factory=PLANTS[plant], model_params=model_params,
                     onboard_stream=onboard_stream, on_response=on_response)
        diagnosis = None
        if folder is not None:
            from . import output
            if twin and scenario.faults:
                write_options["mission_reference_m"] = twin_reference(scenario, plant)
            diagnosis = output.write_run(result, Path(folder), plots=plots, **write_options)
    return result, diagnosis
