"""``mujoco-rover campaign-export DIR --out DATASET``: a campaign as a labelled Parquet dataset.

The dataset folder (``docs/dataset.md`` has the schema and units) holds

``runs.parquet``
    One row per run of the ledger, in spec order: every ``runs.csv`` column, then the run's
    duration, control rate, condition set and resolved conditions (JSON), the resolved faults
    (JSON, and the first fault's kind and shape options as columns), the campaign's name and
    spec hash, the MuJoCo version, how many ticks it has in ``ticks.parquet`` and where they
    came from (``kept``: the campaign's ``--keep-runs`` folder; ``simulated``: re-simulated).
``ticks.parquet``
    One row per control tick of every finished run: ``run``, every ``timeseries.csv`` column
    (``t`` first), then ``label.fault`` (1 where any injected fault is active at that tick,
    :meth:`mujoco_rover.faults.FaultSpec.active`: onset, ``until=``, intermittent bursts),
    ``label.location`` and ``label.kind`` (the active faults' locations and kinds, joined by
    ``+`` in the order the scenario lists them; null where none is active). One row group per
    run, so a reader can take one run without reading the others.
``README.md``
    The schema, units, the command and spec that made it, the licence, a pandas and a polars
    example.

A run is a pure function of its scenario and seed, so the runs whose folders the campaign did
not keep are simulated again, in parallel on Dask workers (local processes, or the cluster at
``--scheduler``), exactly as the campaign ran them (:func:`mujoco_rover.campaign.spec.
scenario_for`). A sample of them (:func:`check_sample`) is scored again and compared with the
ledger's recorded score (every built-in method's verdict and the residual peaks); a difference
is :class:`MismatchError`, and nothing is written. Values pass through the ``%.10g`` text form
of ``timeseries.csv`` whether kept or simulated, so the dataset does not depend on which.

The dataset folder is written whole or not at all (:func:`mujoco_rover.folders.publish_folder`):
the workers write one Parquet part per run into the staging folder, the driver then streams
the parts into ``ticks.parquet`` one row group at a time (its memory holds one run).
"""

from __future__ import annotations

import io
import json
import math
import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .spec import Campaign, Run, scenario_for

#: The install line of the optional extra that writes and reads Parquet (pyarrow).
INSTALL_DATA = 'pip install "mujoco-rover[data]"'
#: The dataset's files (an existing DATASET folder holding only these may be replaced).
DATASET_FILES = ("runs.parquet", "ticks.parquet", "README.md")
#: The label columns appended to every tick.
LABEL_COLUMNS = ("label.fault", "label.location", "label.kind")
#: Formats ``--format`` takes.
FORMATS = ("parquet",)
#: Re-simulated runs checked against the ledger: at least this many (or all, if fewer) ...
CHECK_MIN = 3
#: ... and at least this share of them.
CHECK_SHARE = 0.05
#: Where a run's parts go in the staging folder before they are merged.
PARTS = ".parts"


class ExportError(ValueError):
    """The export cannot be done as asked (one line for the user: exit 2)."""


class MismatchError(RuntimeError):
    """A re-simulated run differs from what the ledger recorded for it (one line: exit 3)."""


def require_pyarrow(what: str = "campaign-export"):
    """``pyarrow.parquet``, or :class:`ExportError` naming the install command."""
    try:
        import pyarrow  # noqa: F401
        import pyarrow.parquet as pq
    except ImportError:
        raise ExportError(f"{what} needs pyarrow, in the optional extra: {INSTALL_DATA}") from None
    return pq


# ----------------------------------------------------------------------------- the campaign

def rebuild_campaign(meta: dict) -> Campaign:
    """The campaign a ledger was started with, expanded again from its stored TOML text.

    The scenarios a spec names are read again (bundled, or relative to the spec's folder), so
    the hash of the result is compared with the ledger's: a scenario file that changed since
    gives other runs, and the export refuses (:class:`ExportError`).
    """
    from importlib import resources

    from .spec import SpecError, bundled_campaign_names, from_toml_text
    source, text = meta.get("source", ""), meta.get("spec_text")
    if not text:
        raise ExportError("the ledger holds no spec text: it cannot be expanded again")
    stem = source[:-5] if source.endswith(".toml") else source
    if not Path(source).is_file() and stem in bundled_campaign_names():
        base = Path(str(resources.files("mujoco_rover.campaigns")))
    else:
        base = Path(source).parent
    try:
        campaign = from_toml_text(text, source=source, base=base,
                                  default_name=meta.get("name", "campaign"))
    except SpecError as e:
        raise ExportError(f"the campaign's spec cannot be expanded again here ({e})") from None
    if campaign.hash != meta.get("spec_hash"):
        raise ExportError(f"the campaign's spec expands to other runs here (hash "
                          f"{campaign.hash[:12]}, the ledger's {meta.get('spec_hash', '?')[:12]}): "
                          f"a scenario it names ({source}) changed since it ran")
    return campaign


# ----------------------------------------------------------------------------- labels

def labels(faults, t: np.ndarray) -> tuple[np.ndarray, list, list]:
    """Per tick: 1/0 any fault active, the active locations and kinds (``+``-joined, None)."""
    t = np.asarray(t, dtype=float)
    active = np.zeros((len(faults), len(t)), dtype=bool)
    for i, f in enumerate(faults):
        active[i] = [f.active(float(x)) for x in t]
    any_on = active.any(axis=0)
    loc: list = [None] * len(t)
    kind: list = [None] * len(t)
    if len(faults):
        for k in np.flatnonzero(any_on):
            on = [f for i, f in enumerate(faults) if active[i, k]]
            loc[k] = "+".join(f.location for f in on)
            kind[k] = "+".join(f.kind for f in on)
    return any_on.astype(np.int8), loc, kind


# ----------------------------------------------------------------------------- the worker

@dataclass(frozen=True)
class ExportTask:
    """One run for a worker: read its kept folder, or simulate it; write its part."""

    run: Run
    scenario: object              # mujoco_rover.scenario.Scenario
    part: str                     # the Parquet part to write
    folder: str | None = None     # the kept run folder (None: simulate)
    check: bool = False           # score a simulated run again (compared with the ledger)


def as_written(table: np.ndarray) -> np.ndarray:
    """``table`` through ``timeseries.csv``'s ``%.10g`` text form and back (module docstring)."""
    buf = io.StringIO()
    np.savetxt(buf, table, fmt="%.10g", delimiter=",")
    buf.seek(0)
    return np.loadtxt(buf, delimiter=",", ndmin=2, dtype=float)


def checked_score(score: dict) -> dict:
    """What the export compares with the ledger: the built-ins' verdicts and the peaks, as
    the ledger's JSON holds them."""
    from analytic_model.detect import METHODS
    d = {"diagnoses": {m: score["diagnoses"][m] for m in METHODS if m in score["diagnoses"]},
         "peaks": score["peaks"]}
    return json.loads(json.dumps(d, sort_keys=True, allow_nan=False))


def tick_table(run: int, names: list[str], table: np.ndarray, faults):
    """The run's rows of ``ticks.parquet`` as a pyarrow table."""
    import pyarrow as pa
    cols = {"run": pa.array(np.full(len(table), run, dtype=np.int32))}
    for i, n in enumerate(names):
        cols[n] = pa.array(table[:, i], type=pa.float64())
    fault, loc, kind = labels(faults, table[:, names.index("t")])
    cols["label.fault"] = pa.array(fault, type=pa.int8())
    cols["label.location"] = pa.array(loc, type=pa.string())
    cols["label.kind"] = pa.array(kind, type=pa.string())
    return pa.table(cols)


def export_task(task: ExportTask) -> dict:
    """Write one run's part (on a worker). Returns ``{"run", "rows", "source", "score",
    "error"}``; a run that cannot be read or simulated is returned with its one-line error."""
    import pyarrow.parquet as pq

    from .execute import one_line
    score = None
    try:
        if task.folder is not None:
            from ..folders import read_timeseries
            cols = read_timeseries(Path(task.folder) / "timeseries.csv")
            names = list(cols)
            table = np.column_stack([cols[n] for n in names]) if names else np.empty((0, 0))
            source = "kept"
        else:
            import warnings

            from ..pipeline import run_scenario
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                result, _ = run_scenario(task.scenario)
            if task.check:
                from ..rovers import calibration_context
                from .execute import score_result
                with calibration_context(task.scenario.rover):
                    score = checked_score(score_result(result))
            names, table = result.columns()
            table = as_written(table)
            source = "simulated"
        pq.write_table(tick_table(task.run.run, names, table, task.scenario.faults), task.part)
        return {"run": task.run.run, "rows": len(table), "source": source, "score": score,
                "error": None}
    except Exception as e:          # the run's failure is reported by the driver, in one line
        return {"run": task.run.run, "rows": 0, "source": None, "score": None,
                "error": one_line(e)}


# ----------------------------------------------------------------------------- the driver

def check_sample(runs: list[int]) -> set[int]:
    """Which of the re-simulated ``runs`` are checked against the ledger: :data:`CHECK_MIN`
    or :data:`CHECK_SHARE` of them, whichever is more, spread evenly (first and last included)."""
    n = len(runs)
    m = min(n, max(CHECK_MIN, math.ceil(CHECK_SHARE * n)))
    if m == 0:
        return set()
    idx = np.unique(np.round(np.linspace(0, n - 1, m)).astype(int))
    return {runs[i] for i in idx}


def _differences(a, b, path="") -> str | None:
    """The first place where two JSON values differ (None if equal)."""
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                return f"{path}{k} present in one only"
            d = _differences(a[k], b[k], f"{path}{k}.")
            if d:
                return d
        return None
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return f"{path[:-1]} has {len(a)} items, the ledger {len(b)}"
        for i, (x, y) in enumerate(zip(a, b)):
            d = _differences(x, y, f"{path}{i}.")
            if d:
                return d
        return None
    return None if a == b else f"{path[:-1]} is {a!r}, the ledger says {b!r}"


def _dataset_foreign(folder: Path) -> str | None:
    """An existing DATASET folder may be replaced only if it holds a dataset and nothing else."""
    for p in folder.iterdir():
        if p.name not in DATASET_FILES:
            return f"it holds {p.name!r}, not one of the dataset's files"
    return None


@dataclass
class Exported:
    """What :func:`export` did."""

    runs: int = 0                 # rows of runs.parquet
    ticks: int = 0                # rows of ticks.parquet
    kept: int = 0
    simulated: int = 0
    checked: int = 0
    wall_s: float = 0.0
    bytes: dict | None = None     # file name -> size


def export(folder: Path, out: Path, *, workers: int = 1, scheduler: str | None = None,
           client=None, fmt: str = "parquet", command: str = "",
           progress: bool | None = None) -> Exported:
    """Export the campaign in ``folder`` as the dataset ``out`` (module docstring).

    Raises
    ------
    ExportError
        Bad input (no ledger, no pyarrow, a spec that no longer expands to the same runs,
        another MuJoCo version with runs to re-simulate, an output folder that cannot be used).
    MismatchError
        A checked re-simulated run differs from the ledger, or a run cannot be read or
        simulated again.
    """
    from .. import __version__
    from ..folders import FolderError, publish_folder
    from .execute import _bar, _client, _close
    from .ledger import Ledger, LedgerError
    from .metrics import with_conditions
    if fmt not in FORMATS:
        raise ExportError(f"--format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    pq = require_pyarrow()
    t0 = time.perf_counter()
    folder = Path(folder)
    if not folder.is_dir():
        raise ExportError(f"{str(folder)!r} is not a folder")
    try:
        ledger = Ledger.open_existing(folder)
    except LedgerError as e:
        raise ExportError(str(e)) from None
    with ledger:
        meta = ledger.meta()
        rows = with_conditions(list(ledger.rows()), ledger.spec())
    campaign = rebuild_campaign(meta)
    import mujoco
    by_index = {r.run: r for r in campaign.runs}
    done = [r for r in rows if r["status"] == "done"]
    tasks: list[ExportTask] = []
    need_sim = [r["run"] for r in done
                if not (folder / "runs" / f"run-{r['run']:05d}" / "timeseries.csv").is_file()]
    if need_sim and meta.get("mujoco_version") != mujoco.__version__:
        raise ExportError(f"{len(need_sim)} run(s) were not kept and would be simulated again on "
                          f"MuJoCo {mujoco.__version__}, but the campaign ran on "
                          f"{meta.get('mujoco_version')}: their ticks would not be its runs'")
    checks = check_sample(need_sim)
    out_info = Exported(runs=len(rows))
    try:
        with publish_folder(Path(out), foreign=_dataset_foreign) as tmp:
            parts = tmp / PARTS
            parts.mkdir()
            for r in done:
                run = by_index[r["run"]]
                kept = folder / "runs" / f"run-{run.run:05d}"
                tasks.append(ExportTask(run, scenario_for(campaign, run),
                                        str(parts / f"run-{run.run:05d}.parquet"),
                                        None if run.run in need_sim else str(kept.absolute()),
                                        run.run in checks))
            results = _run_tasks(tasks, workers=workers, scheduler=scheduler, client=client,
                                 progress=progress, bar=_bar, make_client=_client,
                                 close=_close)
            ledger_scores = {r["run"]: r["score"] for r in done}
            for res in results.values():
                if res["error"]:
                    raise MismatchError(f"run {res['run']} could not be exported: {res['error']}")
                if res["score"] is not None:
                    diff = _differences(res["score"], checked_score(ledger_scores[res["run"]]))
                    if diff:
                        raise MismatchError(
                            f"run {res['run']} simulated again differs from the ledger "
                            f"({diff}): the runs are not reproducible here, so the export stops")
                    out_info.checked += 1
            out_info.kept = sum(1 for r in results.values() if r["source"] == "kept")
            out_info.simulated = sum(1 for r in results.values() if r["source"] == "simulated")
            out_info.ticks = _merge_ticks(pq, [t.part for t in tasks], tmp / "ticks.parquet")
            shutil.rmtree(parts)
            _write_runs(rows, campaign, meta, results, by_index, tmp / "runs.parquet")
            (tmp / "README.md").write_text(
                dataset_readme(campaign, meta, out_info, command, __version__, mujoco.__version__),
                encoding="utf-8")
            out_info.bytes = {p.name: p.stat().st_size for p in sorted(tmp.iterdir())}
    except FolderError as e:
        raise ExportError(str(e)) from None
    out_info.wall_s = time.perf_counter() - t0
    return out_info


def _run_tasks(tasks, *, workers, scheduler, client, progress, bar, make_client, close,
               fn=None) -> dict:
    """Run ``fn`` (default :func:`export_task`) on each task on Dask workers; results by run."""
    fn = export_task if fn is None else fn
    if not tasks:
        return {}
    cluster = None
    b = bar(len(tasks), 0, progress)
    out: dict[int, dict] = {}
    try:
        if client is None:
            client, cluster = make_client(workers, scheduler)
        import uuid

        from distributed import as_completed
        tag = uuid.uuid4().hex[:12]     # two exports on one cluster never share a key
        futures = [client.submit(fn, t, key=f"mujoco-rover-{fn.__name__}-{tag}-{t.run.run}",
                                 pure=False) for t in tasks]
        for fut in as_completed(futures):
            res = fut.result()
            out[res["run"]] = res
            fut.release()
            b.update(1)
    finally:
        b.close()
        close(client, cluster)
    return out


def _merge_ticks(pq, parts: list[str], path: Path) -> int:
    """Stream the parts, in run order, into one file: one row group per run. Runs with other
    columns (another rover's sensors) get nulls in the columns they lack."""
    import pyarrow as pa
    if not parts:
        schema = pa.schema([("run", pa.int32()), ("t", pa.float64()),
                            ("label.fault", pa.int8()), ("label.location", pa.string()),
                            ("label.kind", pa.string())])
        pq.write_table(schema.empty_table(), path)
        return 0
    schemas = [pq.read_schema(p) for p in parts]
    names: list[str] = []
    for s in schemas:
        names += [n for n in s.names if n not in names and n not in LABEL_COLUMNS]
    names += list(LABEL_COLUMNS)
    fields = {}
    for s in schemas:
        for f in s:
            fields.setdefault(f.name, f)
    schema = pa.schema([fields[n] for n in names])
    rows = 0
    with pq.ParquetWriter(str(path), schema, compression="zstd") as w:
        for p in parts:
            t = pq.read_table(p)
            cols = [t.column(n) if n in t.column_names else pa.nulls(len(t), fields[n].type)
                    for n in names]
            w.write_table(pa.Table.from_arrays(cols, schema=schema))
            rows += len(t)
    return rows


def _write_runs(rows, campaign: Campaign, meta: dict, results: dict, by_index: dict,
                path: Path) -> None:
    """``runs.parquet`` (module docstring)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from .metrics import RUNS_CSV_BOOLEANS, methods_of, runs_csv_columns, runs_records
    methods = methods_of(rows)
    csv_cols = runs_csv_columns(methods)
    out: dict[str, list] = {c: [] for c in csv_cols}
    extra = ("duration_s", "control_rate_hz", "conditions_resolved", "faults", "fault.kind",
             "fault.shape", "fault.ramp_s", "fault.until_s", "fault.period_s", "fault.duty",
             "campaign", "spec_hash", "mujoco_version", "ticks", "ticks_source")
    for c in extra:
        out[c] = []
    for rec in runs_records(rows, methods):     # runs.csv's columns, as values
        run = by_index[rec["run"]]
        sc = scenario_for(campaign, run)
        for c in csv_cols:
            out[c].append(rec[c])
        first = sc.faults[0].to_dict() if sc.faults else {}
        res = results.get(rec["run"], {})
        out["duration_s"].append(float(run.duration_s))
        out["control_rate_hz"].append(float(sc.control_rate_hz))
        out["conditions_resolved"].append(json.dumps(sc.conditions.to_dict(), sort_keys=True))
        out["faults"].append(json.dumps([f.to_dict() for f in sc.faults]))
        for k in ("kind", "shape", "ramp_s", "until_s", "period_s", "duty"):
            out[f"fault.{k}"].append(first.get(k))
        out["campaign"].append(campaign.name)
        out["spec_hash"].append(campaign.hash)
        out["mujoco_version"].append(meta.get("mujoco_version"))
        out["ticks"].append(int(res.get("rows", 0)))
        out["ticks_source"].append(res.get("source"))
    types = {"run": pa.int32(), "seed": pa.int64(), "magnitude": pa.float64(),
             "onset_s": pa.float64(), "wall_s": pa.float64(), "duration_s": pa.float64(),
             "control_rate_hz": pa.float64(), "fault.ramp_s": pa.float64(),
             "fault.until_s": pa.float64(), "fault.period_s": pa.float64(),
             "fault.duty": pa.float64(), "ticks": pa.int64()}
    types.update({f"{m}.{c}": pa.float64() for m in methods
                  for c in ("alarm_s", "isolation_delay_s")})
    types.update({c: pa.bool_() for c in RUNS_CSV_BOOLEANS})
    types.update({c: pa.float64() for c in ("mission.cross_track_rms_after_fault_m",
                                             "mission.recovered_s", "mission.safe_stop_s")})
    table = pa.table({c: pa.array(v, type=types.get(c, pa.string())) for c, v in out.items()})
    pq.write_table(table, str(path), compression="zstd")


# ----------------------------------------------------------------------------- README

def dataset_readme(campaign: Campaign, meta: dict, info: Exported, command: str,
                   version: str, mujoco_version: str) -> str:
    """The dataset's own README.md (module docstring)."""
    spec = campaign.text.rstrip("\n")
    return f"""# mujoco-rover dataset: campaign `{campaign.name}`

Labelled runs of a skid-steer rover simulated in MuJoCo with model-based fault detection
(mujoco-rover {version}, MuJoCo {mujoco_version}); {info.runs} runs, {info.ticks} control ticks.

## Files

- `runs.parquet`: one row per run (`run` is the key).
- `ticks.parquet`: one row per control tick of every finished run (one row group per run).

## Load it

```python
import pandas as pd
runs, ticks = pd.read_parquet("runs.parquet"), pd.read_parquet("ticks.parquet")
faulty = ticks[ticks["label.fault"] == 1].merge(runs[["run", "location", "noise"]], on="run")
```

```python
import polars as pl
ticks = pl.read_parquet("ticks.parquet")
print(ticks.group_by("label.location").agg(pl.len()))
```

## ticks.parquet

| column | meaning | unit |
| --- | --- | --- |
| `run` | the run (key into `runs.parquet`) | |
| `t` | time of the control tick | s |
| `x.u x.v x.r x.x x.y x.psi` | true state: surge, sway (body frame), yaw rate, X, Y, heading (not wrapped) | m/s, rad/s, m, rad |
| `y.u ... y.psi` | measurements, noise and sensor faults included | same |
| `u.left u.right` | commanded voltages | V |
| `u_a.left u_a.right` | applied voltages (input faults included), clipped to the rover's limit | V |
| `ref.speed_d ref.heading_d ref.waypoint` | guidance: desired speed, heading, active waypoint | m/s, rad |
| `y.ax y.ay` | accelerometer, specific force | m/s^2 |
| `y.w_fl y.w_fr y.w_rl y.w_rr` | wheel encoders | rad/s |
| `yhat.*`, `r_y.*` | the onboard model's prediction and output residual `y - yhat` | as `y` |
| `yhat_ol.*`, `r_y_ol.*` | the open-loop parallel model and its residual | as `y` |
| `uhat.*`, `r_u.*` | inverse simulation (GENISA): voltage estimate and input residual; NaN on the last tick | V |
| `genisa.*` | GENISA's iterations and 1/0 flags | |
| `y.i_*`, `ihat.*`, `r_i.*` | motor currents, their model prediction and residual | A |
| `label.fault` | 1 where an injected fault is active at that tick, else 0 | |
| `label.location` | the active faults' locations (`+`-joined), null if none | |
| `label.kind` | their kinds (offset, gain, stuck, dropout, noise, ...), null if none | |

Row `k` holds the state at `t_k`, the measurement taken then and the voltages held over
`[t_k, t_k+1)`. Values carry 10 significant digits (the `timeseries.csv` form). A fault is
active from its onset, until `until_s` if given, and for intermittent faults during the first
`duty` of every `period_s`: the label says when the fault acts, not when its effects fade.

## runs.parquet

The columns of the campaign's `runs.csv`, in its order (`run, scenario, noise, seed, location,
magnitude, onset_s, status, wall_s`, per detector method `METHOD.alarm_s` and
`METHOD.diagnosed`, `error, conditions, rover`, per method `METHOD.isolation_delay_s` (the
first finding's decision time minus the onset), `fdir`, `mission.completed`,
`mission.cross_track_rms_after_fault_m`, `mission.recovered_s`, `mission.safe_stop_s`), then `duration_s`, `control_rate_hz`, `conditions_resolved` (JSON),
`faults` (JSON list of the resolved faults: location, kind, magnitude, onset_s, shape, ramp_s,
until_s, period_s, duty), the first fault's `fault.kind fault.shape fault.ramp_s fault.until_s
fault.period_s fault.duty`, `campaign`, `spec_hash`, `mujoco_version`, `ticks` (its rows in
`ticks.parquet`) and `ticks_source` (`kept`: the campaign's run folder; `simulated`: simulated
again from its scenario and seed, {info.checked} of them checked against the campaign's record).
`noise` is the sensor preset. Units: `magnitude` in the location's unit (V for inputs; m/s,
rad/s, m, rad for the sensors), times in s.

## How it was made

    {command or 'mujoco-rover campaign-export DIR --out DATASET'}

from the campaign `{campaign.name}` (spec hash `{campaign.hash}`; run with
`mujoco-rover campaign {meta.get('source', '')}`), whose spec is:

```toml
{spec}
```

## Licence

Generated by mujoco-rover, Apache License 2.0; the data are released under the same licence.
"""


def print_summary(name: str, out: Path, info: Exported, file=None) -> None:
    file = sys.stdout if file is None else file      # the stream at call time, not import time
    sizes = ", ".join(f"{n} {b / 1e6:.1f} MB" for n, b in (info.bytes or {}).items())
    print(f"{name}: exported {info.runs} runs ({info.kept} kept, {info.simulated} simulated "
          f"again, {info.checked} checked against the ledger), {info.ticks} ticks in "
          f"{info.wall_s:.1f} s to {out} ({sizes})", file=file)
