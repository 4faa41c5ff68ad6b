"""The ``campaign`` and ``campaign-report`` subcommands (``mujoco-rover campaign --help``).

Bad input (the spec, the flags, a folder holding another campaign) is one line and exit 2
before anything is written; the campaign folder then holds ``campaign.sqlite`` (the ledger,
written as runs finish) and, at the end, ``metrics.json``, ``runs.csv`` and ``report.md``.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import time
from pathlib import Path

#: ``--scheduler`` addresses: ``tcp://HOST:PORT`` (or tls://), as ``dask scheduler`` prints.
_ADDRESS = re.compile(r"^(tcp|tls)://[^\s/:]+(:\d+)$|^(tcp|tls)://\[[0-9a-fA-F:]+\](:\d+)$")
#: How many rows ``--dry-run`` prints.
DRY_RUN_ROWS = 10
#: The exit code of a campaign whose every run failed: nothing was measured. The README's code
#: for a physics error (a MuJoCo warning, a non-finite state), which is how runs fail.
EXIT_ALL_FAILED = 3
#: Files a campaign folder may hold besides the run folders (a resume or a report adds nothing else).
CAMPAIGN_FILES = ("campaign.sqlite", "campaign.sqlite-wal", "campaign.sqlite-shm")


def _workers(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        v = 0
    if v < 1:
        raise argparse.ArgumentTypeError(f"--workers must be an integer >= 1, got {text!r}")
    return v


def add_arguments(sub) -> None:
    """Add ``campaign`` and ``campaign-report`` to the subcommand parsers ``sub``."""
    c = sub.add_parser(
        "campaign", help="run a fault campaign (a grid of runs) and score every detector",
        description="Expand SPEC (a campaign TOML, or a bundled campaign: smoke, paper, full) "
        "into runs, run each exactly as `mujoco-rover run` would on Dask workers (local "
        "processes, or an existing cluster with --scheduler), record each in DIR/campaign.sqlite "
        "as it finishes, then write metrics.json, runs.csv and report.md. Running the same "
        "command with the same --out again resumes: finished runs are skipped.")
    c.add_argument("spec", metavar="SPEC", help="campaign TOML file, or a bundled campaign name")
    c.add_argument("--out", type=Path, metavar="DIR",
                   help="campaign folder: new, or an earlier one of the same spec to resume "
                        "(default: a new folder runs/campaign-NAME-STAMP)")
    c.add_argument("--workers", type=_workers, metavar="N",
                   help=f"local worker processes, one thread each (default: the machine's "
                        f"cores, {os.cpu_count()})")
    c.add_argument("--scheduler", metavar="ADDRESS",
                   help="submit to an existing Dask cluster at tcp://HOST:PORT "
                        "(started with `dask scheduler` and `dask worker`)")
    c.add_argument("--dry-run", action="store_true",
                   help="print the run count and the first runs, write nothing")
    c.add_argument("--retry-failed", action="store_true",
                   help="on a resume, run the runs the ledger holds as failed again "
                        "(their rows are replaced)")
    c.add_argument("--keep-runs", action="store_true",
                   help="also keep each run's folder (as `mujoco-rover run` writes it) in DIR/runs/")
    c.add_argument("--detector", action="append", metavar="MODULE:ATTR", default=None,
                   help="score a detector of yours beside forward, inverse and combined "
                        "(importable on the workers; repeatable)")
    c.add_argument("--train", type=Path, metavar="CAMPAIGN_DIR",
                   help="train the data-driven detectors pca and isolation-forest on the "
                        "fault-free runs of the campaign in CAMPAIGN_DIR (a training set, never "
                        "scored: none of its runs may be a run of SPEC) and score them beside "
                        "the others; isolation-forest needs pip install \"mujoco-rover[data]\"")
    r = sub.add_parser(
        "campaign-report", help="rebuild a campaign's metrics.json, runs.csv and report.md",
        description="Rebuild metrics.json, runs.csv and report.md in DIR from its ledger "
        "(campaign.sqlite) alone, without simulating.")
    r.add_argument("folder", type=Path, metavar="DIR", help="a campaign folder")
    e = sub.add_parser(
        "campaign-export", help="export a campaign as a labelled dataset (Parquet)",
        description="Write DATASET/runs.parquet (one row per run), DATASET/ticks.parquet (one "
        "row per control tick, with the labels label.fault, label.location, label.kind) and "
        "DATASET/README.md from the campaign in DIR. Runs whose folders the campaign did not "
        "keep (--keep-runs) are simulated again on Dask workers, and a sample of them is "
        "checked against the ledger. Needs the optional extra: pip install \"mujoco-rover[data]\".")
    e.add_argument("folder", type=Path, metavar="DIR", help="a campaign folder")
    e.add_argument("--out", type=Path, metavar="DATASET", required=True,
                   help="the dataset folder (new, or an earlier export, which is replaced)")
    e.add_argument("--format", default="parquet", metavar="FORMAT",
                   help="the files' format: parquet (the only one)")
    e.add_argument("--workers", type=_workers, metavar="N",
                   help=f"local worker processes for the runs simulated again (default: the "
                        f"machine's cores, {os.cpu_count()})")
    e.add_argument("--scheduler", metavar="ADDRESS",
                   help="simulate on an existing Dask cluster at tcp://HOST:PORT (DATASET "
                        "must then be a path every worker can write)")


# ----------------------------------------------------------------------------- helpers

def _usage():
    from ..cli_common import UsageError
    return UsageError


def _detectors(refs: list[str] | None) -> tuple[tuple[str, str], ...]:
    """``--detector`` targets as (method name, target), each imported once here to check it."""
    UsageError = _usage()
    if not refs:
        return ()
    from analytic_model.detect.detectors import METHODS, load_detector
    out: list[tuple[str, str]] = []
    for ref in refs:
        try:
            load_detector(ref)
        except Exception as e:    # the one line of DetectorError, or whatever the import raised
            raise UsageError(f"--detector {ref}: {str(e).splitlines()[0] if str(e) else type(e).__name__}") from None
        name = ref.rsplit(":", 1)[-1].rsplit(".", 1)[-1]
        if name in METHODS or name in dict(out):
            raise UsageError(f"--detector {ref}: its method name {name!r} is taken "
                             f"({', '.join([*METHODS, *dict(out)])}); rename the callable")
        out.append((name, ref))
    return tuple(out)


def _mujoco_version() -> str:
    import mujoco
    return mujoco.__version__


def _check_folder(out: Path) -> bool:
    """True if ``out`` holds a ledger (a resume), False if it is new or empty; else refuse."""
    UsageError = _usage()
    if out.is_symlink() or (out.exists() and not out.is_dir()):
        raise UsageError(f"--out {str(out)!r} exists and is not a folder")
    if not out.exists():
        return False
    if (out / "campaign.sqlite").is_file():
        return True
    if any(out.iterdir()):
        raise UsageError(f"--out {str(out)!r} exists and is not a campaign folder (no "
                         "campaign.sqlite); choose a new folder")
    return False


def _shape(campaign) -> str:
    """The grid as a product that equals the run count: scenarios x condition sets x rovers x
    noise x fdir values x seeds x runs per cell (the axes a spec leaves out are not named)."""
    s, n, z, k = campaign.grid
    parts = [f"{s} scenario(s)"]
    if campaign.condition_sets:     # the conditions axis
        parts.append(f"{len(campaign.condition_sets)} condition set(s)")
    rovers = list(dict.fromkeys(r.rover for r in campaign.runs if r.rover_flag))
    if rovers:                      # the rovers axis
        parts.append(f"{len(rovers)} rover(s)")
    parts.append(f"{n} noise")
    fdirs = list(dict.fromkeys(r.fdir for r in campaign.runs))
    if any(fdirs):                  # the fdir axis (issue 31)
        parts.append(f"{len(fdirs)} fdir value(s)")
    return " x ".join(parts + [f"{z} seed(s)", str(k)])


def _print_runs(campaign, limit: int) -> None:
    head = ("run", "scenario", "noise", "seed", "location", "magnitude", "onset_s", "duration_s")
    rows = [head]
    for r in campaign.runs[:limit]:
        rows.append((str(r.run), r.scenario, r.noise, str(r.seed), r.location or "-",
                     "-" if r.magnitude is None else f"{r.magnitude:g}",
                     "-" if r.onset_s is None else f"{r.onset_s:g}", f"{r.duration_s:g}"))
    if any(dict(r.fault_options).get("kind") for r in campaign.runs):   # stuck, open, gain...
        rows = [row + (("kind",) if i == 0 else
                       (str(dict(campaign.runs[i - 1].fault_options).get("kind") or "-"),))
                for i, row in enumerate(rows)]
    if any(r.conditions is not None for r in campaign.runs):   # the conditions axis: which set
        rows = [row + (("conditions",) if i == 0 else (campaign.runs[i - 1].conditions,))
                for i, row in enumerate(rows)]
    if any(r.rover_flag for r in campaign.runs):     # the rovers axis: which rover each run drives
        rows = [row + (("rover",) if i == 0 else (campaign.runs[i - 1].rover,))
                for i, row in enumerate(rows)]
    if any(r.fdir for r in campaign.runs):     # the fdir axis: which runs act on their diagnosis
        rows = [row + (("fdir",) if i == 0 else (str(campaign.runs[i - 1].fdir).lower(),))
                for i, row in enumerate(rows)]
    head = rows[0]
    widths = [max(len(row[i]) for row in rows) for i in range(len(head))]
    for row in rows:
        print("  ".join(v.ljust(w) for v, w in zip(row, widths)).rstrip())
    if len(campaign.runs) > limit:
        print(f"... ({len(campaign.runs) - limit} more)")


def write_outputs(ledger, folder: Path) -> dict:
    """metrics.json, runs.csv, report.md and its figures from the ledger alone; the metrics."""
    from .metrics import write_outputs as write
    wall = ledger.meta().get("wall_s")
    return write(list(ledger.rows()), folder, spec=ledger.spec(),
                 wall_s=None if wall is None else float(wall))


# ----------------------------------------------------------------------------- commands

def _training_set(folder: Path, campaign):
    """``--train``'s campaign and fault-free rows, checked: disjoint from ``campaign``, the
    extra installed."""
    from analytic_model.detect.datadriven import DataDrivenError, _sklearn_forest

    from .train import TrainError, overlap, training_set
    UsageError = _usage()
    try:
        _sklearn_forest()
        tcamp, rows = training_set(folder)
    except (TrainError, DataDrivenError) as e:
        raise UsageError(f"--train: {e}" if isinstance(e, DataDrivenError) else str(e)) from None
    shared = overlap(tcamp, rows, campaign)
    if shared:
        raise UsageError(f"--train {str(folder)}: {len(shared)} of its fault-free runs (run "
                         f"{shared[0]} first) are runs of {campaign.name!r}: a training set is "
                         "never scored; train on another campaign")
    return folder


def _train(args, folder: Path):
    """Train pca and isolation-forest on ``folder``'s fault-free runs: ((name, detector), ...)
    and the training set's record."""
    from analytic_model.detect.datadriven import DATA_DRIVEN, DataDrivenError, train

    from .export import MismatchError
    from .train import TrainError, load_training
    UsageError = _usage()
    workers = args.workers or os.cpu_count() or 1
    t0 = time.perf_counter()
    try:
        _, rows, data, info = load_training(folder, workers=workers, scheduler=args.scheduler)
        dets = train(DATA_DRIVEN, data)
    except (TrainError, DataDrivenError) as e:
        raise UsageError(str(e)) from None
    except MismatchError as e:
        raise UsageError(f"--train {str(folder)}: {e}") from None
    print(f"trained {', '.join(dets)} on {len(rows)} fault-free run(s) of {info['campaign']} "
          f"({info['simulated_hours']:.2f} simulated h, noise {', '.join(info['noise'])}) in "
          f"{time.perf_counter() - t0:.1f} s", flush=True)
    return tuple(dets.items()), info


def _check_scheduler(args, UsageError) -> None:
    """``--scheduler`` is ``tcp://HOST:PORT`` and excludes ``--workers`` (one line, exit 2)."""
    if args.scheduler is not None:
        if args.workers is not None:
            raise UsageError("--workers with --scheduler: the cluster's workers do the runs; "
                             "drop --workers")
        if not _ADDRESS.match(args.scheduler):
            raise UsageError(f"--scheduler must be tcp://HOST:PORT, got {args.scheduler!r}")


def cmd_campaign(args) -> int:
    from ..cli_common import PROG, default_out as _default_out
    from ..folders import FolderError, claim_folder
    from .execute import execute
    from .ledger import Ledger, LedgerError
    from .spec import SpecError, resolve
    UsageError = _usage()

    _check_scheduler(args, UsageError)
    try:
        campaign = resolve(args.spec)
    except SpecError as e:
        raise UsageError(str(e)) from None
    detectors = _detectors(args.detector)
    n = len(campaign.runs)
    if args.dry_run:
        print(f"{campaign.name}: {n} runs ({_shape(campaign)}), {campaign.simulated_s:g} s "
              f"simulated; spec hash {campaign.hash[:12]}")
        _print_runs(campaign, DRY_RUN_ROWS)
        return 0

    train_set = None
    if args.train is not None:          # checked before anything is simulated
        train_set = _training_set(args.train, campaign)

    out = args.out if args.out is not None else _default_out(f"campaign-{campaign.name}")
    _check_folder(out)
    trained, train_info = (), None
    if train_set is not None:
        trained, train_info = _train(args, train_set)
    client = None
    if args.scheduler is not None:      # reached before the folder is made
        from .execute import SchedulerError, connect
        try:
            client = connect(args.scheduler)
        except SchedulerError as e:
            raise UsageError(str(e)) from None
    from analytic_model.detect import METHODS
    names = [*METHODS, *(name for name, _ in detectors), *(name for name, _ in trained)]
    version = _mujoco_version()
    try:   # a resume's ledger is checked before anything else is touched
        if args.out is None:    # claimed: two campaigns started in the same second get two
            out = claim_folder(out)
        else:
            out.mkdir(parents=True, exist_ok=True)
        ledger = Ledger.open_for(out, campaign, mujoco_version=version, detectors=names)
        if train_info is not None:
            ledger.check_training(train_info)
    except (LedgerError, FolderError, OSError) as e:
        if client is not None:
            client.close()
        raise UsageError(getattr(e, "strerror", None) and f"--out {str(out)!r}: {e.strerror}"
                         or str(e)) from None
    try:
        retried = ledger.forget_failed() if args.retry_failed else 0
        before = len(ledger.finished())
        workers = args.workers or os.cpu_count() or 1
        where = args.scheduler if args.scheduler else f"{workers} local worker(s)"
        print(f"{campaign.name}: {n} runs, {before} already in the ledger"
              + (f" (retrying {retried} failed run(s))" if args.retry_failed else "")
              + f"; on {where}; folder {out}", flush=True)
        outcome = execute(campaign, ledger, workers=workers, scheduler=args.scheduler,
                          client=client,
                          keep_dir=out / "runs" if args.keep_runs else None,
                          detectors=detectors, trained=trained)
        ledger.add_wall(outcome.wall_s)
        c = ledger.counts()
        if outcome.interrupted:
            print(f"{PROG}: interrupted: {c['done'] + c['failed']} of {n} runs are in "
                  f"{out / 'campaign.sqlite'}; run the same command again to resume",
                  file=sys.stderr)
            return 130
        ran = outcome.done + outcome.failed
        rate = outcome.simulated_s / outcome.wall_s if outcome.wall_s > 0 else 0.0
        print(f"{campaign.name}: {ran} run(s) in {outcome.wall_s:.1f} s wall, "
              f"{outcome.simulated_s:g} s simulated ({rate:.0f} simulated s per wall s): "
              f"{outcome.done} done, {outcome.failed} failed, {outcome.alarms} alarmed; "
              f"ledger: {c['done']} done, {c['failed']} failed of {n}")
        t0 = time.perf_counter()
        write_outputs(ledger, out)
        print(f"{campaign.name}: wrote {out}/metrics.json, runs.csv and report.md in "
              f"{time.perf_counter() - t0:.1f} s")
        if c["failed"] == n:
            first = next(r for r in ledger.rows() if r["status"] == "failed")
            print(f"{PROG}: error: every run failed ({c['failed']} of {n}; run {first['run']}: "
                  f"{first['error']}): nothing was measured; the errors are in "
                  f"{out}/runs.csv and the ledger", file=sys.stderr)
            return EXIT_ALL_FAILED
        if c["failed"]:
            print(f"{PROG}: warning: {c['failed']} run(s) failed (status and error in "
                  f"{out}/runs.csv and the ledger; --retry-failed runs them again)",
                  file=sys.stderr)
        if outcome.lost:
            print(f"{PROG}: error: {len(outcome.lost)} run(s) lost with their workers "
                  f"({outcome.lost[0]}); run the same command again to do them",
                  file=sys.stderr)
            return 1
        return 0
    finally:
        ledger.close()


def cmd_campaign_export(args) -> int:
    from ..cli_common import EXIT_PHYSICS, PROG
    from .execute import SchedulerError
    from .export import ExportError, MismatchError, export, print_summary
    UsageError = _usage()
    _check_scheduler(args, UsageError)
    command = " ".join([PROG, "campaign-export", str(args.folder), "--out", str(args.out),
                        "--format", args.format])
    try:
        info = export(args.folder, args.out, workers=args.workers or os.cpu_count() or 1,
                      scheduler=args.scheduler, fmt=args.format, command=command)
    except ExportError as e:
        raise UsageError(str(e)) from None
    except SchedulerError as e:
        raise UsageError(str(e)) from None
    except MismatchError as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return EXIT_PHYSICS
    print_summary(str(args.folder), args.out, info)
    return 0


def cmd_campaign_report(args) -> int:
    from .ledger import Ledger, LedgerError
    UsageError = _usage()
    folder = args.folder
    if not folder.is_dir():
        raise UsageError(f"{str(folder)!r} is not a folder")
    try:
        ledger = Ledger.open_existing(folder)
    except LedgerError as e:
        raise UsageError(str(e)) from None
    with ledger:
        c = ledger.counts()
        total = ledger.total_runs()
        t0 = time.perf_counter()
        write_outputs(ledger, folder)
        name = ledger.meta().get("name")
    missing = total - c["done"] - c["failed"]
    print(f"{name}: {c['done']} done, {c['failed']} failed of {total} runs"
          + (f" ({missing} not run yet)" if missing else "")
          + f"; wrote {folder}/metrics.json, runs.csv and report.md in "
          f"{time.perf_counter() - t0:.1f} s")
    return 0
