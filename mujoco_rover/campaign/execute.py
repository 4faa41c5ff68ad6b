"""Running a campaign on Dask ``distributed``: local processes or an existing cluster.

Without a scheduler address, :func:`execute` starts a ``LocalCluster`` of ``workers`` processes
with one thread each, bound to 127.0.0.1, no dashboard, and BLAS/OpenMP threads pinned to 1 in
the workers (:data:`WORKER_ENV`, set before they start). With ``scheduler="tcp://HOST:PORT"``
the same code submits to a cluster started with ``dask scheduler`` and ``dask worker``.

The driver keeps at most a bounded window of runs in flight (:func:`window_size`), streams them
back with ``as_completed`` and writes each to the ledger as it arrives; it holds no time series
(a worker returns only the run's score), so its memory does not grow with the number of runs.
A worker runs exactly what ``mujoco-rover run`` runs (:func:`mujoco_rover.pipeline.run_scenario`;
without the fault-free twin ``run`` simulates for ``mission.recovered_s``, which the campaign
takes from its own fault-free run: docs/campaigns.md, "Mission outcome") and scores it
(:func:`score_result`); a run that raises anything is returned as ``failed`` with
its one-line error.
"""

from __future__ import annotations

import logging
import signal
import sys
import time
import warnings
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from ..scenario import Scenario
from .ledger import Ledger
from .spec import Campaign, Run, scenario_for

#: Environment of LocalCluster workers, set before each worker process starts: one thread per
#: process for every BLAS/OpenMP pool, so N workers use N cores and no more.
WORKER_ENV: dict[str, str] = {
    "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
    "VECLIB_MAXIMUM_THREADS": "1", "NUMEXPR_NUM_THREADS": "1", "BLIS_NUM_THREADS": "1",
}

#: Dask configuration of LocalCluster workers: no statistical profiler (it samples the
#: running thread's stack every 10 ms, for a dashboard nobody looks at here).
WORKER_CONFIG: dict = {"distributed.worker.profile.enabled": False}

#: Runs in flight per worker thread: enough that a worker never waits for the driver between
#: two runs, few enough that the driver's bookkeeping stays flat in the number of runs.
IN_FLIGHT_PER_THREAD = 4

#: Where ``--keep-runs`` puts the run folders inside the campaign folder.
RUNS_FOLDER = "runs"


# ----------------------------------------------------------------------------- the worker

@dataclass(frozen=True)
class Task:
    """What a worker needs for one run (small: pickled per run)."""

    run: Run
    scenario: Scenario
    detectors: tuple[tuple[str, str], ...] = ()   # (method name, "module:attr") added to METHODS
    keep_dir: str | None = None
    keep_plots: bool = True       # draw the kept folder's figures (calibration keeps data only)
    model_params: tuple | None = None   # the onboard model's parameters (None: the shipped ones)
    score: bool = True            # False: keep timeseries.csv only, unscored (calibration's data)


def one_line(e: BaseException) -> str:
    """``Type: first line of the message`` (the ledger's error column)."""
    msg = (str(e).strip().splitlines() or [""])[0]
    return f"{type(e).__name__}: {msg}" if msg else type(e).__name__


def load_detectors(refs: tuple[tuple[str, str], ...]) -> dict | None:
    """The built-in methods plus the user's (None: the score function's defaults)."""
    if not refs:
        return None
    from analytic_model.detect.detectors import METHODS, load_detector
    return {**METHODS, **{name: load_detector(ref) for name, ref in refs}}


def score_result(result, detectors=None) -> dict:
    """The run's score (``campaign.score.score``, the contract's JSON-able dict)."""
    from .score import score
    return score(result, detectors)


def run_task(task: Task, trained: dict | None = None) -> dict:
    """Run and score one run on a worker; never raises for the run's own errors. ``trained``:
    data-driven detectors trained by the driver (``--train``), scored beside the others.

    Returns
    -------
    dict
        ``{"run", "status": "done" | "failed", "error", "wall_s", "score"}``.
    """
    from ..output import staged_folder
    from ..pipeline import run_scenario
    t0 = time.perf_counter()
    try:
        with warnings.catch_warnings():
            # numpy's overflow/invalid warnings of a diverging run: the run's error says it
            warnings.simplefilter("ignore", RuntimeWarning)
            detectors = load_detectors(task.detectors)
            if trained:
                from analytic_model.detect.detectors import METHODS
                detectors = {**(detectors or METHODS), **trained}
            params = None
            if task.model_params is not None:
                from analytic_model import RoverParams
                params = RoverParams.from_dict(dict(task.model_params))
            if not task.score:
                # calibration data: the residuals only, before any detector design exists
                from ..output import write_timeseries
                result, _ = run_scenario(task.scenario, model_params=params)
                with staged_folder(Path(task.keep_dir) / f"run-{task.run.run:05d}") as tmp:
                    write_timeseries(result, tmp / "timeseries.csv")
                return {"run": task.run.run, "status": "done", "error": None,
                        "wall_s": time.perf_counter() - t0, "score": None}
            if task.keep_dir is None:
                result, _ = run_scenario(task.scenario, model_params=params)
            else:
                with staged_folder(Path(task.keep_dir) / f"run-{task.run.run:05d}") as tmp:
                    # the run folder `mujoco-rover run` writes for these flags, overrides included
                    result, _ = run_scenario(task.scenario, folder=tmp, plots=task.keep_plots,
                                             model_params=params,
                                             overrides=task.run.flags().overrides())
            from ..rovers import calibration_context
            with calibration_context(task.scenario.rover):   # the rover's thresholds and model
                sc = score_result(result, detectors)
        return {"run": task.run.run, "status": "done", "error": None,
                "wall_s": time.perf_counter() - t0, "score": sc}
    except Exception as e:   # any failure of the run is the run's result, not the campaign's
        return {"run": task.run.run, "status": "failed", "error": one_line(e),
                "wall_s": time.perf_counter() - t0, "score": None}


# ----------------------------------------------------------------------------- the driver

@dataclass
class Outcome:
    """What one invocation of :func:`execute` did."""

    total: int
    skipped: int = 0                 # finished before this invocation (resume)
    done: int = 0
    failed: int = 0
    alarms: int = 0
    lost: list[str] = field(default_factory=list)   # runs whose worker died: rerun to do them
    interrupted: bool = False
    wall_s: float = 0.0
    simulated_s: float = 0.0         # of the runs done by this invocation, s (not the failed)
    startup_s: float = 0.0           # until the client had its workers, s
    workers: int = 0


def run_here(campaign: Campaign, folder: Path) -> Path:
    """Every run of ``campaign``, one after another in this process, recorded in a new ledger in
    ``folder`` (what a benchmark's ``--quick`` mode needs: no cluster, the same tasks)."""
    import mujoco
    with Ledger.open_for(folder, campaign, mujoco_version=mujoco.__version__,
                         detectors=[]) as led:
        for r in campaign.runs:
            o = run_task(Task(r, scenario_for(campaign, r)))
            led.record(r, status=o["status"], error=o["error"], wall_s=o["wall_s"],
                       score=o["score"])
    return folder


def window_size(threads: int) -> int:
    """Runs kept in flight for ``threads`` worker threads."""
    return max(1, threads) * IN_FLIGHT_PER_THREAD


def alarm_raised(score: dict | None, method: str = "combined") -> bool:
    try:
        return bool(score["diagnoses"][method]["alarm"]["raised"])
    except (KeyError, TypeError):
        return False


#: How long to wait for an existing scheduler to answer, and for it to have a worker, s.
CONNECT_TIMEOUT_S = 10.0
WORKERS_TIMEOUT_S = 60.0


class SchedulerError(RuntimeError):
    """The Dask scheduler given cannot be used (one line for the user)."""


def connect(scheduler: str):
    """A client of the Dask cluster at ``scheduler`` that has at least one worker.

    Raises
    ------
    SchedulerError
        If the scheduler does not answer within :data:`CONNECT_TIMEOUT_S` or has no worker
        within :data:`WORKERS_TIMEOUT_S`.
    """
    from distributed import Client
    try:
        client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError) as e:
        raise SchedulerError(f"--scheduler {scheduler}: no Dask scheduler answers there "
                             f"({one_line(e)})") from None
    try:
        client.wait_for_workers(1, timeout=WORKERS_TIMEOUT_S)
    except (OSError, TimeoutError):
        client.close()
        raise SchedulerError(f"--scheduler {scheduler}: the scheduler has no worker after "
                             f"{WORKERS_TIMEOUT_S:g} s; start one with `dask worker {scheduler}`") from None
    return client


@contextmanager
def _sigint_ignored():
    """Ignore SIGINT while child processes are started (they inherit it; Python keeps an
    inherited SIG_IGN), then restore the driver's handler. A no-op off the main thread."""
    try:
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    except ValueError:                # not the main thread: signals are not ours to set
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _client(workers: int, scheduler: str | None):
    """A Dask client and, for a local run, its cluster (closed by the caller)."""
    from distributed import Client, LocalCluster
    if scheduler is not None:
        return connect(scheduler), None
    import dask
    with dask.config.set(WORKER_CONFIG), _sigint_ignored():
        # The nannies hand the config to their worker processes, which start with SIGINT
        # ignored: Ctrl-C at a terminal reaches the whole process group, and the driver
        # alone should handle it (closing the cluster), not each worker with a traceback.
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address=None,
                               worker_dashboard_address=None, env=dict(WORKER_ENV),
                               # its HTTP routes (health, metrics) on a free local port, not
                               # on 8787, which a dashboard of the user's may hold
                               scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                               silence_logs=logging.ERROR)
    return Client(cluster), cluster


def _threads(client) -> int:
    info = client.scheduler_info()
    return sum(w.get("nthreads", 1) for w in info.get("workers", {}).values())


def _bar(total: int, initial: int, enabled: bool | None):
    """The campaign's bar on stderr, drawn only on a terminal (``mujoco_rover.progress``'s
    policy where that module exists); it starts at the runs already in the ledger, so its ETA
    counts only the runs still to do."""
    from tqdm import tqdm
    if enabled is None:
        try:
            from ..progress import shown
        except ImportError:         # before branch cli's progress module is merged
            def shown(stream):
                return stream.isatty()
        enabled = shown(sys.stderr)
    return tqdm(total=total, initial=initial, unit="run", file=sys.stderr, disable=not enabled,
                dynamic_ncols=True, smoothing=0.1, leave=False)   # the command prints the closing line


def execute(campaign: Campaign, ledger: Ledger, *, workers: int, scheduler: str | None = None,
            client=None, keep_dir: Path | None = None, keep_plots: bool = True,
            model_params: dict | None = None, score: bool = True,
            detectors: tuple[tuple[str, str], ...] = (), progress: bool | None = None,
            on_result: Callable[[Run, dict], None] | None = None,
            trained: tuple[tuple[str, object], ...] = ()) -> Outcome:
    """Run every run of ``campaign`` that ``ledger`` does not hold yet, recording each.

    Parameters
    ----------
    workers : int
        Local worker processes (ignored with ``scheduler``).
    scheduler : str, optional
        ``tcp://HOST:PORT`` of an existing Dask scheduler.
    client : distributed.Client, optional
        A client already connected (:func:`connect`); closed at the end like one made here.
    keep_dir : Path, optional
        Write each run's folder (as ``mujoco-rover run`` does) under this folder; on a cluster
        it must be a path every worker can write.
    keep_plots : bool
        Draw each kept folder's figures (False: ``timeseries.csv`` and the JSON files only, what
        :func:`mujoco_rover.campaign.score.read_run_folder` reads).
    model_params : dict, optional
        The onboard model's parameters (``RoverParams.to_dict()``; default: the shipped
        calibration's): ``mujoco-rover calibrate`` runs its nominal campaigns with the model it
        has just fitted.
    score : bool
        False: no detector runs; each run's ``timeseries.csv`` alone is kept in ``keep_dir``
        (the data ``mujoco-rover calibrate`` designs the detector from) and its row holds no
        score.
    detectors : tuple of (name, "module:attr")
        User detectors scored beside the built-in methods (importable on the workers).
    progress : bool, optional
        Show the tqdm bar on stderr (default: when stderr is a terminal).
    trained : tuple of (name, detector)
        Data-driven detectors trained by the driver (``campaign --train``), sent to the workers
        once and scored beside the others.

    Returns
    -------
    Outcome
        Ctrl-C ends the loop with ``interrupted=True`` after closing the client and cluster;
        what finished is in the ledger and a rerun resumes.
    """
    t0 = time.perf_counter()
    finished = ledger.finished()
    todo = [r for r in campaign.runs if r.run not in finished]
    out = Outcome(total=len(campaign.runs), skipped=len(campaign.runs) - len(todo))
    c = ledger.counts()
    counts = {"done": c["done"], "failed": c["failed"],
              "alarms": sum(alarm_raised(r["score"]) for r in ledger.rows())}
    if not todo:
        out.wall_s = time.perf_counter() - t0
        return out
    keep = None if keep_dir is None else str(Path(keep_dir).absolute())
    mp = None if model_params is None else tuple(sorted(model_params.items()))
    cluster = None
    bar = _bar(out.total, out.skipped, progress)
    bar.set_postfix(counts, refresh=False)
    try:
        if client is None:
            client, cluster = _client(workers, scheduler)
        out.workers = len(client.scheduler_info().get("workers", {}))
        out.startup_s = time.perf_counter() - t0
        from distributed import as_completed
        pending = iter(todo)
        inflight: dict[str, Run] = {}
        stream = as_completed()
        tag = campaign.hash[:12]
        extra_args = ()
        if trained:   # sent once to every worker, not pickled into each task
            extra_args = (client.scatter([dict(trained)], broadcast=True)[0],)

        def submit_next() -> None:
            r = next(pending, None)
            if r is None:
                return
            task = Task(r, scenario_for(campaign, r), detectors, keep, keep_plots, mp, score)
            fut = client.submit(run_task, task, *extra_args, key=f"mujoco-rover-run-{tag}-{r.run}",
                                pure=False)
            inflight[fut.key] = r
            stream.add(fut)

        for _ in range(window_size(_threads(client))):
            submit_next()
        for fut in stream:
            r = inflight.pop(fut.key)
            try:
                res = fut.result()
            except Exception as e:    # the worker died on it too often (KilledWorker), ...
                out.lost.append(f"run {r.run}: {one_line(e)}")
                fut.release()
                submit_next()
                continue
            fut.release()
            ledger.record(r, status=res["status"], error=res["error"], wall_s=res["wall_s"],
                          score=res["score"])
            if res["status"] == "done":
                out.simulated_s += r.duration_s     # a failed run's time is not kept: not counted
                out.done += 1
                counts["done"] += 1
                if alarm_raised(res["score"]):
                    out.alarms += 1
                    counts["alarms"] += 1
            else:
                out.failed += 1
                counts["failed"] += 1
            if on_result is not None:
                on_result(r, res)
            bar.set_postfix(counts, refresh=False)
            bar.update(1)
            del res
            submit_next()
    except KeyboardInterrupt:
        out.interrupted = True
        _quiet(client, local=cluster is not None)
    finally:
        bar.close()
        _close(client, cluster)
        out.wall_s = time.perf_counter() - t0
    return out


def _quiet_logs() -> None:
    """Only critical messages from distributed from now on (run where it is called)."""
    logging.getLogger("distributed").setLevel(logging.CRITICAL)


def _quiet(client, local: bool) -> None:
    """After Ctrl-C: silence distributed in the driver (its nannies) and, for a local cluster,
    in its workers before it closes. Closing the scheduler under a worker whose heartbeat is in
    flight makes the worker log a CommClosedError with its traceback on the terminal (seen on
    the interrupted-campaign test), after the one line the interruption owes the user. A
    ``--scheduler`` cluster's workers are the user's and keep their logging."""
    _quiet_logs()
    if not local:
        return
    try:
        client.run(_quiet_logs)
    except BaseException:            # a second Ctrl-C, or workers already gone
        pass


def _close(client, cluster) -> None:
    """Close the client and a local cluster, quietly (also after Ctrl-C)."""
    for thing in (client, cluster):
        if thing is None:
            continue
        try:
            thing.close()
        except BaseException:        # a second Ctrl-C, or a scheduler already gone
            pass
