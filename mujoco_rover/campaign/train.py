"""``campaign --train DIR``: the fault-free runs of another campaign, to train data-driven detectors.

The training set is named by its campaign folder: its ledger's fault-free runs that finished.
Their data come from the kept run folders (``--keep-runs``) where there are some, else the runs
are simulated again on Dask workers (a run is a pure function of its scenario and seed) and a
sample of them is checked against the training ledger, as ``campaign-export`` does
(:mod:`mujoco_rover.campaign.export`). No run of the training set may be a run of the scored
campaign (:func:`overlap`): a training set is never scored.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from .spec import Campaign, Run, scenario_for


class TrainError(ValueError):
    """The training set cannot be used (one line for the user: exit 2)."""


@dataclass(frozen=True)
class TrainTask:
    run: Run
    scenario: object
    folder: str | None = None
    check: bool = False


def training_task(task: TrainTask) -> dict:
    """One training run's detector inputs (on a worker): ``{"run", "data", "score", "error"}``."""
    from analytic_model.detect.datadriven import TrainingRun

    from .execute import one_line
    try:
        if task.folder is not None:
            from .score import read_run_folder
            columns, t, extra, _ = read_run_folder(Path(task.folder))
            return {"run": task.run.run, "data": TrainingRun(columns, t, extra), "score": None,
                    "error": None}
        import warnings

        from .. import output
        from ..pipeline import run_scenario
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            result, _ = run_scenario(task.scenario)
        score = None
        if task.check:
            from ..rovers import calibration_context
            from .execute import score_result
            from .export import checked_score
            with calibration_context(task.scenario.rover):
                score = checked_score(score_result(result))
        data = TrainingRun(output.detector_columns(result), result.t,
                           output.detector_extra(result))
        return {"run": task.run.run, "data": data, "score": score, "error": None}
    except Exception as e:
        return {"run": task.run.run, "data": None, "score": None, "error": one_line(e)}


def training_set(folder: Path) -> tuple[Campaign, list[dict]]:
    """The training campaign and its finished fault-free ledger rows."""
    from .export import ExportError, rebuild_campaign
    from .ledger import Ledger, LedgerError
    folder = Path(folder)
    if not folder.is_dir():
        raise TrainError(f"--train {str(folder)!r} is not a folder")
    try:
        with Ledger.open_existing(folder) as led:
            meta, rows = led.meta(), list(led.rows())
        campaign = rebuild_campaign(meta)
    except (LedgerError, ExportError) as e:
        raise TrainError(f"--train {str(folder)}: {e}") from None
    nominal = [r for r in rows if r["status"] == "done" and r["location"] is None]
    if not nominal:
        raise TrainError(f"--train {str(folder)}: its campaign {campaign.name!r} has no finished "
                         "fault-free run to train on")
    return campaign, nominal


def overlap(train: Campaign, rows: list[dict], scored: Campaign) -> list[int]:
    """Training runs that are runs of the scored campaign (the same scenario, seed, noise,
    duration, conditions and rover)."""
    keys = {r.key() for r in scored.runs}
    by_index = {r.run: r for r in train.runs}
    return [r["run"] for r in rows if by_index[r["run"]].key() in keys]


def load_training(folder: Path, *, workers: int, scheduler: str | None = None,
                  progress: bool | None = None):
    """The training runs (:class:`analytic_model.detect.datadriven.TrainingRun`, in spec
    order) of the campaign in ``folder`` and a record of the set for the ledger."""
    import mujoco

    from .execute import _bar, _client, _close
    from .export import MismatchError, _differences, _run_tasks, check_sample, checked_score
    campaign, rows = training_set(folder)
    folder = Path(folder)
    by_index = {r.run: r for r in campaign.runs}
    kept = {r["run"] for r in rows
            if (folder / "runs" / f"run-{r['run']:05d}" / "timeseries.csv").is_file()}
    sim = [r["run"] for r in rows if r["run"] not in kept]
    from .ledger import Ledger
    with Ledger.open_existing(folder) as led:
        version = led.meta().get("mujoco_version")
    if sim and version != mujoco.__version__:
        raise TrainError(f"--train {str(folder)}: {len(sim)} run(s) would be simulated again on "
                         f"MuJoCo {mujoco.__version__}, but the campaign ran on {version}")
    checks = check_sample(sim)
    tasks = [TrainTask(by_index[n], scenario_for(campaign, by_index[n]),
                       str((folder / "runs" / f"run-{n:05d}").absolute()) if n in kept else None,
                       n in checks) for n in (r["run"] for r in rows)]
    results = _run_tasks(tasks, workers=workers, scheduler=scheduler, client=None,
                         progress=progress, bar=_bar, make_client=_client, close=_close,
                         fn=training_task)
    scores = {r["run"]: r["score"] for r in rows}
    for res in results.values():
        if res["error"]:
            raise MismatchError(f"training run {res['run']} could not be read or simulated: "
                                f"{res['error']}")
        if res["score"] is not None:
            diff = _differences(res["score"], checked_score(scores[res["run"]]))
            if diff:
                raise MismatchError(f"training run {res['run']} simulated again differs from "
                                    f"its ledger ({diff})")
    data = [results[r["run"]]["data"] for r in rows]
    info = {"campaign": campaign.name, "spec_hash": campaign.hash,
            "runs": [r["run"] for r in rows],
            "noise": sorted({r["noise"] for r in rows}),
            "simulated_hours": sum(float(r["duration_s"]) for r in rows) / 3600.0}
    return campaign, rows, data, info
